"""The search space of ``rlpilot tune`` (rl/tune.py) as data, and the trial's TrainConfig.

Around a training preset (``--preset``, ``--model``, ``--algo``), each dimension is a range
that contains the preset's own value, so the preset itself is one point of the space
(``rlpilot tune`` flies it first, as the baseline trial):

- every positive weight of the task's reward (``default``: ``abs_err:0.25, quad_q:0.0005,
  action_sq:0.05, action_change:0.2, inside@0.1:0.3, inside@0.02:0.3``), log-uniform in
  [w/4, 4w]; the blocks and their @parameters stay as they are;
- ``learning_rate`` log-uniform in [lr/5, 3·lr]; ``gamma`` uniform in [0.95, 0.995];
- off-policy (DDPG, TD3, SAC): ``tau`` log-uniform in [0.001, 0.02], ``batch_size`` in
  {64, 128, 256, 512}, and where the preset uses CAPS (λ > 0) ``caps_lambda_t`` and
  ``caps_lambda_s`` log-uniform in [0.05, 2]; DDPG/TD3: ``action_noise`` log-uniform in
  [0.05, 0.5]; PPO: ``batch_size`` in {128, 256, 512, 1024}.

A range is widened to contain the preset's value where it would not.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from rlpilot import models
from rlpilot.rl.train_config import TrainConfig

REWARD_PREFIX = "reward."
REWARD_FACTOR = 4.0


@dataclass(frozen=True)
class Dim:
    """One dimension: ``kind`` ``log`` / ``float`` (low..high) or ``cat`` (choices)."""

    name: str
    kind: str
    default: Any
    low: float = 0.0
    high: float = 0.0
    choices: tuple[Any, ...] = ()

    def suggest(self, trial: Any) -> Any:
        if self.kind == "cat":
            return trial.suggest_categorical(self.name, list(self.choices))
        return trial.suggest_float(self.name, self.low, self.high, log=self.kind == "log")

    def describe(self) -> str:
        if self.kind == "cat":
            return f"{self.name} in {{{', '.join(str(c) for c in self.choices)}}}"
        return f"{self.name} {'log-' if self.kind == 'log' else ''}uniform in [{self.low:.4g}, {self.high:.4g}]"


def _span(name: str, kind: str, value: float, low: float, high: float) -> Dim:
    return Dim(name, kind, value, min(low, value), max(high, value))


def _cat(name: str, value: Any, choices: tuple[Any, ...]) -> Dim:
    return Dim(name, "cat", value, choices=choices if value in choices else tuple(sorted({*choices, value})))


def reward_terms(model: Any, task: str, env_kwargs: dict[str, Any] | None = None) -> list[tuple[str, float]]:
    """(``block[@param]``, weight) of the reward the ``task`` preset of ``model`` trains on (degrees)."""
    learning = models.get(model).learning
    name = (env_kwargs or {}).get("reward")
    spec = learning.get_reward(name or learning.get_task(task).reward)
    if spec.unit != "deg":
        raise ValueError(f"expected a reward in degrees to search, got the {spec.unit} reward of task {task!r}")
    return spec.labels()


def search_space(cfg: TrainConfig, model: Any = models.DEFAULT) -> list[Dim]:
    """The dimensions around ``cfg`` (a preset's TrainConfig) for ``model``."""
    dims = [Dim(REWARD_PREFIX + label, "log", w, w / REWARD_FACTOR, w * REWARD_FACTOR)
            for label, w in reward_terms(model, cfg.task, getattr(cfg, "env_kwargs", None)) if w > 0]
    labels = [d.name for d in dims]
    if len(set(labels)) != len(labels):
        raise ValueError(f"expected each reward block once to search its weight, got {labels}")
    lr = cfg.learning_rate
    dims += [_span("learning_rate", "log", lr, lr / 5, lr * 3), _span("gamma", "float", cfg.gamma, 0.95, 0.995)]
    if cfg.algo in ("ddpg", "td3", "sac"):
        dims += [_span("tau", "log", cfg.tau, 0.001, 0.02), _cat("batch_size", cfg.batch_size, (64, 128, 256, 512))]
        if cfg.algo != "sac":
            dims.append(_span("action_noise", "log", cfg.action_noise, 0.05, 0.5))
        for k in ("caps_lambda_t", "caps_lambda_s"):
            if getattr(cfg, k) > 0:
                dims.append(_span(k, "log", getattr(cfg, k), 0.05, 2.0))
    elif cfg.algo == "ppo":
        dims.append(_cat("batch_size", cfg.batch_size, (128, 256, 512, 1024)))
    return dims


def defaults(dims: list[Dim]) -> dict[str, Any]:
    """The preset's own point of the space (the baseline trial's parameters)."""
    return {d.name: d.default for d in dims}


def reward_text(model: Any, task: str, params: dict[str, Any], env_kwargs: dict[str, Any] | None = None) -> str:
    """The reward expression with the searched weights of ``params`` (others as they are)."""
    parts = []
    for label, w in reward_terms(model, task, env_kwargs):
        w = params.get(REWARD_PREFIX + label, w)
        parts.append(f"{label}:{float(w):.6g}")
    return ",".join(parts)


def trial_config(base: TrainConfig, params: dict[str, Any], model: Any = models.DEFAULT) -> TrainConfig:
    """``base`` with the hyper-parameters of ``params`` and the reward as an env override
    (``TrainConfig.env_kwargs["reward"]``)."""
    hp = {k: v for k, v in params.items() if not k.startswith(REWARD_PREFIX)}
    if "batch_size" in hp:
        hp["batch_size"] = int(hp["batch_size"])
    env = dict(getattr(base, "env_kwargs", None) or {})
    env["reward"] = reward_text(model, base.task, params, env)
    return dataclasses.replace(base, **hp, env_kwargs=env)
