"""urik's FK and IK against ur_analytic_ik (an independent C++ implementation) on every model
both know."""

from __future__ import annotations

import math

import numpy as np
import pytest

from urik_cli.kinematics import factors, fk, ik
from urik_cli.robots import get_robot

uai = pytest.importorskip("ur_analytic_ik")

try:  # helpers live in tests/conftest.py (package or rootdir-style test layout)
    from .conftest import angle_diff
except ImportError:
    from conftest import angle_diff

SHARED_MODELS = ("ur3", "ur3e", "ur5", "ur5e", "ur7e", "ur10", "ur10e", "ur12e", "ur15", "ur16e",
                 "ur18", "ur20", "ur30")


@pytest.mark.parametrize("name", SHARED_MODELS)
def test_fk_agrees_to_1e_12(name, rng):
    mod = getattr(uai, name)
    r = get_robot(name)
    q = rng.uniform(-2 * math.pi, 2 * math.pi, (200, 6))
    theirs = np.array([mod.forward_kinematics(*x) for x in q])
    np.testing.assert_allclose(fk(r, q), theirs, atol=1e-12, rtol=0)


def _match(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each row of a (n, 6), the smallest max-joint distance modulo 2 pi to a row of b."""
    if len(b) == 0:
        return np.full(len(a), np.inf)
    return angle_diff(a[:, None, :], b[None, :, :]).max(axis=-1).min(axis=1)


@pytest.mark.parametrize("name", SHARED_MODELS)
def test_ik_solution_sets_match(name, rng):
    mod = getattr(uai, name)
    r = get_robot(name)
    q = rng.uniform(-math.pi, math.pi, (150, 6))
    T = fk(r, q)
    s = ik(r, T)
    compared = 0
    for n in range(len(q)):
        theirs = np.array(mod.inverse_kinematics(T[n])).reshape(-1, 6)
        ours = s.q[n][s.valid[n]]
        # near-singular poses: solvers disagree on how many coincident solutions to return
        if np.abs(s.P[n][s.valid[n]]).min(initial=1.0) < 1e-3 or len(theirs) != len(ours):
            continue
        compared += 1
        assert _match(theirs, ours).max() <= 1e-8, (name, n)
        assert _match(ours, theirs).max() <= 1e-8, (name, n)
    assert compared >= 0.8 * len(q) * np.mean(np.abs(factors(r, q)).min(axis=-1) > 1e-3)
    assert compared > 50
