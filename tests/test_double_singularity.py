"""Simultaneous singular sets (issue 13): the closed form at and next to the wrist + shoulder,
wrist + elbow, shoulder + elbow and triple singular points, and Algorithm 1 on joint paths
passing within 1e-9..1e-6 of the double and triple points.

Poses come from known joints (q5 = 0, P3 = 0 and/or q3 = 0, moved by a distance d in a random
direction of joint space), so every branch the IK returns as reachable must reproduce the pose,
and paths must come back as the generating joint path (up to the free q6 of the 4-bar)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from urik_cli.kinematics import BRANCHES, classify, factors, fk, ik, ik_branch, s5_fold_error
from urik_cli.robots import get_robot, robot_names
from urik_cli.solver import SolveOptions, fourbar_eps, solve, solve_reference
from urik_cli.tolerances import STEP_MARGIN, epsilon

try:
    from .conftest import angle_diff, pose_error
    from .test_properties import FC, QD, build_path, q2_on_shoulder_set, scaled_robot
except ImportError:  # pragma: no cover - rootdir layout
    from conftest import angle_diff, pose_error
    from test_properties import FC, QD, build_path, q2_on_shoulder_set, scaled_robot

COMBOS = ("ws", "we", "se", "wse")  # w: q5 = 0, s: P3 = 0, e: q3 = 0
DISTANCES = (0.0, 1e-12, 1e-9, 1e-6)
FK_TOL = 1e-9
REACH_TOL_RAD = 1e-10  # kinematics._REACH_TOL_RAD
REACH_TOL_M = 1e-8  # kinematics._REACH_TOL_M
_GRID = np.linspace(-math.pi, math.pi, 360, endpoint=False)

# the pose of issue 13 (UR10e, 1e-12 from the wrist + shoulder double point)
ISSUE_T = np.array([
    [-0.4786555362837976, -0.24281570947748743, 0.8437590940640667, 0.24528076864408596],
    [0.7524750270134805, 0.38172076513713066, 0.536722080022972, 0.15602510866320965],
    [-0.45240491963055846, 0.8918126421474792, 9.949459157590292e-13, 1.284252892831696],
    [0, 0, 0, 1]])


def singular_joints(robot, combo: str, rng) -> np.ndarray:
    q = rng.uniform(-math.pi, math.pi, 6)
    q[2] = rng.uniform(0.3, 2.5) * rng.choice([-1.0, 1.0])
    if "w" in combo:
        q[4] = 0.0
    if "e" in combo:
        q[2] = 0.0
    if "s" in combo:
        q[1] = q2_on_shoulder_set(robot, q[2], q[3], q[1])
    return q


def fk_error(robot, q, T) -> np.ndarray:
    dp, dr = pose_error(fk(robot, q), T)
    return np.maximum(dp, dr)


def witnessed(robot, T, b: int) -> bool:
    """Branch b reproduces T within the reach tolerances (FK_TOL in position, the documented
    1e-10 rad in rotation) for some imposed q6 (a 360-point scan of Solve4Bar): a witness that
    b is reachable."""
    i, j, k = (int(v) for v in BRANCHES[b])
    q, _, r = ik_branch(robot, T[None], i, j, k, q6=_GRID)
    dp, dr = pose_error(fk(robot, q), T)
    return bool(((r == 0) & (dp <= FK_TOL) & (dr <= REACH_TOL_RAD)).any())


def _check_pose(robot, T):
    """Every branch `ik` returns as reachable reproduces T within FK_TOL, except one returned
    clamped at the elbow's fold (P1 = 0 exactly: out of the 2R's reach by less than the
    documented 1e-8 m, kinematics._REACH_TOL_M), which reproduces it within 1e-8 m and which no
    imposed q6 closes either; every branch returned unreachable has no witness."""
    s = ik(robot, T)
    err = fk_error(robot, s.q[0], T)
    ok = s.reason[0] == 0
    clamped = ok & (s.P[0, :, 0] == 0.0)
    assert np.all(err[ok & ~clamped] <= FK_TOL), (err, s.reason, s.P[0])
    assert np.all(err[clamped] <= REACH_TOL_M), (err, s.reason)
    for b in np.flatnonzero(clamped & (err > FK_TOL)):
        assert not witnessed(robot, T, int(b)), (b, err)
    for b in np.flatnonzero(~ok):
        assert not witnessed(robot, T, int(b)), (b, s.reason)
    return s


def test_issue_13_pose_returns_all_eight_branches():
    robot = get_robot("ur10e")
    s = ik(robot, ISSUE_T)
    assert np.all(s.reason == 0), s.reason
    assert np.all(fk_error(robot, s.q[0], ISSUE_T) <= FK_TOL)
    assert s.free_q6[0].all()  # |s5| ~ 4e-12: every q6 of the 4-bar reproduces the rotation


@pytest.mark.parametrize("name", robot_names())
def test_every_reachable_branch_at_and_next_to_the_double_points(name):
    robot = get_robot(name)
    rng = np.random.default_rng(13)
    for combo in COMBOS:
        for d in DISTANCES:
            q = singular_joints(robot, combo, rng)
            u = rng.normal(size=6)
            _check_pose(robot, fk(robot, q + d * u / np.linalg.norm(u)))


@pytest.mark.parametrize("name", ["ur3e", "ur10e"])
def test_family_is_flagged_at_the_exact_wrist_point(name):
    robot = get_robot(name)
    rng = np.random.default_rng(3)
    for combo in ("ws", "wse"):
        q = singular_joints(robot, combo, rng)
        s = _check_pose(robot, fk(robot, q))
        assert s.free_q6[0][s.reason[0] == 0].all()


def test_s5_fold_error_is_sqrt_eps_at_the_fold_and_eps_over_p3_away():
    robot = get_robot("ur10e")
    e0 = float(s5_fold_error(robot, 0.0))
    assert 1e-8 < e0 < 1e-6  # ~sqrt(machine eps) x (reach / d4)
    e = s5_fold_error(robot, np.array([1e-6, 1e-4]))
    assert 50 < e[0] / e[1] < 200  # ~1 / |P3|
    # and it bounds the s5 the closed form computes at exact double points
    rng = np.random.default_rng(5)
    for _ in range(50):
        q = singular_joints(robot, "ws", rng)
        s = ik(robot, fk(robot, q))
        assert np.abs(s.P[0, :, 1]).max() <= e0


# -- Algorithm 1 through the double and triple points ------------------------------------------

def _path(name: str, cross: str, d: float, phase6: float = 1.0):
    robot = scaled_robot(name, (1.0,) * 6)
    rate = 0.7
    # the sample nearest t = 0 lands d / rate s (in samples: d FC / rate) from the singular point
    q, t = build_path(robot, 300, 75, d * FC / rate, cross, q0=[0.3, 0.5, 1.0, 2.0, 0.0, 0.0],
                      vfrac=[0.0] * 6, afrac=[0.5] * 5 + [1.0], w=[1.0] * 6,
                      phase=[0.3, 0.2, 0.1, 0.0, 0.0, phase6], rate=[rate] * 6)
    return robot, q, t


def _solve_and_check(robot, q, select: str):
    tol = epsilon(robot, FC)
    from urik_cli.kinematics import classify
    idx = tuple(int(v) for v in classify(robot, q[:1])[0])
    o = SolveOptions(tol=tol, select=select, start_indices=idx)
    T = fk(robot, q)
    tr = solve(robot, T, o)
    assert not tr.reason.any()
    assert fk_error(robot, tr.q, T).max() <= FK_TOL, fk_error(robot, tr.q, T).max()
    worst = np.abs(np.diff(tr.q, axis=0)).max() / (QD / FC)
    assert worst <= 1.0 + STEP_MARGIN, worst
    assert tuple(tr.indices[-1]) == tuple(classify(robot, q[-1:])[0])
    uniq = ~tr.fourbar
    assert angle_diff(tr.q[uniq], q[uniq]).max() <= 1e-6
    ref = solve_reference(robot, T, o)
    assert np.array_equal(ref.indices, tr.indices) and np.array_equal(ref.fourbar, tr.fourbar)
    assert np.abs(ref.q - tr.q).max() <= 1e-12
    return tr, worst


@pytest.mark.parametrize("select", ["predicted", "previous"])
@pytest.mark.parametrize("cross", ["23", "123"])
@pytest.mark.parametrize("name", ["ur3", "ur10e", "ur20"])
def test_switch_crosses_next_to_the_double_and_triple_points(name, cross, select):
    for d in (1e-9, 1e-8, 2e-8, 3e-8, 1e-7, 1e-6):
        robot, q, _ = _path(name, cross, d)
        _solve_and_check(robot, q, select)


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(["ur3e", "ur5e", "ur10e", "ur16e", "ur30"]), st.sampled_from(["23", "123"]),
       st.floats(-9.0, -6.0), st.floats(-math.pi, math.pi),
       st.sampled_from(["predicted", "previous"]))
def test_switch_offset_sweep_property(name, cross, logd, phase6, select):
    """Double (wrist + shoulder) and triple point: every offset, phase and selection crosses
    cleanly, back on the generating path, on its final branch."""
    robot, q, _ = _path(name, cross, 10.0 ** logd, phase6)
    _solve_and_check(robot, q, select)


def test_triple_point_grid_crosses_everywhere():
    """A grid over the triple point (5 models x 3 offsets x 2 phases x 2 selections). Every
    case crosses: the 8 that ended on the wrong elbow branch (the 4-bar step's q3 off by
    ~1e-3 where q6 imposed at full stretch leaves q3 the square root of its extrapolation
    error; and the shoulder index kept across P3 = 0) were the old ledger of known failures."""
    for name in ("ur3e", "ur5e", "ur10e", "ur16e", "ur30"):
        for logd in (-9.0, -7.0, -6.0):
            for phase6 in (-1.0, 0.0):
                for select in ("predicted", "previous"):
                    robot, q, _ = _path(name, "123", 10.0 ** logd, phase6)
                    _solve_and_check(robot, q, select)


def test_fourbar_eps_follows_the_fold_conditioning():
    robot = get_robot("ur10e")
    step = math.pi / FC
    at_fold = fourbar_eps(robot, 1e-9, 0.0, step)
    away = fourbar_eps(robot, 1e-9, 1e-3, step)
    assert at_fold > 1e3 * away and away >= 1e-9


def _check_plain_floats(robot, T, b, s):
    """The stream's plain-float IK (`kinematics.ik_one`): where it answers, `ik_branch`'s
    answer to 1e-12; on every branch `ik_branch` re-solves after the closed form (its 2R
    closes only after the q1 / q6 refit) it defers (None) and the stream runs `ik_branch`."""
    from urik_cli.kinematics import _ik_terms, ik_one, pose_components

    one = ik_one(robot, T, *BRANCHES[b])
    i, j, k = (float(v) for v in BRANCHES[b])
    e = _ik_terms(robot, pose_components(T), i, j, k, None, False)
    if s.reason[0, b] == 0 and float(e.el_margin) < 0.0 and s.P[0, b, 0] != 0.0:
        assert one is None
    if one is not None:
        assert one[2] == s.reason[0, b]
        np.testing.assert_allclose(one[0], s.q[0, b], rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["ur3", "ur5e", "ur10e", "ur20"])
def test_shoulder_elbow_point_q1_is_fitted_inside_the_fold_band(name):
    """At and next to the shoulder + elbow point q1 of eq. (2) errs by up to the fold band
    (~sqrt(eps)), which moves the planar 2R's target by ~|d4| x that, past full stretch: q1 is
    re-chosen inside the band so that the 2R closes, and every such branch reproduces the pose
    within FK_TOL (not |d4| x sqrt(eps) ~ 1e-8 m). The stream's scalar IK takes the same q1."""
    from urik_cli.kinematics import _ik_terms, pose_components

    robot = get_robot(name)
    rng = np.random.default_rng(7)
    refitted = 0
    for d in (0.0, 1e-12, 1e-9):
        for _ in range(30):
            q = singular_joints(robot, "se", rng)
            u = rng.normal(size=6)
            T = fk(robot, q + d * u / np.linalg.norm(u))
            s = _check_pose(robot, T)
            for b in range(8):
                i, j, k = (float(v) for v in BRANCHES[b])
                e = _ik_terms(robot, pose_components(T), i, j, k, None, False)
                if s.reason[0, b] == 0 and float(e.el_margin) < 0.0 and s.P[0, b, 0] != 0.0:
                    refitted += 1  # eq. (2)'s q1 left the 2R clamped; the fitted one does not
                    assert fk_error(robot, s.q[0, b], T) <= FK_TOL
                _check_plain_floats(robot, T, b, s)
    assert refitted >= 10


@pytest.mark.parametrize("select", ["predicted", "previous"])
@pytest.mark.parametrize("name", ["ur3", "ur10e"])
def test_fourbar_step_exactly_at_the_triple_point_closes_the_2r(name, select):
    """A sample exactly at q5 = q3 = P3 = 0: the 4-bar step's extrapolated q6 (~1e-8 off)
    moves O4 by d5 x that past the elbow's full stretch, where the 2R closes only clamped
    (P1 = 0, a 2e-9 m residual on ur3): the step takes the nearest q6 that closes it, FK
    within 1e-9 m, and the path stays continuous."""
    robot = scaled_robot(name, (1.0,) * 6)
    q, _ = build_path(robot, 300, 75, 0.0, "123", q0=[0.0] * 6, vfrac=[0.0] * 6,
                      afrac=[0.0] * 5 + [1.0], w=[1.0] * 5 + [2.0], phase=[0.0] * 6,
                      rate=[-1.0] * 6)
    tr, _ = _solve_and_check(robot, q, select)
    assert tr.fourbar[75]


@pytest.mark.parametrize("name", ["ur3", "ur10e", "ur30"])
def test_wrist_elbow_point_q6_is_moved_within_its_conditioning_to_close_the_2r(name):
    """1e-9 from the wrist + elbow point, q6 of eq. (8) errs by ~eps / |s5| ~ 1e-7 rad, which
    moves O4 by d5 x that past the elbow's full stretch (FK up to 8e-9 m before): q6 is moved
    within 1e-12 / |s5| (rotation residual <= 1e-12) to where the 2R closes, and every
    returned branch reproduces the pose within FK_TOL, clamped ones included."""
    from urik_cli.kinematics import _ik_terms, pose_components

    robot = get_robot(name)
    rng = np.random.default_rng(11)
    moved = 0
    for _ in range(40):
        q = singular_joints(robot, "we", rng)
        u = rng.normal(size=6)
        T = fk(robot, q + 1e-9 * u / np.linalg.norm(u))
        s = ik(robot, T)
        err = fk_error(robot, s.q[0], T)
        assert np.all(err[s.reason[0] == 0] <= FK_TOL), (err, s.reason[0])
        for b in range(8):
            i, j, k = (float(v) for v in BRANCHES[b])
            e = _ik_terms(robot, pose_components(T), i, j, k, None, False)
            moved += bool(s.reason[0, b] == 0 and float(e.el_margin) < 0.0
                          and s.P[0, b, 0] != 0.0)
            _check_plain_floats(robot, T, b, s)
    assert moved >= 5


def _linear_path(robot, combo: str, d: float, rng):
    """q(t) = q* + d u + v t (q* on the combination's sets, u normal to v, |v_h| = qdot_max/2),
    300 samples at FC, t = 0 on sample 150: the sample there lies d from the point."""
    qd = np.asarray(epsilon(robot, FC).qdot_max)
    t = (np.arange(300) - 150) / FC
    qs = singular_joints(robot, combo, rng)
    v = 0.5 * qd * rng.choice([-1.0, 1.0], 6)
    u = rng.normal(size=6)
    u -= (u @ v) / (v @ v) * v
    return qs + d * u / np.linalg.norm(u) + v * t[:, None]


@pytest.mark.parametrize("combo", ["we", "ws", "se", "wse"])
def test_fourbar_step_keeps_the_sign_of_s5_on_linear_paths(combo):
    """Linear joint paths through the double and triple points (ur3, predicted selection):
    where the pose's s5 changed sign inside eps', the 4-bar step takes q5 with the sign whose
    residual is least (not the current branch's j: an error of 2 |s5|, 1.6e-9 m here before),
    and where P3 did, the shoulder index whose residual is least (not the current i: 2 beta2 in
    q1, up to 4.5e-6 m before on the wrist + shoulder point); the 2R's clamped targets are
    closed: FK within 1e-9 on every row, no step over the bound, the path's final branch."""
    robot = get_robot("ur3")
    rng = np.random.default_rng(1)
    for d in (1e-9, 3e-9, 1e-8, 2e-8, 3e-8, 1e-7, 3e-7, 1e-6):
        _solve_and_check_linear(robot, _linear_path(robot, combo, d, rng))


def _solve_and_check_linear(robot, q):
    from urik_cli.kinematics import classify
    tol = epsilon(robot, FC)
    idx = tuple(int(v) for v in classify(robot, q[:1])[0])
    T = fk(robot, q)
    tr = solve(robot, T, SolveOptions(tol=tol, start_indices=idx))
    assert not tr.reason.any()
    assert fk_error(robot, tr.q, T).max() <= FK_TOL, fk_error(robot, tr.q, T).max()
    qd = np.asarray(tol.qdot_max)
    assert (np.abs(np.diff(tr.q, axis=0)) / (qd / FC)).max() <= 1.0 + STEP_MARGIN
    assert tuple(tr.indices[-1]) == tuple(classify(robot, q[-1:])[0])
    # the path is linear in time: no blip (a 1e-4 rad one in q3 next to the shoulder + elbow
    # point before the fold-band pick) breaks the acceleration bound
    acc = np.abs(np.diff(tr.q, 2, axis=0)).max() * FC * FC
    assert acc <= robot.accels.min(), acc


@pytest.mark.parametrize("combo", ["ws", "wse", "we", "se"])
def test_offset_sweep_on_every_model(combo):
    """The bench's Algorithm 1 offset sweep (bench/singular_sweep.py --paths) on all 13 models:
    linear paths 1e-9..1e-6 from the double and triple points (the wrist + shoulder and triple
    points jumped in 2 and 9 of 104 runs, worst step 27 and 140 budgets, and left 4.5e-6 m on
    4-bar rows). Predicted selection: no step over the bound, FK within 1e-9 on every row, the
    path's final branch. The paper's nearest-previous selection: FK within 1e-9 on every row
    and, through the points with a wrist singularity, no step over the bound across the point
    (rows 140..160). It may bounce at a fold (P1 = 0 or P3 = 0 crossed on a sample: the true
    and the reflected candidate tie to first order), continuous, and the reflected branch may
    then run faster than the limit (up to 1.14 budgets at the shoulder + elbow point), which
    the report flags (tests/test_solver.py, tests/test_singular_battery.py).
    (The ur18 run 1e-9 from the wrist + elbow point, shoulder crossed at the same sample, missed
    the 4-bar step on the current shoulder index's s5 and jumped 1.2 budgets.)"""
    rng = np.random.default_rng(131)
    ran = 0
    for name in robot_names():
        robot = get_robot(name)
        tol = epsilon(robot, FC)
        qd = np.asarray(tol.qdot_max)
        for d in (1e-9, 3e-9, 1e-8, 2e-8, 3e-8, 1e-7, 3e-7, 1e-6):
            q = _linear_path(robot, combo, d, rng)
            if np.abs(factors(robot, q[[0, -1]])).min() < 2.0 * max(tol.eps):
                continue  # an end inside a singular window: the start/end branch is ambiguous
            _solve_and_check_linear(robot, q)
            idx = tuple(int(v) for v in classify(robot, q[:1])[0])
            T = fk(robot, q)
            tr = solve(robot, T, SolveOptions(tol=tol, select="previous", start_indices=idx))
            assert fk_error(robot, tr.q, T).max() <= FK_TOL
            if "w" in combo:
                step = np.abs(np.diff(tr.q[140:161], axis=0)) / (qd / FC)
                assert step.max() <= 1.0 + STEP_MARGIN, (name, d, step.max())
            ran += 1
    assert ran >= 80


@pytest.mark.parametrize("combo", ["we", "wse"])
def test_every_reachable_branch_1e9_from_the_wrist_elbow_and_triple_points(combo):
    """1e-9 from the wrist + elbow (and the triple) point on every model: |s5| ~ 1e-10 is above
    the free-q6 bound, eq. (8)'s q6 leaves the 2R far out of reach, yet another q6 reproduces
    the pose within the reach tolerances (rotation within _REACH_TOL_RAD = 1e-10): that branch
    is returned (14 of 674 were not), with q6 moved to the 2R's reach boundary (`_near_q6`) or
    taken from the fold-refitted Solve4Bar scan (`_free_q6` next to the shoulder fold)."""
    rng = np.random.default_rng(1309)
    for name in robot_names():
        robot = get_robot(name)
        for _ in range(8):
            q = singular_joints(robot, combo, rng)
            u = rng.normal(size=6)
            _check_pose(robot, fk(robot, q + 1e-9 * u / np.linalg.norm(u)))


def test_fourbar_step_where_the_shoulder_is_crossed_at_the_same_sample():
    """ur18, 1e-9 from the wrist + elbow point, P3 crossing zero at the same sample (the bench's
    offset sweep found it): the current shoulder index's s5 there is not the pose's (q5
    depends on i through q1), so the 4-bar test on it alone missed the step and the paper's
    nearest-previous selection took the reflected elbow, 1.2 budgets in one step. The test
    looks at the other shoulder index's s5 too."""
    robot = get_robot("ur18")
    qs = np.array([1.0859727008599602, -1.6323607296953593, 0.0, 1.2541604720774835, 0.0,
                   -0.7890202787007756])
    v = math.pi / 3 * np.array([-1.0, 1.0, -1.0, -1.0, -1.0, 1.0])
    u = np.array([-0.14186038647199334, -0.575008320053044, -0.2251438080067117,
                  -0.5242526900698085, 0.5280593225033697, 0.21181075800790033])
    tol = epsilon(robot, FC)
    qd = np.asarray(tol.qdot_max)
    t = (np.arange(300) - 150) / FC
    q = qs + 1e-9 * u + v * t[:, None]
    T = fk(robot, q)
    idx = tuple(int(x) for x in classify(robot, q[:1])[0])
    for select in ("predicted", "previous"):
        tr = solve(robot, T, SolveOptions(tol=tol, select=select, start_indices=idx))
        assert tr.fourbar[150]
        assert fk_error(robot, tr.q, T).max() <= FK_TOL
        assert (np.abs(np.diff(tr.q, axis=0)) / (qd / FC)).max() <= 1.0 + STEP_MARGIN, select


@pytest.mark.parametrize("name", ["ur3", "ur10e", "ur30"])
def test_fold_q1_for_q3_gives_the_member_with_the_requested_elbow(name):
    """Next to the shoulder + elbow point the band of q1 that eq. (3)'s rounding leaves holds
    members whose q3 differ by up to ~1e-4 rad, all reproducing the pose: the member for the
    generating joints' q3 is found (its q3 within 1e-6 rad of it, residual <= 1e-12)."""
    from urik_cli.kinematics import classify, fold_q1_for_q3

    robot = get_robot(name)
    rng = np.random.default_rng(17)
    for d in (1e-9, 1e-8, 1e-7):
        for _ in range(5):
            q = singular_joints(robot, "se", rng)
            u = rng.normal(size=6)
            q = q + d * u / np.linalg.norm(u)
            i, j, k = (int(v) for v in classify(robot, q[None])[0])
            qm, _, res = fold_q1_for_q3(robot, fk(robot, q), i, j, float(q[2]))
            b = 0 if k > 0 else 1
            assert res[b] <= 1e-12, res
            assert abs(qm[b, 2] - q[2]) <= 1e-6, (qm[b, 2], q[2])
