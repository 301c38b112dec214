"""joints.csv + report.json reader: contract, speed, and errors that name line and column."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from urik_cli.errors import InputError
from urik_cli.jointfile import HEADER, read_joint_file
from urik_cli.robots import HOME_Q, get_robot


def smooth_q(n: int, fc: float = 500.0, amp: float = 0.3) -> np.ndarray:
    """Rest to rest: q0 + A_h (1 - cos(pi t / T)) / 2 over T = (n - 1) / fc, a different A_h per
    joint (|A_h| <= amp), scaled down on short paths so that the peak acceleration
    A pi^2 / (2 T^2) stays <= 1 rad/s^2 (and the speed far below every UR joint limit)."""
    q0 = np.asarray(HOME_Q, dtype=float)
    if n < 2:
        return np.tile(q0, (max(n, 0), 1))
    T = (n - 1) / fc
    A = amp * np.array([1.0, -0.8, 0.6, -0.9, 0.7, -0.5])
    A *= min(1.0, 2 * T * T / (math.pi**2 * amp))
    tau = np.arange(n) / (n - 1)
    return q0 + np.outer(0.5 * (1 - np.cos(math.pi * tau)), A)


def write_trajectory(folder: Path, q: np.ndarray, *, fc: float = 500.0, robot: str = "ur5e",
                     events: dict[int, str] | None = None, report: dict | None | bool = True,
                     t: np.ndarray | None = None) -> Path:
    """Write joints.csv (+ report.json unless report is False) following the solve contract."""
    folder.mkdir(parents=True, exist_ok=True)
    n = q.shape[0]
    t = np.arange(n) / fc if t is None else t
    events = events or {}
    rows = [HEADER]
    for s in range(n):
        cells = [str(s), repr(float(t[s]))] + [repr(float(v)) for v in q[s]]
        cells += ["1", "-1", "1", "0.4", "-0.1", "0.3", events.get(s, "")]
        rows.append(",".join(cells))
    path = folder / "joints.csv"
    text = "\n".join(rows) + "\n"
    path.write_text(text, encoding="ascii")
    if report is not False:
        r = get_robot(robot)
        doc = {
            "joints_csv": {"rows": n, "sha256": hashlib.sha256(text.encode()).hexdigest()},
            "robot": r.name, "robot_model": r.model(),
            "robot_dh": r.as_dict()["dh"], "strategy": "switch", "fc": fc,
            "eps": [1e-3, 1e-3, 1e-3], "eps_wrist": 1e-9, "steps": n, "step_margin": 1e-6,
            "ok": True, "events": [], "unreachable": [],
            "max_joint_step": [0.0] * 6, "max_joint_speed": [0.0] * 6,
            "source": "samples/x.yaml",
        }
        if isinstance(report, dict):
            doc.update(report)
        (folder / "report.json").write_text(json.dumps(doc), encoding="utf-8")
    return path


def test_round_trip_exact(tmp_path: Path) -> None:
    q = smooth_q(300)
    path = write_trajectory(tmp_path, q, events={5: "singular_enter|branch_switch"})
    jf = read_joint_file(path)
    assert jf.q.shape == (300, 6) and jf.q.dtype == np.float64
    np.testing.assert_array_equal(jf.q, q)  # repr floats: exact
    np.testing.assert_array_equal(jf.t, np.arange(300) / 500.0)
    assert jf.indices.tolist()[0] == [1, -1, 1]
    assert jf.events[5] == "singular_enter|branch_switch" and jf.events[4] == ""
    assert jf.report is not None and jf.report["robot"] == "ur5e"
    assert jf.line_of(5) == 7


def test_no_report_gives_none(tmp_path: Path) -> None:
    path = write_trajectory(tmp_path, smooth_q(3), report=False)
    assert read_joint_file(path).report is None


def test_single_row(tmp_path: Path) -> None:
    jf = read_joint_file(write_trajectory(tmp_path, smooth_q(1)))
    assert jf.n == 1



def _corrupt(tmp_path: Path, line: int, col: int, value: str) -> Path:
    path = write_trajectory(tmp_path, smooth_q(10))
    lines = path.read_text().splitlines()
    cells = lines[line - 1].split(",")
    cells[col - 1] = value
    lines[line - 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_nonfinite_joint_names_row_and_joint(tmp_path: Path, value: str) -> None:
    path = _corrupt(tmp_path, line=6, col=5, value=value)  # q3 of step 4
    with pytest.raises(InputError) as e:
        read_joint_file(path)
    assert ":6, column 5 (q3)" in str(e.value) and "q3" in e.value.what


def test_not_a_number_names_line_and_column(tmp_path: Path) -> None:
    path = _corrupt(tmp_path, line=4, col=7, value="0.1x")
    with pytest.raises(InputError, match=r":4, column 7 \(q5\)"):
        read_joint_file(path)


def test_wrong_column_count(tmp_path: Path) -> None:
    path = write_trajectory(tmp_path, smooth_q(5))
    lines = path.read_text().splitlines()
    lines[3] += ",extra"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r":4: 16 columns"):
        read_joint_file(path)


def test_wrong_header(tmp_path: Path) -> None:
    path = write_trajectory(tmp_path, smooth_q(5))
    path.write_text(path.read_text().replace("q1,q2", "q2,q1", 1))
    with pytest.raises(InputError, match=r":1: header"):
        read_joint_file(path)


def test_bad_branch_step_time_event(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r":3, column 9 \(i\)"):
        read_joint_file(_corrupt(tmp_path / "a", 3, 9, "0"))
    with pytest.raises(InputError, match=r":5, column 1 \(step\)"):
        read_joint_file(_corrupt(tmp_path / "b", 5, 1, "7"))
    with pytest.raises(InputError, match=r":5, column 2 \(t\)"):
        read_joint_file(_corrupt(tmp_path / "c", 5, 2, "0.0"))
    with pytest.raises(InputError, match=r"unknown event 'oops'"):
        read_joint_file(_corrupt(tmp_path / "d", 5, 15, "jump|oops"))


def test_empty_and_missing(tmp_path: Path) -> None:
    (tmp_path / "joints.csv").write_text(HEADER + "\n")
    with pytest.raises(InputError, match="no joint rows"):
        read_joint_file(tmp_path / "joints.csv")
    with pytest.raises(InputError, match="cannot read"):
        read_joint_file(tmp_path / "absent.csv")


def test_bad_report(tmp_path: Path) -> None:
    path = write_trajectory(tmp_path, smooth_q(3))
    (tmp_path / "report.json").write_text('{"robot": "ur5e",\n "fc": }')
    with pytest.raises(InputError, match=r"report.json:2:"):
        read_joint_file(path)
    (tmp_path / "report.json").write_text(json.dumps({"fc": -1}))
    with pytest.raises(InputError, match="fc"):
        read_joint_file(path)


def test_smooth_q_within_speed_limits() -> None:
    q = smooth_q(2000)
    step = np.abs(np.diff(q, axis=0)).max()
    assert step <= math.pi / 500  # ur5e: 180 deg/s


def test_blocks_read_as_one_file_and_errors_name_the_file_line(tmp_path: Path,
                                                             monkeypatch) -> None:
    """Long files are read in blocks of lines: tiny blocks give the same trajectory, and a
    bad row in a later block (or at a block boundary) is named by its line in the file."""
    import urik_cli.jointfile as jfmod

    q = smooth_q(50)
    path = write_trajectory(tmp_path, q, events={17: "jump", 49: "singular_leave"})
    whole = read_joint_file(path)
    monkeypatch.setattr(jfmod, "_BLOCK_BYTES", 300)  # ~1-2 rows per block
    small = read_joint_file(path)
    for f in ("q", "t", "indices", "steps"):
        np.testing.assert_array_equal(getattr(small, f), getattr(whole, f))
    assert small.events == whole.events and small.events[17] == "jump"
    lines = path.read_text().splitlines()
    for line, col, value, match in [(40, 2, "0.0", r":40, column 2 \(t\)"),
                                    (33, 1, "3", r":33, column 1 \(step\)"),
                                    (45, 6, "nan", r":45, column 6 \(q4\)"),
                                    (29, 10, "2", r":29, column 10 \(j\)")]:
        bad = list(lines)
        cells = bad[line - 1].split(",")
        cells[col - 1] = value
        bad[line - 1] = ",".join(cells)
        path.write_text("\n".join(bad) + "\n")
        with pytest.raises(InputError, match=match):
            read_joint_file(path)
    path.write_bytes(("\n".join(lines[:37]) + "\n" + lines[37] + "\u00e9\n").encode("utf-8"))
    with pytest.raises(InputError, match=r"non-ASCII byte") as e:
        read_joint_file(path)
    assert str(e.value).startswith(f"{path}:38"), str(e.value)
    path.write_text("\r\n".join(lines) + "\r\n")  # CRLF line ends
    np.testing.assert_array_equal(read_joint_file(path).q, whole.q)
