"""Units that the numbers alone cannot tell apart (issue 16): degrees that stay below 2 pi read
as radians, and --base given in metres with --units mm. Each check must refuse the mistake and
never a real file: tried on every sample and on the battery's forms (`user_file_forms`). CLI
runs piped at COLUMNS=80."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli
from user_file_forms import _T, BASES, MODELS, _pose, joint_path, refs

from urik_cli.errors import OptionError, PathFileError
from urik_cli.kinematics import fk
from urik_cli.paths import check_base_units, load_path, pose_rows, reach_bound
from urik_cli.paths.csvfile import _round_angles
from urik_cli.robots import get_robot

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _columns(monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")


def _rows(model="ur5e") -> np.ndarray:
    return pose_rows(fk(get_robot(model), joint_path(model)[0]))


def _csv(tmp_path, rows, t=None, head="t,x,y,z,rx,ry,rz", name="p.csv") -> Path:
    t = np.arange(rows.shape[0]) / 500.0 if t is None else t
    f = tmp_path / name
    f.write_text(head + "\n" + "\n".join(",".join(repr(float(v)) for v in [tt, *r])
                                         for tt, r in zip(t, rows)) + "\n", encoding="utf-8")
    return f


@pytest.mark.parametrize("tilts", [[0, 0.5, 1, 1.5, 2, 2.5, 3], [0, 1, 2, 3, 4, 5, 6],
                                   [-5, -2.5, 0, 2.5, 5, 5, 5]])
def test_round_degrees_below_two_pi_are_refused(tmp_path, tilts):
    rows = _rows()[: len(tilts)].copy()
    rows[:, 3:] = 0.0
    rows[:, 4] = tilts
    f = _csv(tmp_path, rows)
    with pytest.raises(PathFileError, match="whole or half number") as e:
        load_path(f)
    assert "angles deg" in str(e.value)
    got = load_path(f, angles="deg")  # the fix works ...
    np.testing.assert_allclose(np.degrees(np.arccos(got.T[-1, 2, 2])), abs(tilts[-1]),
                               atol=1e-9)
    head = "t,x,y,z,rx [rad],ry [rad],rz [rad]"  # ... and so does saying they are radians
    assert len(load_path(_csv(tmp_path, rows, head=head, name="r.csv"))) == len(tilts)


@pytest.mark.parametrize("values", [[0, 0, 0], [0, 0.5, 0.5], [0, 1.57, 3.1416],
                                    [3.14159, 0, 0], [0, 0.25, 0.75]])
def test_radians_that_are_not_round_degrees_pass(values):
    """Identity, half-radian steps below ROUND_ANGLE_MIN, pi approximations: not refused."""
    o = np.array([values, values[::-1], values], dtype=float)
    assert _round_angles(o) is None


def test_the_round_rule_refuses_no_sample_and_no_reference_file(tmp_path):
    """Every sample CSV and every plain reference CSV of the battery (each model) reads; the
    battery itself (test_user_battery) solves every other form through it. Rotation vectors
    rounded to the 3 decimals a pendant shows are not refused either."""
    for f in sorted((ROOT / "samples").glob("*.csv")):
        assert len(load_path(f)) > 0, f
    for model in MODELS:
        for name, text in refs(model).items():
            f = tmp_path / f"{model}_{name}"
            f.write_text(text, encoding="utf-8")
            assert len(load_path(f)) > 0, f
        assert _round_angles(np.round(_rows(model)[:, 3:], 3)) is None


@pytest.mark.parametrize("mount", ["wall", "ceiling", "far-cell"])
def test_base_in_metres_with_units_mm_is_refused_with_the_fix(tmp_path, capsys, mount):
    """A world-frame path in mm and --base typed in metres with --units mm: refused (exit 2,
    nothing written) naming --base, --units and the millimetre value to give."""
    b = BASES[mount]
    W = pose_rows(_pose(b) @ _T(_rows()))
    W = np.column_stack([W[:, :3] * 1000.0, np.degrees(W[:, 3:])])
    f = _csv(tmp_path, W)
    base = ",".join(repr(float(v)) for v in [*b[:3], *np.degrees(b[3:])])
    code, _, err = run_cli(["solve", f, "--out", tmp_path / "o", "-q", "--units", "mm",
                            "--angles", "deg", "--base", base], capsys)
    assert code == 2 and not (tmp_path / "o").exists()
    assert "--base is read in --units (mm): did you give metres?" in err
    assert f"{b[0] * 1000:g}" in err
    mm = ",".join(repr(float(v)) for v in [*np.asarray(b[:3]) * 1000.0, *np.degrees(b[3:])])
    code, _, err = run_cli(["solve", f, "--out", tmp_path / "o2", "-q", "--units", "mm",
                            "--angles", "deg", "--base", mm], capsys)
    assert code == 0 and "did you give metres" not in err, err


def test_base_rule_refuses_only_what_cannot_succeed():
    """The refusal needs a pose beyond the arm's outer bound (the run would fail anyway) and
    the path within it once the base is read as metres; a tiny base with the path within reach
    either way is only warned; metres, a zero base and a real mm base pass."""
    r = get_robot("ur5e")
    reach = reach_bound(r)
    assert reach >= max(np.linalg.norm(fk(r, np.random.default_rng(1).uniform(
        -math.pi, math.pi, (2000, 6)))[:, :3, 3], axis=1))
    T = _T(_rows())
    b = np.array([1.2, 0.35, 2.4])
    Tw = _pose([*b, math.pi, 0, 0]) @ T
    with pytest.raises(OptionError, match="did you give metres"):
        check_base_units(Tw, (*(b / 1000), 0, 0, 0), "mm", reach)
    assert check_base_units(Tw, (*b, 0, 0, 0), "mm", reach) == ""      # a real mm base
    assert check_base_units(Tw, (*(b / 1000), 0, 0, 0), "m", reach) == ""  # metres: no rule
    assert check_base_units(T, (0, 0, 0, 0, 0, math.pi), "mm", reach) == ""  # rotation only
    small = np.array([0.3, 0.0, 0.1])
    Ts = _pose([*small, 0, 0, 0]) @ T
    w = check_base_units(Ts, (*(small / 1000), 0, 0, 0), "mm", reach)
    assert "did you give metres?" in w and "300, 0, 100 mm" not in w and "0.3, 0, 0.1 mm" in w
