"""The model-independent part of ``rlpilot eval --monte-carlo N``: a model's figures over
N drawn plants, as a distribution (docs/montecarlo.md).

A model's Monte-Carlo (the pure-pitch one: rlpilot/models/pitch/montecarlo.py; the
longitudinal one: rlpilot/models/longitudinal/montecarlo.py) draws its plants, flies them
and hands over, per column and controller, each plant's figures (``raw``: ``{figure: (n,)
array, figure + ":step": which step or segment it was, "within_bar", "misses:KIND"}``).
This module makes the statistics of them (:func:`statistics`): p50, p95, p99 (the empirical
quantile, numpy's ``inverted_cdf``: a value some plant flew; never-settled counts as inf)
and the worst, each percentile and the share within the bar with a bootstrap 95 % interval
(plants resampled with replacement, seeded), and the worst plant; rlpilot/evaluate/mc_report.py
writes the JSON (and the PNG) and prints the tables (``write_run``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

PERCENTILES = (50.0, 95.0, 99.0)
BOOTSTRAP = 1000
CONFIDENCE = 0.95


@dataclass(frozen=True)
class FigureSet:
    """What a model's Monte-Carlo reports: its figures (a plant's: its worst step's or
    segment's), their names and units, the ways a plant misses the bar, and how the report
    words them."""

    title: str  # "pure pitch"
    figures: tuple[str, ...]
    units: dict[str, tuple[str, str]]  # figure -> (name, unit)
    misses: tuple[str, ...]  # "misses:KIND" keys of the raw figures
    miss_labels: tuple[str, ...]  # their column headers
    settling: str  # the figure whose inf is "never settled"
    per_plant: str = "worst step"  # a plant's figure is its ...
    symlog: dict[str, float] = field(default_factory=dict)  # figure -> the CDF axis' linear threshold


def quantile(values: np.ndarray, pct: float) -> float:
    """The empirical ``pct`` percentile (numpy's ``inverted_cdf``: a value of the sample)."""
    return float(np.percentile(values, pct, method="inverted_cdf"))


def bootstrap_ranks(n: int, rng: np.random.Generator, b: int) -> np.ndarray:
    """``b`` resamples of ``n`` plants, each as its sorted ranks (ranks into a sorted sample:
    the k-th smallest of a resample is ``sorted[ranks[:, k-1]]``)."""
    return np.sort(rng.integers(0, n, (b, n), dtype=np.int32), axis=1)


def statistics(raw: dict[str, np.ndarray], ranks: np.ndarray, rng: np.random.Generator,
               fs: FigureSet) -> dict[str, Any]:
    """One controller's distribution in one column: per figure p50/p95/p99/worst with the
    bootstraps' intervals, the worst plant and step; the share within the bar with its interval."""
    n = len(raw["within_bar"])
    lo_q, hi_q = 100 * (1 - CONFIDENCE) / 2, 100 * (1 + CONFIDENCE) / 2
    out: dict[str, Any] = {}
    for f in fs.figures:
        v = raw[f]
        srt = np.sort(v)
        row: dict[str, Any] = {}
        for p in PERCENTILES:
            k = max(1, math.ceil(p / 100.0 * n))  # inverted_cdf: the k-th smallest
            boot = srt[ranks[:, k - 1]]
            row[f"p{p:g}"] = quantile(v, p)
            row[f"p{p:g}_ci"] = [quantile(boot, lo_q), quantile(boot, hi_q)]
        worst = int(np.argmax(v))
        row["worst"] = float(v[worst])
        row["worst_plant"] = worst
        row["worst_step"] = int(raw[f + ":step"][worst])
        row["unsettled"] = int(np.isinf(v).sum()) if f == fs.settling else None
        out[f] = row
    share = float(np.mean(raw["within_bar"]))
    boot = rng.binomial(n, share, ranks.shape[0]) / n
    out["within_bar"] = {"share": share, "ci": [quantile(boot, lo_q), quantile(boot, hi_q)],
                         "plants": int(raw["within_bar"].sum()), "of": n,
                         "missing": {k: float(np.mean(raw["misses:" + k])) for k in fs.misses}}
    return out


def column_statistics(raw: dict[str, dict[str, dict[str, np.ndarray]]], n: int, seed: int, bootstrap: int,
                      fs: FigureSet, worst_case: Callable[[str, int, int], dict[str, Any]]) -> dict[str, Any]:
    """Per column and controller :func:`statistics`, each figure's worst plant described by
    ``worst_case(column, plant position, step)``; the bootstrap seeded by ``seed``."""
    rng = np.random.default_rng([int(seed), 29])
    ranks = bootstrap_ranks(n, rng, bootstrap)
    cols: dict[str, Any] = {}
    for column, by_label in raw.items():
        cols[column] = {}
        for label, r in by_label.items():
            st = statistics(r, ranks, rng, fs)
            for f in fs.figures:
                st[f]["worst_case"] = worst_case(column, st[f]["worst_plant"], st[f]["worst_step"])
            cols[column][label] = st
    return cols


def specs(args: Any, default_policy: Callable[[], Any]) -> list[str]:
    """The controllers of ``--controller``/``--compare`` (default: pid, lqr and the shipped
    policy), each once."""
    names = ([args.controller] if args.controller else []) + list(args.compare or [])
    if not names:
        names = ["pid", "lqr", str(default_policy())]
    return list(dict.fromkeys(names))


def pool_map(fn: Callable[[Any], Any], tasks: list, workers: int | None = None, chunksize: int = 1) -> list:
    """``fn`` over ``tasks`` on ``workers`` forked processes (default: up to 2; one: in this
    process), in order. A model's Monte-Carlo sets what the workers fly in a module global
    before calling (fork shares it)."""
    import os

    workers = min(2, os.cpu_count() or 1) if workers is None else workers
    if workers > 1 and len(tasks) > 1:
        import multiprocessing

        with multiprocessing.get_context("fork").Pool(min(workers, len(tasks))) as pool:
            return pool.map(fn, tasks, chunksize=chunksize)
    return [fn(t) for t in tasks]


def turbulence_draws(seeds: Any, frames: int, gust: Any, noise: Any) -> tuple[np.ndarray, np.ndarray]:
    """What :func:`rlpilot.evaluate.runner.simulate` draws for a case of seed ``s`` in
    ``frames`` frames: ``SeedSequence(s).spawn(2)``: the gust stream (the initial state, then
    one normal per frame) and the noise stream (θ's, then q's, per frame); (frames, n) and
    (frames, 2, n), zeros where the gust or the noise is off."""
    g = np.zeros((frames, len(seeds)))
    z = np.zeros((frames, 2, len(seeds)))
    for j, s in enumerate(seeds):
        grng, nrng = (np.random.default_rng(x) for x in np.random.SeedSequence(int(s)).spawn(2))
        if gust.enabled:
            g[:, j] = grng.standard_normal(frames)
        if noise.enabled:
            z[:, :, j] = nrng.standard_normal((frames, 2))
    return g, z


def sample_penalty(raw: dict[str, np.ndarray], limits: dict[str, float], plants: int, seed: int) -> dict[str, Any]:
    """Training's ranking term of one candidate over a fixed sample (``raw``: one column's
    per-plant figures): the share within the bar and the p95 of each figure of ``limits``;
    the penalty is 10 × the share outside the bar plus each p95's relative excess over its
    limit, capped at 1 (a never-settled inf counts as 1e3)."""
    share = float(np.mean(raw["within_bar"]))
    p95 = {k: quantile(np.asarray(raw[k], dtype=float), 95) for k in limits}
    excess = sum(min(1.0, max(0.0, (v if math.isfinite(v) else 1e3) / limits[k] - 1.0)) for k, v in p95.items())
    return {"plants": plants, "seed": seed, "within_bar": share, "p95": p95, "penalty": 10.0 * (1.0 - share) + excess}


def runner_plant(job: dict[str, Any], scenario: Any, figures: Callable[[list], dict[str, Any]], model: str,
                 aircraft: Any, keep_traces: bool) -> dict[str, dict[str, Any]]:
    """One plant's ``scenario`` flown by the runner with each of the job's controllers
    (``job["labels"]``, ``job["controllers"]``): label -> ``figures(results)`` (a model's
    runner-flown Monte-Carlo worker)."""
    from rlpilot.evaluate.runner import run_scenario

    return {label: figures(run_scenario(ctl, scenario, aircraft, keep_traces=keep_traces, model=model))
            for label, ctl in zip(job["labels"], job["controllers"])}
