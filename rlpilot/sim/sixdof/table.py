"""The trim and modes table of a 6-DOF aircraft: three true airspeeds, level flight and a
coordinated 30° turn, at 4,000 ft in JSBSim's standard atmosphere (what ``rlpilot trim --model
6dof`` is to print: :func:`table_rows`, rendered with :func:`rlpilot.tables.render`)."""

from __future__ import annotations

import math

from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.sixdof.fdm import Settings
from rlpilot.sim.sixdof.modes import Modes, linearize, modes
from rlpilot.sim.sixdof.plant import SixDofPlant
from rlpilot.sim.sixdof.trim import Trim

#: the aircraft the 6-DOF model is tested on, and the three true airspeeds [m/s] of its table
TABLE_AIRSPEEDS = {"seed": (42.0, 50.0, 60.0), "jsbsim:c172p": (40.0, 50.0, 58.0),
                   "jsbsim:J3Cub": (25.0, 30.0, 35.0)}
TABLE_BANKS_DEG = (0.0, 30.0)


def trim_and_modes(plant: SixDofPlant, airspeed_m_s: float, bank_deg: float = 0.0) -> tuple[Trim, Modes]:
    """The trim at ``airspeed_m_s`` and bank, and the modes of the JSBSim model linearised there
    (the plant is left at that trim)."""
    t = plant.reset(airspeed_m_s, math.radians(bank_deg))
    a, _ = linearize(plant.fdm, t, plant.settings.altitude_m)
    plant.reset(airspeed_m_s, math.radians(bank_deg))
    return t, modes(a)


def table_rows(aircraft: str, airspeeds: tuple[float, ...] | None = None,
               cfg: AircraftConfig | None = None,
               banks_deg: tuple[float, ...] = TABLE_BANKS_DEG) -> tuple[list[str], list[list[str]]]:
    """(headers, rows) of the trim and modes of ``aircraft`` at three airspeeds, level and in
    a 30° turn: what ``rlpilot trim --model 6dof`` prints."""
    plant = SixDofPlant(aircraft, cfg, Settings())
    speeds = airspeeds or TABLE_AIRSPEEDS.get(aircraft, (plant.default_airspeed(),))
    cols = [(v, b, *trim_and_modes(plant, v, b)) for v in speeds for b in banks_deg]
    headers = ["quantity"] + [f"{v:g} m/s, φ {b:g}°" for v, b, _, _ in cols]
    quantities = [
        ("α (deg)", lambda t, m: f"{math.degrees(t.alpha_rad):.2f}"),
        ("β (deg)", lambda t, m: f"{math.degrees(t.beta_rad):.2f}"),
        ("θ (deg)", lambda t, m: f"{math.degrees(t.theta_rad):.2f}"),
        ("turn rate (deg/s)", lambda t, m: f"{math.degrees(t.turn_rate_rad_s):.2f}"),
        ("aileron (norm)", lambda t, m: f"{t.controls[0]:+.4f}"),
        ("elevator (norm)", lambda t, m: f"{t.controls[1]:+.4f}"),
        ("throttle", lambda t, m: f"{t.controls[2]:.4f}"),
        ("rudder (norm)", lambda t, m: f"{t.controls[3]:+.4f}"),
        ("short period ωn (rad/s)", lambda t, m: f"{m.short_period_wn:.3f}"),
        ("short period ζ", lambda t, m: f"{m.short_period_zeta:.3f}"),
        ("phugoid ωn (rad/s)", lambda t, m: f"{m.phugoid_wn:.4f}"),
        ("phugoid ζ", lambda t, m: f"{m.phugoid_zeta:.4f}"),
        ("roll subsidence τ (s)", lambda t, m: f"{m.roll_tau_s:.4f}"),
        ("spiral τ (s; < 0 divergent)", lambda t, m: f"{m.spiral_tau_s:.1f}"),
        ("Dutch roll ωn (rad/s)", lambda t, m: f"{m.dutch_roll_wn:.3f}"),
        ("Dutch roll ζ", lambda t, m: f"{m.dutch_roll_zeta:.3f}"),
    ]
    rows = [[label] + [fmt(t, m) for _, _, t, m in cols] for label, fmt in quantities]
    return headers, rows
