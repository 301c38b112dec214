"""A CSV pose table's header line: delimiter, column names and units, the orientation form,
RTDE recordings (`parse_header` -> `CsvHeader`)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from ..errors import PathFileError, opt
from .roscolumns import RosColumns, ros_columns

#: CSV orientation forms and their columns (exactly one form per file).
ORIENTATION_COLUMNS: dict[str, tuple[str, ...]] = {
    "rotvec": ("rx", "ry", "rz"),
    "quat": ("qx", "qy", "qz", "qw"),
    "rpy": ("roll", "pitch", "yaw"),
    "matrix": tuple(f"r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)),
}
_POSITION = ("x", "y", "z")


@dataclass(frozen=True)
class CsvHeader:
    """What a CSV header line says.

    ``names``: every file column, canonical (lower case, unit stripped); ``idx``: urik column
    (t, x, y, z and the orientation form's) -> file column; ``use``: the file columns parsed,
    ascending (all of them when nothing is ignored); ``pos_scale`` / ``ang_scale`` / ``t_scale``:
    factors to metres / radians / seconds stated by the header (None: not stated);
    ``start_q``: file columns of recorded joints (RTDE ``actual_q_0..5``), else None;
    ``ignored``: names of the columns urik does not use; ``notes``: what the reader inferred;
    ``ros``: the ROS message columns (`roscolumns`: stamps and frame_id, read as text), else
    None."""

    delim: str | None
    names: tuple[str, ...]
    idx: dict[str, int]
    form: str
    use: tuple[int, ...]
    pos_scale: float | None = None
    ang_scale: float | None = None
    t_scale: float = 1.0
    t_relative: bool = False
    start_q: tuple[int, ...] | None = None
    ignored: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    ros: RosColumns | None = None


#: Units a header may state in brackets or parentheses: ``x (mm)``, ``rx [deg]``, ``t [s]``.
_LENGTH_UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}
_DEG = math.pi / 180.0
_ANGLE_UNITS = {"rad": 1.0, "deg": _DEG, "°": _DEG, "degrees": _DEG}
_TIME_UNITS = {"s": 1.0, "sec": 1.0, "ms": 1e-3}
_UNIT_RE = re.compile(r"^(?P<name>[^\[\(]*?)\s*[\[\(]\s*(?P<unit>[^\]\)]*?)\s*[\]\)]$")
#: ... or as a suffix after '_' on a column urik reads: ``x_mm``, ``rx_deg``, ``t_ms``.
_SUFFIX_RE = re.compile(r"^(?P<name>t|x|y|z|rx|ry|rz|roll|pitch|yaw)_(?P<unit>[a-z]+)$",
                        re.IGNORECASE)
#: UR's RTDE recorders (record.py, ur_rtde): a field per index, e.g. actual_TCP_pose_0..5.
_RTDE_POSE = ("actual_tcp_pose", "target_tcp_pose")
_RTDE_Q = ("actual_q", "target_q")
#: The name given to an unnamed first header column (pandas' row index), which is ignored.
_INDEX = "(row index)"
#: Time columns as loggers name them, read as t when there is no t column.
_TIME_NAMES = ("time", "timestamp")


def _split_unit(name: str, where: str) -> tuple[str, str | None]:
    m = _UNIT_RE.match(name) or _SUFFIX_RE.match(name)
    if m is None or not m.group("name"):
        return name, None
    return m.group("name").strip(), m.group("unit").strip()


def _group_scale(names: list[str], units: dict[str, str | None], table: dict[str, float],
                 what: str, where: str) -> float | None:
    """The one factor that the header's units give a group of columns (None: none stated)."""
    given = {units[n] for n in names if units.get(n) is not None}
    if not given:
        return None
    bad = sorted(u for u in given if u not in table)
    if bad:
        raise PathFileError(f"unknown {what} unit '{bad[0]}' in the header", where=where,
                            fix=f"use one of {', '.join(table)} (or no unit and "
                                f"{opt('units')}/{opt('angles')})")
    factors = {table[u] for u in given}
    if len(factors) > 1 or any(units.get(n) is None for n in names):
        raise PathFileError(f"{what} columns {','.join(names)} state different units",
                            where=where, fix=f"give every {what} column the same unit")
    return factors.pop()


def parse_header(header: str, where: str, strict: bool = False) -> CsvHeader:
    """Read a CSV header line: delimiter (``;``, ``,``, tab, else whitespace), column names with
    optional units, the orientation form, and what is ignored. An RTDE recording
    (``timestamp``, ``actual_TCP_pose_0..5``, ``actual_q_0..5``, ...) maps onto t, x..rz and a
    start posture. Unknown columns are ignored (listed in ``ignored``); ``strict`` refuses them."""
    delim = _sniff(header)
    raw = [c.strip().strip('"').strip() for c in header.split(delim)]
    split = [_split_unit(c, where) for c in raw]
    names = [n.lower() for n, _ in split]
    index = len(names) > 2 and names[0] == "" and all(names[1:-1])
    if index:  # pandas' to_csv writes its row index as an unnamed first column
        names[0] = raw[0] = _INDEX
    units = {}
    for n, (_, u) in zip(names, split):
        units[n] = u.lower() if u is not None and u != "°" else u
    notes: list[str] = []
    alias: dict[str, str] = {}
    start_q = None
    t_relative = False
    known = {"t", *_POSITION, *(n for cols in ORIENTATION_COLUMNS.values() for n in cols)}
    ros = None if any(n in known - {"t"} for n in names) else ros_columns(names, where)
    if ros is not None:
        if "t" in names:  # the file's own t wins: the stamps are ignored columns
            ros = RosColumns(alias=ros.alias, frame=ros.frame, prefix=ros.prefix)
        alias.update(ros.alias)
        notes.append("ROS pose columns" + (f" of {ros.prefix}" if ros.prefix else "")
                     + ": x,y,z [m] and the quaternion (x, y, z, w)")
        if strict and ros.special:
            shown = ", ".join(raw[c] for c in ros.special)
            raise PathFileError(f"ROS stamp or frame columns ({shown}) are not read by a "
                                f"strict header (the online stream, {opt('strict')})",
                                where=where,
                                fix="give the times as one t column [s] and the poses in the "
                                    f"robot's Base frame, or solve the file without "
                                    f"{opt('strict')}")
    if not any(n in known for n in names) and ros is None:
        for field_ in _RTDE_POSE:
            cols = [f"{field_}_{k}" for k in range(6)]
            if all(c in names for c in cols):
                alias.update(zip(cols, ("x", "y", "z", "rx", "ry", "rz")))
                spelled = raw[names.index(cols[0])][:-2]
                notes.append(f"RTDE recording: the path is {spelled}_0..5"
                             + (", t is timestamp - its first value" if "timestamp" in names
                                else ""))
                if "timestamp" in names:
                    alias["timestamp"] = "t"
                    t_relative = True
                break
    for field_ in _RTDE_Q:
        cols = [f"{field_}_{k}" for k in range(6)]
        if alias and ros is None and all(c in names for c in cols):
            start_q = tuple(names.index(c) for c in cols)
            notes.append(f"RTDE recording: start posture from {raw[start_q[0]][:-2]}_0..5 of "
                         "the first row (--start-q overrides)")
            break
    rtde = bool(alias) and ros is None
    if "t" not in names and "t" not in alias.values() and not (ros and (ros.stamp or
                                                                       ros.receipt)):
        for name in _TIME_NAMES:
            if name in names:  # a logger's time column: t (a clock reading: from its first)
                alias[name] = "t"
                t_relative = name == "timestamp"
                notes.append(f"t is the column {raw[names.index(name)]!r}"
                             + (" - its first value" if t_relative else ""))
                break
    canon = [alias.get(n, n) for n in names]
    cunits = {alias.get(n, n): u for n, u in units.items()}
    idx, form, ignored = _column_index(canon, where, strict=strict)
    for c in (*(start_q or ()), *(ros.special if ros else ()), *((0,) if index else ())):
        ignored = [n for n in ignored if n != names[c]]
    if index:
        notes.append("the unnamed first column (a row index, as pandas writes it) is ignored")
    warn: list[str] = []
    if ignored:
        shown = ", ".join(ignored[:8]) + (f" and {len(ignored) - 8} more" if len(ignored) > 8
                                          else "")
        (notes if rtde else warn).append(
            f"ignored column{'s' if len(ignored) > 1 else ''} {shown} "
            "(--strict refuses columns urik does not use)")
    pos_scale = _group_scale(list(_POSITION), cunits, _LENGTH_UNITS, "position", where)
    ang_cols = list(ORIENTATION_COLUMNS[form]) if form in ("rotvec", "rpy") else []
    for c in ORIENTATION_COLUMNS[form] if form in ("quat", "matrix") else ():
        if cunits.get(c) is not None:
            raise PathFileError(f"column {c} takes no unit, the header says '{cunits[c]}'",
                                where=where, fix="quaternion and matrix entries are unitless")
    ang_scale = _group_scale(ang_cols, cunits, _ANGLE_UNITS, "angle", where) if ang_cols else None
    t_scale = 1.0
    if "t" in idx and cunits.get("t") is not None:
        t_scale = _group_scale(["t"], cunits, _TIME_UNITS, "time", where) or 1.0
    if pos_scale is not None or ang_scale is not None or t_scale != 1.0:
        notes.append("units from the header: " + ", ".join(
            f"{what} {u}" for what, u in (("x,y,z", cunits.get("x")),
                                          ("orientation", cunits.get(ang_cols[0]) if ang_cols
                                           else None), ("t", cunits.get("t")))
            if u is not None))
    used = set(idx.values()) | set(start_q or ())
    blank = len(names) > 1 and names[-1] == ""
    if blank:
        notes.append("the empty last column (a delimiter at the end of each line) is ignored")
    special = bool(ros and ros.special)
    use = (tuple(sorted(used)) if ignored or start_q or blank or special or index
           else tuple(range(len(names))))
    return CsvHeader(delim=delim, names=tuple(canon), idx=idx, form=form, use=use,
                     pos_scale=pos_scale, ang_scale=ang_scale, t_scale=t_scale,
                     t_relative=t_relative, start_q=start_q, ignored=tuple(ignored),
                     notes=tuple(notes), warnings=tuple(warn), ros=ros)


def _sniff(header: str) -> str | None:
    """The delimiter of a header line: ';', ',' or tab, else None (runs of whitespace, as UR's
    RTDE record.py writes)."""
    for d in (";", ",", "\t"):
        if d in header:
            return d
    return None if " " in header.strip() else ","


def _accepted() -> str:
    forms = " | ".join(",".join(c) for c in ORIENTATION_COLUMNS.values())
    return f"t (optional), x,y,z and one of {forms}"


def _column_index(names: list[str], where: str, strict: bool = False
                  ) -> tuple[dict[str, int], str, list[str]]:
    """(index by urik column name, orientation form, ignored names) of a header."""
    try:
        float(names[0])
        raise PathFileError("the first line holds numbers, not column names", where=where,
                            fix=f"add a header line, e.g. t,x,y,z,rx,ry,rz ({_accepted()})")
    except ValueError:
        pass
    idx: dict[str, int] = {}
    for c, name in enumerate(names):
        if name == "" and 0 < c == len(names) - 1:
            continue  # a delimiter at the end of every line (spreadsheets): no column
        if name == "":
            raise PathFileError(f"header column {c + 1} is empty", where=where,
                                fix=f"name every column: {_accepted()}")
        if name in idx:
            raise PathFileError(f"column '{name}' appears twice in the header", where=where,
                                fix="keep one column of each name")
        idx[name] = c
    known = {"t", *_POSITION, *(n for cols in ORIENTATION_COLUMNS.values() for n in cols)}
    unknown = [n for n in names if n not in known and n != ""]
    if unknown and strict:
        raise PathFileError(
            f"unknown column{'s' if len(unknown) > 1 else ''} "
            + ", ".join(f"{n[:40]!r}" for n in unknown[:4])
            + (f" (+{len(unknown) - 4} more)" if len(unknown) > 4 else ""),
            where=where, fix=f"accepted: {_accepted()}")
    for n in unknown:
        del idx[n]
    missing_pos = [n for n in _POSITION if n not in idx]
    present = [f for f, cols in ORIENTATION_COLUMNS.items() if any(c in idx for c in cols)]
    if len(present) > 1:
        raise PathFileError(
            "more than one orientation form: " + " and ".join(
                ",".join(c for c in ORIENTATION_COLUMNS[f] if c in idx) for f in present),
            where=where, fix="keep exactly one of " + " | ".join(
                ",".join(c) for c in ORIENTATION_COLUMNS.values()))
    if not present:
        raise PathFileError(
            "no orientation columns" + (f" (and missing {','.join(missing_pos)})"
                                        if missing_pos else ""),
            where=where, fix=f"expected {_accepted()}")
    form = present[0]
    missing = missing_pos + [c for c in ORIENTATION_COLUMNS[form] if c not in idx]
    if missing:
        raise PathFileError(f"missing column{'s' if len(missing) > 1 else ''} "
                            + ", ".join(missing), where=where, fix=f"expected {_accepted()}")
    return idx, form, unknown
