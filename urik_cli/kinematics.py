"""Forward and closed-form inverse kinematics of UR-like arms (eqs. 1-14), vectorised over poses.

Conventions (checked numerically in tests/test_kinematics.py):

* distal DH, Table I: ``T_{t-1,t} = Rz(q_t) Tz(d_t) Tx(a_t) Rx(alpha_t)``; frame 0 is the UR
  controller's Base frame, frame 6 the flange (``tool0``).
* branch indices (i, j, k) in {-1, 1}^3: ``q1 = beta1 + i*beta2 + pi/2`` (eq. 2),
  ``q5 = j*acos(...)`` (eq. 6), ``q3 = k*acos(...)`` (eq. 10). Hence ``j = sgn(P2) = sgn(s5)`` and
  ``k = sgn(P1) = sgn(s3)`` hold by construction, and ``i = sgn(-P3)`` (Sec. II-B) holds for every
  reachable pose: with a2 < 0 (all UR arms) ``P3*|a2| = x1 . p15`` has the sign of ``-i``.
  For a custom arm with a2 > 0 the shoulder rule flips; `classify` uses the IK's own rule,
  ``i = -sgn(P3 * sgn(-a2))``, so IK and classification always agree.
* The acos of eqs. (3), (6), (10) is evaluated in its atan2 form: q5 from the rotation
  (``q5 = j*atan2(|(z1.x6, z1.y6)|, z1.z6)``, identical to eq. 6 because z1.p05 = d4 once q1 is
  solved), so |q5| at an exactly singular pose is ~1e-16 instead of acos's ~1.5e-8 floor.
* Out-of-domain arguments (unreachable poses) are clamped to the domain boundary, giving the
  nearest reachable configuration (what MATLAB's real part of acos gives), and flagged with
  a reason code: never a silent NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Final, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .angles import wrap_angle, wrap_to_pi
from .robots import Robot

__all__ = [
    "BRANCHES",
    "branch_index",
    "REASON_OK",
    "REASON_SHOULDER",
    "REASON_WRIST",
    "REASON_ELBOW",
    "REASON_TEXT",
    "IKSolution",
    "BranchIK",
    "BranchIKTrig",
    "fk",
    "fk_components",
    "pose_components",
    "ik",
    "ik_branch",
    "ik_one",
    "ik_reference",
    "ik_all",
    "ik_all_terms",
    "factors",
    "det_jacobian",
    "s5_fold_error",
    "fold_width",
    "fold_q1_for_q3",
    "free_q6_bound",
    "classify",
    "posture_names",
    "tool_matrix",
]

FloatArray = NDArray[np.float64]

#: The 8 branches as rows (i, j, k); row b is branch number b.
BRANCHES: Final = np.array(
    [(i, j, k) for i in (1, -1) for j in (1, -1) for k in (1, -1)], dtype=np.int8
)

REASON_OK: Final = 0
REASON_SHOULDER: Final = 1  # eq. (3): sqrt(p05x^2 + p05y^2) < d4, beta2 undefined
REASON_WRIST: Final = 2  # eq. (6): |argument of acos| > 1 (inconsistent rotation)
REASON_ELBOW: Final = 3  # eq. (10): |argument of acos| > 1, out of the arm's reach
REASON_TEXT: Final = {
    REASON_OK: "ok",
    REASON_SHOULDER: "shoulder (eq. 3): O5 closer than d4 to the base axis",
    REASON_WRIST: "wrist (eq. 6): acos argument outside [-1, 1]",
    REASON_ELBOW: "elbow (eq. 10): wrist centre out of the arm's reach",
}

#: A pose counts as reachable when it is within this distance [m] of the reachable set: the
#: clamped solution then reproduces it to 1e-8 m, far below any arm's repeatability.
#: (Rounding near the double singularity q3 ~ 0, q5 ~ 0 moves O4 by a few 1e-9 m.)
_REACH_TOL_M = 1e-8
#: Orientation counterpart of `_REACH_TOL_M` [rad]: where |s5| <= _REACH_TOL_RAD / 2, every q6
#: reproduces the rotation within it (the third row of R16, [s5 c6, -s5 s6, c5], moves by at most
#: 2|s5|), so the wrist counts as singular and q6 as free (the 4-bar family of Sec. III-B).
_REACH_TOL_RAD = 1e-10
_EPS = float(np.finfo(float).eps)
#: Relative rounding bound of h2 = |p5_xy|^2 - d4^2 (eq. 3) in units of eps x its scale
#: (a few roundings in p5 = p - d6 z6, two squares, two sums; see `_h2_noise`).
_H2_ROUNDINGS = 8.0
#: fold_width above which Solve4Bar fits q1 to the imposed q6 inside the fold band (`_fit_q1`)
FOLD_FIT: Final = 64.0 * _EPS
#: |s5| up to which `_near_q6` may move q6 to close a clamped 2R (|dq6| up to 1e-6 rad)
_NEAR_Q6_S5: Final = 1e-6
#: position residual [m] `_near_q6` may leave where the moved q6 clamps the 2R by rounding
_NEAR_Q6_M: Final = 1e-11
_FOLD_GRID = np.linspace(0.0, 1.0, 33)  # points of the fold band tried by `_fold_q1`
_Q6_GRID = np.linspace(-math.pi, math.pi, 360, endpoint=False)


def branch_index(i: ArrayLike, j: ArrayLike, k: ArrayLike) -> NDArray[np.intp]:
    """Row of `BRANCHES` for indices (i, j, k) (arrays broadcast)."""
    i, j, k = (np.asarray(x) for x in (i, j, k))
    return (4 * (i < 0) + 2 * (j < 0) + (k < 0)).astype(np.intp)


def tool_matrix(offset: ArrayLike | None) -> FloatArray | None:
    """A TCP offset as a 4x4 flange->TCP transform. Accepts None, a (4,4) matrix, a translation
    (3,) or a UR pose (6,) ``[x, y, z, rx, ry, rz]`` (rotation vector)."""
    if offset is None:
        return None
    a = np.asarray(offset, dtype=float)
    if a.shape == (4, 4):
        return a
    T = np.eye(4)
    if a.shape == (3,):
        T[:3, 3] = a
        return T
    if a.shape == (6,):
        from .rotations import rotvec_to_matrix

        T[:3, :3] = rotvec_to_matrix(a[3:])
        T[:3, 3] = a[:3]
        return T
    raise ValueError(f"tool offset must be (3,), (6,) or (4,4), got shape {a.shape}")


def _cos_sin(x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """cos x, sin x from t = tan(x/2): cos = (1 - t^2)/(1 + t^2), sin = 2t/(1 + t^2). numpy's
    float64 tan is SIMD and sin/cos are not: ~5x cheaper for the pair, within 3 ulp (2.2e-16
    absolute), well conditioned up to x = ±pi (t ~ 1e16, no overflow)."""
    t = np.tan(0.5 * x)
    t2 = t * t
    d = 1.0 / (1.0 + t2)
    return (1.0 - t2) * d, 2.0 * t * d


def fk(robot: Robot, q: ArrayLike, tool: ArrayLike | None = None) -> FloatArray:
    """Forward kinematics: joints (..., 6) [rad] -> T06 (..., 4, 4), or the TCP pose
    ``T06 @ tool`` when a tool offset is given (see `tool_matrix`)."""
    E = fk_components(robot, q, tool)
    T = np.zeros(E.shape[2:] + (4, 4))
    T[..., :3, :] = np.moveaxis(E, (0, 1), (-2, -1))
    T[..., 3, 3] = 1.0
    return T


def fk_components(robot: Robot, q: ArrayLike, tool: ArrayLike | None = None) -> FloatArray:
    """`fk` as the entries of the top 3 rows of T06 (or of ``T06 @ tool``), (3, 4, ...)
    contiguous, the layout of `pose_components`.

    Closed form of the Table I chain (equal to the product of the six DH transforms to
    rounding, tests/conftest.py `reference_frames`): in frame 1 the arm is the planar 3R
    (q2, q3, q4) plus d4 along z1; frames 4..6 follow from q234, q5, q6."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != 6:
        raise ValueError(f"q must have 6 joints in its last axis, got shape {q.shape}")
    a2, a3, d1, d4, d5, d6 = robot.a2, robot.a3, robot.d1, robot.d4, robot.d5, robot.d6
    q1, q2, q3, q4, q5, q6 = np.ascontiguousarray(np.moveaxis(q, -1, 0))
    q23 = q2 + q3
    q234 = q23 + q4
    c1, s1 = _cos_sin(q1)
    c2, s2 = _cos_sin(q2)
    c23, s23 = _cos_sin(q23)
    c234, s234 = _cos_sin(q234)
    c5, s5 = _cos_sin(q5)
    c6, s6 = _cos_sin(q6)
    # frame-1 coordinates (x1, y1, z1): x4 = [c234, s234, 0], y4 = [0, 0, 1], z4 = [s234, -c234, 0]
    ox = a2 * c2 + a3 * c23 + d5 * s234
    oy = a2 * s2 + a3 * s23 - d5 * c234
    # O5 = O4 + d5 z4 with O4 = (.., .., d4); z5 = -s5 x4 + c5 y4; x5 = c5 x4 + s5 y4; y5 = -z4
    z5x, z5y, z5z = -s5 * c234, -s5 * s234, c5
    x5x, x5y, x5z = c5 * c234, c5 * s234, s5
    y5x, y5y = -s234, c234  # y5z = 0
    px, py, pz = ox + d6 * z5x, oy + d6 * z5y, d4 + d6 * z5z
    x6 = (c6 * x5x + s6 * y5x, c6 * x5y + s6 * y5y, c6 * x5z)
    y6 = (-s6 * x5x + c6 * y5x, -s6 * x5y + c6 * y5y, -s6 * x5z)
    z6 = (z5x, z5y, z5z)
    E = np.empty((3, 4) + q1.shape)
    # base = v1x * x1 + v1y * y1 + v1z * z1, x1 = [c1, s1, 0], y1 = [0, 0, 1], z1 = [s1, -c1, 0]
    for col, v in enumerate((x6, y6, z6, (px, py, pz))):
        E[0, col] = v[0] * c1 + v[2] * s1
        E[1, col] = v[0] * s1 - v[2] * c1
        E[2, col] = v[1]
    E[2, 3] += d1
    Tt = tool_matrix(tool)
    if Tt is None:
        return E
    out = np.empty_like(E)  # E @ Tt on entries (the bottom row of both is [0, 0, 0, 1])
    for c in range(4):
        out[:, c] = E[:, 0] * Tt[0, c] + E[:, 1] * Tt[1, c] + E[:, 2] * Tt[2, c]
    out[:, 3] += E[:, 3]
    return out


@dataclass(frozen=True)
class IKSolution:
    """Closed-form IK of a stack of poses on a set of branches.

    Shapes: ``q`` (N, B, 6) [rad] wrapped to (-pi, pi]; ``P`` (N, B, 3) = (P1, P2, P3) of eq. (14);
    ``reason`` (N, B) int (``REASON_*``: 0 = reachable); ``indices`` (B, 3) = (i, j, k) per branch.
    Unreachable branches hold the clamped (nearest reachable) configuration, never NaN.
    ``free_q6`` (N, B) bool: the wrist is singular within what the pose determines (|s5| below
    the shoulder fold's error of s5, `s5_fold_error`, plus _REACH_TOL_RAD / 2): q6 is free
    along the 4-bar family of Sec. III-B and ``q`` is one member of it.
    """

    q: FloatArray
    P: FloatArray
    reason: NDArray[np.int8]
    indices: NDArray[np.int8]
    free_q6: NDArray[np.bool_] | None = None

    @property
    def valid(self) -> NDArray[np.bool_]:
        return self.reason == REASON_OK


class BranchIK(NamedTuple):
    """`ik_branch` / `ik_all` without ``trig``: joints ``q`` (..., 6) [rad] wrapped to (-pi, pi],
    factors ``P`` (..., 3) = (P1, P2, P3) of eq. (14), ``reason`` (...) int8 (``REASON_*``)."""

    q: FloatArray
    P: FloatArray
    reason: NDArray[np.int8]


class BranchIKTrig(NamedTuple):
    """`BranchIK` plus ``CS`` (..., 12): (cos q1..q6, sin q1..q6) from the solve itself."""

    q: FloatArray
    P: FloatArray
    reason: NDArray[np.int8]
    CS: FloatArray


class IKTerms(NamedTuple):
    """`_ik_terms`' closed form (eqs. 1-12), nothing stacked, each value in its own broadcast
    shape (arrays, or plain floats on one pose and branch): joints ``q`` = (q1..q6) (q1, q4
    not wrapped), factors ``P`` = (P1, P2, P3) of eq. (14); the reason masks ``bad_sh``,
    ``bad_wr``, ``bad_el`` (`_reason`); ``exact_wrist`` (|s5| within `free_q6_bound`; None
    with q6 imposed), the shoulder fold's q1 band width ``fold`` (`fold_width`), the 2R's
    reach margin ``el_margin`` = min(1 - c3, 1 + c3) of eq. (10), ``h`` = |s5| before
    normalising and the rotation residual ``rot_err`` of eqs. (5)-(8); with ``trig``, the cos
    ``c`` and sin ``s`` of the six joints; ``reason`` where computed (`_all_terms`). Where
    `ik_all_terms` takes `ik_all`'s solutions only q, P, c, s and reason are set."""

    q: tuple
    P: tuple
    bad_sh: Any = None
    bad_wr: Any = None
    bad_el: Any = None
    exact_wrist: Any = None
    fold: Any = None
    el_margin: Any = None
    h: Any = None
    rot_err: Any = None
    c: tuple | None = None
    s: tuple | None = None
    reason: Any = None


def _as_poses(T: ArrayLike) -> FloatArray:
    T = np.asarray(T, dtype=float)
    if T.shape[-2:] != (4, 4):
        raise ValueError(f"poses must be (..., 4, 4), got shape {T.shape}")
    return T


def ik_branch(
    robot: Robot,
    T06: ArrayLike,
    i: ArrayLike,
    j: ArrayLike,
    k: ArrayLike,
    q6: ArrayLike | None = None,
    trig: bool = False,
) -> BranchIK | BranchIKTrig:
    """Closed-form IK (eqs. 1-12) of flange poses ``T06`` (..., 4, 4) on branches (i, j, k)
    (arrays broadcast against ``T06.shape[:-2]``). With ``trig`` a fourth result holds
    (cos q1..q6, sin q1..q6), shape (..., 12), at no extra trigonometry.

    With ``q6`` given, q6 is not solved from eq. (8) but imposed, and q2, q3, q4 follow from the
    closure of the planar 3R (4-bar at q5 = 0): this is Solve4Bar of Algorithm 1.

    Returns `BranchIK` ``(q, P, reason)`` of shapes (..., 6), (..., 3), (...), or with ``trig``
    `BranchIKTrig` ``(q, P, reason, CS)``.
    """
    T = _as_poses(T06)
    i = np.asarray(i, dtype=float)
    j = np.asarray(j, dtype=float)
    k = np.asarray(k, dtype=float)
    e = _ik_terms(robot, pose_components(T), i, j, k, q6, trig)
    q = wrap_to_pi(np.stack(np.broadcast_arrays(*e.q), axis=-1))
    P = np.stack(np.broadcast_arrays(*e.P), axis=-1)
    reason = np.broadcast_to(_reason(e), q.shape[:-1]).astype(np.int8)
    fix = None
    if e.exact_wrist is not None:
        fix = np.broadcast_to(e.exact_wrist, reason.shape) & (reason == REASON_ELBOW)
        if fix.any():
            _free_q6(robot, T, i, j, k, q, P, reason, fix)
        else:
            fix = None
        refit = _refine_clamped(robot, T, i, j, k, q, P, reason, e, fix)
        if refit is not None:
            fix = refit if fix is None else fix | refit
    else:  # Solve4Bar at the shoulder fold: q1 fitted to q6 (`_fit_q1`); the 2R may still clamp
        refit = _fold_rows(e, reason, None)
        if refit.any():
            _fold_q1(robot, T, i, j, k, q, P, reason, refit, q6, e.rot_err)
            fix = refit
    if not trig:
        return BranchIK(q, P, reason)
    # cos and sin of the six joints (..., 12) from what the solve already has
    CS = np.stack(np.broadcast_arrays(*e.c, *e.s), axis=-1)
    if fix is not None:  # the free-q6 rows were re-solved: their trig from their joints
        CS[fix] = np.concatenate([np.cos(q[fix]), np.sin(q[fix])], axis=-1)
    return BranchIKTrig(q, P, reason, CS)


def _reason(e: IKTerms, xp=np) -> NDArray:
    """Reason code of `_ik_terms` results (broadcast shape, not yet int8)."""
    return xp.where(e.bad_sh, REASON_SHOULDER,
                    xp.where(e.bad_wr, REASON_WRIST,
                             xp.where(e.bad_el, REASON_ELBOW, REASON_OK)))


class _ScalarMath:
    """The numpy functions `_ik_terms` calls, on plain floats: the same closed form evaluated
    for one pose and one branch by `math` (~20x cheaper than numpy on a single pose)."""

    arctan2 = staticmethod(math.atan2)
    sqrt = staticmethod(math.sqrt)
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    abs = staticmethod(abs)
    maximum = staticmethod(max)
    minimum = staticmethod(min)
    hypot = staticmethod(math.hypot)
    all = staticmethod(bool)

    @staticmethod
    def where(c, a, b):
        return a if c else b

    @staticmethod
    def clip(x, lo, hi):
        return lo if x < lo else (hi if x > hi else x)

    @staticmethod
    def asarray(x, dtype=None):
        return float(x)


_SCALAR = _ScalarMath()


class _NumpyFloats(_ScalarMath):
    """`_ScalarMath` with numpy's own atan2, sin, cos and hypot called on plain floats: each
    value is the one numpy's kernel gives inside an array, bit for bit (the same kernel runs
    for one element; tests/test_stream_rows.py), at ~0.3 us a call. For poses near the
    singular sets, where an ulp of libm's atan2 (which differs from numpy's on ~7 % of
    arguments) is amplified past 1e-12 in the joints."""

    @staticmethod
    def arctan2(y, x):
        return float(_np_arctan2(y, x))

    @staticmethod
    def sin(x):
        return float(_np_sin(x))

    @staticmethod
    def cos(x):
        return float(_np_cos(x))

    @staticmethod
    def hypot(x, y):
        return float(_np_hypot(x, y))


_np_arctan2, _np_sin, _np_cos, _np_hypot = np.arctan2, np.sin, np.cos, np.hypot
_NP_FLOATS = _NumpyFloats()


def ik_one(robot: Robot, T06: FloatArray, i: int, j: int, k: int, near: float = 0.05
           ) -> tuple[list[float], tuple[float, float, float], int] | None:
    """`ik_branch` of one flange pose (4, 4) on branch (i, j, k), the same lines (`_ik_terms`)
    evaluated in plain floats: ``(q (6,) wrapped, (P1, P2, P3), reason)``. Where every
    |Pn| >= ``near`` by `math`'s functions (equal to `ik_branch`'s to 1e-13 there: the joints
    are well conditioned), else by numpy's own on floats (`_NumpyFloats`: `ik_branch`'s values
    bit for bit). None where `ik_branch` re-solves the pose after the closed form
    (`_refit_rows`: free q6, or a clamped 2R at the shoulder fold or at |s5| <=
    _NEAR_Q6_S5), or on a division by zero or a non-finite value: the caller then runs
    `ik_branch`."""
    E = T06[:3].tolist()
    fi, fj, fk = float(i), float(j), float(k)
    try:
        e = _ik_terms(robot, E, fi, fj, fk, None, False, xp=_SCALAR)
        P = e.P
        if not min(abs(P[0]), abs(P[1]), abs(P[2])) >= near:
            e = _ik_terms(robot, E, fi, fj, fk, None, False, xp=_NP_FLOATS)
            P = e.P
    except (ValueError, OverflowError, ZeroDivisionError):
        return None
    reason = int(_reason(e, _SCALAR))
    if _refit_rows(e, reason):
        return None
    q = [wrap_angle(x) for x in e.q]
    if not all(map(math.isfinite, q + list(P))):
        return None
    return q, P, reason


def _refit_rows(e: IKTerms, reason) -> NDArray[np.bool_]:
    """Where `ik_branch` / `ik_all` may replace `_ik_terms`' closed-form answer (arrays, or
    one bool for `ik_one`'s floats): `_free_q6` (q6 free and the 2R out of reach), `_fold_q1`
    (`_fold_rows` without ``done``) and `_near_q6` (2R clamped, |s5| <= _NEAR_Q6_S5), as a
    superset."""
    return ((e.exact_wrist & (reason == REASON_ELBOW))
            | ((e.fold > FOLD_FIT) & (e.el_margin < 0.0)
               & ((reason == REASON_OK) | (reason == REASON_ELBOW)))
            | ((e.el_margin < 0.0) & (e.h <= _NEAR_Q6_S5) & (reason != REASON_SHOULDER)))


def pose_components(T: FloatArray) -> FloatArray:
    """The 12 entries of the top 3 rows of poses (..., 4, 4) as one contiguous (3, 4, ...)
    array: every entry is then a contiguous array over the poses (numpy's inner loops run
    ~5x faster on those than on the strided entries of the stacked matrices)."""
    return np.ascontiguousarray(np.moveaxis(T[..., :3, :], (-2, -1), (0, 1)))


def _h2_noise(robot: Robot, r):
    """Bound on the rounding error of h2 = |p5_xy|^2 - d4^2 (eq. 3) [m^2] at |p5_xy| = r: each
    product and sum of p5 = p - d6 z6 (|p| bounded by the arm's reach) and of the squares
    rounds once (relative eps)."""
    d4 = abs(robot.d4)
    reach = abs(robot.a2) + abs(robot.a3) + abs(robot.d1) + d4 + abs(robot.d5)
    return _H2_ROUNDINGS * _EPS * (2.0 * r * (reach + 2.0 * abs(robot.d6)) + r * r + d4 * d4)


def _beta_band(h2, sig, d4: float, xp=np):
    """beta2 = acos(d4 / r) of eq. (3) at h2 - sig and h2 + sig: the interval the rounding of
    h2 leaves q1 in (width ~sqrt(sig)/|d4| at the fold h2 = 0, sig / (2 sqrt(h2) |d4|) away)."""
    lo = xp.arctan2(xp.sqrt(xp.maximum(h2 - sig, 0.0)), d4)
    hi = xp.arctan2(xp.sqrt(xp.maximum(h2 + sig, 0.0)), d4)
    return lo, hi


def fold_width(robot: Robot, r2, h2, xp=np):
    """Width [rad] of the q1 band the rounding of h2 leaves (eq. 3), at |p5_xy|^2 = ``r2`` and
    h2 = r2 - d4^2 as `_ik_terms` computes them (arrays, or floats with ``xp`` = `_SCALAR`):
    ~sqrt(eps) at the shoulder fold, ~eps away."""
    lo, hi = _beta_band(h2, _h2_noise(robot, xp.sqrt(r2)), robot.d4, xp)
    return xp.abs(hi - lo)


def free_q6_bound(fold):
    """|s5| at or below which q6 of eq. (8) counts as free (the fallback of `_free_q6` may
    replace it): within twice the fold's error of s5 (``fold`` from `fold_width`) or so small
    that other q6 reproduce the rotation within _REACH_TOL_RAD."""
    return 2.0 * (fold + 8.0 * _EPS) + _REACH_TOL_RAD


def s5_fold_error(robot: Robot, P3: ArrayLike) -> FloatArray:
    """Bound on the error of the computed s5 = P2 that the shoulder fold of eq. (3) leaves, for
    a pose whose shoulder factor is P3 (eq. 14): q1 is known only within the beta2 band of
    `_beta_band` (h2 = (P3 a2)^2 rounded to ~eps x (reach)^2), and z1, hence (A, B) of eqs.
    (5)-(8), turns with q1. ~sqrt(eps) = 1.5e-8 at P3 = 0, ~eps / |P3| away from it; plus the
    rounding of s5 itself. The wrist counts as singular below it (q6 of eq. 8 is noise)."""
    P3 = np.asarray(P3, dtype=float)
    d4 = abs(robot.d4)
    h2 = (P3 * robot.a2) ** 2  # |x1 . p15|^2 = r^2 - d4^2
    lo, hi = _beta_band(h2, _h2_noise(robot, np.sqrt(h2 + d4 * d4)), d4)
    return (hi - lo) + 8.0 * _EPS


def _fit_q1(q1, lo, hi, gx, gy, zx, zy, xx, xy, yx, yy, j, s6, c6):
    """q1 within [lo, hi] (the fold band of eq. 3) for an imposed q6 (Solve4Bar): the one that
    makes the rotation's third row [A, B] of eqs. (5)-(8) parallel to (j c6, -j s6) (z1 normal
    to g = s6 x6 + c6 y6), or the one nearest z1 = +-z6 (smallest |s5|), whichever leaves the
    smaller rotation residual |(A, B) - |s5| (j c6, -j s6)|."""
    best_q, best_err = None, None
    for tx, ty in ((gy, gx), (zx, -zy)):
        d = np.arctan2(tx, ty) - q1
        d = d - math.pi * np.round(d / math.pi)  # nearest root mod pi
        qc = np.clip(q1 + d, lo, hi)
        s1, c1 = np.sin(qc), np.cos(qc)
        A = s1 * xx - c1 * xy
        B = s1 * yx - c1 * yy
        h = np.sqrt(A * A + B * B)
        err = np.hypot(A - j * h * c6, B + j * h * s6)
        if best_q is None:
            best_q, best_err = qc, err
        else:
            take = err < best_err
            best_q, best_err = np.where(take, qc, best_q), np.minimum(err, best_err)
    return best_q


def _ik_terms(robot: Robot, E: FloatArray, i, j, k, q6, trig: bool = True, q1_in=None,
              xp=np) -> IKTerms:
    """The closed form of `ik_branch` (eqs. 1-12) on pose entries ``E`` (3, 4, ...) (see
    `pose_components`), nothing stacked: joints q1..q6 (q1, q4 not wrapped), their cos and sin
    (with ``trig``), P1..P3 and the reason masks, each in its own broadcast shape. With
    i (2,1,1,1), j (1,2,1,1), k (1,1,2,1) against (N,) entries, q1 is solved on 2 branches,
    q5, q6 and the elbow's reach on 4, and only q2, q3, q4 on all 8. ``xp``: numpy, or
    `_SCALAR` to evaluate the same lines on one pose and branch in plain floats."""
    a2, a3, d1, d4, d5, d6 = robot.a2, robot.a3, robot.d1, robot.d4, robot.d5, robot.d6
    (xx, yx, zx, px), (xy, yy, zy, py), (xz, yz, zz, pz) = E

    # eq. (1): wrist point O5
    p5x = px - d6 * zx
    p5y = py - d6 * zy
    # eqs. (2)-(3), beta2 = acos(d4 / r) in atan2 form
    r2 = p5x * p5x + p5y * p5y
    h2 = r2 - d4 * d4
    bad_sh = h2 < -2.0 * abs(d4) * _REACH_TOL_M
    beta2 = xp.arctan2(xp.sqrt(xp.maximum(h2, 0.0)), d4)
    az = xp.arctan2(p5y, p5x)
    q1 = az + i * beta2 + 0.5 * math.pi  # eq. (2) (this order of sums)
    blo, bhi = _beta_band(h2, _h2_noise(robot, xp.sqrt(r2)), d4, xp)
    fold = xp.abs(bhi - blo)  # = fold_width(robot, r2, h2)
    if q1_in is not None:  # imposed (`_fold_q1`: a q1 of the fold band that closes the 2R)
        q1 = np.asarray(q1_in, dtype=float) + 0.0 * q1
    elif q6 is not None:  # (numpy only: `ik_one` imposes neither q1 nor q6)
        q6 = np.asarray(q6, dtype=float)
        near = fold > FOLD_FIT  # Solve4Bar next to the shoulder fold: fit q1 to q6
        if np.any(near):
            s6i, c6i = np.sin(q6), np.cos(q6)
            gx, gy = s6i * xx + c6i * yx, s6i * xy + c6i * yy
            base = az + 0.5 * math.pi
            lo = np.minimum(base + i * blo, base + i * bhi)
            hi = np.maximum(base + i * blo, base + i * bhi)
            q1 = np.where(near, _fit_q1(q1, lo, hi, gx, gy, zx, zy, xx, xy, yx, yy, j, s6i,
                                        c6i), q1)
    s1, c1 = xp.sin(q1), xp.cos(q1)

    # eqs. (5)-(8): z1 = [s1, -c1, 0]; R16 third row = [s5 c6, -s5 s6, c5]
    A = s1 * xx - c1 * xy
    B = s1 * yx - c1 * yy
    C = s1 * zx - c1 * zy
    w6 = (px * s1 - py * c1 - d4) / d6  # eq. (6) argument, checked only
    bad_wr = xp.abs(w6) > 1.0 + 1e-9
    hh = A * A + B * B  # (sqrt of sums of squares: xp.hypot costs ~20 ns per value)
    h = xp.sqrt(hh)
    q5 = j * xp.arctan2(h, C)
    rho = xp.sqrt(hh + C * C)  # = 1 up to rounding: (A, B, C) is a row of a rotation
    s5, c5 = j * h / rho, C / rho  # sin, cos of q5 without evaluating them
    exact_wrist = None
    if q6 is None:
        q6 = xp.arctan2(-j * B, j * A)  # eq. (8), sgn(s5) = j
        # q6 may be replaced (`_free_q6`) where |s5| is within the fold's error of s5
        # (`s5_fold_error`) or so small that other q6 reproduce the rotation within
        # _REACH_TOL_RAD (all of them below half of it: the family flag of `ik`)
        exact_wrist = h <= free_q6_bound(fold)
        hs = xp.where(h > 0.0, h, 1.0)
        s6, c6 = -j * B / hs, j * A / hs
        if not xp.all(h > 0.0):  # exactly singular: the unit vector of the q6 atan2 chose
            flat = h == 0.0
            s6 = xp.where(flat, xp.sin(q6), s6)
            c6 = xp.where(flat, xp.cos(q6), c6)
    else:
        q6 = xp.asarray(q6, dtype=float) + 0.0 * q5
        s6, c6 = xp.sin(q6), xp.cos(q6)

    # O4 = O5 - d5 z4, z4 = -(s6 x6 + c6 y6); x4 = c5 (c6 x6 - s6 y6) - s5 z6
    o4x = p5x + d5 * (s6 * xx + c6 * yx)
    o4y = p5y + d5 * (s6 * xy + c6 * yy)
    o4z = pz - d6 * zz + d5 * (s6 * xz + c6 * yz)
    x4x = c5 * (c6 * xx - s6 * yx) - s5 * zx
    x4y = c5 * (c6 * xy - s6 * yy) - s5 * zy
    x4z = c5 * (c6 * xz - s6 * yz) - s5 * zz
    x4c = c1 * x4x + s1 * x4y
    q234 = xp.arctan2(x4z, x4c)
    n234 = xp.sqrt(x4z * x4z + x4c * x4c)
    s234, c234 = x4z / n234, x4c / n234

    # eq. (9): O3 in frame 1 (x1 = [c1, s1, 0], y1 = [0, 0, 1]); planar 2R of eqs. (10)-(11)
    u = c1 * o4x + s1 * o4y
    v = o4z - d1
    n2 = u * u + v * v
    two_a2a3 = 2.0 * a2 * a3
    one_minus_c3 = ((a2 + a3) ** 2 - n2) / two_a2a3
    one_plus_c3 = (n2 - (a2 - a3) ** 2) / two_a2a3
    tol_el = _REACH_TOL_M * (abs(a2) + abs(a3)) / abs(a2 * a3)
    bad_el = (one_minus_c3 < -tol_el) | (one_plus_c3 < -tol_el)
    omc = xp.clip(one_minus_c3, 0.0, 2.0)
    opc = xp.clip(one_plus_c3, 0.0, 2.0)
    # eq. (10) in atan2 form: q3 = k * 2 atan2(sqrt(1 - c3), sqrt(1 + c3))
    q3 = k * 2.0 * xp.arctan2(xp.sqrt(omc), xp.sqrt(opc))
    # sin, cos of q3 = 2 k atan2(sqrt(omc), sqrt(opc)) in closed form
    den = omc + opc
    s3 = k * 2.0 * xp.sqrt(omc * opc) / den
    c3 = (opc - omc) / den
    m = a2 + a3 * c3
    Y = -a3 * s3 * u + m * v
    X = m * u + a3 * s3 * v
    q2 = xp.arctan2(Y, X)  # eq. (11)
    q4 = q234 - q2 - q3  # eq. (12)

    n = xp.sqrt(X * X + Y * Y)
    ns = xp.where(n > 0.0, n, 1.0)
    c2, s2 = xp.where(n > 0.0, X / ns, 1.0), Y / ns
    c23 = c2 * c3 - s2 * s3
    P3 = (a2 * c2 + a3 * c23 + d5 * s234) / abs(a2)
    cs = ss = None
    if trig:
        s23 = s2 * c3 + c2 * s3
        c4 = c234 * c23 + s234 * s23
        s4 = s234 * c23 - c234 * s23
        cs, ss = (c1, c2, c3, c4, c5, c6), (s1, s2, s3, s4, s5, s6)
    return IKTerms((q1, q2, q3, q4, q5, q6), (s3, s5, P3), bad_sh, bad_wr, bad_el, exact_wrist,
                   fold, xp.minimum(one_minus_c3, one_plus_c3), h,
                   xp.hypot(A - s5 * c6, B + s5 * s6), cs, ss)


def _free_q6(robot: Robot, T, i, j, k, q, P, reason, fix) -> None:
    """Where q6 is free (|s5| within the fold's error of s5 or below _REACH_TOL_RAD / 2: the 4-bar
    of Sec. III-B) and eq. (8)'s q6 leaves the planar 2R out of reach, take the q6 of a fixed
    grid (q1 fitted to it within the fold band, see `_fit_q1`) that reaches the pose with the
    widest elbow margin and reproduces the rotation within _REACH_TOL_RAD (in place)."""
    shape = reason.shape
    Tb = np.broadcast_to(T, shape + (4, 4))[fix]
    ib, jb, kb = (np.broadcast_to(x, shape)[fix] for x in (i, j, k))
    n = Tb.shape[0]
    g = np.broadcast_to(_Q6_GRID[None, :], (n, _Q6_GRID.size))
    e = _ik_terms(robot, pose_components(Tb[:, None]), ib[:, None].astype(float),
                  jb[:, None].astype(float), kb[:, None].astype(float), g, False)
    qg = wrap_to_pi(np.stack(np.broadcast_arrays(*e.q), axis=-1))
    Pg = np.stack(np.broadcast_arrays(*e.P), axis=-1)
    good = (np.broadcast_to(_reason(e), g.shape) == REASON_OK) & (e.rot_err <= _REACH_TOL_RAD)
    margin = np.minimum(np.abs(Pg[..., 0]), 2.0) * good - (~good)
    best = np.argmax(margin, axis=1)
    rows = np.arange(n)
    ok = good[rows, best]
    sel_q, sel_P = qg[rows, best], Pg[rows, best]
    for m in np.flatnonzero(~ok):
        # none closes with q1 fitted to q6 alone: Solve4Bar with the fold band's refit of
        # q1 for the 2R (`_fold_q1`, through `ik_branch`), judged on the pose itself
        qs, Ps, rs = ik_branch(robot, Tb[m][None], ib[m], jb[m], kb[m], q6=_Q6_GRID)
        F = fk(robot, qs)
        fine = (rs == REASON_OK) & (np.abs(F[:, :3, :3] - Tb[m, :3, :3]).max(axis=(1, 2))
                                    <= _REACH_TOL_RAD) \
            & (np.abs(F[:, :3, 3] - Tb[m, :3, 3]).max(axis=1) <= _REACH_TOL_M)
        if fine.any():
            c = int(np.argmax(np.where(fine, np.minimum(np.abs(Ps[:, 0]), 2.0), -1.0)))
            sel_q[m], sel_P[m], ok[m] = qs[c], Ps[c], True
    qf, Pf, rf = q[fix], P[fix], reason[fix]
    qf[ok], Pf[ok], rf[ok] = sel_q[ok], sel_P[ok], REASON_OK
    q[fix], P[fix], reason[fix] = qf, Pf, rf


def _fold_q1(robot: Robot, T, i, j, k, q, P, reason, fix, q6=None, rot=None) -> None:
    """Where the shoulder fold leaves q1 uncertain (`fold_width` > FOLD_FIT) and the planar 2R
    of eq. (10) came out clamped (at or past full stretch / fold), re-solve with q1 on a grid
    of the fold band (every member is the pose's q1 within the rounding of h2): an error
    delta of q1 moves the 2R's target by ~d4 delta (~1e-9 m), which no elbow at its own fold
    absorbs. Keep the grid q1 nearest the current one that closes the 2R unclamped, if one
    does (in place). With ``q6`` imposed (Solve4Bar, per row), a grid q1 must also keep the
    rotation residual within 1e-12 of the current one, ``rot``."""
    shape = reason.shape
    Tb = np.broadcast_to(T, shape + (4, 4))[fix]
    ib, jb, kb = (np.broadcast_to(x, shape)[fix].astype(float)[:, None] for x in (i, j, k))
    E = pose_components(Tb[:, None])
    zx, px, zy, py = E[0][2], E[0][3], E[1][2], E[1][3]
    p5x, p5y = px - robot.d6 * zx, py - robot.d6 * zy
    r2 = p5x * p5x + p5y * p5y
    h2 = r2 - robot.d4 * robot.d4
    blo, bhi = _beta_band(h2, _h2_noise(robot, np.sqrt(r2)), robot.d4)
    # at the fold itself (h2 - sig <= 0) the sign of beta2 is rounding too: both branches of
    # q1 meet there, and the band is [-bhi, bhi]
    blo = np.where(blo > 0.0, blo, -bhi)
    g = np.arctan2(p5y, p5x) + 0.5 * math.pi + ib * (blo + _FOLD_GRID[None, :] * (bhi - blo))
    q6b = None if q6 is None else np.broadcast_to(q6, shape)[fix][:, None]
    e = _ik_terms(robot, E, ib, jb, kb, q6b, False, q1_in=g)
    rg = np.broadcast_to(_reason(e), g.shape)
    m = np.broadcast_to(e.el_margin, g.shape)
    qg = wrap_to_pi(np.stack(np.broadcast_arrays(*e.q), axis=-1))
    Pg = np.stack(np.broadcast_arrays(*e.P), axis=-1)
    closed = (rg == REASON_OK) & (m >= 0.0)
    if rot is not None:
        rot0 = np.broadcast_to(rot, shape)[fix][:, None]
        closed &= np.broadcast_to(e.rot_err, g.shape) <= rot0 + 1e-12
    qf, Pf, rf = q[fix], P[fix], reason[fix]
    best = np.argmin(np.where(closed, np.abs(wrap_to_pi(g - qf[:, :1])), np.inf), axis=1)
    rows = np.arange(Tb.shape[0])
    ok = closed[rows, best]
    qf[ok], Pf[ok], rf[ok] = qg[rows, best][ok], Pg[rows, best][ok], REASON_OK
    q[fix], P[fix], reason[fix] = qf, Pf, rf


def fold_q1_for_q3(robot: Robot, T06: FloatArray, i: int, j: int, q3: float,
                   q6: float | None = None) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The member of the fold band of eq. (3) whose planar 2R has elbow angle |q3|. Next to
    the shoulder + elbow point every q1 of the band (the interval the rounding of h2 leaves
    q1 in; at the fold itself both signs of beta2) reproduces the pose to about rounding, q3
    turning like the square root of q1 there, so continuity, not the pose, tells them apart:
    q1 in the band solving 1 - c3(q1) = 1 - cos(q3) (eq. 10; linear in q1
    across the ~1e-7 rad band: secant from its ends, three steps, clipped to the band), on both
    elbow indices. Returns joints (2, 6) wrapped (k = 1 first), factors (2, 3), FK residual
    (2,) (max of position [m] and rotation entries; inf where unreachable)."""
    T = np.asarray(T06, dtype=float)
    E = pose_components(T[None])
    zx, px, zy, py = E[0][2], E[0][3], E[1][2], E[1][3]
    p5x, p5y = px - robot.d6 * zx, py - robot.d6 * zy
    r2 = p5x * p5x + p5y * p5y
    blo, bhi = _beta_band(r2 - robot.d4 * robot.d4, _h2_noise(robot, np.sqrt(r2)), robot.d4)
    blo = np.where(blo > 0.0, blo, -bhi)
    base = float((np.arctan2(p5y, p5x) + 0.5 * math.pi)[0])
    ends = sorted((base + i * float(blo[0]), base + i * float(bhi[0])))
    target = 1.0 - math.cos(q3)

    def f(g):
        g = np.asarray(g, dtype=float)[None, :]
        q6b = None if q6 is None else np.full(g.shape, float(q6))
        e = _ik_terms(robot, E, float(i), float(j), 1.0, q6b, False, q1_in=g)
        return np.broadcast_to(e.el_margin, g.shape)[0] - target

    xa, xb = ends
    fa, fb = f([xa, xb])
    x = xa
    for _ in range(3):
        if fb == fa:
            break
        x = min(max(xb - fb * (xb - xa) / (fb - fa), ends[0]), ends[1])
        fx = float(f([x])[0])
        xa, fa, xb, fb = xb, fb, x, fx
    g = np.array([[x, x]])
    kk = np.array([[1.0, -1.0]])
    q6b = None if q6 is None else np.full(g.shape, float(q6))
    e = _ik_terms(robot, E, float(i), float(j), kk, q6b, False, q1_in=g)
    q = wrap_to_pi(np.stack(np.broadcast_arrays(*e.q), axis=-1))[0]
    P = np.stack(np.broadcast_arrays(*e.P), axis=-1)[0]
    ok = np.broadcast_to(_reason(e), g.shape)[0] == REASON_OK
    F = fk(robot, q)
    res = np.maximum(np.abs(F[:, :3, 3] - T[:3, 3]).max(axis=1),
                     np.abs(F[:, :3, :3] - T[:3, :3]).max(axis=(1, 2)))
    return q, P, np.where(ok, res, np.inf)


def _closing_q6(robot: Robot, T06: np.ndarray, q1: float, q6_est: float,
                lengths: tuple[float, ...] | None = None) -> float | None:
    """At q5 = 0 the wrist point O4 = O5 + d5 (s6 x6 + c6 y6) moves on a circle as q6 turns;
    the planar 2R of eq. (10) closes while |O4 - O1|^2 - d4^2 lies in [(a2-a3)^2, (a2+a3)^2].
    Return the q6 nearest ``q6_est`` on the boundary that was crossed (alpha s6 + beta c6 =
    gamma, solved in closed form), or None. With ``lengths``, the q6 nearest ``q6_est`` at
    which the 2R's span |O3 - O1| is one of them (L^2 = a2^2 + a3^2 + 2 a2 a3 c3: the q6 of
    the 4-bar member with a given q3)."""
    x6, y6, z6, p = T06[:3, 0], T06[:3, 1], T06[:3, 2], T06[:3, 3]
    c = p - robot.d6 * z6 - np.array([0.0, 0.0, robot.d1])
    d5, d4 = robot.d5, robot.d4
    al, be = float(c @ x6), float(c @ y6)
    rho = math.hypot(al, be)
    if rho < 1e-15:
        return None
    base = float(c @ c) + d5 * d5 - d4 * d4
    best = None
    if lengths is None:
        lengths = (abs(robot.a2 + robot.a3), abs(robot.a2 - robot.a3))
    for L in lengths:
        g = (L * L - base) / (2.0 * d5)
        ratio = max(-1.0, min(1.0, g / rho))
        phi = math.atan2(al, be)
        for sgn in (1.0, -1.0):
            cand = phi + sgn * math.acos(ratio)
            d = abs(wrap_angle(cand - q6_est))
            if best is None or d < best[0]:
                best = (d, cand)
    return None if best is None else float(wrap_to_pi(best[1]))


def _near_q6(robot: Robot, T, i, j, k, q, P, reason, fix, h) -> None:
    """Where |s5| = ``h`` is small and the planar 2R still came out clamped at its fold, q6 of
    eq. (8) errs by ~eps / |s5|, and O4 = O5 + d5 (s6 x6 + c6 y6) turns with q6: an error that
    pushes O4 past full stretch. Take instead the q6 nearest eq. (8)'s at which O4 is exactly
    at the 2R's reach boundary (`_closing_q6`, closed form), if the rotation residual stays
    within the reach tolerance there (_REACH_TOL_RAD: ~|s5| |dq6|, so the pose counts
    as reachable on this branch, as at the single wrist singularity) and the 2R closes to
    within _NEAR_Q6_M (in place)."""
    shape = reason.shape
    Tb = np.broadcast_to(T, shape + (4, 4))[fix]
    ib, jb, kb = (np.broadcast_to(x, shape)[fix].astype(float) for x in (i, j, k))
    qf, Pf, rf = q[fix], P[fix], reason[fix]
    hb = np.broadcast_to(h, shape)[fix]
    # `_closing_q6` puts O4 on the 2R's reach sphere; with q5 != 0 and q6 moved, z1 . O4
    # leaves d4 by d5 |s5| |dq6| (~1e-11 m): the 2R may then clamp by a margin worth up to
    # _NEAR_Q6_M of position (a clamp by m of (1 - c3) moves O3 by ~|a2 a3| / (|a2| + |a3|) m)
    margin_tol = _NEAR_Q6_M * (abs(robot.a2) + abs(robot.a3)) / abs(robot.a2 * robot.a3)
    for n in range(Tb.shape[0]):
        q6c = _closing_q6(robot, Tb[n], float(qf[n, 0]), float(qf[n, 5]))
        if q6c is None or hb[n] * 2.0 * abs(math.sin(0.5 * (q6c - qf[n, 5]))) \
                > _REACH_TOL_RAD:
            continue
        e = _ik_terms(robot, pose_components(Tb[n]), ib[n], jb[n], kb[n], q6c, False)
        if int(_reason(e)) != REASON_OK or float(e.el_margin) < -margin_tol \
                or float(e.rot_err) > _REACH_TOL_RAD:
            continue
        qf[n] = wrap_to_pi(np.array([float(x) for x in e.q]))
        Pf[n] = [float(x) for x in e.P]
        rf[n] = REASON_OK
    q[fix], P[fix], reason[fix] = qf, Pf, rf


def _refine_clamped(robot: Robot, T, i, j, k, q, P, reason, e: IKTerms, done):
    """Re-solve, in place, the rows whose planar 2R came out clamped because an ill-conditioned
    q1 (shoulder fold: `_fold_q1`) or q6 (|s5| <= _NEAR_Q6_S5: `_near_q6`) put its target past
    full stretch; rows ``done`` (`_free_q6`) excepted. Returns the mask re-solved, or None."""
    refit = _fold_rows(e, reason, done)
    if refit.any():
        _fold_q1(robot, T, i, j, k, q, P, reason, refit)
    near = (np.broadcast_to(e.el_margin < 0.0, reason.shape)
            & np.broadcast_to(e.h <= _NEAR_Q6_S5, reason.shape)
            & ((reason == REASON_OK) | (reason == REASON_ELBOW)) & (P[..., 0] == 0.0))
    if done is not None:
        near &= ~done
    if near.any():
        _near_q6(robot, T, i, j, k, q, P, reason, near, e.h)
        refit = refit | near
    return refit if refit.any() else None


def _fold_rows(e: IKTerms, reason, done) -> NDArray[np.bool_]:
    """Rows for `_fold_q1`: q1 uncertain at the shoulder fold, the 2R clamped, reachable or
    out of the elbow's reach only, not re-solved by `_free_q6` (``done``)."""
    m = (np.broadcast_to(e.fold > FOLD_FIT, reason.shape)
         & np.broadcast_to(e.el_margin < 0.0, reason.shape)
         & ((reason == REASON_OK) | (reason == REASON_ELBOW)))
    return m if done is None else m & ~done


def ik(robot: Robot, T06: ArrayLike, tool: ArrayLike | None = None,
       branches: ArrayLike | None = None) -> IKSolution:
    """All IK solutions of poses ``T06`` (4, 4) or (N, 4, 4) on ``branches`` (default: the 8 of
    `BRANCHES`). With ``tool``, ``T06`` is the TCP pose and the flange pose is ``T @ inv(tool)``.
    Result shapes are (N, B, ...) (N = 1 for a single pose)."""
    T = _as_poses(T06)
    if T.ndim == 2:
        T = T[None]
    Tt = tool_matrix(tool)
    if Tt is not None:
        T = T @ np.linalg.inv(Tt)
    if branches is None:
        q, P, reason = ik_all(robot, T)
        br = BRANCHES
    else:
        br = np.asarray(branches, dtype=np.int8).reshape(-1, 3)
        q, P, reason = ik_branch(robot, T[:, None], br[:, 0], br[:, 1], br[:, 2])
    # the free-q6 rule of `_ik_terms`, on the returned members (q1 is the same per pose)
    p5 = T[:, :2, 3] - robot.d6 * T[:, :2, 2]
    r2 = np.einsum("ni,ni->n", p5, p5)
    lo, hi = _beta_band(r2 - robot.d4 ** 2, _h2_noise(robot, np.sqrt(r2)), robot.d4)
    free = np.abs(P[..., 1]) <= (np.abs(hi - lo) + 8.0 * _EPS + 0.5 * _REACH_TOL_RAD)[:, None]
    return IKSolution(q=q, P=P, reason=reason, indices=br, free_q6=free)


# branch axes first, poses last (contiguous inner loops): i (2,1,1,1), j (1,2,1,1), k (1,1,2,1)
_I = np.array([1.0, -1.0]).reshape(2, 1, 1, 1)
_J = np.array([1.0, -1.0]).reshape(1, 2, 1, 1)
_K = np.array([1.0, -1.0]).reshape(1, 1, 2, 1)


def _all_terms(robot: Robot, T: FloatArray, trig: bool) -> IKTerms:
    """`_ik_terms` of poses (N, 4, 4) on the 8 branches, ``reason`` added (2, 2, 2, N)."""
    e = _ik_terms(robot, pose_components(T), _I, _J, _K, None, trig)
    return e._replace(reason=np.broadcast_to(_reason(e), (2, 2, 2, T.shape[0])))


def _stacked(parts, N: int) -> FloatArray:
    """Arrays broadcastable to (2, 2, 2, N) -> (N, 8, len(parts)) (a transposed view)."""
    full = np.empty((len(parts), 2, 2, 2, N))
    for n, x in enumerate(parts):
        full[n] = x
    return full.reshape(len(parts), 8, N).transpose(2, 1, 0)


def ik_all(robot: Robot, T06: ArrayLike, trig: bool = False) -> BranchIK | BranchIKTrig:
    """All 8 branches of flange poses (N, 4, 4), in `BRANCHES` order: shapes (N, 8, 6),
    (N, 8, 3), (N, 8) (and (N, 8, 12) cos/sin with ``trig``), the same solutions as
    `ik_branch` on each branch. q1 is solved on 2 branches, q5, q6 on 4, q2..q4 on 8."""
    T = _as_poses(T06)
    N = T.shape[0]
    e = _all_terms(robot, T, trig)
    q = wrap_to_pi(_stacked(e.q, N))
    P = _stacked(e.P, N)
    reason = e.reason.reshape(8, N).T.astype(np.int8)
    fix = np.broadcast_to(e.exact_wrist, (2, 2, 2, N)).reshape(8, N).T & (reason == REASON_ELBOW)
    if fix.any():
        _free_q6(robot, T[:, None], BRANCHES[:, 0], BRANCHES[:, 1], BRANCHES[:, 2], q, P, reason,
                 fix)
    fe = e._replace(**{x: np.broadcast_to(getattr(e, x), (2, 2, 2, N)).reshape(8, N).T
                       for x in ("fold", "el_margin", "h")})
    refit = _refine_clamped(robot, T[:, None], BRANCHES[:, 0], BRANCHES[:, 1], BRANCHES[:, 2],
                            q, P, reason, fe, fix)
    if refit is not None:
        fix = fix | refit
    if not trig:
        return BranchIK(q, P, reason)
    CS = _stacked(e.c + e.s, N)
    if fix.any():  # the free-q6 rows were re-solved: their trig from their joints
        CS[fix] = np.concatenate([np.cos(q[fix]), np.sin(q[fix])], axis=-1)
    return BranchIKTrig(q, P, reason, CS)


def ik_all_terms(robot: Robot, T06: ArrayLike) -> IKTerms:
    """All 8 branches of flange poses (N, 4, 4) unstacked, for selection without copies: the
    `_ik_terms` (joints q1..q6, cos ``c`` and sin ``s`` of each, factors ``P``), each array
    broadcastable to (2, 2, 2, N) over (i, j, k, pose) (branch b of `BRANCHES` is
    ``[b // 4, b // 2 % 2, b % 2]``), and ``reason`` (2, 2, 2, N). Joints are not wrapped.
    Where the free-q6 rule of `ik_branch` applies (an exactly wrist-singular pose), every
    array comes from `ik_all`, so that both give the same solutions."""
    T = _as_poses(T06)
    N = T.shape[0]
    e = _all_terms(robot, T, True)
    if _refit_rows(e, e.reason).any():
        shape = (2, 2, 2, N)
        q, P, reason, CS = ik_all(robot, T, trig=True)
        cols = [a.transpose(2, 1, 0).reshape((a.shape[-1],) + shape) for a in (q, P, CS)]
        e = IKTerms(tuple(cols[0]), tuple(cols[1]), c=tuple(cols[2][:6]),
                    s=tuple(cols[2][6:]), reason=reason.T.reshape(shape))
    return e


def factors(robot: Robot, q: ArrayLike) -> FloatArray:
    """Jacobian factors (P1, P2, P3) of eq. (14) for joints (..., 6); shape (..., 3)."""
    q = np.asarray(q, dtype=float)
    q2, q3, q4 = q[..., 1], q[..., 2], q[..., 3]
    P1 = np.sin(q3)
    P2 = np.sin(q[..., 4])
    P3 = (robot.a2 * np.cos(q2) + robot.a3 * np.cos(q2 + q3)
          + robot.d5 * np.sin(q2 + q3 + q4)) / abs(robot.a2)
    return np.stack([P1, P2, P3], axis=-1)


def det_jacobian(robot: Robot, q: ArrayLike) -> FloatArray:
    """det J = |a2| a2 a3 P1 P2 P3, eq. (13), for joints (..., 6)."""
    P = factors(robot, q)
    return abs(robot.a2) * robot.a2 * robot.a3 * P[..., 0] * P[..., 1] * P[..., 2]


def classify(robot: Robot, q: ArrayLike, eps: ArrayLike = 0.0) -> NDArray[np.int8]:
    """Branch indices (i, j, k) of joints (..., 6) from the signs of the factors (Sec. II-B):
    ``i = sgn(-P3)`` (for a2 < 0), ``j = sgn(P2)``, ``k = sgn(P1)``. An index whose factor has
    ``|Pn| <= eps_n`` is undefined and returned as 0."""
    P = factors(robot, q)
    eps = np.broadcast_to(np.asarray(eps, dtype=float), (3,))
    sgn_a2 = -1.0 if robot.a2 < 0 else 1.0
    i = -np.sign(P[..., 2]) * -sgn_a2
    j = np.sign(P[..., 1])
    kk = np.sign(P[..., 0])
    out = np.stack([i, j, kk], axis=-1)
    undefined = np.abs(P[..., [2, 1, 0]]) <= eps[[2, 1, 0]]
    out[undefined] = 0
    return out.astype(np.int8)


def posture_names(i: int, j: int, k: int) -> tuple[str, str, str]:
    """Posture words for (i, j, k) (Figs. 2-4): shoulder left (i=1)/right (i=-1), wrist
    right (j=1)/left (j=-1), elbow up (i*k > 0)/down (i*k < 0)."""
    sh = {1: "left", -1: "right"}.get(int(i), "undefined")
    wr = {1: "right", -1: "left"}.get(int(j), "undefined")
    el = "undefined" if i * k == 0 else ("up" if i * k > 0 else "down")
    return sh, wr, el


def _rz(q: float) -> FloatArray:
    c, s = math.cos(q), math.sin(q)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def ik_reference(robot: Robot, T06: ArrayLike, i: int, j: int, k: int) -> FloatArray:
    """Eqs. (1)-(12) of the paper as printed, acos forms and all, for one reachable flange
    pose T06 (4, 4) on branch (i, j, k): joints (6,) [rad] in (-pi, pi]. The plain statement
    `ik_branch` (atan2 forms, clamping, vectorised) is tested against; raises ValueError
    where an acos argument leaves [-1, 1] (the pose is out of reach of that branch)."""
    T = np.asarray(T06, dtype=float)
    R06, p06 = T[:3, :3], T[:3, 3]
    a2, a3, d1, d4, d5, d6 = robot.a2, robot.a3, robot.d1, robot.d4, robot.d5, robot.d6
    al = robot.dh_alpha
    p05 = p06 - R06 @ np.array([0.0, 0.0, d6])  # (1)
    beta1 = math.atan2(p05[1], p05[0])  # (3)
    beta2 = math.acos(d4 / math.hypot(p05[0], p05[1]))
    q1 = beta1 + i * beta2 + math.pi / 2  # (2)
    s1, c1 = math.sin(q1), math.cos(q1)
    q5 = j * math.acos((p06[0] * s1 - p06[1] * c1 - d4) / d6)  # (6)
    R01 = _rz(q1) @ _rx(al[0])
    R16 = R01.T @ R06
    sg = math.copysign(1.0, math.sin(q5))
    q6 = math.atan2(-R16[2, 1] * sg, R16[2, 0] * sg)  # (7), (8)
    R15 = R16 @ (_rz(q6) @ _rx(al[5])).T
    p13 = (np.array([0.0, 0.0, -d4]) + R15 @ np.array([0.0, d5, 0.0])  # (9)
           + R16 @ np.array([0.0, 0.0, -d6]) + R01.T @ p06 + R01.T @ np.array([0.0, 0.0, -d1]))
    q3 = k * math.acos((p13 @ p13 - a2 * a2 - a3 * a3) / (2.0 * a2 * a3))  # (10)
    s3, c3 = math.sin(q3), math.cos(q3)
    den = a2 * a2 + a3 * a3 + 2.0 * a2 * a3 * c3
    q2 = math.atan2((-a3 * s3 * p13[0] + (a2 + a3 * c3) * p13[1]) / den,  # (11)
                    ((a2 + a3 * c3) * p13[0] + a3 * s3 * p13[1]) / den)
    R03 = R01 @ _rz(q2) @ _rx(al[1]) @ _rz(q3) @ _rx(al[2])
    R46 = _rz(q5) @ _rx(al[4]) @ _rz(q6) @ _rx(al[5])
    R34 = R03.T @ R06 @ R46.T
    q4 = math.atan2(R34[1, 0], R34[0, 0])  # (12)
    return wrap_to_pi(np.array([q1, q2, q3, q4, q5, q6]))
