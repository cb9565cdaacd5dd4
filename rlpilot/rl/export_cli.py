"""``rlpilot export CHECKPOINT.zip --out NAME.safetensors``: a stable-baselines3 checkpoint
(DDPG, TD3, SAC, PPO, A2C) as an rlpilot policy file, which ``rlpilot eval`` and the
autopilot fly.

Nothing in the checkpoint is run: it is never handed to SB3's ``load`` (which unpickles the
cloudpickled ``:serialized:`` entries of its ``data``). ``policy.pth`` is read with
``torch.load(weights_only=True)`` and the actor's architecture taken from the weights'
names and shapes; its activation from the run's ``config.json`` (an ``activation`` key),
else the printed ``activation_fn`` beside the checkpoint's policy_kwargs, else SB3's default
for the algorithm (ReLU for DDPG/TD3/SAC, Tanh for PPO/A2C), which one logged on one line.

In a ``rlpilot train`` run directory the ``config.json`` beside the checkpoint says the
model, algorithm, task and task options; elsewhere (any SB3 checkpoint) they come from the
flags: ``--model`` (default pitch), ``--algo`` (default: read from the checkpoint's ``data``
entry: the policy class; DDPG and TD3 share TD3Policy and are told apart by SB3's DDPG
settings, policy_delay 1 and no target noise), ``--task``, ``--env-kwargs``. Flags win over
the config. The checkpoint's observation and action sizes must be the task's.

``rlpilot export POLICY.safetensors --onnx X.onnx``: a policy file's actor alone as ONNX,
with the policy file's meta and hash inside (:mod:`rlpilot.autopilot.onnx_policy`: the
observer, action scaling and limits are not in the graph; they come from that meta).

``rlpilot export POLICY.safetensors --c DIR``: the whole decision step (observer, actor,
action scaling, limits) as dependency-free C99 (:mod:`rlpilot.autopilot.c_export`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import shlex
import sys
from pathlib import Path
from typing import Any

from rlpilot import models
from rlpilot.rl.export import (POLICY_OF, WHICH, checkpoint_activation, checkpoint_algo, checkpoint_layers,
                               read_checkpoint, space_size, train_meta)
from rlpilot.rl.train_config import ALGOS, TrainConfig, trainable_models

log = logging.getLogger(__name__)


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("checkpoint", help="SB3 checkpoint, e.g. runs/NAME/checkpoint.zip (or, with --onnx, a policy file)")
    p.add_argument("--out", help="policy file to write, e.g. policies/NAME.safetensors")
    p.add_argument("--onnx", metavar="X.onnx", help="instead: write the actor of the policy file CHECKPOINT as ONNX "
                                                     "(the observer, scaling and limits stay in its meta)")
    p.add_argument("--c", metavar="DIR", help="instead: write the whole decision step of the policy file CHECKPOINT "
                                              "(observer, actor, scaling, limits) as C99 into DIR")
    p.add_argument("--model", choices=trainable_models(), default=None,
                   help="pitch (rlpilot/Pitch-v0) or longitudinal (default: the run's config.json, else pitch)")
    p.add_argument("--algo", choices=ALGOS, default=None,
                   help="the checkpoint's algorithm (default: the run's config.json, else read from the checkpoint)")
    p.add_argument("--task", default=None, help="the task preset it was trained on (default: the run's, else "
                                                "the model's default: default for pitch, train for longitudinal)")
    p.add_argument("--env-kwargs", nargs="+", action="extend", default=None, metavar="KEY=VALUE",
                   help="task options it was trained with (over the run's), values in YAML")
    p.add_argument("--weights", choices=WHICH[:2], default="actor",
                   help="actor (default) or DDPG/TD3's Polyak-averaged actor_target")


def run_config(checkpoint: Path) -> dict[str, Any] | None:
    """The ``config.json`` of the ``rlpilot train`` run the checkpoint lies in (model, train
    config and, where it names one, the actor's ``activation``), or None."""
    p = checkpoint.parent / "config.json"
    if not p.is_file():
        return None
    try:
        conf = json.loads(p.read_text(encoding="utf-8"))
        train = TrainConfig.from_dict(conf["train"])
        model = conf["model"]
        activation = conf.get("activation")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{p}: expected a run's config.json (model, train), got an unreadable one "
                         f"({type(exc).__name__}: {str(exc)[:80]})") from None
    if model not in trainable_models():
        raise ValueError(f"{p}: expected model {' or '.join(trainable_models())}, got {model!r:.40}")
    if activation not in (None, "relu", "tanh"):
        raise ValueError(f"{p}: expected activation relu or tanh, got {activation!r:.40}")
    return {"model": model, "train": train, "activation": activation}


def main(args: argparse.Namespace) -> int:
    from rlpilot.errors import CliError

    try:
        print(export(args))
    except ValueError as exc:
        raise CliError(str(exc).splitlines()[0] if str(exc) else type(exc).__name__) from None
    return 0


def export(args: argparse.Namespace) -> str:
    """Do the export; returns the line to print. ValueError (one line) on any problem."""
    from rlpilot.autopilot.policy_file import SUFFIX, load_policy, save_policy
    from rlpilot.rl.task_options import parse_env_kwargs, task_of
    from rlpilot.sim.aircraft import default_config

    if getattr(args, "c", None) is not None:  # rlpilot.autopilot.c_export
        from rlpilot.autopilot.c_export import export_c

        return export_c(args.checkpoint, args.c, {"--onnx": args.onnx, "--out": args.out})
    if args.onnx is not None:
        return export_onnx(args)
    if args.out is None:
        raise ValueError(f"expected --out NAME{SUFFIX} (a checkpoint to a policy file) or --onnx X.onnx (a policy "
                         "file's actor), got neither")
    ckpt, out = Path(args.checkpoint), Path(args.out)
    if out.suffix != SUFFIX:
        raise ValueError(f"expected --out to name a {SUFFIX} policy file, got {args.out!r}")
    data, state = read_checkpoint(ckpt)
    conf = run_config(ckpt)
    model = args.model or (conf["model"] if conf else models.DEFAULT)
    model_def = models.get(model)
    detected = checkpoint_algo(data)
    cfg: TrainConfig = conf["train"] if conf else TrainConfig(preset="exported", task=model_def.learning.TRAIN_TASK)
    algo = args.algo or (cfg.algo if conf else detected)
    if algo is None:
        raise ValueError(f"{ckpt}: cannot tell the algorithm from the checkpoint (policy class "
                         f"{_policy_class(data)}); pass --algo")
    if detected is not None and POLICY_OF[algo] != POLICY_OF[detected]:
        raise ValueError(f"{ckpt}: expected a {algo} checkpoint ({POLICY_OF[algo]}), got SB3's "
                         f"{POLICY_OF[detected]} (a {'/'.join(a for a in ALGOS if POLICY_OF[a] == POLICY_OF[detected])} "
                         "checkpoint)")
    if args.weights == "actor_target" and algo not in ("ddpg", "td3"):
        raise ValueError(f"expected --weights actor for {algo} (only DDPG/TD3 keep a target actor), got actor_target")
    env_kwargs = {**cfg.env_kwargs, **parse_env_kwargs(args.env_kwargs, model)}
    cfg = dataclasses.replace(cfg, algo=algo, task=args.task or cfg.task, env_kwargs=env_kwargs)
    task = task_of(model, cfg.task, cfg.env_kwargs)
    n_obs, n_act = space_size(data, "observation_space"), space_size(data, "action_space")
    want_obs, want_act = task.observation.size, model_def.n_commands
    if (n_obs, n_act) != (want_obs, want_act):
        raise ValueError(f"{ckpt}: observation/action size mismatch: the checkpoint observes {n_obs} and acts on "
                         f"{n_act}; the {model} task {cfg.task!r} observes {want_obs} (layout "
                         f"{task.observation.layout}) and acts on {want_act}: pass the --model, --task and "
                         "--env-kwargs it was trained with")
    activation, source = checkpoint_activation(data, algo, conf["activation"] if conf else None)
    log.info("actor activation %s: from %s", activation, source)
    weights, acts, output = checkpoint_layers(state, algo, args.weights, activation)
    steps = data.get("num_timesteps")
    steps = steps if type(steps) is int and steps >= 0 else 0
    command = "rlpilot export " + " ".join(shlex.quote(a) for a in sys.argv[2:])
    extra = {"train": cfg.to_dict(), "command": command, "weights": args.weights,
             "timesteps": steps, "exported_from": str(ckpt)}
    meta = dict(train_meta(model_def, task, cfg, default_config(), command), **extra)
    save_policy(out, weights, acts, output, meta)
    try:
        pol = load_policy(out, expect_model=model)  # what was written flies
    except ValueError:
        out.unlink()
        raise
    return (f"wrote {out}: {model} {algo} {args.weights} of {ckpt} ({steps} steps), task {cfg.task!r}"
            f"{' with ' + json.dumps(cfg.to_dict()['env_kwargs']) if env_kwargs else ''}, observation "
            f"{getattr(task.observation, 'layout', 'of the task')} ({want_obs}), sha256 {pol.sha256[:12]}")


def export_onnx(args: argparse.Namespace) -> str:
    """``--onnx``: the policy file's actor as ONNX; returns the line to print."""
    from rlpilot.autopilot.onnx_policy import load_onnx_policy, policy_meta_text, save_onnx
    from rlpilot.autopilot.policy_file import SUFFIX, load_policy

    src = Path(args.checkpoint)
    if args.out is not None:
        raise ValueError(f"expected --out or --onnx, got both (--out {args.out!r:.60}, --onnx {args.onnx!r:.60})")
    if src.suffix != SUFFIX:
        raise ValueError(f"expected a policy file ({SUFFIX}) to export --onnx, got {str(src)!r:.80}: export the "
                         f"checkpoint to a policy file first (--out NAME{SUFFIX})")
    pol = load_policy(src)
    out = save_onnx(pol, args.onnx, policy_meta_text(src))
    try:
        load_onnx_policy(out)  # what was written flies
    except ValueError:
        out.unlink()
        raise
    return (f"wrote {out}: the actor of {src} ({pol.meta.get('model', models.DEFAULT)}, layers "
            f"{'/'.join(pol.activations)}, output {pol.output}), meta and sha256 {pol.sha256[:12]} in its "
            "metadata_props; observer, action scaling and limits not in the graph (from the meta)")


def _policy_class(data: dict[str, Any]) -> str:
    pc = data.get("policy_class")
    return str(pc.get("__module__", "?")) if isinstance(pc, dict) else "?"
