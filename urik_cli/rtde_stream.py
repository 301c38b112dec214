"""The ``rtde`` layout: ``program_stream.py``, the PC-side streamer, and the resident program
its experimental ``--via raw`` mode feeds.

``--via ur_rtde`` (default, needs the ``ur-rtde`` package, urik's ``rtde`` extra). Issue 4 left
two designs open; this is option (a): ur_rtde's ``RTDEControlInterface`` uploads and runs its own
control script, the streamer ``moveJ``s to row 0, checks the arm arrived, then per row
``t0 = initPeriod(); servoJ(q, 0, 0, 1/f_c, lookahead, gain); waitPeriod(t0)``, holds the last
row, then ``servoStop()`` and ``stopScript()``. Why not (b), our resident program fed by
``RTDEIOInterface.setInputDoubleRegister``: that call accepts only ids 18-22 (42-46 with
``use_upper_range_registers``), five doubles for six joints, and sends one RTDE package per
register, so the program could read a row half old, half new; making it consistent needs a
two-package handshake per row (half the rate, or a second register bank) for nothing gained,
whereas ``servoJ`` sends the six targets and its t/lookahead/gain in one package. urik's checks
therefore run in the streamer: checksum of the embedded data, finite values, joint limits and the
per-period jump bound over all rows before anything connects, and again on each row right before
it is sent; any exception or Ctrl-C sends ``servoStop()`` + ``stopScript()``. In this mode the
PC clock paces the rows (ur_rtde's script servos the latest target), so the speed slider would
not slow the path, only make the script skip rows: the streamer refuses to start below 100 %.

``--via raw`` (EXPERIMENTAL: written against UR's RTDE guide, never run on a controller; standard
library only) writes to the resident URScript program of :func:`render_program`. Registers
(0-23 belong to fieldbus/PLC adapters, 24-47 to external RTDE clients, so the upper range):

* ``input_double_register_24..29``: the target q1..q6 [rad] of row ``seq``;
* ``input_int_register_24``: ``seq``, 1-based row number (0 = nothing yet, -1 = end);
* ``output_int_register_24``: program state (0 approaching, 1 streaming, 2 done, 3 refused);
* ``output_int_register_25``: the last ``seq`` the program servoed.

The raw streamer writes the 7 inputs in ONE RTDE data package, so the program never sees half a
row, and sends row ``n + 1`` when it sees the program consumed row ``n``: paced by the
controller's own output stream (so the speed slider slows it), not by a PC clock. The program
re-checks every received target against the jump bound and halts on a violation, a skipped row,
or ``MAX_MISS_S`` without a new row. urik itself never imports any RTDE library.
"""

from __future__ import annotations

import base64
import math

import numpy as np

from .urscript_text import approach_lines
from .urscript_text import num as _num
from .urscript_text import num_list as _list

__all__ = ["REG_Q", "REG_SEQ", "REG_STATE", "REG_DONE", "MAX_MISS_S", "START_TIMEOUT_S",
           "MIN_SPEED_FRACTION", "render_program", "render_streamer"]

REG_Q = 24          # input_double_register_24..29
REG_SEQ = 24        # input_int_register_24
REG_STATE = 24      # output_int_register_24
REG_DONE = 25       # output_int_register_25
#: [s] without a new row before the program stops streaming (holds, then stopj): ~10 periods.
MAX_MISS_S = 0.02
#: [s] the program waits at row 0 for the first row before it halts.
START_TIMEOUT_S = 30.0
#: ``--via ur_rtde`` refuses to start with the speed slider (target speed fraction) below this.
MIN_SPEED_FRACTION = 0.999


def render_program(q: np.ndarray, *, name: str, header: list[str], servo_t: float,
                   lookahead: float, gain: float, approach: tuple[float, float], hold: int,
                   step_bound: np.ndarray, arrival_tol: float, stop_accel: float) -> str:
    """The resident URScript program (the module docstring gives the register protocol).

    q: (N, 6) servoed rows; only row 0 is embedded (the movej target and the first check).
    step_bound: (6,) per-joint jump bound [rad] for one servo period. approach: (a, v) movej.
    """
    T, LA, G = _num(servo_t), _num(lookahead), _num(gain)
    miss = max(1, math.ceil(MAX_MISS_S / servo_t))
    wait = math.ceil(START_TIMEOUT_S / servo_t)
    regs = ", ".join(f"read_input_float_register({REG_Q + h})" for h in range(6))
    out = [f"def {name}():"]
    out += [f"  # {h}" for h in header]
    out += [
        f"  # rtde: q from input_double_register_{REG_Q}..{REG_Q + 5}, row number in "
        f"input_int_register_{REG_SEQ}",
        f"  # (0 none, -1 end); state in output_int_register_{REG_STATE}, last row servoed "
        f"in output_int_register_{REG_DONE}",
        f"  write_output_integer_register({REG_STATE}, 0)",
        f"  write_output_integer_register({REG_DONE}, 0)",
    ]
    out += approach_lines(q[0], approach[0], approach[1], arrival_tol, servo_t,
                          on_fail=(f"write_output_integer_register({REG_STATE}, 3)",))
    out += [
        f"  urik_b = {_list(step_bound)}",
        f"  write_output_integer_register({REG_STATE}, 1)",
        "  urik_w = 0",
        f"  while read_input_integer_register({REG_SEQ}) == 0:",
        "    urik_w = urik_w + 1",
        f"    if urik_w > {wait}:",
        f"      write_output_integer_register({REG_STATE}, 3)",
        '      popup("urik: no data from the streamer; stopping", "urik", False, True, True)',
        "      halt",
        "    end",
        "    sync()",
        "  end",
        "  urik_q = urik_q0",
        "  urik_n = 0",
        "  urik_miss = 0",
        "  urik_state = 2",
        "  urik_run = True",
        "  while urik_run:",
        f"    urik_s = read_input_integer_register({REG_SEQ})",
        "    if urik_s == urik_n + 1:",
        f"      urik_p = [{regs}]",
        "      urik_h = 0",
        "      while urik_h < 6:",
        "        if norm(urik_p[urik_h] - urik_q[urik_h]) > urik_b[urik_h]:",
        f"          write_output_integer_register({REG_STATE}, 3)",
        '          popup("urik: streamed target jumps; stopping", "urik", False, True, True)',
        "          halt",
        "        end",
        "        urik_h = urik_h + 1",
        "      end",
        "      urik_q = urik_p",
        "      urik_n = urik_s",
        "      urik_miss = 0",
        "    elif urik_s < 0:",
        "      urik_run = False",
        "    elif urik_s == urik_n:",
        "      urik_miss = urik_miss + 1",
        f"      if urik_miss > {miss}:",
        "        urik_state = 3",
        "        urik_run = False",
        "      end",
        "    else:",
        "      urik_state = 3",
        "      urik_run = False",
        "    end",
        "    if urik_run:",
        f"      servoj(urik_q, 0, 0, {T}, {LA}, {G})",
        f"      write_output_integer_register({REG_DONE}, urik_n)",
        "    end",
        "  end",
        f"  # hold the last target for >= lookahead_time: {hold} x {T} s",
        "  urik_i = 0",
        f"  while urik_i < {hold}:",
        f"    servoj(urik_q, 0, 0, {T}, {LA}, {G})",
        "    urik_i = urik_i + 1",
        "  end",
        f"  write_output_integer_register({REG_STATE}, urik_state)",
        f"  stopj({_num(stop_accel)})",
        "end",
    ]
    return "\n".join(out) + "\n"


_STREAMER = r'''#!/usr/bin/env python3
"""Stream @N@ joint rows to a Universal Robots controller at f_c = @FC@ Hz.

Generated by urik @VERSION@ from @SOURCE@ (robot @ROBOT@): servoj t = @T@ s, lookahead_time
@LA@ s, gain @GAIN@, data sha256[:16] = @CHECKSUM@. Before anything connects, the data are
checked: checksum, finite, joint limits, and the per-period jump bound qdot_max * t * (1 + margin)
between rows. --check does only that, offline. Two ways to drive the arm (--via):

ur_rtde (default; needs `pip install ur-rtde`, urik's `rtde` extra)
    ur_rtde's RTDEControlInterface uploads and runs ITS OWN control script, which stops any
    program on the controller: do not start program.script. The streamer checks the speed
    slider is at 100 % (the PC clock paces the rows: a lower slider would not slow the path,
    the script would skip rows), moveJ's to row 0 (v = @V@ rad/s, a = @A@ rad/s^2), checks
    the arm is within @ARRIVAL@ rad of it, then per row: t0 = initPeriod();
    servoJ(q, 0, 0, t, lookahead, gain); waitPeriod(t0), re-checking each row just before
    sending it; then holds the last row @HOLD@ periods, servoStop(), stopScript(). On any error,
    a row that fails its check, or Ctrl-C: servoStop() and stopScript() at once.
raw (EXPERIMENTAL: never run against a controller; standard library only)
    First load and start program.script on the controller (it moves to row 0 and waits). The
    streamer speaks the RTDE protocol itself (port 30004): each row, 6 doubles in
    input_double_register_@REG_Q@..@REG_Q5@ plus its row number in input_int_register_@REG_SEQ@
    (-1 = end), goes in ONE data package when the program reports (output_int_register_@REG_STATE@
    state, _@REG_DONE@ last row) it servoed the previous one; paced by the controller, so the
    slider slows it. If the stream stops (Ctrl-C), the program holds and stops by itself.
Either way: try it in URSim or in free space first, with the emergency stop in reach.
"""

import argparse
import base64
import hashlib
import socket
import struct
import sys
import time

PROGRAM = "@PROGRAM@"
N_ROWS = @N@
FC = @FC@
T = @T@
LOOKAHEAD = @LA@
GAIN = @GAIN@
APPROACH_V = @V@
APPROACH_A = @A@
HOLD = @HOLD@
ARRIVAL_TOL = @ARRIVAL@
MIN_SPEED_FRACTION = @MIN_SPEED@
Q_MIN = @Q_MIN@
Q_MAX = @Q_MAX@
QDOT_MAX = @QDOT_MAX@
BOUND = @BOUND@
CHECKSUM = "@CHECKSUM@"
DATA = """
@DATA@
"""


class Refused(Exception):
    """A check failed: nothing more is sent."""


def load_rows():
    """The embedded rows [(q1..q6)], exactly as exported; exits on a checksum mismatch."""
    raw = base64.b64decode("".join(DATA.split()))
    if hashlib.sha256(raw).hexdigest()[:16] != CHECKSUM or len(raw) != 48 * N_ROWS:
        sys.exit("embedded joint data corrupted (checksum mismatch): re-export")
    return [struct.unpack_from("<6d", raw, 48 * r) for r in range(N_ROWS)]


def check_row(r, q, prev):
    """None, or why row r (q, after prev; prev None for row 0) must not be sent."""
    for h in range(6):
        v = q[h]
        if not Q_MIN[h] <= v <= Q_MAX[h]:  # also refuses nan
            return "row %d: q%d = %r rad is outside [%r, %r]" % (r, h + 1, v, Q_MIN[h], Q_MAX[h])
        if prev is not None and not abs(v - prev[h]) <= BOUND[h]:
            return ("row %d: q%d steps %r rad from row %d, more than %r rad (a jump at "
                    "qdot_max %r rad/s in %r s)" % (r, h + 1, abs(v - prev[h]), r - 1,
                                                   BOUND[h], QDOT_MAX[h], T))
    return None


def check_rows(rows):
    """None, or why the first bad row must not be sent."""
    for r in range(len(rows)):
        why = check_row(r, rows[r], rows[r - 1] if r else None)
        if why:
            return why
    return None


# ---------------------------------------------------------------- --via ur_rtde
def _import_ur_rtde():
    try:
        import rtde_control
        import rtde_receive
    except ImportError:
        sys.exit("--via ur_rtde needs the ur_rtde package: pip install ur-rtde "
                 "(or pip install 'urik[rtde]'); or use --via raw (experimental)")
    return rtde_control, rtde_receive


def _stop(rtde_c):
    """servoStop() then stopScript(), each tried even if the other fails."""
    for name in ("servoStop", "stopScript"):
        try:
            getattr(rtde_c, name)()
        except Exception as e:  # the connection may be what failed
            print("%s failed: %s" % (name, e), file=sys.stderr)


def _servo(rtde_c, q):
    t0 = rtde_c.initPeriod()
    if not rtde_c.servoJ(list(q), 0.0, 0.0, T, LOOKAHEAD, GAIN):
        raise Refused("servoJ was refused (protective stop, or the control script stopped)")
    rtde_c.waitPeriod(t0)


def stream_ur_rtde(host, rows):
    """moveJ to row 0, servoJ every row at FC, hold, stop (module docstring, --via ur_rtde)."""
    rtde_control, rtde_receive = _import_ur_rtde()
    rtde_r = rtde_receive.RTDEReceiveInterface(host)
    fraction = rtde_r.getTargetSpeedFraction()
    if not fraction >= MIN_SPEED_FRACTION:
        raise Refused("the speed slider is at %.0f %%: with --via ur_rtde this PC paces the "
                      "rows and a slower slider would skip rows, not slow the path; set it to "
                      "100 %% (for a slowed dry run use --via raw or the embedded layout)"
                      % (100.0 * fraction))
    rtde_c = rtde_control.RTDEControlInterface(host, FC)
    late = 0
    try:
        if not rtde_c.moveJ(list(rows[0]), APPROACH_V, APPROACH_A):
            raise Refused("moveJ to row 0 failed")
        actual = rtde_r.getActualQ()
        for h in range(6):
            if not abs(actual[h] - rows[0][h]) <= ARRIVAL_TOL:
                raise Refused("after moveJ q%d is %r rad, not row 0's %r (tolerance %r rad)"
                              % (h + 1, actual[h], rows[0][h], ARRIVAL_TOL))
        prev = None
        last = time.perf_counter()
        for r, q in enumerate(rows):
            why = check_row(r, q, prev)
            if why:
                raise Refused(why)
            _servo(rtde_c, q)
            now = time.perf_counter()
            late += now - last > 1.5 * T
            last, prev = now, q
        for _ in range(HOLD):
            _servo(rtde_c, rows[-1])
    finally:
        _stop(rtde_c)
    print("streamed %d rows at %r Hz (%d periods late by > T/2), held %d" % (
        len(rows), FC, late, HOLD), file=sys.stderr)


# ---------------------------------------------------------------- --via raw (experimental)
_V, _O, _I, _S, _P, _U = 86, 79, 73, 83, 80, 85
IN_NAMES = "input_int_register_@REG_SEQ@," + ",".join(
    "input_double_register_%d" % (@REG_Q@ + h) for h in range(6))
OUT_NAMES = "output_int_register_@REG_STATE@,output_int_register_@REG_DONE@"


class Rtde:
    """EXPERIMENTAL. The few RTDE (protocol v2) requests needed: version, recipes, start,
    data, pause."""

    def __init__(self, host, port=30004):
        self.sock = socket.create_connection((host, port), timeout=5.0)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.buf = b""

    def send(self, kind, payload=b""):
        self.sock.sendall(struct.pack(">HB", 3 + len(payload), kind) + payload)

    def recv(self, want=None):
        while True:
            while len(self.buf) < 3 or len(self.buf) < struct.unpack_from(">H", self.buf)[0]:
                chunk = self.sock.recv(4096)
                if not chunk:
                    sys.exit("controller closed the RTDE connection")
                self.buf += chunk
            size, kind = struct.unpack_from(">HB", self.buf)
            payload, self.buf = self.buf[3:size], self.buf[size:]
            if want is None or kind == want:
                return kind, payload

    def request(self, kind, payload=b""):
        self.send(kind, payload)
        return self.recv(kind)[1]


def stream_raw(host, rows):
    """EXPERIMENTAL: feed the resident program over RTDE (module docstring, --via raw)."""
    c = Rtde(host)
    try:
        _stream_raw(c, rows)
    finally:
        c.sock.close()


def _stream_raw(c, rows):
    if not c.request(_V, struct.pack(">H", 2))[0]:
        sys.exit("controller refused RTDE protocol version 2")
    out = c.request(_O, struct.pack(">d", FC) + OUT_NAMES.encode())
    inp = c.request(_I, IN_NAMES.encode())
    for what, reply in (("outputs", out), ("inputs", inp)):
        if b"IN_USE" in reply or b"NOT_FOUND" in reply:
            sys.exit("RTDE %s refused (%s): another client uses these registers" % (
                what, reply[1:].decode(errors="replace")))
    rid = inp[0]
    pack = struct.Struct(">Bi6d").pack
    if not c.request(_S)[0]:
        sys.exit("controller refused to start RTDE synchronisation")
    c.send(_U, pack(rid, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    print("waiting for program %s to reach row 0 ..." % PROGRAM, file=sys.stderr)
    sent = 0
    late = 0
    while True:
        payload = c.recv(_U)[1]
        state, done = struct.unpack_from(">ii", payload, 1)
        if state == 3:
            sys.exit("the program refused a target or lost the stream (state 3)")
        if state == 2:
            break
        if state != 1:
            continue
        if done == N_ROWS and sent == N_ROWS:
            c.send(_U, pack(rid, -1, *rows[-1]))
            sent += 1
        elif done == sent and sent < N_ROWS:
            why = check_row(sent, rows[sent], rows[sent - 1] if sent else None)
            if why:  # the program stops by itself when no new row comes
                raise Refused(why)
            c.send(_U, pack(rid, sent + 1, *rows[sent]))
            sent += 1
        elif done < sent - 1:
            late += 1
    c.send(_P)
    print("streamed %d rows (%d late periods)" % (N_ROWS, late), file=sys.stderr)


# ---------------------------------------------------------------- command line
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("host", nargs="?", help="robot controller IP")
    ap.add_argument("--via", choices=("ur_rtde", "raw"), default="ur_rtde",
                    help="ur_rtde (default): ur_rtde's control script, servoJ from this PC; "
                         "raw: EXPERIMENTAL, feed program.script through RTDE registers")
    ap.add_argument("--check", action="store_true",
                    help="verify the embedded data (checksum, limits, jumps) and exit")
    a = ap.parse_args(argv)
    rows = load_rows()
    why = check_rows(rows)
    if why:
        sys.exit("refusing to stream: %s; re-export with urik export-urscript" % why)
    if a.check:
        print("%d rows, sha256[:16] %s, first %r, last %r" % (
            len(rows), CHECKSUM, rows[0], rows[-1]))
        return
    if not a.host:
        ap.error("give the robot controller IP (or --check)")
    try:
        if a.via == "raw":
            stream_raw(a.host, rows)
        else:
            stream_ur_rtde(a.host, rows)
    except Refused as e:
        sys.exit("stopped: %s" % e)
    except KeyboardInterrupt:
        sys.exit("interrupted: %s" % (
            "servoStop + stopScript sent" if a.via == "ur_rtde"
            else "no more rows sent, program.script stops by itself"))


if __name__ == "__main__":
    main()
'''


def _py(x: float) -> str:
    """Exact Python literal of a finite float."""
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"non-finite value {v!r} for the streamer")
    return repr(v)


def _tuple(values: np.ndarray) -> str:
    return "(" + ", ".join(_py(v) for v in np.asarray(values, dtype=float).ravel()) + ")"


def render_streamer(q: np.ndarray, *, fc: float, servo_t: float, checksum: str, source: str,
                    program: str, robot: str, lookahead: float, gain: float,
                    approach: tuple[float, float], hold: int, step_bound: np.ndarray,
                    q_min: np.ndarray, q_max: np.ndarray, qdot_max: np.ndarray,
                    arrival_tol: float) -> str:
    """Standalone ``program_stream.py`` (see the module docstring for its two modes).

    q: (N, 6) servoed rows [rad], embedded as base64 of little-endian float64 (exact; checked
    against ``checksum`` before anything is sent). fc: servo rate [Hz] (ur_rtde's period);
    servo_t: servoJ t [s], the program's (``N / f_c``, equal to 1/fc up to rounding).
    approach: movej (a [rad/s^2], v [rad/s]). hold: periods the last row is held.
    step_bound, q_min, q_max, qdot_max: (6,) [rad], [rad], [rad], [rad/s]: the same per-row
    checks as :func:`urik_cli.urscript.check_safe`. Standard library only, plus ``ur_rtde``
    imported inside ``stream_ur_rtde``.
    """
    from . import __version__

    raw = np.ascontiguousarray(q, dtype="<f8").tobytes()
    b64 = base64.b64encode(raw).decode("ascii")
    data = "\n".join(b64[i:i + 76] for i in range(0, len(b64), 76))

    def safe(text: str) -> str:
        return "".join(c if " " <= c <= "~" and c not in '"\\@' else "?" for c in text)

    subs = {
        "N": str(int(q.shape[0])), "FC": _py(fc), "T": _py(servo_t), "LA": _py(lookahead),
        "GAIN": _py(gain), "V": _py(approach[1]), "A": _py(approach[0]), "HOLD": str(int(hold)),
        "ARRIVAL": _py(arrival_tol), "MIN_SPEED": _py(MIN_SPEED_FRACTION),
        "Q_MIN": _tuple(q_min), "Q_MAX": _tuple(q_max), "QDOT_MAX": _tuple(qdot_max),
        "BOUND": _tuple(step_bound), "CHECKSUM": safe(checksum), "DATA": data,
        "VERSION": safe(__version__), "SOURCE": safe(source), "ROBOT": safe(robot),
        "PROGRAM": safe(program), "REG_Q": str(REG_Q), "REG_Q5": str(REG_Q + 5),
        "REG_SEQ": str(REG_SEQ), "REG_STATE": str(REG_STATE), "REG_DONE": str(REG_DONE),
    }
    text = _STREAMER
    for key, value in subs.items():
        text = text.replace(f"@{key}@", value)
    return text
