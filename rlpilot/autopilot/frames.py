"""What one simulator frame is for the flight computer: the frame kinds a model's flight
layer (``rlpilot/models/<name>/flight.py``) picks from, as ArduPilot's one vehicle loop
flies many frame types.

- :class:`AttitudeFrames`: ATTITUDE in; the measurement is θ, q and the pitch goal; the
  command one elevator [rad] on servo 2.
- :class:`AirDataFrames`: the frame's VFR_HUD (sent before its ATTITUDE) adds the
  airspeed and the climb rate; α is θ − γ with γ = asin(climb / V) (still air); the
  command is (elevator [rad], throttle 0..1) on servos 2 and 3, behind both limits
  (:class:`~rlpilot.autopilot.limits.LongLimits`). While VFR_HUD is lost the
  throttle is held at the last trim value (rate limited).

Both give the initial command of a new flight (the nominal model's trim, which is all the
autopilot knows), the frame's command, its PWM and what the frame record keeps of it.
``air_data`` says whether the frame takes VFR_HUD in (and so flies an airspeed goal, the
throttle on servo 3, MAV_CMD_DO_CHANGE_SPEED and the throttle stick).
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

from rlpilot.autopilot.controllers import Measurement
from rlpilot.link.messages import Attitude, VfrHud
from rlpilot.link.pwm import PwmQuantizer, ThrottlePwm

NO_AIR_DATA = ()


class AttitudeFrames:
    """ATTITUDE in, servo2 out."""

    air_data = False

    def __init__(self, quant: PwmQuantizer, trim: Callable[[float], float]):
        self.quant = quant
        self.trim = trim

    def initial(self, att: Attitude, hud: VfrHud | None) -> float:
        return self.trim(att.pitch)

    def command(self, svc: Any, att: Attitude, hud: VfrHud | None) -> float:
        return svc.modes.step(Measurement(att.pitch, att.pitchspeed, svc.goal), time.monotonic())

    def pwm(self, cmd: float) -> tuple[int, int]:
        return self.quant(cmd), 0

    def record(self, cmd: float, hud: VfrHud | None, speed_goal: float) -> tuple[float, tuple]:
        """(the elevator command, the frame record's air-data fields) of a frame."""
        return cmd, NO_AIR_DATA

    def reset(self) -> None:
        self.quant.reset()


class AirDataFrames:
    """VFR_HUD + ATTITUDE in, servo2 + servo3 out."""

    air_data = True

    def __init__(self, quant: PwmQuantizer, throttle_pwm: ThrottlePwm, trim_at: Callable):
        self.quant = quant
        self.throttle_pwm = throttle_pwm
        self.trim_at = trim_at  # (V, θ) -> (elevator, throttle, α) of the nominal model

    @staticmethod
    def alpha(att: Attitude, hud: VfrHud) -> float:
        v = hud.airspeed if hud.airspeed > 1.0 else 1.0
        return att.pitch - math.asin(max(-1.0, min(1.0, hud.climb / v)))

    def measurement(self, att: Attitude, hud: VfrHud | None, goal: float, speed_goal: float) -> Measurement:
        v = speed_goal if hud is None else hud.airspeed
        alpha = att.pitch if hud is None else self.alpha(att, hud)
        return Measurement(att.pitch, att.pitchspeed, goal, v, alpha, speed_goal)

    def initial(self, att: Attitude, hud: VfrHud | None) -> tuple[float, float]:
        v = 50.0 if hud is None else hud.airspeed
        de, thr, _alpha = self.trim_at(v, att.pitch)
        return float(de), min(max(float(thr), 0.0), 1.0)

    def command(self, svc: Any, att: Attitude, hud: VfrHud | None) -> tuple[float, float]:
        """The frame's (elevator, throttle); while VFR_HUD is lost the airspeed is unknown:
        the throttle is held at the last trim value (rate limited)."""
        modes = svc.modes
        cmd = modes.step(self.measurement(att, hud, svc.goal, svc.speed_goal), time.monotonic())
        if svc.watch.hud_lost:
            cmd = modes.limits.apply((cmd[0], svc.hold_throttle), modes.previous)
            modes.previous = cmd
        elif hud is not None:
            svc.hold_throttle = self.initial(att, hud)[1]
        return cmd

    def pwm(self, cmd: tuple[float, float]) -> tuple[int, int]:
        return self.quant(cmd[0]), self.throttle_pwm.to_pwm(cmd[1])

    def record(self, cmd: tuple[float, float], hud: VfrHud | None, speed_goal: float) -> tuple[float, tuple]:
        return cmd[0], (math.nan if hud is None else hud.airspeed, speed_goal, cmd[1])

    def reset(self) -> None:
        self.quant.reset()
