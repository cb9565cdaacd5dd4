"""Fly a controller through the scenarios and collect its step-response figures.

The frame is the one of docs/design.md, identical to the env's and the autopilot's::

    measured theta_k, q_k (truth + sensor noise)
    cmd_k = FlightComputer.step(Measurement(theta_k, q_k, goal))   # controller + limits
    plant.step(cmd_k)                                              # servo, RK4, gusts

Any :class:`~rlpilot.autopilot.controllers.Controller` flies here: PID, LQR, or a
:class:`~rlpilot.autopilot.policy_file.PolicyController`. The plant is the scalar
:class:`~rlpilot.sim.plant.Plant` (Python floats), so one 6 s case costs a few ms.
Nothing here imports matplotlib.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from rlpilot.autopilot.controllers import Controller, FlightComputer, Measurement
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.make import make_controller
from rlpilot.evaluate.metrics import StepMetrics, step_metrics
from rlpilot.evaluate.scenarios import Case, Scenario, get_scenario
from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.disturbance import sensor_noise
from rlpilot.sim.dynamics import nominal_trim
from rlpilot.sim.plant import Plant

#: Figures reported per step, with the direction that is "worse" (all: larger).
FIGURES = ("rise_time_s", "settling_time_s", "overshoot_pct", "sse_deg",
           "elevator_tv_deg_s", "smoothness", "max_elevator_deg", "max_elevator_rate_deg_s")


@dataclass
class Trace:
    """One flight, SI. States are sampled at the frames ``t_s`` (N+1 samples, 0 … T);
    ``command_rad`` (limited) and ``raw`` (controller's own output: the unlimited command
    for PID/LQR, the action in [-1, 1] for a policy) at the N frames where they were
    issued (``t_s[:-1]``)."""

    t_s: np.ndarray
    theta_rad: np.ndarray
    q_rad_s: np.ndarray
    elevator_rad: np.ndarray
    command_rad: np.ndarray
    raw: np.ndarray
    theta_goal_rad: float


@dataclass
class StepResult:
    """The figures of one case flown by one controller, and (optionally) its trace."""

    controller: str
    scenario: str
    case: Case
    metrics: StepMetrics
    trace: Trace | None = None
    duration_s: float = 6.0  # length of the flight [s]

    @property
    def goal_deg(self) -> float:
        return self.case.goal_deg

    def to_dict(self) -> dict[str, Any]:
        return {"controller": self.controller, "scenario": self.scenario,
                "goal_deg": self.case.goal_deg, "case": self.case.label,
                **self.metrics.to_dict()}


def limits_for(cfg: AircraftConfig) -> ElevatorLimits:
    """The flight computer's command limits: the aircraft's servo limits at its period."""
    a = cfg.actuator
    return ElevatorLimits.from_degrees(a.limit_deg, a.rate_limit_deg_s, cfg.timing.dt_s)


def resolve_controller(controller: Controller | str | Path, cfg: AircraftConfig | None = None
                       ) -> Controller:
    """A controller object, or one built by name (``pid``, ``pid_seed``, ``lqr``, a policy
    path) designed for ``cfg``'s nominal plant."""
    if isinstance(controller, (str, Path)):
        name = str(controller)
        if name in ("pid", "pid_seed", "lqr"):
            return make_controller(name, cfg=cfg or default_config())
        return make_controller(name)
    for attr in ("reset", "command"):
        if not callable(getattr(controller, attr, None)):
            raise TypeError(f"expected a Controller with reset() and command(), got "
                            f"{type(controller).__name__} without {attr}()")
    return controller


def simulate(controller: Controller, case: Case, cfg: AircraftConfig | None = None,
             duration_s: float = 6.0) -> Trace:
    """Fly ``case`` with ``controller`` behind the aircraft's limits for ``duration_s``."""
    cfg = cfg or default_config()
    seq = np.random.SeedSequence(case.seed)
    gust_rng, noise_rng = (np.random.default_rng(s) for s in seq.spawn(2))
    plant = Plant(cfg, aero_scale=case.aero_scale, lag_s=case.lag_s, gust=case.gust,
                  rng=gust_rng)
    theta0 = math.radians(case.theta0_deg)
    plant.reset(theta0, math.radians(case.q0_deg_s))  # the servo at the true plant's trim
    fc = FlightComputer(controller, limits_for(cfg))
    fc.reset(float(nominal_trim(cfg)(theta0)))  # the flight computer's: the nominal model's, as in flight
    n = int(round(duration_s / plant.dt))
    goal = case.goal_rad
    noise_cfg = case.noise
    noisy = noise_cfg.enabled
    theta = [0.0] * (n + 1)
    q = [0.0] * (n + 1)
    elev = [0.0] * (n + 1)
    cmd = [0.0] * n
    raw = [0.0] * n
    step = plant.step
    fc_step = fc.step
    for k in range(n):
        th, qq = plant.theta, plant.q
        theta[k], q[k], elev[k] = th, qq, plant.elevator
        if noisy:
            nt, nq = sensor_noise(noise_cfg, noise_rng)
            th, qq = th + nt, qq + nq
        c = fc_step(Measurement(th, qq, goal))
        cmd[k] = c
        raw[k] = float(getattr(controller, "last_raw", c))
        step(c)
    theta[n], q[n], elev[n] = plant.theta, plant.q, plant.elevator
    return Trace(np.arange(n + 1) * plant.dt, np.array(theta), np.array(q), np.array(elev),
                 np.array(cmd), np.array(raw), goal)


def run_scenario(controller: Controller | str | Path, scenario: str | Scenario = "nominal",
                 cfg: AircraftConfig | None = None, keep_traces: bool = True
                 ) -> list[StepResult]:
    """Fly every case of ``scenario`` and return one :class:`StepResult` per case.

    ``controller`` is a Controller (PID, LQR, PolicyController, ...) or a name/path for
    :func:`resolve_controller`. ``cfg``: the aircraft (default: the shipped one). The
    controller is reset before each case.
    """
    cfg = cfg or default_config()
    ctl = resolve_controller(controller, cfg)
    sc = get_scenario(scenario)
    traces = []
    for case in sc.cases:
        ctl.reset()
        traces.append(simulate(ctl, case, cfg, sc.duration_s))
    return step_results(getattr(ctl, "name", type(ctl).__name__), sc, traces, keep_traces)


def step_results(name: str, sc: Scenario, traces: Sequence[Trace], keep_traces: bool = True
                 ) -> list[StepResult]:
    """One :class:`StepResult` per case of ``sc`` from its flown ``traces`` (in case order)."""
    out = []
    for case, tr in zip(sc.cases, traces):
        m = step_metrics(tr.t_s, tr.theta_rad, tr.theta_goal_rad, tr.elevator_rad,
                         theta0=math.radians(case.theta0_deg))
        out.append(StepResult(name, sc.name, case, m, tr if keep_traces else None, sc.duration_s))
    return out


def _worse(values: Iterable[float | None], figure: str) -> float | None:
    """Worst (largest) of the values; for settling time a None (never settled) is inf."""
    vals = list(values)
    if figure == "settling_time_s":
        vals = [math.inf if v is None else v for v in vals]
    else:
        vals = [v for v in vals if v is not None]
    return max(vals) if vals else None


def _mean(values: Iterable[float | None]) -> float | None:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(vals)) if vals else None


def per_goal(results: Sequence[StepResult]) -> list[dict[str, Any]]:
    """One row per step (start attitude, goal): the worst of each figure over its cases.
    Rows from level flight come first (``from_deg`` 0), by goal; then the steps between
    two goals, by start and goal."""
    keys = sorted({(r.case.theta0_deg != 0.0, r.case.theta0_deg, r.goal_deg) for r in results})
    rows = []
    for _, t0, g in keys:
        rs = [r for r in results if r.goal_deg == g and r.case.theta0_deg == t0]
        row: dict[str, Any] = {"from_deg": t0, "goal_deg": g, "cases": len(rs)}
        for f in FIGURES:
            row[f] = _worse((getattr(r.metrics, f) for r in rs), f)
        rows.append(row)
    return rows


def summarise(results: Sequence[StepResult], goals_deg: Sequence[float] | None = None
              ) -> dict[str, Any]:
    """Worst-case and mean figures over ``results`` (optionally only ``goals_deg``).

    Returns ``{"controller", "scenario", "cases", "unsettled", "worst": {figure: value},
    "worst_case": {figure: "goal/label"}, "mean": {figure: value}, "per_goal": [rows]}``.
    A case that never settles makes ``worst["settling_time_s"]`` = ``inf`` (use
    :func:`jsonable` before writing JSON). Inapplicable figures (rise time and overshoot
    of the 0° step) are left out of worst and mean.
    """
    rs = list(results)
    if goals_deg is not None:
        wanted = {float(g) for g in goals_deg}
        rs = [r for r in rs if r.goal_deg in wanted]
    if not rs:
        raise ValueError("expected at least one step result to summarise, got none")
    worst, where, mean = {}, {}, {}
    for f in FIGURES:
        vals = [getattr(r.metrics, f) for r in rs]
        worst[f] = _worse(vals, f)
        key = [(math.inf if v is None and f == "settling_time_s" else v) for v in vals]
        cands = [(v, i) for i, v in enumerate(key) if v is not None]
        if cands:
            i = max(cands)[1]
            where[f] = f"{rs[i].goal_deg:g} deg ({rs[i].case.label})" if rs[i].case.theta0_deg == 0 \
                else f"{rs[i].case.theta0_deg:g} -> {rs[i].goal_deg:g} deg"
        mean[f] = _mean(vals)
    return {
        "controller": rs[0].controller,
        "scenario": rs[0].scenario,
        "cases": len(rs),
        "unsettled": sum(r.metrics.settling_time_s is None for r in rs),
        "worst": worst,
        "worst_case": where,
        "mean": mean,
        "per_goal": per_goal(rs),
    }


def jsonable(obj: Any) -> Any:
    """``obj`` with non-finite floats replaced by None (strict JSON) and numpy scalars
    made Python numbers."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj
