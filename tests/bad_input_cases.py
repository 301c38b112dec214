"""The bad-input cases of `urik solve`, defined once for `tests/test_bad_inputs.py` (which checks
them) and `tests/make_bad_inputs_doc.py` (which writes ``docs/bad-inputs.md`` from them).

Every case is a set of small files written into an empty working folder, the arguments after
``urik``, and what must happen: the exit code, words the one-line error must contain (the place
and the fix), and whether ``out/joints.csv`` + ``out/report.json`` are written. File names are
relative and the CLI runs with that folder as cwd, so the printed messages are stable.

`run_cli` calls `urik_cli.cli.main` in-process (the console entry point: it maps `UrikError` to
exit codes and renders the one-line error; `typer.testing.CliRunner` on ``app`` would instead
report every `UrikError` as an uncaught exception with exit code 1).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from urik_cli.rotations import rotvec_to_matrix

__all__ = ["Case", "Result", "CASES", "EXPORT_CASES", "EXPORT_IN", "SAMPLES", "run_cli",
           "run_case", "sample_csv", "message", "error_lines", "OUT"]

SAMPLES = Path(__file__).resolve().parents[1] / "samples"
OUT = "out"
_ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


@dataclass(frozen=True)
class Result:
    """One CLI run: exit code (None when main() raised something other than SystemExit), the
    captured streams (ANSI codes removed), the traceback of such an escape, and the cwd."""

    code: int | None
    stdout: str
    stderr: str
    crash: str | None
    cwd: Path

    @property
    def out_dir(self) -> Path:
        return self.cwd / OUT

    def out_files(self) -> list[str]:
        """Names in ``out/`` (hidden temp files included), sorted; [] when it does not exist."""
        return sorted(p.name for p in self.out_dir.iterdir()) if self.out_dir.is_dir() else []

    def report(self) -> dict:
        return json.loads((self.out_dir / "report.json").read_text(encoding="utf-8"))


def run_cli(args: list[str] | tuple[str, ...], cwd: Path, stdin: bytes | None = None) -> Result:
    """Run ``urik ARGS`` through `urik_cli.cli.main` with cwd = ``cwd``, capturing both streams
    (``stdin``: the bytes standard input holds, else an empty stream)."""
    import sys

    from urik_cli.cli import main

    out, err = io.StringIO(), io.StringIO()
    code: int | None = None
    crash = None
    old = os.getcwd()
    old_stdin = sys.stdin
    sys.stdin = io.TextIOWrapper(io.BytesIO(stdin or b""), encoding="utf-8")
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main(list(args))
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
            except BaseException:  # noqa: BLE001 - an escape is exactly what we look for
                crash = traceback.format_exc()
    finally:
        os.chdir(old)
        sys.stdin = old_stdin
    return Result(code, _ANSI.sub("", out.getvalue()), _ANSI.sub("", err.getvalue()), crash,
                  Path(cwd))


# --------------------------------------------------------------------------- inputs


def sample_csv(name: str = "wrist_arc.csv", rows: int = 60) -> str:
    """A sample CSV cut to its comment lines, header and first ``rows`` data rows."""
    lines = (SAMPLES / name).read_text(encoding="utf-8").splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("t,"))
    return "\n".join(lines[:head + 1 + rows]) + "\n"


def _table(text: str) -> tuple[list[str], np.ndarray]:
    """(header names, data (N, k)) of a CSV text without comments."""
    rows = [ln for ln in text.splitlines() if ln and not ln.startswith("#")]
    return rows[0].split(","), np.array([[float(c) for c in r.split(",")] for r in rows[1:]])


def _csv(names: list[str], data: np.ndarray) -> str:
    return ",".join(names) + "\n" + "".join(
        ",".join(repr(float(v)) for v in row) + "\n" for row in data)




def _with_cell(row: int, col: str, cell: str) -> str:
    """BASE without comments, with data row ``row`` (0-based) column ``col`` replaced."""
    lines = [",".join(_NAMES)] + [",".join(repr(float(v)) for v in r) for r in _DATA]
    cells = lines[row + 1].split(",")
    cells[_NAMES.index(col)] = cell
    lines[row + 1] = ",".join(cells)
    return "\n".join(lines) + "\n"


def _matrix_csv(perturb: float) -> str:
    """BASE as t,x,y,z,r11..r33 with ``perturb`` added to r11 of data row 4 (0-based)."""
    R = rotvec_to_matrix(_DATA[:, 4:7]).reshape(-1, 9)
    R[4, 0] += perturb
    names = ["t", "x", "y", "z"] + [f"r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
    return _csv(names, np.concatenate([_DATA[:, :4], R], axis=1))


def _quat_csv() -> str:
    """BASE as t,x,y,z,qx,qy,qz,qw with an all-zero quaternion on data row 7."""
    from urik_cli.rotations import matrix_to_quat

    q = matrix_to_quat(rotvec_to_matrix(_DATA[:, 4:7]))
    q[7] = 0.0
    return _csv(["t", "x", "y", "z", "qx", "qy", "qz", "qw"],
                np.concatenate([_DATA[:, :4], q], axis=1))


def _scaled(factor: float) -> str:
    d = _DATA.copy()
    d[:, 1:4] *= factor
    return _csv(_NAMES, d)


def _rtde(n: int = 20) -> str:
    """A short ur_rtde recording (ur5e, no TCP offset on the controller): timestamp,
    actual_q_0..5, actual_TCP_pose_0..5."""
    from urik_cli.kinematics import fk
    from urik_cli.paths import pose_rows
    from urik_cli.robots import get_robot

    tau = np.linspace(0.0, 1.0, n)[:, None]
    q = np.array([0.3, -1.4, 1.6, -1.8, -1.5, 0.4]) + 0.002 * tau * tau * (3.0 - 2.0 * tau)
    rows = np.column_stack([100.0 + np.arange(n) * 0.002, q, pose_rows(fk(get_robot("ur5e"), q))])
    head = ["timestamp", *(f"actual_q_{k}" for k in range(6)),
            *(f"actual_TCP_pose_{k}" for k in range(6))]
    return "\n".join([",".join(head), *(",".join(repr(float(v)) for v in r) for r in rows)]) + "\n"


def _degrees() -> str:
    """BASE with its rotation vectors in degrees (the header says nothing)."""
    d = _DATA.copy()
    d[:, 4:7] = np.degrees(d[:, 4:7])
    return _csv(_NAMES, d)


def _small_degrees() -> str:
    """BASE with hand-written tilts in degrees that stay below 2 pi (0, 0.5, ... 5)."""
    d = _DATA.copy()
    d[:, 4:7] = 0.0
    d[:, 5] = np.round(np.linspace(0.0, 5.0, d.shape[0]) * 2.0) / 2.0
    return _csv(_NAMES, d)


def _ros(frames: list[str]) -> str:
    """BASE as a ros2 PoseStamped export (sec, nanosec, frame_id, pose.position/orientation)."""
    from urik_cli.rotations import matrix_to_quat, rotvec_to_matrix

    q = matrix_to_quat(rotvec_to_matrix(_DATA[:, 4:7]))
    head = ["header.stamp.sec", "header.stamp.nanosec", "header.frame_id",
            *(f"pose.position.{c}" for c in "xyz"), *(f"pose.orientation.{c}" for c in "xyzw")]
    rows = []
    for k, (r, qq) in enumerate(zip(_DATA, q)):
        ns = 1_765_000_000_000_000_000 + int(round(r[0] * 1e9))
        rows.append([str(ns // 10**9), str(ns % 10**9), frames[0] if k < 6 else frames[-1],
                     *(repr(float(v)) for v in [*r[1:4], *qq])])
    return "\n".join([",".join(head), *(",".join(r) for r in rows)]) + "\n"


def _partly_out_of_reach() -> str:
    """BASE with two separate runs of poses moved 3 m away (rows 10-14 and 30-31)."""
    d = _DATA.copy()
    d[10:15, 1] = 3.0
    d[30:32, 1] = 3.0
    return _csv(_NAMES, d)


def _all_far(dist: float) -> str:
    d = _DATA.copy()
    d[:, 1] = dist
    return _csv(_NAMES, d)


def _times(row: int, value: float) -> str:
    """BASE with the time of data row ``row`` set to ``value``."""
    d = _DATA.copy()
    d[row, 0] = value
    return _csv(_NAMES, d)


def _spacing(dt: float) -> str:
    d = _DATA.copy()
    d[:, 0] = np.arange(d.shape[0]) * dt
    return _csv(_NAMES, d)


# A short YAML spec: the wrist arc of samples/wrist_arc.yaml over 0.1 s (51 samples).
YAML = """\
robot: ur5e
fc: 500
start: {indices: [1, 1, 1]}
start_pose:
  position: [-0.4919, -0.1831, 0.6737561302169301]
  orientation:
    matrix:
      - [0.0, 1.0, 0.0]
      - [-0.8660254037844386, 0.0, -0.5]
      - [-0.5, 0.0, 0.8660254037844386]
segments:
  - arc:
      centre: [-0.4919, -0.1333, 0.5875]
      axis: [-1.0, 0.0, 0.0]
      angle: -pi/720
      duration: 0.1
"""
# (pi/720 rad in 0.1 s on a cubic law peaks at 6*(pi/720)/0.1^2 = 2.6 rad/s^2, within the
# default qddot_max = pi rad/s^2: the arm starts and ends at rest, so the inputs below fail only
# where their case says.)


def _yaml_csv(text: str) -> str:
    """The CSV (t, x, y, z, rx, ry, rz, full precision) of a YAML path spec, through urik's
    loader."""
    import tempfile

    from urik_cli.paths import pose_rows, read_yaml_path

    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "base.yaml").write_text(text, encoding="utf-8")
        p = read_yaml_path(Path(d) / "base.yaml")
    rows = np.concatenate([p.t[:, None], pose_rows(p.T)], axis=1)
    lines = ["# the wrist arc of samples/wrist_arc.yaml, pi/720 rad in 60 samples",
             "# robot ur5e", "# start indices 1,1,1", "t,x,y,z,rx,ry,rz"]
    lines += [",".join(repr(float(v) + 0.0) for v in r) for r in rows.tolist()]
    return "\n".join(lines) + "\n"


# 60 poses of a short wrist arc from rest to rest (t, x, y, z, rx, ry, rz), reachable; within
# every limit, accelerations included.
BASE = _yaml_csv(YAML.replace("duration: 0.1", "duration: 0.118"))
_NAMES, _DATA = _table(BASE)

ROBOT_OK = """\
name: myarm
dh: {d1: 0.1625, a2: -0.425, a3: -0.3922, d4: 0.1333, d5: 0.0997, d6: 0.0996}
"""


# --------------------------------------------------------------------------- checks


def _no_nan_in_joints(r: Result) -> None:
    text = (r.out_dir / "joints.csv").read_text(encoding="utf-8")
    low = text.lower()
    assert "nan" not in low and "inf" not in low, "non-finite value in joints.csv"
    rows = [ln.split(",") for ln in text.splitlines()[1:]]
    vals = np.array([[float(c) for c in row[1:8]] for row in rows])
    assert np.isfinite(vals).all()


def _unreachable_ranges(expected: list[tuple[int, int]]) -> Callable[[Result], None]:
    def check(r: Result) -> None:
        _no_nan_in_joints(r)
        got = [(u["start"], u["end"]) for u in r.report()["unreachable"]]
        assert got == expected, f"unreachable ranges {got} != {expected}"
    return check


def _report_has(key: str, *words: str) -> Callable[[Result], None]:
    def check(r: Result) -> None:
        items = r.report()[key]
        assert any(all(w in it for w in words) for it in items), \
            f"no report {key} entry with {words}: {items}"
    return check


def _times_as_given(r: Result) -> None:
    text = (r.out_dir / "joints.csv").read_text(encoding="utf-8")
    t = [float(ln.split(",")[1]) for ln in text.splitlines()[1:]]
    np.testing.assert_allclose(t, _DATA[:, 0], rtol=0, atol=1e-15)


def _single_pose(r: Result) -> None:
    _no_nan_in_joints(r)
    text = (r.out_dir / "joints.csv").read_text(encoding="utf-8")
    assert len(text.splitlines()) == 2, "joints.csv must hold the header and one row"


# --------------------------------------------------------------------------- the cases


@dataclass(frozen=True)
class Case:
    """One bad (or awkward) input.

    id: pytest id; title: the table's "input" column; files: name -> text/bytes written in the
    empty cwd (a value None makes a plain file of that name, e.g. to block a folder); args: after
    ``urik``; code: expected exit code; words: substrings the printed message must contain
    (case-sensitive); written: out/joints.csv + out/report.json must exist (else ``out`` must
    not); check: further assertions on the result; bug: the reason of a strict xfail;
    stdin: bytes on standard input (`urik stream`);
    show: which line the table quotes for a solved run: "stderr" (default), "verdict", or a
    report key ("warnings" / "notes") whose entry containing the first word is quoted.
    """

    id: str
    title: str
    files: dict[str, str | bytes | None]
    args: tuple[str, ...]
    code: int
    words: tuple[str, ...] = ()
    written: bool = False
    check: Callable[[Result], None] | None = None
    bug: str | None = None
    show: str = "stderr"
    prepare: Callable[[Path], None] | None = field(default=None, compare=False)
    stdin: bytes | None = None


_NP_REPR = ("paths.parse_csv_text formats the value with !r, so numpy 2 prints "
            "'np.float64(nan)' / 'np.float64(0.001)' in the message instead of the number")
_CLICK = ("cli.main imports `click`, which typer 0.29 no longer installs (it vendors "
          "typer._click): every usage error ends in ModuleNotFoundError, a traceback, exit 1")


def _solve(name: str, *extra: str) -> tuple[str, ...]:
    return ("solve", name, "--out", OUT, "--quiet", *extra)


CASES: list[Case] = [
    # ---- CSV structure
    Case("empty-file", "empty CSV file", {"p.csv": ""}, _solve("p.csv"), 2,
         ("p.csv", "empty file", "t,x,y,z,rx,ry,rz")),
    Case("comments-only", "CSV with only comments and blank lines",
         {"p.csv": "# nothing here\n\n   \n"}, _solve("p.csv"), 2, ("p.csv", "empty file")),
    Case("header-only", "CSV header only, no rows", {"p.csv": "t,x,y,z,rx,ry,rz\n"},
         _solve("p.csv"), 2, ("p.csv:1", "header only", "add one row")),
    Case("no-header", "CSV without a header line", {"p.csv": BASE.split("t,x,y,z,rx,ry,rz\n")[1]},
         _solve("p.csv"), 2, ("p.csv:1", "numbers, not column names", "t,x,y,z,rx,ry,rz")),
    Case("unknown-column", "unknown column `speed` with `--strict`",
         {"p.csv": "t,x,y,z,rx,ry,rz,speed\n0,0.4,0.1,0.4,3.1,0,0,1\n"},
         _solve("p.csv", "--strict"), 2,
         ("p.csv:1", "'speed'", "rx,ry,rz", "qx,qy,qz,qw", "roll,pitch,yaw", "r11")),
    Case("missing-column", "missing column `z`",
         {"p.csv": "t,x,y,rx,ry,rz\n0,0.4,0.1,3.1,0,0\n"}, _solve("p.csv"), 2,
         ("p.csv:1", "missing column z", "x,y,z")),
    Case("missing-orientation-column", "orientation form incomplete (`rz` missing)",
         {"p.csv": "t,x,y,z,rx,ry\n0,0.4,0.1,0.4,3.1,0\n"}, _solve("p.csv"), 2,
         ("p.csv:1", "missing column rz")),
    Case("no-orientation", "no orientation columns at all",
         {"p.csv": "t,x,y,z\n0,0.4,0.1,0.4\n"}, _solve("p.csv"), 2,
         ("p.csv:1", "no orientation columns", "rx,ry,rz")),
    Case("mixed-orientation", "two orientation forms (rotation vector and quaternion)",
         {"p.csv": "t,x,y,z,rx,ry,rz,qx,qy,qz,qw\n0,0.4,0.1,0.4,3.1,0,0,0,0,0,1\n"},
         _solve("p.csv"), 2, ("p.csv:1", "more than one orientation form", "keep exactly one")),
    Case("duplicate-column", "a column named twice",
         {"p.csv": "t,x,y,z,x,rx,ry,rz\n0,0.4,0.1,0.4,0.4,3.1,0,0\n"}, _solve("p.csv"), 2,
         ("p.csv:1", "'x' appears twice")),
    Case("ragged-row", "a row with one cell too few", {"p.csv": _with_cell(3, "rz", "")
                                                       .replace(",\n", "\n", 1)},
         _solve("p.csv"), 2, ("p.csv:5", "6 cells but the header has 7 columns")),
    Case("non-numeric", "non-numeric cell `abc` (row 3, column y)",
         {"p.csv": _with_cell(2, "y", "abc")}, _solve("p.csv"), 2,
         ("p.csv:4", "column y", "'abc' is not a number", "decimal separator")),
    Case("empty-cell", "empty cell", {"p.csv": _with_cell(5, "z", "")}, _solve("p.csv"), 2,
         ("p.csv:7", "column z", "empty cell")),
    Case("decimal-comma", "`;`-separated file with decimal commas",
         {"p.csv": "t;x;y;z;rx;ry;rz\n0;0,4;0,1;0,4;3,1;0;0\n"}, _solve("p.csv"), 2,
         ("p.csv:2", "decimal comma")),
    Case("nan-cell", "`nan` in a cell", {"p.csv": _with_cell(4, "x", "nan")}, _solve("p.csv"), 2,
         ("p.csv:6", "column x", "nan is not a finite number")),
    Case("inf-cell", "`inf` in a cell", {"p.csv": _with_cell(8, "rx", "-inf")},
         _solve("p.csv"), 2, ("p.csv:10", "column rx", "-inf is not a finite number")),
    Case("huge-rotvec", "rotation vector `rx = 1e200` (overflows to NaN)",
         {"p.csv": _with_cell(3, "rx", "1e200")}, _solve("p.csv"), 2, ("p.csv:5", "rx")),
    Case("not-utf8", "a file that is not UTF-8 (Latin-1 byte)",
         {"p.csv": BASE.replace("# the wrist arc", "# the wrist \xe9rc").encode("latin-1")},
         _solve("p.csv"), 2, ("p.csv", "not UTF-8", "save the file as UTF-8")),
    Case("bom", "UTF-8 BOM before the header", {"p.csv": ("\ufeff" + BASE).encode("utf-8")},
         _solve("p.csv"), 0, written=True, check=_times_as_given, show="verdict"),
    Case("crlf", "CRLF line ends", {"p.csv": BASE.replace("\n", "\r\n").encode("utf-8")},
         _solve("p.csv"), 0, written=True, check=_times_as_given, show="verdict"),
    Case("unknown-suffix", "a path file with an unknown suffix (`.json`)",
         {"p.json": "{}"}, _solve("p.json"), 2, ("p.json", "unknown path file type", ".csv")),
    Case("missing-file", "a path file that does not exist", {}, _solve("nope.csv"), 2,
         ("nope.csv", "file not found")),
    Case("directory", "a folder given as the path file", {"d.csv/x": ""}, _solve("d.csv"), 2,
         ("d.csv", "directory")),
    # ---- orientation values
    Case("matrix-not-orthonormal", "rotation matrix off by 0.01 (row 5)",
         {"p.csv": _matrix_csv(1e-2)}, _solve("p.csv"), 2,
         ("p.csv:6", "r11..r33", "not orthonormal", "0.001")),
    Case("matrix-reorthonormalised", "rotation matrix off by 1e-5 (within tolerance)",
         {"p.csv": _matrix_csv(1e-5)}, _solve("p.csv"), 0, ("re-orthonormalised", "line 6"),
         written=True, check=_report_has("notes", "re-orthonormalised", "line 6"), show="notes"),
    Case("trailing-delimiter", "a ',' at the end of every line (spreadsheet export)",
         {"p.csv": "t,x,y,z,rx,ry,rz,\n0,0.4,0.1,0.4,3.1,0,0,\n0.002,0.4,0.1,0.4,3.1,0,0,\n"},
         _solve("p.csv"), 0, written=True, show="verdict"),
    Case("trailing-delimiter-value", "a value in the unnamed column after a trailing ','",
         {"p.csv": "t,x,y,z,rx,ry,rz,\n0,0.4,0.1,0.4,3.1,0,0,\n0.002,0.4,0.1,0.4,3.1,0,0,5\n"},
         _solve("p.csv"), 2, ("p.csv:3", "column 8", "no name", "'5'")),
    Case("urscript-lines", "URScript `movel(p[...], a=1.2, v=0.25)` lines as a path",
         {"p.txt": "movel(p[0.4, 0.1, 0.4, 3.1, 0, 0], a=1.2, v=0.25)\n"}, _solve("p.txt"), 2,
         ("p.txt:1", "URScript", "YAML path spec")),
    Case("rtde-tool-mismatch", "an RTDE recording solved with a `--tool` it was not made with",
         {"rec.csv": _rtde()}, _solve("rec.csv", "--tool", "0,0,0.1"), 2,
         ("rec.csv", "100.0 mm", "TCP offset", "--tool", "--robot")),
    Case("degrees-as-radians", "rotation vectors in degrees passed as radians",
         {"p.csv": _degrees()}, _solve("p.csv"), 2,
         ("p.csv", "columns rx,ry,rz", "look like degrees", "--angles deg")),
    Case("base-degrees-as-radians", "`--base 0.4,0,0.8,0,90,0` (degrees meant)",
         {"p.csv": BASE}, _solve("p.csv", "--base", "0.4,0,0.8,0,90,0"), 2,
         ("--base", "norm 90", "looks like degrees", "--angles deg")),
    Case("small-degrees-as-radians", "hand-written rotations in degrees below 2 pi (0..5)",
         {"p.csv": _small_degrees()}, _solve("p.csv"), 2,
         ("p.csv", "columns rx,ry,rz", "whole or half number", "--angles deg", "rx [rad]")),
    Case("base-metres-units-mm", "`--units mm --base 1.2,0.35,2.4,...` (metres meant)",
         {"p.csv": _csv(_NAMES, np.column_stack([_DATA[:, :1], _DATA[:, 1:4] * 1000.0
                                                 + [1200.0, 350.0, 2400.0], _DATA[:, 4:]]))},
         _solve("p.csv", "--units", "mm", "--base", "1.2,0.35,2.4,0,0,0"), 2,
         ("--base", "did you give metres?", "1200, 350, 2400")),
    Case("ros-frame-changes", "a ROS PoseStamped export whose frame_id changes at row 7",
         {"p.csv": _ros(["base", "world"])}, _solve("p.csv"), 2,
         ("p.csv:8", "column header.frame_id", "from 'base' to 'world'")),
    Case("ros-base-link-with-base", "a ROS export in base_link given a `--base`",
         {"p.csv": _ros(["base_link"])}, _solve("p.csv", "--base", "0,0,0.8,0,0,0"), 2,
         ("p.csv", "base_link", "drop --base")),
    Case("quaternion-zero", "quaternion of zero norm (row 8)", {"p.csv": _quat_csv()},
         _solve("p.csv"), 2, ("p.csv:9", "qx,qy,qz,qw", "norm 0", "unit quaternion")),
    # ---- positions and times
    Case("millimetres-as-metres", "positions in mm passed as metres",
         {"p.csv": _scaled(1000.0)}, _solve("p.csv"), 2, ("p.csv", "millimetres", "--units mm")),
    Case("millimetres-with-units", "the same file with `--units mm`",
         {"p.csv": _scaled(1000.0)}, _solve("p.csv", "--units", "mm"), 0, written=True,
         show="verdict"),
    Case("all-out-of-reach", "every pose 2.5 m away (metres, not mm)",
         {"p.csv": _all_far(2.5)}, _solve("p.csv"), 2,
         ("p.csv", "within the robot's reach", "check the robot model")),
    Case("t-decreasing", "time going backwards (row 6)",
         {"p.csv": _times(row=5, value=0.001)}, _solve("p.csv"), 2,
         ("p.csv:7", "column t", "decreasing time t = 0.001", "strictly increasing")),
    Case("t-duplicate", "duplicate time (row 2 = row 1)", {"p.csv": _times(row=1, value=0.0)},
         _solve("p.csv"), 2,
         ("p.csv:3", "column t", "duplicate time t = 0.0", "strictly increasing")),
    Case("spacing-vs-fc", "samples 4 ms apart solved with `--fc 500`",
         {"p.csv": _spacing(0.004)}, _solve("p.csv", "--fc", "500"), 0, ("0.004 s apart",),
         written=True, check=_report_has("warnings", "0.004 s apart", "500 Hz"), show="warnings"),
    Case("single-pose", "a single pose", {"p.csv": "\n".join(BASE.splitlines()[:5]) + "\n"},
         _solve("p.csv"), 0, written=True, check=_single_pose, show="verdict"),
    Case("partly-out-of-reach", "rows 10-14 and 30-31 moved out of reach",
         {"p.csv": _partly_out_of_reach()}, _solve("p.csv"), 1, written=True,
         check=_unreachable_ranges([(10, 14), (30, 31)]), show="verdict"),
    # ---- YAML path specs
    Case("yaml-ok", "the short YAML spec these cases mutate", {"p.yaml": YAML},
         _solve("p.yaml"), 0, written=True, show="verdict"),
    Case("yaml-syntax", "YAML syntax error", {"p.yaml": YAML.replace("fc: 500", "fc: [500")},
         _solve("p.yaml"), 2, ("p.yaml:", "not valid YAML")),
    Case("yaml-wrong-type", "YAML `duration: fast` (wrong type)",
         {"p.yaml": YAML.replace("duration: 0.1", "duration: fast")}, _solve("p.yaml"), 2,
         ("p.yaml: segments[0].arc.duration", "not of type 'number'", "path.schema.json")),
    Case("yaml-unknown-key", "YAML unknown key `speed`",
         {"p.yaml": YAML.replace("      duration: 0.1", "      duration: 0.1\n      speed: 2")},
         _solve("p.yaml"), 2, ("p.yaml: segments[0].arc", "'speed'")),
    Case("yaml-missing-field", "YAML arc without `axis`",
         {"p.yaml": YAML.replace("      axis: [-1.0, 0.0, 0.0]\n", "")}, _solve("p.yaml"), 2,
         ("p.yaml: segments[0].arc", "'axis'")),
    Case("yaml-top-list", "YAML whose top level is a list", {"p.yaml": "- 1\n- 2\n"},
         _solve("p.yaml"), 2, ("p.yaml", "mapping")),
    Case("yaml-empty", "empty YAML file", {"p.yaml": ""}, _solve("p.yaml"), 2,
         ("p.yaml", "empty file")),
    Case("yaml-bad-angle", "YAML angle `two pi`",
         {"p.yaml": YAML.replace("angle: -pi/720", "angle: two pi")}, _solve("p.yaml"), 2,
         ("p.yaml: segments[0].arc.angle", "-pi/2")),
    Case("yaml-zero-axis", "YAML arc axis [0, 0, 0]",
         {"p.yaml": YAML.replace("axis: [-1.0, 0.0, 0.0]", "axis: [0, 0, 0]")},
         _solve("p.yaml"), 2, ("p.yaml: segments[0].arc.axis", "zero vector")),
    Case("yaml-nan", "YAML `.nan` in a position",
         {"p.yaml": YAML.replace("position: [-0.4919,", "position: [.nan,")}, _solve("p.yaml"),
         2, ("p.yaml: start_pose.position", "finite")),
    Case("yaml-short-duration", "YAML duration shorter than half a period",
         {"p.yaml": YAML.replace("duration: 0.1", "duration: 0.0001")}, _solve("p.yaml"), 2,
         ("p.yaml: segments[0].arc.duration", "shorter than half a control period")),
    Case("yaml-huge-duration", "YAML duration of 1e15 s (5e17 samples)",
         {"p.yaml": YAML.replace("duration: 0.1", "duration: 1000000000000000.0")},
         _solve("p.yaml"), 2, ("p.yaml: segments[0].arc.duration",)),
    Case("yaml-bad-matrix", "YAML start matrix that is not a rotation",
         {"p.yaml": YAML.replace("[0.0, 1.0, 0.0]", "[0.0, 2.0, 0.0]")}, _solve("p.yaml"), 2,
         ("p.yaml: start_pose.orientation.matrix", "not orthonormal")),
    # ---- robot files
    Case("robot-a1", "robot file with `a1: 0.05` (not UR-like)",
         {"p.csv": BASE, "arm.yaml": ROBOT_OK.replace("d1:", "a1: 0.05, d1:")},
         _solve("p.csv", "--robot-file", "arm.yaml"), 2, ("arm.yaml: dh.a1", "a1 = 0", "UR-like")),
    Case("robot-alpha", "robot file with a wrong twist `alpha`",
         {"p.csv": BASE,
          "arm.yaml": ROBOT_OK.replace("d6: 0.0996}", "d6: 0.0996, alpha: [1.5707963267948966"
                                       ", 0, 0, 1.5707963267948966, 1.5707963267948966, 0]}")},
         _solve("p.csv", "--robot-file", "arm.yaml"), 2, ("arm.yaml: dh.alpha[4]", "alpha5")),
    Case("robot-missing-d4", "robot file without `d4`",
         {"p.csv": BASE, "arm.yaml": ROBOT_OK.replace(" d4: 0.1333,", "")},
         _solve("p.csv", "--robot-file", "arm.yaml"), 2, ("arm.yaml: dh", "'d4'")),
    Case("robot-d6-zero", "robot file with `d6: 0`",
         {"p.csv": BASE, "arm.yaml": ROBOT_OK.replace("d6: 0.0996", "d6: 0")},
         _solve("p.csv", "--robot-file", "arm.yaml"), 2, ("arm.yaml: dh.d6", "d6 = 0")),
    Case("robot-file-missing", "a robot file that does not exist", {"p.csv": BASE},
         _solve("p.csv", "--robot-file", "nope.yaml"), 2, ("nope.yaml",)),
    Case("robot-unknown", "unknown robot `--robot ur99`", {"p.csv": BASE},
         _solve("p.csv", "--robot", "ur99"), 2, ("'ur99'", "ur5e", "--robot-file")),
    # ---- options
    Case("fc-zero", "`--fc 0`", {"p.csv": BASE}, _solve("p.csv", "--fc", "0"), 2,
         ("--fc", "positive")),
    Case("fc-negative", "`--fc -5`", {"p.csv": BASE}, _solve("p.csv", "--fc", "-5"), 2,
         ("--fc", "positive")),
    Case("fc-zero-yaml", "`--fc 0` on a YAML spec", {"p.yaml": YAML},
         _solve("p.yaml", "--fc", "0"), 2, ("--fc", "positive")),
    Case("fc-text", "`--fc fast`", {"p.csv": BASE}, _solve("p.csv", "--fc", "fast"), 2,
         ("--fc",)),
    Case("start-indices-two", "`--start-indices=1,-1` (two values)", {"p.csv": BASE},
         _solve("p.csv", "--start-indices=1,-1"), 2, ("--start-indices", "3 values", "1,-1,1")),
    Case("start-indices-zero", "`--start-indices=1,0,1`", {"p.csv": BASE},
         _solve("p.csv", "--start-indices=1,0,1"), 2, ("--start-indices", "-1/1")),
    Case("start-indices-text", "`--start-indices=up,down,up`", {"p.csv": BASE},
         _solve("p.csv", "--start-indices=up,down,up"), 2, ("--start-indices", "numbers")),
    Case("units-cm", "`--units cm`", {"p.csv": BASE}, _solve("p.csv", "--units", "cm"), 2,
         ("--units", "m or mm")),
    Case("angles-grad", "`--angles grad`", {"p.csv": BASE}, _solve("p.csv", "--angles", "grad"),
         2, ("--angles", "rad or deg")),
    Case("strategy-unknown", "`--strategy best`", {"p.csv": BASE},
         _solve("p.csv", "--strategy", "best"), 2, ("'best'", "switch")),
    Case("tool-two-values", "`--tool 0,0.05`", {"p.csv": BASE}, _solve("p.csv", "--tool", "0,0.05"),
         2, ("--tool", "3 or 6 values")),
    Case("unknown-option", "`--frequency 500` (no such option)", {"p.csv": BASE},
         _solve("p.csv", "--frequency", "500"), 2, ("--frequency",)),
    Case("missing-argument", "`urik solve` without a path file", {}, ("solve",), 2, ("PATHS...",)),
    Case("unknown-command", "`urik sovle p.csv` (misspelt command)", {"p.csv": BASE},
         ("sovle", "p.csv"), 2, ("sovle",)),
    # ---- outputs
    Case("out-under-file", "`--out` below a regular file (cannot be created)",
         {"p.csv": BASE, "afile": "x"}, ("solve", "p.csv", "--out", "afile/out", "--quiet"), 2,
         ("afile/out", "cannot create output folder", "--out")),
]


# --------------------------------------------------------------------------- more attacks
# inputs that ended in a traceback (exit 1) or were taken silently before issue 12


def _sol_solved(cwd: Path) -> None:
    """A good `urik solve` output in ``cwd/sol`` (export-urscript cases read it)."""
    (cwd / "sol_path.csv").write_text(BASE, encoding="utf-8")
    r = run_cli(["solve", "sol_path.csv", "--out", "sol", "--quiet"], cwd)
    assert r.code == 0, r.stderr


def _sol_untouched(r: Result) -> None:
    """The solved folder still holds its two files, as urik wrote them."""
    sol = r.cwd / "sol"
    assert sorted(p.name for p in sol.iterdir()) == ["joints.csv", "report.json"]
    head = (sol / "joints.csv").read_text(encoding="utf-8").splitlines()[0]
    assert head.startswith("step,t,q1"), head
    json.loads((sol / "report.json").read_text(encoding="utf-8"))


def _joints_with(cwd: Path, line: int, col: int, cell: str) -> None:
    """sol/joints.csv copied to bad/joints.csv (with report.json) with one cell replaced."""
    _sol_solved(cwd)
    (cwd / "bad").mkdir()
    lines = (cwd / "sol" / "joints.csv").read_text(encoding="utf-8").splitlines()
    cells = lines[line - 1].split(",")
    cells[col - 1] = cell
    lines[line - 1] = ",".join(cells)
    (cwd / "bad" / "joints.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (cwd / "bad" / "report.json").write_bytes((cwd / "sol" / "report.json").read_bytes())


def _joints_bytes(data: bytes) -> Callable[[Path], None]:
    def prep(cwd: Path) -> None:
        _sol_solved(cwd)
        (cwd / "bad").mkdir()
        (cwd / "bad" / "joints.csv").write_bytes(data)
    return prep


def _report_bytes(data: bytes) -> Callable[[Path], None]:
    """bad/ = sol/joints.csv beside a report.json of ``data``."""
    def prep(cwd: Path) -> None:
        _sol_solved(cwd)
        (cwd / "bad").mkdir()
        (cwd / "bad" / "joints.csv").write_bytes((cwd / "sol" / "joints.csv").read_bytes())
        (cwd / "bad" / "report.json").write_bytes(data)
    return prep


def _deep_yaml(depth: int) -> str:
    return "robot: " + "[" * depth + "]" * depth + "\n"


_BOMB = "".join(f"{chr(97 + n)}: &{chr(97 + n)} [" + ",".join(
    [f"*{chr(96 + n)}"] * 9 if n else ['"x"'] * 9) + "]\n" for n in range(9))
_HEADER_LINE = next(ln for ln in BASE.splitlines() if ln.startswith("t,"))
_ROW = BASE.splitlines()[BASE.splitlines().index(_HEADER_LINE) + 1]


def _stream_in(*rows: str) -> bytes:
    return ("\n".join((_HEADER_LINE, *rows)) + "\n").encode("utf-8")


def _stream(*extra: str) -> tuple[str, ...]:
    return ("stream", "--robot", "ur5e", *extra)


def _export(joints: str, *extra: str) -> tuple[str, ...]:
    return ("export-urscript", joints, *extra)


CASES += [
    # ---- number syntax, magnitudes, binary content (solve)
    Case("underscore-digits", "cell `-0_4919` (Python's float() reads -4919)",
         {"p.csv": _with_cell(3, "x", "-0_4919")}, _solve("p.csv"), 2,
         ("p.csv:5", "column x", "'-0_4919' is not a number", "ASCII digits")),
    Case("fullwidth-digits", "cell `０.５` (full-width digits)",
         {"p.csv": _with_cell(3, "y", "\uff10.\uff15")}, _solve("p.csv"), 2,
         ("p.csv:5", "column y", "is not a number", "ASCII digits")),
    Case("position-1e200", "one pose at x = 1e200 m",
         {"p.csv": _with_cell(7, "x", "1e200")}, _solve("p.csv"), 2,
         ("p.csv:9", "column x", "1000 m", "--units mm")),
    Case("rpy-huge", "roll = 1e200 rad",
         {"p.csv": "t,x,y,z,roll,pitch,yaw\n0,0.4,0.1,0.4,1e200,0,0\n"}, _solve("p.csv"), 2,
         ("p.csv:2", "column roll", "not a rotation angle")),
    Case("nul-file", "8 MB of NUL bytes as a CSV", {"p.csv": b"\0" * (8 << 20)},
         _solve("p.csv"), 2, ("p.csv", "binary data", "NUL byte at offset 0")),
    Case("nul-small", "a small CSV with a NUL byte in a row",
         {"p.csv": BASE.replace("0.0,", "0.0\0,", 1)}, _solve("p.csv"), 2,
         ("p.csv", "binary data", "NUL")),
    Case("one-long-line", "8 MB without a line end", {"p.csv": b"t" * (8 << 20)},
         _solve("p.csv"), 2, ("p.csv", "no header line in the first 65,536 bytes")),
    Case("big-not-utf8", "8 MB of 0xFF bytes", {"p.csv": b"\xff" * (8 << 20)},
         _solve("p.csv"), 2, ("p.csv", "not UTF-8")),
    Case("big-bad-row", "8 MB CSV whose row 5000 has a letter",
         {"p.csv": ("t,x,y,z,rx,ry,rz\n" + "".join(
             f"{k * 0.002!r},0.3,{'0.1' if k != 4999 else '0.1q'},0.4,3.1,0,0\n"
             for k in range(260000))).encode()}, _solve("p.csv"), 2,
         ("p.csv:5001", "column y", "'0.1q' is not a number")),
    # ---- YAML structure (path spec and robot file)
    Case("yaml-deep", "path spec nested 5000 levels deep", {"p.yaml": _deep_yaml(5000)},
         _solve("p.yaml"), 2, ("p.yaml:1", "nested more than 64 levels")),
    Case("yaml-deep-indent", "path spec nested 3000 levels by indentation",
         {"p.yaml": "".join(" " * i + "a:\n" for i in range(3000))}, _solve("p.yaml"), 2,
         ("p.yaml:", "nested more than 64 levels")),
    Case("yaml-duplicate-key", "path spec with `fc:` twice",
         {"p.yaml": YAML.replace("fc: 500\n", "fc: 500\nfc: 250\n")}, _solve("p.yaml"), 2,
         ("p.yaml:3", "key 'fc' given twice", "lines 2 and 3", "keep one")),
    Case("yaml-duplicate-nested", "path spec with `duration:` twice in a segment",
         {"p.yaml": YAML.replace("      duration: 0.1\n", "      duration: 0.1\n"
                                 "      duration: 9\n")}, _solve("p.yaml"), 2,
         ("p.yaml:17", "key 'duration' given twice")),
    Case("yaml-alias-bomb", "path spec of nested aliases (9^9 values)",
         {"p.yaml": _BOMB + "segments: *i\n"},
         _solve("p.yaml"), 2, ("p.yaml", "more than 200,000 values", "aliases")),
    Case("yaml-nul", "path spec of 8 MB of NUL bytes", {"p.yaml": b"\0" * (8 << 20)},
         _solve("p.yaml"), 2, ("p.yaml", "binary data")),
    Case("yaml-position-huge", "path spec start position 1.0e+200",
         {"p.yaml": YAML.replace("position: [-0.4919,", "position: [1.0e+200,")},
         _solve("p.yaml"), 2, ("p.yaml: start_pose.position", "beyond 1000 m")),
    Case("yaml-angle-huge", "path spec arc angle 1.0e+300",
         {"p.yaml": YAML.replace("angle: -pi/720", "angle: 1.0e+300")}, _solve("p.yaml"), 2,
         ("p.yaml: segments[0].arc.angle", "not a finite angle")),
    Case("robot-deep", "robot file nested 5000 levels deep",
         {"p.csv": BASE, "arm.yaml": "name: " + "[" * 5000 + "]" * 5000 + "\n"},
         _solve("p.csv", "--robot-file", "arm.yaml"), 2, ("arm.yaml:1", "nested")),
    Case("robot-duplicate-key", "robot file with `dh:` twice",
         {"p.csv": BASE, "arm.yaml": ROBOT_OK + "dh: {d1: 1, a2: 1, a3: 1, d4: 1, d5: 1, d6: 1}\n"},
         _solve("p.csv", "--robot-file", "arm.yaml"), 2,
         ("arm.yaml:3", "key 'dh' given twice")),
    Case("robot-qmax-inf", "robot file with `q_max: .inf`",
         {"p.csv": BASE, "arm.yaml": ROBOT_OK + "limits: {q_max: [.inf, .inf, .inf, .inf, .inf"
          ", .inf]}\n"}, _solve("p.csv", "--robot-file", "arm.yaml"), 2,
         ("arm.yaml: limits", "finite")),
    Case("robot-qdot-inf", "robot file with `qdot_max: .inf`",
         {"p.csv": BASE, "arm.yaml": ROBOT_OK + "limits: {qdot_max: .inf}\n"},
         _solve("p.csv", "--robot-file", "arm.yaml"), 2, ("arm.yaml: limits.qdot_max",)),
    Case("robot-nul", "robot file of NUL bytes", {"p.csv": BASE, "arm.yaml": b"\0" * 4096},
         _solve("p.csv", "--robot-file", "arm.yaml"), 2, ("arm.yaml", "binary data")),
    # ---- options out of their domain
    Case("qdot-1e308", "`--qdot-max 1e308`", {"p.csv": BASE},
         _solve("p.csv", "--qdot-max", "1e308"), 2,
         ("--qdot-max 1e+308", "beyond any UR-like arm")),
    Case("qdot-degrees", "`--qdot-max 180` (degrees meant)", {"p.csv": BASE},
         _solve("p.csv", "--qdot-max", "180"), 2, ("--qdot-max 180", "degrees typed as radians")),
    Case("eps-1e308", "`--eps 1e308,1e308,1e308`", {"p.csv": BASE},
         _solve("p.csv", "--eps", "1e308,1e308,1e308"), 2, ("--eps", "out of range")),
    Case("start-q-contradicts", "`--start-q` on another branch than `--start-indices`",
         {"p.csv": BASE}, _solve("p.csv", "--start-indices=1,1,1", "--start-q",
                                 "0,-1.57,-1.57,-1.57,-1.57,0"), 2,
         ("--start-q is on branch (i, j, k) = (-1, -1, -1)", "--start-indices says (1, 1, 1)")),
    Case("start-q-beyond-limits", "`--start-q` outside the joint limits", {"p.csv": BASE},
         _solve("p.csv", "--start-q", "0,-1.57,4,-1.57,-1.57,0"), 2,
         ("--start-q q3 = 4", "joint limits")),
    Case("start-q-underscore", "`--start-q 1_0,...` (underscore digits)", {"p.csv": BASE},
         _solve("p.csv", "--start-q", "1_0,0,0,0,0,0"), 2, ("--start-q", "numbers")),
    Case("tool-huge", "`--tool 0,0,0,1e200,0,0`", {"p.csv": BASE},
         _solve("p.csv", "--tool", "0,0,0,1e200,0,0"), 2, ("--tool", "out of range")),
    Case("tool-metres", "`--tool 0,0,51` (millimetres meant)", {"p.csv": BASE},
         _solve("p.csv", "--tool", "0,0,51"), 2, ("--tool", "metres")),
    Case("out-is-input", "`--out` folder holding the input named joints.csv",
         {"in/joints.csv": BASE}, ("solve", "in/joints.csv", "--out", "in", "--quiet"), 2,
         ("--out would overwrite the input", "choose another --out")),
    Case("yaml-int-digits", "path spec `fc:` with 5000 digits (Python refuses to convert)",
         {"p.yaml": YAML.replace("fc: 500", "fc: " + "9" * 5000)}, _solve("p.yaml"), 2,
         ("p.yaml:2", "too large")),
    Case("yaml-int-overflow", "path spec duration of 400 digits (float() overflows)",
         {"p.yaml": YAML.replace("duration: 0.1", "duration: " + "9" * 400)}, _solve("p.yaml"),
         2, ("p.yaml:16", "too large")),
    Case("robot-int-overflow", "robot file `d1:` of 400 digits",
         {"p.csv": BASE, "arm.yaml": ROBOT_OK.replace("d1: 0.1625", "d1: " + "9" * 400)},
         _solve("p.csv", "--robot-file", "arm.yaml"), 2, ("arm.yaml:2", "too large")),
    Case("fc-tiny", "`--fc 1e-320` (eq. 17 gives eps = inf)", {"p.csv": BASE},
         _solve("p.csv", "--fc", "1e-320"), 2, ("--fc", "no control rate")),
    Case("batch-same-stem", "two inputs with the same stem into one --out",
         {"p.csv": BASE, "sub/p.csv": BASE}, ("solve", "p.csv", "sub/p.csv", "--out", OUT), 2,
         ("would both write out/p",)),
    # ---- export-urscript
    Case("export-decimate-huge", "`--decimate` 10^25", {},
         _export("sol/joints.csv", "--decimate", "1" + "0" * 25), 2, ("--decimate",),
         prepare=_sol_solved, check=_sol_untouched),
    Case("export-o-is-input", "`export-urscript sol/joints.csv -o sol/joints.csv`", {},
         _export("sol/joints.csv", "-o", "sol/joints.csv"), 2,
         ("-o would overwrite the input sol/joints.csv",), prepare=_sol_solved,
         check=_sol_untouched),
    Case("export-o-is-report", "`export-urscript ... -o sol/report.json`", {},
         _export("sol/joints.csv", "-o", "sol/report.json"), 2,
         ("-o would overwrite the input sol/report.json",), prepare=_sol_solved,
         check=_sol_untouched),
    Case("export-o-folder", "`export-urscript ... -o sol` (a folder)", {},
         _export("sol/joints.csv", "-o", "sol"), 2, ("-o names a folder",), prepare=_sol_solved,
         check=_sol_untouched),
    Case("export-underscore", "joints.csv cell `-0_5` (q2, line 6)", {},
         _export("bad/joints.csv"), 2,
         ("bad/joints.csv:6, column 4 (q2)", "'-0_5' is not a number"),
         prepare=lambda d: _joints_with(d, 6, 4, "-0_5"), check=_sol_untouched),
    Case("export-fullwidth", "joints.csv cell with a full-width digit", {},
         _export("bad/joints.csv"), 2, ("bad/joints.csv:9", "non-ASCII"),
         prepare=lambda d: _joints_with(d, 9, 5, "\uff11"), check=_sol_untouched),
    Case("export-nan", "joints.csv joint `nan`", {}, _export("bad/joints.csv"), 2,
         ("bad/joints.csv:12, column 3 (q1)", "not a finite angle"),
         prepare=lambda d: _joints_with(d, 12, 3, "nan"), check=_sol_untouched),
    Case("export-nul", "joints.csv of 8 MB of NUL bytes", {}, _export("bad/joints.csv"), 2,
         ("bad/joints.csv", "binary data"), prepare=_joints_bytes(b"\0" * (8 << 20)),
         check=_sol_untouched),
    Case("export-long-line", "joints.csv whose row 1 is 8 MB long", {},
         _export("bad/joints.csv"), 2, ("bad/joints.csv:2", "line longer than"),
         prepare=_joints_bytes(b"step,t,q1,q2,q3,q4,q5,q6,i,j,k,P1,P2,P3,event\n"
                               + b"0" * (8 << 20)), check=_sol_untouched),
    Case("export-header", "joints.csv with another header", {}, _export("bad/joints.csv"), 2,
         ("bad/joints.csv:1", "header is", "step,t,q1"),
         prepare=_joints_bytes(b"t,x,y,z,rx,ry,rz\n0,0.4,0.1,0.4,3.1,0,0\n"),
         check=_sol_untouched),
    Case("export-report-duplicate", "report.json with `fc` given twice", {},
         _export("bad/joints.csv"), 2, ("bad/report.json", "key 'fc' given twice"),
         prepare=_report_bytes(b'{"fc": 500, "robot": "ur5e", "fc": 250}'),
         check=_sol_untouched),
    Case("export-report-deep", "report.json nested 100,000 levels", {},
         _export("bad/joints.csv"), 2, ("bad/report.json", "nested too deeply"),
         prepare=_report_bytes(b"[" * 100000 + b"]" * 100000), check=_sol_untouched),
    Case("export-report-nul", "report.json of NUL bytes", {}, _export("bad/joints.csv"), 2,
         ("bad/report.json", "binary data"), prepare=_report_bytes(b"\0" * 4096),
         check=_sol_untouched),
    Case("export-missing", "joints.csv that does not exist", {}, _export("nope/joints.csv"), 2,
         ("nope/joints.csv", "No such file")),
    Case("export-lookahead", "`--lookahead 1e308`", {},
         _export("sol/joints.csv", "--lookahead", "1e308"), 2, ("--lookahead", "0.03, 0.2"),
         prepare=_sol_solved, check=_sol_untouched),
    Case("export-layout", "`--layout foo`", {}, _export("sol/joints.csv", "--layout", "foo"),
         2, ("--layout", "embedded, rtde"), prepare=_sol_solved, check=_sol_untouched),
    Case("export-gain-text", "`--gain high`", {}, _export("sol/joints.csv", "--gain", "high"),
         2, ("--gain",), prepare=_sol_solved, check=_sol_untouched),
    # ---- plot (a solved folder with a damaged joints.csv)
    Case("plot-inf", "`urik plot` of a folder whose joints.csv holds `1e400` (inf)", {},
         ("plot", "bad"), 2, ("bad/joints.csv:13, column 8 (q6)", "not a finite angle"),
         prepare=lambda d: _joints_with(d, 13, 8, "1e400"), check=_sol_untouched),
    Case("plot-nul", "`urik plot` of a folder whose joints.csv is 8 MB of NUL bytes", {},
         ("plot", "bad"), 2, ("bad/joints.csv", "binary data"),
         prepare=_joints_bytes(b"\0" * (8 << 20))),
    # ---- stream (bad lines on stdin; the rows before them stay written)
    Case("stream-underscore", "stream row with `-0_4919`", {}, _stream(), 2,
         ("<stdin>:2, column x", "'-0_4919' is not a number"),
         stdin=_stream_in(_ROW.replace("-0.4919", "-0_4919", 1))),
    Case("stream-fullwidth", "stream row with a full-width digit", {}, _stream(), 2,
         ("<stdin>:2, column x", "is not a number"),
         stdin=_stream_in(_ROW.replace("-0.4919", "-\uff10.4919", 1))),
    Case("stream-nan", "stream row with `nan`", {}, _stream(), 2,
         ("<stdin>:3, column x", "nan is not a finite number"),
         stdin=_stream_in(_ROW, _ROW.replace("-0.4919", "nan", 1))),
    Case("stream-ragged", "stream row with 8 cells", {}, _stream(), 2,
         ("<stdin>:2", "8 cells but the header has 7 columns"), stdin=_stream_in(_ROW + ",1")),
    Case("stream-nul", "stream line of NUL bytes", {}, _stream(), 2,
         ("<stdin>:2", "binary data"), stdin=_stream_in("\0" * 100)),
    Case("stream-not-utf8", "stream line with byte 0xFF", {}, _stream(), 2,
         ("<stdin>:2", "not UTF-8"), stdin=_stream_in() + b"\xff\n"),
    Case("stream-long-line", "stream line of 1 MB", {}, _stream(), 2,
         ("<stdin>:2", "line longer than 65,536 bytes"), stdin=_stream_in("1" * (1 << 20))),
    Case("stream-header", "stream header with an unknown column", {}, _stream(), 2,
         ("<stdin>:1", "unknown column 'speed'"), stdin=b"t,x,y,z,speed\n0,1,2,3,4\n"),
    Case("stream-empty", "stream with nothing on stdin", {}, _stream(), 2,
         ("<stdin>", "empty input")),
    Case("stream-time-back", "stream time going backwards", {}, _stream(), 2,
         ("<stdin>:3, column t", "strictly increasing"), stdin=_stream_in(_ROW, _ROW)),
    Case("stream-start-contradicts", "stream `--start-q` against `--start-indices`", {},
         _stream("--start-indices=1,1,1", "--start-q", "0,-1.57,-1.57,-1.57,-1.57,0"), 2,
         ("--start-q is on branch",), stdin=_stream_in(_ROW)),
    Case("stream-qdot", "stream `--qdot-max 1e308`", {}, _stream("--qdot-max", "1e308"), 2,
         ("--qdot-max",), stdin=_stream_in(_ROW)),
]


def error_lines(r: Result) -> list[str]:
    """The error lines of stderr (``error: ...`` from urik, ``Error: ...`` from the option
    parser), without Python warnings (whose file paths are not stable); all non-blank lines
    when there is none."""
    lines = [ln.strip() for ln in r.stderr.splitlines() if ln.strip()]
    err = [ln for ln in lines if ln.lower().startswith("error:")]
    return err or lines


def message(case: Case, r: Result) -> str:
    """The line of a run the table quotes (see `Case.show`)."""
    if case.show == "stderr" or r.code == 2 or r.crash:
        if r.crash:  # the first exception of the chain and the one that escaped
            exc = [ln for ln in r.crash.splitlines() if re.match(r"^[A-Za-z_][\w.]*: ", ln)]
            first = exc[0].split(": ", 1)[0].rsplit(".", 1)[-1] + ": " + exc[0].split(": ", 1)[1]
            return "Traceback: " + (exc[-1] if len(exc) < 2 else f"{exc[-1]} (while handling "
                                    f"{first})")
        return " ".join(error_lines(r))
    if case.show == "verdict":
        lines = [ln for ln in r.stdout.splitlines() if ln.strip()]
        return lines[-1].strip() if lines else ""
    try:
        items = r.report()[case.show]
    except (OSError, ValueError, KeyError):
        return "(no report)"
    key = case.words[0] if case.words else ""
    hit = [it for it in items if key in it]
    return f"report.json {case.show}: " + (hit[0] if hit else "(none)")


def prepare(case: Case, cwd: Path) -> None:
    """Write the case's files into ``cwd``."""
    for name, data in case.files.items():
        p = cwd / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, bytes):
            p.write_bytes(data)
        else:
            p.write_bytes((data or "").encode("utf-8"))
    if case.prepare is not None:
        case.prepare(cwd)


def run_case(case: Case, cwd: Path) -> Result:
    """Write the case's files into the (empty) folder ``cwd`` and run it there."""
    prepare(case, cwd)
    return run_cli(case.args, cwd, case.stdin)



# --------------------------------------------------------------------------- export-urscript
# Each case starts from a real `urik solve` output folder ``in/`` (BASE solved), then edits it
# the way the case says, and exports ``in/joints.csv`` to ``in/program.script``. A refusal
# (exit 1: unsafe data, exit 2: bad input or option) must write nothing into ``in/``.

EXPORT_IN = "in"
_JOINTS_HEAD = "step,t,q1,q2,q3,q4,q5,q6,i,j,k,P1,P2,P3,event"
_Q0 = np.array([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0]) + 0.3


def _joints_text(q: np.ndarray, fc: float = 500.0) -> str:
    """A hand-made joints.csv of joint rows ``q`` (branch and factor columns made up)."""
    rows = [_JOINTS_HEAD]
    for n in range(q.shape[0]):
        rows.append(",".join([str(n), repr(n / fc)] + [repr(float(v)) for v in q[n]]
                             + ["1", "1", "1", "0.5", "0.5", "0.5", ""]))
    return "\n".join(rows) + "\n"


def _zigzag() -> np.ndarray:  # +-0.98 qdot_max/f_c on every joint, every row (UR5e: pi rad/s)
    q = _Q0 + np.outer((-1.0) ** np.arange(200) * 0.5, [0.98 * math.pi / 500] * 6)
    q[:3] = q[3]
    return q


def _ramp(v: float, n: int = 200) -> np.ndarray:  # constant speed v [rad/s] on q1 from row 0
    return _Q0 + np.outer(np.arange(n) * v / 500, [1, 0, 0, 0, 0, 0])


def _rest_to_rest(n: int = 200, amp: float = 0.003) -> np.ndarray:
    s = np.arange(n) / (n - 1)
    return _Q0 + np.outer(amp * (3 * s**2 - 2 * s**3), [1, -1, 1, -1, 1, -1])


def _solved(cwd: Path, *extra: str) -> None:
    (cwd / "p.csv").write_text(BASE, encoding="utf-8")
    r = run_cli(["solve", "p.csv", "--out", EXPORT_IN, "--quiet", *extra], cwd)
    assert r.code == 0, r.stdout + r.stderr


def _edit_joints(fn: Callable[[list[str]], list[str]]) -> Callable[[Path], None]:
    def go(cwd: Path) -> None:
        _solved(cwd)
        p = cwd / EXPORT_IN / "joints.csv"
        p.write_text("\n".join(fn(p.read_text().splitlines())) + "\n")
    return go


def _cut_with_spike(lines: list[str]) -> list[str]:
    lines = lines[:41]  # header + 40 of the 60 rows
    cells = lines[20].split(",")
    cells[6] = repr(float(cells[6]) + 0.005)
    lines[20] = ",".join(cells)
    return lines


def _nudge(lines: list[str]) -> list[str]:
    cells = lines[30].split(",")
    cells[3] = repr(float(cells[3]) + 1e-9)
    lines[30] = ",".join(cells)
    return lines


def _edit_report(fn: Callable[[dict], None], *extra: str) -> Callable[[Path], None]:
    def go(cwd: Path) -> None:
        _solved(cwd, *extra)
        p = cwd / EXPORT_IN / "report.json"
        doc = json.loads(p.read_text())
        fn(doc)
        p.write_text(json.dumps(doc, indent=2))
    return go


def _resign(key: str, value: list[float]) -> Callable[[dict], None]:
    """Raise a robot_model limit and recompute the model's SHA-256 as an editor would."""
    def fn(doc: dict) -> None:
        import hashlib

        m = doc["robot_model"]
        m[key] = value
        body = {k: m[k] for k in ("dh", "q_min", "q_max", "qdot_max", "qddot_max")}
        m["sha256"] = hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":"))
                                     .encode()).hexdigest()
    return fn


def _no_report(cwd: Path) -> None:
    _solved(cwd)
    (cwd / EXPORT_IN / "report.json").unlink()


def _hand(q: np.ndarray, nan_row: int | None = None) -> Callable[[Path], None]:
    def go(cwd: Path) -> None:
        (cwd / EXPORT_IN).mkdir()
        lines = _joints_text(q).splitlines()
        if nan_row is not None:
            cells = lines[nan_row + 1].split(",")
            cells[3] = "nan"
            lines[nan_row + 1] = ",".join(cells)
        (cwd / EXPORT_IN / "joints.csv").write_text("\n".join(lines) + "\n")
    return go


def _speed_up(n: int = 250, acc: float = 2.0) -> np.ndarray:
    """From rest at ``acc`` rad/s^2 on q1 for n rows: the last row moves at acc*(n-1)/fc."""
    t = np.arange(n) / 500
    return _Q0 + np.outer(0.5 * acc * t**2, [1, 0, 0, 0, 0, 0])


def _export(*extra: str) -> tuple[str, ...]:
    return ("export-urscript", f"{EXPORT_IN}/joints.csv", "-o", f"{EXPORT_IN}/program.script",
            *extra)


_UR5E_DH = "dh: {d1: 0.1625, a2: -0.425, a3: -0.3922, d4: 0.1333, d5: 0.0997, d6: 0.0996}\n"
_EXPLICIT = ("--robot", "ur5e", "--fc", "500")

EXPORT_CASES: list[Case] = [
    Case("x-ok", "the folder urik solve wrote, untouched", {}, _export(), 0, written=True,
         prepare=_solved),
    Case("x-rows-cut", "joints.csv cut to 40 of 60 rows, a 5 mrad spike on q5 at row 19", {},
         _export(), 1, ("joints_csv.rows", "40 rows"), prepare=_edit_joints(_cut_with_spike)),
    Case("x-cell-edited", "one joints.csv cell moved by 1e-9 rad", {}, _export(), 1,
         ("joints_csv.sha256", "changed after urik solve"), prepare=_edit_joints(_nudge)),
    Case("x-step-margin", "report.json `step_margin: 0.99`", {}, _export(), 1,
         ("step_margin", "edited"), prepare=_edit_report(lambda d: d.update(step_margin=0.99))),
    Case("x-ok-edited", "report.json `ok: false` (a failed run)", {}, _export(), 1,
         ("ok = false",), prepare=_edit_report(lambda d: d.update(ok=False))),
    Case("x-no-binding", "report.json without `joints_csv` (older urik, or edited)", {},
         _export(), 1, ("joints_csv",), prepare=_edit_report(lambda d: d.pop("joints_csv"))),
    Case("x-no-model", "report.json without `robot_model`", {}, _export(), 2, ("robot_model",),
         prepare=_edit_report(lambda d: d.pop("robot_model"))),
    Case("x-model-edited", "report.json robot_model.qdot_max raised to 6 rad/s", {}, _export(),
         2, ("robot_model.sha256", "edited"),
         prepare=_edit_report(lambda d: d["robot_model"].update(qdot_max=[6.0] * 6))),
    Case("x-model-resigned", "robot_model.qdot_max 6 rad/s and its SHA-256 recomputed", {},
         _export(), 2, ("not the built-in ur5e", "qdot_max[0]"),
         prepare=_edit_report(_resign("qdot_max", [6.0] * 6))),
    Case("x-model-implausible", "robot_model.qddot_max 3000 and its SHA-256 recomputed", {},
         _export(), 2, ("robot_model.qddot_max", "degrees typed as radians"),
         prepare=_edit_report(_resign("qddot_max", [3000.0] * 6))),
    Case("x-robot-renamed", "report.json `robot: ur10e` (model left ur5e)", {}, _export(), 2,
         ("robot",), prepare=_edit_report(lambda d: d.update(robot="ur10e"))),
    Case("x-other-robot", "`--robot ur10e` for a UR5e solve", {}, _export("--robot", "ur10e"),
         1, ("ur10e", "robot_model"), prepare=_solved),
    Case("x-other-fc", "`--fc 125` for a 500 Hz solve", {}, _export("--fc", "125"), 1,
         ("fc",), prepare=_solved),
    Case("x-no-report", "report.json deleted", {}, _export(), 2,
         ("no report.json", "--robot", "--fc"), prepare=_no_report),
    Case("x-no-report-robot", "report.json deleted, `--robot ur5e` only", {},
         _export("--robot", "ur5e"), 2, ("--fc not given",), prepare=_no_report),
    Case("x-no-report-explicit", "report.json deleted, `--robot ur5e --fc 500`", {},
         _export(*_EXPLICIT), 0, written=True, prepare=_no_report),
    Case("x-fc-slow", "a path solved at `--fc 100` (servoj t = 10 ms > 8 ms)", {}, _export(), 2,
         ("--fc", "8 ms"), prepare=lambda cwd: _solved(cwd, "--fc", "100")),
    Case("x-decimate-100", "`--decimate 100` (servoj t = 0.2 s)", {}, _export("--decimate", "100"),
         2, ("--decimate", "8 ms", "--decimate <= 4"), prepare=_solved),
    Case("x-decimate-4", "`--decimate 4` (servoj t = 8 ms, the longest accepted)", {},
         _export("--decimate", "4"), 0, written=True, prepare=_solved),
    Case("x-zigzag", "hand-made rows zig-zagging +-0.98 qdot_max/f_c (no report, explicit "
         "robot and fc)", {}, _export(*_EXPLICIT), 1, ("accelerates", "between its neighbours"),
         prepare=_hand(_zigzag())),
    Case("x-fast-start", "hand-made rows at 2.98 rad/s from row 0 (from rest after the movej)",
         {}, _export(*_EXPLICIT), 1, ("starting from rest", "step 0"),
         prepare=_hand(_ramp(2.98))),
    Case("x-stop-dead", "hand-made rows from rest at 2 rad/s^2, stopping dead at 1 rad/s", {},
         _export(*_EXPLICIT), 1, ("final hold", "step 249"), prepare=_hand(_speed_up())),
    Case("x-jump", "hand-made rows with a 0.1 rad step on q4 at row 120", {},
         _export(*_EXPLICIT), 1, ("q4", "steps", "step 120"),
         prepare=_hand(np.vstack([_rest_to_rest()[:120], _rest_to_rest()[120:] +
                                  [0, 0, 0, 0.1, 0, 0]]))),
    Case("x-hand-ok", "hand-made rows, rest to rest (no report, explicit robot and fc)", {},
         _export(*_EXPLICIT), 0, written=True, prepare=_hand(_rest_to_rest())),
    Case("x-robot-file-builtin-name", "`--robot-file` named `ur5e` with qdot_max 6 rad/s",
         {"arm.yaml": "name: ur5e\n" + _UR5E_DH + "limits: {qdot_max: 6.0}\n"},
         _export("--robot-file", "arm.yaml", "--fc", "500"), 2,
         ("arm.yaml: name", "built-in ur5e", "my_ur5e"), prepare=_hand(_rest_to_rest())),
    Case("x-robot-file-degrees", "`--robot-file` with `qdot_max: 180` (degrees meant)",
         {"arm.yaml": "name: my_arm\n" + _UR5E_DH + "limits: {qdot_max: 180}\n"},
         _export("--robot-file", "arm.yaml", "--fc", "500"), 2,
         ("arm.yaml: limits.qdot_max", "degrees typed as radians"),
         prepare=_hand(_rest_to_rest())),
    Case("x-robot-file-inf", "`--robot-file` with `qdot_max: .inf`",
         {"arm.yaml": "name: my_arm\n" + _UR5E_DH + "limits: {qdot_max: .inf}\n"},
         _export("--robot-file", "arm.yaml", "--fc", "500"), 2, ("arm.yaml", "qdot_max"),
         prepare=_hand(_rest_to_rest())),
    Case("x-robot-file-accel", "`--robot-file` with `qddot_max: 5000`",
         {"arm.yaml": "name: my_arm\n" + _UR5E_DH + "limits: {qddot_max: 5000}\n"},
         _export("--robot-file", "arm.yaml", "--fc", "500"), 2,
         ("arm.yaml: limits.qddot_max", "beyond any UR-like arm"),
         prepare=_hand(_rest_to_rest())),
    Case("x-approach-accel", "`--approach-accel 1.5` (above movej's 1.4 default)", {},
         _export("--approach-accel", "1.5"), 2, ("--approach-accel",), prepare=_solved),
    Case("x-nan-cell", "hand-made joints.csv with `nan` in q2", {}, _export(*_EXPLICIT), 2,
         ("joints.csv:12", "q2"), prepare=_hand(_rest_to_rest(), nan_row=10)),
]
