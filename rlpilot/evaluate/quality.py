"""The quality bar a shipped pitch policy is held to, as code (owned by evaluation: ``rlpilot
eval`` reports it, training ranks its checkpoints by it through :mod:`rlpilot.rl.quality`).

- nominal scenario: every figure of :class:`Bar` (:func:`check`);
- off-nominal scenarios (``perturbed``, ``gusty``): inside ±10°, settling and SSE per case
  (:func:`off_nominal_failures`, :func:`envelope_exits`);
- :func:`describe`: the bar that applies to a scenario, as one line and a JSON-able dict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from rlpilot.evaluate.runner import run_scenario, summarise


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
    return float(summarise(run_scenario("lqr", scenario, keep_traces=False))["worst"]["elevator_tv_deg_s"])


def check(summary: dict[str, Any], bar: Bar = Bar(), scenario: str = "nominal") -> dict[str, Any]:
    """Per-figure pass/fail of a nominal-scenario summary against the bar."""
    w = summary["worst"]
    rows = {r["goal_deg"]: r for r in summary["per_goal"] if r.get("from_deg", 0.0) == 0.0}
    s5 = rows.get(5.0, {}).get("settling_time_s")
    tv_limit = bar.tv_factor_vs_lqr * lqr_tv(scenario)
    items = {
        "settling_time_s": (w["settling_time_s"], bar.settle_s),
        "settling_5deg_s": (math.inf if s5 is None else s5, bar.settle_5deg_s),
        "overshoot_pct": (w["overshoot_pct"] or 0.0, bar.overshoot_pct),
        "sse_deg": (w["sse_deg"], bar.sse_deg),
        "elevator_tv_deg_s": (w["elevator_tv_deg_s"], tv_limit),
    }
    out = {k: {"value": v, "limit": lim, "ok": v is not None and v <= lim} for k, (v, lim) in items.items()}
    out["ok"] = all(x["ok"] for x in out.values() if isinstance(x, dict))
    return out


def envelope_exits(results, envelope_deg: float = 10.0) -> int:
    """How many flown cases (with traces) left the ±envelope at any frame."""
    lim = math.radians(envelope_deg)
    return sum(1 for r in results if r.trace is not None and float(abs(r.trace.theta_rad).max()) >= lim)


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


def describe(summary: dict[str, Any], results, scenario: str, bar: Bar = Bar()) -> dict[str, Any]:
    """The bar that applies to ``scenario``, as a JSON-able dict with a one-line ``text``:
    the nominal bar (every figure) on ``nominal``, the off-nominal bar (inside ±10°,
    settling and SSE per case) on ``gusty`` and ``perturbed``; on ``turbulent`` the same
    counts with ``ok`` None (no bar applies)."""
    if scenario == "nominal":
        c = check(summary, bar)
        missed = [f"{k} {v['value']:.3g} > {v['limit']:.3g}" for k, v in c.items()
                  if isinstance(v, dict) and not v["ok"]]
        text = "quality bar (nominal): " + ("met" if c["ok"] else "not met: " + ", ".join(missed))
        return {"ok": c["ok"], "text": text, "items": c}
    exits, fails, n = envelope_exits(results), off_nominal_failures(results, bar), len(results)
    if scenario == "turbulent":  # measured, not barred (docs/evaluation.md)
        text = (f"off-nominal bar: not applied to moderate turbulence ({n - fails} of {n} cases "
                f"would be within, {exits} left the envelope)")
        return {"ok": None, "text": text, "cases": n, "failing": fails, "envelope_exits": exits}
    ok = exits == 0 and fails == 0
    text = (f"off-nominal bar (inside ±10°, settling <= {bar.off_settle_s:g} s, SSE <= "
            f"{bar.off_sse_deg:g} deg): {'met' if ok else 'not met'}: {n - fails} of {n} cases "
            f"within, {exits} left the envelope")
    return {"ok": ok, "text": text, "cases": n, "failing": fails, "envelope_exits": exits}
