"""ROS exports as pose paths (`urik_cli.paths.roscolumns`): geometry_msgs Pose, PoseStamped and
TransformStamped columns as rostopic, rosbags/ros2 bag flattening and PlotJuggler write them.
The battery (`user_file_forms`, section "ROS exports") checks that every form solves to the
plain CSV's joints; these tests check the rules behind it: exact epoch stamps, the base_link
conversion, the frame and ignored-column warnings, and the refusals."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from conftest import run_cli

from urik_cli.errors import PathFileError
from urik_cli.kinematics import fk
from urik_cli.paths import load_path, parse_header
from urik_cli.robots import get_robot
from urik_cli.rotations import matrix_to_quat, quat_to_matrix

FC = 500.0
N = 200
E = 1_765_000_000_123_456_789  # an epoch stamp [ns]
POSE = [f"position.{c}" for c in "xyz"] + [f"orientation.{c}" for c in "xyzw"]


@pytest.fixture(autouse=True)
def _columns(monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")


def _poses() -> np.ndarray:
    """(N, 7) x, y, z, qx, qy, qz, qw of the ur5e's FK along a short rest-to-rest joint move."""
    s = np.linspace(0.0, 1.0, N)[:, None]
    q = np.array([0.3, -1.4, 1.6, -1.8, -1.5, 0.4]) + 0.01 * (s * s * (3 - 2 * s))
    T = fk(get_robot("ur5e"), q)
    return np.column_stack([T[:, :3, 3], matrix_to_quat(T[:, :3, :3])])


def _write(tmp_path, name, head, rows) -> str:
    f = tmp_path / name
    f.write_text(",".join(head) + "\n" + "\n".join(",".join(r) for r in rows) + "\n",
                 encoding="utf-8")
    return str(f)


def _stamped(tmp_path, name, frame="base", poses=None, ns=None):
    poses = _poses() if poses is None else poses
    ns = [E + k * 2_000_000 for k in range(N)] if ns is None else ns
    head = ["header.stamp.sec", "header.stamp.nanosec", "header.frame_id",
            *(f"pose.{f}" for f in POSE)]
    rows = [[str(v // 10**9), str(v % 10**9), frame, *map(repr, map(float, r))]
            for v, r in zip(ns, poses)]
    return _write(tmp_path, name, head, rows)


def test_epoch_stamps_give_exact_times(tmp_path):
    """sec+nanosec, integer ns and decimal seconds at an epoch of 1.7e9 s: t is exactly the
    float of k/f_c (a float64 of the epoch in seconds keeps only 0.2 us)."""
    want = np.arange(N) / FC
    pp = load_path(_stamped(tmp_path, "a.csv"))
    np.testing.assert_array_equal(pp.t, want)
    assert pp.t_given
    ns = [E + k * 2_000_000 for k in range(N)]
    rows = [[str(v), str(v), "base", *map(repr, map(float, r))] for v, r in zip(ns, _poses())]
    pp = load_path(_write(tmp_path, "b.csv", ["%time", "field.header.stamp",
                                              "field.header.frame_id",
                                              *(f"field.pose.{f}" for f in POSE)], rows))
    np.testing.assert_array_equal(pp.t, want)
    rows = [[f"{v // 10**9}.{v % 10**9:09d}", *map(repr, map(float, r))]
            for v, r in zip(ns, _poses())]
    pj = ["__time", *(f"/tcp/pose/{f.replace('.', '/')}" for f in POSE)]
    pp = load_path(_write(tmp_path, "c.csv", pj, rows))
    np.testing.assert_array_equal(pp.t, want)
    assert float(E / 1e9 + 0.002) - float(E / 1e9) != 0.002  # what a float reading loses


def test_base_link_is_converted_exactly(tmp_path):
    """Poses in ROS's base_link are Rz(pi) from the controller's Base: read back, they equal the
    Base-frame file's poses with x, y and the first two rotation rows negated, bit for bit."""
    base = load_path(_stamped(tmp_path, "base.csv", "base"))
    bl = load_path(_stamped(tmp_path, "bl.csv", "base_link"))
    want = base.T.copy()
    want[:, :2, :] *= -1.0
    np.testing.assert_array_equal(bl.T, want)
    assert [w for w in bl.warnings if "base_link" in w and "converted" in w]
    assert not [w for w in base.warnings if "frame" in w]


def test_solve_warns_once_for_base_link_and_unknown_frames(tmp_path, capsys):
    """`urik solve` piped at COLUMNS=80: one warning for the base_link conversion, one for a
    frame urik does not know (naming --base), an ignored-column warning for header.seq; the
    base_link file solves to the joints of the same path given in Base."""
    q = _poses().copy()
    R = np.diag([-1.0, -1.0, 1.0])
    Rm = R @ quat_to_matrix(q[:, 3:])
    bl = np.column_stack([(R @ q[:, :3].T).T, matrix_to_quat(Rm)])
    f_bl = _stamped(tmp_path, "bl.csv", "base_link", poses=bl)
    code, out, err = run_cli(["solve", f_bl, "--out", tmp_path / "o1", "-q"], capsys)
    assert code == 0, err
    assert err.count("warning:") == 1 and "base_link" in err and "converted" in err
    f_base = _stamped(tmp_path, "base.csv", "base")
    code, _, err = run_cli(["solve", f_base, "--out", tmp_path / "o2", "-q"], capsys)
    assert code == 0 and "warning" not in err, err
    j1, j2 = (np.loadtxt(tmp_path / o / "joints.csv", delimiter=",", skiprows=1,
                         usecols=range(0, 7)) for o in ("o1", "o2"))
    np.testing.assert_allclose(j1, j2, rtol=0, atol=1e-12)
    f_w = _stamped(tmp_path, "w.csv", "tool_station")
    code, _, err = run_cli(["solve", f_w, "--out", tmp_path / "o3", "-q"], capsys)
    assert code == 0 and "'tool_station'" in err and "--base" in err and "Base frame" in err
    head = ["header.seq", "header.stamp.sec", "header.stamp.nanosec", "header.frame_id",
            *(f"pose.{f}" for f in POSE)]
    rows = [[str(k), str((E + 2_000_000 * k) // 10**9), str((E + 2_000_000 * k) % 10**9),
             "base", *map(repr, map(float, r))] for k, r in enumerate(_poses())]
    code, _, err = run_cli(["solve", _write(tmp_path, "seq.csv", head, rows), "--out",
                            tmp_path / "o4", "-q"], capsys)
    assert code == 0 and "ignored column header.seq" in err, err
    for line in err.splitlines():
        assert len(line) <= 400


@pytest.mark.parametrize(("cell", "line", "col"), [("12.5", 3, "header.stamp.sec"),
                                                    ("", 4, "header.stamp.nanosec")])
def test_bad_stamp_cells_are_refused_naming_line_and_column(tmp_path, cell, line, col):
    f = _stamped(tmp_path, "a.csv")
    lines = open(f, encoding="utf-8").read().split("\n")
    cells = lines[line - 1].split(",")
    cells[0 if col.endswith("sec") and "nano" not in col else 1] = cell
    lines[line - 1] = ",".join(cells)
    open(f, "w", encoding="utf-8").write("\n".join(lines))
    with pytest.raises(PathFileError) as e:
        load_path(f)
    assert f"a.csv:{line}, column {col}" in str(e.value)


def test_strict_refuses_the_stamp_columns_and_plain_pose_stays_strict_clean():
    """--strict (and the online stream, which reads headers strictly) does not read ROS stamps:
    refused, never silently spaced at 1/f_c; a plain Pose header passes."""
    head = "header.stamp.sec,header.stamp.nanosec," + ",".join(f"pose.{f}" for f in POSE)
    with pytest.raises(PathFileError, match="not read by a strict header"):
        parse_header(head, "f.csv:1", strict=True)
    h = parse_header(",".join(POSE), "f.csv:1", strict=True)
    assert h.form == "quat" and h.ros is not None and not h.ros.special
    assert [h.names[h.idx[k]] for k in ("x", "qw")] == ["x", "qw"]


def test_a_t_column_wins_over_the_stamps(tmp_path):
    """A file with its own t column keeps it; the stamps are then ignored columns (warned)."""
    head = ["t", "header.stamp.sec", "header.stamp.nanosec", *(f"pose.{f}" for f in POSE)]
    rows = [[repr(k * 0.01), "5", str(k), *map(repr, map(float, r))]
            for k, r in enumerate(_poses())]
    pp = load_path(_write(tmp_path, "t.csv", head, rows))
    np.testing.assert_array_equal(pp.t, np.arange(N) * 0.01)
    assert any("header.stamp.sec" in w for w in pp.warnings)


def test_a_constant_stamp_without_receipt_time_is_refused(tmp_path):
    ns = [E] * N
    with pytest.raises(PathFileError, match="duplicate time"):
        load_path(_stamped(tmp_path, "a.csv", ns=ns))
    assert math.isfinite(E / 1e9) and os.environ["COLUMNS"] == "80"


def test_odometry_columns_pose_pose_with_covariance(tmp_path):
    """nav_msgs/Odometry (and PoseWithCovarianceStamped) flattened: header at the root, the pose
    under pose.pose, covariance and twist columns ignored (one warning); stamps and frame read."""
    head = ["header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "child_frame_id",
            *(f"pose.pose.{f}" for f in POSE), "pose.covariance", "twist.twist.linear.x"]
    rows = [[str((E + 2_000_000 * k) // 10**9), str((E + 2_000_000 * k) % 10**9), "base",
             "tool0", *map(repr, map(float, r)), '"[0.0, 0.0]"', "0.0"]
            for k, r in enumerate(_poses())]
    pp = load_path(_write(tmp_path, "odom.csv", head, rows))
    np.testing.assert_array_equal(pp.t, np.arange(N) / FC)
    base = load_path(_stamped(tmp_path, "base.csv", "base"))
    np.testing.assert_array_equal(pp.T, base.T)
    (w,) = pp.warnings
    assert "child_frame_id, pose.covariance, twist.twist.linear.x" in w
