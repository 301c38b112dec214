"""Kinematics of a calibrated arm: FK by the full DH product, its Jacobian, IK on all 8
branches (the nominal closed form, eqs. 1-12, refined by damped Newton steps), and the
calibrated analogues of the Jacobian factors P1..P3 (eqs. 13-14).

A calibrated arm is not exactly UR-like (its joints 2-4 are not exactly parallel), so the
closed form is exact only for the nominal arm; it serves as the seed of each branch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import kinematics as nom
from .angles import wrap_to_pi
from .calibration import Calibration

__all__ = [
    "IK_TOL_M",
    "IK_TOL_RAD",
    "REASON_NOT_REFINED",
    "REASON_TEXT",
    "CalibratedIK",
    "fk",
    "fk_frames",
    "fk_components",
    "jacobian",
    "det_jacobian",
    "factors",
    "classify",
    "pose_residual",
    "refine",
    "refine_one",
    "chain_constants",
    "corrected_seed",
    "ik",
    "factor_gradient_bounds",
    "epsilon",
]

FloatArray = NDArray[np.float64]

#: Refinement targets of `refine` [m] and [rad].
IK_TOL_M = 1e-12
IK_TOL_RAD = 1e-12
#: Reason code (beside kinematics.REASON_*): the nominal closed form reaches the pose on this
#: branch, the calibrated arm does not (the iteration ends on a fold, det J_cal = 0).
REASON_NOT_REFINED = 4
REASON_TEXT = dict(nom.REASON_TEXT)
REASON_TEXT[REASON_NOT_REFINED] = ("calibrated: no solution on this branch within tolerance "
                                   "(a fold of the calibrated arm, det J = 0)")
#: Rows computed at once by `fk_frames` and `refine` (long stacks by blocks: in cache, 2x
#: faster than all rows at once).
_CHUNK = 2048
#: Damped-Newton iterations at most (converged rows stop after 2-4).
_MAX_IT = 30
#: Iterations at most from a clamped seed (a pose out of the nominal arm's reach).
_FAR_IT = 8
#: Levenberg-Marquardt bias added to the damping 0.5*|e|^2 (Sugihara's rule): keeps steps
#: bounded where J loses rank, vanishes in effect at convergence (quadratic rate kept).
_BIAS = 1e-14
#: |product of the other two factors| below which a calibrated factor falls back to the
#: nominal one (near a double singularity the ratio of determinants says nothing).
_RATIO_FLOOR = 0.05


def fk_frames(cal: Calibration, q: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The chain of the DH product ``prod_t Rz(q_t + theta_t) Tz(d_t) Tx(a_t) Rx(alpha_t)``
    for joints (N, 6): axes ``Z`` (6, 3, N) and origins ``O`` (6, 3, N) of frames 0..5 (joint t
    turns about Z[t-1] through O[t-1]), and the flange pose ``E`` (3, 4, N) (columns x, y, z, p).
    Columns of the rotations, updated in place of a matrix product:
    ``X' = c X + s Y, W = -s X + c Y, p' = p + a X' + d Z, Y' = ca W + sa Z, Z' = -sa W + ca Z``
    (written into the outputs, few temporaries)."""
    q = np.asarray(q, dtype=float)
    N = q.shape[0]
    qt = q.T + cal.theta[:, None]  # (6, N)
    c_all, s_all = np.cos(qt), np.sin(qt)
    a, d, al = cal.a, cal.d, cal.alpha
    Zs = np.empty((6, 3, N))
    Os = np.empty((6, 3, N))
    E = np.empty((3, 4, N))
    Zs[0] = 0.0
    Zs[0, 2] = 1.0
    Os[0] = 0.0
    # joint 1 from the base frame (X, Y, Z the unit vectors, p = 0)
    c, s = c_all[0], s_all[0]
    ca, sa = math.cos(al[0]), math.sin(al[0])
    X = np.empty((3, N))
    Y = np.empty((3, N))
    X[0], X[1], X[2] = c, s, 0.0
    Y[0], Y[1], Y[2] = -ca * s, ca * c, sa
    Z = Zs[1]
    Z[0], Z[1], Z[2] = sa * s, -sa * c, ca
    p = Os[1]
    p[0], p[1], p[2] = a[0] * c, a[0] * s, d[0]
    tmp = np.empty((3, N))
    W = np.empty((3, N))
    Xn = np.empty((3, N))
    for t in range(1, 6):
        c, s = c_all[t], s_all[t]
        ca, sa = math.cos(al[t]), math.sin(al[t])
        np.multiply(X, c, out=Xn)
        np.multiply(Y, s, out=tmp)
        Xn += tmp
        np.multiply(Y, c, out=W)
        np.multiply(X, s, out=tmp)
        W -= tmp
        Zo, po = Zs[t], Os[t]
        pn = Os[t + 1] if t < 5 else E[:, 3]
        np.multiply(Xn, a[t], out=pn)
        pn += po
        if d[t] != 0.0:
            np.multiply(Zo, d[t], out=tmp)
            pn += tmp
        Zn = Zs[t + 1] if t < 5 else E[:, 2]
        np.multiply(Zo, ca, out=Zn)
        np.multiply(W, sa, out=tmp)
        Zn -= tmp
        np.multiply(W, ca, out=Y)
        np.multiply(Zo, sa, out=tmp)
        Y += tmp
        X, Xn = Xn, X
    E[:, 0] = X
    E[:, 1] = Y
    return Zs, Os, E


def _flange(cal: Calibration, q: FloatArray) -> FloatArray:
    """``fk_frames(cal, q)[2]`` (3, 4, N), by `_CHUNK` rows (in cache: about 2x faster)."""
    N = q.shape[0]
    if N <= _CHUNK:
        return fk_frames(cal, q)[2]
    E = np.empty((3, 4, N))
    for i in range(0, N, _CHUNK):
        E[..., i:i + _CHUNK] = fk_frames(cal, q[i:i + _CHUNK])[2]
    return E


def fk(cal: Calibration, q: ArrayLike, tool: ArrayLike | None = None) -> FloatArray:
    """Calibrated forward kinematics: joints (..., 6) -> T06 (..., 4, 4) (``T06 @ tool`` with a
    tool offset, see `kinematics.tool_matrix`)."""
    q = np.asarray(q, dtype=float)
    lead = q.shape[:-1]
    E = _flange(cal, q.reshape(-1, 6))
    T = np.zeros((E.shape[-1], 4, 4))
    T[:, :3, :] = np.moveaxis(E, -1, 0)
    T[:, 3, 3] = 1.0
    Tt = nom.tool_matrix(tool)
    if Tt is not None:
        T = T @ Tt
    return T.reshape(lead + (4, 4))


def jacobian(cal: Calibration, q: ArrayLike) -> FloatArray:
    """Geometric Jacobian (N, 6, 6) of the flange in the base frame: rows (v, omega), column t
    ``(Z_{t-1} x (p - O_{t-1}), Z_{t-1})``."""
    Zs, Os, E = fk_frames(cal, np.asarray(q, dtype=float).reshape(-1, 6))
    return _jacobian(Zs, Os, E)


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """a x b over axis -2 of (..., 3, N) arrays (component form: np.cross is ~3x slower here)."""
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0, :] = a[..., 1, :] * b[..., 2, :] - a[..., 2, :] * b[..., 1, :]
    out[..., 1, :] = a[..., 2, :] * b[..., 0, :] - a[..., 0, :] * b[..., 2, :]
    out[..., 2, :] = a[..., 0, :] * b[..., 1, :] - a[..., 1, :] * b[..., 0, :]
    return out


def _jacobian(Zs: FloatArray, Os: FloatArray, E: FloatArray) -> FloatArray:
    J = np.empty((Zs.shape[-1], 6, 6))
    J[:, :3, :] = _cross(Zs, E[:, 3][None] - Os).transpose(2, 1, 0)
    J[:, 3:, :] = Zs.transpose(2, 1, 0)
    return J


#: Hadamard ratio |det| / (product of the column norms) of the blocks of `_newton_step` under
#: which a row's step goes to LAPACK instead (near the wrist, shoulder or elbow set).
_HADAMARD_FLOOR = 1e-3
#: Rows under which `_newton_step` calls LAPACK at once (its ~30 array operations cost more
#: than one batched solve on a few rows: a continuation's blocks).
_BLOCKS_MIN = 128


def _newton_step(Zs: FloatArray, Os: FloatArray, E: FloatArray, e: FloatArray) -> FloatArray:
    """Newton's step ``dq = J^-1 e`` (N, 6) from the frames of `fk_frames` and the errors e
    (N, 6), by blocks: with ``J = [[A, B], [C, D]]`` (rows v, omega; columns joints 1-3, 4-6),
    ``D = [Z3 Z4 Z5]`` inverted by its adjugate (cross products of its columns), then the
    Schur complement ``S = A - B D^-1 C`` likewise: ``x1 = S^-1 (e_v - B D^-1 e_w)``,
    ``x2 = D^-1 (e_w - C x1)`` (det J = det D det S). About twice as fast as building J and
    calling `np.linalg.solve` on (N, 6, 6); rows where D or S is ill-conditioned (Hadamard
    ratio below `_HADAMARD_FLOOR`: near the wrist set, or the shoulder / elbow sets) are
    solved by LAPACK instead, and so are stacks of fewer than `_BLOCKS_MIN` rows."""
    if Zs.shape[-1] < _BLOCKS_MIN:
        return np.linalg.solve(_jacobian(Zs, Os, E), e[:, :, None])[..., 0]
    V = _cross(Zs, E[:, 3][None] - Os)  # (6, 3, N) the columns' linear parts
    Z3, Z4, Z5 = Zs[3], Zs[4], Zs[5]
    R = np.empty((3, 3, Zs.shape[-1]))  # rows of adj(D)
    R[0], R[1], R[2] = _cross(Z4, Z5), _cross(Z5, Z3), _cross(Z3, Z4)
    det_d = np.einsum("kn,kn->n", Z3, R[0])
    ok = np.abs(det_d) >= _HADAMARD_FLOOR  # the columns of D are unit vectors
    R /= np.where(ok, det_d, 1.0)
    ev = e.T
    M = np.einsum("ikn,jkn->ijn", R, Zs[:3])  # D^-1 C
    m = np.einsum("ikn,kn->in", R, ev[3:])  # D^-1 e_w
    S = V[:3] - np.einsum("ikn,ijn->jkn", V[3:], M)  # columns of S
    r = ev[:3] - np.einsum("ikn,in->kn", V[3:], m)
    A = np.empty((3, 3, Zs.shape[-1]))  # rows of adj(S)
    A[0], A[1], A[2] = _cross(S[1], S[2]), _cross(S[2], S[0]), _cross(S[0], S[1])
    det_s = np.einsum("kn,kn->n", S[0], A[0])
    norms = np.sqrt(np.einsum("jkn,jkn->jn", S, S)).prod(axis=0)
    ok &= np.abs(det_s) >= _HADAMARD_FLOOR * norms
    x1 = np.einsum("ikn,kn->in", A, r) / np.where(ok, det_s, 1.0)
    x2 = m - np.einsum("ijn,jn->in", M, x1)
    dq = np.concatenate([x1, x2]).T
    if not ok.all():
        bad = ~ok
        J = _jacobian(Zs[..., bad], Os[..., bad], E[..., bad])
        dq[bad] = np.linalg.solve(J, e[bad, :, None])[..., 0]
    return dq


def det_jacobian(cal: Calibration, q: ArrayLike) -> FloatArray:
    """det J of the calibrated arm for joints (..., 6) (eq. 13 on the nominal arm)."""
    q = np.asarray(q, dtype=float)
    return np.linalg.det(jacobian(cal, q)).reshape(q.shape[:-1])


def factors(cal: Calibration, q: ArrayLike) -> FloatArray:
    """Calibrated factors (P1, P2, P3) (..., 3) for joints (..., 6).

    ``Pn~ = det J_cal / (|a2| a2 a3 prod_{m != n} Pm)`` with the nominal Pm of eq. (14): Pn~
    = Pn on the nominal arm, and Pn~ crosses zero exactly where the calibrated det J does (next
    to, not on, the nominal Pn = 0) wherever the other two factors' product is at least
    ``2 * _RATIO_FLOOR``. Nearer a double singularity the ratio of determinants tells nothing
    (its error is of the order of the calibration over the other factors), and Pn~ blends
    linearly into the nominal Pn (reached at ``_RATIO_FLOOR``)."""
    q = np.asarray(q, dtype=float)
    r = cal.robot
    P = nom.factors(r, q)
    det = det_jacobian(cal, q)
    k = abs(r.a2) * r.a2 * r.a3
    out = P.copy()
    for n in range(3):
        others = np.prod(np.delete(P, n, axis=-1), axis=-1)
        w = np.clip(np.abs(others) / _RATIO_FLOOR - 1.0, 0.0, 1.0)
        safe = np.where(np.abs(others) >= _RATIO_FLOOR, others, 1.0)
        ratio = np.where(w > 0.0, det / (k * safe), P[..., n])
        out[..., n] = P[..., n] + w * (ratio - P[..., n])
    return out


def classify(cal: Calibration, q: ArrayLike, eps: ArrayLike = 0.0) -> NDArray[np.int8]:
    """Branch indices (i, j, k) of joints (..., 6) on the calibrated arm: the rule of
    `kinematics.classify` on the calibrated factors (0 where |Pn~| <= eps_n)."""
    P = factors(cal, q)
    eps = np.broadcast_to(np.asarray(eps, dtype=float), (3,))
    sgn_a2 = -1.0 if cal.robot.a2 < 0 else 1.0
    out = np.stack([np.sign(P[..., 2]) * sgn_a2, np.sign(P[..., 1]), np.sign(P[..., 0])],
                   axis=-1)
    out[np.abs(P[..., [2, 1, 0]]) <= eps[[2, 1, 0]]] = 0
    return out.astype(np.int8)


def _errors(E: FloatArray, Tg: FloatArray) -> FloatArray:
    """Pose error (N, 6) of flange entries E (3, 4, N) to goals Tg (3, 4, N): position
    difference and ``0.5 * sum_c x_c x g_c`` (= sin(angle) * axis of R^T R_goal)."""
    e = np.empty((E.shape[-1], 6))
    e[:, :3] = (Tg[:, 3] - E[:, 3]).T
    w = _cross(E[:, 0], Tg[:, 0]) + _cross(E[:, 1], Tg[:, 1]) + _cross(E[:, 2], Tg[:, 2])
    e[:, 3:] = 0.5 * w.T
    return e


def pose_residual(cal: Calibration, q: ArrayLike, T: ArrayLike, tool: ArrayLike | None = None
                  ) -> tuple[FloatArray, FloatArray]:
    """(position [m], orientation [rad]) distance of ``fk(cal, q, tool)`` to poses ``T``: the
    origin distance and the angle of R^T R_goal."""
    F = fk(cal, q, tool)
    T = np.asarray(T, dtype=float)
    dp = np.linalg.norm(F[..., :3, 3] - T[..., :3, 3], axis=-1)
    Rr = np.einsum("...ji,...jk->...ik", F[..., :3, :3], T[..., :3, :3])
    tr = np.clip((np.trace(Rr, axis1=-2, axis2=-1) - 1.0) * 0.5, -1.0, 1.0)
    vee = np.stack([Rr[..., 2, 1] - Rr[..., 1, 2], Rr[..., 0, 2] - Rr[..., 2, 0],
                    Rr[..., 1, 0] - Rr[..., 0, 1]], axis=-1)
    dr = np.arctan2(0.5 * np.linalg.norm(vee, axis=-1), tr)
    return dp, dr


def refine(cal: Calibration, T06: ArrayLike, q0: ArrayLike, tol_m: float = IK_TOL_M,
           tol_rad: float = IK_TOL_RAD, max_it: int = _MAX_IT
           ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.int8]]:
    """Damped Newton (Levenberg-Marquardt) on the calibrated FK: flange poses (M, 4, 4), seeds
    (M, 6) -> (q, position residual [m], orientation residual [rad], iterations), all (M, ...).

    Newton's step ``dq = J^-1 e`` first; a step that does not lower |e| is taken back and the
    row goes on with Levenberg-Marquardt, ``dq = (J^T J + m (0.5 |e|^2 + bias) I)^-1 J^T e``
    (Sugihara's damping, bounded where J loses rank), m raised tenfold at each refused step and
    lowered again after good ones. Rows stop once within tolerance (or m > 1e12: stuck).
    The residuals returned are measured at the returned joints, never claimed. Rows are
    independent: long stacks go by `_CHUNK` rows."""
    T06 = np.asarray(T06, dtype=float)
    M = T06.reshape(-1, 4, 4).shape[0]
    if M > _CHUNK:
        q0 = np.asarray(q0, dtype=float).reshape(-1, 6)
        T06 = T06.reshape(-1, 4, 4)
        parts = [refine(cal, T06[i:i + _CHUNK], q0[i:i + _CHUNK], tol_m, tol_rad, max_it)
                 for i in range(0, M, _CHUNK)]
        return tuple(np.concatenate([p[k] for p in parts]) for k in range(4))
    Tg_all = np.ascontiguousarray(np.moveaxis(T06.reshape(-1, 4, 4)[:, :3, :], 0, -1))
    q = np.array(q0, dtype=float, copy=True).reshape(-1, 6)
    M = q.shape[0]
    its = np.zeros(M, dtype=np.int8)
    res_m = np.empty(M)
    res_w = np.empty(M)
    act = np.arange(M)
    mult = np.ones(M)
    err_prev = np.full(M, np.inf)
    q_prev = q.copy()
    I6 = np.eye(6)
    prev = None  # the previous pass's rows, frames and errors (at q_prev)
    for it in range(max_it + 1):
        full = act.size == M  # every row still running (the first pass): no copies
        qa = q if full else q[act]
        Tg = Tg_all if full else Tg_all[..., act]
        Zs, Os, E = fk_frames(cal, qa)
        e = _errors(E, Tg)
        err = np.einsum("ij,ij->i", e, e)
        worse = err >= err_prev[act]
        if worse.any():  # take the step back (its frames from the previous pass) and damp more
            w_rows = act[worse]
            q[w_rows] = q_prev[w_rows]
            mult[w_rows] *= 10.0
            p_act, p_Zs, p_Os, p_E, p_e = prev
            at = np.searchsorted(p_act, w_rows)  # act only shrinks, in order
            Zs[..., worse], Os[..., worse], E[..., worse] = \
                p_Zs[..., at], p_Os[..., at], p_E[..., at]
            e[worse] = p_e[at]
            err[worse] = err_prev[w_rows]
        em = np.sqrt(e[:, 0] ** 2 + e[:, 1] ** 2 + e[:, 2] ** 2)
        ew = np.sqrt(e[:, 3] ** 2 + e[:, 4] ** 2 + e[:, 5] ** 2)
        res_m[act], res_w[act] = em, ew
        stop = ((em <= tol_m) & (ew <= tol_rad)) | (mult[act] > 1e12)
        if it == max_it or stop.all():
            break
        if stop.any():
            keep = ~stop
            act = act[keep]
            Zs, Os, E, e, err = Zs[..., keep], Os[..., keep], E[..., keep], e[keep], err[keep]
        prev = (act, Zs, Os, E, e)
        damp = mult[act] > 1.0
        if damp.any():  # rows whose Newton step was refused: Levenberg-Marquardt
            dq = np.empty((act.size, 6))
            nd = ~damp
            if nd.any():
                dq[nd] = _newton_step(Zs[..., nd], Os[..., nd], E[..., nd], e[nd])
            Jd = _jacobian(Zs[..., damp], Os[..., damp], E[..., damp])
            Jt = Jd.transpose(0, 2, 1)
            lam = (0.5 * err[damp] + _BIAS) * mult[act[damp]]
            A = Jt @ Jd
            A += lam[:, None, None] * I6
            dq[damp] = np.linalg.solve(A, Jt @ e[damp, :, None])[..., 0]
        else:  # plain Newton: J is square, and regular wherever the step lowers |e|
            dq = _newton_step(Zs, Os, E, e)
        if act.size == M:  # every row steps: no gathers
            err_prev[:] = err
            q_prev[:] = q
            q += dq
            its += 1
            np.maximum(mult * 0.5, 1.0, out=mult)
        else:
            err_prev[act] = err
            q_prev[act] = q[act]
            q[act] += dq
            its[act] += 1
            mult[act] = np.maximum(mult[act] * 0.5, 1.0)
    # e's rotation part is sin(angle) * axis: the angle itself where it is not small
    big = res_w > 1e-6
    if big.any():
        res_m[big], res_w[big] = pose_residual(cal, q[big], T06.reshape(-1, 4, 4)[big])
    return q, res_m, res_w, its


def chain_constants(cal: Calibration) -> tuple[tuple[float, ...], ...]:
    """The calibrated DH parameters as plain floats, per joint (theta, a, d, cos alpha,
    sin alpha): what `refine_one` needs, computed once per arm."""
    return tuple(zip(cal.theta.tolist(), cal.a.tolist(), cal.d.tolist(),
                     [math.cos(v) for v in cal.alpha], [math.sin(v) for v in cal.alpha],
                     strict=True))


def _frames_one(k: tuple, q) -> tuple[list, list, list]:
    """`fk_frames` of one joint vector in plain floats (no array overhead: ~10x faster for a
    single row), ``k`` from `chain_constants`: axes Z[t], origins O[t] (t = 0..5) and the
    flange columns (x, y, z, p)."""
    X, Y, Z, p = [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]
    Zs, Os = [], []
    for t in range(6):
        Zs.append(Z)
        Os.append(p)
        th, a, d, ca, sa = k[t]
        c, s = math.cos(q[t] + th), math.sin(q[t] + th)
        Xn = [c * X[0] + s * Y[0], c * X[1] + s * Y[1], c * X[2] + s * Y[2]]
        W = [c * Y[0] - s * X[0], c * Y[1] - s * X[1], c * Y[2] - s * X[2]]
        p = [p[0] + a * Xn[0] + d * Z[0], p[1] + a * Xn[1] + d * Z[1],
             p[2] + a * Xn[2] + d * Z[2]]
        Y = [ca * W[0] + sa * Z[0], ca * W[1] + sa * Z[1], ca * W[2] + sa * Z[2]]
        Z = [ca * Z[0] - sa * W[0], ca * Z[1] - sa * W[1], ca * Z[2] - sa * W[2]]
        X = Xn
    return Zs, Os, [X, Y, Z, p]


def _cross3(a, b) -> list:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _error_one(E: list, G: list) -> list:
    """`_errors` of one row: goal columns G (x, y, z, p)."""
    w = [0.0, 0.0, 0.0]
    for c in range(3):
        x = _cross3(E[c], G[c])
        w[0] += x[0]
        w[1] += x[1]
        w[2] += x[2]
    return [G[3][0] - E[3][0], G[3][1] - E[3][1], G[3][2] - E[3][2],
            0.5 * w[0], 0.5 * w[1], 0.5 * w[2]]


def refine_one(cal: Calibration, T06: ArrayLike, q0: ArrayLike, tol_m: float = IK_TOL_M,
               tol_rad: float = IK_TOL_RAD, max_it: int = _MAX_IT, consts: tuple | None = None
               ) -> tuple[FloatArray, float, float, int]:
    """`refine` of one flange pose (4, 4) from one seed (6,): the same iteration (Newton,
    Levenberg-Marquardt after a refused step) on plain floats, for `urik stream`'s rows as
    they arrive (``consts``: `chain_constants` of ``cal``, computed once). Returns (q (6,),
    position residual, orientation residual, iterations)."""
    k = chain_constants(cal) if consts is None else consts
    T = np.asarray(T06, dtype=float)
    G = [T[:3, 0].tolist(), T[:3, 1].tolist(), T[:3, 2].tolist(), T[:3, 3].tolist()]
    q = [float(v) for v in np.asarray(q0, dtype=float).reshape(6)]
    mult, err_prev, q_prev, prev = 1.0, math.inf, q, None
    its = 0
    for it in range(max_it + 1):
        Zs, Os, E = _frames_one(k, q)
        e = _error_one(E, G)
        err = sum(v * v for v in e)
        if err >= err_prev:  # take the step back (its frames kept) and damp more
            q = q_prev
            mult *= 10.0
            Zs, Os, E, e, err = prev
        em = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        ew = math.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5])
        if it == max_it or (em <= tol_m and ew <= tol_rad) or mult > 1e12:
            break
        pE = E[3]
        cols = []  # the columns of J, then J as one array (no per-entry assignment)
        for t in range(6):
            Z, o = Zs[t], Os[t]
            cols.append(_cross3(Z, [pE[0] - o[0], pE[1] - o[1], pE[2] - o[2]]) + Z)
        Jt = np.array(cols)  # J^T
        ev = np.array(e)
        if mult > 1.0:
            A = Jt @ Jt.T
            A[_DIAG6] += (0.5 * err + _BIAS) * mult
            dq = np.linalg.solve(A, Jt @ ev)
        else:
            dq = np.linalg.solve(Jt.T, ev)
        prev = (Zs, Os, E, e, err)
        err_prev, q_prev = err, q
        q = [a + b for a, b in zip(q, dq.tolist(), strict=True)]
        its += 1
        mult = max(mult * 0.5, 1.0)
    if ew > 1e-6:  # e's rotation part is sin(angle) * axis: the angle where it is not small
        em, ew = _residual_one(E, G)
    return np.array(q), em, ew, its


_DIAG6 = np.diag_indices(6)


def _residual_one(E: list, G: list) -> tuple[float, float]:
    """`pose_residual` of one row from its flange columns E and goal columns G (x, y, z, p),
    in plain floats: the origin distance and the angle of R^T R_goal."""
    dp = math.sqrt(sum((G[3][h] - E[3][h]) ** 2 for h in range(3)))
    # R^T R_goal [a][b] = E[a] . G[b]
    r = [[E[a][0] * G[b][0] + E[a][1] * G[b][1] + E[a][2] * G[b][2] for b in range(3)]
         for a in range(3)]
    tr = min(max((r[0][0] + r[1][1] + r[2][2] - 1.0) * 0.5, -1.0), 1.0)
    vee = math.sqrt((r[2][1] - r[1][2]) ** 2 + (r[0][2] - r[2][0]) ** 2
                    + (r[1][0] - r[0][1]) ** 2)
    return dp, math.atan2(0.5 * vee, tr)


def _inv_rigid(T: FloatArray) -> FloatArray:
    out = np.zeros_like(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ T[..., :3, 3, None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def corrected_seed(cal: Calibration, T06: ArrayLike, q0: ArrayLike, i: ArrayLike,
                   j: ArrayLike, k: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Better seeds (M, 6) on branches (i, j, k) for flange poses T06 (M, 4, 4): with the
    calibration's effect at the seed, ``C = T_nom(q0)^-1 T_cal(q0)``, the nominal closed form of
    ``T06 C^-1`` (the nominal pose that the calibrated arm turns into T06, to first order).
    Seeds 1e-2 rad off come 1e-4 rad close, and poses the calibrated arm reaches a little
    further than the nominal one get a seed. Returns the seeds and where the closed form reached
    the corrected pose (elsewhere the seed is ``q0``)."""
    T06 = np.asarray(T06, dtype=float)
    q = np.array(q0, dtype=float, copy=True)
    C = _inv_rigid(nom.fk(cal.robot, q)) @ fk(cal, q)
    qn, _, reason = nom.ik_branch(cal.robot, T06 @ _inv_rigid(C), i, j, k)
    ok = reason == nom.REASON_OK
    q[ok] = (q + wrap_to_pi(qn - q))[ok]  # the closed form wraps: keep the seed's turn
    return q, ok


@dataclass(frozen=True)
class CalibratedIK:
    """IK of a stack of poses on the calibrated arm, per branch.

    Shapes: ``q`` (N, B, 6) [rad] (the nominal closed-form solution refined on the calibrated
    FK, wrapped to (-pi, pi]); ``seed`` (N, B, 6) the nominal solution; ``res_m``, ``res_rad``
    (N, B) the true pose residuals; ``converged`` (N, B) residuals within (tol_m, tol_rad);
    ``same_branch`` (N, B): the refined joints classify (calibrated factors, `classify`) on the
    seed's branch (an index whose factor is within eps counts as kept); ``P`` (N, B, 3) the
    calibrated factors; ``reason`` (N, B): 0 where refined to tolerance, else the nominal
    closed form's reason (``kinematics.REASON_*``) or `REASON_NOT_REFINED` where the nominal
    reached it and the calibrated arm does not (a fold of the calibrated arm, where det J_cal
    = 0); ``indices`` (B, 3)."""

    q: FloatArray
    seed: FloatArray
    res_m: FloatArray
    res_rad: FloatArray
    converged: NDArray[np.bool_]
    same_branch: NDArray[np.bool_]
    P: FloatArray
    reason: NDArray[np.int8]
    indices: NDArray[np.int8]
    iterations: NDArray[np.int8]

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Refined to tolerance and still on its branch."""
        return self.converged & self.same_branch


def ik(cal: Calibration, T: ArrayLike, tool: ArrayLike | None = None,
       eps: ArrayLike = 0.0, tol_m: float = IK_TOL_M, tol_rad: float = IK_TOL_RAD
       ) -> CalibratedIK:
    """All 8 IK branches of TCP poses ``T`` (4, 4) or (N, 4, 4) on the calibrated arm: seeds
    from the nominal closed form (`kinematics.ik_all`), each refined by `refine`, vectorised
    over poses and branches."""
    T = np.asarray(T, dtype=float)
    if T.ndim == 2:
        T = T[None]
    Tt = nom.tool_matrix(tool)
    T06 = T @ np.linalg.inv(Tt) if Tt is not None else T
    N = T06.shape[0]
    q0, _, reason = nom.ik_all(cal.robot, T06)
    Tb = np.broadcast_to(T06[:, None], (N, 8, 4, 4)).reshape(-1, 4, 4)
    br = np.broadcast_to(nom.BRANCHES[None], (N, 8, 3)).reshape(-1, 3)
    seed, reached = corrected_seed(cal, Tb, q0.reshape(-1, 6), br[:, 0], br[:, 1], br[:, 2])
    # fully refined: what the nominal closed form reaches, directly or after the correction
    ok = (reason.reshape(-1) == nom.REASON_OK) | reached
    q = seed
    dp = np.empty(N * 8)
    dr = np.empty(N * 8)
    its = np.zeros(N * 8, dtype=np.int8)
    if ok.any():
        q[ok], dp[ok], dr[ok], its[ok] = refine(cal, Tb[ok], seed[ok], tol_m, tol_rad)
    far = ~ok  # clamped seeds (out of the nominal reach): a few steps, in case it reaches
    if far.any():
        q[far], dp[far], dr[far], its[far] = refine(cal, Tb[far], seed[far], tol_m, tol_rad,
                                                    max_it=_FAR_IT)
    q = wrap_to_pi(q).reshape(N, 8, 6)
    P = factors(cal, q)
    got = classify(cal, q, eps)
    same = np.all((got == nom.BRANCHES[None]) | (got == 0), axis=-1)
    conv = ((dp <= tol_m) & (dr <= tol_rad)).reshape(N, 8)
    code = np.where(conv, nom.REASON_OK,
                    np.where(reason == nom.REASON_OK, REASON_NOT_REFINED, reason)).astype(np.int8)
    return CalibratedIK(q=q, seed=q0, res_m=dp.reshape(N, 8), res_rad=dr.reshape(N, 8),
                        converged=conv, same_branch=same, P=P, reason=code,
                        indices=nom.BRANCHES, iterations=its.reshape(N, 8))


def factor_gradient_bounds(cal: Calibration, n_samples: int = 4000) -> FloatArray:
    """max |dPn~/dq_h| (3, 6) for eq. (17) on the calibrated arm: the nominal arm's analytic
    bounds (`tolerances.factor_gradient_bounds`), raised where central differences of the
    calibrated factors over a fixed joint sample (where Pn~ is the ratio of determinants) are
    larger. Deterministic (fixed seed)."""
    from .tolerances import factor_gradient_bounds as nominal_bounds

    G = nominal_bounds(cal.robot).copy()
    q = np.random.default_rng(17).uniform(-math.pi, math.pi, (n_samples, 6))
    P = nom.factors(cal.robot, q)
    h = 1e-6
    for n in range(3):
        others = np.abs(np.prod(np.delete(P, n, axis=-1), axis=-1))
        qs = q[others >= 2 * _RATIO_FLOOR]
        for t in range(6):
            dq = np.zeros(6)
            dq[t] = h
            g = (factors(cal, qs + dq)[:, n] - factors(cal, qs - dq)[:, n]) / (2 * h)
            G[n, t] = max(G[n, t], float(np.abs(g).max()) if g.size else 0.0)
    return G


def epsilon(cal: Calibration, fc: float | None = None, qdot_max: ArrayLike | None = None,
            eps: ArrayLike | None = None, eps_wrist: float | None = None):
    """`tolerances.epsilon` (eq. 17) with the calibrated arm's factor gradient bounds (``fc``
    None: the robot's controller rate)."""
    from dataclasses import replace

    from .tolerances import epsilon as nominal_epsilon

    tol = nominal_epsilon(cal.robot, fc, qdot_max, eps, eps_wrist)
    if eps is not None:
        return tol
    val = tuple(float(x) for x in factor_gradient_bounds(cal) @ np.asarray(tol.qdot_max) / tol.fc)
    return replace(tol, eps=val, source=tol.source + "; factor gradients of the calibrated arm")


def fk_components(cal: Calibration, q: ArrayLike, tool: ArrayLike | None = None) -> FloatArray:
    """`fk` as the entries (3, 4, N) of the top rows of T06 (or ``T06 @ tool``), the layout of
    `kinematics.fk_components`, for joints (N, 6)."""
    E = _flange(cal, np.asarray(q, dtype=float).reshape(-1, 6))
    Tt = nom.tool_matrix(tool)
    if Tt is None:
        return E
    out = np.empty_like(E)
    for c in range(4):
        out[:, c] = E[:, 0] * Tt[0, c] + E[:, 1] * Tt[1, c] + E[:, 2] * Tt[2, c]
    out[:, 3] += E[:, 3]
    return out
