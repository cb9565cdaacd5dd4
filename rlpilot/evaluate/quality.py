"""The quality bar, as code: what every model's bar is made of.

A model's bar is its evaluation layer's (``model.evaluation``: ``describe`` for the bar that
applies to a scenario, ``check`` for the nominal one, ``score`` and ``off_nominal_penalty``
for training's checkpoint ranking, :mod:`rlpilot.rl.evaluation`). They are built here from:

- :func:`baseline`: a reference controller's results on a scenario (the LQR's travel is
  the bar's limit on a policy's), flown once per process;
- :func:`items` and :func:`verdict`: per-figure pass/fail against limits, and one line;
- :func:`envelope_exits` and :func:`off_nominal`: the off-nominal bar's counts and line;
- :func:`capped_excess`: a figure's excess over its limit for a ranking score.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, Callable, Sequence

from rlpilot.evaluate.metrics import within
from rlpilot.evaluate.runner import run_scenario


@lru_cache(maxsize=8)
def baseline(model: str, scenario: str = "nominal", controller: str = "lqr") -> tuple:
    """``controller``'s results (no traces) on ``model``'s ``scenario``, the default aircraft."""
    return tuple(run_scenario(controller, scenario, keep_traces=False, model=model))


def items(pairs: dict[str, tuple[float | None, float]]) -> dict[str, Any]:
    """``{figure: {"value", "limit", "ok"}}`` of ``{figure: (value, limit)}`` (a None or
    non-finite value misses)."""
    return {k: {"value": v, "limit": lim, "ok": within(v, lim)} for k, (v, lim) in pairs.items()}


def verdict(title: str, ok: bool, figures: dict[str, Any]) -> str:
    """``title: met``, or ``title: not met: figure value > limit, ...``."""
    missed = [f"{k} {v['value']:.3g} > {v['limit']:.3g}" for k, v in figures.items()
              if isinstance(v, dict) and not v["ok"]]
    return f"{title}: " + ("met" if ok else "not met: " + ", ".join(missed))


def envelope_exits(results: Sequence, envelope_deg: float = 10.0) -> int:
    """How many flown cases (with traces) left the ±envelope of pitch at any frame."""
    lim = math.radians(envelope_deg)
    return sum(1 for r in results if r.trace is not None and float(abs(r.trace.theta_rad).max()) >= lim)


def off_nominal(results: Sequence, failures: Callable[[Sequence], int], title: str,
                envelope_deg: float = 10.0) -> tuple[bool, int, int, int, str]:
    """(ok, cases, failing, envelope exits, one line) of the off-nominal bar: every case
    inside the envelope and none of them ``failures`` counts."""
    exits, fails, n = envelope_exits(results, envelope_deg), failures(results), len(results)
    ok = exits == 0 and fails == 0
    text = (f"{title}: {'met' if ok else 'not met'}: {n - fails} of {n} cases within, "
            f"{exits} left the envelope")
    return ok, n, fails, exits, text


def capped_excess(value: float | None, limit: float) -> float:
    """``value / limit`` with a None or non-finite value (never settled) as 1000, capped there."""
    return 1e3 if value is None or not math.isfinite(value) else min(value / limit, 1e3)
