"""The CLI on the shipped samples: the paper's outcomes, output contracts, exporter refusals,
and bad options."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from urik_cli.cli import main
from urik_cli.kinematics import fk
from urik_cli.paths import load_path, read_yaml_path
from urik_cli.robots import get_robot
from urik_cli.rotations import rotation_angle

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"
UR5E = get_robot("ur5e")


def run(args, capsys):
    with pytest.raises(SystemExit) as e:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return e.value.code, out.out, out.err


def read_joints(path: Path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == "step,t,q1,q2,q3,q4,q5,q6,i,j,k,P1,P2,P3,event".split(",")
    num = np.array([[float(x) for x in r[:14]] for r in rows[1:]])
    return num, [r[14] for r in rows[1:]]


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """Each sample solved once by the CLI with `switch` (and two with `fixed`)."""
    base = tmp_path_factory.mktemp("solved")
    out = {}
    for name, extra in [("wrist_arc", []), ("peg_in_hole", []), ("pick_and_place", []),
                        ("pick_and_place_corrected", []),
                        ("wrist_arc-fixed", ["--strategy", "fixed"]),
                        ("peg_in_hole-fixed", ["--strategy", "fixed"])]:
        stem = name.split("-")[0]
        d = base / name
        with pytest.raises(SystemExit) as e:
            main(["solve", str(SAMPLES / f"{stem}.yaml"), "--out", str(d), "-q", *extra])
        out[name] = (e.value.code, d)
    return out


def _report(d):
    return json.loads((d / "report.json").read_text())


def test_epsilon_prints_the_papers_values(capsys):
    code, out, _ = run(["epsilon", "--fc", "500"], capsys)
    assert code == 0
    assert "eps1 = 6.283e-03" in out and "eps2 = 6.283e-03" in out and "eps3 = 2.230e-02" in out


def test_epsilon_json(capsys):
    code, out, _ = run(["epsilon", "--fc", "125", "--robot", "ur10e", "--json"], capsys)
    doc = json.loads(out)
    assert code == 0 and doc["robot"] == "ur10e" and doc["fc"] == 125
    assert doc["eps"][0] == pytest.approx(math.radians(180) / 125)  # q3 limit 180 deg/s


def test_peg_in_hole_switches_on_the_wrist(solved):
    code, d = solved["peg_in_hole"]
    rep = _report(d)
    assert code == 0 and rep["ok"]
    assert rep["start_indices"] == [1, -1, 1] and rep["end_indices"] == [1, 1, 1]
    sw = [e for e in rep["events"] if e["kind"] == "branch_switch"]
    assert len(sw) == 1 and sw[0]["factor"] == "P2"


def test_pick_and_place_corrected_switches_on_the_shoulder(solved):
    code, d = solved["pick_and_place_corrected"]
    rep = _report(d)
    assert code == 0 and rep["ok"] and rep["steps"] == 10505
    assert rep["start_indices"] == [-1, 1, 1] and rep["end_indices"] == [1, 1, 1]
    sw = [e for e in rep["events"] if e["kind"] == "branch_switch"]
    assert [e["factor"] for e in sw] == ["P3"]


def test_pick_and_place_as_printed_reports_the_unreachable_window(solved):
    code, d = solved["pick_and_place"]
    rep = _report(d)
    assert code == 1 and not rep["ok"]
    (u,) = rep["unreachable"]
    assert u["count"] == 49 and "shoulder" in u["reason"]
    q, ev = read_joints(d / "joints.csv")
    assert np.isfinite(q).all()
    assert sum("unreachable" in e for e in ev) == 49


def test_wrist_arc_q5_goes_from_pi_3_to_minus_pi_3_continuously(solved):
    code, d = solved["wrist_arc"]
    assert code == 0
    q, ev = read_joints(d / "joints.csv")
    assert q[0, 6] == pytest.approx(math.pi / 3, abs=1e-12)
    assert q[-1, 6] == pytest.approx(-math.pi / 3, abs=1e-12)
    steps = np.abs(np.diff(q[:, 2:8], axis=0)).max(axis=0)
    assert np.all(steps <= math.pi / 500)
    assert sum("fourbar" in e for e in ev) == 1


@pytest.mark.parametrize("name,jumping", [("wrist_arc-fixed", ["q2", "q3", "q4", "q6"]),
                                          ("peg_in_hole-fixed", None)])
def test_fixed_strategy_jumps_and_exits_1(solved, name, jumping):
    code, d = solved[name]
    rep = _report(d)
    assert code == 1 and not rep["ok"]
    joints = sorted({e["joint"] for e in rep["events"] if e["kind"] == "jump"})
    assert joints
    if jumping:
        assert joints == jumping


@pytest.mark.parametrize("name", ["wrist_arc", "peg_in_hole", "pick_and_place_corrected"])
def test_fk_of_every_row_reproduces_the_requested_pose(solved, name):
    _, d = solved[name]
    q, ev = read_joints(d / "joints.csv")
    pp = read_yaml_path(SAMPLES / f"{name}.yaml")
    T = fk(UR5E, q[:, 2:8], pp.tool)
    dp = np.linalg.norm(T[:, :3, 3] - pp.T[:, :3, 3], axis=1)
    dr = rotation_angle(T[:, :3, :3], pp.T[:, :3, :3])
    fb = np.array(["fourbar" in e for e in ev])
    assert dp[~fb].max() <= 1e-9 and dr[~fb].max() <= 1e-9
    rep = _report(d)
    if fb.any():  # the 4-bar residual is reported too
        assert rep["fourbar_fk_error"]["position"] == pytest.approx(dp[fb].max(), abs=1e-15)
    bound = np.array(rep["step_bound"])
    assert np.all(np.abs(np.diff(q[:, 2:8], axis=0)) <= bound)


def test_reports_are_valid_against_the_schema(solved):
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((ROOT / "schemas" / "report.schema.json").read_text())
    for _, d in solved.values():
        jsonschema.validate(_report(d), schema)


def test_same_input_same_bytes(tmp_path, capsys):
    for k in (1, 2):
        run(["solve", SAMPLES / "peg_in_hole.yaml", "--out", tmp_path / str(k), "-q"], capsys)
    assert (tmp_path / "1/joints.csv").read_bytes() == (tmp_path / "2/joints.csv").read_bytes()
    a, b = (_report(tmp_path / str(k)) for k in (1, 2))
    a.pop("timing"), b.pop("timing")
    assert a == b


def test_csv_twin_solves_like_the_yaml(tmp_path, capsys):
    code, _, _ = run(["solve", SAMPLES / "peg_in_hole.csv", "--tool", "0,0,0.051",
                      "--start-indices=1,-1,1", "--out", tmp_path / "c", "-q"], capsys)
    assert code == 0
    qc, _ = read_joints(tmp_path / "c/joints.csv")
    run(["solve", SAMPLES / "peg_in_hole.yaml", "--out", tmp_path / "y", "-q"], capsys)
    qy, _ = read_joints(tmp_path / "y/joints.csv")
    assert np.abs(qc[:, 2:] - qy[:, 2:]).max() <= 1e-9


def test_solve_urscript_and_exporter_refusals(tmp_path, capsys):
    code, _, _ = run(["solve", SAMPLES / "peg_in_hole.yaml", "--urscript", "--out",
                      tmp_path / "ok", "-q"], capsys)
    assert code == 0 and (tmp_path / "ok/program.script").is_file()
    code, out, err = run(["export-urscript", tmp_path / "ok/joints.csv", "--layout", "rtde",
                          "-o", tmp_path / "ok/rtde.script"], capsys)
    assert code == 0 and (tmp_path / "ok/rtde.script").is_file()
    # fixed jumps: the exporter refuses, writes nothing
    run(["solve", SAMPLES / "peg_in_hole.yaml", "--strategy", "fixed", "--out",
         tmp_path / "fx", "-q"], capsys)
    code, out, err = run(["export-urscript", tmp_path / "fx/joints.csv"], capsys)
    assert code == 1 and "error" in err and not (tmp_path / "fx/program.script").exists()
    assert "Traceback" not in err


def test_exporter_refuses_the_printed_pick_and_place(solved, capsys):
    _, d = solved["pick_and_place"]
    code, _, err = run(["export-urscript", d / "joints.csv", "-o", d / "p.script"], capsys)
    assert code == 1 and "unreachable" in err and not (d / "p.script").exists()


@pytest.mark.parametrize("args", [
    ["epsilon", "--fc", "0"],
    ["epsilon", "--fc", "-5"],
    ["epsilon", "--robot", "ur9"],
    ["ik", "--pose", "1,2,3"],
    ["ik", "--pose", "a,b,c,d,e,f"],
    ["fk", "--q", "0,0,0"],
    ["solve", "samples/peg_in_hole.yaml", "--start-indices=1,2,1"],
    ["solve", "samples/peg_in_hole.yaml", "--strategy", "best"],
    ["solve", "does/not/exist.csv"],
])
def test_bad_options_give_one_line_and_exit_2(args, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    code, out, err = run(args + (["--out", str(tmp_path / "o")] if args[0] == "solve" else []),
                         capsys)
    assert code == 2
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert 1 <= len(lines) <= 2 and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_no_traceback_in_a_real_process(tmp_path):
    p = subprocess.run([sys.executable, "-m", "urik_cli", "epsilon", "--fc", "-5"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr and "--fc" in p.stderr


def test_ik_and_fk_json_round_trip(capsys):
    q = [0.3, -1.2, 1.4, -1.0, 1.0, 0.5]
    code, out, _ = run(["fk", "--q", ",".join(map(str, q)), "--json"], capsys)
    pose = json.loads(out)["pose"]
    code, out, _ = run(["ik", "--pose", ",".join(map(repr, pose)), "--json"], capsys)
    sols = json.loads(out)["solutions"]
    assert code == 0 and len(sols) == 8
    qs = np.array([s["q"] for s in sols if s["reachable"]])
    d = np.abs((qs - np.array(q) + np.pi) % (2 * np.pi) - np.pi).max(axis=1)
    assert d.min() < 1e-9


def test_ik_of_an_unreachable_pose_exits_1(capsys):
    """No branch reaches the pose: the table (or the JSON document) still says why per
    branch, one line on stderr says none does, exit 1 (scripts test it, as solve's 1); a
    pose given in mm without --units mm also names the likely fix."""
    code, out, err = run(["ik", "--pose", "2.5,0,0.4,3.1416,0,0", "--json"], capsys)
    sols = json.loads(out)["solutions"]
    assert code == 1 and len(sols) == 8 and not any(s["reachable"] for s in sols)
    assert err.strip().splitlines()[-1] == "no branch reaches the pose (exit 1)"
    code, out, err = run(["ik", "--pose", "300,-200,400,3.1416,0,0"], capsys)
    assert code == 1 and "--units mm" in err and "unreach" in out
    code, _, err = run(["ik", "--pose", "300,-200,400,3.1416,0,0", "--units", "mm"], capsys)
    assert code == 0 and "no branch" not in err


def test_robots_lists_every_model(capsys):
    code, out, _ = run(["robots", "--json"], capsys)
    names = {r["name"] for r in json.loads(out)}
    assert code == 0 and {"ur3", "ur5e", "ur7e", "ur15", "ur18", "ur20", "ur30"} <= names


def test_batch_keeps_going_and_exits_with_the_worst(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n1,2,3\n")
    code, out, err = run(["solve", SAMPLES / "wrist_arc.yaml", bad, SAMPLES / "pick_and_place.yaml",
                          "--out", tmp_path / "b", "-q"], capsys)
    assert code == 2
    assert (tmp_path / "b/wrist_arc/joints.csv").is_file()
    assert (tmp_path / "b/pick_and_place/joints.csv").is_file()
    assert not (tmp_path / "b/bad").exists()
    assert "Batch summary" not in out  # -q: the verdict lines only
    assert sum(ln.startswith(("OK ", "VIOLATIONS ")) for ln in out.splitlines()) == 2
    code, out, _ = run(["solve", SAMPLES / "wrist_arc.yaml", bad, "--out", tmp_path / "c"],
                       capsys)
    assert code == 2 and "Batch summary" in out
    assert load_path(SAMPLES / "wrist_arc.csv").T.shape[0] == 1001


def test_compare_wrist_arc_reproduces_the_papers_qualitative_result(tmp_path, capsys):
    code, out, _ = run(["compare", SAMPLES / "wrist_arc.yaml", "--out", tmp_path, "--json"],
                       capsys)
    assert code == 0
    doc = json.loads(out)
    assert doc == json.loads((tmp_path / "compare.json").read_text())
    by = {s["strategy"]: s for s in doc["strategies"]}
    assert by["fixed"]["jump_joints"] == ["q2", "q3", "q4", "q6"] and not by["fixed"]["ok"]
    assert by["switch"]["ok"] and by["switch"]["jumps"] == 0 and by["switch"]["fourbar_steps"] == 1
    # nearest has no 4-bar step: it jumps where a sample lands exactly on q5 = 0, only there
    assert by["nearest"]["fourbar_steps"] == 0 and by["nearest"]["jumps"] > 0
    rep_n = solve_report(tmp_path, "nearest")
    steps = {e["step"] for e in rep_n["events"] if e["kind"] == "jump"}
    assert steps <= {500, 501}


def solve_report(tmp_path, strategy):
    with pytest.raises(SystemExit):
        main(["solve", str(SAMPLES / "wrist_arc.yaml"), "--strategy", strategy, "--out",
              str(tmp_path / strategy), "-q"])
    return _report(tmp_path / strategy)


def test_compare_plot_and_plot_command(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    code, out, _ = run(["compare", SAMPLES / "wrist_arc.yaml", "--out", tmp_path, "--plot"],
                       capsys)
    assert code == 0 and (tmp_path / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    run(["solve", SAMPLES / "wrist_arc.yaml", "--out", tmp_path / "s", "-q"], capsys)
    code, out, _ = run(["plot", tmp_path / "s"], capsys)
    assert code == 0
    for name in ("joints", "factors", "speeds", "tcp_path"):
        assert (tmp_path / "s" / f"{name}.png").is_file()


def test_allocator_setting_applies_exactly_on_glibc_linux():
    import platform

    from urik_cli.allocator import retain_freed_memory

    glibc = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
    assert retain_freed_memory() is glibc


@pytest.mark.parametrize("cmd", [[], ["solve"], ["export-urscript"], ["export-ros2"], ["ik"],
                                 ["fk"], ["epsilon"], ["robots"], ["stream"], ["compare"],
                                 ["plot"]])
def test_dash_h_is_help_and_units_in_brackets_survive(cmd, capsys, monkeypatch) -> None:
    monkeypatch.setenv("COLUMNS", "80")
    code, out, err = run([*cmd, "-h"], capsys)
    assert code == 0 and out.startswith("Usage: urik") and not err
    assert max(len(line) for line in out.splitlines()) <= 80
    if cmd == ["solve"]:
        assert "[rad/s]" in out and "x,y,z [m]" in out


@pytest.mark.parametrize("cmd", [["robots"], ["robots", "ur20"], ["ik", "--pose",
                                 "0.3,-0.2,0.4,3.1416,0,0"], ["epsilon"],
                                 ["compare", str(SAMPLES / "wrist_arc.yaml")]])
def test_tables_fit_80_columns_piped_and_cut_no_value(cmd, capsys, monkeypatch, tmp_path):
    """Piped (not a terminal) at COLUMNS=80 every line fits and no cell is cut with '…'."""
    monkeypatch.setenv("COLUMNS", "80")
    monkeypatch.chdir(tmp_path)
    code, out, _ = run(cmd, capsys)
    assert code == 0
    assert max(len(line) for line in out.splitlines()) <= 80
    assert "…" not in out
    if cmd == ["robots"]:
        assert "-0.24365" in out and "0.089159" in out and "0.163941" in out  # whole values
    if cmd[0] == "compare":
        assert "continuous" in out and "nearest" in out


def test_solve_summary_fits_80_columns_and_warnings_go_to_stderr(capsys, monkeypatch,
                                                                   tmp_path):
    monkeypatch.setenv("COLUMNS", "80")
    f = tmp_path / "p.csv"
    f.write_text("t,x,y,z,rx,ry,rz,speed\n" + "\n".join(
        f"{k * 0.01},0.4,0.1,0.4,3.1,0,0,1" for k in range(20)) + "\n")
    code, out, err = run(["solve", f, "--out", tmp_path / "o"], capsys)
    assert code == 0
    lines = out.splitlines()
    assert lines[-1].startswith("OK ")  # the verdict: one line, for grep, however long
    assert max(len(line) for line in lines[:-1]) <= 80 and "…" not in out
    assert "warning:" not in out and "warning:" in err  # ignored column, sampling mismatch


def test_solve_json_is_one_document_and_quiet_batch_prints_verdicts_only(tmp_path, capsys):
    a, b = SAMPLES / "wrist_arc.yaml", SAMPLES / "peg_in_hole.csv"
    code, out, err = run(["solve", a, b, "-o", tmp_path / "j", "--json"], capsys)
    assert code == 0
    doc = json.loads(out)  # the whole of stdout
    assert doc["exit_code"] == 0 and [r["source"] for r in doc["runs"]] == [str(a), str(b)]
    assert all(r["ok"] and r["exit_code"] == 0 for r in doc["runs"])
    assert doc["runs"][0]["end_indices"] == [1, -1, 1]
    code, out, _ = run(["solve", a, b, "-o", tmp_path / "q", "-q"], capsys)
    assert code == 0 and [ln[:3] for ln in out.splitlines()] == ["OK ", "OK "]


def test_plot_without_matplotlib_is_refused_before_anything_is_written(tmp_path, capsys,
                                                                      monkeypatch):
    import builtins

    real = builtins.__import__

    def no_mpl(name, *args, **kw):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError("no matplotlib here")
        return real(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", no_mpl)
    code, out, err = run(["solve", SAMPLES / "wrist_arc.yaml", "-o", tmp_path / "o", "--plot"],
                         capsys)
    assert code == 2 and "urik[plot]" in err and not (tmp_path / "o").exists()


def test_compare_reads_its_input_once(tmp_path: Path, monkeypatch) -> None:
    """`urik compare` solves one path three times: it reads (and validates) the file once."""
    from urik_cli import pipeline
    from urik_cli.compare import compare_path
    from urik_cli.pipeline import SolveRequest

    reads: list[Path] = []
    real = pipeline.load_path

    def counting(path, **kw):
        reads.append(Path(path))
        return real(path, **kw)

    monkeypatch.setattr(pipeline, "load_path", counting)
    result = compare_path(SAMPLES / "wrist_arc.csv", SolveRequest(), tmp_path / "c")
    assert reads == [SAMPLES / "wrist_arc.csv"]
    assert [r["strategy"] for r in result["strategies"]] == ["switch", "fixed", "nearest"]
