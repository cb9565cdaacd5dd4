"""What one simulator frame is for the flight computer, per model.

- :class:`PitchFrames` (pure pitch): the measurement is θ, q and the pitch goal; the
  command one elevator [rad] on servo 2.
- :class:`LongFrames` (longitudinal): the frame's VFR_HUD (sent before its ATTITUDE) adds
  the airspeed and the climb rate; α is θ − γ with γ = asin(climb / V) (still air); the
  command is (elevator [rad], throttle 0..1) on servos 2 and 3, behind both limits
  (:class:`LongLimits`, :class:`LongComputer`).

Both give the initial command of a new flight (the nominal model's trim, which is all the
autopilot knows) and turn a command into PWM.
"""

from __future__ import annotations

import math
from typing import Callable

from rlpilot.autopilot.classical_long import LongFlightComputer, LongMeasurement
from rlpilot.autopilot.controllers import Measurement
from rlpilot.autopilot.limits import ElevatorLimits, ThrottleLimits
from rlpilot.link.messages import Attitude, VfrHud
from rlpilot.link.pwm import PwmQuantizer, ThrottlePwm


class PitchFrames:
    """The pure-pitch frame: ATTITUDE in, servo2 out."""

    two_channels = False

    def __init__(self, quant: PwmQuantizer, trim: Callable[[float], float]):
        self.quant = quant
        self.trim = trim

    def measurement(self, att: Attitude, hud: VfrHud | None, goal: float, speed_goal: float) -> Measurement:
        return Measurement(att.pitch, att.pitchspeed, goal)

    def initial(self, att: Attitude, hud: VfrHud | None) -> float:
        return self.trim(att.pitch)

    def pwm(self, cmd: float) -> tuple[int, int]:
        return self.quant(cmd), 0

    def reset(self) -> None:
        self.quant.reset()


class LongLimits:
    """The elevator's and the throttle's limits, applied to (elevator, throttle) pairs."""

    def __init__(self, elevator: ElevatorLimits, throttle: ThrottleLimits):
        self.elevator = elevator
        self.throttle = throttle

    @property
    def limit_rad(self) -> float:
        return self.elevator.limit_rad

    def apply(self, command: tuple[float, float], previous: tuple[float, float]) -> tuple[float, float]:
        return (float(self.elevator.apply(command[0], previous[0])),
                float(self.throttle.apply(command[1], previous[1])))


class LongComputer(LongFlightComputer):
    """A longitudinal controller behind both limits, as the mode manager sees computers."""

    def __init__(self, controller, limits: LongLimits):
        super().__init__(controller, limits.elevator, limits.throttle)
        self._limits = limits

    @property
    def limits(self) -> LongLimits:
        return self._limits

    @limits.setter
    def limits(self, value: LongLimits) -> None:
        self._limits = value
        self.elevator_limits, self.throttle_limits = value.elevator, value.throttle

    def reset(self, initial: tuple[float, float]) -> None:  # type: ignore[override]
        super().reset(*initial)


class LongFrames:
    """The longitudinal frame: VFR_HUD + ATTITUDE in, servo2 + servo3 out."""

    two_channels = True

    def __init__(self, quant: PwmQuantizer, throttle_pwm: ThrottlePwm, trim_at: Callable):
        self.quant = quant
        self.throttle_pwm = throttle_pwm
        self.trim_at = trim_at  # (V, θ) -> (elevator, throttle, α) of the nominal model

    @staticmethod
    def alpha(att: Attitude, hud: VfrHud) -> float:
        v = hud.airspeed if hud.airspeed > 1.0 else 1.0
        return att.pitch - math.asin(max(-1.0, min(1.0, hud.climb / v)))

    def measurement(self, att: Attitude, hud: VfrHud | None, goal: float, speed_goal: float) -> LongMeasurement:
        v = speed_goal if hud is None else hud.airspeed
        alpha = att.pitch if hud is None else self.alpha(att, hud)
        return LongMeasurement(att.pitch, att.pitchspeed, v, alpha, goal, speed_goal)

    def initial(self, att: Attitude, hud: VfrHud | None) -> tuple[float, float]:
        v = 50.0 if hud is None else hud.airspeed
        de, thr, _alpha = self.trim_at(v, att.pitch)
        return float(de), min(max(float(thr), 0.0), 1.0)

    def pwm(self, cmd: tuple[float, float]) -> tuple[int, int]:
        return self.quant(cmd[0]), self.throttle_pwm.to_pwm(cmd[1])

    def reset(self) -> None:
        self.quant.reset()
