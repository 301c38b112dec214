"""URScript text shared by the embedded program and the resident rtde loop: numbers that read
back exactly, list literals, and the guarded approach move to row 0."""

from __future__ import annotations

import numpy as np

__all__ = ["num", "num_list", "approach_lines"]


def num(x: float) -> str:
    """Shortest round-trip decimal, never in exponent form (URScript-safe)."""
    s = repr(float(x))
    if "e" in s or "E" in s:
        s = np.format_float_positional(float(x), unique=True, trim="0")
    return s


def num_list(values: np.ndarray) -> str:
    """A URScript list literal of the values (flattened), each as `num` writes it. orjson
    formats the shortest round-trip digits in C (as repr does); a list with an exponent in it
    (|x| < 1e-4 or huge) goes value by value through `num`."""
    import orjson

    flat = np.ascontiguousarray(values, dtype=np.float64).ravel()
    text = orjson.dumps(flat, option=orjson.OPT_SERIALIZE_NUMPY).decode("ascii")
    if "e" in text or "E" in text:
        return "[" + ", ".join(num(v) for v in flat.tolist()) + "]"
    return text.replace(",", ", ")


def approach_lines(q0: np.ndarray, accel: float, speed: float, arrival_tol: float,
                   servo_t: float, on_fail: tuple[str, ...] = ()) -> list[str]:
    """movej to row 0, then halt (after the ``on_fail`` statements and a popup) unless every
    joint is within ``arrival_tol`` [rad] of it and the controller period fits servoj ``t``."""
    fail = [f"    {s}" for s in on_fail]
    return [
        "  urik_q0 = " + num_list(q0),
        f"  movej(urik_q0, a={num(accel)}, v={num(speed)})",
        "  urik_qa = get_actual_joint_positions()",
        "  urik_h = 0",
        "  while urik_h < 6:",
        f"    if norm(urik_qa[urik_h] - urik_q0[urik_h]) > {num(arrival_tol)}:",
        *("  " + s for s in fail),
        '      popup("urik: the arm is not at row 0 after movej; stopping", "urik", False, '
        "True, True)",
        "      halt",
        "    end",
        "    urik_h = urik_h + 1",
        "  end",
        f"  if get_steptime() > {num(servo_t + 1e-9)}:",
        *fail,
        '    popup("urik: controller period longer than servoj t; re-export with --fc", '
        '"urik", False, True, True)',
        "    halt",
        "  end",
    ]
