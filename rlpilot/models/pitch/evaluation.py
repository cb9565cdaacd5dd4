"""Pure pitch, the evaluation layer: what the evaluation engines (``rlpilot eval``, training's
evaluation, the demo's report) need of this model. Every model's layer provides the same
names:

- scenarios: :data:`SCENARIOS` (name -> factory), :data:`ALL` (what ``--scenario all``
  flies), :func:`get_scenario`, :func:`scenario_error` (the one line for another model's);
- controllers: :data:`CONTROLLERS` (the classical ones, by name), :func:`resolve_controller`,
  :func:`build_controller` (the command line's, one-line errors);
- the rollout: :func:`start` (one case's :class:`~rlpilot.evaluate.runner.Flight`: the plant,
  the flight computer, a frame's measurement) and :func:`results` (traces -> results);
- figures and report: :func:`summarise`, :func:`results_json`, :func:`flights` (each
  controller's label, aircraft and note), :func:`report` (a result's table and bars),
  :func:`format_compare`, :func:`plot_results`, :func:`plot_compare` (or None),
  :data:`PLOT_PREFIX`, :data:`KEEP_TRACES`, :func:`log_rerun` (or None: no Rerun log);
- the bar: :func:`describe` (rlpilot/models/pitch/bar.py); training's ranking:
  :func:`ranking_aircraft`, :func:`prefly`, :func:`rank`, :func:`rank_off_nominal`,
  :func:`warm`;
- the demo: :data:`DEMO_STEPS`, :data:`DEMO_SPEEDS` (None: no airspeed targets),
  :data:`DEMO_HOLD_S`, :data:`DEMO_BAR`, :func:`demo_policy`, :func:`demo_fallback`,
  :func:`demo_tables`.

The step-response figures are the family of :mod:`rlpilot.evaluate.steps`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from rlpilot.errors import CliError
from rlpilot.evaluate import runner, step_report
from rlpilot.evaluate.runner import Flight, check_controller, is_path, jsonable
from rlpilot.evaluate.steps import Trace, limits_for, step_results, summarise
from rlpilot.models.pitch import bar
from rlpilot.models.pitch.scenarios import SCENARIOS, Scenario, get_scenario
from rlpilot.sim.aircraft import default_config

NAME = "pitch"
ALL = tuple(SCENARIOS)
CONTROLLERS = ("pid", "pid_seed", "lqr")
PLOT_PREFIX = ""
KEEP_TRACES = False  # the bar's envelope count reads the traces flown for the figures
Bar, describe, check = bar.Bar, bar.describe, bar.check
results_json, format_compare = step_report.results_json, step_report.format_compare
plot_results, plot_compare = step_report.plot_results, step_report.plot_compare


def scenario_error(name: str) -> str:
    return (f"expected --scenario in {', '.join(ALL + ('all',))} for --model {NAME}, got "
            f"{name!r} (a --model longitudinal scenario)")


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


def build_controller(spec: str, cfg):
    """``rlpilot eval``'s controller: a name, or a policy file (one-line errors)."""
    if spec not in CONTROLLERS:
        p = Path(spec)
        if not is_path(spec) and not p.exists():
            raise CliError(f"expected a controller in {', '.join(CONTROLLERS)} or a policy file path, "
                           f"got {spec!r}")
        if not p.is_file():
            raise CliError(f"expected a policy file, got no file at {spec!r}")
    try:
        return resolve_controller(spec, cfg)
    except ValueError as exc:  # PolicyFileError and friends: one line already
        raise CliError(str(exc).splitlines()[0]) from None


def start(controller, case, cfg, duration_s, gust_rng) -> Flight:
    """The case on the scalar plant: started trimmed at ``theta0`` (the servo at the true
    plant's trim), the flight computer's previous command at the nominal model's (as in flight)."""
    from rlpilot.autopilot.controllers import FlightComputer, Measurement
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
    b = describe(results, scenario, summary=summary)  # the baselines are measured against it too
    return [step_report.format_results(results), b["text"], ""], [(("bar", scenario, label), b)]


def compare_text(summaries, scenario: str) -> str:
    return format_compare(summaries, duration_s=get_scenario(scenario).duration_s)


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

OFF_NOMINAL_FIELDS = ("off_nominal_penalty",)


def ranking_aircraft(meta: dict[str, Any]):
    """The aircraft a candidate flies: the shipped one with its task's servo."""
    from rlpilot.sim.actuator import with_servo

    return with_servo(default_config(), meta.get("task", {}).get("servo", "real"))


def prefly(pols: dict[str, Any], scenario: str, cfg) -> dict[str, Any]:
    """Every case of every weight at once (evaluate/batch.py) for a rate-action policy; {}
    for a deflection action, which chatters bang-bang and grows a float32 rounding into
    another flight (the runner flies it)."""
    from rlpilot.evaluate.batch import batchable, run_scenario_batch_many

    sc, names = get_scenario(scenario), list(pols)
    if not (all(batchable(c) for c in sc.cases) and pols[names[0]].action_spec.mode == "rate"):
        return {}
    return dict(zip(names, run_scenario_batch_many([pols[w] for w in names], sc, cfg)))


def _controller(pol):
    from rlpilot.autopilot.policy_file import PolicyController

    return PolicyController(pol)


def rank(pol, scenario: str, cfg, flown=None):
    """(summary, bar check, score) of one candidate on ``scenario``; batch figures (``flown``)
    are flown again by the runner where they meet the bar (the runner's decide)."""
    fly = lambda: runner.run_scenario(_controller(pol), get_scenario(scenario), cfg, keep_traces=False)  # noqa: E731
    s = summarise(flown if flown is not None else fly())
    c = bar.check(s)
    if flown is not None and c["ok"]:
        s = summarise(fly())
        c = bar.check(s)
    return jsonable(s), jsonable(c), bar.score(s)


def rank_off_nominal(pol, scenarios, cfg) -> dict[str, Any]:
    flown = [r for name in scenarios for r in runner.run_scenario(_controller(pol), name, cfg)]
    return {"off_nominal_penalty": bar.off_nominal_penalty(flown)}


def warm() -> bool:
    """Fly the LQR once (the bar's elevator-travel reference, cached per process)."""
    return bar.lqr_tv() > 0


# -- rlpilot demo ----------------------------------------------------------------------------

DEMO_STEPS, DEMO_SPEEDS, DEMO_HOLD_S = "0,3,-5,6,0", None, 4.0
DEMO_BAR = Bar()


def demo_policy() -> Path | None:
    """The policy the demo flies by default: the shipped one; None where it is missing."""
    from rlpilot.autopilot.policy_file import PolicyFileError, shipped_policy

    try:
        return shipped_policy()
    except PolicyFileError:
        return None


def demo_fallback(path: Path | None) -> tuple[str, str]:
    """(the note, what flies) where the policy at ``path`` is missing: the LQR."""
    return (f"note: the shipped policy {path or 'ddpg.safetensors'} does not exist yet: flying the LQR instead",
            "lqr (no shipped policy yet)")


def demo_tables(flight) -> list[tuple[str, bool]]:
    return []
