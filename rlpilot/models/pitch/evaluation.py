"""Pure pitch, the evaluation layer: what the evaluation engines need of this model. Every
model's layer provides the same names, each engine using its share:

- the rollout (rlpilot/evaluate/runner.py): :func:`resolve_controller`, :func:`get_scenario`,
  :func:`start` (one case's :class:`~rlpilot.evaluate.runner.Flight`: the plant, the flight
  computer, what a frame measures and logs) and :func:`results` (traces -> results);
- ``rlpilot eval`` (rlpilot/evaluate/cli.py): :data:`SCENARIOS` (name -> factory), :data:`ALL`
  (``--scenario all``), :func:`scenario_error`, :data:`CONTROLLERS` (by name),
  :data:`DEFAULT_CONTROLLER`, :data:`UNKNOWN_CONTROLLER`, :func:`flights` (each controller's label, aircraft and note, the
  JSON's head), :func:`summarise`, :data:`DETAIL`, :func:`report` (a controller's tables and
  bars), :func:`compare_text`, :func:`plot_results`, :func:`plot_compare` (or None),
  :data:`PLOT_PREFIX`, :data:`KEEP_TRACES`, :func:`log_rerun` (or None: no Rerun log);
- training's ranking (rlpilot/rl/evaluation.py): :func:`prefly`, :func:`rank`,
  :func:`policy_controller`, :func:`off_nominal_penalty`, :func:`off_nominal_failures`,
  :data:`OFF_NOMINAL_WITHIN`, :data:`distribution_penalty` (or None: no ranking on a
  Monte-Carlo sample);
- ``rlpilot demo``: :data:`DEMO_STEPS`, :data:`DEMO_SPEEDS` (None: no airspeed targets),
  :data:`DEMO_HOLD_S`, :data:`DEMO_BAR`, :data:`DEMO_PNG`, :data:`DEMO_POLICY`, :data:`DEMO_FALLBACK`,
  :func:`demo_tables`, :data:`DEMO_RRD` (the recording written without ``--rerun-save``; None:
  none) and :data:`DEMO_ATTITUDE` (True: the steps are ``ROLL:PITCH`` pairs flown with
  set-attitude, rlpilot/demo/attitude.py, and the layer also gives ``demo_report``,
  ``demo_plot`` and ``demo_trim_pitch_deg``: the 6-DOF model).

Pure pitch flies the step-response family (:mod:`rlpilot.evaluate.steps`,
:mod:`rlpilot.evaluate.step_report`); its scenarios are ``scenarios.py``, its bar ``bar.py``,
its batched evaluation ``batch.py``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any


from rlpilot.evaluate import runner, step_report
from rlpilot.evaluate.runner import Flight, check_controller, jsonable
from rlpilot.evaluate.steps import Trace, step_results, summarise
from rlpilot.models.pitch import bar
from rlpilot.models.pitch.scenarios import SCENARIOS, Scenario, get_scenario
from rlpilot.sim.aircraft import default_config

NAME = "pitch"
ALL = tuple(SCENARIOS)
CONTROLLERS = ("pid", "pid_seed", "lqr")
DEFAULT_CONTROLLER = "lqr"  # flown without --controller; the demo's where no policy is shipped
UNKNOWN_CONTROLLER = "expected a controller in {names} or a policy file path, got {spec!r}"
PLOT_PREFIX = ""
KEEP_TRACES = False  # the bar's envelope count reads the traces flown for the figures
DETAIL = "steps"  # the JSON's per-case records
plot_results, plot_compare = step_report.plot_results, step_report.plot_compare


def scenario_error(name: str, owner: str) -> str:
    """The one line for ``--scenario name`` of the model ``owner``."""
    return (f"expected --scenario in {', '.join(ALL + ('all',))} for --model {NAME}, got "
            f"{name!r} (a --model {owner} scenario)")


def resolve_controller(controller, cfg=None):
    """A controller object, or one built by name (``pid``, ``pid_seed``, ``lqr``, a policy
    path) designed for ``cfg``'s nominal plant."""
    from rlpilot.autopilot.make import make_controller

    if isinstance(controller, (str, Path)):
        name = str(controller)
        if name in CONTROLLERS:
            return make_controller(name, cfg=cfg or default_config())
        return make_controller(name)
    return check_controller(controller)


def start(controller, case, cfg, duration_s, gust_rng) -> Flight:
    """The case on the scalar plant: started trimmed at ``theta0`` (the servo at the true
    plant's trim), the flight computer's previous command at the nominal model's (as in flight)."""
    from rlpilot.autopilot.controllers import FlightComputer, Measurement
    from rlpilot.models.pitch.batch import limits_for
    from rlpilot.sim.dynamics import nominal_trim
    from rlpilot.sim.plant import Plant

    plant = Plant(cfg, aero_scale=case.aero_scale, lag_s=case.lag_s, gust=case.gust, rng=gust_rng)
    theta0 = math.radians(case.theta0_deg)
    plant.reset(theta0, math.radians(case.q0_deg_s))
    fc = FlightComputer(controller, limits_for(cfg))
    fc.reset(float(nominal_trim(cfg)(theta0)))
    goal = case.goal_rad
    fc_step = fc.step

    def frame(k, th, q, x):
        c = fc_step(Measurement(th, q, goal))
        return c, (c, float(getattr(controller, "last_raw", c)))

    def finish(t, states, logs):
        return Trace(t, *states, *logs, goal)

    return Flight(int(round((duration_s or 6.0) / plant.dt)), plant.dt,
                  lambda: (plant.theta, plant.q, plant.elevator), frame, plant.step, finish)


def monte_carlo(args, cfg) -> int:
    """``rlpilot eval --monte-carlo N`` / ``--monte-carlo-case I`` (mc_cli.py, montecarlo.py)."""
    from rlpilot.models.pitch.mc_cli import main_mc

    return main_mc(args, cfg)


def monte_carlo_markdown(doc: dict) -> str:
    """A ``--monte-carlo`` JSON's tables in markdown (docs/montecarlo.md)."""
    from rlpilot.models.pitch.mc_report import markdown

    return markdown(doc)


def results(name: str, sc: Scenario, traces, keep_traces: bool = True, cfg=None):
    return step_results(name, sc, traces, keep_traces)


def flights(args, specs, ctls, cfg):
    """Per controller: (label, the aircraft it flies, a note or None), and the JSON's head.
    A policy flies its own servo (its task's) unless ``--servo``; the label says ``@ideal``
    where that is the ideal one by default."""
    from rlpilot.sim.actuator import with_servo

    out, servos = [], {}
    for spec, ctl in zip(specs, ctls):
        policy = getattr(ctl, "policy", None)
        servo = args.servo or (policy.servo if policy is not None else "real")
        base = spec if spec in CONTROLLERS else Path(spec).stem
        label = f"{base}@ideal" if servo == "ideal" and args.servo is None else base
        note = (f"{label}: the ideal elevator servo (no rate limit, no lag, ±{cfg.actuator.limit_deg:g}° "
                "travel)") if servo == "ideal" else None
        servos[label] = servo
        out.append((label, with_servo(cfg, servo), note))
    return out, {"controllers": list(specs), "servo": servos}


def report(results, summary, scenario: str, label: str, cfg):
    """(text lines, JSON entries (key path, value)) of one controller's results."""
    b = bar.describe(results, scenario, summary=summary)  # the baselines are measured against it too
    return [step_report.format_results(results), b["text"], ""], [(("bar", scenario, label), b)]


def compare_text(summaries, scenario: str) -> str:
    return step_report.format_compare(summaries, duration_s=get_scenario(scenario).duration_s)


def log_rerun(rec, overlay, label: str, scenario: str, results, summary: dict, t0: float,
              first: bool) -> float:
    """Log every case's trace one after the other from ``t0`` (every controller from the
    same ``t0``: overlaid); returns the next free time."""
    t = t0
    for r in results:
        tr = r.trace
        if tr is None:
            continue
        if first:
            rec.log_event(t, f"{scenario}: theta_goal {r.goal_deg:g} deg ({r.case.label})")
        overlay.log_case(label, tr.t_s + t, tr.theta_rad, tr.theta_goal_rad, tr.t_s[:-1] + t,
                         tr.command_rad)
        t += float(tr.t_s[-1]) + 1.0
    rows = [{k: v for k, v in row.items() if k in ("goal_deg", "rise_time_s", "settling_time_s",
                                                    "overshoot_pct", "sse_deg", "elevator_tv_deg_s")}
            for row in summary["per_goal"]]
    rec.log_figures(rows, title=f"Step response: {label}, {scenario}", path=overlay.figures_path(label),
                    t_s=t0)  # at the scenario's start: the table follows the time cursor
    return t


# -- training's ranking of candidate weights (rlpilot/rl/evaluation.py) --------------------

OFF_NOMINAL_WITHIN = False  # the ranking's record: the penalty only
#: training's fixed Monte-Carlo sample (issue 29, item 2): plants, master seed (not the
#: reported runs' seeds, 0 and 29)
RANK_PLANTS, RANK_SEED = 200, 2902


def distribution_penalty(pol, cfg) -> dict[str, Any]:
    """A candidate over training's fixed, seeded Monte-Carlo sample (:data:`RANK_PLANTS`
    plants of seed :data:`RANK_SEED`, calm, batched: montecarlo.py): the share of plants
    within the off-nominal bar and the p95 settling and SSE; the penalty is 10 × the share
    outside the bar plus the p95s' relative excess over the bar (settling 1.5 s, SSE 0.15°),
    each capped at 1, so that training keeps what the distribution rewards."""
    from rlpilot.evaluate.montecarlo import sample_penalty
    from rlpilot.models.pitch.montecarlo import run

    raw = run([policy_controller(pol)], ["policy"], RANK_PLANTS, RANK_SEED, cfg=cfg, columns=("calm",),
              workers=1)["raw"]["calm"]["policy"]
    b = bar.Bar()
    return sample_penalty(raw, {"settling_time_s": b.off_settle_s, "sse_deg": b.off_sse_deg}, RANK_PLANTS, RANK_SEED)
off_nominal_penalty, off_nominal_failures = bar.off_nominal_penalty, bar.off_nominal_failures


def prefly(pols: dict[str, Any], scenario: str, cfg) -> dict[str, Any]:
    """Every case of every weight at once (models/pitch/batch.py) for a rate-action policy;
    {} for a deflection action, which chatters bang-bang and grows a float32 rounding into
    another flight (the runner flies it)."""
    from rlpilot.models.pitch.batch import batchable, run_scenario_batch_many

    sc, names = get_scenario(scenario), list(pols)
    if not (all(batchable(c) for c in sc.cases) and pols[names[0]].action_spec.mode == "rate"):
        return {}
    return dict(zip(names, run_scenario_batch_many([pols[w] for w in names], sc, cfg)))


def policy_controller(pol):
    from rlpilot.autopilot.policy_file import PolicyController

    return PolicyController(pol)


def rank(pol, scenario: str, cfg, flown=None):
    """(summary, bar check, score) of one candidate on ``scenario``; batch figures (``flown``)
    are flown again by the runner where they meet the bar (the runner's decide)."""
    fly = lambda: runner.run_scenario(policy_controller(pol), get_scenario(scenario), cfg, False, NAME)  # noqa: E731
    s = summarise(flown if flown is not None else fly())
    c = bar.check(s)
    if flown is not None and c["ok"]:
        s = summarise(fly())
        c = bar.check(s)
    return jsonable(s), jsonable(c), bar.score(s)


# -- rlpilot demo ----------------------------------------------------------------------------

DEMO_STEPS, DEMO_SPEEDS, DEMO_HOLD_S = "0,3,-5,6,0", None, 4.0
DEMO_BAR = bar.Bar()
DEMO_ATTITUDE, DEMO_RRD = False, None  # pitch steps flown with set-pitch; the recording where --rerun-save says
DEMO_PNG = "demo.png"  # the demo's figure (each model its own file)
DEMO_POLICY = "ddpg.safetensors"  # shipped (rlpilot/data/policies); where missing, the LQR flies:
DEMO_FALLBACK = ("note: the shipped policy {path} does not exist yet: flying the LQR instead",
                 "lqr (no shipped policy yet)")


def demo_tables(flight) -> list[tuple[str, bool]]:
    return []
