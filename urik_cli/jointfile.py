"""The ``joints.csv`` format of an output folder: its header and event kinds (defined here
only), and its reader (with ``report.json`` beside it). The writer is
`report.joints_csv_chunks` / `report.joints_csv_rows`."""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .cells import is_number
from .errors import InputError

__all__ = ["HEADER", "EVENT_KINDS", "JointFile", "read_joint_file", "read_report",
           "robot_from_report", "check_binding"]

#: The exact header line of ``joints.csv``.
HEADER = "step,t,q1,q2,q3,q4,q5,q6,i,j,k,P1,P2,P3,event"
COLUMNS = tuple(HEADER.split(","))
#: The header with --retime: a column ``s`` (path position, input-row units) after ``t``.
HEADER_S = HEADER.replace("step,t,", "step,t,s,", 1)
#: Event kinds a row may carry, in the order a cell lists them (``|``-joined ``event`` column);
#: ``deviated`` is added by the pipeline (``--max-deviation``), the others by `report.analyse`.
EVENT_KINDS = ("singular_enter", "singular_leave", "branch_switch", "fourbar", "unreachable",
               "jump", "speed_limit", "accel_limit", "joint_limit", "deviated")
_N_NUM = 14  # step .. P3


@dataclass(frozen=True, eq=False)
class JointFile:
    """One joint trajectory sampled at the control rate.

    q: joint targets [rad], shape (N, 6). t: time [s], shape (N,). indices: branch (i, j, k)
    per row, shape (N, 3), entries in {-1, 1}. P: factors P1..P3 per row, shape (N, 3) (empty
    when not read from a file). events: the ``event`` text per row ("" or
    ``|``-joined kinds), length N. steps: the ``step`` column, shape (N,) (kept through
    decimation so that messages name the original row). report: ``report.json`` or None.
    path: the ``joints.csv`` read (or a label for an in-memory trajectory).
    """

    q: np.ndarray
    t: np.ndarray
    indices: np.ndarray
    events: list[str]
    report: dict[str, Any] | None
    path: Path
    steps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    P: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    #: SHA-256 (hex) of the joints.csv bytes read ("" for an in-memory trajectory).
    sha256: str = ""
    #: path position per row in input-row units (the ``s`` column of `urik solve --retime`),
    #: else None.
    s: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.q.shape[0]
        if self.q.ndim != 2 or self.q.shape[1] != 6:
            raise ValueError(f"q must have shape (N, 6), got {self.q.shape}")
        if self.steps.shape[0] != n:
            object.__setattr__(self, "steps", np.arange(n, dtype=np.int64))
        if self.t.shape != (n,) or self.indices.shape != (n, 3) or len(self.events) != n:
            raise ValueError("t, indices and events must have one entry per row of q")

    @property
    def n(self) -> int:
        """Number of rows."""
        return int(self.q.shape[0])

    def line_of(self, row: int) -> int:
        """1-based line of ``row`` in joints.csv (line 1 is the header)."""
        return int(self.steps[row]) + 2


_MAX_REPORT = 1 << 29  # bytes: a report lists events, ~100 bytes each


class _DuplicateKey(Exception):
    pass


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _DuplicateKey(k)
        out[k] = v
    return out


def read_report(path: str | Path) -> dict[str, Any] | None:
    """``report.json`` as a dict, or None when the file does not exist."""
    from .yamlfile import read_text_file

    p = Path(path)
    if not p.exists():
        return None
    text = read_text_file(p, InputError, max_bytes=_MAX_REPORT, what="report.json")
    try:
        doc = json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as e:
        raise InputError(f"not valid JSON: {e.msg}", where=f"{p}:{e.lineno}:{e.colno}",
                         fix="re-run `urik solve` to rewrite the report") from None
    except RecursionError:
        raise InputError("nested too deeply to be a report", where=str(p),
                         fix="re-run `urik solve` to rewrite the report") from None
    except _DuplicateKey as e:
        raise InputError(f"key '{e.args[0]}' given twice", where=str(p),
                         fix="re-run `urik solve` to rewrite the report (JSON would silently "
                             "take the last)") from None
    if not isinstance(doc, dict):
        raise InputError("report must be a JSON object", where=str(p))
    _check_report(doc, p)
    return doc


def _check_report(doc: dict[str, Any], p: Path) -> None:
    """Type checks of the report keys the exporter relies on (the rest is the solver's)."""
    def bad(key: str, want: str) -> InputError:
        return InputError(f"'{key}' must be {want}, got {doc[key]!r}", where=f"{p}: {key}",
                          fix="re-run `urik solve` to rewrite the report")

    if "robot" in doc and not isinstance(doc["robot"], str):
        raise bad("robot", "a robot name")
    if "fc" in doc:
        fc = doc["fc"]
        if isinstance(fc, bool) or not isinstance(fc, (int, float)) or not (
                math.isfinite(fc) and fc > 0):
            raise bad("fc", "a positive number [Hz]")
    if "ok" in doc and not isinstance(doc["ok"], bool):
        raise bad("ok", "true or false")
    for key in ("events", "unreachable"):
        if key in doc and not isinstance(doc[key], list):
            raise bad(key, "a list")
    if "step_margin" in doc:
        m = doc["step_margin"]
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not (0 <= m < 1):
            raise bad("step_margin", "a number in [0, 1)")


def read_joint_file(path: str | Path) -> JointFile:
    """Read ``joints.csv`` (and ``report.json`` from the same folder, if present).

    Read in blocks of lines (bounded memory on long trajectories): numeric columns go through
    ``np.loadtxt``; only when a block fails is it rescanned line by line to name the bad line
    and column. Rejects with :class:`InputError`: a wrong header, a wrong column count,
    non-numbers, NaN/inf (naming row and joint), steps not 0..N-1, t not increasing, branch
    indices not ±1, unknown events.
    """
    p = Path(path)
    try:
        f = p.open("rb")
    except OSError as e:
        raise InputError(f"cannot read joint file: {e.strerror}", where=str(p),
                         fix="give the joints.csv written by `urik solve`") from None
    import hashlib

    parts: list[tuple[np.ndarray, ...]] = []
    events: list[str] = []
    digest = hashlib.sha256()
    with f:
        first = f.readline(_MAX_LINE)
        digest.update(first)
        if b"\0" in first:
            raise InputError("binary data (NUL byte in line 1), not a joints.csv", where=str(p),
                             fix="give the joints.csv written by `urik solve`")
        head = _ascii(p, [_strip_eol(first)], 1)[0]
        if head not in (HEADER, HEADER_S):
            raise InputError(f"header is {head[:80]!r}", where=f"{p}:1",
                             fix=f"the first line must be exactly {HEADER}")
        with_s = head == HEADER_S
        n = 0
        t_prev = None
        s_parts: list[np.ndarray] = []
        for lines in _line_blocks(f, p, digest):
            if with_s:  # the s column traces rows to the input path (--retime)
                s_parts.append(_third_column(p, lines, n + 2))
                lines = [_drop_third(ln) for ln in lines]
            num, ev = _parse_block(p, lines, n + 2)
            _check_rows(p, num, ev, n, t_prev)
            parts.append((num[:, 1].copy(), num[:, 2:8].copy(), num[:, 8:11].astype(np.int64),
                          num[:, 0].astype(np.int64), num[:, 11:14].copy()))
            events += ev
            n += num.shape[0]
            t_prev = float(num[-1, 1])
    if not parts:
        raise InputError("no joint rows after the header", where=f"{p}:2")
    t, q, ind, steps, P = (np.concatenate(c) for c in zip(*parts, strict=True))
    report = read_report(p.parent / "report.json")
    s_col = np.concatenate(s_parts) if with_s else None
    if s_col is not None and s_col.shape != t.shape:
        s_col = None  # (blank lines: the trace column is informative only)
    return JointFile(q=q, t=t, indices=ind, events=events, report=report, path=p, steps=steps,
                     P=P, sha256=digest.hexdigest(), s=s_col)


_BLOCK_BYTES = 4 << 20  # bytes per block of `read_joint_file`: ~20,000 joints.csv rows
_MAX_LINE = 1 << 12  # a joints.csv row is ~200 bytes


def _line_blocks(f: Any, p: Path, digest: Any = None):
    """Blocks of lines (line ends stripped) of the rest of ``f``, read ``_BLOCK_BYTES`` at a
    time: memory stays bounded whatever the file holds (a line longer than ``_MAX_LINE`` is
    an error naming it). ``digest.update`` sees every byte read."""
    carry = b""
    line = 2
    while True:
        buf = f.read(_BLOCK_BYTES)
        if digest is not None:
            digest.update(buf)
        if not buf:
            if carry:
                yield [_strip_eol(carry)]
            return
        buf = carry + buf
        cut = buf.rfind(b"\n")
        if cut < 0:
            carry = buf
        else:
            lines = [ln[:-1] if ln.endswith(b"\r") else ln for ln in buf[:cut].split(b"\n")]
            carry = buf[cut + 1:]
            line += len(lines)
            yield lines
        if len(carry) > _MAX_LINE:
            raise InputError(f"line longer than {_MAX_LINE:,} bytes", where=f"{p}:{line}",
                             fix="give the joints.csv written by `urik solve`")


def _third_column(p: Path, lines: list[bytes], first_line: int) -> np.ndarray:
    """The ``s`` column (third field) of a block of joints.csv lines, as floats."""
    out = []
    for k, ln in enumerate(lines):
        if not ln.strip():
            continue
        cell = ln.split(b",", 3)[2] if ln.count(b",") >= 3 else b""
        try:
            v = float(cell)
        except ValueError:
            raise InputError(f"s = {cell[:30].decode('ascii', 'replace')!r} is not a number",
                             where=f"{p}:{first_line + k}, column 3 (s)",
                             fix="give the joints.csv written by `urik solve --retime`") from None
        if not np.isfinite(v):
            raise InputError(f"s = {v!r} is not a finite number",
                             where=f"{p}:{first_line + k}, column 3 (s)")
        out.append(v)
    return np.array(out, dtype=float)


def _drop_third(line: bytes) -> bytes:
    """A joints.csv line without its third field (``s``)."""
    a = line.find(b",", line.find(b",") + 1)
    b = line.find(b",", a + 1)
    return line if a < 0 or b < 0 else line[:a] + line[b:]


def _strip_eol(line: bytes) -> bytes:
    if line.endswith(b"\r\n"):
        return line[:-2]
    return line[:-1] if line.endswith(b"\n") else line


def _ascii(p: Path, lines: list[bytes], first_line: int) -> list[str]:
    """Lines as text; a non-ASCII byte is an error naming its line."""
    blob = b"\n".join(lines)
    if not blob.isascii():
        bad = next(r for r, ln in enumerate(lines) if not ln.isascii())
        raise InputError("non-ASCII byte", where=f"{p}:{first_line + bad}")
    return blob.decode("ascii").split("\n")


def _parse_block(p: Path, lines: list[bytes], first_line: int) -> tuple[np.ndarray, list[str]]:
    """Numbers (n, 14) and event texts of a block of joints.csv lines (line ends stripped)."""
    blob = b"\n".join(lines)
    if blob.isascii() and all(ln.count(b",") == _N_NUM for ln in lines):
        try:
            num = np.loadtxt(io.BytesIO(blob), delimiter=",", usecols=range(_N_NUM),
                             dtype=np.float64, ndmin=2, comments=None, encoding="ascii")
        except ValueError:
            num = None
        if num is not None and num.shape[0] == len(lines):
            events = [""] * len(lines)  # most rows have none: decode only the others
            for r, ln in enumerate(lines):
                if not ln.endswith(b","):
                    events[r] = ln[ln.rfind(b",") + 1:].decode("ascii")
            return num, events
    _scan_for_error(p, _ascii(p, lines, first_line), first_line)
    raise InputError("cannot parse the joint rows", where=str(p))  # pragma: no cover


def _scan_for_error(p: Path, lines: list[str], first_line: int) -> None:
    """Slow path: find the first bad line/column and raise naming it."""
    for ln_no, ln in enumerate(lines, start=first_line):
        cells = ln.split(",")
        if len(cells) != len(COLUMNS):
            raise InputError(f"{len(cells)} columns, expected {len(COLUMNS)}",
                             where=f"{p}:{ln_no}", fix=f"columns are {HEADER}")
        pairs = zip(COLUMNS[:_N_NUM], cells[:_N_NUM], strict=True)
        for c, (name, cell) in enumerate(pairs, start=1):
            if not is_number(cell):
                raise InputError(f"{name} = {cell[:40]!r} is not a number",
                                 where=f"{p}:{ln_no}, column {c} ({name})",
                                 fix="joints.csv holds plain ASCII decimal numbers: re-run "
                                     "`urik solve`")


def _check_rows(p: Path, num: np.ndarray, events: list[str], first: int = 0,
                t_prev: float | None = None) -> None:
    """Checks of rows ``first`` .. of joints.csv (``t_prev``: t of the row before them)."""
    n = num.shape[0]
    bad = ~np.isfinite(num)
    if bad.any():
        r, c = (int(v) for v in np.argwhere(bad)[0])
        name = COLUMNS[c]
        what = f"{name} is {float(num[r, c])!r}"
        if 2 <= c < 8:
            what = f"joint {name} is {float(num[r, c])!r} (not a finite angle)"
        raise InputError(what, where=f"{p}:{first + r + 2}, column {c + 1} ({name})",
                         fix="joints.csv must hold finite values only: re-run `urik solve`")
    steps = num[:, 0]
    wrong = np.flatnonzero(steps != np.arange(first, first + n))
    if wrong.size:
        r = int(wrong[0])
        raise InputError(f"step is {float(steps[r])!r}, expected {first + r}",
                         where=f"{p}:{first + r + 2}, column 1 (step)",
                         fix="steps must count 0, 1, 2, ... without gaps")
    t = num[:, 1] if t_prev is None else np.concatenate([[t_prev], num[:, 1]])
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        r = int(back[0]) + (1 if t_prev is None else 0)  # row in this block
        before = num[r - 1, 1] if r > 0 else t_prev
        raise InputError(f"t = {float(num[r, 1])!r} does not increase from {float(before)!r}",
                         where=f"{p}:{first + r + 2}, column 2 (t)")
    ijk = num[:, 8:11]
    off = np.argwhere(np.abs(ijk) != 1)
    if off.size:
        r, c = (int(v) for v in off[0])
        raise InputError(f"{COLUMNS[8 + c]} = {float(ijk[r, c])!r}, expected -1 or 1",
                         where=f"{p}:{first + r + 2}, column {9 + c} ({COLUMNS[8 + c]})")
    for r in (i for i, e in enumerate(events) if e):
        for kind in events[r].split("|"):
            if kind not in EVENT_KINDS:
                raise InputError(f"unknown event {kind!r}",
                                 where=f"{p}:{first + r + 2}, column 15 (event)",
                                 fix=f"events are {', '.join(sorted(EVENT_KINDS))}")


# --------------------------------------------------------------------------------------------
# what report.json binds: the joints.csv beside it and the robot model it was solved for


def check_binding(jf: JointFile, where: str) -> None:
    """Refuse (``SafetyError``) a joints.csv that is not the one its report was written with:
    the report's ``joints_csv`` rows and SHA-256 (and ``steps``) must be this file's."""
    from .errors import SafetyError

    rep = jf.report
    if rep is None:
        return
    fix = "re-solve the path (urik solve) and export that output, joints.csv unedited"
    b = rep.get("joints_csv")
    if not isinstance(b, dict) or not isinstance(b.get("sha256"), str) \
            or isinstance(b.get("rows"), bool) or not isinstance(b.get("rows"), int):
        raise SafetyError("the report does not bind its joints.csv (no joints_csv rows and "
                          "sha256: written by an older urik, or edited)",
                          where=f"{where}: joints_csv", fix=fix)
    if b["rows"] != jf.n or rep.get("steps", jf.n) != jf.n:
        raise SafetyError(f"{jf.path.name} has {jf.n} rows but the report was written for "
                          f"{b['rows']} (steps {rep.get('steps')!r})",
                          where=f"{where}: joints_csv.rows", fix=fix)
    if jf.sha256 and b["sha256"] != jf.sha256:
        raise SafetyError(f"{jf.path.name} has SHA-256 {jf.sha256[:16]}... but the report was "
                          f"written for {b['sha256'][:16]}...: joints.csv changed after "
                          "urik solve", where=f"{where}: joints_csv.sha256", fix=fix)


def robot_from_report(doc: dict[str, Any], where: str, *, strict: bool = True):
    """The robot a report was solved for, from its ``robot_model`` (DH, limits, SHA-256).

    Refused (``InputError``): a model missing or not a valid arm (implausible limits included),
    a SHA-256 that does not match its parameters (an edited report), a model named like a
    built-in robot with other parameters, a top-level ``robot`` other than the model's name.
    ``strict=False`` (figures only) accepts a report without ``robot_model``: the built-in
    named by ``robot``, or ``robot_dh`` with default limits."""
    from .errors import RobotError
    from .robots import BUILTIN, Robot, builtin_key

    fix = "re-run `urik solve` to rewrite report.json"
    name = doc.get("robot")
    model = doc.get("robot_model")
    if model is None and not strict:
        if not isinstance(name, str) or not name:
            raise InputError("no robot name", where=f"{where}: robot", fix=fix)
        key = builtin_key(name)
        if key is not None:
            return BUILTIN[key] if BUILTIN[key].name == name else _renamed(BUILTIN[key], name)
        dh = doc.get("robot_dh")
        if not isinstance(dh, dict):
            raise InputError(f"robot '{name}' is not built in and robot_dh is missing",
                             where=f"{where}: robot_dh", fix=fix)
        model = {"name": name, "dh": dh}
    if not isinstance(model, dict):
        raise InputError("the report names no robot model (robot_model missing: written by an "
                         "older urik, or edited)", where=f"{where}: robot_model", fix=fix)
    dh = model.get("dh")
    try:
        if not isinstance(dh, dict):
            raise TypeError("dh is not a mapping")
        kw = {k: _six(model[k], f"robot_model.{k}") for k in
              ("q_min", "q_max", "qdot_max", "qddot_max") if k in model or strict}
        robot = Robot(str(model.get("name", name)),
                      *(_num(dh.get(k), f"robot_model.dh.{k}") for k in
                        ("d1", "a2", "a3", "d4", "d5", "d6")), **kw)
    except KeyError as e:
        raise InputError(f"robot_model has no {e.args[0]}", where=f"{where}: robot_model",
                         fix=fix) from None
    except (TypeError, ValueError) as e:
        raise InputError(f"robot_model is not a robot: {e}", where=f"{where}: robot_model",
                         fix=fix) from None
    except RobotError as e:
        key = (e.where or "").split(": ", 1)[-1].removeprefix("limits.")
        raise InputError(e.what, where=f"{where}: robot_model.{key}", fix=fix) from None
    if not strict:
        return robot
    if model.get("sha256") != robot.model()["sha256"]:
        raise InputError("robot_model's SHA-256 is not the SHA-256 of its parameters: the "
                         "report was edited", where=f"{where}: robot_model.sha256", fix=fix)
    if name != robot.name:
        raise InputError(f"robot is {name!r} but robot_model is {robot.name!r}",
                         where=f"{where}: robot", fix=fix)
    key = builtin_key(robot.name)
    if key is not None:
        diff = robot.differs_from(BUILTIN[key])
        if diff:
            raise InputError(f"the report's robot '{robot.name}' is not the built-in {key}: "
                             f"{', '.join(diff[:4])} differ", where=f"{where}: robot_model",
                             fix="export with the robot file it was solved for, renamed "
                                 "(e.g. my_" + key + "), and re-solve")
    return robot


def _renamed(robot, name: str):
    from dataclasses import replace

    return replace(robot, name=name)


def _num(v: Any, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{key} = {v!r} is not a finite number")
    return float(v)


def _six(v: Any, key: str) -> tuple[float, ...]:
    if not isinstance(v, list) or len(v) != 6:
        raise ValueError(f"{key} must be 6 numbers")
    return tuple(_num(x, f"{key}[{h}]") for h, x in enumerate(v))
