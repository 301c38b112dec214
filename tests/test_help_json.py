"""Help that reads like a man page (choices listed, every option described) and `--json` on
every command (one document on stdout, nothing else there), run piped at COLUMNS=80."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from urik_cli.cli import ROBOT_NAMES, main
from urik_cli.robots import BUILTIN

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"
COMMANDS = ["robots", "fk", "ik", "epsilon", "solve", "export-urscript", "export-ros2", "plot",
            "compare", "stream"]
#: option -> the choices its help must list
CHOICES = {"--strategy": "[switch|fixed|nearest]", "--select": "[predicted|previous]",
           "--retime": "[requested|optimal]", "--units": "[m|mm]", "--angles": "[rad|deg]",
           "--layout": "[embedded|rtde]"}


def run(args, capsys):
    with pytest.raises(SystemExit) as e:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return e.value.code, out.out, out.err


def piped_help(cmd: str) -> str:
    """`urik CMD -h` (``cmd`` "": `urik -h`) in a subprocess with stdout a pipe, COLUMNS=80."""
    env = {**os.environ, "COLUMNS": "80"}
    p = subprocess.run([sys.executable, "-m", "urik_cli", *([cmd] if cmd else []), "-h"],
                       capture_output=True,
                       text=True, env=env, timeout=60)
    assert p.returncode == 0 and not p.stderr, p.stderr
    return p.stdout


def options_block(text: str) -> list[tuple[str, str]]:
    """(option names + metavar, description) of each entry of the Options section."""
    lines = text.split("\nOptions:\n", 1)[1].split("\n\n", 1)[0].splitlines()
    entries: list[list[str]] = []
    for ln in lines:
        if re.match(r"^  -", ln):
            name, _, desc = ln.strip().partition("  ")
            entries.append([name, desc.strip()])
        elif entries:
            entries[-1][1] += " " + ln.strip()
    return [(n, d.strip()) for n, d in entries]


@pytest.fixture(scope="module")
def helps() -> dict[str, str]:
    return {c: piped_help(c) for c in COMMANDS}


def test_every_option_of_every_command_is_described_with_choices_not_types(helps):
    for cmd, text in helps.items():
        assert max(len(ln) for ln in text.splitlines()) <= 80, cmd
        entries = options_block(text)
        assert len(entries) >= 2, cmd
        for name, desc in entries:
            assert desc, f"{cmd} {name}: no description"
            assert not re.search(r"<(str|float|int|bool|path)>", name), f"{cmd} {name}"
            for opt, choices in CHOICES.items():
                if re.search(rf"(^|, ){opt}\b", name):
                    assert choices in name, f"{cmd} {name}"


def test_arguments_read_as_their_names_without_python_types(helps):
    """`urik CMD -h` piped at COLUMNS=80: arguments show as PATHS..., NAME, OUT_DIR (usage line
    and Arguments section), never with typer's type (`<list[Path]>`, `<Path>`, `<str>`) nor in
    braces; a missing argument is named the same way."""
    for cmd, text in [*helps.items(), ("", piped_help(""))]:
        bad = re.findall(r"<(?:list\[[^>]*\]|Path|path|str|bool|int|float|tuple[^>]*)>", text)
        assert not bad, f"{cmd}: {bad}"
        usage = text.split("\n\n", 1)[0]
        assert "{" not in usage, f"{cmd}: {usage}"
    assert re.search(r"^Usage: urik solve \[OPTIONS\] PATHS\.\.\.$", helps["solve"], re.M)
    assert re.search(r"^  PATHS\.\.\.  Pose path files", helps["solve"], re.M)
    assert "urik robots [OPTIONS] [NAME]" in helps["robots"]
    assert re.search(r"^  OUT_DIR  A folder written by urik solve", helps["plot"], re.M)
    p = subprocess.run([sys.executable, "-m", "urik_cli", "solve"], capture_output=True,
                       text=True, env={**os.environ, "COLUMNS": "80"}, timeout=60)
    assert p.returncode == 2 and "Missing argument 'PATHS...'" in p.stderr, p.stderr


def test_robot_option_lists_the_builtin_robots(helps):
    assert ROBOT_NAMES == tuple(BUILTIN)
    flat = " ".join(helps["solve"].split())
    assert "ur3, ur5, ur10, ur3e, ur5e, ur7e, ur10e, ur12e, ur16e, ur15, ur18, ur20, ur30" in flat


def test_command_list_summaries_are_whole_sentences():
    text = subprocess.run([sys.executable, "-m", "urik_cli", "-h"], capture_output=True,
                          text=True, env={**os.environ, "COLUMNS": "80"}, timeout=60).stdout
    block = text.split("\nCommands:\n", 1)[1]
    assert "..." not in block and "(eq.\n" not in block
    for c in COMMANDS:
        assert re.search(rf"^  {re.escape(c)}\s+\S", block, re.M), c


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("json") / "w"
    with pytest.raises(SystemExit) as e:
        main(["solve", str(SAMPLES / "wrist_arc.yaml"), "-o", str(d), "-q"])
    assert e.value.code == 0
    return d


def _poses(tmp_path: Path, n: int = 40) -> Path:
    lines = [ln for ln in (SAMPLES / "wrist_arc.csv").read_text().splitlines()
             if not ln.startswith("#")]
    f = tmp_path / "poses.csv"
    f.write_text("\n".join(lines[: n + 1]) + "\n")
    return f


def test_json_on_every_command_is_one_document_on_stdout(solved, tmp_path, capsys,
                                                         monkeypatch):
    pytest.importorskip("matplotlib")
    monkeypatch.setenv("COLUMNS", "80")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "stdin", _poses(tmp_path).open())
    cases = {
        "robots": ["robots"],
        "fk": ["fk", "--q", "0,-90,90,-90,-90,0", "--angles", "deg"],
        "ik": ["ik", "--pose", "0.3,-0.2,0.4,3.1416,0,0"],
        "epsilon": ["epsilon"],
        "solve": ["solve", SAMPLES / "wrist_arc.yaml", "-o", tmp_path / "s", "--urscript"],
        "compare": ["compare", SAMPLES / "wrist_arc.yaml", "-o", tmp_path / "c", "--plot"],
        "export-urscript": ["export-urscript", solved / "joints.csv"],
        "export-ros2": ["export-ros2", solved / "joints.csv", "--decimate", "10"],
        "plot": ["plot", solved],
        "stream": ["stream", "-r", "ur5e", "-o", tmp_path / "rows.csv"],
    }
    assert set(cases) == set(COMMANDS)
    docs = {}
    for name, args in cases.items():
        code, out, err = run([*args, "--json"], capsys)
        assert code == 0, (name, err)
        docs[name] = json.loads(out)  # the whole of stdout is one document
    assert docs["export-urscript"]["written"] == [str(solved / "program.script"),
                                                  str(solved / "program_call.script")]
    assert docs["export-urscript"]["samples"] == 1001
    assert docs["export-ros2"]["points"] == 101 and docs["export-ros2"]["duration"] == 2.0
    assert sorted(Path(p).name for p in docs["plot"]["written"]) == [
        "factors.png", "joints.png", "speeds.png", "tcp_path.png"]
    assert docs["stream"]["rows"] == 40 and docs["stream"]["ok"] and not docs["stream"]["stopped"]
    rows = (tmp_path / "rows.csv").read_text().splitlines()
    assert len(rows) == 41 and rows[0].startswith("step,t,q1")
    assert docs["solve"]["runs"][0]["ok"] and (tmp_path / "s" / "program.script").is_file()


def test_stream_json_needs_a_file_for_the_rows(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "stdin", _poses(tmp_path).open())
    code, out, err = run(["stream", "-r", "ur5e", "--json"], capsys)
    assert code == 2 and "--json needs -o" in err
    doc = json.loads(out)  # the refusal, as the one document (no row was written)
    assert doc["exit_code"] == 2 and not doc["ok"] and "--json needs -o" in doc["error"]


@pytest.mark.parametrize("args", [
    ["solve", "no-such-path.csv"],
    ["export-urscript", "no-such-folder/joints.csv"],
    ["export-ros2", "no-such-folder/joints.csv"],
    ["plot", "no-such-folder"],
    ["compare", "no-such-path.yaml"],
    ["fk", "--q", "1,2,3"],
    ["ik", "--pose", "0.3,-0.2,0.4,3.1416,0,0", "--units", "cm"],
    ["epsilon", "--fc", "0"],
    ["robots", "ur99"],
])
def test_a_refusal_under_json_is_one_document_too(args, capsys, tmp_path, monkeypatch):
    """--json: a script reads stdout as JSON whatever happened; the error line stays on
    stderr for people."""
    monkeypatch.chdir(tmp_path)
    code, out, err = run([*args, "--json"], capsys)
    doc = json.loads(out)
    assert code == 2 and doc["exit_code"] == 2 and doc["ok"] is False
    assert err.startswith("error: ") and doc["error"] in err
    assert doc["what"] and doc["error"].startswith(doc["where"] or doc["what"])
    assert "{opt:" not in out  # option names spelled as flags, as on the error line


def test_stream_json_reports_a_stop_with_the_rows_written(capsys, tmp_path, monkeypatch):
    f = tmp_path / "jump.csv"
    f.write_text("t,x,y,z,rx,ry,rz\n0,0.4,0.1,0.4,3.1,0,0\n0.002,0.4,0.1,0.4,3.1,0,0\n"
                 "0.004,0.1,0.1,0.4,3.1,0,0\n")
    monkeypatch.setattr(sys, "stdin", f.open())
    code, out, err = run(["stream", "-r", "ur5e", "-o", tmp_path / "r.csv", "--json"], capsys)
    doc = json.loads(out)
    assert code == 1 and doc["exit_code"] == 1 and doc["stopped"] and not doc["ok"]
    assert doc["rows"] == 2 and "row 2" in doc["error"] and "row 2" in err
    assert len((tmp_path / "r.csv").read_text().splitlines()) == 3  # header + the 2 safe rows


def test_stream_to_a_file_leaves_no_file_when_nothing_was_safe(capsys, tmp_path,
                                                              monkeypatch):
    f = tmp_path / "bad.csv"
    f.write_text("t,x,y,z,rx,ry,rz\n0,0.4,0.1,0.4,3.1,0,zero\n")
    monkeypatch.setattr(sys, "stdin", f.open())
    out_file = tmp_path / "rows.csv"
    code, out, err = run(["stream", "-r", "ur5e", "-o", out_file], capsys)
    assert code == 2 and out == "" and "<stdin>:2" in err and not out_file.exists()


def test_stream_start_q_follows_angles(capsys, tmp_path, monkeypatch):
    """--angles deg applies to the streamed orientations and to --start-q alike."""
    q = [0.0, -1.5708, 1.5708, -1.5708, 1.0472, 0.7854 - 2 * math.pi]  # q6 one turn down
    lines = _poses(tmp_path, 5).read_text().splitlines()
    deg = tmp_path / "deg.csv"
    deg.write_text("\n".join([lines[0]] + [",".join(
        c if k < 4 else repr(math.degrees(float(c))) for k, c in enumerate(ln.split(",")))
        for ln in lines[1:]]) + "\n")
    rows = {}
    for unit, vals, f in (("rad", q, tmp_path / "poses.csv"),
                          ("deg", [math.degrees(v) for v in q], deg)):
        monkeypatch.setattr(sys, "stdin", f.open())
        code, out, err = run(["stream", "-r", "ur5e", "--angles", unit, "--start-q",
                              ",".join(repr(v) for v in vals)], capsys)
        assert code == 0, err
        rows[unit] = [[float(x) for x in ln.split(",")[2:8]] for ln in out.splitlines()[1:]]
    rad, dg = np.array(rows["rad"]), np.array(rows["deg"])
    assert rad.shape == (5, 6) and np.all(rad[:, 5] < -math.pi)  # unwrapped near --start-q
    assert np.allclose(rad, dg, rtol=0, atol=1e-9)


def test_export_warnings_go_to_stderr(solved, tmp_path, capsys):
    """A decimated export warns (servoj t != 1/f_c is fine, but say so) - on stderr only."""
    code, out, err = run(["export-urscript", solved / "joints.csv", "-o", tmp_path / "p.script",
                          "--decimate", "4", "--json"], capsys)
    doc = json.loads(out)
    assert code == 0 and doc["warnings"] == [
        ln.removeprefix("warning: ") for ln in err.splitlines() if ln.startswith("warning:")]
