"""Fuzz the readers `test_fuzz.py` does not reach: joints.csv through `urik export-urscript`
and `urik plot`,
pose lines on `urik stream`'s stdin, and option values of solve / export-urscript / stream.
Every run (seeded, so the same cases each time) must end with exit 0, 1 or 2, no traceback, a
message for exit 2, and no temporary file or half-written program in the folder."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from bad_input_cases import BASE, run_cli
from test_fuzz import delete_lines, duplicate_lines, flip_bytes, truncate

SEED = 20261216
_NASTY = ["0", "-0", "1e308", "-1e308", "1e-320", "nan", "inf", "-inf", "1_0", "\uff11",
          "0x10", "", " ", "1,2", "1,2,3,4,5,6,7", "abc", "1e400", "\u0661", "3.1416",
          "0,-1.57,1.57,-1.57,-1.57,0", "1,-1,1", "-1,-1,-1", "9" * 400, "'", "--", "\0"]
_SOLVE_OPTS = ["--fc", "--qdot-max", "--eps", "--eps-wrist", "--start-indices", "--start-q",
               "--tool", "--history", "--units", "--angles", "--strategy", "--select"]
_EXPORT_OPTS = ["--fc", "--lookahead", "--gain", "--decimate", "--approach-speed",
                "--approach-accel", "--layout", "--robot"]
_STREAM_OPTS = ["--fc", "--qdot-max", "--start-q", "--start-indices", "--tool", "--history",
                "--eps"]


def _check(r, label: str, failures: list[str]) -> None:
    text = r.stdout + r.stderr
    if r.crash or r.code not in (0, 1, 2) or "Traceback" in text:
        last = (r.crash or text).strip().splitlines()[-1:] or [""]
        failures.append(f"{label}: exit {r.code}: {last[0]}")
    elif r.code == 2 and not r.stderr.strip():
        failures.append(f"{label}: exit 2 without a message")
    hidden = [p.name for p in r.cwd.rglob(".*")]
    if hidden:
        failures.append(f"{label}: temporary files left: {hidden}")


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("solved")
    (d / "p.csv").write_text(BASE, encoding="utf-8")
    assert run_cli(["solve", "p.csv", "--out", "sol", "--quiet"], d).code == 0
    return d / "sol"


def test_fuzz_joints_csv(tmp_path: Path, solved: Path) -> None:
    rng = random.Random(f"{SEED}-joints")
    src = (solved / "joints.csv").read_bytes()
    report = (solved / "report.json").read_bytes()
    failures: list[str] = []
    for c in range(32):
        fn = (flip_bytes, truncate, delete_lines, duplicate_lines)[c % 4]
        cwd = tmp_path / f"c{c}"
        (cwd / "d").mkdir(parents=True)
        (cwd / "d" / "joints.csv").write_bytes(fn(src, rng, "joints.csv"))
        (cwd / "d" / "report.json").write_bytes(report)
        r = run_cli(["export-urscript", "d/joints.csv"], cwd)
        _check(r, f"joints case {c} ({fn.__name__})", failures)
        names = sorted(p.name for p in (cwd / "d").iterdir())
        want = ["joints.csv", "program.script", "report.json"] if r.code == 0 else \
            ["joints.csv", "report.json"]
        if names != want:
            failures.append(f"joints case {c}: folder holds {names} after exit {r.code}")
        r = run_cli(["plot", "d"], cwd)
        _check(r, f"plot case {c} ({fn.__name__})", failures)
    assert not failures, "\n".join(failures)


def test_fuzz_stream_stdin(tmp_path: Path) -> None:
    rng = random.Random(f"{SEED}-stream")
    src = BASE.encode("utf-8")
    failures: list[str] = []
    for c in range(24):
        fn = (flip_bytes, truncate, delete_lines, duplicate_lines)[c % 4]
        cwd = tmp_path / f"s{c}"
        cwd.mkdir()
        r = run_cli(["stream", "--robot", "ur5e"], cwd, stdin=fn(src, rng, "p.csv"))
        _check(r, f"stream case {c} ({fn.__name__})", failures)
    assert not failures, "\n".join(failures)


def test_fuzz_options(tmp_path: Path, solved: Path) -> None:
    rng = random.Random(f"{SEED}-options")
    failures: list[str] = []
    for c in range(45):
        cwd = tmp_path / f"o{c}"
        cwd.mkdir()
        kind = ("solve", "export-urscript", "stream")[c % 3]
        pool = {"solve": _SOLVE_OPTS, "export-urscript": _EXPORT_OPTS,
                "stream": _STREAM_OPTS}[kind]
        opts: list[str] = []
        for name in rng.sample(pool, rng.randint(1, 2)):
            opts += [f"{name}={rng.choice(_NASTY)}"]
        stdin = None
        if kind == "solve":
            (cwd / "p.csv").write_text(BASE, encoding="utf-8")
            args = ["solve", "p.csv", "--out", "out", "--quiet", *opts]
        elif kind == "export-urscript":
            (cwd / "d").mkdir()
            for n in ("joints.csv", "report.json"):
                (cwd / "d" / n).write_bytes((solved / n).read_bytes())
            args = ["export-urscript", "d/joints.csv", *opts]
        else:
            args = ["stream", "--robot", "ur5e", *opts]
            stdin = BASE.encode("utf-8")
        r = run_cli(args, cwd, stdin=stdin)
        _check(r, f"options case {c}: urik {' '.join(args)!r}", failures)
        if r.code == 2 and kind == "solve" and (cwd / "out").exists():
            failures.append(f"options case {c}: exit 2 but out/ was written")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize(("name", "args"), [
    ("p.csv", ["solve", "p.csv", "--out", "out"]),
    ("p.yaml", ["solve", "p.yaml", "--out", "out"]),
    ("arm.yaml", ["solve", "q.csv", "--robot-file", "arm.yaml", "--out", "out"]),
    ("d/joints.csv", ["export-urscript", "d/joints.csv"]),
])
def test_2gb_of_nul_bytes_is_refused_reading_little(tmp_path: Path, name: str,
                                                    args: list[str]) -> None:
    """A 2 GB file of NUL bytes (sparse: no disk used) is refused with exit 2 and one line, in
    a process whose peak memory stays under 300 MB (it was 4.3 GB, then MemoryError; measured
    with the parent holding 600 MB too)."""
    import os
    import subprocess
    import sys

    p = tmp_path / name
    p.parent.mkdir(exist_ok=True)
    with open(p, "wb") as f:
        f.truncate(2 << 30)
    (tmp_path / "q.csv").write_text(BASE, encoding="utf-8")
    # the child's own peak: VmHWM of its image (ru_maxrss after vfork + exec also holds the
    # parent's high-water mark, which a long pytest run pushes past the bound)
    code = ("import resource, sys\nfrom urik_cli.cli import main\n"
            "def peak():\n"
            "    try:\n"
            "        with open('/proc/self/status') as f:\n"
            "            return int(next(x for x in f if x.startswith('VmHWM:')).split()[1])\n"
            "    except (OSError, StopIteration):\n"
            "        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
            "try:\n    main(sys.argv[1:])\nfinally:\n"
            "    print('maxrss', peak(), file=sys.stderr)\n")
    env = {k: v for k, v in os.environ.items() if k not in ("FORCE_COLOR", "PYTHONWARNINGS")}
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1])
    import numpy as np

    ballast = np.ones(600 << 17)  # 600 MB resident here: the child must not count it
    r = subprocess.run([sys.executable, "-c", code, *args], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=60)
    del ballast
    lines = r.stderr.strip().splitlines()
    rss_kb = int(lines[-1].split()[1])
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert len(lines) == 2 and lines[0].startswith("error: "), r.stderr
    assert "binary data" in lines[0] or "far too large" in lines[0], lines[0]
    assert rss_kb < 300_000, f"peak memory {rss_kb / 1024:.0f} MB"
    assert not (tmp_path / "out").exists()
