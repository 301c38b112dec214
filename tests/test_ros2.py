"""`urik export-ros2`: the JointTrajectory message, checked with an independent ROS 2 message
library (rosbags serialises ROS 2 messages to CDR without ROS installed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import run_cli

from urik_cli.jointfile import read_joint_file
from urik_cli.ros2 import JOINT_NAMES, joint_trajectory, trajectory_yaml_text

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


_run = run_cli


def _through_cdr(doc: dict):
    """Build the message with rosbags' own ROS 2 (Humble) types from the parsed YAML, serialise
    it to CDR and read it back: wrong field names, types or ranges fail here."""
    typestore = pytest.importorskip("rosbags.typesys").get_typestore(
        pytest.importorskip("rosbags.typesys").Stores.ROS2_HUMBLE)
    T = typestore.types
    Time = T["builtin_interfaces/msg/Time"]
    Duration = T["builtin_interfaces/msg/Duration"]
    Header = T["std_msgs/msg/Header"]
    Point = T["trajectory_msgs/msg/JointTrajectoryPoint"]
    JT = T["trajectory_msgs/msg/JointTrajectory"]
    h = doc["header"]
    msg = JT(
        header=Header(stamp=Time(**h["stamp"]), frame_id=h["frame_id"]),
        joint_names=doc["joint_names"],
        points=[Point(positions=np.array(p["positions"], dtype=np.float64),
                      velocities=np.array(p["velocities"], dtype=np.float64),
                      accelerations=np.array([], dtype=np.float64),
                      effort=np.array([], dtype=np.float64),
                      time_from_start=Duration(**p["time_from_start"]))
                for p in doc["points"]])
    raw = typestore.serialize_cdr(msg, JT.__msgtype__)
    return typestore.deserialize_cdr(raw, JT.__msgtype__)


def test_message_round_trips_through_ros2_cdr_and_keeps_the_samples() -> None:
    rng = np.random.default_rng(3)
    q = np.cumsum(rng.uniform(-1e-3, 1e-3, (1001, 6)), axis=0)
    tr = joint_trajectory(q, 500.0, decimate=7)
    doc = yaml.safe_load(trajectory_yaml_text(tr, "a comment"))
    back = _through_cdr(doc)
    assert list(back.joint_names) == list(JOINT_NAMES)
    kept = list(range(0, 1001, 7)) + [1000]
    assert len(back.points) == tr.n_points == len(kept)
    pos = np.array([p.positions for p in back.points])
    np.testing.assert_array_equal(pos, q[kept])  # round-trip digits
    t = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in back.points])
    np.testing.assert_allclose(t, np.array(kept) / 500.0, rtol=0, atol=1e-9)
    assert all(0 <= p.time_from_start.nanosec < 10**9 for p in back.points)
    vel = np.array([p.velocities for p in back.points])
    assert not vel[0].any() and not vel[-1].any()  # at rest at both ends
    # interior velocities: central differences of the full-rate samples
    inner = np.array(kept[1:-1])
    np.testing.assert_allclose(vel[1:-1], (q[inner + 1] - q[inner - 1]) * 250.0, rtol=1e-12)


def test_tiny_and_huge_numbers_stay_yaml_floats() -> None:
    q = np.zeros((3, 6))
    q[1] = [1e-20, -3e-7, 1e-5, 0.5, -0.0, 2.5e-12]
    doc = yaml.safe_load(trajectory_yaml_text(joint_trajectory(q, 125.0)))
    for p in doc["points"]:
        assert all(type(x) is float for x in p["positions"] + p["velocities"])
    np.testing.assert_array_equal(doc["points"][1]["positions"], q[1])
    assert doc["points"][2]["time_from_start"] == {"sec": 0, "nanosec": 16000000}


def test_cli_export_ros2_of_a_solved_sample(tmp_path: Path, capsys) -> None:
    code, _, _ = _run(["solve", SAMPLES / "wrist_arc.yaml", "--out", tmp_path, "-q"], capsys)
    assert code == 0
    code, out, err = _run(["export-ros2", tmp_path / "joints.csv", "--decimate", "10"], capsys)
    assert code == 0, err
    doc = yaml.safe_load((tmp_path / "trajectory.yaml").read_text())
    back = _through_cdr(doc)
    jf = read_joint_file(tmp_path / "joints.csv")
    assert len(back.points) == 101
    np.testing.assert_array_equal(np.array([p.positions for p in back.points]), jf.q[::10])
    last = back.points[-1].time_from_start
    assert (last.sec, last.nanosec) == (2, 0)  # 1000 samples at 500 Hz


def test_cli_export_ros2_refuses_what_export_urscript_refuses(tmp_path: Path, capsys) -> None:
    code, _, _ = _run(["solve", SAMPLES / "wrist_arc.yaml", "--out", tmp_path, "-q",
                       "--strategy", "fixed"], capsys)
    assert code == 1  # the fixed branch jumps at the wrist singularity
    code, out, err = _run(["export-ros2", tmp_path / "joints.csv"], capsys)
    assert code == 1 and "error:" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "trajectory.yaml").exists()


def test_cli_export_ros2_refuses_a_joint_file_its_report_does_not_bind(tmp_path, capsys):
    code, _, _ = _run(["solve", SAMPLES / "wrist_arc.yaml", "--out", tmp_path, "-q"], capsys)
    assert code == 0
    jc = tmp_path / "joints.csv"
    lines = jc.read_text().splitlines()
    lines = lines[:800]  # cut: the report says 1001 rows and names the file's SHA-256
    jc.write_text("\n".join(lines) + "\n")
    code, _, err = _run(["export-ros2", jc, "-o", tmp_path / "t.yaml"], capsys)
    assert code in (1, 2) and "error:" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "t.yaml").exists()
