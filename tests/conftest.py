"""Shared test helpers: pose comparison (rotation matrices, never rotation vectors), angle
differences modulo 2*pi, the location of the optional /work/shared folder, hypothesis settings."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

# Deterministic property tests (same examples on every run) without per-example deadlines:
# the suite runs on 2 cores next to other jobs, so timing is not a property under test.
settings.register_profile(
    "urik",
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("urik")

#: Every built-in robot the brief names (tests/test_robots.py checks BUILTIN holds exactly these).
ROBOT_NAMES = (
    "ur3", "ur5", "ur10", "ur3e", "ur5e", "ur7e", "ur10e", "ur12e", "ur16e",
    "ur15", "ur18", "ur20", "ur30",
)

#: ``shared`` beside the repository root (the paper, UR-FACTS.md); tests using it skip without it.
SHARED = Path(__file__).resolve().parents[2] / "shared"


@pytest.fixture
def shared_dir() -> Path:
    """The shared reference folder, or a clean skip when it is absent."""
    if not SHARED.is_dir():
        pytest.skip(f"reference folder {SHARED} not present")
    return SHARED


@pytest.fixture
def rng() -> np.random.Generator:
    """A fixed-seed generator: every test run draws the same samples."""
    return np.random.default_rng(20260101)


def angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| modulo 2*pi, in [0, pi] [rad], elementwise (broadcasting)."""
    d = np.mod(np.asarray(a, dtype=float) - np.asarray(b, dtype=float) + math.pi, 2 * math.pi)
    return np.abs(d - math.pi)


def pose_error(Ta: np.ndarray, Tb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position error [m], rotation error) of poses (..., 4, 4): the Euclidean distance of the
    origins and max |Ra - Rb| over the 9 matrix entries (about the angle for small errors)."""
    Ta, Tb = np.asarray(Ta, dtype=float), np.asarray(Tb, dtype=float)
    dp = np.linalg.norm(Ta[..., :3, 3] - Tb[..., :3, 3], axis=-1)
    dr = np.max(np.abs(Ta[..., :3, :3] - Tb[..., :3, :3]), axis=(-1, -2))
    return dp, dr


def assert_pose_close(Ta: np.ndarray, Tb: np.ndarray, pos: float = 1e-9,
                      rot: float = 1e-9) -> None:
    """Assert poses (..., 4, 4) agree: origins within ``pos`` [m], rotation matrices entrywise
    within ``rot``, bottom rows exactly [0, 0, 0, 1]. Reports the worst offender."""
    Ta, Tb = np.broadcast_arrays(np.asarray(Ta, dtype=float), np.asarray(Tb, dtype=float))
    assert np.all(np.isfinite(Ta)) and np.all(np.isfinite(Tb)), "non-finite pose"
    dp, dr = pose_error(Ta, Tb)
    if dp.size:
        w = np.unravel_index(np.argmax(dp), dp.shape)
        assert dp[w] <= pos, f"position error {dp[w]:.3e} m > {pos:g} at index {w}"
        w = np.unravel_index(np.argmax(dr), dr.shape)
        assert dr[w] <= rot, f"rotation error {dr[w]:.3e} > {rot:g} at index {w}"
    np.testing.assert_array_equal(Ta[..., 3, :], np.broadcast_to([0.0, 0.0, 0.0, 1.0],
                                                                   Ta[..., 3, :].shape))


def dh_reference(a: float, d: float, alpha: float, q: float) -> np.ndarray:
    """Distal DH link transform as the literal product Rz(q) Tz(d) Tx(a) Rx(alpha), (4, 4): an
    implementation independent of urik's closed-form entries."""
    def rz(t: float) -> np.ndarray:
        c, s = math.cos(t), math.sin(t)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def rx(t: float) -> np.ndarray:
        c, s = math.cos(t), math.sin(t)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])

    tz = np.eye(4)
    tz[2, 3] = d
    tx = np.eye(4)
    tx[0, 3] = a
    return rz(q) @ tz @ tx @ rx(alpha)


def reference_frames(robot, q: np.ndarray) -> list[np.ndarray]:
    """T_{0,t} for t = 0..6 (7 matrices (4, 4)) of one joint vector (6,) with `dh_reference`,
    using the Table I pattern alpha = [pi/2, 0, 0, pi/2, -pi/2, 0] written out here."""
    a = (0.0, robot.a2, robot.a3, 0.0, 0.0, 0.0)
    d = (robot.d1, 0.0, 0.0, robot.d4, robot.d5, robot.d6)
    alpha = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
    out = [np.eye(4)]
    for t in range(6):
        out.append(out[-1] @ dh_reference(a[t], d[t], alpha[t], float(q[t])))
    return out


def sigma_min(robot, q: np.ndarray) -> float:
    """Smallest singular value of the geometric Jacobian (base frame, [v; w]) at one joint
    vector, from `reference_frames`: how well a pose pins the joints down (|dq| <= |dx| /
    sigma_min)."""
    F = reference_frames(robot, q)
    o6 = F[6][:3, 3]
    J = np.zeros((6, 6))
    for i in range(6):
        z, o = F[i][:3, 2], F[i][:3, 3]
        J[:3, i] = np.cross(z, o6 - o)
        J[3:, i] = z
    return float(np.linalg.svd(J, compute_uv=False)[-1])
