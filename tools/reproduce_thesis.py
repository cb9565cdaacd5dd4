"""The thesis' final agent reproduced under its own conditions, and on the real servo.

    python tools/reproduce_thesis.py [--algos ddpg,sac,a2c] [--seeds 0,1,2] [--servo ideal,real]
        [--timesteps N] [--jobs K] [--from-runs] [--runs runs/thesis] [--md docs/thesis.md]

Each run is ``rlpilot train --preset seed --algo A --seed S`` (the thesis' reward, state
(q, Δθ, θ), γ 0.99, lr 1e-4, replay 10⁶, 300/400-wide networks; A2C with 8 environments
for the thesis' A3C) on the servo named: ``ideal`` = ``--env-kwargs servo=ideal`` (the
elevator with no rate limit and no lag the thesis trained with, its §6.2.3; where this
checkout's ``rlpilot train`` has no ``--env-kwargs`` yet, the task preset ``seed_ideal``
through ``train()``), ``real`` = the aircraft's servo (60°/s, the preset as it is). Runs go
to ``RUNS/SERVO/ALGO_sSEED/`` (``policy.safetensors`` = the best checkpoint; a run whose report.json
shows the budget done is not trained again); ``--from-runs`` only reads them.

Every policy flies the thesis' goals (−8…4°, from trimmed level flight, 6 s, Figs.
5.21–5.36) on the servo it was trained on, and an ideal-servo policy on the real servo as
well. The table: per algorithm × servo trained on × servo flown, the median and
[range] over seeds of the settling time (band ±max(0.1°, 2 %), the quality bar's; and
into ±0.3°, the thesis' precision), the steady-state error within ±5° and worst, the
overshoot, the elevator's total variation (the chattering) and the runs meeting the
thesis' figure (SSE < 0.3° on every goal within ±5°), beside what the thesis reports.
Printed (rlpilot/tables.py) and written as markdown (``--md``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from train_runs import ROOT, Run, median, spread, train_all, write_markdown  # noqa: E402

THESIS_SSE_DEG = 0.3  # "in between -5 and 5 degrees ... a maximum value of 0.3 degrees" (§5.4)
THESIS_BAND_DEG = 0.3
HEADERS = ("algorithm", "trained on", "flown on", "runs", "settling (s), median", "settling (s), worst",
           "into ±0.3° (s), median", "goals within ±5° at SSE < 0.3°", "SSE within ±5° (°), worst", "SSE (°), worst", "overshoot (%), worst",
           "elevator TV (°/s), worst", "thesis' figure met")
THESIS_ROW = ("thesis: DDPG (§5.4, §6.1)", "ideal", "ideal", "–", "–", "–", "\"as low as 1 s\"", "all",
              "< 0.3", "not given (only within ±5°)", "not given", "not given (δe chattering 0…5°)", "–")
NOTES = (
    "Median [range] over the seeds of per-run figures over the thesis' goals −8…4° from trimmed level "
    "flight, 6 s each ([evaluation](evaluation.md)): settling time in the quality bar's band ±max(0.1°, 2 %), "
    "median and worst over the goals (\"never\": that goal, or more than half of them for a median, "
    "did not settle), and into ±0.3° (the thesis' precision), median; the steady-state error (mean |e| "
    "over the last second), overshoot and elevator total variation (°/s of elevator travel: the "
    "chattering), worst over the goals. \"Thesis' figure met\": runs with SSE < 0.3° on every goal "
    "within ±5° (15 goals).",
    "",
    "The thesis tried SAC and A3C only with an intermediate state of its own (q, Δθ, θ_goal) and first network "
    "(§5.1.2–5.1.3: \"the oscillations for the elevator are very high\"); its future work (§6.2.4) asks "
    "for them with the final agent's, which is what these rows are. A2C with 8 environments is "
    "A3C's synchronous form (stable-baselines3 has no A3C).",
)


def thesis_scenario():
    from rlpilot.models.pitch.scenarios import SEED_GOALS_DEG, Case, Scenario

    return Scenario("thesis", "the thesis' goals from trimmed level flight",
                    tuple(Case(g) for g in SEED_GOALS_DEG))


def settle_into(trace, band_deg: float) -> float:
    """The time [s] after which |θ − goal| stays within ``band_deg`` (inf: never)."""
    err = np.abs(np.degrees(trace.theta_rad - trace.theta_goal_rad))
    outside = np.flatnonzero(err > band_deg)
    if outside.size == 0:
        return 0.0
    if outside[-1] == err.size - 1:
        return math.inf
    return float(trace.t_s[outside[-1] + 1])


def figures(policy_path: Path, servo: str) -> dict[str, float]:
    """The thesis' figures of one policy flown on ``servo``."""
    from rlpilot.autopilot.policy_file import PolicyController, load_policy
    from rlpilot.evaluate.runner import run_scenario
    from rlpilot.sim.actuator import with_servo
    from rlpilot.sim.aircraft import default_config

    res = run_scenario(PolicyController(load_policy(policy_path)), thesis_scenario(),
                       with_servo(default_config(), servo), keep_traces=True)
    m = [r.metrics for r in res]
    settle = [math.inf if x.settling_time_s is None else x.settling_time_s for x in m]
    sse5 = [x.sse_deg for r, x in zip(res, m) if abs(r.goal_deg) <= 5.0]
    return {"settle_median": median(settle), "settle_worst": max(settle),
            "into_03_median": median(settle_into(r.trace, THESIS_BAND_DEG) for r in res),
            "sse5_ok": float(sum(x < THESIS_SSE_DEG for x in sse5)), "sse5_n": float(len(sse5)),
            "sse5": max(sse5), "sse_worst": max(x.sse_deg for x in m),
            "overshoot": max((x.overshoot_pct for x in m if x.overshoot_pct is not None), default=math.nan),
            "tv": max(x.elevator_tv_deg_s for x in m),
            "thesis_met": float(max(sse5) < THESIS_SSE_DEG)}


def runs_for(algos, seeds, servos, timesteps, root: Path, eval_every=None) -> list[Run]:
    out = []
    for servo in servos:
        for algo in algos:
            for seed in seeds:
                out.append(Run(algo, seed, root / servo / f"{algo}_s{seed}", preset="seed", timesteps=timesteps,
                               eval_every=eval_every, env_kwargs={"servo": servo} if servo == "ideal" else {},
                               task="seed_ideal" if servo == "ideal" else "seed"))
    return out


def table(runs: list[Run], servos) -> tuple[list[tuple], dict]:
    """The rows (and every run's figures, for --json) of the runs that have a policy."""
    rows, per_run = [], {}
    algos = list(dict.fromkeys(r.algo for r in runs))
    pairs = [("ideal", "ideal"), ("ideal", "real")] * ("ideal" in servos) + [("real", "real")] * ("real" in servos)
    for algo in algos:
        for trained, flown in pairs:
            have = [r for r in runs if r.algo == algo and r.run_dir.parent.name == trained and r.policy.is_file()]
            if not have:
                continue
            figs = [figures(r.policy, flown) for r in have]
            for r, f in zip(have, figs):
                per_run[f"{r.run_dir.relative_to(r.run_dir.parent.parent)} on {flown}"] = f
            col = lambda k: [f[k] for f in figs]  # noqa: E731
            rows.append((algo, trained, flown, str(len(have)), spread(col("settle_median")),
                         spread(col("settle_worst")), spread(col("into_03_median")),
                         f"{spread(col('sse5_ok'), 0)} of {int(figs[0]['sse5_n'])}", spread(col("sse5"), 3),
                         spread(col("sse_worst"), 3), spread(col("overshoot"), 1), spread(col("tv"), 1),
                         f"{int(sum(col('thesis_met')))} of {len(have)}"))
    return rows, per_run


def main(argv: list[str] | None = None) -> int:
    from rlpilot.sim.actuator import SERVOS
    from rlpilot.tables import render

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--algos", default="ddpg,sac,a2c")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--servo", default="ideal,real", help="servos to train on: ideal, real or both")
    ap.add_argument("--timesteps", type=int, default=None, help="steps per run (default: the seed preset's 100k)")
    ap.add_argument("--eval-every", type=int, default=None, help="steps between evaluations (default: the preset's)")
    ap.add_argument("--jobs", type=int, default=1, help="trainings at once (default 1)")
    ap.add_argument("--from-runs", action="store_true", help="train nothing: tabulate the runs there are")
    ap.add_argument("--runs", default="runs/thesis", help="run directories under here (default runs/thesis)")
    ap.add_argument("--md", default="docs/thesis.md", help="markdown table to write (default docs/thesis.md)")
    ap.add_argument("--json", default=None, metavar="FILE", help="also write every run's figures as JSON")
    a = ap.parse_args(argv)
    algos, servos = a.algos.split(","), a.servo.split(",")
    bad = [s for s in servos if s not in SERVOS]
    if bad or a.jobs < 1:
        ap.error(f"expected --servo in {', '.join(SERVOS)} and --jobs >= 1, got {a.servo!r}, {a.jobs}")
    seeds = [int(s) for s in a.seeds.split(",")]
    root = Path(a.runs) if Path(a.runs).is_absolute() else ROOT / a.runs
    runs = runs_for(algos, seeds, servos, a.timesteps, root, a.eval_every)
    failed = [] if a.from_runs else train_all(runs, a.jobs)
    rows, per_run = table(runs, servos)
    if not rows:
        print(f"no runs with a policy under {root}", file=sys.stderr)
        return 1
    rows.append(THESIS_ROW)
    print(render(HEADERS, rows, align=["left"] * 3 + ["right"] * (len(HEADERS) - 3), rule_before_last=True))
    write_markdown(Path(a.md), "The thesis reproduced", HEADERS, rows, NOTES)
    print(f"wrote {a.md}")
    if a.json:
        Path(a.json).write_text(json.dumps(per_run, indent=1, default=str))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
