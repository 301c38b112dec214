"""ROS message fields as CSV columns: geometry_msgs Pose, PoseStamped and TransformStamped as
``rostopic echo -p``, ros2 bag / rosbags flattening and PlotJuggler write them.

Recognised headers (case-insensitive; the topic or message prefix before ``position`` /
``orientation`` / ``translation`` / ``rotation`` may be anything, the same for all seven):

* ``rostopic echo -p`` (ROS 1): ``%time,field.header.seq,field.header.stamp,
  field.header.frame_id,field.pose.position.x, ..., field.pose.orientation.w``; ``%time`` and
  ``field.header.stamp`` are integer nanoseconds.
* flattened with dots (rosbags, ros2 bag exports, bagpy): ``header.stamp.sec,
  header.stamp.nanosec`` (ROS 1: ``secs, nsecs``), ``header.frame_id``, ``pose.position.x`` ...
  ``pose.orientation.w``; or a plain Pose, ``position.x`` ... ``orientation.w``; or
  ``transform.translation.x`` ... ``transform.rotation.w`` (TransformStamped).
* PlotJuggler: ``__time`` [s] then ``/topic/pose/position/x`` ...; a ``/topic/header/stamp``
  column is seconds there.

The quaternion is ROS's (x, y, z, w). t comes from the message stamp (``sec`` + ``nanosec``, or
integer nanoseconds, or seconds), else from the receipt time (``%time``, ``__time``, ``time``),
relative to the first row and exact: the integers or decimals are subtracted before rounding to
a float, so an epoch stamp loses nothing. ``header.frame_id`` says the frame: ``base_link``
(ROS) is Rz(pi) from the controller's Base (UR-FACTS, `urik_cli.calibration`), so its poses are
converted (x, y and the first two rotation rows change sign); ``base`` / ``base_link_inertia``
are the controller's Base."""

from __future__ import annotations

import re
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation

import numpy as np

from ..errors import PathFileError, opt
from .posepath import F

_TOKENS = re.compile(r"[./]")
#: (last two tokens) -> urik column
_POSE_FIELDS = {
    **{("position", c): c for c in "xyz"},
    **{("orientation", c): f"q{c}" for c in "xyzw"},
    **{("translation", c): c for c in "xyz"},
    **{("rotation", c): f"q{c}" for c in "xyzw"},
}
_CANON = ("x", "y", "z", "qx", "qy", "qz", "qw")
#: Receipt-time columns [unit]: used when the messages carry no (or a constant) stamp.
_RECEIPT = {"%time": "ns", "__time": "s", "time": "s"}
#: frame_id values that are the controller's Base frame (ur_robot_driver's ``base``).
BASE_FRAMES = ("base", "base_link_inertia")
#: ROS's base_link: Rz(pi) from the controller's Base.
BASE_LINK = "base_link"


@dataclass(frozen=True)
class RosColumns:
    """What a ROS-style header holds: ``alias`` file column name -> urik column (x..z,
    qx..qw); ``stamp`` file columns of the message stamp and their ``stamp_kind`` (``ns``: one
    integer column, ``sec_nsec``: two, ``s``: decimal seconds); ``receipt`` the receipt-time
    column and its kind (fallback); ``frame`` the frame_id column; ``prefix`` the message
    prefix (for notes)."""

    alias: dict[str, str]
    stamp: tuple[int, ...] = ()
    stamp_kind: str = ""
    receipt: tuple[int, ...] = ()
    receipt_kind: str = ""
    frame: int | None = None
    prefix: str = ""

    @property
    def special(self) -> tuple[int, ...]:
        """The file columns read as text (stamps, frame), not by the numeric parser."""
        return (*self.stamp, *self.receipt, *(() if self.frame is None else (self.frame,)))


def ros_columns(names: list[str], where: str) -> RosColumns | None:
    """The ROS reading of a header (``names``: lower case, as in the file), or None when it
    holds no complete ROS pose (seven fields under one prefix)."""
    if not any("." in n or "/" in n for n in names):
        return None
    groups: dict[tuple[str, ...], dict[str, str]] = {}
    for n in names:
        tok = tuple(s for s in _TOKENS.split(n) if s)
        key = _POSE_FIELDS.get(tok[-2:]) if len(tok) >= 2 else None
        if key is not None:  # (prefix, message family) -> {urik column: file column}
            family = "pose" if tok[-2] in ("position", "orientation") else "transform"
            groups.setdefault((*tok[:-2], family), {})[key] = n
    full = {p[:-1]: g for p, g in groups.items() if len(g) == len(_CANON)}
    if not full:
        return None
    if len(full) > 1:
        shown = " and ".join(_spelled(p, names) for p in sorted(full))
        raise PathFileError(f"more than one ROS pose in the header: {shown}", where=where,
                            fix="keep the columns of one topic (one pose per row)")
    prefix, g = next(iter(full.items()))
    alias = {col: key for key, col in g.items()}
    slash = any("/" in col for col in g.values())
    # the message's header: beside the pose at any depth of its prefix (PoseStamped's
    # header.stamp, Odometry's header beside pose.pose, /topic/header beside /topic/pose)
    heads = {prefix[:k] + ("header",) for k in range(len(prefix) + 1)}
    stamp: tuple[int, ...] = ()
    kind = ""
    frame = None
    sec = nsec = None
    for c, n in enumerate(names):
        tok = tuple(s for s in _TOKENS.split(n) if s)
        if len(tok) >= 2 and tok[:-1] in heads and tok[-1] == "frame_id":
            frame = c
        elif len(tok) >= 2 and tok[:-1] in heads and tok[-1] == "stamp":
            stamp, kind = (c,), ("s" if slash else "ns")
        elif len(tok) >= 3 and tok[:-2] in heads and tok[-2] == "stamp":
            if tok[-1] in ("sec", "secs"):
                sec = c
            elif tok[-1] in ("nanosec", "nsecs"):
                nsec = c
    if sec is not None and nsec is not None:
        stamp, kind = (sec, nsec), "sec_nsec"
    receipt: tuple[int, ...] = ()
    rkind = ""
    for name, unit in _RECEIPT.items():
        if name in names:
            receipt, rkind = (names.index(name),), unit
            break
    return RosColumns(alias=alias, stamp=stamp, stamp_kind=kind, receipt=receipt,
                      receipt_kind=rkind, frame=frame, prefix=_spelled(prefix, names))


def _spelled(prefix: tuple[str, ...], names: list[str]) -> str:
    """A message prefix as the header writes it: ``/topic/pose`` (PlotJuggler) or
    ``field.pose``."""
    if any("/" in n for n in names):
        return "/" + "/".join(prefix)
    return ".".join(prefix)


def _ints(cells: list[str], lines: list[int], source: str, name: str) -> list[int]:
    out = []
    for cell, ln in zip(cells, lines):
        s = cell.strip().strip('"')
        try:
            out.append(int(s))
        except ValueError:
            raise PathFileError(f"{s[:40]!r} is not an integer", where=f"{source}:{ln}, column "
                                f"{name}", fix="a ROS stamp field holds whole seconds or "
                                "nanoseconds") from None
    return out


def exact_times(cols: list[list[str]], kind: str, lines: list[int], source: str,
                names: list[str]) -> F:
    """t [s] of each row from the stamp cells ``cols`` (one list per stamp column), relative to
    the first row, computed exactly (integers or decimals) and rounded once."""
    if kind == "sec_nsec":
        s = _ints(cols[0], lines, source, names[0])
        ns = _ints(cols[1], lines, source, names[1])
        d = [(a - s[0]) * 1_000_000_000 + (b - ns[0]) for a, b in zip(s, ns)]
        return np.array([v / 1e9 for v in d], dtype=float)
    if kind == "ns":
        ns = _ints(cols[0], lines, source, names[0])
        return np.array([(v - ns[0]) / 1e9 for v in ns], dtype=float)
    dec = []
    for cell, ln in zip(cols[0], lines):
        s = cell.strip().strip('"')
        try:
            v = Decimal(s)
        except InvalidOperation:
            v = Decimal("nan")
        if not v.is_finite():
            raise PathFileError(f"{s[:40]!r} is not a time in seconds",
                                where=f"{source}:{ln}, column {names[0]}",
                                fix="every cell must be a finite number")
        dec.append(v)
    return np.array([float(v - dec[0]) for v in dec], dtype=float)


def frame_of(cells: list[str], lines: list[int], source: str, name: str) -> str:
    """The one frame_id of a file's rows (a leading '/' dropped); refuses a change of frame."""
    frames = [c.strip().strip('"').strip().lstrip("/") for c in cells]
    for f, ln in zip(frames, lines):
        if f != frames[0]:
            raise PathFileError(f"frame_id changes from '{frames[0]}' to '{f}'",
                                where=f"{source}:{ln}, column {name}",
                                fix="give the poses of one frame (transform them first)")
    return frames[0] if frames else ""


def frame_rule(frame: str, name: str, source: str, has_base: bool) -> tuple[bool, str, str]:
    """(convert from base_link, note, warning) for a file's frame_id ``frame``; ``has_base``:
    ``base`` was given (the robot's pose in the file's frame). Refuses base_link with ``base``:
    base_link is the robot's own frame."""
    if frame == BASE_LINK:
        if has_base:
            raise PathFileError(f"the file's {name} is '{BASE_LINK}', the robot's own base",
                                where=source, fix=f"drop {opt('base')}: poses in base_link "
                                "need no base transform")
        return True, "", (f"{name} '{BASE_LINK}': poses converted to the controller's Base "
                          "frame (ROS base_link is rotated 180 deg about z from it: x, y negated)")
    if frame in BASE_FRAMES or frame == "":
        return False, (f"{name} '{frame}': the controller's Base frame" if frame else
                       f"{name} is empty: poses taken in the robot's Base frame"), ""
    if has_base:
        return False, f"{name} '{frame}': the robot base's pose in it from --base", ""
    return False, "", (f"{name} '{frame}' is not the robot's: poses are taken in the robot's "
                       f"Base frame; give --base (the robot base's pose in '{frame}') if "
                       "they are not")
