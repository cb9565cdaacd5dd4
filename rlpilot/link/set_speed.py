"""``rlpilot set-speed M_S``: set the longitudinal autopilot's airspeed target
(MAV_CMD_DO_CHANGE_SPEED, airspeed) and wait for its COMMAND_ACK, like ``set-pitch``.

Exit codes: 0 the target is active (printed; a target the airspeed envelope clamped is
active too, the line says so); 2 bad input; 3 no heartbeat or no answer within
``--timeout-s``; 4 refused (DENIED: NaN, negative) or UNSUPPORTED (a pure-pitch autopilot).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time

from rlpilot.link import messages as M
from rlpilot.link.gcs import DEFAULT_URL, EXIT_OK, EXIT_REFUSED, EXIT_USAGE, GcsTimeout, GroundStation, run_verb
from rlpilot.link.messages import CommandAck, StatusText

RESEND_S = 0.5
_CLAMP_RE = re.compile(r"speed (-?[0-9.]+) clamped to (-?[0-9.]+) m/s")


def set_speed(gs: GroundStation, speed_m_s: float, timeout_s: float = 5.0) -> tuple[int, str]:
    """(MAV_RESULT, the active target's line) for an airspeed target; GcsTimeout if no answer."""
    deadline = time.monotonic() + timeout_s
    if gs.autopilot is None or gs.listens and gs.heartbeat is None:
        gs.wait_heartbeat(timeout_s)
    clamped_to = None
    while True:
        gs.send(gs.enc.command_long(M.MAV_CMD_DO_CHANGE_SPEED, (0.0, speed_m_s, -1.0)))
        resend_at = min(deadline, time.monotonic() + RESEND_S)
        while time.monotonic() < resend_at:
            for m in gs.poll(resend_at - time.monotonic()):
                mm = _CLAMP_RE.search(m.text) if type(m) is StatusText else None
                if mm and abs(float(mm.group(1)) - speed_m_s) < 0.006:  # said with (just before) the ACK
                    clamped_to = float(mm.group(2))
                if type(m) is CommandAck and m.command == M.MAV_CMD_DO_CHANGE_SPEED:
                    # the autopilot says a clamp (STATUSTEXT) before it acknowledges, on the same link
                    if clamped_to is None:
                        return m.result, f"airspeed target {speed_m_s:.2f} m/s active"
                    return m.result, (f"airspeed target {clamped_to:.2f} m/s active (asked for {speed_m_s:g}: "
                                      f"clamped to the envelope)")
        if time.monotonic() >= deadline:
            raise GcsTimeout(f"expected a COMMAND_ACK for DO_CHANGE_SPEED within {timeout_s:g} s, got none")


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("speed", type=str, metavar="M_S", help="airspeed target [m/s]")
    p.add_argument("--gcs", default=DEFAULT_URL, metavar="URL",
                   help=f"where to meet the autopilot (default {DEFAULT_URL}: where it streams to)")
    p.add_argument("--timeout-s", type=float, default=5.0, metavar="T",
                   help="give up after T s without heartbeat or answer (default 5)")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing: passphrase on the first line")


def main(args: argparse.Namespace) -> int:
    try:
        v = float(args.speed)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        print(f"rlpilot set-speed: error: expected an airspeed > 0 m/s, got {args.speed!r}", file=sys.stderr)
        return EXIT_USAGE
    got, code = run_verb("set-speed", args, lambda gs: set_speed(gs, v, args.timeout_s))
    if code is not None:
        return code
    result, line = got
    if result == M.MAV_RESULT_ACCEPTED:
        print(line)
        return EXIT_OK
    why = "unsupported (a pure-pitch autopilot?)" if result == M.MAV_RESULT_UNSUPPORTED else "refused"
    print(f"rlpilot set-speed: error: airspeed target {v:g} m/s {why} (MAV_RESULT {result})", file=sys.stderr)
    return EXIT_REFUSED
