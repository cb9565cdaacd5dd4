"""MAVLink 2 encode/decode for the rlpilot wire contract (see ``rlpilot/link/README.md``).

This module (with the rest of :mod:`rlpilot.link`) is the only place that imports
pymavlink. Everything else sees plain Python objects: the message classes below, with
SI fields as MAVLink defines them (rad, rad/s, ms, µs) and the sender's ids.

Decoding works datagram by datagram: a datagram may hold several frames, and anything
that is not a whole valid frame (garbage, a truncated frame, a wrong CRC, an unknown
message id, an unsigned or wrongly signed or replayed frame when a key is set) is
dropped and counted in :class:`RxCounters`. Decoding never raises.

Signing (MAVLink 2, as MAVProxy's ``signing setup``): the key is SHA-256 of the
passphrase's UTF-8 bytes; outgoing frames carry a 48-bit timestamp in 10 µs units since
2015-01-01 that never goes backwards; incoming frames are accepted only with a valid
signature and a timestamp greater than the last one seen on their stream
(link id, system, component). The signature is checked before the timestamp is
recorded, so a forged frame cannot block a genuine stream.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import time
from dataclasses import dataclass, fields
from pathlib import Path

from pymavlink.dialects.v20 import common as _mav

# ---------------------------------------------------------------- contract constants
AUTOPILOT_SYSTEM = 1
AUTOPILOT_COMPONENT = 1  # MAV_COMP_ID_AUTOPILOT1
SIM_SYSTEM = 1
SIM_COMPONENT = 25  # MAV_COMP_ID_USER1: "a component id other than 1"
GCS_SYSTEM = 255
GCS_COMPONENT = 190  # MAV_COMP_ID_MISSIONPLANNER

MAV_TYPE_FIXED_WING = _mav.MAV_TYPE_FIXED_WING
MAV_TYPE_GCS = _mav.MAV_TYPE_GCS
MAV_TYPE_GENERIC = _mav.MAV_TYPE_GENERIC
MAV_AUTOPILOT_GENERIC = _mav.MAV_AUTOPILOT_GENERIC
MAV_AUTOPILOT_INVALID = _mav.MAV_AUTOPILOT_INVALID
MAV_STATE_STANDBY = _mav.MAV_STATE_STANDBY
MAV_STATE_ACTIVE = _mav.MAV_STATE_ACTIVE
MAV_STATE_CRITICAL = _mav.MAV_STATE_CRITICAL
MAV_MODE_FLAG_SAFETY_ARMED = _mav.MAV_MODE_FLAG_SAFETY_ARMED
MAV_MODE_FLAG_STABILIZE_ENABLED = _mav.MAV_MODE_FLAG_STABILIZE_ENABLED
MAV_MODE_FLAG_GUIDED_ENABLED = _mav.MAV_MODE_FLAG_GUIDED_ENABLED
MAV_RESULT_UNSUPPORTED = _mav.MAV_RESULT_UNSUPPORTED

SEVERITY = {
    "emergency": _mav.MAV_SEVERITY_EMERGENCY,
    "alert": _mav.MAV_SEVERITY_ALERT,
    "critical": _mav.MAV_SEVERITY_CRITICAL,
    "error": _mav.MAV_SEVERITY_ERROR,
    "warning": _mav.MAV_SEVERITY_WARNING,
    "notice": _mav.MAV_SEVERITY_NOTICE,
    "info": _mav.MAV_SEVERITY_INFO,
    "debug": _mav.MAV_SEVERITY_DEBUG,
}
SEVERITY_NAME = {v: k for k, v in SEVERITY.items()}

# SET_ATTITUDE_TARGET / ATTITUDE_TARGET type_mask bits
IGNORE_ROLL_RATE = 1
IGNORE_PITCH_RATE = 2
IGNORE_YAW_RATE = 4
IGNORE_THROTTLE = 64
IGNORE_ATTITUDE = 128
#: what a GCS sends and the autopilot answers with: attitude only
PITCH_ONLY_MASK = IGNORE_ROLL_RATE | IGNORE_PITCH_RATE | IGNORE_YAW_RATE | IGNORE_THROTTLE

MSG_HEARTBEAT = 0
MSG_ATTITUDE = 30
MSG_SERVO_OUTPUT_RAW = 36
MSG_COMMAND_LONG = 76
MSG_SET_ATTITUDE_TARGET = 82
MSG_ATTITUDE_TARGET = 83
MSG_STATUSTEXT = 253

STATUSTEXT_LEN = 50
FRAME_ECHO_MODULO = 1 << 32
SIGNING_EPOCH_S = 1420070400  # 2015-01-01 UTC
_NEW_STREAM_MAX_AGE = 6_000_000  # 60 s in 10 µs units (MAVLink signing spec)


class LinkError(Exception):
    """A link that cannot be opened or configured (bad URL, port in use, bad key file).

    The message is one line saying what was expected and what came."""


# ---------------------------------------------------------------- messages (ours, not pymavlink's)
@dataclass(slots=True)
class Message:
    """Common header of a decoded message: sender ids and whether it was signed."""

    src_system: int = 0
    src_component: int = 0
    signed: bool = False


@dataclass(slots=True)
class Heartbeat(Message):
    type: int = 0
    autopilot: int = 0
    base_mode: int = 0
    custom_mode: int = 0
    system_status: int = 0


@dataclass(slots=True)
class Attitude(Message):
    time_boot_ms: int = 0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    rollspeed: float = 0.0
    pitchspeed: float = 0.0
    yawspeed: float = 0.0


@dataclass(slots=True)
class ServoOutputRaw(Message):
    time_usec: int = 0
    port: int = 0
    servo2_raw: int = 0


@dataclass(slots=True)
class SetAttitudeTarget(Message):
    time_boot_ms: int = 0
    target_system: int = 0
    target_component: int = 0
    type_mask: int = 0
    q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    thrust: float = 0.0


@dataclass(slots=True)
class AttitudeTarget(Message):
    time_boot_ms: int = 0
    type_mask: int = 0
    q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


@dataclass(slots=True)
class StatusText(Message):
    severity: int = 0
    text: str = ""


@dataclass(slots=True)
class CommandLong(Message):
    target_system: int = 0
    target_component: int = 0
    command: int = 0


@dataclass(slots=True)
class Other(Message):
    """A valid message the contract does not use (kept so callers can count it)."""

    msg_id: int = 0
    name: str = ""


# ---------------------------------------------------------------- pitch <-> quaternion
def pitch_to_quaternion(theta_rad: float) -> tuple[float, float, float, float]:
    """[w, x, y, z] of a pure pitch rotation (roll = yaw = 0)."""
    h = 0.5 * theta_rad
    return (math.cos(h), 0.0, math.sin(h), 0.0)


def quaternion_pitch(q) -> float:
    """Euler pitch [rad] of a unit quaternion [w, x, y, z] (ZYX convention)."""
    w, x, y, z = q
    s = 2.0 * (w * y - x * z)
    return math.asin(min(1.0, max(-1.0, s)))


# ---------------------------------------------------------------- PWM <-> elevator
@dataclass(frozen=True)
class PwmMap:
    """Elevator PWM on servo channel 2: 1100 µs = -15°, 1500 µs = 0°, 1900 µs = +15°.

    ``min_us``/``trim_us``/``max_us`` and ``reversed`` are configurable; each half of the
    range maps linearly onto ±``limit_deg``. Positive elevator = trailing edge down.
    """

    min_us: int = 1100
    trim_us: int = 1500
    max_us: int = 1900
    limit_deg: float = 15.0
    reversed: bool = False

    def __post_init__(self) -> None:
        if not (self.min_us < self.trim_us < self.max_us):
            raise ValueError(f"expected PWM min < trim < max, got {self.min_us}/{self.trim_us}/{self.max_us}")
        if not (self.limit_deg > 0):
            raise ValueError(f"expected a PWM limit > 0 deg, got {self.limit_deg!r}")

    def to_us(self, elevator_rad: float) -> float:
        """Unrounded PWM [µs] for an elevator deflection (clamped to the PWM range)."""
        d = math.degrees(elevator_rad) / self.limit_deg
        if self.reversed:
            d = -d
        us = self.trim_us + d * ((self.max_us - self.trim_us) if d >= 0 else (self.trim_us - self.min_us))
        return min(max(us, self.min_us), self.max_us)

    def to_pwm(self, elevator_rad: float) -> int:
        return int(round(self.to_us(elevator_rad)))

    def to_rad(self, pwm: float) -> tuple[float, bool]:
        """(elevator [rad], clamped?) for a PWM value; out-of-range PWM is clamped."""
        clamped = not (self.min_us <= pwm <= self.max_us)
        p = min(max(pwm, self.min_us), self.max_us)
        if p >= self.trim_us:
            d = (p - self.trim_us) / (self.max_us - self.trim_us)
        else:
            d = (p - self.trim_us) / (self.trim_us - self.min_us)
        if self.reversed:
            d = -d
        return math.radians(d * self.limit_deg), clamped


class PwmQuantizer:
    """Rounds PWM to whole microseconds with error feedback (first-order noise shaping).

    Plain rounding leaves a static elevator error of up to 0.5 µs = 0.019°, i.e. a pitch
    error up to ~0.045° on the nominal plant. Carrying the rounding residual into the
    next frame makes the mean PWM equal the command; the ±1 µs dither at 25 Hz is far
    above the short-period mode and invisible in pitch.
    """

    def __init__(self, pwm_map: PwmMap, error_feedback: bool = True):
        self.map = pwm_map
        self.error_feedback = error_feedback
        self.residual = 0.0

    def reset(self) -> None:
        self.residual = 0.0

    def __call__(self, elevator_rad: float) -> int:
        us = self.map.to_us(elevator_rad)
        if not self.error_feedback:
            return int(round(us))
        target = us + self.residual
        pwm = int(round(target))
        pwm = min(max(pwm, self.map.min_us), self.map.max_us)
        self.residual = min(max(target - pwm, -1.0), 1.0)
        return pwm


# ---------------------------------------------------------------- signing
def load_signing_key(path: str | Path) -> bytes:
    """Key = SHA-256 of the passphrase on the file's first line (whitespace stripped)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LinkError(f"expected a signing key file, got no file at {str(p)!r}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LinkError(f"cannot read signing key file {str(p)!r}: {exc}") from None
    lines = text.splitlines()
    phrase = lines[0].strip() if lines else ""
    if not phrase:
        raise LinkError(f"expected a passphrase on the first line of {str(p)!r}, got an empty line")
    return passphrase_key(phrase)


def passphrase_key(passphrase: str) -> bytes:
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def signing_now() -> int:
    """The current signing timestamp (10 µs units since 2015-01-01)."""
    return int((max(time.time(), SIGNING_EPOCH_S) - SIGNING_EPOCH_S) * 100_000)


# ---------------------------------------------------------------- encoder
class _Sink:
    def write(self, data: bytes) -> None:  # pymavlink wants a file; we never use it
        pass


class Encoder:
    """Packs messages for one link (own sequence numbers), signed when a key is given."""

    def __init__(self, system: int, component: int, key: bytes | None = None, link_id: int = 0):
        self._mav = _mav.MAVLink(_Sink(), system, component)
        self.key = key
        if key is not None:
            s = self._mav.signing
            s.secret_key = key
            s.sign_outgoing = True
            s.link_id = link_id & 0xFF
            s.timestamp = signing_now()

    def pack(self, msg) -> bytes:
        mav = self._mav
        if self.key is not None:
            now = signing_now()
            if now > mav.signing.timestamp:
                mav.signing.timestamp = now
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        return buf

    def observe_timestamp(self, ts: int) -> None:
        """Keep our signing clock at least at the newest accepted incoming timestamp."""
        if self.key is not None and ts > self._mav.signing.timestamp:
            self._mav.signing.timestamp = ts

    # -- messages of the contract
    def heartbeat(self, type_: int, autopilot: int, base_mode: int = 0, custom_mode: int = 0,
                  system_status: int = MAV_STATE_ACTIVE) -> bytes:
        return self.pack(_mav.MAVLink_heartbeat_message(type_, autopilot, base_mode, custom_mode,
                                                        system_status, 3))

    def attitude(self, time_boot_ms: int, pitch: float, pitchspeed: float) -> bytes:
        return self.pack(_mav.MAVLink_attitude_message(int(time_boot_ms) & 0xFFFFFFFF, 0.0, pitch, 0.0,
                                                       0.0, pitchspeed, 0.0))

    def servo_output_raw(self, time_usec: int, servo2_raw: int) -> bytes:
        return self.pack(_mav.MAVLink_servo_output_raw_message(
            int(time_usec) % FRAME_ECHO_MODULO, 0, 0, int(servo2_raw), 0, 0, 0, 0, 0, 0))

    def attitude_target(self, time_boot_ms: int, q, type_mask: int = PITCH_ONLY_MASK) -> bytes:
        return self.pack(_mav.MAVLink_attitude_target_message(
            int(time_boot_ms) & 0xFFFFFFFF, type_mask, list(q), 0.0, 0.0, 0.0, 0.0))

    def set_attitude_target(self, q, target_system: int = AUTOPILOT_SYSTEM,
                            target_component: int = AUTOPILOT_COMPONENT,
                            type_mask: int = PITCH_ONLY_MASK, time_boot_ms: int = 0,
                            thrust: float = 0.0) -> bytes:
        return self.pack(_mav.MAVLink_set_attitude_target_message(
            int(time_boot_ms) & 0xFFFFFFFF, target_system, target_component, type_mask, list(q),
            0.0, 0.0, 0.0, thrust))

    def statustext(self, text: str, severity: str | int = "info") -> bytes:
        sev = SEVERITY[severity] if isinstance(severity, str) else int(severity)
        raw = text.encode("utf-8", "replace")[:STATUSTEXT_LEN]
        return self.pack(_mav.MAVLink_statustext_message(sev, raw))

    def command_ack(self, command: int, result: int, target_system: int = 0,
                    target_component: int = 0) -> bytes:
        return self.pack(_mav.MAVLink_command_ack_message(command, result, 0, 0, target_system,
                                                          target_component))


# ---------------------------------------------------------------- decoder
@dataclass
class RxCounters:
    """What a port received; everything but ``messages`` was dropped."""

    datagrams: int = 0
    messages: int = 0          # valid frames handed to the caller
    bad_datagrams: int = 0     # datagrams with anything undecodable in them
    garbage: int = 0           # runs of bytes that are not a MAVLink frame
    truncated: int = 0         # a frame cut short by the end of the datagram
    bad_crc: int = 0           # wrong CRC / undecodable payload
    unknown: int = 0           # valid framing, message id not in the common dialect
    unsigned: int = 0          # unsigned frame while a key is set
    bad_signature: int = 0     # signed with another key (or corrupted)
    replayed: int = 0          # timestamp not newer than the last one of its stream

    @property
    def dropped(self) -> int:
        return (self.garbage + self.truncated + self.bad_crc + self.unknown + self.unsigned
                + self.bad_signature + self.replayed)

    def as_dict(self) -> dict[str, int]:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["dropped"] = self.dropped
        return d


_V2, _V1 = 0xFD, 0xFE


class Decoder:
    """Turns datagrams into :class:`Message` objects; drops and counts everything else."""

    def __init__(self, key: bytes | None = None, encoder: Encoder | None = None):
        self._mav = _mav.MAVLink(None)  # no key here: signatures are checked below
        self.key = key
        self.encoder = encoder  # its signing clock follows accepted timestamps
        self.counters = RxCounters()
        self._streams: dict[tuple[int, int, int], int] = {}

    def decode(self, data: bytes) -> list[Message]:
        c = self.counters
        c.datagrams += 1
        out: list[Message] = []
        n = len(data)
        i = 0
        bad = n == 0
        if bad:
            c.garbage += 1
        while i < n:
            b = data[i]
            if b == _V2:
                if n - i < 12:
                    c.truncated += 1
                    bad = True
                    break
                flen = 12 + data[i + 1] + (13 if data[i + 2] & 0x01 else 0)
            elif b == _V1:
                if n - i < 8:
                    c.truncated += 1
                    bad = True
                    break
                flen = 8 + data[i + 1]
            else:
                j = _next_magic(data, i + 1)
                c.garbage += 1
                bad = True
                i = j
                continue
            if i + flen > n:
                c.truncated += 1
                bad = True
                break
            frame = data[i:i + flen]
            try:
                m = self._mav.decode(bytearray(frame))
            except Exception:  # wrong CRC, bad length, bad payload: resynchronise one byte on
                c.bad_crc += 1
                bad = True
                i = _next_magic(data, i + 1)
                continue
            i += flen
            msg = self._accept(m, frame, b == _V2)
            if msg is not None:
                out.append(msg)
        if bad:
            c.bad_datagrams += 1
        c.messages += len(out)
        return out

    def _accept(self, m, frame: bytes, v2: bool) -> Message | None:
        c = self.counters
        msg_id = m.get_msgId()
        if msg_id < 0:  # MAVLink_unknown
            c.unknown += 1
            return None
        hdr = m.get_header()
        src_sys, src_comp = hdr.srcSystem, hdr.srcComponent
        signed = v2 and bool(hdr.incompat_flags & 0x01)
        if self.key is not None:
            if not signed:
                c.unsigned += 1
                return None
            expect = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
            if not hmac.compare_digest(expect, frame[-6:]):
                c.bad_signature += 1
                return None
            link_id = frame[-13]
            ts = int.from_bytes(frame[-12:-6], "little")
            stream = (link_id, src_sys, src_comp)
            last = self._streams.get(stream)
            if last is not None:
                if ts <= last:
                    c.replayed += 1
                    return None
            elif ts + _NEW_STREAM_MAX_AGE < signing_now():
                c.replayed += 1
                return None
            self._streams[stream] = ts
            if self.encoder is not None:
                self.encoder.observe_timestamp(ts)
        return _convert(m, msg_id, src_sys, src_comp, signed)


def _next_magic(data: bytes, start: int) -> int:
    a = data.find(b"\xfd", start)
    b = data.find(b"\xfe", start)
    if a < 0:
        return b if b >= 0 else len(data)
    if b < 0:
        return a
    return min(a, b)


def _convert(m, msg_id: int, s: int, c: int, signed: bool) -> Message:
    if msg_id == MSG_ATTITUDE:
        return Attitude(s, c, signed, m.time_boot_ms, m.roll, m.pitch, m.yaw,
                        m.rollspeed, m.pitchspeed, m.yawspeed)
    if msg_id == MSG_SERVO_OUTPUT_RAW:
        return ServoOutputRaw(s, c, signed, m.time_usec, m.port, m.servo2_raw)
    if msg_id == MSG_HEARTBEAT:
        return Heartbeat(s, c, signed, m.type, m.autopilot, m.base_mode, m.custom_mode, m.system_status)
    if msg_id == MSG_SET_ATTITUDE_TARGET:
        return SetAttitudeTarget(s, c, signed, m.time_boot_ms, m.target_system, m.target_component,
                                 m.type_mask, tuple(float(v) for v in m.q), float(m.thrust))
    if msg_id == MSG_ATTITUDE_TARGET:
        return AttitudeTarget(s, c, signed, m.time_boot_ms, m.type_mask, tuple(float(v) for v in m.q))
    if msg_id == MSG_STATUSTEXT:
        text = m.text
        if isinstance(text, (bytes, bytearray)):
            text = bytes(text).split(b"\x00", 1)[0].decode("utf-8", "replace")
        return StatusText(s, c, signed, m.severity, str(text))
    if msg_id == MSG_COMMAND_LONG:
        return CommandLong(s, c, signed, m.target_system, m.target_component, m.command)
    return Other(s, c, signed, msg_id, m.get_type())


