"""The requested TCP path (`PosePath`) every reader returns, the limits shared by the
CSV and YAML readers, and `pose_rows` (poses to UR pose rows, for writing CSVs)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import OptionError, PathFileError, opt
from ..rotations import matrix_to_rotvec, orthonormality_error

F = NDArray[np.float64]

#: Largest rotation-vector norm accepted [rad] (~160 turns): beyond it a value is not an angle.
MAX_ROTVEC = 1000.0
#: Largest |coordinate| of a position accepted [m]: beyond it a value is not a pose a 1-2 m arm
#: can be asked for (and squares of it overflow).
MAX_POSITION = 1000.0
#: Every pose farther than this from the base [m] looks like millimetres (no UR reaches 1.8 m).
FAR_LIMIT = 5.0
#: A rotation matrix with max|R^T R - I| above this is refused ...
ORTHO_REFUSE = 1e-3
#: ... and above this (but within ORTHO_REFUSE) re-orthonormalised by SVD, with a note.
ORTHO_FIX = 1e-9
_QUAT_ZERO = 1e-3  # |q| below this: no rotation defined
_QUAT_SILENT = 1e-6  # | |q| - 1 | within this: normalised without a note


def quat_norm_rule(q: F) -> tuple[F, NDArray[np.bool_], NDArray[np.bool_]]:
    """The quaternion rule of both readers, for quaternions (..., 4) [x, y, z, w]: their norms,
    where they define no rotation (norm below `_QUAT_ZERO`, or not finite: refused) and where
    they are normalised with a note (| |q| - 1 | above `_QUAT_SILENT`)."""
    with np.errstate(over="ignore"):
        norm = np.linalg.norm(q, axis=-1)
    return norm, ~((norm >= _QUAT_ZERO) & np.isfinite(norm)), np.abs(norm - 1.0) > _QUAT_SILENT


def matrix_rule(R: F) -> tuple[F, NDArray[np.bool_], NDArray[np.bool_]]:
    """The rotation-matrix rule of both readers, for matrices (..., 3, 3): max |R^T R - I| (inf
    for a reflection), where it is refused (above `ORTHO_REFUSE`) and where the matrix is
    re-orthonormalised with a note (above `ORTHO_FIX`)."""
    err = orthonormality_error(R)
    return err, err > ORTHO_REFUSE, err > ORTHO_FIX


@dataclass(frozen=True)
class PosePath:
    """A requested TCP path.

    T: (N, 4, 4) TCP poses in the base frame [m]; t: (N,) [s], strictly increasing;
    source: the file as given; robot / tool (4, 4 flange->TCP) / fc [Hz] / start: what the file
    said (YAML), else None; start is ``{"indices": [i, j, k]}`` or ``{"q": [6 floats, rad]}``;
    t_given: the file had times (CSV ``t`` column; always True for YAML);
    recorded_q: the joints an RTDE recording holds for its first pose (``actual_q_0..5``) [rad],
    else None (`check_recorded_pose` compares them with the recorded TCP pose);
    notes: things the user should know (re-orthonormalised rows, rounded durations, ...);
    warnings: what the user must see even with --quiet (ignored columns).
    """

    T: F
    t: F
    source: str
    robot: str | None = None
    tool: F | None = None
    fc: float | None = None
    start: dict | None = None
    t_given: bool = False
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    recorded_q: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        T, t = np.asarray(self.T), np.asarray(self.t)
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise ValueError(f"PosePath.T must be (N, 4, 4), got {T.shape}")
        if t.shape != (T.shape[0],):
            raise ValueError(f"PosePath.t must be ({T.shape[0]},), got {t.shape}")
        if self.tool is not None and np.asarray(self.tool).shape != (4, 4):
            raise ValueError("PosePath.tool must be (4, 4)")

    def __len__(self) -> int:
        return int(self.T.shape[0])

    @property
    def positions(self) -> F:
        """(N, 3) TCP positions [m]."""
        return self.T[:, :3, 3]

    def start_posture(self) -> tuple[tuple[int, ...] | None, tuple[float, ...] | None, str]:
        """The start the file gives: ``(indices, None, "start.indices")`` or
        ``(None, q, "start.q")`` (indices win), else ``(None, None, "")``."""
        return start_posture_of(self.start)


def start_posture_of(start: dict | None
                     ) -> tuple[tuple[int, ...] | None, tuple[float, ...] | None, str]:
    """`PosePath.start_posture` of a ``start`` mapping (a YAML ``start`` key, a ``# urik
    start:`` line): ``(indices, None, "start.indices")``, ``(None, q, "start.q")`` (indices
    win) or ``(None, None, "")``."""
    st = start or {}
    if "indices" in st:
        return tuple(int(v) for v in st["indices"]), None, "start.indices"
    if "q" in st:
        return None, tuple(float(v) for v in st["q"]), "start.q"
    return None, None, ""


def _refuse_mm(nearest: float, where: str, fix_flag: str) -> None:
    """Refuse a path whose nearest pose is ``nearest`` [m] from the base when no UR reaches it."""
    if nearest > FAR_LIMIT:
        raise PathFileError(
            f"every pose is farther than {FAR_LIMIT:g} m from the base (nearest {nearest:.4g} "
            "m); no UR arm reaches past 1.8 m: these look like millimetres",
            where=where, fix=f"use {fix_flag} if the positions are in millimetres, or "
                             f"{opt('base')} (the robot's pose in the file's frame) if they are "
                             "in a world or cell frame")


#: Recorded TCP pose vs FK of the recorded joints [m, rad]: beyond REFUSE the tool offset or
#: the robot model is not the controller's (refused); beyond WARN, more than a factory
#: calibration usually explains (nominal FK is off by ~2-4 mm, ~0.01 rad: UR-FACTS) (warning).
RECORDED_REFUSE = (0.025, 0.05)
RECORDED_WARN = (0.006, 0.02)


def check_recorded_pose(pp: PosePath, robot, tool: F | None, base: F | None = None
                        ) -> tuple[str, bool]:
    """Compare an RTDE recording's first TCP pose with the robot's FK of its first recorded
    joints with ``tool`` (``base``: (4, 4) the robot base in the file's frame). Refuses a gap
    beyond `RECORDED_REFUSE` (the controller's TCP offset or the model differs from the given:
    every joint solved would be off). Returns (message, is_warning): a warning beyond
    `RECORDED_WARN`, else a note; ("", False) without recorded joints."""
    if pp.recorded_q is None:
        return "", False
    from ..kinematics import fk

    Tq = fk(robot, np.asarray(pp.recorded_q, dtype=float), tool)
    Tr = pp.T[0] if base is None else np.linalg.inv(base) @ pp.T[0]
    dp = float(np.linalg.norm(Tq[:3, 3] - Tr[:3, 3]))
    c = (np.trace(Tq[:3, :3].T @ Tr[:3, :3]) - 1.0) / 2.0
    da = float(np.arccos(np.clip(c, -1.0, 1.0)))
    gap = f"{dp * 1000:.1f} mm / {np.degrees(da):.2f} deg"
    if dp > RECORDED_REFUSE[0] or da > RECORDED_REFUSE[1]:
        raise PathFileError(
            f"the first recorded TCP pose is {gap} from where {robot.name}'s FK puts the "
            "recorded joints with the given tool: the controller's TCP offset or the robot model "
            "differs", where=pp.source,
            fix=f"give the controller's active TCP as {opt('tool')} (Installation > TCP) and "
                f"the recording's model as {opt('robot')}" + (
                    "" if base is None else f"; drop {opt('base')}: RTDE records poses in the "
                    "base frame"))
    if dp > RECORDED_WARN[0] or da > RECORDED_WARN[1]:
        return (f"{pp.source}: the recorded joints reproduce the first recorded TCP pose only to "
                f"{gap}: more than a factory calibration explains; check the tool offset "
                "against the controller's TCP, or give the arm's calibration"), True
    return (f"{pp.source}: the recorded joints reproduce the first recorded TCP pose to {gap} "
            "(tool and model match)"), False


def reach_bound(robot, tool: F | None = None) -> float:
    """An upper bound [m] of the TCP's distance from the base origin: the chain's offsets
    d1, a2, a3, d4, d5, d6 and the tool's added up (triangle inequality)."""
    links = abs(robot.d1) + abs(robot.a2) + abs(robot.a3) + abs(robot.d4) + abs(robot.d5) + \
        abs(robot.d6)
    return links + (0.0 if tool is None else float(np.linalg.norm(np.asarray(tool)[:3, 3])))


#: A --base position whose every coordinate is below this [m] while --units is mm (< 10 mm from
#: the path's origin) is warned about when the path also lies within reach of it read as metres.
BASE_TINY = 0.01


def check_base_units(T: F, base: tuple[float, ...] | None, units: str, reach: float) -> str:
    """With ``units`` mm, ``base`` (the robot base in the path's frame, read in mm and given here
    in metres) given in metres? ``T`` (N, 4, 4): the path in its frame [m]. Refused when the path
    is out of reach of the base (a pose farther than ``reach`` [m]: the run cannot succeed) but
    within reach of it read as metres; that only turns a failing run into one refused with the
    fix. Returns a warning when the base is within `BASE_TINY` of the origin and the path is
    within reach either way (both readings are possible), else ""."""
    if base is None or units != "mm" or T.shape[0] == 0:
        return ""
    p = T[:, :3, 3]
    b = np.asarray(base[:3], dtype=float)
    far = float(np.max(np.linalg.norm(p - b, axis=1)))
    far_m = float(np.max(np.linalg.norm(p - 1000.0 * b, axis=1)))
    if far_m > reach or not b.any():
        return ""
    if far > reach:
        _refuse_base_metres(b, f"a pose is {far:.3g} m from it, farther than the arm reaches "
                               f"({reach:.3g} m at most)")
    if float(np.max(np.abs(b))) < BASE_TINY:
        shown = ", ".join(f"{v:g}" for v in b * 1000.0)
        return (f"--base puts the robot {shown} mm from the path's origin (read in --units "
                "mm): did you give metres?")
    return ""


def _refuse_base_metres(b: F, why: str) -> None:
    shown = ", ".join(f"{v:g}" for v in b * 1000.0)
    raise OptionError(f"the path is out of reach of the base as {opt('base')} gives it "
                      f"({shown} mm: {why}), and within reach were it metres",
                      where=opt("base"),
                      fix=f"{opt('base')} is read in {opt('units')} (mm): did you give metres? "
                          f"give it in millimetres ({', '.join(f'{v:g}' for v in b * 1e6)}, "
                          "then the rotation)")


def check_pose_option(vals: tuple[float, ...] | None, field: str) -> None:
    """Refuse a pose option (``base``, ``tool``: x,y,z[,rx,ry,rz] in m, rad) whose rotation
    vector is longer than 2 pi: no rotation needs that, these are degrees read as radians."""
    if vals is None or len(vals) != 6:
        return
    n = float(np.linalg.norm(np.asarray(vals[3:], dtype=float)))
    if n > 2.0 * np.pi:
        raise OptionError(f"rotation vector of norm {n:.4g} rad is longer than 2 pi: it looks "
                          "like degrees", where=opt(field),
                          fix=f"give rx,ry,rz in radians, or add {opt('angles')} deg")


def pose_rows(T: F) -> F:
    """UR pose rows [x, y, z, rx, ry, rz] (N, 6) of poses (N, 4, 4) (for writing CSVs)."""
    return np.concatenate([T[:, :3, 3], matrix_to_rotvec(T[:, :3, :3])], axis=1)
