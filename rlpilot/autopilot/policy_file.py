"""The policy file: an actor network plus everything needed to fly it.

Format (``.pt``, written with ``torch.save``, read with ``torch.load(weights_only=True)``,
so loading never unpickles code)::

    {
      "format": "rlpilot-policy", "version": 1,
      "meta": "<JSON text>",            # layout, scaling, action, algorithm, figures, ...
      "tensors": {"0.weight": Tensor, "0.bias": Tensor, ...},
      "sha256": "<hex>",                # over the meta text and every tensor's bytes
    }

The actor is a plain MLP: ``layers`` in the meta lists each linear layer's activation
(``relu``/``tanh``/``none``) and ``output`` says how the last layer maps to [-1, 1]
(``tanh`` for DDPG/TD3/SAC, ``clip`` for PPO/A2C). The forward pass is numpy: the
autopilot and ``rlpilot eval`` need neither torch's autograd nor stable-baselines3.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rlpilot.autopilot.controllers import Measurement
from rlpilot.autopilot.limits import ActionSpec, ElevatorLimits
from rlpilot.autopilot.observation import ObservationSpec, Observer

FORMAT = "rlpilot-policy"
VERSION = 1
ACTIVATIONS = ("relu", "tanh", "none")
OUTPUTS = ("tanh", "clip")


class PolicyFileError(ValueError):
    """A policy file that cannot be flown; the message is one line saying why."""


@dataclass
class Policy:
    """A loaded actor: ``act(obs) -> action in [-1, 1]`` (numpy), and its metadata."""

    weights: list[tuple[np.ndarray, np.ndarray]]
    activations: list[str]
    output: str
    meta: dict[str, Any]
    sha256: str

    @property
    def obs_spec(self) -> ObservationSpec:
        return ObservationSpec.from_dict(self.meta["observation"])

    @property
    def action_spec(self) -> ActionSpec:
        return ActionSpec(self.meta["action"]["mode"])

    @property
    def limits(self) -> ElevatorLimits:
        a = self.meta["action"]
        return ElevatorLimits.from_degrees(a["limit_deg"], a["rate_limit_deg_s"], a["dt_s"])

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action(s) for one observation (d,) or a batch (n, d)."""
        x = np.asarray(obs, dtype=np.float32)
        for (w, b), act in zip(self.weights, self.activations):
            x = x @ w.T + b
            if act == "relu":
                x = np.maximum(x, 0.0)
            elif act == "tanh":
                x = np.tanh(x)
        if self.output == "tanh":
            return np.tanh(x)
        return np.clip(x, -1.0, 1.0)


def _digest(meta_text: str, tensors: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256(meta_text.encode("utf-8"))
    for name in sorted(tensors):
        arr = np.ascontiguousarray(tensors[name], dtype=np.float32)
        h.update(name.encode("utf-8"))
        h.update(str(arr.shape).encode("ascii"))
        h.update(arr.tobytes())
    return h.hexdigest()


def save_policy(path: str | Path, weights: list[tuple[np.ndarray, np.ndarray]],
                activations: list[str], output: str, meta: dict[str, Any]) -> str:
    """Write a policy file; returns its content hash."""
    import torch

    if len(weights) != len(activations):
        raise ValueError(f"expected one activation per layer ({len(weights)}), got {len(activations)}")
    meta = dict(meta)
    meta["layers"] = list(activations)
    meta["output"] = output
    meta_text = json.dumps(meta, sort_keys=True)
    tensors: dict[str, np.ndarray] = {}
    for i, (w, b) in enumerate(weights):
        tensors[f"{i}.weight"] = np.asarray(w, dtype=np.float32)
        tensors[f"{i}.bias"] = np.asarray(b, dtype=np.float32)
    digest = _digest(meta_text, tensors)
    blob = {
        "format": FORMAT,
        "version": VERSION,
        "meta": meta_text,
        "tensors": {k: torch.from_numpy(v.copy()) for k, v in tensors.items()},
        "sha256": digest,
    }
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".tmp")
    torch.save(blob, tmp)
    tmp.replace(p)
    return digest


def load_policy(path: str | Path, expect_obs: ObservationSpec | None = None) -> Policy:
    """Load and verify a policy file; any problem is a :class:`PolicyFileError` (one line)."""
    import torch

    p = Path(path)
    if not p.is_file():
        raise PolicyFileError(f"expected a policy file, got no file at {str(p)!r}")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise PolicyFileError(f"{p}: cannot read the policy file ({exc.strerror})") from None
    if not raw.startswith(b"PK\x03\x04"):
        raise PolicyFileError(f"{p}: expected an rlpilot policy file (a torch zip archive), "
                              f"got {len(raw)} bytes that are not one")
    try:
        blob = torch.load(io.BytesIO(raw), weights_only=True, map_location="cpu")
    except (RuntimeError, EOFError, OSError, ValueError, zipfile.BadZipFile, KeyError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        first = first.split(". ")[0].rstrip(".")  # torch's first sentence, not a cut word
        raise PolicyFileError(
            f"{p}: expected an rlpilot policy file, got an unreadable (corrupt or truncated) "
            f"torch archive ({first[:100]})") from None
    except Exception as exc:  # the weights-only unpickler refuses code objects etc.
        name = type(exc).__name__
        raise PolicyFileError(f"{p}: expected only tensors and plain data, got objects the "
                              f"weights-only loader refuses ({name}); not loaded") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise PolicyFileError(f"{p}: expected format {FORMAT!r}, got {got!r}")
    if blob.get("version") != VERSION:
        raise PolicyFileError(f"{p}: expected policy format version {VERSION}, got {blob.get('version')!r}")
    meta_text, tensors_t, digest = blob.get("meta"), blob.get("tensors"), blob.get("sha256")
    if not isinstance(meta_text, str) or not isinstance(tensors_t, dict) or not isinstance(digest, str):
        raise PolicyFileError(f"{p}: expected meta, tensors and sha256 entries, got {sorted(blob)}")
    try:
        tensors = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in tensors_t.items()}
    except AttributeError:
        raise PolicyFileError(f"{p}: expected tensors, got non-tensor entries") from None
    actual = _digest(meta_text, tensors)
    if actual != digest:
        raise PolicyFileError(f"{p}: content hash mismatch: file says {digest[:12]}, content is {actual[:12]}")
    try:
        meta = json.loads(meta_text)
        activations = list(meta["layers"])
        output = meta["output"]
        obs = ObservationSpec.from_dict(meta["observation"])
        ActionSpec(meta["action"]["mode"])
    except (ValueError, KeyError, TypeError) as exc:
        raise PolicyFileError(f"{p}: metadata incomplete or invalid ({exc})") from None
    if output not in OUTPUTS or any(a not in ACTIVATIONS for a in activations):
        raise PolicyFileError(f"{p}: expected activations in {ACTIVATIONS} and output in {OUTPUTS}, "
                              f"got {activations} / {output!r}")
    weights = []
    in_dim = obs.size
    for i in range(len(activations)):
        w, b = tensors.get(f"{i}.weight"), tensors.get(f"{i}.bias")
        if w is None or b is None or w.ndim != 2 or b.shape != (w.shape[0],) or w.shape[1] != in_dim:
            raise PolicyFileError(
                f"{p}: layer {i}: expected weight (?, {in_dim}) and matching bias, got "
                f"{None if w is None else tuple(w.shape)} / {None if b is None else tuple(b.shape)}")
        weights.append((w, b))
        in_dim = w.shape[0]
    if in_dim != 1:
        raise PolicyFileError(f"{p}: expected a 1-dimensional action, got {in_dim}")
    if expect_obs is not None and expect_obs != obs:
        raise PolicyFileError(f"{p}: observation mismatch: env has {expect_obs.to_dict()}, "
                              f"policy has {obs.to_dict()}")
    return Policy(weights, activations, output, meta, digest)


class PolicyController:
    """Flies a :class:`Policy`: the same observer and action scaling as training."""

    def __init__(self, policy: Policy, dt_s: float | None = None):
        self.policy = policy
        self.name = f"policy:{policy.meta.get('algo', '?')}/{policy.meta.get('preset', '?')}"
        self.limits = policy.limits
        self.action = policy.action_spec
        self.observer = Observer(policy.obs_spec, dt_s or self.limits.dt_s)
        self.last_raw = 0.0

    def reset(self) -> None:
        self.observer.reset()
        self.last_raw = 0.0

    def command(self, m: Measurement, previous_command_rad: float) -> float:
        obs = self.observer.observe(m.theta_rad, m.q_rad_s, m.theta_goal_rad, previous_command_rad)
        a = float(self.policy.act(obs)[0])
        self.last_raw = a
        if not math.isfinite(a):
            return a
        return float(self.action.to_command(a, previous_command_rad, self.limits))
