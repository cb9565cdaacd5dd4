"""The aircraft a 6-DOF env or controller flies: ``seed`` (rlpilot's aircraft file) or
``jsbsim:NAME`` (any aircraft the ``jsbsim`` wheel ships), and its airspeed goal range."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.sixdof.fdm import SEED, is_jsbsim

#: airspeed goal ranges [m/s] of the JSBSim aircraft (the seed's: its ``[envelope]``)
V_RANGES = {"jsbsim:c172p": (35.0, 55.0), "jsbsim:J3Cub": (25.0, 35.0), "jsbsim:pa28": (40.0, 60.0)}


@dataclass(frozen=True)
class Aircraft:
    """The aircraft the env flies: ``name`` (``seed`` or ``jsbsim:NAME``) and the rlpilot
    aircraft file ``cfg`` (timing, actuators; the seed's aero), whose fields it reads through."""

    name: str
    cfg: AircraftConfig

    def __getattr__(self, key: str) -> Any:
        if key in ("name", "cfg") or key.startswith("__"):
            raise AttributeError(key)
        return getattr(self.cfg, key)


def aircraft_for(task: Any, aircraft: "AircraftConfig | Aircraft | str | None" = None) -> Aircraft:
    """``aircraft``: None (the seed), ``seed`` or ``jsbsim:NAME``, an rlpilot aircraft file
    (the seed aircraft with it) or an :class:`Aircraft`."""
    if isinstance(aircraft, Aircraft):
        return aircraft
    if isinstance(aircraft, AircraftConfig):
        return Aircraft(SEED, aircraft)
    name = SEED if aircraft is None else aircraft
    if not isinstance(name, str) or not (name == SEED or is_jsbsim(name)):
        raise ValueError(f"expected aircraft 'seed' or 'jsbsim:NAME', got {name!r:.60}")
    return Aircraft(name, default_config())


def v_range_of(aircraft: str, cfg: AircraftConfig) -> tuple[float, float]:
    """The airspeed goal range of ``aircraft``: the seed's ``[envelope]``, a JSBSim one's
    :data:`V_RANGES` (else 40..60 m/s)."""
    if aircraft == SEED:
        return cfg.envelope.airspeed_min_m_s, cfg.envelope.airspeed_max_m_s
    return V_RANGES.get(aircraft, (40.0, 60.0))
