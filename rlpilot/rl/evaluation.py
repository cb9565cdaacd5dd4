"""Training's periodic evaluation of candidate weights: flown in the training loop, or in a
second process beside the learner (``TrainConfig.eval_workers``).

:func:`evaluate_policies` is the evaluation itself, on in-memory policy files (numpy, no
torch): each weight set (actor, target actor, moving average) through the nominal scenario,
its bar check and score (rl/quality.py), off-nominal flights for a candidate that meets
the bar. :func:`rlpilot.rl.train.evaluate_model` snapshots a model's weights and calls it.

Why a second process: on a 2-core machine a one-thread learner leaves a core idle, and an
evaluation every 500 steps (0.1 s of flying and writing) cost a fast preset up to a sixth of
its wall time (docs/training.md, "Batch 256, decaying noise, evaluations every 500 steps and
beside the learner"). :class:`AsyncEvaluator` sends each
snapshot to a worker process and hands the results back in order; the learner goes on in
the meantime. The evaluation draws no random numbers, so the training run is the same either
way; what changes is when a result is known (a few hundred steps later), so a run that stops
at the bar stops a little later, with the policy of the step that met it.
"""

from __future__ import annotations

import multiprocessing
from collections import deque
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

__all__ = ["AsyncEvaluator", "better_candidate", "evaluate_policies"]


def better_candidate(best: dict[str, Any] | None, res: dict[str, Any]) -> dict[str, Any]:
    """The lower-scored of two evaluated candidates, carrying ``met``: every candidate
    flown so far that met the bar, by weights (``{which: {"summary", "bar"}}``)."""
    met = dict(best["met"]) if best else {}
    if res["bar"]["ok"]:
        met[res["weights"]] = {"summary": res["summary"], "bar": res["bar"]}
    out = res if best is None or res["score"] < best["score"] else best
    return dict(out, met=met)


def evaluate_policies(pols: dict[str, Any], meta: dict[str, Any], scenario: str = "nominal",
                      off_nominal: tuple[str, ...] | None = ("perturbed", "gusty")) -> dict[str, Any]:
    """Fly each of ``pols`` (weights name -> :class:`~rlpilot.autopilot.policy_file.Policy`,
    one actor's weights) through ``scenario``; the best candidate (see
    :func:`rlpilot.rl.train.evaluate_model` for the score and the flights)."""
    from rlpilot.autopilot.policy_file import PolicyController
    from rlpilot.evaluate.batch import batchable, run_scenario_batch_many
    from rlpilot.evaluate.runner import jsonable, run_scenario, summarise
    from rlpilot.evaluate.scenarios import get_scenario
    from rlpilot.rl import quality
    from rlpilot.sim.actuator import with_servo
    from rlpilot.sim.aircraft import default_config

    cfg = with_servo(default_config(), meta.get("task", {}).get("servo", "real"))  # the task's servo
    sc = get_scenario(scenario)
    names = list(pols)
    # every case of every weight at once (evaluate/batch.py) for a rate-action policy; the runner
    # where the bar is met (it decides), and for a deflection action, which chatters bang-bang
    # and grows a float32 rounding into another flight
    fast = all(batchable(c) for c in sc.cases) and pols[names[0]].action_spec.mode == "rate"
    flown = dict(zip(names, run_scenario_batch_many([pols[w] for w in names], sc, cfg))) if fast else {}
    best = None
    for which in names:
        pol = pols[which]
        s = summarise(flown[which] if fast else run_scenario(PolicyController(pol), sc, cfg, keep_traces=False))
        bar = quality.check(s)
        if fast and bar["ok"]:
            s = summarise(run_scenario(PolicyController(pol), sc, cfg, keep_traces=False))
            bar = quality.check(s)
        score = quality.score(s) + (0.0 if bar["ok"] else 1.0)  # meeting the bar ranks first
        off = None
        if off_nominal and bar["ok"]:
            off_flown = [r for name in off_nominal for r in run_scenario(PolicyController(pol), name, cfg)]
            off = quality.off_nominal_penalty(off_flown)
            score += 0.02 * min(off, 20.0)
        res = {"summary": jsonable(s), "score": score, "bar": jsonable(bar),
               "weights": which, "off_nominal_penalty": off}
        best = better_candidate(best, res)
    return best


def _ready() -> bool:
    """The worker's first task: import what an evaluation needs, fly the LQR once (the bar's
    elevator-travel reference, cached per process)."""
    from rlpilot.rl.quality import lqr_tv

    return lqr_tv() > 0


class AsyncEvaluator:
    """Evaluations in one worker process (``spawn``: a fresh interpreter without torch's
    threads), results handed back in the order they were asked for.

    ``submit(step, pols, meta)`` sends a snapshot; ``done(wait=False)`` returns the finished
    ``(step, pols, result)`` at the head of the queue (all of them with ``wait=True``);
    ``close()`` stops the worker. An exception raised in the worker is raised by ``done``."""

    def __init__(self) -> None:
        self._pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
        self._queue: deque[tuple[int, dict[str, Any], Future]] = deque()
        self._warm = self._pool.submit(_ready)

    def submit(self, step: int, pols: dict[str, Any], meta: dict[str, Any],
               off_nominal: tuple[str, ...] | None = ("perturbed", "gusty")) -> None:
        self._queue.append((step, pols, self._pool.submit(evaluate_policies, pols, meta, "nominal", off_nominal)))

    def done(self, wait: bool = False) -> list[tuple[int, dict[str, Any], dict[str, Any]]]:
        out = []
        while self._queue and (wait or self._queue[0][2].done()):
            step, pols, fut = self._queue.popleft()
            out.append((step, pols, fut.result()))
        return out

    def close(self) -> None:
        for _, _, fut in self._queue:
            fut.cancel()
        self._queue.clear()
        self._pool.shutdown(wait=True, cancel_futures=True)
