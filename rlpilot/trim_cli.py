"""``rlpilot trim``: the longitudinal trim, linear modes and the engine's bounds (the rows are
the model's, :func:`trim_model`'s physics layer ``trim_rows``).

    rlpilot trim --airspeed 50 [--gamma-deg 0] [--aircraft FILE]
    rlpilot trim --table            # level flight at 42, 50 and 60 m/s, side by side
    rlpilot trim --model 6dof [--aircraft jsbsim:c172p] [--airspeed 50]   # level and a 30° turn, all modes
    rlpilot trim ... --json         # the same table as one JSON object (docs/results/trim_6dof_*.json)

A model's physics layer gives ``trim_rows`` (one trim's rows) or ``trim_table`` (the whole
table: headers, rows, title).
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
    p.add_argument("--json", action="store_true", help="print one JSON object (title, headers, rows)")
    p.add_argument("--model", choices=trim_models(), default=None,
                   help="the model (default: the longitudinal trim); 6dof: JSBSim, the seed aircraft or "
                        "--aircraft jsbsim:NAME, level and in a 30° turn at three airspeeds")


def trim_models() -> list[str]:
    """The models whose physics layer has a trim to print (pure pitch has none)."""
    from rlpilot import models

    return [m.name for m in models.all_models("physics")
            if hasattr(m.physics, "trim_table") or hasattr(m.physics, "trim_rows")]


def trim_model(name: str | None = None):
    """The model ``rlpilot trim`` tabulates: ``name``, or the first with ``trim_rows`` (a
    trim at an airspeed and a flight-path angle)."""
    from rlpilot import models

    if name is not None:
        return models.get(name)
    return next(m for m in models.all_models("physics") if hasattr(m.physics, "trim_rows"))


def _table(model, args: argparse.Namespace) -> int:
    """A model's whole table (``trim_table``): its own aircraft names (``jsbsim:NAME``) too."""
    from rlpilot.sim.aircraft import ConfigError, default_config, load_config

    name = args.aircraft or None
    try:
        cfg = load_config(name) if name and not name.startswith("jsbsim:") else default_config()
        headers, rows, title = model.physics.trim_table(name if name and name.startswith("jsbsim:") else None,
                                                        None if args.airspeed is None else (args.airspeed,), cfg)
    except (ConfigError, ValueError) as exc:
        raise CliError(str(exc).splitlines()[0]) from None
    return _print(headers, rows, title, args)


def _print(headers: list[str], rows: list[list[str]], title: str, args: argparse.Namespace) -> int:
    if getattr(args, "json", False):
        import json

        print(json.dumps({"title": title, "headers": list(headers), "rows": [list(r) for r in rows]}))
    else:
        print(render(headers, rows, align=["left"] + ["right"] * (len(headers) - 1), title=title))
    return 0


def main(args: argparse.Namespace) -> int:
    from rlpilot.sim.aircraft import ConfigError, default_config, load_config

    for name, value in (("--airspeed", args.airspeed), ("--gamma-deg", args.gamma_deg)):
        if value is not None and not math.isfinite(value):
            raise CliError(f"expected a finite {name}, got {value!r}")
    model = trim_model(getattr(args, "model", None))
    if hasattr(model.physics, "trim_table"):
        if args.gamma_deg != 0.0:
            raise CliError(f"expected level flight (--gamma-deg 0) with --model {model.name}, got {args.gamma_deg:g}")
        return _table(model, args)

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
    rows_for = model.physics.trim_rows
    try:
        columns = [rows_for(cfg, v, math.radians(args.gamma_deg)) for v in speeds]
    except ValueError as exc:
        raise CliError(str(exc)) from None
    headers = ["quantity"] + [f"{v:g} m/s" for v in speeds]
    rows = [[columns[0][i][0]] + [c[i][1] for c in columns] for i in range(len(columns[0]))]
    title = (f"Longitudinal trim ({'level' if args.gamma_deg == 0 else f'γ = {args.gamma_deg:g}°'}, "
             f"ρ = {cfg.flight_condition.air_density_kg_m3:g} kg/m³)")
    return _print(headers, rows, title, args)
