"""Terminal rendering of library results (rich tables, JSON). The CLI's only output module."""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from rich import box
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from . import defaults
from .kinematics import REASON_TEXT, posture_names
from .robots import Robot
from .rotations import matrix_to_rotvec

_OUT = Console(highlight=False, soft_wrap=True)


def _table(title: str | None = None, **kw: Any) -> Table:
    """A table that stays readable piped and at 80 columns: no vertical rules, one space of
    padding, and cells that fold onto a second line instead of being cut with an ellipsis."""
    kw.setdefault("box", box.SIMPLE_HEAD)
    kw.setdefault("padding", (0, 1, 0, 0))
    kw.setdefault("pad_edge", False)
    kw.setdefault("show_edge", False)
    t = Table(**kw)
    t.urik_title = title  # type: ignore[attr-defined]  # printed by _show, wrapped
    return t


def _show(console: Console, t: Table) -> None:
    """Print a `_table`: its title wrapped to the terminal width, then the fitted table."""
    import textwrap

    title = getattr(t, "urik_title", None)
    if title:
        for line in textwrap.wrap(title, width=max(console.width, 40)):
            console.print(escape(line))
    with console.capture() as cap:
        console.print(_fit(t), width=max(console.width - 1, 40))
    # the last column's right padding counts in rich's width: render one narrower, strip it
    console.file.write("".join(line.rstrip() + "\n" for line in cap.get().splitlines()))


def _col(t: Table, name: str, right: bool = False, **kw: Any) -> None:
    kw.setdefault("overflow", "fold")
    t.add_column(escape(name), justify="right" if right else "left", **kw)


def _fit(t: Table) -> Table:
    """Give each column the width of its longest word (cells and header), so that rich wraps
    cells at spaces rather than cutting through a number when the terminal is narrow."""
    from rich.text import Text

    for col in t.columns:
        words = [w for cell in col.cells
                 for w in (cell.plain if isinstance(cell, Text) else Text.from_markup(str(cell))
                           .plain).split()]
        header = col.header.plain if isinstance(col.header, Text) else str(col.header)
        words += header.split()
        col.min_width = max((len(w) for w in words), default=1)
    return t


def _say(console: Console, text: str, markup: bool = False) -> None:
    """A long line of plain text wrapped to the terminal width (never cut)."""
    import textwrap

    for line in textwrap.wrap(text, width=max(console.width, 40), break_long_words=False,
                              break_on_hyphens=False) or [""]:
        console.print(line if markup else escape(line))


def _runs(values: list[str]) -> str:
    """``180 180 180 360 360 360`` -> ``180x3 360x3`` (how a speed list fits a table cell)."""
    out: list[str] = []
    for v in values:
        if out and out[-1].split("x")[0] == v:
            head, _, n = out[-1].partition("x")
            out[-1] = f"{head}x{int(n or 1) + 1}"
        else:
            out.append(v)
    return " ".join(out)


def _json(doc: Any) -> None:
    print(json.dumps(doc, indent=2, allow_nan=False))


def _deg(x: float) -> str:
    return f"{math.degrees(x):.2f}"


def robots_table(robots: list[Robot], as_json: bool) -> None:
    if as_json:
        _json([r.as_dict() for r in robots])
        return
    cb3 = ", ".join(r.name for r in robots if r.fc != defaults.FC)
    t = _table("Built-in robots: distal DH [m]; speed limits [deg/s] and acceleration "
               "limits [deg/s^2] of q1..q6 (180x3 = 180 on three joints)")
    for c in ("name", "d1", "a2", "a3", "d4", "d5", "d6", "speeds", "accels"):
        _col(t, c, right=c not in ("name", "speeds", "accels"))
    for r in robots:
        t.add_row(r.name, *(f"{getattr(r, k):g}" for k in ("d1", "a2", "a3", "d4", "d5", "d6")),
                  _runs([f"{math.degrees(v):.0f}" for v in r.qdot_max]),
                  _runs([f"{math.degrees(v):.0f}" for v in r.qddot_max]))
    _show(_OUT, t)
    if cb3:
        _say(_OUT, f"default f_c: {defaults.FC_CB3:g} Hz for the CB3 arms ({cb3}), "
                   f"{defaults.FC:g} Hz for the others")


def robot_detail(r: Robot, as_json: bool) -> None:
    if as_json:
        _json(r.as_dict())
        return
    t = _table(f"{r.name} (f_c {r.fc:g} Hz)")
    _col(t, "joint")
    _col(t, "a [m]", right=True)
    _col(t, "d [m]", right=True)
    _col(t, "alpha [rad]", right=True)
    _col(t, "q range [deg]", right=True)
    _col(t, "speed [deg/s]", right=True)
    _col(t, "accel [deg/s^2]", right=True)
    for h in range(6):
        t.add_row(f"q{h + 1}", f"{r.dh_a[h]:g}", f"{r.dh_d[h]:g}", f"{r.dh_alpha[h]:.4f}",
                  f"{math.degrees(r.q_min[h]):.0f}..{math.degrees(r.q_max[h]):.0f}",
                  f"{math.degrees(r.qdot_max[h]):.0f}", f"{math.degrees(r.qddot_max[h]):.0f}")
    _show(_OUT, t)
    _say(_OUT, f"source: {r.source}")
    for n in r.notes:
        _say(_OUT, f"note: {n}")


def _pose6(T: np.ndarray) -> list[float]:
    return [float(v) for v in T[:3, 3]] + [float(v) for v in matrix_to_rotvec(T[:3, :3])]


def _cal_brief(cal) -> dict:
    return {"source": cal.source, "sha256": cal.sha256, "form": cal.form}


def fk_result(r: Robot, q: np.ndarray, T: np.ndarray, P: np.ndarray, as_json: bool,
              calibration=None) -> None:
    pose = _pose6(T)
    if as_json:
        doc = {"robot": r.name, "q": q.tolist(), "pose": pose, "T": T.tolist(), "P": P.tolist()}
        if calibration is not None:
            doc["calibration"] = _cal_brief(calibration)
        _json(doc)
        return
    if calibration is not None:
        _OUT.print(f"calibrated {r.name}: {escape(calibration.source)} "
                   f"(sha256 {calibration.sha256[:12]})")
    _OUT.print("p[" + ", ".join(f"{v:.6f}" for v in pose) + "]")
    _OUT.print(f"P1 = {P[0]:+.6f}  P2 = {P[1]:+.6f}  P3 = {P[2]:+.6f}")


def ik_table(r: Robot, T: np.ndarray, sol, Tb: np.ndarray, tol, as_json: bool,
             reason_text: dict | None = None, calibration=None) -> None:
    reason_text = REASON_TEXT if reason_text is None else reason_text
    eps = np.asarray(tol.eps)
    rows = []
    for b in range(sol.q.shape[1]):
        i, j, k = (int(v) for v in sol.indices[b])
        q = sol.q[0, b]
        P = sol.P[0, b]
        reason = int(sol.reason[0, b])
        res_p = float(np.linalg.norm(Tb[b, :3, 3] - T[:3, 3]))
        res_r = float(np.abs(Tb[b, :3, :3] - T[:3, :3]).max())
        sing = [f"P{n + 1}" for n in range(3) if abs(P[n]) < eps[n]]
        rows.append({"i": i, "j": j, "k": k, "posture": dict(zip(
            ("shoulder", "wrist", "elbow"), posture_names(i, j, k))),
            "q": q.tolist(), "q_deg": np.degrees(q).tolist(), "P": P.tolist(),
            "reachable": reason == 0, "reason": reason_text[reason],
            "fk_residual": {"position": res_p, "rotation": res_r}, "singular": sing})
    if as_json:
        doc = {"robot": r.name, "eps": list(tol.eps), "solutions": rows}
        if calibration is not None:
            doc["calibration"] = _cal_brief(calibration)
            for b, row in enumerate(rows):
                row["same_branch"] = bool(sol.same_branch[0, b])
        _json(doc)
        return
    if calibration is not None:
        _say(_OUT, f"calibrated {r.name}: {calibration.source} "
             f"(sha256 {calibration.sha256[:12]}); closed form refined to "
             "1e-12 m / 1e-12 rad on the calibrated FK")
    t = _table(f"IK of p[{', '.join(f'{v:.4f}' for v in _pose6(T))}] on {r.name} "
               "(one column per branch i,j,k)")
    _col(t, "", style="bold")
    for row in rows:
        _col(t, f"{row['i']:+d}{row['j']:+d}{row['k']:+d}", right=True)
    abbrev = {"left": "L", "right": "R", "up": "up", "down": "dn", "undefined": "?"}
    t.add_row("sh/wr/el", *("/".join(abbrev[v] for v in row["posture"].values()) for row in rows))
    for h in range(6):
        t.add_row(f"q{h + 1} deg", *(f"{row['q_deg'][h]:.1f}" for row in rows))
    for h in range(6):
        t.add_row(f"q{h + 1} rad", *(f"{row['q'][h]:.3f}" for row in rows))
    for n in range(3):
        t.add_row(f"P{n + 1}", *(f"{row['P'][n]:+.3f}" for row in rows))
    t.add_row("FK res m", *(f"{row['fk_residual']['position']:.0e}" for row in rows))
    t.add_row("status", *(
        "[red]unreach[/]" if not row["reachable"]
        else (f"[yellow]{','.join(row['singular'])}=0[/]" if row["singular"] else "ok")
        for row in rows))
    _show(_OUT, t)
    for row in rows:
        if not row["reachable"]:
            _say(_OUT, f"{row['i']:+d},{row['j']:+d},{row['k']:+d}: unreachable, "
                 f"{row['reason']} (nearest reachable configuration shown)")


def epsilon_result(r: Robot, tol, G: np.ndarray, as_json: bool) -> None:
    if as_json:
        _json({"robot": r.name, **tol.as_dict(), "gradient_bounds": G.tolist()})
        return
    _say(_OUT, f"robot {r.name}, f_c = {tol.fc:g} Hz, qdot_max = "
         + ", ".join(f"{v:.4g}" for v in tol.qdot_max) + " rad/s")
    for n in range(3):
        _OUT.print(f"eps{n + 1} = {tol.eps[n]:.3e}")
    _OUT.print(f"eps' (wrist, 4-bar) = {tol.eps_wrist:g}")
    _say(_OUT, tol.source)


def solve_summary(console: Console, run, out: Path) -> None:
    rep = run.report
    ev = [e for e in rep["events"] if e["kind"] not in ("singular_leave",)]
    if ev:
        hidden = len(rep["events"]) - len(ev)
        t = _table(f"Events ({len(rep['events'])} in all" + (
            f"; {hidden} singular_leave in report.json only)" if hidden else ")"))
        for c in ("step", "t [s]", "kind", "detail"):
            _col(t, c, right=c in ("step", "t [s]"))
        shown = ev[:40]
        for e in shown:
            detail = {k: v for k, v in e.items() if k not in ("step", "t", "kind")}
            txt = ", ".join(f"{k}={_fmt(v)}" for k, v in detail.items())
            t.add_row(str(e["step"]), f"{e['t']:.4f}", e["kind"], escape(txt))
        _show(console, t)
        if len(ev) > len(shown):
            console.print(f"... {len(ev) - len(shown)} more in {out / 'report.json'}")
    t = _table("Worst joint step and speed against the limits")
    _col(t, "joint")
    _col(t, "max |dq| per step [rad]", right=True)
    _col(t, "bound", right=True)
    _col(t, "max speed [rad/s]", right=True)
    _col(t, "limit", right=True)
    for h in range(6):
        over = rep["max_joint_step"][h] > rep["step_bound"][h]
        style = "red" if over else ""
        t.add_row(f"q{h + 1}", f"[{style}]{rep['max_joint_step'][h]:.5f}[/]" if style
                  else f"{rep['max_joint_step'][h]:.5f}", f"{rep['step_bound'][h]:.5f}",
                  f"{rep['max_joint_speed'][h]:.3f}", f"{rep['joint_speed_limit'][h]:.3f}")
    _show(console, t)
    fe = rep["max_fk_error"]
    _say(console, f"max FK error {fe['position']:.2e} m / {fe['orientation']:.2e} rad; "
         f"midpoint deviation {rep['midpoint_deviation']['position']:.2e} m; "
         f"{rep['timing']['us_per_pose']:.2f} us/pose; start {tuple(rep['start_indices'])}"
         f" ({rep['start_note']}), end {tuple(rep['end_indices'])}")
    warn = Console(stderr=True, highlight=False, soft_wrap=True)
    for w in rep["warnings"]:
        warn.print(f"[yellow]warning:[/] {escape(w)}")


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "(" + ",".join(_fmt(x) for x in v) + ")"
    return str(v)


def verdict(console: Console, run, out: Path) -> None:
    rep = run.report
    name = escape(str(run.source))
    if rep["ok"]:
        console.print(f"[green]OK[/] {name}: {rep['steps']} poses, continuous, within limits, "
                      f"every pose reached -> {escape(str(out))}")
    else:
        console.print(f"[red]VIOLATIONS[/] {name}: " + escape("; ".join(rep["violations"]))
                      + f" -> {escape(str(out))}")


def solve_json(rows: list, worst: int) -> None:
    """`urik solve --json`: one document, one entry per input."""
    runs = []
    for f, code, n, out, probs, rep in rows:
        entry: dict[str, Any] = {"source": f, "out": str(out), "exit_code": code, "steps": n,
                                 "ok": bool(rep["ok"]) if rep else False,
                                 "violations" if rep else "error": probs if rep else probs[0]}
        if rep:
            entry.update(start_indices=rep["start_indices"], end_indices=rep["end_indices"],
                         counts=rep["counts"], warnings=rep["warnings"])
        runs.append(entry)
    _json({"exit_code": worst, "runs": runs})


def written_json(command: str, written: list[Path], warnings: list[str], **facts: Any) -> None:
    """``--json`` of a command that writes files (export-urscript, export-ros2, plot): one
    document naming them, the warnings, and ``facts`` about what was written."""
    _json({"command": command, "written": [str(p) for p in written],
           "warnings": list(warnings), **facts})


def error_json(e, flags=None) -> None:
    """``--json`` of a command that failed (a `UrikError`): the one document on stdout, its
    option names spelled as ``flags`` (the command line's) like the error line."""
    from .errors import name_options

    def named(text):
        return None if text is None else name_options(text, flags)

    _json({"ok": False, "exit_code": e.exit_code, "error": e.render(flags),
           "what": named(e.what), "where": named(e.where), "fix": named(e.fix)})


def stream_json(st, output: Path, error, flags=None) -> None:
    """`urik stream -o FILE --json`: one document when the stream ends (``error``: the
    UrikError that ended it, None at the end of the input)."""
    stopped = error is not None and type(error).__name__ == "StreamStopped"
    _json({"command": "stream", "output": str(output), "robot": st.robot.name,
           "rows": st.rows, "ok": error is None, "stopped": stopped,
           "exit_code": 0 if error is None else error.exit_code,
           "error": None if error is None else error.render(flags),
           "tolerances": st.tol.as_dict()})


def batch_summary(console: Console, rows: list) -> None:
    """The batch table, or, when its longest words (paths) do not fit the width, one entry per
    file: ``FILE: exit C, N poses -> OUT`` and its problems below, wrapped and indented."""
    t = _table("Batch summary")
    for c in ("file", "exit", "poses", "output", "problems"):
        _col(t, c, right=c in ("exit", "poses"))
    for f, code, n, out, probs, _ in rows:
        t.add_row(escape(f), str(code), str(n), escape(str(out)), escape("; ".join(probs)))
    _fit(t)
    if sum(c.min_width or 1 for c in t.columns) + len(t.columns) - 1 <= max(console.width - 1,
                                                                          40):
        _show(console, t)
        return
    import textwrap

    console.print("Batch summary")
    width = max(console.width, 40)
    for f, code, n, out, probs, _ in rows:
        for text, first in ((f"{f}: exit {code}, {n} poses -> {out}", ""),
                            ("; ".join(probs), "    ")):
            for line in textwrap.wrap(text, width=width, initial_indent=first,
                                      subsequent_indent="    ", break_long_words=False,
                                      break_on_hyphens=False):
                console.print(escape(line))


def compare_table(console: Console, result: dict, as_json: bool) -> None:
    if as_json:
        _json(result)
        return
    t = _table(f"Strategies on {escape(result['source'])} ({result['steps']} poses, "
               f"eps = {', '.join(f'{e:.4g}' for e in result['eps'])})")
    # (time per pose: in compare.json / --json; it is the one number that varies run to run)
    for c in ("strategy", "max dq [rad]", "jump steps", "switch", "4bar", "FK err [m]",
              "v/vmax", "verdict"):
        _col(t, c, right=c not in ("strategy", "jump steps", "verdict"))
    for s in result["strategies"]:
        m = s["max_joint_step"]
        h = max(range(6), key=lambda n: m[n])
        joints = ",".join(s["jump_joints"])
        jumped = f" ({joints.replace(',', ' ')})" if joints else ""
        t.add_row(s["strategy"], f"{m[h]:.3f} q{h + 1}", f"{s['jumps']}{jumped}",
                  str(s["switches"]),
                  str(s["fourbar_steps"]), f"{s['max_fk_error']['position']:.0e}",
                  f"{s['max_speed_ratio']:.1f}",
                  ("[green]" if s["ok"] else "[red]") + s["verdict"] + "[/]")
    _show(console, t)


@contextmanager
def progress(console: Console, total: int, what: str, enabled: bool = True
             ) -> Iterator[Callable[[str], None]]:
    """A transient rich progress bar on a terminal, shown only once the work has lasted 0.5 s
    (nothing at all when piped, under --quiet, or for quick work). Yields ``step(label)``,
    called at each stage boundary."""
    if not enabled or not console.is_terminal:
        yield lambda label: None
        return
    from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    bar = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                   TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                   console=console, transient=True)
    task = bar.add_task(what, total=total)
    timer = threading.Timer(0.5, bar.start)
    timer.daemon = True
    timer.start()

    def step(label: str) -> None:
        bar.update(task, advance=1, description=f"{what}: {label}")

    try:
        yield step
    finally:
        timer.cancel()
        bar.stop()
