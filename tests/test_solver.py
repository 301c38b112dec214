"""Solver strategies on joint paths whose FK we know: Algorithm 1 must give the smooth joint path
back through one, two and three singular sets; fixed jumps; nearest has no 4-bar step; the
fast path equals the per-pose oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from urik_cli.angles import wrap_to_pi
from urik_cli.kinematics import classify, factors, fk
from urik_cli.robots import get_robot
from urik_cli.solver import SolveOptions, solve, solve_reference, unwrap_joints
from urik_cli.tolerances import epsilon

UR5E = get_robot("ur5e")
FC = 500.0


def _opts(q0, strategy="switch", select="predicted", robot=UR5E, **kw):
    tol = epsilon(robot, FC)
    idx = tuple(int(v) for v in classify(robot, q0[None])[0])
    assert 0 not in idx, "test path must start away from singularities"
    return SolveOptions(tol=tol, strategy=strategy, select=select, start_indices=idx, **kw)


def _crossing_path(cross: str, n: int = 401, offset: float = 0.5, rng=None) -> np.ndarray:
    """A smooth joint path (n, 6) at 500 Hz that crosses the singular sets named in ``cross``
    ("1" q3 = 0, "2" q5 = 0, "3" P3 = 0) transversally, with the crossing ``offset`` of the way
    between samples n//2 and n//2 + 1. Joint speeds stay under 1 rad/s."""
    rng = rng or np.random.default_rng(0)
    t = (np.arange(n) - (n // 2 + offset)) / FC  # zero crossing between samples
    q = np.empty((n, 6))
    base = np.array([0.4, -1.3, 1.2, -1.1, 0.9, 0.3])
    slow = rng.uniform(-0.3, 0.3, 6)
    for h in range(6):
        q[:, h] = base[h] + slow[h] * t
    rate = 0.8  # rad/s through the singular value
    if "1" in cross:
        q[:, 2] = rate * t
    if "2" in cross:
        q[:, 4] = -rate * t
    if "3" in cross:
        # choose q2 so that P3 = 0 at t = 0 and crosses with a non-zero rate
        q[:, 1] = _q2_for_p3_zero(q[n // 2, 2], q[n // 2, 3]) + rate * t
    return q


def _q2_for_p3_zero(q3: float, q4: float) -> float:
    """q2 with a2 c2 + a3 c23 + d5 s234 = 0 (P3 = 0), by bisection on a sign change."""
    r = UR5E
    def f(q2):
        return r.a2 * math.cos(q2) + r.a3 * math.cos(q2 + q3) + r.d5 * math.sin(q2 + q3 + q4)

    grid = np.linspace(-math.pi, math.pi, 721)
    vals = np.array([f(g) for g in grid])
    k = int(np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0])
    lo, hi = grid[k], grid[k + 1]
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if np.sign(f(mid)) == np.sign(f(lo)):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _same_path(qa, qb, tol=1e-6):
    """Same joint path modulo 2 pi. 1e-6 rad: a sample 1e-4 rad from a double or triple
    singularity has joint conditioning ~1e-16 / 1e-8 (FK residuals are checked separately)."""
    return float(np.abs(wrap_to_pi(qa - qb)).max()) <= tol


@pytest.mark.parametrize("cross", ["1", "2", "3", "12", "13", "23", "123"])
@pytest.mark.parametrize("offset", [0.5, 0.1, 0.9])
def test_switch_predicted_gives_the_smooth_joint_path_back(cross, offset):
    q = _crossing_path(cross, offset=offset)
    P = factors(UR5E, q)
    for c in cross:  # the path really crosses the set: factor changes sign
        col = {"1": 0, "2": 1, "3": 2}[c]
        assert np.sign(P[0, col]) != np.sign(P[-1, col])
    T = fk(UR5E, q)
    tr = solve(UR5E, T, _opts(q[0]))
    assert _same_path(tr.q, q), np.abs(wrap_to_pi(tr.q - q)).max(axis=0)
    assert np.abs(fk(UR5E, tr.q) - T).max() <= 1e-9
    # the indices switched exactly on the factors that changed sign
    assert tuple(tr.indices[-1]) == tuple(classify(UR5E, q[-1:])[0])
    assert np.abs(np.diff(tr.q, axis=0)).max() < 1.0 / FC * 1.5


@pytest.mark.parametrize("cross", ["1", "12"])
def test_previous_selection_bounces_where_predicted_does_not(cross):
    """Crossing P1 (q3 = 0) half-way between samples: the reflected candidate is nearer the
    previous joints than the true one, so the paper's literal criterion bounces back (continuous
    but kinked, the posture not switched); the predicted criterion follows the path. (On this
    path the shoulder crossing P3 = 0 does not bounce with either criterion: the i-flipped
    candidate differs in q2..q4 by more than one step.)"""
    q = _crossing_path(cross, offset=0.5)
    T = fk(UR5E, q)
    pred = solve(UR5E, T, _opts(q[0], select="predicted"))
    prev = solve(UR5E, T, _opts(q[0], select="previous"))
    assert _same_path(pred.q, q)
    assert not _same_path(prev.q, q, tol=1e-4)
    assert tuple(prev.indices[-1]) != tuple(classify(UR5E, q[-1:])[0])
    # bounced, not jumped: still continuous
    assert np.abs(np.diff(prev.q, axis=0)).max() < 2.0 / FC


def _wrist_arc(n=1001):
    s = np.linspace(0.0, 1.0, n)
    law = 3 * s**2 - 2 * s**3
    q = np.tile([0.3, -1.2, 1.4, -1.0, 0.0, 0.5], (n, 1))
    q[:, 4] = math.pi / 3 - 2 * math.pi / 3 * law
    return q


def test_wrist_arc_strategies_reproduce_the_papers_section_iii_a():
    q = _wrist_arc()
    assert abs(q[500, 4]) < 1e-15  # one sample exactly on q5 = 0
    T = fk(UR5E, q)
    sw = solve(UR5E, T, _opts(q[0]))
    assert _same_path(sw.q, q, 1e-9)
    assert sw.fourbar.sum() == 1 and sw.fourbar[500]
    assert tuple(sw.indices[0]) == (1, 1, 1) and tuple(sw.indices[-1]) == (1, -1, 1)
    fx = solve(UR5E, T, _opts(q[0], strategy="fixed"))
    step = np.abs(np.diff(fx.q, axis=0)).max(axis=0)
    bound = math.pi / FC
    assert list(step > bound) == [False, True, True, True, False, True]  # q2, q3, q4, q6 jump
    nr = solve(UR5E, T, _opts(q[0], strategy="nearest"))
    jumps = np.abs(np.diff(nr.q, axis=0)) > bound
    rows = np.flatnonzero(jumps.any(axis=1))
    # nearest is continuous except around the exactly singular sample (q6 undefined there)
    assert set(rows.tolist()) <= {499, 500}
    assert len(rows) >= 1


def test_fourbar_step_extrapolates_q6_and_closes_the_linkage():
    q = _wrist_arc()
    q[:, 5] = 0.5 + 0.4 * np.linspace(0, 1, len(q))  # q6 moving linearly: extrapolation exact
    T = fk(UR5E, q)
    for M in (2, 3):
        tr = solve(UR5E, T, _opts(q[0], history=M))
        assert tr.fourbar[500]
        assert abs(tr.q[500, 5] - q[500, 5]) < 1e-9
        assert np.abs(fk(UR5E, tr.q[500]) - T[500]).max() < 1e-9


@pytest.mark.parametrize("strategy", ["switch", "fixed", "nearest"])
@pytest.mark.parametrize("select", ["predicted", "previous"])
@pytest.mark.parametrize("seed", range(4))
def test_fast_path_equals_the_per_pose_oracle(strategy, select, seed):
    rng = np.random.default_rng(seed)
    cross = rng.choice(["1", "2", "3", "12", "23", "123"])
    q = _crossing_path(str(cross), n=301, offset=float(rng.uniform(0.05, 0.95)), rng=rng)
    T = fk(UR5E, q)
    o = _opts(q[0], strategy=strategy, select=select)
    a, b = solve(UR5E, T, o), solve_reference(UR5E, T, o)
    assert np.array_equal(a.indices, b.indices)
    assert np.array_equal(a.fourbar, b.fourbar)
    assert np.array_equal(a.reason, b.reason)
    assert np.abs(a.q - b.q).max() <= 1e-12


def test_fast_path_equals_oracle_on_the_wrist_arc_with_exact_singularity():
    q = _wrist_arc()
    T = fk(UR5E, q)
    for strategy in ("switch", "nearest", "fixed"):
        o = _opts(q[0], strategy=strategy)
        a, b = solve(UR5E, T, o), solve_reference(UR5E, T, o)
        assert np.array_equal(a.indices, b.indices) and np.abs(a.q - b.q).max() <= 1e-12


def test_results_are_identical_run_to_run():
    q = _crossing_path("123", offset=0.3)
    T = fk(UR5E, q)
    a = solve(UR5E, T, _opts(q[0]))
    b = solve(UR5E, T, _opts(q[0]))
    assert a.q.tobytes() == b.q.tobytes() and a.indices.tobytes() == b.indices.tobytes()


def test_unwrap_is_continuous_across_pi_and_exact():
    t = np.linspace(0, 4 * math.pi, 2001)
    qtrue = np.tile([0.0, -1.0, 1.0, -1.0, 1.0, 0.0], (len(t), 1))
    qtrue[:, 5] = t - 2 * math.pi  # winds through ±pi twice, stays within ±2pi
    q = unwrap_joints(wrap_to_pi(qtrue), UR5E)
    assert np.abs(np.diff(q, axis=0)).max() < 0.01
    assert np.all(q >= UR5E.lower) and np.all(q <= UR5E.upper)
    np.testing.assert_allclose(wrap_to_pi(q - qtrue), 0, atol=1e-12)


def test_unwrap_keeps_output_within_two_pi_turns_of_start_q():
    qtrue = np.tile([0.1, -1.0, 1.0, -1.0, 1.0, 0.2], (5, 1))
    start = qtrue[0] + np.array([2 * math.pi, 0, 0, -2 * math.pi, 0, 2 * math.pi])
    q = unwrap_joints(wrap_to_pi(qtrue), UR5E, start_q=start)
    np.testing.assert_allclose(q[0], start, atol=1e-12)


def test_start_without_indices_is_the_branch_nearest_home_and_is_said():
    q = _crossing_path("2")
    T = fk(UR5E, q)
    tol = epsilon(UR5E, FC)
    tr = solve(UR5E, T, SolveOptions(tol=tol))
    assert "home" in tr.start_note
    from urik_cli.kinematics import ik

    s = ik(UR5E, T[0])
    home = np.array([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0])
    d = np.linalg.norm(wrap_to_pi(s.q[0] - home), axis=1)
    d[~s.valid[0]] = np.inf
    assert tuple(tr.start_indices) == tuple(int(v) for v in s.indices[int(np.argmin(d))])


def test_start_q_selects_the_measured_branch():
    q = _crossing_path("2")
    T = fk(UR5E, q)
    tol = epsilon(UR5E, FC)
    tr = solve(UR5E, T, SolveOptions(tol=tol, start_q=tuple(q[0])))
    assert tuple(tr.start_indices) == tuple(int(v) for v in classify(UR5E, q[:1])[0])
    assert _same_path(tr.q, q)


def test_unreachable_poses_are_clamped_flagged_and_finite():
    q = _crossing_path("2")
    T = fk(UR5E, q)
    T[100:110, :3, 3] *= 3.0  # far out of reach
    tr = solve(UR5E, T, _opts(q[0]))
    assert np.all(tr.reason[100:110] != 0)
    assert np.all(tr.reason[:100] == 0) and np.all(tr.reason[110:] == 0)
    assert np.isfinite(tr.q).all() and np.isfinite(tr.P).all()


@pytest.mark.parametrize("select", ["predicted", "previous"])
def test_window_pick_is_the_wrapped_nearest_reachable_row(rng, select):
    """The float loop of `_Walker.pick` against its numpy statement: argmin over ``rows`` of
    |wrap(q8[row] - ref)| (reachable rows only, when any), first of equal distances."""
    from urik_cli.solver import _Walker

    r = get_robot("ur5e")
    hist = rng.uniform(-math.pi, math.pi, (3, 6))
    w = _Walker(r, SolveOptions(tol=epsilon(r, 500.0), select=select), hist)
    prev, prev2 = hist[1], hist[0]
    ref = prev + wrap_to_pi(prev - prev2) if select == "predicted" else prev
    for _ in range(300):
        q8 = ref + rng.normal(0.0, 2.0, (8, 6))
        q8[rng.integers(8)] = q8[rng.integers(8)]  # exact ties happen (coincident branches)
        r8 = np.where(rng.random(8) < 0.3, 3, 0).astype(np.int8)
        rows = sorted(rng.choice(8, rng.integers(2, 9), replace=False).tolist())
        d = np.linalg.norm(wrap_to_pi(q8[rows] - ref), axis=1)
        reach = r8[rows] == 0
        if reach.any():
            d = np.where(reach, d, np.inf)
        assert w.pick(2, rows, q8, r8) == rows[int(np.argmin(d))]
        assert w.pick(2, rows, q8, r8.tolist()) == rows[int(np.argmin(d))]
    assert w.pick(0, [3, 5], q8, np.array([3, 0, 0, 3, 0, 0, 0, 0])) == 5  # no history


@pytest.mark.parametrize("select", ["predicted", "previous"])
def test_walker_reference_in_floats_is_the_array_rule(select):
    """`_Walker.reference_floats` (the candidates' reference, Alg. 1 lines 18-24) equals the
    array rule q[n-1] (+ wrap_to_pi(q[n-1] - q[n-2]) when predicted) bit for bit, on random
    rows and on rows whose difference sits at the +-pi wrap, at tiny angles and at zero."""
    from urik_cli.solver import _Walker

    robot = get_robot("ur5e")
    rng = np.random.default_rng(5)
    q = rng.uniform(-math.pi, math.pi, (400, 6))
    q[1::4] = q[0::4] + rng.choice([-1.0, 1.0], (100, 6)) * (math.pi - rng.uniform(0, 1e-12,
                                                                                  (100, 6)))
    q[2::4] = rng.normal(size=(100, 6)) * 1e-300
    q[3::8] = 0.0
    walker = _Walker(robot, SolveOptions(tol=epsilon(robot, 500.0), select=select), q)
    assert walker.reference_floats(0) is None and walker.reference(0) is None
    bits = lambda x: np.asarray(x, dtype=float).view(np.int64)  # noqa: E731
    for n in range(1, 400):
        want = q[n - 1] + wrap_to_pi(q[n - 1] - q[n - 2]) if select == "predicted" and n >= 2 \
            else q[n - 1]
        assert np.array_equal(bits(walker.reference_floats(n)), bits(want))
        assert np.array_equal(bits(walker.reference(n)), bits(want))
