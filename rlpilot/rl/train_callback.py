"""Training's periodic evaluation: the SB3 callback of ``rlpilot train`` (rl/train.py) that
evaluates the candidate weights every ``eval_every`` steps, keeps the best policy file and
the checkpoints, and logs each evaluation once (its ``log`` line, the ``eval/`` row of
progress.csv and TensorBoard) from the same result it records, the evaluation after the
last update included (:meth:`final_evaluation`)."""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from rlpilot.rl.train_config import TrainConfig

log = logging.getLogger("rlpilot.rl.train")  # the run's log lines, as before the split

__all__ = ["evaluate_model", "fmt", "make_callback", "snapshot"]

# -- evaluation during training --------------------------------------------------------------

def evaluate_model(model: Any, meta: dict[str, Any], scenario: str = "nominal",
                   off_nominal: tuple[str, ...] | None = ("perturbed", "gusty")
                   ) -> dict[str, Any]:
    """Fly the model's deterministic actor through ``scenario``; summary, bar check, score.

    The score is the nominal bar score (models/pitch/bar.py), +1 unless the nominal bar is met;
    a candidate that meets it is also flown through the ``off_nominal`` scenarios and
    scores 0.02 × its penalty over all their cases (envelope exits, the share of cases
    outside the off-nominal bar, the worst settling and SSE beyond it; capped at 20) on top: a checkpoint that
    meets the nominal bar always ranks above one that does not, and among those the most
    robust one is kept. (Flying only the nominal scenario otherwise keeps an evaluation
    cheap enough to run every 1000 steps.)

    For DDPG/TD3 the Polyak-averaged target actor (an exponential moving average of the
    actor's recent weights, which SB3 keeps anyway) is flown too, and with ``ema_steps``
    a slower moving average of the actor; the best is reported (``weights``: ``actor``,
    ``actor_target`` or ``actor_ema``).

    A policy with the rate action is flown through every case at once, all its weights in one
    batch (:mod:`rlpilot.evaluate.batch`, the runner's figures to float32 rounding); a candidate
    that meets the bar is flown again by the runner, whose figures it then carries. The
    flying is :func:`rlpilot.rl.evaluation.evaluate_policies`, on a snapshot of the weights."""
    from rlpilot.rl.evaluation import evaluate_policies

    return evaluate_policies(snapshot(model, meta), meta, scenario, off_nominal)


def snapshot(model: Any, meta: dict[str, Any]) -> dict[str, Any]:
    """The model's candidate weights as in-memory policy files: actor, and where the model
    has them, actor_target and actor_ema."""
    from rlpilot.rl.export import to_policy

    return {w: to_policy(model, meta, w) for w in ("actor", "actor_target", "actor_ema")
            if w == "actor" or getattr(model, w, None) is not None}


def make_callback(cfg: TrainConfig, meta: dict[str, Any], run_dir: Path, out: Path, state: dict,
                  evaluate=evaluate_model, show=None, on_eval=None, pool=None,
                  figures: tuple[str, ...] | None = None):
    """The SB3 callback of a run: ``evaluate(model, meta)`` every ``eval_every`` steps
    (the model's ranking), ``show(res)`` its log line (default: the score alone),
    ``figures`` the worst-case figures logged (None: every one)."""
    import copy

    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    keep_ema = cfg.ema_steps > 0 and cfg.algo in ("ddpg", "td3")

    class StepResponseEval(BaseCallback):
        """Every ``eval_every`` steps: evaluate, keep the best policy, save a checkpoint; each
        candidate that meets the bar is also kept as ``RUN/met/STEP.safetensors`` (a few tens of kB; the
        other weights flown at that step that met it too, as ``RUN/met/STEP-WHICH.safetensors``)."""

        def __init__(self) -> None:
            super().__init__()
            self.next_eval = state.get("next_eval", cfg.eval_every)

        def _on_step(self) -> bool:
            if "refill_until" in state:  # a resume without its replay buffer: no updates yet
                refill = self.num_timesteps < state["refill_until"]
                self.model.gradient_steps = 0 if refill else cfg.gradient_steps
                if not refill:
                    del state["refill_until"]
            if keep_ema:
                self._update_ema()
            noise = getattr(self.model, "action_noise", None)
            if cfg.action_noise_final is not None and noise is not None:
                frac = min(1.0, self.num_timesteps / max(cfg.timesteps, 1))
                sigma = cfg.action_noise + (cfg.action_noise_final - cfg.action_noise) * frac
                for n in getattr(noise, "noises", [noise]):  # VectorizedActionNoise or one
                    n._sigma = np.full_like(n._sigma, sigma)
            if self.num_timesteps >= self.next_eval:
                self.next_eval += cfg.eval_every
                state["next_eval"] = self.next_eval
                self._evaluate()
            self.collect()
            return not (state.get("stop_at_bar") and "bar_met_at" in state)

        def _update_ema(self) -> None:
            """actor_ema ← actor_ema + r·(actor − actor_ema), r = env steps per call ÷
            ema_steps: a moving average over the last ~ema_steps steps of training (not
            in SB3's checkpoint: after --resume it restarts from the actor)."""
            actor = self.model.actor
            ema = getattr(self.model, "actor_ema", None)
            if ema is None:
                self.model.actor_ema = copy.deepcopy(actor).requires_grad_(False)
                return
            rate = min(1.0, self.training_env.num_envs / cfg.ema_steps)
            with torch.no_grad():
                for pe, pa in zip(ema.parameters(), actor.parameters()):
                    pe.lerp_(pa, rate)

        def _evaluate(self) -> None:
            if pool is None:
                res = evaluate(self.model, meta)
                self._consume(self.num_timesteps, res, None)
                self._save()
                if on_eval is not None:  # last: what it raises ends the run (optuna.TrialPruned)
                    on_eval(self.num_timesteps, res)
                return
            pool.submit(self.num_timesteps, snapshot(self.model, meta), meta)  # flown beside the learner
            self._save()

        def collect(self, wait: bool = False) -> None:
            """The worker's finished evaluations (every pending one with ``wait``), in order."""
            for step, pols, res in (pool.done(wait) if pool is not None else []):
                if not (state.get("stop_at_bar") and "bar_met_at" in state):
                    self._consume(step, res, pols)
                    self._write_state()
                    if on_eval is not None:
                        on_eval(step, res)

        def _export(self, path: Path, m: dict, which: str, pols: dict | None) -> None:
            from rlpilot.autopilot.policy_file import save_policy
            from rlpilot.rl.export import export_policy

            if pols is None:
                export_policy(self.model, path, m, which)
            else:  # the weights as they were at the evaluated step
                save_policy(path, pols[which].weights, pols[which].activations, pols[which].output, m)

        def final_evaluation(self, model: Any) -> dict:
            """The evaluation after the last update (at the last step, as the periodic one there
            was flown before that step's updates): its log line, and kept as every other one; not a
            row of progress.csv and TensorBoard (they hold one evaluation per step: the periodic
            ones) and no ``on_eval`` (the run is over). Returns its result."""
            if getattr(self, "model", None) is None:  # a resume with no step left: learn() never ran
                self.init_callback(model)
            res = evaluate(model, meta)
            self._consume(model.num_timesteps, res, None, "after training")
            return res

        def _consume(self, step: int, res: dict, pols: dict | None, note: str = "") -> None:
            w = res["summary"]["worst"]
            if not note:  # every periodic evaluation in the CSV and TensorBoard logs
                self.logger.record("eval/score", res["score"])
                keys = figures if figures is not None else tuple(w)
                for k in keys:
                    v = w.get(k)
                    self.logger.record(f"eval/{k}", float("nan") if v is None else v)
                self.logger.dump(step)
            best = state.get("best_score", math.inf)
            # the figures shown are the recorded ones (the runner's where the bar is met: rl/evaluation.py)
            log.info("eval @%d (%s%s): score %.3f %s%s", step, res["weights"], f", {note}" if note else "",
                     res["score"], show(res) if show else "", " (best)" if res["score"] < best else "")
            wall_s = round(time.perf_counter() - state["t0"] + state.get("wall_before", 0.0), 1)
            if res["score"] < best:
                state["best_score"], state["best_step"], state["best_eval"] = res["score"], step, res
                m = dict(meta, timesteps=step, eval=res["summary"]["worst"],
                         bar=res["bar"], weights=res["weights"], wall_s=wall_s)
                if res["bar"]["ok"] and "bar_met_at" not in state:
                    state["bar_met_at"] = {"timesteps": step, "wall_s": m["wall_s"]}
                m["bar_met_at"] = state.get("bar_met_at")
                self._export(out, m, res["weights"], pols)
            # every candidate that meets the bar (each of the weights flown), for a selection on
            # other scenarios: STEP.safetensors the best one, STEP-WHICH.safetensors the others
            for which, r in res.get("met", {}).items():
                m = dict(meta, timesteps=step, eval=r["summary"]["worst"], bar=r["bar"],
                         weights=which, bar_met_at=state.get("bar_met_at"), wall_s=wall_s)
                name = f"{step:07d}" + ("" if which == res["weights"] else f"-{which}")
                self._export(run_dir / "met" / f"{name}.safetensors", m, which, pols)

        def _save(self) -> None:
            self.model.save(run_dir / "checkpoint.zip")
            if hasattr(self.model, "save_replay_buffer"):
                self.model.save_replay_buffer(run_dir / "replay_buffer.pkl")
            self._write_state()

        def _write_state(self) -> None:
            (run_dir / "state.json").write_text(json.dumps(
                {k: v for k, v in state.items() if k != "t0"}, default=str, indent=1))

    return StepResponseEval()


def fmt(v: Any, nd: int = 2) -> str:
    return "-" if v is None else f"{v:.{nd}f}"
