"""`urik solve` as a library call: read a path, pick robot, tolerances and start posture,
solve, analyse, and write ``joints.csv`` + ``report.json`` (one output set, `outputs.OutputSet`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import defaults
from .errors import InputError, OptionError, opt
from .kinematics import tool_matrix
from .outputs import OutputSet
from .paths import (
    BASE_TINY,
    PosePath,
    check_base_units,
    check_pose_option,
    check_recorded_pose,
    load_path,
    reach_bound,
)
from .paths.directives import merge_tool
from .report import (
    Analysis,
    analyse,
    build_report,
    joints_csv_chunks,
    joints_csv_digest,
    report_json_text,
)
from .robots import Robot, get_robot, load_robot_file
from .solver import SolveOptions, Trajectory, solve
from .tolerances import Tolerances, epsilon

__all__ = ["check_start", "SolveRequest", "SolveRun", "resolve_robot", "solve_path", "write_run",
           "default_out_dir", "stage_run"]


@dataclass(frozen=True)
class SolveRequest:
    """Everything `urik solve` takes besides the path file. ``None`` means: from the file, else
    the default. ``tool`` and ``start_q`` are in metres and radians; ``units``/``angles`` are
    the CSV columns' units (a YAML file states its own); ``base``: the robot base's pose
    ``x,y,z,rx,ry,rz`` [m, rad] in the path's frame (None: the path is in the base frame);
    ``strict``: refuse unknown CSV columns instead of ignoring them."""

    strategy: str = defaults.STRATEGY
    select: str = defaults.SELECT
    robot: str | None = None
    robot_file: Path | None = None
    fc: float | None = None
    qdot_max: tuple[float, ...] | None = None
    qddot_max: tuple[float, ...] | None = None
    eps: tuple[float, float, float] | None = None
    eps_wrist: float | None = None
    start_indices: tuple[int, int, int] | None = None
    start_q: tuple[float, ...] | None = None
    tool: tuple[float, ...] | None = None
    units: str = defaults.UNITS
    angles: str = defaults.ANGLES
    history: int = defaults.HISTORY
    calibration: Path | None = None
    #: None: the requested timing; "requested" / "optimal": `urik_cli.retime` (--retime)
    retime: str | None = None
    #: --max-deviation [m] (`urik_cli.deviation`); None: never deviate
    max_deviation: float | None = None
    max_rotation_deviation: float | None = None
    strict: bool = False
    base: tuple[float, ...] | None = None


@dataclass(frozen=True)
class SolveRun:
    """A solved path with its analysis and report."""

    source: Path
    robot: Robot
    tol: Tolerances
    T: np.ndarray
    t: np.ndarray
    tool: np.ndarray | None
    traj: Trajectory
    analysis: Analysis
    report: dict[str, Any]
    notes: tuple[str, ...] = field(default=())
    #: path position per output row (input-row units), with --retime only
    s: np.ndarray | None = None
    warnings: tuple[str, ...] = field(default=())  # about the input: shown even with --quiet
    #: the arm's calibration (`urik_cli.calibration.Calibration`), with --calibration only
    calibration: Any = None

    @property
    def inputs(self) -> tuple[Path, ...]:
        """The files this run read (an output must not overwrite them)."""
        src = self.robot.source
        return (self.source,) + ((Path(src),) if src and Path(src).is_file() else ())

    @property
    def exit_code(self) -> int:
        return 0 if self.analysis.ok else 1


def resolve_robot(name: str | None, robot_file: Path | None, from_file: str | None = None
                  ) -> tuple[Robot, str]:
    if robot_file is not None:
        return load_robot_file(robot_file), f"from {robot_file}"
    if name is not None:
        return get_robot(name), "from --robot"
    if from_file is not None:
        return get_robot(from_file), "from the path file"
    return get_robot(defaults.ROBOT), f"default ({defaults.ROBOT}): no robot given"


def read_pose_path(path: str | Path, req: SolveRequest) -> PosePath:
    """``path`` read as ``req``'s units, angles, fc and strict say (`paths.load_path`)."""
    check_pose_option(req.base, "base")
    check_pose_option(req.tool, "tool")
    origin = None if req.base is None else tuple(float(v) for v in req.base[:3])
    return load_path(path, units=req.units, angles=req.angles, fc=req.fc, strict=req.strict,
                     origin=origin)


def solve_path(path: str | Path, req: SolveRequest,
               stage: Callable[[str], None] | None = None, *,
               pose_path: PosePath | None = None) -> SolveRun:
    """Read ``path`` (CSV or YAML), solve it as ``req`` says, and analyse the result.
    ``stage(label)`` is called as each stage ends (for progress display). ``pose_path``: the
    path as `read_pose_path` read it for ``req``, to solve it again without reading the file
    again (`urik compare`)."""
    path = Path(path)
    stage = stage or (lambda label: None)
    pp = read_pose_path(path, req) if pose_path is None else pose_path
    stage("read")
    notes = list(pp.notes) + list(pp.warnings)
    robot, how = resolve_robot(req.robot, req.robot_file, pp.robot)
    notes.append(f"robot {robot.name} {how}")
    if req.fc is not None:
        fc = req.fc
    elif pp.fc is not None:
        fc = pp.fc
    else:
        fc = robot.fc
        era = "CB3" if fc == defaults.FC_CB3 else "e-Series and later"
        notes.append(f"f_c = {fc:g} Hz: the {robot.name} controller's servo rate "
                     f"({era}; --fc to change)")
        if not pp.t_given and fc != defaults.FC:  # the reader spaced the samples at FC
            pp = replace(pp, t=np.arange(len(pp), dtype=float) / fc)
    tol = epsilon(robot, fc, req.qdot_max, req.eps, req.eps_wrist, req.qddot_max)
    tool = merge_tool(None if req.tool is None else tool_matrix(np.asarray(req.tool, dtype=float)),
                      pp.tool, str(path))
    start_indices, start_q, start_src = req.start_indices, req.start_q, ""
    if start_indices is None and start_q is None:
        start_indices, start_q, key = pp.start_posture()
        start_src = f"{path.name}: {key}" if key else ""
    if req.start_indices is not None or req.start_q is not None:
        check_start(robot, req.start_indices, req.start_q)
    opts = SolveOptions(tol=tol, strategy=req.strategy, select=req.select, history=req.history,
                        start_indices=start_indices, start_q=start_q, start_source=start_src)
    T, t = pp.T, pp.t
    base_warning = check_base_units(T, req.base, req.units, reach_bound(robot, tool))
    if base_warning:
        pp = replace(pp, warnings=(*pp.warnings, base_warning))
        notes.append(base_warning)
    B = None if req.base is None else tool_matrix(np.asarray(req.base, dtype=float))
    if req.calibration is None:  # (a calibrated arm's controller FK is not the nominal one)
        note, warn = check_recorded_pose(pp, robot, tool, B)
        if warn:
            pp = replace(pp, warnings=(*pp.warnings, note))
        if note:
            notes.append(note)
    if B is not None:
        T = np.linalg.inv(B) @ T
        notes.append("poses given in the path's frame, robot base at "
                     f"p[{', '.join(f'{v:g}' for v in req.base)}] in it (--base)")
    if T.shape[0] == 0:
        raise InputError("the path has no poses", where=str(path))
    cal = None
    if req.calibration is not None:
        from .calibration import read_calibration

        cal = read_calibration(req.calibration, robot)
    _check_rotation_bound(req)
    if req.retime is None and req.max_deviation is None and cal is None:
        traj = solve(robot, T, opts, tool)
        stage("solved")
        _check_all_unreachable(path, traj, req)
        an = analyse(robot, T, t, traj, tol, tool)
        stage("analysed")
        report = build_report(robot, traj, an, tol, source=str(path), t=t, tool=tool,
                              notes=tuple(notes),
                              joints=joints_csv_digest(t, traj, an.row_events))
        return SolveRun(path, robot, tol, T, t, tool, traj, an, report, tuple(notes),
                        warnings=tuple(pp.warnings))
    return _solve_adapted(path, req, robot, tol, opts, T, t, tool, notes, stage, cal,
                          tuple(pp.warnings))


def _check_rotation_bound(req: SolveRequest) -> None:
    """max_rotation_deviation: an angle >= 0 bounding the orientation the calibrated wrist
    windows may turn the TCP by; it bounds them only, so it needs them (calibration and
    max_deviation)."""
    R = req.max_rotation_deviation
    if R is None:
        return
    if not (math.isfinite(R) and R >= 0):
        raise OptionError(f"{opt('max_rotation_deviation')} must be an angle >= 0, got {R:g}",
                          fix=f"e.g. {opt('max_rotation_deviation')} 0.005 (rad) or 0.3 with "
                              f"{opt('angles')} deg")
    if req.calibration is None or req.max_deviation is None:
        raise OptionError(
            f"{opt('max_rotation_deviation')} bounds the calibrated wrist windows only",
            fix=f"give it with {opt('calibration')} and {opt('max_deviation')} (a nominal "
                "deviation keeps the orientation exact)")


def _solve_adapted(path: Path, req: SolveRequest, robot: Robot, tol: Tolerances,
                   opts: SolveOptions, T: np.ndarray, t: np.ndarray, tool, notes: list[str],
                   stage: Callable[[str], None], cal=None,
                   warnings: tuple[str, ...] = ()) -> SolveRun:
    """`solve_path` with --max-deviation (`urik_cli.deviation`), --retime (`urik_cli.retime`)
    and/or --calibration (`urik_cli.calibrated_path`: every row refined on the real arm):
    report gains ``deviation`` / ``retime`` / ``calibration``, joints.csv a column ``s``."""
    from .deviation import deviate
    from .retime import retime

    dev = None
    s_out = None
    # the bounds in metres and radians (the request's --units / --angles)
    D = None if req.max_deviation is None else \
        req.max_deviation * (1e-3 if req.units == "mm" else 1.0)
    R = None if req.max_rotation_deviation is None else \
        req.max_rotation_deviation * (math.pi / 180.0 if req.angles == "deg" else 1.0)
    if D is not None:
        dev = deviate(robot, T, tool, D)
        T = dev.T

    def solve_at(Tx: np.ndarray, sx: np.ndarray) -> Trajectory:
        if dev is None:
            return solve(robot, Tx, opts, tool)
        return dev.solve(robot, Tx, sx, opts, tool)

    info = None
    if req.retime is not None:
        qdd = np.asarray(tol.qddot_max if tol.qddot_max else robot.qddot_max, dtype=float)
        res = retime(robot, T, t, opts, tool, fc=tol.fc, qdot_max=np.asarray(tol.qdot_max),
                     qddot_max=qdd, mode=req.retime, solve_at=solve_at,
                     cuts=dev.cut_rows() if dev is not None else None,
                     kinks=(lambda X: dev.cusps(robot, X, tool)) if dev is not None else None)
        T, t, traj, s_out, info = res.T, res.t, res.traj, res.s, res.info
    else:
        traj = solve_at(T, np.arange(T.shape[0], dtype=float))
    stage("solved")
    _check_all_unreachable(path, traj, req)
    kin = cpath = None
    if cal is not None:
        from . import calibrated
        from .calibrated_path import refine_trajectory

        cpath = refine_trajectory(cal, T, traj, tol, tool, opts, max_deviation=D,
                                  max_rotation=R)
        traj = cpath.traj
        if cpath.T_reached is not None:  # the calibrated wrist windows: the poses reached
            T = cpath.T_reached
        kin = lambda qq, tt: calibrated.fk_components(cal, qq, tt)  # noqa: E731
    an = analyse(robot, T, t, traj, tol, tool, kin)
    stage("analysed")
    if cpath is not None and cpath.wrist is not None and cpath.wrist.ranges:
        an = _with_events(an, t, cpath.wrist.events())
    if dev is not None and dev.ranges:
        rows = None
        if s_out is not None:
            rows = np.searchsorted(s_out, np.arange(dev.T.shape[0]), side="right") - 1
        an = _with_events(an, t, dev.events(rows))
    if info is not None and not info["limits_ok"]:
        from dataclasses import replace

        an = replace(an, violations=[*an.violations, "the retimed path still exceeds a joint "
                                     "speed or acceleration limit (see retime.max_joint_speed / "
                                     "max_joint_accel)"])
    report = build_report(robot, traj, an, tol, source=str(path), t=t, tool=tool,
                          notes=tuple(notes), joints=_digest(_joints_chunks(t, traj, an, s_out)))
    if cpath is not None:
        report["calibration"] = cpath.report(cal)
        if cpath.not_refined.size:
            from .calibrated_path import not_refined_runs

            report["warnings"].append(
                f"calibrated arm: {cpath.not_refined.size} row(s) not refined to 1e-12 "
                f"(max residual {cpath.residual['position']:.2g} m); first at step "
                f"{int(cpath.not_refined[0])}")
            for a, b, kind in not_refined_runs(cpath, tol)[:3]:
                if kind == "elbow":  # (the wrist's and shoulder's: their windows' warnings)
                    report["warnings"].append(
                        f"calibrated arm: rows {a}..{b} are at the real arm's elbow set (not "
                        "the nominal one), where it has no solution on the path's branch: "
                        "--max-deviation covers its wrist and shoulder sets only; move that "
                        "stretch (or give the poses the real arm reaches there)")
        w = cpath.wrist
        for a, b, dp, dr, kind in w.refused if w is not None else ():
            over = [f"--max-deviation {w.max_deviation:g}"] if dp > w.max_deviation else []
            if w.max_rotation is not None and dr > w.max_rotation:
                over.append(f"--max-rotation-deviation {w.max_rotation:g}")
            report["warnings"].append(
                f"calibrated arm: rows {a}..{b} jump at its {kind} set (not the nominal one); "
                f"following them continuously costs the TCP {dp:.3g} m and {dr:.3g} rad there "
                f"(less distance costs more turn), over {' and '.join(over)}")
        if w is not None and w.ranges and w.max_rotation is None:
            report["warnings"].append(
                "calibrated arm: the wrist windows turn the TCP up to "
                f"{w.summary()['max_orientation']:.3g} rad off the requested orientation, not "
                "bounded (--max-rotation-deviation R bounds it)")
        for a, b, kind, *needs in w.left if w is not None else ():  # (the runs the output
            # still has: the continuation or a restart may have removed the others)
            cost = "; ".join(f"D = {dp:.2g} m turns it {dr:.2g} rad" for dp, dr in needs)
            report["warnings"].append(
                f"calibrated arm: rows {a}..{b} jump at its {kind} set (not the nominal one): "
                "--max-deviation D may let it follow the nearest poses it reaches "
                "continuously there (its TCP within D of them)"
                + (f": {cost} (a smaller D costs more turn)" if cost else ""))
    if dev is not None:
        report["counts"]["deviated"] = len(dev.ranges) + (
            len(cpath.wrist.ranges) if cpath is not None and cpath.wrist is not None else 0)
        report["deviation"] = dev.summary()
    if info is not None:
        report["retime"] = info
    return SolveRun(path, robot, tol, T, t, tool, traj, an, report, tuple(notes), s_out,
                    warnings, cal)


def _with_events(an: Analysis, t: np.ndarray, extra: list[dict[str, Any]]) -> Analysis:
    """The analysis with ``deviated`` events added (events and the rows' event cells)."""
    from dataclasses import replace

    row_events = list(an.row_events)
    events = list(an.events)
    for e in extra:
        e = {"step": e["step"], "t": float(t[e["step"]]), **{k: v for k, v in e.items()
                                                             if k != "step"}}
        events.append(e)
        for n in range(e["step"], e["end"] + 1):
            row_events[n] = "|".join(x for x in (row_events[n], "deviated") if x)
    events.sort(key=lambda e: e["step"])
    return replace(an, events=events, row_events=row_events)


def check_start(robot: Robot, start_indices: tuple[int, ...] | None,
                start_q: tuple[float, ...] | None) -> None:
    """Refuse a ``start_q`` that is not 6 angles within the robot's joint limits, or whose
    branch (i, j, k) (``kinematics.classify``) contradicts ``start_indices``."""
    if start_q is None:
        return
    if len(start_q) != 6:
        raise OptionError(f"{opt('start_q')} needs 6 joint values, got {len(start_q)}",
                          fix=f"e.g. {opt('start_q')} 0,-1.57,1.57,-1.57,-1.57,0")
    q = np.asarray(start_q, dtype=float)
    for h in range(6):
        if not (robot.lower[h] <= q[h] <= robot.upper[h]):
            raise OptionError(f"{opt('start_q')} q{h + 1} = {q[h]:g} rad is outside the joint "
                              f"limits of {robot.name} [{robot.lower[h]:g}, {robot.upper[h]:g}]",
                              fix="give the robot's measured joints in radians")
    if start_indices is None:
        return
    from .kinematics import classify

    cls = tuple(int(v) for v in classify(robot, q[None])[0])
    if any(c != 0 and c != int(s) for c, s in zip(cls, start_indices)):
        raise OptionError(f"{opt('start_q')} is on branch (i, j, k) = {cls}, but "
                          f"{opt('start_indices')} "
                          f"says {tuple(int(v) for v in start_indices)}",
                          fix=f"give one of them ({opt('start_q')} alone picks its own branch)")


def _check_all_unreachable(path: Path, traj: Trajectory, req: SolveRequest) -> None:
    if traj.reason.size and np.all(traj.reason != 0):
        tiny = (req.base is not None and req.units == "mm"
                and float(np.max(np.abs(req.base[:3]))) < BASE_TINY)
        raise InputError("no pose of the path is within the robot's reach", where=str(path),
                         fix=f"check the robot model ({opt('robot')}), the tool offset "
                             f"({opt('tool')}) and the position units ({opt('units')} mm for "
                             "millimetres)" + (f"; {opt('base')} is read in {opt('units')} "
                                               "(mm): did you give metres?" if tiny else ""))


def default_out_dir(path: Path) -> Path:
    return Path("urik-out") / path.stem


def stage_run(run: SolveRun, out: OutputSet) -> None:
    """Write ``joints.csv`` and ``report.json`` of ``run`` into the open set ``out``."""
    out.write("joints.csv", _joints_chunks(run.t, run.traj, run.analysis, run.s))
    out.write("report.json", report_json_text(run.report))


def write_run(run: SolveRun, out_dir: Path, extra: dict[Path, str | bytes] | None = None
              ) -> list[Path]:
    """Write ``joints.csv`` and ``report.json`` (and ``extra`` files, by name) into ``out_dir``
    as one output set: every other urik-owned file of the folder is removed (it belonged to an
    older run)."""
    with OutputSet(out_dir, inputs=run.inputs) as out:
        stage_run(run, out)
        for p, data in (extra or {}).items():
            out.write(Path(p).name, data)
        return out.commit()


def _joints_chunks(t: np.ndarray, traj: Trajectory, an: Analysis, s: np.ndarray | None):
    """joints.csv as written: with a column ``s`` when the path was retimed."""
    chunks = joints_csv_chunks(t, traj, an.row_events)
    return chunks if s is None else _with_s(chunks, s)


def _digest(chunks) -> dict[str, Any]:
    """`joints_csv_digest` of the chunks actually written (rows = lines after the header)."""
    import hashlib

    h = hashlib.sha256()
    rows = -1
    for chunk in chunks:
        h.update(chunk.encode("ascii"))
        rows += chunk.count("\n")
    return {"rows": rows, "sha256": h.hexdigest()}


def _with_s(chunks, s: np.ndarray):
    """joints.csv text chunks with a column ``s`` after ``t`` (--retime): the path position of
    each row in input-row units."""
    import orjson

    it = iter(chunks)
    head = next(it)
    yield head.replace("step,t,", "step,t,s,", 1)
    n = 0
    for chunk in it:
        lines = chunk.split("\n")[:-1]
        sv = orjson.dumps(s[n:n + len(lines)], option=orjson.OPT_SERIALIZE_NUMPY
                          ).decode()[1:-1].split(",")
        out = []
        for line, x in zip(lines, sv):
            a = line.index(",", line.index(",") + 1)
            out.append(f"{line[:a]},{x}{line[a:]}\n")
        n += len(lines)
        yield "".join(out)
