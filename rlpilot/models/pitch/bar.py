"""The quality bar a pure-pitch policy is held to, as code: ``rlpilot eval`` reports it,
training ranks its checkpoints by it (:mod:`rlpilot.rl.evaluation`).

- nominal scenario: every figure of :class:`Bar` (:func:`check`);
- off-nominal scenarios (``perturbed``, ``gusty``): inside ±10°, settling and SSE per case
  (:func:`off_nominal_failures`, :func:`~rlpilot.evaluate.quality.envelope_exits`);
- :func:`describe`: the bar that applies to a scenario, as one line and a JSON-able dict;
- :func:`score` and :func:`off_nominal_penalty`: the checkpoint ranking (0 = meets the bar;
  lower is better).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from rlpilot.evaluate import quality
from rlpilot.evaluate.quality import envelope_exits
from rlpilot.evaluate.steps import summarise

MODEL = "pitch"


@dataclass(frozen=True)
class Bar:
    settle_s: float = 1.5
    settle_5deg_s: float = 1.0
    overshoot_pct: float = 5.0
    sse_deg: float = 0.05
    tv_factor_vs_lqr: float = 1.5
    off_settle_s: float = 1.5
    """off-nominal (perturbed, gusty) settling bar"""
    off_sse_deg: float = 0.15
    """off-nominal steady-state error bar"""


@lru_cache(maxsize=4)
def lqr_tv(scenario: str = "nominal") -> float:
    """Worst elevator total variation [deg/s] of the LQR baseline on ``scenario``."""
    return float(summarise(quality.baseline(MODEL, scenario))["worst"]["elevator_tv_deg_s"])


def check(summary: dict[str, Any], bar: Bar = Bar(), scenario: str = "nominal") -> dict[str, Any]:
    """Per-figure pass/fail of a nominal-scenario summary against the bar."""
    w = summary["worst"]
    rows = {r["goal_deg"]: r for r in summary["per_goal"] if r.get("from_deg", 0.0) == 0.0}
    s5 = rows.get(5.0, {}).get("settling_time_s")
    out = quality.items({
        "settling_time_s": (w["settling_time_s"], bar.settle_s),
        "settling_5deg_s": (math.inf if s5 is None else s5, bar.settle_5deg_s),
        "overshoot_pct": (w["overshoot_pct"] or 0.0, bar.overshoot_pct),
        "sse_deg": (w["sse_deg"], bar.sse_deg),
        "elevator_tv_deg_s": (w["elevator_tv_deg_s"], bar.tv_factor_vs_lqr * lqr_tv(scenario)),
    })
    out["ok"] = all(x["ok"] for x in out.values() if isinstance(x, dict))
    return out


def off_nominal_failures(results, bar: Bar = Bar()) -> int:
    """How many off-nominal cases miss the off-nominal bar: settling within
    ``bar.off_settle_s`` and SSE within ``bar.off_sse_deg`` (a case that never settles
    misses it)."""
    n = 0
    for r in results:
        st, sse = r.metrics.settling_time_s, r.metrics.sse_deg
        ok = st is not None and math.isfinite(st) and st <= bar.off_settle_s and sse <= bar.off_sse_deg
        n += not ok
    return n


def describe(results, scenario: str, bar: Bar = Bar(), cfg=None,
             summary: dict[str, Any] | None = None) -> dict[str, Any]:
    """The bar that applies to ``scenario``, as a JSON-able dict with a one-line ``text``:
    the nominal bar (every figure) on ``nominal``, the off-nominal bar (inside ±10°,
    settling and SSE per case) on ``gusty`` and ``perturbed``; on ``turbulent`` the same
    counts with ``ok`` None (no bar applies)."""
    if scenario == "nominal":
        c = check(summary or summarise(results), bar)
        return {"ok": c["ok"], "text": quality.verdict("quality bar (nominal)", c["ok"], c), "items": c}
    title = (f"off-nominal bar (inside ±10°, settling <= {bar.off_settle_s:g} s, SSE <= "
             f"{bar.off_sse_deg:g} deg)")
    ok, n, fails, exits, text = quality.off_nominal(results, lambda rs: off_nominal_failures(rs, bar), title)
    if scenario == "turbulent":  # measured, not barred (docs/evaluation.md)
        ok = None
        text = (f"off-nominal bar: not applied to moderate turbulence ({n - fails} of {n} cases "
                f"would be within, {exits} left the envelope)")
    return {"ok": ok, "text": text, "cases": n, "failing": fails, "envelope_exits": exits}


def score(summary: dict[str, Any], bar: Bar = Bar()) -> float:
    """Sum of relative excesses over the bar (0 when met) plus a small tie-breaker that
    prefers faster settling and smaller error."""
    c = check(summary, bar)
    total = 0.0
    for k, v in c.items():
        if not isinstance(v, dict):
            continue
        val = v["value"]
        val = 1e3 if val is None or not math.isfinite(val) else val
        total += max(0.0, val / v["limit"] - 1.0)
    m = summary["mean"]
    tie = 0.01 * ((m.get("settling_time_s") or 3.0) / bar.settle_s + (m.get("sse_deg") or 1.0) / bar.sse_deg)
    return total + tie + 0.1 * summary.get("unsettled", 0)


def off_nominal_penalty(results, bar: Bar = Bar()) -> float:
    """Checkpoint-ranking penalty on an off-nominal scenario (perturbed): 1 per case that
    leaves the envelope, 2 × the fraction of cases that miss the off-nominal bar, plus the
    relative excess of the worst settling time and SSE over it, each capped at 1. The
    fraction keeps the ranking graded when the worst case alone would be saturated."""
    w = summarise(results)["worst"]
    settle = w["settling_time_s"]
    settle = 1e3 if settle is None or not math.isfinite(settle) else settle
    sse = w["sse_deg"] if w["sse_deg"] is not None else 1e3
    frac = off_nominal_failures(results, bar) / max(len(results), 1)
    return (envelope_exits(results) + 2.0 * frac
            + min(1.0, max(0.0, settle / bar.off_settle_s - 1.0))
            + min(1.0, max(0.0, sse / bar.off_sse_deg - 1.0)))
