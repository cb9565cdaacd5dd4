"""Elevator and throttle command limits and the one place where actions become commands.

Every controller's output (policy, PID, LQR) goes through :meth:`ElevatorLimits.apply`
in the env and in the autopilot alike: saturation, then the rate limit relative to the
previous command. The longitudinal task's throttle goes through :meth:`ThrottleLimits.apply`
the same way (0..1, then a rate limit), and :meth:`ActionSpec.to_throttle` is where a policy
action becomes a throttle command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rlpilot.sim.actuator import clip

Number = Any

ACTION_MODES = ("deflection", "rate")


@dataclass(frozen=True)
class ElevatorLimits:
    """Command limits applied by the flight computer (defaults: the servo's ±15°, 60°/s)."""

    limit_rad: float = math.radians(15.0)
    rate_limit_rad_s: float = math.radians(60.0)
    dt_s: float = 0.02

    @classmethod
    def from_degrees(cls, limit_deg: float = 15.0, rate_limit_deg_s: float = 60.0,
                     dt_s: float = 0.02) -> "ElevatorLimits":
        if not (limit_deg > 0 and math.isfinite(limit_deg)):
            raise ValueError(f"expected an elevator limit > 0 deg, got {limit_deg!r}")
        if not (rate_limit_deg_s > 0 and math.isfinite(rate_limit_deg_s)):
            raise ValueError(f"expected an elevator rate limit > 0 deg/s, got {rate_limit_deg_s!r}")
        return cls(math.radians(limit_deg), math.radians(rate_limit_deg_s), dt_s)

    @classmethod
    def from_config(cls, cfg: Any) -> "ElevatorLimits":
        """The aircraft's own limits: its servo's travel and rate at its control period
        (``cfg`` an :class:`~rlpilot.sim.aircraft.AircraftConfig`)."""
        a = cfg.actuator
        return cls.from_degrees(a.limit_deg, a.rate_limit_deg_s, cfg.timing.dt_s)

    def tightened(self, limit_deg: float | None = None, rate_limit_deg_s: float | None = None
                  ) -> "ElevatorLimits":
        """These limits, narrowed by an authority and a rate limit that may only be
        tighter (ValueError, one line, for a looser or non-finite value)."""
        out = self
        for name, value, have, unit in (("elevator limit", limit_deg, math.degrees(self.limit_rad), "deg"),
                                        ("elevator rate limit", rate_limit_deg_s,
                                         math.degrees(self.rate_limit_rad_s), "deg/s")):
            if value is None:
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and 0 < value <= have + 1e-9):
                raise ValueError(f"expected an {name} in (0, {have:g}] {unit} (the aircraft's servo "
                                 f"allows {have:g}), got {value!r}")
        lim = math.radians(limit_deg) if limit_deg is not None else self.limit_rad
        rate = math.radians(rate_limit_deg_s) if rate_limit_deg_s is not None else self.rate_limit_rad_s
        if (lim, rate) != (self.limit_rad, self.rate_limit_rad_s):
            out = ElevatorLimits(min(lim, self.limit_rad), min(rate, self.rate_limit_rad_s), self.dt_s)
        return out

    def degrees(self) -> tuple[float, float, float]:
        """(limit [deg], rate limit [deg/s], dt [s]) as a policy file's action block has them."""
        return (math.degrees(self.limit_rad), math.degrees(self.rate_limit_rad_s), self.dt_s)

    @property
    def max_step_rad(self) -> float:
        return self.rate_limit_rad_s * self.dt_s

    def apply(self, command: Number, previous: Number) -> Number:
        """Saturate ``command`` [rad], then limit its change from ``previous`` [rad]."""
        c = clip(command, -self.limit_rad, self.limit_rad)
        step = self.max_step_rad
        return clip(c, previous - step, previous + step)


@dataclass(frozen=True)
class ThrottleLimits:
    """Throttle command limits applied by the flight computer: saturation to
    ``[low, high]`` (a fraction of full throttle, default 0..1), then a rate limit
    ``rate_limit_per_s`` [1/s] relative to the previous command (the aircraft's
    ``[throttle] rate_limit_per_s``, :meth:`from_config`; the engine's lag is the plant's)."""

    low: float = 0.0
    high: float = 1.0
    rate_limit_per_s: float = 1.0
    dt_s: float = 0.02

    def __post_init__(self) -> None:
        vals = (self.low, self.high, self.rate_limit_per_s, self.dt_s)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
            raise ValueError(f"expected finite throttle limits, got {vals!r}")
        if not 0.0 <= self.low < self.high <= 1.0:
            raise ValueError(f"expected throttle limits 0 <= low < high <= 1, got {self.low!r}..{self.high!r}")
        if not (self.rate_limit_per_s > 0 and self.dt_s > 0):
            raise ValueError(f"expected a throttle rate limit > 0 1/s and dt > 0 s, got "
                             f"{self.rate_limit_per_s!r}, {self.dt_s!r}")

    @classmethod
    def from_config(cls, cfg: Any) -> "ThrottleLimits":
        """The aircraft's own throttle limits at its control period (``cfg`` an
        :class:`~rlpilot.sim.aircraft.AircraftConfig`)."""
        return cls(rate_limit_per_s=cfg.throttle.rate_limit_per_s, dt_s=cfg.timing.dt_s)

    @property
    def max_step(self) -> float:
        return self.rate_limit_per_s * self.dt_s

    def apply(self, command: Number, previous: Number) -> Number:
        """Saturate ``command`` to [low, high], then limit its change from ``previous``."""
        c = clip(command, self.low, self.high)
        step = self.max_step
        return clip(c, previous - step, previous + step)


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


@dataclass(frozen=True)
class ActionSpec:
    """How a policy action in [-1, 1] becomes an elevator command.

    - ``deflection`` (the seed's): command = action × limit (±15°).
    - ``rate``: the action is an elevator rate, ±1 = ± the rate limit, integrated into the
      previous command: command = previous + action × rate_limit × dt. This makes the
      policy's output smooth by construction (see docs/design.md).

    The throttle (:meth:`to_throttle`, the longitudinal task) reads the same two ways:
    ``deflection``: throttle = low + (action + 1)/2 × (high − low); ``rate``: previous +
    action × throttle rate limit × dt.
    """

    mode: str = "deflection"

    def __post_init__(self) -> None:
        if self.mode not in ACTION_MODES:
            raise ValueError(f"expected action mode in {ACTION_MODES}, got {self.mode!r}")

    def to_command(self, action: Number, previous: Number, limits: ElevatorLimits) -> Number:
        """The elevator command [rad] for ``action`` (clipped to [-1, 1]), after limits."""
        a = clip(action, -1.0, 1.0)
        if self.mode == "deflection":
            cmd = a * limits.limit_rad
        else:
            cmd = previous + a * limits.max_step_rad
        return limits.apply(cmd, previous)

    def to_throttle(self, action: Number, previous: Number, limits: ThrottleLimits) -> Number:
        """The throttle command (0..1) for ``action`` (clipped to [-1, 1]), after limits."""
        a = clip(action, -1.0, 1.0)
        if self.mode == "deflection":
            cmd = limits.low + (a + 1.0) * 0.5 * (limits.high - limits.low)
        else:
            cmd = previous + a * limits.max_step
        return limits.apply(cmd, previous)
