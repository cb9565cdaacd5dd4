"""The step-response family of figures: one goal held through a flight, as the pure-pitch
model flies its cases (a model's evaluation layer chooses it; ``models/<name>/evaluation.py``).

A :class:`Trace` is one flight; a :class:`StepResult` its figures
(:func:`~rlpilot.evaluate.metrics.step_metrics`); :func:`summarise` the worst case and the
mean over a scenario, and :func:`per_goal` the worst case of each step. Nothing here imports
matplotlib.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np

from rlpilot.evaluate.metrics import StepMetrics, step_metrics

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
    case: Any  # the model's case: goal_deg, theta0_deg, label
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


def step_results(name: str, sc, traces: Sequence[Trace], keep_traces: bool = True) -> list[StepResult]:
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
    :func:`~rlpilot.evaluate.runner.jsonable` before writing JSON). Inapplicable figures
    (rise time and overshoot of the 0° step) are left out of worst and mean.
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
