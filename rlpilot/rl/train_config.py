"""Training configuration as data: :class:`TrainConfig` (one docstring per field, stored in
the policy file) and the model's presets per algorithm (:func:`train_presets`, its learning
layer's ``TRAIN_PRESETS``: for the pitch model ``seed`` = the thesis' final agent
(§5.4/§6.1), ``default`` = the best we know)."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

from rlpilot import models

ALGOS = ("ddpg", "td3", "sac", "ppo", "a2c")


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run (stored in the policy file)."""

    algo: str = "ddpg"
    """ddpg | td3 | sac | ppo | a2c"""
    preset: str = "default"
    """the task/hyper-parameter preset this config came from"""
    task: str = "default"
    """task preset (the model's, rlpilot/models/<name>/learning.py): observation, action mode,
    reward, episodes, randomisation"""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """task options over the task preset (the model's task's field names; rl-zoo3's
    ``env_kwargs``), e.g. ``{"goal_range_deg": (-10.0, 10.0)}``"""
    timesteps: int = 150_000
    """environment steps (summed over the parallel environments)"""
    n_envs: int = 8
    """parallel environments in one batched VecEnv"""
    seed: int = 0
    """seeds the environments and the networks"""
    gamma: float = 0.98
    """discount factor"""
    learning_rate: float = 1e-3
    """Adam learning rate (actor and critic) at the start"""
    lr_final_fraction: float = 1.0
    """learning rate at the end ÷ at the start, decayed linearly (1 = constant)"""
    actor_net: tuple[int, ...] = (64, 64)
    """hidden layer widths of the actor"""
    critic_net: tuple[int, ...] = (256, 256)
    """hidden layer widths of the critic / value function"""
    batch_size: int = 256
    """minibatch size (off-policy) or PPO minibatch size"""
    buffer_size: int = 300_000
    """replay buffer capacity (off-policy)"""
    learning_starts: int = 2_000
    """random-action steps before learning starts (off-policy)"""
    train_freq: int = 1
    """vector steps between updates (off-policy)"""
    gradient_steps: int = 4
    """gradient steps per update (off-policy)"""
    tau: float = 0.005
    """target network soft-update rate (off-policy)"""
    action_noise: float = 0.2
    """std of Gaussian exploration noise (DDPG/TD3), in action units, at the start"""
    action_noise_final: float | None = None
    """exploration noise std at the end, decayed linearly (None = constant)"""
    caps_lambda_t: float = 0.0
    """CAPS temporal smoothness weight (off-policy; 0 = off)"""
    caps_lambda_s: float = 0.0
    """CAPS spatial smoothness weight (off-policy; 0 = off)"""
    caps_sigma_s: float = 0.05
    """CAPS spatial neighbourhood std, in observation units"""
    n_steps: int = 256
    """rollout length per environment (PPO/A2C)"""
    ent_coef: float = 0.0
    """entropy coefficient (PPO/A2C)"""
    log_std_init: float = 0.0
    """PPO/A2C: the Gaussian policy's initial log standard deviation (SB3's ``log_std_init``;
    0: std 1, the full command range)"""
    use_sde: bool = False
    """PPO/A2C: generalised state-dependent exploration (gSDE, SB3's ``use_sde``): the noise is a
    function of the state, drawn anew every ``sde_sample_freq`` steps, so that it is smooth in
    time (a slow channel, e.g. a slew-limited throttle, sees it) instead of new at every step"""
    sde_sample_freq: int = -1
    """PPO/A2C with gSDE: steps between new noise matrices (-1: once per rollout)"""
    eval_every: int = 5_000
    """environment steps between step-response evaluations (best checkpoint kept)"""
    policy_delay: int = 0
    """DDPG/TD3: gradient steps per actor (and target) update (0 = the algorithm's own:
    DDPG 1, TD3 2); DDPG with 2 is TD3's delayed policy update without its twin critics
    or target smoothing"""
    ema_steps: int = 0
    """DDPG/TD3: horizon [environment steps] of a slow exponential moving average of the
    actor's weights, flown as a third candidate at each evaluation (0 = off)"""
    eval_workers: int = 0
    """pitch: 1 = the periodic evaluations in a second process beside the learner
    (rl/evaluation.py; the same training run, results a few hundred steps later), 0 = in
    the training loop"""
    torch_threads: int = 1
    """torch intra-op threads (small networks run fastest on one)"""

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["actor_net"], d["critic_net"] = list(self.actor_net), list(self.critic_net)
        d["env_kwargs"] = json.loads(json.dumps(d["env_kwargs"]))  # tuples as lists, as in the file
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrainConfig":
        """The inverse of :meth:`to_dict` (a policy file's ``train``, a run's config.json);
        the env_kwargs' lists stay lists (the task makes them tuples)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"train config: unknown key {unknown[0]!r}; expected one of {sorted(known)}")
        d = dict(d)
        for k in ("actor_net", "critic_net"):
            if k in d:
                d[k] = tuple(d[k])
        return cls(**d)


def trainable_models() -> tuple[str, ...]:
    """The models ``rlpilot train``, ``tune`` and ``export`` offer: those whose learning layer
    has training presets (``TRAIN_PRESETS``; a learning layer may be the task alone)."""
    return tuple(n for n in models.names("learning") if hasattr(models.get(n).learning, "TRAIN_PRESETS"))


def train_presets(model: str | models.Model = models.DEFAULT) -> dict[tuple[str, str], TrainConfig]:
    """The model's training presets, (preset, algo) -> TrainConfig (its learning layer's
    ``TRAIN_PRESETS``)."""
    return models.get(model).learning.TRAIN_PRESETS


def get_train_config(preset: str, algo: str, model: str | models.Model = models.DEFAULT,
                     **overrides: Any) -> TrainConfig:
    """The model's preset ``preset`` for ``algo``, with the ``overrides`` that are not None."""
    learning = models.get(model).learning
    if preset not in learning.PRESETS:
        raise ValueError(f"expected --preset in {', '.join(learning.PRESETS)}{learning.PRESET_NOTE}, "
                         f"got {preset!r}{learning.PRESET_HINT}")
    if algo == "a3c":
        raise ValueError("expected --algo in ddpg, td3, sac, ppo, a2c, got 'a3c': stable-baselines3 "
                         "has no A3C; --algo a2c --n-envs K is its synchronous form")
    if algo not in ALGOS:
        raise ValueError(f"expected --algo in {', '.join(ALGOS)}, got {algo!r}")
    if (preset, algo) not in learning.TRAIN_PRESETS:
        have = sorted(a for p, a in learning.TRAIN_PRESETS if p == preset)
        raise ValueError(f"expected --algo in {', '.join(have)} for --preset {preset}{learning.PRESET_NOTE}, "
                         f"got {algo!r}")
    cfg = learning.TRAIN_PRESETS[(preset, algo)]
    clean = {k: v for k, v in overrides.items() if v is not None}
    return dataclasses.replace(cfg, **clean) if clean else cfg
