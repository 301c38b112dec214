"""Fuzz `urik solve` with mutated sample files: every run must end with exit code 0, 1 or 2 and
no traceback. Mutations (seeded, so every run draws the same cases): truncation at a random
byte offset, random byte flips, swapped CSV columns, deleted lines, duplicated lines, and YAML
values replaced by values of a wrong type. CSV samples are cut to their first 200 rows.
"""

from __future__ import annotations

import copy
import random
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from bad_input_cases import SAMPLES, run_cli, sample_csv

SEED = 20260417
CSVS = ("wrist_arc.csv", "peg_in_hole.csv", "pick_and_place_corrected.csv")
YAMLS = ("wrist_arc.yaml", "peg_in_hole.yaml", "pick_and_place.yaml",
         "pick_and_place_corrected.yaml")


def _sources() -> dict[str, bytes]:
    src = {n: sample_csv(n, rows=200).encode("utf-8") for n in CSVS}
    src.update({n: (SAMPLES / n).read_bytes() for n in YAMLS})
    return src


# --------------------------------------------------------------------------- mutations


def truncate(data: bytes, rng: random.Random, name: str) -> bytes:
    return data[:rng.randrange(len(data))]


def flip_bytes(data: bytes, rng: random.Random, name: str) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        i = rng.randrange(len(b))
        b[i] = rng.choice([rng.randrange(256), b[i] ^ (1 << rng.randrange(8)),
                           ord(rng.choice("-+.,;:e0123456789 \n\t#[]{}'\""))])
    return bytes(b)


def _lines(data: bytes) -> list[bytes]:
    return data.splitlines(keepends=True)


def delete_lines(data: bytes, rng: random.Random, name: str) -> bytes:
    lines = _lines(data)
    for _ in range(rng.randint(1, 3)):
        if lines:
            del lines[rng.randrange(len(lines))]
    return b"".join(lines)


def duplicate_lines(data: bytes, rng: random.Random, name: str) -> bytes:
    lines = _lines(data)
    for _ in range(rng.randint(1, 3)):
        i = rng.randrange(len(lines))
        lines.insert(i, lines[i])
    return b"".join(lines)


def swap_columns(data: bytes, rng: random.Random, name: str) -> bytes:
    """Swap two columns in the data rows (and, every other time, in the header too)."""
    lines = data.decode("utf-8").splitlines(keepends=True)
    head = next(i for i, ln in enumerate(lines) if ln.startswith("t,"))
    ncol = lines[head].count(",") + 1
    a, b = rng.sample(range(ncol), 2)
    with_header = rng.random() < 0.5
    out = []
    for i, ln in enumerate(lines):
        if i < head or (i == head and not with_header) or not ln.strip():
            out.append(ln)
            continue
        cells = ln.rstrip("\r\n").split(",")
        cells[a], cells[b] = cells[b], cells[a]
        out.append(",".join(cells) + "\n")
    return "".join(out).encode("utf-8")


_WRONG = ["text", "", None, True, [], [1, 2], {"a": 1}, -1.0, 0, 1e300, "-pi/0", [None] * 3,
          ".nan", {"rotvec": [0, 0]}, [[1, 2, 3]] * 2]


def _leaves(doc: Any, path: tuple = ()) -> list[tuple]:
    if isinstance(doc, dict):
        return [path] + [p for k, v in doc.items() for p in _leaves(v, path + (k,))]
    if isinstance(doc, list):
        return [path] + [p for i, v in enumerate(doc) for p in _leaves(v, path + (i,))]
    return [path]


def wrong_type(data: bytes, rng: random.Random, name: str) -> bytes:
    """Replace one value of the YAML document (any depth) by a value of another type."""
    doc = yaml.safe_load(data.decode("utf-8"))
    doc = copy.deepcopy(doc)
    paths = [p for p in _leaves(doc) if p]
    path = rng.choice(paths)
    node = doc
    for k in path[:-1]:
        node = node[k]
    old = node[path[-1]]
    choices = [v for v in _WRONG if type(v) is not type(old)]
    node[path[-1]] = copy.deepcopy(rng.choice(choices))
    return yaml.safe_dump(doc, sort_keys=False).encode("utf-8")


MUTATIONS: dict[str, tuple[Callable[[bytes, random.Random, str], bytes], tuple[str, ...], int]] = {
    # name: (mutation, the files it applies to, cases)
    "truncate": (truncate, CSVS + YAMLS, 28),
    "flip_bytes": (flip_bytes, CSVS + YAMLS, 35),
    "delete_lines": (delete_lines, CSVS + YAMLS, 21),
    "duplicate_lines": (duplicate_lines, CSVS + YAMLS, 21),
    "swap_columns": (swap_columns, CSVS, 15),
    "wrong_type": (wrong_type, YAMLS, 32),
}
TOTAL = sum(n for _, _, n in MUTATIONS.values())


def fuzz_cases(kind: str) -> list[tuple[str, bytes]]:
    """(file name, mutated bytes) for one mutation kind, drawn from a seeded generator."""
    fn, names, n = MUTATIONS[kind]
    rng = random.Random(f"{SEED}-{kind}")
    src = _sources()
    out = []
    for c in range(n):
        name = names[c % len(names)]
        out.append((name, fn(src[name], rng, name)))
    return out


@pytest.mark.parametrize("kind", list(MUTATIONS))
def test_fuzz(kind: str, tmp_path: Path) -> None:
    failures = []
    cases = fuzz_cases(kind)
    codes: dict[int | None, int] = {}
    for c, (name, data) in enumerate(cases):
        cwd = tmp_path / f"c{c}"
        cwd.mkdir()
        (cwd / name).write_bytes(data)
        args = ["solve", name, "--out", "out", "--quiet"]
        if name == "peg_in_hole.csv":
            args += ["--tool", "0,0,0.051"]
        r = run_cli(args, cwd)
        codes[r.code] = codes.get(r.code, 0) + 1
        text = r.stdout + r.stderr
        if r.crash or r.code not in (0, 1, 2) or "Traceback" in text:
            failures.append(f"case {c} ({name}): exit {r.code}\n"
                            f"{(r.crash or text).strip().splitlines()[-1]}")
            (tmp_path / f"failing-{c}-{name}").write_bytes(data)
        elif r.code == 2 and not r.stderr.strip():
            failures.append(f"case {c} ({name}): exit 2 without a message")
    print(f"fuzz {kind}: {len(cases)} cases, exit codes {dict(sorted(codes.items(), key=str))}")
    assert not failures, f"{len(failures)} of {len(cases)} {kind} cases failed:\n" + \
        "\n".join(failures)


def test_fuzz_case_count() -> None:
    """The bound the brief sets (about 150 cases in all), and the cases really differ."""
    assert 140 <= TOTAL <= 160
    for kind in MUTATIONS:
        cases = fuzz_cases(kind)
        assert cases == fuzz_cases(kind), "fuzz cases must be reproducible"
        assert len({d for _, d in cases}) > len(cases) // 2
