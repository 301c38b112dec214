"""`urik stream` and `urik solve` run one per-pose step: fed the same path, they give the same
rows (joints to 1e-12 rad, the same branch indices and factors, the same events) on every
sample (through its CSV twin), on the property tests' random paths, and on paths built to
cross two or three singular sets at one instant (q5 = 0 with q3 = 0 or P3 = 0; q3 = q5 = P3 =
0) on the UR10e and the UR3, exactly on a sample or between two.

The stream stops before a row its safety gate refuses (tests/test_stream_gate.py); here the
robots carry a huge acceleration limit so that the gate stops only where `solve` reports a
violation (unreachable, jump, speed or joint limit), and the rows before it are compared."""

from __future__ import annotations

import copy
import io
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings

from urik_cli.kinematics import classify, fk
from urik_cli.paths import load_path, parse_csv_text, pose_rows
from urik_cli.report import JOINTS_HEADER, analyse
from urik_cli.robots import get_robot
from urik_cli.solver import SolveOptions, solve
from urik_cli.stream import StreamStopped, run_stream
from urik_cli.tolerances import epsilon

try:  # the property tests' generators (package or rootdir-style test layout)
    from .test_double_singularity import _linear_path
    from .test_properties import FC, Case, build_path, cases, scaled_robot
except ImportError:  # pragma: no cover - rootdir layout
    from test_double_singularity import _linear_path
    from test_properties import FC, Case, build_path, cases, scaled_robot

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def _csv(T: np.ndarray) -> str:
    rows = pose_rows(T)
    return "x,y,z,rx,ry,rz\n" + "".join(
        ",".join(repr(float(v)) for v in r) + "\n" for r in rows)


_GATE_KINDS = ("unreachable", "jump", "speed_limit", "joint_limit")


def free_accel(robot):
    """``robot`` with an acceleration limit no path here reaches (the gate's accel rule off)."""
    r = copy.copy(robot)  # (a limit no robot file may give: set past the model's own checks)
    object.__setattr__(r, "qddot_max", (1e12,) * 6)
    return r


def _stream_rows(text: str, robot, **kw):
    """Rows the stream wrote (numbers, event cells) and whether it stopped."""
    out = io.StringIO()
    stopped = False
    try:
        run_stream(io.StringIO(text), out, robot=robot, units="m", angles="rad",
                   select=kw.pop("select", "predicted"), **kw)
    except StreamStopped:
        stopped = True
    lines = out.getvalue().splitlines()
    assert lines[0] == JOINTS_HEADER
    cells = [ln.split(",") for ln in lines[1:]]
    return (np.array([c[:14] for c in cells], dtype=float).reshape(-1, 14),
            [c[14] for c in cells], stopped)


def assert_stream_equals_solve(text: str, robot, *, fc: float = FC, start_indices=None,
                               start_q=None, tool=None, select: str = "predicted"):
    """Feed ``text`` (a CSV pose table) to `run_stream` and to `solve` + `analyse` as the CLI
    does; assert row-for-row equality up to the first row solve flags unsafe, where the stream
    must have stopped. Returns the solved trajectory and its events."""
    robot = free_accel(robot)
    num, events, stopped = _stream_rows(text, robot, fc=fc, start_indices=start_indices,
                                        start_q=start_q, tool=tool, select=select)
    pp = parse_csv_text(text, "<test>", fc=fc)
    tol = epsilon(robot, fc)
    opts = SolveOptions(tol=tol, select=select, start_indices=start_indices, start_q=start_q)
    traj = solve(robot, pp.T, opts, tool)
    an = analyse(robot, pp.T, pp.t, traj, tol, tool)
    unsafe = [n for n, e in enumerate(an.row_events) if any(k in e for k in _GATE_KINDS)]
    n = num.shape[0]
    assert n == (unsafe[0] if unsafe else traj.q.shape[0])
    assert stopped == bool(unsafe)
    np.testing.assert_array_equal(num[:, 1], pp.t[:n])
    np.testing.assert_allclose(num[:, 2:8], traj.q[:n], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(num[:, 8:11], traj.indices[:n])
    np.testing.assert_allclose(num[:, 11:14], traj.P[:n], rtol=0, atol=1e-12)
    assert events == an.row_events[:n]
    return traj, an.row_events


# ------------------------------------------------------------------ samples, via their CSV twins
@pytest.mark.parametrize("name, select", [
    ("wrist_arc", "predicted"), ("peg_in_hole", "predicted"), ("pick_and_place", "predicted"),
    ("pick_and_place_corrected", "predicted"),  # 10505 rows each: ~10 s
    ("wrist_arc", "previous"), ("peg_in_hole", "previous")])
def test_every_sample_streams_like_solve(name: str, select: str):
    yml, csv = SAMPLES / f"{name}.yaml", SAMPLES / f"{name}.csv"
    if not (yml.is_file() and csv.is_file()):
        pytest.skip(f"sample {name} not present")
    pp = load_path(yml)
    indices, q, _ = pp.start_posture()
    _, events = assert_stream_equals_solve(
        csv.read_text(encoding="utf-8"), get_robot(pp.robot or "ur5e"), fc=pp.fc or FC,
        start_indices=indices, start_q=q, tool=pp.tool, select=select)
    assert any("branch_switch" in e for e in events)  # the window step ran
    if name == "pick_and_place":  # infeasible as printed: the stream stops where solve fails
        assert any(k in e for e in events for k in _GATE_KINDS)


# ------------------------------------------------------------------ property-test paths
@settings(max_examples=12)
@given(cases())
def test_random_property_paths_stream_like_solve(c: Case):
    idx = tuple(int(v) for v in classify(c.robot, c.q[:1])[0])
    assert_stream_equals_solve(_csv(c.T), c.robot, start_indices=idx)


# ------------------------------------------------------------------ double and triple crossings
_BASE = dict(n=300, row=75, vfrac=[0.0] * 6, w=[1.0] * 6, rate=[-1.0] * 6)


@pytest.mark.parametrize("name", ["ur10e", "ur3"])
@pytest.mark.parametrize("cross", ["12", "23", "123"])
@pytest.mark.parametrize("offset", [0.0, 0.5])
def test_double_and_triple_singular_paths_stream_like_solve(name: str, cross: str,
                                                           offset: float):
    robot = scaled_robot(name, (1.0,) * 6)
    q, _ = build_path(robot, cross=cross, offset=offset, q0=[0.3, 0.5, 0.0, 2.0, 0.0, 0.0],
                      afrac=[0.5, 0.5, 0.5, 0.5, 0.5, 1.0],
                      phase=[0.3, 0.2, 0.1, 0.0, 0.0, 1.0], **_BASE)
    if offset == 0.0:
        assert q[75, 4] == 0.0  # exactly on the wrist set at that sample
    idx = tuple(int(v) for v in classify(robot, q[:1])[0])
    traj, events = assert_stream_equals_solve(_csv(fk(robot, q)), robot, start_indices=idx)
    assert any("singular_enter" in e for e in events)
    # and the shared step keeps it continuous (the old stream jumped 2.67 rad here)
    assert np.abs(np.diff(traj.q, axis=0)).max() <= math.pi / FC * 1.01


def test_the_minimal_ur3_case_streams_like_solve():
    robot = scaled_robot("ur3", (1.0, 1.125, 1.0, 1.0, 1.0, 1.0))
    q, _ = build_path(robot, 300, 75, 0.0, "23", q0=[1.0, 0, 0, 0, 0, 0], vfrac=[0.0] * 6,
                      afrac=[0, 0, 1.0, 0, 0, 0], w=[1.0] * 6, phase=[0, 0, 1.0, 0, 0, 0],
                      rate=[-1.0] * 6)
    idx = tuple(int(v) for v in classify(robot, q[:1])[0])
    assert_stream_equals_solve(_csv(fk(robot, q)), robot, start_indices=idx)


def test_shoulder_crossing_next_to_the_wrist_set_streams_like_solve():
    robot = scaled_robot("ur3", (1.0,) * 6)
    q, _ = build_path(robot, 300, 75, 0.5, "3", q0=[0.0, 0.0, 1.0, 0.0, -3.125, 0.0],
                      vfrac=[0.0] * 6, afrac=[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], w=[1.0] * 6,
                      phase=[0.0, 0.0, -2.0, 0.0, 0.0, 0.0], rate=[-1.0] * 6)
    idx = tuple(int(v) for v in classify(robot, q[:1])[0])
    traj, events = assert_stream_equals_solve(_csv(fk(robot, q)), robot, start_indices=idx)
    assert not any("unreachable" in e for e in events)


@pytest.mark.parametrize("name", ["ur3", "ur10e"])
@pytest.mark.parametrize("combo", ["ws", "we", "se", "wse"])
@pytest.mark.parametrize("d", [0.0, 1e-9, 1e-6])
def test_linear_paths_through_double_and_triple_points_stream_like_solve(name, combo, d):
    """tests/test_double_singularity.py's linear joint paths passing d from the wrist +
    shoulder, wrist + elbow, shoulder + elbow and triple points (where `ik_branch` refits q1
    or q6 after the closed form, the fold-widened eps' and the 4-bar step on both signs of j
    apply): the stream's rows are solve's."""
    robot = get_robot(name)
    rng = np.random.default_rng(["ws", "we", "se", "wse"].index(combo) + 10 * (name == "ur3"))
    q = _linear_path(robot, combo, d, rng)
    idx = tuple(int(v) for v in classify(robot, q[:1])[0])
    assert_stream_equals_solve(_csv(fk(robot, q)), robot, start_indices=idx)


@pytest.mark.parametrize("name", ["ur3", "ur10e"])
def test_a_sample_exactly_at_the_triple_point_streams_like_solve(name):
    """A sample exactly at q5 = q3 = P3 = 0 (the 4-bar step takes the q6 that closes the 2R)."""
    robot = scaled_robot(name, (1.0,) * 6)
    q, _ = build_path(robot, 300, 75, 0.0, "123", q0=[0.0] * 6, vfrac=[0.0] * 6,
                      afrac=[0.0] * 5 + [1.0], w=[1.0] * 5 + [2.0], phase=[0.0] * 6,
                      rate=[-1.0] * 6)
    idx = tuple(int(v) for v in classify(robot, q[:1])[0])
    traj, _ = assert_stream_equals_solve(_csv(fk(robot, q)), robot, start_indices=idx)
    assert traj.fourbar[75]
