"""Longitudinal flight, the physics layer: the plant, its trim and its linear model, over
:mod:`rlpilot.sim` (the names are those of :mod:`rlpilot.models.pitch.physics`, whose
docstring lists what every model's physics layer offers).

Here the plant is :class:`rlpilot.sim.longitudinal.LongPlant` (state u, w, q, theta, x, h;
the elevator and the throttle), its one kernel :func:`rlpilot.sim.longitudinal.kernel.step`;
the trim holds an airspeed and a flight-path angle, the linear model is the ODE's Jacobian
there, and the engine's bounds (:func:`holdable_pitch_range`, :func:`speed_change_time_s`)
bound what a goal may ask. :func:`trim_rows` is what ``rlpilot trim`` prints of a trim.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.longitudinal import (LongParams, LongPlant, Trim, holdable_pitch_range, linearize,
                                      modes, speed_change_time_s, trim_arrays)
from rlpilot.sim.longitudinal import trim as _trim

__all__ = ["Plant", "VARIATIONS", "make_plant", "params", "trim", "trim_command", "linearise",
           "modes", "holdable_pitch_range", "speed_change_time_s", "trim_rows"]

Plant = LongPlant
#: The per-aircraft variations of :func:`make_plant` (floats, 4 for aero_scale, or arrays per aircraft).
VARIATIONS = ("aero_scale", "mass_scale", "thrust_scale", "lag_s", "throttle_lag_s", "gust")


def make_plant(cfg: AircraftConfig | None = None, n: int | None = None,
               rng: np.random.Generator | None = None, **variations: Any) -> LongPlant:
    """One aircraft (``n`` None) or ``n`` aircraft of ``cfg`` with :data:`VARIATIONS`."""
    return LongPlant(cfg, n=n, rng=rng, **variations)


def params(cfg: AircraftConfig | None = None, aero_scale: Any = 1.0, mass_scale: Any = 1.0,
           thrust_scale: Any = 1.0) -> LongParams:
    """The longitudinal ODE's coefficients (the scales: as :class:`~rlpilot.sim.longitudinal.LongParams`)."""
    return LongParams.from_config(cfg or default_config(), aero_scale, mass_scale, thrust_scale)


def trim(cfg: AircraftConfig | None = None, airspeed_m_s: float | None = None,
         gamma_rad: float = 0.0, p: LongParams | None = None) -> Trim:
    """The steady flight at ``airspeed_m_s`` (default: the config's) and ``gamma_rad``, checked
    (ValueError where the engine or the elevator cannot hold it)."""
    return _trim(cfg, airspeed_m_s, gamma_rad, params=p)


def trim_command(p: LongParams, airspeed_m_s: Any, gamma_rad: Any = 0.0) -> tuple[Any, Any]:
    """(elevator [rad], throttle) of the trim on coefficients ``p`` (floats or arrays), unchecked."""
    t = trim_arrays(p, airspeed_m_s, gamma_rad)
    return t.elevator_rad, t.throttle


def linearise(cfg: AircraftConfig | None = None, at: Trim | None = None,
              p: LongParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of ``x' = A x + B u`` at the trim ``at`` (default: level at the config's airspeed),
    x = (u, w, q, theta), u = (elevator, throttle)."""
    return linearize(cfg, at, p)


def trim_rows(cfg: AircraftConfig, airspeed_m_s: float, gamma_rad: float) -> list[tuple[str, str]]:
    """(quantity, value) rows of one trim: attitude, controls, modes, bounds (``rlpilot trim``)."""
    t = trim(cfg, airspeed_m_s, gamma_rad)
    m = modes(linearise(cfg, t)[0])
    lo, hi = holdable_pitch_range(cfg, airspeed_m_s)
    return [
        ("airspeed (m/s)", f"{t.airspeed_m_s:.2f}"),
        ("flight-path angle γ (deg)", f"{math.degrees(t.gamma_rad):.3f}"),
        ("angle of attack α (deg)", f"{math.degrees(t.alpha_rad):.3f}"),
        ("pitch θ (deg)", f"{math.degrees(t.theta_rad):.3f}"),
        ("elevator δe (deg)", f"{math.degrees(t.elevator_rad):.3f}"),
        ("throttle (0..1)", f"{t.throttle:.4f}"),
        ("thrust (N)", f"{t.thrust_n:.1f}"),
        ("short period ωn (rad/s)", f"{m.short_period_wn:.3f}"),
        ("short period ζ", f"{m.short_period_zeta:.3f}"),
        ("phugoid ωn (rad/s)", f"{m.phugoid_wn:.4f}"),
        ("phugoid ζ", f"{m.phugoid_zeta:.4f}"),
        ("phugoid period (s)", f"{m.phugoid_period_s:.2f}"),
        ("holdable θ: idle descent (deg)", f"{math.degrees(lo):.2f}"),
        ("holdable θ: full-throttle climb (deg)", f"{math.degrees(hi):.2f}"),
    ]
