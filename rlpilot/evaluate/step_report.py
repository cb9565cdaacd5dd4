"""Reports of step-response results (:mod:`rlpilot.evaluate.steps`): text tables, JSON
and PNG figures.

Tables and JSON need only the standard library and numpy; the plotting functions import
matplotlib (Agg backend) when called, so importing this module stays light.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

from rlpilot.evaluate.metrics import DEG
from rlpilot.evaluate.report import pyplot, save_figure
from rlpilot.evaluate.steps import StepResult, summarise
from rlpilot.tables import render

#: (figure key, column header, format) for the tables.
COLUMNS = (
    ("rise_time_s", "rise s", "{:.3f}"),
    ("settling_time_s", "settle s", "{:.3f}"),
    ("overshoot_pct", "OS %", "{:.2f}"),
    ("sse_deg", "SSE deg", "{:.4f}"),
    ("elevator_tv_deg_s", "TV deg/s", "{:.2f}"),
    ("smoothness", "Sm", "{:.4f}"),
    ("max_elevator_deg", "|de|max", "{:.2f}"),
)


def fmt(value: float | None, spec: str, figure: str = "", duration_s: float | None = None) -> str:
    """One table cell: '-' when not applicable; an unsettled run shows as ``>T``."""
    if figure == "settling_time_s" and (value is None or (isinstance(value, float) and math.isinf(value))):
        return f">{duration_s:g}" if duration_s else "never"
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return spec.format(value)


def _duration(results: Sequence[StepResult]) -> float | None:
    return max((r.duration_s for r in results), default=None)


def step_label(row: dict[str, Any]) -> str:
    """``"5"`` for a step to 5° from level flight, ``"-10 -> 10"`` for one between two goals."""
    t0 = row.get("from_deg", 0.0)
    return f"{row['goal_deg']:g}" if t0 == 0.0 else f"{t0:g} -> {row['goal_deg']:g}"


def format_results(results: Sequence[StepResult], duration_s: float | None = None) -> str:
    """Per-goal table (worst over the goal's cases) followed by the worst case row."""
    s = summarise(results)
    dur = duration_s or _duration(results)
    header = ["step deg", "cases"] + [c[1] for c in COLUMNS]
    rows = []
    for row in s["per_goal"]:
        rows.append([step_label(row), str(row["cases"])]
                    + [fmt(row[k], f, k, dur) for k, _, f in COLUMNS])
    rows.append(["worst", str(s["cases"])] + [fmt(s["worst"][k], f, k, dur) for k, _, f in COLUMNS])
    title = f"{s['controller']} - {s['scenario']} ({s['cases']} cases, {s['unsettled']} unsettled)"
    where = ", ".join(f"{k.split('_')[0]} @ {s['worst_case'][k]}"
                      for k in ("settling_time_s", "overshoot_pct", "sse_deg") if k in s["worst_case"])
    return f"{title}\n{render(header, rows)}\nworst cases: {where}"


def format_compare(summaries: Sequence[dict[str, Any]], duration_s: float | None = None) -> str:
    """Side by side: the worst-case figures of several controllers (one scenario), then
    the per-goal settling time and steady-state error."""
    if not summaries:
        raise ValueError("expected at least one summary to compare, got none")
    names = [s["controller"] for s in summaries]
    header = ["worst case"] + names
    rows = [[label] + [fmt(s["worst"][k], f, k, duration_s) for s in summaries]
            for k, label, f in COLUMNS]
    rows.append(["unsettled"] + [str(s["unsettled"]) for s in summaries])
    out = [f"comparison - {summaries[0]['scenario']}", render(header, rows), ""]
    steps = [step_label(r) for r in summaries[0]["per_goal"]]
    header = ["step deg"] + [f"{n} settle s" for n in names] + [f"{n} SSE deg" for n in names]
    rows = []
    for i, g in enumerate(steps):
        rows.append([g]
                    + [fmt(s["per_goal"][i]["settling_time_s"], "{:.3f}", "settling_time_s", duration_s)
                       for s in summaries]
                    + [fmt(s["per_goal"][i]["sse_deg"], "{:.4f}") for s in summaries])
    out.append(render(header, rows))
    return "\n".join(out)


def plot_results(results: Sequence[StepResult], path: str | Path, title: str | None = None) -> Path:
    """Write a PNG like the thesis' figures: theta and theta_goal, q and the elevator
    against time, one line per case (colour by goal). Needs traces."""
    rs = [r for r in results if r.trace is not None]
    if not rs:
        raise ValueError("expected results with traces to plot (run with keep_traces=True), got none")
    plt = pyplot()
    goals = sorted({r.goal_deg for r in rs})
    cmap = plt.get_cmap("coolwarm")
    span = max(1e-9, max(goals) - min(goals))
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    alpha = 0.9 if len(rs) <= 25 else 0.45
    for r in rs:
        tr = r.trace
        c = cmap((r.goal_deg - min(goals)) / span)
        axes[0].plot(tr.t_s, tr.theta_rad * DEG, color=c, lw=1.2, alpha=alpha)
        axes[0].plot([tr.t_s[0], tr.t_s[-1]], [r.goal_deg] * 2, color=c, lw=0.8, ls="--", alpha=0.6)
        axes[1].plot(tr.t_s, tr.q_rad_s * DEG, color=c, lw=1.0, alpha=alpha)
        axes[2].plot(tr.t_s, tr.elevator_rad * DEG, color=c, lw=1.0, alpha=alpha)
    axes[0].set_ylabel("θ, θ_goal (dashed) [deg]")
    axes[1].set_ylabel("q [deg/s]")
    axes[2].set_ylabel("δe (servo) [deg]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    s = summarise(rs)
    w = s["worst"]
    settle = "never" if not math.isfinite(w["settling_time_s"]) else f"{w['settling_time_s']:.2f} s"
    fig.suptitle(title or f"{s['controller']} - {s['scenario']}: worst settle {settle}, "
                 f"overshoot {w['overshoot_pct'] or 0:.1f} %, SSE {w['sse_deg']:.3f}°, "
                 f"TV {w['elevator_tv_deg_s']:.1f}°/s")
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(min(goals), max(goals)))
    fig.colorbar(sm, ax=axes, label="θ_goal [deg]", shrink=0.6)
    return save_figure(fig, path)


def plot_compare(results_by_controller: dict[str, Sequence[StepResult]], path: str | Path,
                 goals_deg: Sequence[float] = (-8.0, 1.0, 5.0)) -> Path:
    """Write a PNG overlaying several controllers on a few goals (first case of each)."""
    plt = pyplot()
    fig, axes = plt.subplots(3, len(goals_deg), figsize=(4.2 * len(goals_deg), 8), sharex=True,
                             squeeze=False)
    for j, g in enumerate(goals_deg):
        for name, rs in results_by_controller.items():
            r = next((r for r in rs if r.goal_deg == g and r.trace is not None), None)
            if r is None:
                continue
            tr = r.trace
            axes[0, j].plot(tr.t_s, tr.theta_rad * DEG, lw=1.2, label=name)
            axes[1, j].plot(tr.t_s, tr.q_rad_s * DEG, lw=1.0)
            axes[2, j].plot(tr.t_s, tr.elevator_rad * DEG, lw=1.0)
        axes[0, j].axhline(g, color="k", ls="--", lw=0.8)
        axes[0, j].set_title(f"θ_goal = {g:g}°")
        axes[2, j].set_xlabel("time [s]")
        for i in range(3):
            axes[i, j].grid(True, alpha=0.3)
    axes[0, 0].set_ylabel("θ [deg]")
    axes[1, 0].set_ylabel("q [deg/s]")
    axes[2, 0].set_ylabel("δe [deg]")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)
