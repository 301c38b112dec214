"""Robot models: built-in DH tables and speeds (UR-FACTS.md), lookup, custom YAML robots."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from urik_cli.errors import RobotError
from urik_cli.robots import BUILTIN, HOME_Q, Robot, get_robot, load_robot_file, robot_names

try:  # helpers live in tests/conftest.py (package or rootdir-style test layout)
    from .conftest import ROBOT_NAMES
except ImportError:
    from conftest import ROBOT_NAMES

# Nominal DH values as printed in UR-FACTS.md (d1, a2, a3, d4, d5, d6), typed in independently
# of robots.py.
DH_TABLE = {
    "ur3": (0.1519, -0.24365, -0.21325, 0.11235, 0.08535, 0.0819),
    "ur5": (0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823),
    "ur10": (0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922),
    "ur3e": (0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921),
    "ur5e": (0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996),
    "ur7e": (0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996),
    "ur10e": (0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655),
    "ur12e": (0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655),
    "ur16e": (0.1807, -0.4784, -0.36, 0.17415, 0.11985, 0.11655),
    "ur15": (0.2186, -0.6475, -0.5164, 0.1824, 0.1361, 0.1434),
    "ur18": (0.2186, -0.475, -0.3389, 0.1824, 0.1361, 0.1434),
    "ur20": (0.2363, -0.8620, -0.7287, 0.2010, 0.1593, 0.1543),
    "ur30": (0.2363, -0.6370, -0.5037, 0.2010, 0.1593, 0.1543),
}

# Maximum joint speeds in deg/s (base -> wrist 3), UR-FACTS.md.
SPEED_DEG = {
    **dict.fromkeys(("ur3", "ur3e"), (180, 180, 180, 360, 360, 360)),
    **dict.fromkeys(("ur5", "ur5e", "ur7e"), (180,) * 6),
    **dict.fromkeys(("ur10", "ur10e", "ur12e", "ur16e"), (120, 120, 180, 180, 180, 180)),
    **dict.fromkeys(("ur20", "ur30"), (120, 120, 150, 210, 210, 210)),
}


def test_builtin_set_is_exactly_the_named_models():
    assert set(BUILTIN) == set(ROBOT_NAMES)
    assert set(robot_names()) == set(ROBOT_NAMES)
    for name in ROBOT_NAMES:
        assert get_robot(name).name == name


def test_ur5e_matches_the_paper_exactly():
    r = get_robot("ur5e")
    assert (r.a2, r.a3, r.d1, r.d4, r.d5, r.d6) == (-0.4250, -0.3922, 0.1625, 0.1333, 0.0997,
                                                    0.0996)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_dh_values_match_ur_facts(name):
    r = get_robot(name)
    assert (r.d1, r.a2, r.a3, r.d4, r.d5, r.d6) == DH_TABLE[name]
    np.testing.assert_array_equal(r.dh_a, [0, r.a2, r.a3, 0, 0, 0])
    np.testing.assert_array_equal(r.dh_d, [r.d1, 0, 0, r.d4, r.d5, r.d6])
    np.testing.assert_allclose(r.dh_alpha, [math.pi / 2, 0, 0, math.pi / 2, -math.pi / 2, 0])


@pytest.mark.parametrize("name", sorted(SPEED_DEG))
def test_speeds_match_ur_facts(name):
    np.testing.assert_allclose(get_robot(name).speeds, np.radians(SPEED_DEG[name]), rtol=1e-15)


def test_ur5e_speed_is_pi_on_every_joint():
    np.testing.assert_allclose(get_robot("ur5e").speeds, [math.pi] * 6, rtol=1e-15)


@pytest.mark.parametrize("name", ["ur15", "ur18"])
def test_unpublished_speeds_are_the_slowest_ur_speed(name):
    # No public limits: the conservative 120 deg/s must not exceed any published UR joint speed.
    slowest = min(min(v) for v in SPEED_DEG.values())
    np.testing.assert_allclose(get_robot(name).speeds, np.radians([slowest] * 6))


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_limits_are_finite_and_elbow_is_pi(name):
    r = get_robot(name)
    assert np.all(np.isfinite(r.lower)) and np.all(np.isfinite(r.upper))
    np.testing.assert_allclose(r.lower[[0, 1, 3, 4]], -2 * math.pi)
    np.testing.assert_allclose(r.upper[[0, 1, 3, 4]], 2 * math.pi)
    assert (r.lower[2], r.upper[2]) == (-math.pi, math.pi)
    assert np.all((HOME_Q >= r.lower) & (HOME_Q <= r.upper))


@pytest.mark.parametrize("spelling", ["UR5e", "ur5E", " UR5E ", "ur-5e", "UR_5e"])
def test_get_robot_is_case_insensitive(spelling):
    assert get_robot(spelling) is BUILTIN["ur5e"]


def test_unknown_robot_lists_valid_names():
    with pytest.raises(RobotError) as e:
        get_robot("ur99")
    msg = str(e.value)
    assert "ur99" in msg
    for name in ROBOT_NAMES:
        assert name in msg
    assert e.value.exit_code == 2


def test_robot_is_frozen():
    r = get_robot("ur5e")
    with pytest.raises(AttributeError):
        r.a2 = 0.0  # type: ignore[misc]


def test_robot_constructor_rejects_degenerate_arms():
    with pytest.raises(RobotError, match="a2"):
        Robot("x", 0.1, 0.0, -0.3, 0.1, 0.1, 0.1)
    with pytest.raises(RobotError, match="d6"):
        Robot("x", 0.1, -0.4, -0.3, 0.1, 0.1, 0.0)
    with pytest.raises(RobotError, match="d1"):
        Robot("x", math.nan, -0.4, -0.3, 0.1, 0.1, 0.1)


# -- custom robot files -----------------------------------------------------------------------

VALID = """\
name: my_arm
units: {angles: deg}
dh: {d1: 0.16, a2: -0.42, a3: -0.39, d4: 0.13, d5: 0.10, d6: 0.10}
limits:
  q_min: [-360, -360, -180, -360, -360, -360]
  q_max: [360, 360, 180, 360, 360, 360]
  qdot_max: [120, 120, 180, 180, 180, 180]
"""


def _write(tmp_path, text: str):
    p = tmp_path / "arm.yaml"
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return p


def test_valid_robot_file_loads(tmp_path):
    r = load_robot_file(_write(tmp_path, VALID))
    assert r.name == "my_arm"
    assert (r.d1, r.a2, r.a3, r.d4, r.d5, r.d6) == (0.16, -0.42, -0.39, 0.13, 0.10, 0.10)
    np.testing.assert_allclose(r.lower, np.radians([-360, -360, -180, -360, -360, -360]))
    np.testing.assert_allclose(r.upper, np.radians([360, 360, 180, 360, 360, 360]))
    np.testing.assert_allclose(r.speeds, np.radians([120, 120, 180, 180, 180, 180]))


def test_minimal_robot_file_gets_defaults_in_radians(tmp_path):
    r = load_robot_file(_write(tmp_path, """\
        dh: {d1: 0.16, a2: -0.42, a3: -0.39, d4: 0.13, d5: 0.10, d6: 0.10,
             a1: 0, d2: 0.0, alpha: [1.5707963267948966, 0, 0, 1.5707963267948966,
                                     -1.5707963267948966, 0]}
        limits: {qdot_max: 2.0}
        """))
    assert r.name == "arm"
    np.testing.assert_allclose(r.lower, [-2 * math.pi] * 6)
    np.testing.assert_allclose(r.speeds, [2.0] * 6)


@pytest.mark.parametrize("key", ["a1", "a4", "a5", "a6", "d2", "d3"])
def test_non_ur_like_offsets_are_rejected_by_name(tmp_path, key):
    text = VALID.replace("d6: 0.10}", f"d6: 0.10, {key}: 0.01}}")
    with pytest.raises(RobotError) as e:
        load_robot_file(_write(tmp_path, text))
    assert key in e.value.what
    assert e.value.where.endswith(f"dh.{key}")
    assert e.value.fix


@pytest.mark.parametrize("t", range(6))
def test_alpha_not_table_one_is_rejected_by_index(tmp_path, t):
    alpha = [math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0]
    alpha[t] += 0.1
    text = VALID.replace("d6: 0.10}", f"d6: 0.10, alpha: {alpha}}}")
    with pytest.raises(RobotError) as e:
        load_robot_file(_write(tmp_path, text))
    assert f"alpha{t + 1}" in e.value.what
    assert e.value.where.endswith(f"dh.alpha[{t}]")


@pytest.mark.parametrize("key", ["a2", "a3"])
def test_zero_link_length_is_rejected_by_name(tmp_path, key):
    old = {"a2": "a2: -0.42", "a3": "a3: -0.39"}[key]
    assert old in VALID
    text = VALID.replace(old, f"{key}: 0.0")
    with pytest.raises(RobotError) as e:
        load_robot_file(_write(tmp_path, text))
    assert key in e.value.what
    assert e.value.where.endswith(f"dh.{key}")


@pytest.mark.parametrize(
    ("old", "new", "path", "word"),
    [
        ("d1: 0.16", "d1: tall", "dh.d1", "number"),
        ("name: my_arm", "name: my_arm\ncolour: red", "(top level)", "colour"),
        ("d6: 0.10}", "d6: 0.10, d7: 0.1}", "dh", "d7"),
        ("d4: 0.13, ", "", "dh", "d4"),
        ("qdot_max: [120, 120, 180, 180, 180, 180]", "qdot_max: [120, 120]", "limits.qdot_max",
         ""),
        ("angles: deg", "angles: grad", "units.angles", ""),
    ],
)
def test_schema_errors_name_the_key_path(tmp_path, old, new, path, word):
    assert old in VALID
    with pytest.raises(RobotError) as e:
        load_robot_file(_write(tmp_path, VALID.replace(old, new)))
    assert e.value.where.endswith(f": {path}"), e.value.where
    assert word in e.value.what


def test_missing_and_broken_files_raise_robot_error(tmp_path):
    with pytest.raises(RobotError, match="cannot read"):
        load_robot_file(tmp_path / "nope.yaml")
    with pytest.raises(RobotError) as e:
        load_robot_file(_write(tmp_path, "dh: {d1: [0.1\n"))
    assert "YAML" in e.value.what


# -- acceleration limits ----------------------------------------------------------------------

@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_every_builtin_carries_six_positive_finite_accelerations(name):
    a = get_robot(name).accels
    assert a.shape == (6,)
    assert np.all(np.isfinite(a)) and np.all(a > 0)
    # UR's ROS 2 description: 180 deg/s^2 on every joint; above movej's default 1.4 rad/s^2.
    np.testing.assert_allclose(a, [math.pi] * 6, rtol=1e-15)
    assert np.all(a > 1.4)
    assert get_robot(name).as_dict()["qddot_max"] == list(get_robot(name).qddot_max)


@pytest.mark.parametrize("bad", [(0.0,) * 6, (-1.0,) * 6, (math.inf,) * 6, (math.nan,) * 6,
                                 (1.0,) * 5])
def test_robot_constructor_rejects_bad_accelerations(bad):
    with pytest.raises(RobotError, match="qddot_max"):
        Robot("x", 0.1, -0.4, -0.3, 0.1, 0.1, 0.1, qddot_max=bad)


def test_robot_file_accelerations_one_or_six_values_in_its_unit(tmp_path):
    r = load_robot_file(_write(tmp_path, VALID + "  qddot_max: 90\n"))
    np.testing.assert_allclose(r.accels, [math.pi / 2] * 6)
    r = load_robot_file(_write(tmp_path, VALID + "  qddot_max: [90, 90, 180, 180, 360, 360]\n"))
    np.testing.assert_allclose(r.accels, np.radians([90, 90, 180, 180, 360, 360]))
    r = load_robot_file(_write(tmp_path, VALID))  # default when absent: pi rad/s^2
    np.testing.assert_allclose(r.accels, [math.pi] * 6)


@pytest.mark.parametrize("value", ["0", "-2", "[1, 2, 3]", "fast"])
def test_robot_file_bad_accelerations_are_refused_by_key(tmp_path, value):
    with pytest.raises(RobotError) as e:
        load_robot_file(_write(tmp_path, VALID + f"  qddot_max: {value}\n"))
    assert "qddot_max" in str(e.value)
