"""What a solved trajectory does: events (singular windows, branch switches, 4-bar steps,
unreachable ranges, jumps, speed, acceleration and joint-limit violations), continuity and
accuracy figures,
and the ``report.json`` / ``joints.csv`` outputs."""

from __future__ import annotations

import json
import math
import operator
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import __version__
from .errors import SafetyError
from .jointfile import EVENT_KINDS
from .jointfile import HEADER as JOINTS_HEADER
from .kinematics import (
    BRANCHES,
    REASON_OK,
    REASON_TEXT,
    branch_index,
    fk_components,
    pose_components,
)
from .robots import Robot
from .rotations import (
    chordal_angle,
    matrix_entries_to_quat_entries,
    quat_entries_to_matrix_entries,
)
from .solver import Trajectory
from .tolerances import STEP_MARGIN, Tolerances

__all__ = ["EVENT_KINDS", "Analysis", "analyse", "event_masks", "event_cells", "EventRow",
           "build_report", "joints_csv_chunks", "joints_csv_rows", "joints_csv_row",
           "joints_csv_digest",
           "JOINTS_HEADER", "runs"]

#: The kinds `analyse` decides (all but ``deviated``, which the pipeline adds with a deviation).
ANALYSED_KINDS = tuple(k for k in EVENT_KINDS if k != "deviated")
_COL = {k: n for n, k in enumerate(ANALYSED_KINDS)}  # column of each kind in `event_masks`
_FACTOR_OF_INDEX = ("P3", "P2", "P1")  # i <-> P3, j <-> P2, k <-> P1 (Sec. II-B)
_JOINT = ("q1", "q2", "q3", "q4", "q5", "q6")


def runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Contiguous True runs of a 1-D mask as inclusive (start, end) pairs."""
    m = np.asarray(mask, dtype=np.int8)
    if m.size == 0:
        return []
    d = np.diff(np.concatenate([[0], m, [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


@dataclass(frozen=True)
class Analysis:
    """Everything measured on a trajectory; ``row_events[n]`` is the ``event`` cell of row n."""

    events: list[dict[str, Any]]
    row_events: list[str]
    unreachable: list[dict[str, Any]]
    max_joint_step: NDArray[np.float64]
    max_joint_speed: NDArray[np.float64]
    step_bound: NDArray[np.float64]
    worst_step: dict[str, Any]
    fk_position: float
    fk_orientation: float
    fourbar_residual: dict[str, float] | None
    midpoint: dict[str, Any]
    violations: list[str]
    warnings: list[str] = field(default_factory=list)
    #: per joint: the largest |acceleration| [rad/s^2] and |jerk| [rad/s^3] at f_c (rest before
    #: row 0 and after the last row included), the limit applied, and the worst row.
    max_joint_accel: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    max_joint_jerk: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    accel_limit: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    worst_accel: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.violations


_BLOCK = 8192  # rows per block of the FK-based checks (bounded memory; the block stays in cache)


def _residuals(F: NDArray[np.float64], E: NDArray[np.float64]
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position [m] and orientation [rad] distance of poses given as entries (3, 4, n)."""
    D = F - E
    D *= D
    pos = np.sqrt(D[0, 3] + D[1, 3] + D[2, 3])
    s2 = D[0, 0] + D[0, 1] + D[0, 2] + D[1, 0] + D[1, 1] + D[1, 2] + D[2, 0] + D[2, 1] + D[2, 2]
    return pos, chordal_angle(s2)


def _pose_errors(robot: Robot, q: NDArray[np.float64], T_req: NDArray[np.float64], tool,
                 kin=None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """FK residual per row: position [m] and orientation [rad], computed in blocks. ``kin(q,
    tool)`` -> entries (3, 4, n) replaces the nominal `fk_components` (a calibrated arm)."""
    N = q.shape[0]
    pos, rot = np.empty(N), np.empty(N)
    kin = kin or (lambda qq, tt: fk_components(robot, qq, tt))
    for a in range(0, N, _BLOCK):
        b = min(a + _BLOCK, N)
        pos[a:b], rot[a:b] = _residuals(kin(q[a:b], tool),
                                        pose_components(T_req[a:b]))
    return pos, rot


def _midpoint_deviation(robot: Robot, q: NDArray[np.float64], T_req: NDArray[np.float64],
                        tool, exclude: NDArray[np.bool_], kin=None) -> dict[str, Any]:
    """Largest Cartesian deviation of the joint-space midpoint between consecutive samples from
    the requested path's midpoint (position: mean of the two positions; orientation: the slerp
    half-way rotation, normalize(qa + qb) of the two unit quaternions). What a controller
    interpolating between samples will do."""
    N = q.shape[0]
    if N < 2:
        return {"position": 0.0, "orientation": 0.0, "step": None}
    best_p, best_r, best_s = 0.0, 0.0, 0
    kin = kin or (lambda qq, tt: fk_components(robot, qq, tt))
    for a in range(0, N - 1, _BLOCK):
        b = min(a + _BLOCK, N - 1)  # steps a..b-1 join rows n and n+1
        E = pose_components(T_req[a:b + 1])  # rows a..b, each converted once
        Q = matrix_entries_to_quat_entries(E[:, :3])
        qa, qb = Q[:, :-1], Q[:, 1:]
        same = qa[0] * qb[0] + qa[1] * qb[1] + qa[2] * qb[2] + qa[3] * qb[3] >= 0
        mid = np.empty((3, 4, b - a))
        mid[:, :3] = quat_entries_to_matrix_entries(qa + np.where(same, qb, -qb))
        mid[:, 3] = 0.5 * (E[:, 3, 1:] + E[:, 3, :-1])
        pos, rot = _residuals(kin(0.5 * (q[a + 1:b + 1] + q[a:b]), tool), mid)
        skip = exclude[a + 1:b + 1] | exclude[a:b]
        pos[skip] = 0.0
        rot[skip] = 0.0
        k = int(np.argmax(pos))
        if pos[k] > best_p or a == 0:
            best_p, best_s = float(pos[k]), a + k
        best_r = max(best_r, float(rot.max()))
    return {"position": best_p, "orientation": best_r, "step": best_s + 1}


class _Arrays:
    """The elementwise operations of the event rules on numpy arrays, per row (last axis)."""

    abs = staticmethod(np.abs)
    sub = staticmethod(np.subtract)
    lt = staticmethod(np.less)
    gt = staticmethod(np.greater)
    and_ = staticmethod(np.logical_and)
    or_ = staticmethod(np.logical_or)

    @staticmethod
    def any_and_not(a, b):
        return (a & ~b).any(axis=-1)

    @staticmethod
    def any_ne(a, b):
        return (a != b).any(axis=-1)


class _Lists:
    """The same operations on one row as plain lists (the online stream's per-row form)."""

    @staticmethod
    def abs(a):
        return list(map(abs, a))

    @staticmethod
    def sub(a, b):
        return list(map(operator.sub, a, b))

    @staticmethod
    def lt(a, b):
        return list(map(operator.lt, a, b))

    @staticmethod
    def gt(a, b):
        return list(map(operator.gt, a, b))

    @staticmethod
    def and_(a, b):
        return list(map(operator.and_, a, b))

    @staticmethod
    def or_(a, b):
        return list(map(operator.or_, a, b))

    @staticmethod
    def any_and_not(a, b):  # on bools, a and not b is a > b
        return any(map(operator.gt, a, b))

    @staticmethod
    def any_ne(a, b):
        return any(map(operator.ne, a, b))


_ARRAYS, _LISTS = _Arrays(), _Lists()


def _step_rule(dq, dq_prev, bound, xp=_ARRAYS):
    """The continuity rule per step and joint: ``over`` where |dq| > bound, ``is_jump`` where
    it is over and its one-step change of velocity |dq_n - dq_{n-1}| alone exceeds the bound
    (``dq_prev``: the step before each)."""
    over = xp.gt(xp.abs(dq), bound)
    return over, xp.and_(over, xp.gt(xp.abs(xp.sub(dq, dq_prev)), bound))


def _state_rule(P, q, eps, lower, upper, xp=_ARRAYS):
    """Per row: factors in their singular window |Pn| < eps_n, joints outside their limits."""
    return xp.lt(xp.abs(P), eps), xp.or_(xp.lt(q, lower), xp.gt(q, upper))


def _kinds_rule(sing, sing_prev, ind, ind_prev, fourbar, unreachable, over, is_jump,
                jump_prev, outside, outside_prev, xp=_ARRAYS) -> dict[str, Any]:
    """The ``event`` kinds of a row from its state and the previous row's (all but
    ``accel_limit``): see `event_masks`."""
    return {"singular_enter": xp.any_and_not(sing, sing_prev),
            "singular_leave": xp.any_and_not(sing_prev, sing),
            "branch_switch": xp.any_ne(ind, ind_prev),
            "fourbar": fourbar,
            "unreachable": unreachable,
            "jump": xp.any_and_not(is_jump, jump_prev),
            "speed_limit": xp.any_and_not(over, is_jump),
            "joint_limit": xp.any_and_not(outside, outside_prev)}


def _over_jump(dq: NDArray[np.float64], before: NDArray[np.float64], bound: NDArray[np.float64],
               over: NDArray[np.bool_], is_jump: NDArray[np.bool_]) -> None:
    """`_step_rule` of steps ``dq`` (S, 6) into ``over`` / ``is_jump`` (S, 6) (``before``: the
    step before ``dq[0]``)."""
    prev = np.empty_like(dq)
    prev[0] = before
    prev[1:] = dq[:-1]
    over[...], is_jump[...] = _step_rule(dq, prev, bound)


def _step_checks(q: NDArray[np.float64], bound: NDArray[np.float64]
                 ) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.float64],
                            NDArray[np.intp]]:
    """Per step n -> n+1 and joint: ``over`` (|dq| > bound), ``is_jump`` (over, and the one-step
    change of velocity |dq_n - dq_{n-1}| alone exceeds the bound; dq_{-1} = 0), the largest
    |dq| per joint and the first step where it occurs. In blocks: a long path keeps only the two
    (N - 1, 6) boolean masks."""
    S = q.shape[0] - 1
    over = np.empty((S, 6), dtype=bool)
    is_jump = np.empty((S, 6), dtype=bool)
    max_step = np.full(6, -1.0)
    rows = np.zeros(6, dtype=np.intp)
    prev = np.zeros(6)  # dq of the step before the block
    for a in range(0, S, _BLOCK):
        b = min(a + _BLOCK, S)
        dq = q[a + 1:b + 1] - q[a:b]
        _over_jump(dq, prev, bound, over[a:b], is_jump[a:b])
        prev = q[b] - q[b - 1]
        np.abs(dq, out=dq)
        r = dq.argmax(axis=0)
        m = dq[r, np.arange(6)]
        better = m > max_step
        max_step[better], rows[better] = m[better], r[better] + a
    return over, is_jump, max_step, rows


def event_masks(P: NDArray[np.float64], ind: NDArray, reason: NDArray, fourbar: NDArray,
                q: NDArray[np.float64], eps: NDArray[np.float64], bound: NDArray[np.float64],
                lower: NDArray[np.float64], upper: NDArray[np.float64],
                steps: tuple[NDArray[np.bool_], NDArray[np.bool_]] | None = None,
                accel: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
    """The ``event`` column's rules, (N, len(ANALYSED_KINDS)) booleans, for rows 0..N-1 of a
    trajectory starting at row 0: ``singular_enter`` / ``singular_leave`` on the first row in /
    back outside a window |Pn| < eps_n; ``branch_switch`` where (i, j, k) changes;
    ``fourbar``; ``unreachable`` on every unreached row; ``jump`` on the first step of a run of
    steps over the bound whose velocity change alone is over it; ``speed_limit`` on every other
    step over the bound; ``accel_limit`` on every row whose acceleration is over qddot_max
    (``accel``: `_accel_checks`' (N, 6) ``over``; None: not judged); ``joint_limit`` on the
    first row of a run outside the limits.

    Row n depends on rows n-3..n only (and on row n+1 for its acceleration): `EventRow` is the
    same rules row by row, for the online stream (without ``accel``: its gate checks
    accelerations itself). ``steps``: `_step_checks`' (over, is_jump) if already computed."""
    N = q.shape[0]
    out = np.zeros((N, len(ANALYSED_KINDS)), dtype=bool)
    sing, outside = _state_rule(P, q, eps, lower, upper)
    over = np.zeros((N, 6), dtype=bool)  # row n: the step n-1 -> n (none into row 0)
    is_jump = np.zeros((N, 6), dtype=bool)
    if N > 1:
        if steps is None:
            _over_jump(q[1:] - q[:-1], np.zeros(6), bound, over[1:], is_jump[1:])
        else:
            over[1:], is_jump[1:] = steps
    ind_prev = np.empty_like(ind)
    ind_prev[:1] = ind[:1]
    ind_prev[1:] = ind[:-1]
    kinds = _kinds_rule(sing, _shifted(sing), ind, ind_prev, fourbar, reason != REASON_OK, over,
                        is_jump, _shifted(is_jump), outside, _shifted(outside))
    for k, v in kinds.items():
        out[:, _COL[k]] = v
    if accel is not None:
        out[:, _COL["accel_limit"]] = accel.any(axis=1)
    return out


def _shifted(m: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Row n holds row n-1 of ``m``; row 0 False (nothing before the first row)."""
    prev = np.zeros_like(m)
    prev[1:] = m[:-1]
    return prev


class EventRow:
    """`event_masks` one row at a time in plain floats (the online stream): `push` takes row n
    (continuous joints, factors, indices, reason, fourbar) and returns its ``event`` cell
    (without ``accel_limit``), the same rules (`_state_rule`, `_step_rule`, `_kinds_rule`)
    evaluated on lists."""

    def __init__(self, eps, bound, lower, upper) -> None:
        self.eps, self.bound = [float(v) for v in eps], [float(v) for v in bound]
        self.lower, self.upper = [float(v) for v in lower], [float(v) for v in upper]
        self._prev: tuple | None = None  # (q, dq, sing, ind, is_jump, outside) of row n-1

    def push(self, q: list[float], P, ind, reason: int, fourbar: bool) -> str:
        L = _LISTS
        sing, outside = _state_rule(list(P), q, self.eps, self.lower, self.upper, L)
        pv = self._prev
        if pv is None:
            no = [False] * 6
            dq, over, is_jump = [0.0] * 6, no, no
            pv = (None, dq, [False] * 3, tuple(ind), no, no)
        else:
            dq = L.sub(q, pv[0])
            over, is_jump = _step_rule(dq, pv[1], self.bound, L)
        kinds = _kinds_rule(sing, pv[2], tuple(ind), pv[3], bool(fourbar),
                            reason != REASON_OK, over, is_jump, pv[4], outside, pv[5], L)
        self._prev = (q, dq, sing, tuple(ind), is_jump, outside)
        return "|".join(k for k in ANALYSED_KINDS if kinds.get(k))




def event_cells(masks: NDArray[np.bool_]) -> list[str]:
    """``event`` cells of `event_masks` rows: kinds in `ANALYSED_KINDS` order, '|'-joined."""
    cells = [""] * masks.shape[0]
    for n in np.flatnonzero(masks.any(axis=1)).tolist():
        cells[n] = "|".join(k for k, on in zip(ANALYSED_KINDS, masks[n].tolist()) if on)
    return cells


def _accel_checks(q: NDArray[np.float64], fc: float, bound: NDArray[np.float64]
                  ) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.intp],
                             NDArray[np.float64]]:
    """Acceleration of each row n, a_n = (q[n+1] - 2 q[n] + q[n-1]) f_c^2, with the arm at rest
    before row 0 and after the last (q[-1] = q[0], q[N] = q[N-1]): a_0 is the start from rest,
    a_{N-1} the stop into the final hold. Returns ``over`` (N, 6) (|a| > bound), the largest
    |a| per joint, the first row where it occurs, and the largest |jerk| (a_n - a_{n-1}) f_c
    per joint (a_{-1} = a_N = 0). In blocks of rows: bounded memory."""
    N = q.shape[0]
    f2 = fc * fc
    over = np.empty((N, 6), dtype=bool)
    max_a = np.zeros(6)
    rows = np.zeros(6, dtype=np.intp)
    max_j = np.zeros(6)
    a_prev = np.zeros(6)  # acceleration of the row before the block (0: at rest)
    for a in range(0, N, _BLOCK):
        b = min(a + _BLOCK, N)
        seg = q[max(a - 1, 0):min(b + 1, N)]
        if a == 0:
            seg = np.vstack([q[:1], seg])
        if b == N:
            seg = np.vstack([seg, q[-1:]])
        dq = np.diff(seg, axis=0)  # rows a-1..b: steps into a..b
        acc = np.diff(dq, axis=0) * f2  # rows a..b-1
        jerk = np.abs(np.diff(np.vstack([a_prev, acc]), axis=0)) * fc
        max_j = np.maximum(max_j, jerk.max(axis=0))
        a_prev = acc[-1].copy()
        np.abs(acc, out=acc)
        np.greater(acc, bound, out=over[a:b])
        r = acc.argmax(axis=0)
        m = acc[r, np.arange(6)]
        better = m > max_a
        max_a[better], rows[better] = m[better], r[better] + a
    max_j = np.maximum(max_j, np.abs(a_prev) * fc)  # into the hold: a_N = 0
    return over, max_a, rows, max_j


def analyse(robot: Robot, T_req: NDArray[np.float64], t: NDArray[np.float64], traj: Trajectory,
            tol: Tolerances, tool=None, kin=None) -> Analysis:
    """Events and figures of a trajectory against the requested TCP poses ``T_req`` (N, 4, 4).

    Continuity is judged at execution rate: one sample per control period 1/f_c (what servoj
    does), so the bound per step is qdot_max / f_c * (1 + STEP_MARGIN) per joint. A step over
    the bound is a ``jump`` when the one-step change of velocity alone exceeds the bound (a
    discontinuity), otherwise a ``speed_limit`` (a continuous path asking for too much speed).
    Every row's acceleration (second difference times f_c^2, the arm at rest before row 0 and
    after the last) over qddot_max * (1 + STEP_MARGIN) is an ``accel_limit``.
    ``kin(q, tool)`` -> pose entries (3, 4, n) is the arm's FK where it is not the nominal one
    (a calibrated arm, `calibrated.fk_components`).
    """
    q, P, ind = traj.q, traj.P, traj.indices
    N = q.shape[0]
    fc = tol.fc
    eps = np.asarray(tol.eps)
    qd = np.asarray(tol.qdot_max)
    bound = qd / fc * (1.0 + STEP_MARGIN)
    events: list[dict[str, Any]] = []
    tt = t.tolist()

    def ev(step: int, kind: str, **kw: Any) -> None:
        events.append({"step": int(step), "t": float(tt[step]), "kind": kind, **kw})

    # singular windows per factor
    for n_f in range(3):
        name = f"P{n_f + 1}"
        for a, b in runs(np.abs(P[:, n_f]) < eps[n_f]):
            ev(a, "singular_enter", factor=name, eps=float(eps[n_f]),
               min_abs=float(np.abs(P[a:b + 1, n_f]).min()))
            if b + 1 < N:
                ev(b + 1, "singular_leave", factor=name)
    # branch switches
    if N > 1:
        ch = np.flatnonzero(np.any(ind[1:] != ind[:-1], axis=1)) + 1
        for n in ch.tolist():
            diff = [f for f, a_, b_ in zip(_FACTOR_OF_INDEX, ind[n - 1], ind[n]) if a_ != b_]
            ev(n, "branch_switch", factor="+".join(diff), **{
                "from": [int(v) for v in ind[n - 1]], "to": [int(v) for v in ind[n]]})
    # pose accuracy
    pos, rot = _pose_errors(robot, q, T_req, tool, kin)
    for n in np.flatnonzero(traj.fourbar).tolist():
        ev(n, "fourbar", factor="P2", q6=float(q[n, 5]), position_error=float(pos[n]),
           orientation_error=float(rot[n]))
    unreach = traj.reason != REASON_OK
    unreachable = []
    for a, b in runs(unreach):
        codes = sorted(set(traj.reason[a:b + 1].tolist()) - {REASON_OK})
        item = {"start": a, "end": b, "t_start": tt[a], "t_end": tt[b], "count": b - a + 1,
                "reason": "; ".join(REASON_TEXT[c] for c in codes),
                "max_position_error": float(pos[a:b + 1].max()),
                "max_orientation_error": float(rot[a:b + 1].max())}
        unreachable.append(item)
        ev(a, "unreachable", end=b, count=b - a + 1, reason=item["reason"],
           max_position_error=item["max_position_error"])
    good = ~unreach & ~traj.fourbar
    fk_pos = float(pos[good].max()) if good.any() else 0.0
    fk_rot = float(rot[good].max()) if good.any() else 0.0
    fb_res = None
    if traj.fourbar.any():
        fb_res = {"position": float(pos[traj.fourbar].max()),
                  "orientation": float(rot[traj.fourbar].max())}
    # continuity, speed, limits
    violations: list[str] = []
    warnings: list[str] = []
    if N > 1:
        over, is_jump, max_step, rows = _step_checks(q, bound)

        def step_max(a: int, b: int, h: int) -> float:  # max |dq| over steps a..b of joint h
            return float(np.abs(np.diff(q[a:b + 2, h])).max())

        for h in range(6):
            for a, b in runs(is_jump[:, h]):
                ev(a + 1, "jump", joint=_JOINT[h], end=b + 1, value=step_max(a, b, h),
                   limit=float(bound[h]))
            for a, b in runs(over[:, h] & ~is_jump[:, h]):
                ev(a + 1, "speed_limit", joint=_JOINT[h], end=b + 1,
                   value=step_max(a, b, h) * fc, limit=float(qd[h]))
        h = int(np.argmax(max_step / bound))
        r = int(rows[h])
        worst = {"step": int(r) + 1, "joint": _JOINT[h], "value": float(max_step[h]),
                 "limit": float(bound[h])}
        if over.any():
            nj = int(is_jump.any(axis=1).sum())
            ns = int((over & ~is_jump).any(axis=1).sum())
            if nj:
                violations.append(f"{nj} step(s) jump (joint change over qdot_max/f_c in one "
                                  "sample); first at step "
                                  f"{int(np.flatnonzero(is_jump.any(axis=1))[0]) + 1}")
            if ns:
                violations.append(f"{ns} step(s) over the joint speed limit; first at step "
                                  f"{int(np.flatnonzero((over & ~is_jump).any(axis=1))[0]) + 1}")
        if t.shape[0] > 1:
            dts = np.diff(t)
            med = float(np.median(dts))
            if abs(med * fc - 1.0) > 0.01:
                warnings.append(
                    f"samples are {med:.6g} s apart but f_c = {fc:g} Hz: a servoj stream runs one "
                    f"sample per {1 / fc:.6g} s, i.e. {1 / (med * fc):.3g}x the requested speed; "
                    "speeds here are judged at f_c")
    else:
        max_step = np.zeros(6)
        worst = {"step": 0, "joint": "q1", "value": 0.0, "limit": float(bound[0])}
    qdd = np.asarray(tol.qddot_max if tol.qddot_max else robot.qddot_max, dtype=float)
    a_bound = qdd * (1.0 + STEP_MARGIN)
    a_over, max_acc, a_rows, max_jerk = _accel_checks(q, fc, a_bound)

    def acc_max(a: int, b: int, h: int) -> float:  # max |a| over rows a..b of joint h
        seg = q[max(a - 1, 0):b + 2, h]
        seg = np.concatenate([q[:1, h], seg] if a == 0 else [seg])
        if b == N - 1:
            seg = np.concatenate([seg, q[-1:, h]])
        return float(np.abs(np.diff(seg, 2)).max() * fc * fc)

    for h in range(6):
        for a, b in runs(a_over[:, h]):
            ev(a, "accel_limit", joint=_JOINT[h], end=b, value=acc_max(a, b, h),
               limit=float(qdd[h]))
    ha = int(np.argmax(max_acc / a_bound))
    worst_acc = {"step": int(a_rows[ha]), "joint": _JOINT[ha], "value": float(max_acc[ha]),
                 "limit": float(qdd[ha])}
    if a_over.any():
        bad_rows = np.flatnonzero(a_over.any(axis=1))
        where = ("the start from rest" if bad_rows[0] == 0 else
                 "the stop into the final hold" if bad_rows[0] == N - 1 else
                 f"step {int(bad_rows[0])}")
        violations.append(
            f"{bad_rows.size} row(s) over the joint acceleration limit (worst "
            f"{worst_acc['value']:.4g} rad/s^2 on {worst_acc['joint']} at step "
            f"{worst_acc['step']}, limit {worst_acc['limit']:.4g}); first at {where}")
    lo, hi = robot.lower, robot.upper
    outside = (q < lo) | (q > hi)
    for h in range(6):
        for a, b in runs(outside[:, h]):
            ev(a, "joint_limit", joint=_JOINT[h], end=b,
               value=float(q[a:b + 1, h].min() if q[a, h] < lo[h] else q[a:b + 1, h].max()),
               limit=[float(lo[h]), float(hi[h])])
    if outside.any():
        violations.append(f"joint limits exceeded on {int(outside.any(axis=1).sum())} row(s)")
    if unreachable:
        violations.append(f"{int(unreach.sum())} pose(s) out of reach in {len(unreachable)} "
                          f"range(s); first at step {unreachable[0]['start']}")
    mid = _midpoint_deviation(robot, q, T_req, tool, unreach, kin)
    events.sort(key=lambda e: (e["step"], EVENT_KINDS.index(e["kind"])))
    row_events = event_cells(event_masks(P, ind, traj.reason, traj.fourbar, q, eps, bound, lo,
                                         hi, (over, is_jump) if N > 1 else None, a_over))
    return Analysis(events, row_events, unreachable, max_step, max_step * fc, bound, worst,
                    fk_pos, fk_rot, fb_res, mid, violations, warnings,
                    max_joint_accel=max_acc, max_joint_jerk=max_jerk, accel_limit=qdd,
                    worst_accel=worst_acc)


def joints_csv_digest(t: NDArray[np.float64], traj: Trajectory, row_events: list[str]
                      ) -> dict[str, Any]:
    """``{"rows": N, "sha256": ...}`` of the ``joints.csv`` bytes `joints_csv_chunks` yields:
    what binds report.json to its joints.csv (`urik export-urscript` recomputes both)."""
    import hashlib

    h = hashlib.sha256()
    for chunk in joints_csv_chunks(t, traj, row_events):
        h.update(chunk.encode("ascii"))
    return {"rows": int(traj.q.shape[0]), "sha256": h.hexdigest()}


def build_report(robot: Robot, traj: Trajectory, an: Analysis, tol: Tolerances, *,
                 source: str, t: NDArray[np.float64], tool=None,
                 notes: tuple[str, ...] = (), joints: dict[str, Any] | None = None
                 ) -> dict[str, Any]:
    """The ``report.json`` document (schema: schemas/report.schema.json). ``joints``: the
    `joints_csv_digest` of the joints.csv written beside it (computed here when None)."""
    N = traj.q.shape[0]
    fc = tol.fc
    if joints is None:
        joints = joints_csv_digest(t, traj, an.row_events)
    return {
        "urik_version": __version__,
        "source": source,
        "joints_csv": joints,
        "robot": robot.name,
        "robot_model": robot.model(),
        "robot_dh": {k: getattr(robot, k) for k in ("d1", "a2", "a3", "d4", "d5", "d6")},
        "q_min": list(robot.q_min),
        "q_max": list(robot.q_max),
        "qdot_max": list(tol.qdot_max),
        "qddot_max": list(an.accel_limit.tolist()),
        "tool": None if tool is None else np.asarray(tool).tolist(),
        "strategy": traj.strategy,
        "select": traj.select,
        "fc": fc,
        "eps": list(tol.eps),
        "eps_wrist": tol.eps_wrist,
        "eps_source": tol.source,
        "step_margin": STEP_MARGIN,
        "steps": N,
        "duration": float(t[-1] - t[0]) if N else 0.0,
        "start_indices": list(traj.start_indices),
        "start_note": traj.start_note,
        "end_indices": [int(v) for v in traj.indices[-1]] if N else list(traj.start_indices),
        "events": an.events,
        "counts": {k: sum(1 for e in an.events if e["kind"] == k) for k in ANALYSED_KINDS},
        "unreachable": an.unreachable,
        "max_joint_step": an.max_joint_step.tolist(),
        "step_bound": an.step_bound.tolist(),
        "worst_step": an.worst_step,
        "max_joint_speed": an.max_joint_speed.tolist(),
        "joint_speed_limit": list(tol.qdot_max),
        "max_joint_accel": an.max_joint_accel.tolist(),
        "joint_accel_limit": an.accel_limit.tolist(),
        "worst_accel": an.worst_accel,
        "max_joint_jerk": an.max_joint_jerk.tolist(),
        "max_fk_error": {"position": an.fk_position, "orientation": an.fk_orientation},
        "fourbar_fk_error": an.fourbar_residual,
        "midpoint_deviation": an.midpoint,
        "timing": {"solve_seconds": traj.solve_seconds,
                   "us_per_pose": traj.solve_seconds / max(N, 1) * 1e6},
        "violations": an.violations,
        "warnings": an.warnings,
        "notes": list(notes) + list(traj.notes),
        "ok": an.ok,
    }


def report_json_text(report: dict[str, Any]) -> str:
    """Deterministic JSON text (timing excluded from nothing: callers pass a fixed report)."""

    def clean(o: Any) -> Any:
        if isinstance(o, float):
            if not math.isfinite(o):
                raise ValueError("non-finite number in report")
            return o
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if isinstance(o, np.generic):
            return clean(o.item())
        return o

    return json.dumps(clean(report), indent=2, allow_nan=False) + "\n"


def _rows_text(block) -> list[str]:
    """Rows of a 2-D numeric block (an array, or a list of lists of floats: the same text) as
    comma-joined text (orjson: shortest round-trip floats)."""
    import orjson

    if len(block) == 0:
        return []
    if isinstance(block, np.ndarray):
        text = orjson.dumps(np.ascontiguousarray(block), option=orjson.OPT_SERIALIZE_NUMPY)
    else:
        text = orjson.dumps(block)
    return text[2:-2].decode("ascii").split("],[")


_IJK_TEXT = np.array([f"{i},{j},{k}" for i, j, k in BRANCHES], dtype=object)
_IJK_OF = {tuple(int(v) for v in b): txt for b, txt in zip(BRANCHES, _IJK_TEXT.tolist())}


def _line(n: int, tq: str, ijk: str, fac: str, event: str) -> str:
    return f"{n},{tq},{ijk},{fac},{event}\n"


def joints_csv_rows(a: int, t: NDArray[np.float64], q: NDArray[np.float64], ind: NDArray,
                    P: NDArray[np.float64], row_events: list[str]) -> str:
    """Rows a, a+1, ... of ``joints.csv`` (``t`` (n,), ``q`` (n, 6), ``ind`` (n, 3), ``P``
    (n, 3), the ``event`` cells), each line ending in a newline; floats as shortest
    round-trip decimals (full precision). The one row format of `urik solve` and `urik stream`
    (`joints_csv_row`: one row from plain floats, the same text)."""
    tq = _rows_text(np.column_stack([t, q]))
    ijk = _IJK_TEXT[branch_index(*np.asarray(ind).T)].tolist()
    fac = _rows_text(np.asarray(P))
    return "".join([_line(n, h, m, f, e) for n, h, m, f, e in
                    zip(range(a, a + len(tq)), tq, ijk, fac, row_events)])


def joints_csv_row(n: int, t: float, q: list[float], ind: tuple[int, int, int],
                   P: list[float], event: str) -> str:
    """`joints_csv_rows` of one row n from plain floats (the online stream)."""
    tq, fac = _rows_text([[t, *q], P])
    return _line(n, tq, _IJK_OF[ind], fac, event)


def joints_csv_chunks(t: NDArray[np.float64], traj: Trajectory, row_events: list[str],
                      chunk: int = 16384) -> Iterator[str]:
    """``joints.csv`` as text chunks: ``step,t,q1..q6,i,j,k,P1,P2,P3,event`` (see
    `joints_csv_rows`). Raises before yielding anything if a value is not finite (never NaN in
    an output file)."""
    q, P = traj.q, traj.P
    if not (np.isfinite(q).all() and np.isfinite(P).all() and np.isfinite(t).all()):
        raise SafetyError("non-finite value in the solved trajectory: nothing written",
                          fix="report this input with --debug: it is a urik bug")
    yield JOINTS_HEADER + "\n"
    N = q.shape[0]
    for a in range(0, N, chunk):
        b = min(a + chunk, N)
        yield joints_csv_rows(a, t[a:b], q[a:b], traj.indices[a:b], P[a:b], row_events[a:b])
