"""Elevator command limits and the one place where actions become radians.

Every controller's output (policy, PID, LQR) goes through :meth:`ElevatorLimits.apply`
in the env and in the autopilot alike: saturation, then the rate limit relative to the
previous command.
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
class ActionSpec:
    """How a policy action in [-1, 1] becomes an elevator command.

    - ``deflection`` (the seed's): command = action × limit (±15°).
    - ``rate``: the action is an elevator rate, ±1 = ± the rate limit, integrated into the
      previous command: command = previous + action × rate_limit × dt. This makes the
      policy's output smooth by construction (see docs/design.md).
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
