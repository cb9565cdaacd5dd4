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
import zipfile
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


# -- SB3 checkpoints (rlpilot export) ----------------------------------------------------------

#: Largest ``data`` entry read from a checkpoint (SB3's JSON: hyper-parameters, spaces).
MAX_DATA_BYTES = 16 << 20


def checkpoint_data(path: str | Path) -> dict[str, Any]:
    """The JSON ``data`` entry of the SB3 checkpoint at ``path``, read as text (nothing is
    unpickled). One-line ValueError for a file that is not an SB3 checkpoint."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"expected a stable-baselines3 checkpoint (.zip), got no file at {str(p)!r}")
    try:
        with zipfile.ZipFile(p) as z:
            names = set(z.namelist())
            if not {"data", "policy.pth"} <= names:
                raise ValueError(f"{p}: expected a stable-baselines3 checkpoint (a zip with data and policy.pth), "
                                 f"got a zip of {sorted(names)[:5]}"[:300])
            if z.getinfo("data").file_size > MAX_DATA_BYTES:
                raise ValueError(f"{p}: expected SB3's data entry of at most {MAX_DATA_BYTES >> 20} MiB, got "
                                 f"{z.getinfo('data').file_size} bytes")
            text = z.read("data")
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ValueError(f"{p}: expected a stable-baselines3 checkpoint (a zip archive), got a file that is not "
                         f"one ({str(exc).splitlines()[0][:80] if str(exc) else type(exc).__name__})") from None
    try:
        data = json.loads(text)
    except (ValueError, UnicodeDecodeError):
        raise ValueError(f"{p}: expected SB3's data entry (JSON), got unreadable text") from None
    if not isinstance(data, dict):
        raise ValueError(f"{p}: expected SB3's data entry (a JSON object), got {type(data).__name__}")
    return data


def checkpoint_algo(data: dict[str, Any]) -> str | None:
    """The algorithm an SB3 checkpoint's ``data`` says: the policy class, and for TD3Policy
    (DDPG and TD3 share it) SB3's DDPG setting of no target policy smoothing
    (target_noise_clip 0; a DDPG may have a policy_delay, ``TrainConfig.policy_delay``);
    ActorCriticPolicy is PPO if the data has clip_range, else A2C. None if it cannot tell."""
    pc = data.get("policy_class")
    mod = pc.get("__module__", "") if isinstance(pc, dict) else ""
    if mod == "stable_baselines3.td3.policies":
        return "ddpg" if data.get("target_noise_clip") == 0.0 else "td3"
    if mod == "stable_baselines3.sac.policies":
        return "sac"
    if mod == "stable_baselines3.common.policies":
        return "ppo" if "clip_range" in data else "a2c"
    return None


POLICY_OF = {"ddpg": "TD3Policy", "td3": "TD3Policy", "sac": "SACPolicy", "ppo": "ActorCriticPolicy",
             "a2c": "ActorCriticPolicy"}


def space_size(data: dict[str, Any], key: str) -> int | None:
    """The flat size of the Box ``observation_space`` / ``action_space`` in ``data``."""
    shape = data.get(key, {}).get("_shape") if isinstance(data.get(key), dict) else None
    if not (isinstance(shape, list) and all(type(v) is int for v in shape)):
        return None
    return int(np.prod(shape)) if shape else 1


def load_checkpoint(path: str | Path, algo: str) -> Any:
    """SB3's ``load`` of the checkpoint (on the CPU; this unpickles what SB3 saved, so load
    only checkpoints you trust, as with SB3)."""
    from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3

    cls = {"ddpg": DDPG, "td3": TD3, "sac": SAC, "ppo": PPO, "a2c": A2C}[algo]
    try:
        return cls.load(path, device="cpu")
    except Exception as exc:  # anything SB3 raises: one line
        text = str(exc).strip()
        raise ValueError(f"{path}: expected a {algo} checkpoint SB3 can load, got {type(exc).__name__}"
                         f"{': ' + text.splitlines()[0][:120] if text else ''}") from None

