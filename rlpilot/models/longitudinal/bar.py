"""The longitudinal model's bars, as code: the LQR acceptance (issue 11) and the bar a
*policy* is held to (issue 12). ``rlpilot eval --model longitudinal`` reports both; training
ranks its checkpoints by the policy bar (:mod:`rlpilot.rl.evaluation`).

The LQR acceptance (:func:`acceptance`; docs/evaluation.md, "Longitudinal"), on the nominal
plant: pitch steps to every goal inside ``holdable_pitch_range`` at 50 m/s: settling ≤ 1.5 s,
overshoot ≤ 5 %, SSE ≤ 0.05°, airspeed within ±1 m/s of its goal all the time (goals beyond
the range are reported, not held to the bar); the 50 → 55 → 45 → 50 m/s airspeed steps:
pitch within ±0.5° of its goal, settling into ±0.5 m/s within 25 s and within 1.3 ×
``speed_change_time_s`` (the physical bound).

The policy bar, nominal (:func:`check`, on the ``nominal`` scenario's results):

- every pitch step across the envelope (−8 … 8° at 50 m/s): settling ≤ 1.5 s, overshoot
  ≤ 5 %, SSE ≤ 0.05° (the pitch task's bar); inside ``holdable_pitch_range`` the airspeed
  also stays within ±1 m/s of its goal (beyond it the drift is reported, not barred);
- the acceptance's airspeed steps (50 → 55 → 45 → 50 m/s): pitch within ±0.5°, settling
  into ±0.5 m/s within min(25 s, 1.3 × the saturated-throttle bound), SSE ≤ 0.2 m/s;
- travel: the worst elevator total variation [deg/s] and the worst throttle total
  variation [1/s] over all segments no more than 1.5 × the LQR's on the same scenario.

Off-nominal (``perturbed``, ``gusty``; :func:`off_nominal_failures`): every case inside the
pitch envelope (±10°), pitch settling ≤ 1.5 s on the pitch steps, pitch SSE ≤ 0.15° and
airspeed SSE ≤ 0.5 m/s on every segment, but for the airspeed SSE of a pitch step beyond
what *that* plant's engine can hold at constant airspeed (its ``holdable_pitch_range``, as
the nominal bar's): there no throttle holds the airspeed (the LQR's is at full throttle
too), so its airspeed SSE is reported (:func:`beyond_holdable`), not barred. That is
rlpilot's reading of issue 12, whose nominal bar makes the same exception
(docs/training.md, "The off-nominal bar").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Sequence

from rlpilot.evaluate import quality
from rlpilot.evaluate.metrics import DEG, within
from rlpilot.evaluate.quality import envelope_exits
from rlpilot.evaluate.runner import run_scenario
from rlpilot.models.longitudinal.scenarios import ACCEPTANCE_SEQUENCE, V_PITCH_M_S
from rlpilot.models.longitudinal.segments import Result, segments_of

MODEL = "longitudinal"
PITCH_BAR = {"theta_settle_s": 1.5, "theta_overshoot_pct": 5.0, "theta_sse_deg": 0.05, "v_dev_max_m_s": 1.0}
SPEED_BAR = {"theta_dev_max_deg": 0.5, "v_settle_s": 25.0}
BOUND_FACTOR = 1.3


def holdable_deg(cfg=None) -> tuple[float, float]:
    from rlpilot.sim.longitudinal import holdable_pitch_range

    lo, hi = holdable_pitch_range(cfg, V_PITCH_M_S)
    return lo * DEG, hi * DEG


def acceptance(results: Sequence[Result], cfg=None) -> dict[str, Any]:
    """The LQR acceptance over the nominal results: per-segment pass/fail, counts and one line."""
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


@dataclass(frozen=True)
class Bar:
    settle_s: float = 1.5
    overshoot_pct: float = 5.0
    sse_deg: float = 0.05
    v_dev_m_s: float = 1.0
    """airspeed hold during pitch steps inside the holdable range"""
    speed_theta_dev_deg: float = 0.5
    speed_settle_cap_s: float = 25.0
    speed_bound_factor: float = 1.3
    v_sse_m_s: float = 0.2
    travel_factor_vs_lqr: float = 1.5
    off_settle_s: float = 1.5
    off_sse_deg: float = 0.15
    off_v_sse_m_s: float = 0.5
    envelope_deg: float = 10.0


def _worst(vals: Sequence[float | None], none_is: float) -> float:
    out = [none_is if v is None else v for v in vals]
    return max(out) if out else math.inf


def travel(results: Sequence[Result]) -> tuple[float, float]:
    """(worst elevator TV [deg/s], worst throttle TV [1/s]) over every segment."""
    segs = [s for r in results for s in r.segments]
    return (max(s.elevator_tv_deg_s for s in segs), max(s.throttle_tv_per_s for s in segs))


def lqr_travel(scenario: str = "nominal") -> tuple[float, float]:
    """:func:`travel` of the longitudinal LQR on ``scenario`` (the default aircraft)."""
    return travel(quality.baseline(MODEL, scenario))


def check(results: Sequence[Result], bar: Bar = Bar(), cfg=None) -> dict[str, Any]:
    """Per-figure pass/fail of the nominal scenario's results against the policy bar:
    ``{figure: {"value", "limit", "ok"}, ..., "ok": bool, "text": one line}``."""
    lo, hi = holdable_deg(cfg)
    # by case, not by segment kind: a bad flight must not drop a segment out of the bar
    pitch = [(r, i, s) for r in results if r.case.kind == "pitch" for i, s in enumerate(r.segments)]
    inside = [s for r, i, s in pitch if r.case.segments[i][0] is not None and lo <= r.case.segments[i][0] <= hi]
    speed = [s for r in results if r.case.label == ACCEPTANCE_SEQUENCE for s in r.segments]
    ratios = []
    for s in speed:
        limit = min(bar.speed_settle_cap_s, bar.speed_bound_factor * (s.speed_bound_s or math.inf))
        ratios.append(None if s.v_settle_s is None or s.speed_bound_s is None else s.v_settle_s / limit)
    e_tv, t_tv = travel(results)
    l_e, l_t = lqr_travel("nominal") if cfg is None else travel(run_scenario("lqr", "nominal", cfg, False, MODEL))
    out: dict[str, Any] = quality.items({
        "theta_settle_s": (_worst([s.theta_settle_s for _, _, s in pitch], math.inf), bar.settle_s),
        "theta_overshoot_pct": (_worst([s.theta_overshoot_pct for _, _, s in pitch], 0.0), bar.overshoot_pct),
        "theta_sse_deg": (_worst([s.theta_sse_deg for _, _, s in pitch], math.inf), bar.sse_deg),
        "v_dev_max_m_s": (_worst([s.v_dev_max_m_s for s in inside], math.inf), bar.v_dev_m_s),
        "speed_theta_dev_deg": (_worst([s.theta_dev_max_deg for s in speed], math.inf), bar.speed_theta_dev_deg),
        "speed_settle_vs_limit": (_worst(ratios, math.inf), 1.0),
        "v_sse_m_s": (_worst([s.v_sse_m_s for s in speed], math.inf), bar.v_sse_m_s),
        "elevator_tv_deg_s": (e_tv, bar.travel_factor_vs_lqr * l_e),
        "throttle_tv_per_s": (t_tv, bar.travel_factor_vs_lqr * l_t),
    })
    ok = bool(pitch) and bool(speed) and all(x["ok"] for x in out.values())
    out["ok"] = ok
    out["text"] = quality.verdict("longitudinal policy bar (nominal, issue 12)", ok, out)
    return out


def score(c: dict[str, Any]) -> float:
    """Sum over the figures of log(1 + relative excess over the bar) (0 when met; a figure
    that never settles counts as 1000 × its limit), so that a far-off checkpoint still
    ranks by how far off it is, plus a small tie-breaker preferring less pitch error and
    faster settling."""
    total = sum(math.log1p(max(0.0, quality.capped_excess(v["value"], v["limit"]) - 1.0))
                for v in c.values() if isinstance(v, dict))
    tie = 0.01 * sum(min(1.0, c[k]["value"] / c[k]["limit"]) if math.isfinite(c[k]["value"]) else 1.0
                     for k in ("theta_settle_s", "theta_sse_deg", "speed_settle_vs_limit"))
    return total + tie


@lru_cache(maxsize=64)
def _holdable(cfg, aero: tuple[float, ...], mass: float, thrust: float, v: float) -> tuple[float, float]:
    from rlpilot.sim.longitudinal.trim import holdable_pitch_range

    lo, hi = holdable_pitch_range(cfg, v, aero, mass, thrust)
    return math.degrees(lo), math.degrees(hi)


def beyond_segment(r: Result, i: int, cfg=None) -> bool:
    """Is segment ``i`` of ``r`` a pitch step to a pitch its plant (``cfg``'s aircraft with
    the case's scales) cannot hold at its airspeed?"""
    c = r.case
    goal, v = c.segments[i]
    if r.segments[i].kind != "pitch" or goal is None:
        return False
    lo, hi = _holdable(cfg, tuple(c.aero_scale), float(c.mass_scale), float(c.thrust_scale), float(v))
    return not lo <= goal <= hi


def beyond_holdable(results: Sequence[Result], cfg=None) -> list[tuple[str, float]]:
    """(case, airspeed SSE [m/s]) of the pitch steps beyond their plant's holdable range."""
    return [(r.case.label, r.segments[i].v_sse_m_s) for r in results for i in range(len(r.segments))
            if beyond_segment(r, i, cfg)]


def off_nominal_failures(results: Sequence[Result], bar: Bar = Bar(), cfg=None) -> int:
    """How many off-nominal cases miss the off-nominal bar on any of their segments (the
    airspeed SSE not counted beyond the plant's holdable range: module docstring; ``cfg``
    the aircraft flown, default the shipped one)."""
    n = 0
    for r in results:
        ok = True
        for i, s in enumerate(r.segments):
            if s.kind in ("pitch", "both") and not (s.theta_settle_s is not None and s.theta_settle_s <= bar.off_settle_s):
                ok = False
            if not (s.theta_sse_deg <= bar.off_sse_deg and (s.v_sse_m_s <= bar.off_v_sse_m_s or beyond_segment(r, i, cfg))):
                ok = False
        n += not ok
    return n


def off_nominal_penalty(results: Sequence[Result], bar: Bar = Bar()) -> float:
    """Checkpoint-ranking penalty (as the pitch one): 1 per envelope exit plus 2 × the
    fraction of cases outside the off-nominal bar."""
    return envelope_exits(results, bar.envelope_deg) + 2.0 * off_nominal_failures(results, bar) / max(len(results), 1)


def describe(results: Sequence[Result], scenario: str, bar: Bar = Bar(), cfg=None) -> dict[str, Any]:
    """The policy bar that applies to ``scenario`` as ``{"ok", "text", ...}``: the nominal
    bar on ``nominal``, the off-nominal bar on ``perturbed`` and ``gusty``; None elsewhere."""
    if scenario == "nominal":
        c = check(results, bar, cfg)
        return {"ok": c["ok"], "text": c["text"], "items": {k: v for k, v in c.items() if isinstance(v, dict)}}
    if scenario not in ("perturbed", "gusty"):
        return {"ok": None, "text": f"no policy bar applies to {scenario}"}
    title = (f"longitudinal off-nominal bar (inside ±{bar.envelope_deg:g}°, pitch settling <= "
             f"{bar.off_settle_s:g} s, SSE <= {bar.off_sse_deg:g} deg, airspeed SSE <= "
             f"{bar.off_v_sse_m_s:g} m/s)")
    ok, n, fails, exits, text = quality.off_nominal(results, lambda rs: off_nominal_failures(rs, bar, cfg),
                                                    title, bar.envelope_deg)
    beyond = beyond_holdable(results, cfg)
    note = ("; beyond the plant's holdable pitch (airspeed SSE reported, not barred): "
            + ", ".join(f"{c} {v:.2f} m/s" for c, v in beyond)) if beyond else ""
    return {"ok": ok, "cases": n, "failing": fails, "envelope_exits": exits,
            "beyond_holdable": [{"case": c, "v_sse_m_s": v} for c, v in beyond], "text": text + note}
