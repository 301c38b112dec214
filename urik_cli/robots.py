"""Robot models: UR-like DH parameters (Table I of the paper) and joint limits (q, speed, accel)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import defaults
from .errors import RobotError, opt

__all__ = ["Robot", "BUILTIN", "get_robot", "load_robot_file", "robot_names", "HOME_Q",
           "implausible", "MAX_PLAUSIBLE", "builtin_key"]

_D = math.radians

#: The "home" configuration of a UR arm as shipped (all joints 0 except shoulder/wrist1 at -pi/2).
HOME_Q = np.array([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0])


#: Largest limit urik believes for a UR-like arm, per key [rad, rad/s, rad/s^2]. Joint range:
#: +-10 turns (the bound urik puts on UR3 wrist 3, which is unlimited). Speed: 4*pi rad/s, twice
#: the fastest published UR joint (360 deg/s). Acceleration: 100 rad/s^2, about 30x the default
#: pi rad/s^2 (at 500 Hz one period then changes a joint's speed by 0.2 rad/s). Beyond them a
#: value is far more likely a unit slip (deg/s typed as rad/s) than an arm.
MAX_PLAUSIBLE = {"q": 20 * math.pi, "qdot_max": 4 * math.pi, "qddot_max": 100.0}
_UNIT = {"q": "rad", "qdot_max": "rad/s", "qddot_max": "rad/s^2"}


def implausible(key: str, values) -> str | None:
    """Why a limit (``q_min``/``q_max``/``qdot_max``/``qddot_max``, rad-based) cannot be a UR
    arm's, with the likely cause; None if every value is plausible."""
    kind = "q" if key in ("q_min", "q_max") else key
    top = MAX_PLAUSIBLE[kind] * (1 + 1e-12)
    for h, v in enumerate(values):
        v = float(v)
        if abs(v) > top:
            hint = ("; degrees typed as radians?" if abs(math.radians(v)) <= top
                    else "; a unit slip or a typo?")
            return (f"{key}[{h}] = {v:g} {_UNIT[kind]} is beyond any UR-like arm (urik "
                    f"accepts |value| <= {MAX_PLAUSIBLE[kind]:.4g} {_UNIT[kind]}){hint}")
    return None


_MODEL_LIMITS = ("q_min", "q_max", "qdot_max", "qddot_max")


def _sha256(doc: dict[str, Any]) -> str:
    import hashlib
    import json

    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def _close(a: float, b: float) -> bool:
    return abs(float(a) - float(b)) <= 1e-12 * max(1.0, abs(float(b)))


def builtin_key(name: str) -> str | None:
    """The built-in model ``name`` denotes (case, ``-`` and ``_`` ignored), else None."""
    key = name.strip().lower().replace("-", "").replace("_", "")
    return key if key in BUILTIN else None


@dataclass(frozen=True)
class Robot:
    """A UR-like 6R arm in distal DH form (Table I: a1=a4=a5=a6=0, d2=d3=0,
    alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]).

    Lengths in [m]; ``q_min``/``q_max`` in [rad] (shape (6,)); ``qdot_max`` in [rad/s] (shape (6,));
    ``qddot_max`` in [rad/s^2] (shape (6,)): the joint accelerations urik lets through (see
    ``_ACCEL`` for where the defaults come from).
    """

    name: str
    d1: float
    a2: float
    a3: float
    d4: float
    d5: float
    d6: float
    q_min: tuple[float, ...] = (-2 * math.pi,) * 6
    q_max: tuple[float, ...] = (2 * math.pi,) * 6
    qdot_max: tuple[float, ...] = (math.pi,) * 6
    qddot_max: tuple[float, ...] = (math.pi,) * 6
    source: str = ""
    notes: tuple[str, ...] = field(default=())
    #: the controller's servo rate [Hz], the default f_c: 125 on CB3 (UR3/UR5/UR10), 500 on
    #: e-Series and later (UR-FACTS: servoj t = 0.008 / 0.002 s)
    fc: float = defaults.FC

    def __post_init__(self) -> None:
        # plain floats (numpy scalars given by a library caller would reach the writers, which
        # serialise floats only: `urik stream`'s rows failed with a TypeError on them)
        for key in ("d1", "a2", "a3", "d4", "d5", "d6", "fc"):
            object.__setattr__(self, key, float(getattr(self, key)))
        for key in ("q_min", "q_max", "qdot_max", "qddot_max"):
            object.__setattr__(self, key, tuple(float(x) for x in getattr(self, key)))
        for key in ("d1", "a2", "a3", "d4", "d5", "d6"):
            v = getattr(self, key)
            if not math.isfinite(v):
                raise RobotError(f"{key} = {v} is not a finite number",
                                 where=f"{self.name}: dh.{key}")
        if self.a2 * self.a3 == 0.0:
            raise RobotError(
                "a2·a3 = 0: the closed form needs two non-zero link lengths",
                where=f"{self.name}: dh.{'a2' if self.a2 == 0 else 'a3'}",
                fix="set a2 and a3 to the upper-arm and forearm lengths",
            )
        if self.d6 == 0.0:
            raise RobotError("d6 = 0 makes q5 undefined in eq. (6)", where=f"{self.name}: dh.d6",
                             fix="d6 is the flange offset along z5 (UR5e: 0.0996 m)")
        for key in ("q_min", "q_max", "qdot_max", "qddot_max"):
            v = getattr(self, key)
            if len(v) != 6:
                raise RobotError(f"{key} needs 6 values, got {len(v)}",
                                 where=f"{self.name}: limits.{key}")
        if not all(math.isfinite(v) for v in (*self.q_min, *self.q_max)):
            raise RobotError("every joint limit must be a finite angle",
                             where=f"{self.name}: limits.q_min/q_max",
                             fix="e.g. q_min: -6.2832, q_max: 6.2832 (rad)")
        if any(not (lo < hi) for lo, hi in zip(self.q_min, self.q_max)):
            raise RobotError("every joint needs q_min < q_max", where=f"{self.name}: limits.q_min",
                             fix="give q_min below q_max for each joint")
        if any(not (s > 0 and math.isfinite(s)) for s in self.qdot_max):
            raise RobotError("every joint speed limit must be > 0 and finite",
                             where=f"{self.name}: limits.qdot_max", fix="e.g. qdot_max: 3.14")
        if any(not (a > 0 and math.isfinite(a)) for a in self.qddot_max):
            raise RobotError("every joint acceleration limit must be > 0 and finite",
                             where=f"{self.name}: limits.qddot_max", fix="e.g. qddot_max: 3.14")
        for key in ("q_min", "q_max", "qdot_max", "qddot_max"):
            why = implausible(key, getattr(self, key))
            if why:
                raise RobotError(why, where=f"{self.name}: limits.{key}",
                                 fix="give radians (rad/s, rad/s^2), or units: {angles: deg}")

    @property
    def dh_a(self) -> np.ndarray:
        """a_t for t = 1..6 [m], shape (6,)."""
        return np.array([0.0, self.a2, self.a3, 0.0, 0.0, 0.0])

    @property
    def dh_d(self) -> np.ndarray:
        """d_t for t = 1..6 [m], shape (6,)."""
        return np.array([self.d1, 0.0, 0.0, self.d4, self.d5, self.d6])

    @property
    def dh_alpha(self) -> np.ndarray:
        """alpha_t for t = 1..6 [rad], shape (6,)."""
        return np.array([math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0])

    @property
    def lower(self) -> np.ndarray:
        return np.array(self.q_min, dtype=float)

    @property
    def upper(self) -> np.ndarray:
        return np.array(self.q_max, dtype=float)

    @property
    def speeds(self) -> np.ndarray:
        return np.array(self.qdot_max, dtype=float)

    @property
    def accels(self) -> np.ndarray:
        """qddot_max [rad/s^2], shape (6,)."""
        return np.array(self.qddot_max, dtype=float)

    def model(self) -> dict[str, Any]:
        """The parameters that make the arm (DH and limits, no name or source) with their
        SHA-256: what report.json records as ``robot_model`` and `urik export-urscript` checks."""
        doc: dict[str, Any] = {
            "dh": {k: float(getattr(self, k)) for k in ("d1", "a2", "a3", "d4", "d5", "d6")},
            **{k: [float(v) for v in getattr(self, k)] for k in _MODEL_LIMITS},
        }
        return {"name": self.name, **doc, "sha256": _sha256(doc)}

    def differs_from(self, other: Robot) -> list[str]:
        """Keys (``dh.d1``, ``qdot_max[2]``, ...) whose values differ from ``other``'s
        (relative 1e-12: a degree file converted to radians still matches)."""
        out = []
        for k in ("d1", "a2", "a3", "d4", "d5", "d6"):
            if not _close(getattr(self, k), getattr(other, k)):
                out.append(f"dh.{k}")
        for k in _MODEL_LIMITS:
            out += [f"{k}[{h}]" for h, (a, b) in enumerate(zip(getattr(self, k),
                                                               getattr(other, k)))
                    if not _close(a, b)]
        return out

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "dh": {k: getattr(self, k) for k in ("d1", "a2", "a3", "d4", "d5", "d6")},
            "q_min": list(self.q_min),
            "q_max": list(self.q_max),
            "qdot_max": list(self.qdot_max),
            "qddot_max": list(self.qddot_max),
            "fc": self.fc,
            "source": self.source,
            "notes": list(self.notes),
        }


_FULL = (-2 * math.pi, 2 * math.pi)
# The elbow cannot physically pass about ±180° (the upper arm is in the way); UR's ROS 2
# description limits it to ±pi, and so does urik: a trajectory that needs more is flagged.
_LIMITS = (
    (_FULL[0], _FULL[0], -math.pi, _FULL[0], _FULL[0], _FULL[0]),
    (_FULL[1], _FULL[1], math.pi, _FULL[1], _FULL[1], _FULL[1]),
)
# UR3/UR3e wrist 3 is unlimited (infinite rotation); urik still bounds it, at ±10 turns, so
# that every number written is finite.
_LIMITS_UR3 = (
    _LIMITS[0][:5] + (-20 * math.pi,),
    _LIMITS[1][:5] + (20 * math.pi,),
)

_SPEED_UR3 = tuple(_D(v) for v in (180, 180, 180, 360, 360, 360))
_SPEED_UR5 = tuple(_D(v) for v in (180,) * 6)
_SPEED_UR10 = tuple(_D(v) for v in (120, 120, 180, 180, 180, 180))
_SPEED_UR20 = tuple(_D(v) for v in (120, 120, 150, 210, 210, 210))
# UR15/UR18: no public limits file found; 120 deg/s on every joint is the slowest published UR
# joint speed, chosen so that eq. (17) and the jump bound are conservative, not optimistic.
_SPEED_UR15 = tuple(_D(v) for v in (120,) * 6)

# Joint accelerations: UR publishes none (its controller limits torque, and setpoints that
# accelerate too hard end in "Invalid setpoints: Sudden stop"). UR's ROS 2 description
# (Universal_Robots_ROS2_Description config/ur5e/joint_limits.yaml) sets max_acceleration
# 180 deg/s^2 = pi rad/s^2 on every joint "because MoveIt's time-optimal trajectory generation
# needs one"; its files for other models leave acceleration limits off. urik takes pi rad/s^2 on
# every joint of every model: it is the only figure UR itself puts in a limits file, it is above
# URScript's movej default (a = 1.4 rad/s^2), so ordinary motions pass, and well below what would
# let a servoj target reverse a joint in one period. The paper's wrist arc (a cubic of 2*pi/3 rad
# in 2 s) peaks at 6*(2*pi/3)/2^2 = pi rad/s^2 exactly, so a lower default would refuse Fig. 7.
# Override per run (--qddot-max) or per robot file (limits.qddot_max).
_ACCEL = (math.pi,) * 6

_SRC_DH = (
    "UR article 'DH parameters for calculations of kinematics and dynamics'; cross-checked "
    "against Universal_Robots_ROS2_Description config/{m}/default_kinematics.yaml and the "
    "ur-analytic-ik package (FK equal to 1e-12 in tests/test_crosscheck.py)"
)


def _r(name: str, d1: float, a2: float, a3: float, d4: float, d5: float, d6: float,
       speed: tuple[float, ...], limits: tuple[tuple[float, ...], tuple[float, ...]] = _LIMITS,
       src: str = _SRC_DH, notes: tuple[str, ...] = ()) -> Robot:
    return Robot(name, d1, a2, a3, d4, d5, d6, limits[0], limits[1], speed, _ACCEL,
                 source=src.format(m=name), notes=notes,
                 fc=defaults.fc_of(name))


# Values: ../shared/UR-FACTS.md, second source named in each `src` (see _SRC_DH).
BUILTIN: dict[str, Robot] = {
    r.name: r
    for r in (
        _r("ur3", 0.1519, -0.24365, -0.21325, 0.11235, 0.08535, 0.0819, _SPEED_UR3, _LIMITS_UR3),
        # UR5 d1 = 0.089159 (one popular toolbox prints 0.089459: a typo).
        _r("ur5", 0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823, _SPEED_UR5),
        _r("ur10", 0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922, _SPEED_UR10),
        _r("ur3e", 0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921, _SPEED_UR3, _LIMITS_UR3),
        # The paper's values (Sec. IV): a2=-0.4250, a3=-0.3922, d1=0.1625, d4=0.1333,
        # d5=0.0997, d6=0.0996.
        _r("ur5e", 0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996, _SPEED_UR5),
        _r("ur7e", 0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996, _SPEED_UR5,
           notes=("UR7e is the 2025 name of the UR5e arm: same kinematics",)),
        _r("ur10e", 0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655, _SPEED_UR10),
        _r("ur12e", 0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655, _SPEED_UR10,
           notes=("UR12e is the 2025 name of the UR10e arm: same kinematics",)),
        _r("ur16e", 0.1807, -0.4784, -0.36, 0.17415, 0.11985, 0.11655, _SPEED_UR10),
        _r("ur15", 0.2186, -0.6475, -0.5164, 0.1824, 0.1361, 0.1434, _SPEED_UR15,
           src="ur-analytic-ik package (the only public source found); FK cross-checked in tests",
           notes=("joint speeds not published: 120 deg/s assumed on every joint",)),
        _r("ur18", 0.2186, -0.475, -0.3389, 0.1824, 0.1361, 0.1434, _SPEED_UR15,
           src="ur-analytic-ik package (the only public source found); FK cross-checked in tests",
           notes=("joint speeds not published: 120 deg/s assumed on every joint",)),
        _r("ur20", 0.2363, -0.8620, -0.7287, 0.2010, 0.1593, 0.1543, _SPEED_UR20),
        _r("ur30", 0.2363, -0.6370, -0.5037, 0.2010, 0.1593, 0.1543, _SPEED_UR20),
    )
}


def robot_names() -> list[str]:
    return list(BUILTIN)


def get_robot(name: str) -> Robot:
    """A built-in robot by (case-insensitive) name, e.g. ``"ur5e"`` or ``"UR5e"``."""
    key = name.strip().lower().replace("-", "").replace("_", "")
    if key in BUILTIN:
        return BUILTIN[key]
    raise RobotError(
        f"unknown robot '{name}'",
        fix=f"use one of {', '.join(BUILTIN)} or {opt('robot_file')} my_arm.yaml",
    )


_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)


def _check_ur_like(where: str, dh: dict[str, Any]) -> None:
    """Reject DH tables the closed form (eqs. 1-12) does not cover, naming the parameter."""
    zero = {"a1": 0, "a4": 0, "a5": 0, "a6": 0, "d2": 0, "d3": 0}
    for key in zero:
        v = dh.get(key, 0.0)
        if abs(float(v)) > 1e-12:
            raise RobotError(
                f"{key} = {v} but the UR closed form needs {key} = 0 (Table I)",
                where=f"{where}: dh.{key}",
                fix="urik solves UR-like arms only: a1=a4=a5=a6=0, d2=d3=0",
            )
    alpha = dh.get("alpha")
    if alpha is not None:
        if len(alpha) != 6:
            raise RobotError("alpha needs 6 values", where=f"{where}: dh.alpha")
        for t, (v, ref) in enumerate(zip(alpha, _ALPHA), start=1):
            if abs(float(v) - ref) > 1e-9:
                raise RobotError(
                    f"alpha{t} = {v} but Table I needs alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]",
                    where=f"{where}: dh.alpha[{t - 1}]",
                    fix="give alpha in radians in the UR pattern, or omit it",
                )
    for key in ("a2", "a3"):
        if float(dh[key]) == 0.0:
            raise RobotError(f"{key} = 0: the closed form needs a2·a3 != 0",
                             where=f"{where}: dh.{key}")


def load_robot_file(path: str | Path) -> Robot:
    """A custom UR-like robot from YAML, validated against ``schemas/robot.schema.json``."""
    from .schemas import validate
    from .yamlfile import load_yaml, read_text_file

    p = Path(path)
    doc = load_yaml(read_text_file(p, RobotError, what="robot file"), str(p), RobotError)
    validate(doc, "robot", str(p), error=RobotError)
    dh = doc["dh"]
    _check_ur_like(str(p), dh)
    deg = doc.get("units", {}).get("angles", "rad") == "deg"
    conv = math.radians if deg else float
    lim = doc.get("limits", {})
    # A file named like a built-in takes that model's limits where it gives none (it must
    # match them anyway: `_not_a_builtin_in_disguise`); other files default to +-2 pi, pi rad/s
    # and pi rad/s^2 on every joint.
    key = builtin_key(str(doc.get("name", p.stem)))
    base = BUILTIN[key] if key else Robot("default", 1, -1, -1, 1, 1, 1)

    def limit(name: str) -> tuple[float, ...]:
        v = lim.get(name)
        if v is None:
            return tuple(getattr(base, name))
        if isinstance(v, (int, float)):
            v = [v] * 6
        return tuple(conv(x) for x in v)

    q_min, q_max, qdot, qddot = (limit(k) for k in ("q_min", "q_max", "qdot_max", "qddot_max"))
    try:
        robot = Robot(
            str(doc.get("name", p.stem)),
            float(dh["d1"]), float(dh["a2"]), float(dh["a3"]),
            float(dh["d4"]), float(dh["d5"]), float(dh["d6"]),
            q_min, q_max, qdot, qddot, source=str(p), fc=float(doc.get("fc", defaults.FC)),
        )
    except RobotError as e:  # name the file and key, not the robot
        key = (e.where or "").split(": ", 1)[-1] if e.where and ": " in e.where else ""
        raise RobotError(e.what, where=f"{p}: {key}" if key else str(p), fix=e.fix) from None
    _not_a_builtin_in_disguise(robot, p, "name" in doc)
    return robot


def _not_a_builtin_in_disguise(robot: Robot, p: Path, named: bool) -> None:
    """A robot file whose name is a built-in model's must carry that model's parameters:
    reports, programs and their headers name the robot, and a reader takes ``ur5e`` for a
    UR5e."""
    key = builtin_key(robot.name)
    if key is None:
        return
    diff = robot.differs_from(BUILTIN[key])
    if diff:
        shown = ", ".join(diff[:4]) + (f" and {len(diff) - 4} more" if len(diff) > 4 else "")
        raise RobotError(
            f"the robot is named '{robot.name}' like the built-in {key}, but its {shown} "
            f"differ from {key}'s",
            where=f"{p}: {'name' if named else '(name from the file name)'}",
            fix=f"give it its own name (e.g. name: my_{key}), or use {opt('robot')} {key}")
