"""``rlpilot demo --model 6dof``: the schedule, the figures of the flown trace against the
6-DOF bar, and the figure (the evaluation layer's demo names; the flight is the demo engine's,
rlpilot/demo/attitude.py).

The schedule (:data:`DEMO_STEPS`, :data:`DEMO_SPEEDS`): 30° left bank, wings level, 20° right
bank with 3° pitch, wings level, then +5 m/s, each held :data:`DEMO_HOLD_S` simulated seconds.
A pitch ``trim`` is the nominal aircraft's level-trim pitch at the step's airspeed (what an
airspeed step flies in ``rlpilot eval``).

The figures, per step and channel (:func:`rlpilot.models.sixdof.figures.step_figures` on the
step's frames): a stepped channel's settling time into the 1° / 0.5° / 0.5 m/s band, its
overshoot and its steady-state error over the last second; a held channel's largest
deviation; each command's travel (Σ|Δu| / T, norm/s). The bar (:class:`bar.Bar`, held as
``rlpilot eval``'s :data:`bar.HELD` holds it): an attitude step's stepped roll and pitch settle
within 4.5 s / 1.5 s, an airspeed step's airspeed within 7 s (the pitch it trims to is shown,
not held), and nothing leaves the envelope (the task's terminal conditions, learning.py).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from rlpilot.models.sixdof.bar import Bar
from rlpilot.models.sixdof.figures import CHANNELS, COMMANDS, DEG, Trace, step_figures
from rlpilot.tables import render

DEMO_STEPS = "-30:trim,0:trim,20:3,0:trim,0:trim"  # roll:pitch [deg] of each step
DEMO_SPEEDS = "50,50,50,50,55"  # the airspeed target of each step [m/s]
DEMO_HOLD_S = 10.0
DEMO_BAR = Bar()
DEMO_PNG = "demo_6dof.png"  # the demo's figure (each model its own file); the recording: demo_6dof.rrd
DEMO_RRD = "demo_6dof.rrd"
DEMO_POLICY = "ppo_6dof.safetensors"  # the flight layer's SHIPPED_POLICY
DEMO_FALLBACK = ("note: no 6-DOF policy is shipped yet ({path}): flying the 6-DOF LQR in FBWA instead",
                 "lqr (6dof, FBWA; no shipped policy yet)")
DEMO_ATTITUDE = True  # the steps are roll:pitch pairs flown with set-attitude (rlpilot/demo/attitude.py)
UNITS = {"roll": "deg", "pitch": "deg", "airspeed": "m/s"}
LIMITS = {"roll": "roll_settle_s", "pitch": "pitch_settle_s", "airspeed": "airspeed_settle_s"}


def demo_trim_pitch_deg(airspeed_m_s: float) -> float:
    """The seed aircraft's level-trim pitch [deg] at ``airspeed_m_s`` (a ``trim`` pitch target)."""
    from rlpilot.models.sixdof.episode import AttitudePlant
    from rlpilot.sim.aircraft import default_config

    return math.degrees(AttitudePlant("seed", default_config()).plant.reset(float(airspeed_m_s)).theta_rad)


def demo_tables(flight: Any) -> list[tuple[str, bool]]:
    return []  # the pitch-step demo's extra tables: this model reports with demo_report


def _limits() -> tuple[float, float, float, float, float]:
    """The step scenarios' envelope (evaluation.py's): roll 90°, pitch 45°, the seed's α and airspeeds."""
    from rlpilot.sim.aircraft import default_config

    cfg = default_config()
    lo, hi = cfg.envelope.airspeed_min_m_s, cfg.envelope.airspeed_max_m_s
    return math.radians(90.0), math.radians(45.0), math.radians(cfg.envelope.alpha_max_deg), lo, hi


MERGE_FRAMES = 25  # goal changes within 0.5 s of a step's first one are that step's (set-speed, then set-attitude)


def steps_of(goals: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) frame indices of each commanded goal set: from where any of the three goals
    changes to the next change (the goals the flight started with are no step; changes within
    :data:`MERGE_FRAMES` of a step's first one belong to it: its goals are those at its end)."""
    change = np.flatnonzero(np.any(np.abs(np.diff(goals, axis=0)) > 1e-9, axis=1)) + 1
    cuts: list[int] = []
    for c in change.tolist():
        if not cuts or c - cuts[-1] > MERGE_FRAMES:
            cuts.append(c)
    cuts.append(len(goals))
    return [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b - a > MERGE_FRAMES]


def demo_report(sim: dict[str, np.ndarray], ap: dict[str, np.ndarray], bar: Bar = DEMO_BAR
                ) -> tuple[str, bool, list[dict]]:
    """(the figures as text, whether the bar is met, rows for Rerun's figures document) of
    a flown trace: ``sim`` the simulator's trace, ``ap`` the autopilot's columns on the
    simulator's frames (``phi_goal_rad``, ``theta_goal_rad``, ``airspeed_goal_m_s``)."""
    from rlpilot.models.sixdof.learning import outside

    t = np.asarray(sim["t_s"], dtype=float)
    dt = float(t[1] - t[0]) if t.size > 1 else 0.02
    goals = np.column_stack([ap["phi_goal_rad"], ap["theta_goal_rad"], ap["airspeed_goal_m_s"]])
    cmds = np.column_stack([sim[f"{c}_cmd"] for c in COMMANDS])
    roll_lim, pitch_lim, alpha_lim, lo, hi = _limits()
    h = np.asarray(sim["alt_m"], dtype=float)
    left = [k for k in range(t.size) if outside(
        {"phi": sim["phi_rad"][k], "theta": sim["theta_rad"][k], "alpha": sim["alpha_rad"][k],
         "airspeed_m_s": sim["airspeed_m_s"][k], "altitude_m": h[k]}, h[0], roll_lim, pitch_lim, alpha_lim, (lo, hi))]
    rows, travel, fails = [], [], []
    for i, (a, b) in enumerate(steps_of(goals)):
        g = goals[b - 1]  # the step's goals (all of them set by now)
        tr = Trace(t[a:b] - t[a], sim["phi_rad"][a:b], sim["theta_rad"][a:b], sim["airspeed_m_s"][a:b],
                   sim["beta_rad"][a:b], h[a:b], cmds[a:b - 1], np.tile(g, (b - 1 - a, 1)), None)
        fig = step_figures(tr, dt)
        label = f"{i + 1}: roll {math.degrees(g[0]):+.0f}°, pitch {math.degrees(g[1]):+.1f}°, {g[2]:.0f} m/s"
        speed_step = abs(g[2] - goals[a - 1, 2]) > 1e-9
        for ch in CHANNELS:
            unit = UNITS[ch]
            if f"{ch} settle s" in fig:
                settle = fig[f"{ch} settle s"]
                held = (ch == "airspeed") == speed_step  # an airspeed step holds its airspeed, the others roll, pitch
                limit = getattr(bar, LIMITS[ch]) if held else None
                ok = limit is None or settle is not None and settle <= limit
                if not ok:
                    fails.append(f"step {i + 1} {ch}: " + ("never settles" if settle is None else
                                                                f"settles in {settle:.2f} s") + f" (bar {limit:g} s)")
                rows.append({"step": label, "channel": ch, "stepped": "step", "settle [s]": settle,
                             "overshoot [%]": fig[f"{ch} overshoot %"], "sse": fig[f"{ch} sse"],
                             "unit": unit, "bar [s]": limit, "ok": ok})
            else:
                rows.append({"step": label, "channel": ch, "stepped": "hold", "settle [s]": None,
                             "overshoot [%]": None, "sse": fig[f"{ch} dev max"], "unit": unit, "bar [s]": None,
                             "ok": True})
        travel.append((label, *(fig[f"{c} tv"] for c in COMMANDS), fig["beta max deg"], fig["dh m"]))
    if left:
        fails.append(f"left the envelope at t = {t[left[0]]:.2f} s")
    ok = not fails and bool(rows)
    fmt = (lambda v, spec: "-" if v is None else format(v, spec))
    cells = [(r["step"] if r["channel"] == "roll" else "", r["channel"],
              r["stepped"], fmt(r["settle [s]"], ".2f"), fmt(r["overshoot [%]"], ".1f"),
              f"{r['sse']:.3f} {r['unit']}" + (" (max dev)" if r["stepped"] == "hold" else ""),
              "-" if r["bar [s]"] is None else f"{r['bar [s]']:g}",
              "-" if r["bar [s]"] is None else ("ok" if r["ok"] else "MISSED")) for r in rows]
    text = render(("step", "channel", "kind", "settle [s]", "overshoot [%]", "sse (last 1 s)", "bar [s]", "met"), cells,
                  align=["left", "left", "left", "right", "right", "right", "right", "left"])
    text += "\n\ncontrol travel (Σ|Δu| / T, norm/s, the commands as flown), sideslip and altitude change per step:\n"
    text += render(("step", *COMMANDS, "β max [deg]", "Δh [m]"),
                   [(s, *(f"{x:.3f}" for x in v[:4]), f"{v[4]:.2f}", f"{v[5]:+.1f}") for s, *v in travel],
                   align=["left"] + ["right"] * 6)
    text += (f"\n6-DOF bar: roll <= {bar.roll_settle_s:g} s, pitch <= {bar.pitch_settle_s:g} s, airspeed <= "
             f"{bar.airspeed_settle_s:g} s into 1° / 0.5° / 0.5 m/s, nothing leaves the envelope: "
             + ("met" if ok else "NOT met (" + "; ".join(fails or ["no step flown"]) + ")"))
    return text, ok, [{k: ("-" if v is None else v) for k, v in r.items() if k != "ok"}
                      | {"bar": "-" if r["bar [s]"] is None else ("ok" if r["ok"] else "MISSED")} for r in rows]


def demo_plot(sim: dict[str, np.ndarray], ap: dict[str, np.ndarray], path: str | Path, title: str) -> None:
    """Roll, pitch, airspeed with their goals, the four commands, the track seen from above."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(sim["t_s"], dtype=float)
    fig = plt.figure(figsize=(12, 8.5))
    gs = fig.add_gridspec(4, 2, width_ratios=[2.2, 1])
    axes = [fig.add_subplot(gs[i, 0]) for i in range(4)]
    for ax, (key, goal, k, label) in zip(axes, (("phi_rad", "phi_goal_rad", DEG, "roll φ [deg]"),
                                                ("theta_rad", "theta_goal_rad", DEG, "pitch θ [deg]"),
                                                ("airspeed_m_s", "airspeed_goal_m_s", 1.0, "airspeed [m/s]"))):
        ax.plot(t, np.asarray(ap[goal]) * k, "k--", lw=1.1, label="goal")
        ax.plot(t, np.asarray(sim[key]) * k, lw=1.5, label="flown")
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize=8)
    for c in COMMANDS:
        axes[3].plot(t, sim[c], lw=1.0, label=c)
    axes[3].set_ylabel("surfaces (norm), throttle")
    axes[3].set_xlabel("simulated time [s]")
    axes[3].legend(loc="upper right", fontsize=8, ncol=4)
    for ax in axes:
        ax.grid(alpha=0.3)
    top = fig.add_subplot(gs[:, 1])
    top.plot(sim["east_m"], sim["north_m"], lw=1.5)
    top.plot([sim["east_m"][0]], [sim["north_m"][0]], "o", color="tab:green", label="start")
    top.set_xlabel("east [m]")
    top.set_ylabel("north [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.grid(alpha=0.3)
    top.legend(loc="best", fontsize=8)
    top.set_title("track")
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
