"""Issue 17's contract on a battery of realistic calibrations, through the CLI.

Calibrations (seeded, deterministic): the nominal arm's URDF chain with every joint axis
tilted (1e-4..1.5e-2 rad) and moved (1e-5..2e-3 m), converted to DH by the common normals of
its axes, as UR's calibration does. As on real arms, the nearly parallel axes 2-4 give d
offsets of metres to hundreds of metres that cancel (d2 + d3 + d4 within millimetres of
nominal), alpha deltas of up to 1.5e-2 and joint offsets of 1e-4..1.5 rad. Written in both file
forms: the controller's .conf (with and without its [mounting] header) and ROS's kinematics
YAML (the chain itself, from ``base_link_inertia`` = the controller's Base, URDF rpy).

Paths (rest-to-rest quintic, poses of the calibrated FK with a tool): regular, through the
wrist set, through the shoulder set, near the elbow stretch; and a Cartesian line whose
nominal solve crosses q5 = 0 exactly (needs --max-deviation on the real arm).

Checked with an independent calibrated FK (a plain DH product written here, and the chain
product of the YAML form): FK at every output row reproduces the pose to 1e-9 m / 1e-9 rad
outside the deviated windows, every step within qdot_max/f_c and every acceleration within
qddot_max, the deviation reported and within the bound, no program where the contract cannot
hold, report.json names the calibration (source, SHA-256) and the nominal TCP error.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from urik_cli.cli import main
from urik_cli.jointfile import read_joint_file
from urik_cli.robots import get_robot

#: (model, f_c): three e-Series/later arms and the UR3, and a CB3 at its 125 Hz.
MODELS = (("ur3", 500.0), ("ur5e", 500.0), ("ur10e", 500.0), ("ur20", 500.0), ("ur10", 125.0))
KINDS = ("regular", "wrist", "shoulder", "elbow", "line")
TOOL = (0.012, -0.021, 0.118, 0.1, -0.05, 0.2)
SECONDS = 2.0


# ---------------------------------------------------------------- independent kinematics
def _rot(w) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues)."""
    w = np.asarray(w, dtype=float)
    th = float(np.linalg.norm(w))
    if th == 0.0:
        return np.eye(3)
    k = w / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


def _rotvec(R) -> np.ndarray:
    """Rotation vector of a rotation matrix (angles < pi - 1e-3 here)."""
    c = max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))
    th = math.acos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return v * (0.5 if th < 1e-12 else th / (2.0 * math.sin(th)))


def dh_product(theta, a, d, alpha, q) -> np.ndarray:
    """prod_t Rz(q_t + theta_t) Tz(d_t) Tx(a_t) Rx(alpha_t), row by row (N, 4, 4)."""
    out = np.empty((len(q), 4, 4))
    for n, row in enumerate(np.asarray(q, dtype=float)):
        T = np.eye(4)
        for t in range(6):
            ct, st = math.cos(row[t] + theta[t]), math.sin(row[t] + theta[t])
            ca, sa = math.cos(alpha[t]), math.sin(alpha[t])
            T = T @ np.array([[ct, -st * ca, st * sa, a[t] * ct],
                              [st, ct * ca, -ct * sa, a[t] * st],
                              [0.0, sa, ca, d[t]], [0.0, 0.0, 0.0, 1.0]])
        out[n] = T
    return out


def _tool() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _rot(TOOL[3:])
    T[:3, 3] = TOOL[:3]
    return T


def _urdf_origin(xyz, rpy) -> np.ndarray:
    """URDF joint origin: translation, then Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = Rz @ Ry @ Rx
    T[:3, 3] = xyz
    return T


def _urdf_rpy(R) -> tuple[float, float, float]:
    return (math.atan2(R[2, 1], R[2, 2]), math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0])),
            math.atan2(R[1, 0], R[0, 0]))


def chain_product(F, q) -> np.ndarray:
    """F1 Rz(q1) ... F6 Rz(q6) (the URDF's base_link_inertia -> tool0) (N, 4, 4)."""
    out = np.empty((len(q), 4, 4))
    for n, row in enumerate(np.asarray(q, dtype=float)):
        T = np.eye(4)
        for t in range(6):
            Rz = np.eye(4)
            Rz[:2, :2] = [[math.cos(row[t]), -math.sin(row[t])], [math.sin(row[t]),
                                                                   math.cos(row[t])]]
            T = T @ F[t] @ Rz
        out[n] = T
    return out


# ---------------------------------------------------------------- calibrations
class Cal:
    """A generated calibration: its URDF chain F (6, 4, 4) and its DH deltas (of the chain,
    by `urik_cli.calibration.dh_from_chain`; checked against the chain here)."""

    def __init__(self, model: str, seed: int) -> None:
        from urik_cli.calibration import dh_from_chain

        r = get_robot(model)
        self.model, self.robot = model, r
        rng = np.random.default_rng(seed)

        def mag(lo, hi):
            return math.exp(rng.uniform(math.log(lo), math.log(hi)))

        for _ in range(200):  # the first draw that looks like a real calibration
            F = []
            a0 = np.r_[0.0, r.dh_a[:5]]
            al0 = np.r_[0.0, r.dh_alpha[:5]]
            for t in range(6):  # nominal chain: Tx(a_{t-1}) Rx(alpha_{t-1}) Tz(d_t)
                T = np.eye(4)
                T[0, 3] = a0[t]
                T[1:3, 1:3] = [[math.cos(al0[t]), -math.sin(al0[t])],
                               [math.sin(al0[t]), math.cos(al0[t])]]
                T[:3, 3] += T[:3, 2] * r.dh_d[t]
                D = np.eye(4)
                if t == 0:  # the Base is defined by joint 1's axis: turn about it, move along it
                    D[:3, :3] = _rot([0.0, 0.0, rng.choice([-1, 1]) * mag(1e-4, 1e-2)])
                    D[2, 3] = rng.choice([-1, 1]) * mag(1e-5, 1e-3)
                else:
                    w = rng.normal(size=3)
                    D[:3, :3] = _rot(w / np.linalg.norm(w) * mag(1e-4, 1.5e-2))
                    p = rng.normal(size=3)
                    D[:3, 3] = p / np.linalg.norm(p) * mag(1e-5, 2e-3)
                F.append(T @ D)
            F = np.array(F)
            th, a, d, al = dh_from_chain(F)
            dth = (th + math.pi) % (2 * math.pi) - math.pi
            dal = (al - r.dh_alpha + math.pi) % (2 * math.pi) - math.pi
            dd = d - r.dh_d
            big = float(np.abs(dd[1:4]).max())
            if (np.abs(dal).max() <= 1.5e-2 and np.abs(dth).max() < 1.6 and 1.0 <= big <= 700
                    and abs(dd[1:4].sum()) < 2e-3):
                break
        else:
            raise AssertionError(f"no realistic draw for {model}")
        self.F = F
        da = a - r.dh_a
        da[5] = dal[5] = 0.0  # (1e-17 of rounding: the files have 0, as real ones)
        self.delta = {"delta_theta": dth, "delta_a": da, "delta_d": dd, "delta_alpha": dal}
        self.theta, self.a, self.d, self.alpha = dth, r.dh_a + da, d, r.dh_alpha + dal

    def fk(self, q) -> np.ndarray:
        """TCP poses (the test's own DH product, with the tool)."""
        return dh_product(self.theta, self.a, self.d, self.alpha, q) @ _tool()

    def conf(self, header: bool) -> str:
        body = "".join(f"{k} = [{', '.join(repr(float(v)) for v in self.delta[k])}]\n"
                       for k in ("delta_theta", "delta_a", "delta_d", "delta_alpha"))
        return ("[mounting]\n" if header else "") + body

    def yaml(self) -> str:
        lines = ["kinematics:"]
        for link, T in zip(("shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3"),
                           self.F):
            vals = (*T[:3, 3], *_urdf_rpy(T[:3, :3]))
            lines.append(f"  {link}:")
            lines += [f"    {k}: {float(v)!r}" for k, v in zip(("x", "y", "z", "roll", "pitch",
                                                                "yaw"), vals)]
        lines.append("  hash: calib_battery")
        return "\n".join(lines) + "\n"


@cache
def calibration(model: str) -> Cal:
    return Cal(model, 1700 + [m for m, _ in MODELS].index(model))


# ---------------------------------------------------------------- paths
def _quintic(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return s ** 3 * (10 - 15 * s + 6 * s * s)


def joint_path(model: str, kind: str, fc: float) -> np.ndarray:
    """Joints (N, 6) of a rest-to-rest path of the calibrated arm (kinds but "line")."""
    r = get_robot(model)
    n = int(SECONDS * fc) + 1
    s = _quintic(n)[:, None]
    qa = np.array([0.3, -1.4, 1.6, -1.6, 1.3, 0.2])
    dq = np.array([0.4, 0.3, -0.4, 0.5, 0.4, 0.6])
    if kind == "wrist":
        qa[4], dq[4] = 0.3, -0.6
    elif kind == "shoulder":  # the wrist centre through the base axis (P3 = 0) by q2
        qa[2], qa[3], dq[1], dq[2], dq[3] = 1.0, -0.5, 0.3, 0.0, 0.0

        def f(x):
            return r.a2 * math.cos(x) + r.a3 * math.cos(x + 1.0) + r.d5 * math.sin(x + 0.5)

        lo, hi = -3.0, 0.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if f(lo) * f(mid) > 0 else (lo, mid)
        qa[1] = lo - 0.15
    q = qa + dq * s
    if kind == "elbow":  # q3 to 0.04 rad from the stretch and back (two quintics: rest to rest)
        h = _quintic(n // 2 + 1)
        q[:, 2] = 0.5 - 0.46 * np.r_[h, h[::-1][1:]][:n]
    return q


def wrist_start_path(model: str, kind: str, fc: float) -> np.ndarray:
    """Joints of a rest-to-rest path of the real arm that starts at its q5 = 0 ("start"),
    holds q5 = 0 ("hold") or grazes it by 1e-4 rad ("graze"): the whole path in the nominal
    wrist window, whose nominal q4/q6 are off by the calibration over |sin q5|."""
    n = int(SECONDS * fc) + 1
    s = _quintic(n)
    q = np.array([0.3, -1.4, 1.6, -1.6, 1.3, 0.2]) + np.array([0.4, 0.3, -0.4, 0.5, 0.4,
                                                                0.6]) * s[:, None]
    q[:, 4] = {"start": 0.5 * s, "hold": 0.0 * s,
               "graze": 1e-4 * np.sin(np.pi * np.linspace(0.0, 1.0, n))}[kind]
    return q


def line_poses(model: str, fc: float) -> np.ndarray:
    """TCP poses of a Cartesian line (fixed orientation, quintic law) whose nominal IK passes
    q5 = 0 exactly half-way (the nominal wrist set; the calibrated one is elsewhere)."""
    from urik_cli.kinematics import fk as nominal_fk

    r = get_robot(model)
    qs = np.array([0.3, -1.3, 1.5, -1.4, 0.0, 0.5])
    T0 = nominal_fk(r, qs) @ _tool()
    n = int(SECONDS * fc) + 1
    s = _quintic(n) - 0.5
    v = np.array([0.06, 0.05, -0.04])
    T = np.repeat(T0[None], n, axis=0)
    T[:, :3, 3] = T0[:3, 3] + s[:, None] * v
    return T


def csv_text(T: np.ndarray, fc: float) -> str:
    rows = [",".join(repr(float(x)) for x in (k / fc, *p[:3, 3], *_rotvec(p[:3, :3])))
            for k, p in enumerate(T)]
    return "t,x,y,z,rx,ry,rz\n" + "\n".join(rows) + "\n"


# ---------------------------------------------------------------- running
def _args(q0) -> list[str]:
    """--start-q ``q0`` (None: none) and the battery's --tool."""
    start = [] if q0 is None else ["--start-q", ",".join(repr(float(v)) for v in q0)]
    return [*start, "--tool", ",".join(repr(v) for v in TOOL)]


@dataclass
class Result:
    exit_code: int
    stdout: str
    stderr: str

    @property
    def output(self) -> str:
        return self.stdout + self.stderr


def invoke(args: list[str], stdin: str | None = None) -> Result:
    """``urik ARGS`` through the console entry point (its error lines and exit codes), stdin,
    stdout and stderr pipes (not terminals), COLUMNS=80."""
    out, err = io.StringIO(), io.StringIO()
    old = sys.stdin, os.environ.get("COLUMNS")
    sys.stdin, os.environ["COLUMNS"] = io.StringIO(stdin or ""), "80"
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main(args)
                code = 0
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    finally:
        sys.stdin = old[0]
        if old[1] is None:
            os.environ.pop("COLUMNS")
        else:
            os.environ["COLUMNS"] = old[1]
    return Result(code, out.getvalue(), err.getvalue())


def pose_errors(T_got: np.ndarray, T_req: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dp = np.linalg.norm(T_got[:, :3, 3] - T_req[:, :3, 3], axis=1)
    dr = np.array([np.linalg.norm(_rotvec(a[:3, :3].T @ b[:3, :3]))
                   for a, b in zip(T_req, T_got)])
    return dp, dr


def files(tmp: Path, model: str) -> dict[str, Path]:
    c = calibration(model)
    out = {}
    for name, text in (("conf", c.conf(True)), ("bare", c.conf(False)), ("yaml", c.yaml())):
        p = tmp / f"{model}.{name}" if name != "yaml" else tmp / f"{model}_kinematics.yaml"
        if name == "bare":
            p = tmp / f"{model}_bare.conf"
        elif name == "conf":
            p = tmp / f"{model}.conf"
        p.write_text(text)
        out[name] = p
    return out


_SOLVED: dict = {}


def solve(tmp: Path, model: str, fc: float, kind: str, cal_file: Path, extra=(), tag="",
          start: bool = True):
    """`urik solve` of one battery path: (exit code, output, joints.csv, report, poses, q_src)
    (once per module and arguments: the tests read the same run). ``kind``: a `joint_path`
    kind, "line", or "q5" + a `wrist_start_path` kind; ``start``: with --start-q (the path's
    first joints), else the tool only."""
    key = (str(tmp), model, fc, kind, str(cal_file), tuple(extra), tag, start)
    if key not in _SOLVED:
        _SOLVED[key] = _solve(tmp, model, fc, kind, cal_file, extra, tag, start)
    return _SOLVED[key]


def _solve(tmp: Path, model: str, fc: float, kind: str, cal_file: Path, extra, tag, start):
    c = calibration(model)
    if kind == "line":
        T = line_poses(model, fc)
        q_src = None
        q0 = np.array([0.3, -1.3, 1.5, -1.4, 0.0, 0.5])
    else:
        q_src = wrist_start_path(model, kind[2:], fc) if kind.startswith("q5") else \
            joint_path(model, kind, fc)
        T = c.fk(q_src)
        q0 = q_src[0]
    name = f"{model}_{kind}{tag}"
    csv = tmp / f"{name}.csv"
    csv.write_text(csv_text(T, fc))
    out = tmp / f"out_{name}"
    res = invoke(["solve", str(csv), "-r", model, "--fc", repr(fc), "--calibration",
                  str(cal_file), *_args(q0 if start else None), "-o", str(out), "-q", *extra])
    jf = read_joint_file(out / "joints.csv") if (out / "joints.csv").exists() else None
    rep = json.loads((out / "report.json").read_text()) if (out / "report.json").exists() \
        else None
    return res, jf, rep, T, q_src, out


def contract(model: str, fc: float, jf, rep, T, q_src=None) -> dict:
    """The contract's figures of one solved run (independent FK, steps, accelerations)."""
    c = calibration(model)
    r = get_robot(model)
    q = np.asarray(jf.q)
    dp, dr = pose_errors(c.fk(q), T)
    inside = np.zeros(len(q), dtype=bool)
    wd = (rep.get("calibration") or {}).get("wrist_deviation") or {}
    for g in wd.get("ranges", []):
        inside[g["start"]:g["end"] + 1] = True
    step = np.abs(np.diff(q, axis=0)) / (np.asarray(r.qdot_max) / fc)
    qq = np.vstack([q[:1], q, q[-1:]])  # from rest, to rest
    acc = np.abs(np.diff(qq, 2, axis=0)) * fc * fc / np.asarray(r.qddot_max)
    out = {"fk_out_m": float(dp[~inside].max(initial=0)),
           "fk_out_rad": float(dr[~inside].max(initial=0)),
           "dev_m": float(dp[inside].max(initial=0)), "dev_rad": float(dr[inside].max(initial=0)),
           "step": float(step.max()), "acc": float(acc.max()), "inside": int(inside.sum()),
           "ranges": wd.get("ranges", [])}
    if q_src is not None:
        out["off_src"] = float(np.abs(q[~inside] - q_src[~inside]).max(initial=0))
    return out


# ---------------------------------------------------------------- the tests
@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    return tmp_path_factory.mktemp("battery")


@pytest.mark.parametrize("model", [m for m, _ in MODELS])
def test_calibrations_are_realistic_and_both_forms_agree(tmp, model):
    """The generated calibration looks like a real one; the test's DH product reproduces its
    URDF chain to 1e-12; `urik fk --calibration` of every form agrees with both (1e-12)."""
    c = calibration(model)
    dd = c.delta["delta_d"]
    assert 1.0 <= np.abs(dd[1:4]).max() <= 700 and abs(dd[1:4].sum()) < 2e-3
    assert np.abs(c.delta["delta_alpha"]).max() <= 1.5e-2 and c.delta["delta_alpha"][5] == 0
    q = np.random.default_rng(7).uniform(-math.pi, math.pi, (6, 6))
    T_dh = dh_product(c.theta, c.a, c.d, c.alpha, q)
    T_ch = chain_product(c.F, q)
    scale = 1.0 + np.abs(dd).max()  # (metres of offsets cancel: rounding of their size)
    assert np.abs(T_dh - T_ch).max() < 1e-12 * scale
    r = c.robot
    nominal = dh_product(np.zeros(6), r.dh_a, r.dh_d, r.dh_alpha, q)
    effect = np.linalg.norm(T_dh[:, :3, 3] - nominal[:, :3, 3], axis=1).max()
    assert 2e-4 < effect < 3e-2  # millimetres, as real calibrations
    fs = files(tmp, model)
    for f in fs.values():
        for row, Tc in zip(q[:3], T_ch[:3]):
            res = invoke(["fk", "--q", ",".join(repr(float(v)) for v in row), "-r", model,
                          "--calibration", str(f), "--json"])
            assert res.exit_code == 0, res.output
            doc = json.loads(res.output)
            np.testing.assert_allclose(np.array(doc["T"]), Tc, atol=1e-12 * scale, rtol=0)
            assert doc["calibration"]["source"] == str(f)


@pytest.mark.parametrize("model", [m for m, _ in MODELS])
def test_ik_of_every_branch_reproduces_the_pose(tmp, model):
    """`urik ik --calibration`: every reachable branch's calibrated FK (the test's DH product)
    reproduces the pose to 1e-12; the joints the pose came from are one of the solutions."""
    c = calibration(model)
    f = files(tmp, model)["conf"]
    for q in ([0.3, -1.4, 1.6, -1.6, 1.3, 0.2], [-2.0, -0.7, -1.1, 0.4, -2.2, 1.0]):
        T = dh_product(c.theta, c.a, c.d, c.alpha, [q])[0]
        pose = [*T[:3, 3], *_rotvec(T[:3, :3])]
        res = invoke(["ik", "--pose", ",".join(repr(float(v)) for v in pose), "-r", model,
                      "--calibration", str(f), "--json"])
        assert res.exit_code == 0, res.output
        sols = [s for s in json.loads(res.output)["solutions"] if s["reachable"]]
        assert len(sols) == 8
        qs = np.array([s["q"] for s in sols])
        dp, dr = pose_errors(dh_product(c.theta, c.a, c.d, c.alpha, qs),
                             np.repeat(T[None], 8, axis=0))
        assert dp.max() <= 1e-12 and dr.max() <= 1e-12, (dp.max(), dr.max())
        gap = np.abs((qs - np.asarray(q) + math.pi) % (2 * math.pi) - math.pi).max(axis=1)
        assert gap.min() < 1e-9
        assert len({(s["i"], s["j"], s["k"]) for s in sols}) == 8


EXACT = ("regular", "wrist", "shoulder", "elbow")


@pytest.mark.parametrize("model, fc", MODELS, ids=[m for m, _ in MODELS])
@pytest.mark.parametrize("kind", EXACT)
def test_solve_contract_on_paths_of_the_calibrated_arm(tmp, model, fc, kind):
    """Paths the calibrated arm follows exactly: exit 0; every row's FK (independent) within
    1e-9 m / 1e-9 rad of its pose; every step within qdot_max/f_c, every acceleration within
    qddot_max; on the source path's branch; report.json names the calibration and the nominal
    TCP error."""
    f = files(tmp, model)["conf"]
    res, jf, rep, T, q_src, _ = solve(tmp, model, fc, kind, f)
    assert res.exit_code == 0, res.output
    k = contract(model, fc, jf, rep, T, q_src)
    assert k["inside"] == 0
    assert k["fk_out_m"] <= 1e-9 and k["fk_out_rad"] <= 1e-9, k
    assert k["step"] <= 1.0 + 1e-6 and k["acc"] <= 1.0 + 1e-6, k
    assert k["off_src"] < 1e-6, k  # no other branch
    assert not [w for w in rep["warnings"] if "jump" in w], rep["warnings"]
    cal = rep["calibration"]
    assert cal["source"] == str(f) and cal["file_sha256"] == hashlib.sha256(
        f.read_bytes()).hexdigest()
    assert len(cal["sha256"]) == 64
    assert 1e-5 < cal["nominal_tcp_error"]["position"] < 5e-2


@pytest.mark.parametrize("model, fc", MODELS, ids=[m for m, _ in MODELS])
def test_every_file_form_gives_the_same_joints(tmp, model, fc):
    """The .conf with and without its header give the same bytes; the YAML form the same
    joints to 1e-9 rad (its DH is recomputed from the chain) and the same contract."""
    fs = files(tmp, model)
    runs = {form: solve(tmp, model, fc, "wrist", f, tag=f"_{form}") for form, f in fs.items()}
    for form, (res, jf, rep, T, q_src, _) in runs.items():
        assert res.exit_code == 0, (form, res.output)
        k = contract(model, fc, jf, rep, T, q_src)
        assert k["fk_out_m"] <= 1e-9 and k["fk_out_rad"] <= 1e-9, (form, k)
    a, b = runs["conf"][5] / "joints.csv", runs["bare"][5] / "joints.csv"
    assert a.read_bytes() == b.read_bytes()
    assert runs["conf"][2]["calibration"]["sha256"] == runs["bare"][2]["calibration"]["sha256"]
    # (the DH of the YAML form is recomputed from its chain: 1e-13 apart, which the rows next
    # to the wrist set amplify)
    qy, qc = np.asarray(runs["yaml"][1].q), np.asarray(runs["conf"][1].q)
    far = np.abs(np.sin(qc[:, 4])) > 1e-2
    assert np.abs(qy - qc)[far].max() < 1e-9 and np.abs(qy - qc).max() < 1e-6
    assert runs["yaml"][2]["calibration"]["form"] == "ros-yaml"


@pytest.mark.parametrize("model, fc", MODELS, ids=[m for m, _ in MODELS])
def test_line_through_the_nominal_wrist_set(tmp, model, fc):
    """A Cartesian line through the nominal wrist set: without --max-deviation the run says
    so (exit 1, no program) or follows it exactly; with a bound over what it needs the
    deviation is reported, measured by the independent FK and within both bounds, every step
    and acceleration within the limits; under the bound, refused again (exit 1, no program)."""
    f = files(tmp, model)["conf"]
    res, jf, rep, T, _, out = solve(tmp, model, fc, "line", f, extra=["--urscript"])
    k = contract(model, fc, jf, rep, T)
    if res.exit_code == 0:  # followed exactly
        assert k["inside"] == 0 and k["fk_out_m"] <= 1e-9 and k["fk_out_rad"] <= 1e-9, k
        assert k["step"] <= 1 + 1e-6 and k["acc"] <= 1 + 1e-6, k
        return
    assert res.exit_code == 1 and not (out / "program.script").exists()
    assert any("max-deviation" in w for w in rep["warnings"]), rep["warnings"]
    ex = invoke(["export-urscript", str(out / "joints.csv"), "--calibration", str(f), "-o",
                 str(out / "forced.script")])  # (its joints.csv jumps: refused)
    assert ex.exit_code == 1 and not (out / "forced.script").exists(), ex.output
    D, R = 0.02, 0.05
    res, jf, rep, T, _, out = solve(tmp, model, fc, "line", f, tag="_D", extra=[
        "--urscript", "--max-deviation", repr(D), "--max-rotation-deviation", repr(R)])
    assert res.exit_code == 0, (res.output, rep["warnings"])
    k = contract(model, fc, jf, rep, T)
    assert k["inside"] > 0 and k["fk_out_m"] <= 1e-9 and k["fk_out_rad"] <= 1e-9, k
    assert k["step"] <= 1 + 1e-6 and k["acc"] <= 1 + 1e-6, k
    wd = rep["calibration"]["wrist_deviation"]
    assert abs(wd["max_distance"] - k["dev_m"]) < 1e-9 and k["dev_m"] <= D
    assert abs(wd["max_orientation"] - k["dev_rad"]) < 1e-9 and k["dev_rad"] <= R
    assert (out / "program.script").exists()
    # a tighter D is met by turning the tool more (the held swing's residual is mostly a
    # turn); with the turn bounded by what the wider window turned, it is refused
    res, jf, rep, T, _, out = solve(tmp, model, fc, "line", f, tag="_small", extra=[
        "--urscript", "--max-deviation", repr(0.5 * k["dev_m"])])
    assert res.exit_code == 0 and (out / "program.script").exists(), rep["warnings"]
    k2 = contract(model, fc, jf, rep, T)
    assert k2["dev_m"] <= 0.5 * k["dev_m"] and k2["dev_rad"] > k["dev_rad"], (k, k2)
    assert k2["step"] <= 1 + 1e-6 and k2["acc"] <= 1 + 1e-6 and k2["fk_out_m"] <= 1e-9, k2
    res, jf, rep, T, _, out = solve(tmp, model, fc, "line", f, tag="_tight", extra=[
        "--urscript", "--max-deviation", repr(0.5 * k["dev_m"]),
        "--max-rotation-deviation", repr(k["dev_rad"])])
    assert res.exit_code == 1 and not (out / "program.script").exists()
    # the stream has no deviation: it stops before the row that would jump or accelerate over
    # the limits, one error line naming that row; the rows before it continuous
    st, q, _ = _stream(tmp, model, fc, f"{model}_line", f, [0.3, -1.3, 1.5, -1.4, 0.0, 0.5])
    (err,) = [ln for ln in st.stderr.splitlines() if ln.startswith("error")]
    assert st.exit_code == 1 and f"row {len(q)}:" in err and "stream stopped" in err
    bound = np.asarray(get_robot(model).qdot_max) / fc * (1 + 1e-6)
    assert np.all(np.abs(np.diff(q, axis=0)) <= bound)


@pytest.mark.parametrize("model, fc", MODELS, ids=[m for m, _ in MODELS])
@pytest.mark.parametrize("kind", ["start", "hold", "graze"])
def test_paths_starting_on_the_real_wrist_set(tmp, model, fc, kind):
    """A path of the real arm that starts at (or stays at) its q5 = 0, --start-q its first
    joints: the run starts there and follows it (exit 0, FK 1e-9, steps and accelerations
    within the limits, the source path to 1e-6 rad). It started on another configuration of
    the real arm (q4/q6 3 rad away from --start-q, exit 0: ur10e hold), or jumped and left
    rows off (exit 1, 60x the step bound: ur3, ur5e, ur20, ur10), seeded by the nominal rows."""
    c = calibration(model)
    res, jf, rep, T, q_src, out = solve(tmp, model, fc, f"q5{kind}", files(tmp, model)["conf"])
    name = f"{model}_q5{kind}"
    k = contract(model, fc, jf, rep, T, q_src)
    assert res.exit_code == 0, (res.output, k)
    assert k["fk_out_m"] <= 1e-9 and k["fk_out_rad"] <= 1e-9, k
    assert k["step"] <= 1 + 1e-6 and k["acc"] <= 1 + 1e-6 and k["off_src"] < 1e-6, k
    # no warning of jumps the output does not have (the row-wise refinement's, which the
    # continuation removed: "rows 1..2 jump at its wrist set ... --max-deviation D may" with
    # exit 0 and every step within the limits)
    assert not [w for w in rep["warnings"] if "jump" in w], rep["warnings"]
    if kind != "hold":
        return
    # the stream too (it stopped at row 0: "pose out of reach (calibrated: no solution on
    # this branch ...)", or at the first rows, q6 over qddot_max, on 12 of the 15)
    st, q, _ = _stream(tmp, model, fc, name, files(tmp, model)["conf"], q_src[0])
    assert st.exit_code == 0 and len(q) == len(T), st.output
    dp, dr = pose_errors(c.fk(q), T)
    assert dp.max() <= 1e-9 and dr.max() <= 1e-9
    assert np.abs(q - q_src).max() < 1e-6


@pytest.mark.parametrize("model, fc", MODELS, ids=[m for m, _ in MODELS])
@pytest.mark.parametrize("kind", ["start", "hold"])
def test_paths_starting_on_the_real_wrist_set_without_start_joints(tmp, model, fc, kind):
    """The same paths without --start-q: the first row, not refined from its nominal seed,
    is refined from it with q4/q6 turned (`_first_row`) and the run continues from there at
    rest: ur3, ur20 and the ur10 follow the path (exit 0; they left 32..998 rows off, exit 1);
    the others still jump further on from the configuration found and say so (exit 1, a
    warning, no program)."""
    res, jf, rep, T, q_src, out = solve(tmp, model, fc, f"q5{kind}", files(tmp, model)["conf"],
                                        extra=["--urscript"], tag="_free", start=False)
    k = contract(model, fc, jf, rep, T, q_src)
    if model in ("ur3", "ur20", "ur10"):
        assert res.exit_code == 0, (res.output, k)
    if res.exit_code == 0:
        assert k["fk_out_m"] <= 1e-9 and k["fk_out_rad"] <= 1e-9, k
        assert k["step"] <= 1 + 1e-6 and k["acc"] <= 1 + 1e-6, k
        assert (out / "program.script").exists()
    else:
        assert res.exit_code == 1 and rep["warnings"] and not (out / "program.script").exists()


def _stream(tmp: Path, model: str, fc: float, name: str, cal_file: Path, q0):
    """`urik stream` of a battery path's CSV: (result, joints (rows, 6), events)."""
    st = invoke(["stream", "-r", model, "--fc", repr(fc), "--calibration", str(cal_file),
                 *_args(q0)], stdin=(tmp / f"{name}.csv").read_text())
    lines = [ln for ln in st.stdout.splitlines() if ln and not ln.startswith("#")]
    header = lines[0].split(",")
    cols = [header.index(f"q{h}") for h in range(1, 7)]
    cells = [ln.split(",") for ln in lines[1:]]
    q = np.array([[float(c[h]) for h in cols] for c in cells]).reshape(-1, 6)
    return st, q, [c[-1] for c in cells]


@pytest.mark.parametrize("model, fc", MODELS, ids=[m for m, _ in MODELS])
@pytest.mark.parametrize("kind", EXACT)
def test_stream_equals_solve(tmp, model, fc, kind):
    """`urik stream --calibration` delivers solve's rows: to 1e-11 rad on a regular path
    (both refine to 1e-12 m from other seeds: the joints differ by that residual through the
    Jacobian's inverse, 2.5e-12 rad measured), 1e-9 on the others (1e-7 next to the wrist
    set); each row's FK (independent) at 1e-9 of its pose, every step within qdot_max/f_c.
    Where the nominal arm does not reach the pose (near the elbow stretch, at the shoulder
    set: the real arm's reach is not the nominal one) or its refined rows jump or accelerate
    over the limit (at the real arm's singular sets) the stream continues on the real arm as
    solve does (it stopped there, "pose out of reach", before)."""
    f = files(tmp, model)["conf"]
    res, jf, rep, T, q_src, out = solve(tmp, model, fc, kind, f)
    assert res.exit_code == 0
    st, q, ev = _stream(tmp, model, fc, f"{model}_{kind}", f, q_src[0])
    ref = np.asarray(jf.q)
    n = len(q)
    gap = np.abs(q - ref[:n])
    if kind == "regular":
        assert gap.max() < 1e-11
    else:  # next to the singular sets the joints are ill-conditioned: both rows are within
        # 1e-12 of the pose, so they may differ by that residual over the smallest singular
        # value of the real arm's Jacobian (6e-9 rad measured next to the wrist set)
        from urik_cli import calibrated as C
        from urik_cli.calibration import read_calibration

        smin = np.linalg.svd(C.jacobian(read_calibration(f, get_robot(model)), ref[:n]),
                             compute_uv=False)[:, -1]
        assert np.all(gap.max(axis=1) <= np.maximum(1e-9, 4e-12 / smin)) and gap.max() < 1e-7
    dp, dr = pose_errors(calibration(model).fk(q), T[:n])
    assert dp.max() <= 1e-9 and dr.max() <= 1e-9
    bound = np.asarray(get_robot(model).qdot_max) / fc * (1 + 1e-6)
    assert np.all(np.abs(np.diff(q, axis=0)) <= bound)
    assert st.exit_code == 0 and n == len(ref), st.output


def test_export_refuses_a_joints_file_of_another_calibration(tmp):
    """export-urscript takes the joints.csv with its own calibration and refuses it with
    another (exit non-zero, no program)."""
    fs = files(tmp, "ur5e")
    res, jf, rep, T, q_src, out = solve(tmp, "ur5e", 500.0, "regular", fs["conf"], tag="_x")
    assert res.exit_code == 0
    ok = invoke(["export-urscript", str(out / "joints.csv"), "--calibration", str(fs["bare"]),
                 "-o", str(out / "same.script")])
    assert ok.exit_code == 0, ok.output
    other = tmp / "other_ur5e.conf"
    other.write_text(Cal("ur5e", 4242).conf(True))
    bad = invoke(["export-urscript", str(out / "joints.csv"), "--calibration", str(other),
                  "-r", "ur5e", "-o", str(out / "other.script")])
    assert bad.exit_code != 0 and not (out / "other.script").exists()


def test_stream_names_the_calibrated_reason_in_words():
    """A row the real arm does not reach on its branch stops the stream with the reason in
    words (it said "pose out of reach (4)")."""
    from urik_cli.calibrated import REASON_NOT_REFINED, REASON_TEXT
    from urik_cli.stream import StreamGate, StreamStopped

    r = get_robot("ur5e")
    gate = StreamGate(r, 500.0, np.asarray(r.qdot_max))
    with pytest.raises(StreamStopped) as e:
        gate.check(7, [0.1] * 6, "unreachable", REASON_NOT_REFINED, "<stdin>:9")
    assert REASON_TEXT[REASON_NOT_REFINED] in str(e.value) and "(4)" not in str(e.value)


def test_pick_and_place_shoulder_crossing_on_a_real_arm(tmp):
    """samples/pick_and_place_corrected.yaml (a UR5e path through the nominal shoulder set,
    exit 0 on the nominal arm) on the battery's UR5e: the real arm's shoulder set is elsewhere
    and the path passes where the arm has no solution on its branch (rows stuck on the fold,
    0.9 mm off at best; it left 87 rows off with exit 1 whatever --max-deviation said). Now
    the shoulder runs get windows as the wrist runs do: without D, exit 1 and a warning
    naming the rows, the shoulder set and --max-deviation; with D over what it needs, exit 0,
    a "calibrated shoulder" deviation within D (the independent FK's), every step and
    acceleration within the limits, the other rows at 1e-9; under it, refused (exit 1)."""
    from urik_cli.pipeline import SolveRequest, solve_path

    yaml = Path(__file__).resolve().parents[1] / "samples" / "pick_and_place_corrected.yaml"
    f = files(tmp, "ur5e")["conf"]

    def run_with(D, R=0.05):
        return solve_path(yaml, SolveRequest(calibration=f, max_deviation=D,
                                             max_rotation_deviation=R if D else None))

    plain = run_with(None)
    assert plain.exit_code == 1
    assert [w for w in plain.report["warnings"]
            if "shoulder set" in w and "--max-deviation D may" in w]
    run = run_with(5e-3)
    assert run.exit_code == 0, run.analysis.violations
    wd = run.report["calibration"]["wrist_deviation"]
    (rng,) = [r for r in wd["ranges"] if r["reason"] == "calibrated shoulder"]
    q = np.asarray(run.traj.q)
    c = calibration("ur5e")
    T_req = plain.T  # (the requested poses: the run's own T are the ones reached)
    dp, dr = pose_errors(dh_product(c.theta, c.a, c.d, c.alpha, q), T_req)
    inside = np.zeros(len(q), dtype=bool)
    for r in wd["ranges"]:
        inside[r["start"]:r["end"] + 1] = True
    assert dp[~inside].max() <= 1e-9 and dr[~inside].max() <= 1e-9
    a, b = rng["start"], rng["end"]
    assert abs(dp[a:b + 1].max() - rng["max_distance"]) < 1e-9 and rng["max_distance"] <= 5e-3
    r = get_robot("ur5e")
    assert np.all(np.abs(np.diff(q, axis=0)) <= np.asarray(r.qdot_max) / 500 * (1 + 1e-6))
    tighter = run_with(0.5 * rng["max_distance"])  # met by turning the tool more
    assert tighter.exit_code == 0, tighter.analysis.violations
    (r2,) = [r for r in tighter.report["calibration"]["wrist_deviation"]["ranges"]
             if r["reason"] == "calibrated shoulder"]
    assert r2["max_distance"] <= 0.5 * rng["max_distance"]
    assert r2["max_orientation"] > rng["max_orientation"]
    refused = run_with(0.5 * rng["max_distance"], rng["max_orientation"])
    assert refused.exit_code == 1
    assert [w for w in refused.report["warnings"] if "shoulder set" in w and "over" in w]


def test_stream_restarts_algorithm_1_once_per_continuation(tmp, monkeypatch):
    """Through the real arm's shoulder set the stream continues on the real arm; Algorithm 1
    restarts once from the continuation (it restarted at each of 451 rows, the restarted
    rows not meeting the continuation either: same joints, one OnlineSolver per row)."""
    import urik_cli.stream as S

    made = []
    init = S.OnlineSolver.__init__

    def counted(self, *a, **k):
        made.append(1)
        init(self, *a, **k)

    monkeypatch.setattr(S.OnlineSolver, "__init__", counted)
    f = files(tmp, "ur20")["conf"]
    res, jf, rep, T, q_src, out = solve(tmp, "ur20", 500.0, "shoulder", f)
    st, q, _ = _stream(tmp, "ur20", 500.0, "ur20_shoulder", f, q_src[0])
    assert st.exit_code == 0 and np.abs(q - np.asarray(jf.q)).max() < 1e-7
    assert len(made) <= 3
