"""Bøhn et al.'s attitude protocol on the 6-DOF model: the classical baselines (the
ArduPlane-style cascaded PID, rlpilot/models/sixdof/pid.py, and the LQR, lqr.py) over a fixed,
seeded set of episodes at each turbulence level, for each aircraft; a Markdown table with
Bøhn's (PyFly 0.1.2, X8) beside it.

    python tools/bohn_eval.py [--aircraft seed jsbsim:c172p] [--controllers pid lqr [POLICY ...]]
                              [--levels none light moderate severe] [--episodes 100] [--seed0 0]
                              [--json FILE]

A POLICY (a 6-DOF policy file, e.g. rlpilot/data/policies/ppo_6dof.safetensors) flies the
aircraft it was trained on only; its rows are named by the file's stem.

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
from pathlib import Path

from rlpilot.autopilot.policy_file import load_policy
from rlpilot.models.sixdof import bohn
from rlpilot.models.sixdof.evaluation import resolve_controller


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--aircraft", nargs="+", default=["seed", "jsbsim:c172p"])
    p.add_argument("--controllers", nargs="+", default=["pid", "lqr"], help="pid, lqr or 6-DOF policy files")
    p.add_argument("--levels", nargs="+", default=list(bohn.LEVELS), choices=bohn.LEVELS)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed0", type=int, default=0)
    p.add_argument("--json", default=None, metavar="FILE", help="also write the rows as JSON")
    a = p.parse_args(argv)
    if a.episodes < 1:
        p.error(f"expected --episodes >= 1, got {a.episodes}")
    ctls = {}
    for name in a.controllers:
        if name in bohn.CONTROLLERS:
            ctls[name] = (bohn.CONTROLLERS[name], None)
            continue
        try:
            pol = load_policy(name, expect_model="6dof")
        except (OSError, ValueError) as exc:
            p.error(f"expected --controllers pid, lqr or 6-DOF policy files, got {name!r:.80} ({exc})")
        ctls[Path(name).stem] = ((lambda env, path=name: resolve_controller(path)), pol.meta.get("aircraft", "seed"))
    t0 = time.perf_counter()
    rows = []
    for aircraft in a.aircraft:
        for name, (factory, trained_on) in ctls.items():
            if trained_on is not None and trained_on != aircraft:
                continue  # a policy flies the aircraft it was trained on
            for level in a.levels:
                rows.append({"controller": name, **bohn.evaluate(aircraft, level, a.episodes, a.seed0, factory)})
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
