"""Cartesian segment generation: time laws, straight lines, arcs, ZYZ reorientations and holds,
sampled at the control rate (the paths of Sec. III-A and Sec. IV of the paper).

Every generator takes the path parameter ``s`` (M,) from `law_samples` and returns poses
(M, 4, 4) in the base frame [m]; the start pose of the segment is *not* included unless the
caller asked `law_samples` for it (``include_start=True``).
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .angles import nearest_turn
from .rotations import rotvec_to_matrix, zyz_to_matrix

__all__ = [
    "LAWS",
    "time_law",
    "time_law_rate",
    "steps",
    "law_samples",
    "poses",
    "line_poses",
    "arc_poses",
    "reorient_poses",
    "hold_poses",
    "approach_zyz",
    "matrix_to_zyz",
]

F = NDArray[np.float64]

#: Time laws s(tau), tau = t/D in [0, 1]: "cubic" 3tau^2 - 2tau^3 (zero end velocities, the
#: paper's "third-degree polynomial"), "quintic" 10tau^3 - 15tau^4 + 6tau^5 (zero end velocities
#: and accelerations), "linear" tau (constant speed).
LAWS: Final = ("cubic", "quintic", "linear")


def _check_law(law: str) -> None:
    if law not in LAWS:
        raise ValueError(f"unknown time law {law!r}: use one of {', '.join(LAWS)}")


def time_law(law: str, tau: ArrayLike) -> F:
    """Normalised position s(tau) in [0, 1] of a time law (see `LAWS`); tau (...,) in [0, 1]."""
    _check_law(law)
    x = np.asarray(tau, dtype=float)
    if law == "cubic":
        return x * x * (3.0 - 2.0 * x)
    if law == "quintic":
        return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
    return x.copy()


def time_law_rate(law: str, tau: ArrayLike) -> F:
    """ds/dtau of `time_law` (multiply by 1/D for ds/dt [1/s])."""
    _check_law(law)
    x = np.asarray(tau, dtype=float)
    if law == "cubic":
        return 6.0 * x * (1.0 - x)
    if law == "quintic":
        return 30.0 * x * x * (1.0 - x) ** 2
    return np.ones_like(x)


def steps(duration: float, fc: float) -> int:
    """Number of control periods of a segment: round(D * fc) (D [s], fc [Hz])."""
    return int(round(duration * fc))


def law_samples(law: str, n: int, include_start: bool = False) -> F:
    """s at tau = k/n for k = 1..n (or 0..n with ``include_start``); shape (n,) or (n + 1,).

    The last value is exactly 1 and, for an even n, the middle one exactly 0.5 (cubic/quintic
    are symmetric), so a symmetric path lands a sample exactly on its midpoint."""
    if n < 1:
        raise ValueError("a segment needs at least one step")
    k = np.arange(0 if include_start else 1, n + 1, dtype=float)
    s = time_law(law, k / n)
    s[-1] = 1.0
    return s


def poses(R: ArrayLike, p: ArrayLike) -> F:
    """Homogeneous transforms (M, 4, 4) from rotations (M, 3, 3) and positions (M, 3)."""
    R = np.asarray(R, dtype=float)
    p = np.asarray(p, dtype=float)
    M = max(R.shape[0] if R.ndim == 3 else 1, p.shape[0] if p.ndim == 2 else 1)
    T = np.zeros((M, 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = p
    T[:, 3, 3] = 1.0
    return T


def line_poses(p0: ArrayLike, p1: ArrayLike, R: ArrayLike, s: ArrayLike) -> F:
    """Straight line p(s) = p0 + s (p1 - p0) at constant orientation R (3, 3); s (M,)."""
    p0 = np.asarray(p0, dtype=float)
    d = np.asarray(p1, dtype=float) - p0
    s = np.asarray(s, dtype=float)
    return poses(np.broadcast_to(np.asarray(R, dtype=float), (s.size, 3, 3)),
                 p0 + s[:, None] * d)


def arc_poses(p0: ArrayLike, R0: ArrayLike, centre: ArrayLike, axis: ArrayLike, angle: float,
              s: ArrayLike, follow: bool) -> F:
    """Arc: p0 rotated by ``angle * s`` [rad] about the line through ``centre`` along ``axis``
    (right-hand rule; axis normalised here, must be non-zero). With ``follow`` the orientation
    turns with the point, R(s) = Rot(axis, angle s) R0 (the wrist arc of Sec. III-A, Fig. 7:
    turning q5 alone turns frame 6 about z4 through O5); otherwise R0 is kept."""
    a = np.asarray(axis, dtype=float)
    na = float(np.linalg.norm(a))
    if not na > 0.0:
        raise ValueError("arc axis must be a non-zero vector")
    s = np.asarray(s, dtype=float)
    Rs = rotvec_to_matrix((angle * s)[:, None] * (a / na))
    c = np.asarray(centre, dtype=float)
    p = c + Rs @ (np.asarray(p0, dtype=float) - c)
    R0 = np.asarray(R0, dtype=float)
    return poses(Rs @ R0 if follow else np.broadcast_to(R0, (s.size, 3, 3)), p)


def reorient_poses(p: ArrayLike, zyz0: ArrayLike, zyz1: ArrayLike, s: ArrayLike) -> F:
    """Reorientation at fixed position p (3,): the ZYZ Euler angles [phi, theta, psi] go from
    ``zyz0`` to ``zyz1`` along s (M,), R(s) = Rz(phi) Ry(theta) Rz(psi) (Sec. IV-B). The angles
    are interpolated as given (no wrapping): two triples of the same rotation give different
    motions."""
    e0 = np.asarray(zyz0, dtype=float)
    e1 = np.asarray(zyz1, dtype=float)
    s = np.asarray(s, dtype=float)
    R = zyz_to_matrix(e0 + s[:, None] * (e1 - e0))
    return poses(R, np.broadcast_to(np.asarray(p, dtype=float), (s.size, 3)))


def hold_poses(T: ArrayLike, n: int) -> F:
    """The pose T (4, 4) repeated n times, shape (n, 4, 4)."""
    return np.repeat(np.asarray(T, dtype=float)[None], n, axis=0)


def approach_zyz(direction: ArrayLike, roll: float = 0.0, reverse: bool = False) -> F:
    """ZYZ angles (3,) putting z6 along the unit ``direction`` (reversed with ``reverse``):
    phi = atan2(dy, dx), theta = acos(dz), psi = roll (Sec. IV-B, footnote 5). For a vertical
    direction phi = 0."""
    d = np.asarray(direction, dtype=float)
    n = float(np.linalg.norm(d))
    if not n > 0.0:
        raise ValueError("approach direction undefined: the segment does not move")
    d = (-d if reverse else d) / n
    phi = math.atan2(d[1], d[0]) if math.hypot(d[0], d[1]) > 1e-15 else 0.0
    theta = math.acos(min(1.0, max(-1.0, float(d[2]))))
    return np.array([phi, theta, float(roll)])




def matrix_to_zyz(R: ArrayLike, near: ArrayLike | None = None) -> F:
    """ZYZ angles (3,) of R (3, 3), R = Rz(phi) Ry(theta) Rz(psi).

    Without ``near``: theta in [0, pi], phi, psi in (-pi, pi]. With ``near`` (3,): of the two
    solution families, (phi, theta, psi) and (phi + pi, -theta, psi + pi), each angle shifted by
    2 pi multiples, the triple closest (least squares) to ``near``; at theta = 0 or pi only
    phi +- psi is defined and it is split to stay closest to ``near``."""
    R = np.asarray(R, dtype=float)
    st = math.hypot(R[0, 2], R[1, 2])
    theta = math.atan2(st, R[2, 2])
    ref = np.zeros(3) if near is None else np.asarray(near, dtype=float)
    if st > 1e-12:
        phi = math.atan2(R[1, 2], R[0, 2])
        psi = math.atan2(R[2, 1], -R[2, 0])
        if near is None:
            return np.array([phi, theta, psi])
        cands = [(phi, theta, psi), (phi + math.pi, -theta, psi + math.pi)]
        best = None
        for c in cands:
            e = np.array([nearest_turn(float(c[h]), float(ref[h])) for h in range(3)])
            cost = float(np.sum((e - ref) ** 2))
            if best is None or cost < best[0]:
                best = (cost, e)
        assert best is not None
        return best[1]
    if R[2, 2] > 0:  # theta = 0: R = Rz(phi + psi)
        sigma = math.atan2(R[1, 0], R[0, 0])
        sigma = nearest_turn(sigma, ref[0] + ref[2])
        half = 0.5 * (sigma - ref[0] - ref[2])
        return np.array([ref[0] + half, nearest_turn(0.0, ref[1]), ref[2] + half])
    # theta = pi: R = Rz(phi - psi) diag(-1, 1, -1)
    delta = math.atan2(-R[1, 0], -R[0, 0])
    delta = nearest_turn(delta, ref[0] - ref[2])
    half = 0.5 * (delta - ref[0] + ref[2])
    th = math.pi if ref[1] >= 0 else -math.pi
    return np.array([ref[0] + half, nearest_turn(th, ref[1]), ref[2] - half])
