"""The ``rtde`` layout: a small resident URScript servo loop and the PC-side streamer feeding it.

Registers (UR's RTDE guide: 0-23 are reserved for the fieldbus/PLC adapters, 24-47 are the
range for external RTDE clients, so urik uses the upper range):

* ``input_double_register_24..29``: the target q1..q6 [rad] of row ``seq``;
* ``input_int_register_24``: ``seq``, 1-based row number (0 = nothing yet, -1 = end);
* ``output_int_register_24``: program state (0 approaching, 1 streaming, 2 done, 3 refused);
* ``output_int_register_25``: the last ``seq`` the program servoed.

The streamer writes the 7 inputs in ONE RTDE data package, so the program never sees half a
row, and sends row ``n + 1`` when it sees the program consumed row ``n``: it is paced by the
controller's own 500 Hz output stream, not by a PC clock that drifts from it. ``ur_rtde``'s
``RTDEIOInterface.setInputDoubleRegister`` cannot do this (it accepts ids 18-22/42-46 only and
sends one package per register, so a read could mix two rows); the streamer therefore speaks the
RTDE protocol itself with the standard library (socket + struct) and needs nothing installed.
urik itself never imports any RTDE library.

The program re-checks every received target against the jump bound and halts on a violation,
a skipped row, or more than ``MAX_MISS`` consecutive periods without a new row.
"""

from __future__ import annotations

import base64
import math

import numpy as np

__all__ = ["REG_Q", "REG_SEQ", "REG_STATE", "REG_DONE", "MAX_MISS_S", "START_TIMEOUT_S",
           "render_program", "render_streamer"]

REG_Q = 24          # input_double_register_24..29
REG_SEQ = 24        # input_int_register_24
REG_STATE = 24      # output_int_register_24
REG_DONE = 25       # output_int_register_25
#: [s] without a new row before the program stops streaming (holds, then stopj): ~10 periods.
MAX_MISS_S = 0.02
#: [s] the program waits at row 0 for the first row before it halts.
START_TIMEOUT_S = 30.0


def _num(x: float) -> str:
    s = repr(float(x))
    if "e" in s or "E" in s:
        s = np.format_float_positional(float(x), unique=True, trim="0")
    return s


def _list(values: np.ndarray) -> str:
    return "[" + ", ".join(_num(v) for v in np.asarray(values).ravel().tolist()) + "]"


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
        "  urik_q0 = " + _list(q[0]),
        f"  movej(urik_q0, a={_num(approach[0])}, v={_num(approach[1])})",
        "  urik_qa = get_actual_joint_positions()",
        "  urik_h = 0",
        "  while urik_h < 6:",
        f"    if norm(urik_qa[urik_h] - urik_q0[urik_h]) > {_num(arrival_tol)}:",
        f"      write_output_integer_register({REG_STATE}, 3)",
        '      popup("urik: the arm is not at row 0 after movej; stopping", "urik", False, '
        "True, True)",
        "      halt",
        "    end",
        "    urik_h = urik_h + 1",
        "  end",
        f"  if get_steptime() > {_num(servo_t + 1e-9)}:",
        f"    write_output_integer_register({REG_STATE}, 3)",
        '    popup("urik: controller period longer than servoj t; re-export with --fc", '
        '"urik", False, True, True)',
        "    halt",
        "  end",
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
"""Stream {n} joint rows to the urik resident program '{program}' over RTDE (port 30004).

Generated by urik {version} from {source}: f_c = {fc} Hz, data sha256[:16] = {checksum}.
Standard library only. Usage:
    1. load and start program.script on the controller (it moves to row 0 and waits);
    2. python3 program_stream.py ROBOT_IP          (or --check: verify the data, no network)
Registers: q -> input_double_register_{reg_q}..{reg_q5}, row number -> input_int_register_{reg_seq}
(-1 = end); the program reports state/last row in output_int_register_{reg_state}/{reg_done}.
"""

import argparse
import base64
import hashlib
import socket
import struct
import sys

N_ROWS = {n}
FC = {fc}
CHECKSUM = "{checksum}"
DATA = """
{data}
"""
_V, _O, _I, _S, _P, _U = 86, 79, 73, 83, 80, 85
IN_NAMES = "input_int_register_{reg_seq}," + ",".join(
    "input_double_register_%d" % ({reg_q} + h) for h in range(6))
OUT_NAMES = "output_int_register_{reg_state},output_int_register_{reg_done}"


def load_rows():
    raw = base64.b64decode("".join(DATA.split()))
    if hashlib.sha256(raw).hexdigest()[:16] != CHECKSUM or len(raw) != 48 * N_ROWS:
        sys.exit("embedded joint data corrupted (checksum mismatch): re-export")
    return [struct.unpack_from("<6d", raw, 48 * r) for r in range(N_ROWS)]


class Rtde:
    """The few RTDE (protocol v2) requests needed: version, recipes, start, data, pause."""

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


def stream(host):
    rows = load_rows()
    c = Rtde(host)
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
    print("waiting for the program to reach row 0 ...", file=sys.stderr)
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
            c.send(_U, pack(rid, sent + 1, *rows[sent]))
            sent += 1
        elif done < sent - 1:
            late += 1
    c.send(_P)
    print("streamed %d rows (%d late periods)" % (N_ROWS, late), file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("host", nargs="?", help="robot controller IP")
    ap.add_argument("--check", action="store_true", help="verify the embedded data and exit")
    a = ap.parse_args()
    if a.check:
        rows = load_rows()
        print("%d rows, sha256[:16] %s, first %r, last %r" % (
            len(rows), CHECKSUM, rows[0], rows[-1]))
        return
    if not a.host:
        ap.error("give the robot controller IP (or --check)")
    stream(a.host)


if __name__ == "__main__":
    main()
'''


def render_streamer(q: np.ndarray, *, fc: float, checksum: str, source: str,
                    program: str) -> str:
    """Standalone Python streamer for the rtde layout: ``q`` (N, 6) embedded as base64 of
    little-endian float64 (exact; checked against ``checksum`` before anything is sent)."""
    from . import __version__

    raw = np.ascontiguousarray(q, dtype="<f8").tobytes()
    b64 = base64.b64encode(raw).decode("ascii")
    data = "\n".join(b64[i:i + 76] for i in range(0, len(b64), 76))
    safe_source = "".join(c if " " <= c <= "~" and c not in '"\\{}' else "?" for c in source)
    return _STREAMER.format(
        n=q.shape[0], program=program, version=__version__, source=safe_source,
        fc=_num(fc), checksum=checksum, data=data, reg_q=REG_Q, reg_q5=REG_Q + 5,
        reg_seq=REG_SEQ, reg_state=REG_STATE, reg_done=REG_DONE)
