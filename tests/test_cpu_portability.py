"""Committed numeric data against other CPUs: what the AVX-512 kernels change, and that the
committed-data tests tolerate it (the suite must pass on any CPU numpy supports)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cpu_features import avx512_targets

ROOT = Path(__file__).resolve().parents[1]
_GEN = """
import sys
sys.path.insert(0, {samples!r})
import make_csv
from urik_cli.paths import read_yaml_path
p = read_yaml_path({yaml!r})
sys.stdout.write(make_csv.csv_text(p, "wrist_arc.yaml"))
"""


def _generate(disable: str | None) -> str:
    env = {k: v for k, v in os.environ.items() if k != "NPY_DISABLE_CPU_FEATURES"}
    if disable:
        env["NPY_DISABLE_CPU_FEATURES"] = disable
    code = _GEN.format(samples=str(ROOT / "samples"), yaml=str(ROOT / "samples" / "wrist_arc.yaml"))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       check=True, timeout=120)
    return r.stdout


def test_disabling_avx512_really_changes_the_last_bits() -> None:
    """On an AVX-512 machine, the CI's second run (NPY_DISABLE_CPU_FEATURES from
    tests/cpu_features.py) computes the sample CSV with other last bits, i.e. it does exercise
    what an AVX2 or arm64 machine sees; the difference stays within the few-ulp tolerance that
    tests/test_samples.py applies to committed data."""
    targets = avx512_targets()
    if not targets:
        pytest.skip("this CPU has no AVX-512: its kernels are the ones being emulated elsewhere")
    native, baseline = _generate(None), _generate(" ".join(targets))
    assert native != baseline, "NPY_DISABLE_CPU_FEATURES changed nothing: wrong feature names?"
    a = np.array([[float(c) for c in ln.split(",")] for ln in native.splitlines()
                  if ln[:1].isdigit()])
    b = np.array([[float(c) for c in ln.split(",")] for ln in baseline.splitlines()
                  if ln[:1].isdigit()])
    assert a.shape == b.shape and 0 < np.count_nonzero(a != b)
    assert float(np.max(np.abs(a - b))) <= 2e-15
