"""``# urik robot|tool|start: ...`` directives in the comment lines above a CSV header."""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from ..errors import OptionError, PathFileError, opt

#: Directives in the comment lines above a CSV header: ``# urik robot: ur5e``,
#: ``# urik tool: 0,0,0.051`` (m, rad: x,y,z or x,y,z,rx,ry,rz),
#: ``# urik start: indices 1,-1,1`` or ``# urik start: q q1,...,q6`` (rad).
_DIRECTIVE = re.compile(r"^#\s*urik\s+(?P<key>[A-Za-z_]+)\s*:\s*(?P<value>.*?)\s*$")


def _directives(head: str, source: str) -> dict[str, Any]:
    """The ``# urik KEY: VALUE`` lines above the header: robot, tool, start."""
    out: dict[str, Any] = {}
    for ln, raw in enumerate(head.split("\n"), start=1):
        m = _DIRECTIVE.match(raw.strip().lstrip("\ufeff"))
        if m is None:
            continue
        key, value, where = m.group("key").lower(), m.group("value"), f"{source}:{ln}"
        if key in out:
            raise PathFileError(f"'# urik {key}:' given twice", where=where,
                                fix="keep one line per directive")
        if key == "robot":
            out["robot"] = value.strip().lower()
        elif key == "tool":
            from ..kinematics import tool_matrix

            out["tool"] = tool_matrix(np.array(_directive_numbers(value, where, (3, 6), "tool")))
        elif key == "start":
            kind, _, rest = value.partition(" ")
            if kind == "indices":
                v = _directive_numbers(rest, where, (3,), "start indices")
                if any(x not in (-1.0, 1.0) for x in v):
                    raise PathFileError("start indices must be three of -1/1", where=where,
                                        fix="e.g. # urik start: indices 1,-1,1")
                out["start"] = {"indices": [int(x) for x in v]}
            elif kind == "q":
                out["start"] = {"q": list(_directive_numbers(rest, where, (6,), "start q"))}
            else:
                raise PathFileError(f"'# urik start: {value}' names no start", where=where,
                                    fix="# urik start: indices i,j,k  or  # urik start: q "
                                        "q1,...,q6")
        else:
            raise PathFileError(f"unknown directive '# urik {key}:'", where=where,
                                fix="known: robot, tool, start")
    return out


def _directive_numbers(text: str, where: str, counts: tuple[int, ...], what: str
                       ) -> tuple[float, ...]:
    parts = [c for c in re.split(r"[,\s]+", text.strip().strip("[]")) if c]
    try:
        vals = tuple(float(c) for c in parts)
    except ValueError:
        raise PathFileError(f"{what} must be numbers, got '{text}'", where=where) from None
    if len(vals) not in counts or not all(math.isfinite(v) for v in vals):
        raise PathFileError(f"{what} needs {' or '.join(map(str, counts))} finite numbers, got "
                            f"'{text}'", where=where)
    return vals


def merge_tool(given, from_file, where: str):
    """The tool offset to solve with (4, 4): ``given`` (the option's, as a matrix) if any, else
    the path file's ``from_file`` (its ``tool`` key or ``# urik tool:`` line); refused where both
    are given and differ (beyond 1e-12). One rule for `urik solve` and `urik stream`."""
    if given is None:
        return from_file
    if from_file is not None and not np.allclose(given, from_file, rtol=0, atol=1e-12):
        raise OptionError(
            f"{opt('tool')} contradicts the tool offset the path file gives "
            f"({', '.join(f'{v:g}' for v in from_file[:3, 3])} m)", where=where,
            fix=f"drop {opt('tool')} (the file's offset is used) or edit the file")
    return given
