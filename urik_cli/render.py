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

from .kinematics import REASON_TEXT, posture_names
from .robots import Robot
from .rotations import matrix_to_rotvec

_OUT = Console(highlight=False, soft_wrap=True)


def _json(doc: Any) -> None:
    print(json.dumps(doc, indent=2, allow_nan=False))


def _deg(x: float) -> str:
    return f"{math.degrees(x):.2f}"


def robots_table(robots: list[Robot], as_json: bool) -> None:
    if as_json:
        _json([r.as_dict() for r in robots])
        return
    t = Table(title="Built-in robots (distal DH, metres; speeds deg/s, accelerations deg/s²)")
    for c in ("name", "d1", "a2", "a3", "d4", "d5", "d6", "max speed q1..q6", "max accel q1..q6"):
        t.add_column(c, justify="right" if c != "name" else "left")
    for r in robots:
        t.add_row(r.name, *(f"{getattr(r, k):g}" for k in ("d1", "a2", "a3", "d4", "d5", "d6")),
                  " ".join(f"{math.degrees(v):.0f}" for v in r.qdot_max),
                  " ".join(f"{math.degrees(v):.0f}" for v in r.qddot_max))
    _OUT.print(t)


def robot_detail(r: Robot, as_json: bool) -> None:
    if as_json:
        _json(r.as_dict())
        return
    t = Table(title=f"{r.name}", show_header=True)
    t.add_column("joint")
    t.add_column("a [m]", justify="right")
    t.add_column("d [m]", justify="right")
    t.add_column("alpha [rad]", justify="right")
    t.add_column("q_min..q_max [deg]", justify="right")
    t.add_column("max speed [deg/s]", justify="right")
    t.add_column("max accel [deg/s²]", justify="right")
    for h in range(6):
        t.add_row(f"q{h + 1}", f"{r.dh_a[h]:g}", f"{r.dh_d[h]:g}", f"{r.dh_alpha[h]:.4f}",
                  f"{_deg(r.q_min[h])} .. {_deg(r.q_max[h])}", f"{math.degrees(r.qdot_max[h]):.0f}",
                  f"{math.degrees(r.qddot_max[h]):.0f}")
    _OUT.print(t)
    _OUT.print(f"source: {escape(r.source)}")
    for n in r.notes:
        _OUT.print(f"note: {escape(n)}")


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
        _OUT.print(f"calibrated {r.name}: {escape(calibration.source)} "
                   f"(sha256 {calibration.sha256[:12]}); closed form refined to "
                   "1e-12 m / 1e-12 rad on the calibrated FK")
    t = Table(title=f"IK of p[{', '.join(f'{v:.4f}' for v in _pose6(T))}] on {r.name} "
              "(one column per branch i,j,k)", box=box.SIMPLE_HEAD, padding=(0, 1))
    t.add_column("", style="bold", no_wrap=True)
    for row in rows:
        t.add_column(f"{row['i']:+d}{row['j']:+d}{row['k']:+d}", justify="right", no_wrap=True,
                     min_width=7)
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
    _OUT.print(t)
    for row in rows:
        if not row["reachable"]:
            _OUT.print(f"{row['i']:+d},{row['j']:+d},{row['k']:+d}: unreachable, "
                       f"{escape(row['reason'])} (nearest reachable configuration shown)")


def epsilon_result(r: Robot, tol, G: np.ndarray, as_json: bool) -> None:
    if as_json:
        _json({"robot": r.name, **tol.as_dict(), "gradient_bounds": G.tolist()})
        return
    _OUT.print(f"robot {r.name}, f_c = {tol.fc:g} Hz, qdot_max = "
               + ", ".join(f"{v:.4g}" for v in tol.qdot_max) + " rad/s")
    for n in range(3):
        _OUT.print(f"eps{n + 1} = {tol.eps[n]:.3e}")
    _OUT.print(f"eps' (wrist, 4-bar) = {tol.eps_wrist:g}")
    _OUT.print(escape(tol.source))


def solve_summary(console: Console, run, out: Path) -> None:
    rep = run.report
    ev = [e for e in rep["events"] if e["kind"] not in ("singular_leave",)]
    if ev:
        t = Table(title=f"Events ({len(rep['events'])} in all)")
        for c in ("step", "t [s]", "kind", "detail"):
            t.add_column(c)
        shown = ev[:40]
        for e in shown:
            detail = {k: v for k, v in e.items() if k not in ("step", "t", "kind")}
            txt = ", ".join(f"{k}={_fmt(v)}" for k, v in detail.items())
            t.add_row(str(e["step"]), f"{e['t']:.4f}", e["kind"], escape(txt))
        console.print(t)
        if len(ev) > len(shown):
            console.print(f"... {len(ev) - len(shown)} more in {out / 'report.json'}")
    t = Table(title="Worst joint step and speed against the limits")
    t.add_column("joint")
    t.add_column("max |dq| per step [rad]", justify="right")
    t.add_column("bound", justify="right")
    t.add_column("max speed [rad/s]", justify="right")
    t.add_column("limit", justify="right")
    for h in range(6):
        over = rep["max_joint_step"][h] > rep["step_bound"][h]
        style = "red" if over else ""
        t.add_row(f"q{h + 1}", f"[{style}]{rep['max_joint_step'][h]:.5f}[/]" if style
                  else f"{rep['max_joint_step'][h]:.5f}", f"{rep['step_bound'][h]:.5f}",
                  f"{rep['max_joint_speed'][h]:.3f}", f"{rep['joint_speed_limit'][h]:.3f}")
    console.print(t)
    fe = rep["max_fk_error"]
    console.print(f"max FK error {fe['position']:.2e} m / {fe['orientation']:.2e} rad; "
                  f"midpoint deviation {rep['midpoint_deviation']['position']:.2e} m; "
                  f"{rep['timing']['us_per_pose']:.2f} µs/pose; start {tuple(rep['start_indices'])}"
                  f" ({escape(rep['start_note'])}), end {tuple(rep['end_indices'])}")
    for w in rep["warnings"]:
        console.print(f"[yellow]warning:[/] {escape(w)}")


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


def batch_summary(console: Console, rows: list) -> None:
    t = Table(title="Batch summary")
    for c in ("file", "exit", "poses", "output", "problems"):
        t.add_column(c)
    for f, code, n, out, probs in rows:
        t.add_row(escape(f), str(code), str(n), escape(str(out)), escape("; ".join(probs)))
    console.print(t)


def compare_table(console: Console, result: dict, as_json: bool) -> None:
    if as_json:
        _json(result)
        return
    t = Table(title=f"Strategies on {escape(result['source'])} ({result['steps']} poses, "
              f"eps = {', '.join(f'{e:.4g}' for e in result['eps'])})", box=box.SIMPLE_HEAD)
    for c in ("strategy", "max dq [rad]", "jumps", "switch", "4bar", "FK err m", "v/vmax",
              "µs/pose", "verdict"):
        t.add_column(c, no_wrap=True)
    for s in result["strategies"]:
        m = s["max_joint_step"]
        h = max(range(6), key=lambda n: m[n])
        joints = ",".join(s["jump_joints"])
        t.add_row(s["strategy"], f"{m[h]:.3f} q{h + 1}",
                  f"{s['jumps']}" + (f" {joints}" if joints else ""), str(s["switches"]),
                  str(s["fourbar_steps"]), f"{s['max_fk_error']['position']:.0e}",
                  f"{s['max_speed_ratio']:.1f}", f"{s['us_per_pose']:.1f}",
                  ("[green]" if s["ok"] else "[red]") + s["verdict"] + "[/]")
    console.print(t)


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
