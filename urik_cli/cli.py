"""The `urik` command line: parse options, call the library, render. Nothing else lives here."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Annotated

import typer

from . import __version__
from .errors import EXIT_BAD_INPUT, OptionError, UrikError

app = typer.Typer(
    name="urik",
    help="Cartesian pose paths -> continuous joint trajectories for UR-like arms, through "
    "singularities (Boschi et al., RA-L 2026).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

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
def _floats(text: str | None, name: str, n: int | tuple[int, ...] | None = None,
            example: str = "") -> tuple[float, ...] | None:
    if text is None:
        return None
    parts = [p for p in text.replace(";", ",").replace(" ", ",").split(",") if p != ""]
    try:
        vals = tuple(float(p) for p in parts)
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
    return vals


def _indices(text: str | None) -> tuple[int, int, int] | None:
    v = _floats(text, "--start-indices", 3, "1,-1,1")
    if v is None:
        return None
    if any(x not in (-1.0, 1.0) for x in v):
        raise OptionError(f"--start-indices must be three of -1/1, got '{text}'",
                          fix="e.g. --start-indices=1,-1,1")
    return tuple(int(x) for x in v)  # type: ignore[return-value]


def _tool(text: str | None) -> tuple[float, ...] | None:
    return _floats(text, "--tool", (3, 6), "0,0,0.051")


def _robot(name: str | None, robot_file: Path | None):
    from .pipeline import resolve_robot

    return resolve_robot(name, robot_file)[0]


def _console(stderr: bool = False):
    from rich.console import Console

    return Console(stderr=stderr, highlight=False, soft_wrap=True)


RobotOpt = Annotated[str | None, typer.Option("--robot", "-r", help="Built-in robot (urik robots).")]
RobotFileOpt = Annotated[Path | None, typer.Option("--robot-file",
                                                      help="Custom UR-like robot YAML.")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Machine-readable output.")]
ToolOpt = Annotated[str | None, typer.Option(
    "--tool", help="TCP offset from the flange: x,y,z [m] or x,y,z,rx,ry,rz.")]
CalibrationOpt = Annotated[Path | None, typer.Option(
    "--calibration", help="The arm's kinematic calibration: the controller's calibration.conf "
    "(delta_theta, delta_a, delta_d, delta_alpha) or ROS's kinematics YAML.")]


def _calibration(path: Path | None, r):
    if path is None:
        return None
    from .calibration import read_calibration

    return read_calibration(path, r)


# ---------------------------------------------------------------- robots
@app.command()
def robots(
    name: Annotated[str | None, typer.Argument(help="Show one robot.")] = None,
    robot_file: RobotFileOpt = None,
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
@app.command()
def fk(
    q: Annotated[str, typer.Option("--q", help="Joints q1,...,q6.")],
    robot: RobotOpt = "ur5e",
    robot_file: RobotFileOpt = None,
    tool: ToolOpt = None,
    deg: Annotated[bool, typer.Option("--deg", help="Joints in degrees.")] = False,
    as_json: JsonOpt = False,
    calibration: CalibrationOpt = None,
) -> None:
    """Forward kinematics: the TCP pose p[x,y,z,rx,ry,rz] (base frame, rotation vector)."""
    import numpy as np

    from . import render
    from .kinematics import factors, tool_matrix
    from .kinematics import fk as fk_

    r = _robot(robot, robot_file)
    qv = np.array(_floats(q, "--q", 6, "0,-1.5708,1.5708,-1.5708,-1.5708,0"))
    if deg:
        qv = np.radians(qv)
    Tt = tool_matrix(_tool(tool))
    cal = _calibration(calibration, r)
    if cal is not None:
        from . import calibrated

        render.fk_result(r, qv, calibrated.fk(cal, qv, Tt), calibrated.factors(cal, qv),
                         as_json, calibration=cal)
        return
    T = fk_(r, qv, Tt)
    render.fk_result(r, qv, T, factors(r, qv), as_json)


@app.command()
def ik(
    pose: Annotated[str, typer.Option("--pose", help="TCP pose x,y,z,rx,ry,rz [m, rad].")],
    robot: RobotOpt = "ur5e",
    robot_file: RobotFileOpt = None,
    tool: ToolOpt = None,
    fc: Annotated[float, typer.Option("--fc", help="Control rate [Hz] for eps (eq. 17).")] = 500.0,
    as_json: JsonOpt = False,
    calibration: CalibrationOpt = None,
) -> None:
    """The 8 closed-form IK solutions of one pose, indexed by (i, j, k)."""
    import numpy as np

    from . import render
    from .kinematics import fk as fk_
    from .kinematics import ik as ik_
    from .kinematics import tool_matrix
    from .rotations import rotvec_to_matrix
    from .tolerances import epsilon

    r = _robot(robot, robot_file)
    p = _floats(pose, "--pose", 6, "0.3,-0.2,0.4,3.1416,0,0")
    T = np.eye(4)
    T[:3, :3] = rotvec_to_matrix(np.array(p[3:]))
    T[:3, 3] = p[:3]
    Tt = tool_matrix(_tool(tool))
    tol = epsilon(r, fc)
    cal = _calibration(calibration, r)
    if cal is not None:
        from . import calibrated

        tol = calibrated.epsilon(cal, fc)
        csol = calibrated.ik(cal, T, tool=Tt, eps=tol.eps)
        render.ik_table(r, T, csol, calibrated.fk(cal, csol.q[0], Tt), tol, as_json,
                        reason_text=calibrated.REASON_TEXT, calibration=cal)
        return
    sol = ik_(r, T, tool=Tt)
    Tb = fk_(r, sol.q[0], Tt)
    render.ik_table(r, T, sol, Tb, tol, as_json)


# ---------------------------------------------------------------- epsilon
@app.command()
def epsilon(
    fc: Annotated[float, typer.Option("--fc", help="Control rate f_c [Hz].")] = 500.0,
    robot: RobotOpt = "ur5e",
    robot_file: RobotFileOpt = None,
    qdot_max: Annotated[str | None, typer.Option(
        "--qdot-max", help="Max joint speed [rad/s]: one value or six (default: the robot's).")] = None,
    as_json: JsonOpt = False,
) -> None:
    """Switching tolerances eps1..eps3 of eq. (17) from q̇max and f_c."""
    from . import render
    from .tolerances import epsilon as eps_
    from .tolerances import factor_gradient_bounds

    r = _robot(robot, robot_file)
    tol = eps_(r, fc, _floats(qdot_max, "--qdot-max", (1, 6), "3.1416"))
    render.epsilon_result(r, tol, factor_gradient_bounds(r), as_json)


# ---------------------------------------------------------------- solve
@app.command()
def solve(
    paths: Annotated[list[Path], typer.Argument(help="Pose path files (.csv, .yaml).")],
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Output folder (default urik-out/<stem>/; with several inputs, "
        "one sub-folder per input).")] = None,
    strategy: Annotated[str, typer.Option(help="switch (Algorithm 1), fixed (ref. [1]) or "
                                          "nearest (Algorithm 2).")] = "switch",
    select: Annotated[str, typer.Option(help="Candidate choice in singular windows: predicted "
                                        "(differentiability-aware) or previous (the paper's).")] = "predicted",
    robot: RobotOpt = None,
    robot_file: RobotFileOpt = None,
    fc: Annotated[float | None, typer.Option("--fc", help="Control rate f_c [Hz] (default: "
                                                "the file's, else 500).")] = None,
    qdot_max: Annotated[str | None, typer.Option("--qdot-max", help="Max joint speed [rad/s], one or six values.")] = None,
    qddot_max: Annotated[str | None, typer.Option("--qddot-max", help="Max joint acceleration [rad/s^2], one or six values (default: the robot's, pi).")] = None,
    eps: Annotated[str | None, typer.Option("--eps", help="Override e1,e2,e3.")] = None,
    eps_wrist: Annotated[float | None, typer.Option("--eps-wrist", help="eps' (default 1e-9).")] = None,
    start_indices: Annotated[str | None, typer.Option("--start-indices", help="i,j,k e.g. --start-indices=1,-1,1")] = None,
    start_q: Annotated[str | None, typer.Option("--start-q", help="The robot's measured joints q1..q6 [rad].")] = None,
    tool: ToolOpt = None,
    units: Annotated[str, typer.Option(help="Length unit of CSV positions: m or mm.")] = "m",
    angles: Annotated[str, typer.Option(help="Angle unit of CSV orientations: rad or deg.")] = "rad",
    history: Annotated[int, typer.Option(help="M past samples for the 4-bar q6 extrapolation.")] = 2,
    urscript: Annotated[bool, typer.Option("--urscript", help="Also write program.script.")] = False,
    plot: Annotated[bool, typer.Option("--plot", help="Also write PNG figures.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Only the verdict line.")] = False,
    calibration: CalibrationOpt = None,
    retime: Annotated[str | None, typer.Option("--retime", help="Retime within the joint speed and acceleration limits: requested (never faster than requested; the default when the flag is given bare) or optimal (fastest).")] = None,
    max_deviation: Annotated[float | None, typer.Option("--max-deviation", help="Replace a pose out of reach by at most D (metres; mm with --units mm) with the nearest reachable one of the same orientation.")] = None,
) -> None:
    """Solve pose paths into joint trajectories: joints.csv, report.json (+ program.script)."""
    from . import render
    from .allocator import retain_freed_memory
    from .pipeline import SolveRequest

    retain_freed_memory()
    if units not in ("m", "mm"):
        raise OptionError(f"--units must be m or mm, got '{units}'")
    if angles not in ("rad", "deg"):
        raise OptionError(f"--angles must be rad or deg, got '{angles}'")
    req = SolveRequest(
        strategy=strategy, select=select, robot=robot, robot_file=robot_file, fc=fc,
        qdot_max=_floats(qdot_max, "--qdot-max", (1, 6), "3.1416"),
        qddot_max=_floats(qddot_max, "--qddot-max", (1, 6), "3.1416"),
        eps=_floats(eps, "--eps", 3, "6.283e-3,6.283e-3,2.23e-2"),  # type: ignore[arg-type]
        eps_wrist=eps_wrist, start_indices=_indices(start_indices),
        start_q=_floats(start_q, "--start-q", 6, "0,-1.57,1.57,-1.57,-1.57,0"),
        tool=_tool(tool),
        units=units, angles=angles, history=history, calibration=calibration, retime=retime,
        max_deviation=max_deviation,
    )
    console = _console()
    worst = 0
    summary = []
    stages = 4 + urscript + plot
    with render.progress(console, stages * len(paths), "urik solve", not quiet) as step:
        for p in paths:
            code = _solve_one(p, paths, out, req, urscript, plot, quiet, console, step, summary)
            worst = max(worst, code)
    if len(paths) > 1:
        render.batch_summary(console, summary)
    raise typer.Exit(worst)


def _solve_one(p: Path, paths: list[Path], out: Path | None, req, urscript: bool, plot: bool,
               quiet: bool, console, step, summary: list) -> int:
    """Solve one input of `urik solve` and render it; returns its exit code. With several
    inputs a bad one is reported and the batch goes on."""
    from . import render
    from .pipeline import default_out_dir, solve_path, write_run

    target = (out / p.stem if len(paths) > 1 else out) if out else default_out_dir(p)
    try:
        run = solve_path(p, req, stage=lambda s: step(f"{p.name} {s}"))
        write_run(run, target)
        step(f"{p.name} written")
        if urscript:
            _urscript_for(target / "joints.csv", target / "program.script", run, console)
            step(f"{p.name} program")
        if plot:
            from .plots import PlotData, plot_outputs

            plot_outputs(target, data=PlotData.from_run(run))
            step(f"{p.name} figures")
        if not quiet:
            render.solve_summary(console, run, target)
        render.verdict(console, run, target)
        summary.append((str(p), run.exit_code, run.report["steps"], target,
                        run.analysis.violations))
        return run.exit_code
    except UrikError as e:
        if len(paths) == 1:
            raise
        _error_line(e)
        summary.append((str(p), e.exit_code, 0, target, [e.render()]))
        return e.exit_code


def _urscript_for(joints: Path, out: Path, run, console) -> list[Path]:
    from .jointfile import read_joint_file
    from .urscript import ExportOptions, export_program, write_program

    jf = read_joint_file(joints)
    res = export_program(jf, ExportOptions(robot=run.robot, fc=run.tol.fc))
    for w in res.warnings:
        console.print(f"[yellow]warning:[/] {w}")
    return write_program(res, out)


# ---------------------------------------------------------------- export-urscript
@app.command("export-urscript")
def export_urscript(
    joints: Annotated[Path, typer.Argument(help="joints.csv written by urik solve.")],
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Program file (default: program.script beside joints.csv).")] = None,
    fc: Annotated[float | None, typer.Option("--fc", help="Control rate [Hz] (default: the report's, else 500).")] = None,
    lookahead: Annotated[float, typer.Option(help="servoj lookahead_time [s], 0.03-0.2.")] = 0.2,
    gain: Annotated[float, typer.Option(help="servoj gain, 100-2000.")] = 2000.0,
    robot: RobotOpt = None,
    robot_file: RobotFileOpt = None,
    layout: Annotated[str, typer.Option(help="embedded (self-contained program) or rtde (program_stream.py: ur_rtde by default, "
                     "or --via raw feeding a resident loop).")] = "embedded",
    decimate: Annotated[int, typer.Option(help="Keep every N-th sample.")] = 1,
    approach_speed: Annotated[float, typer.Option(help="movej speed to the first configuration [rad/s].")] = 0.5,
    approach_accel: Annotated[float, typer.Option(help="movej acceleration [rad/s^2].")] = 0.5,
) -> None:
    """Write a URScript servoj program from joints.csv, refusing anything unsafe."""
    from .jointfile import read_joint_file
    from .urscript import ExportOptions, export_program, write_program

    r = _robot(robot, robot_file) if (robot or robot_file) else None
    jf = read_joint_file(joints)
    opts = ExportOptions(robot=r, fc=fc, lookahead=lookahead, gain=gain,
                         approach_speed=approach_speed, approach_accel=approach_accel,
                         layout=layout, decimate=decimate)
    res = export_program(jf, opts)
    console = _console()
    for w in res.warnings:
        console.print(f"[yellow]warning:[/] {w}")
    target = output or joints.parent / "program.script"
    for p in write_program(res, target):
        console.print(f"wrote {p}")


# ---------------------------------------------------------------- plot / compare / stream
@app.command()
def plot(out_dir: Annotated[Path, typer.Argument(help="A folder written by urik solve.")]) -> None:
    """PNG figures of a solved trajectory (joints, factors, speeds, TCP path)."""
    from .plots import plot_outputs

    console = _console()
    for info in plot_outputs(out_dir).values():
        console.print(f"wrote {info.path}")


@app.command()
def compare(
    path: Annotated[Path, typer.Argument(help="Pose path file (.csv, .yaml).")],
    out: Annotated[Path | None, typer.Option("--out", "-o")] = None,
    robot: RobotOpt = None,
    robot_file: RobotFileOpt = None,
    fc: Annotated[float | None, typer.Option("--fc")] = None,
    start_indices: Annotated[str | None, typer.Option("--start-indices")] = None,
    tool: ToolOpt = None,
    units: Annotated[str, typer.Option()] = "m",
    angles: Annotated[str, typer.Option()] = "rad",
    plot: Annotated[bool, typer.Option("--plot")] = False,
    as_json: JsonOpt = False,
) -> None:
    """Solve one path with every strategy under the same tolerances and compare them."""
    from . import compare as cmp
    from . import render
    from .pipeline import SolveRequest, default_out_dir

    req = SolveRequest(robot=robot, robot_file=robot_file, fc=fc,
                       start_indices=_indices(start_indices),
                       tool=_tool(tool), units=units,
                       angles=angles)
    target = out or default_out_dir(path)
    result = cmp.compare_path(path, req, target, plot=plot)
    render.compare_table(_console(), result, as_json)


@app.command()
def stream(
    robot: RobotOpt = None,
    robot_file: RobotFileOpt = None,
    fc: Annotated[float, typer.Option("--fc")] = 500.0,
    start_indices: Annotated[str | None, typer.Option("--start-indices")] = None,
    start_q: Annotated[str | None, typer.Option("--start-q")] = None,
    tool: ToolOpt = None,
    units: Annotated[str, typer.Option()] = "m",
    angles: Annotated[str, typer.Option()] = "rad",
    select: Annotated[str, typer.Option(help="predicted or previous (see urik solve).")] = "predicted",
    history: Annotated[int, typer.Option(help="M past samples for the 4-bar q6 extrapolation.")] = 2,
    qdot_max: Annotated[str | None, typer.Option("--qdot-max", help="Max joint speed [rad/s], one or six values.")] = None,
    eps: Annotated[str | None, typer.Option("--eps", help="Override e1,e2,e3.")] = None,
    eps_wrist: Annotated[float | None, typer.Option("--eps-wrist", help="eps' (default 1e-9).")] = None,
) -> None:
    """Online Algorithm 1: poses on stdin (CSV, header first) -> joint rows on stdout."""
    from .stream import run_stream

    run_stream(sys.stdin, sys.stdout, robot=_robot(robot, robot_file), fc=fc,
               start_indices=_indices(start_indices),
               start_q=_floats(start_q, "--start-q", 6), tool=_tool(tool),
               units=units, angles=angles, select=select, history=history,
               qdot_max=_floats(qdot_max, "--qdot-max", (1, 6), "3.1416"),
               eps=_floats(eps, "--eps", 3, "6.283e-3,6.283e-3,2.23e-2"), eps_wrist=eps_wrist)


# ---------------------------------------------------------------- entry point
def _error_line(e: UrikError) -> None:
    from rich.markup import escape

    _console(stderr=True).print(f"[bold red]error:[/] {escape(e.render())}")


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


def main(argv: list[str] | None = None) -> None:
    """Console entry point: user errors -> one line on stderr and exit code 2 (or 1)."""
    debug = "--debug" in (argv if argv is not None else sys.argv[1:])
    argv = _bare_retime(list(argv if argv is not None else sys.argv[1:]))
    try:
        rc = app(args=argv, standalone_mode=False)
    except UrikError as e:
        if debug:
            raise
        _error_line(e)
        sys.exit(e.exit_code)
    except typer.Exit as e:
        sys.exit(e.exit_code)
    except KeyboardInterrupt:
        sys.exit(130)
    except Exception as e:  # usage errors of the option parser
        ClickException, Abort = _parser_exceptions()
        if isinstance(e, ClickException):
            e.show()
            sys.exit(EXIT_BAD_INPUT)
        if isinstance(e, Abort):
            sys.exit(130)
        raise
    sys.exit(rc if isinstance(rc, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()


__all__ = ["app", "main"]
