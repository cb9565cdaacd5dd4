"""What a ground station asks of the autopilot, beyond pitch targets: modes, arming,
parameters, commands, pilot input. One handler per message; every COMMAND_LONG and
COMMAND_INT addressed to us gets exactly one COMMAND_ACK.

| command | id | answer |
|---|---|---|
| MAV_CMD_DO_SET_MODE | 176 | ACCEPTED, or DENIED (param1/param2 not integers, as -0.9, 5.5, NaN; unknown mode; GUIDED without a policy) |
| MAV_CMD_COMPONENT_ARM_DISARM | 400 | ACCEPTED (param1 1 arm, 0 disarm); a disarm in flight only with param2 21196 (ArduPilot's force code), else DENIED and a STATUSTEXT |
| MAV_CMD_DO_CHANGE_SPEED | 178 | longitudinal: ACCEPTED (clamped to ARSPD_FBW_MIN..MAX, STATUSTEXT), DENIED for NaN/inf/negative; UNSUPPORTED on the pure-pitch model (airspeed is the flight condition's) |
| MAV_CMD_REQUEST_MESSAGE | 512 | ACCEPTED and the message (AUTOPILOT_VERSION, HEARTBEAT, SYS_STATUS, ATTITUDE, SERVO_OUTPUT_RAW, VFR_HUD, ATTITUDE_TARGET), else DENIED |
| MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES | 520 | ACCEPTED and AUTOPILOT_VERSION |
| MAV_CMD_SET_MESSAGE_INTERVAL | 511 | ACCEPTED for a streamed message (param2 µs; 0 default, -1 off), else DENIED |
| anything else | | UNSUPPORTED |

SET_MODE (#11, a message, not a command) is answered with a COMMAND_ACK whose command
field is 11, as PX4 does, so that a ground station waiting for an answer gets one.

In flight (what a disarm needs the force code for): a simulator frame was answered within
the attitude timeout (FS_ATT_TIMEOUT, 0.5 s by default). The simulated aircraft is always
airborne, so frames flowing means flying; once they stop for longer (the attitude-loss
failsafe), or before the first one, a plain disarm is accepted.

PARAM_SET: an unknown name, a value outside the range or one that breaks a rule
(THR_MIN < THR_MAX) is refused before it is stored: the asker gets the PARAM_VALUE in
force and a PARAM_ERROR (#345, DOES_NOT_EXIST or VALUE_OUT_OF_RANGE; an unknown name
gets no PARAM_VALUE, as ArduPilot), every ground station a STATUSTEXT. The param_type
is not checked (ArduPilot does not either: every value is a float here).
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

from rlpilot.autopilot.failsafe import Event
from rlpilot.autopilot.modes import NAMES
from rlpilot.errors import bounded_repr
from rlpilot.link import messages as M
from rlpilot.link.messages import (CommandInt, CommandLong, ManualControl, ParamRequestList, ParamRequestRead,
                                   ParamSet, RcChannelsOverride, SetMode)

if TYPE_CHECKING:  # the ground side owns us; for annotations only
    from rlpilot.autopilot.ground import GcsPort, GroundSide


#: MAV_CMD_COMPONENT_ARM_DISARM param2 that disarms even in flight (ArduPilot; MAVProxy's `disarm force`)
FORCE_DISARM = 21196.0


class CommandHandler:
    """Answers modes, arming, parameters, commands and pilot input for the ground side."""

    def __init__(self, ground: "GroundSide"):
        self.ground = ground
        self.acks = 0

    @property
    def svc(self):
        return self.ground.svc

    # ------------------------------------------------------------------ dispatch
    def handle(self, port: "GcsPort", m, addr) -> bool:
        """Act on ``m`` if it is one of ours; False if this handler does not take it."""
        tm = type(m)
        fn = _HANDLERS.get(tm)
        if fn is None:
            return False
        fn(self, port, m, addr)
        return True

    def ack(self, port: "GcsPort", m, command: int, result: int, addr) -> None:
        self.acks += 1
        port.endpoint.sendto(port.encoder.command_ack(command, result, m.src_system, m.src_component), addr)

    # ------------------------------------------------------------------ commands
    def command(self, port: "GcsPort", m: CommandLong | CommandInt, addr) -> None:
        if not _for_us(m):
            self.ground.ignored += 1
            return
        c, p = m.command, m.params
        g = self.ground
        if c == M.MAV_CMD_DO_SET_MODE:
            ok = self.do_set_mode(p[0], p[1], port, addr)
            self.ack(port, m, c, M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED, addr)
        elif c == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0 or (p[0] == 0.0 and (p[1] == FORCE_DISARM or not self.in_flight())):
                self.ack(port, m, c, M.MAV_RESULT_ACCEPTED, addr)
                self.arm(p[0] == 1.0)
            else:
                self.ack(port, m, c, M.MAV_RESULT_DENIED, addr)
                if p[0] == 0.0:
                    self.ground.event(Event("disarm_refused", "disarm refused: in flight; force with 21196",
                                            "warning"), reply=(port, addr))
        elif c == M.MAV_CMD_REQUEST_MESSAGE:
            msg_id = int(p[0]) if math.isfinite(p[0]) else -1
            ok = msg_id in g.requestable
            self.ack(port, m, c, M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED, addr)
            if ok:
                g.send_message(port, msg_id, addr)
        elif c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.ack(port, m, c, M.MAV_RESULT_ACCEPTED, addr)
            g.send_message(port, M.MSG_AUTOPILOT_VERSION, addr)
        elif c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok = math.isfinite(p[0]) and math.isfinite(p[1]) and g.set_interval(int(p[0]), p[1])
            self.ack(port, m, c, M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED, addr)
        elif c == M.MAV_CMD_DO_CHANGE_SPEED and self.svc.air_data:
            self.ack(port, m, c, self.change_speed(p[0], p[1]), addr)
        else:  # DO_CHANGE_SPEED on the pure-pitch model (it flies the flight condition's airspeed)
            self.ack(port, m, c, M.MAV_RESULT_UNSUPPORTED, addr)

    def change_speed(self, speed_type: float, speed: float) -> int:
        """MAV_CMD_DO_CHANGE_SPEED: param1 0 (airspeed) or 1 (ground speed, flown as airspeed:
        still air), param2 m/s (-1: no change); clamped to ARSPD_FBW_MIN..MAX."""
        if speed_type not in (0.0, 1.0) or not math.isfinite(speed) or (speed < 0 and speed != -1.0):
            self.ground.event(Event("speed_refused", f"speed target refused: {speed!r:.12}", "warning"))
            return M.MAV_RESULT_DENIED
        if speed == -1.0:
            return M.MAV_RESULT_ACCEPTED
        prm, svc = self.svc.params, self.svc
        lo, hi = prm["ARSPD_FBW_MIN"], prm["ARSPD_FBW_MAX"]
        active = min(max(speed, lo), hi)
        svc.speed_goal = active
        if active != speed:
            self.ground.event(Event("speed_clamped", f"speed {speed:.2f} clamped to {active:.2f} m/s", "warning"))
        else:  # logged and recorded rate limited per kind (a flood of targets costs a few lines)
            self.ground.event(Event("speed_target", f"airspeed target {active:.2f} m/s", "info"), statustext=False)
        return M.MAV_RESULT_ACCEPTED

    def in_flight(self) -> bool:
        """A simulator frame came within the attitude timeout (see the module docstring)."""
        w = self.svc.watch
        return (self.svc.last_ms is not None and w.last_attitude is not None
                and time.monotonic() - w.last_attitude <= w.attitude_timeout_s)

    def do_set_mode(self, base: float, custom: float, port: "GcsPort", addr) -> bool:
        """MAV_CMD_DO_SET_MODE: param1 a base mode with the custom-mode flag, param2 the mode
        number; both must be integers (int(-0.9) would be 0, MANUAL)."""
        for what, v in (("base mode", base), ("mode", custom)):
            if not (math.isfinite(v) and v == int(v)):  # an integer out of range is an unknown mode
                shown = format(v, ".7g") if math.isfinite(v) else bounded_repr(v, 12)
                self.ground.event(Event("mode_refused", f"{what} {shown} refused: not an integer",
                                        "warning"), reply=(port, addr))
                return False
        return bool(int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) and self.set_mode(int(custom))

    def set_mode_message(self, port: "GcsPort", m: SetMode, addr) -> None:
        if m.target_system not in (0, M.AUTOPILOT_SYSTEM):
            self.ground.ignored += 1
            return
        ok = bool(m.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) and self.set_mode(m.custom_mode)
        self.ack(port, m, M.MSG_SET_MODE, M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED, addr)

    def set_mode(self, mode: int) -> bool:
        modes = self.svc.modes
        before = modes.mode
        done, text = modes.set_mode(mode)
        if not done:
            self.ground.event(Event("mode_refused", f"mode refused: {text}", "warning"))
        elif modes.mode != before:
            self.ground.event(Event("mode", f"mode {NAMES[modes.mode]}", "notice"))
        return done

    def arm(self, armed: bool) -> None:
        modes = self.svc.modes
        if modes.armed != armed:
            modes.arm(armed)
            self.ground.event(Event("arming", "armed" if armed else "disarmed", "notice"))

    # ------------------------------------------------------------------ parameters
    def param_list(self, port: "GcsPort", m: ParamRequestList, addr) -> None:
        """Every PARAM_VALUE to the asker, paced from housekeeping (a repeat restarts it)."""
        if not _for_us(m):
            return
        self.ground.start_param_list(port, addr)

    def param_read(self, port: "GcsPort", m: ParamRequestRead, addr) -> None:
        if not _for_us(m):
            return
        prm = self.svc.params
        if 0 <= m.param_index < len(prm):
            name = prm.order[m.param_index]
        elif m.param_index < 0 and m.param_id in prm.specs:
            name = m.param_id
        else:
            return  # no such parameter: no answer (as ArduPilot)
        port.endpoint.sendto(port.encoder.param_value(name, prm[name], prm.index(name), len(prm)), addr)

    def param_set(self, port: "GcsPort", m: ParamSet, addr) -> None:
        if not _for_us(m):
            return
        prm = self.svc.params
        enc = port.encoder
        if m.param_id not in prm.specs:
            port.endpoint.sendto(enc.param_error(m.param_id, -1, M.MAV_PARAM_ERROR_DOES_NOT_EXIST, m.src_system,
                                                 m.src_component), addr)
            self.ground.event(Event("param_refused", f"param {bounded_repr(m.param_id, 20)}: no such parameter",
                                    "warning"), reply=(port, addr))
            return
        why = prm.set(m.param_id, m.param_value)
        i = prm.index(m.param_id)
        reply = enc.param_value(m.param_id, prm[m.param_id], i, len(prm))
        if why is not None:  # nothing stored, nothing saved: the asker sees the value in force
            port.endpoint.sendto(reply, addr)
            port.endpoint.sendto(enc.param_error(m.param_id, i, M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE,
                                                 m.src_system, m.src_component), addr)
            self.ground.event(Event("param_refused", self.refusal(m.param_id, m.param_value), "warning"),
                              reply=(port, addr))
            return
        self.ground.event(Event("param_set", f"param {m.param_id} = {prm[m.param_id]:g}", "info"),
                          statustext=False, detail=f" from {addr[0]}:{addr[1]}")
        now = time.monotonic()
        for p in self.ground.ports:  # every ground station sees the new value
            p.send_all(p.encoder.param_value(m.param_id, prm[m.param_id], i, len(prm)), now)
        if addr not in port.endpoint.peers(now):
            port.endpoint.sendto(reply, addr)

    def refusal(self, name: str, value: float) -> str:
        """The STATUSTEXT for a refused set (at most 50 characters)."""
        prm = self.svc.params
        spec = prm.specs[name]
        if prm.check_value(name, value) is not None:
            return f"{name} {bounded_repr(value, 12) if not math.isfinite(value) else format(value, 'g')}: " \
                   f"not in {spec.lo:g}..{spec.hi:g}"
        rule = next((r for r in prm.rules if r.check({**prm.values, name: value}) is not None), None)
        return f"{name} {value:g}: needs {rule.lo} < {rule.hi}" if rule else f"{name} {value:g}: refused"

    # ------------------------------------------------------------------ pilot input
    def rc_override(self, port: "GcsPort", m: RcChannelsOverride, addr) -> None:
        if not _for_us(m):
            return
        self.svc.modes.rc_override(m.channels, time.monotonic(), self.svc.air_data)

    def manual_control(self, port: "GcsPort", m: ManualControl, addr) -> None:
        if m.target in (0, M.AUTOPILOT_SYSTEM):
            self.svc.modes.manual_control(m, time.monotonic(), self.svc.air_data)


def _for_us(m) -> bool:
    return (m.target_system in (0, M.AUTOPILOT_SYSTEM)
            and m.target_component in (0, M.AUTOPILOT_COMPONENT))


_HANDLERS = {
    CommandLong: CommandHandler.command, CommandInt: CommandHandler.command,
    SetMode: CommandHandler.set_mode_message, ParamRequestList: CommandHandler.param_list,
    ParamRequestRead: CommandHandler.param_read, ParamSet: CommandHandler.param_set,
    RcChannelsOverride: CommandHandler.rc_override, ManualControl: CommandHandler.manual_control,
}
