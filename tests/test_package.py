"""The package's public face: every name in ``urik_cli.__all__`` resolves, and the README's
Library example runs through it."""

from __future__ import annotations

import numpy as np
import pytest


def test_the_package_exports_its_public_names():
    import urik_cli

    for name in urik_cli.__all__:
        assert getattr(urik_cli, name) is not None, name
    robot = urik_cli.get_robot("ur5e")
    T = urik_cli.fk(robot, np.array([[0.3, -1.2, 1.3, -1.0, 1.1, 0.4]] * 3))
    traj = urik_cli.solve(robot, T, urik_cli.SolveOptions(tol=urik_cli.epsilon(robot, 500.0)))
    assert isinstance(traj, urik_cli.Trajectory) and traj.q.shape == (3, 6)
    with pytest.raises(AttributeError):
        urik_cli.no_such_name  # noqa: B018
