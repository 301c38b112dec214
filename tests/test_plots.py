"""Figures of a `urik solve` output folder (urik_cli/plots.py)."""

from __future__ import annotations

import itertools
import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from urik_cli.errors import InputError  # noqa: E402
from urik_cli.jointfile import HEADER as JOINTS_HEADER  # noqa: E402
from urik_cli.kinematics import classify, factors  # noqa: E402
from urik_cli.plots import (  # noqa: E402
    draw_indices,
    load_plot_data,
    plot_compare,
    plot_outputs,
    singular_runs,
)
from urik_cli.robots import get_robot  # noqa: E402
from urik_cli.tolerances import epsilon  # noqa: E402

ROBOT = get_robot("ur5e")
TOL = epsilon(ROBOT, 500.0)
EPS = np.array(TOL.eps)


def wrist_path(n: int, *, wiggle: float = 0.0, duration: float = 5.0) -> tuple[np.ndarray, ...]:
    """A smooth joint path (cubic law) with q5 going +pi/3 -> -pi/3 (wrist singularity at the
    middle, exactly 0 there when n is odd); ``wiggle`` adds an elbow oscillation q3 around 0
    that enters and leaves |P1| < eps1 several times."""
    t = np.linspace(0.0, duration, n)
    x = t / duration if duration > 0 else np.zeros(n)
    s = 3 * x**2 - 2 * x**3
    q = np.empty((n, 6))
    q[:, 0] = 0.3 + 0.5 * s
    q[:, 1] = -1.2 + 0.3 * s
    q[:, 2] = 1.4 - 0.2 * s if wiggle == 0 else wiggle * np.sin(2 * math.pi * 3.5 * x) + 0.002
    q[:, 3] = -1.5 + 0.4 * s
    q[:, 4] = (math.pi / 3) * (1 - 2 * s)
    q[:, 5] = 0.2 + s
    return t, q


def write_result(folder: Path, t: np.ndarray, q: np.ndarray, *, strategy: str = "switch",
                 report: bool = True) -> dict[str, int]:
    """Write joints.csv + report.json following the `urik solve` contract; return the
    number of rows of each event kind."""
    folder.mkdir(parents=True, exist_ok=True)
    P = factors(ROBOT, q)
    ijk = classify(ROBOT, q).astype(int)
    # the solver keeps the branch inside a window: carry the last defined sign forward
    for c in range(3):
        col = ijk[:, c]
        for r in range(len(col)):
            if col[r] == 0:
                col[r] = col[r - 1] if r else 1
    inside = np.abs(P) < EPS
    events: list[list[str]] = [[] for _ in range(len(t))]
    for r in range(len(t)):
        for n in range(3):
            if inside[r, n] and (r == 0 or not inside[r - 1, n]):
                events[r].append("singular_enter")
            if r > 0 and inside[r - 1, n] and not inside[r, n]:
                events[r].append("singular_leave")
        if r > 0 and tuple(ijk[r]) != tuple(ijk[r - 1]):
            events[r].append("branch_switch")
        if abs(P[r, 1]) < TOL.eps_wrist:
            events[r].append("fourbar")
    lines = [JOINTS_HEADER]
    for r in range(len(t)):
        nums = [repr(float(t[r]))] + [repr(float(v)) for v in q[r]]
        nums += [str(int(v)) for v in ijk[r]] + [repr(float(v)) for v in P[r]]
        lines.append(",".join([str(r), *nums, "|".join(events[r])]))
    (folder / "joints.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    if report:
        doc = {
            "robot": "ur5e",
            "robot_dh": {k: getattr(ROBOT, k) for k in ("d1", "a2", "a3", "d4", "d5", "d6")},
            "q_min": list(ROBOT.q_min), "q_max": list(ROBOT.q_max),
            "qdot_max": list(ROBOT.qdot_max), "tool": None, "strategy": strategy,
            "fc": 500.0, "eps": list(TOL.eps), "eps_wrist": TOL.eps_wrist,
            "steps": len(t), "events": [], "ok": True,
        }
        (folder / "report.json").write_text(json.dumps(doc), encoding="utf-8")
    kinds = [k for ev in events for k in ev]
    return {k: kinds.count(k) for k in set(kinds)}


def png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name} is not a PNG"
    assert head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def runs_by_groupby(mask: np.ndarray) -> int:
    """Independent count of contiguous True runs."""
    return sum(1 for key, _ in itertools.groupby(mask.tolist()) if key)


FIGS = ("joints", "factors", "speeds", "tcp_path")


@pytest.fixture(scope="module")
def wrist_dir(tmp_path_factory: pytest.TempPathFactory):
    """A wrist-singularity result, plotted once: (folder, event counts, FigureInfos, bytes)."""
    d = tmp_path_factory.mktemp("wrist")
    t, q = wrist_path(2501)
    counts = write_result(d, t, q)
    info = plot_outputs(d, dpi=80)
    return d, counts, info, {n: (d / f"{n}.png").read_bytes() for n in FIGS}


def test_figures_exist_and_are_pngs(wrist_dir) -> None:
    d, _, info, _ = wrist_dir
    assert set(info) == set(FIGS)
    for name in FIGS:
        p = d / f"{name}.png"
        assert info[name].path == p and p.is_file()
        w, h = png_size(p)
        assert w >= 400 and h >= 400
        assert 20_000 < p.stat().st_size < 3_000_000
    assert not list(d.glob(".*tmp*")), "temp files left behind"


def test_markers_follow_the_data(wrist_dir) -> None:
    d, counts, info, _ = wrist_dir
    assert counts.get("branch_switch", 0) == 1 and counts.get("fourbar", 0) == 1
    text = (d / "joints.csv").read_text().splitlines()[1:]
    n_switch = sum("branch_switch" in line.split(",")[-1] for line in text)
    n_fourbar = sum("fourbar" in line.split(",")[-1] for line in text)
    P = np.array([[float(v) for v in line.split(",")[11:14]] for line in text])
    windows = sum(runs_by_groupby(np.abs(P[:, n]) < EPS[n]) for n in range(3))
    assert windows >= 1
    j = info["joints"]
    assert (j.n_switch_markers, j.n_fourbar_markers, j.n_shaded_windows) == (
        n_switch, n_fourbar, windows)
    assert info["factors"].n_shaded_windows == windows
    assert info["tcp_path"].n_switch_markers == n_switch
    assert j.n_lines == 6 and info["speeds"].n_lines == 12 and info["tcp_path"].n_lines == 1


def test_deterministic_bytes(wrist_dir) -> None:
    d, _, _, first = wrist_dir
    plot_outputs(d, dpi=80)
    for n in FIGS:
        assert (d / f"{n}.png").read_bytes() == first[n], n
    assert b"matplotlib" not in first["joints"].lower()  # no software tag
    assert b"tIME" not in first["joints"]  # no timestamp chunk


def test_many_windows_are_counted(tmp_path: Path) -> None:
    t, q = wrist_path(3001, wiggle=0.01)
    counts = write_result(tmp_path, t, q)
    P = factors(ROBOT, q)
    expect = sum(runs_by_groupby(np.abs(P[:, n]) < EPS[n]) for n in range(3))
    assert expect >= 5  # the elbow wiggle enters the window repeatedly
    info = plot_outputs(tmp_path, dpi=60)
    assert info["joints"].n_shaded_windows == expect
    assert info["joints"].n_switch_markers == counts["branch_switch"] > 1


def test_one_row_and_all_singular(tmp_path: Path) -> None:
    t, q = wrist_path(1)
    write_result(tmp_path / "one", t, q)
    info = plot_outputs(tmp_path / "one", dpi=70)
    assert all(png_size(i.path)[0] >= 400 for i in info.values())
    assert info["speeds"].n_lines == 0
    # every sample singular in all three factors
    n = 200
    t = np.linspace(0.0, 1.0, n)
    q = np.zeros((n, 6))
    # q3 = q4 = 0: P3 = ((a2 + a3) c2 + d5 s2)/|a2| = 0 at tan q2 = -(a2 + a3)/d5
    q[:, 1] = math.atan2(-(ROBOT.a2 + ROBOT.a3), ROBOT.d5) + 1e-4 * t
    write_result(tmp_path / "all", t, q)
    P = factors(ROBOT, q)
    assert np.all(np.abs(P) < EPS)
    info = plot_outputs(tmp_path / "all", dpi=60)
    assert info["joints"].n_shaded_windows == 3
    assert info["joints"].n_fourbar_markers == n


def test_missing_report_is_an_input_error(tmp_path: Path) -> None:
    t, q = wrist_path(11)
    write_result(tmp_path, t, q, report=False)
    with pytest.raises(InputError) as e:
        plot_outputs(tmp_path)
    assert "report.json" in str(e.value) and e.value.fix
    assert not list(tmp_path.glob("*.png"))


def test_bad_inputs_name_where(tmp_path: Path) -> None:
    t, q = wrist_path(11)
    write_result(tmp_path, t, q)
    (tmp_path / "report.json").write_text('{"robot": "ur5e", "eps": [1, 2]}')
    with pytest.raises(InputError, match="eps"):
        load_plot_data(tmp_path)
    (tmp_path / "report.json").write_text("{not json")
    with pytest.raises(InputError, match=r"report\.json:1:2"):
        load_plot_data(tmp_path)
    write_result(tmp_path, t, q)
    (tmp_path / "joints.csv").write_text("step,t,q1\n0,0,0\n")
    with pytest.raises(InputError, match="header"):
        load_plot_data(tmp_path)
    write_result(tmp_path, t, q)
    lines = (tmp_path / "joints.csv").read_text().splitlines()
    cells = lines[4].split(",")
    cells[6] = "oops"
    lines[4] = ",".join(cells)
    (tmp_path / "joints.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as e:
        load_plot_data(tmp_path)
    assert e.value.where == f"{tmp_path / 'joints.csv'}:5, column 7 (q5)"  # the one reader


def test_custom_robot_from_report(tmp_path: Path) -> None:
    t, q = wrist_path(51)
    write_result(tmp_path, t, q)
    doc = json.loads((tmp_path / "report.json").read_text())
    doc["robot"] = "my_arm"
    doc["robot_dh"]["d6"] = 0.2
    doc["qdot_max"] = [1.0] * 6
    (tmp_path / "report.json").write_text(json.dumps(doc))
    data = load_plot_data(tmp_path)
    assert data.robot.name == "my_arm" and data.robot.d6 == 0.2
    assert np.allclose(data.robot.speeds, 1.0)
    np.testing.assert_allclose(data.q, q, rtol=0, atol=0)


def test_joint_limits_drawn_only_near_the_data() -> None:
    from urik_cli.plots import _near_limits

    lim = (-math.pi, math.pi)
    assert _near_limits(-0.1, 0.1, *lim) == []  # far away: would flatten the curve
    assert _near_limits(2.5, 3.0, *lim) == [math.pi]
    assert _near_limits(-3.1, 3.1, *lim) == [-math.pi, math.pi]


def test_decimate_keeps_peaks_and_events() -> None:
    n = 1_000_000
    y = np.zeros((n, 2))
    y[123_457, 0] = 5.0  # a one-sample spike
    y[987_653, 1] = -3.0
    keep = np.array([17, 500_001])
    idx = draw_indices(y, max_points=5000, keep=keep)
    for c in range(2):
        assert len(idx[c]) <= 5000 + 4 + len(keep) + n % 2500
        assert np.all(np.diff(idx[c]) > 0)
        assert {0, n - 1, 17, 500_001} <= set(idx[c].tolist())
    assert 123_457 in idx[0] and 987_653 in idx[1]


def test_singular_runs_matches_groupby() -> None:
    rng = np.random.default_rng(3)
    P = rng.normal(size=(500, 3)) * 0.02
    P[7, 1] = np.nan
    eps = np.array([0.01, 0.02, 0.0])
    runs = singular_runs(P, eps)
    for n in range(3):
        mask = np.abs(P[:, n]) < eps[n]
        assert len(runs[n]) == runs_by_groupby(mask)
        covered = np.zeros(500, bool)
        for a, b in runs[n]:
            covered[a:b + 1] = True
        assert np.array_equal(covered, mask)



def test_compare(tmp_path: Path) -> None:
    t, q = wrist_path(401)
    q_jump = q.copy()
    q_jump[200:, 3] += math.pi
    out = tmp_path / "cmp.png"
    info = plot_compare({"keep": (t, q_jump), "switch": (t, q)}, out, "ur5e", "Peg-in-Hole",
                        dpi=80)
    assert info.path == out and info.n_lines == 12
    assert png_size(out)[0] >= 800 * 80 // 110
    with pytest.raises(InputError):
        plot_compare({"bad": (t, q[:10])}, out, "ur5e", "x")


def test_real_solve_in_memory_equals_files(tmp_path: Path) -> None:
    """The solver's own output (samples/wrist_arc.yaml): figures from the in-memory run and
    from the files it writes show the same thing, byte for byte."""
    sample = Path(__file__).resolve().parents[1] / "samples" / "wrist_arc.yaml"
    if not sample.is_file():
        pytest.skip("samples/wrist_arc.yaml not present")
    from urik_cli.pipeline import SolveRequest, solve_path, write_run
    from urik_cli.plots import PlotData

    run = solve_path(sample, SolveRequest())
    write_run(run, tmp_path / "files")
    from_files = plot_outputs(tmp_path / "files", dpi=60)
    mem = tmp_path / "mem"
    mem.mkdir()
    from_mem = plot_outputs(mem, data=PlotData.from_run(run), dpi=60)
    n_switch = sum("branch_switch" in e.split("|") for e in run.analysis.row_events)
    assert n_switch >= 1  # the arc crosses the wrist singularity
    for name in FIGS:
        a, b = from_files[name], from_mem[name]
        assert (a.n_switch_markers, a.n_fourbar_markers, a.n_shaded_windows) == (
            b.n_switch_markers, b.n_fourbar_markers, b.n_shaded_windows)
        assert a.path.read_bytes() == b.path.read_bytes(), name
    assert from_files["joints"].n_switch_markers == n_switch


SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def test_retimed_folder_plots_the_path_speed_and_reads_s_back(tmp_path):
    """`urik solve --retime` writes joints.csv with a column s; `urik plot` reads it (s equal
    to the solve's own) and the speeds figure gains the path-speed panel."""
    from urik_cli.cli import main
    from urik_cli.jointfile import read_joint_file
    from urik_cli.pipeline import SolveRequest, solve_path
    from urik_cli.plots import load_plot_data

    out = tmp_path / "rt"
    with pytest.raises(SystemExit) as e:
        main(["solve", str(SAMPLES / "wrist_arc.yaml"), "--retime", "--out", str(out), "-q"])
    assert e.value.code == 0
    jf = read_joint_file(out / "joints.csv")
    run = solve_path(SAMPLES / "wrist_arc.yaml", SolveRequest(retime="requested"))
    assert jf.s is not None and np.array_equal(jf.s, run.s)
    assert np.all(np.diff(jf.s) >= 0) and jf.s[0] == 0.0 and jf.s[-1] == 1000.0
    data = load_plot_data(out)
    assert data.retime is not None and data.retime["requested_duration"] > 0
    with pytest.raises(SystemExit) as e:
        main(["plot", str(out)])
    assert e.value.code == 0 and (out / "speeds.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
