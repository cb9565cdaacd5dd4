"""Benchmark a PARAM_SET flood on the parameter table with ``--params FILE``: the cost of
one accepted set on the caller's thread (the autopilot's loop) and the file writes it
causes, side by side in one run:

- ``sync``: a save on every set (what the autopilot did before: each set paid a file
  write, an fsync and a rename on the loop's thread);
- ``writer``: the writer thread (``Params.start_writer``), saves coalesced to at most one
  per ``SAVE_PERIOD_S``, then one flush;
- ``memory``: no file at all (the floor).

Prints a table: µs per set (median and p99 over ``--sets``), file writes, and the
ratio to the ``memory`` floor.

    .venv/bin/python tools/bench_param_set.py --sets 700
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from rlpilot.autopilot.params import Below, Params, ParamSpec

SPECS = [ParamSpec("THR_MIN", 0.0, 0.0, 100.0, "%", "throttle floor"),
         ParamSpec("THR_MAX", 100.0, 0.0, 100.0, "%", "throttle ceiling")] + \
        [ParamSpec(f"SR_{i}_HZ", 10.0, 0.0, 50.0, "Hz", "stream") for i in range(14)]


def run(kind: str, n: int, folder: Path) -> dict:
    path = None if kind == "memory" else folder / f"{kind}.parm"
    p = Params(SPECS, path, rules=(Below("THR_MIN", "THR_MAX"),))
    if kind == "writer":
        p.start_writer()
    costs = []
    for k in range(n):
        t0 = time.perf_counter_ns()
        p.set("THR_MAX", 1.0 + k % 99)
        costs.append((time.perf_counter_ns() - t0) * 1e-3)
    t0 = time.perf_counter()
    p.close()
    flush_ms = (time.perf_counter() - t0) * 1e3
    costs.sort()
    return {"kind": kind, "p50_us": statistics.median(costs), "p99_us": costs[int(0.99 * (n - 1))],
            "writes": p.saves, "flush_ms": flush_ms}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sets", type=int, default=700, help="PARAM_SETs in the flood (default 700)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rows = [run(kind, args.sets, Path(tmp)) for kind in ("memory", "sync", "writer")]
    floor = rows[0]["p50_us"]
    print(f"{'kind':<8} {'p50 us':>9} {'p99 us':>9} {'writes':>7} {'flush ms':>9} {'p50 / memory':>13}")
    for r in rows:
        print(f"{r['kind']:<8} {r['p50_us']:>9.1f} {r['p99_us']:>9.1f} {r['writes']:>7d} {r['flush_ms']:>9.2f} "
              f"{r['p50_us'] / floor:>13.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
