"""Pose files as UR users have them (RTDE recordings, p[...] lines, extra and unit-labelled
columns, world-frame paths) solve to the joints of the equivalent plain CSV; options take the
units they say they take."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from urik_cli.cli import main
from urik_cli.kinematics import fk
from urik_cli.paths import pose_rows
from urik_cli.robots import get_robot
from urik_cli.rotations import rotvec_to_matrix

UR5E = get_robot("ur5e")
ROOT = Path(__file__).resolve().parents[1]
N = 600


_run = run_cli


def _joints(d: Path) -> np.ndarray:
    return np.loadtxt(d / "joints.csv", delimiter=",", skiprows=1, usecols=range(2, 8))


@pytest.fixture(scope="module")
def path():
    """A smooth rest-to-rest UR5e joint path (cubic law, within the speed and acceleration
    limits) away from singularities, its TCP poses (rows x..rz) and times."""
    tau = np.linspace(0.0, 1.0, N)[:, None]
    s = tau * tau * (3.0 - 2.0 * tau)
    q0 = np.array([0.3, -1.4, 1.6, -1.8, -1.5, 0.4])
    q = q0 + 0.05 * s * np.array([1, -1, 1, 1, -1, 1])
    T = fk(UR5E, q)
    t = np.arange(N) / 500.0
    return q, pose_rows(T), t


def _write(p: Path, text: str) -> Path:
    p.write_text(text, encoding="utf-8")
    return p


def _plain(tmp: Path, rows: np.ndarray, t: np.ndarray) -> Path:
    body = "\n".join(",".join(repr(float(v)) for v in [tt, *r]) for tt, r in zip(t, rows))
    return _write(tmp / "plain.csv", "t,x,y,z,rx,ry,rz\n" + body + "\n")


def _solve(capsys, f: Path, out: Path, *extra) -> tuple[int, str, np.ndarray]:
    code, _, err = _run(["solve", f, "--out", out, "-q", *extra], capsys)
    return code, err, (_joints(out) if (out / "joints.csv").exists() else np.zeros((0, 6)))


@pytest.fixture(scope="module")
def reference(tmp_path_factory, path):
    q, rows, t = path
    d = tmp_path_factory.mktemp("ref")
    f = _plain(d, rows, t)
    with pytest.raises(SystemExit) as e:
        main(["solve", str(f), "--out", str(d / "out"), "-q"])
    assert e.value.code == 0
    ref = _joints(d / "out")
    np.testing.assert_allclose(ref, q, atol=1e-9)
    return ref


@pytest.mark.parametrize("delim", [",", " "])
def test_rtde_recording_solves_like_the_plain_csv(tmp_path, capsys, path, reference, delim):
    """UR's recorders: ur_rtde writes commas, the RTDE client library's record.py spaces;
    timestamp is controller time (not from 0), dozens of other fields are recorded."""
    q, rows, t = path
    names = (["timestamp"] + [f"actual_q_{k}" for k in range(6)]
             + [f"actual_TCP_pose_{k}" for k in range(6)] + ["speed_scaling", "robot_mode"]
             + [f"actual_qd_{k}" for k in range(6)])
    q_rec = q + 1e-4  # measured joints: what --start-q would take
    data = np.column_stack([1234.5 + t, q_rec, rows, np.ones(N), np.full(N, 7.0),
                            np.zeros((N, 6))])
    body = "\n".join(delim.join(repr(float(v)) for v in r) for r in data)
    f = _write(tmp_path / "rec.csv", delim.join(names) + "\n" + body + "\n")
    code, err, got = _solve(capsys, f, tmp_path / "o")
    assert code == 0, err
    np.testing.assert_allclose(got, reference, rtol=0, atol=1e-12)
    rep = json.loads((tmp_path / "o" / "report.json").read_text())
    notes = " ".join(rep["notes"])
    assert "actual_TCP_pose_0..5" in notes and "actual_q_0..5" in notes
    assert rep["steps"] == N
    # the recorded joints are the start posture; --start-q wins over them
    assert "start.q" in rep["start_note"]


def test_pose_literal_lines_solve_like_the_plain_csv(tmp_path, capsys, path, reference):
    _, rows, _ = path
    text = "# copied from the pendant\n" + "\n".join(
        "p[" + ", ".join(repr(float(v)) for v in r) + "]" for r in rows) + "\n"
    f = _write(tmp_path / "poses.txt", text)
    code, err, got = _solve(capsys, f, tmp_path / "o", "--fc", "500")
    assert code == 0, err
    np.testing.assert_allclose(got, reference, rtol=0, atol=1e-12)


def test_bad_pose_literal_line_names_the_line(tmp_path, capsys, path):
    _, rows, _ = path
    lines = ["p[" + ", ".join(repr(float(v)) for v in r) + "]" for r in rows[:5]]
    lines[3] = "p[0.1, 0.2, 0.3]"
    f = _write(tmp_path / "poses.txt", "\n".join(lines) + "\n")
    code, _, err = _run(["solve", f, "--out", tmp_path / "o", "-q"], capsys)
    assert code == 2 and "poses.txt:4" in err and "p[x, y, z, rx, ry, rz]" in err
    assert not (tmp_path / "o").exists()


def test_extra_columns_are_ignored_with_one_warning_and_strict_refuses(tmp_path, capsys, path,
                                                                       reference):
    _, rows, t = path
    body = "\n".join(",".join([repr(float(tt)), *map(repr, map(float, r)), "0.25", "open"])
                     for tt, r in zip(t, rows))
    f = _write(tmp_path / "x.csv", "t,x,y,z,rx,ry,rz,speed,gripper\n" + body + "\n")
    code, err, got = _solve(capsys, f, tmp_path / "o")
    assert code == 0
    assert err.count("warning:") == 1 and "speed, gripper" in err
    np.testing.assert_allclose(got, reference, rtol=0, atol=1e-12)
    code, _, err = _run(["solve", f, "--out", tmp_path / "s", "-q", "--strict"], capsys)
    assert code == 2 and "'speed'" in err and not (tmp_path / "s").exists()


def test_units_in_header_names(tmp_path, capsys, path, reference):
    _, rows, t = path
    conv = np.column_stack([t * 1000.0, rows[:, :3] * 1000.0, np.degrees(rows[:, 3:])])
    body = "\n".join(";".join(repr(float(v)) for v in r) for r in conv)
    f = _write(tmp_path / "u.csv", "t [ms]; x (mm); y (mm); z (mm); rx [deg]; ry [deg]; "
                                   "rz [deg]\n" + body + "\n")
    code, err, got = _solve(capsys, f, tmp_path / "o")
    assert code == 0, err
    np.testing.assert_allclose(got, reference, rtol=0, atol=1e-9)
    bad = _write(tmp_path / "b.csv", "t,x (mm),y (m),z (mm),rx,ry,rz\n0,1,2,3,0,0,0\n")
    code, _, err = _run(["solve", bad, "--out", tmp_path / "b", "-q"], capsys)
    assert code == 2 and "different units" in err


def test_world_frame_path_with_base(tmp_path, capsys, path, reference):
    """A path written in a cell frame, the robot's base at B in it: --base maps it back."""
    _, rows, t = path
    base = np.array([0.8, -0.2, 0.75, 0.0, 0.0, math.pi / 2])
    B = np.eye(4)
    B[:3, :3] = rotvec_to_matrix(base[3:])
    B[:3, 3] = base[:3]
    T = np.empty((N, 4, 4))
    T[:] = np.eye(4)
    T[:, :3, :3] = rotvec_to_matrix(rows[:, 3:])
    T[:, :3, 3] = rows[:, :3]
    world = pose_rows(B @ T)
    f = _plain(tmp_path, world, t)
    code, err, got = _solve(capsys, f, tmp_path / "o", "--base",
                            ",".join(repr(float(v)) for v in base))
    assert code == 0, err
    np.testing.assert_allclose(got, reference, rtol=0, atol=1e-9)
    # the same base in mm and degrees
    mm = ",".join(repr(float(v)) for v in [*(base[:3] * 1000), *np.degrees(base[3:])])
    f2 = _write(tmp_path / "w_mm.csv", "t,x,y,z,rx,ry,rz\n" + "\n".join(
        ",".join(repr(float(v)) for v in [tt, *(r[:3] * 1000), *np.degrees(r[3:])])
        for tt, r in zip(t, world)) + "\n")
    code, err, got = _solve(capsys, f2, tmp_path / "o2", "--base", mm, "--units", "mm",
                            "--angles", "deg")
    assert code == 0, err
    np.testing.assert_allclose(got, reference, rtol=0, atol=1e-9)


def test_start_q_and_tool_take_the_units_flags(tmp_path, capsys, path):
    """--units/--angles apply to every length and angle the command takes: the CSV columns,
    --tool and --start-q alike."""
    q, _, t = path
    tool = np.eye(4)
    tool[2, 3] = 0.051
    rows = pose_rows(fk(UR5E, q, tool))
    q_start = q[0] - 2 * math.pi * np.array([0, 0, 0, 0, 0, 1])  # wrist 3 one turn down
    f_si = _plain(tmp_path, rows, t)
    code, err, ref = _solve(capsys, f_si, tmp_path / "si", "--tool", "0,0,0.051",
                            "--start-q", ",".join(repr(float(v)) for v in q_start))
    assert code == 0, err
    np.testing.assert_allclose(ref, q - 2 * math.pi * np.array([0, 0, 0, 0, 0, 1]), atol=1e-9)
    conv = np.column_stack([t, rows[:, :3] * 1000.0, np.degrees(rows[:, 3:])])
    f_mm = _write(tmp_path / "mm.csv", "t,x,y,z,rx,ry,rz\n" + "\n".join(
        ",".join(repr(float(v)) for v in r) for r in conv) + "\n")
    deg = "[" + ", ".join(repr(float(v)) for v in np.degrees(q_start)) + "]"
    code, err, got = _solve(capsys, f_mm, tmp_path / "mm", "--units", "mm", "--angles", "deg",
                            "--tool", "0,0,51", "--start-q", deg)
    assert code == 0, err
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


def test_yaml_refuses_units_flags_and_tool_conflict(tmp_path, capsys):
    y = ROOT / "samples" / "peg_in_hole.yaml"
    code, _, err = _run(["solve", y, "--out", tmp_path / "a", "-q", "--units", "mm"], capsys)
    assert code == 2 and "YAML" in err and not (tmp_path / "a").exists()
    code, _, err = _run(["solve", y, "--out", tmp_path / "b", "-q", "--tool", "0,0,0"], capsys)
    assert code == 2 and "--tool contradicts" in err and not (tmp_path / "b").exists()
    code, _, _ = _run(["solve", y, "--out", tmp_path / "c", "-q", "--tool", "0,0,0.051"], capsys)
    assert code == 0


def test_sample_csv_solves_to_the_yaml_joints(tmp_path, capsys):
    """The CSV twins carry robot, start and tool as `# urik` directives: no options needed."""
    for name in ("peg_in_hole", "wrist_arc"):
        code_y, _, qy = _solve(capsys, ROOT / "samples" / f"{name}.yaml", tmp_path / f"{name}y")
        code_c, _, qc = _solve(capsys, ROOT / "samples" / f"{name}.csv", tmp_path / f"{name}c")
        assert code_y == code_c == 0
        np.testing.assert_allclose(qc, qy, rtol=0, atol=1e-9)


def test_cb3_default_control_rate_is_125_hz(tmp_path, capsys):
    ur5 = get_robot("ur5")
    assert ur5.fc == 125.0 and get_robot("ur5e").fc == 500.0
    tau = np.linspace(0, 1, 250)[:, None]  # 2 s at 125 Hz, rest to rest
    q = np.array([0.3, -1.4, 1.6, -1.8, -1.5, 0.4]) + 0.02 * tau * tau * (3.0 - 2.0 * tau)
    rows = pose_rows(fk(ur5, q))
    f = _write(tmp_path / "p.csv", "x,y,z,rx,ry,rz\n" + "\n".join(
        ",".join(repr(float(v)) for v in r) for r in rows) + "\n")
    code, err, _ = _solve(capsys, f, tmp_path / "o", "--robot", "ur5")
    assert code == 0, err
    rep = json.loads((tmp_path / "o" / "report.json").read_text())
    assert rep["fc"] == 125.0 or rep.get("tolerances", {}).get("fc") == 125.0
    assert any("125 Hz" in n and "CB3" in n for n in rep["notes"])
