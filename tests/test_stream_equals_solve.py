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
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings

from urik_cli.kinematics import classify, fk, tool_matrix
from urik_cli.paths import load_path, parse_csv_text, pose_rows
from urik_cli.report import JOINTS_HEADER, analyse
from urik_cli.robots import BUILTIN, get_robot
from urik_cli.solver import SELECTIONS, SolveOptions, solve
from urik_cli.stream import StreamStopped, run_stream
from urik_cli.tolerances import epsilon

try:  # the property tests' generators (package or rootdir-style test layout)
    from .test_double_singularity import _linear_path, singular_joints
    from .test_properties import FC, Case, build_path, cases, scaled_robot
except ImportError:  # pragma: no cover - rootdir layout
    from test_double_singularity import _linear_path, singular_joints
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
                               start_q=None, tool=None, select: str = "predicted",
                               history: int = 2):
    """Feed ``text`` (a CSV pose table) to `run_stream` and to `solve` + `analyse` as the CLI
    does; assert row-for-row equality up to the first row solve flags unsafe, where the stream
    must have stopped. Returns the solved trajectory and its events."""
    robot = free_accel(robot)
    num, events, stopped = _stream_rows(text, robot, fc=fc, start_indices=start_indices,
                                        start_q=start_q, tool=tool, select=select,
                                        history=history)
    pp = parse_csv_text(text, "<test>", fc=fc)
    tol = epsilon(robot, fc)
    opts = SolveOptions(tol=tol, select=select, history=history, start_indices=start_indices,
                        start_q=start_q)
    traj = solve(robot, pp.T, opts, tool)
    an = analyse(robot, pp.T, pp.t, traj, tol, tool)
    unsafe = [n for n, e in enumerate(an.row_events) if any(k in e for k in _GATE_KINDS)]
    q = traj.q
    if start_q is None and num.shape[0]:
        # the one documented difference (stream.py): solve shifts a joint by whole turns into
        # the limits when the whole trajectory fits there (`solver.unwrap_joints`); the stream
        # cannot see the future, keeps row 0 in (-pi, pi] and stops where that joint leaves them
        shift = np.round((q[0] - num[0, 2:8]) / (2.0 * math.pi)) * (2.0 * math.pi)
        moved = shift != 0.0
        assert (np.abs(q[0, moved]) > math.pi).all()  # (the stream's row 0 is in (-pi, pi])
        q = q - shift
        out = np.flatnonzero(((q < robot.lower) | (q > robot.upper))[:, moved].any(axis=1))
        assert moved.any() <= (out.size > 0)  # (solve shifted only a joint that needed it)
        unsafe = sorted(set(unsafe) | set(out[:1].tolist()))
    n = num.shape[0]
    assert n == (unsafe[0] if unsafe else traj.q.shape[0])
    assert stopped == bool(unsafe)
    np.testing.assert_array_equal(num[:, 1], pp.t[:n])
    np.testing.assert_allclose(num[:, 2:8], q[:n], rtol=0, atol=1e-12)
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


# ------------------------------------------------------------------ the generated battery
# Rest-to-rest joint paths through the double and triple points (wrist + shoulder "ws", wrist +
# elbow "we", shoulder + elbow "se", all three "wse") at a distance d in joint space, on every
# built-in model and on random UR-like robots (each length scaled by 0.8..1.2), crossing on a
# sample or between two, at 500 and 125 Hz, both selections, with and without a tool, from a
# given start branch or from the solver's own choice; some hold still at the point, some start
# or end there, some leave the workspace for a few rows (the stream stops there).
_COMBOS = ("ws", "we", "se", "wse")
_DISTANCES = (0.0, 1e-12, 1e-9, 1e-6)
_TOOLS = (None, (0.0, 0.0, 0.12), (0.01, -0.02, 0.15, 0.1, -0.2, 0.3))
_NAMES = tuple(BUILTIN)


def _quintic(s: np.ndarray) -> np.ndarray:
    """The rest-to-rest blend 10 s^3 - 15 s^4 + 6 s^5 (zero speed and acceleration at 0, 1)."""
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def rest_path(robot, combo: str, d: float, fc: float, rng, n: int, at: float,
              hold: int = 0) -> np.ndarray:
    """Joints (n [+ hold], 6): q* + d u + (g(tau) - g(tau*)) delta, q* on the combination's
    sets (`singular_joints`), u a unit vector normal to delta, g the quintic blend over the
    path, tau* at sample ``at`` (fractional: between two samples). |delta| keeps the speed under
    0.4 qdot_max and the acceleration under 0.4 qddot_max. With ``hold``, the path comes to rest
    at q* + d u (tau* = 1 of a first blend), stays ``hold`` samples and leaves on a second."""
    qs = singular_joints(robot, combo, rng)
    dur = (n - 1) / fc
    delta = rng.choice([-1.0, 1.0], 6) * np.minimum(0.4 * robot.speeds * dur / 1.875,
                                                    0.4 * robot.accels * dur * dur / 5.78)
    u = rng.normal(size=6)
    u -= (u @ delta) / (delta @ delta) * delta
    qp = qs + d * u / np.linalg.norm(u)
    if hold:
        m = n // 2
        g = _quintic(np.arange(m) / (m - 1))
        return np.concatenate([qp + (g - 1.0)[:, None] * delta, np.repeat(qp[None], hold, 0),
                               qp + g[1:, None] * delta[::-1]])
    tau = np.arange(n) / (n - 1)
    return qp + (_quintic(tau) - _quintic(np.array(at / (n - 1))))[:, None] * delta


def _random_robot(rng, name: str):
    return scaled_robot(name, tuple(float(v) for v in rng.uniform(0.8, 1.2, 6)))


def _battery_case(s: int) -> dict:
    """Case ``s`` of the battery: every value of every dimension cycles with its own period."""
    rng = np.random.default_rng(s)
    name = _NAMES[s % 13]
    fc = (500.0, 125.0)[(s // 3) % 2]
    n = 300 if fc == 500.0 else 120
    at = [n // 2, n // 2 + 0.5, n // 2 + 0.25, 0, 1, 2, n - 1][(s // 5) % 7]
    return dict(rng=rng, robot=get_robot(name) if s % 2 == 0 else _random_robot(rng, name),
                combo=_COMBOS[s % 4], d=_DISTANCES[(s // 4) % 4], fc=fc, n=n, at=at,
                select=SELECTIONS[(s // 11) % 2], tool=_TOOLS[(s // 7) % 3],
                hold=(0, 0, 0, 6)[(s // 17) % 4] if at == n // 2 else 0,
                start=("indices", "solver", "q")[(s // 19) % 3],
                unreachable=s % 23 == 0, history=(2, 2, 3, 4)[(s // 29) % 4])


def run_battery_case(c: dict):
    robot, fc = c["robot"], c["fc"]
    q = rest_path(robot, c["combo"], c["d"], fc, c["rng"], c["n"], c["at"], c["hold"])
    T = fk(robot, q)
    if c["tool"] is not None:
        T = T @ tool_matrix(c["tool"])
    if c["unreachable"]:  # three rows 3 m out (no arm reaches), then back on the path
        p = T[c["n"] // 3:c["n"] // 3 + 3, :3, 3]
        p *= 3.0 / np.linalg.norm(p, axis=1, keepdims=True)
    kw = {}
    if c["start"] == "indices":  # (a 0 of `classify` on a singular set: either index)
        kw["start_indices"] = tuple(int(v) or 1 for v in classify(robot, q[:1])[0])
    elif c["start"] == "q":  # measured joints: near row 0, one joint a turn away
        kw["start_q"] = tuple((q[0] + 1e-3 + 2.0 * math.pi * (np.arange(6) == 5)).tolist())
    return assert_stream_equals_solve(_csv(T), robot, fc=fc, tool=c["tool"],
                                      select=c["select"], history=c["history"], **kw)


_BATTERY = 260


@pytest.mark.parametrize("block", range(13))
def test_generated_battery_streams_like_solve(block: int):
    """260 generated paths (20 per block): every row of the stream is solve's."""
    stopped = 0
    for s in range(block * _BATTERY // 13, (block + 1) * _BATTERY // 13):
        c = _battery_case(s)
        try:
            _, events = run_battery_case(c)
        except AssertionError as e:
            raise AssertionError(f"battery case {s}: {c['robot'].name} {c['combo']} "
                                 f"d={c['d']} fc={c['fc']} at={c['at']} {c['select']} "
                                 f"tool={c['tool']} hold={c['hold']} start={c['start']}") from e
        stopped += any(k in e for e in events for k in _GATE_KINDS)
    assert stopped < _BATTERY // 13  # (most of the paths are streamed to their end)


# ------------------------------------------------------------------ the CLI, both commands
def _urik(args: list[str], cwd: Path, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "urik_cli", *args], cwd=cwd, input=stdin,
                          capture_output=True, text=True, timeout=120)


def _robot_yaml(robot) -> str:
    dh = ", ".join(f"{k}: {getattr(robot, k)!r}" for k in ("d1", "a2", "a3", "d4", "d5", "d6"))
    return f"name: battery_arm\ndh: {{{dh}}}\n"


def _csv_mm_deg(T: np.ndarray, fc: float) -> str:
    """``t,x,y,z,rx,ry,rz`` in s, mm and degrees (what `--units mm --angles deg` reads)."""
    rows = pose_rows(T)
    return "t,x,y,z,rx,ry,rz\n" + "".join(
        ",".join(repr(float(v)) for v in (n / fc, *(r[:3] * 1e3), *np.degrees(r[3:]))) + "\n"
        for n, r in enumerate(rows))


@pytest.mark.parametrize("s, custom, mm_deg, fc", [
    (1, True, False, True), (26, False, False, True), (39, True, False, True),
    (58, False, True, True), (7, True, True, True),
    (2, False, False, False), (14, False, False, False)])  # (ur10, ur5 at their 125 Hz)
def test_urik_stream_writes_urik_solve_rows(tmp_path: Path, s: int, custom: bool,
                                            mm_deg: bool, fc: bool):
    """`urik stream` (stdin to stdout) and `urik solve` (joints.csv) on the same pose file, a
    battery path on a robot YAML or a built-in, in m and rad or (with a time column) in mm and
    degrees: the stream's rows are solve's, byte for byte in the integer and event cells,
    joints and factors to 1e-12; where the stream stops (exit 1), every row before was
    written, and solve's file holds the rest. Without --fc both run at the robot's rate."""
    c = _battery_case(s)
    robot = c["robot"]
    q = rest_path(robot, c["combo"], c["d"], c["fc"], c["rng"], c["n"], c["at"], c["hold"])
    T = fk(robot, q)
    opts = ["--select", c["select"], "--history", str(c["history"])]
    if fc:  # (else both take the robot's rate)
        opts += ["--fc", repr(c["fc"])]
    if mm_deg:
        opts += ["--units", "mm", "--angles", "deg"]
    if c["start"] == "indices":
        idx = (int(v) or 1 for v in classify(robot, q[:1])[0])
        opts += ["--start-indices=" + ",".join(map(str, idx))]
    elif c["start"] == "q":
        q0 = np.degrees(q[0]) if mm_deg else q[0]
        opts += ["--start-q=" + ",".join(repr(float(v)) for v in q0)]
    if c["tool"] is not None:
        T = T @ tool_matrix(c["tool"])
        tool = np.array(c["tool"]) * ([1e3] * 3 + [180.0 / math.pi] * 3)[:len(c["tool"])] \
            if mm_deg else c["tool"]
        opts += ["--tool", ",".join(repr(float(v)) for v in tool)]
    if custom:
        (tmp_path / "arm.yaml").write_text(_robot_yaml(robot), encoding="utf-8")
        opts += ["--robot-file", "arm.yaml"]
    else:
        opts += ["-r", robot.name]
    text = _csv_mm_deg(T, c["fc"]) if mm_deg else _csv(T)
    (tmp_path / "poses.csv").write_text(text, encoding="utf-8")
    st = _urik(["stream", *opts], tmp_path, stdin=text)
    sv = _urik(["solve", "poses.csv", "-o", "out", "-q", *opts], tmp_path)
    assert sv.returncode in (0, 1), sv.stderr
    assert st.returncode in (0, 1), st.stderr
    got = st.stdout.splitlines()
    want = (tmp_path / "out" / "joints.csv").read_text(encoding="utf-8").splitlines()
    assert got[0] == want[0] == JOINTS_HEADER
    assert len(got) == len(want) if st.returncode == 0 else 1 < len(got) < len(want)
    a = np.array([r.split(",")[:14] for r in got[1:]], dtype=float)
    b = np.array([r.split(",")[:14] for r in want[1:len(got)]], dtype=float)
    np.testing.assert_array_equal(a[:, [0, 1, 8, 9, 10]], b[:, [0, 1, 8, 9, 10]])
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    # the report's accel_limit on row n needs row n + 1 (a centred second difference): the
    # stream's gate checks accelerations itself and stops before the row that breaks the bound
    ev = [r.split(",")[14].split("|") for r in want[1:]]
    acc = [m for m, e in enumerate(ev) if "accel_limit" in e]
    assert not acc or len(got) - 1 <= acc[0] + 1
    assert [r.split(",")[14] for r in got[1:]] == [
        "|".join(k for k in e if k != "accel_limit") for e in ev[:len(got) - 1]]


def _rows_match(stream_out: str, joints_csv: str, complete: bool) -> int:
    """`urik stream`'s rows against `urik solve`'s joints.csv (the report's accel_limit cells,
    which need the next row, aside); returns the number of rows the stream wrote."""
    got, want = stream_out.splitlines(), joints_csv.splitlines()
    assert got[0] == want[0] == JOINTS_HEADER
    assert len(got) == len(want) if complete else 1 < len(got) < len(want)
    a = np.array([r.split(",")[:14] for r in got[1:]], dtype=float)
    b = np.array([r.split(",")[:14] for r in want[1:len(got)]], dtype=float)
    np.testing.assert_array_equal(a[:, [0, 1, 8, 9, 10]], b[:, [0, 1, 8, 9, 10]])
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert [r.split(",")[14] for r in got[1:]] == [
        "|".join(k for k in r.split(",")[14].split("|") if k != "accel_limit")
        for r in want[1:len(got)]]
    return len(got) - 1


@pytest.mark.parametrize("name", ["wrist_arc", "peg_in_hole", "pick_and_place_corrected",
                                  "pick_and_place"])
def test_a_sample_csv_streams_as_it_solves_without_options(tmp_path: Path, name: str):
    """`urik stream < samples/X.csv` and `urik solve samples/X.csv`, neither given an option:
    the twin's ``# urik robot|tool|start:`` lines count for both (before, the stream ignored
    them: Peg-in-Hole's rows were the flange's on the home-nearest branch, 51 mm off, exit 0).
    Every row the stream writes is solve's; Pick-and-Place as printed is infeasible: both
    exit 1, the stream before the row that breaks the acceleration bound."""
    csv = SAMPLES / f"{name}.csv"
    if not csv.is_file():
        pytest.skip(f"sample {name} not present")
    text = csv.read_text(encoding="utf-8")
    st = _urik(["stream"], tmp_path, stdin=text)
    sv = _urik(["solve", str(csv), "-o", "out", "-q"], tmp_path)
    feasible = name != "pick_and_place"
    assert (st.returncode, sv.returncode) == ((0, 0) if feasible else (1, 1)), st.stderr
    n = _rows_match(st.stdout, (tmp_path / "out" / "joints.csv").read_text(encoding="utf-8"),
                    feasible)
    assert n > 1000
