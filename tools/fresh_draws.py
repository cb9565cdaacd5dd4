"""The longitudinal off-nominal bar on plants and gusts the evaluation's scenarios never drew.

    python tools/fresh_draws.py CONTROLLER ... [--seed N] [--plants K] [--gusts M] [--json]

``rlpilot eval --model longitudinal --scenario perturbed|gusty`` flies fixed draws (four
plants, five gust seeds), and whatever is chosen by looking at them (a policy, an
estimator's time constant) is chosen on them. This flies the same cases (the pitch steps
±2, ±4° and the 50 → 55 → 45 → 50 m/s sequence) on ``K`` fresh plants drawn from ``--seed``
as the scenario draws its own (moment coefficients ±20 %, mass ±10 %, thrust ±15 %, the
50 ms servo lag) and in light turbulence with ``M`` fresh gust seeds, and prints, per
controller (a baseline name or a longitudinal policy file), how many cases meet the
off-nominal bar (rlpilot/models/longitudinal/bar.py), the envelope exits, and the pitch steps
beyond their plant's holdable pitch (airspeed SSE reported, not barred).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def fresh_scenarios(seed: int, plants: int, gusts: int):
    from rlpilot.models.longitudinal.scenarios import PERTURBED_LAG_S, Scenario, off_nominal_cases
    from rlpilot.sim.disturbance import GUST_PRESETS, NOISE_PRESETS, draw_aero_scale

    rng = np.random.default_rng(seed)
    cases = []
    for k in range(plants):
        aero = tuple(float(v) for v in draw_aero_scale(rng, 20.0))
        mass, thrust = float(rng.uniform(0.9, 1.1)), float(rng.uniform(0.85, 1.15))
        cases += [replace(c, label=f"{c.label} (fresh{k}: m {mass:.3f}, T {thrust:.3f})")
                  for c in off_nominal_cases(aero_scale=aero, mass_scale=mass, thrust_scale=thrust,
                                             lag_s=PERTURBED_LAG_S)]
    g, n = GUST_PRESETS["light"], NOISE_PRESETS["low"]
    gusty = [replace(c, label=f"{c.label} (gust seed {seed * 1000 + j})", gust=g, noise=n, seed=seed * 1000 + j)
             for j in range(gusts) for c in off_nominal_cases()]
    return (Scenario("perturbed-fresh", f"{plants} fresh plants, seed {seed}", tuple(cases)),
            Scenario("gusty-fresh", f"{gusts} fresh gust seeds per case, seed {seed}", tuple(gusty)))


def measure(spec: str, scenarios) -> dict:
    from rlpilot.autopilot.policy_file import LongPolicyController, load_long_policy
    from rlpilot.evaluate import run_scenario
    from rlpilot.models.longitudinal.bar import beyond_holdable, envelope_exits, off_nominal_failures

    out = {}
    for sc in scenarios:
        ctl = spec if spec in ("pid", "lqr") else LongPolicyController(load_long_policy(spec))
        res = run_scenario(ctl, sc, keep_traces=True, model="longitudinal")
        out[sc.name] = {"cases": len(res), "within": len(res) - off_nominal_failures(res),
                        "exits": envelope_exits(res), "beyond_holdable": len(beyond_holdable(res))}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("controllers", nargs="+", metavar="NAME|PATH")
    ap.add_argument("--seed", type=int, default=1, help="the draws' seed (the scenarios' own: 20241, 7100)")
    ap.add_argument("--plants", type=int, default=8)
    ap.add_argument("--gusts", type=int, default=4)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.plants < 1 or args.gusts < 1:
        ap.error(f"expected --plants and --gusts >= 1, got {args.plants} and {args.gusts}")
    for c in args.controllers:
        if c not in ("pid", "lqr") and not Path(c).is_file():
            ap.error(f"expected pid, lqr or a policy file, got {c!r} (no such file)")
    from rlpilot.tables import render

    scenarios = fresh_scenarios(args.seed, args.plants, args.gusts)
    try:
        results = {c: measure(c, scenarios) for c in args.controllers}
    except ValueError as exc:  # a policy file that is not a longitudinal one: one line
        print(f"fresh_draws: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    rows = []
    for c, r in results.items():
        p, g = r["perturbed-fresh"], r["gusty-fresh"]
        rows.append((c, f"{p['within']} of {p['cases']}", str(p["exits"]), str(p["beyond_holdable"]),
                     f"{g['within']} of {g['cases']}", str(g["exits"])))
    print(f"off-nominal bar on fresh draws (seed {args.seed}: {args.plants} plants, {args.gusts} gust seeds)")
    print(render(["controller", "perturbed within", "exits", "beyond holdable", "gusty within", "exits"], rows,
                 align=["left"] + ["right"] * 5))
    if args.json:
        print(json.dumps({"seed": args.seed, "results": results}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
