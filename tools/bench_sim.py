"""Benchmark the simulator: scalar env step vs gymnasium's Pendulum-v1, and batched physics.

Usage::

    python tools/bench_sim.py [--json] [--steps N] [--repeats R] [--model pitch|longitudinal|6dof]

``--model longitudinal`` measures ``rlpilot/Longitudinal-v0`` and the batched
``LongPlant`` instead (same keys; bar: env step <= 1.0x Pendulum-v1, batched >= 5 M/s).
``--model 6dof`` measures the JSBSim model (its own keys, below; default 2,000 steps).

Measures, in one process and interleaved so both see the same machine load:

- ``env_step_us``: one ``step`` of ``gymnasium.make("rlpilot/Pitch-v0")`` (default task,
  random actions, reset when an episode ends), µs per step;
- ``pendulum_step_us``: the same loop on ``gymnasium.make("Pendulum-v1")`` with the same
  (default) wrappers;
- ``plant_step_us``: one scalar ``Plant.step`` (physics alone: servo + 4 RK4 substeps);
- ``batched_steps_per_s``: aircraft-steps per second of ``Plant(n=N).step`` (numpy; the
  longitudinal model: its numba kernel), the best over the batch sizes, with each size in
  ``batched``. The plants come from the models' physics layers (``make_plant``).

``--model 6dof``, interleaved the same way (the vector envs' workers in processes of their
own; JSBSim flies one aircraft per ``FGFDMExec``, so there is no batch and no Pendulum row):

- ``plant_step_us``: one ``SixDofPlant.step`` (a 0.02 s period: four actuators, two substeps,
  6 JSBSim steps of 1/300 s; physics alone, ``models.get("6dof").physics.make_plant``) of
  the seed aircraft and of ``jsbsim:c172p``, small random commands about trim, and
  ``jsbsim_step_us``, the same per JSBSim step (a period / 6);
- ``long_plant_step_us``: one scalar 3-DOF ``LongPlant.step`` beside them;
- ``env_step_us``: one ``step`` of ``AircraftEnv(model="6dof")`` (the seed aircraft, default
  task, random actions, resets on episode end included: a reset trims a fresh FGFDMExec);
- ``vec_steps_per_s``: aircraft-steps per second, all workers together, of
  ``rlpilot.models.sixdof.vector.make_vec_env(n)`` for n = 1, 2, 4 (spawned workers, random
  actions as the env's, autoresets included; ``--steps`` aircraft-steps per run), against
  ``cpus``: the workers share the machine's cores with each other and with the parent.

Each figure is the best (fastest) of ``--repeats`` runs: the least disturbed by other
processes on a shared machine. ``--json`` prints one JSON object on the last line.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

BATCH_SIZES = (1_000, 10_000, 100_000)


def _time_env(env, actions: np.ndarray) -> float:
    """Seconds per step over ``actions`` (resets on episode end are included)."""
    env.reset(seed=0)
    step = env.step
    reset = env.reset
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            reset()
    return (time.perf_counter() - t0) / len(actions)


def _make(model: str, **kw):
    """The model's plant, from its physics layer (rlpilot/models/<name>/physics.py)."""
    from rlpilot import models

    return models.get(model).physics.make_plant(**kw)


def _time_plant(steps: int, model: str = "pitch") -> float:
    cmds = [float(c) for c in np.random.default_rng(0).uniform(-0.2, 0.2, steps)]
    if model == "longitudinal":
        plant = _make(model)
        plant.reset()
        de, step = plant.elevator, plant.step
        t0 = time.perf_counter()
        for c in cmds:
            step(de + 0.05 * c, 0.5 + c)
        return (time.perf_counter() - t0) / steps
    plant = _make(model)
    plant.reset(0.0, 0.0)
    step = plant.step
    t0 = time.perf_counter()
    for c in cmds:
        step(c)
    return (time.perf_counter() - t0) / steps


def _time_batched(n: int, frames: int, model: str = "pitch") -> float:
    """Aircraft-steps per second for a batch of ``n``."""
    rng = np.random.default_rng(1)
    if model == "longitudinal":
        plant = _make(model, n=n, aero_scale=1.0 + rng.uniform(-0.1, 0.1, (n, 4)), rng=rng)
        plant.reset()
        de, thr = plant.elevator + rng.uniform(-0.01, 0.01, n), rng.uniform(0.4, 0.6, n)
        plant.step(de, thr)
        t0 = time.perf_counter()
        for _ in range(frames):
            plant.step(de, thr)
        return n * frames / (time.perf_counter() - t0)
    plant = _make(model, n=n, aero_scale=1.0 + rng.uniform(-0.1, 0.1, (n, 4)), rng=rng)
    plant.reset(0.0, 0.0)
    cmd = rng.uniform(-0.2, 0.2, n)
    plant.step(cmd)  # warm up
    t0 = time.perf_counter()
    for _ in range(frames):
        plant.step(cmd)
    return n * frames / (time.perf_counter() - t0)


ENV_IDS = {"pitch": "rlpilot/Pitch-v0", "longitudinal": "rlpilot/Longitudinal-v0"}
MODELS = (*ENV_IDS, "6dof")
SIXDOF_AIRCRAFT = ("seed", "jsbsim:c172p")
VEC_WORKERS = (1, 2, 4)


def _time_vec(envs, actions: np.ndarray) -> float:
    """Aircraft-steps per second of the vector env ``envs`` over ``actions`` (frames, n, 4)."""
    envs.reset(seed=0)
    step = envs.step
    t0 = time.perf_counter()
    for a in actions:
        step(a)
    return actions.shape[0] * actions.shape[1] / (time.perf_counter() - t0)


def run_6dof(steps: int = 2_000, repeats: int = 3) -> dict:
    """The ``--model 6dof`` figures (module docstring)."""
    import jsbsim

    from rlpilot.models.sixdof.vector import CONTEXT, make_vec_env
    from rlpilot.rl.env import AircraftEnv

    rng = np.random.default_rng(0)
    noise = rng.uniform(-0.02, 0.02, (steps, 4))
    plants = {ac: _make("6dof", aircraft=ac) for ac in SIXDOF_AIRCRAFT}
    cmds = {ac: [tuple(float(x) for x in np.add(p.trim.controls, n)) for n in noise] for ac, p in plants.items()}
    env = AircraftEnv(model="6dof")
    a_env = rng.uniform(-1, 1, (steps, 4)).astype(np.float32)
    vecs = {}
    try:
        for n in VEC_WORKERS:  # started once (spawn: about a second each), timed in the loop
            vecs[n] = make_vec_env(n)
        a_vec = {n: rng.uniform(-1, 1, (max(1, steps // n), n, 4)).astype(np.float32) for n in VEC_WORKERS}
        plant_t = {ac: [] for ac in SIXDOF_AIRCRAFT}
        long_t, env_t, vec_r = [], [], {n: [] for n in VEC_WORKERS}
        for _ in range(repeats):  # interleaved: all see the same load
            for ac, p in plants.items():
                p.reset()
                step = p.step
                t0 = time.perf_counter()
                for c in cmds[ac]:
                    step(*c)
                plant_t[ac].append((time.perf_counter() - t0) / steps)
            long_t.append(_time_plant(steps, "longitudinal"))
            env_t.append(_time_env(env, a_env))
            for n, envs in vecs.items():
                vec_r[n].append(_time_vec(envs, a_vec[n]))
    finally:
        for envs in vecs.values():
            envs.close()
    env.close()
    per_period = {ac: p.substeps * p.jsb_per_substep for ac, p in plants.items()}
    return {
        "model": "6dof",
        "plant_step_us": {ac: round(min(t) * 1e6, 2) for ac, t in plant_t.items()},
        "jsbsim_step_us": {ac: round(min(t) * 1e6 / per_period[ac], 2) for ac, t in plant_t.items()},
        "long_plant_step_us": round(min(long_t) * 1e6, 2),
        "env_step_us": round(min(env_t) * 1e6, 2),
        "vec_steps_per_s": {str(n): round(max(v)) for n, v in vec_r.items()},
        "vec_context": CONTEXT,
        "cpus": os.cpu_count(),
        "steps": steps,
        "repeats": repeats,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "jsbsim": jsbsim.__version__,
    }


def format_6dof(r: dict) -> str:
    rows = [(f"SixDofPlant.step, {ac} (physics only, 0.02 s)",
             f"{r['plant_step_us'][ac]:.2f} us ({r['jsbsim_step_us'][ac]:.2f} us per JSBSim step)")
            for ac in r["plant_step_us"]]
    rows.append(("scalar LongPlant.step (3-DOF, physics only)", f"{r['long_plant_step_us']:.2f} us"))
    rows.append(("rlpilot/Attitude-v0 env.step (AircraftEnv, seed)", f"{r['env_step_us']:.2f} us"))
    one = 1e6 / r["env_step_us"]  # steps/s of the one in-process env
    rows += [(f"make_vec_env(n={n}) aggregate", f"{v:,.0f} steps/s ({v / one:.2f}x one env)")
             for n, v in r["vec_steps_per_s"].items()]
    from rlpilot.tables import render

    return "\n".join([render(["measurement", "result"], rows, align="left"),
                      f"(best of {r['repeats']} runs of {r['steps']:,} steps; vector env: {r['vec_context']} workers "
                      f"on {r['cpus']} CPUs; python {r['python']}, numpy {r['numpy']}, jsbsim {r['jsbsim']})"])


def run(steps: int = 20_000, repeats: int = 3, model: str = "pitch") -> dict:
    if model == "6dof":
        return run_6dof(steps, repeats)
    import gymnasium as gym

    import rlpilot.rl  # noqa: F401  (registers rlpilot/Pitch-v0 and rlpilot/Longitudinal-v0)

    env = gym.make(ENV_IDS[model])
    pend = gym.make("Pendulum-v1")
    rng = np.random.default_rng(0)
    a_env = rng.uniform(-1, 1, (steps,) + env.action_space.shape).astype(env.action_space.dtype)
    a_pend = rng.uniform(-2, 2, (steps,) + pend.action_space.shape).astype(pend.action_space.dtype)
    env_t, pend_t, plant_t = [], [], []
    for _ in range(repeats):  # interleaved: both see the same load
        env_t.append(_time_env(env, a_env))
        pend_t.append(_time_env(pend, a_pend))
        plant_t.append(_time_plant(steps, model))
    env.close()
    pend.close()
    batched = {}
    for n in BATCH_SIZES:
        frames = max(20, int(2_000_000 / n))
        batched[n] = max(_time_batched(n, frames, model) for _ in range(repeats))
    env_us, pend_us = min(env_t) * 1e6, min(pend_t) * 1e6
    out = {
        "env_step_us": round(env_us, 2),
        "pendulum_step_us": round(pend_us, 2),
        "ratio_vs_pendulum": round(env_us / pend_us, 3),
        "plant_step_us": round(min(plant_t) * 1e6, 2),
        "batched_steps_per_s": round(max(batched.values())),
        "batched": {str(n): round(v) for n, v in batched.items()},
        "steps": steps,
        "repeats": repeats,
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    if model != "pitch":  # the pitch JSON keeps exactly its keys
        out["model"] = model
        out["kernel"] = "numba"  # rlpilot/sim/longitudinal/kernel.py, compiled (one aircraft = a batch of one)
    return out


def format_table(r: dict) -> str:
    if r.get("model") == "6dof":
        return format_6dof(r)
    long = r.get("model") == "longitudinal"
    env, plant = ("Longitudinal-v0", "LongPlant") if long else ("Pitch-v0", "Plant")
    rows = [
        (f"rlpilot/{env} env.step", f"{r['env_step_us']:.2f} us"),
        ("Pendulum-v1 env.step (same wrappers)", f"{r['pendulum_step_us']:.2f} us"),
        (f"ratio {env} / Pendulum-v1", f"{r['ratio_vs_pendulum']:.3f}"),
        (f"scalar {plant}.step (physics only)", f"{r['plant_step_us']:.2f} us"),
    ]
    rows += [(f"batched {plant}(n={int(n):,}).step", f"{v / 1e6:.2f} M aircraft-steps/s")
             for n, v in r["batched"].items()]
    from rlpilot.tables import render

    lines = [render(["measurement", "result"], rows, align="left")]
    kernel = f", LongPlant kernel {r['kernel']}" if "kernel" in r else ""  # before: jit or fused
    lines.append(f"(best of {r['repeats']} runs of {r['steps']:,} steps; python {r['python']}, "
                 f"numpy {r['numpy']}{kernel})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    p.add_argument("--steps", type=int, default=None, help="env steps per run (default 20000; 6dof: 2000)")
    p.add_argument("--repeats", type=int, default=3, help="runs per figure; the best is kept (default 3)")
    p.add_argument("--model", choices=MODELS, default="pitch",
                   help="pitch (default), longitudinal or 6dof")
    args = p.parse_args(argv)
    if args.steps is None:
        args.steps = 2_000 if args.model == "6dof" else 20_000
    if args.steps < 100 or args.repeats < 1:
        p.error(f"expected --steps >= 100 and --repeats >= 1, got {args.steps} and {args.repeats}")
    r = run(args.steps, args.repeats, args.model)
    print(format_table(r))
    if args.json:
        print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
