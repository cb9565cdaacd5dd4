"""The 6-DOF model's training (``rlpilot train --model 6dof``; the learning layer re-exports
these names for the training engines, rlpilot/rl/train.py):

- presets as data (:data:`TRAIN_PRESETS`): ``default`` for TD3, SAC and DDPG on the task
  preset ``default`` (random starts and goals, goal changes, the aircraft's variation, all four
  turbulence levels; learning.py), one JSBSim aircraft per env (:func:`make_vec_env`: in
  processes where ``n_envs`` > 1, rlpilot/models/sixdof/vector.py);
- the policy file's meta part (``"model": "6dof"``, the aircraft and its airspeed range) and
  its check (:func:`check_policy_meta`, called by rlpilot/autopilot/policy_meta.py);
- the checkpoint ranking: every candidate flies the ``nominal`` steps (evaluation.py); its
  score is the policy bar's (:func:`rlpilot.models.sixdof.evaluation.rank`), and one that
  meets it flies ``perturbed`` and ``gusty`` too.
"""

from __future__ import annotations

from typing import Any

from rlpilot.rl.train_callback import evaluate_model
from rlpilot.rl.train_config import TrainConfig

PRESETS = ("default", "banded", "coordinated")
LAYOUT = "att2"  # the observation layout (learning.py's module docstring); files of the 19-value one are refused
PRESET_NOTE = " for --model 6dof"
PRESET_HINT = ""
TRAIN_TASK = "default"
EVAL_WORKERS = False  # its evaluation runs in the training loop
LOG_FIGURES = ("roll settle s", "pitch settle s", "airspeed settle s", "beta max deg")
TUNE_FIGURES = ("roll settle s", "pitch settle s", "airspeed settle s")
HYPERPARAMS_COMMENT = "aileron, elevator, throttle and rudder on JSBSim (rlpilot train --model 6dof)"

# One aircraft per env and one gradient step per transition: the update (not JSBSim, 77 µs a
# step) is the cost. 128×128 networks. A first TD3 run without CAPS (a plain SB3 script, the
# same hyper-parameters) succeeded on 5 of 10 calm Bøhn episodes at 125k steps, with a
# control variation of 21 against the PID's 0.03: CAPS (λ 0.5, 0.5, as the longitudinal
# preset) is on here for that (docs/sixdof.md, "Training").
_OFF = dict(task="default", gamma=0.99, learning_rate=1e-3, actor_net=(128, 128), critic_net=(128, 128),
            n_envs=1, gradient_steps=1, batch_size=256, buffer_size=500_000, learning_starts=2_000,
            action_noise=0.1, timesteps=600_000, eval_every=25_000, ema_steps=10_000, caps_lambda_t=0.5,
            caps_lambda_s=0.5)

TRAIN_PRESETS: dict[tuple[str, str], TrainConfig] = {
    ("default", "td3"): TrainConfig(algo="td3", **_OFF),
    ("default", "ddpg"): TrainConfig(algo="ddpg", **_OFF),
    ("default", "sac"): TrainConfig(algo="sac", **{**_OFF, "action_noise": 0.0}),
    # the reward's ``banded`` preset (learning.py: a bonus inside the settling bands), γ 0.98
    ("banded", "td3"): TrainConfig(algo="td3", preset="banded", env_kwargs={"reward": "banded"},
                                   **{**_OFF, "gamma": 0.98}),
    # the rudder flown by the turn coordinator (learning.py, "Action Space"), the banded reward, γ 0.98
    ("coordinated", "td3"): TrainConfig(algo="td3", preset="coordinated",
                                        env_kwargs={"reward": "banded", "rudder": "coordinator"},
                                        **{**_OFF, "gamma": 0.98}),
    ("coordinated", "ppo"): TrainConfig(algo="ppo", preset="coordinated", task="default",
                                        env_kwargs={"reward": "banded", "rudder": "coordinator"},
                                        gamma=0.99, learning_rate=3e-4, actor_net=(64, 64), critic_net=(64, 64),
                                        n_envs=8, n_steps=256, batch_size=256, timesteps=10_000_000,
                                        eval_every=100_000, log_std_init=-1.2),
}


def make_vec_env(model: Any, n_envs: int, task: Any, seed: int = 0) -> Any:
    """The training env: ``n_envs`` attitude envs (one in this process; more in spawned
    processes), as a stable-baselines3 VecEnv with the aircraft as ``env.aircraft``."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from rlpilot.models.sixdof.aircraft import aircraft_for
    from rlpilot.models.sixdof.vector import env_factory

    if n_envs < 1:
        raise ValueError(f"expected n_envs >= 1, got {n_envs}")
    fns = [env_factory("seed", task, seed=seed + i) for i in range(n_envs)]
    env = DummyVecEnv(fns) if n_envs == 1 else SubprocVecEnv(fns, start_method="spawn")
    env.aircraft = aircraft_for(task, None)
    return env


def meta_part(task: Any, aircraft: Any) -> dict[str, Any]:
    """The model, the aircraft and its airspeed range (the observation's middle)."""
    from rlpilot.models.sixdof.aircraft import aircraft_for, v_range_of

    ac = aircraft_for(task, aircraft if isinstance(aircraft, str) else None)
    lo, hi = task.v_goal_range_m_s or v_range_of(ac.name, ac.cfg)
    return {"model": "6dof", "aircraft": ac.name, "v_range_m_s": [float(lo), float(hi)], "rudder": task.rudder}


def check_policy_meta(meta: dict[str, Any]) -> None:
    """A 6-DOF policy file's own keys (rlpilot/autopilot/policy_meta.py calls it): the
    observation (its bound), the action block, the aircraft and its airspeed range."""
    from rlpilot.autopilot.policy_meta import MetaError, check_action
    from rlpilot.sim.sixdof.fdm import SEED, is_jsbsim

    obs = meta.get("observation")
    if not (isinstance(obs, dict) and set(obs) == {"bound", "layout"} and isinstance(obs["bound"], (int, float))
            and 0 < float(obs["bound"]) <= 100 and obs["layout"] == LAYOUT):
        raise MetaError(f"meta observation: expected {{\"bound\": 0 < x <= 100, \"layout\": \"{LAYOUT}\"}} (the "
                        f"attitude layout), got {obs!r:.80}")
    check_action(meta.get("action"))
    ac = meta.get("aircraft")
    if not (isinstance(ac, str) and (ac == SEED or is_jsbsim(ac)) and len(ac) <= 64):
        raise MetaError(f"meta aircraft: expected 'seed' or 'jsbsim:NAME', got {ac!r:.60}")
    if meta.get("rudder", "policy") not in ("policy", "coordinator"):
        raise MetaError(f"meta rudder: expected 'policy' or 'coordinator', got {meta.get('rudder')!r:.40}")
    vr = meta.get("v_range_m_s")
    if not (isinstance(vr, list) and len(vr) == 2 and all(isinstance(v, (int, float)) for v in vr)
            and 1.0 <= vr[0] < vr[1] <= 150.0):
        raise MetaError(f"meta v_range_m_s: expected [low, high] in 1..150 m/s, low < high, got {vr!r:.60}")


evaluate = evaluate_model  # the checkpoint ranking (rl/train_callback.py: the model's bar, then off nominal)


def show(res: dict[str, Any]) -> str:
    """One line of an evaluation's worst figures."""
    w = res["summary"]["worst"]

    def f(k: str) -> str:
        v = w.get(k)
        return "-" if v is None else f"{v:.2f}"

    return (f"roll settle {f('roll settle s')} s, pitch settle {f('pitch settle s')} s, airspeed settle "
            f"{f('airspeed settle s')} s, |beta| {f('beta max deg')} deg, ended {w.get('ended', '-')}")


def trained_line(rep: dict[str, Any]) -> str:
    """What ``rlpilot train`` prints at the end."""
    return (f"wrote {rep['out']}: 6dof {rep['algo']}/{rep['preset']}, {rep['timesteps']} steps in "
            f"{rep['wall_s']:.0f} s ({rep['steps_per_s']:.0f} steps/s); best at step {rep['best_step']}: "
            f"{show({'summary': {'worst': rep['best']}})}; policy bar {'met' if rep['bar_ok'] else 'not met'}")
