"""`urik stream` stops instead of jumping (issue 12, item 5): fed poses that would make it write
a row from an unreachable pose, a row outside the joint limits, a step over qdot_max / f_c or
an acceleration over qddot_max (the arm at rest before row 0), it writes the rows before, says
on stderr in one line which row, joint, value and limit, and exits 1; every row it did write
passes all those checks. A pose no arm reaches (x = 1e200) is bad input: exit 2, one line."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from urik_cli.kinematics import fk
from urik_cli.paths import pose_rows
from urik_cli.report import JOINTS_HEADER
from urik_cli.robots import get_robot
from urik_cli.tolerances import STEP_MARGIN

UR5E = get_robot("ur5e")
FC = 500.0
Q0 = np.array([0.3, -1.2, 1.3, -1.0, 1.1, 0.4])


def rest_to_rest(q0, dq, n: int) -> np.ndarray:
    """Joints (n, 6) from q0 to q0 + dq on a cosine law (at rest at both ends)."""
    s = 0.5 * (1.0 - np.cos(np.linspace(0.0, math.pi, n)))
    return np.asarray(q0)[None] + s[:, None] * np.asarray(dq)[None]


def csv_of(q: np.ndarray) -> str:
    return "x,y,z,rx,ry,rz\n" + "".join(
        ",".join(repr(float(v)) for v in r) + "\n" for r in pose_rows(fk(UR5E, q)))


def run(text: str, *args: str) -> tuple[int, list[str], list[str]]:
    p = subprocess.run([sys.executable, "-m", "urik_cli", "stream", "--start-indices=1,1,1",
                        *args], input=text, capture_output=True, text=True, timeout=60)
    err = [ln for ln in p.stderr.splitlines() if ln.strip()]
    return p.returncode, p.stdout.splitlines(), err


def assert_rows_safe(out: list[str], robot=UR5E) -> np.ndarray:
    """The written rows: header first, then rows whose steps, accelerations (from rest),
    limits and reachability all pass."""
    assert out[0] == JOINTS_HEADER
    cells = [ln.split(",") for ln in out[1:]]
    q = np.array([c[2:8] for c in cells], dtype=float).reshape(-1, 6)
    assert not any("unreachable" in c[14] for c in cells)
    assert np.all((q >= robot.lower) & (q <= robot.upper))
    dq = np.diff(np.concatenate([q[:1], q]), axis=0)  # at rest before row 0
    assert np.all(np.abs(dq) <= robot.speeds / FC * (1 + STEP_MARGIN))
    acc = np.abs(np.diff(np.concatenate([np.zeros((1, 6)), dq]), axis=0)) * FC * FC
    assert np.all(acc <= robot.accels * (1 + STEP_MARGIN))
    return q


def test_a_gentle_path_from_rest_streams_whole_and_exits_0():
    q = rest_to_rest(Q0, [0.05, -0.05, 0.05, 0.05, -0.05, 0.05], 400)
    rc, out, err = run(csv_of(q))
    assert rc == 0 and not err
    assert assert_rows_safe(out).shape[0] == 400


@pytest.mark.parametrize("bad_row", [1, 37, 250])
def test_stops_before_an_unreachable_pose(bad_row: int):
    q = rest_to_rest(Q0, [0.05] * 6, 300)
    lines = csv_of(q).splitlines()
    cells = lines[1 + bad_row].split(",")
    cells[0] = "1.6"  # x = 1.6 m: out of the UR5e's reach, but not bad input
    lines[1 + bad_row] = ",".join(cells)
    rc, out, err = run("\n".join(lines) + "\n")
    assert rc == 1
    assert len(err) == 1 and f"row {bad_row}: pose out of reach" in err[0], err
    assert f"<stdin>:{2 + bad_row}" in err[0]
    assert assert_rows_safe(out).shape[0] == bad_row


def test_stops_before_a_jump_naming_joint_value_and_limit():
    q = rest_to_rest(Q0, [0.05] * 6, 200)
    q[120:, 0] += 0.3  # q1 jumps 0.3 rad at row 120
    rc, out, err = run(csv_of(q))
    assert rc == 1 and len(err) == 1
    assert "row 120: jump: q1 moves 0.3" in err[0] and "limit 0.00628319 rad" in err[0], err
    assert assert_rows_safe(out).shape[0] == 120


def test_stops_before_a_step_over_the_speed_limit():
    # 2 s, 1 rad on q6: peak 0.79 rad/s (over a 0.5 rad/s limit), peak 1.2 rad/s^2 (within)
    q = rest_to_rest(Q0, [0.0, 0.0, 0.0, 0.0, 0.0, 1.0], 1000)
    rc, out, err = run(csv_of(q), "--qdot-max", "3.1416,3.1416,3.1416,3.1416,3.1416,0.5")
    assert rc == 1 and len(err) == 1
    assert "step over the speed limit: q6 moves" in err[0] and "limit 0.001 rad" in err[0], err
    cells = [ln.split(",") for ln in out[1:]]
    q_out = np.array([c[2:8] for c in cells], dtype=float)
    assert np.abs(np.diff(q_out[:, 5])).max() <= 0.001 * (1 + STEP_MARGIN)
    assert 100 < q_out.shape[0] < 500


def test_stops_at_the_first_row_when_the_path_does_not_start_from_rest():
    q = Q0[None] + np.linspace(0.0, 0.01, 50)[:, None]  # 0.1 rad/s from the first step
    rc, out, err = run(csv_of(q))
    assert rc == 1 and len(err) == 1
    assert "row 1:" in err[0] and "accelerates at" in err[0] and "rad/s^2" in err[0], err
    assert "limit 3.1416" in err[0]
    assert assert_rows_safe(out).shape[0] == 1


def test_stops_before_a_joint_leaves_its_limits():
    # measured start one turn down on q1 (-5.98, inside [-2pi, 2pi]); the path turns q1 by
    # -0.6 rad, so the unwrapped q1 crosses -2pi part way: rows up to there go out, then stop
    q = rest_to_rest(Q0, [-0.6, 0, 0, 0, 0, 0], 1500)
    rc, out, err = run(csv_of(q), "--start-q", ",".join(repr(float(v)) for v in
                                                        Q0 - [2 * math.pi, 0, 0, 0, 0, 0]))
    assert rc == 1 and len(err) == 1 and ": q1 = -6.28" in err[0] and "6.28319" in err[0]
    rows = assert_rows_safe(out)
    assert 1 < rows.shape[0] < 1500 and rows[:, 0].min() >= -2 * math.pi


def test_a_start_q_outside_the_limits_is_bad_input():
    q = rest_to_rest(Q0, [0.0] * 6, 50)
    rc, out, err = run(csv_of(q), "--start-q", ",".join(repr(float(v)) for v in
                                                        Q0 + [2 * math.pi, 0, 0, 0, 0, 0]))
    assert rc == 2 and len(err) == 1 and "outside the joint limits" in err[0] and out == []


@pytest.mark.parametrize("x", ["1e200", "-1e200", "6.0"])
def test_a_pose_no_arm_reaches_is_bad_input_and_nothing_after_it_is_written(x: str):
    q = rest_to_rest(Q0, [0.002] * 6, 60)
    lines = csv_of(q).splitlines()
    cells = lines[31].split(",")
    cells[0] = x
    lines[31] = ",".join(cells)
    rc, out, err = run("\n".join(lines) + "\n")
    assert rc == 2, err
    assert len(err) == 1 and ("<stdin>:32, column x,y,z" in err[0]
                              or "<stdin>:32, column x:" in err[0])
    assert assert_rows_safe(out).shape[0] == 30  # and no later row is shifted by 2 pi


def test_random_unsafe_streams_write_only_safe_rows(rng):
    for _ in range(4):
        q = rest_to_rest(Q0 + rng.uniform(-0.3, 0.3, 6), rng.uniform(-0.05, 0.05, 6), 150)
        k = int(rng.integers(20, 140))
        q[k:, int(rng.integers(0, 6))] += float(rng.choice([-1, 1]) * rng.uniform(0.005, 2.0))
        rc, out, err = run(csv_of(q))
        assert rc in (0, 1) and (rc == 0) == (not err)
        rows = assert_rows_safe(out)
        assert rows.shape[0] <= k or rc == 0
