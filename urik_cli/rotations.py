"""Rotation conversions in numpy, vectorised over (..., 3, 3): rotation vector (UR's pose form),
quaternion (x, y, z, w), UR RPY (extrinsic X-Y-Z), ZYZ Euler angles.

Hand-written because scipy.spatial.transform takes ~0.3 s to import; tests check every function
against scipy.spatial.transform.Rotation."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "rotvec_to_matrix",
    "matrix_to_rotvec",
    "quat_to_matrix",
    "matrix_to_quat",
    "rpy_to_matrix",
    "matrix_to_rpy",
    "zyz_to_matrix",
    "rot_x",
    "rot_y",
    "rot_z",
    "orthonormality_error",
    "orthonormalize",
    "rotation_angle",
]

F = NDArray[np.float64]


def _axis(a: ArrayLike, which: int) -> F:
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    o, p, r = [(1, 2, 0), (2, 0, 1), (0, 1, 2)][which]
    R[..., r, r] = 1.0
    R[..., o, o] = c
    R[..., p, p] = c
    R[..., o, p] = -s
    R[..., p, o] = s
    return R


def rot_x(a: ArrayLike) -> F:
    return _axis(a, 0)


def rot_y(a: ArrayLike) -> F:
    return _axis(a, 1)


def rot_z(a: ArrayLike) -> F:
    return _axis(a, 2)


def rotvec_to_matrix(v: ArrayLike) -> F:
    """Rodrigues: rotation vector (..., 3) (axis * angle [rad]) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    th2 = np.sum(v * v, axis=-1)
    th = np.sqrt(th2)
    small = th2 < 1e-12
    safe = np.where(small, 1.0, th)
    # sin(th)/th and (1-cos th)/th^2 with Taylor series near 0
    A = np.where(small, 1.0 - th2 / 6.0, np.sin(th) / safe)
    Bc = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / (safe * safe))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    R = np.empty(v.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1.0 - Bc * (y * y + z * z)
    R[..., 1, 1] = 1.0 - Bc * (x * x + z * z)
    R[..., 2, 2] = 1.0 - Bc * (x * x + y * y)
    R[..., 0, 1] = Bc * x * y - A * z
    R[..., 1, 0] = Bc * x * y + A * z
    R[..., 0, 2] = Bc * x * z + A * y
    R[..., 2, 0] = Bc * x * z - A * y
    R[..., 1, 2] = Bc * y * z - A * x
    R[..., 2, 1] = Bc * y * z + A * x
    return R


def quat_to_matrix(qv: ArrayLike) -> F:
    """Unit quaternion (..., 4) as (x, y, z, w) -> (..., 3, 3). Normalises; the caller rejects a
    zero norm."""
    q = np.asarray(qv, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat(R: ArrayLike) -> F:
    """(..., 3, 3) -> unit quaternion (..., 4) (x, y, z, w) with w >= 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack([tr, m00, m11, m22], axis=-1)
    best = np.argmax(cand, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    # w largest
    t = np.sqrt(np.maximum(1.0 + cand[..., [0]], 1e-300))[..., 0]
    qw = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                   R[..., 1, 0] - R[..., 0, 1], t * t], axis=-1) / (2 * t)[..., None]
    # x largest
    t = np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 1e-300))
    qx = np.stack([t * t, R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0],
                   R[..., 2, 1] - R[..., 1, 2]], axis=-1) / (2 * t)[..., None]
    t = np.sqrt(np.maximum(1.0 - m00 + m11 - m22, 1e-300))
    qy = np.stack([R[..., 0, 1] + R[..., 1, 0], t * t, R[..., 1, 2] + R[..., 2, 1],
                   R[..., 0, 2] - R[..., 2, 0]], axis=-1) / (2 * t)[..., None]
    t = np.sqrt(np.maximum(1.0 - m00 - m11 + m22, 1e-300))
    qz = np.stack([R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1], t * t,
                   R[..., 1, 0] - R[..., 0, 1]], axis=-1) / (2 * t)[..., None]
    q = np.where((best == 0)[..., None], qw,
                 np.where((best == 1)[..., None], qx,
                          np.where((best == 2)[..., None], qy, qz)))
    q = q * np.where(q[..., 3:4] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def matrix_to_rotvec(R: ArrayLike) -> F:
    """(..., 3, 3) -> rotation vector (..., 3), angle in [0, pi] (via the quaternion, stable at
    0 and pi)."""
    q = matrix_to_quat(R)
    xyz = q[..., :3]
    s = np.linalg.norm(xyz, axis=-1)
    ang = 2.0 * np.arctan2(s, q[..., 3])
    small = s < 1e-12
    scale = np.where(small, 2.0 / np.maximum(q[..., 3], 1e-300), ang / np.where(small, 1.0, s))
    return xyz * scale[..., None]


def rpy_to_matrix(rpy: ArrayLike) -> F:
    """UR RPY (..., 3) [roll, pitch, yaw], extrinsic X-Y-Z: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    a = np.asarray(rpy, dtype=float)
    return rot_z(a[..., 2]) @ rot_y(a[..., 1]) @ rot_x(a[..., 0])


def matrix_to_rpy(R: ArrayLike) -> F:
    """Inverse of `rpy_to_matrix` (pitch in [-pi/2, pi/2]). At gimbal lock (pitch = ±pi/2)
    only roll ∓ yaw is defined: roll = 0 and yaw = atan2(-R01, R11)."""
    R = np.asarray(R, dtype=float)
    cp = np.hypot(R[..., 0, 0], R[..., 1, 0])
    pitch = np.arctan2(-R[..., 2, 0], cp)
    lock = cp < 1e-12
    roll = np.where(lock, 0.0, np.arctan2(R[..., 2, 1], R[..., 2, 2]))
    yaw = np.where(lock, np.arctan2(-R[..., 0, 1], R[..., 1, 1]),
                   np.arctan2(R[..., 1, 0], R[..., 0, 0]))
    return np.stack([roll, pitch, yaw], axis=-1)


def zyz_to_matrix(e: ArrayLike) -> F:
    """ZYZ Euler angles (..., 3) [phi, theta, psi], intrinsic: R = Rz(phi) Ry(theta) Rz(psi)
    (the convention of the paper's Pick&Place task)."""
    a = np.asarray(e, dtype=float)
    return rot_z(a[..., 0]) @ rot_y(a[..., 1]) @ rot_z(a[..., 2])


def orthonormality_error(R: ArrayLike) -> F:
    """max |R^T R - I| and det sign defect, per matrix (...,)."""
    R = np.asarray(R, dtype=float)
    E = np.swapaxes(R, -1, -2) @ R - np.eye(3)
    err = np.max(np.abs(E), axis=(-1, -2))
    det = np.linalg.det(R)
    return np.where(det > 0, err, np.inf)


def orthonormalize(R: ArrayLike) -> F:
    """Nearest rotation matrix (polar decomposition by SVD)."""
    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=float))
    return U @ Vt


def rotation_angle(Ra: ArrayLike, Rb: ArrayLike) -> F:
    """Angle [rad] of Ra^T Rb, (...,): the orientation distance used for every residual.

    Chordal form, accurate at the small angles residuals live at: for rotations
    |Ra - Rb|_F^2 = 8 sin^2(theta/2), so theta = 2 atan2(|Ra - Rb|, sqrt(8 - |Ra - Rb|^2))."""
    D = np.asarray(Ra, dtype=float) - np.asarray(Rb, dtype=float)
    s2 = np.sum(D * D, axis=(-1, -2))  # = 8 sin^2(theta/2)
    return 2.0 * np.arctan2(np.sqrt(s2), np.sqrt(np.maximum(8.0 - s2, 0.0)))
