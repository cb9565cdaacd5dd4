"""Pure pitch, the physics layer: the plant, its trim and its linear model, over :mod:`rlpilot.sim`.

What every model's physics layer offers the engines (they use no other name of it):

- ``Plant``: the plant class; :func:`make_plant` ``(cfg, n, rng=..., **variations)``: one
  aircraft (``n`` None, Python floats) or a batch of ``n`` (numpy arrays), the same kernel;
- ``VARIATIONS``: the per-aircraft variations :func:`make_plant` takes (names of its keywords);
- :func:`params`: the ODE's coefficients of ``cfg`` (with variations);
- :func:`trim`: the steady command of a goal on a plant's parameters; :func:`nominal_trim`:
  the flight computer's trim law on the nominal aircraft (it cannot know the true plant);
- :func:`linearise`: the continuous linear model ``x' = A x + B u (+ c)`` for the classical
  controllers.

Here the plant is :class:`rlpilot.sim.plant.Plant` (state theta, q; the elevator), the one
kernel :func:`rlpilot.sim.plant.step_physics`; the linear model is exact (the ODE is linear).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.dynamics import PlantParams, linearised, nominal_trim, short_period, trim_elevator
from rlpilot.sim.plant import Plant

__all__ = ["Plant", "VARIATIONS", "make_plant", "params", "trim", "nominal_trim", "linearise",
           "short_period"]

#: The per-aircraft variations of :func:`make_plant` (a float or 4 for aero_scale, or arrays per aircraft).
VARIATIONS = ("aero_scale", "lag_s", "gust")


def make_plant(cfg: AircraftConfig | None = None, n: int | None = None,
               rng: np.random.Generator | None = None, **variations: Any) -> Plant:
    """One aircraft (``n`` None) or ``n`` aircraft of ``cfg`` with :data:`VARIATIONS`."""
    return Plant(cfg, n=n, rng=rng, **variations)


def params(cfg: AircraftConfig | None = None, aero_scale: Any = 1.0) -> PlantParams:
    """The pitch ODE's coefficients (``aero_scale``: as :class:`~rlpilot.sim.dynamics.PlantParams`)."""
    return PlantParams.from_config(cfg or default_config(), aero_scale)


def trim(p: PlantParams, theta_rad: Any) -> Any:
    """The elevator [rad] that holds pitch ``theta_rad`` with q = 0 on coefficients ``p``."""
    return trim_elevator(theta_rad, p)


def linearise(cfg: AircraftConfig | None = None, p: PlantParams | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, c) of ``x' = A x + B de + c``, x = (theta, q) [rad, rad/s], de [rad]."""
    return linearised(p if p is not None else params(cfg))
