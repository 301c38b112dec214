"""How a number is written in urik's text inputs (CSV cells, option values, joints.csv).

Python's ``float()`` also takes ``1_000``, full-width digits (``０.５``) and other Unicode
digits; numpy's C parser does not. One strict syntax for all readers keeps the two in step: an
ASCII decimal number (``-0.4919``, ``1e-3``, ``.5``, ``+2.``), or ``nan`` / ``inf`` /
``infinity`` (any case, signed), which the readers then refuse as not finite, naming the cell.
"""

from __future__ import annotations

import re

__all__ = ["NUMBER", "is_number", "number"]

#: One number as urik reads it (the whole cell, surrounding blanks allowed).
NUMBER = re.compile(r"\s*[-+]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|(?i:nan|inf|infinity))\s*",
                    re.ASCII)


def is_number(text: str) -> bool:
    """``text`` is one number in the syntax above."""
    return NUMBER.fullmatch(text) is not None


def number(text: str) -> float:
    """``float(text)`` for the syntax above; ValueError for anything else."""
    if NUMBER.fullmatch(text) is None:
        raise ValueError(f"not a number: {text!r}")
    return float(text)
