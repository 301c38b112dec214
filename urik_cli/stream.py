"""`urik stream`: Algorithm 1 online, one CSV pose line in, one ``joints.csv`` row out.

Each row is decided from past samples only, as on a controller, by the same code `urik solve`
runs: the line is parsed by `paths` (`parse_cells`, `_build_path`), the pose solved on the
current branch by `kinematics.ik_branch`'s closed form (`ik_one`: the same lines in plain
floats, well inside the regular set) and, outside the regular set, by the solver's
per-pose step `solver.window_step` (candidate set, eps', 4-bar step, selection); joints are
unwrapped by `angles.Unwrapper`, the ``event`` cell follows `report.event_masks`' rules row by
row (`report.EventRow`) and the row is formatted as `report.joints_csv_rows` does
(`report.joints_csv_row`). Rows equal `solver.solve` (strategy ``switch``) row for row.
Nearly every row takes plain-float forms of these steps (`stream_fast`): the pose on the
current branch where it is regular (`OnlineSolver.step_regular`), the events and the gate where
the row has no event (`StreamGate.passes`, `_Events.quiet`); the same values and decisions,
bit for bit (tests/test_stream_fast.py).

What differs from ``urik solve`` (it cannot be done online):

* no whole-trajectory shift of a joint by 2 pi into the limits (`solver.unwrap_joints` without
  ``start_q``): joints are unwrapped from the first row in (-pi, pi] (or within pi of
  ``start_q``); a joint outside its limits gets a ``joint_limit`` event at the row it leaves
  them (the same rule as the report's, on the unshifted joints);
* the "farther than 5 m: millimetres?" check applies to each pose as it comes (a pose no arm
  reaches is bad input), and "no pose is within reach" is not raised;
* it stops instead of writing an unsafe row (`StreamGate`): a row that comes from an
  unreachable pose, leaves the joint limits, steps over qdot_max / f_c (``jump`` or
  ``speed_limit`` under the report's rules, same margin) or changes the joint velocity faster
  than qddot_max (the arm at rest before row 0) is not written; `StreamStopped` (exit 1)
  names the row, joint, value and limit. Every row on stdout is safe to send.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import replace
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from . import defaults
from .angles import Unwrapper
from .errors import OptionError, PathFileError, SafetyError, opt
from .kinematics import _NP_FLOATS, REASON_OK, ik_all, ik_one, tool_matrix
from .paths import check_times, parse_cells, parse_header
from .paths.csvfile import _build_path, _check_options
from .paths.csvrows import _Lines
from .paths.directives import _directives, merge_tool
from .paths.posepath import start_posture_of
from .report import JOINTS_HEADER, EventRow
from .robots import Robot, get_robot
from .solver import (
    SolveOptions,
    _branch_row,
    _regular_mask,
    _Walker,
    choose_start,
    is_regular,
    tool_inverse,
    window_step,
)
from .stream_fast import NEAR, PoseRows, RegularIK, cell_values, row_text
from .tolerances import STEP_MARGIN, epsilon

__all__ = ["OnlineSolver", "Streamer", "StreamGate", "StreamStopped", "run_stream", "feed_lines",
           "measure_latency", "STDIN_NAME"]

STDIN_NAME = "<stdin>"
_JOINT = ("q1", "q2", "q3", "q4", "q5", "q6")
_OK8, _OK8L = np.zeros(8, dtype=np.int8), [REASON_OK] * 8  # (every branch reachable)


class StreamStopped(SafetyError):
    """The stream stopped before a row that must not reach the arm (exit code 1)."""


class StreamGate:
    """What `urik stream` refuses to write. `check` takes row n (continuous joints ``q``, its
    events, the reason code) and raises `StreamStopped` naming row, joint, value and limit:

    * ``unreachable``: the pose is out of reach (the row is the clamped nearest configuration);
    * ``joint_limit``: a joint outside [q_min, q_max];
    * ``jump`` / ``speed_limit``: a step |dq| over qdot_max / f_c * (1 + STEP_MARGIN) (the
      report's bound);
    * acceleration: |dq_n - dq_{n-1}| f_c^2 over qddot_max * (1 + STEP_MARGIN), with the arm
      at rest before row 0 (dq_0 = 0). (The report's own acceleration check belongs to the
      safety contract; this is the one place the stream applies it.)
    """

    def __init__(self, robot: Robot, fc: float, qdot_max: NDArray[np.float64]) -> None:
        self.fc = fc
        self.lower, self.upper = robot.lower.tolist(), robot.upper.tolist()
        self.step_bound = (np.asarray(qdot_max) / fc * (1.0 + STEP_MARGIN)).tolist()
        self.accel = (robot.accels * (1.0 + STEP_MARGIN)).tolist()
        self._q: list[float] | None = None
        self._dq = [0.0] * 6  # at rest before row 0
        self._lim = list(zip(self.lower, self.upper, self.step_bound, self.accel))

    def passes(self, q: list[float]) -> list[float] | None:
        """The step dq of a row (n >= 1) that `check` lets through on its joint limits, step
        and acceleration bounds (the same tests, nothing changed), else None."""
        if self._q is None:
            return None
        f2 = self.fc * self.fc
        dq = []
        for x, p, dp, (lo, hi, b, a) in zip(q, self._q, self._dq, self._lim):
            d = x - p
            if not (lo <= x <= hi and abs(d) <= b and abs(d - dp) * f2 <= a):
                return None
            dq.append(d)
        return dq

    def accept(self, q: list[float], dq: list[float]) -> None:
        """Row q passed (`passes` gave ``dq``, and it is reachable): the next row's state."""
        self._q, self._dq = q, dq

    def check(self, n: int, q: list[float], events: str, reason: int, where: str) -> None:
        def stop(what: str, fix: str) -> None:
            raise StreamStopped(f"row {n}: {what}; stream stopped, rows 0..{n - 1} were written"
                                if n else f"row 0: {what}; stream stopped, nothing written",
                                where=where, fix=fix)

        if "unreachable" in events:
            from .calibrated import REASON_TEXT  # (the nominal reasons and the calibrated one)

            stop(f"pose out of reach ({REASON_TEXT.get(reason, reason)})",
                 "keep the path inside the arm's workspace")
        for h, (x, lo, hi) in enumerate(zip(q, self.lower, self.upper, strict=True)):
            if not lo <= x <= hi:
                stop(f"{_JOINT[h]} = {x:.6g} rad outside its limits [{lo:.6g}, {hi:.6g}]",
                     f"start from other joints ({opt('start_q')}) or keep the path inside the "
                     "limits")
        if self._q is not None:
            dq = [a - b for a, b in zip(q, self._q, strict=True)]
            if not all(abs(d) <= b for d, b in zip(dq, self.step_bound)):  # (any over: the
                worst = max(range(6), key=lambda h: abs(dq[h]) / self.step_bound[h])  # worst is)
                kind = "jump" if "jump" in events else "step over the speed limit"
                stop(f"{kind}: {_JOINT[worst]} moves {abs(dq[worst]):.6g} rad in one period, "
                     f"limit {self.step_bound[worst]:.6g} rad (qdot_max / f_c)",
                     "slow the path down or keep it away from the singular sets")
        else:
            dq = [0.0] * 6
        f2 = self.fc * self.fc
        acc = [abs(a - b) * f2 for a, b in zip(dq, self._dq, strict=True)]
        if not all(a <= b for a, b in zip(acc, self.accel)):
            worst = max(range(6), key=lambda h: acc[h] / self.accel[h])
            stop(f"{_JOINT[worst]} accelerates at {acc[worst]:.6g} rad/s^2, limit "
                 f"{self.accel[worst]:.6g} rad/s^2 (qddot_max; the arm is at rest before row 0)",
                 "ramp the path's speed up and down more gently")
        self._q, self._dq = q, dq


class OnlineSolver:
    """Algorithm 1 (strategy ``switch``) one flange pose at a time: `solver.solve`'s start rule
    (`choose_start`), its vectorised test of the current branch (lines 4-8) on one pose, and
    its per-pose step `window_step` (lines 9-24) on the last ``history`` rows.

    `step` takes a flange pose T06 (4, 4) and returns
    ``(q wrapped (6,), P (3,), reason, (i, j, k), fourbar)`` (q and P as lists of floats);
    `step_regular` the same from T06's top rows in plain floats where the current branch is
    regular (None elsewhere: then `step`).
    """

    def __init__(self, robot: Robot, opts: SolveOptions) -> None:
        self.robot = robot
        self.opts = opts
        self.start: tuple[int, int, int] | None = None
        self.start_note = ""
        self._eps = np.asarray(opts.tol.eps, dtype=float)
        self._eps_l = tuple(self._eps.tolist())
        # `ik_one` uses math's functions where every |Pn| >= near (well inside the regular set,
        # where their rounding cannot change the regular test or the joints beyond 1e-12),
        # else numpy's; `step_regular` runs the same two (near >= eps: regular in the first)
        self._near = max(0.05, 2.0 * float(self._eps.max()))
        self._regular = RegularIK(robot, (self._near,) * 3)
        self._regular_np = RegularIK(robot, self._eps_l, _NP_FLOATS)
        self._final = RegularIK(robot, (0.0, 0.0, 0.0), _NP_FLOATS)  # (any |Pn|)
        self._irregular = False
        # the walker looks back max(history, 3) rows (the prediction: 2; its error, the
        # second difference of `_Walker.extrapolation_error`: 3)
        self._K = max(opts.history, 3)
        self._buf = np.zeros((self._K + 1, 6))  # the walker's rows (`_numpy_step` fills it)
        self._past: list[list[float]] = []  # the last K rows, oldest first
        self._walker = _Walker(robot, opts, self._buf)
        self._cur: tuple[int, int, int] = (1, 1, 1)
        self.n = 0

    def _numpy_step(self, n: int, T06: NDArray[np.float64], cur: tuple[int, int, int]
                    ) -> tuple:
        """Lines 4-24 as `solver._solve_switch` runs them, on `ik_all` of the pose (bit-equal to
        `ik_branch` on each branch, tests/test_stream_rows.py; one numpy pass instead of two):
        the current branch's row if regular, else `window_step`. Where every branch's closed
        form is final (reachable, no refit), its 8 rows come from `RegularIK` by numpy's
        functions on floats (ik_all's, bit for bit: tests/test_stream_fast.py) at a fraction of
        ik_all's cost on one pose."""
        if self._past:  # the last K rows into the walker's buffer, oldest first
            self._buf[:len(self._past)] = self._past
        rows = self._final.rows8(T06[:3].tolist())
        if rows is not None:  # ik_all's rows, bit for bit: no refit
            P8l = [list(r[1]) for r in rows]
            q8, P8 = np.array([r[0] for r in rows]), np.array(P8l)
            out = window_step(self._walker, min(n, self._K), T06, cur, q8, P8, _OK8, P8l,
                              _OK8L)
            if out is None:  # the current branch is regular
                b = _branch_row(cur)
                out = (q8[b], P8[b], REASON_OK, cur, False)
            return out
        q8, P8, r8 = ik_all(self.robot, T06[None])
        b = _branch_row(cur)
        if _regular_mask(P8[0, b:b + 1], r8[0, b:b + 1], self._eps)[0]:
            return q8[0, b], P8[0, b], int(r8[0, b]), cur, False
        out = window_step(self._walker, min(n, self._K), T06, cur, q8[0], P8[0], r8[0])
        if out is None:  # (the regular test above said otherwise: does not happen)
            out = (q8[0, b], P8[0, b], int(r8[0, b]), cur, False)
        return out

    def step(self, T06: NDArray[np.float64]) -> tuple:
        n = self.n
        if n == 0:
            self.start, self.start_note = choose_start(self.robot, T06, self.opts)
            self._cur = self.start
        cur = self._cur
        # plain floats (unless `step_regular` just found this pose's ik_one answer irregular)
        one = None if self._irregular else ik_one(self.robot, T06, *cur, near=self._near)
        self._irregular = False
        if one is not None and is_regular(one[1], one[2], self._eps_l):
            out = (one[0], list(one[1]), REASON_OK, cur, False)
        else:
            q, P, r, ind, fb = self._numpy_step(n, T06, cur)
            out = (q.tolist(), P.tolist(), int(r), tuple(int(v) for v in ind), bool(fb))
        return self._record(out)

    def step_regular(self, E: list[list[float]]) -> tuple | None:
        """`step` of a pose after the first, given as its top three rows ``E`` (plain floats),
        where the current branch is regular and ik_one's closed form final there
        (`stream_fast.RegularIK`: the values `step`'s ik_one gives); else None, nothing
        changed."""
        if self.n == 0:
            return None
        cur = self._cur
        one = self._regular(E, *cur)
        if one is NEAR:
            one = self._regular_np(E, *cur)
            # (ik_one's answer, reachable and final, some |Pn| < eps_n: `step` skips ik_one)
            self._irregular = one is NEAR
        if one is None or one is NEAR:
            return None
        return self._record((one[0], list(one[1]), REASON_OK, cur, False))

    def _record(self, out: tuple) -> tuple:
        self._cur = out[3]
        past = self._past
        past.append(out[0])
        if len(past) > self._K:
            del past[0]
        self.n += 1
        return out


class Streamer:
    """Line-in, line-out `urik stream` state: `feed` one input line, get the text to write
    (the ``joints.csv`` header for the input header, a row per pose, None for comments/blank).
    ``# urik robot|tool|start:`` lines above the header count as in a CSV file `urik solve`
    reads (`_read_directives`); the robot only with ``robot_from_input`` (no robot option given).
    ``fc`` None: the robot's controller rate (`Robot.fc`: 125 Hz on CB3), as `urik solve`.
    """

    def __init__(self, *, robot: Robot, fc: float | None = None,
                 start_indices: tuple[int, int, int] | None = None,
                 start_q: Iterable[float] | None = None, tool: Any = None,
                 units: str = defaults.UNITS, angles: str = defaults.ANGLES,
                 select: str = defaults.SELECT, history: int = defaults.HISTORY,
                 qdot_max: Any = None, eps: Any = None, eps_wrist: float | None = None,
                 source: str = STDIN_NAME, calibration: Any = None,
                 robot_from_input: bool = False) -> None:
        _check_options(units, angles, robot.fc if fc is None else fc)
        self.source = source
        self._fc = None if fc is None else float(fc)  # (None: the robot's, as `urik solve`)
        self.units, self.angles = units, angles
        self._limits, self._select, self._history = (qdot_max, eps, eps_wrist), select, history
        self._calibration = calibration
        sq = None if start_q is None else tuple(float(v) for v in start_q)
        tool = tool_matrix(None if tool is None else np.asarray(tool, dtype=float))
        self._given = (robot_from_input, tool, start_indices is None and sq is None)
        self._configure(robot, tool, start_indices, sq, "")
        self._T1 = np.zeros((1, 4, 4))  # (a TCP pose's array for that product, and T06's)
        self._T1[0, 3, 3] = 1.0
        self._T06 = np.empty((1, 4, 4))
        self.line_no = 0
        self.header: list[str] | None = None
        self._head: list[tuple[int, str]] = []  # (line, text) of `# urik ...` lines above it
        self.rows = 0
        self._t_prev: tuple[float, int] | None = None  # (t, line) of the previous row
        self._t0: float | None = None  # first time of a clock column (timestamp: t from it)

    def _configure(self, robot: Robot, tool, start_indices, start_q, start_source: str
                   ) -> None:
        """The state that depends on the robot, the tool offset (4, 4) and the start."""
        self.robot = robot
        self.fc = float(robot.fc) if self._fc is None else self._fc
        tol = epsilon(robot, self.fc, *self._limits)
        self.tol = tol
        self.opts = SolveOptions(tol=tol, strategy="switch", select=self._select,
                                 history=self._history, start_indices=start_indices,
                                 start_q=start_q, start_source=start_source)
        self.solver = OnlineSolver(robot, self.opts)
        self.gate = StreamGate(robot, self.fc, np.asarray(tol.qdot_max, dtype=float))
        self._bound = np.asarray(self.gate.step_bound)  # (qdot_max / f_c, with the margin)
        self._cal = None  # --calibration: every row refined on the real arm
        if self._calibration is not None:
            from .calibrated_path import RowRefiner

            self._cal = RowRefiner(self._calibration, tol.eps, self.gate.step_bound,
                                   np.asarray(self.gate.accel) / (self.fc * self.fc), start_q)
        self._tool = tool
        self._tool_inv = tool_inverse(tool)  # `solver.flange_poses`' T06 = T inv(T_tool)
        self._unwrap = Unwrapper(start_q)
        self._eps = np.asarray(tol.eps, dtype=float)
        self._events = _Events(tol.eps, self._bound, robot.lower, robot.upper)

    def _read_directives(self) -> None:
        """The ``# urik robot|tool|start:`` lines above the header, read as `urik solve` reads
        a CSV file's (`paths.directives`): the input's robot where none was given
        (``robot_from_input``), its tool offset where no option gives one (an option that
        contradicts it is refused: `merge_tool`) and its start where no option gives one."""
        if not self._head:
            return
        lines = [""] * self.line_no
        for ln, text in self._head:
            lines[ln - 1] = text
        meta = _directives("\n".join(lines), self.source)
        robot_from_input, tool, start_free = self._given
        robot = self.robot
        if robot_from_input and meta.get("robot") is not None:
            robot = get_robot(meta["robot"])
            if robot is not self.robot and self._calibration is not None:
                raise OptionError(f"the input names robot {robot.name} ('# urik robot:'), "
                                  f"the calibration was read for {self.robot.name}",
                                  where=self.source, fix=f"give the robot ({opt('robot')})")
        tool = merge_tool(tool, meta.get("tool"), self.source)
        si, sq, key = self.opts.start_indices, self.opts.start_q, ""
        if start_free:
            si, sq, key = start_posture_of(meta.get("start"))
        if robot is not self.robot or tool is not self._tool or key:
            self._configure(robot, tool, si, sq, f"{self.source}: {key}" if key else "")

    # ------------------------------------------------------------------ input
    def feed(self, line: str) -> str | None:
        """One input line (with or without its newline) -> output text (no newline) or None."""
        self.line_no += 1
        h = line.find("#")
        s = (line if h < 0 else line[:h]).strip()
        if not s:
            if h >= 0 and self.header is None and "urik" in line:
                self._head.append((self.line_no, line.rstrip("\r\n")))
            return None
        if self.header is None:
            if self.line_no == 1 and s.startswith("\ufeff"):
                s = s[1:].strip()
            where = f"{self.source}:{self.line_no}"
            h = parse_header(s, where, strict=True)
            if h.pos_scale is not None or h.ang_scale is not None or h.t_scale != 1.0:
                raise PathFileError("units in the header of a stream", where=where,
                                    fix=f"name the columns t,x,y,z,... and give "
                                        f"{opt('units')}/{opt('angles')}")
            self._h = h
            self.delim, self.header, self._idx, self._form = h.delim, list(h.names), h.idx, h.form
            self._ncol, self._it = len(self.header), h.idx.get("t")
            self._pose_rows = PoseRows(h.idx, h.form, self.units, self.angles)
            self._read_directives()
            return JOINTS_HEADER
        return self._branch_row(s)

    def finish(self) -> None:
        """End of input: raise if there was no header, or no data row."""
        if self.header is None:
            raise PathFileError("no header: empty input", where=self.source,
                                fix="first line: the column names, e.g. t,x,y,z,rx,ry,rz")
        if self.rows == 0:
            raise PathFileError("header only: no data rows", where=self.source,
                                fix="send one row per pose after the header")

    def _pose(self, s: str) -> tuple[float, list | None, NDArray[np.float64] | None,
                                      list | None]:
        """Time [s], the TCP pose's top rows in plain floats (None: it came from
        `_build_path`), the flange pose T06 (4, 4) (None until needed: the rows' array, or with
        a tool ``self._T06[0]``) and T06's top rows in plain floats for
        `OnlineSolver.step_regular` (None: go the numpy way) of a data line, checked as
        `paths` checks a file's rows (`PoseRows`: `paths.pose_of_cells`, where it applies)."""
        ln, src = self.line_no, self.source
        vals = cell_values(s, self._ncol, self.delim)
        if vals is None:
            vals = parse_cells(s, self.header, self.delim, f"{src}:{ln}")
        T = self._pose_rows(vals)  # (`pose_of_cells`' top rows)
        T06 = E = None
        if T is None:
            pp = _build_path(np.array([vals]), self._h, _Lines("", 0, ln, 1, [ln]), src,
                             self.units, self.angles, self.fc,
                             far_where=f"{src}:{ln}, column x,y,z")
            T06 = pp.T[0] if self._tool_inv is None else (pp.T @ self._tool_inv)[0]
        elif self._tool_inv is None:
            E = T
        else:  # (numpy's product, as `solver.flange_poses` forms it, into buffers)
            self._T1[0, :3] = T
            np.matmul(self._T1, self._tool_inv, out=self._T06)
            E = self._T06[0, :3].tolist()
        it = self._it
        if it is not None:
            t = vals[it]
            if self._h.t_relative:  # a clock column (timestamp): t from its first value
                self._t0 = t if self._t0 is None else self._t0
                t = t - self._t0
            if self._t_prev is not None and not t > self._t_prev[0]:
                check_times(np.array([self._t_prev[0], t]),
                            _Lines("", 0, ln, 2, [self._t_prev[1], ln]), src)
            self._t_prev = (t, ln)
        else:
            t = self.rows / self.fc
        return t, T, T06, E

    def _branch_row(self, s: str) -> str:
        t, T, T06, E = self._pose(s)
        n = self.rows
        out = None if E is None or self._cal is not None else self.solver.step_regular(E)
        if out is None:
            if T06 is None:
                T06 = np.array([*T, [0.0, 0.0, 0.0, 1.0]]) if self._tool_inv is None else \
                    self._T06[0].copy()
            out = self.solver.step(T06)
        qw, P, reason, ind, fb = out
        if self._cal is not None:
            from .calibrated import REASON_NOT_REFINED

            qc, ind, Pc, ok, restart = self._cal.follow(np.asarray(T06), qw, ind, P,
                                                        reason == REASON_OK)
            if ok:  # (the real arm's row: the nominal one refined, or continued)
                qw, P, reason = [float(v) for v in qc], [float(v) for v in Pc], REASON_OK
                if restart:  # Algorithm 1 again from the next pose, on the branch nearest qw
                    self.solver = OnlineSolver(self.robot, replace(
                        self.opts, start_q=tuple(qw), start_indices=None,
                        start_source="calibrated continuation"))
            elif reason == REASON_OK:  # reported as unreachable: the real arm does not reach
                reason = REASON_NOT_REFINED  # it on this branch
        q = self._unwrap.push(qw)
        if not all(map(math.isfinite, q + P)):
            raise SafetyError("non-finite value in a trajectory row: refusing to write it",
                              fix="report this input with --debug: it is a urik bug")
        gate = self.gate
        dq = gate.passes(q) if reason == REASON_OK and not fb else None
        if dq is not None and self._events.quiet(q, dq, P, ind):
            gate.accept(q, dq)  # (no event, nothing the gate refuses)
            ev = ""
        else:
            ev = self._events.push(q, P, ind, reason, fb)
            gate.check(n, q, ev, reason, f"{self.source}:{self.line_no}")
        self.rows = n + 1
        return row_text(n, t, q, ind, P, ev)


class _Events(EventRow):
    """`report.EventRow` with the shortcut of a quiet row: `quiet` takes a reachable row that
    is no 4-bar step and that the gate passes (`StreamGate.passes`: so no joint is over its
    limits or its step bound) and, when its factors are outside their windows, as the
    previous row's were, on the same branch, records it as `push` would and returns True
    (its event cell is empty under `_kinds_rule`); else False, nothing changed."""

    _NO3, _NO6 = (False,) * 3, (False,) * 6

    def quiet(self, q: list[float], dq: list[float], P, ind: tuple[int, int, int]) -> bool:
        pv = self._prev
        if pv is None or pv[3] != ind or any(pv[2]):
            return False
        e0, e1, e2 = self.eps
        if not (abs(P[0]) >= e0 and abs(P[1]) >= e1 and abs(P[2]) >= e2):
            return False
        self._prev = (q, dq, self._NO3, ind, self._NO6, self._NO6)
        return True


def run_stream(stdin: TextIO, stdout: TextIO, *, robot: Robot, fc: float | None,
               start_indices: tuple[int, int, int] | None, start_q: Iterable[float] | None,
               tool: Any, units: str, angles: str, select: str, history: int = defaults.HISTORY,
               qdot_max: Any = None, eps: Any = None, eps_wrist: float | None = None,
               calibration: Any = None, robot_from_input: bool = False) -> None:
    """`urik stream`: read CSV pose lines from ``stdin``, write the ``joints.csv`` header and one
    row per pose to ``stdout``, flushed per line (`Streamer`: ``robot_from_input`` lets a
    ``# urik robot:`` line above the header name the robot). Raises `PathFileError` (exit 2) naming
    ``<stdin>:LINE, column NAME`` on a malformed line, `StreamStopped` (exit 1) before a row
    `StreamGate` refuses; rows already written stay written (each was safe to send)."""
    st = Streamer(robot=robot, fc=fc, start_indices=start_indices, start_q=start_q, tool=tool,
                  units=units, angles=angles, select=select, history=history,
                  qdot_max=qdot_max, eps=eps, eps_wrist=eps_wrist, calibration=calibration,
                  robot_from_input=robot_from_input)
    feed_lines(st, stdin, stdout)


def feed_lines(st: Streamer, stdin: TextIO, stdout: TextIO) -> None:
    """The stream's loop: each line of ``stdin`` through ``st.feed``, each row written to
    ``stdout`` and flushed at once, then ``st.finish()`` at the end of the input."""
    write, flush, readline = stdout.write, stdout.flush, stdin.readline
    feed = st.feed
    while True:
        line = readline()
        if not line:
            break
        out = feed(line)
        if out is not None:
            write(out + "\n")
            flush()
    st.finish()


class _Sink:
    """A stdout stand-in for timing: keeps the text, flush is a no-op call."""

    def __init__(self) -> None:
        self.parts: list[str] = []
        self.write = self.parts.append

    def flush(self) -> None:
        pass


def measure_latency(lines: list[str], **kw: Any) -> NDArray[np.float64]:
    """Per-pose latency [µs] of the stream, from line read to line written (written into an
    in-memory sink and flushed), one value per data row written, in input order (a stream the
    gate stops ends there: the rows before the stop). ``lines`` are the CSV lines (header
    first); ``kw`` are `Streamer`'s options (``robot`` required)."""
    st = Streamer(**kw)
    sink = _Sink()
    feed, write, flush = st.feed, sink.write, sink.flush
    clock = time.perf_counter_ns
    out = []
    try:
        for line in lines:
            before = st.rows
            t0 = clock()
            text = feed(line)
            if text is not None:
                write(text + "\n")
                flush()
                t1 = clock()
                if st.rows > before:
                    out.append(t1 - t0)
        st.finish()
    except StreamStopped:
        pass
    return np.asarray(out, dtype=float) * 1e-3
