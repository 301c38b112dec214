"""Rotation conversions in numpy, vectorised over (..., 3, 3): rotation vector (UR's pose form),
quaternion (x, y, z, w), UR RPY (extrinsic X-Y-Z), ZYZ Euler angles.

Hand-written because scipy.spatial.transform takes ~0.3 s to import; tests check every function
against scipy.spatial.transform.Rotation."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "rotvec_to_matrix",
    "rotvec_to_rows",
    "matrix_to_rotvec",
    "quat_to_matrix",
    "matrix_to_quat",
    "quat_entries_to_matrix_entries",
    "matrix_entries_to_quat_entries",
    "rpy_to_matrix",
    "matrix_to_rpy",
    "zyz_to_matrix",
    "rot_x",
    "rot_y",
    "rot_z",
    "orthonormality_error",
    "orthonormalize",
    "rotation_angle",
    "chordal_angle",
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


def _rodrigues(x, y, z, xp=np) -> tuple:
    """Rodrigues' formula on the components of rotation vectors (axis * angle [rad]): the nine
    entries of R, row-major, each in the components' shape (arrays, or floats with ``xp`` =
    `_FLOATS`)."""
    th2 = x * x + y * y + z * z
    th = xp.sqrt(th2)
    small = th2 < 1e-12
    safe = xp.where(small, 1.0, th)
    # sin(th)/th and (1-cos th)/th^2 with Taylor series near 0
    A = xp.where(small, 1.0 - th2 / 6.0, xp.sin(th) / safe)
    Bc = xp.where(small, 0.5 - th2 / 24.0, (1.0 - xp.cos(th)) / (safe * safe))
    return (1.0 - Bc * (y * y + z * z), Bc * x * y - A * z, Bc * x * z + A * y,
            Bc * x * y + A * z, 1.0 - Bc * (x * x + z * z), Bc * y * z - A * x,
            Bc * x * z - A * y, Bc * y * z + A * x, 1.0 - Bc * (x * x + y * y))


class _Floats:
    """The numpy functions `_rodrigues` calls, on plain floats: numpy's own sin and cos (so
    that one pose's entries are the batch's bit for bit), sqrt (correctly rounded in both)."""

    sqrt = staticmethod(math.sqrt)

    @staticmethod
    def sin(x: float) -> float:
        return float(np.sin(x))

    @staticmethod
    def cos(x: float) -> float:
        return float(np.cos(x))

    @staticmethod
    def where(c, a, b):
        return a if c else b


_FLOATS = _Floats()


def rotvec_to_matrix(v: ArrayLike) -> F:
    """Rodrigues: rotation vector (..., 3) (axis * angle [rad]) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    E = _rodrigues(v[..., 0], v[..., 1], v[..., 2])
    R = np.empty(v.shape[:-1] + (3, 3))
    for n, e in enumerate(E):
        R[..., n // 3, n % 3] = e
    return R


def rotvec_to_rows(x: float, y: float, z: float) -> list[list[float]]:
    """`rotvec_to_matrix` of one rotation vector in plain floats, as three rows, bit-equal to
    it (the same `_rodrigues`; the online stream's per-pose form)."""
    E = _rodrigues(x, y, z, _FLOATS)
    return [list(E[0:3]), list(E[3:6]), list(E[6:9])]


def quat_to_matrix(qv: ArrayLike) -> F:
    """Unit quaternion (..., 4) as (x, y, z, w) -> (..., 3, 3). Normalises; the caller rejects a
    zero norm."""
    q = np.asarray(qv, dtype=float)
    E = quat_entries_to_matrix_entries(np.moveaxis(q, -1, 0))
    return np.moveaxis(E, (0, 1), (-2, -1))


def quat_entries_to_matrix_entries(q: F) -> F:
    """`quat_to_matrix` on entries: (4, ...) quaternion (x, y, z, w) -> (3, 3, ...) rotation,
    each entry one contiguous array over the leading poses (fast numpy inner loops)."""
    n = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    x, y, z, w = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    R = np.empty((3, 3) + x.shape)
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - z * w)
    R[0, 2] = 2 * (x * z + y * w)
    R[1, 0] = 2 * (x * y + z * w)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - x * w)
    R[2, 0] = 2 * (x * z - y * w)
    R[2, 1] = 2 * (y * z + x * w)
    R[2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat(R: ArrayLike) -> F:
    """(..., 3, 3) -> unit quaternion (..., 4) (x, y, z, w) with w >= 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    return np.moveaxis(matrix_entries_to_quat_entries(np.moveaxis(R, (-2, -1), (0, 1))), 0, -1)


def matrix_entries_to_quat_entries(M: F) -> F:
    """`matrix_to_quat` on entries: (3, 3, ...) rotation -> (4, ...) unit quaternion (x, y, z, w),
    w >= 0. Shepperd: the largest of 4w^2, 4x^2, 4y^2, 4z^2 from the diagonal, the other three
    components from off-diagonal sums and differences divided by it."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = M
    tr = m00 + m11 + m22
    best = np.argmax(np.stack([tr, m00, m11, m22]), axis=0)
    tt = (1.0 + tr, 1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22)
    a, b, c = m21 - m12, m02 - m20, m10 - m01
    d, e, f = m01 + m10, m02 + m20, m12 + m21
    t = np.sqrt(np.maximum(np.choose(best, tt), 1e-300))
    tsq = t * t
    two_t = 2 * t
    cases = ((a, tsq, d, e), (b, d, tsq, f), (c, e, f, tsq), (tsq, a, b, c))  # x, y, z, w
    q = np.stack([np.choose(best, col) / two_t for col in cases])
    q *= np.where(q[3] < 0, -1.0, 1.0)
    q /= np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return q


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
    return chordal_angle(np.sum(D * D, axis=(-1, -2)))


def chordal_angle(s2: F) -> F:
    """Rotation angle [rad] from s2 = |Ra - Rb|_F^2 = 8 sin^2(theta/2) (see `rotation_angle`)."""
    return 2.0 * np.arctan2(np.sqrt(s2), np.sqrt(np.maximum(8.0 - s2, 0.0)))
