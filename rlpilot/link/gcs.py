"""Ground-station helper: ``rlpilot set-pitch DEG`` and the :class:`GroundStation` it uses
(also used by ``rlpilot demo`` and the tests).

``set-pitch`` listens where the autopilot streams to (default ``udpin:127.0.0.1:14551``:
the autopilot's second default ``--gcs``, so a ground station such as MAVProxy or
QGroundControl keeps UDP 14550 at the same time), waits for its HEARTBEAT, sends
SET_ATTITUDE_TARGET (pitch as a quaternion, attitude-only type mask) and waits for the
confirming ATTITUDE_TARGET. With ``--gcs udpout:HOST:PORT`` it talks first instead
(to an autopilot that listens with ``--gcs udpin:...``).

It sends no HEARTBEAT of its own: it is a one-shot command, not a ground station that
stays connected, so it does not arm the autopilot's GCS-loss failsafe.

Exit codes: 0 the target is active (printed; a target the envelope clamped is active
too: the line says it was clamped and to what); 2 bad input (URL, key file, pitch, port
in use); 3 no heartbeat / no confirmation within ``--timeout-s`` (the line says when
the autopilot was heard but only signed, i.e. a ``--signing-key`` is missing); 4 refused.
"""

from __future__ import annotations

import argparse
import logging
import math
import re
import sys
import time
from dataclasses import dataclass

from rlpilot.link import messages as M
from rlpilot.link.messages import (AttitudeTarget, Heartbeat, LinkError, StatusText, pitch_to_quaternion,
                                   quaternion_pitch)
from rlpilot.link.signing import load_signing_key
from rlpilot.link.endpoint import Address, Link, parse_url

log = logging.getLogger(__name__)

DEFAULT_URL = "udpin:127.0.0.1:14551"  # the autopilot streams to 14550 (a GCS) and 14551 (us)
RESEND_S = 0.5
MATCH_TOL_RAD = math.radians(0.005)

EXIT_OK, EXIT_USAGE, EXIT_TIMEOUT, EXIT_REFUSED = 0, 2, 3, 4

_CLAMP_RE = re.compile(r"target (-?[0-9.]+) clamped to (-?[0-9.]+) deg")


class GcsTimeout(Exception):
    """No heartbeat or no confirmation in time (one-line reason)."""


@dataclass(frozen=True)
class SetPitchResult:
    """The outcome of a pitch request: the active target [deg] and how it came about."""

    requested_deg: float
    active_deg: float | None
    status: str  # "ok" | "clamped" | "refused"
    reason: str = ""
    time_boot_ms: int | None = None  # the autopilot's frame time when it confirmed

    @property
    def exit_code(self) -> int:
        return {"ok": EXIT_OK, "clamped": EXIT_OK, "refused": EXIT_REFUSED}[self.status]


class GroundStation:
    """A GCS endpoint talking to autopilot (system 1, component 1)."""

    def __init__(self, url: str = DEFAULT_URL, key: bytes | None = None,
                 system: int = M.GCS_SYSTEM, component: int = M.GCS_COMPONENT):
        self.link = Link(url, system, component, key)
        self.enc = self.link.encoder
        self.autopilot: Address | None = self.link.endpoint.target
        self.heartbeat: Heartbeat | None = None
        self.last_attitude = None
        self.last_target: AttitudeTarget | None = None
        self.statustexts: list[StatusText] = []
        self.handlers: list = []

    @property
    def listens(self) -> bool:
        return self.link.endpoint.url.listens

    def close(self) -> None:
        self.link.close()

    def __enter__(self) -> "GroundStation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- receive
    def poll(self, timeout_s: float) -> list:
        """Messages from the autopilot in the next datagram (waits at most ``timeout_s``)."""
        out = []
        for m, addr in self.link.receive(timeout_s):
            if m.src_system != M.AUTOPILOT_SYSTEM or m.src_component != M.AUTOPILOT_COMPONENT:
                continue
            if self.autopilot is None or self.listens:
                self.autopilot = addr
            t = type(m)
            if t is Heartbeat:
                self.heartbeat = m
            elif t is M.Attitude:
                self.last_attitude = m
            elif t is AttitudeTarget:
                self.last_target = m
            elif t is StatusText:
                self.statustexts.append(m)
                del self.statustexts[:-200]
            for h in self.handlers:
                h(m)
            out.append(m)
        return out

    def wait_heartbeat(self, timeout_s: float) -> Heartbeat:
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                where = self.link.endpoint.url
                c = self.link.counters
                hint = ""
                if self.link.key is not None and (c.unsigned or c.bad_signature):
                    hint = (f" ({c.unsigned} unsigned and {c.bad_signature} wrongly signed frames dropped: "
                            "is the key the autopilot's?)")
                raise GcsTimeout(f"expected a HEARTBEAT from the autopilot (system 1) on {where} "
                                 f"within {timeout_s:g} s, got none{hint}")
            for m in self.poll(remaining):
                if type(m) is Heartbeat:
                    return m

    # -- send
    def send(self, data: bytes) -> None:
        if self.autopilot is None:
            raise GcsTimeout("no autopilot address known yet (no heartbeat heard)")
        self.link.send(data, self.autopilot)

    def send_heartbeat(self) -> None:
        self.send(self.enc.heartbeat(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                     M.MAV_STATE_ACTIVE))

    def send_target_q(self, q, type_mask: int = M.PITCH_ONLY_MASK,
                      target_system: int = M.AUTOPILOT_SYSTEM,
                      target_component: int = M.AUTOPILOT_COMPONENT) -> bytes:
        data = self.enc.set_attitude_target(q, target_system, target_component, type_mask)
        self.send(data)
        return data

    def set_pitch(self, pitch_deg: float, timeout_s: float = 5.0) -> SetPitchResult:
        """Send the target and wait for its confirmation (resending every 0.5 s).

        Returns ``ok`` when an ATTITUDE_TARGET with the requested pitch arrives,
        ``clamped``/``refused`` when the autopilot's STATUSTEXT says so; raises
        :class:`GcsTimeout` if neither happens within ``timeout_s``."""
        if not math.isfinite(pitch_deg):
            raise ValueError(f"expected a finite pitch in degrees, got {pitch_deg!r}")
        deadline = time.monotonic() + timeout_s
        if self.autopilot is None or self.listens and self.heartbeat is None:
            self.wait_heartbeat(timeout_s)
        want = math.radians(pitch_deg)
        q = pitch_to_quaternion(want)
        clamp_note = None
        while True:
            self.send_target_q(q)
            resend_at = min(deadline, time.monotonic() + RESEND_S)
            while True:
                remaining = resend_at - time.monotonic()
                if remaining <= 0:
                    break
                for m in self.poll(remaining):
                    t = type(m)
                    if t is AttitudeTarget:
                        active = quaternion_pitch(m.q)
                        if abs(active - want) <= MATCH_TOL_RAD:
                            return SetPitchResult(pitch_deg, math.degrees(active), "ok",
                                                  time_boot_ms=m.time_boot_ms)
                        if clamp_note is not None and abs(active - clamp_note) <= MATCH_TOL_RAD:
                            return SetPitchResult(pitch_deg, math.degrees(active), "clamped",
                                                  f"clamped to {math.degrees(active):.2f} deg",
                                                  m.time_boot_ms)
                    elif t is StatusText:
                        text = m.text
                        if text.startswith("target refused"):
                            return SetPitchResult(pitch_deg, None, "refused", text)
                        mm = _CLAMP_RE.search(text)
                        # only the note about *our* request (another GCS's clamp is not ours)
                        if text.startswith("target") and mm and abs(float(mm.group(1)) - pitch_deg) < 0.006:
                            clamp_note = math.radians(float(mm.group(2)))
                            if self.last_target is not None and \
                                    abs(quaternion_pitch(self.last_target.q) - clamp_note) <= MATCH_TOL_RAD:
                                return SetPitchResult(pitch_deg, float(mm.group(2)), "clamped",
                                                      f"clamped to {float(mm.group(2)):.2f} deg",
                                                      self.last_target.time_boot_ms)
            if time.monotonic() >= deadline:
                hint = ""
                if self.link.key is None and self.heartbeat is not None and self.heartbeat.signed:
                    hint = (" (the autopilot signs its messages and acts on signed ones only: "
                            "give --signing-key FILE)")
                raise GcsTimeout(f"expected an ATTITUDE_TARGET confirming {pitch_deg:g} deg within "
                                 f"{timeout_s:g} s, got none{hint}")


# ====================================================================== CLI
def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("deg", type=str, metavar="DEG", help="pitch target [deg], positive nose up")
    p.add_argument("--gcs", default=DEFAULT_URL, metavar="URL",
                   help=f"where to meet the autopilot (default {DEFAULT_URL}: where it streams to)")
    p.add_argument("--timeout-s", type=float, default=5.0, metavar="T",
                   help="give up after T s without heartbeat or confirmation (default 5)")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing: passphrase on the first line")
    p.add_argument("--quaternion", action="store_true",
                   help="send nothing: print the quaternion of the pitch as MAVProxy's `attitude` command")


def mavproxy_attitude_command(pitch_deg: float) -> str:
    """MAVProxy's ``attitude q0 q1 q2 q3 thrust`` line for a pure pitch of ``pitch_deg``."""
    w, x, y, z = pitch_to_quaternion(math.radians(pitch_deg))
    return f"attitude {w:.6f} {x:g} {y:.6f} {z:g} 0"


def run_verb(verb: str, args: argparse.Namespace, call, hint=lambda exc, url: "") -> tuple:
    """A ground-station verb's common part: ``--timeout-s`` checked, the signing key read, the
    link opened (``--gcs``), ``call(gs)`` run and the link closed. ``(call's result, None)``, or
    ``(None, exit code)`` after a one-line error (``hint(exc, url)`` adds to a link's)."""
    if not (args.timeout_s > 0 and math.isfinite(args.timeout_s)):
        print(f"rlpilot {verb}: error: expected --timeout-s > 0, got {args.timeout_s!r}", file=sys.stderr)
        return None, EXIT_USAGE
    url = None
    try:
        key = load_signing_key(args.signing_key) if args.signing_key else None
        url = parse_url(args.gcs)
        gs = GroundStation(args.gcs, key)
    except LinkError as exc:
        print(f"rlpilot {verb}: error: {exc}{hint(exc, url)}", file=sys.stderr)
        return None, EXIT_USAGE
    try:
        return call(gs), None
    except GcsTimeout as exc:
        print(f"rlpilot {verb}: error: {exc}", file=sys.stderr)
        return None, EXIT_TIMEOUT
    finally:
        gs.close()


def main(args: argparse.Namespace) -> int:
    try:
        deg = float(args.deg)
    except ValueError:
        deg = math.nan
    if not math.isfinite(deg):
        print(f"rlpilot set-pitch: error: expected a finite pitch in degrees, got {args.deg!r}", file=sys.stderr)
        return EXIT_USAGE
    if args.quaternion:
        print(mavproxy_attitude_command(deg))
        return EXIT_OK
    def hint(exc: LinkError, url) -> str:
        if "in use" in str(exc) and url is not None and url.listens:
            return (f" (a ground station such as MAVProxy or QGroundControl may hold {url.host}:{url.port}, or "
                    f"another set-pitch; the autopilot streams to 14550 and 14551 by default: give it another "
                    f"--gcs udpout:HOST:PORT and set-pitch --gcs udpin:HOST:PORT)")
        return ""

    res, code = run_verb("set-pitch", args, lambda gs: gs.set_pitch(deg, args.timeout_s), hint)
    if code is not None:
        return code
    if res.status == "ok":
        print(f"pitch target {res.active_deg:.2f} deg active")
    elif res.status == "clamped":
        print(f"pitch target {res.active_deg:.2f} deg active (asked for {deg:g}: clamped to the envelope)")
    else:
        print(f"rlpilot set-pitch: error: {res.reason}", file=sys.stderr)
    return res.exit_code
