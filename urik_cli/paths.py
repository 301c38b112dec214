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
    notes: things the user should know (re-orthonormalised rows, rounded durations, ...).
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
              fc: float = 500.0) -> PosePath:
    """Read a pose path, CSV (.csv, .txt) or YAML spec (.yaml, .yml), by suffix.

    ``units``/``angles`` apply to CSV only (a YAML file states its own units); ``fc`` [Hz] is the
    CSV sample rate when there is no ``t`` column and the YAML rate when the file has no ``fc``.
    """
    suffix = Path(path).suffix.lower()
    if suffix in _CSV_SUFFIXES:
        return read_csv_path(path, units=units, angles=angles, fc=fc)
    if suffix in _YAML_SUFFIXES:
        return read_yaml_path(path, fc=fc)
    raise PathFileError(
        f"unknown path file type '{suffix or '(no suffix)'}'", where=str(path),
        fix="give a .csv/.txt pose table or a .yaml/.yml path spec",
    )


def _read_text(path: str | Path) -> str:
    p = Path(path)
    try:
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
                  fc: float = 500.0) -> PosePath:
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
        return parse_csv_text(_read_text(path), str(path), units=units, angles=angles, fc=fc)
    _check_options(units, angles, fc)
    got = _csv_from_bytes(p, str(path), units, angles, fc)
    if got is not None:
        return got
    return parse_csv_text(_read_text(path), str(path), units=units, angles=angles, fc=fc)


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


def _parse_header(header: str, where: str) -> tuple[str, list[str], dict[str, int], str]:
    """Delimiter, column names, column index and orientation form of a header line."""
    delim = _sniff(header)
    names = [c.strip().strip('"').strip().lower() for c in header.split(delim)]
    idx, form = _columns(names, where)
    return delim, names, idx, form


def _csv_from_bytes(path: Path, source: str, units: str, angles: str, fc: float
                    ) -> PosePath | None:
    """The fast path of `read_csv_path`, or None where it does not apply (the text path then
    gives the full diagnosis). numpy parses the body straight from the open file (no copy of
    the file in memory); a message that needs a line number reads the file again."""
    try:
        with path.open("rb") as f:
            head = f.read(_HEAD_BYTES)
            try:
                header, line_no, pos = _find_header(
                    head, 3 if head.startswith(b"\xef\xbb\xbf") else 0)
            except UnicodeDecodeError:
                return None
            if header is None or pos > len(head):  # no complete header line in the head
                return None
            delim, names, idx, form = _parse_header(header, f"{source}:{line_no}")
            f.seek(pos)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    data = np.loadtxt(f, delimiter=delim, comments="#", dtype=float, ndmin=2,
                                      quotechar='"', encoding="utf-8")
                except (ValueError, UnicodeDecodeError):
                    return None
    except OSError as e:
        raise PathFileError(f"cannot read: {e.strerror}", where=source) from None
    if data.shape[0] == 0 or data.shape[1] != len(names):
        return None
    head = head[:pos]

    def text() -> tuple[str, int]:
        s = path.read_bytes().decode("utf-8", errors="replace")
        return s, len(head.decode("utf-8", errors="replace"))

    lines = _Lines(text, 0, line_no + 1, data.shape[0])
    return _build_path(data, names, idx, form, lines, source, units, angles, fc)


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


def _sniff(header: str) -> str:
    for d in (";", ",", "\t"):
        if d in header:
            return d
    return ","


def _accepted() -> str:
    forms = " | ".join(",".join(c) for c in ORIENTATION_COLUMNS.values())
    return f"t (optional), x,y,z and one of {forms}"


def _columns(names: list[str], where: str) -> tuple[dict[str, int], str]:
    """Map header names to indices; return (index by name, orientation form)."""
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
    if unknown:
        raise PathFileError(
            f"unknown column{'s' if len(unknown) > 1 else ''} "
            + ", ".join(f"'{n}'" for n in unknown), where=where, fix=f"accepted: {_accepted()}")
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
    return idx, form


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


def _slow_scan(text: str, body_start: int, first_line: int, names: list[str], delim: str,
               source: str) -> tuple[list[str], list[int]]:
    """Scan a CSV body that `np.loadtxt` refused, line by line: raise naming the first bad
    line/column, else return the cleaned data lines and their file line numbers (lines that
    loadtxt trips on but that hold no data, e.g. whitespace only, are dropped)."""
    body = text[body_start:]
    kept: list[str] = []
    numbers: list[int] = []
    for off, raw in enumerate(body.split("\n")):
        line = _strip_comment(raw.replace("\r", ""))
        if not line:
            continue
        ln = first_line + off
        parse_cells(line, names, delim, f"{source}:{ln}")
        kept.append(line)
        numbers.append(ln)
    return kept, numbers


def parse_cells(line: str, names: list[str], delim: str, where: str) -> list[float]:
    """The numbers of one CSV data line (comment stripped) with ``names`` columns; raises
    `PathFileError` naming ``where`` (``source:LINE``) and the column of a bad cell."""
    cells = line.split(delim)
    ncol = len(names)
    if len(cells) != ncol:
        raise PathFileError(
            f"{len(cells)} cells but the header has {ncol} columns", where=where,
            fix=f"give one value per column ({delim.join(names)}), separated by '{delim}'")
    try:
        return [float(c.strip().strip('"')) for c in cells]
    except ValueError:
        pass
    for c, raw in enumerate(cells):
        cell = raw.strip()
        try:
            float(cell.strip('"'))
        except ValueError:
            hint = "write a number with '.' as the decimal separator"
            if cell == "":
                what = "empty cell"
            elif delim == ";" and re.fullmatch(r"[-+]?\d+,\d*([eE][-+]?\d+)?", cell):
                what = f"'{cell}' uses a decimal comma"
            else:
                what = f"'{cell}' is not a number"
            raise PathFileError(what, where=f"{where}, column {names[c]}", fix=hint) from None
    raise AssertionError("unreachable")  # pragma: no cover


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


def parse_csv_text(text: str, source: str, *, units: str = "m", angles: str = "rad",
                   fc: float = 500.0) -> PosePath:
    """Parse a CSV pose table.

    Header (case-insensitive, spaces ignored): x,y,z [m] plus exactly one orientation form,
    rx,ry,rz (UR rotation vector) | qx,qy,qz,qw | roll,pitch,yaw (UR RPY, extrinsic X-Y-Z) |
    r11..r33 (row-major matrix), and an optional t [s]; without t the samples are 1/fc apart
    from 0. Delimiter ',' or ';' (or tab) sniffed from the header; '#' comments; blank lines,
    BOM and CRLF accepted. ``units="mm"`` divides x,y,z by 1000; ``angles="deg"`` converts
    rx..rz / roll..yaw. Raises `PathFileError` naming ``source:LINE`` and the column.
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
    delim, names, idx, form = _parse_header(header, hwhere)
    body_start, first = min(pos, n), line_no + 1

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "input contained no data"
        try:
            # bytes, not a StringIO of the body: StringIO holds 4 bytes per character
            raw = io.BytesIO(text.encode("utf-8"))
            raw.seek(len(text[:body_start].encode("utf-8")))
            data = np.loadtxt(raw, delimiter=delim, comments="#", dtype=float, ndmin=2,
                              quotechar='"', encoding="utf-8")
            del raw
            numbers = None
        except ValueError:
            data = None
        if data is None or (data.shape[0] and data.shape[1] != len(names)):
            kept, numbers = _slow_scan(text, body_start, first, names, delim, source)
            data = np.loadtxt(kept, delimiter=delim, comments=None, dtype=float, ndmin=2,
                              quotechar='"') if kept else np.zeros((0, len(names)))
    if data.shape[0] == 0:
        raise PathFileError("header only: no data rows", where=hwhere,
                            fix="add one row per pose below the header")
    lines = _Lines(text, body_start, first, data.shape[0], numbers)
    return _build_path(data, names, idx, form, lines, source, units, angles, fc)


def _build_path(data: F, names: list[str], idx: dict[str, int], form: str, lines: _Lines,
                source: str, units: str, angles: str, fc: float, far_where: str | None = None
                ) -> PosePath:
    """Poses and times from the parsed table (finite cells, orientation, monotonic t).
    ``far_where``: where to place the "farther than 5 m" refusal (default: the source)."""
    bad = ~np.isfinite(data)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise PathFileError(f"{float(data[r, c])!r} is not a finite number",
                            where=f"{source}:{lines[int(r)]}, column {names[c]}",
                            fix="every cell must be a finite number")

    notes: list[str] = []
    N = data.shape[0]
    pcols = [idx[k] for k in _POSITION]
    ocols = [idx[k] for k in ORIENTATION_COLUMNS[form]]
    scale = 1e-3 if units == "mm" else None
    ang = math.pi / 180.0 if angles == "deg" else 1.0
    blocks = [(a, min(a + _POSE_BLOCK, N)) for a in range(0, N, _POSE_BLOCK)]
    R = None  # rotvec, rpy: converted block by block below (bounded memory on long files)
    if form == "rotvec":
        for a, b in blocks:
            with np.errstate(over="ignore", invalid="ignore"):
                norm = np.sqrt(np.sum((data[a:b, ocols] * ang) ** 2, axis=1))
            big = ~(norm <= MAX_ROTVEC)
            if big.any():
                r = int(np.argmax(big))
                c = int(np.argmax(np.abs(data[a + r, ocols])))
                raise PathFileError(f"rotation vector of norm {float(norm[r]):g} rad is not a "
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
        check_times(t, lines, source)
        t_given = True
    else:
        t = np.arange(N, dtype=float) / float(fc)
        t_given = False

    def positions(a: int, b: int) -> F:
        p = data[a:b, pcols]
        return p if scale is None else p * scale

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
    return PosePath(T=T, t=t, source=source, t_given=t_given, notes=tuple(notes))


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
    norm = np.linalg.norm(q, axis=1)
    zero = norm < _QUAT_ZERO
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
    if not math.isfinite(x):
        raise PathFileError(f"{v} is not a finite number", where=ctx.where(key))
    return x


def _vec(v: Any, ctx: _Ctx, key: str, scale: float = 1.0) -> F:
    a = np.asarray(v, dtype=float) * scale
    if not np.all(np.isfinite(a)):
        raise PathFileError("not a finite number", where=ctx.where(key),
                            fix="use finite numbers (no .nan / .inf)")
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
    import yaml

    from .schemas import validate

    src = str(path)
    text = _read_text(path)
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        loc = f"{src}:{mark.line + 1}" if mark else src
        prob = getattr(e, "problem", None) or "syntax error"
        raise PathFileError(f"not valid YAML: {prob}", where=loc,
                            fix="check indentation, colons and brackets") from None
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
