"""Training's periodic evaluation of candidate weights: flown in the training loop, or in a
second process beside the learner (``TrainConfig.eval_workers``).

:func:`evaluate_policies` is the evaluation itself, on in-memory policy files (numpy, no
torch), for any model (the policy's meta names it): each weight set (actor, target actor,
moving average) through the model's nominal scenario, its bar check and score (the model's
evaluation layer: ``rank``), off-nominal flights for a candidate that meets the bar
(``rank_off_nominal``). :func:`rlpilot.rl.train.evaluate_model` snapshots a model's weights
and calls it.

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
    one actor's weights) through ``scenario`` of the model ``meta`` names, on the shipped
    aircraft with the task's servo; the best candidate.

    The score is the model's bar score, +1 unless the nominal bar is met; a candidate that
    meets it is also flown through the ``off_nominal`` scenarios and scores 0.02 × its
    off-nominal penalty (capped at 20) on top (:func:`rlpilot.rl.train.evaluate_model`), and
    where the model ranks on a fixed Monte-Carlo sample (its layer's ``distribution_penalty``)
    0.02 × that penalty (capped at 20) too: the record's ``distribution``."""
    from rlpilot import models
    from rlpilot.evaluate.runner import run_scenario
    from rlpilot.sim.actuator import with_servo
    from rlpilot.sim.aircraft import default_config

    model = models.get(meta.get("model", models.DEFAULT))
    ev = model.evaluation
    cfg = with_servo(default_config(), meta.get("task", {}).get("servo", "real"))
    flown = ev.prefly(pols, scenario, cfg)
    best = None
    for which, pol in pols.items():
        summary, bar, score = ev.rank(pol, scenario, cfg, flown.get(which))
        score += 0.0 if bar["ok"] else 1.0  # meeting the bar ranks first
        off = within = None
        if off_nominal and bar["ok"]:
            off_flown = [r for name in off_nominal
                         for r in run_scenario(ev.policy_controller(pol), name, cfg, model=model)]
            off = ev.off_nominal_penalty(off_flown)
            score += 0.02 * min(off, 20.0)
            within = f"{len(off_flown) - ev.off_nominal_failures(off_flown)} of {len(off_flown)}"
        dist = None
        if bar["ok"] and ev.distribution_penalty is not None:  # the model's fixed Monte-Carlo sample
            dist = ev.distribution_penalty(pol, cfg)  # None: a candidate its batch cannot fly
            if dist is not None:
                score += 0.02 * min(dist["penalty"], 20.0)
        res = {"summary": summary, "score": score, "bar": bar, "weights": which, "off_nominal_penalty": off}
        if dist is not None:
            res["distribution"] = dist
        if ev.OFF_NOMINAL_WITHIN:
            res["off_nominal_within"] = within
        best = better_candidate(best, res)
    return best


def _ready(model: str | None = None) -> bool:
    """The worker's first task: import what an evaluation needs, fly the model's LQR once
    (the bar's travel reference, cached per process)."""
    from rlpilot import models
    from rlpilot.evaluate.quality import baseline

    return len(baseline(models.get(model or models.DEFAULT).name)) > 0


class AsyncEvaluator:
    """Evaluations in one worker process (``spawn``: a fresh interpreter without torch's
    threads), results handed back in the order they were asked for.

    ``submit(step, pols, meta)`` sends a snapshot; ``done(wait=False)`` returns the finished
    ``(step, pols, result)`` at the head of the queue (all of them with ``wait=True``);
    ``close()`` stops the worker. An exception raised in the worker is raised by ``done``."""

    def __init__(self, model: str | None = None) -> None:
        self._pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
        self._queue: deque[tuple[int, dict[str, Any], Future]] = deque()
        self._warm = self._pool.submit(_ready, model)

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
