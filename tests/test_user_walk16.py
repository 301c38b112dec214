"""Issue 16 walked again as a new user, piped at COLUMNS=80: what was still wrong, each fixed
and checked here (the batch table of long paths, the events count, the sampling-rate warning,
the exporter's fixes)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"


def urik(*args, cwd: Path) -> subprocess.CompletedProcess:
    """`urik ARGS` in a subprocess, stdout and stderr pipes, COLUMNS=80."""
    return subprocess.run([sys.executable, "-m", "urik_cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "COLUMNS": "80"})


def _csv_at_100hz(tmp_path: Path) -> Path:
    """wrist_arc.csv's poses, every 5th, written 0.01 s apart (a 100 Hz recording)."""
    lines = [ln for ln in (SAMPLES / "wrist_arc.csv").read_text().splitlines()
             if ln and not ln.startswith("#")]
    rows = [ln.split(",") for ln in lines[1::5]]
    f = tmp_path / "w100.csv"
    f.write_text(lines[0] + "\n" + "\n".join(",".join([f"{k * 0.01:.2f}", *r[1:]])
                                             for k, r in enumerate(rows)) + "\n")
    return f


def test_batch_table_of_long_paths_fits_80_columns_whole(tmp_path):
    """Absolute input paths do not fit the batch table at 80 columns: it becomes one entry per
    file, every line within 80 columns, every path, output and problem whole."""
    deep = Path("a-rather-long-folder-name") / "inputs"
    (tmp_path / deep).mkdir(parents=True)
    for name in ("wrist_arc.yaml", "pick_and_place.yaml"):
        (tmp_path / deep / name).write_text((SAMPLES / name).read_text())
    r = urik("solve", deep / "wrist_arc.yaml", deep / "pick_and_place.yaml", "-o", "out",
             cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    block = r.stdout.split("\nBatch summary\n", 1)[1]
    assert max(len(ln) for ln in block.splitlines()) <= 80
    flat = " ".join(block.split())
    for name in ("wrist_arc.yaml", "pick_and_place.yaml"):
        assert f"{deep / name}: exit" in flat
    assert "-> out/pick_and_place" in flat and "49 pose(s) out of reach in 1 range(s)" in flat
    short = urik("solve", "wrist_arc.yaml", "-o", "o2", cwd=tmp_path / deep)
    assert short.returncode == 0 and "Batch summary" not in short.stdout


def test_events_title_says_what_is_not_shown(tmp_path):
    r = urik("solve", SAMPLES / "peg_in_hole.yaml", "-o", "o", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "Events (3 in all; 1 singular_leave in report.json only)" in r.stdout
    assert "singular_leave" not in r.stdout.split("Worst joint step")[0].split("\n", 2)[2]


def test_sampling_rate_warning_gives_the_speed_factor_and_the_fix(tmp_path):
    """A 100 Hz file solved at 500 Hz: the robot would run 5x fast (not "0.2x"); the fix is
    --retime (servoj cannot run at 100 Hz, so --fc 100 is not offered), and solved so it
    exports; the exporter's refusals name what to change, not "re-solve"."""
    f = _csv_at_100hz(tmp_path)
    r = urik("solve", f, "-o", "o", cwd=tmp_path)
    assert r.returncode == 1
    warn = " ".join(r.stderr.split())
    assert "the robot would move at 5x the requested speed" in warn
    assert "solve with --retime to resample the path at f_c" in warn and "--fc 100" not in warn
    assert "0.2x" not in warn and "warning:" not in r.stdout
    e = urik("export-urscript", tmp_path / "o" / "joints.csv", cwd=tmp_path)
    assert e.returncode != 0
    assert "re-solve the path (urik solve)" not in e.stderr
    assert "--max-deviation" in e.stderr and "--retime" in e.stderr
    e = urik("export-urscript", tmp_path / "o" / "joints.csv", "--fc", "100", cwd=tmp_path)
    assert e.returncode != 0 and "drop --fc" in e.stderr and "--fc 100" in e.stderr
    ok = urik("solve", f, "-o", "o2", "--retime", "--urscript", cwd=tmp_path)
    assert ok.returncode == 0 and "warning:" not in ok.stderr, ok.stderr
    assert (tmp_path / "o2" / "program.script").is_file()
    f125 = tmp_path / "w125.csv"  # a 125 Hz log on an e-Series: --fc 125 is offered too
    lines = f.read_text().splitlines()
    f125.write_text(lines[0] + "\n" + "\n".join(
        ",".join([repr(k * 0.008), *ln.split(",")[1:]]) for k, ln in enumerate(lines[1:])) + "\n")
    r = urik("solve", f125, "-o", "o3", cwd=tmp_path)
    assert "4x the requested speed" in " ".join(r.stderr.split())
    assert "or with --fc 125, the rate it is sampled at" in " ".join(r.stderr.split())


@pytest.mark.parametrize("cmd", ["solve", "plot", "export-ros2", "robots"])
def test_arguments_are_named_in_capitals_in_the_usage_line(tmp_path, cmd):
    r = urik(cmd, "-h", cwd=tmp_path)
    usage = r.stdout.splitlines()[0]
    assert r.returncode == 0 and usage.startswith(f"Usage: urik {cmd} [OPTIONS]")
    assert usage.split("[OPTIONS]", 1)[1].strip().strip("[]").rstrip(".").isupper()
