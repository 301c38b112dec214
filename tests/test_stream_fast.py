"""The online stream's fast path (`urik_cli.stream_fast` and the quiet-row shortcut of
`stream.Streamer`) equals the general per-row forms it stands for, bit for bit: `RegularIK` is
`kinematics.ik_one` wherever it answers (and answers only where ik_one's row is regular), the
cell reader is `paths.parse_cells`, the row text is `report.joints_csv_row`, and a quiet row
(`StreamGate.passes` + `_Events.quiet`) gets the event cell and gate verdict of `EventRow.push`
+ `StreamGate.check`."""

from __future__ import annotations

import math

import numpy as np
import pytest

from urik_cli.errors import PathFileError
from urik_cli.kinematics import _NP_FLOATS, BRANCHES, REASON_OK, fk, ik_one
from urik_cli.paths import FAR_LIMIT, MAX_ROTVEC, parse_cells, parse_header, pose_of_cells
from urik_cli.report import EventRow, joints_csv_row
from urik_cli.robots import get_robot
from urik_cli.solver import is_regular
from urik_cli.stream import StreamGate, StreamStopped, _Events
from urik_cli.stream_fast import NEAR, PoseRows, RegularIK, cell_values, row_text
from urik_cli.tolerances import STEP_MARGIN, epsilon

try:
    from .test_double_singularity import singular_joints
    from .test_stream_rows import _on_one_set
except ImportError:  # pragma: no cover - rootdir layout
    from test_double_singularity import singular_joints
    from test_stream_rows import _on_one_set

NEAR_ = 0.05  # `OnlineSolver`'s near for these robots


def _bits(x) -> np.ndarray:
    return np.asarray(x, dtype=float).view(np.int64)


def _poses(robot, rng) -> np.ndarray:
    """Random poses, and poses on and 1e-12..1e-1 from each singular set and their crossings."""
    qs = [rng.uniform(-math.pi, math.pi, 6) for _ in range(300)]
    for combo in ("w", "s", "e", "ws", "we", "se", "wse"):
        for d in (0.0, 1e-12, 1e-6, 1e-2, 0.04, 0.06, 0.1):
            for _ in range(3):
                q = singular_joints(robot, combo, rng) if len(combo) > 1 else \
                    _on_one_set(robot, combo, rng)
                u = rng.normal(size=6)
                qs.append(q + d * u / np.linalg.norm(u))
    return fk(robot, np.array(qs))


@pytest.mark.parametrize("name", ["ur3", "ur5e", "ur10e"])
def test_regular_ik_is_ik_one_where_it_answers(name):
    """As `OnlineSolver.step_regular` runs them: by math's functions with bounds ``near``, and
    where a factor is below (`NEAR`) by numpy's with bounds eps_n. Where it answers, ik_one
    gives the same joints and factors bit for bit, reason ok, the regular test passes; it
    declines no pose ik_one solves regular except where its math pass raised or clamped
    (then ik_one's answer comes from its numpy pass, and the general way takes it)."""
    robot = get_robot(name)
    eps = tuple(epsilon(robot, 500.0).eps)
    fast, fast_np = RegularIK(robot, (NEAR_,) * 3), RegularIK(robot, eps, _NP_FLOATS)
    answered = by_numpy = declined = 0
    for T in _poses(robot, np.random.default_rng(11)):
        E = T[:3].tolist()
        for b in range(8):
            i, j, k = (int(v) for v in BRANCHES[b])
            got = fast(E, i, j, k)
            if got is NEAR:
                got = fast_np(E, i, j, k)
                by_numpy += got not in (None, NEAR)
            one = ik_one(robot, T, i, j, k, near=NEAR_)
            regular = one is not None and is_regular(one[1], one[2], eps)
            if got is None or got is NEAR:
                declined += regular
                continue
            answered += 1
            assert regular and one[2] == REASON_OK
            assert np.array_equal(_bits(got[0]), _bits(one[0]))
            assert np.array_equal(_bits(got[1]), _bits(one[1]))
    assert answered > 1000 and by_numpy > 50
    assert declined <= answered // 200


@pytest.mark.parametrize("name", ["ur3", "ur10e"])
def test_regular_ik_is_the_typed_closed_form(name):
    """Where `RegularIK` answers, its joints and factors are the fields of `kinematics._ik_terms`'
    typed result (`IKTerms`) on the same floats with the same functions (math's at bounds
    ``near``, numpy's at eps_n), bit for bit: ``q`` wrapped, ``P``; the reason masks all
    clear, the 2R within reach and no refit (`_refit_rows`): the closed form is final."""
    from urik_cli.angles import wrap_angle
    from urik_cli.kinematics import _SCALAR, IKTerms, _ik_terms, _reason, _refit_rows

    robot = get_robot(name)
    eps = tuple(epsilon(robot, 500.0).eps)
    passes = ((RegularIK(robot, (NEAR_,) * 3), _SCALAR), (RegularIK(robot, eps, _NP_FLOATS),
                                                         _NP_FLOATS))
    answered = 0
    for T in _poses(robot, np.random.default_rng(17)):
        E = T[:3].tolist()
        for b in range(8):
            i, j, k = (float(v) for v in BRANCHES[b])
            for fast, xp in passes:
                got = fast(E, i, j, k)
                if got is NEAR:
                    continue
                if got is not None:
                    e = _ik_terms(robot, E, i, j, k, None, False, xp=xp)
                    assert isinstance(e, IKTerms) and e.c is None and e.s is None
                    assert not (e.bad_sh or e.bad_wr or e.bad_el) and e.el_margin >= 0.0
                    reason = int(_reason(e, _SCALAR))
                    assert reason == REASON_OK and not _refit_rows(e, reason)
                    assert np.array_equal(_bits(got[0]), _bits([wrap_angle(x) for x in e.q]))
                    assert np.array_equal(_bits(got[1]), _bits(e.P))
                    answered += 1
                break
    assert answered > 1000


@pytest.mark.parametrize("name", ["ur3", "ur5e", "ur10e"])
def test_regular_ik_by_numpy_on_all_branches_is_ik_all(name):
    """`OnlineSolver._numpy_step`'s 8 rows of a pose where every branch's closed form is final:
    `RegularIK.rows8` by numpy's functions (bounds 0) gives each branch's answer and
    `ik_all`'s joints and factors bit for bit, reason ok on each, on and next to the singular
    sets and their crossings; it declines only where some branch does."""
    from urik_cli.kinematics import ik_all

    robot = get_robot(name)
    fast = RegularIK(robot, (0.0, 0.0, 0.0), _NP_FLOATS)
    poses = taken = 0
    for T in _poses(robot, np.random.default_rng(13)):
        E = T[:3].tolist()
        each = [fast(E, *map(int, b)) for b in BRANCHES]
        rows = fast.rows8(E)
        poses += 1
        if rows is None:
            assert not all(type(r) is tuple for r in each)
            continue
        assert np.array_equal(_bits([r[0] for r in rows]), _bits([r[0] for r in each]))
        assert np.array_equal(_bits([r[1] for r in rows]), _bits([r[1] for r in each]))
        taken += 1
        q8, P8, r8 = ik_all(robot, T[None])
        assert (r8[0] == REASON_OK).all()
        assert np.array_equal(_bits([r[0] for r in rows]), _bits(q8[0]))
        assert np.array_equal(_bits([r[1] for r in rows]), _bits(P8[0]))
    assert taken > poses // 4


def test_regular_ik_declines_out_of_reach_and_non_finite_poses():
    robot = get_robot("ur5e")
    fast = RegularIK(robot, (NEAR_,) * 3)
    T = fk(robot, np.array([0.3, -1.0, 1.2, 0.4, 1.1, 0.2]))
    E = T[:3].tolist()
    assert fast(E, 1, 1, 1) is not None or fast(E, -1, 1, 1) is not None
    far = [row[:] for row in E]
    far[0][3] += 5.0  # out of the elbow's reach
    assert all(fast(far, *map(int, b)) is None for b in BRANCHES)
    on_axis = [row[:3] + [0.0] for row in E]  # wrist centre next to the base axis
    assert all(fast(on_axis, *map(int, b)) is None for b in BRANCHES)
    bad = [row[:] for row in E]
    bad[2][3] = math.nan
    assert all(fast(bad, *map(int, b)) is None for b in BRANCHES)


_NAMES = ["t", "x", "y", "z", "rx", "ry", "rz"]


@pytest.mark.parametrize("delim", [",", ";", "\t", None])
def test_cell_values_is_parse_cells_or_declines(delim):
    rng = np.random.default_rng(6)
    sep = " " if delim is None else delim
    forms = [repr, lambda v: f"{v:.3e}", lambda v: f"{v:+.6f}", lambda v: f" {v:g} ",
             lambda v: f"{v:.0f}.", lambda v: "nan", lambda v: "-inf", lambda v: "Infinity",
             lambda v: f'"{v!r}"', lambda v: "1_000", lambda v: "\uff10.5", lambda v: "",
             lambda v: "0x10", lambda v: "1,5", lambda v: "abc", lambda v: "1e", lambda v: ".5"]
    taken = 0
    for n in range(3000):
        vals = (rng.normal(size=7) * 10.0 ** rng.integers(-8, 4, 7)).tolist()
        cells = [forms[rng.integers(len(forms))](v) if rng.random() < 0.2 else repr(v)
                 for v in vals]
        if n % 50 == 0:
            cells = cells[:-1]  # one cell short
        line = sep.join(cells).strip()
        got = cell_values(line, 7, delim)
        try:
            want = parse_cells(line, _NAMES, delim, "<t>:1")
        except PathFileError:
            assert got is None
            continue
        if got is not None:
            taken += 1
            assert np.array_equal(_bits(got), _bits(want))
    assert taken > 1000


@pytest.mark.parametrize("header", ["t,x,y,z,rx,ry,rz", "rz,ry,rx,z,y,x", "x,y,z,qx,qy,qz,qw"])
@pytest.mark.parametrize("units, angles", [("m", "rad"), ("mm", "deg")])
def test_pose_rows_is_pose_of_cells(header, units, angles):
    h = parse_header(header, "<t>:1", strict=True)
    rows = PoseRows(h.idx, h.form, units, angles)
    rng = np.random.default_rng(12)
    pscale = 1000.0 if units == "mm" else 1.0
    ascale = 180.0 / math.pi if angles == "deg" else 1.0
    answered = 0
    for n in range(600):
        vals = (rng.normal(size=len(h.names)) * rng.choice([1e-9, 1e-3, 1.0, 3.0])).tolist()
        for c, name in enumerate(h.names):
            vals[c] *= pscale if name in "xyz" else ascale if name.startswith("r") else 1.0
        c = int(rng.integers(len(vals)))
        vals[c] = [vals[c], math.nan, -math.inf, 0.51 * MAX_ROTVEC * ascale,
                   0.3 * FAR_LIMIT * pscale, -0.0][n % 6]
        want = pose_of_cells(vals, h.idx, h.form, units, angles)
        got = rows(vals)
        assert (got is None) == (want is None)
        if got is not None:
            answered += 1
            assert np.array_equal(_bits(got), _bits(want[:3]))
    assert answered > 200 or h.form != "rotvec"


def test_row_text_is_joints_csv_row():
    rng = np.random.default_rng(4)
    for n in range(500):
        t = float(rng.uniform(0, 100)) * 10.0 ** int(rng.integers(-3, 3))
        q = (rng.normal(size=6) * 10.0 ** rng.integers(-17, 2, 6)).tolist()
        P = tuple((rng.normal(size=3) * 10.0 ** rng.integers(-17, 1, 3)).tolist())
        if n % 7 == 0:
            q[n % 6] = -0.0
        ind = tuple(int(v) for v in BRANCHES[n % 8])
        ev = ["", "fourbar", "singular_enter|branch_switch"][n % 3]
        assert row_text(n * 997, t, q, ind, P, ev) + "\n" == joints_csv_row(
            n * 997, t, q, ind, list(P), ev)


def _verdict(gate: StreamGate, n, q, ev, reason):
    try:
        gate.check(n, q, ev, reason, "<t>")
    except StreamStopped as e:
        return str(e)
    return None


@pytest.mark.parametrize("seed", range(6))
def test_quiet_rows_get_push_and_check_verdicts(seed):
    """Two streams of rows through the events and the gate, one as `Streamer` runs them (the
    quiet shortcut where it applies), one by `EventRow.push` + `StreamGate.check` only: the
    same event cells, the same stop, at the same row."""
    robot = get_robot("ur5e")
    rng = np.random.default_rng(seed)
    fc = 500.0
    bound = np.asarray(robot.speeds) / fc * (1.0 + STEP_MARGIN)  # (the gate's step bound)
    eps = (0.05, 0.04, 0.03)
    N = 600
    acc = rng.normal(size=(N, 6)) * 3e-6  # within qddot_max / fc^2 ~ 1.3e-5 rad per step^2
    acc[0] = 0.0
    q = np.cumsum(np.cumsum(acc, axis=0), axis=0) + rng.uniform(-1, 1, 6)
    late = int(rng.integers(N // 2, N))
    q[late:, seed % 6] += [0.0, 1e-3, 2e-2, 8.0, -9.0, 0.0][seed]  # accel, jump, limits, none
    P = rng.uniform(0.2, 1, (N, 3)) * rng.choice([-1.0, 1.0], (N, 3))
    for _ in range(4):  # runs through the windows
        a = int(rng.integers(0, N - 40))
        P[a:a + int(rng.integers(1, 40)), rng.integers(3)] *= 0.01
    ind = np.ones((N, 3), dtype=int)
    ind[rng.integers(N):, rng.integers(3)] = -1  # a branch switch
    reason = np.zeros(N, dtype=int)
    if seed == 5:
        reason[late] = 3  # unreachable
    fb = rng.random(N) < 0.01
    fast_ev, slow_ev = _Events(eps, bound, robot.lower, robot.upper), EventRow(
        eps, bound, robot.lower, robot.upper)
    fast_gate, slow_gate = (StreamGate(robot, fc, np.asarray(robot.speeds)) for _ in range(2))
    quiet = general = 0
    for n in range(N):
        qn, Pn, ij = q[n].tolist(), P[n].tolist(), tuple(int(v) for v in ind[n])
        r, f = int(reason[n]), bool(fb[n])
        slow_cell = slow_ev.push(qn, Pn, ij, r, f)
        slow = _verdict(slow_gate, n, qn, slow_cell, r)
        dq = fast_gate.passes(qn) if r == REASON_OK and not f else None
        if dq is not None and fast_ev.quiet(qn, dq, Pn, ij):
            fast_gate.accept(qn, dq)
            quiet += 1
            assert slow_cell == "" and slow is None
        else:
            general += 1
            assert fast_ev.push(qn, Pn, ij, r, f) == slow_cell
            assert _verdict(fast_gate, n, qn, slow_cell, r) == slow
        if slow is not None:
            break
    assert quiet > 200 and general > 5
