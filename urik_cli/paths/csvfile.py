"""Header-driven CSV pose tables, read into a `PosePath`.

Rows are parsed by numpy's C parser (`np.loadtxt`); only when that fails does a slow scan
run (`csvrows`), whose sole job is to name the first bad line and column. Line numbers in every
message are file line numbers (1-based, counting the header, comments and blank lines):
``file.csv:LINE``."""

from __future__ import annotations

import io
import math
import re
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import defaults
from ..errors import OptionError, PathFileError, opt
from ..rotations import (
    orthonormalize,
    quat_to_matrix,
    rotvec_to_matrix,
    rotvec_to_rows,
    rpy_to_matrix,
)
from .csvheader import _POSITION, ORIENTATION_COLUMNS, CsvHeader, _accepted, parse_header
from .csvrows import (
    _Lines,
    _refuse_binary,
    _scan_file,
    _slow_scan,
    _strip_comment,
    check_times,
    text_columns,
)
from .directives import _directives
from .poseliteral import _is_pose_literal, _pose_literal_lines, _refuse_script_line
from .posepath import (
    FAR_LIMIT,
    MAX_POSITION,
    MAX_ROTVEC,
    ORTHO_REFUSE,
    F,
    PosePath,
    _refuse_base_metres,
    _refuse_mm,
    matrix_rule,
    quat_norm_rule,
)
from .roscolumns import exact_times, frame_of, frame_rule

#: Above this size a CSV is parsed straight from its bytes (no decoded copy of the text held).
_BIG_CSV = 4 << 20
_HEAD_BYTES = 1 << 16  # the header of a large CSV must lie in its first 64 KiB (else: text path)
#: Rows per block when rotations are converted (bounds the temporaries on long files).
_POSE_BLOCK = 8192


def read_csv_path(path: str | Path, *, units: str = defaults.UNITS,
                  angles: str = defaults.ANGLES, fc: float = defaults.FC,
                  strict: bool = False, origin: tuple[float, float, float] | None = None
                  ) -> PosePath:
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
                              strict=strict, origin=origin)
    _check_options(units, angles, fc)
    got = _csv_from_bytes(p, str(path), units, angles, fc, strict, origin)
    if got is not None:
        return got
    return parse_csv_text(_read_text(path), str(path), units=units, angles=angles, fc=fc,
                          strict=strict, origin=origin)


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


#: The first line Excel writes (and reads) to name a CSV's delimiter: ``sep=;``. Skipped; the
#: header's delimiter is sniffed as always.
_EXCEL_SEP = re.compile(r"^sep=.$")


def _find_header(buf: str | bytes, pos: int) -> tuple[str | None, int, int]:
    """The first line of ``buf`` from offset ``pos`` that is not blank, a comment or Excel's
    ``sep=`` line: (header text or None, its 1-based line number, offset just after it). Bytes
    are decoded line by line (UnicodeDecodeError propagates)."""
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
        if cand and not _EXCEL_SEP.match(cand):
            return cand, line_no, pos
    return None, line_no, pos


def _csv_from_bytes(path: Path, source: str, units: str, angles: str, fc: float,
                    strict: bool = False, origin: tuple[float, float, float] | None = None
                    ) -> PosePath | None:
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
            _refuse_script_line(header, f"{source}:{line_no}")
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
    _refuse_degrees(data, h, angles, source)
    return _build_path(data, h, lines, source, units, angles, fc, meta, origin=origin)


def _check_options(units: str, angles: str, fc: float) -> None:
    if units not in ("m", "mm"):
        raise OptionError(f"units must be 'm' or 'mm', got {units!r}", where=opt("units"))
    if angles not in ("rad", "deg"):
        raise OptionError(f"angles must be 'rad' or 'deg', got {angles!r}", where=opt("angles"))
    if not (isinstance(fc, (int, float)) and math.isfinite(fc) and fc > 0):
        raise OptionError(f"fc must be a positive rate in Hz, got {fc!r}", where=opt("fc"))


def parse_csv_text(text: str, source: str, *, units: str = defaults.UNITS,
                   angles: str = defaults.ANGLES, fc: float = defaults.FC,
                   strict: bool = False, origin: tuple[float, float, float] | None = None
                   ) -> PosePath:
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
    roll..yaw. ``origin`` [m]: the robot base's position in the file's frame (``base``), from
    which the millimetre guess measures (default: the file's origin). Raises `PathFileError`
    naming ``source:LINE`` and the column.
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
    _refuse_script_line(header, hwhere)
    if _is_pose_literal(header):
        data, numbers = _pose_literal_lines(text, source)
        cols = ("x", "y", "z", "rx", "ry", "rz")
        h = CsvHeader(delim=",", names=cols, idx={k: c for c, k in enumerate(cols)},
                      form="rotvec", use=tuple(range(6)),
                      notes=("pose literals p[x, y, z, rx, ry, rz]: no times, samples 1/fc "
                             "apart",))
        lines = _Lines(text, 0, 1, data.shape[0], numbers)
        _refuse_degrees(data, h, angles, source)
        return _build_path(data, h, lines, source, units, angles, fc, meta, origin=origin)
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
    _refuse_degrees(data, h, angles, source)
    pp = _build_path(data, h, lines, source, units, angles, fc, meta, origin=origin)
    if h.ros is not None and h.ros.special:
        pp = _ros_rows(pp, h, text, body_start, first, lines, source, origin is not None)
    return pp


def _ros_rows(pp: PosePath, h: CsvHeader, text: str, body_start: int, first: int,
              lines: _Lines, source: str, has_base: bool) -> PosePath:
    """A ROS table's times and frame (`roscolumns`): t from the message stamp (else the
    receipt time), exact and from the first row; poses in ``base_link`` turned into the
    controller's Base (Rz(pi): rows x and y negated, exactly)."""
    ros = h.ros
    assert ros is not None
    cols, numbers = text_columns(text, body_start, first, h.delim, ros.special)
    cells = dict(zip(ros.special, cols))
    notes, warns = list(pp.notes), list(pp.warnings)
    t, t_given = pp.t, pp.t_given
    for src, kind in ((ros.stamp, ros.stamp_kind), (ros.receipt, ros.receipt_kind)):
        if not src:
            continue
        names = [h.names[c] for c in src]
        tt = exact_times([cells[c] for c in src], kind, numbers, source, names)
        if src == ros.stamp and ros.receipt and len(tt) > 1 and not tt.any():
            notes.append(f"{source}: every {'+'.join(names)} is the same (unstamped messages): "
                         f"t from {h.names[ros.receipt[0]]}")
            continue
        check_times(tt, lines, source)
        unit = {"ns": "ns", "s": "s", "sec_nsec": "s + ns"}[kind]
        notes.append(f"{source}: t from {'+'.join(names)} [{unit}], relative to the first row")
        t, t_given = tt, True
        break
    T = pp.T
    if ros.frame is not None:
        name = h.names[ros.frame]
        frame = frame_of(cells[ros.frame], numbers, source, name)
        flip, note, warn = frame_rule(frame, name, source, has_base)
        if flip:
            T = T.copy()
            T[:, :2, :] = np.subtract(0.0, T[:, :2, :])  # (0 - v: no negative zeros)
        if note:
            notes.append(f"{source}: {note}")
        if warn:
            warns.append(f"{source}: {warn}")
    return replace(pp, T=T, t=t, t_given=t_given, notes=tuple(notes), warnings=tuple(warns))


def _build_path(data: F, h: CsvHeader, lines: _Lines, source: str, units: str, angles: str,
                fc: float, meta: dict[str, Any] | None = None, far_where: str | None = None,
                origin: tuple[float, float, float] | None = None) -> PosePath:
    """Poses and times from the parsed table (finite cells, orientation, monotonic t).
    ``data`` holds the file columns ``h.use``, in that order; ``meta``: the directives;
    ``far_where``: where to place the "farther than 5 m" refusal (default: the source);
    ``origin`` [m]: the point that refusal measures from (the robot base in a cell frame)."""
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
    recorded_q = None
    if h.start_q is not None:
        recorded_q = tuple(float(v) for v in data[0, [col[c] for c in h.start_q]])
        meta.setdefault("start", {"q": list(recorded_q)})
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
                                    fix=f"rx, ry, rz are axis * angle in radians ({opt('angles')} "
                                        "deg for degrees)")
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
                                fix=f"positions are metres ({opt('units')} mm for millimetres)")
    o = np.zeros(3) if origin is None else np.asarray(origin, dtype=float)
    with np.errstate(over="ignore"):  # a coordinate like 1e200: its norm is inf, refused below
        nearest = min((float(np.min(np.linalg.norm(positions(a, b) - o, axis=1)))
                       for a, b in blocks), default=0.0)
    if nearest > FAR_LIMIT and units == "mm" and h.pos_scale is None and origin is not None:
        with np.errstate(over="ignore"):  # (the base given in metres, read as mm?)
            near_m = min(float(np.min(np.linalg.norm(positions(a, b) - 1000.0 * o, axis=1)))
                         for a, b in blocks)
        if near_m <= FAR_LIMIT:
            _refuse_base_metres(o, f"every pose is farther than {FAR_LIMIT:g} m from it, "
                                   f"nearest {nearest:.4g} m")
    _refuse_mm(nearest, far_where or source, f"{opt('units')} mm")
    conv = rotvec_to_matrix if form == "rotvec" else rpy_to_matrix
    T = np.empty((N, 4, 4))
    T[:, 3, :3] = 0.0
    T[:, 3, 3] = 1.0
    for a, b in blocks:
        T[a:b, :3, 3] = positions(a, b)
        T[a:b, :3, :3] = R[a:b] if R is not None else conv(data[a:b, ocols] * ang)
    return PosePath(T=T, t=t, source=source, t_given=t_given, notes=tuple(notes),
                    robot=meta.get("robot"), tool=meta.get("tool"), start=meta.get("start"),
                    warnings=tuple(f"{source}: {w}" for w in h.warnings),
                    recorded_q=recorded_q)


def _refuse_degrees(data: F, h: CsvHeader, angles: str, source: str) -> None:
    """Refuse a table read in radians whose every orientation is longer than 2 pi: no
    rotation needs that (UR writes |r| <= pi, the other vector of the same rotation is below
    2 pi, roll, pitch and yaw are within pi each); these are degrees read as radians. A file's
    rule (every row): the online stream, row by row, does not apply it. ``data``: the columns
    ``h.use``."""
    form = h.form
    if form not in ("rotvec", "rpy") or data.shape[0] == 0 or (
            h.ang_scale if h.ang_scale is not None else (1.0 if angles == "rad" else 0.0)) != 1.0:
        return
    col = {c: k for k, c in enumerate(h.use)}
    ocols = [col[h.idx[k]] for k in ORIENTATION_COLUMNS[form]]
    shortest = math.inf
    for a in range(0, data.shape[0], _POSE_BLOCK):
        with np.errstate(over="ignore", invalid="ignore"):
            o = data[a:a + _POSE_BLOCK, ocols]
            shortest = min(shortest, float(np.min(np.sqrt(np.sum(o * o, axis=1)))))
    cols = ",".join(ORIENTATION_COLUMNS[form])
    what = "rotation vector" if form == "rotvec" else "roll-pitch-yaw vector"
    c0 = ORIENTATION_COLUMNS[form][0]
    if 2.0 * math.pi < shortest <= MAX_ROTVEC:  # (beyond: `_build_path` names the row)
        raise PathFileError(
            f"every {what} is longer than 2 pi rad (shortest {shortest:.4g}): these look like "
            "degrees", where=f"{source}, columns {cols}",
            fix=f"use {opt('angles')} deg, or name the columns with their unit ({c0} [deg])")
    largest = None if h.ang_scale is not None else _round_angles(data[:, ocols])
    if largest is not None:  # (a unit in the header says what they are)
        raise PathFileError(
            f"every {what} entry is a whole or half number (largest {largest:g}), as hand-written "
            "degrees are and measured or computed radians are not: these look like degrees",
            where=f"{source}, columns {cols}",
            fix=f"use {opt('angles')} deg, or name the columns with their unit ({c0} [deg]; "
                f"{c0} [rad] if they are radians)")


#: `_round_angles`: the largest |entry| from which whole/half numbers look like degrees [rad].
ROUND_ANGLE_MIN = 1.0


def _round_angles(o: F) -> float | None:
    """The largest |entry| of orientation columns ``o`` (N, 3) read as radians, when every entry
    is a multiple of 0.5 and some is at least `ROUND_ANGLE_MIN`, on two rows or more; else None.
    Degrees as people write them (0, 2.5, -5, 90) are such numbers; radians are not, unless
    written by hand without pi (a pendant, a recorder or a program writes ~16 digits, and a
    hand-written radian is 1.57 or 3.1416). This catches degrees that stay below 2 pi, which the
    2 pi rule cannot."""
    if o.shape[0] < 2:
        return None
    a = np.abs(o)
    largest = float(np.max(a)) if a.size else 0.0
    if not (ROUND_ANGLE_MIN <= largest <= MAX_ROTVEC):
        return None
    return largest if bool(np.all(2.0 * a == np.round(2.0 * a))) else None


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
    norm, zero, off = quat_norm_rule(q)
    if zero.any():
        r = int(np.argmax(zero))
        raise PathFileError(f"quaternion of norm {norm[r]:.3g} defines no rotation",
                            where=f"{source}:{lines[r]}, columns qx,qy,qz,qw",
                            fix="give a unit quaternion (x, y, z, w)")
    if off.any():
        rows = np.flatnonzero(off)
        notes.append(f"{source}: {lines.ranges(rows)}: quaternion normalised "
                     f"(norm up to {norm[rows].max():.6g}, down to {norm[rows].min():.6g})")
    return quat_to_matrix(q)


def _matrix(R: F, lines: _Lines, source: str, notes: list[str]) -> F:
    err, bad, fixr = matrix_rule(R)
    if bad.any():
        r = int(np.argmax(bad))
        what = ("rotation matrix is a reflection (det < 0)" if not np.isfinite(err[r]) else
                f"rotation matrix not orthonormal (max |R^T R - I| = {err[r]:.3g} > "
                f"{ORTHO_REFUSE:g})")
        raise PathFileError(what, where=f"{source}:{lines[r]}, columns r11..r33",
                            fix="write a proper rotation matrix (row-major r11,r12,...,r33) "
                                "with enough digits")
    if fixr.any():
        rows = np.flatnonzero(fixr)
        R = R.copy()
        R[rows] = orthonormalize(R[rows])
        notes.append(f"{source}: {lines.ranges(rows)}: rotation re-orthonormalised "
                     f"(SVD; max |R^T R - I| was {err[rows].max():.3g})")
    return R
