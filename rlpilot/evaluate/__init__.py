"""Evaluation: one rollout for every model, its figures, reports, the bar and ``rlpilot eval``.

The model supplies its scenarios, figures, tables and bar (``model.evaluation``,
rlpilot/models/<name>/evaluation.py); the engine here flies them (:mod:`.runner`). Python
API (importable without matplotlib; plotting imports it lazily)::

    from rlpilot import evaluate
    results = evaluate.run_scenario("lqr", "nominal")      # or any Controller object
    summary = evaluate.summarise(results)                   # worst case + per goal
    summary["worst"]["settling_time_s"], summary["worst"]["sse_deg"]
    evaluate.run_scenario("lqr", "airspeed", model="longitudinal")   # another model's
"""

from rlpilot.evaluate.metrics import StepMetrics, step_metrics
from rlpilot.evaluate.runner import (Flight, get_scenario, jsonable, resolve_controller, run_scenario,
                                     simulate)
from rlpilot.evaluate.steps import FIGURES, StepResult, Trace, per_goal, summarise

__all__ = [
    "FIGURES", "Flight", "StepMetrics", "StepResult", "Trace", "get_scenario", "jsonable", "per_goal",
    "resolve_controller", "run_scenario", "simulate", "step_metrics", "summarise",
]
