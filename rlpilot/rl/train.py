"""``rlpilot train``: stable-baselines3 training that exports the policy file the autopilot flies.

Algorithms: DDPG (as in the thesis), TD3, SAC, PPO, A2C. SB3 has no A3C: A2C with K
parallel environments (``--n-envs K``) is its synchronous form, which is what we offer.

One loop for every model (``--model``, the registry of rlpilot/models/): the model's
learning layer supplies the presets (:func:`~rlpilot.rl.train_config.train_presets`; for the
pitch model ``seed`` = the thesis' final agent (§5.4/§6.1), ``default`` = the best we know:
rate action, integral-aware observation with the elevator measured from the estimated trim,
domain randomisation, CAPS smoothness in the actor loss for the off-policy algorithms), the
task, the policy file's meta part, the checkpoint ranking and the lines printed.

The periodic evaluation (the SB3 callback, its log lines and checkpoints) is
:mod:`rlpilot.rl.train_callback`; the batched env runs under SB3's ``VecMonitor`` (the
``rollout/`` metrics), on ``TrainConfig.torch_threads`` torch threads.
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
import time
from pathlib import Path
from typing import Any, Callable

from rlpilot import models
from rlpilot.rl.evaluation import better_candidate
from rlpilot.rl.sb3_models import load_model, lr_schedule, make_model
from rlpilot.rl.train_callback import evaluate_model, make_callback, snapshot
from rlpilot.rl.train_config import ALGOS, TrainConfig, get_train_config, train_presets, trainable_models

log = logging.getLogger(__name__)

__all__ = ["ALGOS", "TrainConfig", "better_candidate", "configure_parser", "evaluate_model",
           "get_train_config", "load_model", "lr_schedule", "main", "make_callback", "make_model", "snapshot", "train",
           "train_presets"]

# -- the run ------------------------------------------------------------------------------

def train(cfg: TrainConfig, out: str | Path, run_dir: str | Path | None = None,
          resume: bool = False, progress_bar: bool = True, command: str | None = None,
          stop_at_bar: bool = False, model_kind: str | models.Model = models.DEFAULT,
          on_eval: Callable[[int, dict], None] | None = None) -> dict[str, Any]:
    """Train, keep the best checkpoint by the step-response score, export ``out``.
    ``stop_at_bar``: end the run at the first evaluation that meets the quality bar.
    ``model_kind``: the model (a registry name: ``pitch``, rlpilot/Pitch-v0, or
    ``longitudinal``, rlpilot/Longitudinal-v0; its learning layer gives the task, the policy
    meta's part, the bar; ``cfg`` from its presets).
    ``on_eval(num_timesteps, res)``: called after every periodic evaluation (``res``: its
    ``score``, ``bar``, ``summary``, ...); an exception it raises ends the run and propagates.
    The task is ``cfg.task`` with ``cfg.env_kwargs`` over it. Writes ``run_dir/config.json``
    (model, env id, command, the TrainConfig) at the start, and SB3's log as CSV and
    TensorBoard events in ``run_dir``.

    Returns a report dict (wall time, steps/s, best step, bar met at, final eval).
    """
    import torch
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecMonitor

    from rlpilot.rl.export import train_meta
    from rlpilot.rl.task_options import task_of
    from rlpilot.rl.vec_env import AircraftVecEnv

    model_def = models.get(model_kind)
    learning = model_def.learning
    torch.set_num_threads(cfg.torch_threads)
    out = Path(out)
    run_dir = Path(run_dir) if run_dir else Path("runs") / out.stem
    run_dir.mkdir(parents=True, exist_ok=True)
    task = task_of(model_def, cfg.task, cfg.env_kwargs)
    make_env = getattr(learning, "make_vec_env", None)  # a model without a batched env (6dof: JSBSim)
    env = (make_env or AircraftVecEnv)(model_def, cfg.n_envs, task, seed=cfg.seed * 1000)
    meta = train_meta(model_def, task, cfg, env.aircraft, command)  # the task's servo (ideal: no rate limit)
    # SB3's rollout/ep_rew_mean and ep_len_mean come from info["episode"], which a Monitor writes
    env = VecMonitor(env)
    (run_dir / "config.json").write_text(json.dumps({"model": model_def.name, "env_id": model_def.env_id,
                                                     "command": command or "", "train": cfg.to_dict()}, indent=1))
    state: dict[str, Any] = {}
    ckpt = run_dir / "checkpoint.zip"
    if resume:
        if not ckpt.is_file():
            raise FileNotFoundError(f"expected a checkpoint to resume at {ckpt}, found none")
        model = load_model(cfg, ckpt, env)
        rb = run_dir / "replay_buffer.pkl"
        if rb.is_file() and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(rb)
        elif hasattr(model, "replay_buffer"):
            # no buffer (deleted, e.g. for a phase whose observations differ from the stored
            # ones): the actor (with its noise) refills it for learning_starts steps before the
            # next update, instead of fitting the first minibatches to a handful of transitions
            state["refill_until"] = model.num_timesteps + cfg.learning_starts
            log.info("no replay buffer in %s: the actor collects %d steps before learning again", run_dir,
                     cfg.learning_starts)
        st = run_dir / "state.json"
        if st.is_file():
            state.update(json.loads(st.read_text()))
        state["wall_before"] = state.get("wall_s", 0.0)
    else:
        model = make_model(cfg, env)
    log_csv = run_dir / "progress.csv"
    if resume and log_csv.is_file():  # SB3 rewrites progress.csv: keep the earlier part
        log_csv.replace(run_dir / f"progress.until_{model.num_timesteps}.csv")
    model.set_logger(configure(str(run_dir), ["csv", "tensorboard"]))
    state["t0"] = time.perf_counter()
    state["stop_at_bar"] = stop_at_bar
    pool = None
    if cfg.eval_workers:  # evaluations in a second process (rl/evaluation.py)
        if not learning.EVAL_WORKERS:
            raise ValueError(f"expected eval_workers 0 for the {model_def.name} model (its evaluation runs "
                             f"in the training loop), got {cfg.eval_workers}")
        from rlpilot.rl.evaluation import AsyncEvaluator

        pool = AsyncEvaluator()
    cb = make_callback(cfg, meta, run_dir, out, state, learning.evaluate, learning.show, on_eval, pool,
                       learning.LOG_FIGURES)
    start_steps = model.num_timesteps if resume else 0
    remaining = cfg.timesteps - start_steps
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=cb, progress_bar=progress_bar,
                        reset_num_timesteps=not resume, log_interval=1 if cfg.algo in ("ppo", "a2c") else 10)
        cb.collect(wait=True)  # the evaluations still in flight
        wall = time.perf_counter() - state["t0"] + state.get("wall_before", 0.0)
        final = cb.final_evaluation(model)  # logged and kept as the periodic ones
    finally:
        if pool is not None:
            pool.close()
        model.logger.close()  # the CSV and TensorBoard files, also when on_eval ends the run
    state["wall_s"] = round(wall, 1)
    model.save(ckpt)
    if hasattr(model, "save_replay_buffer"):
        model.save_replay_buffer(run_dir / "replay_buffer.pkl")
    steps_done = model.num_timesteps
    report = {
        "model": model_def.name, "algo": cfg.algo, "preset": cfg.preset, "out": str(out), "timesteps": steps_done,
        "wall_s": round(wall, 1),
        "steps_per_s": round((steps_done - start_steps) / max(time.perf_counter() - state["t0"], 1e-9), 1),
        "best_step": state.get("best_step"), "best_score": state.get("best_score"),
        "bar_met_at": state.get("bar_met_at"),
        "best": (state.get("best_eval") or final)["summary"]["worst"],
        "bar_ok": (state.get("best_eval") or final)["bar"]["ok"],
    }
    (run_dir / "state.json").write_text(json.dumps({k: v for k, v in state.items() if k != "t0"},
                                                   default=str, indent=1))
    (run_dir / "report.json").write_text(json.dumps(report, indent=1, default=str))
    return report


# -- CLI ----------------------------------------------------------------------------------

def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", choices=trainable_models(), default=models.DEFAULT,
                   help="pitch: rlpilot/Pitch-v0, the elevator (default); longitudinal: "
                        "rlpilot/Longitudinal-v0, elevator and throttle (preset default only)")
    p.add_argument("--algo", default="ddpg", help=f"one of {', '.join(ALGOS)} (default ddpg)")
    p.add_argument("--preset", default=None, help="seed (the thesis' final agent) or default (ours; the default, "
                   "or the --hyperparams file's preset)")
    p.add_argument("--hyperparams", default=None, metavar="FILE",
                   help="rl-zoo3 hyper-parameter file (YAML, e.g. rlpilot/data/hyperparams/ddpg.yml): its "
                        "values replace the preset's; --timesteps, --seed, --n-envs, --eval-every still win")
    p.add_argument("--env-kwargs", nargs="+", action="extend", default=None, metavar="KEY=VALUE",
                   help="task options over the task preset and the file's env_kwargs, values in YAML: "
                        "goal_range_deg=[-10,10] reward=abs_err:0.25,quad_q:0.0005")
    p.add_argument("--timesteps", type=int, default=None, help="environment steps (default: the preset's)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    p.add_argument("--n-envs", type=int, default=None, help="parallel environments (default: the preset's)")
    p.add_argument("--eval-every", type=int, default=None, help="steps between step-response evaluations")
    p.add_argument("--out", required=True, help="policy file to write, e.g. policies/NAME.safetensors")
    p.add_argument("--run-dir", default=None, help="checkpoints and CSV log (default runs/NAME)")
    p.add_argument("--resume", action="store_true", help="continue from the run dir's checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--stop-at-bar", action="store_true",
                   help="stop at the first evaluation that meets the quality bar")


def main(args: argparse.Namespace) -> int:
    from rlpilot.errors import CliError

    for name in ("timesteps", "n_envs", "eval_every"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise CliError(f"expected --{name.replace('_', '-')} >= 1, got {v}")
    if not str(args.out).endswith(".safetensors"):
        raise CliError(f"expected --out to name a .safetensors policy file, got {args.out!r}")
    from rlpilot.rl.hyperparams import resolve_train_config
    from rlpilot.rl.task_options import parse_env_kwargs

    kind = getattr(args, "model", models.DEFAULT)
    try:
        cfg = resolve_train_config(kind, getattr(args, "preset", None), args.algo, getattr(args, "hyperparams", None),
                                   parse_env_kwargs(getattr(args, "env_kwargs", None), kind),
                                   timesteps=args.timesteps, seed=args.seed, n_envs=args.n_envs,
                                   eval_every=args.eval_every)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    command = "rlpilot train " + " ".join(shlex.quote(a) for a in sys.argv[2:])
    try:
        rep = train(cfg, args.out, args.run_dir, args.resume, progress_bar=not args.no_progress,
                    stop_at_bar=args.stop_at_bar,
                    command=command, model_kind=kind)
    except FileNotFoundError as exc:
        raise CliError(str(exc)) from None
    print(models.get(kind).learning.trained_line(rep))
    return 0
