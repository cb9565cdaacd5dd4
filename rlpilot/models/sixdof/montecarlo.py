"""``rlpilot eval --model 6dof --monte-carlo N``: the 6-DOF controllers over N drawn plants
on JSBSim, as a distribution (the statistics, the JSON and the tables: the engine's,
rlpilot/evaluate/montecarlo.py; docs/montecarlo.md, "Six degrees of freedom").

The plants are drawn from the attitude task's ``default`` variation (learning.py,
``TASK_PRESETS``): mass and inertia × U(1 ± 10 %), the seed aircraft's aero groups (episode.py
``AERO_GROUPS``: lift, static pitch and controls ±10 %, lateral static ±15 %, drag ±20 %,
damping ±30 %) and an actuator lag U(0, 50 ms) on all four channels; ``--stress K`` widens every
range K×. A JSBSim aircraft (``--aircraft jsbsim:NAME``) varies its mass through its first
point mass and its lag (episode.py). Plant ``i`` of master seed ``S`` comes from
``default_rng([S, i])`` (``--monte-carlo-case I`` flies it again).

Each plant flies the ``nominal`` scenario's 10 steps (roll, pitch, airspeed, all at once;
scenarios.py) calm, and in JSBSim's light turbulence (column ``turbulent``, seeded per
plant). JSBSim flies one aircraft per ``FGFDMExec``, so the plants are flown by the normal
runner, spread over a pool of up to 2 processes: a plant costs about 0.4 s of CPU with the
PID and 1.3 s with the LQR per column. A plant's figure is its worst step's: roll and pitch
settling (inf: a step that ends outside its band), overshoot, the airspeed error over the
last second of the airspeed and all-at-once steps, the largest sideslip and the aileron and
elevator travel. There is no 6-DOF quality bar yet (part 2 sets it from these): a plant is
*within* when every step settles and the aircraft stays inside the task's envelope.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

from rlpilot.evaluate import montecarlo as mc
from rlpilot.evaluate.runner import run_scenario
from rlpilot.models.sixdof.episode import AERO_GROUPS
from rlpilot.models.sixdof.scenarios import Scenario, nominal

COLUMNS = ("calm", "turbulent")
FIGURES = ("roll_settle_s", "roll_overshoot_pct", "pitch_settle_s", "pitch_overshoot_pct", "airspeed_sse_m_s",
           "beta_max_deg", "aileron_tv", "elevator_tv")
FIGURE_SET = mc.FigureSet(
    "six degrees of freedom", FIGURES,
    {"roll_settle_s": ("roll settling", "s"), "roll_overshoot_pct": ("roll overshoot", "%"),
     "pitch_settle_s": ("pitch settling", "s"), "pitch_overshoot_pct": ("pitch overshoot", "%"),
     "airspeed_sse_m_s": ("airspeed error", "m/s"), "beta_max_deg": ("sideslip", "deg"),
     "aileron_tv": ("aileron TV", "1/s"), "elevator_tv": ("elevator TV", "1/s")},
    ("settling", "envelope"), ("miss settling", "miss envelope"), "roll_settle_s",
    symlog={"pitch_overshoot_pct": 1.0, "roll_overshoot_pct": 1.0})
STEM = "montecarlo_6dof"
#: the per-case figures a plant's figure is the worst of (None: where the case has none)
SOURCE = {"roll_settle_s": "roll settle s", "roll_overshoot_pct": "roll overshoot %",
          "pitch_settle_s": "pitch settle s", "pitch_overshoot_pct": "pitch overshoot %",
          "airspeed_sse_m_s": "airspeed sse", "beta_max_deg": "beta max deg", "aileron_tv": "aileron tv",
          "elevator_tv": "elevator tv"}
SETTLING = ("roll_settle_s", "pitch_settle_s")
MASS_PCT, INERTIA_PCT, LAG_S = 10.0, 10.0, (0.0, 0.05)


@dataclass(frozen=True)
class Uncertainty:
    """The attitude task's ``default`` variation, ``stress`` times wider."""

    stress: float = 1.0

    def __post_init__(self) -> None:
        widest = max(pct for pct, _ in AERO_GROUPS.values())
        if not (self.stress > 0 and self.stress * widest < 100.0):
            raise ValueError(f"expected a stress factor > 0 that keeps every scale positive (K x {widest:g} % "
                             f"< 100 %), got {self.stress!r}")

    def to_dict(self) -> dict[str, Any]:
        k = self.stress
        return {"stress": k, "from": "the attitude task's default variation (rlpilot/models/sixdof/learning.py)",
                "mass_scale": {"uniform_pct": k * MASS_PCT}, "inertia_scale": {"uniform_pct": k * INERTIA_PCT},
                "aero_groups_pct": {g: k * pct for g, (pct, _) in AERO_GROUPS.items()},
                "actuator_lag_s": {"uniform": [k * LAG_S[0], k * LAG_S[1]]},
                "turbulent_column": "JSBSim Milspec light (W20 25 ft/s), seeded per plant",
                "seeding": "plant i of master seed S: numpy default_rng([S, i])"}


def draw_one(u: Uncertainty, seed: int, i: int) -> dict[str, Any]:
    """Plant ``i`` of ``seed``: its scales (episode.py's keys), lag and turbulence seed."""
    rng, k = np.random.default_rng([int(seed), int(i)]), u.stress
    out = {"mass_scale": float(1 + rng.uniform(-1, 1) * k * MASS_PCT / 100),
           "inertia_scale": float(1 + rng.uniform(-1, 1) * k * INERTIA_PCT / 100)}
    for g, (pct, _) in AERO_GROUPS.items():
        out[f"aero_{g}_scale"] = float(1 + rng.uniform(-1, 1) * k * pct / 100)
    out["lag_s"] = float(rng.uniform(k * LAG_S[0], k * LAG_S[1]))
    out["turbulence_seed"] = int(rng.integers(1, 2**31 - 1))
    return out


def plant_scenario(seed: int, i: int, u: Uncertainty = Uncertainty(), column: str = "calm") -> Scenario:
    """Plant ``i`` of ``seed`` flying the nominal steps in the column's conditions."""
    if column not in COLUMNS:
        raise ValueError(f"expected a column in {', '.join(COLUMNS)}, got {column!r}")
    p = draw_one(u, seed, i)
    scales = {k: v for k, v in p.items() if k != "turbulence_seed"}
    turb = "light" if column == "turbulent" else "none"
    cases = tuple(replace(c, scales=scales, turbulence=turb, seed=p["turbulence_seed"] + j)
                  for j, c in enumerate(nominal().cases))
    desc = (f"Monte-Carlo plant {i} of seed {seed} (mass x {p['mass_scale']:.4f}, inertia x "
            f"{p['inertia_scale']:.4f}, lag {p['lag_s'] * 1000:.1f} ms, aero groups "
            + ", ".join(f"{g} x {p[f'aero_{g}_scale']:.3f}" for g in AERO_GROUPS) + f"), {column}")
    return Scenario(f"mc{i}_{column}", desc, cases)


def plant_figures(results: Sequence[Any]) -> dict[str, Any]:
    """One plant's figures (each its worst step's, and which step) and its misses."""
    out: dict[str, Any] = {}
    for f in FIGURES:
        vals = []
        for r in results:
            v = r.figures.get(SOURCE[f], -math.inf if f not in SETTLING else None)
            if f in SETTLING and SOURCE[f] not in r.figures:
                v = -math.inf  # a channel this step does not step
            vals.append(math.inf if v is None else float(v))
        j = int(np.argmax(vals))
        out[f], out[f + ":step"] = (vals[j] if f in SETTLING else max(vals[j], 0.0)), j
    ended = any(r.figures.get("ended") for r in results)
    unsettled = any(r.figures.get(SOURCE[f], 0.0) is None for r in results for f in SETTLING) or any(
        r.figures.get("airspeed settle s", 0.0) is None and r.case.kind == "airspeed" for r in results)
    out.update({"misses:settling": bool(unsettled), "misses:envelope": bool(ended)})
    out["within_bar"] = not (unsettled or ended)
    return out


_JOB: dict[str, Any] = {}


def _fly_plant(task: tuple[str, int]) -> dict[str, dict[str, Any]]:
    column, i = task
    sc = plant_scenario(_JOB["seed"], i, _JOB["u"], column)
    return mc.runner_plant(_JOB, sc, plant_figures, "6dof", _JOB["aircraft"], keep_traces=False)


def run(controllers: Sequence[Any], labels: Sequence[str], n: int, seed: int = 0, u: Uncertainty = Uncertainty(),
        aircraft: Any = None, columns: Sequence[str] = COLUMNS, workers: int | None = None) -> dict[str, Any]:
    """Fly ``n`` plants of ``seed`` with every controller, plant by plant through the runner,
    on ``workers`` processes (default: up to 2; the figures do not depend on it)."""
    if n < 1:
        raise ValueError(f"expected at least 1 plant, got {n}")
    t0 = time.perf_counter()
    _JOB.clear()
    _JOB.update(seed=int(seed), u=u, aircraft=aircraft, labels=list(labels), controllers=list(controllers))
    tasks = [(column, i) for column in columns for i in range(n)]
    done = mc.pool_map(_fly_plant, tasks, workers, max(1, len(tasks) // 16))
    _JOB.clear()
    raw: dict[str, Any] = {}
    for column in columns:
        mine = [d for (c, _), d in zip(tasks, done) if c == column]
        raw[column] = {lb: {k: np.array([d[lb][k] for d in mine]) for k in mine[0][lb]} for lb in labels}
    return {"plants": [draw_one(u, seed, i) for i in range(n)], "raw": raw, "seconds": time.perf_counter() - t0}


def summary(result: dict[str, Any], u: Uncertainty, seed: int, aircraft: str,
            bootstrap: int = mc.BOOTSTRAP) -> dict[str, Any]:
    """The JSON document of a run (the other models' layout)."""
    plants, steps = result["plants"], [c.label for c in nominal().cases]

    def worst_case(column: str, i: int, step: int) -> dict[str, Any]:
        return {"plant": i, "seed": int(seed), **plants[i], "step": steps[step],
                "fly_again": f"rlpilot eval --model 6dof --aircraft {aircraft} --monte-carlo-case {i} --seed {seed} "
                             f"--stress {u.stress:g}" + (" --turbulent" if column == "turbulent" else "")}

    return {
        "model": "6dof", "aircraft": aircraft, "plants": len(plants), "seed": int(seed), "distribution": u.to_dict(),
        "steps": steps, "columns": {"calm": "no turbulence", "turbulent": "JSBSim's light turbulence"},
        "figure_of_a_plant": "its worst step's (settling: inf = ends outside its band, null in JSON)",
        "percentiles": "empirical (numpy percentile, method inverted_cdf)",
        "bootstrap": {"resamples": bootstrap, "confidence": mc.CONFIDENCE, "over": "plants"},
        "bar": {"text": "no 6-DOF bar yet: within = every step settles (roll 1 deg, pitch 0.5 deg, airspeed "
                        "0.5 m/s) and the aircraft stays inside the task's envelope"},
        "seconds": result["seconds"],
        "results": mc.column_statistics(result["raw"], len(plants), seed, bootstrap, FIGURE_SET, worst_case),
    }


def main_mc(args: Any, aircraft: Any) -> int:
    """``--monte-carlo N`` or ``--monte-carlo-case I`` for the 6-DOF model."""
    import sys

    from rlpilot import models
    from rlpilot.errors import CliError
    from rlpilot.evaluate.mc_report import write_run

    ev = models.get("6dof").evaluation
    try:
        u = Uncertainty(stress=args.stress)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    specs = list(dict.fromkeys(([args.controller] if args.controller else []) + list(args.compare or []))) \
        or list(ev.CONTROLLERS)
    built = []
    for spec in specs:
        if spec not in ev.CONTROLLERS:
            raise CliError(ev.UNKNOWN_CONTROLLER.format(names=", ".join(ev.CONTROLLERS), spec=spec))
        built.append((spec, ev.resolve_controller(spec, aircraft)))
    if args.monte_carlo_case is not None:
        if args.monte_carlo_case < 0:
            raise CliError(f"expected --monte-carlo-case I with I >= 0, got {args.monte_carlo_case}")
        sc = plant_scenario(args.seed, args.monte_carlo_case, u, "turbulent" if args.turbulent else "calm")
        text = [sc.description, ""]
        for label, ctl in built:
            results = run_scenario(ctl, sc, aircraft, keep_traces=False, model="6dof")
            text += [ev.format_results(results, ev.summarise(results)), ""]
        sys.stdout.write("\n".join(text).rstrip() + "\n")
        return 0
    if args.monte_carlo < 1:
        raise CliError(f"expected --monte-carlo N with N >= 1, got {args.monte_carlo}")
    res = run([c for _, c in built], [lb for lb, _ in built], args.monte_carlo, args.seed, u, aircraft)
    doc = summary(res, u, args.seed, aircraft.name)
    doc["controllers"] = [lb for lb, _ in built]
    return write_run(args, doc, res["raw"], STEM, FIGURE_SET)
