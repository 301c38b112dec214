"""URScript export: programs re-read by a strict reader, executed, and the safety gates."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_jointfile import smooth_q, write_trajectory
from urscript_reader import Machine, ReadError, check_calls, load_catalogue, parse

from urik_cli.errors import OptionError, SafetyError
from urik_cli.jointfile import read_joint_file
from urik_cli.robots import get_robot
from urik_cli.rtde_stream import REG_DONE, REG_Q, REG_SEQ, REG_STATE
from urik_cli.urscript import (
    ARRIVAL_TOL,
    ExportOptions,
    check_safe,
    export_program,
    q_checksum,
    write_program,
)

CATALOGUE = Path(__file__).resolve().parents[2] / "shared" / "urscript-catalogue"


@pytest.fixture(scope="module")
def catalogue() -> dict:
    if not CATALOGUE.is_dir():
        pytest.skip("../shared/urscript-catalogue absent")
    return load_catalogue(CATALOGUE)


def _jf(tmp_path: Path, n: int = 1234, **kw):
    return read_joint_file(write_trajectory(tmp_path, smooth_q(n), **kw))


def _servo(m: Machine) -> list[tuple[list, list]]:
    return [(a[0], a[1:]) for name, a, _ in m.log if name == "servoj"]


# ---------------------------------------------------------------- embedded layout
def test_embedded_program_replays_rows_exactly(tmp_path: Path, catalogue: dict) -> None:
    jf = _jf(tmp_path)
    opts = ExportOptions()
    res = export_program(jf, opts)
    prog = parse(res.script)
    called = set(check_calls(prog, catalogue))
    assert {"movej", "servoj", "stopj", "get_actual_joint_positions", "norm", "popup"} <= called
    m = Machine(prog).run()
    assert not m.halted
    assert m.log[0][0] == "movej" and m.log[0][1][0] == jf.q[0].tolist()
    assert m.log[0][2] == {"a": 0.5, "v": 0.5}
    servo = _servo(m)
    hold = math.ceil(0.2 * 500) + 1
    assert len(servo) == jf.n + hold == res.n_servo + res.hold
    q = np.array([s[0] for s in servo])
    np.testing.assert_array_equal(q[:jf.n], jf.q)  # exact, not just 1e-9
    assert np.all(q[jf.n:] == jf.q[-1]) and hold * 0.002 >= 0.2
    assert all(s[1] == [0, 0, 0.002, 0.2, 2000.0] for s in servo)
    assert m.log[-1][0] == "stopj"
    assert res.checksum == q_checksum(jf.q) and res.checksum in res.script
    # program grows far slower than one line per sample
    assert res.lines / jf.n < 0.05
    assert "robot: ur5e" in res.script and "joints.csv" in res.script


def test_header_names_settings(tmp_path: Path) -> None:
    res = export_program(_jf(tmp_path, 50), ExportOptions(lookahead=0.1, gain=500))
    head = [c for c in parse(res.script).comments]
    text = "\n".join(head)
    for needle in ("urik 0.1.0", "ur5e", "joints.csv", "switch", "500.0 Hz", "0.1 s",
                   "gain = 500.0", "sha256"):
        assert needle in text


def test_arrival_check_halts_before_servo(tmp_path: Path) -> None:
    res = export_program(_jf(tmp_path, 20), ExportOptions())
    m = Machine(parse(res.script))
    orig = m._builtin

    def off_target(name, args, kwargs):
        out = orig(name, args, kwargs)
        if name == "movej":
            m.actual_q = [v + 2 * ARRIVAL_TOL for v in args[0]]
        return out

    m._builtin = off_target  # type: ignore[method-assign]
    m.run()
    assert m.halted and not _servo(m) and m.log[-1][0] == "popup"
    # a controller slower than servoj t (CB3 at 125 Hz for a 500 Hz export) also halts
    m2 = Machine(parse(res.script), steptime=0.008).run()
    assert m2.halted and not _servo(m2)


def test_decimation_keeps_last_row(tmp_path: Path) -> None:
    jf = _jf(tmp_path, 1000)
    res = export_program(jf, ExportOptions(decimate=7))
    servo = _servo(Machine(parse(res.script)).run())
    n = math.ceil(1000 / 7) + 1  # rows 0, 7, ..., 994 and the last (999)
    hold = math.ceil(0.2 / 0.014 - 1e-9) + 1
    assert res.n_servo == n and len(servo) == n + hold
    q = np.array([s[0] for s in servo[:n]])
    np.testing.assert_array_equal(q[:-1], jf.q[::7])
    np.testing.assert_array_equal(q[-1], jf.q[-1])
    assert servo[0][1][2] == pytest.approx(0.014)
    assert hold * 0.014 >= 0.2


def test_single_row_is_movej_and_hold(tmp_path: Path) -> None:
    res = export_program(_jf(tmp_path, 1), ExportOptions())
    m = Machine(parse(res.script)).run()
    servo = _servo(m)
    assert len(servo) == 1 + 101 and all(s[0] == servo[0][0] for s in servo)


def test_deterministic_bytes(tmp_path: Path) -> None:
    jf = _jf(tmp_path, 300)
    a = export_program(jf, ExportOptions())
    b = export_program(read_joint_file(jf.path), ExportOptions())
    assert a.script == b.script
    out1, out2 = tmp_path / "p1.script", tmp_path / "p2.script"
    write_program(a, out1)
    write_program(b, out2)
    assert out1.read_bytes() == out2.read_bytes() == a.script.encode("ascii")
    assert not list(tmp_path.glob(".*.tmp"))


def test_large_program_warns(tmp_path: Path) -> None:
    res = export_program(_jf(tmp_path, 6000), ExportOptions())
    assert res.warnings and "--decimate" in res.warnings[0] and "--layout rtde" in res.warnings[0]
    assert not export_program(_jf(tmp_path / "s", 6000),
                              ExportOptions(decimate=2)).warnings


def test_no_report_defaults_with_note(tmp_path: Path) -> None:
    jf = _jf(tmp_path, 10, report=False)
    res = export_program(jf, ExportOptions())
    assert any("ur5e" in w for w in res.warnings) and any("500" in w for w in res.warnings)
    res125 = export_program(read_joint_file(
        write_trajectory(tmp_path / "b", smooth_q(10, fc=125.0), fc=125.0, report=False)),
        ExportOptions(fc=125.0))
    assert "0.008, 0.2" in res125.script


# ---------------------------------------------------------------- rtde layout
def _play_streamer(m: Machine, rows: np.ndarray, tamper=None) -> None:
    """The PC side of the protocol (as program_stream.py does it), run at each register read."""
    state = {"sent": 0}

    def step(mm: Machine) -> None:
        if mm.outputs_int.get(REG_STATE) != 1:
            return
        done, sent = mm.outputs_int.get(REG_DONE, 0), state["sent"]
        if done == sent and sent < len(rows):
            q = rows[sent] if tamper is None else tamper(sent, rows[sent])
            for h in range(6):
                mm.inputs_float[REG_Q + h] = float(q[h])
            mm.inputs_int[REG_SEQ] = sent + 1
            state["sent"] += 1
        elif done == sent == len(rows):
            mm.inputs_int[REG_SEQ] = -1

    m.on_input = step


def test_rtde_program_streams_every_row(tmp_path: Path, catalogue: dict) -> None:
    jf = _jf(tmp_path, 700)
    res = export_program(jf, ExportOptions(layout="rtde"))
    prog = parse(res.script)
    called = set(check_calls(prog, catalogue))
    assert {"read_input_float_register", "read_input_integer_register",
            "write_output_integer_register", "servoj", "stopj"} <= called
    m = Machine(prog)
    _play_streamer(m, jf.q)
    m.run()
    servo = _servo(m)
    assert not m.halted and m.outputs_int[REG_STATE] == 2
    q = np.array([s[0] for s in servo])
    np.testing.assert_array_equal(q[:jf.n], jf.q)
    assert len(servo) == jf.n + res.hold and np.all(q[jf.n:] == jf.q[-1])
    assert m.log[0][0] == "movej" and m.log[0][1][0] == jf.q[0].tolist()
    assert m.log[-1][0] == "stopj"


def test_rtde_program_halts_on_streamed_jump(tmp_path: Path) -> None:
    jf = _jf(tmp_path, 100)
    res = export_program(jf, ExportOptions(layout="rtde"))
    m = Machine(parse(res.script))
    _play_streamer(m, jf.q, tamper=lambda r, q: q + np.eye(6)[2] * 0.1 if r == 40 else q)
    m.run()
    assert m.halted and m.outputs_int[REG_STATE] == 3
    assert len(_servo(m)) == 40  # rows 0..39 servoed, the jump never


def test_rtde_program_stops_when_stream_stalls(tmp_path: Path) -> None:
    jf = _jf(tmp_path, 100)
    res = export_program(jf, ExportOptions(layout="rtde"))
    m = Machine(parse(res.script))
    _play_streamer(m, jf.q[:30])
    orig = m.on_input

    def stall(mm: Machine) -> None:  # streamer dies after row 30, never sends -1
        if mm.inputs_int.get(REG_SEQ, 0) < 30:
            orig(mm)

    m.on_input = stall
    m.run()
    servo = _servo(m)
    assert not m.halted and m.outputs_int[REG_STATE] == 3 and m.log[-1][0] == "stopj"
    assert all(s[0] == jf.q[29].tolist() for s in servo[30:])


def test_streamer_compiles_and_checks_its_data(tmp_path: Path) -> None:
    jf = _jf(tmp_path, 250)
    res = export_program(jf, ExportOptions(layout="rtde", decimate=3))
    assert res.streamer is not None
    compile(res.streamer, "program_stream.py", "exec")
    assert "import rtde" not in res.streamer and "import ur_rtde" not in res.streamer
    files = write_program(res, tmp_path / "program.script")
    assert [f.name for f in files] == ["program.script", "program_stream.py"]
    out = subprocess.run([sys.executable, str(files[1]), "--check"], capture_output=True,
                         text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f"{res.n_servo} rows, sha256[:16] {res.checksum}")
    # corrupt one base64 character: the streamer refuses before any network use
    text = files[1].read_text()
    i = text.index('DATA = """\n') + 20
    files[1].write_text(text[:i] + ("A" if text[i] != "A" else "B") + text[i + 1:])
    bad = subprocess.run([sys.executable, str(files[1]), "--check"], capture_output=True,
                         text=True, timeout=30)
    assert bad.returncode != 0 and "checksum" in bad.stderr


def test_urik_never_imports_rtde_libraries() -> None:
    code = ("import sys, urik_cli.urscript, urik_cli.rtde_stream, urik_cli.jointfile; "
            "print([m for m in sys.modules if 'rtde' in m and not m.startswith('urik_cli')])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "[]"


# ---------------------------------------------------------------- safety gates
def _refused(jf, opts: ExportOptions, out: Path) -> SafetyError:
    with pytest.raises(SafetyError) as e:
        write_program(export_program(jf, opts), out)
    assert not out.exists() and not out.with_name("program_stream.py").exists()
    assert e.value.exit_code == 1
    return e.value


@pytest.mark.parametrize("layout", ["embedded", "rtde"])
def test_jump_refused_naming_row_and_joint(tmp_path: Path, layout: str) -> None:
    q = smooth_q(200)
    q[120:, 3] += 0.1
    jf = read_joint_file(write_trajectory(tmp_path, q))
    err = _refused(jf, ExportOptions(layout=layout), tmp_path / "p.script")
    assert "q4" in err.what and "joints.csv:122 (step 120)" in err.where


def test_nan_refused(tmp_path: Path) -> None:
    jf = _jf(tmp_path, 50)
    q = jf.q.copy()
    q[17, 1] = np.nan
    err = _refused(dataclasses.replace(jf, q=q), ExportOptions(), tmp_path / "p.script")
    assert "q2" in err.what and "nan" in err.what and "step 17" in err.where


def test_limit_refused(tmp_path: Path) -> None:
    q = smooth_q(100)
    q[:, 2] += math.pi - 0.003  # elbow crosses +pi (peaks ~0.0044 above start near row 57)
    jf = read_joint_file(write_trajectory(tmp_path, q))
    err = _refused(jf, ExportOptions(), tmp_path / "p.script")
    first = int(np.argmax(q[:, 2] > math.pi))
    assert "q3" in err.what and "limits" in err.what and f"step {first})" in err.where


def test_robot_and_fc_mismatch_refused(tmp_path: Path) -> None:
    jf = _jf(tmp_path, 50)
    err = _refused(jf, ExportOptions(robot=get_robot("ur10e")), tmp_path / "p.script")
    assert "robot" in err.where
    err = _refused(jf, ExportOptions(fc=125.0), tmp_path / "p.script")
    assert "fc" in err.where
    # same arm under its 2025 name, and fc equal to 1e-9: accepted
    export_program(jf, ExportOptions(robot=get_robot("ur7e"), fc=500.0 * (1 + 1e-12)))


def test_report_problems_refused(tmp_path: Path) -> None:
    cases = {
        "unr": {"unreachable": [{"start": 10, "end": 12, "reason": "out of reach"}]},
        "ok": {"ok": False, "events": [{"step": 5, "t": 0.01, "kind": "jump"}]},
    }
    for name, rep in cases.items():
        jf = _jf(tmp_path / name, 30, report=rep)
        err = _refused(jf, ExportOptions(), tmp_path / name / "p.script")
        assert "report.json" in err.where
    jf = _jf(tmp_path / "ev", 30, events={9: "unreachable"})
    err = _refused(jf, ExportOptions(), tmp_path / "ev" / "p.script")
    assert "step 9" in err.where


def test_time_column_must_match_fc(tmp_path: Path) -> None:
    jf = read_joint_file(write_trajectory(tmp_path, smooth_q(40, fc=250.0), fc=500.0,
                                          t=np.arange(40) / 250.0))
    err = _refused(jf, ExportOptions(), tmp_path / "p.script")
    assert "column t" in err.where


def test_decimated_jump_bound_scales(tmp_path: Path) -> None:
    jf = _jf(tmp_path, 300)
    robot = get_robot("ur5e")
    check_safe(jf, robot, 500.0, 1e-6)
    every = dataclasses.replace(jf, q=jf.q[::10], t=jf.t[::10], indices=jf.indices[::10],
                                events=jf.events[::10], steps=jf.steps[::10], report=None)
    with pytest.raises(SafetyError):  # rows 10 periods apart: too far for one period
        check_safe(every, robot, 500.0, 1e-6)
    check_safe(every, robot, 50.0, 1e-6)
    export_program(jf, ExportOptions(decimate=10))  # bound scaled with N: accepted


@pytest.mark.parametrize("kw", [
    {"lookahead": 0.01}, {"lookahead": 0.3}, {"gain": 50}, {"gain": 3000},
    {"approach_speed": 0}, {"approach_speed": 2.0}, {"approach_accel": 1.5},
    {"layout": "socket"}, {"decimate": 0}, {"program_name": "bad name"},
    {"program_name": "urik_play"},
])
def test_options_validated(kw: dict) -> None:
    with pytest.raises(OptionError):
        ExportOptions(**kw)


# ---------------------------------------------------------------- the reader itself
@pytest.mark.parametrize("text", [
    "def p():\n  movej([0, 0, 0, 0, 0, 0])\n",                    # no end
    "def p():\n\tmovej([0, 0, 0, 0, 0, 0])\nend\n",              # tab
    "def p():\nmovej([0, 0, 0, 0, 0, 0])\nend\n",                # not indented
    "def p():\n  x = 1e-05\nend\n",                               # exponent form
    "def p():\n  if True:\n    x = 1\nend\n",                    # unbalanced
    "def p():\n  x = 1\n  foo bar\nend\n",                        # unknown statement
    "def p():\n  x = \"\u00e9\"\nend\n",                          # non-ASCII
    "def p():\n  x = 1\nend",                                     # no final newline
    "def p():\n  x = 1\nend\ndef q():\n  x = 1\nend\n",          # two programs
    "def p():\n  for i in range(3):\n  end\nend\n",              # outside the subset
])
def test_reader_rejects(text: str) -> None:
    with pytest.raises(ReadError):
        parse(text)


def test_catalogue_check_rejects_unknown_and_bad_arity(catalogue: dict) -> None:
    for body in ("servoj_fast([0, 0, 0, 0, 0, 0])", "servoj([0, 0, 0, 0, 0, 0])",
                 "stopj()", "movej([0, 0, 0, 0, 0, 0], b=1)"):
        with pytest.raises(ReadError):
            check_calls(parse(f"def p():\n  {body}\nend\n"), catalogue)
    check_calls(parse("def p():\n  movej([0, 0, 0, 0, 0, 0], v=0.1)\nend\n"), catalogue)


def test_servo_period_at_least_2ms(tmp_path: Path) -> None:
    jf = read_joint_file(write_trajectory(tmp_path, smooth_q(100, fc=1000.0, amp=0.1),
                                          fc=1000.0))
    with pytest.raises(OptionError, match="2 ms"):
        export_program(jf, ExportOptions())
    res = export_program(jf, ExportOptions(decimate=2))
    assert "servoj t = 0.002 s" in res.script
