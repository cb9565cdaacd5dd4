"""The stable-baselines3 model of a :class:`~rlpilot.rl.train_config.TrainConfig`: built new
(:func:`make_model`) or loaded from a checkpoint (:func:`load_model`), with CAPS
(rl/caps.py) for the off-policy algorithms."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rlpilot.rl.train_config import TrainConfig


def lr_schedule(cfg: TrainConfig):
    """SB3 schedule (progress_remaining 1 → 0): linear from lr to lr × lr_final_fraction."""
    lr, f = cfg.learning_rate, cfg.lr_final_fraction
    if f == 1.0:
        return lr
    return lambda progress_remaining: lr * (f + (1.0 - f) * progress_remaining)


def action_noise(cfg: TrainConfig, env: Any) -> Any:
    """DDPG/TD3's Gaussian exploration noise, one σ per action (1 pitch, 2 longitudinal)."""
    from stable_baselines3.common.noise import NormalActionNoise

    n_act = env.action_space.shape[0]
    return NormalActionNoise(np.zeros(n_act), cfg.action_noise * np.ones(n_act))


def make_model(cfg: TrainConfig, env: Any, verbose: int = 0) -> Any:
    """The SB3 model for ``cfg`` on ``env`` (a VecEnv)."""
    from stable_baselines3 import A2C, PPO

    from rlpilot.rl.caps import CapsDDPG, CapsSAC, CapsTD3

    common = dict(gamma=cfg.gamma, learning_rate=lr_schedule(cfg), seed=cfg.seed,
                  verbose=verbose, device="cpu")
    if cfg.algo in ("ddpg", "td3", "sac"):
        off = dict(buffer_size=cfg.buffer_size, learning_starts=cfg.learning_starts,
                   batch_size=cfg.batch_size, tau=cfg.tau, train_freq=cfg.train_freq,
                   gradient_steps=cfg.gradient_steps,
                   policy_kwargs=dict(net_arch=dict(pi=list(cfg.actor_net), qf=list(cfg.critic_net))))
        if cfg.algo == "sac":
            model = CapsSAC("MlpPolicy", env, **common, **off)
        else:
            cls = CapsDDPG if cfg.algo == "ddpg" else CapsTD3
            model = cls("MlpPolicy", env, action_noise=action_noise(cfg, env), **common, **off)
            if cfg.policy_delay:  # SB3's DDPG fixes 1 in its constructor
                model.policy_delay = cfg.policy_delay
        model.configure_caps(cfg.caps_lambda_t, cfg.caps_lambda_s, cfg.caps_sigma_s)
        return model
    pk = dict(net_arch=dict(pi=list(cfg.actor_net), vf=list(cfg.critic_net)), log_std_init=cfg.log_std_init)
    sde = dict(use_sde=cfg.use_sde, sde_sample_freq=cfg.sde_sample_freq)
    if cfg.algo == "ppo":
        return PPO("MlpPolicy", env, n_steps=cfg.n_steps, batch_size=cfg.batch_size,
                   ent_coef=cfg.ent_coef, policy_kwargs=pk, **sde, **common)
    return A2C("MlpPolicy", env, n_steps=cfg.n_steps, ent_coef=cfg.ent_coef, policy_kwargs=pk, **sde, **common)


def load_model(cfg: TrainConfig, path: Path, env: Any) -> Any:
    """The SB3 model saved at ``path`` (a run's checkpoint.zip) on ``env`` (None: for
    prediction only), with ``cfg``'s CAPS weights, learning rate and (given an env) noise."""
    from stable_baselines3 import A2C, PPO

    from rlpilot.rl.caps import CapsDDPG, CapsSAC, CapsTD3

    cls = {"ddpg": CapsDDPG, "td3": CapsTD3, "sac": CapsSAC, "ppo": PPO, "a2c": A2C}[cfg.algo]
    # the config's learning rate and exploration noise win over the checkpoint's, so that a
    # run can go on with other values (``--resume --hyperparams FILE``, a fine-tuning phase)
    custom: dict[str, Any] = {"learning_rate": lr_schedule(cfg)}
    if cfg.algo in ("ddpg", "td3") and env is not None:
        custom["action_noise"] = action_noise(cfg, env)
    model = cls.load(path, env=env, device="cpu", custom_objects=custom)
    if hasattr(model, "configure_caps"):
        model.configure_caps(cfg.caps_lambda_t, cfg.caps_lambda_s, cfg.caps_sigma_s)
    if cfg.algo in ("ddpg", "td3") and cfg.policy_delay:
        model.policy_delay = cfg.policy_delay
    return model
