"""Rotation conversions of urik_cli/rotations.py against scipy.spatial.transform.Rotation.
Orientations are compared as rotation matrices (rotation vectors are not unique at pi)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from urik_cli.rotations import (
    matrix_entries_to_quat_entries,
    matrix_to_quat,
    matrix_to_rotvec,
    matrix_to_rpy,
    orthonormality_error,
    orthonormalize,
    quat_entries_to_matrix_entries,
    quat_to_matrix,
    rot_x,
    rot_y,
    rot_z,
    rotation_angle,
    rotvec_to_matrix,
    rpy_to_matrix,
    zyz_to_matrix,
)

Rotation = pytest.importorskip("scipy.spatial.transform").Rotation

N = 2000


def _axes(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@pytest.fixture
def rotvecs(rng):
    """Random rotation vectors incl. angles near 0 (down to 1e-12, across the 1e-6 Taylor
    switch) and near pi (pi - 1e-12 .. pi)."""
    ax = _axes(rng, 4 * N)
    ang = np.concatenate([
        rng.uniform(0, math.pi, N),
        10 ** rng.uniform(-12, -3, N),
        math.pi - 10 ** rng.uniform(-12, -3, N),
        np.r_[0.0, 1e-6, 1e-6 * (1 + 1e-9), math.pi, rng.uniform(0, math.pi, N - 4)],
    ])
    return ax * ang[:, None]


def test_rotvec_to_matrix(rotvecs):
    np.testing.assert_allclose(rotvec_to_matrix(rotvecs), Rotation.from_rotvec(rotvecs).as_matrix(),
                               atol=1e-14, rtol=0)


def test_matrix_to_rotvec(rotvecs):
    R = Rotation.from_rotvec(rotvecs).as_matrix()
    v = matrix_to_rotvec(R)
    assert np.all(np.linalg.norm(v, axis=-1) <= math.pi + 1e-15)
    # same rotation (compared as matrices) ...
    np.testing.assert_allclose(Rotation.from_rotvec(v).as_matrix(), R, atol=1e-14, rtol=0)
    # ... and the same vector as scipy away from the pi ambiguity (relative precision near 0)
    ref = Rotation.from_matrix(R).as_rotvec()
    away = np.linalg.norm(ref, axis=-1) < math.pi - 1e-6
    np.testing.assert_allclose(v[away], ref[away], rtol=1e-9, atol=1e-15)


def test_rotvec_near_zero_keeps_relative_precision():
    v = np.array([3e-13, -1e-13, 2e-13])
    np.testing.assert_allclose(matrix_to_rotvec(rotvec_to_matrix(v)), v, rtol=1e-3)


def test_quaternions(rotvecs, rng):
    R = Rotation.from_rotvec(rotvecs)
    q = R.as_quat()  # (x, y, z, w)
    np.testing.assert_allclose(quat_to_matrix(q), R.as_matrix(), atol=1e-14, rtol=0)
    # not normalised input: normalised first
    np.testing.assert_allclose(quat_to_matrix(3.7 * q), R.as_matrix(), atol=1e-14, rtol=0)
    ours = matrix_to_quat(R.as_matrix())
    np.testing.assert_allclose(np.linalg.norm(ours, axis=-1), 1.0, atol=1e-15)
    assert np.all(ours[:, 3] >= 0)
    # q and -q are the same rotation: align signs with scipy's before comparing
    sign = np.where(np.sum(ours * q, axis=-1) < 0, -1.0, 1.0)
    np.testing.assert_allclose(ours, q * sign[:, None], atol=1e-14, rtol=0)


def test_rpy_is_scipy_extrinsic_xyz(rng):
    rpy = np.concatenate([
        rng.uniform(-math.pi, math.pi, (N, 3)),
        # close to gimbal lock (pitch -> +-pi/2), but not at it
        np.c_[rng.uniform(-3, 3, 200),
              rng.choice([-1, 1], 200) * (math.pi / 2 - 10 ** rng.uniform(-7, -2, 200)),
              rng.uniform(-3, 3, 200)],
    ])
    R = Rotation.from_euler("xyz", rpy).as_matrix()
    np.testing.assert_allclose(rpy_to_matrix(rpy), R, atol=1e-14, rtol=0)
    # inverse: the same rotation, pitch in [-pi/2, pi/2]
    back = matrix_to_rpy(R)
    assert np.all(np.abs(back[:, 1]) <= math.pi / 2)
    np.testing.assert_allclose(rpy_to_matrix(back), R, atol=1e-8, rtol=0)
    np.testing.assert_allclose(rpy_to_matrix(back[:N]), R[:N], atol=1e-13, rtol=0)
    # and scipy's angles where they are unique
    ref = Rotation.from_matrix(R[:N]).as_euler("xyz")
    np.testing.assert_allclose(back[:N], ref, atol=1e-9)


def test_matrix_to_rpy_at_gimbal_lock_is_the_same_rotation(rng):
    rpy = np.c_[rng.uniform(-3, 3, 100), rng.choice([-1, 1], 100) * math.pi / 2,
                rng.uniform(-3, 3, 100)]
    R = Rotation.from_euler("xyz", rpy).as_matrix()
    np.testing.assert_allclose(rpy_to_matrix(matrix_to_rpy(R)), R, atol=1e-9, rtol=0)


def test_ur_manual_rpy2rotvec_example():
    v = matrix_to_rotvec(rpy_to_matrix([3.14, 1.57, 0.0]))
    np.testing.assert_allclose(v, [2.22153, 0.00177, -2.21976], atol=1e-5)


def test_zyz_is_scipy_intrinsic_ZYZ(rng):
    e = rng.uniform(-math.pi, math.pi, (N, 3))
    np.testing.assert_allclose(zyz_to_matrix(e), Rotation.from_euler("ZYZ", e).as_matrix(),
                               atol=1e-14, rtol=0)


@pytest.mark.parametrize("fn, axis", [(rot_x, "x"), (rot_y, "y"), (rot_z, "z")])
def test_elementary_rotations(fn, axis, rng):
    a = rng.uniform(-4, 4, N)
    np.testing.assert_allclose(fn(a), Rotation.from_euler(axis, a[:, None]).as_matrix(), atol=1e-15,
                               rtol=0)
    assert fn(0.3).shape == (3, 3)


def test_orthonormality_error_and_orthonormalize(rng):
    R = Rotation.random(200, random_state=1).as_matrix()
    assert orthonormality_error(R).max() < 1e-14
    assert orthonormality_error(1.001 * R).min() > 1e-3
    refl = R.copy()
    refl[:, :, 0] *= -1
    assert np.all(np.isinf(orthonormality_error(refl)))
    noisy = R + 1e-4 * rng.normal(size=R.shape)
    fixed = orthonormalize(noisy)
    assert orthonormality_error(fixed).max() < 1e-14
    # the nearest rotation: the orthogonal factor of the polar decomposition
    from scipy.linalg import polar

    ref = np.array([polar(m)[0] for m in noisy])
    np.testing.assert_allclose(fixed, ref, atol=1e-13, rtol=0)


def test_rotation_angle(rng, rotvecs):
    Ra = Rotation.random(len(rotvecs), random_state=2)
    Rb = Ra * Rotation.from_rotvec(rotvecs)
    ang = rotation_angle(Ra.as_matrix(), Rb.as_matrix())
    np.testing.assert_allclose(ang, np.linalg.norm(rotvecs, axis=-1), atol=1e-12, rtol=1e-6)
    assert rotation_angle(np.eye(3), np.eye(3)) == 0.0


def test_entry_layout_conversions_equal_the_stacked_ones(rng):
    q = rng.normal(size=(4, 5, 4))
    R = quat_to_matrix(q)
    E = quat_entries_to_matrix_entries(np.moveaxis(q, -1, 0))
    np.testing.assert_array_equal(np.moveaxis(E, (0, 1), (-2, -1)), R)
    Q = matrix_entries_to_quat_entries(np.moveaxis(R, (-2, -1), (0, 1)))
    np.testing.assert_array_equal(np.moveaxis(Q, 0, -1), matrix_to_quat(R))
