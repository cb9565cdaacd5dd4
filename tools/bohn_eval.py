"""Bøhn et al.'s attitude protocol on the 6-DOF model: the classical baselines (the
ArduPlane-style cascaded PID, rlpilot/models/sixdof/pid.py, and the LQR, lqr.py) over a fixed,
seeded set of episodes at each turbulence level, for each aircraft; a Markdown table with
Bøhn's (PyFly 0.1.2, X8) beside it.

    python tools/bohn_eval.py [--aircraft seed jsbsim:c172p] [--controllers pid lqr]
                              [--levels none light moderate severe] [--episodes 100] [--seed0 0]
                              [--json FILE]

``rlpilot eval --model 6dof --scenario bohn`` flies the same protocol on its first
10 episodes per level.

The protocol (step counts converted from PyFly's 0.01 s to rlpilot's 0.02 s, target scaling,
success rule, metrics): rlpilot/models/sixdof/bohn.py. docs/sixdof.md has the measured table.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from rlpilot.models.sixdof import bohn


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--aircraft", nargs="+", default=["seed", "jsbsim:c172p"])
    p.add_argument("--controllers", nargs="+", default=["pid", "lqr"], choices=("pid", "lqr"))
    p.add_argument("--levels", nargs="+", default=list(bohn.LEVELS), choices=bohn.LEVELS)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed0", type=int, default=0)
    p.add_argument("--json", default=None, metavar="FILE", help="also write the rows as JSON")
    a = p.parse_args(argv)
    if a.episodes < 1:
        p.error(f"expected --episodes >= 1, got {a.episodes}")
    t0 = time.perf_counter()
    rows = []
    for aircraft in a.aircraft:
        for name in a.controllers:
            for level in a.levels:
                rows.append({"controller": name, **bohn.evaluate(aircraft, level, a.episodes, a.seed0,
                                                                  bohn.CONTROLLERS[name])})
                print(f"{aircraft} {name} {level}: {rows[-1]['success %']:.0f} % ({rows[-1]['seconds']:.1f} s)",
                      file=sys.stderr)
    print(bohn.table(rows))
    print(f"\n{len(rows) * a.episodes} episodes in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    if a.json:
        with open(a.json, "w", encoding="utf-8") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
