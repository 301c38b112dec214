"""The online stream's per-row forms equal the batch forms they evaluate in plain floats:
`rotations.rotvec_to_rows` vs `rotvec_to_matrix`, `paths.pose_of_cells` vs `_build_path`
(bit for bit), and `pose_of_cells` leaves every row near a refusal to `_build_path`."""

from __future__ import annotations

import math

import numpy as np
import pytest

from urik_cli.errors import PathFileError
from urik_cli.paths import FAR_LIMIT, MAX_ROTVEC, _build_path, _Lines, _parse_header, pose_of_cells
from urik_cli.rotations import rotvec_to_matrix, rotvec_to_rows


def test_rotvec_rows_are_the_batch_matrices_bit_for_bit():
    rng = np.random.default_rng(3)
    v = np.concatenate([rng.normal(size=(3000, 3)) * 2.0, rng.normal(size=(300, 3)) * 1e-7,
                        rng.uniform(-1, 1, size=(300, 3)) * 3e-7, np.zeros((1, 3)),
                        [[math.pi, 0.0, 0.0], [0.0, 0.0, -math.pi]]])
    R = rotvec_to_matrix(v)
    S = np.array([rotvec_to_rows(*(float(c) for c in x)) for x in v])
    assert np.array_equal(R, S)


def _batch(vals, header, units, angles):
    delim, names, idx, form = _parse_header(header, "<t>:1")
    return _build_path(np.array([vals]), names, idx, form, _Lines("", 0, 2, 1, [2]), "<t>",
                       units, angles, 500.0).T[0], idx, form


@pytest.mark.parametrize("units, angles", [("m", "rad"), ("mm", "deg")])
def test_pose_of_cells_is_build_path_bit_for_bit(units, angles):
    rng = np.random.default_rng(5)
    header = "t,x,y,z,rx,ry,rz"
    pscale = 1000.0 if units == "mm" else 1.0
    ascale = 180.0 / math.pi if angles == "deg" else 1.0
    for _ in range(500):
        vals = [float(rng.uniform(0, 9)), *(rng.normal(size=3) * 0.5 * pscale).tolist(),
                *(rng.normal(size=3) * rng.choice([1e-9, 1e-3, 1.0, 3.0]) * ascale).tolist()]
        T, idx, form = _batch(vals, header, units, angles)
        S = pose_of_cells(vals, idx, form, units, angles)
        assert S is not None and np.array_equal(np.array(S), T)


def test_pose_of_cells_defers_near_every_refusal():
    header = "x,y,z,rx,ry,rz"
    _, _, idx, form = _parse_header(header, "<t>:1")
    for vals, refused in (([0.1, 0.2, 0.3, math.nan, 0.0, 0.0], True),
                          ([0.1, 0.2, math.inf, 0.0, 0.0, 0.0], True),
                          ([0.1, 0.2, 0.3, MAX_ROTVEC, 0.0, 0.0], False),  # at the limit
                          ([0.1, 0.2, 0.3, MAX_ROTVEC * 1.001, 0.0, 0.0], True),
                          ([FAR_LIMIT, 0.0, 0.0, 0.0, 0.0, 0.0], False),
                          ([FAR_LIMIT * 1.001, 0.0, 0.0, 0.0, 0.0, 0.0], True)):
        assert pose_of_cells(vals, idx, form, "m", "rad") is None
        if refused:
            with pytest.raises(PathFileError):
                _batch(vals, header, "m", "rad")
        else:
            _batch(vals, header, "m", "rad")
    _, _, qidx, qform = _parse_header("x,y,z,qx,qy,qz,qw", "<t>:1")
    assert pose_of_cells([0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0], qidx, qform, "m", "rad") is None


def test_event_row_is_event_masks_row_by_row():
    """`report.EventRow` (the stream's per-row events) gives `event_masks`' cells on random
    trajectories that enter and leave windows, switch branches, jump, run over the speed bound
    and leave the joint limits."""
    from urik_cli.report import EventRow, event_cells, event_masks

    rng = np.random.default_rng(9)
    eps = np.array([0.05, 0.04, 0.03])
    bound = np.full(6, 0.02)
    lower, upper = np.full(6, -2.0), np.full(6, 2.0)
    seen = set()
    for _ in range(40):
        N = 200
        steps = rng.normal(size=(N, 6)) * 0.01
        steps[rng.random((N, 6)) < 0.03] *= rng.choice([3.0, 30.0])
        q = np.cumsum(steps, axis=0) + rng.uniform(-1.9, 1.9, 6)
        P = rng.uniform(-1, 1, (N, 3)) * rng.choice([0.04, 1.0], (N, 1))
        ind = np.where(rng.random((N, 3)) < 0.02, -1, 1).astype(np.int8)
        reason = np.where(rng.random(N) < 0.02, 3, 0)
        fb = rng.random(N) < 0.05
        cells = event_cells(event_masks(P, ind, reason, fb, q, eps, bound, lower, upper))
        er = EventRow(eps, bound, lower, upper)
        got = [er.push(q[n].tolist(), P[n].tolist(), tuple(int(v) for v in ind[n]),
                       int(reason[n]), bool(fb[n])) for n in range(N)]
        assert got == cells
        seen.update(k for c in cells for k in c.split("|") if k)
    assert seen == {"singular_enter", "singular_leave", "branch_switch", "fourbar",
                    "unreachable", "jump", "speed_limit", "joint_limit"}


def test_joints_csv_row_is_joints_csv_rows():
    from urik_cli.kinematics import BRANCHES
    from urik_cli.report import joints_csv_row, joints_csv_rows

    rng = np.random.default_rng(4)
    for n in range(300):
        t = float(rng.uniform(0, 100)) * 10.0 ** int(rng.integers(-3, 3))
        q = (rng.normal(size=6) * 10.0 ** rng.integers(-17, 2, 6)).tolist()
        P = (rng.normal(size=3) * 10.0 ** rng.integers(-17, 1, 3)).tolist()
        ind = tuple(int(v) for v in BRANCHES[n % 8])
        ev = ["", "fourbar", "singular_enter|branch_switch"][n % 3]
        assert joints_csv_row(n, t, q, ind, P, ev) == joints_csv_rows(
            n, np.array([t]), np.array([q]), np.array([ind]), np.array([P]), [ev])
