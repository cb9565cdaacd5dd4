"""The messages of rlpilot's wire contract as plain Python objects, and its constants.

Everything outside :mod:`rlpilot.link` sees these dataclasses (SI fields as MAVLink
defines them: rad, rad/s, ms, µs, plus the sender's ids), never pymavlink's classes.
The numeric constants are MAVLink's own (common dialect); the contract's choices
(who is which system/component) are at the top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

# ---------------------------------------------------------------- who is who
AUTOPILOT_SYSTEM = 1
AUTOPILOT_COMPONENT = 1  # MAV_COMP_ID_AUTOPILOT1
SIM_SYSTEM = 1
SIM_COMPONENT = 25  # MAV_COMP_ID_USER1: "a component id other than 1"
GCS_SYSTEM = 255
GCS_COMPONENT = 190  # MAV_COMP_ID_MISSIONPLANNER

# ---------------------------------------------------------------- MAVLink enums used here
MAV_TYPE_GENERIC = 0
MAV_TYPE_FIXED_WING = 1
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_GENERIC = 0
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_PARAM_TYPE_REAL32 = 9
MAV_PARAM_ERROR_DOES_NOT_EXIST = 1        # PARAM_ERROR.error (MAV_PARAM_ERROR)
MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE = 2
MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT = 2
MAV_PROTOCOL_CAPABILITY_COMMAND_INT = 8
MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET = 64
MAV_PROTOCOL_CAPABILITY_MAVLINK2 = 8192

# commands (COMMAND_LONG / COMMAND_INT)
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520

SEVERITY = {"emergency": 0, "alert": 1, "critical": 2, "error": 3, "warning": 4, "notice": 5,
            "info": 6, "debug": 7}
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
MSG_SYS_STATUS = 1
MSG_SET_MODE = 11
MSG_PARAM_REQUEST_READ = 20
MSG_PARAM_REQUEST_LIST = 21
MSG_PARAM_VALUE = 22
MSG_PARAM_SET = 23
MSG_ATTITUDE = 30
MSG_SERVO_OUTPUT_RAW = 36
MSG_MANUAL_CONTROL = 69
MSG_RC_CHANNELS_OVERRIDE = 70
MSG_VFR_HUD = 74
MSG_GLOBAL_POSITION_INT = 33
MSG_COMMAND_INT = 75
MSG_COMMAND_LONG = 76
MSG_COMMAND_ACK = 77
MSG_SET_ATTITUDE_TARGET = 82
MSG_ATTITUDE_TARGET = 83
MSG_AUTOPILOT_VERSION = 148
MSG_NAMED_VALUE_INT = 252
MSG_STATUSTEXT = 253
MSG_PARAM_ERROR = 345  # the answer to a refused PARAM_SET (sent, never decoded)
PARAM_ID_LEN = 16

STATUSTEXT_LEN = 50
STATUSTEXT_MAX_CHUNKS = 4  # a long text: at most 4 chunks of one id (199 bytes, the last NUL-terminated)
FRAME_ECHO_MODULO = 1 << 32


class LinkError(Exception):
    """A link that cannot be opened or configured (bad URL, port in use, bad key file).

    The message is one line saying what was expected and what came."""


# ---------------------------------------------------------------- messages
@dataclass(slots=True)
class Message:
    """Common header of a decoded message: sender ids, signed or not, MAVLink 2 or 1."""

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
    #: the payload as it came on the wire: a repeated frame must repeat it exactly
    raw: bytes = field(default=b"", repr=False)


@dataclass(slots=True)
class ServoOutputRaw(Message):
    time_usec: int = 0
    port: int = 0
    servo2_raw: int = 0
    servo3_raw: int = 0
    servo1_raw: int = 0
    servo4_raw: int = 0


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
    id: int = 0         # MAVLink 2: chunks of one long text share an id != 0 (0: a text of one frame)
    chunk_seq: int = 0  # the chunk's index from 0; a chunk shorter than 50 bytes is the last


@dataclass(slots=True)
class CommandLong(Message):
    target_system: int = 0
    target_component: int = 0
    command: int = 0
    params: tuple[float, ...] = (0.0,) * 7


@dataclass(slots=True)
class CommandAck(Message):
    command: int = 0
    result: int = 0


@dataclass(slots=True)
class CommandInt(Message):
    """COMMAND_INT: the same commands as COMMAND_LONG; ``params`` = param1..4, x, y, z
    (x and y as the integers they are on the wire)."""

    target_system: int = 0
    target_component: int = 0
    command: int = 0
    params: tuple[float, ...] = (0.0,) * 7
    frame: int = 0


@dataclass(slots=True)
class SetMode(Message):
    target_system: int = 0
    base_mode: int = 0
    custom_mode: int = 0


@dataclass(slots=True)
class ParamRequestList(Message):
    target_system: int = 0
    target_component: int = 0


@dataclass(slots=True)
class ParamRequestRead(Message):
    target_system: int = 0
    target_component: int = 0
    param_id: str = ""
    param_index: int = -1


@dataclass(slots=True)
class ParamSet(Message):
    target_system: int = 0
    target_component: int = 0
    param_id: str = ""
    param_value: float = 0.0
    param_type: int = MAV_PARAM_TYPE_REAL32


@dataclass(slots=True)
class ParamValue(Message):
    param_id: str = ""
    param_value: float = 0.0
    param_type: int = MAV_PARAM_TYPE_REAL32
    param_count: int = 0
    param_index: int = 0


@dataclass(slots=True)
class RcChannelsOverride(Message):
    target_system: int = 0
    target_component: int = 0
    #: channels 1..18 (0 / 65535 = no change, as MAVLink defines them)
    channels: tuple[int, ...] = (0,) * 18


@dataclass(slots=True)
class ManualControl(Message):
    target: int = 0
    x: int = 0        # pitch stick, -1000..1000 (positive: forward, nose down)
    y: int = 0
    z: int = 0        # throttle, 0..1000
    r: int = 0


@dataclass(slots=True)
class VfrHud(Message):
    airspeed: float = 0.0
    groundspeed: float = 0.0
    heading: int = 0
    throttle: int = 0
    alt: float = 0.0
    climb: float = 0.0
    #: the payload as it came on the wire (a repeated frame must repeat it too)
    raw: bytes = field(default=b"", repr=False)


@dataclass(slots=True)
class GlobalPositionInt(Message):
    """GLOBAL_POSITION_INT (#33) in SI: degrees, m, m/s (NED), heading [rad] (None: unknown)."""

    time_boot_ms: int = 0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    relative_alt_m: float = 0.0
    vn_m_s: float = 0.0
    ve_m_s: float = 0.0
    vd_m_s: float = 0.0
    heading_rad: float | None = None
    #: the payload as it came on the wire (a repeated frame must repeat it too)
    raw: bytes = field(default=b"", repr=False)


@dataclass(slots=True)
class SysStatus(Message):
    sensors_present: int = 0
    sensors_enabled: int = 0
    sensors_health: int = 0
    load: int = 0
    drop_rate_comm: int = 0
    errors_comm: int = 0


@dataclass(slots=True)
class AutopilotVersion(Message):
    capabilities: int = 0
    flight_sw_version: int = 0
    uid: int = 0


@dataclass(slots=True)
class NamedValueInt(Message):
    name: str = ""
    value: int = 0


#: the simulator link's model announcement (NAMED_VALUE_INT, both ways): its name; the value
#: is the model's id, ``rlpilot.models.get(name).model_id`` (rlpilot/link/README.md, "The model announced")
MODEL_VALUE_NAME = "RLP_MODEL"
#: the 6-DOF aircraft's announcement beside it (NAMED_VALUE_INT, both ways): the value is
#: CRC-32 of the aircraft's name as a signed int32 (rlpilot.sim.sixdof.fdm.aircraft_id)
AIRCRAFT_VALUE_NAME = "RLP_ACFT"


@dataclass(slots=True)
class Other(Message):
    """A valid message the contract does not use (kept so callers can count it)."""

    msg_id: int = 0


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


def euler_to_quaternion(roll_rad: float, pitch_rad: float, yaw_rad: float = 0.0) -> tuple[float, float, float, float]:
    """[w, x, y, z] of the ZYX Euler angles (yaw, then pitch, then roll); with roll = yaw = 0
    exactly :func:`pitch_to_quaternion`."""
    if roll_rad == 0.0 and yaw_rad == 0.0:
        return pitch_to_quaternion(pitch_rad)
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def quaternion_roll(q) -> float:
    """Euler roll [rad] of a unit quaternion [w, x, y, z] (ZYX convention)."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
