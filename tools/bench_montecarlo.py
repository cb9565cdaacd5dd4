"""Benchmark ``rlpilot eval --monte-carlo N`` per model, beside the fixed ``rlpilot eval
--scenario all`` as the peer, in one run (both see the same machine load).

Usage::

    python tools/bench_montecarlo.py [--n 10000] [--seed 0] [--repeats 1] [--json]

Each command runs as its own process (as a user runs it: interpreter start, imports, numba's
cached kernel, the tables and, for the Monte-Carlo, the JSON; no PNG) with the controllers
pid, lqr and the shipped policy, peer first, then the Monte-Carlo, ``--repeats`` times
interleaved; the best (fastest) of each is printed with the Monte-Carlo's own flying time
(from its JSON) and its rate in aircraft-steps per second (plants × 33 steps × 300
frames × controllers × 2 columns). The longitudinal Monte-Carlo is not built yet: its row
says so. Timings on a shared machine are noisy: compare a run's two columns, not runs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONTROLLERS = ("pid", "lqr", "rlpilot/data/policies/ddpg.safetensors")
STEPS, FRAMES, COLUMNS = 33, 300, 2


def _timed(args: list[str], env: dict[str, str]) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "rlpilot", *args], cwd=ROOT, env=env, check=True,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def bench(n: int, seed: int = 0, repeats: int = 1) -> dict:
    """The best wall time of the peer and of the pitch Monte-Carlo at ``n`` plants."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    peer, mc, flying = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            peer.append(_timed(["eval", "--scenario", "all", "--compare", *CONTROLLERS, "--no-plot"], env))
            mc.append(_timed(["eval", "--monte-carlo", str(n), "--seed", str(seed), "--compare", *CONTROLLERS,
                              "--no-plot", "--out", tmp], env))
            flying.append(json.loads((Path(tmp) / "montecarlo_pitch.json").read_text())["seconds"])
    steps = n * STEPS * FRAMES * len(CONTROLLERS) * COLUMNS
    return {"n": n, "peer_eval_all_s": min(peer), "montecarlo_pitch_s": min(mc),
            "montecarlo_pitch_flying_s": min(flying),
            "aircraft_steps": steps, "aircraft_steps_per_s": steps / min(flying),
            "montecarlo_longitudinal_s": None, "cpus": os.cpu_count(), "machine": platform.machine(),
            "load_average": os.getloadavg()}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=10_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    r = bench(a.n, a.seed, a.repeats)
    print(f"{'model':14s} {'N':>6s} {'monte-carlo s':>14s} {'flying s':>9s} {'M steps/s':>10s} "
          f"{'peer: eval --scenario all s':>28s}")
    print(f"{'pitch':14s} {a.n:6d} {r['montecarlo_pitch_s']:14.1f} {r['montecarlo_pitch_flying_s']:9.1f} "
          f"{r['aircraft_steps_per_s'] / 1e6:10.2f} {r['peer_eval_all_s']:28.1f}")
    print(f"{'longitudinal':14s} {'-':>6s} {'not built':>14s}")
    print(f"{r['cpus']} CPUs ({r['machine']}), load average {', '.join(f'{x:.1f}' for x in r['load_average'])}")
    if a.json:
        print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
