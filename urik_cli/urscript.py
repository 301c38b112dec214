"""Export a joint trajectory as a URScript ``servoj`` program, after refusing anything unsafe.

Two layouts (see ``ExportOptions.layout``):

* ``embedded``: one self-contained program; the joint data sit in flat list literals of
  ``CHUNK_ROWS`` rows (index ``6*n + h``) handed to a nested ``urik_play`` loop, so the program
  grows by about one line per ``CHUNK_ROWS`` samples instead of one motion line per sample.
* ``rtde``: RTDE + servoj from a PC (what the paper ran, Sec. V: lookahead 0.2 s, gain 2000):
  ``program_stream.py`` drives the arm through ur_rtde's control script (default ``--via
  ur_rtde``) or, experimentally, feeds the small resident program written here through RTDE
  input registers (``--via raw``); see :mod:`urik_cli.rtde_layout`.

Either program is one ``def NAME(): ... end`` (UR's rules for text sent to the controller's
ports 30001-30003: ``def`` in column 0, every other line indented, ``end`` in column 0), so
sent to port 30002 it runs at once. A PolyScope Script node (File) inserts a file's text into
the PolyScope program, where a ``def`` only defines the function: the node needs the call
after it, which `call_program` writes as ``program_call.script`` (a second Script node, or the
one line ``NAME()``).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import __version__, defaults
from .calibration import Calibration
from .errors import OptionError, OutputError, SafetyError, opt
from .jointfile import JointFile, check_binding, robot_from_report
from .outputs import write_files
from .robots import Robot
from .tolerances import STEP_MARGIN
from .urscript_text import approach_lines
from .urscript_text import num as _num
from .urscript_text import num_list as _list

__all__ = [
    "ExportOptions", "ExportResult", "check_safe", "decimate", "export_program",
    "write_program", "q_checksum", "call_program", "call_file", "CHUNK_ROWS", "ARRIVAL_TOL",
    "STOP_ACCEL",
    "WARN_SAMPLES", "WARN_BYTES", "MAX_SERVO_T",
]

#: Rows per embedded list literal: 600 numbers, ~12 kB per line.
CHUNK_ROWS = 100
#: [rad] per joint: the arm must be this close to row 0 after the movej, else the program halts
#: before any servoj (a 1 mrad offset closed by servoj over the 0.2 s lookahead is gentle).
ARRIVAL_TOL = 1e-3
#: [rad/s^2] for the final stopj; the arm is already still after the hold. UR's own ROS driver
#: script stops with stopj(4.0).
STOP_ACCEL = 4.0
#: Above these, warn: UR-FACTS reports controllers failing to load/run programs past about
#: 1,000-2,500 motion lines; list literals are far denser, but a multi-MB program is untested.
WARN_SAMPLES = 5000
WARN_BYTES = 1_000_000
#: [s] The longest servoj period (t) exported: 8 ms, the CB3 controller period, the longest at
#: which any UR controller runs servoj natively. servoj is a P-gain position servo with a
#: lookahead filter, not an interpolator: it chases each target as hard as its gain allows, so
#: the speed and acceleration a program asks for are the ones of its target sequence only while
#: a new target arrives about every controller period. With t = 0.2 s (--decimate 100) or 1000 s
#: (--fc 0.001) the arm would lunge at each target and then wait. Slower data: re-solve the
#: path at >= 125 Hz.
MAX_SERVO_T = 0.008
_FC_REL_TOL = 1e-9


@dataclass(frozen=True)
class ExportOptions:
    """How to export. Ranges are the controller's (UR-FACTS, servoj and movej).

    robot: from ``--robot``; must agree with the report's robot if both are known.
    fc: control rate [Hz]; must agree with the report's ``fc`` (rel 1e-9) if both are known.
    lookahead: servoj lookahead_time [s] in [0.03, 0.2]. gain: servoj gain in [100, 2000].
    approach_speed: movej v to row 0 [rad/s], 0 < v <= 1.05 (movej's default speed: row 0 may
    be far from where the arm stands, and nothing is gained by approaching it faster).
    approach_accel: movej a [rad/s^2], 0 < a <= 1.4 (movej's default acceleration).
    layout: "embedded" or "rtde". decimate: keep every N-th row and the last; servoj t = N/fc.
    calibration: the arm's calibration (``--calibration``); must be the one the report was
    solved for (`check_calibration`), and absent exactly when the report names none.
    program_name: the URScript ``def`` name (an identifier).
    """

    robot: Robot | None = None
    fc: float | None = None
    lookahead: float = defaults.LOOKAHEAD
    gain: float = defaults.GAIN
    approach_speed: float = defaults.APPROACH_SPEED
    approach_accel: float = defaults.APPROACH_ACCEL
    layout: str = defaults.LAYOUT
    decimate: int = defaults.DECIMATE
    program_name: str = "urik_path"
    calibration: Calibration | None = None

    def __post_init__(self) -> None:
        def need(ok: bool, field: str, value: object, rng: str, why: str = "") -> None:
            if not ok:
                name = opt(field)
                raise OptionError(f"{name} = {value!r} is outside {rng}{why}", where=name,
                                  fix=f"give {name} in {rng}")

        def num(v: object) -> bool:
            return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

        need(num(self.lookahead) and 0.03 <= self.lookahead <= 0.2, "lookahead",
             self.lookahead, "[0.03, 0.2] s", " (servoj lookahead_time)")
        need(num(self.gain) and 100 <= self.gain <= 2000, "gain", self.gain, "[100, 2000]",
             " (servoj gain)")
        need(num(self.approach_speed) and 0 < self.approach_speed <= 1.05, "approach_speed",
             self.approach_speed, "(0, 1.05] rad/s", " (movej default speed)")
        need(num(self.approach_accel) and 0 < self.approach_accel <= 1.4, "approach_accel",
             self.approach_accel, "(0, 1.4] rad/s^2", " (movej default acceleration)")
        need(self.layout in ("embedded", "rtde"), "layout", self.layout,
             "{embedded, rtde}")
        need(isinstance(self.decimate, int) and not isinstance(self.decimate, bool)
             and self.decimate >= 1, "decimate", self.decimate, "integers >= 1")
        need(self.fc is None or (num(self.fc) and self.fc > 0), "fc", self.fc, "(0, inf) Hz")
        name = self.program_name
        need(isinstance(name, str) and name.isascii() and name.isidentifier()
             and not name.startswith("urik_") or name == "urik_path", "program_name", name,
             "ASCII identifiers not starting with urik_ (reserved)")


@dataclass(frozen=True)
class ExportResult:
    """The exported text(s); nothing is written until :func:`write_program`.

    script: the URScript program. streamer: the rtde layout's Python streamer (else None).
    program_name: the program's ``def`` name (its call: `call_program`).
    warnings: human-readable notes. n_servo: servoj samples streamed (without the hold).
    checksum: first 16 hex digits of SHA-256 of the servoed q (n_servo, 6) float64 LE bytes.
    size_bytes: len(script) in bytes. lines: lines of the script.
    """

    script: str
    streamer: str | None
    warnings: list[str] = field(default_factory=list)
    n_servo: int = 0
    checksum: str = ""
    size_bytes: int = 0
    lines: int = 0
    servo_t: float = 0.0
    hold: int = 0
    program_name: str = "urik_path"


def call_program(name: str, checksum: str, script: str = "program.script") -> str:
    """The text of ``program_call.script``: the one call a PolyScope program needs after a
    Script node (File) that loaded ``script`` (whose ``def name()`` it runs), with the data
    checksum of the program it belongs to. Never to be sent to port 30002 by itself."""
    safe = "".join(c if " " <= c <= "~" else "?" for c in script)
    return (f"# urik {__version__}: runs {name}() of {safe} (data sha256[:16] = {checksum}); in "
            f"PolyScope: Script node (File) {safe}, then this Script node (File)\n"
            f"{name}()\n")


def call_file(program: Path) -> Path:
    """Where the call of ``program`` is written: ``program_call.script`` beside
    ``program.script`` (``X_call.script`` beside ``X.script``)."""
    program = Path(program)
    return program.with_name(f"{program.stem}_call.script")


def q_checksum(q: np.ndarray) -> str:
    """First 16 hex digits of SHA-256 over ``q`` (N, 6) as little-endian float64, row major."""
    data = np.ascontiguousarray(q, dtype="<f8").tobytes()
    return hashlib.sha256(data).hexdigest()[:16]


def decimate(jf: JointFile, n: int) -> JointFile:
    """Every ``n``-th row of ``jf`` plus the last one (original step numbers kept)."""
    if n == 1:
        return jf
    keep = np.arange(0, jf.n, n)
    if keep[-1] != jf.n - 1:
        keep = np.append(keep, jf.n - 1)
    return replace(jf, q=jf.q[keep], t=jf.t[keep], indices=jf.indices[keep],
                   events=[jf.events[i] for i in keep], steps=jf.steps[keep])


def _where(jf: JointFile, row: int) -> str:
    return f"{jf.path.name}:{jf.line_of(row)} (step {int(jf.steps[row])})"


def check_calibration(jf: JointFile, cal: Calibration | None) -> None:
    """Refuse (``SafetyError``) joints solved for another arm than the one given: a report
    whose ``calibration`` names another model (SHA-256, deltas) than ``cal``, a calibrated
    report without ``cal``, ``cal`` with a nominal report or with no report at all (nothing
    then says the joints were solved for it). The joints of one arm put the other's TCP
    millimetres off (issue 17)."""
    where = str(jf.path.parent / "report.json")
    rep = jf.report
    if rep is None:
        if cal is not None:
            raise SafetyError(f"{opt('calibration')} given but there is no report.json beside "
                              f"{jf.path.name}: nothing says these joints were solved for it",
                              where=where, fix="export the folder written by urik solve "
                              "--calibration, report.json included")
        return
    rc = rep.get("calibration")
    if rc is None:
        if cal is not None:
            raise SafetyError(f"the report was solved for the nominal arm, not for the "
                              f"calibration {cal.sha256[:16]}... given ({cal.source})",
                              where=f"{where}: calibration",
                              fix=f"re-solve with urik solve --calibration {cal.source}, or "
                              f"export without {opt('calibration')}")
        return
    if not isinstance(rc, dict) or not isinstance(rc.get("sha256"), str):
        raise SafetyError("the report's calibration has no sha256 (edited report)",
                          where=f"{where}: calibration.sha256",
                          fix="re-solve the path (urik solve --calibration) and export that")
    if cal is None:
        raise SafetyError(f"the report was solved for a calibrated arm ({rc['sha256'][:16]}..."
                          f", {rc.get('source')!r}) but no {opt('calibration')} was given",
                          where=f"{where}: calibration",
                          fix=f"pass the same {opt('calibration')} FILE as to urik solve")
    deltas = {k: list(v) for k, v in cal.as_dict().items() if k.startswith("delta_")}
    if rc["sha256"] != cal.sha256 or rc.get("deltas") != deltas:
        what, key = ("SHA-256", "sha256") if rc["sha256"] != cal.sha256 else ("deltas", "deltas")
        raise SafetyError(f"the report was solved for calibration {rc['sha256'][:16]}..., not "
                          f"the {cal.sha256[:16]}... given ({cal.source}): their {what} differ",
                          where=f"{where}: calibration.{key}",
                          fix="pass the calibration the path was solved with, or re-solve "
                          "with this one")


def check_safe(jf: JointFile, robot: Robot, fc: float, margin: float) -> None:
    """Refuse (``SafetyError``, exit 1) a trajectory that must not reach the arm.

    Report checks: the report's robot and ``fc`` must be ``robot`` and ``fc``; no unreachable
    poses; ``ok`` true. Row checks, reporting the first offending row and joint: values finite;
    ``q_min <= q <= q_max``; |q[n+1] - q[n]| <= qdot_max / fc * (1 + margin) per joint (the
    jump bound: one control period at full joint speed); |q[n+1] - 2 q[n] + q[n-1]| fc^2 <=
    qddot_max * (1 + margin), the arm at rest before row 0 (after the approach movej) and after
    the last row (the final hold); no ``jump``/``unreachable`` event.
    For a decimated trajectory pass ``fc / N``: the bound then scales with N.
    """
    fix_solve = "re-solve the path (urik solve) and export that output"
    # a clean re-solve of the same path fails the same way: say what to change
    fix_unsafe = ("only a trajectory solved without violations is exported: change the path "
                  "where report.json's events say (or let urik bend it, "
                  f"{opt('max_deviation')}, or slow it, {opt('retime')}), then solve and "
                  "export again")
    rep = jf.report
    if rep is not None:
        where = str(jf.path.parent / "report.json")
        check_binding(jf, where)
        solved_for = robot_from_report(rep, where)
        diff = robot.differs_from(solved_for)
        if diff:
            raise SafetyError(
                f"the report was solved for {solved_for.name!r}, not this {robot.name!r} "
                f"({', '.join(diff[:4])}{' ...' if len(diff) > 4 else ''} differ)",
                where=f"{where}: robot_model",
                fix=f"export with the robot the path was solved for (or no {opt('robot')})")
        m = rep.get("step_margin", STEP_MARGIN)
        if m != STEP_MARGIN:
            raise SafetyError(f"the report's step_margin is {m!r}, not urik's {STEP_MARGIN!r}: "
                              "the report was edited", where=f"{where}: step_margin",
                              fix=fix_solve)
        rfc = rep.get("fc")
        if rfc is not None and abs(rfc - fc) > _FC_REL_TOL * fc:
            raise SafetyError(f"the report was solved at fc = {rfc!r} Hz, not {fc!r} Hz",
                              where=f"{jf.path.parent / 'report.json'}: fc",
                              fix=f"drop {opt('fc')} (the export takes the report's {rfc:g} Hz), "
                                  f"or solve the path again with {opt('fc')} {fc:g} if that is "
                                  "the rate it is sampled at")
        unr = rep.get("unreachable") or []
        if unr:
            first = unr[0] if isinstance(unr[0], dict) else {}
            raise SafetyError(
                f"the report lists {len(unr)} unreachable stretch(es), first steps "
                f"{first.get('start')}..{first.get('end')} ({first.get('reason', '?')})",
                where=f"{jf.path.parent / 'report.json'}: unreachable", fix=fix_unsafe)
        if rep.get("ok") is False:
            kinds = sorted({str(e.get("kind")) for e in rep.get("events", [])
                            if isinstance(e, dict)})
            raise SafetyError(f"the report says ok = false (events: {', '.join(kinds) or '-'})",
                              where=f"{jf.path.parent / 'report.json'}: ok", fix=fix_unsafe)
    q = jf.q
    names = [f"q{h + 1}" for h in range(6)]
    # Each check: (first row, message) so that the earliest offending row is the one named.
    found: list[tuple] = []  # (sort row, priority, what, fix[, row named])
    bad = ~np.isfinite(q)
    if bad.any():
        r, h = (int(v) for v in np.argwhere(bad)[0])
        found.append((r, 0, f"joint {names[h]} is {float(q[r, h])!r}", "remove non-finite values"))
    with np.errstate(invalid="ignore"):
        out = (q < robot.lower) | (q > robot.upper)
    if out.any():
        r, h = (int(v) for v in np.argwhere(out)[0])
        found.append((r, 1, f"joint {names[h]} = {float(q[r, h])!r} rad is outside {robot.name}'s "
                      f"limits [{robot.q_min[h]!r}, {robot.q_max[h]!r}]", fix_solve))
    if jf.n > 1:
        bound = robot.speeds / fc * (1.0 + margin)
        with np.errstate(invalid="ignore"):
            step = np.abs(np.diff(q, axis=0))
            over = step > bound
        if over.any():
            r, h = (int(v) for v in np.argwhere(over)[0])
            found.append((r + 1, 2, f"joint {names[h]} steps {float(step[r, h])!r} rad from the "
                          "previous row, more than qdot_max/fc*(1+margin) = "
                          f"{float(bound[h])!r} rad (a jump at {float(robot.speeds[h])!r} rad/s, "
                          f"fc {fc!r} Hz)", fix_solve))
    acc_row = _first_accel_over(q, robot, fc, margin)
    if acc_row is not None:
        r, h, a = acc_row
        when = ("starting from rest after the approach movej" if r == 0 else
                "stopping into the final hold" if r == jf.n - 1 else "between its neighbours")
        # sorted as the step into row r + 1: a jump there is named as the jump it is
        found.append((r + 1, 2.5, f"joint {names[h]} accelerates {a:.6g} rad/s^2 {when}, more than "
                      f"qddot_max*(1+margin) = {robot.qddot_max[h] * (1 + margin):.6g} rad/s^2 "
                      f"(servoj period {1 / fc:.6g} s)", fix_solve, r))
    for r, ev in enumerate(jf.events):
        if ev and ("jump" in ev.split("|") or "unreachable" in ev.split("|")):
            found.append((r, 3, f"row carries event '{ev}'", fix_solve))
            break
    if found:
        first = min(found, key=lambda f: (f[0], f[1]))
        r, what, fix = first[-1] if len(first) > 4 else first[0], first[2], first[3]
        raise SafetyError(what, where=_where(jf, r), fix=fix)


def _first_accel_over(q: np.ndarray, robot: Robot, fc: float, margin: float
                      ) -> tuple[int, int, float] | None:
    """First (row, joint, |a|) whose acceleration at servo period 1/fc exceeds the robot's
    qddot_max * (1 + margin): a_n = (q[n+1] - 2 q[n] + q[n-1]) fc^2, the arm at rest at row 0
    before (after the approach movej) and at the last row after (the final hold)."""
    if q.shape[0] < 2:
        return None
    qq = np.vstack([q[:1], q, q[-1:]])
    with np.errstate(invalid="ignore", over="ignore"):
        acc = np.abs(np.diff(np.diff(qq, axis=0), axis=0)) * (fc * fc)
        over = acc > robot.accels * (1.0 + margin)
    if not over.any():
        return None
    r, h = (int(v) for v in np.argwhere(over)[0])
    return r, h, float(acc[r, h])


def _resolve(jf: JointFile, opts: ExportOptions) -> tuple[Robot, float, list[str]]:
    """The robot and fc to export with: the report's (``robot``/``fc`` must then agree, in
    `check_safe`), or, without report.json, both given explicitly: a wrong guess would export a
    trajectory checked against another arm's limits."""
    rep = jf.report
    if rep is None:
        missing = [opt(o) for o, v in (("robot", opts.robot), ("fc", opts.fc)) if v is None]
        if missing:
            raise OptionError(
                f"no report.json beside {jf.path.name}: the robot and rate it was solved for "
                f"are unknown ({' and '.join(missing)} not given)",
                where=str(jf.path.parent / "report.json"),
                fix=f"export the folder urik solve wrote, or give both {opt('robot')} (or "
                    f"{opt('robot_file')}) and {opt('fc')}")
        return opts.robot, float(opts.fc), []  # type: ignore[arg-type]
    where = str(jf.path.parent / "report.json")
    robot = opts.robot or robot_from_report(rep, where)
    fc = opts.fc
    if fc is None:
        rfc = rep.get("fc")
        if not isinstance(rfc, (int, float)) or isinstance(rfc, bool):
            raise OptionError("the report has no fc", where=f"{where}: fc",
                              fix=f"re-run urik solve, or give {opt('fc')}")
        fc = float(rfc)
    return robot, float(fc), []


def verify(jf: JointFile, robot: Robot | None = None, fc: float | None = None,
           calibration: Calibration | None = None) -> tuple[Robot, float, list[str]]:
    """The robot and fc a joint file is exported with, after every check that guards a
    controller (`_resolve`, `check_calibration`, then `check_safe` with urik's own step
    margin, never the report's). Shared by every exporter (URScript, ROS 2). Raises
    ``SafetyError`` / ``OptionError``."""
    r, f, notes = _resolve(jf, ExportOptions(robot=robot, fc=fc))
    check_calibration(jf, calibration)
    check_safe(jf, r, f, STEP_MARGIN)
    return r, f, notes


def _check_timing(jf: JointFile, fc: float, servo_t: float) -> None:
    """servoj t must be >= the 2 ms e-Series period and <= MAX_SERVO_T (8 ms); the t column
    must be spaced 1/fc (else servoj would replay the path at the wrong speed)."""
    if servo_t < 0.002 - 1e-12:
        raise OptionError(f"servoj t = {servo_t!r} s is shorter than the 2 ms controller period",
                          where=opt("fc"), fix=f"use fc <= 500 Hz or {opt('decimate')}")
    if servo_t > MAX_SERVO_T * (1 + 1e-9):
        where = opt("decimate") if servo_t * fc > 1 + 1e-9 else opt("fc")
        raise OptionError(
            f"servoj t = {servo_t:.6g} s (f_c {fc:.6g} Hz, decimation {servo_t * fc:.6g}) is "
            f"longer than "
            f"{MAX_SERVO_T * 1e3:g} ms: servoj chases each target as hard as its gain allows, "
            "it does not interpolate between targets that far apart", where=where,
            fix=(f"use {opt('decimate')} <= {max(1, math.floor(MAX_SERVO_T * fc + 1e-9))}"
                 if where == opt("decimate") and MAX_SERVO_T * fc >= 1 else
                 "re-solve the path at >= 125 Hz (urik solve --fc 500) and export that"))
    if jf.n > 1:
        dt = np.diff(jf.t)
        off = np.flatnonzero(np.abs(dt * fc - 1.0) > 1e-6)
        if off.size:
            r = int(off[0]) + 1
            raise SafetyError(f"t steps {float(dt[r - 1])!r} s but fc = {fc!r} Hz needs "
                              f"{1 / fc!r} s",
                              where=_where(jf, r) + ", column t",
                              fix="export with the fc the path was sampled at")


def _check_approach(opts: ExportOptions, robot: Robot) -> None:
    """The approach movej (a, v of the leading joint) must be within every joint's limits."""
    if opts.approach_accel > float(robot.accels.min()):
        raise OptionError(f"{opt('approach_accel')} {opts.approach_accel!r} rad/s^2 is above "
                          f"{robot.name}'s lowest qddot_max {float(robot.accels.min())!r}",
                          where=opt("approach_accel"),
                          fix=f"give a lower {opt('approach_accel')}")
    if opts.approach_speed > float(robot.speeds.min()):
        raise OptionError(f"{opt('approach_speed')} {opts.approach_speed!r} rad/s is above "
                          f"{robot.name}'s lowest qdot_max {float(robot.speeds.min())!r}",
                          where=opt("approach_speed"),
                          fix=f"give a lower {opt('approach_speed')}")


def export_program(jf: JointFile, opts: ExportOptions) -> ExportResult:
    """Check ``jf`` (:func:`check_safe`, on the full and on the decimated rows) and build the
    program text(s). No I/O. Raises ``SafetyError`` / ``OptionError``; never emits NaN."""
    robot, fc, notes = _resolve(jf, opts)
    margin = STEP_MARGIN
    N = opts.decimate
    servo_t = N / fc
    _check_approach(opts, robot)
    check_calibration(jf, opts.calibration)
    check_safe(jf, robot, fc, margin)
    _check_timing(jf, fc, servo_t)
    dj = decimate(jf, N)
    if N > 1:
        # report already checked at fc; the rows N periods apart get the N-fold bound
        check_safe(replace(dj, report=None), robot, fc / N, margin)
    hold = math.ceil(opts.lookahead / servo_t - 1e-9) + 1
    checksum = q_checksum(dj.q)
    header = _header(jf, dj, opts, robot, fc, servo_t, hold, checksum)
    streamer = None
    if opts.layout == "embedded":
        script = _embedded(dj, opts, servo_t, hold, header)
    else:
        from .rtde_layout import render_program, render_streamer
        # the bound check_safe applied to these rows (fc / N), bit for bit
        bound = robot.speeds / (fc / N) * (1.0 + margin)
        script = render_program(dj.q, name=opts.program_name, header=header,
                                servo_t=servo_t, lookahead=opts.lookahead, gain=opts.gain,
                                approach=(opts.approach_accel, opts.approach_speed),
                                hold=hold, step_bound=bound,
                                arrival_tol=ARRIVAL_TOL, stop_accel=STOP_ACCEL)
        streamer = render_streamer(dj.q, fc=fc / N, servo_t=servo_t, checksum=checksum,
                                   source=jf.path.name, program=opts.program_name,
                                   robot=robot.name, lookahead=float(opts.lookahead),
                                   gain=float(opts.gain),
                                   approach=(float(opts.approach_accel),
                                             float(opts.approach_speed)),
                                   hold=hold, step_bound=bound, q_min=robot.lower,
                                   q_max=robot.upper, qdot_max=robot.speeds,
                                   arrival_tol=ARRIVAL_TOL)
    size = len(script.encode("ascii"))
    warnings = list(notes)
    if opts.layout == "embedded" and (dj.n > WARN_SAMPLES or size > WARN_BYTES):
        warnings.append(
            f"{dj.n} servo samples, {size / 1e6:.2f} MB of URScript: controllers are reported "
            "to fail on programs past ~1,000-2,500 motion lines; this one packs the data in "
            f"list literals ({CHUNK_ROWS} rows a line) but is large - consider --decimate N "
            "or --layout rtde")
    lines = script.count("\n")
    return ExportResult(script=script, streamer=streamer, warnings=warnings, n_servo=dj.n,
                        checksum=checksum, size_bytes=size, lines=lines, servo_t=servo_t,
                        hold=hold, program_name=opts.program_name)


def _header(jf: JointFile, dj: JointFile, opts: ExportOptions, robot: Robot, fc: float,
            servo_t: float, hold: int, checksum: str) -> list[str]:
    rep = jf.report or {}
    strategy = rep.get("strategy", "?")
    src = rep.get("source", "?")
    text = [
        f"urik {__version__}: servoj program ({opts.layout} layout)",
        f"robot: {robot.name}",
        f"joints: {jf.path.name} ({jf.n} rows; path {src}; strategy {strategy})",
        f"f_c: {_num(fc)} Hz; servoj t = {_num(servo_t)} s, lookahead_time = "
        f"{_num(float(opts.lookahead))} s, gain = {_num(float(opts.gain))}",
        (f"decimation: {opts.decimate} (every {opts.decimate}th row and the last: "
         if opts.decimate > 1 else "decimation: none (") +
        f"{dj.n} servo samples), then {hold} holds of the last target",
        f"data sha256[:16] = {checksum}: of the servoed q ({dj.n} x 6) as little-endian float64",
    ]
    if opts.layout == "rtde":
        text.append("run only with program_stream.py --via raw (experimental); the default "
                    "--via ur_rtde runs ur_rtde's own control script, not this program")
    text.append(f"run: send this file to port 30002 (it starts at once), or in PolyScope load "
                f"it with a Script node (File) followed by the call {opts.program_name}() "
                "(the *_call.script file written beside it)")
    # Header text comes from files: keep it to printable ASCII so the program stays valid.
    return ["".join(c if " " <= c <= "~" else "?" for c in s) for s in text]


def _embedded(dj: JointFile, opts: ExportOptions, servo_t: float, hold: int,
              header: list[str]) -> str:
    """Self-contained program; see the module docstring for the data layout."""
    T, LA, G = _num(servo_t), _num(float(opts.lookahead)), _num(float(opts.gain))
    out = [f"def {opts.program_name}():"]
    out += [f"  # {h}" for h in header]
    out += [
        f"  # data: flat lists of {CHUNK_ROWS} rows x 6 joints, joint h of row n at 6*n+h",
        "  def urik_play(d, n):",
        "    k = 0",
        "    while k < n:",
        "      servoj([d[6*k], d[6*k+1], d[6*k+2], d[6*k+3], d[6*k+4], d[6*k+5]], 0, 0, "
        f"{T}, {LA}, {G})",
        "      k = k + 1",
        "    end",
        "  end",
    ]
    out += _approach(dj.q[0], opts, servo_t)
    q = dj.q
    for s in range(0, dj.n, CHUNK_ROWS):
        chunk = q[s:s + CHUNK_ROWS]
        out.append(f"  urik_play({_list(chunk)}, {chunk.shape[0]})")
    out += [
        f"  # hold the last target for >= lookahead_time: {hold} x {T} s",
        f"  urik_last = {_list(q[-1])}",
        "  urik_i = 0",
        f"  while urik_i < {hold}:",
        f"    servoj(urik_last, 0, 0, {T}, {LA}, {G})",
        "    urik_i = urik_i + 1",
        "  end",
        f"  stopj({_num(STOP_ACCEL)})",
        "end",
    ]
    return "\n".join(out) + "\n"


def _approach(q0: np.ndarray, opts: ExportOptions, servo_t: float) -> list[str]:
    """movej to row 0, then halt unless every joint is within ARRIVAL_TOL of it and the
    controller period fits servoj t."""
    return approach_lines(q0, float(opts.approach_accel), float(opts.approach_speed),
                          ARRIVAL_TOL, servo_t)


def write_program(result: ExportResult, out: Path) -> list[Path]:
    """Write ``out``, ``program_stream.py`` beside it for the rtde layout, and the call file
    (`call_file`, `call_program`) as one atomic
    set (`outputs.write_files`: temporary files, fsync, rename, the usual file mode)."""
    out = Path(out)
    files: dict[Path, str] = {out: result.script}
    if result.streamer is not None:
        files[out.with_name("program_stream.py")] = result.streamer
    files[call_file(out)] = call_program(result.program_name, result.checksum, out.name)
    if not out.parent.is_dir():
        raise OutputError("output folder does not exist", where=str(out.parent),
                          fix="create it or choose another -o")
    return write_files(files)
