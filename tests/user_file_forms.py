"""The hidden set of issue 16, written out: one plain pose path per model, rewritten in the
forms UR users' files come in (RTDE recordings, ``p[...]`` lines, CSVs with extra and
unit-labelled columns, world-frame paths). Each `Case` names its equivalent plain CSV (same
numbers where the form allows it) so a test can check both solve to the same joints.

Run as a script (``python tests/user_file_forms.py``) it prints the battery's table."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from urik_cli.kinematics import fk
from urik_cli.paths import pose_rows
from urik_cli.robots import get_robot
from urik_cli.rotations import matrix_to_quat, matrix_to_rpy, rotvec_to_matrix

#: model -> (start posture [rad], joint moves [rad], seconds): rest-to-rest, regular, reachable.
MODELS = {
    "ur5e": ((0.3, -1.4, 1.6, -1.8, -1.5, 0.4), (0.05, -0.05, 0.05, 0.05, -0.05, 0.05), 0.6),
    # ur10e: the tool crosses |r| = pi (row 0 is exactly pi, then r flips as UR's does)
    "ur10e": ((0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.05),
              (0.04, 0.03, -0.04, 0.0, 0.0, -0.1), 0.5),
    "ur3": ((0.3, -1.4, 1.6, -1.8, -1.5, 0.4), (0.05, -0.05, 0.05, 0.05, -0.05, 0.05), 0.8),
    "ur20": ((-0.4, -1.8, 1.9, -1.6, -1.4, 1.0), (0.03, 0.02, -0.03, 0.04, 0.03, -0.04), 0.5),
}
T0 = 86417.552  # controller time of the first recorded sample [s]


@dataclass
class Case:
    """A user file (``name`` -> text) solved with ``args``, against the plain CSV ``ref``
    solved with ``ref_args``. ``exact``: the same numbers reach the solver (joints must be
    identical); ``refused``: the form must be refused, its message containing each string."""

    form: str
    name: str
    text: str | bytes
    args: tuple[str, ...] = ()
    ref: str = ""
    ref_args: tuple[str, ...] = ()
    exact: bool = True
    refused: tuple[str, ...] = ()
    extra: dict[str, str] = field(default_factory=dict)


def joint_path(model: str) -> tuple[np.ndarray, np.ndarray]:
    """(q (N, 6), t (N,)): a cubic rest-to-rest joint move sampled at the model's f_c."""
    q0, dq, secs = MODELS[model]
    fc = get_robot(model).fc
    n = int(round(secs * fc)) + 1
    tau = np.linspace(0.0, 1.0, n)[:, None]
    q = np.asarray(q0) + np.asarray(dq) * (tau * tau * (3.0 - 2.0 * tau))
    return q, np.arange(n) / fc


def _f(v: float) -> str:
    return repr(float(v))


def _table(head: list[str], rows: np.ndarray, delim: str = ",", fmt=_f, eol: str = "\n") -> str:
    return eol.join([delim.join(head), *(delim.join(fmt(v) for v in r) for r in rows)]) + eol


def _T(rows: np.ndarray) -> np.ndarray:
    T = np.tile(np.eye(4), (rows.shape[0], 1, 1))
    T[:, :3, :3] = rotvec_to_matrix(rows[:, 3:])
    T[:, :3, 3] = rows[:, :3]
    return T


def _pose(v) -> np.ndarray:
    B = np.eye(4)
    B[:3, :3] = rotvec_to_matrix(np.asarray(v[3:], dtype=float))
    B[:3, 3] = v[:3]
    return B


def _flip(r: np.ndarray) -> np.ndarray:
    """The pendant's other rotation vector of the same rotation: r * (1 - 2 pi / |r|)."""
    n = np.linalg.norm(r, axis=1, keepdims=True)
    return r * (1.0 - 2.0 * math.pi / n)


#: Mounts: the robot base's pose in the cell frame (m, rad).
BASES = {
    "wall": (0.40, -1.10, 1.35, 0.0, math.pi / 2, 0.0),       # 90 deg about y
    "ceiling": (1.20, 0.35, 2.40, math.pi, 0.0, 0.0),         # 180 deg about x
    "table": (0.80, -0.20, 0.75, 0.0, 0.0, math.pi / 2),
    "far-cell": (3.60, 4.20, 0.90, 0.0, 0.0, -math.pi / 2),   # a big cell: > 5 m from origin
}


def cases(model: str) -> list[Case]:
    robot = get_robot(model)
    q, t = joint_path(model)
    tool = (0.0, 0.0, 0.051, 0.0, 0.0, 0.0) if model == "ur5e" else None
    rows = pose_rows(fk(robot, q, None if tool is None else _pose(tool)))
    N = rows.shape[0]
    rng = np.random.default_rng(16)
    big = robot.fc == 500.0
    jitter = (np.arange(N) * 0.002 + rng.uniform(-4e-6, 4e-6, N)) if big else None
    ts = T0 + t
    rel = ts - ts[0]  # what urik computes from the timestamps (identical numbers)
    q_rec = q.copy()
    # the measured wrist 1 sits a turn away: only the recording knows it
    q_rec[:, 3] -= math.copysign(2 * math.pi, q[0, 3])
    base = ["--robot", model]
    tl = ("--tool", ",".join(_f(v) for v in tool)) if tool else ()
    sq = ("--start-q", ",".join(_f(v) for v in q_rec[0]))
    out: list[Case] = []

    plain = _table(["t", "x", "y", "z", "rx", "ry", "rz"], np.column_stack([t, rows]))
    plain_rel = _table(["t", "x", "y", "z", "rx", "ry", "rz"], np.column_stack([rel, rows]))
    plain_nt = _table(["x", "y", "z", "rx", "ry", "rz"], rows)
    refs = {"plain.csv": plain, "plain_rel.csv": plain_rel, "plain_nt.csv": plain_nt}

    def case(form, name, text, args=(), ref="plain.csv", ref_args=(), **kw):
        out.append(Case(form, name, text, (*base, *tl, *args), ref, (*base, *tl, *ref_args),
                        **kw))

    # --- RTDE recordings -----------------------------------------------------------------
    def rtde_cols(with_q: bool, with_target: bool, times=rel, off=T0):
        cols: list[tuple[str, np.ndarray]] = [("timestamp", off + times)]
        vec = {"target_q": q_rec + 1e-5, "target_qd": np.zeros((N, 6)),
               "actual_q": q_rec, "actual_qd": np.zeros((N, 6)),
               "actual_current": np.full((N, 6), 0.31),
               "actual_TCP_pose": rows, "actual_TCP_speed": np.zeros((N, 6)),
               "actual_TCP_force": np.full((N, 6), -1.5),
               "target_TCP_pose": rows + 1e-4}
        for name, v in vec.items():
            if (name.startswith("actual_q") and not with_q) or (
                    name.startswith("target_q") and not with_target):
                continue
            cols += [(f"{name}_{k}", v[:, k]) for k in range(6)]
        cols += [("robot_mode", np.full(N, 7.0)), ("safety_mode", np.ones(N)),
                 ("actual_digital_output_bits", np.zeros(N)), ("speed_scaling", np.ones(N)),
                 ("runtime_state", np.full(N, 2.0))]
        return [c for c, _ in cols], np.column_stack([v for _, v in cols])

    ints = {"robot_mode", "safety_mode", "actual_digital_output_bits", "runtime_state"}

    def rtde_text(names, data, delim, fmt=_f, eol="\n"):
        body = [delim.join(str(int(v)) if n in ints else fmt(v) for n, v in zip(names, r))
                for r in data]
        return eol.join([delim.join(names), *body]) + eol

    names, data = rtde_cols(True, True)
    rec = rtde_text(names, data, " ")
    case("RTDE record.py (space), actual_q", "rec_space.csv", rec, ref="plain_rel.csv",
         ref_args=sq)
    case("RTDE record.py, .txt, trailing blank line", "rec.txt", rec + "\n",
         ref="plain_rel.csv", ref_args=sq)
    case("RTDE record.py, CRLF", "rec_crlf.csv", rec.replace("\n", "\r\n"), ref="plain_rel.csv",
         ref_args=sq)
    case("RTDE record.py, UTF-8 BOM", "rec_bom.csv", "\ufeff" + rec, ref="plain_rel.csv",
         ref_args=sq)
    case("RTDE record.py, leading comment", "rec_comment.csv",
         "# recorded with record.py --frequency 500\n" + rec, ref="plain_rel.csv", ref_args=sq)
    case("RTDE record.py, --start-q wins", "rec_sq.csv", rec,
         args=("--start-q", "[" + ", ".join(_f(v) for v in q[0]) + "]"), ref="plain_rel.csv",
         ref_args=("--start-q", ",".join(_f(v) for v in q[0])))
    other = "ur10e" if model != "ur10e" else "ur5e"
    out.append(Case(f"RTDE record.py solved as {other}", "rec_model.csv", rec,
                    ("--robot", other, *tl), refused=("robot model differs", other)))
    if tool is not None:
        out.append(Case("RTDE record.py solved without the controller's TCP", "rec_notool.csv",
                        rec, tuple(base), refused=("TCP offset", "--tool")))
    out.append(Case("RTDE record.py with a --base", "rec_base.csv", rec,
                    (*base, *tl, "--base", ",".join(map(_f, BASES["table"]))),
                    refused=("drop --base", "base frame")))
    n2, d2 = rtde_cols(False, False)
    case("RTDE record.py, no joints", "rec_noq.csv", rtde_text(n2, d2, " "),
         ref="plain_rel.csv")
    n3, d3 = rtde_cols(False, True)
    case("RTDE record.py, target_q only", "rec_tq.csv", rtde_text(n3, d3, " "),
         ref="plain_rel.csv", ref_args=("--start-q", ",".join(_f(v) for v in q_rec[0] + 1e-5)))
    names_c, data_c = rtde_cols(True, False)
    case("ur_rtde (comma), actual_q", "rtde_rec.csv", rtde_text(names_c, data_c, ","),
         ref="plain_rel.csv", ref_args=sq)
    six = "{:.6f}".format
    rows6 = np.array([[float(six(v)) for v in r] for r in rows])
    q6 = np.array([[float(six(v)) for v in r] for r in q_rec])
    ts6 = np.array([float(six(v)) for v in ts])
    refs["plain6.csv"] = _table(["t", "x", "y", "z", "rx", "ry", "rz"],
                                np.column_stack([ts6 - ts6[0], rows6]))
    case("ur_rtde, 6 decimals, CRLF, BOM", "rtde6.csv",
         "\ufeff" + rtde_text(names_c, data_c, ",", six, "\r\n"), ref="plain6.csv",
         ref_args=("--start-q", ",".join(_f(v) for v in q6[0])))
    if jitter is not None:
        refs["plain_jit.csv"] = _table(["t", "x", "y", "z", "rx", "ry", "rz"],
                                       np.column_stack([(T0 + jitter) - (T0 + jitter[0]), rows]))
        nj, dj = rtde_cols(True, False, times=jitter)
        case("ur_rtde, 500 Hz jittered clock", "rtde_jit.csv", rtde_text(nj, dj, ","),
             ref="plain_jit.csv", ref_args=sq)

    # --- p[...] files ----------------------------------------------------------------------
    def lit(r, sep=", "):
        return "p[" + sep.join(_f(v) for v in r) + "]"

    case("p[...] lines, ', '", "poses.txt", "\n".join(lit(r) for r in rows) + "\n",
         ref="plain_nt.csv")
    if tool is not None:
        case("p[...] lines, --tool p[...]", "poses_tl.txt", "\n".join(lit(r) for r in rows),
             args=("--tool", lit(tool)), ref="plain_nt.csv")
    case("p[...] no spaces, .csv", "poses.csv", "\n".join(lit(r, ",") for r in rows),
         ref="plain_nt.csv")
    case("p[...], trailing comma after ]", "poses_tc.txt",
         "\n".join(lit(r) + "," for r in rows) + "\n", ref="plain_nt.csv")
    case("p[...], blank lines and comments", "poses_bl.txt",
         "# from the pendant\n\n" + "\n\n".join("  " + lit(r) + "  " for r in rows) + "\n\n",
         ref="plain_nt.csv")
    case("[...] lines (no p)", "poses_np.txt",
         "\n".join("[" + ", ".join(_f(v) for v in r) + "]" for r in rows) + "\n",
         ref="plain_nt.csv")
    case("p[...] CRLF + BOM", "poses_crlf.txt",
         "\ufeff" + "\r\n".join(lit(r) for r in rows) + "\r\n", ref="plain_nt.csv")
    if tool is not None:
        out.append(Case("p[...] with '# urik tool' directive", "poses_tool.txt",
                        "# urik tool: " + ",".join(_f(v) for v in tool) + "\n"
                        + "\n".join(lit(r) for r in rows) + "\n", tuple(base), "plain_nt.csv",
                        (*base, *tl)))
    out.append(Case("p[...] with '# urik robot' (no --robot)", "poses_robot.txt",
                    f"# urik robot: {model}\n" + "\n".join(lit(r) for r in rows) + "\n",
                    tl, "plain_nt.csv", (*base, *tl)))
    case("URScript movel(p[...], a=, v=) lines", "script.txt",
         "\n".join(f"movel({lit(r)}, a=1.2, v=0.25)" for r in rows) + "\n",
         refused=("URScript", "one a line"))
    flipped = rows.copy()
    n = np.linalg.norm(rows[:, 3:], axis=1)
    sel = n > 2.5  # every row here: |r| is 2.9..3.14159 (ur10e crosses pi)
    flipped[sel, 3:] = _flip(rows[sel, 3:])
    if sel.any():
        case("p[...], the other vector r(1 - 2 pi/|r|)", "poses_flip.txt",
             "\n".join(lit(r) for r in flipped) + "\n", ref="plain_nt.csv", exact=False)
        alt = rows.copy()
        alt[::2, 3:] = flipped[::2, 3:]
        case("RTDE, every other row the other vector", "rec_alt.csv",
             rtde_text(["timestamp", *(f"actual_TCP_pose_{k}" for k in range(6))],
                       np.column_stack([ts, alt]), ","), ref="plain_rel.csv", exact=False)
        case("CSV, the other vector r(1 - 2 pi/|r|)", "flip.csv",
             _table(["t", "x", "y", "z", "rx", "ry", "rz"], np.column_stack([t, flipped])),
             exact=False)
    mmdeg = np.column_stack([rows[:, :3] * 1000.0, np.degrees(rows[:, 3:])])
    case("p[...] in mm/deg + --units mm --angles deg", "poses_mm.txt",
         "\n".join(lit(r) for r in mmdeg) + "\n", args=_mmdeg_tool(tool), ref="plain_nt.csv",
         exact=False)

    # --- CSVs with extra / unit-labelled / reordered columns ------------------------------
    txt = [",".join([_f(tt), *map(_f, r), "0.25", "1", '"pick #3, slow"'])
           for tt, r in zip(t, rows)]
    case("CSV + speed, digital_out, quoted comment", "extra.csv",
         "t,x,y,z,rx,ry,rz,speed,digital_out,comment\n" + "\n".join(txt) + "\n")
    txt = [",".join([_f(tt), *map(_f, r), "approach"]) for tt, r in zip(t, rows)]
    case("CSV + text label column", "label.csv",
         "t,x,y,z,rx,ry,rz,label\n" + "\n".join(txt) + "\n")
    conv = np.column_stack([t, rows[:, :3] * 1000.0, np.degrees(rows[:, 3:])])
    case("x (mm), rx [deg]", "units.csv",
         _table(["t", "x (mm)", "y (mm)", "z (mm)", "rx [deg]", "ry [deg]", "rz [deg]"], conv),
         exact=False)
    case("x [mm], rx [°], speed [mm/s], force (N), t (ms)", "deg_sign.csv",
         _table(["t (ms)", "x [mm]", "y [mm]", "z [mm]", "rx [°]", "ry [°]", "rz [°]",
                 "speed [mm/s]", "force (N)"],
                np.column_stack([t * 1000.0, conv[:, 1:], np.full(N, 250.0), np.zeros(N)])),
         exact=False)
    out[-1].extra["note"] = "units on ignored columns do not count"
    case("Rx (deg) with --units mm for x,y,z", "paren_deg.csv",
         _table(["t", "x", "y", "z", "Rx (deg)", "Ry (deg)", "Rz (deg)"], conv),
         args=("--units", "mm", *_mmdeg_tool(tool)[4:]), exact=False)
    case("X [m], Rx [rad], T [s] (caps)", "caps.csv",
         _table(["T [s]", "X [m]", "Y [m]", "Z [m]", "Rx [rad]", "Ry [rad]", "Rz [rad]"],
                np.column_stack([t, rows])))
    case("Time,X,Y,Z,Rx,Ry,Rz mixed case", "case.csv",
         _table(["Time", "X", "Y", "Z", "Rx", "Ry", "Rz"], np.column_stack([t, rows])))
    case("timestamp column (controller clock), plain CSV", "stamped.csv",
         _table(["timestamp", "x", "y", "z", "rx", "ry", "rz"], np.column_stack([ts, rows])),
         ref="plain_rel.csv")
    slow = np.arange(N) * 0.008  # the same poses logged at 125 Hz: the path takes 4x longer
    refs["plain_125.csv"] = _table(["t", "x", "y", "z", "rx", "ry", "rz"],
                                   np.column_stack([slow, rows]))
    case("time [s] column at 125 Hz", "time125.csv",
         _table(["time [s]", "x", "y", "z", "rx", "ry", "rz"], np.column_stack([slow, rows])),
         ref="plain_125.csv")
    case("x_mm, rx_deg", "underscore.csv",
         _table(["t", "x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg"], conv), exact=False)
    case("x [mm] but rx..rz unlabelled, --angles deg", "half.csv",
         _table(["t", "x [mm]", "y [mm]", "z [mm]", "rx", "ry", "rz"], conv),
         args=("--angles", "deg", *_deg_tool(tool)), exact=False)
    case("rx..rz in degrees, no unit, no --angles", "deg_as_rad.csv",
         _table(["t", "x", "y", "z", "rx", "ry", "rz"],
                np.column_stack([t, rows[:, :3], np.degrees(rows[:, 3:])])),
         refused=("look like degrees", "--angles deg"))
    tilt = np.zeros((N, 3))
    tilt[:, 1] = np.round(np.linspace(0.0, 5.0, N) * 2.0) / 2.0  # 0 .. 5 deg, by 0.5
    case("rx..rz hand-written degrees below 2 pi, no unit", "deg_small.csv",
         _table(hdr := ["t", "x", "y", "z", "rx", "ry", "rz"], np.column_stack([t, rows[:, :3],
                                                                              tilt])),
         refused=("whole or half number", "--angles deg"))

    def short(v):  # as a hand-written list prints them: .1234, -.5 (the same numbers)
        txt = _f(v)
        return txt.replace("0.", ".", 1) if txt.startswith(("0.", "-0.")) else txt

    case("numbers written '.1234', '-.5'", "short.csv",
         _table(["t", "x", "y", "z", "rx", "ry", "rz"], np.column_stack([t, rows]), fmt=short))
    case("p[...] with numbers written '-.4927'", "short.txt",
         "\n".join("p[" + ", ".join(short(v) for v in r) + "]" for r in rows),
         ref="plain_nt.csv")
    case("every cell double-quoted (spreadsheet export)", "quoted.csv",
         _table(['"t"', '"x"', '"y"', '"z"', '"rx"', '"ry"', '"rz"'], np.column_stack([t, rows]),
                fmt=lambda v: f'"{_f(v)}"'))
    case("', ' after every comma", "spaced.csv",
         _table(["t", "x", "y", "z", "rx", "ry", "rz"], np.column_stack([t, rows]), delim=", "))
    case("trailing ',' on every line (spreadsheet export)", "trailing.csv",
         _table(["t", "x", "y", "z", "rx", "ry", "rz", ""], np.column_stack([t, rows,
                                                                            np.zeros(N)]),
                fmt=lambda v: _f(v)).replace(",0.0\n", ",\n"))
    rest = np.vstack([np.repeat(rows[:1], 40, axis=0), rows, np.repeat(rows[-1:], 40, axis=0)])
    tr = T0 + np.arange(rest.shape[0]) / robot.fc
    refs["plain_rest.csv"] = _table(["t", "x", "y", "z", "rx", "ry", "rz"],
                                    np.column_stack([tr - tr[0], rest]))
    nr = ["timestamp", *(f"actual_TCP_pose_{k}" for k in range(6)), "robot_mode"]
    case("RTDE recording standing still before and after", "rec_rest.csv",
         rtde_text(nr, np.column_stack([tr, rest, np.full(rest.shape[0], 7.0)]), " "),
         ref="plain_rest.csv")
    case("pandas .to_csv() with its row index (unnamed first column)", "pandas.csv",
         _table(["", "t", "x", "y", "z", "rx", "ry", "rz"],
                np.column_stack([np.arange(N), t, rows])))
    perm = [0, 4, 1, 6, 2, 5, 3]
    hdr = ["t", "x", "y", "z", "rx", "ry", "rz"]
    case("columns reordered", "order.csv",
         _table([hdr[k] for k in perm], np.column_stack([t, rows])[:, perm]))
    case("';' delimiter, decimal points", "semi.csv",
         _table(hdr, np.column_stack([t, rows]), delim=";"))
    case("Excel: BOM, 'sep=;', ';', trailing ';', CRLF", "excel.csv",
         "\ufeffsep=;\r\n" + _table([*hdr, ""], np.column_stack([t, rows, np.zeros(N)]),
                                     delim=";", eol="\r\n").replace(";0.0\r\n", ";\r\n"))
    case("tab delimiter", "tab.tsv.csv", _table(hdr, np.column_stack([t, rows]), delim="\t"))
    T = _T(rows)
    qu = matrix_to_quat(T[:, :3, :3])  # (x, y, z, w)
    case("quaternion qw,qx,qy,qz", "qwxyz.csv",
         _table(["t", "x", "y", "z", "qw", "qx", "qy", "qz"],
                np.column_stack([t, rows[:, :3], qu[:, 3], qu[:, :3]])), exact=False)
    case("quaternion qx,qy,qz,qw (-q)", "qxyzw.csv",
         _table(["t", "x", "y", "z", "qx", "qy", "qz", "qw"],
                np.column_stack([t, rows[:, :3], -qu])), exact=False)
    rpy = matrix_to_rpy(T[:, :3, :3])
    case("roll,pitch,yaw in degrees, no unit", "rpy_as_rad.csv",
         _table(["t", "x", "y", "z", "roll", "pitch", "yaw"],
                np.column_stack([t, rows[:, :3], np.degrees(rpy)])),
         refused=("look like degrees", "roll [deg]"))
    case("roll,pitch,yaw [rad]", "rpy.csv",
         _table(["t", "x", "y", "z", "roll", "pitch", "yaw"], np.column_stack([t, rows[:, :3],
                                                                               rpy])),
         exact=False)
    case("roll [deg] .. in mm", "rpy_deg.csv",
         _table(["t", "x (mm)", "y (mm)", "z (mm)", "roll [deg]", "pitch [deg]", "yaw [deg]"],
                np.column_stack([t, rows[:, :3] * 1000, np.degrees(rpy)])), exact=False)

    # --- ROS exports (geometry_msgs Pose / PoseStamped / TransformStamped) ------------------
    step = int(round(1e9 / robot.fc))  # ns between samples
    E = 1_765_000_000_123_456_789  # epoch stamp of the first sample [ns]
    ns = [E + k * step for k in range(N)]
    qros = matrix_to_quat(T[:, :3, :3])  # (x, y, z, w), as ROS orders it
    Rz = np.diag([-1.0, -1.0, 1.0])
    Tbl = T.copy()
    Tbl[:, :3, :] = Rz @ T[:, :3, :]  # the same poses in ROS's base_link
    qbl = matrix_to_quat(Tbl[:, :3, :3])
    pose_f = [f"position.{c}" for c in "xyz"] + [f"orientation.{c}" for c in "xyzw"]

    def ros_table(head, cells):
        return "\n".join([",".join(head), *(",".join(r) for r in cells)]) + "\n"

    def nums(*arrs):
        return [[_f(v) for v in r] for r in np.column_stack(arrs)]

    def stamped(pos, qq, frame, stamp_ns=None):  # ros2 / rosbags: sec, nanosec, frame_id
        stamp_ns = ns if stamp_ns is None else stamp_ns
        return [[str(v // 10**9), str(v % 10**9), frame, *r]
                for v, r in zip(stamp_ns, nums(pos, qq))]

    head2 = ["header.stamp.sec", "header.stamp.nanosec", "header.frame_id",
             *(f"pose.{f}" for f in pose_f)]
    head1 = ["%time", "field.header.seq", "field.header.stamp", "field.header.frame_id",
             *(f"field.pose.{f}" for f in pose_f)]
    case("rostopic echo -p PoseStamped (ns), frame base", "ros1.csv",
         ros_table(head1, [[str(v + 3_000_000), str(k), str(v), "base", *r]
                           for k, (v, r) in enumerate(zip(ns, nums(rows[:, :3], qros)))]),
         exact=False)
    case("rostopic echo -p, unstamped (stamp 0): %time", "ros1_nostamp.csv",
         ros_table(head1, [[str(v), str(k), "0", "/base", *r]
                           for k, (v, r) in enumerate(zip(ns, nums(rows[:, :3], qros)))]),
         exact=False)
    case("ros2 PoseStamped sec+nanosec, frame base_link", "ros2_bl.csv",
         ros_table(head2, stamped(Tbl[:, :3, 3], qbl, "base_link")), exact=False)
    case("ROS 1 flattened secs/nsecs + bagpy Time, frame /base_link", "ros1_flat.csv",
         ros_table(["Time", "header.seq", "header.stamp.secs", "header.stamp.nsecs",
                    "header.frame_id", *(f"pose.{f}" for f in pose_f)],
                   [["1765000001.5", str(k), *r[:2], "/base_link", *r[3:]]
                    for k, r in enumerate(stamped(Tbl[:, :3, 3], qbl, ""))]), exact=False)
    case("ROS Pose position.x..orientation.w (no time)", "ros_pose.csv",
         ros_table(pose_f, nums(rows[:, :3], qros)), ref="plain_nt.csv", exact=False)
    pj = ["__time", "/tcp_pose/header/seq", *(f"/tcp_pose/pose/{f.replace('.', '/')}"
                                               for f in pose_f)]
    case("PlotJuggler __time [s], /tcp_pose/pose/position/x", "plotjuggler.csv",
         ros_table(pj, [[f"{v // 10**9}.{v % 10**9:09d}", str(k), *r]
                        for k, (v, r) in enumerate(zip(ns, nums(rows[:, :3], qros)))]),
         exact=False)
    Wt = _pose(BASES["table"]) @ T
    tf_f = [f"transform.translation.{c}" for c in "xyz"] + [
        f"transform.rotation.{c}" for c in "xyzw"]
    case("TransformStamped, frame world, --base", "ros_tf.csv",
         ros_table(["header.stamp.sec", "header.stamp.nanosec", "header.frame_id",
                    "child_frame_id", *tf_f],
                   [[*r[:3], "tcp", *r[3:]] for r in stamped(Wt[:, :3, 3],
                                                              matrix_to_quat(Wt[:, :3, :3]),
                                                              "world")]),
         args=("--base", ",".join(map(_f, BASES["table"]))), exact=False)
    case("rosbags dataframe .to_csv(): unnamed index column, PoseStamped", "ros_pd.csv",
         ros_table(["", *head2], [[f"2025-12-06 05:46:{40 + k * step / 1e9:012.9f}", *r]
                                  for k, r in enumerate(stamped(Tbl[:, :3, 3], qbl,
                                                                "base_link"))]),
         exact=False)
    case("PoseStamped, unknown frame_id (warned, read as Base)", "ros_frame.csv",
         ros_table(head2, stamped(rows[:, :3], qros, "tool_station")), exact=False)
    out.append(Case("PoseStamped base_link with --base", "ros_bl_base.csv",
                    ros_table(head2, stamped(Tbl[:, :3, 3], qbl, "base_link")),
                    (*base, *tl, "--base", ",".join(map(_f, BASES["table"]))),
                    refused=("base_link", "drop --base")))
    mixed = stamped(rows[:, :3], qros, "base")
    mixed[N // 2][2] = "world"
    out.append(Case("PoseStamped, frame_id changes", "ros_mixed.csv", ros_table(head2, mixed),
                    (*base, *tl), refused=("frame_id changes", "one frame")))
    two = [c.replace("/tcp_pose/", "/target/") for c in pj[2:]]
    pj_rows = [[f"{v // 10**9}.{v % 10**9:09d}", "0", *r, *r]
               for v, r in zip(ns, nums(rows[:, :3], qros))]
    out.append(Case("PlotJuggler, two pose topics", "pj_two.csv",
                    ros_table([*pj, *two], pj_rows), (*base, *tl),
                    refused=("more than one ROS pose", "one topic")))

    # --- world-frame paths -----------------------------------------------------------------
    for mount, b in BASES.items():
        W = pose_rows(_pose(b) @ T)
        case(f"world frame, {mount} mount, m/rad", f"world_{mount}.csv",
             _table(hdr, np.column_stack([t, W])), args=("--base", ",".join(map(_f, b))),
             exact=False)
        Wmm = np.column_stack([t, W[:, :3] * 1000.0, np.degrees(W[:, 3:])])
        bmm = [*(np.asarray(b[:3]) * 1000.0), *np.degrees(b[3:])]
        case(f"world frame, {mount} mount, mm/deg", f"world_{mount}_mm.csv", _table(hdr, Wmm),
             args=("--base", "p[" + ", ".join(map(_f, bmm)) + "]", "--units", "mm",
                   "--angles", "deg", *_mmdeg_tool(tool)[4:]), exact=False)
        if mount != "table":  # (the table's path is within reach either way: warned, below)
            case(f"world frame, {mount} mount, mm file, --base in metres", f"world_{mount}_bm.csv",
                 _table(hdr, Wmm), args=("--base", ",".join(map(_f, [*b[:3], *bmm[3:]])),
                                         "--units", "mm", "--angles", "deg",
                                         *_mmdeg_tool(tool)[4:]),
                 refused=("--base is read in --units (mm): did you give metres?",))
    Bw = _pose(BASES["wall"]) @ T
    qw = matrix_to_quat(Bw[:, :3, :3])
    case("world frame, wall mount, quaternion qw,qx,qy,qz", "world_quat.csv",
         _table(["t", "x", "y", "z", "qw", "qx", "qy", "qz"],
                np.column_stack([t, Bw[:, :3, 3], qw[:, 3], qw[:, :3]])),
         args=("--base", ",".join(map(_f, BASES["wall"]))), exact=False)
    W = pose_rows(_pose(BASES["far-cell"]) @ T)
    case("world frame, far cell, --base forgotten", "world_nobase.csv",
         _table(hdr, np.column_stack([t, W])), refused=("--base", "world or cell frame"))
    b = BASES["ceiling"]
    W = pose_rows(_pose(b) @ T)
    conv = np.column_stack([t, W[:, :3] * 1000.0, np.degrees(W[:, 3:])])
    case("world, header units mm/deg, --base m/rad", "world_hdr.csv",
         _table(["t", "x (mm)", "y (mm)", "z (mm)", "rx [deg]", "ry [deg]", "rz [deg]"], conv),
         args=("--base", ",".join(map(_f, b))), exact=False)
    out[-1].extra["note"] = "--base follows --units/--angles, not the file's header units"
    case("world, base rot given in deg without --angles", "world_baddeg.csv",
         _table(hdr, np.column_stack([t, W])),
         args=("--base", ",".join(map(_f, [*b[:3], *np.degrees(b[3:])]))),
         refused=("base",))
    _REFS[model] = refs
    return out


_REFS: dict[str, dict[str, str]] = {}


def refs(model: str) -> dict[str, str]:
    if model not in _REFS:
        cases(model)
    return _REFS[model]


def _mmdeg_tool(tool) -> tuple[str, ...]:
    a = ("--units", "mm", "--angles", "deg")
    if tool is None:
        return a
    return (*a, "--tool", ",".join(_f(v * (1000.0 if k < 3 else 180 / math.pi))
                                   for k, v in enumerate(tool)))


def _deg_tool(tool) -> tuple[str, ...]:
    if tool is None:
        return ()
    return ("--tool", ",".join(_f(v * (1.0 if k < 3 else 180 / math.pi))
                               for k, v in enumerate(tool)))


def solve_joints(args: list[str]) -> tuple[int, str, np.ndarray | None]:
    """``urik solve ARGS`` in this process, piped at COLUMNS=80: (code, stderr, joints)."""
    import contextlib
    import io
    import os

    from urik_cli.cli import main

    os.environ["COLUMNS"] = "80"
    err, so = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(so):
        try:
            main(args)
            code = 0
        except SystemExit as e:
            code = int(e.code or 0)
    out = Path(args[args.index("--out") + 1])
    j = None
    if code == 0 and (out / "joints.csv").exists():
        j = np.loadtxt(out / "joints.csv", delimiter=",", skiprows=1, usecols=range(1, 8),
                       ndmin=2)  # t, q1..q6
    return code, err.getvalue(), j


def run_case(c: Case, d: Path, model: str, cache: dict) -> tuple[str, float | None, str]:
    """(verdict, max |dq| [rad], message): solve the case and its reference in ``d``; the times
    of joints.csv must agree too (to 1e-12 s; identical for ``exact`` cases)."""
    key = (model, c.ref, c.ref_args)
    if key not in cache and not c.refused:
        rf = d / f"ref_{len(cache)}_{c.ref}"
        rf.write_text(refs(model)[c.ref], encoding="utf-8")
        code, err, j = solve_joints(["solve", str(rf), "--out", str(d / f"r{len(cache)}"), "-q",
                                     *c.ref_args])
        assert code == 0 and j is not None, f"reference {c.ref} {c.ref_args}: {err}"
        cache[key] = j
    ref = cache.get(key)
    f = d / c.name
    f.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(c.text, bytes):
        f.write_bytes(c.text)
    else:
        f.write_bytes(c.text.encode("utf-8"))
    o = d / ("o_" + c.name.replace(".", "_"))
    code, err, j = solve_joints(["solve", str(f), "--out", str(o), "-q", *c.args])
    if c.refused:
        ok = code == 2 and all(s in err for s in c.refused) and not o.exists()
        return ("refused" if ok else "NOT REFUSED"), None, err.strip()[-200:]
    if code != 0 or j is None:
        return "FAILED", None, err.strip()[-300:]
    if j.shape != ref.shape:
        return "DIFFERENT", math.inf, f"{j.shape} rows vs {ref.shape}"
    dt = float(np.max(np.abs(j[:, 0] - ref[:, 0])))
    if dt > 1e-12:
        return "DIFFERENT t", dt, f"times differ by up to {dt:.3g} s"
    dq = float(np.max(np.abs(j[:, 1:] - ref[:, 1:])))
    if c.exact:
        return ("identical" if dq == 0.0 and dt == 0.0 else "DIFFERENT"), dq, ""
    return ("same" if dq <= 1e-9 else "DIFFERENT"), dq, ""


if __name__ == "__main__":
    import sys
    import tempfile

    models = sys.argv[1:] or list(MODELS)
    with tempfile.TemporaryDirectory() as tmp:
        for m in models:
            cache: dict = {}
            d = Path(tmp) / m
            d.mkdir()
            for c in cases(m):
                v, dq, msg = run_case(c, d, m, cache)
                dqs = "" if dq is None else f"{dq:.1e}"
                print(f"{m:6} {c.form[:52]:52} {v:11} {dqs:8} {msg[:150]}")
