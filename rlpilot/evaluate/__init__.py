"""Step-response evaluation: metrics, scenarios, the runner, reports and ``rlpilot eval``.

Python API (importable without matplotlib; plotting imports it lazily)::

    from rlpilot import evaluate
    results = evaluate.run_scenario("lqr", "nominal")      # or any Controller object
    summary = evaluate.summarise(results)                   # worst case + per goal
    summary["worst"]["settling_time_s"], summary["worst"]["sse_deg"]
"""

from rlpilot.evaluate.metrics import StepMetrics, step_metrics
from rlpilot.evaluate.runner import (FIGURES, StepResult, Trace, jsonable, per_goal,
                                     resolve_controller, run_scenario, simulate, summarise)
from rlpilot.evaluate.scenarios import SCENARIOS, Case, Scenario, get_scenario

__all__ = [
    "FIGURES", "SCENARIOS", "Case", "Scenario", "StepMetrics", "StepResult", "Trace",
    "get_scenario", "jsonable", "per_goal", "resolve_controller", "run_scenario", "simulate",
    "step_metrics", "summarise",
]
