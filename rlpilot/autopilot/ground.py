"""The autopilot's ground-station side: GCS ports, targets, telemetry, events.

Each ``--gcs`` URL is one :class:`GcsPort` (its own socket, encoder and decoder, all
sharing the process's signing state). :class:`GroundSide` answers what the ground
stations send (SET_ATTITUDE_TARGET, HEARTBEAT for the GCS-loss failsafe; modes, arming,
parameters, commands and pilot input go to :mod:`rlpilot.autopilot.commands`) and sends
what they must see: HEARTBEAT (1 Hz), the streams (ATTITUDE, SERVO_OUTPUT_RAW,
ATTITUDE_TARGET and VFR_HUD at 10 Hz, SYS_STATUS at 1 Hz; rates from the ``SR_*``
parameters, changed per message by SET_MESSAGE_INTERVAL), STATUSTEXT for events.

Announcements, log lines and event-sink entries caused by what arrives are rate limited
per kind (:class:`~rlpilot.autopilot.failsafe.EventLimiter`): a flapping failsafe or a
datagram packed with targets costs a few lines, not a flood; what was held back is
counted in the next line of its kind.

Who is answered how much (:mod:`rlpilot.link.peers`): the ports are guarded. A
ground station is a stream peer once proven (the ``udpout`` target; a signed frame; a
HEARTBEAT stream of about a second); an address that has not proven itself gets replies
paced by its credit (a few times the bytes it sent) and HEARTBEAT (so a ground station
finds us at once) only from that credit, no stream. PARAM_REQUEST_LIST is paced per
asker: ``PARAMS_PER_TICK`` PARAM_VALUE per housekeeping tick; a new request from the same
address restarts its list.
"""

from __future__ import annotations

import logging
import math
import time
from typing import TYPE_CHECKING, Callable

from rlpilot import __version__
from rlpilot.autopilot.commands import CommandHandler
from rlpilot.autopilot.failsafe import Event, EventLimiter, check_target
from rlpilot.autopilot.modes import GUIDED, MANUAL
from rlpilot.link import messages as M
from rlpilot.link.codec import Decoder, Encoder
from rlpilot.link.endpoint import Address, UdpEndpoint
from rlpilot.link.messages import Heartbeat, SetAttitudeTarget
from rlpilot.link.signing import Signing

if TYPE_CHECKING:  # the service owns us; imported for annotations only
    from rlpilot.autopilot.loop import AutopilotService

log = logging.getLogger("rlpilot.autopilot")

GCS_MAX_FRAMES = 32        # frames decoded from one GCS datagram (MAVProxy sends one)
LEVELS = {"critical": logging.WARNING, "warning": logging.WARNING, "error": logging.ERROR}
#: streamed messages and the parameter holding each one's default rate [Hz]
STREAMS = {M.MSG_ATTITUDE: "SR_ATTITUDE_HZ", M.MSG_SERVO_OUTPUT_RAW: "SR_SERVO_HZ",
           M.MSG_ATTITUDE_TARGET: "SR_ATT_TGT_HZ", M.MSG_VFR_HUD: "SR_VFR_HUD_HZ",
           M.MSG_SYS_STATUS: "SR_SYS_STAT_HZ"}
MIN_INTERVAL_S = 0.02
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
#: SYS_STATUS (MAV_SYS_STATUS_SENSOR): the simulator's attitude and rate (3D gyro), the pitch
#: controller (attitude stabilisation, off in MANUAL), the elevator/throttle outputs (motor outputs)
GYRO, ATTITUDE_STABILIZATION, MOTOR_OUTPUTS = 1, 1 << 11, 1 << 15
SENSORS = GYRO | ATTITUDE_STABILIZATION | MOTOR_OUTPUTS
#: no fence, and so none breached: healthy, never present or enabled (as ArduPilot says it;
#: MAVProxy's "fence breach" is a fence health bit that is clear)
GEOFENCE = 1 << 20
PARAMS_PER_TICK = 4        # PARAM_VALUE per asker and housekeeping tick (20 ms): a list of 16 in 80 ms
PARAM_VALUE_BYTES = 50     # a PARAM_VALUE frame at most (signed)
MAX_PARAM_LISTS = 16       # askers served at once (a new one replaces the oldest)
PARAM_LIST_STALL_S = 10.0  # a list its (unproven) asker has no credit for is dropped after this


def sw_version() -> int:
    """rlpilot's version as AUTOPILOT_VERSION's flight_sw_version (major, minor, patch, 255 = release)."""
    parts = [int(x) for x in __version__.split(".")[:3] if x.isdigit()] + [0, 0, 0]
    return parts[0] << 24 | parts[1] << 16 | parts[2] << 8 | 255


class GcsPort:
    """One ground-station socket with its encoder (link id ``link_id``) and decoder."""

    __slots__ = ("endpoint", "encoder", "decoder")

    def __init__(self, endpoint: UdpEndpoint, signing: Signing | None, link_id: int):
        endpoint.guarded = True  # peers prove themselves; replies to the others are paced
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
        self.commands = CommandHandler(self)
        self.limiter = limiter or EventLimiter()
        self.interval_override: dict[int, float | None] = {}   # SET_MESSAGE_INTERVAL's
        self.next_due: dict[int, float] = {}
        self.event_sinks: list[Callable[[float, str, str], None]] = []
        self.targets_accepted = 0
        self.targets_clamped = 0
        self.targets_refused = 0
        self.ignored = 0
        self.events_held = 0
        #: PARAM_REQUEST_LIST in progress: (port index, asker) -> [next index, last progress]
        self.param_lists: dict[tuple[int, Address], list] = {}

    # ------------------------------------------------------------------ receive
    def on_datagram(self, port: GcsPort, data: bytes, addr) -> int:
        """Act on one datagram from a ground station; returns the frames it held."""
        msgs = port.decoder.decode(data)
        if not msgs:
            return 0
        now = time.monotonic()
        port.endpoint.note_peer(addr, now, len(data), any(type(m) is Heartbeat for m in msgs),
                                port.decoder.signing is not None)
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
            elif not self.commands.handle(port, m, addr):
                self.ignored += 1
        return len(msgs)

    def set_target(self, port: GcsPort, m: SetAttitudeTarget, addr) -> None:
        svc = self.svc
        d = check_target(m.q, m.type_mask, svc.pitch_range())
        if not d.accepted:
            self.targets_refused += 1
            self.event(Event("target_refused", f"target refused: {d.reason}", "warning"), reply=(port, addr))
            return
        self.targets_accepted += 1
        hook = getattr(svc.frame_model, "attitude_target", None)  # a model that flies roll sets it too
        if hook is None:
            svc.set_goal(d.pitch_rad)
            said = ()
        else:
            said = hook(svc, m, d.pitch_rad)  # roll from q (clamped), the thrust field's note
        port.endpoint.sendto(port.encoder.attitude_target(svc.last_ms or 0, svc.goal_q), addr)
        for ev in said:
            self.event(ev, reply=(port, addr))
        if d.clamped:
            self.targets_clamped += 1
            self.event(Event("target_clamped", f"target {math.degrees(d.requested_rad):.2f} clamped to "
                                               f"{math.degrees(d.pitch_rad):.2f} deg", "warning"), reply=(port, addr))
        else:
            self.event(Event("target", f"pitch target {math.degrees(d.pitch_rad):.2f} deg", "info"),
                       statustext=False, detail=f" from {addr[0]}:{addr[1]} (sys {m.src_system})")

    def announce_target(self, why: str) -> None:
        """Say which target is active: after a start (it is 0°, whatever a GCS set before
        a restart) or when a ground station is first heard."""
        deg = math.degrees(self.svc.goal)
        self.event(Event("target_active", f"{why}: pitch target {deg:.2f} deg", "notice"))

    # ------------------------------------------------------------------ send
    def event(self, ev: Event, reply: "tuple[GcsPort, Address] | None" = None, statustext: bool = True,
              detail: str = "") -> None:
        """Log (the text and ``detail``), STATUSTEXT to every GCS peer (and to ``reply``, the
        port and address whose message caused it, if that is no stream peer) and the event
        sinks: rate limited per kind; the next one let through says how many were held."""
        now = time.monotonic()
        ok, held = self.limiter.allow(ev.kind, now)
        if not ok:
            self.events_held += 1
            return
        text = ev.text if not held else f"{ev.text} (+{held} held)"
        log.log(LEVELS.get(ev.severity, logging.INFO), "%s%s", text, detail)
        if statustext:  # a long text in chunks (MAVLink 2 STATUSTEXT id and chunk_seq), at most 4
            for p in self.ports:
                p.send_all(p.encoder.statustext(text, ev.severity), now)
            if reply is not None and reply[1] not in reply[0].endpoint.peers(now):
                reply[0].endpoint.sendto(reply[0].encoder.statustext(text, ev.severity), reply[1])
        self._sink(text, ev.severity)

    def note(self, text: str, severity: str, kind: str = "note") -> None:
        """To the event sinks only (the Rerun recorder), at the last frame's time; rate
        limited per ``kind`` like :meth:`event`."""
        ok, held = self.limiter.allow(kind, time.monotonic())
        if not ok:
            self.events_held += 1
            return
        self._sink(text if not held else f"{text} (+{held} held)", severity)

    def _sink(self, text: str, severity: str) -> None:
        t_s = (self.svc.last_ms or 0) * 1e-3
        for sink in self.event_sinks:
            sink(t_s, text, severity)

    def heartbeat(self, enc: Encoder, status: int) -> bytes:
        modes = self.svc.modes
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if modes.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if modes.mode == MANUAL:
            base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        else:
            base |= M.MAV_MODE_FLAG_STABILIZE_ENABLED | (M.MAV_MODE_FLAG_GUIDED_ENABLED if modes.mode == GUIDED else 0)
        return enc.heartbeat(M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_GENERIC, base, modes.mode, status)

    def heartbeats(self, now: float, status: int) -> None:
        """To every stream peer; to an unproven address that sends HEARTBEATs, from its credit."""
        for p in self.ports:
            data = self.heartbeat(p.encoder, status)
            p.send_all(data, now)
            ep = p.endpoint
            for addr in ep.candidates(now):
                ep.sendto(data, addr)

    # ------------------------------------------------------------------ parameter lists
    def start_param_list(self, port: GcsPort, addr) -> None:
        """PARAM_REQUEST_LIST from ``addr``: (re)start its list; housekeeping sends it."""
        key = (self.ports.index(port), addr)
        lists = self.param_lists
        lists.pop(key, None)  # a new request restarts the list (and makes it the newest)
        if len(lists) >= MAX_PARAM_LISTS:
            del lists[next(iter(lists))]
        lists[key] = [0, time.monotonic()]

    def param_tick(self, now: float) -> None:
        """At most ``PARAMS_PER_TICK`` PARAM_VALUE to each asker, within its credit."""
        if not self.param_lists:
            return
        prm = self.svc.params
        n = len(prm)
        done = []
        for key, st in self.param_lists.items():
            port, addr = self.ports[key[0]], key[1]
            ep = port.endpoint
            for _ in range(PARAMS_PER_TICK):
                if st[0] >= n or ep.credit(addr, now) < PARAM_VALUE_BYTES:
                    break
                name = prm.order[st[0]]
                ep.sendto(port.encoder.param_value(name, prm[name], st[0], n), addr)
                st[0] += 1
                st[1] = now
            if st[0] >= n or now - st[1] > PARAM_LIST_STALL_S:
                done.append(key)
        for key in done:
            del self.param_lists[key]

    # ------------------------------------------------------------------ streams
    def interval_s(self, msg_id: int) -> float | None:
        """The stream's period [s], None when off."""
        if msg_id in self.interval_override:
            return self.interval_override[msg_id]
        hz = self.svc.params[STREAMS[msg_id]]
        return None if hz <= 0 else max(MIN_INTERVAL_S, 1.0 / hz)

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL: µs > 0, 0 = the default (the SR_* parameter), -1 = off."""
        if msg_id not in STREAMS or not (interval_us == -1 or interval_us >= 0):
            return False
        if interval_us == 0:
            self.interval_override.pop(msg_id, None)
        else:
            self.interval_override[msg_id] = None if interval_us < 0 else max(MIN_INTERVAL_S, interval_us * 1e-6)
        self.next_due.pop(msg_id, None)
        return True

    @property
    def requestable(self) -> frozenset[int]:
        return frozenset(STREAMS) | {M.MSG_AUTOPILOT_VERSION, M.MSG_HEARTBEAT}

    def encode(self, enc: Encoder, msg_id: int) -> bytes | None:
        """One message of ``msg_id`` as it stands now (None if there is nothing to say yet)."""
        svc = self.svc
        t_ms = svc.last_ms or 0
        if msg_id == M.MSG_ATTITUDE:
            if svc.last_ms is None:
                return None
            a = svc.last_att
            if svc.position and a is not None:  # a model that flies roll: the whole attitude
                return enc.attitude(t_ms, a.pitch, a.pitchspeed, a.roll, a.yaw, a.rollspeed, a.yawspeed)
            return enc.attitude(t_ms, svc.last_theta, svc.last_q)
        if msg_id == M.MSG_SERVO_OUTPUT_RAW:
            return None if svc.last_ms is None else enc.servo_output_raw(t_ms * 1000, *svc.last_servos)
        if msg_id == M.MSG_ATTITUDE_TARGET:
            return enc.attitude_target(t_ms, svc.goal_q)
        if msg_id == M.MSG_VFR_HUD:
            h = svc.frame_hud
            if h is None:  # pure pitch (or no frame yet): the flight condition's airspeed
                v = svc.airspeed_m_s
                return enc.vfr_hud(v, v, 0, 0, 0.0, 0.0)
            # a frame with VFR_HUD flies the throttle (its index in the command: the frames')
            thr = int(round(100 * svc.last_cmd[getattr(svc.frame_model, "throttle_index", 1)]))
            hud = enc.vfr_hud(h.airspeed, h.groundspeed, h.heading, thr, h.alt, h.climb)
            g = svc.frame_gpos  # with it, the position (a map shows the track): one datagram, two frames
            if g is None:
                return hud
            hdg = g.heading_rad if g.heading_rad is not None else 0.0
            return hud + enc.global_position_int(t_ms, g.lat_deg, g.lon_deg, g.alt_m, g.relative_alt_m, g.vn_m_s,
                                                 g.ve_m_s, g.vd_m_s, hdg)
        if msg_id == M.MSG_SYS_STATUS:
            healthy = not svc.watch.attitude_lost and svc.last_ms is not None
            dropped = sum(p.decoder.counters.dropped for p in self.ports)
            enabled = SENSORS if svc.modes.mode != MANUAL else SENSORS & ~ATTITUDE_STABILIZATION
            return enc.sys_status(SENSORS, svc.load_permille(), errors_comm=min(dropped, 65535),
                                  health=(SENSORS if healthy else SENSORS & ~GYRO) | GEOFENCE, enabled=enabled)
        if msg_id == M.MSG_AUTOPILOT_VERSION:
            return enc.autopilot_version(CAPABILITIES, sw_version())
        if msg_id == M.MSG_HEARTBEAT:
            return self.heartbeat(enc, svc.system_status())
        return None

    def send_message(self, port: GcsPort, msg_id: int, addr) -> None:
        data = self.encode(port.encoder, msg_id)
        if data is not None:
            port.endpoint.sendto(data, addr)

    def streams(self, now: float) -> None:
        """The telemetry streams that are due, and the parameter lists in progress."""
        self.param_tick(now)
        for msg_id in STREAMS:
            period = self.interval_s(msg_id)
            if period is None:
                continue
            due = self.next_due.get(msg_id, now)
            if now < due:
                continue
            self.next_due[msg_id] = max(due + period, now)
            for p in self.ports:
                data = self.encode(p.encoder, msg_id)
                if data is not None:
                    p.send_all(data, now)

    def stats(self) -> dict:
        return {"targets_accepted": self.targets_accepted, "targets_clamped": self.targets_clamped,
                "command_acks": self.commands.acks,
                "targets_refused": self.targets_refused, "ignored": self.ignored,
                "events_held": self.events_held,
                "rx_gcs": [dict(p.decoder.counters.as_dict(), replies_held=p.endpoint.peer_table.held)
                           for p in self.ports],
                "gcs_tx_errors": sum(p.endpoint.tx_errors for p in self.ports)}

    def close(self) -> None:
        for p in self.ports:
            p.endpoint.close()

