"""``rlpilot trim``: the longitudinal trim, linear modes and the engine's bounds.

    rlpilot trim --airspeed 50 [--gamma-deg 0] [--aircraft FILE]
    rlpilot trim --table            # level flight at 42, 50 and 60 m/s, side by side
"""

from __future__ import annotations

import argparse
import math

from rlpilot.errors import CliError
from rlpilot.tables import render

TABLE_AIRSPEEDS = (42.0, 50.0, 60.0)


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("--airspeed", type=float, default=None, metavar="M_S",
                   help="true airspeed [m/s] (default: the aircraft file's flight condition)")
    p.add_argument("--gamma-deg", type=float, default=0.0, metavar="DEG",
                   help="flight-path angle [deg], positive climbing (default 0: level)")
    p.add_argument("--aircraft", metavar="TOML", default=None,
                   help="aircraft file (default: the shipped seed aircraft)")
    p.add_argument("--table", action="store_true",
                   help=f"level flight at {', '.join(f'{v:g}' for v in TABLE_AIRSPEEDS)} m/s")


def rows_for(cfg, airspeed: float, gamma_rad: float) -> list[tuple[str, str]]:
    """(quantity, value) rows of one trim: attitude, controls, modes, bounds."""
    from rlpilot.sim.longitudinal import holdable_pitch_range, linearize, modes, trim

    t = trim(cfg, airspeed, gamma_rad)
    m = modes(linearize(cfg, t)[0])
    lo, hi = holdable_pitch_range(cfg, airspeed)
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


def main(args: argparse.Namespace) -> int:
    from rlpilot.sim.aircraft import ConfigError, default_config, load_config

    try:
        cfg = load_config(args.aircraft) if args.aircraft else default_config()
    except ConfigError as exc:
        raise CliError(str(exc)) from None
    for name, value in (("--airspeed", args.airspeed), ("--gamma-deg", args.gamma_deg)):
        if value is not None and not math.isfinite(value):
            raise CliError(f"expected a finite {name}, got {value!r}")
    if args.airspeed is not None and not 0 < args.airspeed <= 150:
        raise CliError(f"expected --airspeed in (0, 150] m/s, got {args.airspeed:g}")
    if not -30 <= args.gamma_deg <= 30:
        raise CliError(f"expected --gamma-deg in -30..30, got {args.gamma_deg:g}")
    speeds = TABLE_AIRSPEEDS if args.table else (
        cfg.flight_condition.airspeed_m_s if args.airspeed is None else args.airspeed,)
    try:
        columns = [rows_for(cfg, v, math.radians(args.gamma_deg)) for v in speeds]
    except ValueError as exc:
        raise CliError(str(exc)) from None
    headers = ["quantity"] + [f"{v:g} m/s" for v in speeds]
    rows = [[columns[0][i][0]] + [c[i][1] for c in columns] for i in range(len(columns[0]))]
    title = (f"Longitudinal trim ({'level' if args.gamma_deg == 0 else f'γ = {args.gamma_deg:g}°'}, "
             f"ρ = {cfg.flight_condition.air_density_kg_m3:g} kg/m³)")
    print(render(headers, rows, align=["left"] + ["right"] * len(speeds), title=title))
    return 0
