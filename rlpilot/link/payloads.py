"""Payloads of the contract's messages: their wire layouts (``struct``, fields in MAVLink's
wire order: sorted by type size) and the converters from a payload to a
:mod:`rlpilot.link.messages` object. Framing (header, CRC, signature) is
:mod:`rlpilot.link.codec`'s.

Every layout here is checked against pymavlink's own (its ``unpacker.format`` and
CRC_EXTRA) by ``tests/test_link.py``, and every message round-trips through pymavlink's
reference decoder.
"""

from __future__ import annotations

import math
import struct
from typing import Callable

from rlpilot.link import messages as M
from rlpilot.link.messages import (Attitude, AttitudeTarget, AutopilotVersion, CommandAck, CommandInt,
                                   CommandLong, GlobalPositionInt, Heartbeat, ManualControl, Message, ParamRequestList,
                                   NamedValueInt, ParamRequestRead, ParamSet, ParamValue, RcChannelsOverride, ServoOutputRaw,
                                   SetAttitudeTarget, SetMode, StatusText, SysStatus, VfrHud)

HEARTBEAT = struct.Struct("<IBBBBB")
SYS_STATUS = struct.Struct("<IIIHHhHHHHHHbIII")
SET_MODE = struct.Struct("<IBB")
PARAM_REQUEST_READ = struct.Struct("<hBB16s")
PARAM_REQUEST_LIST = struct.Struct("<BB")
PARAM_VALUE = struct.Struct("<fHH16sB")
PARAM_SET = struct.Struct("<fBB16sB")
ATTITUDE = struct.Struct("<Iffffff")
SERVO_OUTPUT_RAW = struct.Struct("<IHHHHHHHHBHHHHHHHH")
MANUAL_CONTROL = struct.Struct("<hhhhHBHBhhhhhhhh")
RC_CHANNELS_OVERRIDE = struct.Struct("<HHHHHHHHBBHHHHHHHHHH")
VFR_HUD = struct.Struct("<ffffhH")
GLOBAL_POSITION_INT = struct.Struct("<IiiiihhhH")
COMMAND_INT = struct.Struct("<ffffiifHBBBBB")
COMMAND_LONG = struct.Struct("<fffffffHBBB")
COMMAND_ACK = struct.Struct("<HBBiBB")
SET_ATTITUDE_TARGET = struct.Struct("<I4fffffBBB")
ATTITUDE_TARGET = struct.Struct("<I4fffffB")
AUTOPILOT_VERSION = struct.Struct("<QQIIIIHH8s8s8s18s")
STATUSTEXT = struct.Struct("<B50sHB")
NAMED_VALUE_INT = struct.Struct("<Ii10s")

#: message id -> layout, for the check against pymavlink
LAYOUTS = {
    M.MSG_HEARTBEAT: HEARTBEAT, M.MSG_SYS_STATUS: SYS_STATUS, M.MSG_SET_MODE: SET_MODE,
    M.MSG_PARAM_REQUEST_READ: PARAM_REQUEST_READ, M.MSG_PARAM_REQUEST_LIST: PARAM_REQUEST_LIST,
    M.MSG_PARAM_VALUE: PARAM_VALUE, M.MSG_PARAM_SET: PARAM_SET, M.MSG_ATTITUDE: ATTITUDE,
    M.MSG_SERVO_OUTPUT_RAW: SERVO_OUTPUT_RAW, M.MSG_MANUAL_CONTROL: MANUAL_CONTROL,
    M.MSG_RC_CHANNELS_OVERRIDE: RC_CHANNELS_OVERRIDE, M.MSG_VFR_HUD: VFR_HUD, M.MSG_COMMAND_INT: COMMAND_INT,
    M.MSG_GLOBAL_POSITION_INT: GLOBAL_POSITION_INT,
    M.MSG_COMMAND_LONG: COMMAND_LONG, M.MSG_COMMAND_ACK: COMMAND_ACK,
    M.MSG_SET_ATTITUDE_TARGET: SET_ATTITUDE_TARGET, M.MSG_ATTITUDE_TARGET: ATTITUDE_TARGET,
    M.MSG_AUTOPILOT_VERSION: AUTOPILOT_VERSION, M.MSG_STATUSTEXT: STATUSTEXT,
    M.MSG_NAMED_VALUE_INT: NAMED_VALUE_INT,
}


def param_id(name: str) -> bytes:
    """A parameter name as the 16-byte field (NUL padded; 16 characters use it all)."""
    raw = name.encode("ascii", "replace")[:M.PARAM_ID_LEN]
    return raw


def text_of(raw: bytes) -> str:
    return raw.split(b"\x00", 1)[0].decode("utf-8", "replace")


# ---------------------------------------------------------------- payload -> message
def _heartbeat(p: bytes, s: int, c: int, signed: bool) -> Heartbeat:
    custom, type_, ap, base, status, _ver = HEARTBEAT.unpack(p)
    return Heartbeat(s, c, signed, type_, ap, base, custom, status)


def _attitude(p: bytes, s: int, c: int, signed: bool) -> Attitude:
    t, r, pi, y, rs, ps, ys = ATTITUDE.unpack(p)
    return Attitude(s, c, signed, t, r, pi, y, rs, ps, ys, p)


def _servo(p: bytes, s: int, c: int, signed: bool) -> ServoOutputRaw:
    v = SERVO_OUTPUT_RAW.unpack(p)
    return ServoOutputRaw(s, c, signed, v[0], v[9], v[2], v[3], v[1], v[4])


def _set_attitude_target(p: bytes, s: int, c: int, signed: bool) -> SetAttitudeTarget:
    t, w, x, y, z, _rr, _pr, _yr, thrust, ts, tc, mask = SET_ATTITUDE_TARGET.unpack(p)
    return SetAttitudeTarget(s, c, signed, t, ts, tc, mask, (w, x, y, z), thrust)


def _attitude_target(p: bytes, s: int, c: int, signed: bool) -> AttitudeTarget:
    t, w, x, y, z, _rr, _pr, _yr, _th, mask = ATTITUDE_TARGET.unpack(p)
    return AttitudeTarget(s, c, signed, t, mask, (w, x, y, z))


def _statustext(p: bytes, s: int, c: int, signed: bool) -> StatusText:
    sev, raw, text_id, seq = STATUSTEXT.unpack(p)
    return StatusText(s, c, signed, sev, text_of(raw), text_id, seq)


def _named_value_int(p: bytes, s: int, c: int, signed: bool) -> NamedValueInt:
    _t, value, raw = NAMED_VALUE_INT.unpack(p)
    return NamedValueInt(s, c, signed, text_of(raw), value)


def _command_long(p: bytes, s: int, c: int, signed: bool) -> CommandLong:
    v = COMMAND_LONG.unpack(p)
    return CommandLong(s, c, signed, v[8], v[9], v[7], v[:7])


def _command_int(p: bytes, s: int, c: int, signed: bool) -> CommandInt:
    p1, p2, p3, p4, x, y, z, cmd, ts, tc, frame, _cur, _auto = COMMAND_INT.unpack(p)
    return CommandInt(s, c, signed, ts, tc, cmd, (p1, p2, p3, p4, float(x), float(y), z), frame)


def _command_ack(p: bytes, s: int, c: int, signed: bool) -> CommandAck:
    command, result, *_ = COMMAND_ACK.unpack(p)
    return CommandAck(s, c, signed, command, result)


def _set_mode(p: bytes, s: int, c: int, signed: bool) -> SetMode:
    custom, ts, base = SET_MODE.unpack(p)
    return SetMode(s, c, signed, ts, base, custom)


def _param_request_list(p: bytes, s: int, c: int, signed: bool) -> ParamRequestList:
    ts, tc = PARAM_REQUEST_LIST.unpack(p)
    return ParamRequestList(s, c, signed, ts, tc)


def _param_request_read(p: bytes, s: int, c: int, signed: bool) -> ParamRequestRead:
    index, ts, tc, pid = PARAM_REQUEST_READ.unpack(p)
    return ParamRequestRead(s, c, signed, ts, tc, text_of(pid), index)


def _param_set(p: bytes, s: int, c: int, signed: bool) -> ParamSet:
    value, ts, tc, pid, ptype = PARAM_SET.unpack(p)
    return ParamSet(s, c, signed, ts, tc, text_of(pid), value, ptype)


def _param_value(p: bytes, s: int, c: int, signed: bool) -> ParamValue:
    value, count, index, pid, ptype = PARAM_VALUE.unpack(p)
    return ParamValue(s, c, signed, text_of(pid), value, ptype, count, index)


def _rc_override(p: bytes, s: int, c: int, signed: bool) -> RcChannelsOverride:
    v = RC_CHANNELS_OVERRIDE.unpack(p)
    return RcChannelsOverride(s, c, signed, v[8], v[9], v[:8] + v[10:])


def _manual_control(p: bytes, s: int, c: int, signed: bool) -> ManualControl:
    x, y, z, r, _b, target, *_ = MANUAL_CONTROL.unpack(p)
    return ManualControl(s, c, signed, target, x, y, z, r)


def _vfr_hud(p: bytes, s: int, c: int, signed: bool) -> VfrHud:
    airspeed, ground, alt, climb, heading, throttle = VFR_HUD.unpack(p)
    return VfrHud(s, c, signed, airspeed, ground, heading, throttle, alt, climb, p)


def _global_position_int(p: bytes, s: int, c: int, signed: bool) -> GlobalPositionInt:
    t, lat, lon, alt, rel, vx, vy, vz, hdg = GLOBAL_POSITION_INT.unpack(p)
    heading = None if hdg == 65535 else math.radians(hdg * 0.01)
    return GlobalPositionInt(s, c, signed, t, lat * 1e-7, lon * 1e-7, alt * 1e-3, rel * 1e-3, vx * 0.01, vy * 0.01,
                             vz * 0.01, heading, p)


def _sys_status(p: bytes, s: int, c: int, signed: bool) -> SysStatus:
    v = SYS_STATUS.unpack(p)
    return SysStatus(s, c, signed, v[0], v[1], v[2], v[3], v[6], v[7])


def _autopilot_version(p: bytes, s: int, c: int, signed: bool) -> AutopilotVersion:
    v = AUTOPILOT_VERSION.unpack(p)
    return AutopilotVersion(s, c, signed, v[0], v[2], v[1])


#: message id -> payload converter; ids not here decode as :class:`~rlpilot.link.messages.Other`
CONVERT: dict[int, Callable[[bytes, int, int, bool], Message]] = {
    M.MSG_HEARTBEAT: _heartbeat, M.MSG_ATTITUDE: _attitude, M.MSG_SERVO_OUTPUT_RAW: _servo,
    M.MSG_SET_ATTITUDE_TARGET: _set_attitude_target, M.MSG_ATTITUDE_TARGET: _attitude_target,
    M.MSG_STATUSTEXT: _statustext, M.MSG_NAMED_VALUE_INT: _named_value_int,
    M.MSG_COMMAND_LONG: _command_long, M.MSG_COMMAND_INT: _command_int,
    M.MSG_COMMAND_ACK: _command_ack, M.MSG_SET_MODE: _set_mode, M.MSG_PARAM_REQUEST_LIST: _param_request_list,
    M.MSG_PARAM_REQUEST_READ: _param_request_read, M.MSG_PARAM_SET: _param_set, M.MSG_PARAM_VALUE: _param_value,
    M.MSG_RC_CHANNELS_OVERRIDE: _rc_override, M.MSG_MANUAL_CONTROL: _manual_control, M.MSG_VFR_HUD: _vfr_hud,
    M.MSG_GLOBAL_POSITION_INT: _global_position_int,
    M.MSG_SYS_STATUS: _sys_status, M.MSG_AUTOPILOT_VERSION: _autopilot_version,
}
