"""Turn a trained stable-baselines3 model into a policy file (and a flyable Policy).

The actor of each algorithm becomes a list of linear layers with activations:

- DDPG/TD3: ``actor.mu`` = Linear, ReLU, …, Linear, Tanh → output ``tanh``.
- SAC: ``actor.latent_pi`` + ``actor.mu``; the deterministic action is tanh(mu) → ``tanh``.
- PPO/A2C: ``mlp_extractor.policy_net`` + ``action_net``; the deterministic action is the
  mean, clipped to the action space by ``predict`` → ``clip``.

An SB3 checkpoint (``rlpilot export``) is read without SB3's ``load``, which unpickles the
cloudpickled (``:serialized:``) entries of its ``data`` and so runs whatever code they
carry: :func:`read_checkpoint` reads ``data`` as JSON text (only its plain fields are
used: the policy class's module, the spaces' shapes, the step count, policy_kwargs'
printed activation) and ``policy.pth`` with ``torch.load(weights_only=True)``;
:func:`checkpoint_layers` takes the actor's architecture from the weights' names and shapes.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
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
                extra: dict[str, Any] | None = None, part: dict[str, Any] | None = None) -> dict[str, Any]:
    """A policy file's meta: ``part`` (the model's own keys: its learning layer's
    ``meta_part``), algorithm, preset, the task (as JSON has it) and its hash, observation,
    the elevator action's limits ``limits_deg`` (limit, rate limit, dt), then ``extra``."""
    limit_deg, rate_deg_s, dt_s = limits_deg
    meta = {
        **(part or {}),
        "algo": algo,
        "preset": preset,
        "task": json.loads(json.dumps(task.to_dict())),
        "observation": task.observation.to_dict(),
        "action": {"mode": task.action_mode, "limit_deg": limit_deg,
                   "rate_limit_deg_s": rate_deg_s, "dt_s": dt_s},
    }
    meta["task_hash"] = hashlib.sha256(json.dumps(meta["task"], sort_keys=True).encode()).hexdigest()[:16]
    meta.update(extra or {})
    return meta


def train_meta(model: Any, task: TaskConfig, cfg: Any, aircraft: Any, command: str | None = None) -> dict[str, Any]:
    """The meta of a policy file of ``model`` trained with ``cfg`` (a TrainConfig) on ``task``,
    flying ``aircraft``'s actuators."""
    act = aircraft.actuator
    return policy_meta(task, cfg.algo, cfg.preset, (act.limit_deg, act.rate_limit_deg_s, aircraft.timing.dt_s),
                       {"train": cfg.to_dict(), "command": command or ""}, model.learning.meta_part(task, aircraft))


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


#: Largest ``policy.pth`` read (the state dict of actor and critics: the seed preset's is ~2 MB).
MAX_POLICY_BYTES = 64 << 20


def _checkpoint_members(path: str | Path, policy: bool) -> tuple[bytes, bytes | None]:
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"expected a stable-baselines3 checkpoint (.zip), got no file at {str(p)!r}")
    try:
        with zipfile.ZipFile(p) as z:
            names = set(z.namelist())
            if not {"data", "policy.pth"} <= names:
                raise ValueError(f"{p}: expected a stable-baselines3 checkpoint (a zip with data and policy.pth), "
                                 f"got a zip of {sorted(names)[:5]}"[:300])
            for name, cap in (("data", MAX_DATA_BYTES), ("policy.pth", MAX_POLICY_BYTES)):
                if z.getinfo(name).file_size > cap:
                    raise ValueError(f"{p}: expected SB3's {name} entry of at most {cap >> 20} MiB, got "
                                     f"{z.getinfo(name).file_size} bytes")
            return z.read("data"), (z.read("policy.pth") if policy else None)
    except (zipfile.BadZipFile, OSError, EOFError, RuntimeError) as exc:
        raise ValueError(f"{p}: expected a stable-baselines3 checkpoint (a zip archive), got a file that is not "
                         f"one ({str(exc).splitlines()[0][:80] if str(exc) else type(exc).__name__})") from None


def _data_of(p: Path, text: bytes) -> dict[str, Any]:
    try:
        data = json.loads(text)
    except (ValueError, UnicodeDecodeError, RecursionError):
        raise ValueError(f"{p}: expected SB3's data entry (JSON), got unreadable text") from None
    if not isinstance(data, dict):
        raise ValueError(f"{p}: expected SB3's data entry (a JSON object), got {type(data).__name__}")
    return data


def checkpoint_data(path: str | Path) -> dict[str, Any]:
    """The JSON ``data`` entry of the SB3 checkpoint at ``path``, read as text (nothing is
    unpickled). One-line ValueError for a file that is not an SB3 checkpoint."""
    return _data_of(Path(path), _checkpoint_members(path, policy=False)[0])


def read_checkpoint(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(``data``, the policy's state dict as float32 arrays) of an SB3 checkpoint: ``data``
    as JSON text, ``policy.pth`` with ``torch.load(weights_only=True)``; nothing in the
    checkpoint is run. One-line ValueError on any problem."""
    import torch

    p = Path(path)
    text, pth = _checkpoint_members(p, policy=True)
    data = _data_of(p, text)
    try:
        sd = torch.load(io.BytesIO(pth), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch's UnpicklingError (code refused), a bad archive: one line
        first = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else ""
        raise ValueError(f"{p}: expected policy.pth that torch.load(weights_only=True) reads, got "
                         f"{type(exc).__name__}{': ' + first if first else ''}") from None
    if not (isinstance(sd, dict) and all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in sd.items())):
        raise ValueError(f"{p}: expected policy.pth to hold a state dict (names to tensors), got {type(sd).__name__}")
    return data, {k: v.detach().cpu().numpy() for k, v in sd.items()}


#: The actor's hidden-layer activation stable-baselines3 builds when policy_kwargs name none.
SB3_ACTIVATION = {"ddpg": "relu", "td3": "relu", "sac": "relu", "ppo": "tanh", "a2c": "tanh"}
_TORCH_ACTIVATION = re.compile(r"<class 'torch\.nn\.modules\.activation\.(\w+)'>")


def checkpoint_activation(data: dict[str, Any], algo: str, configured: str | None = None) -> tuple[str, str]:
    """(activation, where it came from): ``configured`` (a run's config.json), else the
    printed ``activation_fn`` SB3 writes beside the serialised policy_kwargs (read as text,
    never unpickled), else SB3's default for ``algo``."""
    if configured is not None:
        return configured, "the run's config.json"
    pk = data.get("policy_kwargs")
    if isinstance(pk, dict) and "activation_fn" in pk:
        m = _TORCH_ACTIVATION.fullmatch(str(pk["activation_fn"]))
        name = {"ReLU": "relu", "Tanh": "tanh"}.get(m.group(1) if m else "")
        if name is None:
            raise ValueError(f"expected the checkpoint's activation_fn ReLU or Tanh, got {str(pk['activation_fn'])[:80]!r}")
        return name, "the checkpoint's policy_kwargs (its printed activation_fn)"
    return SB3_ACTIVATION[algo], f"stable-baselines3's default for {algo} (the checkpoint names none)"


def _linear(sd: dict[str, np.ndarray], prefix: str) -> tuple[np.ndarray, np.ndarray]:
    w, b = sd.get(prefix + "weight"), sd.get(prefix + "bias")
    if w is None or b is None or w.ndim != 2 or b.shape != (w.shape[0],):
        raise ValueError(f"expected a linear layer {prefix}weight/bias in the checkpoint, got "
                         f"{None if w is None else w.shape} / {None if b is None else b.shape}")
    return w, b


def _sequential(sd: dict[str, np.ndarray], prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """SB3's ``create_mlp`` under ``prefix``: Linear at 0, 2, 4, ... (an activation between)."""
    idx = set()
    for k in sd:
        if k.startswith(prefix):
            m = re.fullmatch(r"(\d+)\.(weight|bias)", k[len(prefix):])
            if m is None:
                raise ValueError(f"expected only linear layers under {prefix}, got {k!r:.80}")
            idx.add(int(m.group(1)))
    if sorted(idx) != list(range(0, 2 * len(idx), 2)):
        raise ValueError(f"expected SB3's MLP layout under {prefix} (linear layers 0, 2, 4, ...), got {sorted(idx)}")
    return [_linear(sd, f"{prefix}{i}.") for i in sorted(idx)]


def checkpoint_layers(sd: dict[str, np.ndarray], algo: str, which: str = "actor",
                      activation: str = "relu") -> tuple[list[tuple[np.ndarray, np.ndarray]], list[str], str]:
    """(weights, activations, output) of the deterministic actor in an SB3 state dict, the
    architecture read from the weights' names and shapes (as :func:`actor_layers` does on
    a live model)."""
    if algo in ("ddpg", "td3"):
        if which not in WHICH[:2]:
            raise ValueError(f"expected which in {WHICH[:2]}, got {which!r}")
        seq, out = _sequential(sd, f"{which}.mu."), "tanh"
    else:
        if which != "actor":
            raise ValueError(f"expected which actor for {algo} (only DDPG/TD3 keep a target actor), got {which!r}")
        hidden, last = (("actor.latent_pi.", "actor.mu.") if algo == "sac"
                        else ("mlp_extractor.policy_net.", "action_net."))
        known = {f"{last}weight", f"{last}bias", "actor.log_std.weight", "actor.log_std.bias"}
        odd = sorted(k for k in sd if k.startswith("actor.") and not k.startswith(hidden) and k not in known)
        if odd:
            raise ValueError(f"expected SB3's {algo} actor (an MLP and its mean layer), got {odd[0]!r:.80}")
        seq, out = _sequential(sd, hidden) + [_linear(sd, last)], "tanh" if algo == "sac" else "clip"
    if not seq:
        raise ValueError(f"expected the {which} of an SB3 {algo} checkpoint, got no layers")
    for i in range(1, len(seq)):
        if seq[i][0].shape[1] != seq[i - 1][0].shape[0]:
            raise ValueError(f"expected layer {i} to take layer {i - 1}'s {seq[i - 1][0].shape[0]} outputs, got "
                             f"weight {seq[i][0].shape}")
    bad = [a.dtype for wb in seq for a in wb if a.dtype != np.float32]
    if bad:
        raise ValueError(f"expected float32 weights in the checkpoint, got {bad[0]}")
    return [(w.copy(), b.copy()) for w, b in seq], [activation] * (len(seq) - 1) + ["none"], out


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
