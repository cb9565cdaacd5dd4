"""What one simulator frame is for the 6-DOF flight computer (the frame kind of
:mod:`rlpilot.autopilot.frames`, for four channels).

In: the frame's VFR_HUD (airspeed, altitude) and GLOBAL_POSITION_INT (NED velocity), then its
ATTITUDE (roll, pitch, yaw, rates). The measurement is what a flight computer has: φ, θ, ψ,
p, q, r, the airspeed, the velocity over the ground in body axes (ug, vg, wg: the NED velocity
rotated by the attitude, :func:`~rlpilot.models.sixdof.learning.body_ground_velocity`) and the
kinematic α, β from it (still air: the aerodynamic ones), which the classical controllers
take as α and β. The position must be the frame's own (its ``time_boot_ms`` the ATTITUDE's):
without it (lost, late, never sent) the velocity is taken as (V, 0, 0) (α = β = 0), and a
STATUSTEXT says so once, another when it is back.
While VFR_HUD is lost the throttle is held at the level trim's (rate limited).

Out: SERVO_OUTPUT_RAW servo1 aileron, servo2 elevator, servo3 throttle, servo4 rudder (the
surfaces' PWM maps, :class:`~rlpilot.link.pwm.SurfacePwm`; the rudder flipped to positive
nose right on the wire).

GUIDED's target (:meth:`SixDofFrames.attitude_target`): SET_ATTITUDE_TARGET's quaternion gives
roll and pitch (ZYX Euler; the pitch already checked and clamped by the engine); the yaw part
is ignored (as ArduPlane's GUIDED); the roll is clamped to ±ROLL_LIMIT_DEG with a STATUSTEXT.
The thrust field is ignored even where its ignore bit is clear (MAVProxy's ``attitude`` sends
type_mask 7): the airspeed target comes from DO_CHANGE_SPEED; one STATUSTEXT says so, once
per process. This departs from ArduPlane, whose GUIDED attitude target flies the thrust.
"""

from __future__ import annotations

import math
import time
from typing import Any

from rlpilot.autopilot.failsafe import Event
from rlpilot.link import messages as M
from rlpilot.link.messages import Attitude, VfrHud, quaternion_roll
from rlpilot.link.pwm import PwmQuantizer, ThrottlePwm
from rlpilot.models.sixdof.flight_modes import THROTTLE, SixDofMeasurement
from rlpilot.models.sixdof.learning import body_ground_velocity, kinematic_alpha_beta

THRUST_NOTE = "thrust ignored: airspeed from DO_CHANGE_SPEED"
POSITION_LOST = "GLOBAL_POSITION_INT lost: alpha, beta taken as 0"
ROLL_TOLERANCE_RAD = math.radians(0.01)


class SixDofFrames:
    """VFR_HUD + GLOBAL_POSITION_INT + ATTITUDE in, servos 1-4 out (module docstring)."""

    air_data = True        # VFR_HUD in: an airspeed goal, DO_CHANGE_SPEED, the throttle on servo 3
    position = True        # GLOBAL_POSITION_INT in, and the whole attitude relayed to the GCS
    throttle_index = THROTTLE

    def __init__(self, quants: tuple[PwmQuantizer, PwmQuantizer, PwmQuantizer], throttle_pwm: ThrottlePwm,
                 level_cmd: tuple[float, float, float, float], elevator_deg_per_norm: float, aircraft: str = "seed"):
        from rlpilot.sim.sixdof.fdm import aircraft_id

        self.aircraft = aircraft  # announced on the simulator link (RLP_ACFT), another refused (sim_port.py)
        self.aircraft_id = aircraft_id(aircraft)
        self.quants = quants  # aileron, elevator, rudder
        self.throttle_pwm = throttle_pwm
        self.level_cmd = level_cmd
        self.elevator_deg = elevator_deg_per_norm
        self.thrust_said = False
        self.position_lost = False  # a new flight's first frames without it say so
        self.last_phi = math.nan
        self.last_phi_goal = math.nan

    @staticmethod
    def aircraft_named(value: int) -> str:
        from rlpilot.sim.sixdof.fdm import aircraft_named

        return aircraft_named(value)

    # ------------------------------------------------------------------ in
    @staticmethod
    def state(att: Attitude, hud: VfrHud | None, gpos: Any, speed_goal: float) -> dict[str, float]:
        v = speed_goal if hud is None else hud.airspeed
        if gpos is not None:
            ug, vg, wg = body_ground_velocity(att.roll, att.pitch, att.yaw, gpos.vn_m_s, gpos.ve_m_s, gpos.vd_m_s)
        else:
            ug, vg, wg = v, 0.0, 0.0
        alpha, beta = kinematic_alpha_beta(ug, vg, wg)
        return {"phi": att.roll, "theta": att.pitch, "psi": att.yaw, "p": att.rollspeed, "q": att.pitchspeed,
                "r": att.yawspeed, "alpha": alpha, "beta": beta, "airspeed_m_s": v, "ug": ug, "vg": vg, "wg": wg,
                "altitude_m": 0.0 if hud is None else hud.alt}

    def initial(self, att: Attitude, hud: VfrHud | None) -> tuple[float, float, float, float]:
        """A new flight's command: the nominal aircraft's level trim (all the autopilot knows)."""
        return self.level_cmd

    def command(self, svc: Any, att: Attitude, hud: VfrHud | None) -> tuple[float, float, float, float]:
        modes = svc.modes
        modes.roll_limit_rad = modes.protection.roll_limit_rad = math.radians(svc.params["ROLL_LIMIT_DEG"])
        if not all(math.isfinite(x) for x in (att.roll, att.yaw, att.rollspeed, att.yawspeed)):
            svc.bad_attitude += 1  # the engine checked θ and q; an attitude that cannot be right: hold
            return modes.previous
        gpos = svc.frame_gpos
        if gpos is not None and gpos.time_boot_ms != att.time_boot_ms:
            gpos = None  # not this frame's: a velocity of another moment is no measurement
        if (gpos is None) != self.position_lost:
            self.position_lost = gpos is None
            svc.ground.event(Event("position_lost", POSITION_LOST, "warning") if self.position_lost
                             else Event("position_lost", "GLOBAL_POSITION_INT regained", "notice"))
        m = SixDofMeasurement(self.state(att, hud, gpos, svc.speed_goal), (svc.roll_goal, svc.goal, svc.speed_goal))
        cmd = modes.step(m, time.monotonic())
        if svc.watch.hud_lost:  # no airspeed: the throttle held at the level trim's
            held = (cmd[0], cmd[1], self.level_cmd[THROTTLE], cmd[3])
            cmd = modes.limits.apply(held, modes.previous)
            modes.previous = cmd
        self.last_phi, self.last_phi_goal = att.roll, m.goals[0]
        return cmd

    # ------------------------------------------------------------------ out
    def pwm(self, cmd) -> tuple[int, int, int, int]:
        """servo_output_raw's (servo2, servo3, servo1, servo4)."""
        qa, qe, qr = self.quants
        return qe(cmd[1]), self.throttle_pwm.to_pwm(cmd[THROTTLE]), qa(cmd[0]), qr(cmd[3])

    def record(self, cmd, hud: VfrHud | None, speed_goal: float) -> tuple[float, tuple]:
        """(the elevator command [rad], the frame record's air-data and roll fields)."""
        return math.radians(cmd[1] * self.elevator_deg), (
            math.nan if hud is None else hud.airspeed, speed_goal, cmd[THROTTLE], self.last_phi, self.last_phi_goal,
            cmd[0], cmd[3])

    def reset(self) -> None:
        for q in self.quants:
            q.reset()

    # ------------------------------------------------------------------ GUIDED's target
    def attitude_target(self, svc: Any, m: Any, pitch_rad: float) -> list[Event]:
        """Set roll (from ``m.q``, clamped to ±ROLL_LIMIT_DEG) and ``pitch_rad`` (the engine's
        checked pitch); the events to announce."""
        w, x, y, z = (float(v) for v in m.q)
        n = math.sqrt(w * w + x * x + y * y + z * z)
        roll = quaternion_roll((w / n, x / n, y / n, z / n))
        lim = math.radians(svc.params["ROLL_LIMIT_DEG"])
        active = max(-lim, min(lim, roll))
        events = []
        svc.set_goal(pitch_rad, active)
        if abs(active - roll) > ROLL_TOLERANCE_RAD:
            events.append(Event("roll_clamped", f"roll {math.degrees(roll):.2f} deg clamped to "
                                                  f"{math.degrees(active):.2f}", "warning"))
        if not m.type_mask & M.IGNORE_THROTTLE and not self.thrust_said:
            self.thrust_said = True
            events.append(Event("thrust_ignored", THRUST_NOTE, "notice"))
        return events
