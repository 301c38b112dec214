"""The program is bound to its data: report.json records joints.csv's row count and SHA-256 and
the robot model (DH, limits, SHA-256) it was solved for; `urik export-urscript` recomputes both
and refuses any mismatch, naming what differs and writing nothing. Each test is an attack: a
hand-edited joints.csv, an edited report, a robot file that passes itself off as a built-in."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from bad_input_cases import run_cli
from test_jointfile import smooth_q, write_trajectory

from urik_cli.robots import get_robot

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:
    """A real `urik solve` output folder (the wrist arc), copied per test."""
    d = tmp_path_factory.mktemp("solved")
    r = run_cli(["solve", str(SAMPLES / "wrist_arc.yaml"), "-o", "out", "-q"], d)
    assert r.code == 0, r.stdout + r.stderr
    return d / "out"


@pytest.fixture
def run(solved, tmp_path):
    shutil.copytree(solved, tmp_path / "out")

    def export(*args: str):
        r = run_cli(["export-urscript", "out/joints.csv", "-o", "out/p.script", *args], tmp_path)
        assert r.crash is None, r.crash
        return r

    return export


def _refused(r, *words: str) -> None:
    assert r.code in (1, 2), r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), r.stderr
    for w in words:
        assert w in lines[0], lines[0]
    out = r.cwd / "out"
    assert not (out / "p.script").exists() and not (out / "program_stream.py").exists()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def _edit_report(tmp: Path, **change) -> None:
    p = tmp / "out" / "report.json"
    doc = json.loads(p.read_text())
    for k, v in change.items():
        if callable(v):
            v(doc)
        else:
            doc[k] = v
    p.write_text(json.dumps(doc, indent=2))


def test_the_untouched_folder_exports(run, tmp_path):
    r = run()
    assert r.code == 0, r.stderr
    assert (tmp_path / "out" / "p.script").exists()


def test_report_records_the_binding(solved):
    import hashlib

    rep = json.loads((solved / "report.json").read_text())
    data = (solved / "joints.csv").read_bytes()
    assert rep["joints_csv"] == {"rows": 1001, "sha256": hashlib.sha256(data).hexdigest()}
    m = rep["robot_model"]
    assert m["name"] == "ur5e" and m["sha256"] == get_robot("ur5e").model()["sha256"]
    assert m["qddot_max"] == [math.pi] * 6 and m["qdot_max"] == [math.pi] * 6


def test_joints_cut_short_with_a_spike_refused(run, tmp_path):
    p = tmp_path / "out" / "joints.csv"
    lines = p.read_text().splitlines()[:602]
    cells = lines[300].split(",")
    cells[6] = repr(float(cells[6]) + 0.005)  # q5 + 5 mrad, within one step's bound
    lines[300] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    _refused(run(), "joints_csv.rows", "601 rows", "1001")


def test_one_cell_edited_refused_by_the_hash(run, tmp_path):
    p = tmp_path / "out" / "joints.csv"
    text = p.read_text()
    lines = text.splitlines()
    cells = lines[500].split(",")
    cells[2] = repr(float(cells[2]) + 1e-9)  # a nanoradian: still within every limit
    lines[500] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    _refused(run(), "joints_csv.sha256", "changed after urik solve")


def test_joints_of_another_run_refused(run, tmp_path):
    src = tmp_path / "other"
    write_trajectory(src, smooth_q(1001))  # same row count, other data, its own report
    shutil.copy(src / "joints.csv", tmp_path / "out" / "joints.csv")
    _refused(run(), "joints_csv.sha256")


@pytest.mark.parametrize("key", ["joints_csv", "robot_model"])
def test_report_without_the_binding_refused(run, tmp_path, key):
    _edit_report(tmp_path, **{key: lambda d: d.pop(key)})
    _refused(run(), key)


def test_step_margin_edited_refused(run, tmp_path):
    _edit_report(tmp_path, step_margin=0.99)
    _refused(run(), "step_margin", "0.99", "edited")


@pytest.mark.parametrize(("key", "value"), [("qdot_max", [100.0] * 6), ("qddot_max", [50.0] * 6),
                                            ("q_max", [7.0] * 6)])
def test_robot_model_limits_edited_refused(run, tmp_path, key, value):
    """Limits raised in the report (sha left alone, or recomputed by the editor: then the
    model is not the built-in ur5e's any more)."""
    _edit_report(tmp_path, robot_model=lambda d: d["robot_model"].__setitem__(key, value))
    _refused(run(), "robot_model")

    from urik_cli.errors import InputError
    from urik_cli.jointfile import robot_from_report

    def resign(d):
        d["robot_model"]["sha256"] = robot_from_report(d, "x", strict=False).model()["sha256"]
    try:
        _edit_report(tmp_path, robot_model=resign)
    except InputError:  # not even an arm (qdot_max 100 rad/s): refused above already
        return
    _refused(run(), "robot_model")


def test_report_robot_renamed_refused(run, tmp_path):
    _edit_report(tmp_path, robot="ur10e")
    _refused(run(), "robot")


def test_other_robot_given_refused(run):
    _refused(run("--robot", "ur10e"), "ur10e", "robot_model")


def test_same_arm_under_its_2025_name_accepted(run):
    assert run("--robot", "ur7e").code == 0


def test_other_fc_given_refused(run):
    _refused(run("--fc", "125"), "fc")


def test_no_report_refused_unless_robot_and_fc(run, tmp_path):
    (tmp_path / "out" / "report.json").unlink()
    _refused(run(), "no report.json", "--robot", "--fc")
    _refused(run("--robot", "ur5e"), "--fc")
    _refused(run("--fc", "500"), "--robot")
    assert run("--robot", "ur5e", "--fc", "500").code == 0


def test_ur10e_path_without_report_not_exported_as_a_ur5e(tmp_path):
    """A UR10e trajectory at 1.5x the UR10e shoulder limit: refused when its robot is named,
    whatever robot is named (never 'assumed')."""
    robot = get_robot("ur10e")
    n = 400
    q = np.tile(np.asarray(smooth_q(1)[0]), (n, 1))
    s = np.arange(n) / (n - 1)
    q[:, 1] += 1.5 * robot.speeds[1] * (n - 1) / 500 / 1.5 * (3 * s**2 - 2 * s**3)  # peak 1.5x
    write_trajectory(tmp_path / "out", q, robot="ur10e", report=False)
    for args in ([], ["--fc", "500"]):
        r = run_cli(["export-urscript", "out/joints.csv", "-o", "out/p.script", *args], tmp_path)
        _refused(r, "no report.json")
    r = run_cli(["export-urscript", "out/joints.csv", "-o", "out/p.script", "--robot", "ur10e",
                 "--fc", "500"], tmp_path)
    _refused(r, "q2")


# -- robot files that pass themselves off as built-ins -----------------------------------------

UR5E_DH = "dh: {d1: 0.1625, a2: -0.425, a3: -0.3922, d4: 0.1333, d5: 0.0997, d6: 0.0996}\n"


def _robot_file(tmp: Path, text: str, name: str = "arm.yaml") -> Path:
    p = tmp / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text", [
    "name: ur5e\n" + UR5E_DH + "limits: {qdot_max: 6.0}\n",
    "name: UR5e\n" + UR5E_DH + "limits: {qddot_max: 10}\n",
    "name: ur5e\n" + UR5E_DH.replace("0.0996", "0.2"),
    "name: ur5e\n" + UR5E_DH + "limits: {qdot_max: 100}\n",
])
def test_robot_file_named_like_a_builtin_with_other_parameters_refused(tmp_path, text):
    _robot_file(tmp_path, text)
    (tmp_path / "p.yaml").write_text((SAMPLES / "wrist_arc.yaml").read_text())
    r = run_cli(["solve", "p.yaml", "--robot-file", "arm.yaml", "-o", "out", "-q"], tmp_path)
    assert r.code == 2 and "arm.yaml" in r.stderr and not (tmp_path / "out").exists(), r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_robot_file_named_by_its_file_name_checked_too(tmp_path):
    _robot_file(tmp_path, UR5E_DH + "limits: {qdot_max: 6.0}\n", name="ur5e.yaml")
    r = run_cli(["robots", "--robot-file", "ur5e.yaml"], tmp_path)
    assert r.code == 2 and "file name" in r.stderr and "my_ur5e" in r.stderr, r.stderr


def test_robot_file_with_the_builtin_parameters_accepted(tmp_path):
    _robot_file(tmp_path, "name: ur5e\nunits: {angles: deg}\n" + UR5E_DH +
                "limits: {qdot_max: 180, qddot_max: 180,\n"
                "  q_min: [-360, -360, -180, -360, -360, -360],\n"
                "  q_max: [360, 360, 180, 360, 360, 360]}\n")
    r = run_cli(["robots", "--robot-file", "arm.yaml", "--json"], tmp_path)
    assert r.code == 0, r.stderr


@pytest.mark.parametrize(("limits", "words"), [
    ("{qdot_max: 180}", "degrees typed as radians"),
    ("{qddot_max: 3000}", "beyond any UR-like arm"),
    ("{qdot_max: .inf}", "finite"),
    ("{q_max: [360, 360, 180, 360, 360, 360]}", "degrees typed as radians"),
])
def test_implausible_robot_file_limits_refused_with_the_cause(tmp_path, limits, words):
    _robot_file(tmp_path, "name: my_arm\n" + UR5E_DH + f"limits: {limits}\n")
    r = run_cli(["robots", "--robot-file", "arm.yaml"], tmp_path)
    assert r.code == 2 and words in r.stderr and "arm.yaml" in r.stderr, r.stderr
    assert r.crash is None and len(r.stderr.strip().splitlines()) == 1


def test_custom_robot_round_trips_through_the_report(tmp_path):
    """A custom arm (its own name) solved and exported without --robot-file: the exporter
    rebuilds it from robot_model, with its own (lower) limits."""
    _robot_file(tmp_path, "name: slow_arm\n" + UR5E_DH + "limits: {qdot_max: 2.0}\n")
    (tmp_path / "p.yaml").write_text((SAMPLES / "wrist_arc.yaml").read_text())
    r = run_cli(["solve", "p.yaml", "--robot-file", "arm.yaml", "-o", "out", "-q"], tmp_path)
    assert r.code == 0, r.stdout + r.stderr
    r = run_cli(["export-urscript", "out/joints.csv"], tmp_path)
    assert r.code == 0 and "robot: slow_arm" in (tmp_path / "out" / "program.script").read_text()
    r = run_cli(["export-urscript", "out/joints.csv", "-o", "out/p.script", "--robot", "ur5e"],
                tmp_path)
    _refused(r, "qdot_max")
