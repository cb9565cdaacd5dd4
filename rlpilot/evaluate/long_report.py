"""Longitudinal evaluation reports: the acceptance bar as code, text tables, JSON, a PNG.

The LQR acceptance (issue 11; docs/evaluation.md, "Longitudinal"), on the nominal plant:

- pitch steps to every goal inside ``holdable_pitch_range`` at 50 m/s: settling ≤ 1.5 s,
  overshoot ≤ 5 %, SSE ≤ 0.05°, airspeed within ±1 m/s of its goal all the time; goals
  beyond the range are reported (their airspeed drift), not held to the bar;
- the 50 → 55 → 45 → 50 m/s airspeed steps: pitch within ±0.5° of its goal, settling into
  ±0.5 m/s within 25 s and within 1.3 × ``speed_change_time_s`` (the physical bound).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

from rlpilot.evaluate.long_metrics import within
from rlpilot.evaluate.long_runner import LongResult, segments_of, summarise_long
from rlpilot.evaluate.long_scenarios import ACCEPTANCE_SEQUENCE, V_PITCH_M_S
from rlpilot.evaluate.metrics import DEG
from rlpilot.tables import render

PITCH_BAR = {"theta_settle_s": 1.5, "theta_overshoot_pct": 5.0, "theta_sse_deg": 0.05, "v_dev_max_m_s": 1.0}
SPEED_BAR = {"theta_dev_max_deg": 0.5, "v_settle_s": 25.0}
BOUND_FACTOR = 1.3


def holdable_deg(cfg=None) -> tuple[float, float]:
    from rlpilot.sim.longitudinal import holdable_pitch_range

    lo, hi = holdable_pitch_range(cfg, V_PITCH_M_S)
    return lo * DEG, hi * DEG


def acceptance(results: Sequence[LongResult], cfg=None) -> dict[str, Any]:
    """The bar over the nominal results: per-segment pass/fail, counts and one line."""
    lo, hi = holdable_deg(cfg)
    pitch, beyond, speed = [], [], []
    for r, i, s in segments_of(results, "pitch"):
        goal = r.case.segments[i][0]
        inside = goal is not None and lo <= goal <= hi
        vals = {k: getattr(s, k) for k in PITCH_BAR}
        if vals["theta_overshoot_pct"] is None:
            vals["theta_overshoot_pct"] = 0.0
        ok = all(within(vals[k], v) for k, v in PITCH_BAR.items())
        (pitch if inside else beyond).append({"case": r.case.label, "ok": ok, "v_dev_max_m_s": s.v_dev_max_m_s})
    for r, i, s in segments_of(results, "airspeed"):
        if r.case.label != ACCEPTANCE_SEQUENCE:
            continue
        limit = min(SPEED_BAR["v_settle_s"], BOUND_FACTOR * (s.speed_bound_s or math.inf))
        ok = within(s.theta_dev_max_deg, SPEED_BAR["theta_dev_max_deg"]) and within(s.v_settle_s, limit)
        speed.append({"case": f"{r.case.label} #{i + 1}", "ok": ok, "settle_s": s.v_settle_s,
                      "limit_s": limit, "bound_s": s.speed_bound_s})
    ok = bool(pitch) and bool(speed) and all(x["ok"] for x in pitch + speed)
    drift = max((x["v_dev_max_m_s"] for x in beyond), default=None)
    text = (f"longitudinal acceptance bar (nominal): {'met' if ok else 'not met'}: pitch steps inside the holdable "
            f"range [{lo:.2f}, {hi:.2f}] deg: {sum(x['ok'] for x in pitch)} of {len(pitch)} within "
            f"(settle <= 1.5 s, OS <= 5 %, SSE <= 0.05 deg, |dV| <= 1 m/s); airspeed steps "
            f"{ACCEPTANCE_SEQUENCE}: {sum(x['ok'] for x in speed)} of {len(speed)} within (|dtheta| <= "
            f"0.5 deg, settle <= min(25 s, 1.3 x bound))"
            + (f"; beyond the range (no bar): airspeed drift up to {drift:.2f} m/s" if drift is not None else ""))
    return {"ok": ok, "holdable_deg": [lo, hi], "pitch": pitch, "beyond": beyond, "airspeed": speed,
            "text": text}


def _f(v: Any, spec: str) -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "never"
    return spec.format(v)


def format_long(results: Sequence[LongResult]) -> str:
    """One table of pitch-step segments and one of airspeed-step segments (others: combined)."""
    out = []
    s0 = results[0]
    out.append(f"{s0.controller} - {s0.scenario} ({len(results)} cases)")
    rows = [[r.case.label, _f(s.theta_step_deg, "{:+.2f}"), _f(s.theta_rise_s, "{:.3f}"), _f(s.theta_settle_s, "{:.3f}"),
             _f(s.theta_overshoot_pct, "{:.2f}"), _f(s.theta_sse_deg, "{:.4f}"), _f(s.v_dev_max_m_s, "{:.3f}"),
             _f(s.elevator_tv_deg_s, "{:.2f}"), _f(s.throttle_tv_per_s, "{:.3f}"), _f(s.altitude_change_m, "{:+.1f}")]
            for r, _, s in segments_of(results, "pitch")]
    if rows:
        out.append(render(["pitch step", "step deg", "rise s", "settle s", "OS %", "SSE deg", "|dV|max m/s",
                           "TV deg/s", "thr TV 1/s", "dh m"], rows))
    rows = []
    for kind in ("airspeed", "both"):
        for r, i, s in segments_of(results, kind):
            bound = s.speed_bound_s
            rows.append([f"{r.case.label} #{i + 1}", _f(s.v_step_m_s, "{:+.1f}"), _f(s.theta_step_deg, "{:+.2f}"),
                         _f(s.v_rise_s, "{:.2f}"), _f(s.v_settle_s, "{:.2f}"), _f(bound, "{:.2f}"),
                         _f(s.v_settle_s / bound if bound and s.v_settle_s is not None else None, "{:.3f}"),
                         _f(s.v_overshoot_pct, "{:.2f}"), _f(s.v_sse_m_s, "{:.3f}"),
                         _f(s.theta_dev_max_deg, "{:.3f}"), _f(s.theta_settle_s if kind == "both" else None, "{:.3f}"),
                         _f(s.elevator_tv_deg_s, "{:.2f}"), _f(s.throttle_tv_per_s, "{:.3f}"),
                         _f(s.altitude_change_m, "{:+.1f}")])
    if rows:
        out.append(render(["airspeed step", "dV m/s", "dtheta deg", "rise s", "settle s", "bound s", "settle/bound",
                           "OS %", "SSE m/s", "|dtheta|max deg", "theta settle s", "TV deg/s", "thr TV 1/s", "dh m"],
                          rows))
    return "\n".join(out)


def format_long_compare(summaries: Sequence[dict[str, Any]]) -> str:
    names = [s["controller"] for s in summaries]
    rows = []
    for kind, label in (("pitch", "pitch steps"), ("airspeed", "airspeed steps"), ("both", "both at once")):
        figs = next((s[kind]["worst"] for s in summaries if kind in s), None)
        if figs is None:
            continue
        for f in figs:
            rows.append([f"{label}: {f}"] + [_f(s.get(kind, {}).get("worst", {}).get(f), "{:.4g}") for s in summaries])
    return f"comparison - {summaries[0]['scenario']} (worst case)\n" + render(["figure"] + names, rows, align="left")


def long_json(results: Sequence[LongResult]) -> dict[str, Any]:
    from rlpilot.evaluate.runner import jsonable

    s = summarise_long(results)
    s["cases_detail"] = [r.to_dict() for r in results]
    return jsonable(s)


def plot_long(results: Sequence[LongResult], path: str | Path) -> Path:
    """θ, V, h, the elevator and the throttle against time, one line per case."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    rs = [r for r in results if r.trace is not None]
    if not rs:
        raise ValueError("expected results with traces to plot (keep_traces=True), got none")
    fig, axes = plt.subplots(5, 1, figsize=(10, 12), sharex=True)
    for r in rs:
        tr = r.trace
        line = axes[0].plot(tr.t_s, tr.theta_rad * DEG, lw=1.0)[0]
        axes[0].plot(tr.t_s[:-1], tr.theta_goal_rad * DEG, ls="--", lw=0.7, color=line.get_color())
        axes[1].plot(tr.t_s, tr.airspeed_m_s, lw=1.0, color=line.get_color())
        axes[1].plot(tr.t_s[:-1], tr.v_goal_m_s, ls="--", lw=0.7, color=line.get_color())
        axes[2].plot(tr.t_s, tr.h_m, lw=1.0, color=line.get_color())
        axes[3].plot(tr.t_s, tr.elevator_rad * DEG, lw=1.0, color=line.get_color())
        axes[4].plot(tr.t_s, tr.throttle, lw=1.0, color=line.get_color())
    for ax, lab in zip(axes, ("θ, θ_goal [deg]", "V, V_goal [m/s]", "h [m]", "δe [deg]", "throttle")):
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{rs[0].controller} - longitudinal {rs[0].scenario}")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out
