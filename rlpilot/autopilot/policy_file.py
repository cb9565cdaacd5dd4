"""The policy file: an actor network plus everything needed to fly it.

Format (``.pt``, written with ``torch.save``; read without torch by an allow-list
unpickler, :mod:`rlpilot.autopilot.torch_archive`, and also readable by
``torch.load(weights_only=True)``; loading never unpickles code)::

    {
      "format": "rlpilot-policy", "version": 1,
      "meta": "<JSON text>",            # layout, scaling, action, algorithm, figures, ...
      "tensors": {"0.weight": Tensor, "0.bias": Tensor, ...},
      "sha256": "<hex>",                # over the meta text and every tensor's bytes
    }

The actor is a plain MLP: ``layers`` in the meta lists each linear layer's activation
(``relu``/``tanh``/``none``) and ``output`` says how the last layer maps to [-1, 1]
(``tanh`` for DDPG/TD3/SAC, ``clip`` for PPO/A2C). Loading and the forward pass are
numpy: the autopilot and ``rlpilot eval`` import neither torch nor stable-baselines3
(``import torch`` alone costs about a second; the flight computer starts faster).
Writing (:func:`save_policy`) uses torch, which training has anyway.

The shipped policies are package data (``rlpilot/data/policies``): :func:`shipped_policy`.
"""

from __future__ import annotations

import hashlib
import json
import math
import stat
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from rlpilot.autopilot.controllers import Measurement
from rlpilot.autopilot.limits import ActionSpec, ElevatorLimits
from rlpilot.autopilot.observation import LongObservationSpec, ObservationSpec, Observer
from rlpilot.autopilot.policy_meta import (ACTION_DIMS, ACTIVATIONS, MAX_WIDTH, OUTPUTS, check_meta,
                                           model_of, parse_meta)
from rlpilot.autopilot.torch_archive import MAX_FILE_BYTES, ArchiveError, Tensor, read_torch_archive
from rlpilot.sim.actuator import IDEAL_RATE_LIMIT_DEG_S, is_ideal_rate

FORMAT = "rlpilot-policy"
VERSION = 1
__all__ = ["ACTIVATIONS", "OUTPUTS", "Policy", "PolicyController", "PolicyFileError", "load_policy",
           "content_hash", "save_policy", "shipped_long_policy", "shipped_policy", "shipped_policies"]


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
    def servo(self) -> str:
        """The elevator servo it was trained on: ``real`` (the aircraft's; a file that does
        not say) or ``ideal`` (no rate limit, no lag: rlpilot.sim.actuator)."""
        return str(self.meta.get("task", {}).get("servo", "real"))

    @property
    def limits(self) -> ElevatorLimits:
        """The command limits it was trained behind: the action block's; on the ideal servo
        with no rate limit in effect, whatever rate the block names (the trainer writes the
        aircraft's)."""
        a = self.meta["action"]
        rate = IDEAL_RATE_LIMIT_DEG_S if self.servo == "ideal" else a["rate_limit_deg_s"]
        return ElevatorLimits.from_degrees(a["limit_deg"], rate, a["dt_s"])

    @property
    def goal_range_deg(self) -> tuple[float, float] | None:
        """The pitch goals [deg] (low, high) the policy was trained on, or None if the file
        does not say (a checked ``[low, high]`` with low < high, each within ±90°)."""
        g = self.meta.get("task", {}).get("goal_range_deg")
        return None if g is None else (float(g[0]), float(g[1]))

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


def content_hash(meta_text: str, tensors: dict[str, np.ndarray]) -> str:
    """The sha256 a policy file carries: over the meta text and every tensor's name, shape
    and float32 bytes, in name order."""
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
    digest = content_hash(meta_text, tensors)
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


def load_policy(path: str | Path, expect_obs: ObservationSpec | None = None,
                expect_limits: ElevatorLimits | None = None, expect_model: str | None = None) -> Policy:
    """Load and verify a policy file; any problem is a :class:`PolicyFileError` (one line).

    Reads the torch archive without torch (:mod:`rlpilot.autopilot.torch_archive`: size
    caps on disk and decompressed, an allow-list unpickler), checks the content hash, that
    every weight is finite and every meta value typed and in range. ``expect_obs`` and
    ``expect_limits``, when given, must equal the policy's (the error shows both sides).
    ``expect_model`` (``pitch`` or ``longitudinal``), when given, refuses a policy of the
    other model (a file without ``model`` is a pitch policy)."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        st = None
    if st is None or not stat.S_ISREG(st.st_mode):
        raise PolicyFileError(f"expected a policy file, got no file at {str(p)!r}")
    if st.st_size > MAX_FILE_BYTES:
        raise PolicyFileError(f"{p}: expected a policy file of at most {MAX_FILE_BYTES >> 20} MiB, "
                              f"got {st.st_size} bytes; not read")
    try:
        with open(p, "rb") as f:
            blob = read_torch_archive(f)
    except OSError as exc:
        raise PolicyFileError(f"{p}: cannot read the policy file ({exc.strerror})") from None
    except ArchiveError as exc:
        raise PolicyFileError(f"{p}: expected an rlpilot policy file; {exc}") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise PolicyFileError(f"{p}: expected format {FORMAT!r}, got {got!r:.60}")
    if blob.get("version") != VERSION:
        raise PolicyFileError(f"{p}: expected policy format version {VERSION}, got {blob.get('version')!r:.40}")
    meta_text, tensors_t, digest = blob.get("meta"), blob.get("tensors"), blob.get("sha256")
    if not isinstance(meta_text, str) or not isinstance(tensors_t, dict) or not isinstance(digest, str):
        raise PolicyFileError(f"{p}: expected meta, tensors and sha256 entries, got {sorted(map(str, blob))}"[:300])
    tensors: dict[str, np.ndarray] = {}
    for name, t in tensors_t.items():
        if not isinstance(name, str) or not isinstance(t, Tensor):
            raise PolicyFileError(f"{p}: expected tensors named by strings, got {name!r:.40}: "
                                  f"{type(t).__name__}")
        tensors[name] = t.array
    actual = content_hash(meta_text, tensors)
    if actual != digest:
        raise PolicyFileError(f"{p}: content hash mismatch: file says {digest[:12]}, content is {actual[:12]}")
    for name, arr in sorted(tensors.items()):
        bad = int(arr.size - np.count_nonzero(np.isfinite(arr)))
        if bad:
            raise PolicyFileError(f"{p}: tensor {name!r:.40}: expected finite weights, got {bad} "
                                  f"NaN or infinite value(s) of {arr.size}")
    try:
        meta = parse_meta(meta_text)
        check_meta(meta)
        model = model_of(meta)
        obs = (LongObservationSpec if model == "longitudinal" else ObservationSpec).from_dict(meta["observation"])
    except ValueError as exc:  # MetaError, or the spec's own checks
        raise PolicyFileError(f"{p}: {exc}") from None
    if expect_model is not None and model != expect_model:
        raise PolicyFileError(f"{p}: expected a {expect_model} policy, got a {model} policy")
    activations, output = list(meta["layers"]), meta["output"]
    weights = []
    in_dim = obs.size
    for i in range(len(activations)):
        w, b = tensors.get(f"{i}.weight"), tensors.get(f"{i}.bias")
        if w is None or b is None or w.ndim != 2 or b.shape != (w.shape[0],) or w.shape[1] != in_dim \
                or not 1 <= w.shape[0] <= MAX_WIDTH:
            raise PolicyFileError(
                f"{p}: layer {i}: expected weight (?, {in_dim}) and matching bias, got "
                f"{None if w is None else tuple(w.shape)} / {None if b is None else tuple(b.shape)}")
        weights.append((w, b))
        in_dim = w.shape[0]
    if in_dim != ACTION_DIMS[model]:
        raise PolicyFileError(f"{p}: expected a {ACTION_DIMS[model]}-dimensional action ({model}), got {in_dim}")
    extra = sorted(set(tensors) - {f"{i}.{k}" for i in range(len(weights)) for k in ("weight", "bias")})
    if extra:
        raise PolicyFileError(f"{p}: expected one weight and bias per layer, got an extra tensor {extra[0]!r:.40}")
    if expect_obs is not None and expect_obs != obs:
        raise PolicyFileError(f"{p}: observation mismatch: env has {expect_obs.to_dict()}, "
                              f"policy has {obs.to_dict()}")
    policy = Policy(weights, activations, output, meta, digest)
    if expect_limits is not None and not _same_limits(expect_limits, policy.limits):
        hint = (" (trained on the ideal elevator, task servo 'ideal': it flies only where the servo has "
                "no rate limit, e.g. rlpilot eval --servo ideal)") if policy.servo == "ideal" else ""
        raise PolicyFileError(f"{p}: elevator limits mismatch: autopilot has {_show_limits(expect_limits)}; "
                              f"policy has {_show_limits(policy.limits)}{hint}")
    return policy


def _same_limits(a: ElevatorLimits, b: ElevatorLimits) -> bool:
    return all(math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12) for x, y in
               ((a.limit_rad, b.limit_rad), (a.rate_limit_rad_s, b.rate_limit_rad_s), (a.dt_s, b.dt_s)))


def _show_limits(lim: ElevatorLimits) -> str:
    rate = math.degrees(lim.rate_limit_rad_s)
    return (f"±{math.degrees(lim.limit_rad):g}°, {'no rate limit' if is_ideal_rate(rate) else f'{rate:g}°/s'}, "
            f"dt {lim.dt_s:g} s")


def shipped_policies() -> list[str]:
    """Names of the policies shipped inside the package (``rlpilot/data/policies``)."""
    root = resources.files("rlpilot") / "data" / "policies"
    return sorted(e.name for e in root.iterdir() if e.name.endswith(".pt") and e.is_file())


def shipped_policy(name: str = "ddpg.pt") -> Path:
    """The path of a policy shipped inside the package (package data, so an installed
    wheel has it too): ``ddpg.pt`` (the default, flown by ``rlpilot autopilot``) or
    ``ddpg_seed.pt`` (the thesis' agent)."""
    names = shipped_policies()
    if name not in names:
        raise PolicyFileError(f"expected a shipped policy in {', '.join(names)}, got {name!r:.60}")
    return Path(str(resources.files("rlpilot") / "data" / "policies" / name))


#: The shipped longitudinal policy's file name (``rlpilot autopilot/demo --model longitudinal``).
LONG_POLICY_NAME = "ddpg_longitudinal.pt"


def shipped_long_policy() -> Path | None:
    """The shipped longitudinal policy (:data:`LONG_POLICY_NAME`), None where this
    installation has none (the longitudinal LQR flies instead, with a note)."""
    return shipped_policy(LONG_POLICY_NAME) if LONG_POLICY_NAME in shipped_policies() else None


class PolicyController:
    """Flies a :class:`Policy`: the same observer and action scaling as training."""

    def __init__(self, policy: Policy, dt_s: float | None = None):
        self.policy = policy
        self.name = f"policy:{policy.meta.get('algo', '?')}/{policy.meta.get('preset', '?')}"
        self.limits = policy.limits
        self.action = policy.action_spec
        self.observer = Observer(policy.obs_spec, dt_s or self.limits.dt_s)
        self.last_raw = 0.0
        self.last_obs: np.ndarray | None = None  # the last observation (the observer's new array)

    def reset(self) -> None:
        self.observer.reset()
        self.last_raw = 0.0
        self.last_obs = None

    def command(self, m: Measurement, previous_command_rad: float) -> float:
        obs = self.observer.observe(m.theta_rad, m.q_rad_s, m.theta_goal_rad, previous_command_rad)
        self.last_obs = obs
        a = float(self.policy.act(obs)[0])
        self.last_raw = a
        if not math.isfinite(a):
            return a
        return float(self.action.to_command(a, previous_command_rad, self.limits))
