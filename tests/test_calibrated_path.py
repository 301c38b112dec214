"""Algorithm 1 on calibrated arms: `urik solve --calibration` end to end, and the CLI's fk/ik."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from calibration_cases import UR3, UR3_CONF, UR10, conf_text
from typer.testing import CliRunner

from urik_cli import calibrated as C
from urik_cli.calibration import DELTA_KEYS, Calibration
from urik_cli.cli import app, main
from urik_cli.jointfile import read_joint_file
from urik_cli.kinematics import fk
from urik_cli.pipeline import SolveRequest, solve_path
from urik_cli.robots import get_robot
from urik_cli.rotations import matrix_to_rotvec

FC = 500.0


def _write_csv(path, t, T) -> None:
    rv = matrix_to_rotvec(T[:, :3, :3])
    rows = [",".join(repr(float(v)) for v in (a, *p, *r)) for a, p, r in zip(t, T[:, :3, 3], rv)]
    path.write_text("t,x,y,z,rx,ry,rz\n" + "\n".join(rows) + "\n")


def _crossing_path(cal: Calibration, kind: str, seconds: float = 2.0):
    """TCP poses of the calibrated arm along a smooth rest-to-rest joint path (cubic law,
    within the default acceleration limits) through its wrist (q5 through 0) or shoulder (the
    wrist centre through the base axis) singular set, at f_c = 500 Hz."""
    n = int(seconds * FC) + 1
    t = np.arange(n) / FC
    tau = t / seconds
    s = tau * tau * (3.0 - 2.0 * tau)
    q = np.empty((n, 6))
    q[:, 0] = 0.4 + 0.3 * s
    q[:, 1] = -1.3 + 0.2 * s
    q[:, 2] = 1.4 - 0.3 * s
    q[:, 3] = -1.2 + 0.4 * s
    q[:, 4] = 1.0 - 0.5 * s
    q[:, 5] = 0.2 + 0.6 * s
    if kind == "wrist":
        q[:, 4] = 0.25 - 0.5 * s
    else:  # shoulder: P3 through 0 by q2 (a2 c2 + a3 c23 + d5 s234 = 0 half-way)
        r = cal.robot
        q[:, 2] = 1.0
        q[:, 3] = -0.5
        f = lambda x: r.a2 * math.cos(x) + r.a3 * math.cos(x + 1.0) + r.d5 * math.sin(x + 0.5)  # noqa: E731
        lo, hi = -3.0, 0.0
        for _ in range(80):  # bisection for P3 = 0
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if f(lo) * f(mid) > 0 else (lo, mid)
        q[:, 1] = lo - 0.15 + 0.3 * s
    return t, q, C.fk(cal, q)


def _solve(tmp_path, robot: str, cal_text: str, t, T, q0, name="p"):
    csv = tmp_path / f"{name}.csv"
    _write_csv(csv, t, T)
    cf = tmp_path / f"{name}.conf"
    cf.write_text(cal_text)
    req = SolveRequest(robot=robot, calibration=cf, fc=FC, start_q=tuple(q0))
    return solve_path(csv, req)


@pytest.mark.parametrize("robot, d", [("ur3", UR3), ("ur10", UR10[0]), ("ur10", UR10[2])],
                         ids=["ur3", "ur10_1", "ur10_3"])
@pytest.mark.parametrize("kind", ["wrist", "shoulder"])
def test_calibrated_path_through_singular_sets(tmp_path, robot, d, kind):
    """Every output row's calibrated FK reproduces the requested pose to 1e-9 m / 1e-9 rad
    outside the singular windows, every step stays within qdot_max/f_c, and report.json names
    the calibration and the nominal solution's TCP error."""
    cal = Calibration(get_robot(robot), *(tuple(d[k]) for k in DELTA_KEYS))
    t, q_src, T = _crossing_path(cal, kind)
    run = _solve(tmp_path, robot, conf_text(d), t, T, q_src[0])
    q = run.traj.q
    eps = np.asarray(run.tol.eps)
    outside = np.all(np.abs(run.traj.P) >= eps, axis=1)
    dp, dr = C.pose_residual(cal, q, T)
    assert outside.mean() > 0.5
    assert dp[outside].max() <= 1e-9 and dr[outside].max() <= 1e-9
    bound = np.asarray(run.tol.qdot_max) / FC * (1 + 1e-6)
    assert np.all(np.abs(np.diff(q, axis=0)) <= bound)
    assert run.analysis.ok, run.analysis.violations
    rep = run.report["calibration"]
    assert rep["sha256"] == cal.sha256 and rep["source"].endswith(".conf")
    # the nominal solution misses the real TCP by about the calibration's effect (mm)
    nominal = _nominal(tmp_path, robot, t, T, q_src[0])
    dpn, _ = C.pose_residual(cal, nominal.q, T)
    assert abs(rep["nominal_tcp_error"]["position"] - dpn[nominal.reason == 0].max()) < 1e-12
    assert 1e-4 < rep["nominal_tcp_error"]["position"] < 5e-2
    assert run.report["max_fk_error"]["position"] <= 1e-9


def _nominal(tmp_path, robot, t, T, q0):
    csv = tmp_path / "nominal.csv"
    _write_csv(csv, t, T)
    return solve_path(csv, SolveRequest(robot=robot, fc=FC, start_q=tuple(q0))).traj


def test_solve_cli_writes_the_calibration_into_the_report(tmp_path):
    cal = Calibration(get_robot("ur3"), *(tuple(UR3[k]) for k in DELTA_KEYS))
    t, q, T = _crossing_path(cal, "wrist")
    csv = tmp_path / "w.csv"
    _write_csv(csv, t, T)
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["solve", str(csv), "--robot", "ur3", "--fc", "500",
                                   "--start-q", ",".join(repr(float(v)) for v in q[0]),
                                   "--calibration", str(UR3_CONF), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    rep = json.loads((out / "report.json").read_text())
    import jsonschema

    root = UR3_CONF.parents[2]
    jsonschema.validate(rep, json.loads((root / "schemas" / "report.schema.json").read_text()))
    assert rep["calibration"]["sha256"] == cal.sha256
    assert rep["calibration"]["file_sha256"]
    jf = read_joint_file(out / "joints.csv")
    dp, dr = C.pose_residual(cal, np.asarray(jf.q), T)
    assert dp.max() < 1e-9 and dr.max() < 1e-9  # joints.csv digits are enough


def test_fk_and_ik_cli_with_calibration():
    q = [0.1, -1.2, 1.3, -1.5, 1.2, 0.3]
    r = CliRunner()
    res = r.invoke(app, ["fk", "--q", ",".join(map(str, q)), "--robot", "ur3", "--calibration",
                         str(UR3_CONF), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    cal = Calibration(get_robot("ur3"), *(tuple(UR3[k]) for k in DELTA_KEYS))
    np.testing.assert_allclose(np.array(doc["T"]), C.fk(cal, np.array(q)), atol=1e-12)
    assert doc["calibration"]["sha256"] == cal.sha256
    pose = doc["pose"]
    res = r.invoke(app, ["ik", "--pose", ",".join(repr(float(v)) for v in pose), "--robot", "ur3",
                         "--calibration", str(UR3_CONF), "--json"])
    assert res.exit_code == 0, res.output
    sols = json.loads(res.output)["solutions"]
    best = min(sols, key=lambda s: max(abs(a - b) for a, b in zip(s["q"], q)))
    assert max(abs(a - b) for a, b in zip(best["q"], q)) < 1e-9
    assert all(s["fk_residual"]["position"] < 1e-12 for s in sols if s["reachable"])
    # without the calibration the nominal arm is off by millimetres at the same joints
    res = r.invoke(app, ["fk", "--q", ",".join(map(str, q)), "--robot", "ur3", "--json"])
    nominal = np.array(json.loads(res.output)["T"])
    assert 1e-4 < np.linalg.norm(nominal[:3, 3] - fk(cal.robot, np.array(q))[:3, 3]) + 1e-3


def test_bad_calibration_on_the_command_line_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.conf"
    bad.write_text("delta_theta = [0, 0]\n")
    for cmd in (["fk", "--q", "0,0,0,0,0,0"], ["ik", "--pose", "0.3,-0.1,0.3,3.14,0,0"]):
        with pytest.raises(SystemExit) as e:
            main([*cmd, "--robot", "ur3", "--calibration", str(bad)])
        err = capsys.readouterr().err
        assert e.value.code == 2
        assert "bad.conf" in err and "delta_theta" in err and "Traceback" not in err
        assert len(err.strip().splitlines()) <= 2


def _nominal_wrist_path(robot, seconds: float = 2.0):
    """TCP poses of the *nominal* FK along a smooth rest-to-rest joint path with q5 through 0:
    exactly through the nominal wrist set, which a calibrated arm's wrist set is not."""
    n = int(seconds * FC) + 1
    t = np.arange(n) / FC
    tau = t / seconds
    s = tau * tau * (3.0 - 2.0 * tau)
    q = np.stack([0.4 + 0.3 * s, -1.3 + 0.2 * s, 1.4 - 0.3 * s, -1.2 + 0.4 * s, 0.25 - 0.5 * s,
                  0.2 + 0.6 * s], axis=1)
    return t, q, fk(robot, q)


def _check_window(run, cal, T, D, R=None):
    """The contract of a run with a calibrated wrist window: exit 0, every step within
    qdot_max/f_c, rows outside the window at the requested poses to 1e-9, the deviation
    inside reported as measured and within the bounds. Returns the window's record."""
    assert run.exit_code == 0, (run.analysis.violations, run.report["warnings"])
    q = run.traj.q
    bound = np.asarray(run.tol.qdot_max) / FC * (1 + 1e-6)
    assert np.all(np.abs(np.diff(q, axis=0)) <= bound)
    wd = run.report["calibration"]["wrist_deviation"]
    (rng,) = wd["ranges"]
    a, b = rng["start"], rng["end"]
    inside = np.zeros(len(q), dtype=bool)
    inside[a:b + 1] = True
    dp, dr = C.pose_residual(cal, q, T)
    assert dp[~inside].max() <= 1e-9 and dr[~inside].max() <= 1e-9
    assert abs(dp[inside].max() - rng["max_distance"]) < 1e-12 <= rng["max_distance"] <= D
    assert abs(dr[inside].max() - rng["max_orientation"]) < 1e-12
    assert R is None or rng["max_orientation"] <= R
    ev = [e for e in run.report["events"] if e["kind"] == "deviated"]
    assert [(e["step"], e["end"], e["reason"]) for e in ev] == [(a, b, "calibrated wrist")]
    assert run.report["calibration"]["not_refined"]["count"] == 0
    return rng


@pytest.mark.parametrize("robot, d", [("ur3", UR3)] + [("ur10", c) for c in UR10],
                         ids=["ur3", "ur10_1", "ur10_2", "ur10_3"])
def test_wrist_deviation_on_a_path_through_the_nominal_wrist_set(tmp_path, robot, d):
    """On the real arm the exact rows of such a path jump (the wrist set unfolds): without
    --max-deviation the run says so (exit 1, a warning naming the deviation that would do).
    With a bound the window keeps every step within qdot_max/f_c and qddot_max and the rows
    outside it at the requested poses to 1e-9, and reports the deviation inside (the measured
    one) within the bound. The deviation the swing leaves is mostly a turn: a tighter D is
    met by turning more (down to micrometres: 10 um here, under 0.02 rad), and a D with an R
    that no split of the two meets is refused, the warning naming R."""
    cal = Calibration(get_robot(robot), *(tuple(d[k]) for k in DELTA_KEYS))
    t, q_src, T = _nominal_wrist_path(cal.robot)
    csv = tmp_path / "w.csv"
    _write_csv(csv, t, T)
    cf = tmp_path / "c.conf"
    cf.write_text(conf_text(d))

    def run_with(D, R=None):
        return solve_path(csv, SolveRequest(robot=robot, calibration=cf, fc=FC,
                                            start_q=tuple(q_src[0]), max_deviation=D,
                                            max_rotation_deviation=R))

    plain = run_with(None)
    wd = plain.report["calibration"]["wrist_deviation"]
    assert plain.exit_code == 1 and not wd["ranges"] and len(wd["trouble"]) == 1
    assert any("--max-deviation" in w for w in plain.report["warnings"])
    wide = run_with(1.0)
    (rng,) = wide.report["calibration"]["wrist_deviation"]["ranges"]
    need, turn = rng["max_distance"], rng["max_orientation"]
    assert 1e-5 < need < 1e-2
    assert rng["start"] <= wd["trouble"][0]["start"] <= wd["trouble"][0]["end"] <= rng["end"]
    at_one, least = wd["trouble"][0]["needs"]  # what the warning offers: as the windows cost
    import jsonschema

    schema = json.loads((UR3_CONF.parents[2] / "schemas" / "report.schema.json").read_text())
    jsonschema.validate(plain.report, schema)
    jsonschema.validate(wide.report, schema)
    assert (at_one["max_distance"], at_one["max_orientation"]) == (need, turn)
    assert least["max_distance"] < 1e-6 and turn < least["max_orientation"] < 0.02
    same = _check_window(run_with(1.5 * need), cal, T, 1.5 * need)
    assert same["max_distance"] == need and same["max_orientation"] == turn
    tight = _check_window(run_with(0.1 * need), cal, T, 0.1 * need)
    assert tight["max_distance"] > 0.05 * need and tight["max_orientation"] > turn
    micro = _check_window(run_with(1e-5, 0.02), cal, T, 1e-5, 0.02)
    assert micro["max_orientation"] > tight["max_orientation"]
    refused = run_with(0.1 * need, turn)
    assert refused.exit_code == 1
    (r,) = refused.report["calibration"]["wrist_deviation"]["refused"]
    assert r["max_distance"] == tight["max_distance"]
    assert r["max_orientation"] == tight["max_orientation"]
    (w,) = [w for w in refused.report["warnings"] if "over " in w]
    assert "over --max-rotation-deviation" in w and "--max-deviation" not in w


def test_wrist_deviation_cli_writes_a_program_only_within_the_bound(tmp_path):
    cal = Calibration(get_robot("ur3"), *(tuple(UR3[k]) for k in DELTA_KEYS))
    t, q, T = _nominal_wrist_path(cal.robot)
    csv = tmp_path / "w.csv"
    _write_csv(csv, t, T)
    base = ["solve", str(csv), "--robot", "ur3", "--fc", "500", "--calibration", str(UR3_CONF),
            "--start-q", ",".join(repr(float(v)) for v in q[0]), "--urscript", "-q"]
    codes = {}
    for name, extra in (("none", []),
                        ("small", ["--max-deviation", "1e-6", "--max-rotation-deviation", "1e-3"]),
                        ("wide", ["--max-deviation", "0.01"])):
        out = tmp_path / name
        res = CliRunner().invoke(app, [*base, *extra, "-o", str(out)])
        codes[name] = (res.exit_code, (out / "program.script").exists())
    assert codes == {"none": (1, False), "small": (1, False), "wide": (0, True)}
    rep = json.loads((tmp_path / "wide" / "report.json").read_text())
    import jsonschema

    root = UR3_CONF.parents[2]
    jsonschema.validate(rep, json.loads((root / "schemas" / "report.schema.json").read_text()))
    assert rep["calibration"]["wrist_deviation"]["max_distance"] <= 0.01


def test_wrist_deviation_orientation_bound(tmp_path):
    """--max-rotation-deviation bounds the orientation the calibrated wrist windows turn the
    TCP by (the position bound alone lets it turn freely): a window within both bounds is
    applied and the bound recorded; a tighter R is met by moving the TCP more, within D; an R
    that needs more than D is refused (exit 1, the warning names D); without R the turn is
    reported as not bounded."""
    cal = Calibration(get_robot("ur3"), *(tuple(UR3[k]) for k in DELTA_KEYS))
    t, q_src, T = _nominal_wrist_path(cal.robot)
    csv = tmp_path / "w.csv"
    _write_csv(csv, t, T)

    def run_with(R, D=0.05):
        return solve_path(csv, SolveRequest(robot="ur3", calibration=UR3_CONF, fc=FC,
                                            start_q=tuple(q_src[0]), max_deviation=D,
                                            max_rotation_deviation=R))

    free = run_with(None)
    (rng,) = free.report["calibration"]["wrist_deviation"]["ranges"]
    turn, dist = rng["max_orientation"], rng["max_distance"]
    assert free.exit_code == 0 and turn > 1e-5
    assert any("not bounded" in w and "--max-rotation-deviation" in w
               for w in free.report["warnings"])
    held = run_with(1.5 * turn)
    wd = held.report["calibration"]["wrist_deviation"]
    assert held.exit_code == 0 and wd["max_rotation"] == 1.5 * turn
    assert wd["max_orientation"] == pytest.approx(turn, rel=1e-9)
    assert not any("not bounded" in w for w in held.report["warnings"])
    turned = _check_window(run_with(0.5 * turn), cal, T, 0.05, 0.5 * turn)
    assert turned["max_distance"] > dist
    refused = run_with(0.5 * turn, D=dist)
    wd = refused.report["calibration"]["wrist_deviation"]
    assert refused.exit_code == 1 and not wd["ranges"] and len(wd["refused"]) == 1
    (w,) = [w for w in refused.report["warnings"] if "over " in w]
    assert "over --max-deviation" in w and "--max-rotation-deviation" not in w
    out = tmp_path / "cli"
    res = CliRunner().invoke(app, [
        "solve", str(csv), "--robot", "ur3", "--fc", "500", "--calibration", str(UR3_CONF),
        "--start-q", ",".join(repr(float(v)) for v in q_src[0]), "--max-deviation", repr(dist),
        "--max-rotation-deviation", repr(0.5 * turn), "--urscript", "-q", "-o", str(out)])
    assert res.exit_code == 1 and not (out / "program.script").exists()


@pytest.mark.parametrize("extra, message", [
    ({"max_deviation": 0.01, "max_rotation_deviation": -1.0}, "must be an angle >= 0"),
    ({"max_rotation_deviation": 0.01}, "bounds the calibrated wrist windows only"),
])
def test_orientation_bound_refused_where_it_means_nothing(tmp_path, extra, message):
    t, _, T = _nominal_wrist_path(get_robot("ur3"))
    csv = tmp_path / "w.csv"
    _write_csv(csv, t[:50], T[:50])
    from urik_cli.errors import OptionError

    with pytest.raises(OptionError, match=message) as e:
        solve_path(csv, SolveRequest(robot="ur3", fc=FC, calibration=UR3_CONF, **extra)
                   if "max_deviation" in extra else SolveRequest(robot="ur3", fc=FC, **extra))
    assert "max_rotation_deviation" in str(e.value) and "--" not in str(e.value)


@pytest.mark.parametrize("seed", range(4))
def test_wrist_windows_on_scaled_calibrations_stay_finite_and_bounded(tmp_path, seed):
    """Calibrations with other wrist twists (the delta_alpha of joints 4 and 5 of the UR3's
    and of UR10 #3's scaled by 0.3..3; the large d deltas of joints 2-4 cancel only as they
    are) and other wrist motions through the nominal wrist set: joints always finite, every
    step within qdot_max/f_c, every deviated row within the bound
    (measured) and every other row at 1e-9 of its pose (or reported as not refined). D = 5 mm
    is over what each needs: every run passes."""
    rng = np.random.default_rng(seed)
    robot, d = (("ur3", UR3), ("ur10", UR10[2]))[seed % 2]
    k = rng.uniform(0.3, 3.0, 2)
    scaled = dict(d)
    scaled["delta_alpha"] = tuple(float(v * (k[h - 3] if h in (3, 4) else 1.0))
                                  for h, v in enumerate(d["delta_alpha"]))
    cal = Calibration(get_robot(robot), *(tuple(scaled[key]) for key in DELTA_KEYS))
    t, q_src, _ = _nominal_wrist_path(cal.robot)
    tau = t / t[-1]
    law = tau * tau * (3.0 - 2.0 * tau)  # rest to rest
    q_src[:, 3] += rng.uniform(-0.5, 0.5) * law
    q_src[:, 5] += rng.uniform(-0.5, 0.5) * law
    T = fk(cal.robot, q_src)
    csv = tmp_path / "w.csv"
    _write_csv(csv, t, T)
    cf = tmp_path / "c.conf"
    cf.write_text(conf_text(scaled))
    D = 5e-3
    run = solve_path(csv, SolveRequest(robot=robot, calibration=cf, fc=FC,
                                       start_q=tuple(q_src[0]), max_deviation=D))
    q = run.traj.q
    assert np.isfinite(q).all()
    assert run.exit_code == 0, run.analysis.violations
    bound = np.asarray(run.tol.qdot_max) / FC * (1 + 1e-6)
    assert np.all(np.abs(np.diff(q, axis=0)) <= bound)
    dp, _ = C.pose_residual(cal, q, T)
    wd = run.report["calibration"].get("wrist_deviation", {"ranges": []})
    inside = np.zeros(len(q), dtype=bool)
    for r in wd["ranges"]:
        inside[r["start"]:r["end"] + 1] = True
        assert dp[r["start"]:r["end"] + 1].max() <= r["max_distance"] + 1e-12 <= D + 1e-12
    nr = np.asarray(run.report["calibration"]["not_refined"]["rows"], dtype=int)
    outside = ~inside
    outside[nr] = False
    assert dp[outside].max() <= 1e-9


def test_wrist_window_after_a_restart_on_pick_and_place():
    """samples/pick_and_place.yaml (a UR5e path) with the UR3 deltas: its wrist crossing comes
    after a restart of Algorithm 1 (a calibrated crossing earlier on) and jumps on that arm;
    with --max-deviation the restarted rows get their window too and the jumps go (the path's
    own speed excesses elsewhere stay, as on the nominal arm)."""
    yaml = UR3_CONF.parents[1] / "pick_and_place.yaml"
    plain = solve_path(yaml, SolveRequest(calibration=UR3_CONF))
    assert plain.report["counts"]["jump"] > 0
    run = solve_path(yaml, SolveRequest(calibration=UR3_CONF, max_deviation=2e-3))
    rep = run.report["calibration"]
    assert rep["restarts"] >= 1
    (rng,) = rep["wrist_deviation"]["ranges"]
    assert run.report["counts"]["jump"] == 0
    cal = run.calibration
    a, b = rng["start"], rng["end"]
    dp, _ = C.pose_residual(cal, run.traj.q[a:b + 1], plain.T[a:b + 1], plain.tool)
    assert abs(dp.max() - rng["max_distance"]) < 1e-12 and rng["max_distance"] <= 2e-3


def test_interpolated_correction_is_exact_for_quadratics_and_stays_in_its_run():
    """The seeds between key rows (`_interp_correction`): a quadratic correction along a run
    is reproduced (three-point slopes: central, one-sided at the run's ends), a run of two keys
    gets the straight line between them, and a run's rows never take values from a
    neighbouring run's keys."""
    from urik_cli.calibrated_path import _interp_correction

    kr = np.array([0, 3, 8, 16, 20, 26, 31, 40, 48, 50])
    run = np.array([1, 1, 1, 1, 1, 2, 2, 3, 3, 3])
    coef = np.array([[0.3, -2e-4, 5e-6], [-1e-3, 4e-5, -7e-7], [2e-3, 0.0, 1e-6],
                     [0.0, 1e-4, 0.0], [5e-3, -3e-5, 2e-7], [-2e-3, 2e-5, -1e-6]])

    def quad(x):
        x = np.asarray(x, dtype=float)[:, None]
        return coef[:, 0] + coef[:, 1] * x + coef[:, 2] * x * x

    at = np.array([1, 2, 4, 7, 9, 15, 17, 19, 41, 45, 49])
    np.testing.assert_allclose(_interp_correction(at, kr, quad(kr), run), quad(at),
                               rtol=0, atol=1e-15)
    vals = quad(kr)
    vals[run == 2] += 1.0  # run 2 far off: runs 1 and 3 do not see it
    np.testing.assert_allclose(_interp_correction(at, kr, vals, run), quad(at),
                               rtol=0, atol=1e-15)
    got = _interp_correction(np.array([27, 28, 30]), kr, vals, run)
    line = vals[5] + (np.array([1, 2, 4])[:, None] / 5.0) * (vals[6] - vals[5])
    np.testing.assert_allclose(got, line, rtol=0, atol=1e-15)


def test_interpolated_correction_falls_back_to_the_line_next_to_a_key_on_another_root():
    """A key row whose correction jumps (it converged on another root: trouble for the
    continuation) makes the cubic overshoot; the rows whose cubic is over 1e-3 rad off the
    line between their keys take the line (the linear seed), the others keep the cubic."""
    from urik_cli.calibrated_path import _interp_correction

    kr = np.arange(0, 97, 16)
    run = np.ones(kr.size, dtype=int)
    vals = np.tile(1e-3 * np.sin(kr / 40.0)[:, None], (1, 6))
    vals[3] += 0.5  # key row 48 on another root
    at = np.setdiff1d(np.arange(97), kr)
    got = _interp_correction(at, kr, vals, run)
    i = np.searchsorted(kr, at) - 1
    t = ((at - kr[i]) / 16.0)[:, None]
    line = vals[i] + t * (vals[i + 1] - vals[i])
    off = np.abs(got - line).max(axis=1)
    assert np.all(off <= 1e-3)  # never further from the line than the bound
    sees = (at > 16) & (at < 80)  # the intervals whose slopes see key 48
    assert np.any(sees & (off == 0.0))  # mid-interval next to the jump: the line itself
    # the intervals clear of it keep the cubic, the same as without the jump
    assert np.all(off[~sees] > 0.0)
    clean = vals.copy()
    clean[3] -= 0.5
    np.testing.assert_array_equal(got[~sees], _interp_correction(at, kr, clean, run)[~sees])


def test_a_restart_before_a_wrist_window_builds_the_window_again(tmp_path, monkeypatch):
    """A restart of Algorithm 1 solves the rows after it again, so a wrist window an earlier
    pass applied there must be built again on them (it was kept as applied while its rows
    held the exact, jumping solution). A restart forced well before the UR3's window gives
    the same joints, window and verdict as the run without it."""
    from urik_cli import calibrated_path as CP

    cal = Calibration(get_robot("ur3"), *(tuple(UR3[k]) for k in DELTA_KEYS))
    t, q_src, T = _nominal_wrist_path(cal.robot)
    csv = tmp_path / "w.csv"
    _write_csv(csv, t, T)
    req = SolveRequest(robot="ur3", calibration=UR3_CONF, fc=FC, start_q=tuple(q_src[0]),
                       max_deviation=1e-3)
    plain = solve_path(csv, req)
    (rng,) = plain.report["calibration"]["wrist_deviation"]["ranges"]
    assert plain.exit_code == 0 and rng["start"] > 150
    real = CP._repair_once
    forced = []

    def once(*a, **k):
        if not forced:  # the first continuation "ends" at row 99 without meeting the rows
            forced.append(True)
            return 99, False
        return real(*a, **k)

    monkeypatch.setattr(CP, "_repair_once", once)
    again = solve_path(csv, req)
    assert forced and again.report["calibration"]["restarts"] == 1
    assert again.exit_code == 0, again.report["warnings"]
    (got,) = again.report["calibration"]["wrist_deviation"]["ranges"]
    assert (got["start"], got["end"]) == (rng["start"], rng["end"])
    assert got["max_distance"] == pytest.approx(rng["max_distance"], rel=1e-9)
    assert got["max_orientation"] == pytest.approx(rng["max_orientation"], rel=1e-9)
    assert np.max(np.abs(again.traj.q - plain.traj.q)) < 1e-9
