"""Hyper-parameter files in rl-zoo3's format (``rlpilot train --hyperparams FILE``).

One top-level key per environment id, its values the hyper-parameters::

    rlpilot/Pitch-v0:
      algo: ddpg
      policy: MlpPolicy
      n_timesteps: 200000
      learning_rate: 0.001
      noise_type: normal
      noise_std: 0.2
      policy_kwargs: "dict(net_arch=dict(pi=[64, 64], qf=[256, 256]))"
      env_kwargs: {goal_range_deg: [-10, 10]}
      caps_lambda_t: 0.5

rl-zoo3's names where it has one (``n_timesteps``, ``noise_std``, ``policy_kwargs`` ...),
:class:`~rlpilot.rl.train_config.TrainConfig`'s field names for the rest; ``algo`` is
rlpilot's (rl-zoo3 names the file after the algorithm: a file named ``ddpg.yml`` holds DDPG
hyper-parameters too). ``learning_rate: lin_0.001`` is rl-zoo3's linear decay to 0.
``policy_kwargs`` is parsed with :mod:`ast`: literals and ``dict(...)`` only, never run.
``env_kwargs`` are task options (the model's task, rlpilot/models/<name>/learning.py) over the task preset. Every
problem is a one-line :class:`ValueError`. The file is read only if it is a regular file of
at most 1 MiB, as YAML without aliases (:func:`~rlpilot.rl.task_options.load_yaml`: a
400-byte alias bomb is refused, not expanded), and messages show untrusted values cut
before they are formatted (:func:`~rlpilot.errors.bounded_repr`).
"""

from __future__ import annotations

import ast
import dataclasses
import json
import re
from pathlib import Path
from typing import Any

from rlpilot import models
from rlpilot.errors import bounded_repr, read_small_file, write_atomic
from rlpilot.rl.task_options import load_yaml, normalise_env_kwargs, plain_value, task_presets
from rlpilot.rl.train_config import ALGOS, TrainConfig, trainable_models

#: model name -> its env id (the registry's ``Model.env_id``; back: ``models.by_env_id``)
ENV_IDS = {m.name: m.env_id for m in map(models.get, trainable_models())}
MAX_FILE_BYTES = 1 << 20

ALL = ALGOS
OFF = ("ddpg", "td3", "sac")
NOISY = ("ddpg", "td3")
ON = ("ppo", "a2c")

#: file key -> (TrainConfig field, the algorithms it applies to), in the order files are written.
KEYS: dict[str, tuple[str, tuple[str, ...]]] = {
    "algo": ("algo", ALL), "policy": ("", ALL), "n_timesteps": ("timesteps", ALL), "n_envs": ("n_envs", ALL),
    "seed": ("seed", ALL), "learning_rate": ("learning_rate", ALL), "gamma": ("gamma", ALL),
    "batch_size": ("batch_size", OFF + ("ppo",)), "buffer_size": ("buffer_size", OFF),
    "learning_starts": ("learning_starts", OFF), "train_freq": ("train_freq", OFF),
    "gradient_steps": ("gradient_steps", OFF), "tau": ("tau", OFF), "noise_type": ("", NOISY),
    "noise_std": ("action_noise", NOISY), "n_steps": ("n_steps", ON), "ent_coef": ("ent_coef", ON),
    "policy_kwargs": ("", ALL), "env_kwargs": ("env_kwargs", ALL),
    # rlpilot's own
    "preset": ("preset", ALL), "task": ("task", ALL), "lr_final_fraction": ("lr_final_fraction", ALL),
    "action_noise_final": ("action_noise_final", NOISY), "caps_lambda_t": ("caps_lambda_t", OFF),
    "caps_lambda_s": ("caps_lambda_s", OFF), "caps_sigma_s": ("caps_sigma_s", OFF),
    "ema_steps": ("ema_steps", NOISY), "eval_every": ("eval_every", ALL), "policy_delay": ("policy_delay", NOISY),
    "eval_workers": ("eval_workers", ALL), "torch_threads": ("torch_threads", ALL),
    "log_std_init": ("log_std_init", ON), "use_sde": ("use_sde", ON), "sde_sample_freq": ("sde_sample_freq", ON),
}
RL_ZOO_NAMES = {"timesteps": "n_timesteps", "action_noise": "noise_std", "actor_net": "policy_kwargs",
                "critic_net": "policy_kwargs"}
#: lower bounds of the integer fields
INT_MIN = {"timesteps": 1, "n_envs": 1, "eval_every": 1, "batch_size": 1, "buffer_size": 1, "n_steps": 1,
           "train_freq": 1, "torch_threads": 1, "gradient_steps": -1, "sde_sample_freq": -1}
#: upper bounds of the integer fields
INT_MAX = {"eval_workers": 1}
#: the float fields that may be negative: their ranges
SIGNED = {"log_std_init": (-5.0, 2.0)}


def relevant_fields(algo: str) -> tuple[str, ...]:
    """The TrainConfig fields a file for ``algo`` sets (those ``algo`` uses)."""
    out = [f for k, (f, algos) in KEYS.items() if f and k != "algo" and algo in algos]
    if algo in ALGOS:
        out += ["actor_net", "critic_net"]
    return tuple(out)


# -- policy_kwargs -------------------------------------------------------------------------
MAX_LITERAL_CHARS = 2000   # rl-zoo3's policy_kwargs are a line; the parser's recursion is bounded by this

def literal(text: str) -> Any:
    """``dict(net_arch=dict(pi=[64, 64], qf=[256, 256]))`` -> a dict, without running it:
    only literals, lists, tuples, dicts and ``dict(key=...)`` calls are accepted."""
    if len(text) > MAX_LITERAL_CHARS:
        raise ValueError(f"policy_kwargs: expected a literal of at most {MAX_LITERAL_CHARS} characters, got "
                         f"{len(text)}")
    try:
        node = ast.parse(text.strip(), mode="eval").body
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:  # a null byte; nesting
        why = getattr(exc, "msg", None) or type(exc).__name__
        raise ValueError(f"policy_kwargs: expected a Python literal, got {bounded_repr(text, 80)} ({why})") from None

    def value(n: ast.AST) -> Any:
        if isinstance(n, ast.Constant) and isinstance(n.value, (int, float, str, bool, type(None))):
            return n.value
        if isinstance(n, ast.UnaryOp) and isinstance(n.op, ast.USub) and isinstance(n.operand, ast.Constant) \
                and type(n.operand.value) in (int, float):
            return -n.operand.value
        if isinstance(n, (ast.List, ast.Tuple)):
            return [value(e) for e in n.elts]
        if isinstance(n, ast.Dict) and None not in n.keys:
            return {value(k): value(v) for k, v in zip(n.keys, n.values)}
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "dict" and not n.args \
                and all(k.arg is not None for k in n.keywords):
            return {k.arg: value(k.value) for k in n.keywords}
        seg = ast.get_source_segment(text.strip(), n) or type(n).__name__
        raise ValueError(f"policy_kwargs: expected only literals and dict(...), got {seg[:60]} in "
                         f"{bounded_repr(text, 80)}")

    return value(node)


def parse_policy_kwargs(v: Any, algo: str) -> dict[str, tuple[int, ...]]:
    """policy_kwargs (text or mapping) -> ``actor_net`` and ``critic_net``."""
    pk = literal(v) if isinstance(v, str) else v
    if not isinstance(pk, dict) or set(pk) != {"net_arch"}:
        raise ValueError(f"policy_kwargs: expected dict(net_arch=...) and nothing else, got {_show(pk)}")
    arch, critic = pk["net_arch"], "vf" if algo in ON else "qf"

    def widths(w: Any, what: str) -> tuple[int, ...]:
        if not (isinstance(w, list) and w and all(type(x) is int and 1 <= x <= 4096 for x in w)):
            raise ValueError(f"policy_kwargs net_arch{what}: expected a list of layer widths 1..4096, got {_show(w)}")
        return tuple(w)

    if isinstance(arch, list):
        return {"actor_net": widths(arch, ""), "critic_net": widths(arch, "")}
    if not isinstance(arch, dict) or set(arch) != {"pi", critic}:
        raise ValueError(f"policy_kwargs net_arch: expected a list or dict(pi=[...], {critic}=[...]) for "
                         f"{algo}, got {_show(arch)}")
    return {"actor_net": widths(arch["pi"], ".pi"), "critic_net": widths(arch[critic], f".{critic}")}


# -- load -----------------------------------------------------------------------------------

def _types() -> dict[str, str]:
    return {f.name: str(f.type) for f in dataclasses.fields(TrainConfig)}


def _value(field: str, v: Any, typ: str, where: str) -> Any:
    if typ == "int":
        if isinstance(v, float) and v.is_integer():  # rl-zoo3 writes `n_timesteps: !!float 2e5`
            v = int(v)
        if type(v) is not int or v < INT_MIN.get(field, 0):
            raise ValueError(f"{where}: expected an integer >= {INT_MIN.get(field, 0)}, got {_show(v)}")
        if v > INT_MAX.get(field, v):
            raise ValueError(f"{where}: expected an integer <= {INT_MAX[field]}, got {_show(v)}")
        return v
    if typ.startswith("float"):
        if v is None and "None" in typ:
            return None
        if isinstance(v, str):  # YAML 1.1 reads 1e-3 (no dot) as text
            try:
                v = float(v)
            except ValueError:
                pass
        if field in SIGNED:
            lo, hi = SIGNED[field]
            if type(v) not in (int, float) or not lo <= v <= hi:
                raise ValueError(f"{where}: expected a number in [{lo:g}, {hi:g}], got {_show(v)}")
            return float(v)
        if type(v) not in (int, float) or not (v >= 0.0 and v != float("inf")):
            raise ValueError(f"{where}: expected a number >= 0, got {_show(v)}")
        v = float(v)
        if field in ("gamma", "tau", "lr_final_fraction") and not 0.0 < v <= 1.0 and \
                not (field == "lr_final_fraction" and v == 0.0):
            raise ValueError(f"{where}: expected a number in (0, 1], got {v!r}")
        return v
    if typ == "bool":
        if type(v) is not bool:
            raise ValueError(f"{where}: expected true or false, got {_show(v)}")
        return v
    if typ == "str":
        if not isinstance(v, str) or not v:
            raise ValueError(f"{where}: expected a name, got {_show(v)}")
        return v
    raise AssertionError(typ)  # pragma: no cover


def entry_overrides(entry: Any, env_id: str, algo: str, where: str) -> dict[str, Any]:
    """One env id's hyper-parameters (a parsed mapping) -> TrainConfig overrides."""
    model = models.by_env_id(env_id)
    if entry is None:
        entry = {}
    if not isinstance(entry, dict) or not all(isinstance(k, str) for k in entry):
        raise ValueError(f"{where}: expected a mapping of hyper-parameters, got {_show(entry)}")
    types, out = _types(), {}
    for key, v in entry.items():
        w = f"{where} {key}"
        if key not in KEYS:
            hint = f" (rl-zoo3 name: {RL_ZOO_NAMES[key]})" if key in RL_ZOO_NAMES else ""
            raise ValueError(f"{where}: unknown key {bounded_repr(key, 40)}{hint}; expected one of "
                             f"{[k for k, (_, a) in KEYS.items() if algo in a]}")
        field, algos = KEYS[key]
        if algo not in algos:
            raise ValueError(f"{w}: expected hyper-parameters of {algo}, got a {'/'.join(algos)} "
                             f"key (not used by {algo})")
        if key == "algo":
            if v != algo:
                raise ValueError(f"{where}: expected hyper-parameters for algo {algo}, got algo: {_show(v)}")
        elif key == "policy":
            if v != "MlpPolicy":
                raise ValueError(f"{w}: expected MlpPolicy, got {_show(v)}")
        elif key == "noise_type":
            if v != "normal":
                raise ValueError(f"{w}: expected normal (Gaussian action noise), got {_show(v)}")
        elif key == "policy_kwargs":
            out.update(parse_policy_kwargs(v, algo))
        elif key == "env_kwargs":
            out["env_kwargs"] = normalise_env_kwargs(model, v, f"{where} env_kwargs")
        elif key == "learning_rate" and isinstance(v, str) and v.startswith("lin_"):
            if "lr_final_fraction" in entry:
                raise ValueError(f"{w}: expected either lin_X (linear to 0) or lr_final_fraction, got both")
            out["learning_rate"] = _value(field, v[4:], "float", w)
            out["lr_final_fraction"] = 0.0
        else:
            out[field] = _value(field, v, types[field], w)
    if "task" in out:
        names = task_presets(model)
        if out["task"] not in names:
            raise ValueError(f"{where} task: expected a {model.name} task preset in {names}, got "
                             f"{bounded_repr(out['task'], 40)}")
    if out.get("learning_rate") == 0.0:
        raise ValueError(f"{where} learning_rate: expected a number > 0, got 0")
    return out


def load_hyperparams(path: str | Path, env_id: str, algo: str) -> dict[str, Any]:
    """The TrainConfig overrides (field names; ``env_kwargs`` a dict) of ``env_id`` in the
    rl-zoo3 file at ``path``, for ``algo``. One-line ValueError on any problem."""
    if algo not in ALGOS:
        raise ValueError(f"expected algo in {', '.join(ALGOS)}, got {bounded_repr(algo, 20)}")
    if models.by_env_id(env_id) is None:
        raise ValueError(f"expected an env id in {', '.join(ENV_IDS.values())}, got {bounded_repr(env_id, 40)}")
    p = Path(path)
    raw = read_small_file(p, MAX_FILE_BYTES, "a hyper-parameter file (YAML)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{p}: expected a hyper-parameter file in UTF-8 YAML, got byte 0x{raw[exc.start]:02x} "
                         f"at offset {exc.start}") from None
    doc = load_yaml(text, str(p))
    if not isinstance(doc, dict):
        raise ValueError(f"{p}: expected a mapping of env ids to hyper-parameters (rl-zoo3), got {_show(doc)}")
    if env_id not in doc:
        raise ValueError(f"{p}: expected an entry {env_id!r}, got entries "
                         f"{bounded_repr(sorted(str(k)[:40] for k in list(doc)[:20]), 200)}")
    entry = doc[env_id]
    if p.stem in ALGOS and p.stem != algo and not (isinstance(entry, dict) and entry.get("algo") == algo):
        raise ValueError(f"{p}: expected hyper-parameters for algo {algo}, got a file named for {p.stem}")
    return entry_overrides(entry, env_id, algo, f"{p}: {env_id}:")


# -- dump -------------------------------------------------------------------------------------

def _scalar(v: Any) -> str:
    import yaml

    if isinstance(v, dict):
        return yaml.safe_dump(plain_value(v), default_flow_style=True, width=1 << 20, sort_keys=False).strip()
    text = yaml.safe_dump(v, width=1 << 20).strip()
    return text[:-3].strip() if text.endswith("...") else text


def entry_lines(cfg: TrainConfig) -> list[str]:
    """The hyper-parameter lines of ``cfg`` (two spaces in), the keys ``cfg.algo`` uses."""
    critic = "vf" if cfg.algo in ON else "qf"
    lines = []
    for key, (field, algos) in KEYS.items():
        if cfg.algo not in algos:
            continue
        if key == "policy":
            v: Any = "MlpPolicy"
        elif key == "noise_type":
            v = "normal"
        elif key == "policy_kwargs":
            lines.append("  policy_kwargs: " + json.dumps(
                f"dict(net_arch=dict(pi={list(cfg.actor_net)}, {critic}={list(cfg.critic_net)}))"))
            continue
        else:
            v = getattr(cfg, field)
        lines.append(f"  {key}: {_scalar(v)}")
    return lines


_TOP = re.compile(r"^[^\s#-]")


def _blocks(text: str) -> list[tuple[str | None, list[str]]]:
    """The file cut into (top-level key, its lines with the comments above it)."""
    blocks: list[tuple[str | None, list[str]]] = [(None, [])]
    pending: list[str] = []
    for line in text.splitlines():
        if _TOP.match(line):
            try:
                d = load_yaml(line, "")
            except ValueError:
                d = None
            key = next(iter(d)) if isinstance(d, dict) and d else line
            blocks.append((key, pending + [line]))
            pending = []
        elif not line.strip() or line.startswith("#"):
            pending.append(line)
        else:
            blocks[-1][1].extend(pending + [line])
            pending = []
    blocks[-1][1].extend(pending)
    return blocks


def _join(blocks: list[tuple[str | None, list[str]]]) -> str:
    parts = ["\n".join(lines).strip("\n") for _, lines in blocks]
    return "\n\n".join(t for t in parts if t.strip()) + "\n"


def dump_hyperparams(cfg: TrainConfig, env_id: str, path: str | Path, comment: str = "") -> None:
    """Write ``cfg`` as ``env_id``'s entry of the rl-zoo3 file at ``path`` (an existing
    file keeps its other entries; ``comment`` goes above the entry). Only the keys
    ``cfg.algo`` uses are written; load_hyperparams gives them back exactly."""
    if models.by_env_id(env_id) is None:
        raise ValueError(f"expected an env id in {', '.join(ENV_IDS.values())}, got {env_id!r}")
    if cfg.algo not in ALGOS:
        raise ValueError(f"expected algo in {', '.join(ALGOS)}, got {cfg.algo!r}")
    normalise_env_kwargs(models.by_env_id(env_id), cfg.env_kwargs)
    p = Path(path)
    old = read_small_file(p, MAX_FILE_BYTES, "a hyper-parameter file to add to").decode("utf-8", "replace") \
        if p.is_file() else ""
    doc = load_yaml(old, str(p), "a hyper-parameter file to add to") if old.strip() else {}
    if not isinstance(doc, dict):
        raise ValueError(f"{p}: expected a hyper-parameter file to add to, got {_show(doc)}")
    new = [f"# {c}".rstrip() for c in comment.splitlines()] + [f"{env_id}:"] + entry_lines(cfg)
    blocks = _blocks(old)
    keys = [k for k, _ in blocks]
    if env_id in keys:
        blocks[keys.index(env_id)] = (env_id, new)
    else:
        blocks.append((env_id, new))
    text = _join(blocks)
    p.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(p, text)
    load_hyperparams(p, env_id, cfg.algo)  # what was written reads back


def resolve_train_config(model: str, preset: str | None, algo: str, hyperparams: str | Path | None = None,
                         env_kwargs: dict[str, Any] | None = None, **flags: Any) -> TrainConfig:
    """What ``rlpilot train`` trains: the preset (``preset``; else the file's ``preset`` if
    it names one; else ``default``), the file's values over it, ``env_kwargs`` over the
    file's, then the ``flags`` that are not None (``timesteps=...``: explicit CLI flags win).
    The task is built once here, so a bad option fails before training; so does a run that
    cannot fit in this machine's memory (:mod:`rlpilot.rl.memory_check`)."""
    from rlpilot.rl.memory_check import check_memory
    from rlpilot.rl.task_options import task_of
    from rlpilot.rl.train_config import get_train_config

    if model not in ENV_IDS:
        raise ValueError(f"expected model {' or '.join(ENV_IDS)}, got {model!r}")
    presets = models.get(model).learning.PRESETS
    if preset is not None:  # the preset's and the algorithm's own messages first
        get_train_config(preset, algo, model)
    elif algo not in ALGOS or algo == "a3c":
        get_train_config("default", algo, model)
    over = load_hyperparams(hyperparams, ENV_IDS[model], algo) if hyperparams else {}
    if preset is None:
        preset = over["preset"] if over.get("preset") in presets else "default"
    cfg = dataclasses.replace(get_train_config(preset, algo, model), **over)
    kw = {**cfg.env_kwargs, **normalise_env_kwargs(model, env_kwargs, "--env-kwargs")}
    cfg = dataclasses.replace(cfg, env_kwargs=kw, **{k: v for k, v in flags.items() if v is not None})
    task_of(model, cfg.task, cfg.env_kwargs)
    check_memory(cfg, model)  # a buffer_size or n_envs this machine cannot hold: one line, nothing allocated
    return cfg


def write_example_files(folder: str | Path | None = None) -> list[Path]:
    """(Re)write the shipped examples ``rlpilot/data/hyperparams/ALGO.yml``: the ``default``
    presets of every model (run this after changing a default preset)."""
    folder = Path(folder) if folder else Path(__file__).resolve().parent.parent / "data" / "hyperparams"
    written = []
    for algo in ALGOS:
        p = folder / f"{algo}.yml"
        p.unlink(missing_ok=True)
        head = (f"rlpilot's default {algo} preset (rl-zoo3 format): rlpilot train --hyperparams "
                f"rlpilot/data/hyperparams/{p.name}\n")
        have = [m for m in map(models.get, trainable_models()) if ("default", algo) in m.learning.TRAIN_PRESETS]
        for i, model in enumerate(have):  # the models with a default preset for this algorithm
            dump_hyperparams(model.learning.TRAIN_PRESETS[("default", algo)], model.env_id, p,
                             (head if i == 0 else "") + model.learning.HYPERPARAMS_COMMENT)
        written.append(p)
    return written


def _show(v: Any) -> str:
    return f"{type(v).__name__} {bounded_repr(v)}"
