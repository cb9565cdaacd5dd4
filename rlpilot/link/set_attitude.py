"""``rlpilot set-attitude ROLL PITCH``: set the 6-DOF autopilot's attitude target (roll and
pitch [deg], SET_ATTITUDE_TARGET with the quaternion of roll and pitch, yaw 0) and wait for the
confirming ATTITUDE_TARGET, like ``set-pitch``.

Exit codes: 0 the target is active (printed; a clamped target is active too, the line says
to what); 2 bad input; 3 no heartbeat or no confirmation within ``--timeout-s``; 4 refused.
A pitch-only autopilot echoes roll 0 without a clamp: no confirmation (exit 3, the line says so).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from rlpilot.link.gcs import (DEFAULT_URL, EXIT_OK, EXIT_REFUSED, EXIT_USAGE, MATCH_TOL_RAD, GcsTimeout,
                              GroundStation, run_verb)
from rlpilot.link.messages import AttitudeTarget, StatusText, euler_to_quaternion, quaternion_pitch, \
    quaternion_roll

RESEND_S = 0.5


def set_attitude(gs: GroundStation, roll_deg: float, pitch_deg: float, timeout_s: float = 5.0) -> tuple[str, float, float]:
    """(status ``ok``/``clamped``/``refused``, active roll, active pitch [deg]); GcsTimeout if no answer.

    ``ok``: an ATTITUDE_TARGET with the requested roll and pitch; ``clamped``: the autopilot's
    clamp STATUSTEXT, which follows its echo (so the last echo heard is the target it made
    of ours); ``refused``: a "target refused" STATUSTEXT."""
    if not (math.isfinite(roll_deg) and math.isfinite(pitch_deg)):
        raise ValueError(f"expected a finite roll and pitch in degrees, got {roll_deg!r}, {pitch_deg!r}")
    deadline = time.monotonic() + timeout_s
    if gs.autopilot is None or gs.listens and gs.heartbeat is None:
        gs.wait_heartbeat(timeout_s)
    want = (math.radians(roll_deg), math.radians(pitch_deg))
    q = euler_to_quaternion(*want)
    last = None        # (roll, pitch) of the last echo heard that is not ours
    pitch_only = False  # an echo with our pitch and roll 0: an autopilot that flies no roll
    while True:
        gs.send_target_q(q)
        resend_at = min(deadline, time.monotonic() + RESEND_S)
        while time.monotonic() < resend_at:
            for m in gs.poll(resend_at - time.monotonic()):
                if type(m) is AttitudeTarget:
                    got = (quaternion_roll(m.q), quaternion_pitch(m.q))
                    if all(abs(a - b) <= MATCH_TOL_RAD for a, b in zip(got, want)):
                        return "ok", math.degrees(got[0]), math.degrees(got[1])
                    last = got
                    pitch_only |= abs(got[1] - want[1]) <= MATCH_TOL_RAD and got[0] == 0.0 and want[0] != 0.0
                elif type(m) is StatusText:
                    if m.text.startswith("target refused"):
                        return "refused", math.nan, math.nan
                    if "clamped to" in m.text and last is not None:
                        return "clamped", math.degrees(last[0]), math.degrees(last[1])
        if time.monotonic() >= deadline:
            hint = " (its echoes hold roll 0: an autopilot that flies pitch alone? --model 6dof flies roll)" \
                if pitch_only else ""
            raise GcsTimeout(f"expected an ATTITUDE_TARGET confirming roll {roll_deg:g} pitch {pitch_deg:g} deg "
                             f"within {timeout_s:g} s, got none{hint}")


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("roll", type=str, metavar="ROLL", help="roll target [deg], positive right wing down")
    p.add_argument("pitch", type=str, metavar="PITCH", help="pitch target [deg], positive nose up")
    p.add_argument("--gcs", default=DEFAULT_URL, metavar="URL",
                   help=f"where to meet the autopilot (default {DEFAULT_URL}: where it streams to)")
    p.add_argument("--timeout-s", type=float, default=5.0, metavar="T",
                   help="give up after T s without heartbeat or confirmation (default 5)")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing: passphrase on the first line")


def main(args: argparse.Namespace) -> int:
    vals = []
    for what, text in (("roll", args.roll), ("pitch", args.pitch)):
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not math.isfinite(v):
            print(f"rlpilot set-attitude: error: expected a finite {what} in degrees, got {text!r}", file=sys.stderr)
            return EXIT_USAGE
        vals.append(v)
    got, code = run_verb("set-attitude", args, lambda gs: set_attitude(gs, vals[0], vals[1], args.timeout_s))
    if code is not None:
        return code
    status, roll, pitch = got
    if status == "refused":
        print(f"rlpilot set-attitude: error: roll {vals[0]:g} pitch {vals[1]:g} deg refused", file=sys.stderr)
        return EXIT_REFUSED
    line = f"attitude target roll {roll:.2f} pitch {pitch:.2f} deg active"
    print(line if status == "ok" else f"{line} (asked for roll {vals[0]:g} pitch {vals[1]:g}: clamped)")
    return EXIT_OK
