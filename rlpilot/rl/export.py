"""Turn a trained stable-baselines3 model into a policy file (and a flyable Policy).

The actor of each algorithm becomes a list of linear layers with activations:

- DDPG/TD3: ``actor.mu`` = Linear, ReLU, …, Linear, Tanh → output ``tanh``.
- SAC: ``actor.latent_pi`` + ``actor.mu``; the deterministic action is tanh(mu) → ``tanh``.
- PPO/A2C: ``mlp_extractor.policy_net`` + ``action_net``; the deterministic action is the
  mean, clipped to the action space by ``predict`` → ``clip``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch.nn as nn

from rlpilot.autopilot.policy_file import Policy, content_hash, save_policy
from rlpilot.rl.task import TaskConfig


def _sequential_layers(modules: list[nn.Module]) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[str]]:
    weights: list[tuple[np.ndarray, np.ndarray]] = []
    acts: list[str] = []
    for m in modules:
        if isinstance(m, nn.Linear):
            weights.append((m.weight.detach().cpu().numpy().copy(), m.bias.detach().cpu().numpy().copy()))
            acts.append("none")
        elif isinstance(m, nn.ReLU):
            acts[-1] = "relu"
        elif isinstance(m, nn.Tanh):
            acts[-1] = "tanh"
        elif isinstance(m, (nn.Flatten, nn.Identity)):
            continue
        else:
            raise ValueError(f"cannot export layer {type(m).__name__}: expected Linear, ReLU or Tanh")
    return weights, acts


WHICH = ("actor", "actor_target", "actor_ema")


def actor_layers(model: Any, which: str = "actor") -> tuple[list[tuple[np.ndarray, np.ndarray]], list[str], str]:
    """(weights, activations, output) of the deterministic actor of an SB3 model.

    ``which="actor_target"`` takes DDPG/TD3's Polyak-averaged target actor instead, and
    ``which="actor_ema"`` the slow moving average of the actor that training keeps
    (``TrainConfig.ema_steps``)."""
    from stable_baselines3 import A2C, PPO, SAC

    if which not in WHICH:
        raise ValueError(f"expected which in {WHICH}, got {which!r}")

    if isinstance(model, SAC):
        w, a = _sequential_layers(list(model.actor.latent_pi) + [model.actor.mu])
        return w, a, "tanh"
    if isinstance(model, (PPO, A2C)):
        pol = model.policy
        w, a = _sequential_layers(list(pol.mlp_extractor.policy_net) + [pol.action_net])
        return w, a, "clip"
    mods = list(getattr(model, which).mu)
    if not mods or not isinstance(mods[-1], nn.Tanh):
        raise ValueError("expected a DDPG/TD3 actor ending in Tanh")
    w, a = _sequential_layers(mods[:-1])
    return w, a, "tanh"


def policy_meta(task: TaskConfig, algo: str, preset: str, limits_deg: tuple[float, float, float],
                extra: dict[str, Any] | None = None) -> dict[str, Any]:
    limit_deg, rate_deg_s, dt_s = limits_deg
    meta = {
        "algo": algo,
        "preset": preset,
        "task": task.to_dict(),
        "observation": task.observation.to_dict(),
        "action": {"mode": task.action_mode, "limit_deg": limit_deg,
                   "rate_limit_deg_s": rate_deg_s, "dt_s": dt_s},
    }
    meta["task_hash"] = hashlib.sha256(json.dumps(meta["task"], sort_keys=True).encode()).hexdigest()[:16]
    meta.update(extra or {})
    return meta


def to_policy(model: Any, meta: dict[str, Any], which: str = "actor") -> Policy:
    """An in-memory :class:`Policy` of ``model``'s current actor (no file written)."""
    w, acts, out = actor_layers(model, which)
    m = dict(meta, layers=acts, output=out)
    tensors = {}
    for i, (wi, bi) in enumerate(w):
        tensors[f"{i}.weight"], tensors[f"{i}.bias"] = wi.astype(np.float32), bi.astype(np.float32)
    text = json.dumps(m, sort_keys=True)
    return Policy([(a.astype(np.float32), b.astype(np.float32)) for a, b in w], acts, out, m,
                  content_hash(text, tensors))


def export_policy(model: Any, path: str | Path, meta: dict[str, Any], which: str = "actor") -> str:
    """Write ``model``'s actor (or target actor) as a policy file; returns the content hash."""
    w, acts, out = actor_layers(model, which)
    return save_policy(path, w, acts, out, meta)
