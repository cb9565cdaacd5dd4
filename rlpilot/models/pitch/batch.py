"""Pure pitch: a policy flown through every case of a scenario at once, the runner's frame
batched (training's evaluation of rate-action policies: ``prefly`` of the evaluation layer).

:func:`rlpilot.evaluate.runner.simulate` flies one case at a time in Python floats, which
is what the autopilot does and what ``rlpilot eval`` reports. Training evaluates a
checkpoint every few thousand steps, and there the per-frame cost of one case at a time
(the policy's forward pass, the observer, the plant, each for one aircraft) was most of an
evaluation. :func:`simulate_batch` flies all cases of a scenario as one batch: the batched
:class:`~rlpilot.sim.plant.Plant` (the same ``step_physics``), the batched
:class:`~rlpilot.autopilot.observation.Observer`, one forward pass of the policy per
frame, the same two limits (the policy's action scaling, then the flight computer's) and
the same initial conditions (servo at the true plant's trim, the flight computer's
previous command at the nominal model's).

It covers the cases it can fly exactly as the runner does: no gusts and no sensor noise
(their random streams are per case in the runner); :func:`batchable` says which. The
figures agree with the runner's to rounding (the batched matrix products of float32
weights sum in another order): tests/test_batch_eval.py compares both, case by case. Where
a figure decides something (a checkpoint meeting the bar), training flies the runner again
(rl/train.py).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from rlpilot.autopilot.controllers import ControllerFault
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.observation import Observer
from rlpilot.evaluate.steps import StepResult, Trace, step_results
from rlpilot.models.pitch.scenarios import Case, Scenario, get_scenario
from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.dynamics import nominal_trim
from rlpilot.sim.plant import Plant


def limits_for(cfg: AircraftConfig) -> ElevatorLimits:
    """The flight computer's command limits: the aircraft's servo limits at its period."""
    a = cfg.actuator
    return ElevatorLimits.from_degrees(a.limit_deg, a.rate_limit_deg_s, cfg.timing.dt_s)


def batchable(case: Case) -> bool:
    """True where :func:`simulate_batch` flies ``case`` as the runner does: no gusts, no noise."""
    return not case.gust.enabled and not case.noise.enabled


def simulate_batch(policy, cases: Sequence[Case], cfg: AircraftConfig | None = None,
                   duration_s: float = 6.0) -> list[Trace]:
    """Fly every case with ``policy`` (a :class:`~rlpilot.autopilot.policy_file.Policy`)
    behind the aircraft's limits, as :func:`~rlpilot.evaluate.runner.simulate` does each."""
    return simulate_batch_many([policy], cases, cfg, duration_s)[0]


def simulate_batch_many(policies: Sequence, cases: Sequence[Case], cfg: AircraftConfig | None = None,
                        duration_s: float = 6.0) -> list[list[Trace]]:
    """Fly every case with each of ``policies`` (weights of one actor: the same observation,
    action and limits) in one batch of ``len(policies) × len(cases)`` aircraft: one plant,
    observer and limit step per frame for all of them, each policy's forward pass on its own
    rows. Each policy's flights are those :func:`simulate_batch` gives it alone (the same
    rows, the same arithmetic: tests/test_batch_eval.py). Returns one list of traces per policy."""
    cfg = cfg or default_config()
    bad = [c.label or f"{c.goal_deg:g} deg" for c in cases if not batchable(c)]
    if bad:
        raise ValueError(f"expected cases without gusts or sensor noise, got {', '.join(bad[:3])}")
    if not policies:
        raise ValueError("expected at least one policy to fly, got none")
    first = policies[0]
    for p in policies[1:]:
        if (p.obs_spec, p.action_spec, p.limits) != (first.obs_spec, first.action_spec, first.limits):
            raise ValueError("expected policies with one observation, action and limits, got "
                             f"{p.obs_spec.layout}/{p.action_spec.mode} beside "
                             f"{first.obs_spec.layout}/{first.action_spec.mode}")
    n_cases, k = len(cases), len(policies)
    n = n_cases * k
    fc_limits, limits, action = limits_for(cfg), first.limits, first.action_spec
    plant = Plant(cfg, n=n)
    lag = [cfg.actuator.lag_s if c.lag_s is None else c.lag_s for c in cases] * k
    theta0 = np.tile(np.radians([c.theta0_deg for c in cases]), k)
    plant.reset_some(np.arange(n), theta0, np.tile(np.radians([c.q0_deg_s for c in cases]), k),
                     aero_scale=np.tile(np.array([c.aero_scale for c in cases], dtype=float), (k, 1)), lag_s=lag)
    observer = Observer(first.obs_spec, limits.dt_s, n=n)
    observer.reset()
    prev = np.asarray(nominal_trim(cfg)(theta0), dtype=float)
    goal = np.tile(np.array([c.goal_rad for c in cases]), k)
    steps = int(round(duration_s / plant.dt))
    theta = np.empty((steps + 1, n))
    q = np.empty((steps + 1, n))
    elev = np.empty((steps + 1, n))
    cmd_hist = np.empty((steps, n))
    raw_hist = np.empty((steps, n))
    rows = [slice(i * n_cases, (i + 1) * n_cases) for i in range(k)]
    a = np.empty(n)
    for f in range(steps):
        theta[f], q[f], elev[f] = plant.theta, plant.q, plant.elevator
        obs = observer.observe(plant.theta, plant.q, goal, prev)
        for p, r in zip(policies, rows):
            a[r] = p.act(obs[r])[:, 0]
        if not np.isfinite(a).all():
            raise ControllerFault(f"policy returned a non-finite command at frame {f}")
        cmd = fc_limits.apply(action.to_command(a, prev, limits), prev)
        cmd_hist[f], raw_hist[f] = cmd, a
        prev = cmd
        plant.step(cmd)
    theta[steps], q[steps], elev[steps] = plant.theta, plant.q, plant.elevator
    t = np.arange(steps + 1) * plant.dt
    return [[Trace(t, theta[:, i].copy(), q[:, i].copy(), elev[:, i].copy(), cmd_hist[:, i].copy(),
                   raw_hist[:, i].copy(), float(goal[i])) for i in range(r.start, r.stop)] for r in rows]


def run_scenario_batch(policy, scenario: str | Scenario = "nominal", cfg: AircraftConfig | None = None,
                       keep_traces: bool = False, name: str | None = None) -> list[StepResult]:
    """:func:`~rlpilot.evaluate.runner.run_scenario` for a policy, every case in one batch
    (every case must be :func:`batchable`)."""
    sc = get_scenario(scenario)
    traces = simulate_batch(policy, sc.cases, cfg, sc.duration_s)
    label = name or f"policy:{policy.meta.get('algo', '?')}/{policy.meta.get('preset', '?')}"
    return step_results(label, sc, traces, keep_traces)


def run_scenario_batch_many(policies: Sequence, scenario: str | Scenario = "nominal",
                            cfg: AircraftConfig | None = None) -> list[list[StepResult]]:
    """:func:`run_scenario_batch` for each of ``policies``, all flown in one batch
    (:func:`simulate_batch_many`): one list of step results per policy."""
    sc = get_scenario(scenario)
    flown = simulate_batch_many(policies, sc.cases, cfg, sc.duration_s)
    return [step_results(f"policy:{p.meta.get('algo', '?')}/{p.meta.get('preset', '?')}", sc, traces, False)
            for p, traces in zip(policies, flown)]
