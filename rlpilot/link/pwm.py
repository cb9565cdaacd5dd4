"""Elevator PWM on servo channel 2: the servo's calibration, and rounding with dither.

The map is the servo's calibration. It comes from the aircraft configuration that both
processes read (``[actuator]`` in ``aircraft.toml``: ``pwm_min_us``, ``pwm_trim_us``,
``pwm_max_us``, ``pwm_reversed``, ``limit_deg``), never from a command-line authority
limit: an elevator limit below the servo's travel limits the command, it does not
rescale the map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class PwmMap:
    """1100 µs = -15°, 1500 µs = 0°, 1900 µs = +15° by default.

    Each half of the range maps linearly onto ±``limit_deg``. Positive elevator =
    trailing edge down; ``reversed`` flips the direction.
    """

    min_us: int = 1100
    trim_us: int = 1500
    max_us: int = 1900
    limit_deg: float = 15.0
    reversed: bool = False

    def __post_init__(self) -> None:
        if not (self.min_us < self.trim_us < self.max_us):
            raise ValueError(f"expected PWM min < trim < max, got {self.min_us}/{self.trim_us}/{self.max_us}")
        if not (self.limit_deg > 0 and math.isfinite(self.limit_deg)):
            raise ValueError(f"expected a PWM limit > 0 deg, got {self.limit_deg!r}")

    @classmethod
    def from_actuator(cls, actuator: Any) -> "PwmMap":
        """The map of an actuator configuration (any object with ``pwm_min_us``,
        ``pwm_trim_us``, ``pwm_max_us``, ``pwm_reversed`` and ``limit_deg``; missing PWM
        fields take the defaults above)."""
        d = cls()
        return cls(int(getattr(actuator, "pwm_min_us", d.min_us)),
                   int(getattr(actuator, "pwm_trim_us", d.trim_us)),
                   int(getattr(actuator, "pwm_max_us", d.max_us)),
                   float(actuator.limit_deg),
                   bool(getattr(actuator, "pwm_reversed", d.reversed)))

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


@dataclass(frozen=True)
class ThrottlePwm:
    """Throttle PWM on servo channel 3 (ArduPlane's): ``min_us`` = 0 %, ``max_us`` = 100 %,
    linear between (defaults 1100 and 1900 µs; the aircraft's ``[throttle]`` may set
    ``pwm_min_us``/``pwm_max_us``)."""

    min_us: int = 1100
    max_us: int = 1900

    def __post_init__(self) -> None:
        if not self.min_us < self.max_us:
            raise ValueError(f"expected throttle PWM min < max, got {self.min_us}/{self.max_us}")

    @classmethod
    def from_throttle(cls, throttle: Any) -> "ThrottlePwm":
        d = cls()
        return cls(int(getattr(throttle, "pwm_min_us", d.min_us)), int(getattr(throttle, "pwm_max_us", d.max_us)))

    def to_pwm(self, throttle: float) -> int:
        t = min(max(throttle, 0.0), 1.0)
        return int(round(self.min_us + t * (self.max_us - self.min_us)))

    def to_throttle(self, pwm: float) -> tuple[float, bool]:
        """(throttle 0..1, clamped?) for a PWM value; out-of-range PWM is clamped."""
        clamped = not (self.min_us <= pwm <= self.max_us)
        p = min(max(pwm, self.min_us), self.max_us)
        return (p - self.min_us) / (self.max_us - self.min_us), clamped


@dataclass(frozen=True)
class SurfacePwm:
    """A control surface's PWM in JSBSim norms (−1..1, the 6-DOF model's servos 1, 2, 4): the
    servo's calibration ``map`` (min/trim/max/reversed; its ``limit_deg`` is norm 1) and
    ``sign``: −1 where the wire's positive is the norm's negative (the rudder: positive is nose
    right on the wire, nose left in JSBSim's norm)."""

    map: PwmMap = PwmMap()
    sign: float = 1.0

    @property
    def min_us(self) -> int:
        return self.map.min_us

    @property
    def max_us(self) -> int:
        return self.map.max_us

    @property
    def trim_us(self) -> int:
        return self.map.trim_us

    def to_us(self, norm: float) -> float:
        """Unrounded PWM [µs] (clamped to the range); what :class:`PwmQuantizer` rounds."""
        return self.map.to_us(math.radians(self.sign * norm * self.map.limit_deg))

    def to_pwm(self, norm: float) -> int:
        return int(round(self.to_us(norm)))

    def to_norm(self, pwm: float) -> tuple[float, bool]:
        """(norm, clamped?) for a PWM value; out-of-range PWM is clamped."""
        rad, clamped = self.map.to_rad(pwm)
        return self.sign * math.degrees(rad) / self.map.limit_deg, clamped
