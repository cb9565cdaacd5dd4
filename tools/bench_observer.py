"""The flight computer's longitudinal observation, per frame, for each layout.

    python tools/bench_observer.py [--frames N] [--repeats R] [--json]

Times ``LongObserver.observe`` for one aircraft (the autopilot's path: floats, no numpy until
the final array) on a recorded-like stream of frames (a slow climb with noise), for
``long_default`` (the peer: no estimator), ``long_rel`` (the moment observer) and
``long_est`` (both observers), in one process and interleaved, with the shipped
longitudinal actor's forward pass (``Policy.act``) beside them for scale: what else the
frame costs. Each figure is the best of ``--repeats`` runs, in µs per frame.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

LAYOUTS = ("long_default", "long_rel", "long_est")


def frames(n: int, seed: int = 0) -> list[tuple[float, ...]]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.02
    theta = 0.03 * np.sin(0.3 * t) + rng.normal(0, 3e-4, n)
    q = np.gradient(theta, 0.02)
    v = 50.0 + 0.5 * np.sin(0.1 * t)
    alpha = 0.02 + 0.005 * np.sin(0.2 * t)
    de = -0.02 + 0.01 * np.sin(0.5 * t)
    thr = 0.5 + 0.1 * np.sin(0.05 * t)
    return [tuple(float(x) for x in row) for row in zip(theta, q, v, alpha, de, thr)]


def time_layout(layout: str, stream: list[tuple[float, ...]]) -> float:
    from rlpilot.autopilot.observation import LongObservationSpec, LongObserver
    from rlpilot.autopilot.trim_table import trim_table

    obs = LongObserver(LongObservationSpec(layout), trim_table())
    goal, vg = math.radians(2.0), 52.0
    observe = obs.observe
    t0 = time.perf_counter()
    for th, q, v, al, de, thr in stream:
        observe(th, q, v, goal, vg, de, thr, al)
    return (time.perf_counter() - t0) / len(stream) * 1e6


def time_actor(stream_len: int) -> float:
    from rlpilot.autopilot.policy_file import LONG_POLICY_NAME, load_long_policy, shipped_policy

    pol = load_long_policy(shipped_policy(LONG_POLICY_NAME))
    x = np.zeros(9, dtype=np.float32)
    t0 = time.perf_counter()
    for _ in range(stream_len):
        pol.act(x)
    return (time.perf_counter() - t0) / stream_len * 1e6


def run(n: int, repeats: int) -> dict[str, float]:
    stream = frames(n)
    for lay in LAYOUTS:  # warm-up: imports, trim table, first calls
        time_layout(lay, stream[:200])
    best = {k: math.inf for k in (*LAYOUTS, "actor")}
    for _ in range(repeats):
        for lay in LAYOUTS:
            best[lay] = min(best[lay], time_layout(lay, stream))
        best["actor"] = min(best["actor"], time_actor(min(n, 20_000)))
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=50_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.frames < 10 or args.repeats < 1:
        ap.error(f"expected --frames >= 10 and --repeats >= 1, got {args.frames} and {args.repeats}")
    from rlpilot.tables import render

    r = run(args.frames, args.repeats)
    peer = r["long_default"]
    rows = [(f"observe, {lay}" + (" (peer)" if lay == "long_default" else ""), f"{r[lay]:.2f}", f"{r[lay] / peer:.2f}")
            for lay in LAYOUTS]
    rows.append(("the shipped actor's forward pass (for scale)", f"{r['actor']:.2f}", f"{r['actor'] / peer:.2f}"))
    print(render(["what (one aircraft, per frame)", "µs", "× peer"], rows, align=["left", "right", "right"]))
    if args.json:
        print(json.dumps({k: round(v, 3) for k, v in r.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
