"""``rlpilot eval --monte-carlo N``: every controller over N drawn plants, as a distribution.

N plants are drawn from the training uncertainty (:mod:`rlpilot.models.pitch.mc_plants`);
each flies the 33 steps of the ``nominal`` scenario calm and in light turbulence with
sensor noise; every controller flies every plant in one batch (:mod:`rlpilot.models.pitch.mc_fly`),
``chunk`` plants at a time (only the figures are kept). A plant's figure is its worst
step's (as ``rlpilot eval`` reports a scenario's worst case): settling (inf: a step that
never settles), overshoot (over the non-zero steps), SSE and elevator travel (TV). A plant
is *within the bar* when every step meets the off-nominal bar of
:mod:`rlpilot.evaluate.quality` (settling <= 1.5 s, SSE <= 0.15°) and the aircraft stays
inside the ±10° envelope (:func:`inside_envelope`).

Statistics (:func:`statistics`) over the plants: p50, p95, p99 (the empirical quantile,
numpy's ``inverted_cdf``: a value some plant flew; never-settled counts as inf) and the
worst, each percentile and the share within the bar with a bootstrap 95 % interval
(plants resampled with replacement, :data:`BOOTSTRAP` times, seeded), and the worst
plant's index and step, to be flown again with ``--monte-carlo-case``.
"""

from __future__ import annotations


import time
from typing import Any, Sequence

import numpy as np

from rlpilot.evaluate import montecarlo as mc
from rlpilot.evaluate.montecarlo import BOOTSTRAP, CONFIDENCE, PERCENTILES, bootstrap_ranks, quantile
from rlpilot.models.pitch.mc_fly import ROW_FIGURES, figures, fly, rows_for, turbulence_streams
from rlpilot.models.pitch.mc_plants import COLUMNS, GUST, NOISE, Distribution, draw_plants, steps
from rlpilot.models.pitch.bar import Bar
from rlpilot.models.pitch.scenarios import DURATION_S
from rlpilot.sim.aircraft import AircraftConfig

#: The figures reported per controller (a plant's: its worst step's).
FIGURES = ("settling_time_s", "overshoot_pct", "sse_deg", "elevator_tv_deg_s")
FIGURE_SET = mc.FigureSet(
    "pure pitch", FIGURES,
    {"settling_time_s": ("settling", "s"), "overshoot_pct": ("overshoot", "%"),
     "sse_deg": ("SSE", "deg"), "elevator_tv_deg_s": ("TV", "deg/s")},
    ("settling", "sse", "envelope"), ("miss settling", "miss SSE", "miss envelope"), "settling_time_s",
    symlog={"overshoot_pct": 0.5, "sse_deg": 0.01})
ENVELOPE_DEG = 10.0
#: Plants per batch: ``chunk × 33 steps × controllers`` aircraft (memory: two traces of
#: 301 frames each, float64: ~1.6 kB per aircraft).
CHUNK = 100


def inside_envelope(max_abs_theta_deg: np.ndarray, step_deg: np.ndarray) -> np.ndarray:
    """Whether a flight stayed inside the ±10° envelope, to the step's settling band
    (max(0.1°, 2 % of the step)): the nominal steps start at and go to the envelope's
    edge, where the fixed scenarios' strict ``|theta| < 10°`` (rlpilot/evaluate/quality.py,
    whose goals stop at 8°) would fail every step from ±10° at its first frame."""
    return max_abs_theta_deg <= ENVELOPE_DEG + np.maximum(0.1, 0.02 * np.abs(step_deg))


def _per_plant(rowfig: dict[str, np.ndarray], n_plants: int, n_steps: int, bar: Bar,
               step_deg: np.ndarray) -> dict[str, np.ndarray]:
    """A plant's figures (its worst step's), which step it was, and whether it is within the bar."""
    out: dict[str, np.ndarray] = {}
    for f in FIGURES:
        v = rowfig[f].reshape(n_plants, n_steps)
        key = np.where(np.isnan(v), -np.inf, v)
        j = np.argmax(key, axis=1)
        out[f] = key[np.arange(n_plants), j]
        out[f + ":step"] = j
    miss = {"settling": ~(rowfig["settling_time_s"] <= bar.off_settle_s),
            "sse": ~(rowfig["sse_deg"] <= bar.off_sse_deg),
            "envelope": ~inside_envelope(rowfig["max_abs_theta_deg"], np.tile(step_deg, n_plants))}
    for k, m in miss.items():
        out["misses:" + k] = m.reshape(n_plants, n_steps).any(axis=1)
    out["within_bar"] = ~(out["misses:settling"] | out["misses:sse"] | out["misses:envelope"])
    out["max_abs_theta_deg"] = rowfig["max_abs_theta_deg"].reshape(n_plants, n_steps).max(axis=1)
    return out


#: What the forked workers fly (set by :func:`run` before the pool forks).
_JOB: dict[str, Any] = {}


def _fly_part(task: tuple[int, str]) -> dict[str, dict[str, np.ndarray]]:
    """One chunk of plants in one column, every controller: per label the per-plant figures."""
    from threadpoolctl import threadpool_limits

    start, column = task
    job = _JOB
    part = job["plants"][column].take(slice(start, start + job["chunk"]))
    cases, cfg, frames = job["cases"], job["cfg"], job["frames"]
    rows = rows_for(part.aero_scale, part.lag_s, cases)
    turb = turbulence_streams(part.turbulence_seed, frames, GUST, NOISE) if column == "turbulent" else None
    with threadpool_limits(limits=1, user_api="blas"):  # one BLAS thread: the same sums in every worker
        theta, elev = fly(job["controllers"], rows, cfg, DURATION_S, turb)
    t = np.arange(frames + 1) * cfg.timing.dt_s
    r = len(rows)
    out = {}
    for k, label in enumerate(job["labels"]):
        blk = slice(k * r, (k + 1) * r)
        rowfig = figures(t, theta[:, blk], elev[:, blk], rows.goal, rows.theta0)
        out[label] = _per_plant(rowfig, len(part), len(cases), job["bar"], job["step_deg"])
    return out


def run(controllers: Sequence[Any], labels: Sequence[str], n: int, seed: int = 0,
        dist: Distribution = Distribution(), cfg: AircraftConfig | None = None,
        columns: Sequence[str] = COLUMNS, chunk: int = CHUNK, bar: Bar = Bar(),
        workers: int | None = None) -> dict[str, Any]:
    """Fly ``n`` plants of master seed ``seed`` with every controller (scalar controllers,
    flown as their batched twins), ``chunk`` plants per batch, on ``workers`` processes
    (default: up to 2 where the CPUs allow; the figures do not depend on it). Returns
    ``{"plants", "raw": {column: {label: {figure: (n,) array, figure+":step",
    "within_bar", "misses:..."}}}, "seconds", "steps"}``."""
    from rlpilot.sim.aircraft import default_config

    cfg = cfg or default_config()
    cases = steps()
    t0 = time.perf_counter()
    plants = draw_plants(n, seed, dist)
    # calm, identical plants fly identically: the corners (16 sign patterns at one lag) once each
    key = np.column_stack([plants.aero_scale, plants.lag_s])
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # the unique plants in draw order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    calm = (plants.take(np.sort(first)), rank[inverse.ravel()])
    flown = {c: calm[0] if c == "calm" else plants for c in columns}
    _JOB.clear()
    _JOB.update(plants=flown, chunk=chunk, cases=cases, cfg=cfg, frames=int(round(DURATION_S / cfg.timing.dt_s)),
                controllers=list(controllers), labels=list(labels), bar=bar,
                step_deg=np.array([c.goal_deg - c.theta0_deg for c in cases]))
    tasks = [(start, column) for column in columns for start in range(0, len(flown[column]), chunk)]
    done = mc.pool_map(_fly_part, tasks, workers, 1)
    _JOB.clear()
    raw = {}
    for column in columns:
        mine = [d for (_, c), d in zip(tasks, done) if c == column]
        back = calm[1] if column == "calm" else slice(None)
        raw[column] = {lb: {k: np.concatenate([d[lb][k] for d in mine])[back] for k in mine[0][lb]}
                       for lb in labels}
    return {"plants": plants, "raw": raw, "seconds": time.perf_counter() - t0, "steps": cases}


def _bootstrap_ranks(n: int, rng: np.random.Generator, b: int) -> np.ndarray:
    return bootstrap_ranks(n, rng, b)


def statistics(raw: dict[str, np.ndarray], ranks: np.ndarray, rng: np.random.Generator) -> dict[str, Any]:
    """One controller's distribution in one column (:func:`rlpilot.evaluate.montecarlo.statistics`)."""
    return mc.statistics(raw, ranks, rng, FIGURE_SET)


def summary(result: dict[str, Any], dist: Distribution, seed: int, bootstrap: int = BOOTSTRAP,
            bar: Bar = Bar()) -> dict[str, Any]:
    """The JSON document of a run: the distribution, the steps, per column and controller
    the statistics, the worst cases with their seeds."""
    plants = result["plants"]
    n = len(plants)
    cases = result["steps"]

    def worst_case(column: str, i: int, step: int) -> dict[str, Any]:
        c = cases[step]
        return {"plant": int(plants.index[i]), "seed": plants.seed, "corner": bool(plants.corner[i]),
                "aero_scale": [float(x) for x in plants.aero_scale[i]], "lag_s": float(plants.lag_s[i]),
                "step": f"{c.theta0_deg:g} -> {c.goal_deg:g} deg",
                "fly_again": f"rlpilot eval --monte-carlo-case {int(plants.index[i])} "
                             f"--seed {plants.seed} --stress {dist.stress:g}"
                             + (" --turbulent" if column == "turbulent" else "")}

    cols = mc.column_statistics(result["raw"], n, seed, bootstrap, FIGURE_SET, worst_case)
    return {
        "model": "pitch",
        "plants": n,
        "seed": int(seed),
        "distribution": dist.to_dict(),
        "steps": [{"from_deg": c.theta0_deg, "goal_deg": c.goal_deg} for c in cases],
        "columns": {"calm": "no gusts, no sensor noise",
                    "turbulent": f"light turbulence (sigma_w {GUST.sigma_m_s} m/s) and low sensor noise "
                                 f"({NOISE.theta_deg} deg, {NOISE.q_deg_s} deg/s)"},
        "figure_of_a_plant": "its worst step's (settling: inf = a step never settled, null in JSON)",
        "percentiles": "empirical (numpy percentile, method inverted_cdf)",
        "bootstrap": {"resamples": bootstrap, "confidence": CONFIDENCE, "over": "plants"},
        "bar": {"settling_s": bar.off_settle_s, "sse_deg": bar.off_sse_deg, "envelope_deg": ENVELOPE_DEG,
                "text": f"every step: settling <= {bar.off_settle_s:g} s, SSE <= {bar.off_sse_deg:g} deg, "
                        f"inside ±{ENVELOPE_DEG:g} deg (a step to the edge: + its settling band)"},
        "seconds": result["seconds"],
        "results": cols,
    }


__all__ = ["FIGURES", "FIGURE_SET", "PERCENTILES", "ROW_FIGURES", "inside_envelope", "quantile", "run", "statistics", "summary"]
