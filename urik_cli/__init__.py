"""urik: Cartesian pose paths to continuous joint trajectories for UR-like arms, through
singularities (Boschi et al., "Handling Transitions Across Singularities for UR-Like Serial
Robots", RA-L 2026).

The library's public face (the README's Library section)::

    import urik_cli as urik
    robot = urik.get_robot("ur5e")
    sol = urik.ik(robot, T)                      # (N, 4, 4) -> IKSolution (8 branches)
    traj = urik.solve(robot, T, urik.SolveOptions(tol=urik.epsilon(robot, 500.0)))

Names are imported on first use (``import urik_cli`` stays cheap for the command line).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: public name -> module that defines it
_EXPORTS = {
    "Robot": "robots", "get_robot": "robots", "BUILTIN": "robots",
    "fk": "kinematics", "ik": "kinematics", "ik_branch": "kinematics", "ik_all": "kinematics",
    "factors": "kinematics", "classify": "kinematics", "IKSolution": "kinematics",
    "BRANCHES": "kinematics",
    "wrap_to_pi": "angles", "unwrap": "angles",
    "Tolerances": "tolerances", "epsilon": "tolerances",
    "PosePath": "paths", "load_path": "paths",
    "SolveOptions": "solver", "Trajectory": "solver", "solve": "solver",
    "solve_reference": "solver",
    "Analysis": "report", "analyse": "report",
    "JointFile": "jointfile", "read_joint_file": "jointfile",
    "OnlineSolver": "stream", "run_stream": "stream",
    "UrikError": "errors", "InputError": "errors", "SafetyError": "errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'urik_cli' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
