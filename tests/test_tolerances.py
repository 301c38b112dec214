"""Switching tolerances of eq. (17): the paper's numbers, true gradient maxima, per-joint
speeds, option errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from urik_cli.errors import OptionError
from urik_cli.kinematics import factors
from urik_cli.robots import BUILTIN, get_robot
from urik_cli.tolerances import EPS_WRIST_DEFAULT, epsilon, factor_gradient_bounds

ROBOTS = list(BUILTIN.values())


def _sig4(x: float) -> str:
    return f"{x:.3e}"


def test_paper_values_for_ur5e():
    # Sec. IV: f_c = 500 Hz, qdot_max = pi rad/s -> eps1 = eps2 = 6.283e-3, eps3 = 2.230e-2.
    t = epsilon(get_robot("ur5e"), 500, qdot_max=math.pi)
    assert [_sig4(e) for e in t.eps] == ["6.283e-03", "6.283e-03", "2.230e-02"]
    assert t.eps_wrist == EPS_WRIST_DEFAULT == 1e-9
    # the robot's own limits are pi rad/s as well: same numbers without the override
    assert epsilon(get_robot("ur5e"), 500).eps == pytest.approx(t.eps, rel=1e-15)


def _numeric_gradients(robot, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """|dPn/dq_h| by central differences, shape (N, 3, 6)."""
    G = np.empty(q.shape[:1] + (3, 6))
    for t in range(6):
        e = np.zeros(6)
        e[t] = h
        G[:, :, t] = (factors(robot, q + e) - factors(robot, q - e)) / (2 * h)
    return np.abs(G)


@pytest.mark.parametrize("robot", ROBOTS, ids=lambda r: r.name)
def test_gradient_bounds_are_true_maxima(robot, rng):
    bound = factor_gradient_bounds(robot)
    assert bound.shape == (3, 6)
    q = rng.uniform(-math.pi, math.pi, (200_000, 6))
    G = _numeric_gradients(robot, q)
    seen = G.max(axis=0)
    # never exceeded (up to the finite-difference error ~1e-9) ...
    assert np.all(seen <= bound + 1e-8)
    # ... and approached within 1 % wherever the bound is not 0
    nz = bound > 0
    assert np.all(seen[nz] >= 0.99 * bound[nz]), seen[nz] / bound[nz]
    assert np.all(seen[~nz] < 1e-8)


def test_bounds_are_attained_at_the_aligned_phases():
    # dP3/dq2 = -(a2 s2 + a3 s23 - d5 c234)/|a2|: with a2, a3 < 0 the three terms align at
    # q2 = -pi/2, q3 = 0, q4 = -pi/2 (s2 = s23 = -1, c234 = -1): |a2| + |a3| + d5.
    r = get_robot("ur5e")
    q = np.array([[0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0]])
    g = _numeric_gradients(r, q)[0]
    assert g[2, 1] == pytest.approx(factor_gradient_bounds(r)[2, 1], rel=1e-8)


def test_per_joint_speed_limits_enter_joint_by_joint():
    # UR10e: 120, 120, 180, 180, 180, 180 deg/s (UR-FACTS.md)
    r = get_robot("ur10e")
    a2, a3, d5 = 0.6127, 0.57155, 0.11985
    w = np.radians([120, 120, 180, 180, 180, 180])
    fc = 500.0
    t = epsilon(r, fc)
    eps3 = ((a2 + a3 + d5) * w[1] + (a3 + d5) * w[2] + d5 * w[3]) / a2 / fc
    assert t.eps[0] == pytest.approx(w[2] / fc, rel=1e-14)
    assert t.eps[1] == pytest.approx(w[4] / fc, rel=1e-14)
    assert t.eps[2] == pytest.approx(eps3, rel=1e-14)
    # differs from using either the slowest or the fastest joint for all
    slow = epsilon(r, fc, qdot_max=math.radians(120)).eps[2]
    fast = epsilon(r, fc, qdot_max=math.radians(180)).eps[2]
    assert slow < t.eps[2] < fast
    assert "own limit" in t.source
    np.testing.assert_allclose(t.qdot_max, w)


def test_eps_scales_inversely_with_fc():
    r = get_robot("ur5e")
    a, b = epsilon(r, 500).eps, epsilon(r, 125).eps
    np.testing.assert_allclose(np.array(b) / np.array(a), 4.0, rtol=1e-14)


@pytest.mark.parametrize("fc", [0, -5, math.nan, math.inf])
def test_bad_fc_raises_option_error(fc):
    with pytest.raises(OptionError, match="fc"):
        epsilon(get_robot("ur5e"), fc)


@pytest.mark.parametrize("qd", [0.0, -1.0, math.nan, [1, 1, 1, 1, 1, 0]])
def test_bad_qdot_max_raises_option_error(qd):
    with pytest.raises(OptionError):
        epsilon(get_robot("ur5e"), 500, qdot_max=qd)


def test_overrides():
    r = get_robot("ur5e")
    t = epsilon(r, 500, eps=[1e-3, 2e-3, 3e-3], eps_wrist=1e-10)
    assert t.eps == (1e-3, 2e-3, 3e-3) and t.eps_wrist == 1e-10
    assert t.as_dict()["eps"] == [1e-3, 2e-3, 3e-3]
    for bad in ([1e-3, 2e-3], [1e-3, -1.0, 1e-3], [math.nan, 0, 0]):
        with pytest.raises(OptionError):
            epsilon(r, 500, eps=bad)
    with pytest.raises(OptionError):
        epsilon(r, 500, eps_wrist=-1.0)
