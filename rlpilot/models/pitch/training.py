"""The pitch model's training data (part of its learning layer, learning.py): the presets
of ``rlpilot train`` per algorithm (``seed`` = the thesis' final agent, §5.4/§6.1;
``default`` = the best we know), the policy file's meta part, the checkpoint ranking and
the lines training prints."""

from __future__ import annotations

from typing import Any

from rlpilot.rl.train_callback import evaluate_model, fmt
from rlpilot.rl.train_config import TrainConfig

PRESETS = ("seed", "default")
PRESET_NOTE = ""
PRESET_HINT = ""
#: the task ``rlpilot export`` assumes for a checkpoint without its run's config.json
TRAIN_TASK = "default"
#: the periodic evaluations may run in a second process (rl/evaluation.py)
EVAL_WORKERS = True
#: the worst-case figures logged per evaluation (progress.csv, TensorBoard) and shown by tune
LOG_FIGURES = ("settling_time_s", "overshoot_pct", "sse_deg", "elevator_tv_deg_s")
TUNE_FIGURES = LOG_FIGURES
HYPERPARAMS_COMMENT = "pitch: the elevator (rlpilot train --model pitch)"

_SEED_COMMON = dict(
    preset="seed", task="seed", gamma=0.99, learning_rate=1e-4, buffer_size=1_000_000,
    # §5.4/§6.1: "300 neurons in each layer for the actor and 400 ... in the critic"
    # (§4.4 says the opposite; we follow the final agent's description).
    actor_net=(300, 300), critic_net=(400, 400), n_envs=1, batch_size=128,
    learning_starts=1_000, gradient_steps=1, action_noise=0.1, timesteps=100_000)

# the default preset's off-policy budget. (Linear learning-rate / noise decay,
# lr_final_fraction=0.1 and action_noise_final=0.05, was tried on three seeds and did
# worse at 110k steps than constant rates: it is available but off.)
_DEFAULT_OFF = dict(timesteps=200_000, eval_every=1_000, ema_steps=5_000)

TRAIN_PRESETS: dict[tuple[str, str], TrainConfig] = {
    ("seed", "ddpg"): TrainConfig(algo="ddpg", **_SEED_COMMON),
    ("seed", "td3"): TrainConfig(algo="td3", **_SEED_COMMON),
    ("seed", "sac"): TrainConfig(algo="sac", **_SEED_COMMON),
    ("seed", "ppo"): TrainConfig(algo="ppo", **{**_SEED_COMMON, "n_envs": 8, "batch_size": 256}),
    ("seed", "a2c"): TrainConfig(algo="a2c", **{**_SEED_COMMON, "n_envs": 8, "n_steps": 8}),
    ("default", "ddpg"): TrainConfig(algo="ddpg", caps_lambda_t=0.5, caps_lambda_s=0.5, **_DEFAULT_OFF),
    ("default", "td3"): TrainConfig(algo="td3", caps_lambda_t=0.5, caps_lambda_s=0.5, **_DEFAULT_OFF),
    ("default", "sac"): TrainConfig(algo="sac", caps_lambda_t=0.5, caps_lambda_s=0.5, **_DEFAULT_OFF),
    ("default", "ppo"): TrainConfig(algo="ppo", learning_rate=3e-4, gamma=0.98, n_envs=16,
                                    n_steps=256, batch_size=512, timesteps=1_000_000),
    ("default", "a2c"): TrainConfig(algo="a2c", learning_rate=7e-4, gamma=0.98, n_envs=16,
                                    n_steps=8, timesteps=1_000_000),
}


def meta_part(task: Any, aircraft: Any) -> dict[str, Any]:
    """What a pitch policy file's meta has beyond the shared keys: nothing (the files that
    name no model are pitch files)."""
    return {}


evaluate = evaluate_model  # the checkpoint ranking (rl/train_callback.py)


def show(res: dict[str, Any]) -> str:
    w = res["summary"]["worst"]
    return (f"settle {fmt(w.get('settling_time_s'))} s, overshoot {fmt(w.get('overshoot_pct'))} %, "
            f"sse {fmt(w.get('sse_deg'), 3)} deg, tv {fmt(w.get('elevator_tv_deg_s'))} deg/s")


def trained_line(rep: dict[str, Any]) -> str:
    """What ``rlpilot train`` prints at the end."""
    b = rep["best"]
    return (f"wrote {rep['out']}: {rep['algo']}/{rep['preset']}, {rep['timesteps']} steps in "
            f"{rep['wall_s']:.0f} s ({rep['steps_per_s']:.0f} steps/s); best at step {rep['best_step']}: "
            f"settle {fmt(b.get('settling_time_s'))} s, overshoot {fmt(b.get('overshoot_pct'))} %, "
            f"SSE {fmt(b.get('sse_deg'), 3)} deg, elevator TV {fmt(b.get('elevator_tv_deg_s'))} deg/s; "
            f"quality bar {'met' if rep['bar_ok'] else 'not met'}")
