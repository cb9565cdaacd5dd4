"""The actor's cost per decision: onnxruntime (the exported ONNX, ``rlpilot export --onnx``)
next to numpy (``Policy.act``, what the autopilot flies), for every shipped policy.

    python tools/bench_onnx.py [--decisions N] [--repeats R] [--json]

Each actor is handed one observation (1, d) at a time, as the flight computer does at
50 Hz, on observations from a flight (the nominal scenario's, recorded once); both
backends run in the same process, interleaved, one thread each (onnxruntime: intra/inter
op threads 1, as the autopilot sets it; numpy: BLAS limited to one thread). Each figure is
the best of ``--repeats`` runs, in µs per decision; the table also shows the largest
difference between the two actions over those observations.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def observations(policy, n: int) -> np.ndarray:
    """``n`` observations the policy's flight computer hands its actor in flight."""
    from rlpilot.autopilot.policy_file import LongPolicyController, PolicyController

    seen: list[np.ndarray] = []

    class Tap:
        def act(self, obs):
            seen.append(np.array(obs, dtype=np.float32))
            return policy.act(obs)

    long = policy.meta.get("model") == "longitudinal"
    ctrl = LongPolicyController(policy) if long else PolicyController(policy)
    ctrl.policy = Tap()
    from rlpilot.evaluate import get_scenario, simulate

    model = policy.meta.get("model", "pitch")
    cases = get_scenario("nominal", model).cases
    while len(seen) < n:
        for case in cases:
            ctrl.reset()
            simulate(ctrl, case, model=model)
    return np.array(seen[:n])


def per_decision_us(act, obs: np.ndarray, repeats: int) -> float:
    best = float("inf")
    rows = [o.reshape(1, -1) for o in obs]
    for _ in range(repeats):
        t0 = time.perf_counter()
        for x in rows:
            act(x)
        best = min(best, (time.perf_counter() - t0) / len(rows))
    return best * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decisions", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    a = ap.parse_args(argv)
    from threadpoolctl import threadpool_limits

    from rlpilot.autopilot.onnx_policy import load_onnx_policy, policy_meta_text, save_onnx
    from rlpilot.autopilot.policy_file import load_policy, shipped_policies, shipped_policy

    rows = []
    with tempfile.TemporaryDirectory() as d, threadpool_limits(1):
        for name in shipped_policies():
            src = shipped_policy(name)
            pol = load_policy(src)
            path = save_onnx(pol, Path(d) / (Path(name).stem + ".onnx"), policy_meta_text(src))
            ox = load_onnx_policy(path)
            obs = observations(pol, a.decisions)
            diff = float(np.abs(ox.act(obs) - pol.act(obs)).max())
            t_np = t_ox = float("inf")
            for _ in range(2):  # interleaved: neither backend gets the warmer machine
                t_np = min(t_np, per_decision_us(pol.act, obs, a.repeats))
                t_ox = min(t_ox, per_decision_us(ox.act, obs, a.repeats))
            macs = sum(w.size for w, _ in pol.weights)
            rows.append({"policy": name, "model": pol.meta.get("model", "pitch"), "macs": macs,
                         "numpy_us": round(t_np, 2), "onnxruntime_us": round(t_ox, 2), "max_abs_diff": diff})
    if a.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'policy':32s} {'model':12s} {'MACs':>7s} {'numpy µs':>9s} {'onnxruntime µs':>15s} {'max |Δa|':>9s}")
    for r in rows:
        print(f"{r['policy']:32s} {r['model']:12s} {r['macs']:7d} {r['numpy_us']:9.2f} {r['onnxruntime_us']:15.2f} "
              f"{r['max_abs_diff']:9.1e}")
    print(f"(best of {a.repeats} x 2 interleaved runs of {a.decisions} single decisions, one thread each)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
