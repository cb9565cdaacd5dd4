"""MAVLink 2 framing for rlpilot's wire contract: bounded decoding, fast encoding.

pymavlink is the reference for the dialect: its tables give every common message's
wire size and CRC_EXTRA. The framing itself is done here, with ``struct`` and the
C CRC (``fastcrc``, pymavlink's own accelerator), because a network input must cost
what it weighs (pymavlink's parser retries a full decode at every byte that could
start a frame: a 64 KB datagram of 0xFE bytes costs it a quarter of a second).

Decoding works datagram by datagram and never raises. A datagram may hold several
frames; each candidate frame passes cheap checks first (magic, header flags, length
against the end of the datagram and the message's wire size), then its CRC, then (with
a key) its signature (the replay check on its timestamp before the SHA-256), and only
then is its payload unpacked. Whatever fails is counted in :class:`RxCounters` and
dropped. Work per datagram is bounded: the search for a frame start is ``bytes.find``;
after ``max_bad`` failed candidates (a frame refused by signing, unsigned, wrongly
signed or replayed, is one), or ``max_frames`` frames, the rest of the datagram is
dropped. A 64 KB datagram of garbage therefore costs a few CRCs of at most 280 bytes
each, and a datagram of 32 wrongly signed frames ``max_bad + 1`` signature checks.

Per-link policy (:class:`Decoder` arguments): ``v1`` (accept MAVLink 1 frames; the
simulator link does not), ``own`` (ids this process sends as: a frame claiming them is
a spoof and is dropped), and the shared :class:`~rlpilot.link.signing.Signing` state.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, fields

from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as _dialect

from rlpilot.link import messages as M
from rlpilot.link import payloads as P
from rlpilot.link.messages import Message, Other
from rlpilot.link.payloads import CONVERT
from rlpilot.link.signing import BAD_SIGNATURE, REPLAYED, Signing

MAGIC_V2, MAGIC_V1 = 0xFD, 0xFE
MAX_FRAMES = 64   # frames decoded from one datagram (a GCS sends one or a few)
MAX_BAD = 4       # failed frame candidates in one datagram before the rest is dropped


@dataclass(frozen=True, slots=True)
class WireSpec:
    size: int        # full payload size (with extensions)
    crc_extra: bytes  # one byte


#: every message of the common dialect: id -> wire size and CRC_EXTRA
WIRE: dict[int, WireSpec] = {
    mid: WireSpec(cls.unpacker.size, bytes((cls.crc_extra,)))
    for mid, cls in _dialect.mavlink_map.items()
}

_HDR = struct.Struct("<BBBBBBBHB")  # magic len incompat compat seq sys comp msgid(lo16) msgid(hi8)


# ---------------------------------------------------------------- encoder
class Encoder:
    """Packs messages for one link (own sequence numbers), signed when a key is given.

    ``key``: ``None``, a 32-byte key, or the process's shared
    :class:`~rlpilot.link.signing.Signing` (one clock for all its links)."""

    def __init__(self, system: int, component: int, key: "bytes | Signing | None" = None,
                 link_id: int = 0):
        self.system = system & 0xFF
        self.component = component & 0xFF
        self.signing = Signing.of(key)
        self.link_id = link_id & 0xFF
        self.seq = 0
        self.text_id = 0  # the last chunked STATUSTEXT's id

    @property
    def key(self) -> bytes | None:
        return None if self.signing is None else self.signing.key

    def frame(self, msg_id: int, payload: bytes) -> bytes:
        """One MAVLink 2 frame: header, payload (trailing zeros cut), CRC, signature."""
        spec = WIRE[msg_id]
        p = payload.rstrip(b"\x00") or b"\x00"
        signing = self.signing
        hdr = _HDR.pack(MAGIC_V2, len(p), 1 if signing is not None else 0, 0, self.seq, self.system,
                        self.component, msg_id & 0xFFFF, msg_id >> 16)
        body = hdr + p
        crc = mcrf4xx(spec.crc_extra, mcrf4xx(body[1:]))
        out = body + crc.to_bytes(2, "little")
        if signing is not None:
            out += signing.sign(out, self.link_id)
        self.seq = (self.seq + 1) & 0xFF
        return out

    # -- messages of the contract
    def heartbeat(self, type_: int, autopilot: int, base_mode: int = 0, custom_mode: int = 0,
                  system_status: int = M.MAV_STATE_ACTIVE) -> bytes:
        return self.frame(M.MSG_HEARTBEAT, P.HEARTBEAT.pack(custom_mode & 0xFFFFFFFF, type_, autopilot,
                                                            base_mode, system_status, 3))

    def attitude(self, time_boot_ms: int, pitch: float, pitchspeed: float, roll: float = 0.0, yaw: float = 0.0,
                 rollspeed: float = 0.0, yawspeed: float = 0.0) -> bytes:
        return self.frame(M.MSG_ATTITUDE, P.ATTITUDE.pack(int(time_boot_ms) & 0xFFFFFFFF, roll, pitch, yaw,
                                                          rollspeed, pitchspeed, yawspeed))

    def servo_output_raw(self, time_usec: int, servo2_raw: int, servo3_raw: int = 0, servo1_raw: int = 0,
                         servo4_raw: int = 0) -> bytes:
        return self.frame(M.MSG_SERVO_OUTPUT_RAW, P.SERVO_OUTPUT_RAW.pack(
            int(time_usec) % M.FRAME_ECHO_MODULO, int(servo1_raw), int(servo2_raw), int(servo3_raw),
            int(servo4_raw), 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))

    def global_position_int(self, time_boot_ms: int, lat_deg: float, lon_deg: float, alt_m: float,
                            relative_alt_m: float, vn_m_s: float, ve_m_s: float, vd_m_s: float,
                            heading_rad: float) -> bytes:
        """GLOBAL_POSITION_INT (#33): degE7, mm, cm/s (clamped to int16), heading cdeg 0..35999."""
        cms, r = (lambda v: max(-32767, min(32767, round(v * 100.0)))), round
        return self.frame(M.MSG_GLOBAL_POSITION_INT, P.GLOBAL_POSITION_INT.pack(
            int(time_boot_ms) & 0xFFFFFFFF, r(lat_deg * 1e7), r(lon_deg * 1e7), r(alt_m * 1e3), r(relative_alt_m * 1e3),
            cms(vn_m_s), cms(ve_m_s), cms(vd_m_s), r(math.degrees(heading_rad) * 100.0) % 36000))

    def attitude_target(self, time_boot_ms: int, q, type_mask: int = M.PITCH_ONLY_MASK) -> bytes:
        return self.frame(M.MSG_ATTITUDE_TARGET, P.ATTITUDE_TARGET.pack(
            int(time_boot_ms) & 0xFFFFFFFF, *q, 0.0, 0.0, 0.0, 0.0, type_mask))

    def set_attitude_target(self, q, target_system: int = M.AUTOPILOT_SYSTEM,
                            target_component: int = M.AUTOPILOT_COMPONENT,
                            type_mask: int = M.PITCH_ONLY_MASK, time_boot_ms: int = 0,
                            thrust: float = 0.0) -> bytes:
        return self.frame(M.MSG_SET_ATTITUDE_TARGET, P.SET_ATTITUDE_TARGET.pack(
            int(time_boot_ms) & 0xFFFFFFFF, *q, 0.0, 0.0, 0.0, thrust, target_system, target_component,
            type_mask))

    def statustext(self, text: str, severity: str | int = "info") -> bytes:
        """One STATUSTEXT frame, or for a text over 50 bytes its MAVLink 2 chunks (one id != 0,
        chunk_seq 0.., the last shorter than 50 bytes: NUL-terminated), at most
        ``STATUSTEXT_MAX_CHUNKS`` (the text cut there). Chunks are ASCII (anything else a
        ``?``): a chunk is 50 bytes and 50 characters, as receivers count (MAVProxy)."""
        sev = M.SEVERITY[severity] if isinstance(severity, str) else int(severity)
        raw, n = text.encode("utf-8", "replace"), M.STATUSTEXT_LEN
        if len(raw) <= n:
            return self.frame(M.MSG_STATUSTEXT, P.STATUSTEXT.pack(sev, raw, 0, 0))
        raw = text.encode("ascii", "replace")[:n * M.STATUSTEXT_MAX_CHUNKS - 1]
        self.text_id = self.text_id % 0xFFFF + 1
        return b"".join(self.frame(M.MSG_STATUSTEXT, P.STATUSTEXT.pack(sev, raw[k * n:(k + 1) * n], self.text_id, k))
                        for k in range(len(raw) // n + 1))

    def named_value_int(self, name: str, value: int, time_boot_ms: int = 0) -> bytes:
        raw = name.encode("ascii", "replace")[:10]
        return self.frame(M.MSG_NAMED_VALUE_INT, P.NAMED_VALUE_INT.pack(time_boot_ms & 0xFFFFFFFF, int(value), raw))

    def model(self, model_id: int, time_boot_ms: int = 0) -> bytes:
        """The simulator link's model announcement (NAMED_VALUE_INT ``RLP_MODEL``): the
        model's id (``rlpilot.models.Model.model_id``)."""
        return self.named_value_int(M.MODEL_VALUE_NAME, model_id, time_boot_ms)

    def command_long(self, command: int, params=(0.0,) * 7, target_system: int = M.AUTOPILOT_SYSTEM,
                     target_component: int = M.AUTOPILOT_COMPONENT, confirmation: int = 0) -> bytes:
        p = tuple(float(v) for v in params) + (0.0,) * (7 - len(params))
        return self.frame(M.MSG_COMMAND_LONG, P.COMMAND_LONG.pack(*p[:7], command, target_system,
                                                                  target_component, confirmation))

    def command_int(self, command: int, params=(0.0,) * 7, target_system: int = M.AUTOPILOT_SYSTEM,
                    target_component: int = M.AUTOPILOT_COMPONENT, frame: int = 0) -> bytes:
        p = tuple(float(v) for v in params) + (0.0,) * (7 - len(params))
        return self.frame(M.MSG_COMMAND_INT, P.COMMAND_INT.pack(*p[:4], int(p[4]), int(p[5]), p[6], command,
                                                                target_system, target_component, frame, 0, 0))

    def command_ack(self, command: int, result: int, target_system: int = 0,
                    target_component: int = 0) -> bytes:
        return self.frame(M.MSG_COMMAND_ACK, P.COMMAND_ACK.pack(command, result, 0, 0, target_system,
                                                                target_component))

    def set_mode(self, custom_mode: int, base_mode: int = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                 target_system: int = M.AUTOPILOT_SYSTEM) -> bytes:
        return self.frame(M.MSG_SET_MODE, P.SET_MODE.pack(custom_mode, target_system, base_mode))

    def param_request_list(self, target_system: int = M.AUTOPILOT_SYSTEM,
                           target_component: int = M.AUTOPILOT_COMPONENT) -> bytes:
        return self.frame(M.MSG_PARAM_REQUEST_LIST, P.PARAM_REQUEST_LIST.pack(target_system, target_component))

    def param_request_read(self, name: str = "", index: int = -1, target_system: int = M.AUTOPILOT_SYSTEM,
                           target_component: int = M.AUTOPILOT_COMPONENT) -> bytes:
        return self.frame(M.MSG_PARAM_REQUEST_READ, P.PARAM_REQUEST_READ.pack(
            index, target_system, target_component, P.param_id(name)))

    def param_set(self, name: str, value: float, target_system: int = M.AUTOPILOT_SYSTEM,
                  target_component: int = M.AUTOPILOT_COMPONENT) -> bytes:
        return self.frame(M.MSG_PARAM_SET, P.PARAM_SET.pack(value, target_system, target_component,
                                                            P.param_id(name), M.MAV_PARAM_TYPE_REAL32))

    def param_value(self, name: str, value: float, index: int, count: int) -> bytes:
        return self.frame(M.MSG_PARAM_VALUE, P.PARAM_VALUE.pack(value, count, index, P.param_id(name),
                                                                M.MAV_PARAM_TYPE_REAL32))

    def param_error(self, name: str, index: int, error: int, target_system: int = 0,
                    target_component: int = 0) -> bytes:
        """PARAM_ERROR (#345): why a PARAM_SET was refused (``error`` a MAV_PARAM_ERROR)."""
        return self.frame(M.MSG_PARAM_ERROR, struct.pack("<hBB16sB", index, target_system, target_component,
                                                         P.param_id(name), error))

    def rc_channels_override(self, channels, target_system: int = M.AUTOPILOT_SYSTEM,
                             target_component: int = M.AUTOPILOT_COMPONENT) -> bytes:
        ch = [int(v) for v in channels] + [0] * (18 - len(channels))
        return self.frame(M.MSG_RC_CHANNELS_OVERRIDE, P.RC_CHANNELS_OVERRIDE.pack(
            *ch[:8], target_system, target_component, *ch[8:18]))

    def manual_control(self, x: int, z: int = 0, y: int = 0, r: int = 0,
                       target: int = M.AUTOPILOT_SYSTEM) -> bytes:
        return self.frame(M.MSG_MANUAL_CONTROL, P.MANUAL_CONTROL.pack(
            x, y, z, r, 0, target, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))

    def vfr_hud(self, airspeed: float, groundspeed: float, heading: int, throttle: int, alt: float,
                climb: float) -> bytes:
        return self.frame(M.MSG_VFR_HUD, P.VFR_HUD.pack(airspeed, groundspeed, alt, climb, heading, throttle))

    def sys_status(self, sensors: int, load: int, drop_rate_comm: int = 0, errors_comm: int = 0,
                   health: int | None = None, enabled: int | None = None) -> bytes:
        """``sensors`` present; ``enabled`` and ``health`` (default: all of them)."""
        h = sensors if health is None else health
        on = sensors if enabled is None else enabled
        return self.frame(M.MSG_SYS_STATUS, P.SYS_STATUS.pack(
            sensors, on, h, load, 0, -1, drop_rate_comm, errors_comm, 0, 0, 0, 0, -1, 0, 0, 0))

    def autopilot_version(self, capabilities: int, flight_sw_version: int, uid: int = 0) -> bytes:
        return self.frame(M.MSG_AUTOPILOT_VERSION, P.AUTOPILOT_VERSION.pack(
            capabilities, uid, flight_sw_version, 0, 0, 0, 0, 0, bytes(8), bytes(8), bytes(8), bytes(18)))


# ---------------------------------------------------------------- decoder
@dataclass
class RxCounters:
    """What a port received; everything but ``messages`` was dropped."""

    datagrams: int = 0
    messages: int = 0          # valid frames handed to the caller
    bad_datagrams: int = 0     # datagrams with anything undecodable in them
    garbage: int = 0           # runs of bytes that are not a MAVLink frame
    truncated: int = 0         # a frame cut short by the end of the datagram
    bad_crc: int = 0           # wrong CRC, impossible length or header flags
    unknown: int = 0           # valid framing, message id not in the common dialect
    mavlink1: int = 0          # a MAVLink 1 frame on a link that takes MAVLink 2 only
    spoofed: int = 0           # a frame claiming this process's own system/component
    excess: int = 0            # datagrams cut short: too many frames or failed candidates
    unsigned: int = 0          # unsigned frame while a key is set
    bad_signature: int = 0     # signed with another key (or corrupted)
    replayed: int = 0          # timestamp not newer than the last one of its stream

    @property
    def dropped(self) -> int:
        return (self.garbage + self.truncated + self.bad_crc + self.unknown + self.mavlink1
                + self.spoofed + self.unsigned + self.bad_signature + self.replayed)

    def as_dict(self) -> dict[str, int]:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["dropped"] = self.dropped
        return d


def _next_magic(data: bytes, start: int) -> int:
    a = data.find(b"\xfd", start)
    b = data.find(b"\xfe", start)
    if a < 0:
        return b if b >= 0 else len(data)
    if b < 0:
        return a
    return a if a < b else b


class Decoder:
    """Turns datagrams into :class:`~rlpilot.link.messages.Message` objects; drops and
    counts everything else (see the module docstring for the checks and bounds)."""

    def __init__(self, key: "bytes | Signing | None" = None, encoder: Encoder | None = None, *,
                 v1: bool = True, own: tuple[int, int] | None = None, max_frames: int = MAX_FRAMES,
                 max_bad: int = MAX_BAD):
        shared = encoder.signing if encoder is not None else None
        if key is None or isinstance(key, Signing):
            self.signing = key
        elif shared is not None and shared.key == bytes(key):
            self.signing = shared  # the encoder's clock follows what this decoder accepts
        else:
            self.signing = Signing(key)
        self.v1 = v1
        self.own = own
        self.max_frames = max_frames
        self.max_bad = max_bad
        self.counters = RxCounters()

    @property
    def key(self) -> bytes | None:
        return None if self.signing is None else self.signing.key

    def decode(self, data: bytes) -> list[Message]:
        c = self.counters
        c.datagrams += 1
        out: list[Message] = []
        if type(data) is not bytes:
            data = bytes(data)
        n = len(data)
        if n == 0:
            c.garbage += 1
            c.bad_datagrams += 1
            return out
        i = 0
        bad = 0
        frames = 0
        max_frames, max_bad = self.max_frames, self.max_bad
        while i < n:
            b = data[i]
            if b != MAGIC_V2 and b != MAGIC_V1:
                c.garbage += 1
                bad += 1
                i = _next_magic(data, i + 1)
                continue
            if frames >= max_frames or bad > max_bad:
                c.excess += 1
                bad += 1
                break
            if b == MAGIC_V2:
                if n - i < 12:
                    c.truncated += 1
                    bad += 1
                    break
                plen = data[i + 1]
                flags = data[i + 2]
                signed = flags == 1
                flen = 12 + plen + (13 if signed else 0)
                msg_id = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
                hlen, ids = 10, i + 5
                ok = plen > 0 and flags <= 1
            else:
                if n - i < 8:
                    c.truncated += 1
                    bad += 1
                    break
                plen = data[i + 1]
                signed = False
                flen = 8 + plen
                msg_id = data[i + 5]
                hlen, ids = 6, i + 3
                ok = True
            spec = WIRE.get(msg_id) if ok else None
            if spec is None or plen > spec.size:
                if ok and spec is None and i + flen <= n:
                    c.unknown += 1   # well framed, id unknown: skip the whole frame
                    frames += 1
                    i += flen
                    continue
                c.bad_crc += 1
                bad += 1
                i = _next_magic(data, i + 1)
                continue
            if i + flen > n:
                c.truncated += 1
                bad += 1
                i = _next_magic(data, i + 1)
                continue
            end = i + hlen + plen
            crc = mcrf4xx(spec.crc_extra, mcrf4xx(data[i + 1:end]))
            if data[end] != (crc & 0xFF) or data[end + 1] != (crc >> 8):
                c.bad_crc += 1
                bad += 1
                i = _next_magic(data, i + 1)
                continue
            frames += 1
            start, i = i, i + flen
            if b == MAGIC_V1 and not self.v1:
                c.mavlink1 += 1
                bad += 1
                continue
            src_sys, src_comp = data[ids], data[ids + 1]
            if self.own is not None and (src_sys, src_comp) == self.own:
                c.spoofed += 1
                bad += 1
                continue
            signing = self.signing
            if signing is not None:  # a frame refused by signing is a failed candidate too
                if not signed:
                    c.unsigned += 1
                    bad += 1
                    continue
                why = signing.check(data[start:i], src_sys, src_comp)
                if why is not None:
                    if why == BAD_SIGNATURE:
                        c.bad_signature += 1
                    elif why == REPLAYED:
                        c.replayed += 1
                    bad += 1
                    continue
            payload = data[start + hlen:end]
            if plen < spec.size:
                payload += bytes(spec.size - plen)
            conv = CONVERT.get(msg_id)
            out.append(conv(payload, src_sys, src_comp, signed) if conv is not None
                       else Other(src_sys, src_comp, signed, msg_id))
        if bad:
            c.bad_datagrams += 1
        c.messages += len(out)
        return out
