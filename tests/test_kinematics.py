"""Forward/inverse kinematics (eqs. 1-12), branch indices, Jacobian factors (eqs. 13-14).

Property tests run every built-in robot inside each example, on a small stack of joint vectors,
so that one hypothesis example exercises the vectorised code paths of all 13 arms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from urik_cli.kinematics import (
    BRANCHES,
    REASON_ELBOW,
    REASON_OK,
    REASON_SHOULDER,
    REASON_TEXT,
    branch_index,
    classify,
    det_jacobian,
    factors,
    fk,
    fk_components,
    ik,
    ik_branch,
    ik_one,
    ik_reference,
    pose_components,
    posture_names,
    tool_matrix,
)
from urik_cli.robots import BUILTIN, get_robot

try:  # helpers live in tests/conftest.py (package or rootdir-style test layout)
    from .conftest import (
        angle_diff,
        assert_pose_close,
        geometric_jacobian,
        pose_error,
        reference_frames,
    )
except ImportError:
    from conftest import (
        angle_diff,
        assert_pose_close,
        geometric_jacobian,
        pose_error,
        reference_frames,
    )

ROBOTS = list(BUILTIN.values())
PI = math.pi

#: Position residual [m] of FK(IK(T)) on reason == 0 branches that the IK guarantees: poses within
#: kinematics._REACH_TOL_M = 1e-8 m of the reachable set count as reachable and are solved by the
#: clamped configuration (see test_residual_of_reachable_branches_is_1e_9 for the brief's 1e-9).
POS_RESIDUAL = 1e-8

#: A stack of 8 joint vectors in [-pi, pi]^6 (hypothesis also tries the edges 0 and +-pi,
#: which are singular: s3 = 0, s5 = 0).
joint_stacks = arrays(
    np.float64, (8, 6),
    elements=st.floats(-PI, PI, allow_nan=False, allow_infinity=False, width=64),
)


def _random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(-PI, PI, (n, 6))


def _p3_zero(robot, q: np.ndarray) -> np.ndarray:
    """q with q2 replaced so that a2 c2 + a3 c23 + d5 s234 = 0 exactly (shoulder singularity):
    the expression is A c2 + B s2 with A = a2 + a3 c3 + d5 s34, B = -a3 s3 + d5 c34."""
    q = q.copy()
    q3, q4 = q[:, 2], q[:, 3]
    A = robot.a2 + robot.a3 * np.cos(q3) + robot.d5 * np.sin(q3 + q4)
    B = -robot.a3 * np.sin(q3) + robot.d5 * np.cos(q3 + q4)
    q[:, 1] = np.arctan2(-A, B)
    return q


# -- conventions ------------------------------------------------------------------------------

@pytest.mark.parametrize("robot", ROBOTS, ids=lambda r: r.name)
def test_fk_is_the_distal_dh_product(robot, rng):
    q = _random_q(rng, 20)
    T = fk(robot, q)
    ref = np.array([reference_frames(robot, x)[6] for x in q])
    assert_pose_close(T, ref, pos=1e-14, rot=1e-14)


def test_fk_zero_pose_of_ur5e():
    # All joints 0: the arm lies along -x of the base; the flange points along -y... of frame 0:
    # O6 = (a2 + a3, -(d4 + d6), d1 - d5).
    r = get_robot("ur5e")
    T = fk(r, np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-15)
    np.testing.assert_allclose(T[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-15)


def test_fk_shapes_and_errors(rng):
    r = get_robot("ur10e")
    q = _random_q(rng, 12).reshape(3, 4, 6)
    T = fk(r, q)
    assert T.shape == (3, 4, 4, 4)
    np.testing.assert_array_equal(T[1, 2], fk(r, q[1, 2]))
    with pytest.raises(ValueError, match="6 joints"):
        fk(r, np.zeros(5))
    with pytest.raises(ValueError, match="4, 4"):
        ik(r, np.eye(3))


def test_tool_matrix_forms_and_fk_ik_with_tool(rng):
    r = get_robot("ur5e")
    assert tool_matrix(None) is None
    t3 = tool_matrix([0.0, 0.0, 0.2])
    np.testing.assert_array_equal(t3[:3, 3], [0, 0, 0.2])
    np.testing.assert_array_equal(t3[:3, :3], np.eye(3))
    # UR pose: 90 deg about z, then offset
    t6 = tool_matrix([0.01, 0.02, 0.15, 0.0, 0.0, PI / 2])
    np.testing.assert_allclose(t6[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    np.testing.assert_array_equal(tool_matrix(t6), t6)
    with pytest.raises(ValueError):
        tool_matrix([1.0, 2.0])
    q = _random_q(rng, 10)
    Ttcp = fk(r, q, tool=t6)
    assert_pose_close(Ttcp, fk(r, q) @ t6, pos=1e-15, rot=1e-15)
    s = ik(r, Ttcp, tool=[0.01, 0.02, 0.15, 0.0, 0.0, PI / 2])
    assert s.valid.any(axis=1).all()
    assert_pose_close(fk(r, s.q, tool=t6)[s.valid], np.broadcast_to(Ttcp[:, None], s.q.shape[:2]
                      + (4, 4))[s.valid], pos=1e-9, rot=1e-9)


def test_branch_table_and_index():
    assert BRANCHES.shape == (8, 3)
    assert len({tuple(b) for b in BRANCHES}) == 8
    assert set(np.unique(BRANCHES)) == {-1, 1}
    np.testing.assert_array_equal(branch_index(*BRANCHES.T), np.arange(8))
    assert tuple(BRANCHES[0]) == (1, 1, 1)


def test_ik_q1_follows_eq_2_and_indices_follow_the_branch(rng):
    # eq. (2): q1 = atan2(p05y, p05x) + i*acos(d4/|p05xy|) + pi/2, eq. (6)/(10): sign(q5) = j,
    # sign(q3) = k.
    r = get_robot("ur5e")
    T = fk(r, _random_q(rng, 50))
    s = ik(r, T)
    p05 = T[:, :3, 3] - r.d6 * T[:, :3, 2]
    beta1 = np.arctan2(p05[:, 1], p05[:, 0])
    beta2 = np.arccos(r.d4 / np.hypot(p05[:, 0], p05[:, 1]))
    q1 = beta1[:, None] + s.indices[None, :, 0] * beta2[:, None] + PI / 2
    assert angle_diff(s.q[..., 0], q1).max() < 1e-12
    ok = s.valid
    assert np.all(np.sign(s.q[..., 4])[ok] == np.broadcast_to(s.indices[:, 1], ok.shape)[ok])
    assert np.all(np.sign(s.q[..., 2])[ok] == np.broadcast_to(s.indices[:, 2], ok.shape)[ok])


def test_posture_names():
    assert posture_names(1, 1, 1) == ("left", "right", "up")
    assert posture_names(-1, -1, 1) == ("right", "left", "down")
    assert posture_names(-1, 1, -1) == ("right", "right", "up")
    assert posture_names(0, 1, 1)[0] == "undefined"
    assert posture_names(1, 0, 1)[1] == "undefined"
    assert posture_names(1, 1, 0)[2] == "undefined"


def test_fk_components_are_the_entries_of_fk(rng):
    r = get_robot("ur3e")
    q = _random_q(rng, 24).reshape(4, 6, 6)
    E = fk_components(r, q)
    assert E.shape == (3, 4, 4, 6) and E.flags.c_contiguous
    np.testing.assert_array_equal(E, pose_components(fk(r, q)))
    tool = [0.01, -0.02, 0.15, 0.1, -0.2, 0.3]  # with a tool: E @ T_tool on the entries
    Et = fk_components(r, q, tool)
    np.testing.assert_allclose(np.moveaxis(Et, (0, 1), (-2, -1)),
                               (fk(r, q) @ tool_matrix(tool))[..., :3, :], rtol=0, atol=1e-15)


# -- factors and det J (eqs. 13, 14) ----------------------------------------------------------

_geometric_jacobian = geometric_jacobian


@pytest.mark.parametrize("robot", ROBOTS, ids=lambda r: r.name)
def test_det_jacobian_eq13_matches_geometric_jacobian(robot, rng):
    q = _random_q(rng, 40)
    dj = det_jacobian(robot, q)
    ref = np.array([np.linalg.det(_geometric_jacobian(robot, x)) for x in q])
    np.testing.assert_allclose(dj, ref, rtol=1e-6, atol=0)


def test_det_jacobian_matches_central_difference_jacobian(rng):
    # Independent of the cross-product formula: d(position)/dq and the body angular velocity
    # vee(R^T dR/dq) by central differences of urik's FK, then det of [R J_v^0; J_w^body].
    r = get_robot("ur5e")
    h = 1e-6
    for q in _random_q(rng, 10):
        T = fk(r, q)
        Jp = np.zeros((3, 6))
        Jw = np.zeros((3, 6))
        for t in range(6):
            e = np.zeros(6)
            e[t] = h
            Tp, Tm = fk(r, q + e), fk(r, q - e)
            Jp[:, t] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            W = T[:3, :3].T @ (Tp[:3, :3] - Tm[:3, :3]) / (2 * h)
            Jw[:, t] = [W[2, 1], W[0, 2], W[1, 0]]
        # world angular velocity = R w_body; det R = 1
        J = np.vstack([Jp, T[:3, :3] @ Jw])
        np.testing.assert_allclose(np.linalg.det(J), det_jacobian(r, q), rtol=1e-6)


@pytest.mark.parametrize("robot", ROBOTS, ids=lambda r: r.name)
def test_factors_have_the_geometric_meaning_of_sec_2b(robot, rng):
    # P3 |a2| = [1 0 0] {p15}_1 and P2 = z4 . (z3 x z5) (Sec. II-B); P1 = s3.
    q = _random_q(rng, 20)
    P = factors(robot, q)
    for x, p in zip(q, P, strict=True):
        F = reference_frames(robot, x)
        p15 = F[1][:3, :3].T @ (F[5][:3, 3] - F[1][:3, 3])
        assert abs(p[2] * abs(robot.a2) - p15[0]) < 1e-14
        z3, z4, z5 = F[3][:3, 2], F[4][:3, 2], F[5][:3, 2]
        assert abs(p[1] - z4 @ np.cross(z3, z5)) < 1e-14
        assert abs(p[0] - math.sin(x[2])) < 1e-15


def test_classify_signs_and_eps():
    r = get_robot("ur5e")
    q = np.array([0.3, -1.0, 0.5, -1.2, 0.7, 0.1])
    P = factors(r, q)
    i, j, k = classify(r, q)
    assert (i, j, k) == (-np.sign(P[2]), np.sign(P[1]), np.sign(P[0]))
    big = classify(r, q, eps=[abs(P[0]) + 1e-9, 0.0, 0.0])
    assert tuple(big) == (i, j, 0)
    assert tuple(classify(r, q, eps=10.0)) == (0, 0, 0)
    assert classify(r, np.stack([q, q])).shape == (2, 3)


# -- IK round trips (hypothesis) --------------------------------------------------------------

@settings(max_examples=200)
@given(q=joint_stacks)
def test_fk_ik_fk_reproduces_the_pose_on_every_reachable_branch(q):
    for robot in ROBOTS:
        T = fk(robot, q)
        s = ik(robot, T)
        assert np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.P))
        # the pose came from a configuration: some branch must reach it (see the xfail below
        # for the one known exception, the exact wrist singularity)
        if np.all(np.abs(np.sin(q[:, 4])) > 1e-12):
            assert s.valid.any(axis=1).all(), robot.name
        Tb = fk(robot, s.q)
        dp, dr = pose_error(Tb, T[:, None])
        assert dp[s.valid].max(initial=0) <= POS_RESIDUAL, robot.name
        assert dr[s.valid].max(initial=0) <= 1e-9, robot.name
        # the branch the configuration came from is solved to rounding level
        c = classify(robot, q)
        b = branch_index(c[:, 0], c[:, 1], c[:, 2])
        n = np.arange(len(q))
        own = s.valid[n, b] & (np.abs(factors(robot, q)).min(axis=-1) > 1e-6)
        assert dp[n, b][own].max(initial=0) <= 1e-9, robot.name


def test_reach_tolerance_is_1e_8_m_and_beyond_it_poses_are_unreachable():
    """The reachability contract: a pose within _REACH_TOL_M = 1e-8 m of the reachable set is
    solved by the clamped configuration (FK misses it by at most that), one farther out is
    flagged unreachable. 1e-8 m absorbs the rounding near the double singularity q3 ~ 0, q5 ~ 0
    (see test_near_double_singular_poses_stay_reachable) and is far below any arm's
    repeatability."""
    r = get_robot("ur5e")
    q = np.array([0.3, -1.1, 0.0, -0.7, 1.2, 0.4])  # elbow fully stretched
    F = reference_frames(r, q)
    u = F[4][:3, 3] - F[1][:3, 3]
    u = u / np.linalg.norm(u)
    for push, reachable in ((5e-9, True), (3e-8, False)):
        T = fk(r, q)
        T[:3, 3] += push * u  # further out along the stretched arm (O1 -> O4)
        s = ik(r, T)
        own = int(branch_index(*classify(r, np.array([0.3, -1.1, 0.1, -0.7, 1.2, 0.4]))))
        assert bool(s.valid[0, own]) == reachable or bool(s.valid.any()) == reachable
        dp, _ = pose_error(fk(r, s.q), T[None])
        if reachable:
            assert dp[0][s.valid[0]].max() <= 1e-8
        else:
            assert dp[0].min() >= 1e-8


def _recovery(robot, q):
    """IK of FK(q) on the branch classify(q) names: (error modulo 2 pi (N,), |P1 P2 P3| (N,),
    min |Pn| (N,), reason (N,))."""
    P = factors(robot, q)
    c = classify(robot, q)
    s = ik(robot, fk(robot, q))
    b = branch_index(c[:, 0], c[:, 1], c[:, 2])
    n = np.arange(len(q))
    err = angle_diff(s.q[n, b], q).max(axis=-1)
    return err, np.prod(np.abs(P), axis=-1), np.abs(P).min(axis=-1), s.reason[n, b]


#: Measured conditioning of recovering q: err * |P1 P2 P3| <= 3e-15 (UR5e, 2e5 samples pushed to
#: |P1|, |P2| in [1e-6, 1]); 1e-13 leaves a 30x margin. Near a factor zero the branch solutions
#: merge and q is ill-conditioned by 1/|Pn|, for any floating-point solver.
COND = 1e-13


@settings(max_examples=200)
@given(q=joint_stacks)
def test_classify_indices_recover_the_original_configuration(q):
    for robot in ROBOTS:
        err, prod, mn, reason = _recovery(robot, q)
        keep = mn > 1e-6
        assert np.all(reason[keep] == REASON_OK), robot.name
        tol = np.maximum(1e-9, COND / np.maximum(prod, 1e-300))
        assert np.all(err[keep] <= tol[keep]), (robot.name, err[keep].max())
        # away from singularities, the brief's 1e-9 holds outright
        well = prod > 1e-4
        assert np.all(err[well] <= 1e-9), (robot.name, err[well].max())


def test_recovery_precision_near_singular_factors(rng):
    # Directed sampling (hypothesis rarely lands within 1e-5 of a singular set by itself):
    # q3 and q5 log-uniformly close to 0, the rest uniform.
    for robot in ROBOTS:
        q = _random_q(rng, 4000)
        for col in (2, 4):
            q[:, col] = rng.choice([-1.0, 1.0], len(q)) * 10 ** rng.uniform(-6, 0, len(q))
        err, prod, mn, reason = _recovery(robot, q)
        keep = mn > 1e-6
        P = np.abs(factors(robot, q))
        # near the double singularity q3 ~ 0 and q5 ~ 0 at once, see the xfail below
        single = keep & (P[:, 0] ** 2 * P[:, 1] > 1e-12)
        assert np.all(reason[single] == REASON_OK), robot.name
        ok = keep & (reason == REASON_OK)
        assert np.all(err[ok] * prod[ok] <= COND), (robot.name, (err * prod)[ok].max())
        well = prod > 1e-4
        assert np.all(err[well] <= 1e-9), robot.name


@settings(max_examples=200)
@given(q=joint_stacks)
def test_classification_of_each_ik_branch_is_that_branch(q):
    for robot in ROBOTS:
        s = ik(robot, fk(robot, q))
        c = classify(robot, s.q)
        ok = s.valid & (np.abs(s.P).min(axis=-1) > 1e-6)
        idx = np.broadcast_to(s.indices, c.shape)
        assert np.all(c[ok] == idx[ok]), robot.name
        # the factors returned by ik are those of the returned configuration
        P = factors(robot, s.q)
        assert np.abs(P - s.P).max() < 1e-12


@settings(max_examples=200)
@given(
    xyz=arrays(np.float64, (8, 3), elements=st.floats(-20, 20, width=64)),
    rv=arrays(np.float64, (8, 3), elements=st.floats(-4, 4, width=64)),
)
def test_ik_never_returns_nan_for_arbitrary_poses(xyz, rv):
    from urik_cli.rotations import rotvec_to_matrix

    T = np.tile(np.eye(4), (8, 1, 1))
    T[:, :3, :3] = rotvec_to_matrix(rv)
    T[:, :3, 3] = xyz
    for robot in ROBOTS:
        s = ik(robot, T)
        assert np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.P))
        assert np.all((s.q > -PI) & (s.q <= PI))
        assert set(np.unique(s.reason)) <= set(REASON_TEXT)
        # reachable answers are exact even for random poses
        dp, dr = pose_error(fk(robot, s.q), T[:, None])
        assert dp[s.valid].max(initial=0) <= POS_RESIDUAL
        assert dr[s.valid].max(initial=0) <= 1e-9


# -- unreachable poses ------------------------------------------------------------------------

@pytest.mark.parametrize("robot", ROBOTS, ids=lambda r: r.name)
def test_far_pose_is_elbow_unreachable_and_clamped_to_stretched_arm(robot, rng):
    q = _random_q(rng, 30)
    T = fk(robot, q)
    reach = abs(robot.a2) + abs(robot.a3) + robot.d1 + robot.d4 + robot.d5 + robot.d6
    T[:, :3, 3] *= 3 * reach / np.linalg.norm(T[:, :3, 3], axis=-1, keepdims=True)
    s = ik(robot, T)
    assert np.all(s.reason == REASON_ELBOW)
    assert np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.P))
    # nearest reachable configuration: the elbow fully stretched (q3 = 0)
    assert np.abs(s.q[..., 2]).max() < 1e-12


@pytest.mark.parametrize("robot", ROBOTS, ids=lambda r: r.name)
def test_wrist_centre_near_base_axis_is_shoulder_unreachable(robot, rng):
    # O5 at radius d4/2 from the base z axis: eq. (3) has no solution.
    R = np.linalg.qr(rng.normal(size=(20, 3, 3)))[0]
    R *= np.sign(np.linalg.det(R))[:, None, None]
    T = np.tile(np.eye(4), (20, 1, 1))
    T[:, :3, :3] = R
    phi = rng.uniform(-PI, PI, 20)
    p05 = np.stack([0.5 * robot.d4 * np.cos(phi), 0.5 * robot.d4 * np.sin(phi),
                    rng.uniform(-0.3, 0.3, 20)], axis=-1)
    T[:, :3, 3] = p05 + robot.d6 * R[:, :, 2]
    s = ik(robot, T)
    assert np.all(s.reason == REASON_SHOULDER)
    assert np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.P))
    assert not s.valid.any()


# -- singular sets ----------------------------------------------------------------------------

def _singular(robot, rng, which: str, n: int = 200) -> np.ndarray:
    q = _random_q(rng, n)
    if which == "q5":
        q[:, 4] = 0.0
    elif which == "q3":
        q[:, 2] = 0.0
    else:
        q = _p3_zero(robot, q)
    return q


@pytest.mark.parametrize("which, col, tiny", [("q5", 1, 1e-12), ("q3", 0, 1e-6),
                                               ("P3", 2, 1e-6)])
@pytest.mark.parametrize("robot", ROBOTS, ids=lambda r: r.name)
def test_ik_is_exact_on_singular_sets(robot, rng, which, col, tiny):
    """q5 = 0 (wrist), q3 = 0 (elbow), P3 = 0 (shoulder): the reachable solutions are exact and
    the vanishing factor is reported. |P2| at q5 = 0 is at rounding level (atan2 form); |P1| and
    |P3| come out of a square root of a rounded difference (the fold of the 2R and of eq. 3), so
    1e-8 to 1e-7 is the floor there (measured; 1e-6 asserted, eps_n is ~1e-2): a 1e-16
    change of the pose moves them by that much."""
    q = _singular(robot, rng, which)
    assert np.abs(factors(robot, q)[:, col]).max() < 1e-14
    T = fk(robot, q)
    s = ik(robot, T)
    dp, dr = pose_error(fk(robot, s.q), T[:, None])
    assert dp[s.valid].max() <= 1e-9 and dr[s.valid].max() <= 1e-9
    # on the branches of the original configuration (defined indices), the factor vanishes
    c = classify(robot, q)
    mine = np.all((s.indices[None] == c[:, None]) | (c[:, None] == 0), axis=-1) & s.valid
    assert np.abs(s.P[..., col][mine]).max() < tiny
    if which == "q5":
        assert np.abs(s.q[..., 4][mine]).max() < 1e-12
    else:
        assert mine.any(axis=1).all()


def test_q5_at_exact_wrist_singularity_is_below_1e_12():
    # The acos of eq. (6) evaluated on a rounded argument gives |q5| ~ 1.5e-8 at an exactly
    # singular pose; the atan2 form gives rounding level.
    r = get_robot("ur5e")
    q = np.array([0.4, -1.2, 1.1, -0.9, 0.0, 0.3])
    s = ik(r, fk(r, q))
    i = classify(r, q)[0]  # the other shoulder branch (-i) is a different, regular wrist
    mine = s.valid[0] & (s.indices[:, 0] == i)
    assert mine.sum() == 4
    assert np.abs(s.q[0, mine, 4]).max() < 1e-12
    T = fk(r, q)
    s1, c1 = math.sin(s.q[0, 0, 0]), math.cos(s.q[0, 0, 0])
    arg = (T[0, 3] * s1 - T[1, 3] * c1 - r.d4) / r.d6
    assert abs(math.acos(min(arg, 1.0))) < 1e-7  # what acos would have given: worse, but finite


def test_solve4bar_with_imposed_q6_recovers_a_wrist_singular_configuration(rng):
    # At q5 = 0 only q4 + q6 is defined by the pose: imposing the original q6 (Algorithm 1's
    # Solve4Bar) must give back the original configuration.
    r = get_robot("ur5e")
    q = _singular(r, rng, "q5", 100)
    c = classify(r, q)
    i, k = c[:, 0], c[:, 2]
    qb, P, reason = ik_branch(r, fk(r, q), i, 1, k, q6=q[:, 5])
    assert np.all(reason == REASON_OK)
    assert angle_diff(qb, q).max() < 1e-9


# Regression (fixed in c864b17): q6 at q5 = 0 exactly used to come from rounding noise and
# left ~5 % of reachable wrist-singular poses ELBOW-unreachable on every branch.
@pytest.mark.parametrize("robot", [get_robot("ur5e"), get_robot("ur10e")], ids=lambda r: r.name)
def test_wrist_singular_poses_built_from_a_configuration_are_reachable(robot, rng):
    q = _singular(robot, rng, "q5", 400)
    s = ik(robot, fk(robot, q))
    c = classify(robot, q)
    mine = np.all((s.indices[None] == c[:, None]) | (c[:, None] == 0), axis=-1)
    assert np.all((s.valid & mine).any(axis=1))


# Regression (fixed in c864b17): near q3 ~ 0 and q5 ~ 0 together the rounding of q6 pushed
# the stretched 2R out of its domain tolerance and reachable poses were flagged ELBOW.
def test_near_double_singular_poses_stay_reachable(rng):
    r = get_robot("ur5e")
    q = _random_q(rng, 2000)
    q[:, 2] = rng.choice([-1.0, 1.0], len(q)) * 2e-6
    q[:, 4] = rng.choice([-1.0, 1.0], len(q)) * 2e-6
    err, prod, mn, reason = _recovery(r, q)
    assert np.all(reason == REASON_OK)


def test_ik_one_is_ik_branch_in_plain_floats(rng):
    """The same closed form on one pose: equal to `ik_branch` to 1e-12 where every
    |Pn| >= near (libm's functions), bit for bit nearer the singular sets (numpy's own
    functions on floats), reachable or not; it declines (None) only on poses `ik_branch` may
    re-solve after the closed form (here: the 2R clamped with q1 uncertain, rows out of or at
    the edge of the elbow's reach)."""
    answered = near = declined = 0
    for name in ("ur5e", "ur10e", "ur3"):
        r = get_robot(name)
        q = rng.uniform(-PI, PI, (150, 6))
        q[:20, 4] = rng.uniform(-0.01, 0.01, 20)  # near the wrist set
        q[20:30, 4] = 0.0
        T = fk(r, q)
        T[30:60, :3, 3] = rng.uniform(-1.6, 1.6, (30, 3))  # many unreachable
        for Tk in T:
            for i, j, k in BRANCHES.tolist():
                one = ik_one(r, Tk, i, j, k)
                qn, Pn, rn = ik_branch(r, Tk, i, j, k)
                if one is None:
                    declined += 1
                    continue
                answered += 1
                assert one[2] == int(rn)
                if np.abs(Pn).min() < 0.05:
                    near += 1
                    assert np.array_equal(one[0], qn) and np.array_equal(one[1], Pn)
                np.testing.assert_allclose(one[0], qn, rtol=0, atol=1e-12)
                np.testing.assert_allclose(one[1], Pn, rtol=0, atol=1e-12)
    assert answered > 3000 and near > 200 and declined < answered / 10


@pytest.mark.parametrize("name", ["ur5e", "ur10e", "ur3", "ur30"])
def test_ik_branch_equals_the_equations_as_printed(name: str, rng):
    """`ik_reference` is eqs. (1)-(12) as the paper prints them (acos forms); the fast IK
    gives the same joints on every branch of poses away from the singular sets (where acos
    near +-1 loses digits), and the reference's joints reproduce the pose."""
    r = get_robot(name)
    n = 0
    for q in rng.uniform(-PI, PI, (60, 6)):
        T = fk(r, q)
        for i, j, k in BRANCHES.tolist():
            qb, Pb, rb = ik_branch(r, T, i, j, k)
            if rb != REASON_OK or np.abs(Pb).min() < 0.05:
                continue
            qr = ik_reference(r, T, i, j, k)
            assert np.all((qr > -PI) & (qr <= PI))
            assert angle_diff(qr, qb).max() < 1e-9
            assert_pose_close(fk(r, qr), T, 1e-9, 1e-9)
            n += 1
    assert n > 200
    far = fk(r, np.zeros(6))
    far[:3, 3] = [5.0, 0.0, 0.0]
    with pytest.raises(ValueError):
        ik_reference(r, far, 1, 1, 1)
