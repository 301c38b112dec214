"""Algorithm 1 on a calibrated arm: the nominal solution of a path, every row refined on its
branch on the calibrated FK (vectorised), and what the calibration changed (for the report)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from functools import partial

import numpy as np
from numpy.typing import NDArray

from . import calibrated as C
from .angles import wrap_angle, wrap_to_pi
from .calibration import Calibration
from .kinematics import REASON_OK, pose_components, tool_matrix
from .kinematics import factors as nominal_factors
from .report import runs
from .rotations import chordal_angle
from .solver import SolveOptions, Trajectory, flange_poses, solve
from .tolerances import STEP_MARGIN, Tolerances

__all__ = ["CalibratedPath", "RowRefiner", "WristDeviation", "not_refined_runs",
           "refine_trajectory"]

#: Every _STRIDE-th row of a regular run gets the corrected seed and a full refinement; the
#: rows between take the interpolated correction as seed (at most one Newton step on a smooth
#: run; 16 rather than 8 since the interpolation is cubic: `_rowwise` 0.93 -> 0.86 us/row on
#: the bench's 20k-row UR3 path, 1.83 -> 1.67 on pick_and_place; 32 is slower again).
_STRIDE = 16
#: |cubic - linear| interpolated correction [rad] over which a row takes the linear one
#: (`_interp_correction`; smooth runs differ by <= 1e-4 at the stride of 16).
_CUBIC_OFF = 1e-3
#: Iterations at most per row (a row still off after them is reported as not refined).
_MAX_IT = 8
#: |Pn| below which (or 4 eps_n) a row's calibrated factors are computed for the report.
_NEAR = 0.05
#: |Pn| a continuation must reach (or 2 eps_n) before Algorithm 1 may restart after it.
_CLEAR = 0.02
#: Good rows outside the singular windows a continuation runs past its trouble before
#: Algorithm 1 restarts from it.
_SETTLE = 8
#: Algorithm 1 restarts after a continuation only if the nominal rows this far ahead are all
#: reached and clear of the singular windows (else the continuation goes on).
_LOOKAHEAD = 64
#: Restarts of Algorithm 1 at most (a path crossing many singular sets).
_RESTARTS = 32
#: Rows of a continuation computed at once (`_continue_block`).
_BLOCK = 16
#: Passes of `_continue_block` over at most this many rows run `calibrated.refine_one`.
_FEW = 8
#: Trouble rows tested at once by `_drop_reproduced` at first, doubling (`_repair_once` stops
#: at the first one a continuation starts from).
_SCAN = 64

#: |sin q5| of the nominal rows under which trouble of the refined rows (a step over
#: qdot_max/f_c, a row off) is of the wrist kind (`_wrist_windows`).
_WRIST_NEAR = 0.2
#: Doublings at most of a wrist window's margin on each side of its trouble, and the margin's
#: largest value [rows].
_WIDEN = 6
_WIDEST = 512

FloatArray = NDArray[np.float64]


def _limits(cal: Calibration, tol: Tolerances) -> tuple[FloatArray, FloatArray]:
    """The step bound qdot_max/f_c and the second-difference bound qddot_max/f_c^2 per joint
    (each with `STEP_MARGIN`), as `report.analyse` checks them."""
    bound = np.asarray(tol.qdot_max) / tol.fc * (1.0 + STEP_MARGIN)
    qdd = np.asarray(tol.qddot_max if tol.qddot_max else cal.robot.qddot_max, dtype=float)
    return bound, qdd / (tol.fc * tol.fc) * (1.0 + STEP_MARGIN)


@dataclass(frozen=True)
class CalibratedPath:
    """A trajectory refined for a calibrated arm.

    ``traj``: joints refined on the calibrated FK, on the branches Algorithm 1 chose for the
    nominal arm (``P``: the calibrated factors); ``nominal_tcp_error``: how far the nominal
    solution would have put the real TCP (max position [m], orientation [rad] and their rows);
    ``not_refined``: rows (reached by the nominal arm) whose residual stayed above tolerance
    (rows out of the nominal reach that the calibrated arm reaches become reached; the others
    keep their nominal reason);
    ``branch_mismatch``: rows whose branch on the calibrated arm (the signs of its factors,
    ``traj.indices``) is not the one Algorithm 1 chose for the nominal arm (the calibrated
    singular sets are elsewhere: the real arm switches a few rows earlier or later)."""

    traj: Trajectory
    nominal_tcp_error: dict
    not_refined: NDArray[np.intp]
    residual: dict
    branch_mismatch: NDArray[np.intp]
    iterations_max: int
    refine_seconds: float
    restarts: int = 0
    wrist: WristDeviation | None = None
    #: the poses the output rows reach (the requested ones but in the wrist windows applied)
    T_reached: FloatArray | None = None

    def report(self, cal: Calibration) -> dict:
        """The ``calibration`` entry of report.json."""
        nr = self.not_refined
        return {
            "source": cal.source, "form": cal.form, "sha256": cal.sha256,
            "file_sha256": cal.file_sha256,
            **({"ros_hash": cal.ros_hash} if cal.ros_hash is not None else {}),
            "deltas": {k: v for k, v in cal.as_dict().items() if k.startswith("delta_")},
            "nominal_tcp_error": self.nominal_tcp_error,
            "refined_residual": self.residual,
            "tolerance": {"position": C.IK_TOL_M, "orientation": C.IK_TOL_RAD},
            "not_refined": {"count": int(nr.size), "rows": nr[:100].tolist()},
            "branch_mismatch": {"count": int(self.branch_mismatch.size),
                                "rows": self.branch_mismatch[:100].tolist()},
            "iterations_max": self.iterations_max,
            "restarts": self.restarts,
            "refine_seconds": self.refine_seconds,
            **({"wrist_deviation": self.wrist.summary()}
               if self.wrist is not None
               and (self.wrist.ranges or self.wrist.refused or self.wrist.trouble) else {}),
        }


def _max_at(x: FloatArray, mask: NDArray[np.bool_]) -> tuple[float, int | None]:
    if not mask.any():
        return 0.0, None
    v = np.where(mask, x, -np.inf)
    n = int(np.argmax(v))
    return float(v[n]), n


def _drop_reproduced(cal: Calibration, T06: FloatArray, q: FloatArray, ok: NDArray[np.bool_],
                     rows: NDArray[np.intp], memo: dict | None = None) -> NDArray[np.intp]:
    """Trouble rows (of `_repair_once`) without those a continuation would leave as they are:
    row r, refined from ``2 q[r-1] - q[r-2]`` (the continuation's seed), and row r + 1 from
    ``2 q[r] - q[r-1]``, both land within 1e-9 rad of the row-wise solution, which is within
    tolerance there (a step over the bound that the calibrated arm itself needs: the
    continuation would rejoin at r + 1 with nothing changed; `report.analyse` reports the
    step). One vectorised refinement for all of them instead of one per row. ``memo``
    (row -> (bytes of q[r-2 .. r+1], dropped)): the verdicts of earlier calls, kept while
    those four rows are unchanged (the next `_repair_once` of a path tests the same rows
    again, past a continuation that did not reach them)."""
    N = q.shape[0]
    cand = rows[(rows >= 2) & (rows < N - 1)]
    if cand.size == 0:
        return rows
    cand = cand[ok[cand - 1] & ok[cand - 2] & ok[cand] & ok[cand + 1]]
    if cand.size == 0:
        return rows
    drop = np.zeros(cand.size, dtype=bool)
    todo = np.ones(cand.size, dtype=bool)
    keys = None
    if memo is not None:
        keys = [q[r - 2:r + 2].tobytes() for r in cand.tolist()]
        for h, (r, key) in enumerate(zip(cand.tolist(), keys, strict=True)):
            got = memo.get(r)
            if got is not None and got[0] == key:
                drop[h], todo[h] = got[1], False
    new = cand[todo]
    if new.size:
        at = np.concatenate([new, new + 1])
        seed = 2.0 * q[at - 1] - q[at - 2]
        if at.size <= _FEW:  # a few rows: plain floats (a vector pass costs ~150 us)
            k = C.chain_constants(cal)
            one = [C.refine_one(cal, T06[r], seed[h], max_it=_MAX_IT, consts=k)
                   for h, r in enumerate(at.tolist())]
            qr = np.array([o[0] for o in one])
            rm, rr = np.array([o[1] for o in one]), np.array([o[2] for o in one])
        else:
            qr, rm, rr, _ = C.refine(cal, T06[at], seed, max_it=_MAX_IT)
        same = (rm <= C.IK_TOL_M) & (rr <= C.IK_TOL_RAD) \
            & (np.abs(qr - q[at]).max(axis=1) < 1e-9)
        drop[todo] = same[:new.size] & same[new.size:]
        if memo is not None:
            for h in np.flatnonzero(todo).tolist():
                memo[int(cand[h])] = (keys[h], bool(drop[h]))
    return np.setdiff1d(rows, cand[drop], assume_unique=True)


def _repair_once(cal: Calibration, T06: FloatArray, q: FloatArray, res_m: FloatArray,
                 res_r: FloatArray, its: NDArray[np.int8], tol: Tolerances, start: int,
                 q_nom: FloatArray | None = None, held: NDArray[np.bool_] | None = None,
                 memo: dict | None = None) -> tuple[int, bool] | None:
    """Continuation at the first trouble at or after row ``start``: a step over qdot_max/f_c, an
    acceleration over qddot_max that the nominal rows ``q_nom`` do not have (a row that moved
    onto the other root within the speed bound; the path's own corners are not trouble) or a
    row off tolerance (where the calibrated singular set is not where the nominal one is,
    the nominal rows seed the wrong side). From the last two good rows on, row by row, each
    seeded by the linear extrapolation of the two before it, until it meets the row-wise
    solution again (within 1e-9 rad) or has run `_SETTLE` good rows past the trouble, clear of
    the singular windows of both the calibrated and the nominal factors (|Pn| >= max(2 eps_n,
    `_CLEAR`): a restarted nominal Algorithm 1 must not switch again where the real arm has).
    Rows ``held`` (a wrist window's deviated rows, `_wrist_windows`) count as settled;
    ``memo``: `_drop_reproduced`'s verdicts, kept from call to call.
    In place; returns (last row continued, met again), or None when there is no trouble."""
    N = q.shape[0]
    bound = np.asarray(tol.qdot_max) / tol.fc
    eps = np.asarray(tol.eps)
    ok = (res_m <= C.IK_TOL_M) & (res_r <= C.IK_TOL_RAD)
    if held is not None:
        ok |= held
    a = max(start, 0)
    if N - a < 2:
        return None
    bad = np.zeros(N - a, dtype=bool)  # the step into row a counts (a restart's junction)
    if a >= 1:
        bad[:] = np.any(np.abs(q[a:] - q[a - 1:-1]) > bound, axis=1)
    else:
        bad[1:] = np.any(np.abs(q[1:] - q[:-1]) > bound, axis=1)
    # an acceleration over the bound: a row-wise solution that moved onto another root of the
    # calibrated IK within the speed bound (next to a calibrated singular set, where the two
    # roots meet): the later row of the second difference is the first wrong one
    if N >= 3 and q_nom is not None:
        acc = _limits(cal, tol)[1]
        b0 = max(a - 2, 0)  # the second differences ending at rows >= a
        qa, qna = q[b0:], q_nom[b0:]
        d2 = qa[2:] - 2.0 * qa[1:-1] + qa[:-2]
        d2n = qna[2:] - 2.0 * qna[1:-1] + qna[:-2]
        over = np.flatnonzero(np.any((np.abs(d2) > acc) & (np.abs(d2 - d2n) > acc), axis=1)) \
            + b0 + 2
        bad[over[over >= a] - a] = True
    bad |= ~ok[a:]
    if held is not None:  # their steps were checked when the window was built
        bad &= ~held[a:]
    # the first trouble row a continuation can start before, the candidates by chunks (the
    # test of `_drop_reproduced` is row by row: the rows after the first usable one are left
    # for the next call, after the continuation, instead of being tested at every call)
    cand = np.flatnonzero(bad) + a
    last = None
    c0, size = 0, _SCAN
    while last is None and c0 < cand.size:  # chunks of _SCAN rows, doubling
        rows = _drop_reproduced(cal, T06, q, ok, cand[c0:c0 + size], memo)
        c0, size = c0 + size, 2 * size
        while rows.size:
            n = int(rows[0])
            # the two rows before ``a`` are settled (a continuation's last ones): usable
            while n - 2 > a - 2 and n >= 2 and not (ok[n - 1] and ok[n - 2]):
                n -= 1
            if n >= 2 and n - 2 >= a - 2 and ok[n - 1] and ok[n - 2]:
                last = int(rows[0])
                break
            rows = rows[1:]  # no two good rows to start from: leave it as it is
    if last is None:
        return None
    clear = np.maximum(2.0 * eps, _CLEAR)  # clear of the calibrated and nominal windows
    st = {"m": n, "last": last, "good_run": 0, "end": None}

    def consume(raw, unw, rm, rr, it) -> bool:
        """The rows a pass of `_continue_block` settled, in order: into q; True once the
        continuation ends in them (met again, or settled), its rows after that not needed."""
        m, last, good_run = st["m"], st["last"], st["good_run"]
        conv = (rm <= C.IK_TOL_M) & (rr <= C.IK_TOL_RAD)
        calm = None  # needed only past the last row off tolerance
        for b in range(raw.shape[0]):
            rejoin = m > last and ok[m] and np.abs(raw[b] - q[m]).max() < 1e-9
            q[m] = unw[b]
            res_m[m], res_r[m], its[m] = rm[b], rr[b], it[b]
            ok[m] = conv[b]
            if rejoin:
                st["end"] = (m, True)
                return True
            if ok[m] and m > last and calm is None:  # the calibrated factors where needed
                calm = np.all(np.abs(nominal_factors(cal.robot, unw)) >= clear, axis=1)
                if calm.any():
                    calm[calm] = np.all(np.abs(C.factors(cal, unw[calm])) >= clear, axis=1)
            if ok[m] and m > last and calm[b]:
                good_run += 1
            else:
                good_run = 0
                if not ok[m]:
                    last = m
            if good_run >= _SETTLE:
                st["end"] = (m, False)
                return True
            m += 1
        st["m"], st["last"], st["good_run"] = m, last, good_run
        return False

    p = _BLOCK  # rows per pass of `_continue_block`, carried from block to block
    while st["m"] < N:
        p = _continue_block(cal, T06, q, st["m"], _BLOCK, p, consume)
        if st["end"] is not None:
            return st["end"]
    return N - 1, False


def _continue_block(cal: Calibration, T06: FloatArray, q: FloatArray, m0: int, K: int,
                    p: int | None = None, consume=None
                    ) -> int:
    """Rows m0 .. m0 + K - 1 of the row-by-row continuation of `_repair_once` (row m refined
    from ``2 q[m-1] - q[m-2]``, then unwrapped to ``q[m-1] + wrap(q_m - q[m-1])``), computed
    a block at a time: the rows not yet settled are refined at once from seeds built of the
    current estimates (at first the linear extrapolation of q[m0-2], q[m0-1]); the first of
    them is then exact, and each next one too as long as the estimates its seed was built of
    came back within 1e-9 rad (the same seed to 1e-9: the same root). At least one row per
    pass; a smooth stretch settles in two or three. ``p``: rows of the first pass (K by
    default); a pass whose first (exact) row stays off tolerance makes the next pass one row
    (its neighbours' estimates will not agree either: a speculative pass over them would cost
    its full iterations for nothing), one with rows off tolerance past the agreeing ones as
    many rows as agreed, then the passes double again. The rows settled by each pass go,
    in order, to ``consume(raw, unwrapped, res_m, res_r, iterations)`` (the joints as refined
    and unwrapped, the residuals, the iterations of rows m0 + acc ..); once it returns True
    the block ends there (the rows after it are not needed). Returns the pass size to go on
    with."""
    N = q.shape[0]
    K = min(K, N - m0)
    full = np.empty((K + 2, 6))  # q[m0-2], q[m0-1], then the rows' current estimates
    full[:2] = q[m0 - 2:m0]
    full[2:] = q[m0 - 1] + np.arange(1, K + 1)[:, None] * (q[m0 - 1] - q[m0 - 2])
    raw = np.empty((K, 6))
    rm = np.empty(K)
    rr = np.empty(K)
    it = np.zeros(K, dtype=np.int8)
    k = C.chain_constants(cal)
    acc = 0
    p = K if p is None else max(1, min(p, K))  # rows refined in a pass
    fresh = 0  # rows acc .. fresh - 1 have estimates from a refinement (not extrapolated)
    while acc < K:
        e = min(acc + p, K)
        seed = 2.0 * full[acc + 1:e + 1] - full[acc:e]
        if e - acc <= _FEW:  # a few rows: plain floats, no array overhead (the same iteration)
            one = [C.refine_one(cal, T06[m0 + r], seed[r - acc], max_it=_MAX_IT, consts=k)
                   for r in range(acc, e)]
            qr = np.array([o[0] for o in one])
            a, b = np.array([o[1] for o in one]), np.array([o[2] for o in one])
            c = np.array([o[3] for o in one], dtype=np.int8)
        else:
            qr, a, b, c = C.refine(cal, T06[m0 + acc:m0 + e], seed, max_it=_MAX_IT)
        u = np.empty_like(qr)
        prev = full[acc + 1]
        for h in range(qr.shape[0]):
            prev = u[h] = prev + wrap_to_pi(qr[h] - prev)
        agree = np.abs(u[:-1] - full[acc + 2:e + 1]).max(axis=1) < 1e-9
        n_new = 1 + int(np.argmin(agree)) if not agree.all() else qr.shape[0]
        sl = slice(acc, acc + n_new)
        raw[sl], rm[sl], rr[sl], it[sl] = qr[:n_new], a[:n_new], b[:n_new], c[:n_new]
        full[acc + 2:e + 2] = u  # settled rows, and better estimates for the others
        conv = (a <= C.IK_TOL_M) & (b <= C.IK_TOL_RAD)
        if not conv[0]:
            p = 1  # the exact row is off: so will its neighbours be
        elif not conv[n_new:].all():
            p = n_new  # rows off past the agreeing ones: speculate no further than they went
        elif n_new == qr.shape[0]:
            p = min(2 * p, K)
        elif e <= fresh:
            p = max(2, 2 * n_new)
        fresh = max(fresh, e)
        if consume(raw[sl], full[2 + acc:2 + acc + n_new], rm[sl], rr[sl], it[sl]):
            return p
        acc += n_new
    return p


def _interp_correction(at: NDArray[np.intp], kr: NDArray[np.intp], delta: FloatArray,
                       run: NDArray[np.intp]) -> FloatArray:
    """The correction ``q - q_nom`` (M, 6) at rows ``at`` from its values ``delta`` (K, 6) at
    the key rows ``kr`` (sorted; ``run``: their regular run's number; both ends of every run
    are key rows, so each row of ``at`` lies between two keys of its own run): the cubic
    Hermite between the two keys, slopes by the three-point differences of the keys of the same
    run (central inside a run, one-sided at its ends, the secant in a run of two keys). Exact
    for a quadratic: along a smooth run the seed is 1e-12 rad close where the linear one is
    1e-7 (the correction's curvature), so most rows converge in one Newton step or none."""
    K = kr.size
    x = kr.astype(float)
    m = np.zeros_like(delta)
    if K >= 2:
        h = np.diff(x)
        sec = (delta[1:] - delta[:-1]) / h[:, None]  # secants between keys i, i + 1
        same = run[1:] == run[:-1]  # keys i, i + 1 in the same run
        nxt = np.zeros(K, dtype=bool)
        nxt[:-1] = same
        prv = np.zeros(K, dtype=bool)
        prv[1:] = same
        mid = np.flatnonzero(nxt & prv)  # central: f' = (h0 s1 + h1 s0) / (h0 + h1)
        h0, h1 = h[mid - 1, None], h[mid, None]
        m[mid] = (h0 * sec[mid] + h1 * sec[mid - 1]) / (h0 + h1)
        two = np.zeros(K, dtype=bool)  # a run's first key with two more keys after it
        two[:-2] = nxt[:-2] & nxt[1:-1]
        first = np.flatnonzero(nxt & ~prv & two)  # f' = s0 + h0 (s0 - s1) / (h0 + h1)
        h0, h1 = h[first, None], h[first + 1, None]
        m[first] = sec[first] + h0 * (sec[first] - sec[first + 1]) / (h0 + h1)
        owt = np.zeros(K, dtype=bool)  # a run's last key with two more keys before it
        owt[2:] = prv[2:] & prv[1:-1]
        last = np.flatnonzero(prv & ~nxt & owt)  # f' = s1 + h1 (s1 - s0) / (h0 + h1)
        h0, h1 = h[last - 2, None], h[last - 1, None]
        m[last] = sec[last - 1] + h1 * (sec[last - 1] - sec[last - 2]) / (h0 + h1)
        lone = np.flatnonzero(nxt & ~prv & ~two)  # a run of two keys: the secant
        m[lone] = sec[lone]
        lone = np.flatnonzero(prv & ~nxt & ~owt)
        m[lone] = sec[lone - 1]
    # the Hermite cubic of each interval in Horner form, a0 + t (a1 + t (a2 + t a3)) with t
    # in [0, 1] (its coefficients once per interval, not per row)
    L = np.diff(x)[:, None]
    d0, d1, s0, s1 = delta[:-1], delta[1:], L * m[:-1], L * m[1:]
    dd = d1 - d0
    a = np.stack([d0, s0, 3.0 * dd - 2.0 * s0 - s1, -2.0 * dd + s0 + s1])
    i = np.searchsorted(kr, at) - 1
    t = ((at - x[i]) / L[i, 0])[:, None]
    a0 = a[0, i]
    out = a[3, i]
    out *= t
    out += a[2, i]
    out *= t
    out += a[1, i]
    out *= t
    out += a0
    # where the keys' corrections disagree (a key on another root: trouble the continuation
    # repairs) the cubic overshoots further than the line: the line there, as before. Cubic
    # minus line is t (1 - t) ((1 - t) (s0 - dd) - t (s1 - dd)), at most a quarter of
    # max |s - dd|: only the rows of the intervals where that can pass half the bound are
    # tested
    wide = np.maximum(np.abs(s0 - dd), np.abs(s1 - dd)).max(axis=1) > 2.0 * _CUBIC_OFF
    chk = np.flatnonzero(wide[i])
    if chk.size:
        lin = dd[i[chk]]
        lin *= t[chk]
        lin += a0[chk]
        far = np.abs(out[chk] - lin).max(axis=1) > _CUBIC_OFF
        out[chk[far]] = lin[far]
    return out


def not_refined_runs(cpath: CalibratedPath, tol: Tolerances) -> list[tuple[int, int, str]]:
    """The runs of ``cpath.not_refined`` with the singular set each is at (the factor of the
    output rows nearest zero relative to its eps: "elbow" P1, "wrist" P2, "shoulder" P3)."""
    N = cpath.traj.q.shape[0]
    mask = np.zeros(N, dtype=bool)
    mask[cpath.not_refined] = True
    P = cpath.traj.P  # (the calibrated factors near the singular windows)
    eps = np.maximum(np.asarray(tol.eps), 1e-12)
    out = []
    for a, b in runs(mask):
        h = int(np.argmin(np.abs(P[a:b + 1]).min(axis=0) / eps))
        out.append((int(a), int(b), ("elbow", "wrist", "shoulder")[h]))
    return out


def _unresolved(cal: Calibration, q: FloatArray, reached: NDArray[np.bool_], tol: Tolerances,
                trouble: tuple[tuple, ...]) -> list[tuple]:
    """The runs of ``trouble`` (`WristDeviation.trouble`: found on the row-wise
    refinement) that the output joints ``q`` still have: a row not ``reached``, a step over
    qdot_max/f_c or a second difference over qddot_max/f_c^2 in rows a - 1 .. b + 1 (the
    continuation or a restart of Algorithm 1 may have removed the others: no warning for
    those)."""
    bound, acc = _limits(cal, tol)
    N = q.shape[0]
    left = []
    for entry in trouble:
        a, b = entry[0], entry[1]
        lo, hi = max(a - 2, 0), min(b + 3, N)
        seg = q[lo:hi]
        bad = not reached[lo:hi].all()
        if seg.shape[0] >= 2:
            bad |= bool(np.any(np.abs(np.diff(seg, axis=0)) > bound))
        if seg.shape[0] >= 3:
            bad |= bool(np.any(np.abs(np.diff(seg, 2, axis=0)) > acc))
        if bad:
            left.append(entry)
    return left


def _anchor_start(cal: Calibration, T06: FloatArray, q: FloatArray, res_m: FloatArray,
                  res_r: FloatArray, its: NDArray[np.int8], start_q: FloatArray) -> None:
    """Rows 0 and 1 from the robot's measured joints ``start_q`` where they reach the first
    pose on the real arm (the arm at rest there): row 0 refined from them, row 1 from row 0.
    The nominal rows seed another root of the real arm's IK where the path starts in the
    nominal wrist window (the nominal q4/q6 there are off by the calibration over |sin q5|):
    row 0 then was a configuration far from the arm's (3 rad measured), or off. In place;
    `_repair_once` continues from these two rows where the next ones jump."""
    k = C.chain_constants(cal)
    q0, rm, rr, it = C.refine_one(cal, T06[0], start_q, max_it=_MAX_IT, consts=k)
    if not (rm <= C.IK_TOL_M and rr <= C.IK_TOL_RAD):
        return  # the start joints are not at the first pose: the branch nearest them stays
    q0 = start_q + wrap_to_pi(q0 - start_q)
    if np.abs(q0 - start_q).max() > 1e-6 or (np.abs(wrap_to_pi(q[0] - q0)).max() <= 1e-9
                                             and res_m[0] <= C.IK_TOL_M
                                             and res_r[0] <= C.IK_TOL_RAD):
        return  # (not the start joints' own configuration, or row 0 is it already)
    q1, rm1, rr1, it1 = C.refine_one(cal, T06[1], q0, max_it=_MAX_IT, consts=k)
    q[0], res_m[0], res_r[0], its[0] = q0, rm, rr, it
    q[1], res_m[1], res_r[1], its[1] = q0 + wrap_to_pi(q1 - q0), rm1, rr1, it1


def _first_row(cal: Calibration, T06: FloatArray, seed: FloatArray) -> FloatArray | None:
    """The real arm's joints at flange pose ``T06`` nearest the nominal row ``seed`` that did
    not refine (a path starting in the nominal wrist window, no start joints given: its
    q4/q6 split is off by the calibration over |sin q5|): refined from the seed with q4 and
    q6 turned against each other (and with each other) over the circle, or None."""
    k = C.chain_constants(cal)
    best, gap = None, np.inf
    for d in np.linspace(-np.pi, np.pi, 24, endpoint=False):
        for sign in (-1.0, 1.0):
            s = seed.copy()
            s[3] += d
            s[5] += sign * d
            qr, rm, rr, _ = C.refine_one(cal, T06, s, max_it=_MAX_IT, consts=k)
            if rm <= C.IK_TOL_M and rr <= C.IK_TOL_RAD:
                qr = seed + wrap_to_pi(qr - seed)
                g = float(np.abs(qr - seed).max())
                if g < gap:
                    best, gap = qr, g
    return best


def _rowwise(cal: Calibration, T06: FloatArray, traj: Trajectory, eps: FloatArray
             ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.int8]]:
    """Every row of ``traj`` refined on its branch at once (see `refine_trajectory`):
    (q, position residual, orientation residual, iterations)."""
    q_nom = traj.q
    N = q_nom.shape[0]
    nominal_ok = traj.reason == REASON_OK
    regular = nominal_ok & np.all(np.abs(traj.P) >= eps, axis=1) & ~traj.fourbar
    q = q_nom.copy()
    res_m = np.zeros(N)
    res_r = np.zeros(N)
    its = np.zeros(N, dtype=np.int8)
    # 1. every _STRIDE-th regular row (and each run's ends): corrected seed, full refinement
    key = regular & (np.arange(N) % _STRIDE == 0)
    edges = np.flatnonzero(np.diff(regular.astype(np.int8)))
    key[edges[regular[edges]]] = True
    key[edges[regular[edges + 1]] + 1] = True
    key[[0, -1]] = regular[[0, -1]]
    starts = regular.copy()  # the first row of each regular run (its run number: the cumsum)
    starts[1:] &= ~regular[:-1]
    if key.any():
        ind = traj.indices[key]
        s, _ = C.corrected_seed(cal, T06[key], q_nom[key], ind[:, 0], ind[:, 1], ind[:, 2])
        qk, res_m[key], res_r[key], its[key] = C.refine(cal, T06[key], s, max_it=_MAX_IT)
        q[key] = q_nom[key] + wrap_to_pi(qk - q_nom[key])
    # 2. the other rows (out of the nominal reach too: the calibrated arm may reach them from
    # the clamped seed): the correction q - q_nom interpolated between key rows (it varies
    # smoothly along a regular run: `_interp_correction`), the nominal row itself in singular
    # windows
    rows = np.flatnonzero(~key)
    if rows.size:
        qn = q_nom[rows]
        seed = qn.copy()
        kr = np.flatnonzero(key)
        if kr.size:
            inside = regular[rows]
            every = bool(inside.all())  # the usual case: no masks
            at = rows if every else rows[inside]
            corr = _interp_correction(at, kr, q[kr] - q_nom[kr], np.cumsum(starts)[kr])
            if every:
                seed += corr
            else:
                seed[inside] += corr
        qr, res_m[rows], res_r[rows], its[rows] = C.refine(cal, T06[rows], seed, max_it=_MAX_IT)
        q[rows] = qn + wrap_to_pi(qr - qn)
    return q, res_m, res_r, its


@dataclass(frozen=True)
class WristDeviation:
    """The wrist-kind deviation of a calibrated arm (`urik solve --calibration F
    --max-deviation D`): joints 2-4 of a real arm are not exactly parallel, so its wrist
    singular set is not the nominal one, and a path that crosses the nominal set admissibly
    (q4, q6 smooth) crosses the real one where it is not (the wrist unfolds): following the
    requested poses exactly there takes a q4/q6 swing far over qdot_max. In each such window
    the arm follows instead the nearest poses it reaches continuously (`_wrist_windows`).

    The shoulder set moves the same way (the real arm's wrist centre path passes where it
    has no solution on the branch, stuck on a fold): its windows are built alike.

    ``ranges``: (first row, last row, max TCP position deviation [m], max orientation
    deviation [rad], kind: "wrist" or "shoulder") of each window applied (position within D,
    orientation within ``max_rotation`` when one is given); ``refused``: the same for windows
    that needed more: their rows keep the exact, jumping solution and the analysis reports
    the steps; ``trouble``: (first row, last row, kind, *needs) of each run found without a D
    (no window is applied then: the rows jump, the run says how to avoid it), needs the
    (distance, turn) of the window at lever 1 and at the shortest lever (the least distance),
    empty where no smooth window was found; ``left``: those of them the output still has."""

    max_deviation: float | None
    ranges: tuple[tuple[int, int, float, float, str], ...] = ()
    refused: tuple[tuple[int, int, float, float, str], ...] = ()
    trouble: tuple[tuple, ...] = ()
    max_rotation: float | None = None
    #: the runs of ``trouble`` the output still has (`_unresolved`), with their needs: the
    #: ones the run warns of
    left: tuple[tuple, ...] = ()

    def summary(self) -> dict:
        def one(r):
            return {"start": r[0], "end": r[1], "reason": f"calibrated {r[4]}",
                    "max_distance": r[2], "max_orientation": r[3]}

        return {"max_deviation": self.max_deviation, "max_rotation": self.max_rotation,
                "rows": int(sum(r[1] - r[0] + 1 for r in self.ranges)),
                "max_distance": max((r[2] for r in self.ranges), default=0.0),
                "max_orientation": max((r[3] for r in self.ranges), default=0.0),
                "ranges": [one(r) for r in self.ranges],
                "refused": [one(r) for r in self.refused],
                "trouble": [{"start": a, "end": b, "kind": k,
                             "needs": [{"max_distance": dp, "max_orientation": dr}
                                       for dp, dr in needs]}
                            for a, b, k, *needs in self.trouble]}

    def merged(self, other: WristDeviation, offset: int) -> WristDeviation:
        """This record and ``other``'s (whose rows start at row ``offset``)."""
        def sh(rs):
            return tuple((a + offset, b + offset, *rest) for a, b, *rest in rs)

        return WristDeviation(self.max_deviation, self.ranges + sh(other.ranges),
                              self.refused + sh(other.refused),
                              self.trouble + sh(other.trouble), self.max_rotation)

    def before(self, row: int) -> WristDeviation:
        """This record without the windows and runs that start at ``row`` or later (a restart
        solves those rows again)."""
        def keep(rs):
            return tuple(r for r in rs if r[0] < row)

        return WristDeviation(self.max_deviation, keep(self.ranges), keep(self.refused),
                              keep(self.trouble), self.max_rotation)

    def events(self) -> list[dict]:
        """One ``deviated`` event per window applied (the rows are output rows)."""
        return [{"step": a, "kind": "deviated", "end": b, "input_rows": [a, b],
                 "count": b - a + 1, "reason": f"calibrated {k}", "max_distance": dp,
                 "max_orientation": dr} for a, b, dp, dr, k in self.ranges]


def _hermite(c0: FloatArray, d0: FloatArray, c1: FloatArray, d1: FloatArray, n: int
             ) -> FloatArray:
    """Cubic Hermite values (n, 6) at rows 1..n between value c0 / slope d0 (per row) at row 0
    and c1 / d1 at row n + 1."""
    L = n + 1
    u = np.arange(1, n + 1)[:, None] / L
    u2, u3 = u * u, u * u * u
    return ((2 * u3 - 3 * u2 + 1) * c0 + (u3 - 2 * u2 + u) * L * d0
            + (3 * u2 - 2 * u3) * c1 + (u3 - u2) * L * d1)


def _project5(cal: Calibration, seed: FloatArray, T06: FloatArray, n_it: int = 4,
              r_tcp: FloatArray | None = None, p_goal: FloatArray | None = None,
              lever: float = 1.0) -> FloatArray:
    """The joints nearest ``seed`` (M, 6) whose calibrated FK is nearest the flange poses T06
    (M, 4, 4) with the motion along one joint-space direction n held: Gauss-Newton in the
    5-dimensional complement of n (normal equations of ``W J B``, B an orthonormal basis of
    n-perp), ``n_it`` iterations. n is the weakest right-singular vector of ``W J`` at the seed
    row where it is weakest (the wrist crossing: the q4/q6 swing), the same for every row (the
    weakest direction of each row's own J would swap with another one away from the crossing,
    and the joints jump there); the pose error left is what the arm cannot do without the swing.

    The error is taken at the TCP (offset ``r_tcp`` (3,) in the flange frame, goals
    ``p_goal`` (M, 3)) when given, else at the flange; W weighs its orientation rows by
    ``lever`` [m/rad]: a short lever puts the error the swing leaves into orientation and
    keeps the TCP position (`_wrist_windows` chooses it). NaN where the complement loses rank
    (a double point)."""
    q = seed.copy()
    Tg = np.ascontiguousarray(np.moveaxis(T06[:, :3, :], 0, -1))
    if r_tcp is not None:
        Tg[:, 3] = p_goal.T

    def frames(q):
        Zs, Os, E = C.fk_frames(cal, q)
        if r_tcp is not None:  # the TCP's position in place of the flange's
            E = E.copy()
            E[:, 3] = E[:, 3] + np.einsum("ikn,k->in", E[:, :3], r_tcp)
        J = C._jacobian(Zs, Os, E)
        if lever != 1.0:
            J[:, 3:] *= lever
        return J, E

    J, _ = frames(q)
    w = int(np.argmin(np.linalg.svd(J, compute_uv=False)[:, 5]))  # the weakest row
    n = np.linalg.svd(J[w])[2][5]
    Bm = np.linalg.qr(np.column_stack([n, np.eye(6)]))[0][:, 1:6]  # (6, 5) orthonormal, _|_ n
    for _ in range(n_it):
        J, E = frames(q)
        e = C._errors(E, Tg)
        if lever != 1.0:
            e[:, 3:] *= lever
        JB = J @ Bm  # (M, 6, 5)
        try:
            y = np.linalg.solve(np.einsum("nki,nkj->nij", JB, JB),
                                np.einsum("nki,nk->ni", JB, e)[:, :, None])[..., 0]
        except np.linalg.LinAlgError:
            return np.full_like(q, np.nan)
        q += y @ Bm.T
    return q


#: The levers [m/rad] `_trade` tries: 10**-4 .. 10**3, by bisection of the exponent.
_LEVER_EXP = (-4.0, 3.0)
_LEVER_BISECT = 12


def _trade(attempt, first: tuple, D: float, R: float | None) -> tuple:
    """Position against orientation in a calibrated wrist window. The swing the window leaves
    out costs the TCP a deviation along the real arm's weakest direction, mostly a turn; the
    lever (how many metres a radian counts for in `_project5`) says how it splits. ``first``
    is the window at lever 1 (joints, max distance [m], max turn [rad]); where its distance is
    over D, the largest lever under 1 whose distance is within D (the least turn that keeps
    the TCP within D); where only its turn is over R, the smallest lever over 1 whose turn is
    within R. ``attempt(lever)`` gives a window or None (not smooth). Returns the window
    chosen, or the one nearest the bounds (the least distance, or the least turn within D)
    for the refusal to name."""
    qd, dp, dr = first
    if dp > D:
        lo, hi, fits = _LEVER_EXP[0], 0.0, (lambda g: g[1] <= D)
    elif R is not None and dr > R:
        lo, hi, fits = 0.0, _LEVER_EXP[1], (lambda g: g[2] <= R)
    else:
        return first
    small = dp > D  # search below 1 (keep the largest lever that fits) or above it
    end = attempt(10.0 ** (lo if small else hi))
    if end is None or not fits(end):  # no lever fits: the nearest one for the refusal
        return end if end is not None and (end[1] < dp if small else end[2] < dr) else first
    best = end
    for _ in range(_LEVER_BISECT):
        mid = 0.5 * (lo + hi)
        g = attempt(10.0 ** mid)
        if g is not None and fits(g):
            best = g
            lo, hi = (mid, hi) if small else (lo, mid)
        else:
            lo, hi = (lo, mid) if small else (mid, hi)
    return best


def _wrist_windows(cal: Calibration, T: FloatArray, T06: FloatArray, tool, q: FloatArray,
                   ok: NDArray[np.bool_], q_nom: FloatArray, P_nom: FloatArray,
                   reached: NDArray[np.bool_], tol: Tolerances, D: float | None,
                   first: int = 0, R: float | None = None, costs: list | None = None
                   ) -> tuple[NDArray[np.bool_], WristDeviation]:
    """The wrist-kind deviation (see `WristDeviation`) on the row-wise refinement ``q`` (on
    the nominal rows' branches; ``ok``: rows within tolerance), in place.

    Trouble (a step over qdot_max/f_c, a row off tolerance) where the nominal |sin q5| <
    `_WRIST_NEAR` is a wrist run; where the nominal |P3| < `_WRIST_NEAR` (and not the wrist's),
    a shoulder run, handled alike. Its window [a, b] extends by a margin L each side; in it
    the correction ``q - q_nom`` is the cubic Hermite between its values and slopes at rows
    a - 1 and b + 1 (exact rows), and the joints `_project5` of ``q_nom`` plus that: smooth,
    and as near the requested poses as the arm gets without the swing. L starts at the run's
    length and doubles (at most `_WIDEN` times) until every step of rows a - 2 .. b + 2 is
    within qdot_max/f_c and every second difference within qddot_max/f_c^2 (or within it of
    the nominal rows'), the margin at most `_WIDEST`. Applied where the TCP position deviation
    is within D; returns the rows replaced and the record. A window never holds a row the
    nominal arm does not reach (``reached`` False: `urik_cli.deviation` is for those); runs
    that start before row ``first`` are left alone (a restart's view of an earlier one).
    Without D the runs are only recorded (``trouble``); ``costs`` (runs (a, b, kind) found so,
    D None) gives them the (distance, turn) a window would cost instead, for the warning."""
    N = q.shape[0]
    bound, acc = _limits(cal, tol)
    held = np.zeros(N, dtype=bool)
    if N < 8:
        return held, WristDeviation(D, max_rotation=R)
    over = np.any(np.abs(np.diff(q, axis=0)) > bound, axis=1)
    bad = ~ok
    bad[1:] |= over
    bad[:-1] |= over
    near_w = np.abs(P_nom[:, 1]) < _WRIST_NEAR
    near = near_w | (np.abs(P_nom[:, 2]) < _WRIST_NEAR)  # (the shoulder set's: alike)
    todo = [(r0, r1, "wrist" if near_w[r0:r1 + 1].any() else "shoulder")
            for r0, r1 in runs(bad & near) if r0 >= first]
    if D is None and costs is None:
        return held, WristDeviation(None, trouble=tuple(todo), max_rotation=R)
    if costs is not None:
        todo = [tuple(c[:3]) for c in costs]
    if not todo:
        return held, WristDeviation(D, max_rotation=R)
    applied, refused, trouble = [], [], []
    Tt = tool_matrix(tool)
    r_tcp = None if Tt is None else Tt[:3, 3].copy()

    def attempt(a, b, seed, lever):
        """The window [a, b] at one lever: (joints, max TCP distance, max turn), or None where
        it is not smooth (a step or a second difference over the limits) or hits a double
        point."""
        qd = _project5(cal, seed, T06[a:b + 1], r_tcp=r_tcp, p_goal=T[a:b + 1, :3, 3],
                       lever=lever)
        if not np.isfinite(qd).all():
            return None
        seg = np.concatenate([q[a - 2:a], qd, q[b + 1:b + 3]])
        d2, d2n = np.diff(seg, 2, axis=0), np.diff(q_nom[a - 2:b + 3], 2, axis=0)
        if not (np.all(np.abs(np.diff(seg, axis=0)) <= bound)
                and np.all((np.abs(d2) <= acc) | (np.abs(d2 - d2n) <= acc))):
            return None
        dp, dr = C.pose_residual(cal, qd, T[a:b + 1], tool)
        return qd, float(dp.max()), float(dr.max())

    done = -1
    for r0, r1, kind in todo:
        if r0 <= done:
            continue
        L = min(max(r1 - r0 + 1, 8), _WIDEST)
        best = None
        last = None
        for _ in range(_WIDEN + 1):
            a, b = max(r0 - L, 2), min(r1 + L, N - 3)
            if (a, b) == last:
                break  # clamped at both ends of the path (or at the widest): no wider window
            last = (a, b)
            L = min(2 * L, _WIDEST)
            if not ok[a - 2:a].all() or not ok[b + 1:b + 3].all() \
                    or not reached[a - 2:b + 3].all():
                continue
            ca = q[a - 2:a] - q_nom[a - 2:a]  # the correction at rows a-2, a-1 ...
            cb = q[b + 1:b + 3] - q_nom[b + 1:b + 3]  # ... and b+1, b+2 (exact rows)
            seed = q_nom[a:b + 1] + _hermite(ca[1], ca[1] - ca[0], cb[0], cb[1] - cb[0],
                                             b - a + 1)
            got = attempt(a, b, seed, 1.0)
            if got is not None:
                best = (a, b, seed, *got)
                break
        if D is None:  # no window applied: what one would cost, for the warning
            needs = () if best is None else (
                best[4:], (attempt(best[0], best[1], best[2], 10.0 ** _LEVER_EXP[0]) or
                           (None, *best[4:]))[1:])
            trouble.append((r0, r1, kind, *needs))
            continue
        if best is None:  # no smooth window: the continuation and the analysis handle it
            done = last[1] if last is not None else r1
            continue
        a, b, seed, qd, dp, dr = best
        qd, dp, dr = _trade(partial(attempt, a, b, seed), (qd, dp, dr), D, R)
        if dp <= D and (R is None or dr <= R):
            q[a:b + 1] = qd
            held[a:b + 1] = True
            applied.append((a, b, dp, dr, kind))
        else:
            refused.append((a, b, dp, dr, kind))
        done = b
    return held, WristDeviation(D, tuple(applied), tuple(refused), tuple(trouble),
                                max_rotation=R)


def refine_trajectory(cal: Calibration, T: FloatArray, traj: Trajectory, tol: Tolerances,
                      tool=None, opts: SolveOptions | None = None,
                      max_deviation: float | None = None,
                      max_rotation: float | None = None) -> CalibratedPath:
    """Refine a nominal Algorithm 1 solution ``traj`` of TCP poses ``T`` (N, 4, 4) for the
    calibrated arm ``cal``.

    Each reached row is seeded on its own branch. Outside the singular windows (|Pn| >= eps_n)
    every `_STRIDE`-th row by `calibrated.corrected_seed` (the nominal closed form of the pose
    corrected by the calibration's effect at the nominal row), the rows between by the
    nominal row plus the correction interpolated between those; inside the windows by the
    nominal row itself (the closed form is not smooth there; the 4-bar rows keep their
    extrapolated q6 this way). `calibrated.refine` then runs on the rows at once. Refined
    joints keep the nominal row's turn (the difference is wrapped); where a step still exceeds
    qdot_max/f_c or a row stays off, `_repair_once` continues row by row from the last good
    rows; where that continuation does not meet the row-wise solution again (the calibrated
    arm crossed its singular set elsewhere, onto another branch), Algorithm 1 (``opts``)
    restarts after it from the branch nearest its last row, and so on. Where the path crosses
    the nominal wrist set and the real arm's exact rows jump, the wrist windows of
    `_wrist_windows` replace them (within ``max_deviation`` [m] of the TCP position and, when
    given, ``max_rotation`` [rad] of its orientation; `WristDeviation`) before that.
    `report.analyse` with the calibrated FK then checks every step."""
    t0 = time.perf_counter()
    T06 = flange_poses(T, tool)
    N = traj.q.shape[0]
    eps = np.asarray(tol.eps)
    nominal_ok = traj.reason == REASON_OK
    part = traj
    q = np.empty((N, 6))
    res_m = np.zeros(N)
    res_r = np.zeros(N)
    its = np.zeros(N, dtype=np.int8)
    ind0 = traj.indices.copy()
    qn0 = traj.q.copy()  # the nominal rows (Algorithm 1's, restarts included)
    P0 = traj.P.copy()
    reason0 = traj.reason.copy()
    fb0 = traj.fourbar.copy()
    s0 = 0
    restarts = 0
    held = np.zeros(N, dtype=bool)
    wrist = WristDeviation(max_deviation, max_rotation=max_rotation)
    T_arr = np.asarray(T, dtype=float)
    memo: dict = {}  # `_drop_reproduced`'s verdicts
    passes: list[tuple] = []  # (first row, q, ok, q_nom, P_nom) of the passes with trouble
    while True:
        sl = slice(s0, N)
        q[sl], res_m[sl], res_r[sl], its[sl] = _rowwise(cal, T06[sl], part, eps)
        if s0 == 0 and N >= 2:
            ok_first = res_m[0] <= C.IK_TOL_M and res_r[0] <= C.IK_TOL_RAD
            if opts is not None and opts.start_q is not None:
                _anchor_start(cal, T06, q, res_m, res_r, its,
                              np.asarray(opts.start_q, dtype=float))
            elif not ok_first and part.reason[0] == REASON_OK:
                got = _first_row(cal, T06[0], q[0])
                if got is not None:
                    _anchor_start(cal, T06, q, res_m, res_r, its, got)
        ind0[sl], P0[sl], reason0[sl], fb0[sl] = part.indices, part.P, part.reason, part.fourbar
        qn0[sl] = part.q
        # the wrist windows of this pass's rows (views: in place; after a restart, the rows
        # Algorithm 1 solved again)
        ok0 = (res_m[sl] <= C.IK_TOL_M) & (res_r[sl] <= C.IK_TOL_RAD)
        seen = max((r[1] for r in wrist.ranges + wrist.refused + wrist.trouble), default=-1)
        h, w = _wrist_windows(cal, T_arr[sl], T06[sl], tool, q[sl], ok0, qn0[sl], P0[sl],
                              nominal_ok[sl], tol, max_deviation, first=max(seen + 1 - s0, 0),
                              R=max_rotation)
        held[sl] |= h
        wrist = wrist.merged(w, s0)
        if w.trouble:  # (the row-wise rows the warning's window costs are computed on)
            passes = [p for p in passes if p[0] < s0] + [
                (s0, q[sl].copy(), ok0.copy(), qn0[sl].copy(), P0[sl].copy())]
        s = s0
        while True:
            got = _repair_once(cal, T06, q, res_m, res_r, its, tol, s, qn0, held, memo)
            if got is None:
                break
            m, met = got
            s = m + 1
            ahead = slice(m + 1, min(m + 1 + _LOOKAHEAD, N))
            calm = bool(np.all(traj.reason[ahead] == REASON_OK)) and bool(
                np.all(np.abs(traj.P[ahead]) >= np.maximum(2.0 * eps, _CLEAR)))
            if not met and calm and opts is not None and m < N - 1 and restarts < _RESTARTS:
                break  # Algorithm 1 again from row m + 1, on the branch nearest q[m]
        if got is None or got[1] or opts is None or got[0] >= N - 1 or restarts >= _RESTARTS:
            break
        m = got[0]
        restarts += 1
        s0 = m + 1
        held[s0:] = False  # those rows are solved again: their windows are built again
        wrist = wrist.before(s0)
        part = solve(cal.robot, T[s0:], replace(opts, start_indices=None,
                                                 start_q=tuple(float(v) for v in q[m]),
                                                 start_source="calibrated continuation"),
                     tool)
    # calibrated factors where they matter: near the singular windows (elsewhere they differ
    # from the nominal ones by the calibration, far from zero)
    P = P0
    near = np.any(np.abs(P0) < np.maximum(4.0 * eps, _NEAR), axis=1)
    if near.any():
        P[near] = C.factors(cal, q[near])
    # how far the nominal solution puts the real TCP
    E = C.fk_components(cal, traj.q, tool)
    G = pose_components(np.asarray(T, dtype=float))
    D = E - G
    D *= D
    dp = np.sqrt(D[0, 3] + D[1, 3] + D[2, 3])
    dr = chordal_angle(D[:, :3].sum(axis=(0, 1)))
    pos, at_p = _max_at(dp, nominal_ok)
    rot, at_r = _max_at(dr, nominal_ok)
    nominal = {"position": pos, "orientation": rot, "position_row": at_p,
               "orientation_row": at_r}
    ok = (res_m <= C.IK_TOL_M) & (res_r <= C.IK_TOL_RAD)
    not_refined = np.flatnonzero(nominal_ok & ~ok & ~held)
    # reached by the real arm (the wrist windows' rows: within the deviation reported)
    reason = np.where(ok | held, REASON_OK, reason0).astype(np.int8)
    if wrist.trouble:  # the runs the output still has (no D given), with what a window
        # would cost there, on the row-wise rows of the pass that found them
        cost = {}
        for a, b, kind in _unresolved(cal, q, reason == REASON_OK, tol, wrist.trouble):
            p0, qp, okp, qnp, Pp = max((p for p in passes if p[0] <= a), key=lambda p: p[0])
            _, w = _wrist_windows(cal, T_arr[p0:], T06[p0:], tool, qp, okp, qnp, Pp,
                                  nominal_ok[p0:], tol, None, R=max_rotation,
                                  costs=[(a - p0, b - p0, kind)])
            cost[(a, b)] = (a, b, kind, *w.trouble[0][3:])
        wrist = replace(wrist, trouble=tuple(cost.get(t[:2], t) for t in wrist.trouble),
                        left=tuple(cost.values()))
    ok &= ~held
    # the branch each row is on, on the calibrated arm: the signs of its factors (Sec. II-B),
    # the nominal row's index where a factor is within eps (undefined there)
    sgn_a2 = -1.0 if cal.robot.a2 < 0 else 1.0
    got = np.stack([np.sign(P[:, 2]) * sgn_a2, np.sign(P[:, 1]), np.sign(P[:, 0])], axis=1)
    got[np.abs(P[:, [2, 1, 0]]) < eps[[2, 1, 0]]] = 0
    got = got.astype(np.int8)
    indices = np.where(got != 0, got, ind0).astype(np.int8)
    mismatch = np.flatnonzero(np.any(indices != traj.indices, axis=1))
    counted = (ok | nominal_ok) & ~held  # the wrist windows' rows: their deviation reported
    residual = {"position": float(res_m[counted].max()) if counted.any() else 0.0,
                "orientation": float(res_r[counted].max()) if counted.any() else 0.0}
    dt = time.perf_counter() - t0
    n_held = int(held.sum())
    notes = traj.notes + (f"calibrated arm ({cal.source}): {N - not_refined.size - n_held} of "
                          f"{N} rows refined to 1e-12 m / 1e-12 rad on the calibrated FK; "
                          f"Algorithm 1 restarted {restarts} time(s) after a calibrated singular "
                          "crossing",)
    if n_held:
        s = wrist.summary()
        kinds = "/".join(sorted({r[4] for r in wrist.ranges}, key=("wrist", "shoulder").index))
        notes += (f"calibrated {kinds}: {n_held} row(s) in {len(wrist.ranges)} window(s) follow "
                  f"the nearest poses the real arm reaches continuously (its {kinds} set is not "
                  f"the nominal one): TCP off by {s['max_distance']:.3g} m, "
                  f"{s['max_orientation']:.3g} rad at most (--max-deviation {max_deviation:g}"
                  + ("" if max_rotation is None
                     else f", --max-rotation-deviation {max_rotation:g}") + ")",)
    T_reached = None
    if n_held:
        T_reached = np.array(T, dtype=float, copy=True)
        T_reached[held] = C.fk(cal, q[held], tool)
    new = replace(traj, q=q, P=P, reason=reason, indices=indices, fourbar=fb0,
                  solve_seconds=traj.solve_seconds + dt, notes=notes)
    return CalibratedPath(new, nominal, not_refined, residual, mismatch, int(its.max(initial=0)),
                          dt, restarts, wrist, T_reached)


class RowRefiner:
    """The calibrated step of `urik stream`: each nominal row refined on its branch on the
    calibrated FK as it arrives, seeded by the nominal row plus the previous row's correction
    (``q_cal - q_nom`` varies slowly along a path; the first row, or one after a row not
    refined, by `calibrated.corrected_seed`). Factors and branch indices as in
    `refine_trajectory`: the calibrated factors near the singular windows, the branch read
    from their signs (the nominal index where a factor is within eps)."""

    def __init__(self, cal: Calibration, eps, step_bound=None, accel_bound=None,
                 start_q=None) -> None:
        self.cal = cal
        self.eps = np.asarray(eps, dtype=float)
        self._corr: FloatArray | None = None
        self._sgn_a2 = -1.0 if cal.robot.a2 < 0 else 1.0
        self._k = C.chain_constants(cal)
        #: `follow`: qdot_max/f_c and qddot_max/f_c^2 per joint, the last two rows given out,
        #: continuing or not
        self._bound = None if step_bound is None else [float(b) for b in step_bound]
        self._accel = [math.inf] * 6 if accel_bound is None else [float(a) for a in accel_bound]
        self._last: list[list[float]] = []
        self._continuing = False
        self._restarted = False  # Algorithm 1 restarted in this continuation already
        #: the robot's measured joints: the first row where they reach its pose (at rest)
        self._start = None if start_q is None else np.asarray(start_q, dtype=float)

    def follow(self, T06: FloatArray, q_nom, ind, P, reached: bool
               ) -> tuple[FloatArray | None, tuple[int, int, int], FloatArray, bool, bool]:
        """`step`, continued on the real arm where the nominal row does not serve (as
        `refine_trajectory`'s `_repair_once` does): where the nominal arm does not reach the
        pose (``reached`` False; the real arm's reach is not the nominal one), its refined row
        is off or steps over qdot_max/f_c from the last row (the real arm's singular sets are
        not the nominal ones) or accelerates over qddot_max (it landed on another root of the
        real arm's IK, within the step bound), the row refined from ``2 q[n-1] - q[n-2]`` if it
        is within the pose's tolerance, the step and the acceleration bounds; back on the
        nominal rows where they meet it again (1e-6 rad). -> (joints or None: neither serves,
        indices, factors, refined, restart: True where the continuation is clear of the
        singular windows and the nominal rows do not meet it: Algorithm 1 should restart from
        it)."""
        if self._start is not None:  # the first row: from the start joints (`_anchor_start`)
            q0, self._start = self._start, None
            qr, rm, rr, _ = C.refine_one(self.cal, np.asarray(T06, dtype=float), q0,
                                         max_it=_MAX_IT, consts=self._k)
            qr = q0 + wrap_to_pi(qr - q0)
            if rm <= C.IK_TOL_M and rr <= C.IK_TOL_RAD and np.abs(qr - q0).max() <= 1e-6:
                Pc = C.factors(self.cal, qr)
                self._last = [qr.tolist(), qr.tolist()]  # (at rest)
                return qr, self._indices(Pc, ind), Pc, True, False
        got = self.step(T06, q_nom, ind, P) if reached else None
        if got is not None and not got[3]:
            got = None
        last = self._last
        restart = False
        if len(last) == 2 and self._bound is not None:
            prev, v = last[1], [a - b for a, b in zip(last[1], last[0])]
            lim = tuple(zip(self._bound, self._accel))

            def within(q) -> bool:  # (plain floats: this runs on every row)
                for x, p, dp, (b, acc) in zip(q, prev, v, lim):
                    d = wrap_angle(x - p)
                    if not (abs(d) <= b and abs(d - dp) <= acc):
                        return False
                return True

            if self._continuing or got is None or not within(got[0].tolist()):
                qr, rm, rr, _ = C.refine_one(self.cal, np.asarray(T06, dtype=float),
                                             2.0 * np.array(prev) - last[0], max_it=_MAX_IT,
                                             consts=self._k)
                qr = prev + wrap_to_pi(qr - prev)
                ok = rm <= C.IK_TOL_M and rr <= C.IK_TOL_RAD and within(qr.tolist())
                met = got is not None and bool(np.abs(wrap_to_pi(got[0] - qr)).max() < 1e-6)
                if ok and not met:
                    Pc = C.factors(self.cal, qr)
                    got = (qr, self._indices(Pc, ind), Pc, True)
                    self._continuing = True
                    # (once per continuation: a restart whose rows do not meet it either
                    # would be redone at every row)
                    restart = reached and not self._restarted and bool(
                        np.all(np.abs(Pc) >= np.maximum(2.0 * self.eps, _CLEAR)))
                    self._restarted |= restart
                else:
                    self._continuing = self._restarted = False
        if got is None:
            self._last = []
            return None, tuple(int(v) for v in ind), np.asarray(P, dtype=float), False, False
        q = got[0].tolist()
        if last:  # (the turn of the last row)
            q = [p + wrap_angle(x - p) for x, p in zip(q, last[-1])]
        last.append(q)
        if len(last) > 2:
            del last[0]
        return got[0], got[1], got[2], True, restart

    def _indices(self, Pc: FloatArray, ind) -> tuple[int, int, int]:
        got = [np.sign(Pc[2]) * self._sgn_a2, np.sign(Pc[1]), np.sign(Pc[0])]
        near = np.abs(Pc[[2, 1, 0]]) < self.eps[[2, 1, 0]]
        return tuple(int(ind[h]) if near[h] or got[h] == 0 else int(got[h]) for h in range(3))

    def step(self, T06: FloatArray, q_nom, ind, P) -> tuple[FloatArray, tuple[int, int, int],
                                                           FloatArray, bool]:
        """Flange pose (4, 4), the nominal row's joints, indices and factors -> (joints,
        indices, factors, refined to 1e-12 m / 1e-12 rad)."""
        cal = self.cal
        qn = np.asarray(q_nom, dtype=float)
        T = np.asarray(T06, dtype=float)[None]
        if self._corr is None:
            seed, _ = C.corrected_seed(cal, T, qn[None], np.array([ind[0]]),
                                       np.array([ind[1]]), np.array([ind[2]]))
        else:
            seed = (qn + self._corr)[None]
        qr, rm, rr, _ = C.refine_one(cal, T[0], seed[0], max_it=_MAX_IT, consts=self._k)
        ok = bool(rm <= C.IK_TOL_M and rr <= C.IK_TOL_RAD)
        q = qn + wrap_to_pi(qr - qn)
        self._corr = q - qn if ok else None
        Pc = np.asarray(P, dtype=float)
        eps = self.eps
        if np.any(np.abs(Pc) < np.maximum(4.0 * eps, _NEAR)):
            Pc = C.factors(cal, q)
        got = [np.sign(Pc[2]) * self._sgn_a2, np.sign(Pc[1]), np.sign(Pc[0])]
        near = np.abs(Pc[[2, 1, 0]]) < eps[[2, 1, 0]]
        out = tuple(int(ind[h]) if near[h] or got[h] == 0 else int(got[h]) for h in range(3))
        return q, out, Pc, ok
