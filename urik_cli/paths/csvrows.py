"""A CSV pose table's data lines: cell checks that name the bad line and column, file line
numbers of the data rows (`_Lines`), strictly increasing times."""

from __future__ import annotations

import csv
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..cells import is_number
from ..errors import PathFileError
from .csvheader import CsvHeader
from .posepath import F

#: Longest CSV line read [bytes] (a pose row is ~100).
MAX_LINE = 1 << 16


def _refuse_binary(head: bytes, where: str) -> None:
    nul = head.find(b"\0")
    if nul >= 0:
        raise PathFileError(f"binary data (NUL byte at offset {nul}), not a text path file",
                            where=where, fix="give a UTF-8 CSV pose table or a YAML path spec")


def _strip_comment(line: str) -> str:
    """``line`` without its ``#`` comment (a ``#`` inside a double-quoted cell is text)."""
    i = line.find("#")
    if i >= 0 and '"' in line[:i]:
        inside, i = False, -1
        for k, ch in enumerate(line):
            if ch == '"':
                inside = not inside
            elif ch == "#" and not inside:
                i = k
                break
    return (line if i < 0 else line[:i]).strip()


def _split(line: str, delim: str | None) -> list[str]:
    """The cells of a data line; a double-quoted cell may hold the delimiter (a comment
    column such as ``"pick, slow"``), as spreadsheets write it."""
    if delim is not None and '"' in line:
        return next(csv.reader([line], delimiter=delim, skipinitialspace=True))
    return line.split(delim)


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


def text_columns(text: str, body_start: int, first_line: int, delim: str | None,
                 cols: tuple[int, ...]) -> tuple[list[list[str]], list[int]]:
    """The cells of columns ``cols`` of every data line (the lines `_slow_scan` keeps, whose
    cell counts it checked), one list per column, and the file line numbers of the rows."""
    out: list[list[str]] = [[] for _ in cols]
    numbers: list[int] = []
    for off, raw in enumerate(text[body_start:].split("\n")):
        line = _strip_comment(raw.replace("\r", ""))
        if not line:
            continue
        cells = _split(line, delim)
        for k, c in enumerate(cols):
            out[k].append(cells[c].strip())
        numbers.append(first_line + off)
    return out, numbers


def _check_cells(line: str, ln: int, h: CsvHeader, source: str) -> list[str]:
    return _cells_or_raise(line, h.names, h.delim, h.use, f"{source}:{ln}")


def _cells_or_raise(line: str, names: tuple[str, ...] | list[str], delim: str | None,
                    use: tuple[int, ...] | range, where: str) -> list[str]:
    """The cells of ``line``; raise naming ``where`` (``source:LINE``) and the column when it
    does not hold one cell per header column, or a used column is not a number
    (`cells.is_number`: ASCII decimal numbers only, as numpy's parser reads them)."""
    ncol = len(names)
    cells = [c.strip() for c in _split(line, delim)]
    if len(cells) != ncol:
        sep = "whitespace" if delim is None else f"'{delim}'"
        raise PathFileError(
            f"{len(cells)} cells but the header has {ncol} columns", where=where,
            fix=f"give one value per column ({(delim or ' ').join(names)}), separated by {sep}")
    if ncol > 1 and names[-1] == "" and cells[-1] != "":
        raise PathFileError(f"the last column has no name in the header but holds "
                            f"{cells[-1][:40]!r}", where=f"{where}, column {ncol}",
                            fix="name the column in the header, or leave its cells empty")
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
    cells = _split(line, delim)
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
