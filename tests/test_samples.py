"""The paper's sample paths in samples/: counts, CSV twins, and the wrist arc solved by IK."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from urik_cli import trajgen
from urik_cli.kinematics import classify, fk, ik, ik_branch
from urik_cli.paths import load_path, read_csv_path, read_yaml_path
from urik_cli.robots import get_robot
from urik_cli.rotations import rot_x, rot_z, rotation_angle

SAMPLES = Path(__file__).resolve().parents[1] / "samples"
UR5E = get_robot("ur5e")
COUNTS = {
    "wrist_arc": 1001,
    "peg_in_hole": 2501,
    "pick_and_place": 10505,
    "pick_and_place_corrected": 10505,
}


@pytest.mark.parametrize("name", sorted(COUNTS))
def test_sample_loads_with_the_stated_count(name: str) -> None:
    p = read_yaml_path(SAMPLES / f"{name}.yaml")
    assert len(p) == COUNTS[name]
    assert p.robot == "ur5e" and p.fc == 500.0 and p.t_given and p.notes == ()
    np.testing.assert_allclose(np.diff(p.t), 1 / 500.0, rtol=1e-9)
    assert np.all(np.isfinite(p.T))


@pytest.mark.parametrize("name", sorted(COUNTS))
def test_csv_twin_equals_yaml(name: str) -> None:
    y = read_yaml_path(SAMPLES / f"{name}.yaml")
    c = read_csv_path(SAMPLES / f"{name}.csv")
    assert len(c) == len(y) and c.t_given
    np.testing.assert_allclose(c.t, y.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c.T, y.T, rtol=0, atol=1e-12)
    assert float(np.max(rotation_angle(c.T[:, :3, :3], y.T[:, :3, :3]))) < 1e-12


def _split_csv(text: str) -> tuple[list[str], np.ndarray]:
    """Comment and header lines as text, the numeric body as an array."""
    lines = text.splitlines()
    n_head = next(n for n, line in enumerate(lines) if line.startswith("t,")) + 1
    body = np.array([[float(c) for c in line.split(",")] for line in lines[n_head:]])
    return lines[:n_head], body


# The sample CSVs hold the sampled poses at full precision, and the YAML sampler goes through
# numpy's sin/cos/tan/arccos, whose SIMD kernels round differently in the last ulp on different
# CPUs (AVX-512 vs AVX2 vs arm64 NEON). A committed CSV is therefore compared to a fresh one
# within a few ulp, never byte for byte; byte identity is asserted on one machine only.
_ULP_RTOL = 4 * np.finfo(float).eps  # 8.9e-16 relative: 4 ulp
_ULP_ATOL = 1e-15  # absolute floor for values near zero (metres, radians)


def test_make_csv_is_deterministic_and_current(tmp_path: Path) -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_csv", SAMPLES / "make_csv.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    for name in COUNTS:
        p = read_yaml_path(SAMPLES / f"{name}.yaml")
        text = mod.csv_text(p, f"{name}.yaml")
        assert text == mod.csv_text(p, f"{name}.yaml")  # same machine: same bytes
        head, body = _split_csv(text)
        head_c, body_c = _split_csv((SAMPLES / f"{name}.csv").read_text(encoding="utf-8"))
        assert head == head_c, name
        assert body.shape == body_c.shape, name
        close = np.isclose(body, body_c, rtol=_ULP_RTOL, atol=_ULP_ATOL)
        assert close.all(), (name, np.argwhere(~close)[:5].tolist(),
                             float(np.max(np.abs(body - body_c))))


def test_the_csv_comparison_tolerates_ulps_and_catches_a_real_change() -> None:
    """The tolerance above is a few ulp: an AVX2/AVX-512 difference passes, a 1e-12 edit or a
    changed row count does not."""
    _, body = _split_csv((SAMPLES / "wrist_arc.csv").read_text(encoding="utf-8"))
    ulps = np.nextafter(body, np.inf)
    assert np.isclose(ulps, body, rtol=_ULP_RTOL, atol=_ULP_ATOL).all()
    edited = body.copy()
    edited[500, 3] += 1e-12
    assert not np.isclose(edited, body, rtol=_ULP_RTOL, atol=_ULP_ATOL).all()


def test_peg_in_hole_geometry_and_tool_comment() -> None:
    p = load_path(SAMPLES / "peg_in_hole.yaml")
    np.testing.assert_allclose(p.positions[0], [-0.290, 0.204, 0.040])
    np.testing.assert_allclose(p.positions[-1], [-0.290, -0.344, 0.040], atol=1e-15)
    R = rot_x(math.pi / 2) @ rot_z(-math.pi / 2)
    np.testing.assert_allclose(p.T[:, :3, :3], np.broadcast_to(R, (2501, 3, 3)), atol=1e-15)
    np.testing.assert_allclose(p.tool[:3, 3], [0, 0, 0.051])
    assert p.start == {"indices": [1, -1, 1]}
    assert "# tool offset 0.051 m along z6: solve with --tool 0,0,0.051" in (
        SAMPLES / "peg_in_hole.csv").read_text().splitlines()
    # the path crosses the wrist singularity on the start branch: P2 changes sign
    q, P, reason = ik_branch(UR5E, p.T @ np.linalg.inv(p.tool), 1, -1, 1)
    assert np.all(reason == 0)
    assert classify(UR5E, q[0]).tolist() == [1, -1, 1]


def test_pick_and_place_as_printed_and_corrected() -> None:
    pr = read_yaml_path(SAMPLES / "pick_and_place.yaml")
    pc = read_yaml_path(SAMPLES / "pick_and_place_corrected.yaml")
    assert pr.start == pc.start == {"indices": [-1, 1, 1]} and pr.tool is None
    # waypoints, each held for one repeated sample at the segment boundaries
    b = [0, 2500, 2501, 4001, 4002, 6502, 6503, 8003, 8004, 10504]
    np.testing.assert_allclose(pr.positions[b[0]], [0.5, 0.3, 0.7])
    np.testing.assert_allclose(pr.positions[b[1:5]], [[0.133, 0.2, 0.563]] * 4, atol=1e-15)
    np.testing.assert_allclose(pr.positions[b[5:9]], [[0.133, -0.4, 0.563]] * 4, atol=1e-15)
    np.testing.assert_allclose(pr.positions[-1], [-0.2, -0.6, 0.02], atol=1e-15)
    # line 1: z6 from B2 to A2 (footnote 5); line 3: z6 along the travel
    a, bb = np.array([0.5, 0.3, 0.7]), np.array([0.133, 0.2, 0.563])
    np.testing.assert_allclose(pr.T[0, :3, 2], (a - bb) / np.linalg.norm(a - bb), atol=1e-15)
    d, e = np.array([0.133, -0.4, 0.563]), np.array([-0.2, -0.6, 0.02])
    np.testing.assert_allclose(pr.T[-1, :3, 2], (e - d) / np.linalg.norm(e - d), atol=1e-15)
    # the two central triples are the same rotation, so the central lines agree in orientation
    assert float(np.max(rotation_angle(pr.T[4002:6503, :3, :3], pc.T[4002:6503, :3, :3]))) < 1e-12
    # correction 1: ~50 samples of the printed central line are unreachable on every branch
    bad_r = (~ik(UR5E, pr.T).valid).all(axis=1)
    bad_c = (~ik(UR5E, pc.T).valid).any(axis=1)
    assert 40 <= int(bad_r.sum()) <= 60 and np.all(np.flatnonzero(bad_r) > 4002)
    assert not bad_c.any()
    # correction 2: the second reorientation on branch (1, 1, 1) asks q4 for > pi rad/s as printed
    def q4_rate(p):  # noqa: ANN001, ANN202
        q, _, _ = ik_branch(UR5E, p.T[6503:8004], 1, 1, 1)
        return float(np.max(np.abs(np.diff(np.unwrap(q[:, 3]))))) * 500.0

    assert q4_rate(pr) > math.pi and q4_rate(pc) < 1.0


def test_wrist_arc_gives_q5_from_pi3_to_minus_pi3() -> None:
    p = read_yaml_path(SAMPLES / "wrist_arc.yaml")
    q0 = np.array([0, -math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 3, math.pi / 4])
    np.testing.assert_allclose(p.T[0], fk(UR5E, q0), atol=1e-15)
    assert p.start == {"indices": classify(UR5E, q0).tolist()} == {"indices": [1, 1, 1]}
    # O6 stays at distance d6 from O5
    o5 = np.array([-0.4919, -0.1333, 0.5875])
    np.testing.assert_allclose(np.linalg.norm(p.positions - o5, axis=1), UR5E.d6, rtol=1e-12)
    # solved on its branch: j = 1 up to the singular sample 500, j = -1 from there
    half = 500
    qa, _, ra = ik_branch(UR5E, p.T[: half + 1], 1, 1, 1)
    qb, _, rb = ik_branch(UR5E, p.T[half:], 1, -1, 1)
    assert np.all(ra == 0) and np.all(rb == 0)
    q = np.concatenate([qa, qb[1:]])
    s = trajgen.law_samples("cubic", 1000, include_start=True)
    np.testing.assert_allclose(q[:, 4], math.pi / 3 - 2 * math.pi / 3 * s, atol=1e-12)
    assert abs(q[half, 4]) < 1e-12  # a sample exactly on the wrist singularity
    # every other joint still, except at the exact singular sample, where q6 (and with it
    # q2..q4 of the 4-bar) is free and eq. (8) returns rounding noise: the 4-bar step's job
    others = np.delete(q[:, [0, 1, 2, 3, 5]], half, axis=0)
    np.testing.assert_allclose(others, np.broadcast_to(q0[[0, 1, 2, 3, 5]], others.shape),
                               atol=1e-9)
    # keeping j = 1 past the singularity instead makes q2, q3, q4, q6 jump (Fig. 8(c))
    qj, _, _ = ik_branch(UR5E, p.T, 1, 1, 1)
    assert float(np.max(np.abs(qj[-1, [1, 2, 3, 5]] - q0[[1, 2, 3, 5]]))) > 0.5


@pytest.mark.parametrize("name", sorted(COUNTS))
@pytest.mark.parametrize("strategy,select", [("switch", "predicted"), ("switch", "previous"),
                                             ("nearest", "predicted"), ("fixed", "predicted")])
def test_fast_solver_equals_the_per_pose_oracle_on_the_sample(name: str, strategy: str,
                                                              select: str) -> None:
    """Every row of the vectorised `solve` equals the per-pose `solve_reference` on the
    paper's paths (singular windows, branch switches, the 4-bar, unreachable poses)."""
    from urik_cli.solver import SolveOptions, solve, solve_reference
    from urik_cli.tolerances import epsilon

    pp = read_yaml_path(SAMPLES / f"{name}.yaml")
    robot = get_robot(pp.robot or "ur5e")
    indices, q0, _ = pp.start_posture()
    o = SolveOptions(tol=epsilon(robot, pp.fc or 500.0), strategy=strategy, select=select,
                     start_indices=indices, start_q=q0)
    a, b = solve(robot, pp.T, o, pp.tool), solve_reference(robot, pp.T, o, pp.tool)
    assert np.array_equal(a.indices, b.indices)
    assert np.array_equal(a.reason, b.reason) and np.array_equal(a.fourbar, b.fourbar)
    assert np.abs(a.q - b.q).max() <= 1e-12
    assert np.abs(a.P - b.P).max() <= 1e-12
    if strategy != "fixed":
        assert (np.abs(a.P) < np.asarray(o.tol.eps)).any()  # the path does enter a window
