"""rlpilot's actuators in front of a JSBSim aircraft's flight control system.

Four channels, ArduPlane's servo order (:data:`CHANNELS`): 1 aileron, 2 elevator, 3 throttle,
4 rudder. Commands and positions are JSBSim's normalised units: −1..1 for the surfaces (signs
as JSBSim's FCS: aileron positive rolls right, elevator positive nose down, rudder positive
nose left) and 0..1 for the throttle. Each channel is rlpilot's one actuator model
(:func:`rlpilot.sim.actuator.servo_step`: saturation, then the lag's share of the gap, clipped
to the rate limit; the throttle :func:`rlpilot.sim.longitudinal.throttle_step`), stepped once
per physics substep; its position goes into the aircraft's FCS input (``fcs/aileron-cmd-norm``,
``fcs/elevator-cmd-norm``, ``fcs/throttle-cmd-norm``, ``fcs/rudder-cmd-norm``), which the
aircraft's own FCS maps to surface angles (:func:`surface_map` measures that map).

Rates and lags come from the rlpilot aircraft file: ``[aileron]``, ``[actuator]`` (the
elevator) and ``[rudder]`` in degrees of surface travel, ``[throttle]`` in throttle travel. On
the seed aircraft a norm of 1 is the servo's ``limit_deg``; on a JSBSim aircraft it is the
larger end of that aircraft's own travel (c172p's elevator: −28°..+23°, so 60°/s is
60/28 norm/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rlpilot.sim.actuator import ServoParams, servo_step
from rlpilot.sim.aircraft import AircraftConfig, Throttle
from rlpilot.sim.longitudinal import ThrottleParams, throttle_step

#: (channel, ArduPlane servo output) in servo order
CHANNELS = (("aileron", 1), ("elevator", 2), ("throttle", 3), ("rudder", 4))
NAMES = tuple(c for c, _ in CHANNELS)
FCS_INPUT = {c: f"fcs/{c}-cmd-norm" for c in NAMES}
#: the surface position each channel moves (JSBSim's FCS properties; the left aileron)
SURFACE_RAD = {"aileron": "fcs/left-aileron-pos-rad", "elevator": "fcs/elevator-pos-rad",
               "rudder": "fcs/rudder-pos-rad"}


@dataclass(frozen=True)
class ChannelSpec:
    """One channel: its servo output, FCS input, the surface angles [deg] its FCS gives at
    norm −1, 0 and +1 (None for the throttle), rate limit [norm/s] and lag time constant [s]."""

    name: str
    servo: int
    fcs_input: str
    deg_at: tuple[float, float, float] | None
    rate_limit_per_s: float
    lag_s: float


def surface_map(fdm: Any) -> dict[str, tuple[float, float, float]]:
    """Per surface, its angle [deg] at norm −1, 0, +1 through the aircraft's FCS (measured:
    the command set, the FCS run with integration suspended, the position read)."""
    out = {}
    saved = {c: fdm[FCS_INPUT[c]] for c in SURFACE_RAD}
    for c, prop in SURFACE_RAD.items():
        row = []
        for v in (-1.0, 0.0, 1.0):
            fdm[FCS_INPUT[c]] = v
            fdm.suspend_integration()
            fdm.run()
            fdm.resume_integration()
            row.append(math.degrees(fdm[prop]))
        fdm[FCS_INPUT[c]] = saved[c]
        out[c] = tuple(row)
    return out


def channel_specs(cfg: AircraftConfig, deg_at: dict[str, tuple[float, float, float]],
                  seed: bool) -> tuple[ChannelSpec, ...]:
    """The four channels of an aircraft whose FCS maps norms to ``deg_at`` (module docstring)."""
    servos = {"aileron": cfg.aileron, "elevator": cfg.actuator, "rudder": cfg.rudder}
    out = []
    for name, servo in CHANNELS:
        if name == "throttle":
            out.append(ChannelSpec(name, servo, FCS_INPUT[name], None, cfg.throttle.rate_limit_per_s,
                                   cfg.throttle.lag_s))
            continue
        act = servos[name]
        travel = act.limit_deg if seed else max(abs(deg_at[name][0]), abs(deg_at[name][2]))
        out.append(ChannelSpec(name, servo, FCS_INPUT[name], deg_at[name], act.rate_limit_deg_s / travel,
                               act.lag_s))
    return tuple(out)


class Actuators:
    """The four channels' positions, stepped one physics substep ``h`` [s] at a time."""

    def __init__(self, specs: tuple[ChannelSpec, ...], h: float):
        self.specs = specs
        self.h = h
        self._servo = []
        for s in specs:
            if s.name == "throttle":
                self._servo.append(ThrottleParams.from_config(Throttle(s.rate_limit_per_s, s.lag_s), h))
            else:
                gain = -math.expm1(-h / s.lag_s) if s.lag_s > 0 else 1.0
                self._servo.append(ServoParams(1.0, s.rate_limit_per_s * h, gain))
        self.positions = [0.0, 0.0, 0.0, 0.0]

    def reset(self, positions: tuple[float, float, float, float]) -> None:
        self.positions = [float(p) for p in positions]

    def step(self, commands: tuple[float, float, float, float]) -> list[float]:
        """Move every channel one substep toward its command (aileron, elevator, throttle,
        rudder); returns the new positions."""
        pos = self.positions
        for i, (c, sp) in enumerate(zip(commands, self._servo)):
            pos[i] = throttle_step(pos[i], float(c), sp) if i == 2 else servo_step(pos[i], float(c), sp)
        return list(pos)
