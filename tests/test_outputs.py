"""One output set per folder, tried as attacks: pre-filled folders, a re-solve that fails, an
output naming an input, processes killed by SIGTERM/SIGINT while they write, a process killed
(SIGKILL) inside its commit, a full file system, and two solves racing into one folder. After
each, the folder holds exactly one consistent set and no temporary file."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from bad_input_cases import BASE, run_cli

from urik_cli import outputs
from urik_cli.errors import OutputError

REPO = Path(__file__).resolve().parents[1]
WRIST = (REPO / "samples" / "wrist_arc.yaml").read_text(encoding="utf-8")


def _long_yaml(seconds: float) -> str:
    """The wrist arc stretched to ``seconds`` (500 Hz: 500 * seconds + 1 rows)."""
    out = WRIST.replace("duration: 2.0\n", f"duration: {seconds}\n")
    assert out != WRIST
    return out


def _failing_csv() -> str:
    """BASE with rows 10-14 out of reach (exit 1: violations)."""
    lines = BASE.splitlines()
    h = next(i for i, ln in enumerate(lines) if ln.startswith("t,"))
    for r in range(h + 11, h + 16):
        c = lines[r].split(",")
        c[1] = "3.0"
        lines[r] = ",".join(c)
    return "\n".join(lines) + "\n"


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())  # hidden files included


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("FORCE_COLOR", "PYTHONWARNINGS")}
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _urik(*args: str, cwd: Path, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "urik_cli", *args], cwd=cwd, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _good_set(tmp: Path) -> dict[str, bytes]:
    """A full set in tmp/out: solve --urscript --plot, an rtde export, and a user's file."""
    (tmp / "p.csv").write_text(BASE, encoding="utf-8")
    r = run_cli(["solve", "p.csv", "--out", "out", "--urscript", "--plot", "--quiet"], tmp)
    assert r.code == 0, r.stderr
    r = run_cli(["export-urscript", "out/joints.csv", "--layout", "rtde", "-o",
                 "out/rtde.script"], tmp)
    assert r.code == 0, r.stderr
    (tmp / "out" / "notes.txt").write_text("mine\n", encoding="utf-8")
    (tmp / "out" / "speeds.png.txt").write_text("mine too\n", encoding="utf-8")
    snap = _snapshot(tmp / "out")
    assert {"program.script", "program_stream.py", "rtde.script", "joints.png"} <= set(snap)
    return snap


# --------------------------------------------------------------------------- pre-filled folders


def test_failing_resolve_leaves_no_program_of_the_older_run(tmp_path: Path) -> None:
    _good_set(tmp_path)
    (tmp_path / "p.csv").write_text(_failing_csv(), encoding="utf-8")
    r = run_cli(["solve", "p.csv", "--out", "out", "--urscript", "--quiet"], tmp_path)
    assert r.crash is None and r.code in (1, 2), r.stderr
    assert ".urik-stage" not in r.stderr, "the message names the staging directory"
    assert _names(tmp_path / "out") == ["joints.csv", "notes.txt", "report.json",
                                         "speeds.png.txt"]
    rep = json.loads((tmp_path / "out" / "report.json").read_text(encoding="utf-8"))
    assert rep["ok"] is False
    assert (tmp_path / "out" / "notes.txt").read_text(encoding="utf-8") == "mine\n"


def test_resolve_without_options_replaces_the_whole_set(tmp_path: Path) -> None:
    _good_set(tmp_path)
    r = run_cli(["solve", "p.csv", "--out", "out", "--quiet"], tmp_path)
    assert r.code == 0, r.stderr
    assert _names(tmp_path / "out") == ["joints.csv", "notes.txt", "report.json",
                                         "speeds.png.txt"]


def test_export_replaces_only_its_program_files(tmp_path: Path) -> None:
    snap = _good_set(tmp_path)
    r = run_cli(["export-urscript", "out/joints.csv"], tmp_path)  # embedded: no streamer
    assert r.code == 0, r.stderr
    names = _names(tmp_path / "out")
    assert "program_stream.py" not in names  # it belonged to the rtde export it replaces
    for keep in ("joints.csv", "report.json", "joints.png", "rtde.script", "notes.txt"):
        assert (tmp_path / "out" / keep).read_bytes() == snap[keep]


def test_plot_and_compare_commit_their_own_files(tmp_path: Path) -> None:
    snap = _good_set(tmp_path)
    os.unlink(tmp_path / "out" / "joints.png")
    r = run_cli(["plot", "out"], tmp_path)
    assert r.code == 0, r.stderr
    assert (tmp_path / "out" / "joints.png").is_file()
    r = run_cli(["compare", "p.csv", "--out", "out"], tmp_path)
    assert r.code == 0, r.stderr
    names = set(_names(tmp_path / "out"))
    assert names == set(snap) | {"compare.json"}


def test_legacy_temporaries_and_dead_stages_are_cleaned(tmp_path: Path) -> None:
    _good_set(tmp_path)
    out = tmp_path / "out"
    (out / ".joints.csv.abc123.tmp").write_bytes(b"x" * 100)
    (out / ".joints.4242.tmp.png").write_bytes(b"x")
    (out / ".urik-stage-dead").mkdir()
    (out / ".urik-stage-dead" / "joints.csv").write_bytes(b"half")
    (out / ".my-own-hidden").write_text("keep", encoding="utf-8")
    r = run_cli(["solve", "p.csv", "--out", "out", "--quiet"], tmp_path)
    assert r.code == 0, r.stderr
    assert _names(out) == [".my-own-hidden", "joints.csv", "notes.txt", "report.json",
                           "speeds.png.txt"]


# --------------------------------------------------------------------------- outputs vs inputs


def test_output_naming_an_input_is_refused(tmp_path: Path) -> None:
    snap = _good_set(tmp_path)
    for args in (["export-urscript", "out/joints.csv", "-o", "out/joints.csv"],
                 ["export-urscript", "out/joints.csv", "-o", "out/report.json"],
                 ["export-urscript", "out/joints.csv", "-o", "./out/../out/joints.csv"]):
        r = run_cli(args, tmp_path)
        assert r.crash is None and r.code == 2, (args, r.stderr)
        assert "would overwrite the input" in r.stderr, r.stderr
    assert _snapshot(tmp_path / "out") == snap
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "joints.csv").write_text(BASE, encoding="utf-8")  # a path named so
    r = run_cli(["solve", "in/joints.csv", "--out", "in", "--quiet"], tmp_path)
    assert r.code == 2 and "would overwrite the input" in r.stderr, r.stderr
    assert (tmp_path / "in" / "joints.csv").read_text(encoding="utf-8") == BASE
    assert _names(tmp_path / "in") == ["joints.csv"]


def test_export_to_a_folder_is_refused(tmp_path: Path) -> None:
    _good_set(tmp_path)
    r = run_cli(["export-urscript", "out/joints.csv", "-o", "out"], tmp_path)
    assert r.code == 2 and "names a folder" in r.stderr, r.stderr


# --------------------------------------------------------------------------- signals


def _kill_while_writing(tmp: Path, sig: int) -> subprocess.CompletedProcess:
    """Start a long solve into tmp/out (which holds a good set), send ``sig`` once its staged
    joints.csv has passed 1 MB, and return the finished process."""
    (tmp / "long.yaml").write_text(_long_yaml(400.0), encoding="utf-8")  # 200,001 rows
    p = _urik("solve", "long.yaml", "--out", "out", "--urscript", "--quiet", cwd=tmp)
    deadline = time.monotonic() + 60
    sent = False
    while time.monotonic() < deadline and p.poll() is None:
        staged = [s / "joints.csv" for s in (tmp / "out").glob(".urik-stage-*")]
        if any(f.is_file() and f.stat().st_size > 1_000_000 for f in staged):
            p.send_signal(sig)
            sent = True
            break
        time.sleep(0.005)
    out, err = p.communicate(timeout=60)
    assert sent, f"the run ended before it was killed: {err}"
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_mid_write_keeps_the_old_set(tmp_path: Path, sig: int, code: int) -> None:
    snap = _good_set(tmp_path)
    p = _kill_while_writing(tmp_path, sig)
    assert p.returncode == code, p.stderr
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert _snapshot(tmp_path / "out") == snap
    assert _names(tmp_path / "out") == sorted(snap), "temporary files left"


def test_sigkill_inside_the_commit_is_rolled_forward(tmp_path: Path) -> None:
    """A process killed between two renames of its commit leaves the journal; the next urik
    run on the folder finishes that commit: the folder holds the new set, whole."""
    _good_set(tmp_path)
    (tmp_path / "q.csv").write_text(BASE.replace("-0.4919,", "-0.4918,"), encoding="utf-8")
    code = (
        "import os, sys\n"
        "import urik_cli.outputs as o\n"
        "real = os.replace\n"
        "n = [0]\n"
        "def rep(a, b):\n"
        "    n[0] += 1\n"
        "    if n[0] == 3:\n"  # journal, joints.csv, then die before report.json
        "        os._exit(9)\n"
        "    real(a, b)\n"
        "o.os.replace = rep\n"
        "from urik_cli.cli import main\n"
        "main(['solve', 'q.csv', '--out', 'out', '--quiet'])\n"
    )
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_env(),
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 9, p.stderr
    assert (tmp_path / "out" / outputs.JOURNAL).is_file()
    r = run_cli(["export-urscript", "out/joints.csv"], tmp_path)  # any urik run recovers
    assert r.code == 0, r.stderr
    names = _names(tmp_path / "out")
    assert names == ["joints.csv", "notes.txt", "program.script", "program_call.script",
                     "report.json", "speeds.png.txt"]
    rep = json.loads((tmp_path / "out" / "report.json").read_text(encoding="utf-8"))
    assert rep["source"] == "q.csv"
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    (fresh / "q.csv").write_text((tmp_path / "q.csv").read_text(encoding="utf-8"),
                                 encoding="utf-8")
    assert run_cli(["solve", "q.csv", "--out", "o", "--quiet"], fresh).code == 0
    assert (fresh / "o" / "joints.csv").read_bytes() == (
        tmp_path / "out" / "joints.csv").read_bytes()


# --------------------------------------------------------------------------- full disk


def _mount_tmpfs(d: Path, size: str) -> bool:
    if not sys.platform.startswith("linux") or os.geteuid() != 0:
        return False
    d.mkdir()
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)],
                       capture_output=True)
    return p.returncode == 0


def test_full_file_system_keeps_the_old_set(tmp_path: Path, monkeypatch) -> None:
    """On a 2 MB tmpfs (root) a 100,000-row solve cannot fit: exit 2, 'No space left', the old
    set as it was, nothing else. Without root the same with an injected ENOSPC."""
    disk = tmp_path / "disk"
    mounted = _mount_tmpfs(disk, "2m")
    if not mounted:
        disk.mkdir(exist_ok=True)
    try:
        (disk / "p.csv").write_text(BASE, encoding="utf-8")
        assert run_cli(["solve", "p.csv", "--out", "out", "--quiet"], disk).code == 0
        snap = _snapshot(disk / "out")
        (disk / "long.yaml").write_text(_long_yaml(200.0), encoding="utf-8")
        if not mounted:
            real = outputs._write_chunks

            def full(f, chunks):
                real(f, chunks)
                raise OSError(28, "No space left on device")

            monkeypatch.setattr(outputs, "_write_chunks", full)
        r = run_cli(["solve", "long.yaml", "--out", "out", "--urscript", "--quiet"], disk)
        assert r.crash is None and r.code == 2, r.stderr
        assert "No space left on device" in r.stderr
        assert ".urik-stage" not in r.stderr, "the message names the staging directory"
        assert _snapshot(disk / "out") == snap
        assert _names(disk / "out") == sorted(snap)
    finally:
        if mounted:
            subprocess.run(["umount", str(disk)], check=False)


# --------------------------------------------------------------------------- concurrent runs


def test_a_second_writer_is_refused_while_the_folder_is_locked(tmp_path: Path) -> None:
    snap = _good_set(tmp_path)
    with outputs.OutputSet(tmp_path / "out", replaces=["x.txt"]):
        r = run_cli(["solve", "p.csv", "--out", "out", "--quiet"], tmp_path)
        assert r.code == 2 and "another urik run" in r.stderr, r.stderr
        with pytest.raises(OutputError, match="another urik run"):
            outputs.write_files({tmp_path / "out" / "y.txt": "y"})
    assert _snapshot(tmp_path / "out") == snap


def test_a_killed_lock_holder_does_not_block(tmp_path: Path) -> None:
    _good_set(tmp_path)
    code = ("import os, time\nfrom urik_cli.outputs import OutputSet\n"
            "s = OutputSet('out', replaces=['x']).__enter__()\nprint('locked', flush=True)\n"
            "time.sleep(60)\n")
    p = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, env=_env(),
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None and p.stdout.readline().strip() == "locked"
    r = run_cli(["solve", "p.csv", "--out", "out", "--quiet"], tmp_path)
    assert r.code == 2 and "another urik run" in r.stderr
    p.kill()
    p.wait()
    r = run_cli(["solve", "p.csv", "--out", "out", "--quiet"], tmp_path)
    assert r.code == 0, r.stderr
    assert not any(n.startswith(".") for n in _names(tmp_path / "out"))


def test_two_concurrent_solves_leave_one_whole_set(tmp_path: Path) -> None:
    """Two processes solve different paths into one folder at the same time: each ends with 0
    (it won) or 2 (refused: the folder was locked), and the folder holds the set of exactly
    one of them, byte for byte what that path gives alone."""
    (tmp_path / "a.yaml").write_text(_long_yaml(60.0), encoding="utf-8")
    (tmp_path / "b.yaml").write_text(_long_yaml(61.0), encoding="utf-8")
    alone = {}
    for name in ("a", "b"):
        assert run_cli(["solve", f"{name}.yaml", "--out", f"alone_{name}", "--urscript",
                        "--quiet"], tmp_path).code == 0
        alone[name] = _snapshot(tmp_path / f"alone_{name}")
    for _ in range(3):
        procs = [_urik("solve", f"{n}.yaml", "--out", "race", "--urscript", "--quiet",
                       cwd=tmp_path) for n in ("a", "b")]
        res = [(p.wait(timeout=120), p.stderr.read()) for p in procs]  # type: ignore[union-attr]
        for p in procs:
            p.stdout.close()  # type: ignore[union-attr]
            p.stderr.close()  # type: ignore[union-attr]
        for rc, err in res:
            assert rc in (0, 2), err
            assert "Traceback" not in err
            if rc == 2:
                assert "another urik run" in err, err
        assert any(rc == 0 for rc, _ in res)
        got = _snapshot(tmp_path / "race")
        assert _names(tmp_path / "race") == sorted(got)
        rep = json.loads(got["report.json"])
        winner = rep["source"][0]
        ref = alone[winner]
        assert got.keys() == ref.keys()
        assert got["joints.csv"] == ref["joints.csv"]
        assert got["program.script"] == ref["program.script"]


def test_pid_lock_file_fallback(tmp_path: Path) -> None:
    """Where flock is missing the lock is an O_EXCL file naming its pid: a live owner makes
    the second writer wait its turn (refused), a dead owner's file is taken over, and the file
    goes with the release."""
    a = outputs._Lock(tmp_path)
    a._acquire_file()
    lock = tmp_path / outputs._LOCK_FILE
    assert lock.read_text() == str(os.getpid())
    with pytest.raises(OutputError, match=f"pid {os.getpid()}"):
        outputs._Lock(tmp_path)._acquire_file()
    a.release()
    assert not lock.exists()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    lock.write_text(dead)  # left by a killed process
    b = outputs._Lock(tmp_path)
    b._acquire_file()
    assert lock.read_text() == str(os.getpid())
    b.release()


def test_export_elsewhere_reads_a_locked_and_recovered_folder(tmp_path: Path) -> None:
    """export-urscript -o into another folder takes the lock of the folder it reads: refused
    while a run writes there."""
    _good_set(tmp_path)
    with outputs.OutputSet(tmp_path / "out", replaces=["x.txt"]):
        r = run_cli(["export-urscript", "out/joints.csv", "-o", "else/prog.script"], tmp_path)
        assert r.code == 2 and "another urik run" in r.stderr, r.stderr
    assert not (tmp_path / "else").exists()
    r = run_cli(["export-urscript", "out/joints.csv", "-o", "else/prog.script"], tmp_path)
    assert r.code == 0, r.stderr
    assert _names(tmp_path / "else") == ["prog.script", "prog_call.script"]


def test_files_urik_did_not_write_are_never_replaced(tmp_path: Path) -> None:
    """A user's own joints.csv or program.script in the output folder stops the commit (exit
    2, the file as it was, nothing else written); an empty file or a name given with -o is
    replaced."""
    (tmp_path / "p.csv").write_text(BASE, encoding="utf-8")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "joints.csv").write_text("a,b\n1,2\n", encoding="utf-8")
    r = run_cli(["solve", "p.csv", "--out", "mine", "--quiet"], tmp_path)
    assert r.code == 2 and "not written by urik" in r.stderr, r.stderr
    assert _names(mine) == ["joints.csv"]
    assert (mine / "joints.csv").read_text(encoding="utf-8") == "a,b\n1,2\n"
    (mine / "joints.csv").write_bytes(b"")  # an empty file holds nothing to lose
    (mine / "program.script").write_text("def mine():\nend\n", encoding="utf-8")
    assert run_cli(["solve", "p.csv", "--out", "mine", "--quiet"], tmp_path).code == 0
    r = run_cli(["export-urscript", "mine/joints.csv"], tmp_path)
    assert r.code == 2 and "program.script exists and was not written by urik" in r.stderr
    assert (mine / "program.script").read_text(encoding="utf-8") == "def mine():\nend\n"
    r = run_cli(["export-urscript", "mine/joints.csv", "-o", "mine/program.script"], tmp_path)
    assert r.code == 0, r.stderr  # named explicitly: replaced
    assert _names(mine) == ["joints.csv", "program.script", "program_call.script",
                            "report.json"]


def test_stream_into_a_closed_pipe_stops_quietly(tmp_path: Path) -> None:
    """`urik stream ... | head -1`: the reader goes away; urik stops with 141 (128 + SIGPIPE)
    and no traceback, not 1 (which means "solved, with violations")."""
    lines = BASE.splitlines()
    h = next(i for i, ln in enumerate(lines) if ln.startswith("t,"))
    rows = [ln.split(",", 1)[1] for ln in lines[h + 1:]]
    # the arc, then its last pose held (rest): no row the stream would stop at (a wrap back to
    # the first pose jumps, and a fast stream reaches it inside the pipe's buffer, exit 1)
    text = lines[h] + "\n" + "".join(f"{k * 0.002!r},{rows[min(k, len(rows) - 1)]}\n"
                                     for k in range(3000))
    p = subprocess.Popen([sys.executable, "-m", "urik_cli", "stream", "--robot", "ur5e"],
                         cwd=tmp_path, env=_env(), stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert p.stdout is not None and p.stdin is not None
    import threading

    def feed() -> None:
        try:
            p.stdin.write(text.encode())  # type: ignore[union-attr]
            p.stdin.close()  # type: ignore[union-attr]
        except BrokenPipeError:
            pass

    th = threading.Thread(target=feed, daemon=True)
    th.start()
    assert p.stdout.readline().startswith(b"step,t,q1")
    p.stdout.close()  # the reader leaves after the header
    th.join(timeout=60)
    err = p.stderr.read().decode() if p.stderr else ""
    assert p.wait(timeout=60) == 141, err
    assert "Traceback" not in err


def test_a_refused_run_never_removes_the_folder_another_run_holds(tmp_path: Path,
                                                                   monkeypatch) -> None:
    """Two runs make the same new folder: the one refused by the other's lock (which may not
    have staged anything yet: the folder is empty) thought it made the folder too, and
    removed it as its own when it gave up; the winner then failed with 'No such file or
    directory' (seen under load in test_two_concurrent_solves_leave_one_whole_set). The
    refused run leaves the folder alone; the winner stages, commits and leaves one set."""
    folder = tmp_path / "race"
    winner = outputs.OutputSet(folder, replaces=["x.txt"])
    winner._created = True
    outputs.ensure_dir(folder)
    winner._lock.acquire()  # (the winner between its lock and its staging directory)
    real_exists = Path.exists
    monkeypatch.setattr(Path, "exists", lambda p: False if p == folder else real_exists(p))
    with pytest.raises(OutputError, match="another urik run"):
        outputs.OutputSet(folder, replaces=["x.txt"]).__enter__()
    monkeypatch.undo()
    assert folder.is_dir()
    winner._lock.release()
    with outputs.OutputSet(folder, replaces=["x.txt"]) as s:
        s.write("x.txt", "one set\n")
        s.commit()
    assert _names(folder) == ["x.txt"]


def test_an_interrupt_whose_exception_was_lost_still_keeps_the_old_set(tmp_path: Path,
                                                                       monkeypatch) -> None:
    """A SIGINT whose KeyboardInterrupt Python lost (raised inside a finalizer, where it is
    only printed) let the run go on, commit its set and exit 0 (seen once in
    test_signal_mid_write_keeps_the_old_set under load). The handler records the interrupt:
    no set commits after it, and the run exits 130 with the old set in place."""
    from urik_cli.cli import main

    snap = _good_set(tmp_path)
    (tmp_path / "q.csv").write_text(BASE.replace("-0.4919,", "-0.4918,"), encoding="utf-8")
    real = outputs.OutputSet.write

    def write(self, name, data):
        if name == "joints.csv":
            outputs.note_interrupt()  # (the handler ran; its exception went nowhere)
        return real(self, name, data)

    monkeypatch.setattr(outputs.OutputSet, "write", write)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        main(["solve", "q.csv", "--out", "out", "--urscript", "--quiet"])
    assert e.value.code == 130
    assert _snapshot(tmp_path / "out") == snap
    assert _names(tmp_path / "out") == sorted(snap), "temporary files left"
    monkeypatch.undo()
    with pytest.raises(SystemExit) as e:  # (the next run starts clear)
        main(["solve", str(tmp_path / "q.csv"), "--out", str(tmp_path / "out"), "--quiet"])
    assert e.value.code == 0
