"""The autopilot's ground-station side: GCS ports, targets, commands, telemetry, events.

Each ``--gcs`` URL is one :class:`GcsPort` (its own socket, encoder and decoder, all
sharing the process's signing state). :class:`GroundSide` answers what the ground
stations send (SET_ATTITUDE_TARGET, COMMAND_LONG, HEARTBEAT for the GCS-loss failsafe)
and sends what they must see (HEARTBEAT, the 10 Hz streams, STATUSTEXT for events).

Announcements are rate limited per kind (:class:`~rlpilot.autopilot.failsafe.EventLimiter`):
a flapping failsafe or a datagram packed with clamped targets costs the ground station
a few lines, not a flood; what was held back is counted in the next line of its kind.
"""

from __future__ import annotations

import logging
import math
import time
from typing import TYPE_CHECKING, Callable

from rlpilot.autopilot.failsafe import Event, EventLimiter, check_target
from rlpilot.link import messages as M
from rlpilot.link.codec import Decoder, Encoder
from rlpilot.link.endpoint import UdpEndpoint
from rlpilot.link.messages import CommandLong, Heartbeat, SetAttitudeTarget
from rlpilot.link.signing import Signing

if TYPE_CHECKING:  # the service owns us; imported for annotations only
    from rlpilot.autopilot.loop import AutopilotService

log = logging.getLogger("rlpilot.autopilot")

GCS_MAX_FRAMES = 32        # frames decoded from one GCS datagram (MAVProxy sends one)
LEVELS = {"critical": logging.WARNING, "warning": logging.WARNING, "error": logging.ERROR}


class GcsPort:
    """One ground-station socket with its encoder (link id ``link_id``) and decoder."""

    __slots__ = ("endpoint", "encoder", "decoder")

    def __init__(self, endpoint: UdpEndpoint, signing: Signing | None, link_id: int):
        self.endpoint = endpoint
        self.encoder = Encoder(M.AUTOPILOT_SYSTEM, M.AUTOPILOT_COMPONENT, signing, link_id)
        self.decoder = Decoder(signing, own=(M.AUTOPILOT_SYSTEM, M.AUTOPILOT_COMPONENT),
                               max_frames=GCS_MAX_FRAMES)

    def send_all(self, data: bytes, now: float) -> None:
        self.endpoint.send_all(data, now)


def _for_us(m) -> bool:
    return (m.target_system in (0, M.AUTOPILOT_SYSTEM)
            and m.target_component in (0, M.AUTOPILOT_COMPONENT))


class GroundSide:
    """What the autopilot says to and takes from its ground stations."""

    def __init__(self, svc: "AutopilotService", endpoints: list[UdpEndpoint], signing: Signing | None,
                 limiter: EventLimiter | None = None):
        self.svc = svc
        self.ports = [GcsPort(ep, signing, i + 1) for i, ep in enumerate(endpoints)]
        self.limiter = limiter or EventLimiter()
        self.event_sinks: list[Callable[[float, str, str], None]] = []
        self.targets_accepted = 0
        self.targets_clamped = 0
        self.targets_refused = 0
        self.ignored = 0
        self.events_held = 0

    # ------------------------------------------------------------------ receive
    def on_datagram(self, port: GcsPort, data: bytes, addr) -> int:
        """Act on one datagram from a ground station; returns the frames it held."""
        msgs = port.decoder.decode(data)
        if not msgs:
            return 0
        now = time.monotonic()
        port.endpoint.note_peer(addr, now)
        svc = self.svc
        for m in msgs:
            tm = type(m)
            if tm is Heartbeat:
                if m.type == M.MAV_TYPE_GCS:
                    first = svc.watch.last_gcs is None
                    for ev in svc.watch.gcs_heartbeat(now):
                        self.event(ev)
                    if first:
                        self.announce_target("GCS heard")
            elif tm is SetAttitudeTarget:
                if _for_us(m):
                    self.set_target(port, m, addr)
                else:
                    self.ignored += 1
            elif tm is CommandLong:
                if _for_us(m):
                    port.endpoint.sendto(port.encoder.command_ack(
                        m.command, M.MAV_RESULT_UNSUPPORTED, m.src_system, m.src_component), addr)
                else:
                    self.ignored += 1
            else:
                self.ignored += 1
        return len(msgs)

    def set_target(self, port: GcsPort, m: SetAttitudeTarget, addr) -> None:
        svc = self.svc
        d = check_target(m.q, m.type_mask, svc.cfg.pitch_range_rad)
        if not d.accepted:
            self.targets_refused += 1
            self.event(Event("target_refused", f"target refused: {d.reason}", "warning"))
            return
        self.targets_accepted += 1
        svc.set_goal(d.pitch_rad)
        port.endpoint.sendto(port.encoder.attitude_target(svc.last_ms or 0, svc.goal_q), addr)
        if d.clamped:
            self.targets_clamped += 1
            self.event(Event("target_clamped", f"target {math.degrees(d.requested_rad):.2f} clamped to "
                                               f"{math.degrees(d.pitch_rad):.2f} deg", "warning"))
        else:
            log.info("pitch target %.2f deg from %s:%d (sys %d)", math.degrees(d.pitch_rad), addr[0],
                     addr[1], m.src_system)
            self.note(f"pitch target {math.degrees(d.pitch_rad):.2f} deg", "info")

    def announce_target(self, why: str) -> None:
        """Say which target is active: after a start (it is 0°, whatever a GCS set before
        a restart) or when a ground station is first heard."""
        deg = math.degrees(self.svc.goal)
        self.event(Event("target_active", f"{why}: pitch target {deg:.2f} deg", "notice"))

    # ------------------------------------------------------------------ send
    def event(self, ev: Event) -> None:
        """Log, STATUSTEXT to every GCS peer and the event sinks: rate limited per kind."""
        now = time.monotonic()
        ok, held = self.limiter.allow(ev.kind, now)
        if not ok:
            self.events_held += 1
            log.debug("held back: %s", ev.text)
            return
        text = ev.text if not held else f"{ev.text} (+{held} held)"
        if len(text.encode("utf-8")) > M.STATUSTEXT_LEN:
            text = ev.text
        log.log(LEVELS.get(ev.severity, logging.INFO), "%s", text)
        for p in self.ports:
            p.send_all(p.encoder.statustext(text, ev.severity), now)
        self.note(text, ev.severity)

    def note(self, text: str, severity: str) -> None:
        """To the event sinks only (the Rerun recorder), at the last frame's time."""
        t_s = (self.svc.last_ms or 0) * 1e-3
        for sink in self.event_sinks:
            sink(t_s, text, severity)

    def heartbeats(self, now: float, mode: int, status: int) -> None:
        for p in self.ports:
            p.send_all(p.encoder.heartbeat(M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_GENERIC, mode, 0, status),
                       now)

    def streams(self, now: float) -> None:
        svc = self.svc
        t_ms = svc.last_ms or 0
        for p in self.ports:
            enc = p.encoder
            if svc.last_ms is not None:
                p.send_all(enc.attitude(t_ms, svc.last_theta, svc.last_q), now)
                p.send_all(enc.servo_output_raw(t_ms * 1000, svc.last_pwm), now)
            p.send_all(enc.attitude_target(t_ms, svc.goal_q), now)

    def stats(self) -> dict:
        return {"targets_accepted": self.targets_accepted, "targets_clamped": self.targets_clamped,
                "targets_refused": self.targets_refused, "ignored": self.ignored,
                "events_held": self.events_held,
                "rx_gcs": [p.decoder.counters.as_dict() for p in self.ports],
                "gcs_tx_errors": sum(p.endpoint.tx_errors for p in self.ports)}

    def close(self) -> None:
        for p in self.ports:
            p.endpoint.close()

