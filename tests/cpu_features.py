"""numpy's SIMD dispatch on this CPU, and the value of NPY_DISABLE_CPU_FEATURES that turns the
AVX-512 family off.

Usage: python tests/cpu_features.py   (prints the value; empty when this CPU has no AVX-512)

numpy picks a kernel for sin/cos/tan/arccos/exp... per CPU at import; the AVX-512 kernels round
differently in the last ulp from the AVX2 and baseline ones. Disabling them (numpy reads
NPY_DISABLE_CPU_FEATURES at import; unknown names are silently ignored, so the names come from
numpy itself) makes an AVX-512 machine compute like one without it. CI runs the suite a second
time that way (.ci/run), and tests/test_cpu_portability.py checks that it changes the bits.
"""

from __future__ import annotations

import sys


def _dispatch() -> tuple[list[str], dict[str, bool]]:
    try:  # numpy >= 2
        from numpy._core import _multiarray_umath as m
    except ImportError:  # numpy 1.x
        from numpy.core import _multiarray_umath as m  # type: ignore[no-redef]
    return list(m.__cpu_dispatch__), dict(m.__cpu_features__)


def avx512_targets() -> list[str]:
    """The AVX-512 dispatch targets numpy was built with and this CPU runs (numpy 2.4 names them
    X86_V4, AVX512_ICL, AVX512_SPR; numpy 1.x AVX512F, AVX512_SKX, ...)."""
    dispatch, features = _dispatch()
    return [t for t in dispatch if ("AVX512" in t or t == "X86_V4") and features.get(t, False)]


if __name__ == "__main__":
    print(" ".join(avx512_targets()))
    sys.exit(0)
