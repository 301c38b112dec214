"""`urik stream`: Algorithm 1 online, one CSV pose line in, one ``joints.csv`` row out.

Each row is decided from past samples only, as on a controller. The hot path is a scalar
(pure ``math``) single-pose, single-branch closed-form IK, `ik_scalar` (eqs. 1-12, the same
formulas, atan2 forms, clamping and reason codes as `kinematics.ik_branch`); the 8 branches,
the candidate set and the 4-bar step (Alg. 1 lines 9-24) run only inside singular windows,
through the solver's own `_candidate_set` / `_Walker`, so rows equal `solver.solve` (strategy
``switch``) row for row. Where min |Pn| < 0.05 (ill-conditioned joints) the scalar IK uses
numpy's arctan2, which on SIMD builds differs from libm's by an ulp, so rows match there too.

What differs from ``urik solve`` (it cannot be done online):

* no whole-trajectory shift of a joint by 2 pi into the limits (`solver.unwrap_joints` without
  ``start_q``): joints are unwrapped from the first row in (-pi, pi] (or within pi of
  ``start_q``); a joint outside its limits gets a ``joint_limit`` event at the row it leaves
  them (the same rule as the report's, on the unshifted joints);
* the "every pose is farther than 5 m: millimetres?" check looks at the first pose only, and
  "no pose is within reach" is not raised (each unreachable row is flagged ``unreachable``).

The ``event`` column uses the report's rules (`report.analyse`) and equals solve's column:
every kind is decidable from the current and the two previous rows (``jump`` at the first step
of a run of steps over qdot_max/f_c whose velocity change is over the bound too;
``speed_limit`` on every other step over the bound; ``singular_leave`` on the first row back
outside eps).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray
from orjson import dumps as _dumps

from .cells import number
from .errors import PathFileError
from .kinematics import (
    _NEAR_Q6_S5,
    FOLD_FIT,
    REASON_OK,
    fold_width,
    free_q6_bound,
    ik_branch,
    tool_matrix,
    wrap_angle,
)
from .kinematics import _REACH_TOL_RAD as _TOL_RAD
from .paths import FAR_LIMIT, ORIENTATION_COLUMNS, ORTHO_FIX, ORTHO_REFUSE, _columns, _sniff
from .report import EVENT_KINDS, JOINTS_HEADER
from .robots import Robot
from .rotations import orthonormality_error, orthonormalize
from .solver import _BRANCH_TUPLES, SolveOptions, _candidate_set, _Walker, choose_start
from .tolerances import STEP_MARGIN, epsilon

__all__ = ["ik_scalar", "OnlineSolver", "Streamer", "run_stream", "measure_latency",
           "STDIN_NAME"]

STDIN_NAME = "<stdin>"
_PI = math.pi
_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi
# the constants of kinematics.ik_branch (kept equal; tests compare against it)
_REACH_TOL_M = 1e-8
_EPS = float(np.finfo(float).eps)
_QUAT_ZERO = 1e-3
_ORDER = {k: n for n, k in enumerate(EVENT_KINDS)}
_NO_JUMP = [False] * 6

_sin, _cos, _atan2, _sqrt = math.sin, math.cos, math.atan2, math.sqrt
_np_arctan2 = np.arctan2
#: Below this min |Pn| the joints' sensitivity to 1-ulp differences (~1/(|P1| |P2|) near the
#: elbow/wrist sets) could exceed 1e-13: the pose is re-solved with numpy's own atan2, which
#: may differ from libm's by an ulp (SIMD builds), so that rows equal `ik_branch`'s there too.
_NEAR = 0.05


def _atan2_np(y: float, x: float) -> float:
    """numpy's arctan2 on two floats (bit-equal to the vectorised `ik_branch`)."""
    return float(_np_arctan2(y, x))

Pose12 = tuple  # (r11, r12, r13, r21, r22, r23, r31, r32, r33, px, py, pz), row-major


def _consts(robot: Robot) -> tuple[float, ...]:
    a2, a3, d4 = robot.a2, robot.a3, robot.d4
    return (a2, a3, robot.d1, d4, robot.d5, robot.d6,
            -2.0 * abs(d4) * _REACH_TOL_M,
            _REACH_TOL_M * (abs(a2) + abs(a3)) / abs(a2 * a3),
            2.0 * a2 * a3, (a2 + a3) ** 2, (a2 - a3) ** 2, abs(a2),
            abs(a2) + abs(a3) + abs(robot.d1) + abs(d4) + abs(robot.d5) + 2.0 * abs(robot.d6),
            robot)


def _fold(c: tuple, r2: float, h2: float) -> float:
    """`kinematics.fold_width` (numpy's arctan2, bit-equal to `_ik_terms`'s) on one pose."""
    return float(fold_width(c[13], r2, h2))


def _free_q6(c: tuple, hAB: float, r2: float, h2: float) -> bool:
    """|s5| = hAB within `kinematics.free_q6_bound` (q6 of eq. 8 free). The exact bound costs
    numpy calls: first a cheap upper bound of it (atan(y / |d4|) <= y / |d4|)."""
    d4 = abs(c[3])
    sig = 8.000001 * _EPS * (2.0 * _sqrt(r2) * c[12] + r2 + d4 * d4)  # >= `_h2_noise`
    hp = h2 + sig
    ub = 2.0 * (_sqrt(hp if hp > 0.0 else 0.0) / d4 * (1.0 + 1e-9) + 16.0 * _EPS) + _TOL_RAD
    return hAB <= ub and hAB <= float(free_q6_bound(_fold(c, r2, h2)))


def _ik1(c: tuple[float, ...], m: Pose12, i: int, j: int, k: int, q6: float | None = None,
         _atan2=_atan2):
    """Scalar eqs. (1)-(12) on one branch; None at the exact wrist singularity (|s5| < 1e-13,
    q6 free: eq. (8) is rounding noise and `ik_branch` may take q6 from its grid), where the
    caller defers to `ik_branch` so that both give the same answer on the same pose."""
    a2, a3, d1, d4, d5, d6, sh_tol, tol_el, two_a2a3, apa2, ama2, abs_a2 = c[:12]
    xx, yx, zx, xy, yy, zy, xz, yz, zz, px, py, pz = m
    p5x = px - d6 * zx  # eq. (1)
    p5y = py - d6 * zy
    r2 = p5x * p5x + p5y * p5y
    h2 = r2 - d4 * d4
    beta2 = _atan2(_sqrt(h2 if h2 > 0.0 else 0.0), d4)  # eq. (3), atan2 form
    if q6 is not None and _fold(c, r2, h2) > FOLD_FIT:
        return None  # Solve4Bar next to the shoulder fold: q1 is fitted to q6 (`ik_branch`)
    q1 = _atan2(p5y, p5x) + i * beta2 + _HALF_PI  # eq. (2)
    s1, c1 = _sin(q1), _cos(q1)
    A = s1 * xx - c1 * xy
    B = s1 * yx - c1 * yy
    C = s1 * zx - c1 * zy
    w6 = (px * s1 - py * c1 - d4) / d6  # eq. (6) argument, checked only
    hAB = _sqrt(A * A + B * B)  # as `_ik_terms` computes it (bit-equal answers)
    q5 = j * _atan2(hAB, C)  # eq. (6), atan2 form
    s5, c5 = _sin(q5), _cos(q5)
    free = q6 is None  # q6 from eq. (8), not imposed
    if free:
        if _free_q6(c, hAB, r2, h2):
            return None  # q6 free: eq. (8) is noise or every q6 reproduces the rotation
        q6 = _atan2(-j * B, j * A)  # eq. (8)
    else:
        q6 = q6 + 0.0 * q5
    s6, c6 = _sin(q6), _cos(q6)
    o4x = p5x + d5 * (s6 * xx + c6 * yx)
    o4y = p5y + d5 * (s6 * xy + c6 * yy)
    o4z = pz - d6 * zz + d5 * (s6 * xz + c6 * yz)
    x4x = c5 * (c6 * xx - s6 * yx) - s5 * zx
    x4y = c5 * (c6 * xy - s6 * yy) - s5 * zy
    x4z = c5 * (c6 * xz - s6 * yz) - s5 * zz
    q234 = _atan2(x4z, c1 * x4x + s1 * x4y)
    u = c1 * o4x + s1 * o4y  # eq. (9)
    v = o4z - d1
    n2 = u * u + v * v
    omc = (apa2 - n2) / two_a2a3
    opc = (n2 - ama2) / two_a2a3
    if h2 < sh_tol:
        reason = 1
    elif abs(w6) > 1.0 + 1e-9:
        reason = 2
    elif omc < -tol_el or opc < -tol_el:
        reason = 3
    else:
        reason = 0
    if (omc < 0.0 or opc < 0.0) and free and reason in (0, 3) and (
            hAB <= _NEAR_Q6_S5 or _fold(c, r2, h2) > FOLD_FIT):
        return None  # 2R clamped, q1 or q6 ill-conditioned: re-fitted by `ik_branch`
    omc = 0.0 if omc < 0.0 else (2.0 if omc > 2.0 else omc)
    opc = 0.0 if opc < 0.0 else (2.0 if opc > 2.0 else opc)
    q3 = k * 2.0 * _atan2(_sqrt(omc), _sqrt(opc))  # eq. (10), atan2 form
    s3, c3 = _sin(q3), _cos(q3)
    mm = a2 + a3 * c3
    q2 = _atan2(-a3 * s3 * u + mm * v, mm * u + a3 * s3 * v)  # eq. (11)
    q4 = q234 - q2 - q3  # eq. (12)
    w = wrap_angle
    q2w, q3w = w(q2), w(q3)
    P3 = (a2 * _cos(q2w) + a3 * _cos(q2w + q3w) + d5 * _sin(q234)) / abs_a2  # eq. (14)
    return (w(q1), q2w, q3w, w(q4), w(q5), w(q6)), (s3, s5, P3), reason


def _pose12(T: Any) -> Pose12:
    T = np.asarray(T, dtype=float)
    return tuple(T[:3, :3].reshape(-1).tolist() + T[:3, 3].tolist())


def _matrix(m: Pose12) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, :3] = np.reshape(m[:9], (3, 3))
    T[:3, 3] = m[9:]
    return T


def _ik_numpy(robot: Robot, m: Pose12, i: int, j: int, k: int, q6: float | None = None):
    q, P, r = ik_branch(robot, _matrix(m), i, j, k, q6=q6)
    return tuple(q.tolist()), tuple(P.tolist()), int(r)


def ik_scalar(robot: Robot, T06: Any, i: int, j: int, k: int, q6: float | None = None
              ) -> tuple[tuple[float, ...], tuple[float, float, float], int]:
    """Closed-form IK of one flange pose ``T06`` (4, 4) on branch (i, j, k), pure ``math``
    (~20x faster than `ik_branch` on one pose, equal to it to rounding). With ``q6`` given,
    q6 is imposed (Solve4Bar). Returns ``(q (6,) [rad] in (-pi, pi], (P1, P2, P3), reason)``."""
    m = _pose12(T06)
    i, j, k = int(i), int(j), int(k)
    c = _consts(robot)
    q6f = None if q6 is None else float(q6)
    out = _ik1(c, m, i, j, k, q6f)
    if out is not None and min(abs(v) for v in out[1]) < _NEAR:
        out = _ik1(c, m, i, j, k, q6f, _atan2_np)
    return out if out is not None else _ik_numpy(robot, m, i, j, k, q6f)


class OnlineSolver:
    """Algorithm 1 (strategy ``switch``) one flange pose at a time, with `solver.solve`'s
    start rule (`choose_start`) and selection (`SolveOptions.select`, ``history``).

    `step` takes a flange pose as 12 floats (row-major rotation, then position [m]) and returns
    ``(q wrapped (6,), (i, j, k), (P1, P2, P3), reason, fourbar)``.
    """

    def __init__(self, robot: Robot, opts: SolveOptions) -> None:
        self.robot = robot
        self.opts = opts
        self.start: tuple[int, int, int] | None = None
        self.start_note = ""
        self._c = _consts(robot)
        self._eps = tuple(float(e) for e in opts.tol.eps)
        self._eps_np = np.asarray(opts.tol.eps, dtype=float)
        self._eps_w = float(opts.tol.eps_wrist)
        K = max(opts.history, 2)
        self._K = K
        self._buf = np.zeros((K + 1, 6))  # past rows for _Walker (reference, 4-bar history)
        self._walker = _Walker(robot, opts, self._buf)
        self._past: list[tuple[float, ...]] = []
        self._cur: tuple[int, int, int] = (1, 1, 1)
        self.n = 0

    def _ik(self, m: Pose12, i: int, j: int, k: int, exact: bool = False):
        out = None if exact else _ik1(self._c, m, i, j, k)
        if out is None or min(abs(out[1][0]), abs(out[1][1]), abs(out[1][2])) < _NEAR:
            out = _ik1(self._c, m, i, j, k, None, _atan2_np)
        return out if out is not None else _ik_numpy(self.robot, m, i, j, k)

    def step(self, m: Pose12):
        n = self.n
        if n == 0:
            self.start, self.start_note = choose_start(self.robot, _matrix(m), self.opts)
            self._cur = self.start
        cur = self._cur
        q, P, r = self._ik(m, *cur)
        e1, e2, e3 = self._eps
        fb = False
        if not (r == REASON_OK and abs(P[0]) >= e1 and abs(P[1]) >= e2 and abs(P[2]) >= e3):
            q, P, r, cur, fb = self._window(m, cur, q, P, r)
            self._cur = cur
        self._past.append(q)
        if len(self._past) > self._K:
            del self._past[0]
        self.n = n + 1
        return q, cur, P, r, fb

    def _window(self, m: Pose12, cur, q, P, r):
        """Alg. 1 lines 9-24 on one pose (as `solver._solve_switch`'s sequential window)."""
        n = self.n
        idx = min(n, self._K)
        if idx:
            self._buf[:idx] = self._past[-idx:]
        w = self._walker
        if r == REASON_OK and abs(P[1]) < w.wrist_eps(P):
            qf, Pf, ind4 = w.fourbar(idx, _matrix(m), cur)
            if qf is not None:
                return tuple(qf.tolist()), tuple(Pf.tolist()), REASON_OK, ind4, True
        sols = [self._ik(m, b[0], b[1], b[2], True) for b in _BRANCH_TUPLES]
        q8 = np.array([s[0] for s in sols])
        P8 = np.array([s[1] for s in sols])
        r8 = np.array([s[2] for s in sols], dtype=np.int8)
        rows = _candidate_set(cur, P8, self._eps_np, r == REASON_OK)
        best = w.pick(idx, rows, q8, r8)
        qb, Pb, rb = sols[best]
        return qb, Pb, rb, _BRANCH_TUPLES[best], False


class Streamer:
    """Line-in, line-out `urik stream` state: `feed` one input line, get the text to write
    (the ``joints.csv`` header for the input header, a row per pose, None for comments/blank).

    Joints are unwrapped as `solver.unwrap_joints` does (continuous; first row in (-pi, pi],
    or within pi of ``start_q``), without its whole-trajectory limit shift. Events as
    `report.analyse` (see the module docstring).
    """

    def __init__(self, *, robot: Robot, fc: float = 500.0,
                 start_indices: tuple[int, int, int] | None = None,
                 start_q: Iterable[float] | None = None, tool: Any = None, units: str = "m",
                 angles: str = "rad", select: str = "predicted", history: int = 2,
                 qdot_max: Any = None, eps: Any = None, eps_wrist: float | None = None,
                 source: str = STDIN_NAME, calibration: Any = None) -> None:
        from .paths import _check_options

        _check_options(units, angles, fc)
        self.robot = robot
        self.source = source
        self.fc = float(fc)
        tol = epsilon(robot, self.fc, qdot_max, eps, eps_wrist)
        self.tol = tol
        sq = None if start_q is None else tuple(float(v) for v in start_q)
        self.opts = SolveOptions(tol=tol, strategy="switch", select=select, history=history,
                                 start_indices=start_indices, start_q=sq)
        self.solver = OnlineSolver(robot, self.opts)
        self._cal = None  # --calibration: every row refined on the real arm
        if calibration is not None:
            from .calibrated_path import RowRefiner

            self._cal = RowRefiner(calibration, tol.eps)
        Tt = tool_matrix(None if tool is None else np.asarray(tool, dtype=float))
        self._tool = None if Tt is None else np.linalg.inv(Tt).tolist()
        self._scale = 1e-3 if units == "mm" else 1.0
        self._ang = math.pi / 180.0 if angles == "deg" else 1.0
        self._start_q = sq
        self._bound = (np.asarray(tol.qdot_max) / self.fc * (1.0 + STEP_MARGIN)).tolist()
        self._lo = robot.lower.tolist()
        self._hi = robot.upper.tolist()
        self._eps = tuple(float(e) for e in tol.eps)
        self.line_no = 0
        self.header: list[str] | None = None
        self.rows = 0
        # unwrapping / event state
        self._qw_prev: list[float] = []
        self._first: list[float] = []
        self._S = [0.0] * 6
        self._q_prev: list[float] = []
        self._dq_prev: list[float] = []
        self._jump_prev = _NO_JUMP
        self._out_prev = [False] * 6
        self._sing_prev = (False, False, False)
        self._ind_prev: tuple[int, int, int] | None = None
        self._t_prev: float | None = None

    # ------------------------------------------------------------------ input
    def feed(self, line: str) -> str | None:
        """One input line (with or without its newline) -> output text (no newline) or None."""
        self.line_no += 1
        h = line.find("#")
        s = (line if h < 0 else line[:h]).strip()
        if not s:
            return None
        if self.header is None:
            if self.line_no == 1 and s.startswith("\ufeff"):
                s = s[1:].strip()
            self._set_header(s)
            return JOINTS_HEADER
        return self._row(s)

    def finish(self) -> None:
        """End of input: raise if there was no header, or no data row."""
        if self.header is None:
            raise PathFileError("no header: empty input", where=self.source,
                                fix="first line: the column names, e.g. t,x,y,z,rx,ry,rz")
        if self.rows == 0:
            raise PathFileError("header only: no data rows", where=self.source,
                                fix="send one row per pose after the header")

    def _set_header(self, s: str) -> None:
        where = f"{self.source}:{self.line_no}"
        self.delim = _sniff(s)
        names = [c.strip().strip('"').strip().lower() for c in s.split(self.delim)]
        idx, form = _columns(names, where)
        self.header = names
        self.form = form
        self._ncol = len(names)
        self._ti = idx.get("t")
        self._pi = [idx[k] for k in ("x", "y", "z")]
        self._oi = [idx[k] for k in ORIENTATION_COLUMNS[form]]

    def _cells(self, s: str) -> list[float]:
        cells = s.split(self.delim)
        if len(cells) != self._ncol:
            raise PathFileError(
                f"{len(cells)} cells but the header has {self._ncol} columns",
                where=f"{self.source}:{self.line_no}",
                fix=f"give one value per column ({self.delim.join(self.header)}), "
                    f"separated by '{self.delim}'")
        try:
            if "_" in s or not s.isascii():  # float() takes 1_0 and other digits: cells.number
                raise ValueError(s)
            vals = list(map(float, cells))
        except ValueError:
            vals = self._slow_cells(cells)
        if not math.isfinite(sum(vals)):
            for c, v in enumerate(vals):
                if not math.isfinite(v):
                    raise PathFileError(f"{v!r} is not a finite number",
                                        where=self._where(c),
                                        fix="every cell must be a finite number")
        return vals

    def _where(self, c: int | str) -> str:
        name = self.header[c] if isinstance(c, int) else c
        return f"{self.source}:{self.line_no}, column {name}"

    def _slow_cells(self, cells: list[str]) -> list[float]:
        out = []
        for c, raw in enumerate(cells):
            cell = raw.strip()
            try:
                out.append(number(cell.strip('"')))
            except ValueError:
                import re

                if cell == "":
                    what = "empty cell"
                elif self.delim == ";" and re.fullmatch(r"[-+]?\d+,\d*([eE][-+]?\d+)?", cell):
                    what = f"'{cell}' uses a decimal comma"
                else:
                    what = f"'{cell}' is not a number"
                raise PathFileError(what, where=self._where(c),
                                    fix="write a number with '.' as the decimal separator"
                                    ) from None
        return out

    def _rotation(self, o: list[float]) -> list[float]:
        form = self.form
        if form == "rotvec":
            a = self._ang
            return _rotvec(o[0] * a, o[1] * a, o[2] * a)
        if form == "rpy":
            a = self._ang
            return _rpy(o[0] * a, o[1] * a, o[2] * a)
        if form == "quat":
            nq = math.sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2] + o[3] * o[3])
            if nq < _QUAT_ZERO:
                raise PathFileError(f"quaternion of norm {nq:.3g} defines no rotation",
                                    where=self._where("qx,qy,qz,qw"),
                                    fix="give a unit quaternion (x, y, z, w)")
            return _quat(o[0] / nq, o[1] / nq, o[2] / nq, o[3] / nq)
        R = np.reshape(o, (3, 3))
        err = float(orthonormality_error(R))
        if err > ORTHO_REFUSE:
            what = ("rotation matrix is a reflection (det < 0)" if not math.isfinite(err) else
                    f"rotation matrix not orthonormal (max |R^T R - I| = {err:.3g} > "
                    f"{ORTHO_REFUSE:g})")
            raise PathFileError(what, where=self._where("r11..r33"),
                                fix="write a proper rotation matrix (row-major r11,r12,...,r33)"
                                    " with enough digits")
        if err > ORTHO_FIX:
            R = orthonormalize(R)
        return R.reshape(-1).tolist()

    def _row(self, s: str) -> str:
        vals = self._cells(s)
        n = self.rows
        if self._ti is not None:
            t = vals[self._ti]
            if self._t_prev is not None and not t > self._t_prev:
                what = "duplicate" if t == self._t_prev else "decreasing"
                raise PathFileError(f"{what} time t = {t!r} (previous row t = {self._t_prev!r})",
                                    where=self._where("t"), fix="times must be strictly increasing")
        else:
            t = n / self.fc
        self._t_prev = t
        sc = self._scale
        pi = self._pi
        px, py, pz = vals[pi[0]] * sc, vals[pi[1]] * sc, vals[pi[2]] * sc
        if n == 0 and math.sqrt(px * px + py * py + pz * pz) > FAR_LIMIT:
            raise PathFileError(
                f"the first pose is farther than {FAR_LIMIT:g} m from the base; no UR arm "
                "reaches past 1.8 m: this looks like millimetres", where=self._where("x,y,z"),
                fix="use --units mm if the positions are in millimetres")
        R = self._rotation([vals[c] for c in self._oi])
        Ti = self._tool
        if Ti is None:
            m = (*R, px, py, pz)
        else:
            m = _times_inverse_tool(R, px, py, pz, Ti)
        qw, ind, P, reason, fb = self.solver.step(m)
        if self._cal is not None and reason == REASON_OK:
            from .calibrated import REASON_NOT_REFINED

            q, ind, Pc, ok = self._cal.step(_matrix(m), qw, ind, P)
            qw, P = tuple(q.tolist()), tuple(Pc.tolist())
            if not ok:  # reported as unreachable: the real arm does not reach it on this branch
                reason = REASON_NOT_REFINED
        self.rows = n + 1
        return self._emit(n, t, qw, ind, P, reason, fb)

    # ------------------------------------------------------------------ output
    def _emit(self, n: int, t: float, qw, ind, P, reason: int, fb: bool) -> str:
        ev: list[str] = []
        # singular windows (report: runs of |Pn| < eps_n)
        e1, e2, e3 = self._eps
        i1, i2, i3 = abs(P[0]) < e1, abs(P[1]) < e2, abs(P[2]) < e3
        s1, s2, s3 = self._sing_prev
        if (i1 and not s1) or (i2 and not s2) or (i3 and not s3):
            ev.append("singular_enter")
        if (s1 and not i1) or (s2 and not i2) or (s3 and not i3):
            ev.append("singular_leave")
        self._sing_prev = (i1, i2, i3)
        if n and ind != self._ind_prev:
            ev.append("branch_switch")
        self._ind_prev = ind
        if fb:
            ev.append("fourbar")
        if reason != REASON_OK:
            ev.append("unreachable")
        # unwrapping (solver.unwrap_joints without the limit shift): q = qw + 2 pi turns
        pi, tp = _PI, _TWO_PI
        if n == 0:
            sq = self._start_q
            first = list(qw) if sq is None else [
                s + (pi - (pi - (w - s)) % tp) for w, s in zip(qw, sq, strict=False)]
            self._first = first
            self._S = [0.0] * 6
            q = [w + tp * round((f - w) / tp) for w, f in zip(qw, first, strict=False)]
        else:
            # S = cumulative sum of the wrapped steps, exactly as np.cumsum accumulates it
            S = [s + (pi - (pi - (w - p)) % tp)
                 for s, w, p in zip(self._S, qw, self._qw_prev, strict=False)]
            self._S = S
            q = [w + tp * round((f + s - w) / tp)
                 for w, f, s in zip(qw, self._first, S, strict=False)]
        self._qw_prev = qw
        # joint limits: first row of a run outside [q_min, q_max]
        outs = [x < lo or x > hi for x, lo, hi in zip(q, self._lo, self._hi, strict=False)]
        op = self._out_prev
        limit = any(o and not p for o, p in zip(outs, op, strict=False))
        self._out_prev = outs
        # continuity at f_c (report.analyse): over = |dq| > bound; jump = over and
        # |dq - dq_prev| > bound (first step of a run); speed_limit = the other overs
        if n:
            dq = [a - b for a, b in zip(q, self._q_prev, strict=False)]
            bound = self._bound
            if any(abs(d) > b for d, b in zip(dq, bound, strict=False)):
                dqp = self._dq_prev if n > 1 else [0.0] * 6
                jumps = [abs(d) > b and abs(d - p) > b
                         for d, p, b in zip(dq, dqp, bound, strict=False)]
                if any(j and not p for j, p in zip(jumps, self._jump_prev, strict=False)):
                    ev.append("jump")
                if any(abs(d) > b and not j for d, b, j in zip(dq, bound, jumps, strict=False)):
                    ev.append("speed_limit")
                self._jump_prev = jumps
            else:
                self._jump_prev = _NO_JUMP
            self._dq_prev = dq
        if limit:
            ev.append("joint_limit")
        self._q_prev = q
        if len(ev) > 1:
            ev = sorted(set(ev), key=_ORDER.__getitem__)
        if not math.isfinite(sum(q) + sum(P)):
            raise ValueError("non-finite value in a trajectory row: refusing to write it")
        # orjson: the shortest round-trip digits joints.csv uses, ~15x cheaper than 13 reprs
        tq = _dumps([t, *q])
        fac = _dumps(list(P))
        return (f"{n},{tq[1:-1].decode()},{ind[0]},{ind[1]},{ind[2]},"
                f"{fac[1:-1].decode()},{'|'.join(ev)}")


def _rotvec(x: float, y: float, z: float) -> list[float]:
    """Rodrigues (as `rotations.rotvec_to_matrix`, Taylor terms near 0), row-major 9."""
    th2 = x * x + y * y + z * z
    if th2 < 1e-12:
        A = 1.0 - th2 / 6.0
        B = 0.5 - th2 / 24.0
    else:
        th = _sqrt(th2)
        A = _sin(th) / th
        B = (1.0 - _cos(th)) / (th * th)
    return [1.0 - B * (y * y + z * z), B * x * y - A * z, B * x * z + A * y,
            B * x * y + A * z, 1.0 - B * (x * x + z * z), B * y * z - A * x,
            B * x * z - A * y, B * y * z + A * x, 1.0 - B * (x * x + y * y)]


def _rpy(r: float, p: float, y: float) -> list[float]:
    """UR RPY: Rz(yaw) Ry(pitch) Rx(roll), row-major 9."""
    cr, sr, cp, s_p, cy, sy = _cos(r), _sin(r), _cos(p), _sin(p), _cos(y), _sin(y)
    return [cy * cp, cy * s_p * sr - sy * cr, cy * s_p * cr + sy * sr,
            sy * cp, sy * s_p * sr + cy * cr, sy * s_p * cr - cy * sr,
            -s_p, cp * sr, cp * cr]


def _quat(x: float, y: float, z: float, w: float) -> list[float]:
    """Unit quaternion (x, y, z, w) -> row-major 9 (as `rotations.quat_to_matrix`)."""
    return [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]


def _times_inverse_tool(R: list[float], px: float, py: float, pz: float,
                        Ti: list[list[float]]) -> Pose12:
    """Flange pose T06 = T_tcp inv(T_tool) (as `solver.flange_poses`), 12 floats."""
    (t00, t01, t02, t03), (t10, t11, t12, t13), (t20, t21, t22, t23), (t30, t31, t32, t33) = Ti
    rot: list[float] = []
    pos: list[float] = []
    for a, b, c, d in ((R[0], R[1], R[2], px), (R[3], R[4], R[5], py), (R[6], R[7], R[8], pz)):
        # the products and sums of the 4x4 matmul, in its order (d * 0.0 keeps signed zeros)
        rot += (a * t00 + b * t10 + c * t20 + d * t30, a * t01 + b * t11 + c * t21 + d * t31,
                a * t02 + b * t12 + c * t22 + d * t32)
        pos.append(a * t03 + b * t13 + c * t23 + d * t33)
    return (*rot, *pos)


def run_stream(stdin: TextIO, stdout: TextIO, *, robot: Robot, fc: float,
               start_indices: tuple[int, int, int] | None, start_q: Iterable[float] | None,
               tool: Any, units: str, angles: str, select: str, history: int = 2,
               qdot_max: Any = None, eps: Any = None, eps_wrist: float | None = None,
               calibration: Any = None) -> None:
    """`urik stream`: read CSV pose lines from ``stdin``, write the ``joints.csv`` header and one
    row per pose to ``stdout``, flushed per line. Raises `PathFileError` (exit 2) naming
    ``<stdin>:LINE, column NAME`` on a malformed line; rows already written stay written."""
    st = Streamer(robot=robot, fc=fc, start_indices=start_indices, start_q=start_q, tool=tool,
                  units=units, angles=angles, select=select, history=history,
                  qdot_max=qdot_max, eps=eps, eps_wrist=eps_wrist, calibration=calibration)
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
    in-memory sink and flushed), one value per data row, in input order. ``lines`` are the CSV
    lines (header first); ``kw`` are `Streamer`'s options (``robot`` required)."""
    st = Streamer(**kw)
    sink = _Sink()
    feed, write, flush = st.feed, sink.write, sink.flush
    clock = time.perf_counter_ns
    out = []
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
    return np.asarray(out, dtype=float) * 1e-3
