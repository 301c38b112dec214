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
from typing import Final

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
#: |s5| below which q6 of eq. (8) is rounding noise: the exact wrist singularity.
_S5_EXACT = 1e-13
_Q6_GRID = np.linspace(-math.pi, math.pi, 24, endpoint=False)
_TWO_PI = 2.0 * math.pi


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
    """

    q: FloatArray
    P: FloatArray
    reason: NDArray[np.int8]
    indices: NDArray[np.int8]

    @property
    def valid(self) -> NDArray[np.bool_]:
        return self.reason == REASON_OK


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
) -> tuple:
    """Closed-form IK (eqs. 1-12) of flange poses ``T06`` (..., 4, 4) on branches (i, j, k)
    (arrays broadcast against ``T06.shape[:-2]``). With ``trig`` a fourth result holds
    (cos q1..q6, sin q1..q6), shape (..., 12), at no extra trigonometry.

    With ``q6`` given, q6 is not solved from eq. (8) but imposed, and q2, q3, q4 follow from the
    closure of the planar 3R (4-bar at q5 = 0): this is Solve4Bar of Algorithm 1.

    Returns ``(q, P, reason)`` of shapes (..., 6), (..., 3), (...).
    """
    T = _as_poses(T06)
    i = np.asarray(i, dtype=float)
    j = np.asarray(j, dtype=float)
    k = np.asarray(k, dtype=float)
    e = _ik_terms(robot, pose_components(T), i, j, k, q6, trig)
    q = wrap_to_pi(np.stack(np.broadcast_arrays(*e["q"]), axis=-1))
    P = np.stack(np.broadcast_arrays(*e["P"]), axis=-1)
    reason = np.broadcast_to(_reason(e), q.shape[:-1]).astype(np.int8)
    fix = None
    if e["exact_wrist"] is not None:
        fix = np.broadcast_to(e["exact_wrist"], reason.shape) & (reason == REASON_ELBOW)
        if fix.any():
            _free_q6(robot, T, i, j, k, q, P, reason, fix)
        else:
            fix = None
    if not trig:
        return q, P, reason
    # cos and sin of the six joints (..., 12) from what the solve already has
    CS = np.stack(np.broadcast_arrays(*e["c"], *e["s"]), axis=-1)
    if fix is not None:  # the free-q6 rows were re-solved: their trig from their joints
        CS[fix] = np.concatenate([np.cos(q[fix]), np.sin(q[fix])], axis=-1)
    return q, P, reason, CS


def _reason(e: dict, xp=np) -> NDArray:
    """Reason code of `_ik_terms` results (broadcast shape, not yet int8)."""
    return xp.where(e["bad_sh"], REASON_SHOULDER,
                    xp.where(e["bad_wr"], REASON_WRIST,
                             xp.where(e["bad_el"], REASON_ELBOW, REASON_OK)))


class _ScalarMath:
    """The numpy functions `_ik_terms` calls, on plain floats: the same closed form evaluated
    for one pose and one branch by `math` (~20x cheaper than numpy on a single pose)."""

    arctan2 = staticmethod(math.atan2)
    sqrt = staticmethod(math.sqrt)
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    abs = staticmethod(abs)
    maximum = staticmethod(max)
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


def ik_one(robot: Robot, T06: FloatArray, i: int, j: int, k: int, near: float = 0.05
           ) -> tuple[list[float], tuple[float, float, float], int] | None:
    """`ik_branch` of one flange pose (4, 4) on branch (i, j, k), the same lines (`_ik_terms`)
    evaluated in plain floats: ``(q (6,) wrapped, (P1, P2, P3), reason)``, equal to
    `ik_branch`'s to rounding. None where that equality cannot be promised to 1e-12 (some
    |Pn| < ``near``: joints ill-conditioned, and math's and numpy's sin/atan2 may differ by an
    ulp; or an inf): the caller then runs `ik_branch`."""
    try:
        e = _ik_terms(robot, T06[:3].tolist(), float(i), float(j), float(k), None, False,
                      _SCALAR)
    except (ValueError, OverflowError):
        return None
    P = e["P"]
    if not min(abs(P[0]), abs(P[1]), abs(P[2])) >= near:
        return None
    return [wrap_angle(x) for x in e["q"]], P, int(_reason(e, _SCALAR))


def pose_components(T: FloatArray) -> FloatArray:
    """The 12 entries of the top 3 rows of poses (..., 4, 4) as one contiguous (3, 4, ...)
    array: every entry is then a contiguous array over the poses (numpy's inner loops run
    ~5x faster on those than on the strided entries of the stacked matrices)."""
    return np.ascontiguousarray(np.moveaxis(T[..., :3, :], (-2, -1), (0, 1)))


def _ik_terms(robot: Robot, E: FloatArray, i, j, k, q6, trig: bool = True, xp=np) -> dict:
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
    q1 = xp.arctan2(p5y, p5x) + i * beta2 + 0.5 * math.pi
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
        exact_wrist = h < _S5_EXACT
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
    e = {"q": (q1, q2, q3, q4, q5, q6), "P": (s3, s5, P3), "bad_sh": bad_sh,
         "bad_wr": bad_wr, "bad_el": bad_el, "exact_wrist": exact_wrist}
    if trig:
        s23 = s2 * c3 + c2 * s3
        c4 = c234 * c23 + s234 * s23
        s4 = s234 * c23 - c234 * s23
        e["c"], e["s"] = (c1, c2, c3, c4, c5, c6), (s1, s2, s3, s4, s5, s6)
    return e


def _free_q6(robot: Robot, T, i, j, k, q, P, reason, fix) -> None:
    """At q5 = 0 exactly q6 is free (4-bar, Sec. III-B) and eq. (8) returns noise; where that
    noise leaves the planar 2R out of reach, take the q6 of a fixed grid that reaches the pose
    with the widest elbow margin (in place)."""
    shape = reason.shape
    Tb = np.broadcast_to(T, shape + (4, 4))[fix]
    ib, jb, kb = (np.broadcast_to(x, shape)[fix] for x in (i, j, k))
    n = Tb.shape[0]
    g = _Q6_GRID[None, :]
    qg, Pg, rg = ik_branch(robot, Tb[:, None], ib[:, None], jb[:, None], kb[:, None],
                           q6=np.broadcast_to(g, (n, g.shape[1])))
    margin = np.minimum(np.abs(Pg[..., 0]), 2.0) * (rg == REASON_OK) - (rg != REASON_OK)
    best = np.argmax(margin, axis=1)
    rows = np.arange(n)
    ok = rg[rows, best] == REASON_OK
    sel_q, sel_P = qg[rows, best], Pg[rows, best]
    qf, Pf, rf = q[fix], P[fix], reason[fix]
    qf[ok], Pf[ok], rf[ok] = sel_q[ok], sel_P[ok], REASON_OK
    q[fix], P[fix], reason[fix] = qf, Pf, rf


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
        return IKSolution(q=q, P=P, reason=reason, indices=BRANCHES)
    br = np.asarray(branches, dtype=np.int8).reshape(-1, 3)
    q, P, reason = ik_branch(robot, T[:, None], br[:, 0], br[:, 1], br[:, 2])
    return IKSolution(q=q, P=P, reason=reason, indices=br)


# branch axes first, poses last (contiguous inner loops): i (2,1,1,1), j (1,2,1,1), k (1,1,2,1)
_I = np.array([1.0, -1.0]).reshape(2, 1, 1, 1)
_J = np.array([1.0, -1.0]).reshape(1, 2, 1, 1)
_K = np.array([1.0, -1.0]).reshape(1, 1, 2, 1)


def _all_terms(robot: Robot, T: FloatArray, trig: bool) -> dict:
    """`_ik_terms` of poses (N, 4, 4) on the 8 branches, ``reason`` added (2, 2, 2, N)."""
    e = _ik_terms(robot, pose_components(T), _I, _J, _K, None, trig)
    e["reason"] = np.broadcast_to(_reason(e), (2, 2, 2, T.shape[0]))
    return e


def _stacked(parts, N: int) -> FloatArray:
    """Arrays broadcastable to (2, 2, 2, N) -> (N, 8, len(parts)) (a transposed view)."""
    full = np.empty((len(parts), 2, 2, 2, N))
    for n, x in enumerate(parts):
        full[n] = x
    return full.reshape(len(parts), 8, N).transpose(2, 1, 0)


def ik_all(robot: Robot, T06: ArrayLike, trig: bool = False) -> tuple:
    """All 8 branches of flange poses (N, 4, 4), in `BRANCHES` order: shapes (N, 8, 6),
    (N, 8, 3), (N, 8) (and (N, 8, 12) cos/sin with ``trig``), the same solutions as
    `ik_branch` on each branch. q1 is solved on 2 branches, q5, q6 on 4, q2..q4 on 8."""
    T = _as_poses(T06)
    N = T.shape[0]
    e = _all_terms(robot, T, trig)
    q = wrap_to_pi(_stacked(e["q"], N))
    P = _stacked(e["P"], N)
    reason = e["reason"].reshape(8, N).T.astype(np.int8)
    fix = np.broadcast_to(e["exact_wrist"], (2, 2, 2, N)).reshape(8, N).T & (reason == REASON_ELBOW)
    if fix.any():
        _free_q6(robot, T[:, None], BRANCHES[:, 0], BRANCHES[:, 1], BRANCHES[:, 2], q, P, reason,
                 fix)
    if not trig:
        return q, P, reason
    CS = _stacked(e["c"] + e["s"], N)
    if fix.any():  # the free-q6 rows were re-solved: their trig from their joints
        CS[fix] = np.concatenate([np.cos(q[fix]), np.sin(q[fix])], axis=-1)
    return q, P, reason, CS


def ik_all_terms(robot: Robot, T06: ArrayLike) -> dict:
    """All 8 branches of flange poses (N, 4, 4) unstacked, for selection without copies: the
    `_ik_terms` (joints q1..q6, cos ``c`` and sin ``s`` of each, factors ``P``), each array
    broadcastable to (2, 2, 2, N) over (i, j, k, pose) (branch b of `BRANCHES` is
    ``[b // 4, b // 2 % 2, b % 2]``), and ``reason`` (2, 2, 2, N). Joints are not wrapped.
    Where the free-q6 rule of `ik_branch` applies (an exactly wrist-singular pose), every
    array comes from `ik_all`, so that both give the same solutions."""
    T = _as_poses(T06)
    N = T.shape[0]
    e = _all_terms(robot, T, True)
    if (e["exact_wrist"] & (e["reason"] == REASON_ELBOW)).any():
        shape = (2, 2, 2, N)
        q, P, reason, CS = ik_all(robot, T, trig=True)
        cols = [a.transpose(2, 1, 0).reshape((a.shape[-1],) + shape) for a in (q, P, CS)]
        e = {"q": tuple(cols[0]), "P": tuple(cols[1]), "c": tuple(cols[2][:6]),
             "s": tuple(cols[2][6:]), "reason": reason.T.reshape(shape)}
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
