"""Benchmark the 6-DOF plant on JSBSim against the 3-DOF plant, in one run.

Usage::

    python tools/bench_sixdof.py [--steps N] [--repeats R] [--json]

Per control period (0.02 s) of each plant, interleaved so all see the same machine load, the
best of ``--repeats``: ``LongPlant.step`` (3-DOF, rlpilot's kernel), and ``SixDofPlant.step``
of the seed aircraft and of ``jsbsim:c172p`` (rlpilot's four actuators, 6 JSBSim steps of
1/300 s). Small random commands about trim. Also µs per JSBSim step (a period / 6) and the
ratio to the 3-DOF step. (A new file beside tools/bench_sim.py, which another change edits.)
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import numpy as np


def _time(step, cmds) -> float:
    t0 = time.perf_counter()
    for c in cmds:
        step(*c)
    return (time.perf_counter() - t0) / len(cmds)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from rlpilot.sim.longitudinal import LongPlant
    from rlpilot.sim.sixdof.plant import SixDofPlant

    rng = np.random.default_rng(0)
    noise = rng.uniform(-0.02, 0.02, (args.steps, 4))
    long_plant = LongPlant()
    de, thr = long_plant.elevator, long_plant.throttle
    plants = {"3-DOF LongPlant": (long_plant, [(de + 0.2 * n[1] * 0.26, thr + n[2]) for n in noise])}
    for ac in ("seed", "jsbsim:c172p"):
        p = SixDofPlant(ac)
        plants[f"6-DOF {ac}"] = (p, [tuple(np.add(p.trim.controls, n)) for n in noise])
    best = {k: float("inf") for k in plants}
    for _ in range(args.repeats):
        for name, (p, cmds) in plants.items():
            p.reset()
            best[name] = min(best[name], _time(p.step, cmds))
    base = best["3-DOF LongPlant"]
    print(f"one control period (0.02 s), best of {args.repeats} x {args.steps} steps, {platform.processor() or platform.machine()}")
    print(f"{'plant':<22}{'µs/period':>12}{'µs/JSBSim step':>16}{'x 3-DOF':>10}")
    for name, t in best.items():
        per = f"{t / 6 * 1e6:.2f}" if name.startswith("6-DOF") else "-"
        print(f"{name:<22}{t * 1e6:>12.2f}{per:>16}{t / base:>10.1f}")
    if args.json:
        print(json.dumps({k: v * 1e6 for k, v in best.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
