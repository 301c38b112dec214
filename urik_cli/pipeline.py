"""`urik solve` as a library call: read a path, pick robot, tolerances and start posture,
solve, analyse, and write ``joints.csv`` + ``report.json`` (atomically)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError, OptionError
from .kinematics import tool_matrix
from .outputs import ensure_dir, write_files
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

__all__ = ["SolveRequest", "SolveRun", "resolve_robot", "solve_path", "write_run",
           "default_out_dir"]


@dataclass(frozen=True)
class SolveRequest:
    """Everything `urik solve` takes besides the path file. ``None`` means: from the file, else
    the default."""

    strategy: str = "switch"
    select: str = "predicted"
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
    units: str = "m"
    angles: str = "rad"
    history: int = 2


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
    return get_robot("ur5e"), "default (ur5e): no robot given"


def _load(path: Path, req: SolveRequest):
    from . import paths

    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return paths.read_yaml_path(path, fc=req.fc)
    return paths.load_path(path, units=req.units, angles=req.angles,
                           fc=req.fc if req.fc is not None else 500.0)


def solve_path(path: str | Path, req: SolveRequest,
               stage: Callable[[str], None] | None = None) -> SolveRun:
    """Read ``path`` (CSV or YAML), solve it as ``req`` says, and analyse the result.
    ``stage(label)`` is called as each stage ends (for progress display)."""
    path = Path(path)
    stage = stage or (lambda label: None)
    pp = _load(path, req)
    stage("read")
    notes = list(pp.notes)
    robot, how = resolve_robot(req.robot, req.robot_file, pp.robot)
    notes.append(f"robot {robot.name} {how}")
    fc = req.fc if req.fc is not None else (pp.fc if pp.fc is not None else 500.0)
    tol = epsilon(robot, fc, req.qdot_max, req.eps, req.eps_wrist, req.qddot_max)
    if req.tool is not None:
        tool = tool_matrix(np.asarray(req.tool, dtype=float))
    else:
        tool = pp.tool
    start_indices, start_q, start_src = req.start_indices, req.start_q, ""
    if start_indices is None and start_q is None:
        start_indices, start_q, key = pp.start_posture()
        start_src = f"{path.name}: {key}" if key else ""
    if start_q is not None and len(start_q) != 6:
        raise OptionError(f"--start-q needs 6 joint values, got {len(start_q)}",
                          fix="e.g. --start-q 0,-1.57,1.57,-1.57,-1.57,0")
    opts = SolveOptions(tol=tol, strategy=req.strategy, select=req.select, history=req.history,
                        start_indices=start_indices, start_q=start_q, start_source=start_src)
    T, t = pp.T, pp.t
    if T.shape[0] == 0:
        raise InputError("the path has no poses", where=str(path))
    traj = solve(robot, T, opts, tool)
    stage("solved")
    _check_all_unreachable(path, traj, req)
    an = analyse(robot, T, t, traj, tol, tool)
    stage("analysed")
    report = build_report(robot, traj, an, tol, source=str(path), t=t, tool=tool,
                          notes=tuple(notes), joints=joints_csv_digest(t, traj, an.row_events))
    return SolveRun(path, robot, tol, T, t, tool, traj, an, report, tuple(notes))


def _check_all_unreachable(path: Path, traj: Trajectory, req: SolveRequest) -> None:
    if traj.reason.size and np.all(traj.reason != 0):
        raise InputError("no pose of the path is within the robot's reach", where=str(path),
                         fix="check the robot model (--robot), the tool offset (--tool) and the "
                             "position units (--units mm for millimetres)")


def default_out_dir(path: Path) -> Path:
    return Path("urik-out") / path.stem


def write_run(run: SolveRun, out_dir: Path, extra: dict[Path, str | bytes] | None = None
              ) -> list[Path]:
    """Write ``joints.csv`` and ``report.json`` (and ``extra`` files) into ``out_dir`` as one
    atomic set."""
    ensure_dir(out_dir)
    files: dict[Path, Any] = {
        out_dir / "joints.csv": joints_csv_chunks(run.t, run.traj, run.analysis.row_events),
        out_dir / "report.json": report_json_text(run.report),
    }
    if extra:
        files.update(extra)
    return write_files(files)
