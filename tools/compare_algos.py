"""Every agent compared on the default task: learning curves and final figures.

    python tools/compare_algos.py [--algos ddpg,td3,sac,ppo,a2c] [--seeds 0,1,2] [--timesteps N]
        [--eval-every E] [--jobs K] [--from-runs] [--runs runs/algos] [--out docs/algos.png]

Each run is ``rlpilot train --preset default --algo A --seed S --timesteps N --eval-every E``:
the same step budget and the same evaluation interval for every algorithm (each with its
default-preset hyper-parameters, rl/train_config.py), into ``RUNS/ALGO_sSEED/`` (a run
whose report.json shows the budget done is not trained again; ``--from-runs`` only reads
them). Writes:

- ``--out`` (PNG): per algorithm, the median over seeds and the min–max band of the
  periodic evaluation (progress.csv, rl/train.py's callback) against environment steps:
  the checkpoint score (lower is better; < 1 = the nominal bar met) and the worst settling
  time, overshoot and steady-state error over the nominal scenario;
- the same path with ``.md``: the final figures per algorithm (median [range] over seeds)
  of each run's kept policy (its best checkpoint), flown again here: the nominal scenario's
  worst cases, the runs meeting the nominal bar, and the perturbed and gusty cases within
  the off-nominal bar; wall time and steps/s from the run's report.json. Printed too.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from train_runs import ROOT, Run, read_evals, read_report, spread, train_all, write_markdown  # noqa: E402

ALGOS = "ddpg,td3,sac,ppo,a2c"
HEADERS = ("algorithm", "runs", "steps", "wall time per run (min)", "steps/s", "best checkpoint (steps)",
           "settling (s), worst", "overshoot (%), worst", "SSE (°), worst", "elevator TV (°/s), worst",
           "nominal bar met", "perturbed + gusty within the off-nominal bar")
PANELS = (("eval/score", "checkpoint score (log; < 1: nominal bar met)", "log"),
          ("eval/settling_time_s", "worst settling time (s; top: some step never settled)", "linear"),
          ("eval/overshoot_pct", "worst overshoot (%, log)", "log"),
          ("eval/sse_deg", "worst steady-state error (°, log)", "log"))
NOTES = ("Median [range] over the seeds. Figures of each run's kept policy (the best checkpoint by "
         "the step-response score, rlpilot/models/pitch/bar.py) flown on the nominal scenario (worst case over its "
         "steps; [evaluation](evaluation.md)); off nominal: the 76 perturbed and 19 gusty cases, each within "
         "the off-nominal bar (settling <= 1.5 s, SSE <= 0.15°) or not. Wall time: as the runs shared "
         "the machine (report.json; the CPU cost per step: [experiments log](experiments.md)).",)


def final_figures(policy: Path) -> dict[str, float]:
    from rlpilot.autopilot.policy_file import PolicyController, load_policy
    from rlpilot.evaluate import run_scenario, summarise
    from rlpilot.models.pitch import bar as quality

    pol = load_policy(policy)
    s = summarise(run_scenario(PolicyController(pol), "nominal", keep_traces=False))
    off = [r for sc in ("perturbed", "gusty") for r in run_scenario(PolicyController(pol), sc, keep_traces=True)]
    w = s["worst"]
    return {"settle": w["settling_time_s"], "overshoot": w["overshoot_pct"], "sse": w["sse_deg"],
            "tv": w["elevator_tv_deg_s"], "bar": float(quality.check(s)["ok"]),
            "off_within": float(sum(quality.off_nominal_failures([r]) == 0 and quality.envelope_exits([r]) == 0
                                    for r in off)),
            "off_cases": float(len(off)), "best_step": float(pol.meta.get("timesteps", math.nan))}


def table(runs: list[Run]) -> list[tuple]:
    rows = []
    for algo in dict.fromkeys(r.algo for r in runs):
        have = [r for r in runs if r.algo == algo and r.policy.is_file()]
        if not have:
            continue
        figs = [final_figures(r.policy) for r in have]
        reps = [read_report(r.run_dir) for r in have]
        col = lambda k: [f[k] for f in figs]  # noqa: E731
        rep = lambda k: [x.get(k) for x in reps]  # noqa: E731
        wall = [None if v is None else v / 60 for v in rep("wall_s")]
        rows.append((algo, str(len(have)), spread(rep("timesteps"), 0), spread(wall, 1), spread(rep("steps_per_s"), 0),
                     spread(col("best_step"), 0), spread(col("settle")), spread(col("overshoot"), 1),
                     spread(col("sse"), 3), spread(col("tv"), 2), f"{int(sum(col('bar')))} of {len(have)}",
                     f"{spread(col('off_within'), 0)} of {int(figs[0]['off_cases'])}"))
    return rows


def curves(runs: list[Run]) -> dict[str, dict[str, np.ndarray]]:
    """Per algorithm: ``steps`` and, per figure, an array (seeds × steps) of the periodic
    evaluations (NaN where a seed has none at that step)."""
    out = {}
    for algo in dict.fromkeys(r.algo for r in runs):
        evs = [read_evals(r.run_dir) for r in runs if r.algo == algo]
        evs = [e for e in evs if e]
        if not evs:
            continue
        steps = np.array(sorted({e["step"] for run in evs for e in run}))
        idx = {s: i for i, s in enumerate(steps)}
        data = {"steps": steps}
        for key, *_ in PANELS:
            a = np.full((len(evs), len(steps)), np.nan)
            for i, run in enumerate(evs):
                for e in run:
                    a[i, idx[e["step"]]] = e[key]
            data[key] = a
        out[algo] = data
    return out


def plot(data: dict[str, dict[str, np.ndarray]], path: Path, cap_settle_s: float = 6.0) -> None:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8), sharex=True)
    for ax, (key, title, scale) in zip(axes.flat, PANELS):
        for algo, d in data.items():
            a = d[key].copy()
            if key == "eval/settling_time_s":  # NaN = some step never settled: draw it at the top
                a = np.where(np.isnan(a), cap_settle_s, np.minimum(a, cap_settle_s))
            if scale == "log":
                a = np.where(a > 0, a, np.nan)
            with np.errstate(all="ignore"), _quiet():
                med, lo, hi = np.nanmedian(a, 0), np.nanmin(a, 0), np.nanmax(a, 0)
            line, = ax.plot(d["steps"], med, label=f"{algo} ({a.shape[0]} seeds)")
            ax.fill_between(d["steps"], lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
        ax.set_yscale(scale)
        ax.set_title(title, fontsize=10)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("environment steps")
    if data:
        axes[0][0].legend(fontsize=9)
    else:
        axes[0][0].text(0.5, 0.5, "no periodic evaluations in these runs", ha="center", transform=axes[0][0].transAxes)
    fig.suptitle("Every agent on the default task: periodic evaluation, median over seeds and min–max band")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


class _quiet:
    """numpy's all-NaN-slice warnings off (a step where no seed was evaluated)."""

    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        self._w.__exit__(*exc)


def main(argv: list[str] | None = None) -> int:
    from rlpilot.tables import render

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--algos", default=ALGOS)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--timesteps", type=int, default=200_000, help="steps per run, every algorithm (default 200k)")
    ap.add_argument("--eval-every", type=int, default=5000, help="steps between evaluations (default 5000)")
    ap.add_argument("--jobs", type=int, default=1, help="trainings at once (default 1)")
    ap.add_argument("--from-runs", action="store_true", help="train nothing: plot and tabulate the runs there are")
    ap.add_argument("--runs", default="runs/algos", help="run directories under here (default runs/algos)")
    ap.add_argument("--out", default="docs/algos.png", help="the learning curves (PNG); the table beside it (.md)")
    a = ap.parse_args(argv)
    if a.jobs < 1 or a.timesteps < 1 or a.eval_every < 1:
        ap.error(f"expected --jobs, --timesteps and --eval-every >= 1, got {a.jobs}, {a.timesteps}, {a.eval_every}")
    root = Path(a.runs) if Path(a.runs).is_absolute() else ROOT / a.runs
    runs = [Run(algo, int(s), root / f"{algo}_s{s}", preset="default", timesteps=a.timesteps, eval_every=a.eval_every)
            for algo in a.algos.split(",") for s in a.seeds.split(",")]
    failed = [] if a.from_runs else train_all(runs, a.jobs)
    rows = table(runs)
    if not rows:
        print(f"no runs with a policy under {root}", file=sys.stderr)
        return 1
    out = Path(a.out)
    plot(curves(runs), out)
    print(render(HEADERS, rows, align=["left"] + ["right"] * (len(HEADERS) - 1)))
    write_markdown(out.with_suffix(".md"), "Every agent compared", HEADERS, rows, NOTES)
    print(f"wrote {out} and {out.with_suffix('.md')}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
