"""Algorithm 1 on a calibrated arm: the nominal solution of a path, every row refined on its
branch on the calibrated FK (vectorised), and what the calibration changed (for the report)."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from . import calibrated as C
from .calibration import Calibration
from .kinematics import REASON_OK, pose_components, wrap_to_pi
from .rotations import chordal_angle
from .solver import Trajectory, flange_poses
from .tolerances import Tolerances

__all__ = ["CalibratedPath", "refine_trajectory"]

#: Every _STRIDE-th row of a regular run gets the corrected seed and a full refinement; the
#: rows between take the interpolated correction as seed (one or two Newton steps).
_STRIDE = 8
#: Iterations at most per row (a row still off after them is reported as not refined).
_MAX_IT = 8
#: |Pn| below which (or 4 eps_n) a row's calibrated factors are computed for the report.
_NEAR = 0.05
#: Rows of trouble closer than this to each other are repaired in one continuation.
_REJOIN = 4

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CalibratedPath:
    """A trajectory refined for a calibrated arm.

    ``traj``: joints refined on the calibrated FK, on the branches Algorithm 1 chose for the
    nominal arm (``P``: the calibrated factors); ``nominal_tcp_error``: how far the nominal
    solution would have put the real TCP (max position [m], orientation [rad] and their rows);
    ``not_refined``: rows (reached by the nominal arm) whose residual stayed above tolerance
    (rows out of the nominal reach that the calibrated arm reaches become reached; the others
    keep their nominal reason);
    ``branch_mismatch``: rows whose branch on the calibrated arm (the signs of its factors,
    ``traj.indices``) is not the one Algorithm 1 chose for the nominal arm (the calibrated
    singular sets are elsewhere: the real arm switches a few rows earlier or later)."""

    traj: Trajectory
    nominal_tcp_error: dict
    not_refined: NDArray[np.intp]
    residual: dict
    branch_mismatch: NDArray[np.intp]
    iterations_max: int
    refine_seconds: float

    def report(self, cal: Calibration) -> dict:
        """The ``calibration`` entry of report.json."""
        nr = self.not_refined
        return {
            "source": cal.source, "form": cal.form, "sha256": cal.sha256,
            "file_sha256": cal.file_sha256,
            **({"ros_hash": cal.ros_hash} if cal.ros_hash is not None else {}),
            "deltas": {k: v for k, v in cal.as_dict().items() if k.startswith("delta_")},
            "nominal_tcp_error": self.nominal_tcp_error,
            "refined_residual": self.residual,
            "tolerance": {"position": C.IK_TOL_M, "orientation": C.IK_TOL_RAD},
            "not_refined": {"count": int(nr.size), "rows": nr[:100].tolist()},
            "branch_mismatch": {"count": int(self.branch_mismatch.size),
                                "rows": self.branch_mismatch[:100].tolist()},
            "iterations_max": self.iterations_max,
            "refine_seconds": self.refine_seconds,
        }


def _max_at(x: FloatArray, mask: NDArray[np.bool_]) -> tuple[float, int | None]:
    if not mask.any():
        return 0.0, None
    v = np.where(mask, x, -np.inf)
    n = int(np.argmax(v))
    return float(v[n]), n


def _repair(cal: Calibration, T06: FloatArray, q: FloatArray, res_m: FloatArray,
            res_r: FloatArray, its: NDArray[np.int8], reached: NDArray[np.bool_],
            tol: Tolerances) -> None:
    """Continuation where the row-wise refinement left a step over qdot_max/f_c or a row off
    tolerance (where the calibrated arm's singular set is not where the nominal arm's is, the
    nominal rows seed the wrong side): from the last good row on, row by row, each seeded by
    the linear extrapolation of the two before it, until the continuation meets the row-wise
    solution again (within 1e-9 rad) past the trouble. In place."""
    N = q.shape[0]
    if N < 3:
        return
    bound = np.asarray(tol.qdot_max) / tol.fc
    ok = (res_m <= C.IK_TOL_M) & (res_r <= C.IK_TOL_RAD)

    def trouble(a: int) -> NDArray[np.intp]:
        step_bad = np.any(np.abs(q[a + 1:] - q[a:-1]) > bound, axis=1)
        bad = np.zeros(N - a, dtype=bool)
        bad[1:] |= step_bad
        bad |= reached[a:] & ~ok[a:]
        return np.flatnonzero(bad) + a

    rows = trouble(0)
    end = 1  # rows before it are settled: a continuation never goes back past it
    while rows.size:
        n = int(rows[0])
        while n - 2 >= end - 1 and not (ok[n - 1] and ok[n - 2]):
            n -= 1
        if n - 2 < end - 1 or n < 2:  # no two good rows to start from: leave it as it is
            rows = rows[1:]
            continue
        last = int(rows[rows < n + _REJOIN].max(initial=n))
        m = n
        while m < N:
            seed = 2.0 * q[m - 1] - q[m - 2]
            qm, rm, rr, it = C.refine(cal, T06[m:m + 1], seed[None], max_it=_MAX_IT)
            rejoin = m > last and ok[m] and np.abs(qm[0] - q[m]).max() < 1e-9
            q[m] = q[m - 1] + wrap_to_pi(qm[0] - q[m - 1])
            res_m[m], res_r[m], its[m] = rm[0], rr[0], it[0]
            ok[m] = (rm[0] <= C.IK_TOL_M) & (rr[0] <= C.IK_TOL_RAD)
            if rejoin or not ok[m] and m > last + _REJOIN:
                break
            m += 1
        end = m + 1
        rows = trouble(m)
        rows = rows[rows > m]


def refine_trajectory(cal: Calibration, T: FloatArray, traj: Trajectory, tol: Tolerances,
                      tool=None) -> CalibratedPath:
    """Refine a nominal Algorithm 1 solution ``traj`` of TCP poses ``T`` (N, 4, 4) for the
    calibrated arm ``cal``.

    Each reached row is seeded on its own branch. Outside the singular windows (|Pn| >= eps_n)
    every `_STRIDE`-th row by `calibrated.corrected_seed` (the nominal closed form of the pose
    corrected by the calibration's effect at the nominal row), the rows between by the
    nominal row plus the correction interpolated between those; inside the windows by the
    nominal row itself (the closed form is not smooth there; the 4-bar rows keep their
    extrapolated q6 this way). `calibrated.refine` then runs on the rows at once. Refined
    joints keep the nominal row's turn (the difference is wrapped); where a step still exceeds
    qdot_max/f_c or a row stays off, `_repair` continues row by row from the last good rows;
    `report.analyse` with the calibrated FK then checks every step."""
    t0 = time.perf_counter()
    T06 = flange_poses(T, tool)
    q_nom = traj.q
    N = q_nom.shape[0]
    eps = np.asarray(tol.eps)
    nominal_ok = traj.reason == REASON_OK
    regular = nominal_ok & np.all(np.abs(traj.P) >= eps, axis=1) & ~traj.fourbar
    # rows out of the nominal reach too: the calibrated arm may reach them (a clamped seed)
    reached = np.ones(N, dtype=bool)
    q = q_nom.copy()
    res_m = np.zeros(N)
    res_r = np.zeros(N)
    its = np.zeros(N, dtype=np.int8)
    # 1. every _STRIDE-th regular row (and each run's ends): corrected seed, full refinement
    key = regular & (np.arange(N) % _STRIDE == 0)
    edges = np.flatnonzero(np.diff(regular.astype(np.int8)))
    key[edges[regular[edges]]] = True
    key[edges[regular[edges + 1]] + 1] = True
    key[[0, -1]] = regular[[0, -1]]
    if key.any():
        ind = traj.indices[key]
        s, _ = C.corrected_seed(cal, T06[key], q_nom[key], ind[:, 0], ind[:, 1], ind[:, 2])
        qk, res_m[key], res_r[key], its[key] = C.refine(cal, T06[key], s, max_it=_MAX_IT)
        q[key] = q_nom[key] + wrap_to_pi(qk - q_nom[key])
    # 2. the other rows: the correction q - q_nom interpolated between key rows of the same
    # regular run (it varies smoothly there), the nominal row itself in singular windows
    rest = reached & ~key
    if rest.any():
        seed = q_nom[rest].copy()
        rows = np.flatnonzero(rest)
        kr = np.flatnonzero(key)
        if kr.size:
            inside = regular[rows]
            delta = q[kr] - q_nom[kr]
            for h in range(6):
                seed[inside, h] += np.interp(rows[inside], kr, delta[:, h])
        qr, res_m[rest], res_r[rest], its[rest] = C.refine(cal, T06[rest], seed, max_it=_MAX_IT)
        q[rest] = q_nom[rest] + wrap_to_pi(qr - q_nom[rest])
    _repair(cal, T06, q, res_m, res_r, its, reached, tol)
    # calibrated factors where they matter: near the singular windows (elsewhere they differ
    # from the nominal ones by the calibration, far from zero)
    P = traj.P.copy()
    near = reached & np.any(np.abs(traj.P) < np.maximum(4.0 * eps, _NEAR), axis=1)
    if near.any():
        P[near] = C.factors(cal, q[near])
    # how far the nominal solution puts the real TCP
    E = C.fk_components(cal, q_nom, tool)
    G = pose_components(np.asarray(T, dtype=float))
    D = E - G
    D *= D
    dp = np.sqrt(D[0, 3] + D[1, 3] + D[2, 3])
    dr = chordal_angle(D[:, :3].sum(axis=(0, 1)))
    pos, at_p = _max_at(dp, nominal_ok)
    rot, at_r = _max_at(dr, nominal_ok)
    nominal = {"position": pos, "orientation": rot, "position_row": at_p,
               "orientation_row": at_r}
    ok = (res_m <= C.IK_TOL_M) & (res_r <= C.IK_TOL_RAD)
    not_refined = np.flatnonzero(nominal_ok & ~ok)
    reason = np.where(ok, REASON_OK, traj.reason).astype(np.int8)  # reached by the real arm
    # the branch each row is on, on the calibrated arm: the signs of its factors (Sec. II-B),
    # the nominal row's index where a factor is within eps (undefined there)
    sgn_a2 = -1.0 if cal.robot.a2 < 0 else 1.0
    got = np.stack([np.sign(P[:, 2]) * sgn_a2, np.sign(P[:, 1]), np.sign(P[:, 0])], axis=1)
    got[np.abs(P[:, [2, 1, 0]]) < eps[[2, 1, 0]]] = 0
    got = got.astype(np.int8)
    indices = np.where(got != 0, got, traj.indices).astype(np.int8)
    mismatch = np.flatnonzero(np.any(indices != traj.indices, axis=1))
    counted = ok | nominal_ok
    residual = {"position": float(res_m[counted].max()) if counted.any() else 0.0,
                "orientation": float(res_r[counted].max()) if counted.any() else 0.0}
    dt = time.perf_counter() - t0
    notes = traj.notes + (f"calibrated arm ({cal.source}): {N - not_refined.size} of {N} rows "
                          "refined to 1e-12 m / 1e-12 rad on the calibrated FK",)
    new = replace(traj, q=q, P=P, reason=reason, indices=indices,
                  solve_seconds=traj.solve_seconds + dt, notes=notes)
    return CalibratedPath(new, nominal, not_refined, residual, mismatch, int(its.max(initial=0)),
                          dt)
