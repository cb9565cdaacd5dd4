"""The 6-DOF model's trim and modes table, and the turbulence σ's JSBSim flies.

Usage::

    python tools/sixdof_table.py [--aircraft seed jsbsim:c172p jsbsim:J3Cub] [--seconds 300] [--json]

For each aircraft: level flight and a coordinated 30° turn at three true airspeeds, at 4,000 ft
in JSBSim's standard atmosphere (rlpilot.models.sixdof.physics.table_rows). Then the
turbulence: c172p trimmed level at 50 m/s, heading north, controls held, ``--seconds`` of
JSBSim's Milspec Dryden turbulence per level; σ_u, σ_v, σ_w are the standard deviations of
``atmosphere/turb-north-fps``, ``turb-east-fps``, ``turb-down-fps`` (north, east, down: the
aircraft's x, y, z, flying north wings level), in m/s.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from rlpilot.models.sixdof.physics import TABLE_AIRSPEEDS, table_rows
from rlpilot.sim.aircraft import default_config
from rlpilot.sim.sixdof.fdm import FT, TURBULENCE, Settings
from rlpilot.sim.sixdof.plant import SixDofPlant
from rlpilot.tables import render


def sigmas(seconds: float, aircraft: str = "jsbsim:c172p", airspeed_m_s: float = 50.0) -> dict:
    """level -> (σ_u, σ_v, σ_w) [m/s] measured from JSBSim's output (module docstring)."""
    out = {}
    for level in TURBULENCE:
        plant = SixDofPlant(aircraft, default_config(), Settings(turbulence=level, seed=7))
        tr = plant.reset(airspeed_m_s)
        rows = []
        for _ in range(int(round(seconds / plant.dt))):
            plant.step(*tr.controls)
            rows.append([plant.fdm[f"atmosphere/turb-{a}-fps"] * FT for a in ("north", "east", "down")])
        out[level] = tuple(float(s) for s in np.std(np.array(rows), axis=0))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aircraft", nargs="+", default=list(TABLE_AIRSPEEDS))
    ap.add_argument("--seconds", type=float, default=300.0, help="flight per turbulence level [s]")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    report = {}
    for ac in args.aircraft:
        headers, rows = table_rows(ac)
        print(render(headers, rows, align=["left"] + ["right"] * (len(headers) - 1),
                     title=f"{ac}: trim and modes at 4,000 ft, standard atmosphere"))
        print()
        report[ac] = {"headers": headers, "rows": rows}
    sig = sigmas(args.seconds)
    print(render(["level", "W20 (ft/s)", "severity", "σ_u (m/s)", "σ_v (m/s)", "σ_w (m/s)"],
                 [[lv, f"{TURBULENCE[lv][0]:g}", str(TURBULENCE[lv][1])] + [f"{s:.3f}" for s in sig[lv]]
                  for lv in TURBULENCE],
                 title=f"JSBSim Milspec Dryden turbulence, c172p at 4,000 ft, 50 m/s, {args.seconds:g} s per level"))
    report["sigmas_m_s"] = sig
    if args.json:
        print(json.dumps(report, ensure_ascii=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
