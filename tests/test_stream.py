"""`urik stream`: rows equal `solve`'s (strategy switch) on the
samples and on random CSV paths through singular sets, events equal the report's event column;
one row is written per line read; errors name the input line and column; CLI wiring."""

from __future__ import annotations

import copy
import dataclasses
import io
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from urik_cli.cli import app
from urik_cli.errors import InputError, PathFileError
from urik_cli.kinematics import classify, fk, tool_matrix
from urik_cli.paths import parse_csv_text, pose_rows
from urik_cli.report import JOINTS_HEADER, analyse
from urik_cli.robots import BUILTIN, get_robot
from urik_cli.rotations import matrix_to_quat, matrix_to_rpy
from urik_cli.solver import SolveOptions, solve
from urik_cli.stream import StreamStopped, measure_latency, run_stream
from urik_cli.tolerances import epsilon

UR5E = get_robot("ur5e")
FC = 500.0
SAMPLES = Path(__file__).resolve().parents[1] / "samples"


# ------------------------------------------------------------------ helpers
def _free_accel(robot):
    """``robot`` with an acceleration limit these paths never reach (they do not start from
    rest; the stream's acceleration gate is tested in tests/test_stream_gate.py)."""
    r = copy.copy(robot)  # (a limit no robot file may give: set past the model's own checks)
    object.__setattr__(r, "qddot_max", (1e12,) * 6)
    return r


def _stream(text: str, robot=UR5E, **kw) -> str:
    args = dict(fc=FC, start_indices=None, start_q=None, tool=None, units="m", angles="rad",
                select="predicted")
    args.update(kw)
    out = io.StringIO()
    run_stream(io.StringIO(text), out, robot=_free_accel(robot), **args)
    return out.getvalue()


def _parse(out: str):
    lines = out.splitlines()
    assert lines[0] == JOINTS_HEADER
    rows = [ln.split(",") for ln in lines[1:]]
    assert all(len(r) == 15 for r in rows)
    num = np.array([r[:14] for r in rows], dtype=float)
    return num, [r[14] for r in rows]


def _solve_like_cli(text: str, robot=UR5E, *, start_indices=None, start_q=None, tool=None,
                    units="m", angles="rad", select="predicted"):
    pp = parse_csv_text(text, "<test>", units=units, angles=angles, fc=FC)
    tol = epsilon(robot, FC)
    opts = SolveOptions(tol=tol, select=select, start_indices=start_indices,
                        start_q=start_q)
    Tt = tool_matrix(None if tool is None else np.asarray(tool, dtype=float))
    traj = solve(robot, pp.T, opts, Tt)
    an = analyse(robot, pp.T, pp.t, traj, tol, Tt)
    return pp, traj, an


def _no_accel(row_events: list[str]) -> list[str]:
    """solve's row events without ``accel_limit``, which the stream does not emit (the stream's
    own acceleration handling is issue 12 item 5: stop, not flag)."""
    return ["|".join(k for k in e.split("|") if k != "accel_limit") for e in row_events]


def _assert_same_as_solve(text: str, robot=UR5E, **kw):
    out = _stream(text, robot, **kw)
    num, events = _parse(out)
    pp, traj, an = _solve_like_cli(text, robot, **kw)
    assert num.shape[0] == traj.q.shape[0]
    np.testing.assert_array_equal(num[:, 0], np.arange(num.shape[0]))
    np.testing.assert_array_equal(num[:, 1], pp.t)
    np.testing.assert_allclose(num[:, 2:8], traj.q, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(num[:, 8:11], traj.indices)
    np.testing.assert_allclose(num[:, 11:14], traj.P, rtol=0, atol=1e-12)
    assert events == _no_accel(an.row_events)
    return num, events, traj


def _csv(T: np.ndarray, t: np.ndarray | None = None, form: str = "rotvec", delim: str = ",",
         mm: bool = False, deg: bool = False) -> str:
    """A CSV pose table of poses T (N, 4, 4) in one of the orientation forms."""
    p = T[:, :3, 3] * (1e3 if mm else 1.0)
    a = 180.0 / math.pi if deg else 1.0
    if form == "rotvec":
        names, o = ["rx", "ry", "rz"], pose_rows(T)[:, 3:] * a
    elif form == "rpy":
        names, o = ["roll", "pitch", "yaw"], matrix_to_rpy(T[:, :3, :3]) * a
    elif form == "quat":
        names, o = ["qx", "qy", "qz", "qw"], matrix_to_quat(T[:, :3, :3])
    else:
        names, o = [f"r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)], T[:, :3, :3].reshape(-1, 9)
    cols = ["x", "y", "z"] + names
    data = np.concatenate([p, o], axis=1)
    if t is not None:
        cols, data = ["t"] + cols, np.concatenate([t[:, None], data], axis=1)
    body = "\n".join(delim.join(repr(float(v)) for v in row) for row in data)
    return "# a comment line\n" + delim.join(cols) + "\n\n" + body + "\n"


def _crossing_joints(rng, n: int = 300, cross: str = "2") -> np.ndarray:
    """Smooth joint path (n, 6) at 500 Hz (speeds < 1 rad/s) crossing q3 = 0 ("1") and/or
    q5 = 0 ("2") between two samples, at a random fraction of the step."""
    t = (np.arange(n) - (n // 2 + rng.uniform(0.05, 0.95))) / FC
    q = rng.uniform(-2.5, 2.5, 6)[None] + rng.uniform(-0.5, 0.5, 6)[None] * t[:, None]
    q[:, 1] = -1.2 + 0.3 * t
    if "1" in cross:
        q[:, 2] = rng.choice([-1, 1]) * rng.uniform(0.4, 0.9) * t
    else:
        q[:, 2] = rng.choice([-1, 1]) * 1.3 + 0.2 * t
    if "2" in cross:
        q[:, 4] = rng.choice([-1, 1]) * rng.uniform(0.4, 0.9) * t
    return q


def _start(q0) -> tuple[int, int, int]:
    idx = tuple(int(v) for v in classify(UR5E, q0[None])[0])
    assert 0 not in idx
    return idx


# ------------------------------------------------------------------ equal to solve
@pytest.mark.parametrize("seed", range(6))
def test_random_crossing_paths_stream_equals_solve(seed):
    rng = np.random.default_rng(seed)
    cross = ["1", "2", "12"][seed % 3]
    q = _crossing_joints(rng, cross=cross)
    tool = (0.0, 0.0, 0.1) if seed % 2 else None
    Tt = tool_matrix(None if tool is None else np.asarray(tool))
    T = fk(UR5E, q, Tt)
    select = "previous" if seed == 4 else "predicted"
    num, events, _ = _assert_same_as_solve(_csv(T), start_indices=_start(q[0]), tool=tool,
                                           select=select)
    assert any("singular_enter" in e for e in events)


@pytest.mark.parametrize("form, delim, mm, deg", [
    ("rpy", ";", True, True), ("quat", ",", False, False), ("matrix", ",", True, False),
    ("rotvec", ";", False, True)])
def test_every_csv_form_and_unit_streams_like_solve(form, delim, mm, deg, rng):
    q = _crossing_joints(rng, n=120, cross="2")
    T = fk(UR5E, q)
    t = 0.01 + np.arange(q.shape[0]) * 0.002
    text = _csv(T, t=t, form=form, delim=delim, mm=mm, deg=deg)
    _assert_same_as_solve(text, start_indices=_start(q[0]), units="mm" if mm else "m",
                          angles="deg" if deg else "rad")


def test_start_q_unwraps_within_pi_of_the_measured_joints(rng):
    q = _crossing_joints(rng, n=80, cross="1")
    sq = tuple(float(v) for v in q[0] - 2 * math.pi * np.sign(q[0]) * [1, 0, 0, 1, 0, 1])
    num, _, traj = _assert_same_as_solve(_csv(fk(UR5E, q)), start_q=sq)
    assert np.all(np.abs(num[0, 2:8] - np.array(sq)) <= math.pi)
    np.testing.assert_allclose(num[:, 2:8], q + (np.array(sq) - q[0]), atol=1e-9)


def test_no_start_given_picks_the_branch_nearest_home():
    q = np.array([0.1, -1.4, 1.2, -1.3, -1.4, 0.2])
    q = q[None] + np.linspace(0, 0.05, 30)[:, None]
    num, _, traj = _assert_same_as_solve(_csv(fk(UR5E, q)))
    assert tuple(num[0, 8:11].astype(int)) == tuple(traj.start_indices)


def test_stops_before_a_jump_and_before_a_step_over_the_speed_limit():
    q = np.array([0.3, -1.2, 1.3, -1.0, 1.1, 0.4])[None] + np.zeros((40, 1))
    q[:, 0] += np.concatenate([np.zeros(10), np.full(30, 0.5)])  # a jump of q1 at step 10
    text = _csv(fk(UR5E, q))
    with pytest.raises(StreamStopped, match=r"row 10: jump: q1 moves 0\.5 rad") as e:
        _stream(text, start_indices=_start(q[0]))
    assert e.value.exit_code == 1
    out = io.StringIO()
    with pytest.raises(StreamStopped):
        run_stream(io.StringIO(text), out, robot=_free_accel(UR5E), fc=FC,
                   start_indices=_start(q[0]), start_q=None, tool=None, units="m",
                   angles="rad", select="predicted")
    assert len(out.getvalue().splitlines()) == 1 + 10  # header and rows 0..9
    q = np.array([0.3, -1.2, 1.3, -1.0, 1.1, 0.4])[None] + np.zeros((40, 1))
    q[20:, 5] += np.cumsum(np.full(20, 0.01))  # 5 rad/s on q6 from step 20 (over 3.14)
    with pytest.raises(StreamStopped, match=r"row 20: .*q6 moves 0\.01 rad.*limit 0\.00628"):
        _stream(_csv(fk(UR5E, q)), start_indices=_start(q[0]))


def test_stops_where_a_joint_leaves_its_limits():
    narrow = dataclasses.replace(UR5E, q_min=(-1.0,) * 6, q_max=(1.0,) * 6)
    q = np.array([0.3, -0.8, 0.9, -0.7, 0.6, 0.95])[None] + np.zeros((30, 1))
    q[:, 5] += np.linspace(0.0, 0.1, 30)  # q6 crosses +1.0
    first_out = int(np.argmax(q[:, 5] > 1.0))
    with pytest.raises(StreamStopped, match=rf"row {first_out}: q6 = .* outside its limits"):
        _stream(_csv(fk(narrow, q)), narrow, start_q=tuple(q[0]))


def test_output_is_deterministic():
    q = _crossing_joints(np.random.default_rng(3), n=100, cross="12")
    text = _csv(fk(UR5E, q))
    assert _stream(text, start_indices=_start(q[0])) == _stream(text, start_indices=_start(q[0]))


# ------------------------------------------------------------------ online behaviour
class _Recorder(io.StringIO):
    """stdin that notes how many output lines were flushed before each line was read."""

    def __init__(self, text: str, out: _FlushCount) -> None:
        super().__init__(text)
        self.out = out
        self.seen: list[int] = []

    def readline(self, *a):
        self.seen.append(self.out.flushed_lines)
        return super().readline(*a)


class _FlushCount(io.StringIO):
    flushed_lines = 0

    def flush(self) -> None:
        self.flushed_lines = self.getvalue().count("\n")


def test_each_row_is_written_and_flushed_before_the_next_line_is_read():
    q = np.array([0.3, -1.2, 1.3, -1.0, 1.1, 0.4])[None] + np.linspace(0, 0.02, 12)[:, None]
    text = "t,x,y,z,rx,ry,rz\n" + "\n".join(
        ",".join(repr(float(v)) for v in [0.002 * n, *row])
        for n, row in enumerate(pose_rows(fk(UR5E, q)))) + "\n"
    out = _FlushCount()
    stdin = _Recorder(text, out)
    run_stream(stdin, out, robot=_free_accel(UR5E), fc=FC, start_indices=_start(q[0]), start_q=None,
               tool=None, units="m", angles="rad", select="predicted")
    # before reading line L (1-based) the header and the rows of lines 2..L-1 are out
    assert stdin.seen[:14] == list(range(14))


def test_malformed_line_names_line_and_column_and_keeps_earlier_rows():
    q = np.array([0.3, -1.2, 1.3, -1.0, 1.1, 0.4])[None] + np.linspace(0, 0.02, 5)[:, None]
    lines = _csv(fk(UR5E, q)).splitlines()  # comment, header, blank, 5 rows
    cells = lines[5].split(",")
    cells[4] = "abc"
    lines[5] = ",".join(cells)
    out = io.StringIO()
    with pytest.raises(PathFileError) as e:
        run_stream(io.StringIO("\n".join(lines) + "\n"), out, robot=_free_accel(UR5E), fc=FC,
                   start_indices=_start(q[0]), start_q=None, tool=None, units="m",
                   angles="rad", select="predicted")
    assert e.value.where == "<stdin>:6, column ry"
    assert "'abc' is not a number" in e.value.what
    assert out.getvalue().splitlines()[0] == JOINTS_HEADER
    assert len(out.getvalue().splitlines()) == 1 + 2  # the two rows before line 6


@pytest.mark.parametrize("text, where, what", [
    ("", "<stdin>", "no header"),
    ("# only a comment\n\n", "<stdin>", "no header"),
    ("x,y,z,rx,ry\n", "<stdin>:1", "missing column"),
    ("x,y,z,rx,ry,rz\n", "<stdin>", "no data rows"),
    ("x,y,z,rx,ry,rz\n0.4,0.1,0.3,3.1,0,0\n0.4,0.1,0.3,3.1\n", "<stdin>:3", "4 cells"),
    ("x,y,z,rx,ry,rz\n0.4,0.1,0.3,3.1,nan,0\n", "<stdin>:2, column ry", "not a finite"),
    ("t,x,y,z,rx,ry,rz\n0,0.4,0.1,0.3,3.1,0,0\n0,0.4,0.1,0.3,3.1,0,0\n", "<stdin>:3, column t",
     "duplicate time"),
    ("x;y;z;rx;ry;rz\n0,4;0.1;0.3;3.1;0;0\n", "<stdin>:2, column x", "decimal comma"),
    ("x,y,z,rx,ry,rz\n400,100,300,3.1,0,0\n", "<stdin>:2, column x,y,z", "millimetres"),
    ("x,y,z,qx,qy,qz,qw\n0.4,0.1,0.3,0,0,0,0\n", "<stdin>:2, columns qx,qy,qz,qw", "quaternion"),
])
def test_input_errors(text, where, what):
    with pytest.raises(PathFileError) as e:
        _stream(text, start_indices=(1, 1, 1))
    assert e.value.where == where
    assert what in e.value.what
    assert e.value.exit_code == 2 and e.value.fix


def test_stops_before_an_unreachable_pose():
    text = "x,y,z,rx,ry,rz\n0.4,0.1,0.3,3.1,0,0\n1.5,0.1,0.3,3.1,0,0\n0.4,0.1,0.3,3.1,0,0\n"
    with pytest.raises(StreamStopped, match="row 1: pose out of reach") as e:
        _stream(text, start_indices=(1, 1, 1))
    assert e.value.where == "<stdin>:3"


# ------------------------------------------------------------------ latency helper
def test_measure_latency_gives_one_positive_value_per_pose():
    q = np.array([0.3, -1.2, 1.3, -1.0, 1.1, 0.4])[None] + np.linspace(0, 0.05, 200)[:, None]
    lines = _csv(fk(UR5E, q)).splitlines(keepends=True)
    lat = measure_latency(lines, robot=_free_accel(UR5E), fc=FC, start_indices=_start(q[0]))
    assert lat.shape == (200,)
    assert np.all(lat > 0) and np.isfinite(lat).all()
    # generous: the scalar hot path, not ~100 us numpy calls per pose (CI machines are shared)
    assert float(np.median(lat)) < 500.0


# ------------------------------------------------------------------ CLI
def rest_to_rest(q0, dq, n: int) -> np.ndarray:
    """Joints (n, 6) from q0 to q0 + dq on a cosine law: at rest at both ends, gentle."""
    s = 0.5 * (1.0 - np.cos(np.linspace(0.0, math.pi, n)))
    return np.asarray(q0)[None] + s[:, None] * np.asarray(dq)[None]


def test_cli_stream_through_typer_runner():
    q = rest_to_rest([0.3, -1.2, 1.3, -1.0, 1.1, 0.4], [0.02, -0.02, 0.02, 0.02, -0.02, 0.02],
                     120)
    text = _csv(fk(UR5E, q, tool_matrix(np.array([0.0, 0.0, 0.05]))))
    idx = _start(q[0])
    res = CliRunner().invoke(app, ["stream", "--robot", "ur5e", "--tool", "0,0,0.05",
                                   f"--start-indices={idx[0]},{idx[1]},{idx[2]}"], input=text)
    assert res.exit_code == 0, res.output
    num, events = _parse(res.stdout)
    pp, traj, an = _solve_like_cli(text, start_indices=idx, tool=(0.0, 0.0, 0.05))
    np.testing.assert_allclose(num[:, 2:8], traj.q, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(num[:, 8:11], traj.indices)
    assert events == _no_accel(an.row_events)
    # and the library raises the project's error for bad input through the runner too
    res = CliRunner().invoke(app, ["stream"], input="x,y,z,rx,ry,rz\n0.4,zz,0.3,3.1,0,0\n")
    assert isinstance(res.exception, InputError)
    assert "<stdin>:2, column y" in str(res.exception)


def test_cli_exit_code_2_and_one_stderr_line_on_bad_input():
    text = "x,y,z,rx,ry,rz\n0.4,0.1,0.3,3.1,0,0\n0.4,0.1,0.3,3.1,0,\n"
    p = subprocess.run([sys.executable, "-m", "urik_cli", "stream", "--start-indices=1,1,1"],
                       input=text, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    err = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and "<stdin>:3, column rz" in err[0] and "empty cell" in err[0]
    out = p.stdout.splitlines()
    assert out[0] == JOINTS_HEADER and len(out) == 2  # the good row stays written
    p = subprocess.run([sys.executable, "-m", "urik_cli", "stream"], input="",
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "no header" in p.stderr and p.stdout == ""


def test_every_builtin_robot_streams_like_solve():
    for name in ("ur3", "ur10e", "ur30"):
        robot = BUILTIN[name]
        q = _crossing_joints(np.random.default_rng(5), n=60, cross="12")
        idx = tuple(int(v) for v in classify(robot, q[:1])[0])
        _assert_same_as_solve(_csv(fk(robot, q)), robot, start_indices=idx)


# ------------------------------------------------------ `# urik ...` lines above the header
def _directive_text(head: str, robot=UR5E, tool=None) -> tuple[str, np.ndarray]:
    """A short regular rest-to-rest path (poses of a joint line on branch (1, 1, 1)) under
    ``head``."""
    s = np.linspace(0.0, 1.0, 200)[:, None]
    q = np.array([0.4, -1.2, 1.3, -1.0, 1.1, 0.3]) + 0.05 * s ** 3 * (10 - 15 * s + 6 * s * s)
    T = fk(robot, q) if tool is None else fk(robot, q) @ tool_matrix(tool)
    body = "".join(",".join(repr(float(v)) for v in r) + "\n" for r in pose_rows(T))
    return head + "x,y,z,rx,ry,rz\n" + body, q


def _stream_q(text: str, robot=None, **kw) -> np.ndarray:
    robot = _free_accel(UR5E) if robot is None else robot
    out = io.StringIO()
    kw = {"fc": FC, "start_indices": None, "start_q": None, "tool": None, "units": "m",
          "angles": "rad", "select": "predicted", **kw}
    run_stream(io.StringIO(text), out, robot=robot, **kw)
    return np.array([r.split(",")[2:8] for r in out.getvalue().splitlines()[1:]], dtype=float)


def test_the_directives_above_the_header_count_as_in_a_csv_file():
    """`# urik tool:` and `# urik start:` apply where no option gives them, as `urik solve`
    reads them; an option that gives the same tool is fine, a contradicting one refused; a
    start option wins over the line; `# urik robot:` only without a robot option."""
    tool = (0.0, 0.0, 0.1)
    text, q = _directive_text("# urik tool: 0,0,0.1\n# urik start: indices 1,1,1\n",
                              tool=tool)
    np.testing.assert_allclose(_stream_q(text), q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(_stream_q(text, tool=tool_matrix(tool)), q, rtol=0, atol=1e-12)
    with pytest.raises(InputError, match="contradicts the tool offset"):
        _stream_q(text, tool=(0.0, 0.0, 0.2))
    other = _stream_q(text, start_indices=(1, -1, 1))  # (the option's branch, not the line's)
    assert np.abs(other - q).max() > 0.1
    # the robot: taken from the line only when none was given
    ur10e = get_robot("ur10e")
    text, q = _directive_text("# urik robot: ur10e\n# urik start: q "
                              + ",".join(repr(v) for v in (0.4, -1.2, 1.3, -1.0, 1.1, 0.3))
                              + "\n", robot=ur10e)
    np.testing.assert_allclose(_stream_q(text, robot_from_input=True), q, rtol=0, atol=1e-12)
    with pytest.raises(StreamStopped):  # (ur5e solving ur10e's poses: out of reach)
        _stream_q(text)
    with pytest.raises(PathFileError, match="unknown directive"):
        _stream_q("# urik speed: 3\n" + text)


def test_without_fc_the_stream_runs_at_the_robots_rate_as_solve():
    """No f_c given: `urik stream` takes the robot's controller rate as `urik solve` does
    (125 Hz on the CB3 arms, 500 later): rows without t are 1/f_c apart and the tolerances
    are those of that rate (before, the stream ran a CB3 arm at 500 Hz)."""
    for name, fc in (("ur5", 125.0), ("ur5e", 500.0)):
        robot = _free_accel(get_robot(name))
        text, q = _directive_text("", robot=robot)
        out = io.StringIO()
        st_kw = {"start_indices": None, "start_q": None, "tool": None, "units": "m",
                 "angles": "rad", "select": "predicted"}
        run_stream(io.StringIO(text), out, robot=robot, fc=None, **st_kw)
        rows = np.array([r.split(",")[:8] for r in out.getvalue().splitlines()[1:]], dtype=float)
        np.testing.assert_array_equal(rows[:, 1], np.arange(len(q)) / fc)
        np.testing.assert_allclose(rows[:, 2:8], q, rtol=0, atol=1e-12)


def test_a_robot_built_from_numpy_numbers_streams():
    """A library caller's `Robot` with numpy scalars (DH lengths scaled by a numpy array)
    streams like the same robot in plain floats (before: a TypeError from the row writer)."""
    from urik_cli.robots import Robot

    b = get_robot("ur5e")
    scale = np.full(6, 1.05)
    dh = np.array([b.d1, b.a2, b.a3, b.d4, b.d5, b.d6]) * scale
    rn = Robot("scaled", *dh, q_min=np.array(b.q_min), q_max=b.q_max,
               qdot_max=np.array(b.qdot_max))
    rf = Robot("scaled", *dh.tolist(), q_min=b.q_min, q_max=b.q_max, qdot_max=b.qdot_max)
    assert type(rn.a2) is float and type(rn.q_min[0]) is float
    text, _ = _directive_text("", robot=rf)
    np.testing.assert_array_equal(_stream_q(text, robot=_free_accel(rn)),
                                  _stream_q(text, robot=_free_accel(rf)))
