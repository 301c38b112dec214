"""IK at and near simultaneous singular sets (issue 13): model x combination x distance ->
branches returned / reachable, worst FK error of the returned branches.

    python bench/singular_sweep.py [--poses 8] [--models ur5e,ur10e] [--seed 1]
    python bench/singular_sweep.py --paths [--runs 2]   # Algorithm 1 offset sweep

A pose is fk(q + d u) with q on the combination's sets (w: q5 = 0, e: q3 = 0, s: P3 = 0,
q2 solved) and u a random unit vector, d in {0, 1e-12, 1e-9, 1e-6}. A branch counts as
*returned* when `ik` gives it reason 0 and FK within 1e-9 (m and rotation entries), as
*reachable* when it is returned or `ik_branch` with one of 360 imposed q6 reproduces the pose
within 1e-9 m and the documented 1e-10 rad (`kinematics._REACH_TOL_RAD`; the q6-free family).
"worst" is the largest FK error over the branches `ik` returns with reason 0 (m / rotation
entry, whichever is larger). Not a test.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from urik_cli.kinematics import BRANCHES, fk, ik, ik_branch
from urik_cli.robots import Robot, get_robot, robot_names

# the joint configurations on the singular sets are the tests' own generator (one definition)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_double_singularity import singular_joints as singular_q  # noqa: E402

COMBOS = {"ws": "wrist+shoulder", "we": "wrist+elbow", "se": "shoulder+elbow",
          "wse": "all three"}
DISTS = (0.0, 1e-12, 1e-9, 1e-6)
GRID = np.linspace(-math.pi, math.pi, 360, endpoint=False)
TOL = 1e-9
ROT_TOL = 1e-10  # kinematics._REACH_TOL_RAD: what "reproduces the rotation" means for a witness


def fk_errors(robot: Robot, q: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    F = fk(robot, q)
    dp = np.abs(F[..., :3, 3] - T[:3, 3]).max(-1)
    dr = np.abs(F[..., :3, :3] - T[:3, :3]).max((-1, -2))
    return dp, dr


def fk_error(robot: Robot, q: np.ndarray, T: np.ndarray) -> np.ndarray:
    return np.maximum(*fk_errors(robot, q, T))


def cell(robot: Robot, combo: str, d: float, n: int, rng) -> tuple[int, int, float]:
    ret = reach = 0
    worst = 0.0
    for _ in range(n):
        u = rng.normal(size=6)
        T = fk(robot, singular_q(robot, combo, rng) + d * u / np.linalg.norm(u))
        s = ik(robot, T)
        e = fk_error(robot, s.q[0], T)
        ok = s.reason[0] == 0
        if ok.any():
            worst = max(worst, float(e[ok].max()))
        good = ok & (e <= TOL)
        for b in range(8):
            w = bool(good[b])
            if not w:
                i, j, k = (int(x) for x in BRANCHES[b])
                qg, _, rg = ik_branch(robot, T[None], i, j, k, q6=GRID)
                dp, dr = fk_errors(robot, qg, T)
                w = bool(((rg == 0) & (dp <= TOL) & (dr <= ROT_TOL)).any())
            reach += w
            ret += bool(good[b])
    return ret, reach, worst


PATH_COMBOS = {"we": "wrist+elbow", "ws": "wrist+shoulder", "se": "shoulder+elbow",
               "wse": "triple"}
OFFSETS = (1e-9, 3e-9, 1e-8, 2e-8, 3e-8, 1e-7, 3e-7, 1e-6)


def path_cell(robot: Robot, combo: str, select: str, runs: int, rng) -> tuple:
    """Algorithm 1 (`solve`, strategy switch, the CLI's default tolerances at 500 Hz) on joint
    paths q(t) = q* + d u + v t (q* on the combination's sets, u a unit vector normal to v,
    |v_h| = qdot_max_h / 2, 300 samples, t = 0 on sample 150), d over OFFSETS: the worst
    per-step |dq_h| / (qdot_max_h / f_c), the worst FK [m / rotation entry], rows not back on
    the generating path (> 1e-6 rad, 4-bar rows excepted: q6 is free there), runs not ending on
    the generating path's branch, runs with an unreachable row."""
    from urik_cli.kinematics import classify
    from urik_cli.solver import SolveOptions, solve
    from urik_cli.tolerances import epsilon

    fc = 500.0
    tol = epsilon(robot, fc)
    qd = np.asarray(tol.qdot_max)
    t = (np.arange(300) - 150) / fc
    worst = fk_worst = 0.0
    off_path = bad_end = unreach = n = 0
    for d in OFFSETS:
        for _ in range(runs):
            qs = singular_q(robot, combo, rng)
            v = 0.5 * qd * rng.choice([-1.0, 1.0], 6)
            u = rng.normal(size=6)
            u -= (u @ v) / (v @ v) * v
            q = qs + d * u / np.linalg.norm(u) + v * t[:, None]
            idx = tuple(int(x) for x in classify(robot, q[:1])[0])
            if 0 in idx:
                continue
            T = fk(robot, q)
            tr = solve(robot, T, SolveOptions(tol=tol, select=select, start_indices=idx))
            n += 1
            worst = max(worst, float((np.abs(np.diff(tr.q, axis=0)) / (qd / fc)).max()))
            fk_worst = max(fk_worst, float(np.max([fk_error(robot, tr.q[m], T[m])
                                                   for m in range(len(t))])))
            dq = np.abs(np.remainder(tr.q - q + np.pi, 2 * np.pi) - np.pi).max(axis=1)
            off_path += int((dq[~tr.fourbar] > 1e-6).sum())
            bad_end += tuple(tr.indices[-1]) != tuple(classify(robot, q[-1:])[0])
            unreach += bool(tr.reason.any())
    return n, worst, fk_worst, off_path, bad_end, unreach


def main_paths(a) -> None:
    rng = np.random.default_rng(a.seed)
    print("| model | point | select | runs | worst step / budget | worst FK | rows off path "
          "| wrong end branch | unreachable |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in a.models.split(","):
        robot = get_robot(name)
        for combo in PATH_COMBOS:
            for select in ("predicted", "previous"):
                n, w, f, o, b, u = path_cell(robot, combo, select, a.runs, rng)
                print(f"| {name} | {PATH_COMBOS[combo]} | {select} | {n} | {w:.3f} | {f:.1e} | "
                      f"{o} | {b} | {u} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=8, help="poses per cell")
    ap.add_argument("--models", default=",".join(robot_names()))
    ap.add_argument("--combos", default=",".join(COMBOS))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--paths", action="store_true",
                    help="the Algorithm 1 offset sweep (path_cell) instead of the IK table")
    ap.add_argument("--runs", type=int, default=2, help="paths per offset (--paths)")
    a = ap.parse_args()
    if a.paths:
        main_paths(a)
        return
    rng = np.random.default_rng(a.seed)
    print("| model | combination | " + " | ".join(f"d = {d:g}" for d in DISTS) + " |")
    print("|---|---|" + "---|" * len(DISTS))
    missing, worst_all = 0, 0.0
    for name in a.models.split(","):
        robot = get_robot(name)
        for combo in a.combos.split(","):
            cells = []
            for d in DISTS:
                ret, reach, worst = cell(robot, combo, d, a.poses, rng)
                missing += reach - ret
                worst_all = max(worst_all, worst)
                cells.append(f"{ret}/{reach}, {worst:.1e}")
            print(f"| {name} | {COMBOS[combo]} | " + " | ".join(cells) + " |", flush=True)
    print(f"\nreachable branches not returned: {missing}; worst FK of a returned branch "
          f"{worst_all:.1e}")


if __name__ == "__main__":
    main()
