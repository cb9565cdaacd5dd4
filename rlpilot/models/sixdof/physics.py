"""Six degrees of freedom, the physics layer: the plant, its trim and its linear model, over
:mod:`rlpilot.sim.sixdof` (the names of the other models' physics layers where they apply).

- ``Plant``: :class:`rlpilot.sim.sixdof.plant.SixDofPlant`, one JSBSim aircraft (``seed`` or
  ``jsbsim:NAME``); :func:`make_plant` builds one (JSBSim flies one aircraft per
  ``FGFDMExec``: a batch is many plants, in processes); ``VARIATIONS``: none yet (part 2);
- :func:`trim`: level flight or a coordinated turn (rlpilot's trim on the seed, JSBSim's on
  the others); :func:`linearise`: (A, B) by finite differences on JSBSim, x = (u, v, w, p, q,
  r, φ, θ), u = (aileron, elevator, throttle, rudder); :func:`modes` the five classical modes;
- :func:`trim_rows`: what ``rlpilot trim`` prints of one trim (level flight: γ = 0);
  :func:`table_rows`: three airspeeds, level and a 30° turn (``rlpilot trim --model 6dof``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.sixdof.fdm import SEED, Settings
from rlpilot.sim.sixdof.modes import linearize, modes
from rlpilot.sim.sixdof.plant import SixDofPlant
from rlpilot.sim.sixdof.table import TABLE_AIRSPEEDS, TABLE_BANKS_DEG, table_rows, trim_and_modes
from rlpilot.sim.sixdof.trim import Trim

__all__ = ["Plant", "VARIATIONS", "make_plant", "trim", "linearise", "modes", "trim_rows", "trim_table", "table_rows",
           "trim_and_modes", "TABLE_AIRSPEEDS", "TABLE_BANKS_DEG"]

Plant = SixDofPlant
VARIATIONS: tuple[str, ...] = ()


def make_plant(cfg: AircraftConfig | None = None, n: int | None = None, rng: Any = None, *,
               aircraft: str = SEED, settings: Settings | None = None) -> SixDofPlant:
    """One 6-DOF aircraft, trimmed level at its default airspeed (``n`` must be None; ``rng``
    is unused: JSBSim's turbulence takes ``settings.seed``)."""
    if n is not None:
        raise ValueError(f"expected n=None (JSBSim flies one aircraft per FGFDMExec), got n={n!r}")
    return SixDofPlant(aircraft, cfg, settings)


def trim(plant: SixDofPlant, airspeed_m_s: float | None = None, bank_rad: float = 0.0) -> Trim:
    """Trim ``plant`` level (or in a coordinated turn at ``bank_rad``) and start it there."""
    return plant.reset(airspeed_m_s, bank_rad)


def linearise(plant: SixDofPlant, at: Trim | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) at the trim ``at`` (default: the plant's last); the plant is left at that trim."""
    t = at or plant.trim
    out = linearize(plant.fdm, t, plant.settings.altitude_m)
    plant.reset(t.airspeed_m_s, t.bank_rad)
    return out


def trim_table(aircraft: str | None, airspeeds: tuple[float, ...] | None, cfg: AircraftConfig
               ) -> tuple[list[str], list[list[str]], str]:
    """``rlpilot trim --model 6dof``: (headers, rows, title) of ``aircraft`` (None: the seed
    aircraft) level and in a 30° turn, at ``airspeeds`` or its three table airspeeds."""
    name = aircraft or SEED
    headers, rows = table_rows(name, airspeeds, cfg)
    return headers, rows, f"6-DOF trim and modes on JSBSim: {name} (standard atmosphere, 4,000 ft)"


def trim_rows(cfg: AircraftConfig, airspeed_m_s: float, gamma_rad: float = 0.0,
              aircraft: str = SEED) -> list[tuple[str, str]]:
    """(quantity, value) rows of a level trim and its modes (``rlpilot trim``; γ must be 0)."""
    if gamma_rad != 0.0:
        raise ValueError(f"expected level flight (gamma 0) for the 6-DOF trim, got {math.degrees(gamma_rad):g} deg")
    headers, rows = table_rows(aircraft, (airspeed_m_s,), cfg, banks_deg=(0.0,))
    return [(r[0], r[1]) for r in rows]

