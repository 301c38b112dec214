"""`analyse`: the events and figures of a solved trajectory against the requested poses
(continuity, speed, acceleration, joint limits, FK accuracy, midpoint deviation) -> `Analysis`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..jointfile import EVENT_KINDS
from ..kinematics import (
    REASON_OK,
    REASON_TEXT,
    fk_components,
    pose_components,
)
from ..robots import Robot
from ..rotations import (
    chordal_angle,
    matrix_entries_to_quat_entries,
    quat_entries_to_matrix_entries,
)
from ..solver import Trajectory
from ..tolerances import STEP_MARGIN, Tolerances
from .events import _BLOCK, _step_checks, event_cells, event_masks, runs

_FACTOR_OF_INDEX = ("P3", "P2", "P1")  # i <-> P3, j <-> P2, k <-> P1 (Sec. II-B)
_JOINT = ("q1", "q2", "q3", "q4", "q5", "q6")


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
                    f"samples are {med:.6g} s apart but f_c = {fc:g} Hz: a servoj stream plays "
                    f"one sample per {1 / fc:.6g} s, so the robot would move at "
                    f"{med * fc:.3g}x the requested speed (speeds here are judged at f_c); "
                    "solve with --retime to resample the path at f_c (never faster than its "
                    "times)" + (f", or with --fc {1 / med:.6g}, the rate it is sampled at"
                                if round(1 / med, 6) >= 125.0 else ""))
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
