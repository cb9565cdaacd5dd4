"""``rlpilot eval --model longitudinal --monte-carlo N``: every controller over N drawn
plants, as a distribution (the statistics, the JSON and the tables: the engine's,
rlpilot/evaluate/montecarlo.py; docs/montecarlo.md, "Longitudinal").

The plants are drawn from the shipped policy's training uncertainty, the ``train`` task
(rlpilot/models/longitudinal/learning.py, drawn per episode by rlpilot/rl/task.py
``sample_episode`` in the same order): the four moment coefficients × U(1 ± 20 %) each,
with probability 0.25 a corner instead (all at ±20 %, the longest servo lag), mass ×
U(1 ± 10 %), thrust × U(1 ± 15 %), servo lag U(0, 50 ms); ``--stress K`` widens every range
K×. Plant ``i`` of master seed ``S`` comes from ``default_rng([S, i])``: any one plant can
be flown again alone (:func:`plant_scenario`, ``--monte-carlo-case I``).

Each plant flies the ``nominal`` scenario's 21 cases (19 pitch steps at 50 m/s, the two
airspeed sequences: 26 segments) calm, and in light turbulence (σ_w 0.77 m/s) with low
sensor noise (column ``turbulent``, every case of a plant in the same realisation). Every
controller flies every plant in one batch (:func:`run`; rlpilot/models/longitudinal/mc_fly.py,
the controllers' batched twins mc_batch.py and mc_policy.py), :data:`CHUNK` plants at a time on a pool of up
to 2 processes; only the figures are kept. :func:`run_runner` flies the plants one by one
through the normal runner (rlpilot/evaluate/runner.py ``run_scenario``) and takes
:func:`plant_figures` of the results: the reference the batch is held to
(tests/test_montecarlo_batch_longitudinal.py). A plant's figure is its worst segment's: pitch
settling (inf: never settled), overshoot and SSE over the pitch steps; airspeed SSE over
every segment and the airspeed deviation during the pitch steps, both but for the pitch
steps beyond that plant's holdable range (where no throttle holds the airspeed: the bar's
exception, rlpilot/models/longitudinal/bar.py); elevator and throttle travel (TV). A plant
is *within the bar* when it meets the longitudinal off-nominal bar on every case.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

from rlpilot.evaluate import montecarlo as mc
from rlpilot.evaluate.runner import run_scenario
from rlpilot.models.longitudinal.bar import Bar, beyond_segment
from rlpilot.models.longitudinal.learning import TASK_PRESETS
from rlpilot.models.longitudinal.mc_fly import Plants, can_batch, fly_plants, per_plant, streams
from rlpilot.models.longitudinal.scenarios import Scenario, nominal
from rlpilot.sim.disturbance import GUST_PRESETS, NOISE_PRESETS, draw_aero_corner, draw_aero_scale

TRAIN = TASK_PRESETS["train"]
GUST, NOISE = GUST_PRESETS["light"], NOISE_PRESETS["low"]
COLUMNS = ("calm", "turbulent")
FIGURES = ("theta_settle_s", "theta_overshoot_pct", "theta_sse_deg", "v_sse_m_s", "v_dev_max_m_s",
           "elevator_tv_deg_s", "throttle_tv_per_s")
FIGURE_SET = mc.FigureSet(
    "longitudinal", FIGURES,
    {"theta_settle_s": ("pitch settling", "s"), "theta_overshoot_pct": ("pitch overshoot", "%"),
     "theta_sse_deg": ("pitch SSE", "deg"), "v_sse_m_s": ("airspeed SSE", "m/s"),
     "v_dev_max_m_s": ("airspeed dev. in pitch steps", "m/s"), "elevator_tv_deg_s": ("elevator TV", "deg/s"),
     "throttle_tv_per_s": ("throttle TV", "1/s")},
    ("settling", "sse", "v_sse", "envelope"), ("miss settling", "miss SSE", "miss airspeed SSE", "miss envelope"),
    "theta_settle_s", per_plant="worst segment", symlog={"theta_overshoot_pct": 0.5, "theta_sse_deg": 0.01})
STEM = "montecarlo_longitudinal"
#: Plants per batch: ``chunk × 21 cases × controllers`` aircraft (the pitch steps' 5,700 at
#: 3 controllers: ~90 MB of segment traces).
CHUNK = 100


@dataclass(frozen=True)
class Uncertainty:
    """The training task's randomisation (:data:`TRAIN`), ``stress`` times wider."""

    stress: float = 1.0

    def __post_init__(self) -> None:
        widest = max(TRAIN.aero_pct, TRAIN.mass_pct, TRAIN.thrust_pct)
        if not (self.stress > 0 and self.stress * widest < 100.0):
            raise ValueError(f"expected a stress factor > 0 that keeps every scale positive (K x {widest:g} % "
                             f"< 100 %), got {self.stress!r}")

    @property
    def task(self):
        """The training task with its ranges widened."""
        k = self.stress
        lo, hi = TRAIN.lag_s_range
        return replace(TRAIN, aero_pct=k * TRAIN.aero_pct, mass_pct=k * TRAIN.mass_pct,
                       thrust_pct=k * TRAIN.thrust_pct, lag_s_range=(k * lo, k * hi))

    def to_dict(self) -> dict[str, Any]:
        t = self.task
        return {"stress": self.stress, "from": "the longitudinal train task (learning.py TASK_PRESETS['train'])",
                "aero_scale": {"coefficients": ["cm0", "cm_alpha", "cm_q", "cm_de"], "uniform_pct": t.aero_pct},
                "corner": {"probability": t.aero_corner_prob,
                           "what": f"every coefficient at 1 ± {t.aero_pct:g} %, servo lag {t.lag_s_range[1]:g} s"},
                "mass_scale": {"uniform_pct": t.mass_pct}, "thrust_scale": {"uniform_pct": t.thrust_pct},
                "servo_lag_s": {"uniform": list(t.lag_s_range)},
                "turbulent_column": {"gust_sigma_m_s": GUST.sigma_m_s, "noise_theta_deg": NOISE.theta_deg,
                                     "noise_q_deg_s": NOISE.q_deg_s},
                "seeding": "plant i of master seed S: numpy default_rng([S, i])"}


def draw_one(u: Uncertainty, seed: int, i: int) -> dict[str, Any]:
    """Plant ``i`` of ``seed``: its scales, lag, whether a corner, its turbulence seed."""
    task, rng = u.task, np.random.default_rng([int(seed), int(i)])
    scale = draw_aero_scale(rng, task.aero_pct)
    corner = bool(task.aero_corner_prob > 0 and rng.uniform() < task.aero_corner_prob)
    if corner:
        scale = draw_aero_corner(rng, task.aero_pct)
    plant = {"aero_scale": tuple(float(x) for x in scale), **task.draw_scales(rng, False, corner)}
    if corner and task.LAG_DRAWN_ON_CORNER:
        rng.uniform(*task.lag_s_range)
    plant["lag_s"] = float(task.lag_s_range[1]) if corner else float(rng.uniform(*task.lag_s_range))
    return {**plant, "corner": corner, "turbulence_seed": int(rng.integers(0, 2**62))}


def plant_scenario(seed: int, i: int, u: Uncertainty = Uncertainty(), column: str = "calm") -> Scenario:
    """Plant ``i`` of ``seed`` flying the nominal cases in the column's conditions."""
    if column not in COLUMNS:
        raise ValueError(f"expected a column in {', '.join(COLUMNS)}, got {column!r}")
    p = draw_one(u, seed, i)
    kw = {k: p[k] for k in ("aero_scale", "mass_scale", "thrust_scale", "lag_s")}
    if column == "turbulent":
        kw.update(gust=GUST, noise=NOISE, seed=p["turbulence_seed"])
    desc = (f"Monte-Carlo plant {i} of seed {seed} ({'corner, ' if p['corner'] else ''}aero x "
            f"{', '.join(f'{x:.4f}' for x in p['aero_scale'])}, mass x {p['mass_scale']:.4f}, thrust x "
            f"{p['thrust_scale']:.4f}, lag {p['lag_s'] * 1000:.1f} ms), {column}")
    return Scenario(f"mc{i}_{column}", desc, tuple(replace(c, **kw) for c in nominal().cases))


def segment_labels() -> list[str]:
    """Every segment a plant flies, in order (the ``:step`` index of a worst figure)."""
    return [c.label if len(c.segments) == 1 else f"{c.label} #{j + 1}"
            for c in nominal().cases for j in range(len(c.segments))]


def plant_figures(results: Sequence[Any], cfg=None, bar: Bar = Bar()) -> dict[str, Any]:
    """One plant's figures (each its worst segment's, and which segment), and the bar's misses."""
    vals: dict[str, list[float]] = {f: [] for f in FIGURES}
    miss = dict.fromkeys(FIGURE_SET.misses, False)
    for r in results:
        for i, s in enumerate(r.segments):
            pitch = s.kind in ("pitch", "both")
            held = not beyond_segment(r, i, cfg)
            settle = (math.inf if s.theta_settle_s is None else s.theta_settle_s) if pitch else -math.inf
            dev = s.v_dev_max_m_s if pitch and held and s.v_dev_max_m_s is not None else -math.inf
            row = {"theta_settle_s": settle, "theta_overshoot_pct": s.theta_overshoot_pct if pitch else None,
                   "theta_sse_deg": s.theta_sse_deg, "v_sse_m_s": s.v_sse_m_s if held else -math.inf,
                   "v_dev_max_m_s": dev, "elevator_tv_deg_s": s.elevator_tv_deg_s,
                   "throttle_tv_per_s": s.throttle_tv_per_s}
            for f in FIGURES:
                vals[f].append(-math.inf if row[f] is None else float(row[f]))
            miss["settling"] |= settle > bar.off_settle_s
            miss["sse"] |= not s.theta_sse_deg <= bar.off_sse_deg
            miss["v_sse"] |= held and not s.v_sse_m_s <= bar.off_v_sse_m_s
        miss["envelope"] |= float(np.abs(r.trace.theta_rad).max()) >= math.radians(bar.envelope_deg)
    out: dict[str, Any] = {}
    for f in FIGURES:
        j = int(np.argmax(vals[f]))
        out[f], out[f + ":step"] = max(vals[f][j], 0.0) if f != "theta_settle_s" else vals[f][j], j
    out.update({"misses:" + k: bool(v) for k, v in miss.items()})
    out["within_bar"] = not any(miss.values())
    return out


#: What the forked workers fly (set by :func:`run` / :func:`run_runner` before the pool forks).
_JOB: dict[str, Any] = {}


def _fly_plant(task: tuple[str, int]) -> dict[str, dict[str, Any]]:
    column, i = task
    cfg, bar = _JOB["cfg"], _JOB["bar"]
    sc = plant_scenario(_JOB["seed"], i, _JOB["u"], column)
    return mc.runner_plant(_JOB, sc, lambda results: plant_figures(results, cfg, bar), "longitudinal", cfg,
                           keep_traces=True)


def _fly_chunk(task: tuple[str, int]) -> dict[str, dict[str, np.ndarray]]:
    """One chunk of plants in one column, every controller, batched: per label the per-plant figures."""
    from threadpoolctl import threadpool_limits

    column, start = task
    job = _JOB
    draws = job["plants"][start:start + job["chunk"]]
    plants, cases = Plants.of(draws), job["cases"]
    turb = None
    if column == "turbulent":
        turb = streams(plants.turbulence_seed, job["frames"], GUST, NOISE)
    with threadpool_limits(limits=1, user_api="blas"):  # one BLAS thread: the same sums in every worker
        segs = fly_plants(job["controllers"], plants, cases, job["cfg"], turb)
    return {label: per_plant(seg, job["bar"]) for label, seg in zip(job["labels"], segs)}


_pool_map = mc.pool_map


def _start(n: int, cfg, **job: Any):
    from rlpilot.sim.aircraft import default_config

    if n < 1:
        raise ValueError(f"expected at least 1 plant, got {n}")
    cfg = cfg or default_config()
    _JOB.clear()
    _JOB.update(cfg=cfg, **job)
    return cfg


def run(controllers: Sequence[Any], labels: Sequence[str], n: int, seed: int = 0, u: Uncertainty = Uncertainty(),
        cfg=None, columns: Sequence[str] = COLUMNS, bar: Bar = Bar(), workers: int | None = None,
        chunk: int = CHUNK) -> dict[str, Any]:
    """Fly ``n`` plants of ``seed`` with every controller, batched (``chunk`` plants a batch),
    on ``workers`` processes (default: up to 2; the figures do not depend on it); a
    controller without a batched twin (another observation layout, a controller object of
    its own) makes it :func:`run_runner`. Returns ``{"plants": [draw_one ...], "raw":
    {column: {label: {figure: (n,) array, ...}}}, "seconds"}``."""
    if not all(can_batch(c) for c in controllers):
        return run_runner(controllers, labels, n, seed, u, cfg, columns, bar, workers)
    t0 = time.perf_counter()
    plants = [draw_one(u, seed, i) for i in range(n)]
    cases = nominal().cases
    cfg = _start(n, cfg, plants=plants, chunk=chunk, cases=cases, bar=bar, labels=list(labels),
                 controllers=list(controllers))
    _JOB["frames"] = max(int(round(c.duration_s / cfg.timing.dt_s)) for c in cases)
    tasks = [(column, s) for column in columns for s in range(0, n, chunk)]
    try:
        done = _pool_map(_fly_chunk, tasks, workers, 1)
    finally:
        _JOB.clear()
    raw: dict[str, Any] = {}
    for column in columns:
        mine = [d for (c, _), d in zip(tasks, done) if c == column]
        raw[column] = {lb: {k: np.concatenate([d[lb][k] for d in mine]) for k in mine[0][lb]} for lb in labels}
    return {"plants": plants, "raw": raw, "seconds": time.perf_counter() - t0}


def run_runner(controllers: Sequence[Any], labels: Sequence[str], n: int, seed: int = 0,
               u: Uncertainty = Uncertainty(), cfg=None, columns: Sequence[str] = COLUMNS, bar: Bar = Bar(),
               workers: int | None = None, plants: Sequence[int] | None = None) -> dict[str, Any]:
    """:func:`run` plant by plant through the runner (the reference; ``plants``: which
    plant indices, default ``range(n)``), :func:`plant_figures` of each plant's results."""
    idx = list(range(n)) if plants is None else [int(i) for i in plants]
    t0 = time.perf_counter()
    cfg = _start(len(idx), cfg, seed=int(seed), u=u, bar=bar, labels=list(labels), controllers=list(controllers))
    tasks = [(column, i) for column in columns for i in idx]
    try:
        done = _pool_map(_fly_plant, tasks, workers, max(1, len(tasks) // (8 * 2)))
    finally:
        _JOB.clear()
    raw: dict[str, Any] = {}
    for column in columns:
        mine = [d for (c, _), d in zip(tasks, done) if c == column]
        raw[column] = {lb: {k: np.array([d[lb][k] for d in mine]) for k in mine[0][lb]} for lb in labels}
    return {"plants": [draw_one(u, seed, i) for i in idx], "raw": raw, "seconds": time.perf_counter() - t0}


def summary(result: dict[str, Any], u: Uncertainty, seed: int, bootstrap: int = mc.BOOTSTRAP,
            bar: Bar = Bar()) -> dict[str, Any]:
    """The JSON document of a run (the pure-pitch one's layout, segments for steps)."""
    plants, segs = result["plants"], segment_labels()

    def worst_case(column: str, i: int, step: int) -> dict[str, Any]:
        p = plants[i]
        return {"plant": i, "seed": int(seed), "corner": p["corner"], "aero_scale": list(p["aero_scale"]),
                "mass_scale": p["mass_scale"], "thrust_scale": p["thrust_scale"], "lag_s": p["lag_s"],
                "step": segs[step],
                "fly_again": f"rlpilot eval --model longitudinal --monte-carlo-case {i} --seed {seed} "
                             f"--stress {u.stress:g}" + (" --turbulent" if column == "turbulent" else "")}

    return {
        "model": "longitudinal", "plants": len(plants), "seed": int(seed), "distribution": u.to_dict(),
        "segments": segs,
        "columns": {"calm": "no gusts, no sensor noise",
                    "turbulent": f"light turbulence (sigma_w {GUST.sigma_m_s} m/s) and low sensor noise "
                                 f"({NOISE.theta_deg} deg, {NOISE.q_deg_s} deg/s)"},
        "figure_of_a_plant": "its worst segment's (pitch settling: inf = never settled, null in JSON; airspeed "
                             "figures: not on pitch steps beyond the plant's holdable pitch)",
        "percentiles": "empirical (numpy percentile, method inverted_cdf)",
        "bootstrap": {"resamples": bootstrap, "confidence": mc.CONFIDENCE, "over": "plants"},
        "bar": {"settling_s": bar.off_settle_s, "sse_deg": bar.off_sse_deg, "v_sse_m_s": bar.off_v_sse_m_s,
                "envelope_deg": bar.envelope_deg,
                "text": f"the longitudinal off-nominal bar on every case: pitch settling <= {bar.off_settle_s:g} s, "
                        f"pitch SSE <= {bar.off_sse_deg:g} deg, airspeed SSE <= {bar.off_v_sse_m_s:g} m/s "
                        f"(but beyond the plant's holdable pitch), inside ±{bar.envelope_deg:g} deg"},
        "seconds": result["seconds"],
        "results": mc.column_statistics(result["raw"], len(plants), seed, bootstrap, FIGURE_SET, worst_case),
    }


def main_mc(args: Any, cfg) -> int:
    """``--monte-carlo N`` or ``--monte-carlo-case I`` for the longitudinal model."""
    from pathlib import Path

    from rlpilot import models
    from rlpilot.autopilot.policy_file import shipped_policy
    from rlpilot.errors import CliError
    from rlpilot.evaluate.mc_report import write_run

    ev = models.get("longitudinal").evaluation  # not imported: it imports this module

    try:
        u = Uncertainty(stress=args.stress)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    built = []
    for spec in mc.specs(args, lambda: shipped_policy(ev.DEMO_POLICY)):
        if spec not in ev.CONTROLLERS and not Path(spec).is_file():
            raise CliError(f"expected a controller in {', '.join(ev.CONTROLLERS)} or a policy file path, got {spec!r}")
        built.append((spec if spec in ev.CONTROLLERS else Path(spec).stem, ev.resolve_controller(spec, cfg)))
    if args.monte_carlo_case is not None:
        return _case(args, built, u, cfg)
    if args.monte_carlo < 1:
        raise CliError(f"expected --monte-carlo N with N >= 1, got {args.monte_carlo}")
    res = run([c for _, c in built], [lb for lb, _ in built], args.monte_carlo, args.seed, u, cfg)
    doc = summary(res, u, args.seed)
    doc["controllers"] = [lb for lb, _ in built]
    return write_run(args, doc, res["raw"], STEM, FIGURE_SET)


def _case(args: Any, built, u: Uncertainty, cfg) -> int:
    import sys

    from rlpilot import models
    from rlpilot.errors import CliError
    from rlpilot.evaluate import report

    ev = models.get("longitudinal").evaluation

    if args.monte_carlo_case < 0:
        raise CliError(f"expected --monte-carlo-case I with I >= 0, got {args.monte_carlo_case}")
    sc = plant_scenario(args.seed, args.monte_carlo_case, u, "turbulent" if args.turbulent else "calm")
    text, payload = [sc.description, ""], {"scenario": sc.name, "description": sc.description, "results": {}}
    for label, ctl in built:
        results = run_scenario(ctl, sc, cfg, keep_traces=True, model="longitudinal")
        payload["results"][label] = plant_figures(results, cfg)
        text += [ev.format_results(results), ""]
    out = report.dumps(payload) if args.json else "\n".join(text).rstrip()
    sys.stdout.write(out + "\n")
    return 0
