"""The `urik` command line: parse options, call the library, render. Nothing else lives here."""

from __future__ import annotations

import math
import re
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from typer.core import TyperArgument, TyperCommand

from . import __version__, defaults
from .errors import (
    EXIT_BAD_INPUT,
    OPTIONS,
    OptionError,
    PathFileError,
    UrikError,
)

#: Exit code of a failure urik did not foresee (a bug): neither "solved" (0, 1) nor a refused
#: input (2).
EXIT_INTERNAL = 3

class _Argument(TyperArgument):
    """An argument as a man page shows it, ``PATHS...`` in the usage line and the help, without
    the Python type typer >= 0.2x prints after it (``paths... <list[Path]>``) or the braces it
    puts round a required one (``{paths}...``). These methods are that typer's display hooks;
    older typers, which print ``PATHS...`` themselves, never call them."""

    def display_type_rich(self, ctx: object) -> str | None:
        return None

    def _label(self) -> str:
        return (self.metavar or self.name or "").upper() + ("..." if self.nargs != 1 else "")

    def _rich_display_name(self) -> str:
        return self._label()

    def _usage_display_name(self) -> str:
        return self._label() if self.required else f"[{self._label()}]"

    def get_error_hint(self, ctx: object = None) -> str:  # (click passes ctx, typer 0.2x not)
        return f"'{self._label()}'"


class _Command(TyperCommand):
    """A command whose arguments display as `_Argument` (typer builds them as TyperArgument and
    has no parameter-class hook)."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        for p in self.params:
            if type(p) is TyperArgument:
                p.__class__ = _Argument


class _Typer(typer.Typer):
    """`typer.Typer` whose commands are `_Command` unless told otherwise."""

    def command(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        kwargs.setdefault("cls", _Command)
        return super().command(*args, **kwargs)


app = _Typer(
    name="urik",
    help="Cartesian pose paths -> continuous joint trajectories for UR-like arms, through "
    "singularities (Boschi et al., RA-L 2026).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # help text is plain text: units in brackets ("[rad/s]") must not be read as rich markup
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)

#: "sigterm": set by the SIGTERM handler, read by `_run` (a Terminated that typer turned into
#: Exit(130) tells SIGTERM from Ctrl-C by it).
_STATE: dict[str, bool] = {}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"urik {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool | None, typer.Option("--version", callback=_version,
                                                    is_eager=True, help="Show the version.")] = None,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks (for bug reports).")] = False,
) -> None:
    """(--debug is read by `main`, which decides whether a UrikError shows its traceback.)"""


# ---------------------------------------------------------------- option parsing helpers
_LITERAL = re.compile(r"^\s*p?\s*\[(.*)\]\s*$", re.S)
_MM, _DEG = 1e-3, math.pi / 180.0


def _check_units(units: str, angles: str) -> None:
    if units not in ("m", "mm"):
        raise OptionError(f"--units must be m or mm, got '{units}'")
    if angles not in ("rad", "deg"):
        raise OptionError(f"--angles must be rad or deg, got '{angles}'")


def _scaled_pose(vals: tuple[float, ...] | None, units: str, angles: str
                 ) -> tuple[float, ...] | None:
    """x,y,z[,rx,ry,rz] given in --units/--angles, in metres and radians."""
    if vals is None:
        return None
    ls, aa = (_MM if units == "mm" else 1.0), (_DEG if angles == "deg" else 1.0)
    return tuple(v * (ls if k < 3 else aa) for k, v in enumerate(vals))


def _scaled_joints(vals: tuple[float, ...] | None, angles: str) -> tuple[float, ...] | None:
    if vals is None:
        return None
    return tuple(v * (_DEG if angles == "deg" else 1.0) for v in vals)


def _floats(text: str | None, name: str, n: int | tuple[int, ...] | None = None,
            example: str = "", bound: float = 1e6) -> tuple[float, ...] | None:
    """Comma-separated numbers (`cells.number`: ASCII decimals), finite, each within
    ``bound`` in magnitude."""
    from .cells import number

    if text is None:
        return None
    lit = _LITERAL.match(text)  # p[x, y, z, rx, ry, rz] or [q1, ..., q6], as UR prints them
    inner = lit.group(1) if lit else text
    parts = [p for p in inner.replace(";", ",").replace(" ", ",").split(",") if p != ""]
    try:
        vals = tuple(number(p) for p in parts)
    except ValueError:
        raise OptionError(f"{name} must be comma-separated numbers, got '{text}'",
                          fix=f"e.g. {name} {example}" if example else None) from None
    ns = (n,) if isinstance(n, int) else n
    if ns is not None and len(vals) not in ns:
        want = " or ".join(str(v) for v in ns)
        raise OptionError(f"{name} needs {want} values, got {len(vals)}",
                          fix=f"e.g. {name} {example}" if example else None)
    if not all(math.isfinite(v) for v in vals):
        raise OptionError(f"{name} values must be finite numbers, got '{text}'")
    big = [v for v in vals if abs(v) > bound]
    if big:
        raise OptionError(f"{name} value {big[0]:g} is out of range (|value| <= {bound:g})",
                          fix=f"e.g. {name} {example}" if example else None)
    return vals


def _indices(text: str | None) -> tuple[int, int, int] | None:
    v = _floats(text, "--start-indices", 3, "1,-1,1")
    if v is None:
        return None
    if any(x not in (-1.0, 1.0) for x in v):
        raise OptionError(f"--start-indices must be three of -1/1, got '{text}'",
                          fix="e.g. --start-indices=1,-1,1")
    return tuple(int(x) for x in v)  # type: ignore[return-value]


def _tool(text: str | None, units: str = defaults.UNITS, angles: str = defaults.ANGLES) -> tuple[float, ...] | None:
    """x,y,z (|v| <= 10 m) and optionally rx,ry,rz (|v| <= 1000 rad) in ``units``/``angles``,
    returned in metres and radians."""
    v = _scaled_pose(_floats(text, "--tool", (3, 6), "0,0,0.051", bound=1e6), units, angles)
    if v is not None and max(abs(x) for x in v[:3]) > 10.0:
        raise OptionError(f"--tool offset {max(abs(x) for x in v[:3]):g} m is no tool: x,y,z are "
                          "metres (--units mm for millimetres)", fix="e.g. --tool 0,0,0.051")
    if v is not None and max((abs(x) for x in v[3:]), default=0.0) > 1000.0:
        raise OptionError("--tool rotation is not an angle (|rx|,|ry|,|rz| <= 1000 rad)",
                          fix="e.g. --tool 0,0,0.051,0,0,1.5708")
    return v


def _robot(name: str | None, robot_file: Path | None):
    from .pipeline import resolve_robot

    return resolve_robot(name, robot_file)[0]


def _console(stderr: bool = False, discard: bool = False):
    """A rich console on stdout (results), on stderr (warnings, progress), or discarding
    (--json: nothing but the JSON document on stdout)."""
    import io

    from rich.console import Console

    if discard:
        return Console(file=io.StringIO(), highlight=False, soft_wrap=True)
    return Console(stderr=stderr, highlight=False, soft_wrap=True)


def _choices(*values: str) -> str:
    """The metavar of an option that takes one of ``values``: ``[a|b|c]``."""
    return "[" + "|".join(values) + "]"


#: The built-in robot names, as `robots.BUILTIN` lists them (tests/test_help.py checks it; the
#: help is built without importing the robot tables).
ROBOT_NAMES = ("ur3", "ur5", "ur10", "ur3e", "ur5e", "ur7e", "ur10e", "ur12e", "ur16e", "ur15",
               "ur18", "ur20", "ur30")
_ROBOT_HELP = f"Built-in robot: {', '.join(ROBOT_NAMES)} (case-insensitive; urik robots)."
RobotOpt = Annotated[str | None, typer.Option("--robot", "-r", metavar="<name>",
                                              help=_ROBOT_HELP)]
RobotFileOpt = Annotated[Path | None, typer.Option(
    "--robot-file", metavar="<file.yaml>",
    help="Custom UR-like robot YAML (DH table, limits); instead of --robot.")]
JsonOpt = Annotated[bool, typer.Option(
    "--json", help="One JSON document on stdout, nothing else on stdout (warnings on stderr).")]
ToolOpt = Annotated[str | None, typer.Option(
    "--tool", metavar="<x,y,z[,rx,ry,rz]>",
    help="TCP offset from the flange: x,y,z [m] or x,y,z,rx,ry,rz (rotation vector).")]
CalibrationOpt = Annotated[Path | None, typer.Option(
    "--calibration", metavar="<file>",
    help="The arm's kinematic calibration: the controller's calibration.conf "
    "(delta_theta, delta_a, delta_d, delta_alpha) or ROS's kinematics YAML.")]
UNITS = _choices("m", "mm")
ANGLES = _choices("rad", "deg")


def _calibration(path: Path | None, r):
    if path is None:
        return None
    from .calibration import read_calibration

    return read_calibration(path, r)


def _export_calibration(path: Path | None, r, jf):
    """--calibration of an exporter, read for ``--robot`` or else the report's robot."""
    if path is None:
        return None
    from .jointfile import robot_from_report

    if r is None and jf.report is not None:
        r = robot_from_report(jf.report, str(jf.path.parent / "report.json"))
    return _calibration(path, r if r is not None else _robot(None, None))


# ---------------------------------------------------------------- robots
@app.command(short_help="List the built-in robot models, or show one.")
def robots(
    name: Annotated[str | None, typer.Argument(help="Show one robot: "
                                                + ", ".join(ROBOT_NAMES) + ".")] = None,
    robot_file: Annotated[Path | None, typer.Option(
        "--robot-file", metavar="<file.yaml>", help="Show a custom UR-like robot YAML.")] = None,
    as_json: JsonOpt = False,
) -> None:
    """List the built-in robot models, or show one."""
    from . import render
    from .robots import BUILTIN, get_robot, load_robot_file

    if name is None and robot_file is None:
        render.robots_table([r for r in BUILTIN.values()], as_json)
        return
    r = load_robot_file(robot_file) if robot_file else get_robot(name)  # type: ignore[arg-type]
    render.robot_detail(r, as_json)


# ---------------------------------------------------------------- fk / ik
@app.command(short_help="Forward kinematics: joints -> TCP pose p[x,y,z,rx,ry,rz].")
def fk(
    q: Annotated[str, typer.Option("--q", metavar="<q1,...,q6>",
                                   help="Joints [rad, or --angles deg], also as [q1, ..., q6].")],
    robot: RobotOpt = defaults.ROBOT,
    robot_file: RobotFileOpt = None,
    tool: ToolOpt = None,
    deg: Annotated[bool, typer.Option("--deg", help="Joints in degrees (same as --angles deg).")] = False,
    units: Annotated[str, typer.Option(metavar=UNITS, help="Length unit of --tool.")] = defaults.UNITS,
    angles: Annotated[str, typer.Option(metavar=ANGLES,
                                        help="Angle unit of --q and --tool.")] = defaults.ANGLES,
    as_json: JsonOpt = False,
    calibration: CalibrationOpt = None,
) -> None:
    """Forward kinematics: the TCP pose p[x,y,z,rx,ry,rz] (base frame, rotation vector).

    Example: urik fk --robot ur5e --q "[0, -90, 90, -90, -90, 0]" --angles deg"""
    import numpy as np

    from . import render
    from .kinematics import factors, tool_matrix
    from .kinematics import fk as fk_

    _check_units(units, angles)
    angles = "deg" if deg else angles
    r = _robot(robot, robot_file)
    qv = np.array(_scaled_joints(_floats(q, "--q", 6, "0,-1.5708,1.5708,-1.5708,-1.5708,0",
                                         bound=36000.0 if angles == "deg" else 1000.0), angles))
    Tt = tool_matrix(_tool(tool, units, angles))
    cal = _calibration(calibration, r)
    if cal is not None:
        from . import calibrated

        render.fk_result(r, qv, calibrated.fk(cal, qv, Tt), calibrated.factors(cal, qv),
                         as_json, calibration=cal)
        return
    T = fk_(r, qv, Tt)
    render.fk_result(r, qv, T, factors(r, qv), as_json)


@app.command(short_help="The 8 closed-form IK solutions of one pose.")
def ik(
    pose: Annotated[str, typer.Option("--pose", metavar="<x,y,z,rx,ry,rz>",
                                      help="TCP pose [m, rad], also as p[x, y, z, rx, ry, rz].")],
    robot: RobotOpt = defaults.ROBOT,
    robot_file: RobotFileOpt = None,
    tool: ToolOpt = None,
    fc: Annotated[float | None, typer.Option("--fc", metavar="<Hz>",
                                             help="Control rate f_c for eps (eq. 17) (default: "
                                             "the robot's servo rate, 125 Hz on CB3, 500 Hz "
                                             "on e-Series and later).")] = None,
    units: Annotated[str, typer.Option(metavar=UNITS,
                                       help="Length unit of --pose and --tool.")] = defaults.UNITS,
    angles: Annotated[str, typer.Option(metavar=ANGLES,
                                        help="Angle unit of --pose and --tool rotations.")] = defaults.ANGLES,
    as_json: JsonOpt = False,
    calibration: CalibrationOpt = None,
) -> None:
    """The 8 closed-form IK solutions of one pose, indexed by (i, j, k).

    Example: urik ik --robot ur5e --pose "p[-0.49, -0.13, 0.49, 0, 3.14, 0]"
    """
    import numpy as np

    from . import render
    from .kinematics import fk as fk_
    from .kinematics import ik as ik_
    from .kinematics import tool_matrix
    from .rotations import rotvec_to_matrix
    from .tolerances import epsilon

    _check_units(units, angles)
    r = _robot(robot, robot_file)
    p = _scaled_pose(_floats(pose, "--pose", 6, "0.3,-0.2,0.4,3.1416,0,0",
                             bound=1e6 if units == "mm" or angles == "deg" else 1000.0),
                     units, angles)
    T = np.eye(4)
    T[:3, :3] = rotvec_to_matrix(np.array(p[3:]))
    T[:3, 3] = p[:3]
    Tt = tool_matrix(_tool(tool, units, angles))
    tol = epsilon(r, fc)  # (fc None: the robot's servo rate)
    cal = _calibration(calibration, r)
    if cal is not None:
        from . import calibrated

        tol = calibrated.epsilon(cal, fc)
        csol = calibrated.ik(cal, T, tool=Tt, eps=tol.eps)
        render.ik_table(r, T, csol, calibrated.fk(cal, csol.q[0], Tt), tol, as_json,
                        reason_text=calibrated.REASON_TEXT, calibration=cal)
        _none_reached(csol.valid)
        return
    sol = ik_(r, T, tool=Tt)
    if not sol.valid.any() and math.dist(p[:3], (0.0, 0.0, 0.0)) > 5.0:
        _warnings([f"the pose is {math.dist(p[:3], (0, 0, 0)):g} m from the base, beyond any "
                   "UR arm's reach: millimetres? (--units mm)"])
    Tb = fk_(r, sol.q[0], Tt)
    render.ik_table(r, T, sol, Tb, tol, as_json)
    _none_reached(sol.valid)


def _none_reached(valid) -> None:
    """`ik`'s exit code 1 where no branch reaches the pose (the table says why per branch),
    as `solve` exits 1 on a path it cannot follow: scripts can test it."""
    if not valid.any():
        _stderr_line("no branch reaches the pose (exit 1)")
        raise typer.Exit(1)


# ---------------------------------------------------------------- epsilon
@app.command(short_help="Switching tolerances eps1..eps3 (eq. 17) at a control rate.")
def epsilon(
    fc: Annotated[float | None, typer.Option("--fc", metavar="<Hz>", help="Control rate f_c (default: the robot's servo rate, 125 Hz on CB3, 500 Hz on e-Series and later).")] = None,
    robot: RobotOpt = defaults.ROBOT,
    robot_file: RobotFileOpt = None,
    qdot_max: Annotated[str | None, typer.Option(
        "--qdot-max", metavar="<v[,v2,...,v6]>",
        help="Max joint speed [rad/s]: one value or six (default: the robot's).")] = None,
    as_json: JsonOpt = False,
) -> None:
    """Switching tolerances eps1..eps3 (eq. 17) from q̇max and f_c."""
    from . import render
    from .tolerances import epsilon as eps_
    from .tolerances import factor_gradient_bounds

    r = _robot(robot, robot_file)
    tol = eps_(r, fc, _floats(qdot_max, "--qdot-max", (1, 6), "3.1416", bound=math.inf))
    render.epsilon_result(r, tol, factor_gradient_bounds(r), as_json)


# ---------------------------------------------------------------- solve
@app.command(short_help="Pose paths -> joints.csv, report.json (+ program, figures).")
def solve(
    paths: Annotated[list[Path], typer.Argument(
        help="Pose path files (.csv, .yaml; RTDE recordings, p[...] lines).")],
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", metavar="<folder>", help="Output folder (default urik-out/<stem>/; with several inputs, "
        "one sub-folder per input).")] = None,
    strategy: Annotated[str, typer.Option(metavar=_choices("switch", "fixed", "nearest"),
                                          help="switch (Algorithm 1), fixed (ref. [1]) or "
                                          "nearest (Algorithm 2).")] = defaults.STRATEGY,
    select: Annotated[str, typer.Option(metavar=_choices("predicted", "previous"),
                                        help="Candidate choice in singular windows: predicted "
                                        "(differentiability-aware) or previous (the paper's).")] = defaults.SELECT,
    robot: RobotOpt = None,
    robot_file: RobotFileOpt = None,
    fc: Annotated[float | None, typer.Option("--fc", metavar="<Hz>", help="Control rate f_c "
                                             "(default: the file's, else 125 on CB3 arms, 500 on "
                                             "e-Series and later).")] = None,
    qdot_max: Annotated[str | None, typer.Option("--qdot-max", metavar="<v[,v2,...,v6]>", help="Max joint speed [rad/s], one or six values (default: the robot's).")] = None,
    qddot_max: Annotated[str | None, typer.Option("--qddot-max", metavar="<a[,a2,...,a6]>", help="Max joint acceleration [rad/s^2], one or six values (default: the robot's, pi).")] = None,
    eps: Annotated[str | None, typer.Option("--eps", metavar="<e1,e2,e3>", help="Switching tolerances of eq. (17) (default: from --qdot-max and f_c).")] = None,
    eps_wrist: Annotated[float | None, typer.Option("--eps-wrist", metavar="<eps'>", help=f"Wrist tolerance eps' on |sin q5| (default {defaults.EPS_WRIST:g}).")] = None,
    start_indices: Annotated[str | None, typer.Option("--start-indices", metavar="<i,j,k>", help="Starting IK branch, each of -1/1, e.g. --start-indices=1,-1,1 (default: chosen by the solver).")] = None,
    start_q: Annotated[str | None, typer.Option("--start-q", metavar="<q1,...,q6>", help="The robot's measured joints q1..q6 (rad, or --angles deg), e.g. \"[0,-1.57,1.57,-1.57,-1.57,0]\".")] = None,
    tool: ToolOpt = None,
    base: Annotated[str | None, typer.Option("--base", metavar="<x,y,z,rx,ry,rz>", help="The robot base's pose x,y,z,rx,ry,rz in the path's frame (world or cell), in --units/--angles; poses are mapped into the base frame.")] = None,
    units: Annotated[str, typer.Option(metavar=UNITS, help="Length unit of the CSV positions, --tool, --base and --max-deviation.")] = defaults.UNITS,
    angles: Annotated[str, typer.Option(metavar=ANGLES, help="Angle unit of the CSV orientations, --start-q, --tool and --base rotations.")] = defaults.ANGLES,
    strict: Annotated[bool, typer.Option("--strict", help="Refuse CSV columns urik does not use (default: ignore them with a warning).")] = False,
    history: Annotated[int, typer.Option(metavar="<M>", help="M past samples for the 4-bar q6 extrapolation.")] = defaults.HISTORY,
    urscript: Annotated[bool, typer.Option("--urscript", help="Also write program.script (as urik export-urscript does).")] = False,
    plot: Annotated[bool, typer.Option("--plot", help="Also write PNG figures.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Only the verdict line (per input).")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="One JSON document on stdout (per input: source, folder, exit code, ok, violations, start/end indices); nothing else on stdout.")] = False,
    calibration: CalibrationOpt = None,
    retime: Annotated[str | None, typer.Option("--retime", metavar=_choices("requested", "optimal"), help="Retime within the joint speed and acceleration limits: requested (never faster than requested; the default when the flag is given bare) or optimal (fastest).")] = None,
    max_deviation: Annotated[float | None, typer.Option("--max-deviation", metavar="<D>", help="Replace a pose out of reach by at most D (metres; mm with --units mm) with the nearest reachable one of the same orientation; with --calibration, also follow the nearest poses the real arm reaches continuously where its wrist set is not the nominal one.")] = None,
    max_rotation_deviation: Annotated[float | None, typer.Option("--max-rotation-deviation", metavar="<R>", help="With --calibration and --max-deviation: the most the calibrated wrist windows may turn the TCP off the requested orientation (rad; deg with --angles deg); default: not bounded, reported.")] = None,
) -> None:
    """Solve pose paths into joint trajectories: joints.csv, report.json (+ program.script).

    Exit code 0: continuous, within the limits, every pose reached; 1: solved but something is
    violated (report.json says what and where); 2: bad input.

    Example: urik solve poses.csv -r ur5e --units mm --angles deg --plot"""
    from . import render
    from .allocator import retain_freed_memory
    from .pipeline import SolveRequest

    retain_freed_memory()
    _check_units(units, angles)
    req = SolveRequest(
        strategy=strategy, select=select, robot=robot, robot_file=robot_file, fc=fc,
        qdot_max=_floats(qdot_max, "--qdot-max", (1, 6), "3.1416", bound=math.inf),
        qddot_max=_floats(qddot_max, "--qddot-max", (1, 6), "3.1416", bound=math.inf),
        eps=_floats(eps, "--eps", 3, "6.283e-3,6.283e-3,2.23e-2"),  # type: ignore[arg-type]
        eps_wrist=eps_wrist, start_indices=_indices(start_indices),
        start_q=_scaled_joints(_floats(start_q, "--start-q", 6, "0,-1.57,1.57,-1.57,-1.57,0"),
                               angles),
        tool=_tool(tool, units, angles),
        base=_scaled_pose(_floats(base, "--base", 6, "0,0,0.8,3.1416,0,0"), units, angles),
        units=units, angles=angles, history=history, strict=strict, calibration=calibration,
        retime=retime, max_deviation=max_deviation,
        max_rotation_deviation=max_rotation_deviation,
    )
    _distinct_targets(paths, out)
    if plot:  # before anything is solved or written: the figures need matplotlib
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise OptionError("--plot needs matplotlib, which is not installed",
                              fix="pip install 'urik[plot]', or solve without --plot") from None
    console = _console(discard=as_json)
    worst = 0
    summary: list = []
    stages = 4 + urscript + plot
    with render.progress(_console(stderr=True), stages * len(paths), "urik solve",
                         not (quiet or as_json)) as step:
        for p in paths:
            code = _solve_one(p, paths, out, req, urscript, plot, quiet or as_json, console,
                              step, summary)
            worst = max(worst, code)
    if as_json:
        render.solve_json(summary, worst)
    elif len(paths) > 1 and not quiet:
        render.batch_summary(console, summary)
    raise typer.Exit(worst)


def _distinct_targets(paths: list[Path], out: Path | None) -> None:
    """Refuse two inputs that would write the same folder (same stem): the second would
    replace the first's set."""
    from .pipeline import default_out_dir

    seen: dict[str, Path] = {}
    for p in paths:
        target = (out / p.stem if len(paths) > 1 else out) if out else default_out_dir(p)
        key = str(target.resolve()) if target.exists() else str(target.absolute())
        if key in seen:
            raise OptionError(f"{seen[key]} and {p} would both write {target}",
                              fix="solve them one at a time with separate --out folders, or "
                                  "rename one")
        seen[key] = p


def _solve_one(p: Path, paths: list[Path], out: Path | None, req, urscript: bool, plot: bool,
               quiet: bool, console, step, summary: list) -> int:
    """Solve one input of `urik solve` and render it; returns its exit code. With several
    inputs a bad one is reported and the batch goes on."""
    from . import render
    from .pipeline import default_out_dir, solve_path

    target = (out / p.stem if len(paths) > 1 else out) if out else default_out_dir(p)
    try:
        run = solve_path(p, req, stage=lambda s: step(f"{p.name} {s}"))
        _warnings(run.warnings)
        refused = _write_solve_set(run, target, urscript, plot, console, step)
        if not quiet:
            render.solve_summary(console, run, target)
        render.verdict(console, run, target)
        if refused is not None:
            raise refused
        summary.append((str(p), run.exit_code, run.report["steps"], target,
                        run.analysis.violations, run.report))
        return run.exit_code
    except UrikError as e:
        if len(paths) == 1:
            raise
        _error_line(e)
        summary.append((str(p), e.exit_code, 0, target, [_message(e)], None))
        return e.exit_code


def _write_solve_set(run, target: Path, urscript: bool, plot: bool, console, step
                     ) -> UrikError | None:
    """Write the run's whole set (joints.csv, report.json, program.script, figures) into
    ``target`` as one commit: every older urik file there goes. A program the exporter refuses
    is left out of the set (the refusal is returned, to be raised after the summary)."""
    from .outputs import OutputSet
    from .pipeline import stage_run

    refused = None
    name = run.source.name
    with OutputSet(target, inputs=run.inputs) as out:
        stage_run(run, out)
        step(f"{name} written")
        if urscript:
            try:
                _urscript_for(out.file("joints.csv"), out.file("program.script"), run, console)
            except UrikError as e:
                refused = _renamed(e, out.stage, target)
            step(f"{name} program")
        if plot:
            from .plots import PlotData, plot_outputs

            plot_outputs(out.stage, data=PlotData.from_run(run))
            step(f"{name} figures")
        out.commit()
    return refused


def _renamed(e: UrikError, stage: Path, target: Path) -> UrikError:
    """``e`` naming the final folder instead of the staging directory."""
    for attr in ("where", "what", "fix"):
        v = getattr(e, attr)
        if v:
            setattr(e, attr, v.replace(str(stage), str(target)))
    return e


def _urscript_for(joints: Path, out: Path, run, console) -> list[Path]:
    from .jointfile import read_joint_file
    from .urscript import ExportOptions, export_program, write_program

    jf = read_joint_file(joints)
    res = export_program(jf, ExportOptions(robot=run.robot, fc=run.tol.fc,
                                           calibration=run.calibration))
    _warnings(res.warnings)
    return write_program(res, out)


# ---------------------------------------------------------------- export-urscript
@app.command("export-urscript", short_help="joints.csv -> URScript servoj program (refuses unsafe).")
def export_urscript(
    joints: Annotated[Path, typer.Argument(help="joints.csv written by urik solve.")],
    output: Annotated[Path | None, typer.Option("-o", "--output", metavar="<file>", help="Program file (default: program.script beside joints.csv).")] = None,
    fc: Annotated[float | None, typer.Option("--fc", metavar="<Hz>", help="Control rate (default: the report's, else 500).")] = None,
    lookahead: Annotated[float, typer.Option(metavar="<s>", help="servoj lookahead_time [s], 0.03-0.2.")] = defaults.LOOKAHEAD,
    gain: Annotated[float, typer.Option(metavar="<gain>", help="servoj gain, 100-2000.")] = defaults.GAIN,
    robot: RobotOpt = None,
    robot_file: RobotFileOpt = None,
    layout: Annotated[str, typer.Option(metavar=_choices("embedded", "rtde"), help="embedded (self-contained program) or rtde (program_stream.py: ur_rtde by default, "
                     "or its --via raw feeding a resident loop).")] = defaults.LAYOUT,
    decimate: Annotated[int, typer.Option(metavar="<N>", help="Keep every N-th sample (and the last); servoj t = N/f_c.")] = defaults.DECIMATE,
    approach_speed: Annotated[float, typer.Option(metavar="<rad/s>", help="movej speed to the first configuration, <= 1.05.")] = defaults.APPROACH_SPEED,
    approach_accel: Annotated[float, typer.Option(metavar="<rad/s^2>", help="movej acceleration, <= 1.4.")] = defaults.APPROACH_ACCEL,
    calibration: CalibrationOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Write a URScript servoj program from joints.csv, refusing anything unsafe.

    program.script runs as it is sent to port 30002; in a PolyScope Script node (File) it only
    defines its function: program_call.script, written beside it, is the call to add after it.

    Example: urik export-urscript urik-out/peg_in_hole/joints.csv --layout rtde"""
    from .urscript import ExportOptions, export_program, write_program

    r = _robot(robot, robot_file) if (robot or robot_file) else None
    target = _export_target(joints, output, "program.script", decimate)
    from .urscript import call_file

    with _export_set(joints, target, output, robot_file,
                     {"program_stream.py", call_file(target).name}) as (out, jf):
        cal = _export_calibration(calibration, r, jf)
        opts = ExportOptions(robot=r, fc=fc, lookahead=lookahead, gain=gain,
                             approach_speed=approach_speed, approach_accel=approach_accel,
                             layout=layout, decimate=decimate, calibration=cal)
        res = export_program(jf, opts)
        _warnings(res.warnings)
        write_program(res, out.file(target.name))
        written = out.commit()
    if as_json:
        from . import render

        render.written_json("export-urscript", written, res.warnings, samples=res.n_servo,
                            servo_t=res.servo_t, lines=res.lines, bytes=res.size_bytes,
                            checksum=res.checksum)
        return
    for p in written:
        _console().print(f"wrote {p}")


def _warnings(warnings: list[str]) -> None:
    """Warnings on stderr, one line each."""
    for w in warnings:
        _console(stderr=True).print(f"warning: {w}", markup=False)


@app.command("export-ros2", short_help="joints.csv -> ROS 2 JointTrajectory YAML (refuses unsafe).")
def export_ros2(
    joints: Annotated[Path, typer.Argument(help="joints.csv written by urik solve.")],
    output: Annotated[Path | None, typer.Option("-o", "--output", metavar="<file>", help="YAML file (default: trajectory.yaml beside joints.csv).")] = None,
    fc: Annotated[float | None, typer.Option("--fc", metavar="<Hz>", help="Control rate (default: the report's).")] = None,
    robot: RobotOpt = None,
    robot_file: RobotFileOpt = None,
    decimate: Annotated[int, typer.Option(metavar="<N>", help="Keep every N-th sample (the controller splines between points).")] = defaults.DECIMATE,
    calibration: CalibrationOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Write a ROS 2 trajectory_msgs/msg/JointTrajectory (UR joint names, positions, velocities,
    time_from_start) from joints.csv, refusing what export-urscript refuses.

    Example: urik export-ros2 urik-out/peg_in_hole/joints.csv --decimate 10"""
    from .ros2 import export_ros2 as build

    r = _robot(robot, robot_file) if (robot or robot_file) else None
    target = _export_target(joints, output, "trajectory.yaml", decimate)
    with _export_set(joints, target, output, robot_file) as (out, jf):
        traj, text, warnings = build(jf, r, fc, decimate,
                                     _export_calibration(calibration, r, jf))
        _warnings(warnings)
        out.write(target.name, text)
        written = out.commit()
    if as_json:
        from . import render

        render.written_json("export-ros2", written, warnings, points=traj.n_points,
                            duration=traj.duration)
        return
    for p in written:
        _console().print(f"wrote {p} ({traj.n_points} points, {traj.duration:g} s)")


def _export_target(joints: Path, output: Path | None, default: str, decimate: int) -> Path:
    """The file an exporter writes (``-o``, else ``default`` beside joints.csv)."""
    if abs(decimate) > 10**6:
        raise OptionError(f"--decimate {decimate} is out of range", fix="e.g. --decimate 10")
    target = output or joints.parent / default
    if target.is_dir():
        raise OptionError(f"-o names a folder: {target}",
                          fix=f"give a file name, e.g. -o {target / default}")
    return target


@contextmanager
def _export_set(joints: Path, target: Path, output: Path | None, robot_file: Path | None,
                also: set[str] = frozenset()):  # type: ignore[assignment]
    """The output set an exporter writes ``target`` (and ``also``) in, and the joint file read
    under the lock of its own folder: yields (set, JointFile)."""
    from .jointfile import read_joint_file
    from .outputs import OutputSet, reading

    inputs = (joints, joints.parent / "report.json", robot_file)
    with OutputSet(target.parent, replaces={target.name, *also}, inputs=inputs, option="-o",
                   overwrite={target.name} if output else ()) as out:
        if _same_folder(joints.parent, target.parent):
            jf = read_joint_file(joints)
        else:
            with reading(joints.parent):
                jf = read_joint_file(joints)
        yield out, jf


def _same_folder(a: Path, b: Path) -> bool:
    import os

    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


# ---------------------------------------------------------------- plot / compare / stream
@app.command(short_help="PNG figures of a solved trajectory.")
def plot(out_dir: Annotated[Path, typer.Argument(help="A folder written by urik solve.")],
         as_json: JsonOpt = False) -> None:
    """PNG figures of a solved trajectory (joints, factors, speeds, TCP path).

    Example: urik plot urik-out/peg_in_hole"""
    from .outputs import FIGURES, OutputSet
    from .plots import load_plot_data, plot_outputs

    console = _console()
    if not out_dir.is_dir():
        raise OptionError("not a folder", where=str(out_dir),
                          fix="give the folder urik solve wrote (joints.csv, report.json)")
    with OutputSet(out_dir, replaces=FIGURES) as out:
        if (out_dir / "joints.csv").is_file():  # the strict reader first: bounded memory,
            from .jointfile import read_joint_file  # finite values, one message per defect

            read_joint_file(out_dir / "joints.csv")
        plot_outputs(out.stage, data=load_plot_data(out_dir))
        written = out.commit()
    if as_json:
        from . import render

        render.written_json("plot", written, [])
        return
    for p in written:
        console.print(f"wrote {p}")


@app.command(short_help="Solve one path with every strategy and compare them.")
def compare(
    path: Annotated[Path, typer.Argument(help="Pose path file (.csv, .yaml).")],
    out: Annotated[Path | None, typer.Option("--out", "-o", metavar="<folder>", help="Output folder: compare.json (+ compare.png) (default urik-out/<stem>/).")] = None,
    robot: RobotOpt = None,
    robot_file: RobotFileOpt = None,
    fc: Annotated[float | None, typer.Option("--fc", metavar="<Hz>", help="Control rate f_c (default: the file's, else 125 on CB3 arms, 500 later).")] = None,
    start_indices: Annotated[str | None, typer.Option("--start-indices", metavar="<i,j,k>", help="Starting IK branch, each of -1/1 (default: chosen by the solver).")] = None,
    tool: ToolOpt = None,
    units: Annotated[str, typer.Option(metavar=UNITS, help="Length unit of the CSV positions and --tool.")] = defaults.UNITS,
    angles: Annotated[str, typer.Option(metavar=ANGLES, help="Angle unit of the CSV orientations and --tool rotations.")] = defaults.ANGLES,
    plot: Annotated[bool, typer.Option("--plot", help="Also write compare.png (the strategies' joints).")] = False,
    as_json: JsonOpt = False,
    calibration: CalibrationOpt = None,
) -> None:
    """Solve one path with every strategy under the same tolerances and compare them.

    Example: urik compare samples/wrist_arc.yaml --plot"""
    from . import compare as cmp
    from . import render
    from .pipeline import SolveRequest, default_out_dir

    req = SolveRequest(robot=robot, robot_file=robot_file, fc=fc,
                       start_indices=_indices(start_indices),
                       tool=_tool(tool, units, angles), units=units,
                       angles=angles, calibration=calibration)
    target = out or default_out_dir(path)
    result = cmp.compare_path(path, req, target, plot=plot)
    render.compare_table(_console(), result, as_json)


@app.command(short_help="Online Algorithm 1: CSV poses on stdin -> joint rows.")
def stream(
    robot: RobotOpt = None,
    robot_file: RobotFileOpt = None,
    fc: Annotated[float | None, typer.Option("--fc", metavar="<Hz>", help="Control rate f_c: the rate the poses come at (rows without t are 1/f_c apart; default: 125 on CB3 arms, 500 later).")] = None,
    start_indices: Annotated[str | None, typer.Option("--start-indices", metavar="<i,j,k>", help="Starting IK branch, each of -1/1 (default: chosen from the first pose).")] = None,
    start_q: Annotated[str | None, typer.Option("--start-q", metavar="<q1,...,q6>", help="The robot's measured joints [rad, or --angles deg]: the branch nearest them, joints unwrapped within pi of them.")] = None,
    tool: ToolOpt = None,
    units: Annotated[str, typer.Option(metavar=UNITS, help="Length unit of the streamed positions and --tool.")] = defaults.UNITS,
    angles: Annotated[str, typer.Option(metavar=ANGLES, help="Angle unit of the streamed orientations, --start-q and --tool rotations.")] = defaults.ANGLES,
    select: Annotated[str, typer.Option(metavar=_choices("predicted", "previous"), help="Candidate choice in singular windows (see urik solve).")] = defaults.SELECT,
    history: Annotated[int, typer.Option(metavar="<M>", help="M past samples for the 4-bar q6 extrapolation.")] = defaults.HISTORY,
    qdot_max: Annotated[str | None, typer.Option("--qdot-max", metavar="<v[,v2,...,v6]>", help="Max joint speed [rad/s], one or six values (default: the robot's).")] = None,
    eps: Annotated[str | None, typer.Option("--eps", metavar="<e1,e2,e3>", help="Switching tolerances of eq. (17) (default: from --qdot-max and f_c).")] = None,
    eps_wrist: Annotated[float | None, typer.Option("--eps-wrist", metavar="<eps'>", help=f"Wrist tolerance eps' on |sin q5| (default {defaults.EPS_WRIST:g}).")] = None,
    calibration: CalibrationOpt = None,
    output: Annotated[Path | None, typer.Option("-o", "--output", metavar="<file>", help="Write the joint rows to this file (or FIFO), flushed per row, instead of stdout.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="With -o: one JSON document on stdout when the stream ends (rows written, stopped or not, the reason, the tolerances); the rows stay CSV in the file. Refused without -o: stdout then carries the rows.")] = False,
) -> None:
    """Online Algorithm 1: poses on stdin (CSV, header first) -> joint rows (joints.csv's
    columns) on stdout or -o, one per pose as it comes. A row that would jump, leave the joint
    limits or exceed q̇max/q̈max is not written: the stream stops there (exit 1).

    Example: urik stream -r ur5e --fc 500 < poses.csv > joints.csv"""
    from .pipeline import check_start

    if as_json and output is None:
        raise OptionError("--json needs -o FILE: without it stdout carries the joint rows",
                          fix="urik stream -o joints.csv --json < poses.csv")
    r = _robot(robot, robot_file)
    _check_units(units, angles)
    si = _indices(start_indices)
    sq = _scaled_joints(_floats(start_q, "--start-q", 6, "0,-1.57,1.57,-1.57,-1.57,0"), angles)
    check_start(r, si, sq)
    try:
        _stream_rows(r, si, sq, fc, tool, units, angles, select, history, qdot_max, eps,
                     eps_wrist, _calibration(calibration, r), output, as_json,
                     robot is None and robot_file is None)
    except BrokenPipeError:  # the reader went away (`urik stream | head`): stop quietly
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        raise typer.Exit(141) from None


def _stream_rows(r, si, sq, fc, tool, units, angles, select, history, qdot_max, eps,
                 eps_wrist, cal=None, output: Path | None = None, as_json: bool = False,
                 robot_from_input: bool = False) -> None:
    from .stream import Streamer, feed_lines, run_stream

    kw = dict(robot=r, fc=fc, calibration=cal, start_indices=si, start_q=sq,
              robot_from_input=robot_from_input,
              tool=_tool(tool, units, angles), units=units, angles=angles, select=select,
              history=history,
              qdot_max=_floats(qdot_max, "--qdot-max", (1, 6), "3.1416", bound=math.inf),
              eps=_floats(eps, "--eps", 3, "6.283e-3,6.283e-3,2.23e-2"), eps_wrist=eps_wrist)
    if output is None:
        run_stream(_StdinLines(sys.stdin), sys.stdout, **kw)
        return
    if output.is_dir():
        raise OptionError(f"-o names a folder: {output}",
                          fix=f"give a file name, e.g. -o {output / 'joints.csv'}")
    st = Streamer(**kw)  # (the options checked before the file is opened)
    existed = output.exists()
    try:
        f = open(output, "w", encoding="utf-8", newline="\n")
    except OSError as e:
        from .errors import OutputError

        raise OutputError(f"cannot write: {e.strerror}", where=str(output),
                          fix="choose another -o") from None
    try:
        with f:
            feed_lines(st, _StdinLines(sys.stdin), f)
    except UrikError as e:
        if st.rows == 0 and not existed and output.is_file():
            output.unlink()  # nothing safe to send came: no file (a FIFO stays)
        if as_json:
            from . import render

            render.stream_json(st, output, e, FLAGS)
            e.json_reported = True  # type: ignore[attr-defined]
        raise
    if as_json:
        from . import render

        render.stream_json(st, output, None)


class _StdinLines:
    """``readline()`` of stdin with the limits of a file reader: bytes decoded as UTF-8 line
    by line, a NUL byte or a line over 64 KiB refused, naming ``<stdin>:LINE``."""

    MAX = 1 << 16

    def __init__(self, stream) -> None:
        self._raw = getattr(stream, "buffer", None)
        self._text = stream
        self.line = 0

    def readline(self) -> str:
        self.line += 1
        if self._raw is None:  # a text stream without bytes (tests): take it as it is
            raw = self._text.readline(self.MAX).encode("utf-8", "surrogateescape")
        else:
            raw = self._raw.readline(self.MAX)
        where = f"<stdin>:{self.line}"
        if len(raw) >= self.MAX and not raw.endswith(b"\n"):
            raise PathFileError(f"line longer than {self.MAX:,} bytes", where=where,
                                fix="one pose per line: t,x,y,z,rx,ry,rz")
        if b"\0" in raw:
            raise PathFileError("binary data (NUL byte)", where=where,
                                fix="send CSV text: a header, then one pose per line")
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise PathFileError(f"not UTF-8 text (byte {e.start} of the line)", where=where,
                                fix="send UTF-8 text") from None


# ---------------------------------------------------------------- entry point
#: The flag of each option field the library's messages name (`errors.opt`): the one table
#: between the library's words and the command line's.
FLAGS = {name: "--" + name.replace("_", "-") for name in OPTIONS}


def _message(e: UrikError) -> str:
    """The error's line as the command line says it: options by their flags."""
    return e.render(FLAGS)


def _error_line(e: UrikError) -> None:
    from rich.markup import escape

    _console(stderr=True).print(f"[bold red]error:[/] {escape(_message(e))}")


def _parser_exceptions() -> tuple[type, type]:
    """The option parser's usage-error and abort types: typer >= 0.26 vendors click as
    typer._click, older typer uses the click package."""
    try:
        from typer._click.exceptions import ClickException
    except ImportError:  # pragma: no cover - older typer
        from click.exceptions import ClickException
    try:
        from typer.exceptions import Abort
    except ImportError:  # pragma: no cover - older typer
        from click.exceptions import Abort
    return ClickException, Abort


def _bare_retime(argv: list[str]) -> list[str]:
    """``--retime`` without a mode means ``--retime requested`` (click has no optional option
    values)."""
    out = []
    for n, a in enumerate(argv):
        out.append(a)
        if a == "--retime" and (n + 1 == len(argv) or argv[n + 1] not in ("requested", "optimal")):
            out.append("requested")
    return out


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that it unwinds like Ctrl-C: every open output
    set discards its staging directory on the way out."""


def _on_sigterm(signum, frame) -> None:
    from . import outputs

    _STATE["sigterm"] = True
    outputs.note_interrupt()
    raise Terminated()


def _on_sigint(signum, frame) -> None:
    from . import outputs

    outputs.note_interrupt()  # (no set commits after it, even if this exception is lost)
    raise KeyboardInterrupt


def _install_signals() -> dict:
    """Our SIGTERM and SIGINT handlers; returns the previous ones (to restore)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}
    for sig, handler in ((signal.SIGTERM, _on_sigterm), (signal.SIGINT, _on_sigint)):
        try:
            previous[sig] = signal.signal(sig, handler)
        except (ValueError, OSError):  # pragma: no cover - no such signal here
            pass
    return previous


def main(argv: list[str] | None = None) -> None:
    """Console entry point: user errors -> one line on stderr and exit code 2 (or 1); SIGINT
    exits 130, SIGTERM 143, after the output sets are cleaned up. Input that drives Python
    past its limits (recursion, memory) is a bad input too: exit 2, one line."""
    import signal

    args = argv if argv is not None else sys.argv[1:]
    debug = "--debug" in args
    argv = _bare_retime(list(args))
    from . import outputs

    outputs.clear_interrupt()
    previous = _install_signals()
    try:
        rc = _run(argv, debug)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if rc == 0 and outputs.interrupted():  # (an interrupt the run did not see: its sets are
        rc = _interrupted(Terminated() if _STATE.pop("sigterm", False) else None)  # whole)
    sys.exit(rc)


def _run(argv: list[str] | None, debug: bool) -> int:
    _STATE.pop("sigterm", None)
    try:
        rc = app(args=argv, prog_name="urik", standalone_mode=False)
    except UrikError as e:
        if debug:
            raise
        _error_line(e)
        if "--json" in (argv or ()) and not getattr(e, "json_reported", False):
            from . import render  # --json: stdout is one document, a failure's too

            render.error_json(e, FLAGS)
        return e.exit_code
    except typer.Exit as e:
        if isinstance(e.__cause__, KeyboardInterrupt):  # typer turns it into Exit(130)
            return _interrupted(e.__cause__)
        return e.exit_code
    except KeyboardInterrupt as e:
        return _interrupted(e)
    except RecursionError:
        if debug:
            raise
        _stderr_line("error: input nested too deeply to read (fix the input file)")
        return EXIT_BAD_INPUT
    except MemoryError:
        if debug:
            raise
        _stderr_line("error: out of memory reading the input (is it the right file?)")
        return EXIT_BAD_INPUT
    except Exception as e:  # usage errors of the option parser, else a bug
        ClickException, Abort = _parser_exceptions()
        if isinstance(e, ClickException):
            e.show()
            return EXIT_BAD_INPUT
        if isinstance(e, Abort):  # the parser turns KeyboardInterrupt into Abort
            return _interrupted(e.__cause__ or e.__context__)
        if debug:
            raise
        _stderr_line(f"error: internal error {type(e).__name__}: {e} (nothing was written; "
                     "please report it with the output of `urik --debug ...`)")
        return EXIT_INTERNAL
    if rc == 130:  # typer returns Exit(130) for a KeyboardInterrupt (ours: Terminated too)
        return _interrupted(Terminated() if _STATE.pop("sigterm", False) else None)
    return rc if isinstance(rc, int) else 0


def _interrupted(e: BaseException | None) -> int:
    if isinstance(e, Terminated):
        _stderr_line("error: terminated (SIGTERM); no partial output was written")
        return 143
    _stderr_line("error: interrupted (SIGINT); no partial output was written")
    return 130


def _stderr_line(text: str) -> None:
    print(text.replace("\n", " ")[:2000], file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    main()


__all__ = ["app", "main"]
