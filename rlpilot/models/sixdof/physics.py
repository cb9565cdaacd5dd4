"""The 6-DOF model's physics layer: the plant factory, trim, linearisation and the modes
table (rlpilot.sim.sixdof does the work; docs/sixdof.md)."""

from __future__ import annotations

from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.sixdof.fdm import Settings
from rlpilot.sim.sixdof.modes import linearize, modes
from rlpilot.sim.sixdof.plant import SixDofPlant
from rlpilot.sim.sixdof.table import TABLE_AIRSPEEDS, TABLE_BANKS_DEG, table_rows, trim_and_modes
from rlpilot.sim.sixdof.trim import trim

__all__ = ["make_plant", "trim", "linearize", "modes", "trim_and_modes", "table_rows", "TABLE_AIRSPEEDS",
           "TABLE_BANKS_DEG"]


def make_plant(aircraft: str = "seed", cfg: AircraftConfig | None = None,
               settings: Settings | None = None) -> SixDofPlant:
    """One 6-DOF aircraft (``seed`` or ``jsbsim:NAME``), trimmed level at its default airspeed."""
    return SixDofPlant(aircraft, cfg, settings)
