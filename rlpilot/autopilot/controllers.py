"""The controller interface shared by the policy, PID and LQR of every model, and the
flight computer that puts every controller behind its command limits.

A controller maps a :class:`Measurement` (and the previous command) to a command: the
elevator [rad], or (elevator [rad], throttle 0..1) for a model with a throttle. It may keep
state (integrators, observation memory); ``reset`` clears it. The :class:`FlightComputer`
applies the limits (:class:`~rlpilot.autopilot.limits.ElevatorLimits`, or
:class:`~rlpilot.autopilot.limits.LongLimits` on pairs) to whatever the controller asks
for, so no controller can command past them. The controllers themselves import this
interface; :func:`rlpilot.autopilot.make.make_controller` builds one by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol


@dataclass(frozen=True)
class Measurement:
    """What the flight computer knows at one frame (SI units): attitude, rate and the pitch
    goal; with air data (a model with a throttle) the airspeed, α and the airspeed goal."""

    theta_rad: float
    q_rad_s: float
    theta_goal_rad: float
    airspeed_m_s: float = math.nan
    alpha_rad: float = math.nan
    airspeed_goal_m_s: float = math.nan


class Controller(Protocol):
    """Anything that flies: ``reset()`` and ``command(m, previous) -> command`` (the
    elevator [rad]; (elevator, throttle) with a throttle), before limits. ``last_raw``,
    where a controller keeps it: its last raw output (a policy's action in [-1, 1], a
    classical one's unlimited command)."""

    name: str

    def reset(self) -> None: ...

    def command(self, m: Measurement, previous: Any) -> Any: ...


class FlightComputer:
    """A controller behind the command limits (``limits.apply(command, previous)``), with
    the previous command as its memory."""

    def __init__(self, controller: Controller, limits: Any, initial_command_rad: Any = 0.0):
        self.controller = controller
        self.limits = limits
        self.previous = initial_command_rad

    def reset(self, initial_command_rad: Any = 0.0) -> None:
        self.controller.reset()
        self.previous = initial_command_rad

    def step(self, m: Measurement) -> Any:
        """One frame: the controller's command after saturation and rate limit."""
        raw = self.controller.command(m, self.previous)
        pair = isinstance(raw, tuple)
        if not all(math.isfinite(x) for x in (raw if pair else (raw,))):
            # a pair's fault has always been a ValueError (its fault reason names the type)
            raise (ValueError if pair else ControllerFault)(
                f"{self.controller.name} returned a non-finite command {raw!r}")
        cmd = self.limits.apply(raw, self.previous)
        self.previous = cmd
        return cmd


class ControllerFault(RuntimeError):
    """A controller produced NaN/inf or raised: the caller engages its fallback."""
