"""The controller interface shared by the policy, PID and LQR, and the flight computer
that puts every controller behind the same elevator limits.

A controller maps a :class:`Measurement` (and the previous elevator command) to an
elevator command [rad]. It may keep state (integrators, observation memory); ``reset``
clears it. The :class:`FlightComputer` applies :class:`~rlpilot.autopilot.limits.ElevatorLimits`
to whatever the controller asks for, so no controller can command past the limits.
The controllers themselves import this interface; :func:`rlpilot.autopilot.make.make_controller`
builds one by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from rlpilot.autopilot.limits import ElevatorLimits


@dataclass(frozen=True)
class Measurement:
    """What the flight computer knows at one frame (SI units)."""

    theta_rad: float
    q_rad_s: float
    theta_goal_rad: float


class Controller(Protocol):
    """Anything that flies: ``reset()`` and ``command(m, previous) -> elevator [rad]``."""

    name: str
    #: last raw output (policy action in [-1, 1], or the unlimited command for classical ones)
    last_raw: float

    def reset(self) -> None: ...

    def command(self, m: Measurement, previous_command_rad: float) -> float: ...


class FlightComputer:
    """A controller behind the elevator limits, with the previous command as its memory."""

    def __init__(self, controller: Controller, limits: ElevatorLimits, initial_command_rad: float = 0.0):
        self.controller = controller
        self.limits = limits
        self.previous = initial_command_rad

    def reset(self, initial_command_rad: float = 0.0) -> None:
        self.controller.reset()
        self.previous = initial_command_rad

    def step(self, m: Measurement) -> float:
        """One frame: the controller's command after saturation and rate limit [rad]."""
        raw = self.controller.command(m, self.previous)
        if not math.isfinite(raw):
            raise ControllerFault(f"{self.controller.name} returned a non-finite command {raw!r}")
        cmd = self.limits.apply(raw, self.previous)
        self.previous = cmd
        return cmd


class ControllerFault(RuntimeError):
    """A controller produced NaN/inf or raised: the caller engages its fallback."""
