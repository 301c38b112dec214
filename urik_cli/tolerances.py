"""Switching tolerances eps_n of eq. (17) and the per-step continuity bound."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from . import defaults
from .errors import OptionError, opt
from .robots import Robot, implausible

__all__ = ["Tolerances", "factor_gradient_bounds", "epsilon", "EPS_WRIST_DEFAULT", "STEP_MARGIN"]

#: eps' of Sec. III-B: |P2| below it is an exact wrist singularity (4-bar step).
EPS_WRIST_DEFAULT = defaults.EPS_WRIST
#: Relative margin on the per-step bound qdot_max / f_c before a step counts as a violation.
#: It absorbs rounding only: a path planned exactly at the speed limit passes, anything faster
#: does not.
STEP_MARGIN = 1e-6


def factor_gradient_bounds(robot: Robot) -> np.ndarray:
    """max over joint space of |dPn/dq_h|, shape (3, 6) (rows P1, P2, P3; eq. 17).

    P1 = s3: |dP1/dq3| <= 1. P2 = s5: |dP2/dq5| <= 1.
    P3 = (a2 c2 + a3 c23 + d5 s234)/|a2|:
    |dP3/dq2| <= (|a2| + |a3| + d5)/|a2|, |dP3/dq3| <= (|a3| + d5)/|a2|, |dP3/dq4| <= d5/|a2|
    (each bound is attained: the phases of the sinusoids are independent joint angles).
    """
    a2, a3, d5 = abs(robot.a2), abs(robot.a3), abs(robot.d5)
    G = np.zeros((3, 6))
    G[0, 2] = 1.0
    G[1, 4] = 1.0
    G[2, 1] = (a2 + a3 + d5) / a2
    G[2, 2] = (a3 + d5) / a2
    G[2, 3] = d5 / a2
    return G


@dataclass(frozen=True)
class Tolerances:
    """eps = (eps1, eps2, eps3) of eq. (17), eps_wrist = eps' (Sec. III-B), and where they came
    from (for the report)."""

    eps: tuple[float, float, float]
    eps_wrist: float
    fc: float
    qdot_max: tuple[float, ...]
    source: str
    #: joint acceleration limits [rad/s^2] the trajectory is checked against (6 values; empty:
    #: the robot's own ``qddot_max``).
    qddot_max: tuple[float, ...] = ()

    def as_dict(self) -> dict:
        return {
            "eps": list(self.eps),
            "eps_wrist": self.eps_wrist,
            "fc": self.fc,
            "qdot_max": list(self.qdot_max),
            "qddot_max": list(self.qddot_max),
            "source": self.source,
        }


#: Control rates accepted [Hz]: UR controllers run at 125 (CB3) or 500 (e-Series); beyond
#: these bounds eq. (17) gives tolerances that are not numbers a solver can use (0 or inf).
FC_RANGE = (1.0, 1e5)
_FC_EXAMPLE = (f"e.g. {opt('fc')} {defaults.FC:g} for e-Series, {opt('fc')} "
               f"{defaults.FC_CB3:g} for CB3")


def _values(v: np.ndarray) -> str:
    """One value if all six are equal, else the six (for messages)."""
    return f"{float(v[0]):g}" if np.all(v == v[0]) else ",".join(f"{float(x):g}" for x in v)


def _check_fc(fc: float) -> float:
    fc = float(fc)
    if not np.isfinite(fc) or fc <= 0:
        raise OptionError(f"{opt('fc')} must be a positive control rate in Hz, got {fc:g}",
                          fix=_FC_EXAMPLE)
    if not (FC_RANGE[0] <= fc <= FC_RANGE[1]):
        raise OptionError(f"{opt('fc')} {fc:g} Hz is no control rate (accepted: {FC_RANGE[0]:g} "
                          f"to {FC_RANGE[1]:g} Hz)", fix=_FC_EXAMPLE)
    return fc


def _override(key: str, unit: str, own: np.ndarray, value: ArrayLike | None) -> np.ndarray:
    """Per-joint limits (6,): the robot's own ``own``, or ``value`` (one or six) given as
    as option ``key`` in ``unit``, positive, finite and plausible (`robots.implausible`)."""
    if value is None:
        return own
    name = opt(key)
    v = np.broadcast_to(np.asarray(value, dtype=float), (6,)).copy()
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise OptionError(f"{name} must be positive ({unit}), one value or six, got "
                          f"{_values(v)}", fix=f"e.g. {name} 3.1416")
    why = implausible(key, v)
    if why:
        raise OptionError(f"{name} {float(v.max()):g}: {why}", fix=f"e.g. {name} 3.1416")
    return v


def resolve_qdot_max(robot: Robot, qdot_max: ArrayLike | None) -> np.ndarray:
    """Joint speed limits [rad/s] (6,): the robot's own, or a scalar/6-vector override."""
    return _override("qdot_max", "rad/s", robot.speeds, qdot_max)


def resolve_qddot_max(robot: Robot, qddot_max: ArrayLike | None) -> np.ndarray:
    """Joint acceleration limits [rad/s^2] (6,): the robot's own, or a scalar/6-vector
    override."""
    return _override("qddot_max", "rad/s^2", robot.accels, qddot_max)


def epsilon(
    robot: Robot,
    fc: float | None = None,
    qdot_max: ArrayLike | None = None,
    eps: ArrayLike | None = None,
    eps_wrist: float | None = None,
    qddot_max: ArrayLike | None = None,
) -> Tolerances:
    """eps_n = sum_h max|dPn/dq_h| * qdot_max_h / f_c (eq. 17), each joint with its own limit.

    ``eps`` (3 values) and ``eps_wrist`` override the computed values; ``qddot_max`` the
    robot's acceleration limits (checked by `urik_cli.report.analyse`, not used by eq. 17).
    ``fc`` None: the robot's controller rate (`Robot.fc`: 125 Hz on CB3, 500 Hz later)."""
    fc = _check_fc(robot.fc if fc is None else fc)
    qd = resolve_qdot_max(robot, qdot_max)
    qdd = resolve_qddot_max(robot, qddot_max)
    if eps is not None:
        e = np.asarray(eps, dtype=float).reshape(-1)
        if e.shape != (3,) or not np.all(np.isfinite(e)) or np.any(e < 0):
            raise OptionError(f"{opt('eps')} needs three non-negative numbers e1,e2,e3",
                              fix=f"e.g. {opt('eps')} 6.283e-3,6.283e-3,2.23e-2")
        source = "given by --eps"
        val = tuple(float(x) for x in e)
    else:
        val = tuple(float(x) for x in factor_gradient_bounds(robot) @ qd / fc)
        how = ("the robot's per-joint speed limits" if qdot_max is None
               else "--qdot-max")
        uniq = np.unique(qd)
        per = " (each joint with its own limit)" if len(uniq) > 1 else ""
        source = f"eq. (17) with f_c = {fc:g} Hz and qdot_max from {how}{per}"
    ew = EPS_WRIST_DEFAULT if eps_wrist is None else float(eps_wrist)
    if not np.isfinite(ew) or ew < 0:
        raise OptionError(f"{opt('eps_wrist')} must be a small non-negative number, got {ew:g}",
                          fix=f"e.g. {defaults.EPS_WRIST:g}")
    return Tolerances(val, ew, fc, tuple(float(x) for x in qd), source,
                      tuple(float(x) for x in qdd))
