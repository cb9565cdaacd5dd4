"""What ``rlpilot demo`` reports: the step-response table of the flown trace against the
model's quality bar (text, and rows for Rerun's figures document) and the figure; a model's
own tables (the longitudinal airspeed steps) are its evaluation layer's ``demo_tables``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rlpilot.demo.flight import Flight
from rlpilot.evaluate.metrics import step_metrics
from rlpilot.tables import render


def step_table(f: Flight):
    """One row per goal change: (from_deg, to_deg, t_step_s, StepMetrics)."""
    changes = np.flatnonzero(np.abs(np.diff(f.theta_goal_rad)) > 1e-9) + 1
    cuts = set(changes.tolist())
    if f.airspeed_goal_m_s is not None:  # a pitch step's record ends where any target changes
        cuts |= set((np.flatnonzero(np.abs(np.diff(f.airspeed_goal_m_s)) > 1e-9) + 1).tolist())
    ends = sorted(cuts) + [len(f.t_s)]
    bounds = [next(e for e in ends if e > c) for c in changes] + [len(f.t_s)]
    rows = []
    for i, start in enumerate(changes):
        end = bounds[i]
        if end - start < 3:
            continue
        sl = slice(start, end)
        goal = float(f.theta_goal_rad[start])
        m = step_metrics(f.t_s[sl] - f.t_s[start], f.theta_rad[sl], goal, f.elevator_rad[sl],
                         theta0=float(f.theta_rad[start]))
        rows.append((math.degrees(float(f.theta_goal_rad[start - 1])), math.degrees(goal),
                     float(f.t_s[start]), m))
    return rows


def step_ok(m, bar) -> bool:
    """A flown step within the model's nominal bar (``model.evaluation.DEMO_BAR``: settle_s,
    overshoot_pct, sse_deg): settled in time, overshoot and SSE within it."""
    settle = m.settling_time_s
    return (settle is not None and settle <= bar.settle_s and (m.overshoot_pct or 0.0) <= bar.overshoot_pct
            and m.sse_deg <= bar.sse_deg)


def format_table(rows, bar) -> tuple[str, bool]:
    """The step table as text, and whether every step is within the bar."""
    fmt = (lambda v, spec: "-" if v is None else format(v, spec))
    cells, all_ok = [], True
    for a, b, t0, m in rows:
        ok = step_ok(m, bar)
        all_ok &= ok
        cells.append((f"{a:+6.1f} -> {b:+5.1f}", f"{t0:.2f}", fmt(m.rise_time_s, ".2f"),
                      fmt(m.settling_time_s, ".2f"), fmt(m.overshoot_pct, ".1f") + "%",
                      f"{m.sse_deg:.3f}", f"{m.max_elevator_deg:.2f}", f"{m.elevator_tv_deg_s:.2f}",
                      "ok" if ok else "MISSED"))
    head = ("step [deg]", "at [s]", "rise [s]", "settle [s]", "overshoot", "sse [deg]", "max de", "de TV", "bar")
    table = render(head, cells, align=["right"] * 8 + ["left"])
    table += (f"\nquality bar: settling <= {bar.settle_s:g} s, overshoot <= {bar.overshoot_pct:g} %, "
              f"steady-state error <= {bar.sse_deg:g} deg: {'met' if all_ok else 'NOT met'}")
    return table, all_ok


def plot(f: Flight, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    deg = 180.0 / math.pi
    fig, ax = plt.subplots(3, 1, figsize=(10, 7.5), sharex=True)
    ax[0].plot(f.t_s, f.theta_goal_rad * deg, "k--", lw=1.2, label="θ_goal")
    ax[0].plot(f.t_s, f.theta_rad * deg, lw=1.5, label="θ")
    ax[0].set_ylabel("pitch [deg]")
    ax[0].legend(loc="upper right")
    ax[1].plot(f.t_s, f.q_rad_s * deg, lw=1.2, color="tab:green")
    ax[1].set_ylabel("q [deg/s]")
    ax[2].plot(f.t_s, f.elevator_cmd_rad * deg, lw=0.8, color="tab:gray", label="δe command")
    ax[2].plot(f.t_s, f.elevator_rad * deg, lw=1.3, color="tab:red", label="δe servo")
    ax[2].set_ylabel("elevator [deg]")
    ax[2].set_xlabel("simulated time [s]")
    ax[2].legend(loc="upper right")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_rows(rows, bar) -> list[dict]:
    """The step table as rows for ``Recorder.log_figures``."""
    out = []
    for a, b, t0, m in rows:
        settle = m.settling_time_s
        ok = step_ok(m, bar)
        nan = float("nan")
        out.append({"step [deg]": f"{a:+.1f} → {b:+.1f}", "at [s]": t0,
                    "rise [s]": nan if m.rise_time_s is None else m.rise_time_s,
                    "settle [s]": nan if settle is None else settle,
                    "overshoot [%]": nan if m.overshoot_pct is None else m.overshoot_pct,
                    "sse [deg]": m.sse_deg, "max δe [deg]": m.max_elevator_deg,
                    "δe TV [deg/s]": m.elevator_tv_deg_s, "bar": "ok" if ok else "MISSED"})
    return out
