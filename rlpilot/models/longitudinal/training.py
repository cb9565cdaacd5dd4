"""The longitudinal model's training data (part of its learning layer, learning.py; the same
names as the pitch model's, rlpilot/models/pitch/training.py):

- presets as data (:data:`TRAIN_PRESETS`): ``default`` per algorithm, on the task preset
  ``train`` (the pitch default's hyper-parameters; the task's observation, reward,
  randomisation and goals are the task's);
- the policy file's meta part: ``"model": "longitudinal"`` and the ``throttle`` block;
- the checkpoint ranking: the policy bar of issue 12 (:mod:`rlpilot.models.longitudinal.bar`)
  on the longitudinal ``nominal`` scenario, and for a candidate that meets it the
  off-nominal bar on ``perturbed`` and ``gusty``.
"""

from __future__ import annotations

from typing import Any

from rlpilot.rl.train_config import TrainConfig
from rlpilot.rl.train_callback import evaluate_model

PRESETS = ("default",)
PRESET_NOTE = " for --model longitudinal"
PRESET_HINT = " (the seed preset is the thesis' pure-pitch agent)"
TRAIN_TASK = "train"
EVAL_WORKERS = False  # its evaluation runs in the training loop
LOG_FIGURES = None  # every figure of the evaluation's worst case
TUNE_FIGURES = ("theta_settle_s", "theta_overshoot_pct", "theta_sse_deg", "elevator_tv_deg_s")
HYPERPARAMS_COMMENT = "elevator and throttle (rlpilot train --model longitudinal)"

# γ 0.98, the pitch default's. (With the airspeed error alone in the reward, 0.98 had not
# learned which way the throttle moves the airspeed by 180k steps and 0.99 was used; the
# training reward's v_progress term makes that signal immediate, and 0.99 was no better
# with it: docs/training.md, "Runs".)
# 700k steps: seed 2 met the policy bar at 395k, seed 0 at 645k (docs/training.md, "Runs").
_OFF = dict(task="train", gamma=0.98, timesteps=700_000, eval_every=5_000, ema_steps=5_000,
            caps_lambda_t=0.5, caps_lambda_s=0.5)

TRAIN_PRESETS: dict[tuple[str, str], TrainConfig] = {
    ("default", "ddpg"): TrainConfig(algo="ddpg", **_OFF),
    ("default", "td3"): TrainConfig(algo="td3", **_OFF),
    ("default", "sac"): TrainConfig(algo="sac", **_OFF),
    ("default", "ppo"): TrainConfig(algo="ppo", task="train", learning_rate=3e-4, n_envs=16,
                                    n_steps=256, batch_size=512, timesteps=2_000_000, eval_every=20_000),
    ("default", "a2c"): TrainConfig(algo="a2c", task="train", learning_rate=7e-4, n_envs=16,
                                    n_steps=8, timesteps=2_000_000, eval_every=20_000),
}


def meta_part(task: Any, aircraft: Any) -> dict[str, Any]:
    """The model (the files without one are pitch files) and the throttle's limits."""
    from rlpilot.autopilot.limits import ThrottleLimits

    thr = ThrottleLimits.from_config(aircraft)
    return {"model": "longitudinal", "throttle": {"low": thr.low, "high": thr.high,
                                                  "rate_limit_per_s": thr.rate_limit_per_s, "dt_s": thr.dt_s}}


evaluate = evaluate_model  # the checkpoint ranking (rl/train_callback.py: the model's bar, then off nominal)


def show(res: dict[str, Any]) -> str:
    """One line of a longitudinal evaluation's worst figures."""
    w = res["summary"]["worst"]

    def f(k: str, nd: int = 2) -> str:
        v = w.get(k)
        return "-" if v is None else f"{v:.{nd}f}"

    return (f"settle {f('theta_settle_s')} s, OS {f('theta_overshoot_pct')} %, SSE {f('theta_sse_deg', 3)} deg, "
            f"|dV| {f('v_dev_max_m_s')} m/s, speed settle/limit {f('speed_settle_vs_limit')}, "
            f"V SSE {f('v_sse_m_s', 3)} m/s, TV {f('elevator_tv_deg_s')} deg/s, thr TV {f('throttle_tv_per_s', 3)}/s"
            + (f", off-nominal cases within {res['off_nominal_within']}" if res.get("off_nominal_within") else ""))


def trained_line(rep: dict[str, Any]) -> str:
    """What ``rlpilot train`` prints at the end."""
    return (f"wrote {rep['out']}: longitudinal {rep['algo']}/{rep['preset']}, {rep['timesteps']} steps in "
            f"{rep['wall_s']:.0f} s ({rep['steps_per_s']:.0f} steps/s); best at step {rep['best_step']}: "
            f"{show({'summary': {'worst': rep['best']}})}; policy bar {'met' if rep['bar_ok'] else 'not met'}")
