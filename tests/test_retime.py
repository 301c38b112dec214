"""--retime and --max-deviation (urik_cli/retime.py, urik_cli/deviation.py).

The oracles are independent of the code under test: the distance from FK of every output row
to the requested path sampled densely (positions linear, orientations slerp between input rows),
and joint speeds / accelerations recomputed from joints.csv (at rest before and after)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from urik_cli.cli import main
from urik_cli.deviation import deviate
from urik_cli.kinematics import fk, tool_matrix
from urik_cli.paths import load_path, pose_rows
from urik_cli.retime import PathSpline, _resample, phase_plane
from urik_cli.robots import get_robot
from urik_cli.rotations import matrix_to_rotvec, rotation_angle, rotvec_to_matrix

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"
UR5E = get_robot("ur5e")
FC = 500.0
PEG_TOOL = (0.0, 0.0, 0.051)


def run(args, capsys):
    with pytest.raises(SystemExit) as e:
        main([str(a) for a in args])
    capsys.readouterr()
    return e.value.code


def read_joints(path: Path):
    """(t, s or None, q (n, 6), ijk (n, 3), events) of a joints.csv."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head = rows[0]
    col = {c: n for n, c in enumerate(head)}
    num = np.array([[float(x) for x in r[:-1]] for r in rows[1:]])
    q = num[:, [col[f"q{h}"] for h in range(1, 7)]]
    s = num[:, col["s"]] if "s" in col else None
    ijk = num[:, [col["i"], col["j"], col["k"]]].astype(int)
    return num[:, col["t"]], s, q, ijk, [r[-1] for r in rows[1:]]


def speeds_accels(q: np.ndarray, fc: float):
    """|dq| f_c per step and |d2q| f_c^2 per row, at rest before the first and after the last
    row (the arm holds still before and after the trajectory)."""
    qq = np.concatenate([q[:1], q, q[-1:]])
    dq = np.diff(qq, axis=0)
    return np.abs(dq) * fc, np.abs(np.diff(dq, axis=0)) * fc * fc


def path_distance(T_req: np.ndarray, s: np.ndarray, X: np.ndarray, per: int = 40):
    """Distance (position [m], orientation [rad]) of poses X (n, 4, 4) from the requested path
    T_req (positions linear, orientations slerp between rows) over the three row intervals
    around each s_n, each measure on its own: positions to the segments exactly, orientations
    to ``per`` samples an interval, refined twice around the nearest."""
    N = T_req.shape[0]
    k = np.clip(np.floor(s).astype(int) - 1, 0, N - 2)[:, None] + np.arange(3)[None]
    k = np.minimum(k, N - 2)  # (n, 3) intervals
    a, b = T_req[k, :3, 3], T_req[k + 1, :3, 3]
    d, w = b - a, X[:, None, :3, 3] - a
    dd = np.sum(d * d, axis=-1)
    tau = np.clip(np.sum(w * d, axis=-1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    pos = np.linalg.norm(w - tau[..., None] * d, axis=-1).min(axis=1)
    rot = np.empty(s.size)
    for c0 in range(0, s.size, 400):
        c1 = min(c0 + 400, s.size)
        kk = k[c0:c1]
        Ra, Rb = T_req[kk, :3, :3], T_req[kk + 1, :3, :3]
        rel = matrix_to_rotvec(np.swapaxes(Ra, -1, -2) @ Rb)  # (m, 3, 3)
        Xr = X[c0:c1, None, None, :3, :3]
        lo = np.zeros(kk.shape)
        hi = np.ones(kk.shape)
        best = np.full(c1 - c0, np.inf)
        for _ in range(3):
            u = lo[..., None] + (hi - lo)[..., None] * np.linspace(0, 1, per + 1)  # (m, 3, p)
            R = Ra[:, :, None] @ rotvec_to_matrix(u[..., None] * rel[:, :, None, :])
            dr = rotation_angle(R, Xr)  # (m, 3, p)
            best = np.minimum(best, dr.min(axis=(1, 2)))
            j = np.argmin(dr, axis=2)
            c = np.take_along_axis(u, j[..., None], axis=2)[..., 0]
            h = (hi - lo) / per
            lo, hi = np.maximum(c - h, 0.0), np.minimum(c + h, 1.0)
        rot[c0:c1] = best
    return pos, rot


def check_limits(q: np.ndarray, robot, margin: float = 1e-6):
    sp, ac = speeds_accels(q, FC)
    assert (sp <= robot.speeds * (1 + margin)).all(), sp.max(axis=0)
    assert (ac <= robot.accels * (1 + margin)).all(), ac.max(axis=0)


def _peg_csv(tmp_path: Path, scale: float) -> tuple[Path, np.ndarray]:
    pp = load_path(SAMPLES / "peg_in_hole.yaml")
    rows = pose_rows(pp.T)
    f = tmp_path / f"peg_{scale:g}.csv"
    with open(f, "w") as fh:
        fh.write("t,x,y,z,rx,ry,rz\n")
        for tt, r in zip(pp.t * scale, rows):
            fh.write(",".join(repr(float(v)) for v in (tt, *r)) + "\n")
    return f, load_path(f).T


# --------------------------------------------------------------------------- library


def test_spline_reproduces_the_input_rows_bit_for_bit():
    T = load_path(SAMPLES / "pick_and_place_corrected.yaml").T
    sp = PathSpline(T)
    assert np.array_equal(sp(np.arange(T.shape[0], dtype=float)), T)


def test_spline_stays_on_a_straight_constant_orientation_line():
    T = load_path(SAMPLES / "peg_in_hole.yaml").T
    sp = PathSpline(T)
    s = np.random.default_rng(1).uniform(0, T.shape[0] - 1, 2000)
    X = sp(s)
    p0, p1 = T[0, :3, 3], T[-1, :3, 3]
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    w = X[:, :3, 3] - p0
    off = np.linalg.norm(w - (w @ d)[:, None] * d, axis=1)
    assert off.max() < 1e-12
    along = w @ d
    assert along.min() >= -1e-12 and along.max() <= np.linalg.norm(p1 - p0) + 1e-12
    assert rotation_angle(X[:, :3, :3], T[0, :3, :3]).max() < 1e-12


@pytest.mark.parametrize("name", ["pick_and_place_corrected.yaml", "wrist_arc.yaml"])
def test_spline_between_samples_within_the_stated_bound(name):
    T = load_path(SAMPLES / name).T
    sp = PathSpline(T)
    bound_p, bound_r = sp.deviation()
    assert bound_p <= 1e-6 and bound_r <= 5e-6
    rng = np.random.default_rng(2)
    s = np.sort(rng.uniform(0, T.shape[0] - 1, 300))
    pos, rot = path_distance(T, s, sp(s))
    assert pos.max() <= 1e-6 and rot.max() <= 5e-6


def test_phase_plane_matches_the_bang_bang_time_of_one_joint():
    """q = s over L rows (q' = 1, q'' = 0): rest to rest within v and a takes L/v + v/a."""
    L, v, a = 50.0, 2.0, 3.0
    s = np.linspace(0.0, L, 20001)
    d1 = np.zeros((s.size, 6))
    d1[:, 0] = 1.0
    x, _ = phase_plane(s, d1, np.zeros_like(d1), np.full(6, v), np.full(6, a))
    _, dur = _resample(s, x, FC)
    assert dur == pytest.approx(L / v + v / a, abs=2.0 / FC)
    assert np.sqrt(x).max() <= v * (1 + 1e-12)


def test_deviate_pushes_o5_onto_the_shoulder_cylinder():
    T = load_path(SAMPLES / "pick_and_place.yaml").T
    dev = deviate(UR5E, T, None, 0.5e-3)
    moved = dev.distance > 0
    assert moved.sum() == 49 and 0 < dev.distance.max() <= 0.3e-3 + 1e-9
    p5 = dev.T[moved, :3, 3] - UR5E.d6 * dev.T[moved, :3, 2]
    assert np.abs(np.hypot(p5[:, 0], p5[:, 1]) - UR5E.d4).max() < 1e-12
    assert rotation_angle(dev.T[moved, :3, :3], T[moved, :3, :3]).max() == 0.0
    assert np.array_equal(dev.T[~moved], T[~moved])
    # beyond D: kept as requested
    tight = deviate(UR5E, T, None, 0.1e-3)
    assert tight.beyond > 0 and np.array_equal(tight.T[tight.distance == 0],
                                               T[tight.distance == 0])


def test_deviate_pulls_an_out_of_reach_pose_in():
    T = load_path(SAMPLES / "peg_in_hole.yaml").T[:1].copy()
    far = T.copy()
    p = far[0, :3, 3].copy()
    far[0, :3, 3] = p * (1.0 + 1.0 / np.linalg.norm(p))  # 1 m further out: out of reach
    assert deviate(UR5E, far, tool_matrix(PEG_TOOL), 1e-3).beyond == 1
    # just past the reach: find it by stepping out, then pull in within D
    u = p / np.linalg.norm(p)
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        Tm = T.copy()
        Tm[0, :3, 3] = p + mid * u
        if deviate(UR5E, Tm, tool_matrix(PEG_TOOL), 0.0).beyond:
            hi = mid
        else:
            lo = mid
    Tm = T.copy()
    Tm[0, :3, 3] = p + (hi + 2e-4) * u
    dev = deviate(UR5E, Tm, tool_matrix(PEG_TOOL), 1e-3)
    assert dev.beyond == 0 and 0 < dev.distance[0] <= 1e-3
    assert rotation_angle(dev.T[0, :3, :3], Tm[0, :3, :3]) == 0.0


# --------------------------------------------------------------------------- CLI


@pytest.mark.parametrize("name", ["pick_and_place.yaml", "pick_and_place.csv"])
def test_printed_pick_and_place_deviated_and_retimed(name, tmp_path, capsys):
    out = tmp_path / "out"
    code = run(["solve", SAMPLES / name, "--retime", "--max-deviation", "0.5e-3", "--out", out],
               capsys)
    assert code == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["ok"] and rep["end_indices"] == [1, 1, 1]
    assert rep["retime"]["requested_duration"] == pytest.approx(21.008)
    assert rep["retime"]["duration"] > 21.008 and rep["duration"] == rep["retime"]["duration"]
    assert 0 < rep["deviation"]["max_distance"] <= 0.3e-3 + 1e-9
    t, s, q, ijk, events = read_joints(out / "joints.csv")
    assert np.allclose(np.diff(t), 1 / FC, atol=1e-12) and s[0] == 0 and s[-1] == 10504
    assert np.all(np.diff(s) >= 0)
    check_limits(q, UR5E)
    assert (ijk[-1] == 1).all()
    T_req = load_path(SAMPLES / name).T
    X = fk(UR5E, q)
    assert np.linalg.norm(X[-1, :3, 3] - T_req[-1, :3, 3]) < 1e-9
    pos, rot = path_distance(T_req, s, X)
    dev = np.array(["deviated" in e for e in events])
    assert dev.any() and pos[dev].max() <= 0.3e-3 + 1e-9
    assert pos[~dev].max() <= 1e-6 and rot.max() <= 5e-6
    # exactly at the input rows
    at = s == np.round(s)
    assert np.abs(pos[at & ~dev]).max() <= 1e-9
    # slower than requested (one input row per period) only inside a reported slowed range, or
    # next to a rest of the requested path (its segment ends and both ends of the path)
    rests = np.concatenate([[0.0, 10504.0], PathSpline(T_req).cuts.astype(float)])
    spans = [(r["s_start"] - 1, r["s_end"] + 1) for r in rep["retime"]["slowed"]]
    spans += [(c - 2, c + 2) for c in rests]
    slow = np.flatnonzero(np.diff(s) < 0.99)
    explained = [any(lo <= s[n] <= hi for lo, hi in spans) for n in slow.tolist()]
    assert all(explained), s[slow[~np.array(explained)]][:5]
    assert rep["retime"]["slowed"] and all(r["bound_by"] in ("speed", "acceleration")
                                           for r in rep["retime"]["slowed"])


@pytest.mark.parametrize("dy", [1e-4, 2e-4])
def test_pick_and_place_grazing_the_cylinder_at_other_depths(dy, tmp_path, capsys):
    """The printed path moved sideways: it enters the d4 cylinder at another depth and angle
    (the chords next to the range dip inside it for some)."""
    pp = load_path(SAMPLES / "pick_and_place.yaml")
    T = pp.T.copy()
    T[:, 1, 3] += dy
    f = tmp_path / "moved.csv"
    with open(f, "w") as fh:
        fh.write("t,x,y,z,rx,ry,rz\n")
        for tt, r in zip(pp.t, pose_rows(T)):
            fh.write(",".join(repr(float(v)) for v in (tt, *r)) + "\n")
    out = tmp_path / "out"
    assert run(["solve", f, "--start-indices=-1,1,1", "--retime", "--max-deviation", "0.5e-3",
                "--out", out], capsys) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["ok"] and rep["end_indices"] == [1, 1, 1]
    _, _, q, _, _ = read_joints(out / "joints.csv")
    check_limits(q, UR5E)


def test_compressed_peg_in_hole_comes_back_within_the_limits_on_the_path(tmp_path, capsys):
    f, T_req = _peg_csv(tmp_path, 0.2)  # 5 s -> 1 s
    out = tmp_path / "out"
    run(["solve", f, "--tool", "0,0,0.051", "--start-indices=1,-1,1", "--out", out], capsys)
    plain = json.loads((out / "report.json").read_text())  # judged at f_c, not at t: a warning
    assert any("samples are 0.0004 s apart" in w for w in plain["warnings"])
    code = run(["solve", f, "--tool", "0,0,0.051", "--start-indices=1,-1,1", "--retime",
                "--out", out], capsys)
    assert code == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["retime"]["requested_duration"] == pytest.approx(1.0)
    assert rep["retime"]["duration"] > 1.0 and rep["retime"]["slowed"]
    t, s, q, _, _ = read_joints(out / "joints.csv")
    check_limits(q, UR5E)
    X = fk(UR5E, q, tool_matrix(PEG_TOOL))
    pos, rot = path_distance(T_req, s, X, per=20)
    assert pos.max() <= 1e-9 and rot.max() <= 1e-9


def test_requested_timing_is_never_faster_and_optimal_is_faster(tmp_path, capsys):
    f = SAMPLES / "pick_and_place_corrected.yaml"
    durations = {}
    for mode in ("requested", "optimal"):
        out = tmp_path / mode
        assert run(["solve", f, "--retime", mode, "--out", out], capsys) == 0
        rep = json.loads((out / "report.json").read_text())
        durations[mode] = rep["retime"]["duration"]
        _, s, q, ijk, _ = read_joints(out / "joints.csv")
        check_limits(q, UR5E)
        assert (ijk[-1] == 1).all()
        if mode == "requested":  # the requested pace is one row per period
            assert np.diff(s).max() <= 1.0 + 1e-9
    assert durations["requested"] >= 21.008
    assert durations["optimal"] < 0.8 * durations["requested"]


def test_without_the_flags_nothing_changes(tmp_path, capsys):
    out = tmp_path / "plain"
    run(["solve", SAMPLES / "wrist_arc.yaml", "--out", out], capsys)
    head = (out / "joints.csv").read_text().split("\n", 1)[0]
    assert head == "step,t,q1,q2,q3,q4,q5,q6,i,j,k,P1,P2,P3,event"
    rep = json.loads((out / "report.json").read_text())
    assert "retime" not in rep and "deviation" not in rep and "deviated" not in rep["counts"]


def test_retimed_joints_are_accepted_by_export_urscript(tmp_path, capsys):
    out = tmp_path / "arc"
    assert run(["solve", SAMPLES / "wrist_arc.yaml", "--retime", "optimal", "--out", out],
               capsys) == 0
    assert run(["export-urscript", out / "joints.csv", "-o", out / "p.script"], capsys) == 0
    assert (out / "p.script").read_text().startswith("def ")


def test_bad_retime_mode_is_an_option_error(tmp_path, capsys):
    code = run(["solve", SAMPLES / "wrist_arc.yaml", "--retime", "fastest", "--out",
                tmp_path / "x"], capsys)
    assert code == 2 and not (tmp_path / "x" / "joints.csv").exists()


def test_negative_max_deviation_is_refused(tmp_path, capsys):
    code = run(["solve", SAMPLES / "wrist_arc.yaml", "--max-deviation", "-1", "--out",
                tmp_path / "x"], capsys)
    assert code == 2


