"""Solver strategies over a pose path: Algorithm 1 (``switch``), fixed branch (ref. [1],
``fixed``) and all-solutions nearest (Algorithm 2, ``nearest``).

The fast path of Algorithm 1 evaluates the current branch vectorised over a chunk of poses and
drops into a short sequential loop only inside singular windows (|Pn| < eps_n) or unreachable
stretches, where the 8 branches of a small block of poses are precomputed at once.
`solve_reference` is the straightforward per-pose implementation, kept as the test oracle.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import defaults
from .angles import unwrap, wrap_angle, wrap_to_pi
from .errors import OptionError, opt
from .kinematics import (
    BRANCHES,
    REASON_OK,
    _closing_q6,
    branch_index,
    classify,
    fk,
    fold_q1_for_q3,
    ik_all,
    ik_all_terms,
    ik_branch,
    s5_fold_error,
    tool_matrix,
)
from .robots import HOME_Q, Robot
from .tolerances import Tolerances

__all__ = [
    "STRATEGIES",
    "SELECTIONS",
    "SolveOptions",
    "Trajectory",
    "flange_poses",
    "solve",
    "solve_reference",
    "choose_start",
    "unwrap_joints",
    "window_step",
]

STRATEGIES = ("switch", "fixed", "nearest")
SELECTIONS = ("predicted", "previous")
_TWO_PI = 2.0 * math.pi
_CHUNK = 8192  # poses per vectorised pass (bounds memory on long paths)
_BLOCK = 64  # poses per all-branch block inside a singular window
_TIE = 1e-12  # chordal distances this close count as equal (nearest, Algorithm 2)
#: Largest error of q6 from eq. (8), as a fraction of one step's joint budget qdot_max / f_c,
#: that the regular solve may leave; beyond it the 4-bar step takes over (`fourbar_eps`).
_Q6_STEP_FRACTION = 1e-2
#: q3 error [rad] below which the fold-family pick (`_Walker.on_fold_band`) is skipped
_Q3_NOISE = 1e-10


@dataclass(frozen=True)
class SolveOptions:
    """How to solve a path.

    ``strategy``: "switch" (Algorithm 1), "fixed" (ref. [1]) or "nearest" (Algorithm 2).
    ``select``: candidate choice inside singular windows: "predicted" (nearest the joints linearly
    extrapolated from the last two samples; keeps the trajectory differentiable when a crossing
    falls between samples) or "previous" (the paper's literal criterion, nearest q_prev).
    ``history``: M >= 2 past samples the 4-bar step extrapolates q6 from (polynomial of degree M-1).
    ``start_indices`` / ``start_q``: start posture (see `choose_start`).
    """

    tol: Tolerances
    strategy: str = defaults.STRATEGY
    select: str = defaults.SELECT
    history: int = defaults.HISTORY
    start_indices: tuple[int, int, int] | None = None
    start_q: tuple[float, ...] | None = None
    start_source: str = ""

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise OptionError(f"unknown strategy '{self.strategy}'",
                              fix=f"use one of {', '.join(STRATEGIES)}")
        if self.select not in SELECTIONS:
            raise OptionError(f"unknown selection '{self.select}'",
                              fix=f"use one of {', '.join(SELECTIONS)}")
        if self.history < 2:
            raise OptionError(f"{opt('history')} must be >= 2 (M of Sec. III-B), got "
                              f"{self.history}")
        if self.start_indices is not None and (
            len(self.start_indices) != 3 or any(v not in (-1, 1) for v in self.start_indices)
        ):
            raise OptionError(f"start indices must be three of -1/1, got {self.start_indices}",
                              fix=f"e.g. {opt('start_indices')}=1,-1,1")


@dataclass(frozen=True)
class Trajectory:
    """A solved joint path. Shapes: ``q`` (N, 6) [rad], unwrapped (continuous across ±pi);
    ``indices`` (N, 3) int8 (i, j, k); ``P`` (N, 3); ``reason`` (N,) int8 (0 = reached);
    ``fourbar`` (N,) bool (4-bar step, Alg. 1 lines 10-13)."""

    q: NDArray[np.float64]
    indices: NDArray[np.int8]
    P: NDArray[np.float64]
    reason: NDArray[np.int8]
    fourbar: NDArray[np.bool_]
    strategy: str
    select: str
    start_indices: tuple[int, int, int]
    start_note: str
    solve_seconds: float
    notes: tuple[str, ...] = field(default=())


def tool_inverse(tool: ArrayLike | None) -> NDArray[np.float64] | None:
    """inv(T_tool) (4, 4) of a tool offset (see `kinematics.tool_matrix`), None without one."""
    Tt = tool_matrix(tool)
    return None if Tt is None else np.linalg.inv(Tt)


def flange_poses(T: ArrayLike, tool: ArrayLike | None) -> NDArray[np.float64]:
    """TCP poses (N, 4, 4) -> flange poses T06 = T_tcp inv(T_tool)."""
    T = np.asarray(T, dtype=float)
    inv = tool_inverse(tool)
    return T if inv is None else T @ inv


def choose_start(robot: Robot, T0: NDArray[np.float64], opts: SolveOptions
                 ) -> tuple[tuple[int, int, int], str]:
    """Start branch: ``start_indices``, else the branch of ``start_q`` (measured joints), else the
    reachable branch nearest the robot's home configuration."""
    if opts.start_indices is not None:
        src = opts.start_source or "--start-indices"
        return tuple(int(v) for v in opts.start_indices), f"start indices given ({src})"
    q8, _, r8 = ik_all(robot, T0[None])
    q8, r8 = q8[0], r8[0]
    if opts.start_q is not None:
        ref = np.asarray(opts.start_q, dtype=float)
        src = opts.start_source or "--start-q"
        what = f"branch nearest the start joints ({src})"
    else:
        ref = HOME_Q
        what = "no start posture given: branch nearest the home configuration " \
               "[0, -pi/2, 0, -pi/2, 0, 0]"
    d = np.linalg.norm(wrap_to_pi(q8 - ref), axis=1)
    d = np.where(r8 == REASON_OK, d, np.inf + d)
    if not np.isfinite(d).any():
        d = np.linalg.norm(wrap_to_pi(q8 - ref), axis=1)
    b = int(np.argmin(d))
    idx = tuple(int(v) for v in BRANCHES[b])
    if opts.start_q is not None:
        cls = classify(robot, ref[None])[0]
        if np.all(cls != 0) and tuple(int(v) for v in cls) != idx:
            what += f" (the start joints classify as {tuple(int(v) for v in cls)}, but their " \
                    "pose " \
                    "is not the path's first pose)"
    return idx, what


_BRANCH_TUPLES = [tuple(int(v) for v in b) for b in BRANCHES]


def _branch_row(ind: tuple[int, int, int]) -> int:
    """`branch_index` of one index triplet, in plain ints."""
    return 4 * (ind[0] < 0) + 2 * (ind[1] < 0) + (ind[2] < 0)


def _candidate_set(ind: tuple[int, int, int], P8: NDArray[np.float64], eps: NDArray[np.float64],
                   reachable: bool) -> list[int]:
    """Branch rows for I x J x K of Algorithm 1 lines 15-17, closed under the same rule: a
    candidate whose own factor n is below eps_n frees index n too. (When two singular sets are
    crossed in the same step, the current branch's q_init may be near only one of them, while
    the candidate across it is near the other.) Unreachable poses (clamped) are handled the same
    way: the factor that vanishes at the clamp frees its index; if none does, all 8 compete."""
    start = _branch_row(ind)
    seen = {start}
    todo = [start]
    # row bit for each factor: P1 <-> k (bit 0), P2 <-> j (bit 1), P3 <-> i (bit 2)
    while todo:
        b = todo.pop()
        Pb = P8[b]
        for n, bit in ((0, 1), (1, 2), (2, 4)):
            if abs(Pb[n]) < eps[n] and (b ^ bit) not in seen:
                seen.add(b ^ bit)
                todo.append(b ^ bit)
    if not reachable and len(seen) == 1:
        return list(range(8))
    return sorted(seen)


def _rows_for(ind: tuple[int, int, int], P8: NDArray[np.float64], r8: NDArray[np.int8],
              eps: NDArray[np.float64]) -> list[int]:
    """`_candidate_set`, widened to every branch when none of its candidates reaches the pose
    while another branch does (a crossing next to a second singular set can leave the current
    branch out of reach one step before its own factor enters its window)."""
    b = _branch_row(ind)
    rows = _candidate_set(ind, P8, eps, bool(r8[b] == REASON_OK))
    if not any(r8[c] == REASON_OK for c in rows) and any(v == REASON_OK for v in r8):
        return list(range(8))
    return rows


def _extrapolate(hist: NDArray[np.float64]) -> NDArray[np.float64]:
    """Next value of the last M samples (M, ...) by the polynomial of degree M-1 through them
    (M = 2: linear), computed on unwrapped differences."""
    M = hist.shape[0]
    h = hist[0] + np.concatenate([np.zeros_like(hist[:1]),
                                  np.cumsum(wrap_to_pi(np.diff(hist, axis=0)), axis=0)])
    # Newton forward differences: p(M) = sum_{r=0}^{M-1} Delta^r h[M-1-r] ... use binomial form
    coef = np.array([(-1) ** (M - 1 - m) * math.comb(M, m) for m in range(M)], dtype=float)
    # extrapolation to index M of the degree M-1 polynomial through h[0..M-1]:
    # p(M) = sum_m (-1)^(M-1-m) C(M, m) h[m]
    return wrap_to_pi(np.tensordot(coef, h, axes=1))


def _q3_error(delta: float, L: float, p1: float) -> float:
    """Error of q3 (eq. 10) when the 2R's target moves by ``delta`` [m] at span L and
    |sin q3| = ``p1``: ~delta / (L |q3|) away from full stretch, sqrt(2 delta / L) at it."""
    if L <= 0.0:
        return math.inf
    return min(delta / (L * p1) if p1 > 0.0 else math.inf, math.sqrt(2.0 * delta / L))


def fourbar_eps(robot: Robot, eps_w: float, P3: float, step: float) -> float:
    """eps' of Alg. 1 line 10 at a pose with shoulder factor P3: the larger of the user's eps'
    and the |s5| below which q6 of eq. (8) is uncertain by more than _Q6_STEP_FRACTION of a
    step's budget ``step`` = qdot_max / f_c [rad]. q6 errs by ~e / |s5| where e is the error the
    shoulder fold of eq. (3) leaves in s5 (`kinematics.s5_fold_error`: ~sqrt(machine eps) at
    P3 = 0, ~eps / |P3| away); far from the fold e ~ 1e-15 and eps' is the user's."""
    e = float(s5_fold_error(robot, P3))
    return max(eps_w, e / (_Q6_STEP_FRACTION * step))


class _Walker:
    """Sequential state of Algorithm 1 / Algorithm 2 selection (wrapped joint space)."""

    def __init__(self, robot: Robot, opts: SolveOptions, q_out: np.ndarray) -> None:
        self.robot = robot
        self.opts = opts
        self.eps = np.asarray(opts.tol.eps, dtype=float)
        self.eps_l = tuple(self.eps.tolist())
        self.eps_w = float(opts.tol.eps_wrist)
        self.q_out = q_out
        self.predicted = opts.select == "predicted"
        self.step = float(np.min(opts.tol.qdot_max)) / float(opts.tol.fc)

    def pose_p3(self, T06: np.ndarray) -> float:
        """|P3| of the pose itself, branch-independent: |x1 . p15| / |a2| = sqrt(r^2 - d4^2) /
        |a2| with r = |p05_xy| (eqs. 1, 3, 14). (A branch clamped out of reach carries a P3
        of its clamped joints, not of the pose.)"""
        d6 = self.robot.d6
        x = float(T06[0, 3]) - d6 * float(T06[0, 2])
        y = float(T06[1, 3]) - d6 * float(T06[1, 2])
        h2 = x * x + y * y - self.robot.d4 * self.robot.d4
        return math.sqrt(h2) / abs(self.robot.a2) if h2 > 0.0 else 0.0

    def wrist_eps(self, P3: float) -> float:
        """eps' of Alg. 1 line 10 at a pose whose shoulder factor is ``P3`` (`pose_p3`). Where
        P3 is in its window too, q1 is ill-conditioned (beta2 = acos(d4/r) at r ~ d4 is the
        square root of a rounding error) and so is q6 of eq. (8): eps' from the conditioning
        there (`fourbar_eps`)."""
        if P3 < self.eps[2]:
            return fourbar_eps(self.robot, self.eps_w, P3, self.step)
        return self.eps_w

    def reference_floats(self, n: int) -> list[float] | None:
        """The joints the candidates of pose n are compared with (None on the first pose):
        the previous row, or with ``predicted`` its linear extrapolation from the last two,
        q[n-1] + wrap(q[n-1] - q[n-2]). Plain floats (`wrap_angle` is `wrap_to_pi` on one
        float, bit for bit): this runs once or twice per pose of a singular window, where
        numpy's call overhead on 6-vectors is most of the cost."""
        if n == 0:
            return None
        prev = self.q_out[n - 1].tolist()
        if self.predicted and n >= 2:
            return [p + wrap_angle(p - r) for p, r in zip(prev, self.q_out[n - 2].tolist())]
        return prev

    def reference(self, n: int) -> np.ndarray | None:
        """`reference_floats` as an array (6,)."""
        ref = self.reference_floats(n)
        return None if ref is None else np.array(ref)

    def extrapolation_error(self, n: int) -> float:
        """How far the linear extrapolation of the last rows (`reference`, predicted) may
        miss row ``n`` of a smooth path: the norm of the last second difference (0 before
        three rows)."""
        if n < 3:
            return 0.0
        qo = self.q_out
        return float(np.linalg.norm(wrap_to_pi(qo[n - 1] - qo[n - 2])
                                    - wrap_to_pi(qo[n - 2] - qo[n - 3])))

    def pick(self, n: int, rows: list[int], q8: np.ndarray, r8, start: int = -1) -> int:
        """The row of ``rows`` whose joints are nearest the reference (wrapped Euclidean
        distance, reachable rows first, ties to the first). Plain floats: this runs once per
        pose of a singular window, and equals ``argmin(norm(wrap_to_pi(q8[rows] - ref)))``
        bit for bit. On the first pose (no reference) the start branch ``start`` if it
        reaches the pose, else the first reachable row."""
        reach = [r8[b] == REASON_OK for b in rows]
        if n == 0 and start in rows and r8[start] == REASON_OK:
            return start
        if n == 0 or len(rows) == 1:
            return next((b for b, ok in zip(rows, reach) if ok), rows[0])
        ref = self.reference_floats(n)
        only_reach = any(reach)
        best, best_d = rows[0], math.inf
        for b, ok in zip(rows, reach):
            if only_reach and not ok:
                continue
            s = 0.0
            for x, r in zip(q8[b].tolist(), ref):
                w = wrap_angle(x - r)
                s += w * w
            d = math.sqrt(s)
            if d < best_d:
                best, best_d = b, d
        return best

    def on_fold_band(self, n: int, T06: np.ndarray, p3: float, q, P, reason, ind, fb) -> tuple:
        """The chosen row ``(q, P, reason, ind, fb)``, or, where the elbow is in its window
        next to a second fold, the member of the near-solution family whose q3 is the
        extrapolated one, if it is nearer the reference and reproduces the pose as well as
        the chosen row (within 1e-12). Next to the shoulder fold q1 is known only within the
        band of eq. (3) (`s5_fold_error`), which moves the 2R's target by |d4| x that; next to
        the wrist singularity q6 of eq. (8) errs by that / |s5|, which moves O4 by d5 x that.
        At the 2R's full stretch q3 turns like the square root of such a move (`_q3_error`):
        ~1e-4 rad, which the pose cannot tell apart but which breaks the acceleration bound.
        The members: q1 of the band for that q3 (`kinematics.fold_q1_for_q3`, q6 kept on a
        4-bar row), or the q6 at which the 2R's span gives that q3 (`_closing_q6`). Skipped
        where the estimated error of q3 is below _Q3_NOISE."""
        if n == 0 or reason != REASON_OK or abs(P[0]) >= self.eps[0] \
                or (p3 >= self.eps[2] and abs(P[1]) >= self.eps[1]):
            return q, P, reason, ind, fb  # (n = 0: no reference)
        ref = self.reference(n)
        rb = self.robot
        parts = []
        m = min(self.opts.history, n)
        q3 = float(_extrapolate(self.q_out[n - m:n, 2]))
        L = math.sqrt(max(rb.a2 * rb.a2 + rb.a3 * rb.a3
                          + 2.0 * rb.a2 * rb.a3 * math.cos(q3), 0.0))
        e = float(s5_fold_error(rb, p3))  # q1's band width (+ rounding), eq. (3)
        if p3 < self.eps[2] and _q3_error(abs(rb.d4) * e, L, abs(P[0])) > _Q3_NOISE:
            # the shoulder fold's q1 moves the 2R's target by d4 x its band: the member of
            # the band whose q3 is the extrapolated one
            parts.append(fold_q1_for_q3(rb, T06, ind[0], ind[1], q3,
                                        float(q[5]) if fb else None))
        if abs(P[1]) < self.eps[1] and not fb \
                and _q3_error(abs(rb.d5) * e / max(abs(P[1]), 1e-300), L, abs(P[0])) \
                > _Q3_NOISE:
            # the wrist next to its singularity too: q6 of eq. (8) errs by ~e / |s5|, which
            # moves O4 by d5 x that and q3 at full stretch by its square root: the member
            # whose q3 is the extrapolated one (q6 from the 2R's span) competes as well
            q6b = _closing_q6(rb, T06, 0.0, float(q[5]), lengths=(L,))
            if q6b is not None:
                ks = np.array([1.0, -1.0])
                qb, Pb, rr = ik_branch(rb, T06[None], ind[0], ind[1], ks, q6=q6b)
                Fb = fk(rb, qb)
                resb = np.maximum(np.abs(Fb[:, :3, 3] - T06[:3, 3]).max(axis=1),
                                  np.abs(Fb[:, :3, :3] - T06[:3, :3]).max(axis=(1, 2)))
                parts.append((qb, Pb, np.where(rr == REASON_OK, resb, np.inf)))
        if not parts:
            return q, P, reason, ind, fb
        F = fk(rb, np.asarray(q, dtype=float))
        res_max = max(float(np.abs(F[:3, 3] - T06[:3, 3]).max()),
                      float(np.abs(F[:3, :3] - T06[:3, :3]).max()), 1e-12) + 1e-12
        qm = np.concatenate([x[0] for x in parts])
        Pm = np.concatenate([x[1] for x in parts])
        res = np.concatenate([x[2] for x in parts])
        d = np.linalg.norm(wrap_to_pi(qm - ref), axis=1)
        d = np.where(res <= res_max, d, np.inf)
        b = int(np.argmin(d))
        d_row = float(np.linalg.norm(wrap_to_pi(np.asarray(q) - ref)))
        if not d[b] < d_row or d_row <= 2.0 * self.extrapolation_error(n):
            # no nearer member, or the row is as near the reference as the extrapolation
            # itself can tell (its own error, ~ the path's second difference): keep the row
            return q, P, reason, ind, fb
        k = 1 if Pm[b][0] > 0.0 else (-1 if Pm[b][0] < 0.0 else ind[2])
        return qm[b], Pm[b], REASON_OK, (ind[0], ind[1], k), fb

    def unclamped(self, n: int, rows: list[int], q8: np.ndarray, P8l, r8l, best: int,
                  T06: np.ndarray) -> int:
        """``best`` came out clamped at the elbow's fold (P1 = 0 exactly: the 2R's target past
        full stretch by less than the reach tolerance). Next to the shoulder + elbow point the
        fold of q1 (eq. 3) puts the target there on the wrong shoulder index, leaving up to
        1e-8 m; where ``best`` does not reproduce the pose to 1e-12 m, the nearest unclamped
        reachable row is taken instead if it is within one step's budget of ``best``'s
        distance to the reference (the pose is ill-conditioned there: both are near it)."""
        F = fk(self.robot, q8[best])
        if float(np.abs(F[:3, 3] - T06[:3, 3]).max()) <= 1e-12:
            return best
        ref = self.reference(n)
        if ref is None:
            ref = q8[best]
        d = {b: float(np.linalg.norm(wrap_to_pi(q8[b] - ref))) for b in rows
             if r8l[b] == REASON_OK and P8l[b][0] != 0.0}
        if not d:
            return best
        alt = min(d, key=d.get)
        lim = float(np.linalg.norm(wrap_to_pi(q8[best] - ref))) + self.step
        return alt if d[alt] <= lim else best

    def fourbar(self, n: int, T06: np.ndarray, ind: tuple[int, int, int], both_i: bool = False
                ) -> tuple[np.ndarray | None, np.ndarray | None, tuple[int, int, int]]:
        """Alg. 1 lines 10-13: q6 extrapolated from the last M samples, q2, q3, q4 from the
        closure of the 4-bar (both elbow solutions), the one nearest the reference kept.
        q5 keeps the pose's |s5| (up to eps', which the shoulder fold widens, `fourbar_eps`),
        on both signs j, and with ``both_i`` (the pose's P3 in its window too: the shoulder
        may have been crossed at this sample) on both shoulder indices: the candidates whose
        pose residual (FK, position and rotation) is least (within 1e-12) compete, so a pose
        whose s5 or P3 changed sign is not reproduced on the wrong sign (an error of 2 |s5|,
        or of 2 beta2 in q1). Returns (q, P, (i, j, k)) or (None, None, ind)."""
        M = self.opts.history
        if n < 2:
            return None, None, ind  # no history: fall back to the regular candidates
        m = min(M, n)
        q6 = _extrapolate(self.q_out[n - m:n, 5])
        i, j, _ = ind
        nb = 8 if both_i else 4
        iis = np.array([i, i, i, i, -i, -i, -i, -i][:nb], dtype=float)
        js = np.array([j, j, -j, -j] * 2, dtype=float)[:nb]
        ks = np.array([1.0, -1.0] * 4)[:nb]
        q6s = np.full(nb, q6)
        if abs(math.sin(self.reference(n)[2])) < self.eps[0]:
            # the elbow next to its fold too: q3 of the member imposed by q6 turns like the
            # square root of q6's extrapolation error (the 2R at full stretch), so the members
            # whose q3 is the extrapolated one compete as well (their q6 from the 2R's span)
            q3 = float(_extrapolate(self.q_out[n - m:n, 2]))
            rb = self.robot
            L = math.sqrt(max(rb.a2 * rb.a2 + rb.a3 * rb.a3
                              + 2.0 * rb.a2 * rb.a3 * math.cos(q3), 0.0))
            q6b = _closing_q6(rb, T06, 0.0, float(q6), lengths=(L,))
            if q6b is not None:
                iis, js, ks = (np.concatenate([x, x]) for x in (iis, js, ks))
                q6s = np.concatenate([q6s, np.full(nb, q6b)])
        q, P, r = ik_branch(self.robot, T06[None], iis, js, ks, q6=q6s)
        if not ((r == REASON_OK) & (P[:, 0] != 0.0)).any():
            # the linkage does not close for this q6 (or only clamped at the elbow's fold,
            # P1 = 0, within the reach tolerance: a residual up to 1e-8 m): take the nearest
            # q6 that closes it
            q6c = _closing_q6(self.robot, T06, q[0, 0], float(q6))
            qc, Pc, rc = (None, None, None) if q6c is None else ik_branch(
                self.robot, T06[None], iis, js, ks, q6=q6c)
            if qc is not None and (rc == REASON_OK).any():
                q, P, r = qc, Pc, rc
            elif not (r == REASON_OK).any():
                return None, None, ind
        ok = r == REASON_OK
        if ok.any():
            F = fk(self.robot, q)
            res = np.maximum(np.abs(F[:, :3, :3] - T06[:3, :3]).max(axis=(1, 2)),
                             np.abs(F[:, :3, 3] - T06[:3, 3]).max(axis=1))
            ok &= res <= res[ok].min() + 1e-12
        else:
            ok = np.ones_like(ok)
        ref = self.reference(n)
        d = np.where(ok, np.linalg.norm(wrap_to_pi(q - ref), axis=1), np.inf)
        b = int(np.argmin(d))
        return q[b], P[b], (int(iis[b]), int(js[b]), int(ks[b]))


def window_step(walker: _Walker, n: int, T06: np.ndarray, cur: tuple[int, int, int],
                q8: np.ndarray, P8: np.ndarray, r8: np.ndarray, P8l: list | None = None,
                r8l: list | None = None) -> tuple | None:
    """One pose of Algorithm 1 given its 8 branch solutions (`ik_all` of pose n: ``q8`` (8, 6),
    ``P8`` (8, 3), ``r8`` (8,); ``P8l``, ``r8l`` the same as plain lists, if at hand).

    Returns None when the current branch ``cur`` is regular there (lines 4-8: keep it; the
    caller takes its solution), else ``(q (6,), P (3,), reason, indices, fourbar)``: the 4-bar
    step where |P2| < eps' (lines 10-13), or the candidate of I x J x K nearest the reference
    (lines 15-24). The one per-pose step that `solve`, `solve_reference` and the online
    `stream.OnlineSolver` all run; ``walker.q_out[:n]`` holds the previous rows."""
    if P8l is None:
        P8l, r8l = P8.tolist(), r8.tolist()
    b = _branch_row(cur)
    Pi = P8l[b]
    if is_regular(Pi, r8l[b], walker.eps_l):
        return None
    p3 = walker.pose_p3(T06)
    both_i = p3 < walker.eps[2]
    weps = walker.wrist_eps(p3)
    # the 4-bar test on the current branch's P2, and with P3 in its window on the other
    # shoulder index's too (q5 depends on i through q1: where the shoulder is crossed at this
    # sample, the current branch's s5 is not the pose's)
    if abs(Pi[1]) < weps or (both_i and abs(P8l[b ^ 4][1]) < weps):
        qf, Pf, ind4 = walker.fourbar(n, T06, cur, both_i)
        if qf is not None:
            return walker.on_fold_band(n, T06, p3, qf, Pf, REASON_OK, ind4, True)
    rows = _rows_for(cur, P8l, r8l, walker.eps)
    best = walker.pick(n, rows, q8, r8l, b)
    if P8l[best][0] == 0.0 and r8l[best] == REASON_OK and len(rows) > 1:
        best = walker.unclamped(n, rows, q8, P8l, r8l, best, T06)
    return walker.on_fold_band(n, T06, p3, q8[best], P8[best], r8[best], _BRANCH_TUPLES[best],
                               False)


def is_regular(P, reason: int, eps: tuple[float, float, float]) -> bool:
    """Alg. 1 line 4 on one pose (plain floats): reachable and every |Pn| >= eps_n (the
    regular set, where the current branch is kept); `_regular_mask` on arrays."""
    return reason == REASON_OK and abs(P[0]) >= eps[0] and abs(P[1]) >= eps[1] \
        and abs(P[2]) >= eps[2]


def _regular_mask(P: np.ndarray, reason: np.ndarray, eps: np.ndarray) -> np.ndarray:
    return (reason == REASON_OK) & np.all(np.abs(P) >= eps, axis=-1)


def _solve_switch(robot: Robot, T06: np.ndarray, start: tuple[int, int, int], opts: SolveOptions,
                  q_out, ind_out, P_out, reason_out, fb_out) -> None:
    N = T06.shape[0]
    eps = np.asarray(opts.tol.eps, dtype=float)
    walker = _Walker(robot, opts, q_out)
    cur = start
    n = 0
    while n < N:
        # vectorised pass on the current branch (Alg. 1 lines 4-8)
        m = min(n + _CHUNK, N)
        q, P, rs = ik_branch(robot, T06[n:m], *cur)
        reg = _regular_mask(P, rs, eps)
        stop = m - n if reg.all() else int(np.argmin(reg))
        q_out[n:n + stop] = q[:stop]
        P_out[n:n + stop] = P[:stop]
        reason_out[n:n + stop] = rs[:stop]
        ind_out[n:n + stop] = cur
        n += stop
        if n == m:
            continue
        # sequential window (Alg. 1 lines 9-24), all branches of a block precomputed
        while n < N:
            e = min(n + _BLOCK, N)
            q8, P8, r8 = ik_all(robot, T06[n:e])
            P8l, r8l = P8.tolist(), r8.tolist()  # plain floats for the per-pose tests
            left = False
            for s in range(e - n):
                row = n + s
                out = window_step(walker, row, T06[row], cur, q8[s], P8[s], r8[s],
                                  P8l[s], r8l[s])
                if out is None:
                    left = True
                    break
                q_out[row], P_out[row], reason_out[row], cur, fb_out[row] = out
                ind_out[row] = cur
            n += s if left else (e - n)
            if left:
                break


def _solve_fixed(robot, T06, start, q_out, ind_out, P_out, reason_out) -> None:
    N = T06.shape[0]
    for n in range(0, N, _CHUNK):
        m = min(n + _CHUNK, N)
        q, P, rs = ik_branch(robot, T06[n:m], *start)
        q_out[n:m], P_out[n:m], reason_out[n:m] = q, P, rs
    ind_out[:] = start


def _solve_nearest(robot, T06, start, q_out, ind_out, P_out, reason_out) -> None:
    """Algorithm 2: all 8 solutions at every pose; keep the reachable one nearest the previous
    (chordal joint distance, ties to the lowest branch row).

    Vectorised by speculation: assume the selected branch stays b and evaluate, for a block of
    rows at once, the 8 distances from branch b's solution at the row before; the rows up to
    the first where another branch is nearer are final, the walk switches there and the next
    block starts after it. A block grows while the branch holds, so the cost is a few
    8-candidate distances per pose however many switches (`solve_reference` is the oracle)."""
    N = T06.shape[0]
    b = int(branch_index(*start))
    carry = None  # cos/sin of the last selected joints of the previous chunk: 12 x (1,)
    for n0 in range(0, N, _CHUNK):
        m = min(n0 + _CHUNK, N)
        M = m - n0
        e = ik_all_terms(robot, T06[n0:m])
        cs = e.c + e.s
        reach = (e.reason == REASON_OK).reshape(8, M)
        allowed = reach | ~reach.any(axis=0)
        rows = np.empty(M, dtype=np.intp)
        if carry is not None:
            b = int(_nearest_rows(cs, carry, allowed, 0, 1)[0])
        rows[0] = b  # on the first pose: the start branch, reachable or not (reported)
        s, w = 1, M
        while s < M:
            z = min(s + w, M)
            best = _nearest_rows(cs, [_on_branch(x, s - 1, z - 1, b) for x in cs], allowed, s, z)
            moved = np.flatnonzero(best != b)
            if moved.size == 0:
                rows[s:z] = b
                s, w = z, 2 * w
                continue
            f = int(moved[0])
            rows[s:s + f] = b
            b = int(best[f])
            rows[s + f] = b
            s, w = s + f + 1, max(16, 2 * f)
        at = (rows // 4, rows // 2 % 2, rows % 2, np.arange(M))
        q_out[n0:m] = wrap_to_pi(_gather(e.q, at))
        P_out[n0:m] = _gather(e.P, at)
        reason_out[n0:m] = e.reason[at]
        ind_out[n0:m] = BRANCHES[rows]
        carry = [_on_branch(x, M - 1, M, b) for x in cs]


def _gather(parts, at) -> np.ndarray:
    """(M, len(parts)): item ``at`` of each per-branch array (broadcast to (2, 2, 2, M))."""
    M = at[3].size
    return np.stack([np.broadcast_to(x, (2, 2, 2, M))[at] for x in parts], axis=-1)


def _on_branch(x: np.ndarray, a: int, z: int, b: int) -> np.ndarray:
    """Poses a..z-1 of a per-branch array ``x`` (2|1, 2|1, 2|1, M) on branch row b (an axis
    of length 1 is shared by both values of its index)."""
    ijk = (b // 4, b // 2 % 2, b % 2)
    i, j, k = (v if n > 1 else 0 for v, n in zip(ijk, x.shape[:3]))
    return x[i, j, k, a:z]


def _nearest_rows(cs, prev, allowed, a: int, z: int) -> np.ndarray:
    """For poses a..z-1: the branch row nearest ``prev`` (12 cos/sin arrays (z - a,)): the
    largest sum of cos/sin products (= the smallest chordal distance) among ``allowed``, ties
    within `_TIE` to the lowest row. Each joint in its own broadcast shape (q1 on 2 branches,
    q5, q6 on 4, q2..q4 on 8)."""
    dot = 0.0
    for x, p in zip(cs, prev):
        dot = dot + x[..., a:z] * p
    dot = np.where(allowed[:, a:z], np.broadcast_to(dot, (2, 2, 2, z - a)).reshape(8, z - a),
                   -np.inf)
    return np.argmax(dot >= dot.max(axis=0) - _TIE, axis=0)


def unwrap_joints(qw: NDArray[np.float64], robot: Robot,
                  start_q: ArrayLike | None = None) -> NDArray[np.float64]:
    """Continuous joints from wrapped ones: each step is the wrapped difference (no 2pi jumps).

    The first row is placed within pi of ``start_q`` when given (the robot's measured joints),
    else in (-pi, pi], then shifted by whole turns per joint if that brings the whole
    trajectory inside the robot's limits. Exact: q = qw + 2 pi * turns (no drift)."""
    q = unwrap(qw, start_q)
    if start_q is None and q.shape[0]:
        lo, hi = robot.lower, robot.upper
        qmin, qmax = q.min(axis=0), q.max(axis=0)
        for h in range(6):
            if qmin[h] >= lo[h] and qmax[h] <= hi[h]:
                continue
            for sh in (-1, 1, -2, 2):
                if qmin[h] + sh * _TWO_PI >= lo[h] and qmax[h] + sh * _TWO_PI <= hi[h]:
                    q[:, h] += sh * _TWO_PI
                    break
    return q


def _buffers(N: int) -> tuple[np.ndarray, ...]:
    """The per-row outputs of a solve: wrapped q (N, 6), indices (N, 3), P (N, 3), reason (N,),
    fourbar (N,)."""
    return (np.empty((N, 6)), np.empty((N, 3), dtype=np.int8), np.empty((N, 3)),
            np.empty(N, dtype=np.int8), np.zeros(N, dtype=bool))


def solve(robot: Robot, T: ArrayLike, opts: SolveOptions, tool: ArrayLike | None = None
          ) -> Trajectory:
    """Solve TCP poses ``T`` (N, 4, 4) with the chosen strategy; see `SolveOptions`."""
    T06 = flange_poses(T, tool)
    N = T06.shape[0]
    t0 = time.perf_counter()
    start, note = choose_start(robot, T06[0], opts)
    q_w, ind, P, reason, fb = _buffers(N)
    if opts.strategy == "switch":
        _solve_switch(robot, T06, start, opts, q_w, ind, P, reason, fb)
    elif opts.strategy == "fixed":
        _solve_fixed(robot, T06, start, q_w, ind, P, reason)
    else:
        _solve_nearest(robot, T06, start, q_w, ind, P, reason)
    q = unwrap_joints(q_w, robot, opts.start_q)
    dt = time.perf_counter() - t0
    return Trajectory(q, ind, P, reason, fb, opts.strategy, opts.select, start, note, dt)


def solve_reference(robot: Robot, T: ArrayLike, opts: SolveOptions,
                    tool: ArrayLike | None = None) -> Trajectory:
    """Per-pose implementation of the same strategies, line by line as Algorithm 1/2 read.
    Slow; the oracle `solve` is tested against."""
    T06 = flange_poses(T, tool)
    N = T06.shape[0]
    t0 = time.perf_counter()
    start, note = choose_start(robot, T06[0], opts)
    q_w, ind, P, reason, fb = _buffers(N)
    walker = _Walker(robot, opts, q_w)
    cur = start
    prev_cs = np.zeros(12)  # cos/sin of the previous selected joints (nearest)
    for n in range(N):
        q8, P8, r8, cs8 = ik_all(robot, T06[n:n + 1], trig=True)
        q8, P8, r8, cs8 = q8[0], P8[0], r8[0], cs8[0]
        b = int(branch_index(*cur))
        if opts.strategy == "fixed":
            best = b
        elif opts.strategy == "nearest":
            if n == 0:
                best = b
            else:
                d = -(cs8 @ prev_cs)  # chordal distance, as in _solve_nearest
                if (r8 == REASON_OK).any():
                    d = np.where(r8 == REASON_OK, d, np.inf)
                best = int(np.argmax(d <= d.min() + _TIE))
        else:
            out = window_step(walker, n, T06[n], cur, q8, P8, r8)
            if out is not None:
                q_w[n], P[n], reason[n], cur, fb[n] = out
                ind[n] = cur
                continue
            best = b
        q_w[n], P[n], reason[n] = q8[best], P8[best], r8[best]
        prev_cs = cs8[best]
        cur = tuple(int(v) for v in BRANCHES[best])
        ind[n] = cur
    q = unwrap_joints(q_w, robot, opts.start_q)
    dt = time.perf_counter() - t0
    return Trajectory(q, ind, P, reason, fb, opts.strategy, opts.select, start, note, dt)
