"""Pose-path input: header-driven CSV files and YAML path specs, read into a `PosePath`.

CSV rows are parsed by numpy's C parser (`np.loadtxt`); only when that fails does a slow scan
run, whose sole job is to name the first bad line and column. Line numbers in every message are
file line numbers (1-based, counting the header, comments and blank lines): ``file.csv:LINE``.
YAML specs are validated against ``schemas/path.schema.json`` and sampled by
`urik_cli.trajgen`.
"""

from __future__ import annotations

import io
import math
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import trajgen
from .cells import is_number
from .errors import OptionError, PathFileError
from .rotations import (
    matrix_to_rotvec,
    orthonormality_error,
    orthonormalize,
    quat_to_matrix,
    rotation_angle,
    rotvec_to_matrix,
    rotvec_to_rows,
    rpy_to_matrix,
    zyz_to_matrix,
)

__all__ = [
    "PosePath",
    "load_path",
    "read_csv_path",
    "read_yaml_path",
    "parse_csv_text",
    "parse_header",
    "parse_pose_literal",
    "CsvHeader",
    "pose_rows",
    "ORIENTATION_COLUMNS",
    "FAR_LIMIT",
    "ORTHO_REFUSE",
    "ORTHO_FIX",
]

F = NDArray[np.float64]
#: Largest YAML path urik generates (1e7 samples = 5.6 h at 500 Hz, ~1.3 GB of poses).
MAX_SAMPLES = 10_000_000
#: Largest rotation-vector norm accepted [rad] (~160 turns): beyond it a value is not an angle.
MAX_ROTVEC = 1000.0
#: Largest |coordinate| of a position accepted [m]: beyond it a value is not a pose a 1-2 m arm
#: can be asked for (and squares of it overflow).
MAX_POSITION = 1000.0
#: Longest CSV line read [bytes] (a pose row is ~100).
MAX_LINE = 1 << 16

#: CSV orientation forms and their columns (exactly one form per file).
ORIENTATION_COLUMNS: dict[str, tuple[str, ...]] = {
    "rotvec": ("rx", "ry", "rz"),
    "quat": ("qx", "qy", "qz", "qw"),
    "rpy": ("roll", "pitch", "yaw"),
    "matrix": tuple(f"r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)),
}
_POSITION = ("x", "y", "z")
#: Every pose farther than this from the base [m] looks like millimetres (no UR reaches 1.8 m).
FAR_LIMIT = 5.0
#: A rotation matrix with max|R^T R - I| above this is refused ...
ORTHO_REFUSE = 1e-3
#: ... and above this (but within ORTHO_REFUSE) re-orthonormalised by SVD, with a note.
ORTHO_FIX = 1e-9
_QUAT_ZERO = 1e-3  # |q| below this: no rotation defined
_QUAT_SILENT = 1e-6  # | |q| - 1 | within this: normalised without a note
_ORI_MATCH = 1e-6  # rad: a line's given orientation must match the current one

_CSV_SUFFIXES = (".csv", ".txt")
_YAML_SUFFIXES = (".yaml", ".yml")


@dataclass(frozen=True)
class PosePath:
    """A requested TCP path.

    T: (N, 4, 4) TCP poses in the base frame [m]; t: (N,) [s], strictly increasing;
    source: the file as given; robot / tool (4, 4 flange->TCP) / fc [Hz] / start: what the file
    said (YAML), else None; start is ``{"indices": [i, j, k]}`` or ``{"q": [6 floats, rad]}``;
    t_given: the file had times (CSV ``t`` column; always True for YAML);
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
        st = self.start or {}
        if "indices" in st:
            return tuple(int(v) for v in st["indices"]), None, "start.indices"
        if "q" in st:
            return None, tuple(float(v) for v in st["q"]), "start.q"
        return None, None, ""


# --------------------------------------------------------------------------- dispatch


def load_path(path: str | Path, *, units: str = "m", angles: str = "rad",
              fc: float = 500.0, strict: bool = False) -> PosePath:
    """Read a pose path, CSV (.csv, .txt) or YAML spec (.yaml, .yml), by suffix.

    ``units``/``angles`` apply to CSV only (a YAML file states its own units); ``fc`` [Hz] is the
    CSV sample rate when there is no ``t`` column and the YAML rate when the file has no ``fc``.
    """
    suffix = Path(path).suffix.lower()
    if suffix in _CSV_SUFFIXES:
        return read_csv_path(path, units=units, angles=angles, fc=fc, strict=strict)
    if suffix in _YAML_SUFFIXES:
        return read_yaml_path(path, fc=fc)
    raise PathFileError(
        f"unknown path file type '{suffix or '(no suffix)'}'", where=str(path),
        fix="give a .csv/.txt pose table or a .yaml/.yml path spec",
    )


def _refuse_binary(head: bytes, where: str) -> None:
    nul = head.find(b"\0")
    if nul >= 0:
        raise PathFileError(f"binary data (NUL byte at offset {nul}), not a text path file",
                            where=where, fix="give a UTF-8 CSV pose table or a YAML path spec")


def _read_text(path: str | Path) -> str:
    p = Path(path)
    try:
        with open(p, "rb") as fb:
            _refuse_binary(fb.read(_HEAD_BYTES), str(path))
        with open(p, encoding="utf-8-sig", newline=None) as fh:
            return fh.read()
    except FileNotFoundError:
        raise PathFileError("file not found", where=str(path),
                            fix="check the path and the current directory") from None
    except IsADirectoryError:
        raise PathFileError("is a directory, not a path file", where=str(path),
                            fix="give the path of a .csv or .yaml file") from None
    except UnicodeDecodeError as e:
        raise PathFileError(f"not UTF-8 text (byte {e.start})", where=str(path),
                            fix="save the file as UTF-8 text") from None
    except OSError as e:
        raise PathFileError(f"cannot read: {e.strerror}", where=str(path)) from None


# --------------------------------------------------------------------------- CSV


#: Above this size a CSV is parsed straight from its bytes (no decoded copy of the text held).
_BIG_CSV = 4 << 20
_HEAD_BYTES = 1 << 16  # the header of a large CSV must lie in its first 64 KiB (else: text path)
#: Rows per block when rotations are converted (bounds the temporaries on long files).
_POSE_BLOCK = 8192


def read_csv_path(path: str | Path, *, units: str = "m", angles: str = "rad",
                  fc: float = 500.0, strict: bool = False) -> PosePath:
    """Read a header-driven CSV pose table (see `parse_csv_text`).

    Large files take a bounded-memory path: the header is found in the first lines, the body is
    parsed by numpy straight from the file's bytes, and the text is decoded only if a message
    needs a line number; anything unusual falls back to `parse_csv_text`."""
    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError:
        size = 0
    if size < _BIG_CSV or not p.is_file():
        return parse_csv_text(_read_text(path), str(path), units=units, angles=angles, fc=fc,
                              strict=strict)
    _check_options(units, angles, fc)
    got = _csv_from_bytes(p, str(path), units, angles, fc, strict)
    if got is not None:
        return got
    return parse_csv_text(_read_text(path), str(path), units=units, angles=angles, fc=fc,
                          strict=strict)


def _find_header(buf: str | bytes, pos: int) -> tuple[str | None, int, int]:
    """The first line of ``buf`` from offset ``pos`` that is not blank or a comment:
    (header text or None, its 1-based line number, offset just after it). Bytes are decoded
    line by line (UnicodeDecodeError propagates)."""
    nl = "\n" if isinstance(buf, str) else b"\n"
    line_no = 0
    while pos < len(buf):
        end = buf.find(nl, pos)  # type: ignore[arg-type]
        end = len(buf) if end < 0 else end
        line_no += 1
        line = buf[pos:end]
        text = line if isinstance(line, str) else line.decode("utf-8")
        pos = end + 1
        cand = _strip_comment(text.replace("\r", ""))
        if cand:
            return cand, line_no, pos
    return None, line_no, pos


@dataclass(frozen=True)
class CsvHeader:
    """What a CSV header line says.

    ``names``: every file column, canonical (lower case, unit stripped); ``idx``: urik column
    (t, x, y, z and the orientation form's) -> file column; ``use``: the file columns parsed,
    ascending (all of them when nothing is ignored); ``pos_scale`` / ``ang_scale`` / ``t_scale``:
    factors to metres / radians / seconds stated by the header (None: not stated);
    ``start_q``: file columns of recorded joints (RTDE ``actual_q_0..5``), else None;
    ``ignored``: names of the columns urik does not use; ``notes``: what the reader inferred."""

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


#: Units a header may state in brackets or parentheses: ``x (mm)``, ``rx [deg]``, ``t [s]``.
_LENGTH_UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}
_DEG = math.pi / 180.0
_ANGLE_UNITS = {"rad": 1.0, "deg": _DEG, "°": _DEG, "degrees": _DEG}
_TIME_UNITS = {"s": 1.0, "sec": 1.0, "ms": 1e-3}
_UNIT_RE = re.compile(r"^(?P<name>[^\[\(]*?)\s*[\[\(]\s*(?P<unit>[^\]\)]*?)\s*[\]\)]$")
#: UR's RTDE recorders (record.py, ur_rtde): a field per index, e.g. actual_TCP_pose_0..5.
_RTDE_POSE = ("actual_tcp_pose", "target_tcp_pose")
_RTDE_Q = ("actual_q", "target_q")


def _split_unit(name: str, where: str) -> tuple[str, str | None]:
    m = _UNIT_RE.match(name)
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
                            fix=f"use one of {', '.join(table)} (or no unit and --units/--angles)")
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
    units = {}
    for n, (_, u) in zip(names, split):
        units[n] = u.lower() if u is not None and u != "°" else u
    notes: list[str] = []
    alias: dict[str, str] = {}
    start_q = None
    t_relative = False
    known = {"t", *_POSITION, *(n for cols in ORIENTATION_COLUMNS.values() for n in cols)}
    if not any(n in known for n in names):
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
        if alias and all(c in names for c in cols):
            start_q = tuple(names.index(c) for c in cols)
            notes.append(f"RTDE recording: start posture from {raw[start_q[0]][:-2]}_0..5 of "
                         "the first row (--start-q overrides)")
            break
    canon = [alias.get(n, n) for n in names]
    cunits = {alias.get(n, n): u for n, u in units.items()}
    idx, form, ignored = _column_index(canon, where, strict=strict)
    for c in (start_q or ()):
        ignored = [n for n in ignored if n != names[c]]
    warn: list[str] = []
    if ignored:
        shown = ", ".join(ignored[:8]) + (f" and {len(ignored) - 8} more" if len(ignored) > 8
                                          else "")
        (notes if alias else warn).append(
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
    use = tuple(sorted(used)) if ignored or start_q else tuple(range(len(names)))
    return CsvHeader(delim=delim, names=tuple(canon), idx=idx, form=form, use=use,
                     pos_scale=pos_scale, ang_scale=ang_scale, t_scale=t_scale,
                     t_relative=t_relative, start_q=start_q, ignored=tuple(ignored),
                     notes=tuple(notes), warnings=tuple(warn))


def _csv_from_bytes(path: Path, source: str, units: str, angles: str, fc: float,
                    strict: bool = False) -> PosePath | None:
    """The fast path of `read_csv_path`, or None where it does not apply (the text path then
    gives the full diagnosis). numpy parses the body straight from the open file (no copy of
    the file in memory); a message that needs a line number reads the file again."""
    try:
        with path.open("rb") as f:
            head = f.read(_HEAD_BYTES)
            _refuse_binary(head, source)
            try:
                header, line_no, pos = _find_header(
                    head, 3 if head.startswith(b"\xef\xbb\xbf") else 0)
            except UnicodeDecodeError as e:
                raise PathFileError(f"not UTF-8 text (byte {e.start} of its line)",
                                    where=source, fix="save the file as UTF-8 text") from None
            if (header is None or pos > len(head)) and b"\n" in head:
                return None  # the header lies past the head (long comments): text path
            if header is None or pos > len(head):  # a first line longer than the head
                raise PathFileError(f"no header line in the first {_HEAD_BYTES:,} bytes",
                                    where=source, fix="first line: the column names, e.g. "
                                    f"t,x,y,z,rx,ry,rz ({_accepted()})")
            if _is_pose_literal(header):
                return None
            try:
                meta = _directives(head[:pos].decode("utf-8"), source)
            except UnicodeDecodeError:
                return None
            h = parse_header(header, f"{source}:{line_no}", strict)
            if len(h.use) != len(h.names):  # ignored columns: the text path checks cell counts
                return None
            f.seek(pos)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    data = np.loadtxt(f, delimiter=h.delim, comments="#", dtype=float, ndmin=2,
                                      quotechar='"', encoding="utf-8")
                except (ValueError, UnicodeDecodeError):
                    data = None
    except OSError as e:
        raise PathFileError(f"cannot read: {e.strerror}", where=source) from None
    if data is None or data.shape[0] == 0 or data.shape[1] != len(h.use):
        _scan_file(path, pos, line_no + 1, h, source)  # raises at the bad line
        return None
    head = head[:pos]

    def text() -> tuple[str, int]:
        s = path.read_bytes().decode("utf-8", errors="replace")
        return s, len(head.decode("utf-8", errors="replace"))

    lines = _Lines(text, 0, line_no + 1, data.shape[0])
    return _build_path(data, h, lines, source, units, angles, fc, meta)


def _check_options(units: str, angles: str, fc: float) -> None:
    if units not in ("m", "mm"):
        raise OptionError(f"units must be 'm' or 'mm', got {units!r}", where="--units")
    if angles not in ("rad", "deg"):
        raise OptionError(f"angles must be 'rad' or 'deg', got {angles!r}", where="--angles")
    if not (isinstance(fc, (int, float)) and math.isfinite(fc) and fc > 0):
        raise OptionError(f"fc must be a positive rate in Hz, got {fc!r}", where="--fc")


def _strip_comment(line: str) -> str:
    i = line.find("#")
    return (line if i < 0 else line[:i]).strip()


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


def _columns(names: list[str], where: str) -> tuple[dict[str, int], str]:
    """Map header names to indices; return (index by name, orientation form). Unknown names
    are refused."""
    idx, form, _ = _column_index(names, where, strict=True)
    return idx, form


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
        if name == "":
            raise PathFileError(f"header column {c + 1} is empty", where=where,
                                fix=f"name every column: {_accepted()}")
        if name in idx:
            raise PathFileError(f"column '{name}' appears twice in the header", where=where,
                                fix="keep one column of each name")
        idx[name] = c
    known = {"t", *_POSITION, *(n for cols in ORIENTATION_COLUMNS.values() for n in cols)}
    unknown = [n for n in names if n not in known]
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


class _Lines:
    """File line numbers of the data rows, computed only when a message needs them."""

    def __init__(self, text: str | Callable[[], tuple[str, int]], body_start: int,
                 first_line: int, n_rows: int, numbers: list[int] | None = None) -> None:
        # text: the file's text, or a function giving (text, body_start) when first needed
        self._text, self._start, self._first, self._n = text, body_start, first_line, n_rows
        self._map: list[int] | None = numbers

    def _build(self) -> list[int]:
        if self._map is None:
            if callable(self._text):
                self._text, self._start = self._text()
            out = []
            body = self._text[self._start:]
            for off, line in enumerate(body.split("\n")):
                if _strip_comment(line.replace("\r", "")):
                    out.append(self._first + off)
            self._map = out
        return self._map

    def __getitem__(self, row: int) -> int:
        m = self._build()
        return m[row] if row < len(m) else self._first + row

    def ranges(self, rows: NDArray[np.intp], limit: int = 4) -> str:
        """'lines 3-5, 9' for data rows (sorted), at most ``limit`` ranges then '(+k more)'."""
        lines = [self[int(r)] for r in rows]
        spans: list[list[int]] = []
        for ln in lines:
            if spans and ln == spans[-1][1] + 1:
                spans[-1][1] = ln
            else:
                spans.append([ln, ln])
        txt = ", ".join(f"{a}-{b}" if b > a else f"{a}" for a, b in spans[:limit])
        if len(spans) > limit:
            txt += f" (+{len(spans) - limit} more ranges)"
        return ("line " if len(lines) == 1 else "lines ") + txt


def _slow_scan(text: str, body_start: int, first_line: int, h: CsvHeader,
               source: str) -> tuple[list[str], list[int]]:
    """Scan a CSV body that `np.loadtxt` refused, line by line: raise naming the first bad
    line/column, else return the cleaned data lines (the parsed columns only, tab-separated
    when columns are ignored) and their file line numbers (lines that loadtxt trips on but that
    hold no data, e.g. whitespace only, are dropped)."""
    ncol = len(h.names)
    body = text[body_start:]
    kept: list[str] = []
    numbers: list[int] = []
    for off, raw in enumerate(body.split("\n")):
        line = _strip_comment(raw.replace("\r", ""))
        if not line:
            continue
        ln = first_line + off
        cells = _check_cells(line, ln, h, source)
        kept.append(line if len(h.use) == ncol else "\t".join(cells[c] for c in h.use))
        numbers.append(ln)
    return kept, numbers


def _check_cells(line: str, ln: int, h: CsvHeader, source: str) -> list[str]:
    return _cells_or_raise(line, h.names, h.delim, h.use, f"{source}:{ln}")


def _cells_or_raise(line: str, names: tuple[str, ...] | list[str], delim: str | None,
                    use: tuple[int, ...] | range, where: str) -> list[str]:
    """The cells of ``line``; raise naming ``where`` (``source:LINE``) and the column when it
    does not hold one cell per header column, or a used column is not a number
    (`cells.is_number`: ASCII decimal numbers only, as numpy's parser reads them)."""
    ncol = len(names)
    cells = [c.strip() for c in line.split(delim)]
    if len(cells) != ncol:
        sep = "whitespace" if delim is None else f"'{delim}'"
        raise PathFileError(
            f"{len(cells)} cells but the header has {ncol} columns", where=where,
            fix=f"give one value per column ({(delim or ' ').join(names)}), separated by {sep}")
    for c in use:
        cell = cells[c]
        if not is_number(cell.strip('"')):
            hint = "write a number with '.' as the decimal separator"
            if cell == "":
                what = "empty cell"
            elif delim == ";" and re.fullmatch(r"[-+]?\d+,\d*([eE][-+]?\d+)?", cell):
                what = f"'{cell}' uses a decimal comma"
            else:
                what = f"{cell[:40]!r} is not a number"
                if "_" in cell or not cell.isascii():
                    hint = "write plain ASCII digits, without '_' or other digit characters"
            raise PathFileError(what, where=f"{where}, column {names[c]}", fix=hint)
    return cells


def parse_cells(line: str, names: tuple[str, ...] | list[str], delim: str | None,
                where: str) -> list[float]:
    """The numbers of one CSV data line (comment stripped) with ``names`` columns; raises
    `PathFileError` naming ``where`` (``source:LINE``) and the column of a bad cell (the
    rules of `_cells_or_raise`: the online stream's per-line form of the file reader)."""
    cells = line.split(delim)
    if len(cells) == len(names) and "_" not in line and line.isascii():
        try:
            return [float(c.strip().strip('"')) for c in cells]
        except ValueError:
            pass
    cells = _cells_or_raise(line, names, delim, range(len(names)), where)
    return [float(c.strip('"')) for c in cells]


def check_times(t: F, lines: _Lines, source: str) -> None:
    """Refuse times ``t`` (n,) that are not strictly increasing, naming the line."""
    dt = np.diff(t)
    if (dt <= 0).any():
        r = int(np.argmax(dt <= 0)) + 1
        what = "duplicate" if dt[r - 1] == 0 else "decreasing"
        raise PathFileError(
            f"{what} time t = {float(t[r])!r} (previous row t = {float(t[r - 1])!r})",
            where=f"{source}:{lines[r]}, column t",
            fix="times must be strictly increasing")


def _scan_file(path: Path, pos: int, first_line: int, h: CsvHeader, source: str) -> None:
    """The slow scan of a large CSV, straight from the file (bounded memory): raise at the
    first bad line (too long, binary, not UTF-8, bad cells), else return."""
    with path.open("rb") as f:
        f.seek(pos)
        ln = first_line - 1
        while raw := f.readline(MAX_LINE):
            ln += 1
            if len(raw) >= MAX_LINE and not raw.endswith(b"\n"):
                raise PathFileError(f"line longer than {MAX_LINE:,} bytes",
                                    where=f"{source}:{ln}", fix="one pose per line")
            _refuse_binary(raw, f"{source}:{ln}")
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError as e:
                raise PathFileError(f"not UTF-8 text (byte {e.start} of the line)",
                                    where=f"{source}:{ln}",
                                    fix="save the file as UTF-8 text") from None
            line = _strip_comment(text.replace("\r", "").rstrip("\n"))
            if line:
                _check_cells(line, ln, h, source)


#: A pose written as UR prints it: ``p[x, y, z, rx, ry, rz]`` (``p`` optional).
_POSE_LITERAL = re.compile(r"^\s*p?\s*\[([^\]]*)\]\s*$")


def _is_pose_literal(line: str) -> bool:
    return _POSE_LITERAL.match(line) is not None


def parse_pose_literal(text: str) -> tuple[float, ...] | None:
    """The numbers of a ``p[...]`` or ``[...]`` literal, None if ``text`` is not one.
    Raises ValueError on a non-number inside the brackets."""
    m = _POSE_LITERAL.match(text)
    if m is None:
        return None
    return tuple(float(c.strip()) for c in m.group(1).split(","))


def _pose_literal_lines(text: str, source: str) -> tuple[F, list[int]]:
    """A file of ``p[x, y, z, rx, ry, rz]`` lines (as copied from the pendant or a script)."""
    rows: list[tuple[float, ...]] = []
    numbers: list[int] = []
    for ln, raw in enumerate(text.split("\n"), start=1):
        line = _strip_comment(raw.replace("\r", ""))
        if not line:
            continue
        try:
            vals = parse_pose_literal(line)
        except ValueError:
            vals = ()
        if vals is None or len(vals) != 6:
            raise PathFileError(f"'{line[:60]}' is not a pose p[x, y, z, rx, ry, rz]",
                                where=f"{source}:{ln}",
                                fix="one pose literal of 6 numbers per line, or a CSV with a "
                                    "header")
        rows.append(vals)
        numbers.append(ln)
    return np.array(rows, dtype=float), numbers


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
            from .kinematics import tool_matrix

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


def parse_csv_text(text: str, source: str, *, units: str = "m", angles: str = "rad",
                   fc: float = 500.0, strict: bool = False) -> PosePath:
    """Parse a CSV pose table.

    Header (case-insensitive, spaces ignored): x,y,z [m] plus exactly one orientation form,
    rx,ry,rz (UR rotation vector) | qx,qy,qz,qw | roll,pitch,yaw (UR RPY, extrinsic X-Y-Z) |
    r11..r33 (row-major matrix), and an optional t [s]; without t the samples are 1/fc apart
    from 0. Names may carry a unit (``x (mm)``, ``rx [deg]``, ``t [ms]``), which wins over
    ``units``/``angles``. Other columns are ignored with a note (``strict`` refuses them). UR
    RTDE recordings (``timestamp``, ``actual_TCP_pose_0..5``, optional ``actual_q_0..5`` as the
    start posture) and files of ``p[x, y, z, rx, ry, rz]`` lines are read too. Comment lines
    above the header may carry ``# urik robot|tool|start: ...`` directives. Delimiter ',' or
    ';' (or tab, or whitespace) sniffed from the header; '#' comments; blank lines, BOM and CRLF
    accepted. ``units="mm"`` divides x,y,z by 1000; ``angles="deg"`` converts rx..rz /
    roll..yaw. Raises `PathFileError` naming ``source:LINE`` and the column.
    """
    _check_options(units, angles, fc)
    if text.startswith("\ufeff"):
        text = text[1:]
    n = len(text)
    header, line_no, pos = _find_header(text, 0)
    if header is None:
        raise PathFileError("empty file (no header, no data)", where=source,
                            fix="first line: the column names, e.g. t,x,y,z,rx,ry,rz "
                                f"({_accepted()})")
    hwhere = f"{source}:{line_no}"
    meta = _directives(text[:pos], source)
    if _is_pose_literal(header):
        data, numbers = _pose_literal_lines(text, source)
        cols = ("x", "y", "z", "rx", "ry", "rz")
        h = CsvHeader(delim=",", names=cols, idx={k: c for c, k in enumerate(cols)},
                      form="rotvec", use=tuple(range(6)),
                      notes=("pose literals p[x, y, z, rx, ry, rz]: no times, samples 1/fc "
                             "apart",))
        lines = _Lines(text, 0, 1, data.shape[0], numbers)
        return _build_path(data, h, lines, source, units, angles, fc, meta)
    h = parse_header(header, hwhere, strict)
    body_start, first = min(pos, n), line_no + 1

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "input contained no data"
        data = None
        if len(h.use) == len(h.names):  # with ignored columns: the scan checks cell counts
            try:
                # bytes, not a StringIO of the body: StringIO holds 4 bytes per character
                raw = io.BytesIO(text.encode("utf-8"))
                raw.seek(len(text[:body_start].encode("utf-8")))
                data = np.loadtxt(raw, delimiter=h.delim, comments="#", dtype=float, ndmin=2,
                                  quotechar='"', encoding="utf-8")
                del raw
                numbers = None
            except ValueError:
                data = None
        if data is None or (data.shape[0] and data.shape[1] != len(h.use)):
            kept, numbers = _slow_scan(text, body_start, first, h, source)
            sub = h.delim if len(h.use) == len(h.names) else "\t"
            data = np.loadtxt(kept, delimiter=sub, comments=None, dtype=float, ndmin=2,
                              quotechar='"') if kept else np.zeros((0, len(h.use)))
    if data.shape[0] == 0:
        raise PathFileError("header only: no data rows", where=hwhere,
                            fix="add one row per pose below the header")
    lines = _Lines(text, body_start, first, data.shape[0], numbers)
    return _build_path(data, h, lines, source, units, angles, fc, meta)


def _build_path(data: F, h: CsvHeader, lines: _Lines, source: str, units: str, angles: str,
                fc: float, meta: dict[str, Any] | None = None, far_where: str | None = None
                ) -> PosePath:
    """Poses and times from the parsed table (finite cells, orientation, monotonic t).
    ``data`` holds the file columns ``h.use``, in that order; ``meta``: the directives;
    ``far_where``: where to place the "farther than 5 m" refusal (default: the source)."""
    col = {c: k for k, c in enumerate(h.use)}
    idx = {name: col[c] for name, c in h.idx.items()}
    names = [h.names[c] for c in h.use]
    form = h.form
    bad = ~np.isfinite(data)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise PathFileError(f"{float(data[r, c])!r} is not a finite number",
                            where=f"{source}:{lines[int(r)]}, column {names[c]}",
                            fix="every cell must be a finite number")

    notes: list[str] = [f"{source}: {n}" for n in h.notes]
    meta = dict(meta or {})
    N = data.shape[0]
    pcols = [idx[k] for k in _POSITION]
    ocols = [idx[k] for k in ORIENTATION_COLUMNS[form]]
    scale = h.pos_scale if h.pos_scale is not None else (1e-3 if units == "mm" else None)
    if scale == 1.0:
        scale = None
    if h.ang_scale is not None:
        ang = h.ang_scale
    else:
        ang = math.pi / 180.0 if angles == "deg" else 1.0
    if h.start_q is not None and "start" not in meta:
        meta["start"] = {"q": [float(v) for v in data[0, [col[c] for c in h.start_q]]]}
    blocks = [(a, min(a + _POSE_BLOCK, N)) for a in range(0, N, _POSE_BLOCK)]
    R = None  # rotvec, rpy: converted block by block below (bounded memory on long files)
    if form in ("rotvec", "rpy"):
        for a, b in blocks:
            with np.errstate(over="ignore", invalid="ignore"):
                norm = np.sqrt(np.sum((data[a:b, ocols] * ang) ** 2, axis=1))
            big = ~(norm <= MAX_ROTVEC)
            if big.any():
                r = int(np.argmax(big))
                c = int(np.argmax(np.abs(data[a + r, ocols])))
                what = "rotation vector" if form == "rotvec" else "roll-pitch-yaw vector"
                raise PathFileError(f"{what} of norm {float(norm[r]):g} rad is not a "
                                    "rotation angle", where=f"{source}:{lines[a + r]}, column "
                                    f"{ORIENTATION_COLUMNS[form][c]}",
                                    fix="rx, ry, rz are axis * angle in radians (--angles deg "
                                        "for degrees)")
    elif form == "quat":
        R = _quat(data[:, ocols], lines, source, notes)
    elif form == "matrix":
        R = _matrix(data[:, ocols].reshape(N, 3, 3), lines, source, notes)

    if "t" in idx:
        t = np.ascontiguousarray(data[:, idx["t"]])
        if h.t_relative:
            t = t - t[0]
        if h.t_scale != 1.0:
            t = t * h.t_scale
        check_times(t, lines, source)
        t_given = True
    else:
        t = np.arange(N, dtype=float) / float(fc)
        t_given = False

    def positions(a: int, b: int) -> F:
        p = data[a:b, pcols]
        return p if scale is None else p * scale

    for a, b in blocks:
        far = np.abs(positions(a, b)) > MAX_POSITION
        if far.any():
            r, c = (int(v) for v in np.argwhere(far)[0])
            name = _POSITION[c]
            raise PathFileError(f"{name} = {float(data[a + r, pcols[c]]):g} is not a position "
                                f"a robot arm reaches (|{name}| > {MAX_POSITION:g} m)",
                                where=f"{source}:{lines[a + r]}, column {name}",
                                fix="positions are metres (--units mm for millimetres)")
    with np.errstate(over="ignore"):  # a coordinate like 1e200: its norm is inf, refused below
        nearest = min((float(np.min(np.linalg.norm(positions(a, b), axis=1)))
                       for a, b in blocks), default=0.0)
    _refuse_mm(nearest, far_where or source, "--units mm")
    conv = rotvec_to_matrix if form == "rotvec" else rpy_to_matrix
    T = np.empty((N, 4, 4))
    T[:, 3, :3] = 0.0
    T[:, 3, 3] = 1.0
    for a, b in blocks:
        T[a:b, :3, 3] = positions(a, b)
        T[a:b, :3, :3] = R[a:b] if R is not None else conv(data[a:b, ocols] * ang)
    return PosePath(T=T, t=t, source=source, t_given=t_given, notes=tuple(notes),
                    robot=meta.get("robot"), tool=meta.get("tool"), start=meta.get("start"),
                    warnings=tuple(f"{source}: {w}" for w in h.warnings))


def pose_of_cells(vals: list[float], idx: dict[str, int], form: str, units: str,
                  angles: str) -> list[list[float]] | None:
    """`_build_path`'s pose (4, 4) of one parsed data row, in plain floats, bit for bit (the
    same `rotations._rodrigues`; the online stream's per-row form), for a rotation-vector row
    clearly inside `_build_path`'s checks (finite cells, norm well below MAX_ROTVEC, position
    well inside FAR_LIMIT). None otherwise: then `_build_path` decides (and raises)."""
    if form != "rotvec" or not all(map(math.isfinite, vals)):
        return None
    ang = math.pi / 180.0 if angles == "deg" else 1.0
    rx, ry, rz = (vals[idx[k]] * ang for k in ORIENTATION_COLUMNS[form])
    px, py, pz = (vals[idx[k]] for k in _POSITION)
    if units == "mm":
        px, py, pz = px * 1e-3, py * 1e-3, pz * 1e-3
    if not (rx * rx + ry * ry + rz * rz < (0.5 * MAX_ROTVEC) ** 2
            and px * px + py * py + pz * pz < (0.5 * FAR_LIMIT) ** 2):
        return None  # (near a refusal: `_build_path` applies the rule)
    R = rotvec_to_rows(rx, ry, rz)
    return [[*R[0], px], [*R[1], py], [*R[2], pz], [0.0, 0.0, 0.0, 1.0]]


def _quat(q: F, lines: _Lines, source: str, notes: list[str]) -> F:
    with np.errstate(over="ignore"):
        norm = np.linalg.norm(q, axis=1)
    zero = ~((norm >= _QUAT_ZERO) & np.isfinite(norm))
    if zero.any():
        r = int(np.argmax(zero))
        raise PathFileError(f"quaternion of norm {norm[r]:.3g} defines no rotation",
                            where=f"{source}:{lines[r]}, columns qx,qy,qz,qw",
                            fix="give a unit quaternion (x, y, z, w)")
    off = np.abs(norm - 1.0) > _QUAT_SILENT
    if off.any():
        rows = np.flatnonzero(off)
        notes.append(f"{source}: {lines.ranges(rows)}: quaternion normalised "
                     f"(norm up to {norm[rows].max():.6g}, down to {norm[rows].min():.6g})")
    return quat_to_matrix(q)


def _matrix(R: F, lines: _Lines, source: str, notes: list[str]) -> F:
    err = orthonormality_error(R)
    bad = err > ORTHO_REFUSE
    if bad.any():
        r = int(np.argmax(bad))
        what = ("rotation matrix is a reflection (det < 0)" if not np.isfinite(err[r]) else
                f"rotation matrix not orthonormal (max |R^T R - I| = {err[r]:.3g} > "
                f"{ORTHO_REFUSE:g})")
        raise PathFileError(what, where=f"{source}:{lines[r]}, columns r11..r33",
                            fix="write a proper rotation matrix (row-major r11,r12,...,r33) "
                                "with enough digits")
    fixr = err > ORTHO_FIX
    if fixr.any():
        rows = np.flatnonzero(fixr)
        R = R.copy()
        R[rows] = orthonormalize(R[rows])
        notes.append(f"{source}: {lines.ranges(rows)}: rotation re-orthonormalised "
                     f"(SVD; max |R^T R - I| was {err[rows].max():.3g})")
    return R


def _check_not_mm(p: F, where: str, fix_flag: str) -> None:
    if p.shape[0]:
        _refuse_mm(float(np.min(np.linalg.norm(p, axis=1))), where, fix_flag)


def _refuse_mm(nearest: float, where: str, fix_flag: str) -> None:
    """Refuse a path whose nearest pose is ``nearest`` [m] from the base when no UR reaches it."""
    if nearest > FAR_LIMIT:
        raise PathFileError(
            f"every pose is farther than {FAR_LIMIT:g} m from the base (nearest {nearest:.4g} "
            "m); no UR arm reaches past 1.8 m: these look like millimetres",
            where=where, fix=f"use {fix_flag} if the positions are in millimetres")


# --------------------------------------------------------------------------- YAML

_PI_RE = re.compile(r"^\s*([-+])?\s*(\d+(?:\.\d*)?)?\s*\*?\s*pi\s*(?:/\s*(\d+(?:\.\d*)?))?\s*$")


@dataclass
class _Ctx:
    source: str
    length: float  # metres per file unit
    angle: float  # radians per file unit

    def where(self, key: str) -> str:
        return f"{self.source}: {key}"


def _angle(v: Any, ctx: _Ctx, key: str) -> float:
    """A number in the file's angle unit, or a 'k*pi/m' string (always radians) -> rad."""
    if isinstance(v, str):
        m = _PI_RE.match(v)
        if not m:
            raise PathFileError(f"cannot read angle {v!r}", where=ctx.where(key),
                                fix="write a number or an expression like -pi/2, 2*pi/3")
        sign = -1.0 if m.group(1) == "-" else 1.0
        k = float(m.group(2)) if m.group(2) else 1.0
        d = float(m.group(3)) if m.group(3) else 1.0
        if d == 0:
            raise PathFileError("division by zero", where=ctx.where(key))
        return sign * k * math.pi / d
    x = float(v) * ctx.angle
    if not math.isfinite(x) or abs(x) > MAX_ROTVEC:
        raise PathFileError(f"{v} is not a finite angle (|angle| <= {MAX_ROTVEC:g} rad)",
                            where=ctx.where(key), fix="give the angle in radians (or degrees "
                            "with units: {angles: deg})")
    return x


def _vec(v: Any, ctx: _Ctx, key: str, scale: float | None = None) -> F:
    """A vector of finite numbers; ``scale`` (metres per file unit) marks a position, which
    must also lie within `MAX_POSITION`; any other vector within 1e6."""
    with np.errstate(over="ignore", invalid="ignore"):
        a = np.asarray(v, dtype=float) * (1.0 if scale is None else scale)
    if not np.all(np.isfinite(a)):
        raise PathFileError("not a finite number", where=ctx.where(key),
                            fix="use finite numbers (no .nan / .inf)")
    bound = MAX_POSITION if scale is not None else 1e6
    if a.size and float(np.max(np.abs(a))) > bound:
        what = f"a position beyond {MAX_POSITION:g} m" if scale is not None else "too large"
        raise PathFileError(f"{float(np.max(np.abs(a))):g} is {what}", where=ctx.where(key),
                            fix="positions are metres (units: {length: mm} for millimetres)"
                            if scale is not None else "check the value")
    return a


def _angles(v: Any, ctx: _Ctx, key: str) -> F:
    return np.array([_angle(x, ctx, f"{key}[{i}]") for i, x in enumerate(v)])


def _orientation(o: dict, ctx: _Ctx, key: str, direction: F | None = None,
                 notes: list[str] | None = None) -> tuple[F, F | None]:
    """(R (3, 3), zyz (3,) or None) of an orientation mapping; ``direction`` is the travel
    vector of the segment (for approach)."""
    if "approach" in o:
        if direction is None or not float(np.linalg.norm(direction)) > 1e-12:
            raise PathFileError("approach orientation needs a segment that moves",
                                where=ctx.where(key),
                                fix="give an explicit orientation for a zero-length line")
        roll = _angle(o.get("roll", 0.0), ctx, f"{key}.roll")
        e = trajgen.approach_zyz(direction, roll, bool(o.get("reverse", False)))
        return zyz_to_matrix(e), e
    if "zyz" in o:
        e = _angles(o["zyz"], ctx, f"{key}.zyz")
        return zyz_to_matrix(e), e
    if "rotvec" in o:
        return rotvec_to_matrix(_angles(o["rotvec"], ctx, f"{key}.rotvec")), None
    if "rpy" in o:
        return rpy_to_matrix(_angles(o["rpy"], ctx, f"{key}.rpy")), None
    if "quat" in o:
        q = _vec(o["quat"], ctx, f"{key}.quat")
        nq = float(np.linalg.norm(q))
        if nq < _QUAT_ZERO:
            raise PathFileError(f"quaternion of norm {nq:.3g} defines no rotation",
                                where=ctx.where(f"{key}.quat"),
                                fix="give a unit quaternion [x, y, z, w]")
        if abs(nq - 1.0) > _QUAT_SILENT and notes is not None:
            notes.append(f"{ctx.where(key)}: quaternion normalised (norm {nq:.6g})")
        return quat_to_matrix(q), None
    R = _vec(o["matrix"], ctx, f"{key}.matrix")
    err = float(orthonormality_error(R))
    if err > ORTHO_REFUSE:
        what = ("rotation matrix is a reflection (det < 0)" if not math.isfinite(err) else
                f"rotation matrix not orthonormal (max |R^T R - I| = {err:.3g})")
        raise PathFileError(what, where=ctx.where(f"{key}.matrix"),
                            fix="write a proper rotation matrix (rows) with enough digits")
    if err > ORTHO_FIX:
        R = orthonormalize(R)
        if notes is not None:
            notes.append(f"{ctx.where(key)}: rotation re-orthonormalised (SVD; error {err:.3g})")
    return R, None


def _next_orientation(segs: list, i: int, p: F, ctx: _Ctx, key: str,
                      notes: list[str]) -> tuple[F, F | None]:
    """Orientation of segment i (for 'next'): it must be a line with an orientation."""
    seg = segs[i] if i < len(segs) else None
    if seg is None or "line" not in seg or "orientation" not in seg["line"]:
        raise PathFileError("'next' needs the following segment to be a line with an orientation",
                            where=ctx.where(key), fix="give the orientation explicitly")
    ln = seg["line"]
    d = _vec(ln["to"], ctx, f"segments[{i}].line.to", ctx.length) - p
    return _orientation(ln["orientation"], ctx, f"segments[{i}].line.orientation", d, notes)


def read_yaml_path(path: str | Path, *, fc: float | None = None) -> PosePath:
    """Read and sample a YAML path spec (``schemas/path.schema.json``).

    The rate is the file's ``fc``, else the ``fc`` argument, else 500 Hz; `PosePath.fc` is the
    file's value (None when absent). Every segment of duration D contributes round(D fc) samples
    after its start (sample 0 is the start pose), so a single 5 s segment at 500 Hz gives 2501
    samples; with ``boundaries: repeated`` every segment is sampled inclusively instead.

    Reorientation (Sec. IV-B) interpolates ZYZ angles from the current to the target triple.
    The start triple is the one the current orientation was defined by when it was given as
    ``zyz`` or ``approach`` (so the paper's printed angles are used literally); otherwise it is
    extracted from the current matrix, choosing of the equivalent triples (the two families
    (phi, theta, psi) ~ (phi + pi, -theta, psi + pi), 2 pi shifts) the one nearest the target's
    angles (`trajgen.matrix_to_zyz` with ``near``). A target not given as ``zyz`` is extracted
    with theta in [0, pi] first.
    """
    from .schemas import validate
    from .yamlfile import load_yaml, read_text_file

    src = str(path)
    text = read_text_file(path, PathFileError, what="path spec")
    doc = load_yaml(text, src, PathFileError)
    if doc is None:
        raise PathFileError("empty file", where=src,
                            fix="write a path spec: start_pose and segments (see samples/)")
    if not isinstance(doc, dict):
        raise PathFileError("a path spec must be a mapping at the top level", where=src,
                            fix="start with keys such as robot:, start_pose:, segments:")
    validate(doc, "path", src, error=PathFileError)

    u = doc.get("units", {})
    ctx = _Ctx(src, 1e-3 if u.get("length") == "mm" else 1.0,
               math.pi / 180.0 if u.get("angles") == "deg" else 1.0)
    # --fc (the ``fc`` argument) resamples the path; otherwise the file's fc, else 500 Hz
    rate = float(fc) if fc is not None else float(doc.get("fc", 500.0))
    if not (math.isfinite(rate) and rate > 0):
        raise OptionError(f"fc must be a positive rate in Hz, got {float(rate):g}", where="--fc")
    if fc is not None and "fc" in doc and float(doc["fc"]) != rate:
        notes_fc = [f"{src}: sampled at --fc {rate:g} Hz, not the file's "
                    f"fc {float(doc['fc']):g} Hz"]
    else:
        notes_fc = []
    total = 0
    repeated = doc.get("boundaries", "shared") == "repeated"
    notes: list[str] = list(notes_fc)

    tool = None
    if "tool" in doc:
        tv = doc["tool"]
        tool = np.eye(4)
        if isinstance(tv, list):
            tool[:3, 3] = _vec(tv, ctx, "tool", ctx.length)
        else:
            tool[:3, 3] = _vec(tv["xyz"], ctx, "tool.xyz", ctx.length)
            if "rotvec" in tv:
                tool[:3, :3] = rotvec_to_matrix(_angles(tv["rotvec"], ctx, "tool.rotvec"))

    start = None
    if "start" in doc:
        st = doc["start"]
        if "indices" in st:
            start = {"indices": [int(x) for x in st["indices"]]}
        else:
            qctx = ctx if "units" not in st else _Ctx(
                src, ctx.length, math.pi / 180.0 if st["units"] == "deg" else 1.0)
            start = {"q": [float(x) for x in _angles(st["q"], qctx, "start.q")]}

    pkey = "start_pose" if "start_pose" in doc else "from"
    sp = doc[pkey]
    segs = doc["segments"]
    p = _vec(sp["position"], ctx, f"{pkey}.position", ctx.length)
    if sp["orientation"] == "next":
        R, zyz = _next_orientation(segs, 0, p, ctx, f"{pkey}.orientation", notes)
    else:
        R, zyz = _orientation(sp["orientation"], ctx, f"{pkey}.orientation", None, notes)

    # shared: sample 0 is the start pose, each segment adds its k = 1..n samples;
    # repeated: each segment adds k = 0..n (its start pose again, one period later).
    chunks = [] if repeated else [trajgen.poses(R[None], p[None])]
    for i, seg in enumerate(segs):
        kind, spec = next(iter(seg.items()))
        key = f"segments[{i}].{kind}"
        D = float(spec["duration"])
        nstep = trajgen.steps(D, rate) if math.isfinite(D * rate) else -1
        total += max(nstep, 0)
        if nstep < 0 or total > MAX_SAMPLES:
            raise PathFileError(f"the path would have more than {MAX_SAMPLES:,} samples "
                                f"(duration {D:g} s at {rate:g} Hz)",
                                where=ctx.where(f"{key}.duration"),
                                fix="check the duration's unit (seconds) or split the path")
        if nstep < 1:
            raise PathFileError(f"duration {D:g} s is shorter than half a control period "
                                f"(1/fc = {1.0 / rate:g} s)", where=ctx.where(f"{key}.duration"),
                                fix="make the segment longer or drop it")
        if abs(D * rate - nstep) > 1e-6:
            notes.append(f"{ctx.where(key + '.duration')}: {D:g} s is not a whole number of "
                         f"control periods; sampled over {nstep} steps ({nstep / rate:g} s)")
        s = trajgen.law_samples(spec.get("law", "cubic"), nstep, include_start=repeated)
        if kind == "line":
            p1 = _vec(spec["to"], ctx, f"{key}.to", ctx.length)
            if "orientation" in spec:
                R1, zyz1 = _orientation(spec["orientation"], ctx, f"{key}.orientation", p1 - p,
                                        notes)
                gap = float(rotation_angle(R, R1))
                if gap > _ORI_MATCH:
                    raise PathFileError(
                        f"orientation differs from the current one by {gap:.4g} rad: the pose "
                        "would jump at the start of the segment",
                        where=ctx.where(f"{key}.orientation"),
                        fix="insert a reorient segment before it (to: next), or omit orientation")
                R, zyz = R1, zyz1
            chunks.append(trajgen.line_poses(p, p1, R, s))
            p = p1
        elif kind == "arc":
            axis = _vec(spec["axis"], ctx, f"{key}.axis")
            if not float(np.linalg.norm(axis)) > 0:
                raise PathFileError("arc axis is the zero vector", where=ctx.where(f"{key}.axis"),
                                    fix="give the direction of the rotation axis")
            centre = _vec(spec["centre"], ctx, f"{key}.centre", ctx.length)
            follow = spec.get("orientation", "fixed") == "follow"
            Ts = trajgen.arc_poses(p, R, centre, axis, _angle(spec["angle"], ctx, f"{key}.angle"),
                                   s, follow)
            chunks.append(Ts)
            p, R = Ts[-1, :3, 3].copy(), Ts[-1, :3, :3].copy()
            if follow:
                zyz = None
        elif kind == "reorient":
            if spec["to"] == "next":
                R1, zyz1 = _next_orientation(segs, i + 1, p, ctx, f"{key}.to", notes)
            else:
                R1, zyz1 = _orientation(spec["to"], ctx, f"{key}.to", None, notes)
            if zyz1 is None:
                zyz1 = trajgen.matrix_to_zyz(R1)
            zyz0 = zyz if zyz is not None else trajgen.matrix_to_zyz(R, near=zyz1)
            Ts = trajgen.reorient_poses(p, zyz0, zyz1, s)
            # end exactly on the given rotations (the triples reproduce them to ~1e-16 only)
            Ts[-1, :3, :3] = R1
            if repeated:
                Ts[0, :3, :3] = R
            chunks.append(Ts)
            R, zyz = R1, zyz1
        else:  # hold
            chunks.append(trajgen.hold_poses(trajgen.poses(R[None], p[None])[0], len(s)))
    T = np.concatenate(chunks)
    t = np.arange(T.shape[0], dtype=float) / rate
    _check_not_mm(T[:, :3, 3], src, "units: {length: mm}")
    return PosePath(T=T, t=t, source=src, robot=doc.get("robot"), tool=tool,
                    fc=float(doc["fc"]) if "fc" in doc else None, start=start, t_given=True,
                    notes=tuple(notes))


def pose_rows(T: F) -> F:
    """UR pose rows [x, y, z, rx, ry, rz] (N, 6) of poses (N, 4, 4) (for writing CSVs)."""
    return np.concatenate([T[:, :3, 3], matrix_to_rotvec(T[:, :3, :3])], axis=1)
