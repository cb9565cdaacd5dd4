"""Training throughput of every algorithm, and the default preset's time to the quality bar.

    python tools/bench_train.py [--model pitch|longitudinal|6dof] [--steps N] [--to-bar
        [--hyperparams FILE ...] [--seeds S ...] [--max-steps N] [--max-minutes M]] [--throughput FILE ...]
        [--sbx] [--json]

For each algorithm it runs the ``default`` preset for ``--steps`` environment steps after
learning has started and reports env-steps/s (the learner, not the environment, is the
cost). With ``--to-bar`` it also trains the default DDPG until the nominal quality bar
is met (or its preset budget ends) and reports the wall time; without it, the figure
comes from the shipped policy's metadata (``policies/ddpg.safetensors``: the training wall time
at the checkpoint that met the bar). ``--hyperparams FILE ...`` (with ``--to-bar``) trains
each file's DDPG preset (an rl-zoo3 file, e.g. ``rlpilot tune``'s ``best.yml``) to the bar
too, one after the other in the same run, beside the default preset; ``--seeds S ...`` trains
each file from each of those seeds (a run to the bar is one draw from a wide spread) and
prints how many met it, the median and the worst; ``--max-steps`` caps every such run
(default: each preset's own budget). ``--throughput FILE ...`` measures
the training env-steps/s of each file's DDPG preset beside the default's. Peer in the same run: the raw batched environment's
steps/s, so the table shows how much of the budget is learning; the default DDPG with
SB3's own ``TD3.train`` beside rl/fused_update.py's (what ``rlpilot train`` runs); and one
training evaluation flown by the runner beside the batch (models/pitch/batch.py). ``--model longitudinal``
does the same on ``rlpilot/Longitudinal-v0`` (its presets, rlpilot/models/longitudinal/training.py; the bar of
issue 12; ``policies/ddpg_longitudinal.safetensors``); ``--model 6dof`` on ``rlpilot/Attitude-v0``
(JSBSim, one aircraft per env: its presets, rlpilot/models/sixdof/training.py; ddpg, td3
and sac on ``default``, ppo on ``coordinated``, the preset of the shipped policy); there
``--to-bar`` trains the shipped policy's preset (PPO, ``coordinated``) and, beside it in the same
run, the default DDPG (the torch path with the fused update), each until the 6-DOF policy bar is
met or ``--max-minutes`` (default 60) of wall time have passed. ``--sbx`` measures SBX
(``sbx-rl``, stable-baselines3 in JAX, not a dependency: install it beside) on the same presets
and env in the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


#: (preset, algo) of the shipped policy where it is not the default DDPG's, and so ``--to-bar``'s
SHIPPED = {"6dof": ("coordinated", "ppo")}


def _config(model: str, algo: str):
    """The default preset's ``algo``, else the first preset that has it (6-DOF PPO: ``coordinated``)."""
    from rlpilot import models
    from rlpilot.rl.train import get_train_config

    presets = models.get(model).learning.TRAIN_PRESETS
    preset = "default" if ("default", algo) in presets else next(p for p, a in presets if a == algo)
    return get_train_config(preset, algo, model)


def _env(model: str, n_envs: int, task: str):
    """The training env (a model without a batched env: its learning layer's ``make_vec_env``)."""
    from rlpilot import models
    from rlpilot.rl.task_options import task_of
    from rlpilot.rl.vec_env import AircraftVecEnv

    m = models.get(model)
    make = getattr(m.learning, "make_vec_env", None)
    if make is not None:
        return make(m, n_envs, task_of(m, task, {}), seed=0)
    return AircraftVecEnv(model, n_envs, task, seed=0)


def steps_per_s(algo: str, steps: int, model: str = "pitch", hyperparams: str | None = None,
                fused: bool = True) -> float:
    """Env-steps/s of training ``algo``'s default preset (or ``hyperparams``' preset);
    ``fused=False``: with SB3's own ``TD3.train`` (the peer of rl/fused_update.py)."""
    from stable_baselines3.common.logger import Logger

    from rlpilot.rl.train import make_model

    if hyperparams:
        from rlpilot.rl.hyperparams import resolve_train_config

        cfg = resolve_train_config(model, None, algo, hyperparams)
    else:
        cfg = _config(model, algo)
    import torch

    torch.set_num_threads(cfg.torch_threads)  # as rlpilot train does (the presets: 1)
    env = _env(model, cfg.n_envs, cfg.task)
    cfg = dataclasses.replace(cfg, learning_starts=min(cfg.learning_starts, 500))
    model = make_model(cfg, env)
    if hasattr(model, "fused_update"):
        model.fused_update = fused
    model.set_logger(Logger(None, []))  # no SB3-<date> log folder under /tmp per run
    warm = max(cfg.learning_starts + 2 * cfg.n_envs, cfg.n_steps * cfg.n_envs if algo in ("ppo", "a2c") else 0)
    model.learn(warm)
    t = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    rate = steps / (time.perf_counter() - t)
    torch.set_num_threads(1)
    return rate


def sbx_steps_per_s(algo: str, steps: int, model: str = "pitch") -> float | None:
    """Env-steps/s of SBX's ``algo`` (stable-baselines3 in JAX, PyPI ``sbx-rl``; XLA on one
    thread, as the torch presets) with the default preset's networks, batch, buffer, γ and
    learning rate on the same training env; None where sbx-rl is not installed. SBX has no
    CAPS and no moving-average actor: what it leaves out is the fused path's extra work."""
    import os

    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
    try:
        import sbx
    except ImportError:
        return None
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.noise import NormalActionNoise

    cfg = _config(model, algo)
    env = _env(model, cfg.n_envs, cfg.task)
    n = env.action_space.shape[0]
    kw = dict(learning_rate=cfg.learning_rate, buffer_size=cfg.buffer_size, learning_starts=min(cfg.learning_starts, 500),
              batch_size=cfg.batch_size, gamma=cfg.gamma, tau=cfg.tau, train_freq=cfg.train_freq,
              gradient_steps=cfg.gradient_steps, seed=0, verbose=0,
              policy_kwargs={"net_arch": {"pi": list(cfg.actor_net), "qf": list(cfg.critic_net)}})
    if algo in ("td3", "ddpg"):
        kw["action_noise"] = NormalActionNoise(np.zeros(n), cfg.action_noise * np.ones(n))
    cls = {"td3": sbx.TD3, "ddpg": sbx.DDPG, "sac": sbx.SAC}[algo]
    agent = cls("MlpPolicy", env, **kw)
    agent.set_logger(Logger(None, []))
    agent.learn(kw["learning_starts"] + 2 * cfg.n_envs + 200)  # past the start and the jit compilation
    t = time.perf_counter()
    agent.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t)


def evaluation_s(repeat: int = 3) -> tuple[float, float]:
    """Seconds per flight of policies/ddpg.safetensors through the nominal scenario, as training's
    evaluation flies one candidate: the runner (one case at a time, the peer) and the batch
    (models/pitch/batch.py, every case at once); the best of ``repeat``."""
    from rlpilot.autopilot.policy_file import PolicyController, load_policy
    from rlpilot.models.pitch.batch import run_scenario_batch
    from rlpilot.evaluate import run_scenario, summarise

    pol = load_policy(ROOT / "policies" / "ddpg.safetensors")
    out = []
    for fly in (lambda: run_scenario(PolicyController(pol), "nominal", keep_traces=False),
                lambda: run_scenario_batch(pol, "nominal")):
        best = float("inf")
        for _ in range(repeat):
            t = time.perf_counter()
            summarise(fly())
            best = min(best, time.perf_counter() - t)
        out.append(best)
    return out[0], out[1]


def env_steps_per_s(n_envs: int = 8, steps: int = 20000, model: str = "pitch") -> float:
    if model == "6dof":  # JSBSim: one aircraft per env, in this process
        n_envs, steps = 1, min(steps, 4000)
    env = _env(model, n_envs, "train" if model == "longitudinal" else "default")
    env.reset()
    rng = np.random.default_rng(0)
    acts = rng.uniform(-0.3, 0.3, (steps // n_envs, n_envs, env.action_space.shape[0]))
    t = time.perf_counter()
    for a in acts:
        env.step(a)
    return steps / (time.perf_counter() - t)


class _OutOfTime(Exception):
    pass


def train_to_bar(model: str = "pitch", seed: int = 0, hyperparams: str | None = None,
                 max_steps: int | None = None, algo: str = "ddpg", preset: str | None = None,
                 max_minutes: float | None = None) -> dict:
    """Train ``algo`` (the default preset, or ``preset``, or ``hyperparams``' preset) until the
    bar is met or the budget ends (its steps, or ``max_minutes`` of wall time, checked at each
    evaluation): {"minutes", "steps" (None: not met), "budget", "steps_per_s"}."""
    from rlpilot.rl.hyperparams import resolve_train_config
    from rlpilot.rl.train import train

    cfg = resolve_train_config(model, preset, algo, hyperparams, seed=seed, timesteps=max_steps)
    t0, seen = time.perf_counter(), {"steps": 0}

    def on_eval(steps: int, res: dict) -> None:
        seen["steps"] = steps
        if max_minutes is not None and time.perf_counter() - t0 > 60.0 * max_minutes and not res["bar"]["ok"]:
            raise _OutOfTime

    with tempfile.TemporaryDirectory() as d:
        try:
            rep = train(cfg, Path(d) / "p.safetensors", Path(d) / "run", progress_bar=False, stop_at_bar=True,
                        model_kind=model, on_eval=on_eval)
        except _OutOfTime:
            wall = time.perf_counter() - t0
            return {"minutes": None, "steps": None, "budget": f"{max_minutes:g} min ({seen['steps']} steps)",
                    "steps_per_s": round(seen["steps"] / wall, 1)}
    hit = rep.get("bar_met_at")
    return {"minutes": hit["wall_s"] / 60.0 if hit else None, "steps": hit["timesteps"] if hit else None,
            "budget": f"{rep['timesteps']} steps", "steps_per_s": rep.get("steps_per_s")}


def minutes_to_bar(train_now: bool, model: str = "pitch", seed: int = 0,
                   max_steps: int | None = None, max_minutes: float | None = None) -> tuple[float | None, str]:
    if train_now:
        r = train_to_bar(model, seed, None, max_steps, max_minutes=max_minutes)
        return r["minutes"], "trained now" + (f", at {r['steps']} steps" if r["steps"] else f", {r['budget']}")
    if model == "6dof":
        return None, "the 6-DOF policy's figure: --to-bar"
    name = "ddpg_longitudinal.safetensors" if model == "longitudinal" else "ddpg.safetensors"
    p = ROOT / "policies" / name
    if not p.is_file():
        return None, f"no policies/{name}"
    from rlpilot.autopilot.policy_file import load_policy

    meta = load_policy(p).meta
    hit = meta.get("bar_met_at") or ({"wall_s": meta.get("wall_s")} if meta.get("bar", {}).get("ok") else None)
    return (hit["wall_s"] / 60.0 if hit and hit.get("wall_s") else None), f"from policies/{name} metadata"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", choices=("pitch", "longitudinal", "6dof"), default="pitch")
    ap.add_argument("--seed", type=int, default=0, help="the --to-bar run's seed")
    ap.add_argument("--seeds", type=int, nargs="+", default=None, metavar="S",
                    help="with --hyperparams: train each file from each of these seeds (default: --seed); "
                         "the default preset still trains from --seed")
    ap.add_argument("--steps", type=int, default=4000, help="measured steps per algorithm")
    ap.add_argument("--algos", default="ddpg,td3,sac,ppo,a2c")
    ap.add_argument("--to-bar", action="store_true", help="train default DDPG to the bar now (minutes)")
    ap.add_argument("--hyperparams", nargs="+", default=[], metavar="FILE",
                    help="with --to-bar: also train these presets (rl-zoo3 files) to the bar, beside the default")
    ap.add_argument("--max-steps", type=int, default=None, help="with --to-bar: cap every run at N steps")
    ap.add_argument("--max-minutes", type=float, default=None,
                    help="with --to-bar: end a run that has not met the bar after M minutes (6dof: default 60)")
    ap.add_argument("--throughput", nargs="+", default=[], metavar="FILE",
                    help="also measure the training env-steps/s of these presets' DDPG (rl-zoo3 files)")
    ap.add_argument("--sbx", action="store_true",
                    help="also measure SBX (sbx-rl, JAX) on the same presets: td3, sac and ddpg of --algos")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.hyperparams and not args.to_bar:
        ap.error("--hyperparams needs --to-bar")
    import torch

    torch.set_num_threads(1)
    rates = {a: steps_per_s(a, args.steps, args.model) for a in args.algos.split(",")}
    thr = {f: steps_per_s("ddpg", args.steps, args.model, f) for f in args.throughput}
    sb3 = steps_per_s("ddpg", args.steps, args.model, fused=False) if "ddpg" in rates else None
    sbx_rates = {a: sbx_steps_per_s(a, args.steps, args.model) for a in rates if a in ("td3", "sac", "ddpg")} \
        if args.sbx else {}
    if args.sbx and any(r is None for r in sbx_rates.values()):
        print("--sbx: expected sbx-rl to be installed (pip install sbx-rl), got no module 'sbx'", file=sys.stderr)
        return 2
    ev = evaluation_s() if args.model == "pitch" else None
    raw = env_steps_per_s(model=args.model)
    cap = args.max_minutes if args.max_minutes is not None else (60.0 if args.model in SHIPPED else None)
    mins, src = minutes_to_bar(args.to_bar, args.model, args.seed, args.max_steps, cap)
    shipped = None
    if args.to_bar and args.model in SHIPPED:  # the shipped policy's preset, beside the default DDPG
        preset, algo = SHIPPED[args.model]
        shipped = (preset, algo, train_to_bar(args.model, args.seed, None, args.max_steps, algo, preset, cap))
    seeds = args.seeds if args.seeds else [args.seed]
    others = {(f, s): train_to_bar(args.model, s, f, args.max_steps) for f in args.hyperparams for s in seeds}
    what = {"pitch": "", "longitudinal": "longitudinal ", "6dof": "6dof "}[args.model]
    from rlpilot.tables import render

    rows = [(f"{what}{'env alone (1 JSBSim aircraft, peer)' if args.model == '6dof' else 'batched env alone (8 envs, peer)'}",
             f"{raw:.0f}")]
    rows += [(f"{what}train {a} ({_config(args.model, a).preset} preset)", f"{r:.0f}") for a, r in rates.items()]
    if sb3 is not None:
        rows.insert(2, (f"{what}train ddpg (default preset), SB3's own update (peer of the fused one)", f"{sb3:.0f}"))
    rows += [(f"{what}train ddpg ({f})", f"{r:.0f}") for f, r in thr.items()]
    rows += [(f"{what}train {a}, SBX (JAX; no CAPS, no moving average)", f"{r:.0f}") for a, r in sbx_rates.items()]
    print(render(["what", "env-steps/s"], rows, align=["left", "right"]))
    if ev is not None:
        print(render(["one evaluation (policies/ddpg.safetensors, nominal scenario)", "s"],
                     [("runner, one case at a time (peer)", f"{ev[0]:.3f}"),
                      ("batch, every case at once (training's)", f"{ev[1]:.3f}")], align=["left", "right"]))
    bar_name = {"pitch": "quality bar", "longitudinal": "policy bar of issue 12", "6dof": "6-DOF policy bar"}[args.model]
    print(f"minutes to the {bar_name} ({what}default DDPG): "
          f"{'not met' if mins is None else f'{mins:.1f}'} ({src})")
    if shipped is not None:
        preset, algo, r = shipped
        m = "not met" if r["minutes"] is None else f"{r['minutes']:.1f}"
        at = f"at {r['steps']} steps" if r["steps"] else r["budget"]
        print(f"minutes to the same bar ({what}{algo.upper()}, preset {preset}, the shipped policy's): {m} ({at}, "
              f"{r['steps_per_s']} steps/s)")
    for (f, s), r in others.items():
        m = "not met" if r["minutes"] is None else f"{r['minutes']:.2f}"
        at = f"at {r['steps']} steps" if r["steps"] else r["budget"]
        print(f"minutes to the same bar ({what}DDPG, {f}, seed {s}): {m} ({at}, {r['steps_per_s']} steps/s)")
    for f in args.hyperparams if len(seeds) > 1 else []:
        mins_f = [others[(f, s)]["minutes"] for s in seeds]
        met = sorted(m for m in mins_f if m is not None)
        med = float(np.median([math.inf if m is None else m for m in mins_f]))
        print(f"  {f}: met on {len(met)} of {len(seeds)} seeds; median {'not met' if math.isinf(med) else f'{med:.2f}'} min"
              + (f", worst {'not met' if len(met) < len(seeds) else f'{met[-1]:.2f}'} min"))
    if args.json:
        print(json.dumps({"model": args.model, "steps_per_s": {a: round(r, 1) for a, r in rates.items()},
                          "env_steps_per_s": round(raw, 1),
                          "ddpg_sb3_update_steps_per_s": None if sb3 is None else round(sb3, 1),
                          "evaluation_s": None if ev is None else {"runner": round(ev[0], 4), "batch": round(ev[1], 4)},
                          "throughput": {f: round(r, 1) for f, r in thr.items()},
                          "sbx_steps_per_s": {a: round(r, 1) for a, r in sbx_rates.items()},
                          "minutes_to_bar": None if mins is None else round(mins, 2),
                          "minutes_to_bar_source": src,
                          "shipped_preset_to_bar": None if shipped is None else
                          {"preset": shipped[0], "algo": shipped[1], **shipped[2]},
                          "presets_to_bar": [dict(file=f, seed=s, **{k: (round(v, 2) if isinstance(v, float) else v)
                                                                      for k, v in r.items()})
                                             for (f, s), r in others.items()]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
