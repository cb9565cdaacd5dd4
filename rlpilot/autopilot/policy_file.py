"""The policy file: an actor network plus everything needed to fly it.

Format (``NAME.safetensors``: a `safetensors <https://github.com/huggingface/safetensors>`_
file, JSON and raw numbers, nothing to unpickle; :mod:`rlpilot.autopilot.safetensors_file`)::

    header __metadata__ (strings):
      "format": "rlpilot-policy", "version": "1",
      "meta": "<JSON text>",            # layout, scaling, action, algorithm, figures, ...
      "sha256": "<hex>",                # over the meta text and every tensor's bytes
    tensors (float32): "0.weight" (out, in), "0.bias" (out,), "1.weight", ...

The actor is a plain MLP: ``layers`` in the meta lists each linear layer's activation
(``relu``/``tanh``/``none``) and ``output`` says how the last layer maps to [-1, 1]
(``tanh`` for DDPG/TD3/SAC, ``clip`` for PPO/A2C). Loading and the forward pass are
numpy (``safetensors.numpy``): the autopilot and ``rlpilot eval`` import neither torch nor
stable-baselines3 (``import torch`` alone costs about a second). The content hash is the
one the old ``.pt`` files carried, so a converted file (``rlpilot convert-policy OLD.pt``,
:mod:`rlpilot.autopilot.policy_convert`) carries its ``.pt``'s hash: the same bits.

Bounds, all checked before the weights are read (a hostile file costs what it weighs): the
file (regular, at most 16 MiB), the header (at most 256 KiB, 3 deep), the meta text (at
most :data:`MAX_META_CHARS` characters, nested at most :data:`MAX_META_DEPTH` deep), the
tensors (float32 only, shapes chaining the declared layers from the observation to the
action) and the network: at most ``MAX_LAYERS`` = 8 layers of at most ``MAX_WIDTH`` = 4096,
at most :data:`MAX_PARAMETERS` = 2,000,000 parameters and :data:`MAX_MACS` = 2,000,000
multiply-adds per decision (the shipped actors: 4.7k to 92k; a 16-layer, 2800-wide net is
125 M and 89 ms a decision). A ``.pt`` or an SB3 checkpoint is refused with the command
that turns it into a policy file.

The shipped policies are package data (``rlpilot/data/policies``): :func:`shipped_policy`.
A policy of a model with a throttle (``long_*`` layouts, a ``throttle`` block next to
``action``) flies behind :class:`LongPolicyController`, as in ``rlpilot/Longitudinal-v0``.
"""

from __future__ import annotations

import hashlib
import json
import math
import shlex
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from rlpilot import models
from rlpilot.autopilot.controllers import Measurement
from rlpilot.autopilot.limits import ActionSpec, ElevatorLimits, ThrottleLimits
from rlpilot.autopilot.observation import (LongObservationSpec, LongObserver, ObservationSpec, Observer,
                                           flies_long, spec_class)
from rlpilot.autopilot import safetensors_file as st
from rlpilot.autopilot.trim_table import trim_table
from rlpilot.autopilot.policy_meta import ACTION_DIMS, MAX_WIDTH, check_meta, model_of, parse_meta
from rlpilot.sim.actuator import IDEAL_RATE_LIMIT_DEG_S, is_ideal_rate

FORMAT = "rlpilot-policy"
VERSION = "1"
SUFFIX = ".safetensors"
#: Largest meta text [characters], and its deepest nesting (the shipped ones: 4 KB, 4 deep).
MAX_META_CHARS = 64 << 10
MAX_META_DEPTH = 12
#: Largest network flown: parameters (weights and biases) and multiply-adds per decision.
MAX_PARAMETERS = 2_000_000
MAX_MACS = 2_000_000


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


def write_policy_file(path: str | Path, meta_text: str, tensors: dict[str, np.ndarray]) -> str:
    """Write a policy file of this meta text and these tensors (float32); returns its
    content hash. ``path`` must end in ``.safetensors`` (ValueError otherwise)."""
    p = Path(path)
    if p.suffix != SUFFIX:
        raise ValueError(f"expected a policy file name ending in {SUFFIX}, got {str(p)!r}")
    arrays = {k: np.asarray(v, dtype=np.float32) for k, v in tensors.items()}
    digest = content_hash(meta_text, arrays)
    st.write(p, arrays, {"format": FORMAT, "version": VERSION, "meta": meta_text, "sha256": digest})
    return digest


def save_policy(path: str | Path, weights: list[tuple[np.ndarray, np.ndarray]],
                activations: list[str], output: str, meta: dict[str, Any]) -> str:
    """Write a policy file (``NAME.safetensors``); returns its content hash."""
    if len(weights) != len(activations):
        raise ValueError(f"expected one activation per layer ({len(weights)}), got {len(activations)}")
    meta = dict(meta)
    meta["layers"] = list(activations)
    meta["output"] = output
    tensors: dict[str, np.ndarray] = {}
    for i, (w, b) in enumerate(weights):
        tensors[f"{i}.weight"] = np.asarray(w, dtype=np.float32)
        tensors[f"{i}.bias"] = np.asarray(b, dtype=np.float32)
    return write_policy_file(path, json.dumps(meta, sort_keys=True), tensors)


def _foreign(p: Path, exc: st.ForeignFile) -> PolicyFileError:
    name = str(p)
    if exc.kind == "sb3":
        out = (name[:-4] if name.endswith(".zip") else name) + SUFFIX
        why = f"{exc}: run `rlpilot export {shlex.quote(name)} --out {shlex.quote(out)}` first"
    elif exc.kind in ("torch", "pickle"):
        why = (f"{exc}, the old policy format: convert it once with `rlpilot convert-policy {shlex.quote(name)}` "
               f"(writes {p.with_suffix(SUFFIX).name})")
    else:
        why = str(exc)
    return PolicyFileError(f"{p}: expected an rlpilot policy file ({SUFFIX}); {why}")


def load_policy(path: str | Path, expect_obs: ObservationSpec | None = None,
                expect_limits: ElevatorLimits | None = None, expect_model: str | None = None) -> Policy:
    """Load and verify a policy file; any problem is a :class:`PolicyFileError` (one line).

    Checks, in order, before the weights are read: the file and its header (the bounds of
    :mod:`rlpilot.autopilot.safetensors_file`), the format, the meta (size, depth, every
    value typed and in range), the tensors' shapes against the layers and the network's
    size and cost (:data:`MAX_PARAMETERS`, :data:`MAX_MACS`); then reads the weights and
    checks the content hash and that every weight is finite. ``expect_obs`` and
    ``expect_limits``, when given, must equal the policy's (the error shows both sides).
    ``expect_model`` (``pitch`` or ``longitudinal``), when given, refuses a policy of the
    other model (a file without ``model`` is a pitch policy)."""
    p = Path(path)
    try:
        with st.open_bounded(p) as (f, size):
            h = st.read_header(f, size)
            meta_text, digest = _check_metadata(p, h.metadata)
            meta, model, obs = _meta_of(p, meta_text)
            if expect_model is not None and model != expect_model:
                raise PolicyFileError(f"{p}: expected a {expect_model} policy, got a {model} policy")
            _check_network(p, {k: t.shape for k, t in h.tensors.items()}, meta["layers"], obs.size, model)
            tensors = st.read_tensors(f, h)
    except FileNotFoundError:
        raise PolicyFileError(f"expected a policy file, got no file at {str(p)!r}") from None
    except IsADirectoryError:
        raise PolicyFileError(f"expected a policy file, got no file at {str(p)!r} (a directory)") from None
    except OSError as exc:
        raise PolicyFileError(f"{p}: cannot read the policy file ({exc.strerror or type(exc).__name__})") from None
    except st.ForeignFile as exc:
        raise _foreign(p, exc) from None
    except st.ContainerError as exc:
        raise PolicyFileError(f"{p}: expected an rlpilot policy file ({SUFFIX}); {exc}") from None
    actual = content_hash(meta_text, tensors)
    if actual != digest:
        raise PolicyFileError(f"{p}: content hash mismatch: file says {digest[:12]}, content is {actual[:12]}")
    for name, arr in sorted(tensors.items()):
        bad = int(arr.size - np.count_nonzero(np.isfinite(arr)))
        if bad:
            raise PolicyFileError(f"{p}: tensor {name!r:.40}: expected finite weights, got {bad} "
                                  f"NaN or infinite value(s) of {arr.size}")
    activations, output = list(meta["layers"]), meta["output"]
    weights = [(tensors[f"{i}.weight"], tensors[f"{i}.bias"]) for i in range(len(activations))]
    if expect_obs is not None and expect_obs != obs:
        raise PolicyFileError(f"{p}: observation mismatch: env has {expect_obs.to_dict()}, "
                              f"policy has {obs.to_dict()}")
    policy = Policy(weights, activations, output, meta, digest)
    if expect_limits is not None and not same_limits(expect_limits, policy.limits):
        hint = (" (trained on the ideal elevator, task servo 'ideal': it flies only where the servo has "
                "no rate limit, e.g. rlpilot eval --servo ideal)") if policy.servo == "ideal" else ""
        raise PolicyFileError(f"{p}: elevator limits mismatch: autopilot has {_show_limits(expect_limits)}; "
                              f"policy has {_show_limits(policy.limits)}{hint}")
    return policy


def _check_metadata(p: Path, md: dict[str, str]) -> tuple[str, str]:
    """The header's metadata: format, version, meta text (bounded) and hash."""
    if md.get("format") != FORMAT:
        raise PolicyFileError(f"{p}: expected format {FORMAT!r}, got {md.get('format')!r:.60}")
    if md.get("version") != VERSION:
        raise PolicyFileError(f"{p}: expected policy format version {VERSION!r}, got {md.get('version')!r:.40}")
    known = {"format", "version", "meta", "sha256"}
    if set(md) != known:
        odd = sorted(set(md) ^ known)[0]
        raise PolicyFileError(f"{p}: expected the metadata keys {', '.join(sorted(known))}, got "
                              f"{', '.join(sorted(md))[:120]} ({odd!r:.40})")
    text = md["meta"]
    if len(text) > MAX_META_CHARS:
        raise PolicyFileError(f"{p}: meta: expected at most {MAX_META_CHARS} characters (MAX_META_CHARS), "
                              f"got {len(text)}")
    depth = st.json_depth(text)
    if depth > MAX_META_DEPTH:
        raise PolicyFileError(f"{p}: meta: expected JSON nested at most {MAX_META_DEPTH} deep (MAX_META_DEPTH), "
                              f"got {depth}")
    return text, md["sha256"]


def _meta_of(p: Path, meta_text: str) -> tuple[dict[str, Any], str, ObservationSpec | LongObservationSpec]:
    try:
        meta = parse_meta(meta_text)
        check_meta(meta)
        model = model_of(meta)
        obs = spec_class(models.get(model)).from_dict(meta["observation"])
    except ValueError as exc:  # MetaError, or the spec's own checks
        raise PolicyFileError(f"{p}: {exc}") from None
    return meta, model, obs


def _check_network(p: Path, shapes: dict[str, tuple[int, ...]], layers: list[str], in_dim: int, model: str) -> None:
    """The tensors chain the layers from the observation to the action, nothing else; the
    network within :data:`MAX_PARAMETERS` and :data:`MAX_MACS`."""
    params = macs = 0
    for i in range(len(layers)):
        w, b = shapes.get(f"{i}.weight"), shapes.get(f"{i}.bias")
        if w is None or b is None or len(w) != 2 or b != (w[0],) or w[1] != in_dim or not 1 <= w[0] <= MAX_WIDTH:
            raise PolicyFileError(
                f"{p}: layer {i}: expected weight (1..{MAX_WIDTH}, {in_dim}) and matching bias, got "
                f"{w} / {b}")
        params += w[0] * w[1] + w[0]
        macs += w[0] * w[1]
        in_dim = w[0]
    if in_dim != ACTION_DIMS[model]:
        raise PolicyFileError(f"{p}: expected a {ACTION_DIMS[model]}-dimensional action ({model}), got {in_dim}")
    extra = sorted(set(shapes) - {f"{i}.{k}" for i in range(len(layers)) for k in ("weight", "bias")})
    if extra:
        raise PolicyFileError(f"{p}: expected one weight and bias per layer, got an extra tensor {extra[0]!r:.40}")
    if params > MAX_PARAMETERS or macs > MAX_MACS:
        raise PolicyFileError(f"{p}: expected a network of at most {MAX_PARAMETERS:,} parameters (MAX_PARAMETERS) and "
                              f"{MAX_MACS:,} multiply-adds per decision (MAX_MACS), got {params:,} parameters and "
                              f"{macs:,} multiply-adds ({len(layers)} layers); not read")


def same_limits(a: ElevatorLimits, b: ElevatorLimits) -> bool:
    return all(math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12) for x, y in
               ((a.limit_rad, b.limit_rad), (a.rate_limit_rad_s, b.rate_limit_rad_s), (a.dt_s, b.dt_s)))


def _show_limits(lim: ElevatorLimits) -> str:
    rate = math.degrees(lim.rate_limit_rad_s)
    return (f"±{math.degrees(lim.limit_rad):g}°, {'no rate limit' if is_ideal_rate(rate) else f'{rate:g}°/s'}, "
            f"dt {lim.dt_s:g} s")


def shipped_policies() -> list[str]:
    """Names of the policies shipped inside the package (``rlpilot/data/policies``)."""
    root = resources.files("rlpilot") / "data" / "policies"
    return sorted(e.name for e in root.iterdir() if e.name.endswith(SUFFIX) and e.is_file())


def shipped_policy(name: str = "ddpg.safetensors") -> Path:
    """The path of a policy shipped inside the package (package data, so an installed
    wheel has it too): ``ddpg.safetensors`` (the default, flown by ``rlpilot autopilot``)
    or ``ddpg_seed.safetensors`` (the thesis' agent)."""
    names = shipped_policies()
    if name not in names:
        raise PolicyFileError(f"expected a shipped policy in {', '.join(names)}, got {name!r:.60}")
    return Path(str(resources.files("rlpilot") / "data" / "policies" / name))


#: The shipped longitudinal policy's file name (``rlpilot autopilot/demo --model longitudinal``).
LONG_POLICY_NAME = "ddpg_longitudinal.safetensors"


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


def long_obs_spec(policy: Policy) -> LongObservationSpec:
    return LongObservationSpec.from_dict(policy.meta["observation"])


def long_limits(policy: Policy) -> tuple[ElevatorLimits, ThrottleLimits]:
    """(elevator limits, throttle limits) the longitudinal policy was trained behind."""
    a, t = policy.meta["action"], policy.meta["throttle"]
    return (ElevatorLimits.from_degrees(a["limit_deg"], a["rate_limit_deg_s"], a["dt_s"]),
            ThrottleLimits(t["low"], t["high"], t["rate_limit_per_s"], t["dt_s"]))


def load_long_policy(path: str | Path) -> Policy:
    """:func:`load_policy` expecting a policy of the model with a throttle (the longitudinal one)."""
    (model,) = [m.name for m in models.all_models("flight") if flies_long(m)]
    return load_policy(path, expect_model=model)


class LongPolicyController:
    """Flies a longitudinal :class:`Policy`: ``command(m, previous) -> (elevator, throttle)``
    (the observer with the nominal trim table of ``cfg``, default the shipped aircraft)."""

    def __init__(self, policy: Policy, cfg: Any = None):
        model = policy.meta.get("model", models.DEFAULT)
        if not (model in models.names("flight") and flies_long(models.get(model))):
            raise ValueError(f"expected a longitudinal policy, got model {model!r:.40}")
        self.policy = policy
        self.name = f"policy:{policy.meta.get('algo', '?')}/{policy.meta.get('preset', '?')}"
        self.elevator_limits, self.throttle_limits = long_limits(policy)
        self.action = ActionSpec(policy.meta["action"]["mode"])
        self.observer = LongObserver(long_obs_spec(policy), trim_table(cfg), self.elevator_limits.dt_s)
        self.last_raw: tuple[float, float] = (0.0, 0.0)

    def reset(self) -> None:
        self.observer.reset()
        self.last_raw = (0.0, 0.0)

    def command(self, m: Measurement, previous: tuple[float, float]) -> tuple[float, float]:
        pe, pt = previous
        obs = self.observer.observe(m.theta_rad, m.q_rad_s, m.airspeed_m_s, m.theta_goal_rad,
                                    m.airspeed_goal_m_s, pe, pt, m.alpha_rad)
        a = self.policy.act(obs)
        ae, at = float(a[0]), float(a[1])
        self.last_raw = (ae, at)
        if not (math.isfinite(ae) and math.isfinite(at)):
            return ae, at
        return (float(self.action.to_command(ae, pe, self.elevator_limits)),
                float(self.action.to_throttle(at, pt, self.throttle_limits)))
