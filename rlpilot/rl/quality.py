"""Checkpoint ranking for training: a score against the quality bar (0 = meets it; lower is
better) and an off-nominal penalty. The bar itself is evaluation's
(:mod:`rlpilot.evaluate.quality`); its names are re-exported here for the callers that
rank checkpoints with them."""

from __future__ import annotations

import math
from typing import Any

from rlpilot.evaluate.quality import (Bar, check, describe, envelope_exits, lqr_tv,
                                      off_nominal_failures)
from rlpilot.evaluate.runner import summarise

__all__ = ["Bar", "check", "describe", "envelope_exits", "lqr_tv", "off_nominal_failures",
           "off_nominal_penalty", "score"]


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
    s = summarise(results)
    w = s["worst"]
    settle = w["settling_time_s"]
    settle = 1e3 if settle is None or not math.isfinite(settle) else settle
    sse = w["sse_deg"] if w["sse_deg"] is not None else 1e3
    frac = off_nominal_failures(results, bar) / max(len(results), 1)
    return (envelope_exits(results) + 2.0 * frac
            + min(1.0, max(0.0, settle / bar.off_settle_s - 1.0))
            + min(1.0, max(0.0, sse / bar.off_sse_deg - 1.0)))
