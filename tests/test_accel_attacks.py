"""Acceleration in the contract: paths that are within the speed limit but not within the
acceleration limit (zig-zag, start from rest at speed, stop dead) are refused by `urik solve`
with ``accel_limit`` events; the limits come from the robot, a robot file or --qddot-max."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from bad_input_cases import run_cli

from urik_cli.kinematics import fk
from urik_cli.robots import get_robot
from urik_cli.rotations import matrix_to_rotvec

FC = 500.0
Q0 = np.array([0.3, -1.2, 1.4, -1.5, 1.2, 0.4])
START = ["--start-q", ",".join(repr(float(v)) for v in Q0)]


def _pose_csv(path: Path, q: np.ndarray) -> Path:
    """A pose CSV (t, x, y, z, rx, ry, rz) whose poses are FK of the joint rows ``q``."""
    T = fk(get_robot("ur5e"), q)
    rows = ["t,x,y,z,rx,ry,rz"]
    for n in range(q.shape[0]):
        rv = matrix_to_rotvec(T[n, :3, :3])
        rows.append(",".join(repr(float(v)) for v in [n / FC, *T[n, :3, 3], *rv]))
    path.write_text("\n".join(rows) + "\n", encoding="ascii")
    return path


def _solve(tmp_path: Path, q: np.ndarray, *extra: str):
    _pose_csv(tmp_path / "p.csv", q)
    r = run_cli(["solve", "p.csv", "-o", "out", "-q", *START, *extra], tmp_path)
    assert r.crash is None, r.crash
    return r


def _cubic(n: int, amp: float) -> np.ndarray:
    s = np.arange(n) / (n - 1)
    return Q0 + np.outer(amp * (3 * s**2 - 2 * s**3), [1, 0, 0, 0, 1, 0])


def test_zigzag_within_the_speed_limit_is_refused_for_acceleration(tmp_path):
    v = get_robot("ur5e").speeds
    q = Q0 + np.outer((-1.0) ** np.arange(400) * 0.5, 0.98 * v / FC)  # +-0.98 qdot_max/f_c
    r = _solve(tmp_path, q)
    assert r.code == 1, r.stdout + r.stderr
    assert "acceleration limit" in r.stdout
    rep = r.report()
    assert rep["ok"] is False and rep["counts"]["accel_limit"] >= 6
    assert rep["counts"]["jump"] == 0 and rep["counts"]["speed_limit"] == 0
    assert min(rep["max_joint_accel"]) > 1000  # ~2 * 0.98 * pi * 500 rad/s^2
    ev = (tmp_path / "out" / "joints.csv").read_text().splitlines()[1:]
    assert sum("accel_limit" in ln for ln in ev) == 400  # every row reverses


def test_start_from_rest_at_speed_and_stop_dead_are_accelerations(tmp_path):
    q = Q0 + np.outer(np.arange(300) * 2.98 / FC, [1, 0, 0, 0, 0, 0])  # 2.98 rad/s at once
    r = _solve(tmp_path, q)
    assert r.code == 1 and "the start from rest" in r.stdout
    rep = r.report()
    steps = sorted({e["step"] for e in rep["events"] if e["kind"] == "accel_limit"})
    assert steps == [0, 299]  # the start and the stop into the final hold, nothing between
    assert rep["worst_accel"]["value"] == pytest.approx(2.98 * FC, rel=1e-6)
    assert rep["counts"]["speed_limit"] == 0


def test_a_smooth_rest_to_rest_move_passes_and_reports_accel_and_jerk(tmp_path):
    q = _cubic(501, 0.5)  # 0.5 rad in 1 s: peak 6 * 0.5 / 1^2 = 3 rad/s^2 < pi
    r = _solve(tmp_path, q)
    assert r.code == 0, r.stdout
    rep = r.report()
    assert rep["max_joint_accel"][0] == pytest.approx(3.0, rel=0.01)
    assert rep["max_joint_accel"][1] == pytest.approx(0.0, abs=1e-6)
    assert rep["joint_accel_limit"] == [math.pi] * 6
    assert rep["max_joint_jerk"][0] > 0 and rep["counts"]["accel_limit"] == 0


def test_lower_limit_from_option_or_robot_file_refuses_the_same_move(tmp_path):
    q = _cubic(501, 0.5)
    r = _solve(tmp_path, q, "--qddot-max", "2.0")
    assert r.code == 1 and r.report()["joint_accel_limit"] == [2.0] * 6
    (tmp_path / "arm.yaml").write_text(
        "name: slow_arm\ndh: {d1: 0.1625, a2: -0.425, a3: -0.3922, d4: 0.1333, d5: 0.0997, "
        "d6: 0.0996}\nlimits: {qddot_max: [2, 2, 2, 2, 2, 2]}\n")
    r = _solve(tmp_path, q, "--robot-file", "arm.yaml")
    assert r.code == 1 and "acceleration" in r.stdout


@pytest.mark.parametrize(("value", "words"), [
    ("3000", "degrees typed as radians"), ("1e308", "beyond any UR-like arm"),
    ("inf", "finite"), ("0", "positive"), ("1,2", "1 or 6 values"),
])
def test_implausible_qddot_option_is_refused_before_solving(tmp_path, value, words):
    r = _solve(tmp_path, _cubic(20, 0.001), "--qddot-max", value)
    assert r.code == 2 and words in r.stderr and not (tmp_path / "out").exists(), r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("value", ["180", "1e308"])
def test_implausible_qdot_option_is_refused(tmp_path, value):
    r = _solve(tmp_path, _cubic(20, 0.001), "--qdot-max", value)
    assert r.code == 2 and "beyond any UR-like arm" in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def test_report_validates_against_its_schema(tmp_path):
    from urik_cli.schemas import validate

    assert _solve(tmp_path, _cubic(101, 0.01)).code == 0
    validate(json.loads((tmp_path / "out" / "report.json").read_text()), "report", "report.json")
