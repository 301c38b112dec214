"""A long smooth pose path through singularities, for bench/bench.py.

The poses of ``samples/pick_and_place_corrected.yaml`` (10505 samples at 500 Hz, one shoulder
crossing P3 = 0 on the central line) played forwards, then backwards, then forwards again ...
until ``n`` poses: the path is continuous (each turn-around is at rest: the segments use a cubic
law with zero end velocity) and crosses the shoulder singularity about n / 10505 times.

Usage: python bench/make_long_path.py N OUT.csv   (t,x,y,z,rx,ry,rz; solve with
``--start-indices=-1,1,1``). Same N gives the same bytes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from urik_cli.paths import pose_rows, read_yaml_path

SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "pick_and_place_corrected.yaml"
START_INDICES = (-1, 1, 1)
RATE = 500.0


def long_poses(n: int, source: Path = SAMPLE) -> NDArray[np.float64]:
    """TCP poses (n, 4, 4): the sample's poses ping-ponged (forwards, backwards, ...) to n."""
    T = read_yaml_path(source).T
    loop = np.concatenate([T, T[-2:0:-1]])  # forwards, then backwards without repeating ends
    return loop[np.arange(n) % loop.shape[0]]


def csv_text(T: NDArray[np.float64], rate: float = RATE) -> str:
    """``t,x,y,z,rx,ry,rz`` text of poses (N, 4, 4) sampled at ``rate`` [Hz] (repr precision)."""
    rows = np.concatenate([(np.arange(T.shape[0]) / rate)[:, None], pose_rows(T)], axis=1)
    rows = rows + 0.0  # -0.0 -> 0.0
    body = "\n".join(",".join(map(repr, r)) for r in rows.tolist())
    head = (f"# bench/make_long_path.py: {T.shape[0]} poses, {SAMPLE.name} ping-ponged\n"
            f"# start indices {','.join(map(str, START_INDICES))}\n"
            "t,x,y,z,rx,ry,rz\n")
    return head + body + "\n"


def write_long_path(n: int, out: Path) -> Path:
    """Write the first ``n`` poses of the long path to ``out`` as CSV; returns ``out``."""
    out = Path(out)
    out.write_text(csv_text(long_poses(n)), encoding="utf-8")
    return out


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python bench/make_long_path.py N OUT.csv", file=sys.stderr)
        return 2
    write_long_path(int(argv[0]), Path(argv[1]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
