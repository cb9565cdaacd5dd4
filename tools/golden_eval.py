"""Record (or check) what ``rlpilot eval --scenario all --json --no-plot`` prints for every
controller of every model: the reference tests/test_eval_unchanged.py holds the code to.

    python tools/golden_eval.py            # check: one line per run, exit 1 on a change
    python tools/golden_eval.py --write    # record tests/data/eval_golden.json.gz anew

Record anew only for a change meant to move the figures, and say so in the commit.

The runs pin the numeric kernels (:data:`PINNED`), so that the figures do not depend on the
machine's CPU: OpenBLAS (numpy's and scipy's linear algebra, the policies' matrix products)
on its Haswell kernels and numpy's own loops without their AVX-512 variants, one BLAS thread.
Unpinned, an AVX2 machine and an AVX-512 one differ in the last bits of a matrix product or
an LQR gain, and a long perturbed flight (or the thesis' chattering agent) carries that to
1e-5 of a figure, or across a settling band (measured: 2026-12-22, the reference recorded on
an AVX-512 machine, checked on an AVX2 one). Any x86-64 CPU with AVX2 runs these kernels.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = ROOT / "tests" / "data" / "eval_golden.json.gz"
POLICIES = "rlpilot/data/policies"
#: (model, controller): the classical controllers and every shipped policy file.
RUNS = [("pitch", c) for c in ("lqr", "pid", "pid_seed", f"{POLICIES}/ddpg.safetensors",
                                f"{POLICIES}/ddpg_seed.safetensors")] \
    + [("longitudinal", c) for c in ("lqr", "pid", f"{POLICIES}/ddpg_longitudinal.safetensors")]


#: the environment of every run: the numeric kernels pinned (module docstring)
PINNED = {"OPENBLAS_CORETYPE": "Haswell", "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
          "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


def key(model: str, controller: str) -> str:
    return f"{model}:{Path(controller).name}"


def run(model: str, controller: str) -> dict:
    cmd = [sys.executable, "-m", "rlpilot", "eval", "--model", model, "-c", controller,
           "--scenario", "all", "--json", "--no-plot"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600, env={**os.environ, **PINNED})
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[2:])}: exit {r.returncode}: {r.stderr.strip()[-500:]}")
    return json.loads(r.stdout)


def load() -> dict:
    with gzip.open(GOLDEN, "rt", encoding="utf-8") as f:
        return json.load(f)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--write", action="store_true", help="record the reference anew")
    args = p.parse_args(argv)
    got = {key(m, c): run(m, c) for m, c in RUNS}
    if args.write:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        with gzip.open(GOLDEN, "wt", encoding="utf-8", compresslevel=9) as f:
            json.dump(got, f, sort_keys=True)
        print(f"wrote {GOLDEN.relative_to(ROOT)}: {len(got)} runs")
        return 0
    ref = load()
    changed = [k for k in got if got[k] != ref.get(k)]
    for k in got:
        print(f"{k:40s} {'CHANGED' if k in changed else 'same'}")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
