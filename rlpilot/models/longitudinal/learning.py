"""The longitudinal model's learning layer: ``rlpilot/Longitudinal-v0``, pitch and airspeed
tracking with the elevator and the throttle (what :mod:`rlpilot.rl` flies and trains for
this model; the layer's functions are those of the pitch model's, rlpilot/models/pitch/learning.py).

## Description
The agent flies the seed thesis' 700 kg aircraft in longitudinal flight (3 DOF: u, w, q, θ,
x, h; rlpilot.sim.longitudinal, the same physics ``rlpilot eval --model longitudinal``
flies) with the elevator and the throttle, to hold a pitch goal θ_goal and an airspeed goal
V_goal drawn per episode (and changed once mid-episode with ``goal_change_prob``).

## Action Space
``Box(-1, 1, (2,), float32)``: (elevator, throttle). ``rate`` mode (default): elevator rate =
a₀ × 60°/s and throttle rate = a₁ × the throttle rate limit (0.5 /s), integrated into the
commands; ``deflection``: elevator = a₀ × 15°, throttle = (a₁ + 1)/2. Both pass
rlpilot.autopilot.limits (``ElevatorLimits``, ``ThrottleLimits``: 0..1 and the rate limit).

## Observation Space
``Box(-b, b, (d,), float32)``, a layout of rlpilot.autopilot.observation for this model:

| layout | components |
|---|---|
| long_default (default) | e/2°, q/(20°/s), I/I_max, e_V/(2 m/s), I_V/I_V_max, (δe_prev − δe_trim)/15°, (throttle_prev − throttle_trim)/0.5, θ_goal/10°, (V_goal − 51 m/s)/9 m/s |
| long_rel | long_default with the elevator term from the estimated trim: (δe_prev + d − δe_trim(α))/15° (d: the pitching-moment observer's estimate, equivalent elevator; needs α) |
| long_est (the ``train`` preset's: what ``rlpilot train --model longitudinal`` trains) | long_rel with the throttle term from the estimated trim too: (throttle_prev + d_T − throttle_trim)/0.5 (d_T: the thrust observer's estimate) |
| long_raw | q [deg/s], e [deg], θ [deg], e_V [m/s], V [m/s], δe_prev [deg], throttle_prev |

e = θ_goal − θ, e_V = V_goal − V; the trim is the nominal model's at the goal pair.

## Rewards
A weighted sum of named blocks (:mod:`rlpilot.models.longitudinal.rewards`; ``default``:
−0.25|e|° − 0.1|e_V| − 0.0005 q² − 0.05 Σa² − 0.2 Σ|Δa| + 0.3 inside 0.1° + 0.3 inside
0.5 m/s). An early end subtracts ``terminal_penalty``.

## Starting State
Trimmed on the plant being flown at V0 ~ U(V-goal range) and a flight-path angle
(``level``: 0; ``random``: U(±3°), 0 where the engine cannot hold it); the servo and engine
at that trim, the previous commands at the nominal model's trim.
``reset(options={"theta_goal_deg": g, "v_goal_m_s": v, "v0_m_s": v0, "gamma0_deg": g0,
"nominal": True})`` sets an exact case (a goal given switches randomisation off).

## Episode End
Terminated when |θ| > envelope_deg (10°) or |α| > the stall limit (``[envelope]
alpha_max_deg``, 12°); truncated after ``episode_steps`` (1000 = 20 s).

## Arguments
``gymnasium.make("rlpilot/Longitudinal-v0", task="default"|"default_nominal"|"train"|Task,
aircraft=None, **task_overrides)``. The default task (``default``) has the shipped policy's
goal range (±8°) and randomisation; the shipped policy trained on ``task="train"``, which
adds the ``long_est`` observation, the ``train`` reward and level starts at 42..56 m/s
(``TRAIN_ONLY_FIELDS`` says why ``default`` keeps its own). ``info``: theta_rad, q_rad_s,
airspeed_m_s, alpha_rad, h_m, elevator_rad, throttle, theta_goal_rad, v_goal_m_s,
elevator_cmd_rad, throttle_cmd.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rlpilot.autopilot.limits import ElevatorLimits, ThrottleLimits
from rlpilot.autopilot.trim_table import trim_table
from rlpilot.autopilot.observation import LongObservationSpec, LongObserver
from rlpilot.models.longitudinal.rewards import RewardInputs, get_reward
from rlpilot.rl.reward import total
from rlpilot.rl.task import RAD, TaskConfig
from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.longitudinal import LongPlant


# -- the task ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Task(TaskConfig):
    """One longitudinal task: the shared fields (rl/task.py) and the longitudinal part.

    Attributes:
        observation: layout and scaling (autopilot/observation.py, ``long_*`` layouts).
        action_mode: ``rate`` or ``deflection`` for both actions (autopilot/limits.py
            ``ActionSpec``: elevator as the pitch task, throttle 0..1 alike).
        goal_range_deg: ±8°, the range the evaluation steps to and the ``train`` preset
            (the shipped policy's) uses.
        v_goal_range_m_s: V_goal ~ U(range); None = the aircraft's ``[envelope]`` airspeeds.
        start: ``level`` = trimmed level flight at V0 ~ U(V-goal range); ``random`` = trimmed
            at V0 and a flight-path angle ~ U(±start_gamma_deg) (clipped to what the engine holds).
        start_gamma_deg: see ``start``.
        alpha_limit_deg: |α| beyond this is a stall and ends the episode; None = the
            aircraft's ``[envelope] alpha_max_deg`` (12°).
        episode_steps: steps until truncation (dt = 0.02 s): 1000.
        mass_pct, thrust_pct: per-episode mass and thrust scale drawn in 1 ± this %.
        corner_mass_thrust: on a corner plant (``aero_corner_prob``), the mass and thrust
            scales at their corners too (1 ± ``mass_pct``, 1 ± ``thrust_pct``, random
            signs): the evaluation's ``heavy-weak`` and ``light-strong`` plants are such
            corners (without it, each aero corner comes in 1 of 64 episodes at any
            mass and thrust).
    """

    OPTIONS = ("theta_goal_deg", "v_goal_m_s", "v0_m_s", "gamma0_deg", "nominal")
    GOALS = ("goal", "v_goal")

    observation: LongObservationSpec = field(default_factory=LongObservationSpec)
    episode_steps: int = 1000
    v_goal_range_m_s: tuple[float, float] | None = None
    start_gamma_deg: float = 3.0
    alpha_limit_deg: float | None = None
    mass_pct: float = 0.0
    thrust_pct: float = 0.0
    corner_mass_thrust: bool = False

    def check_part(self) -> None:
        if self.v_goal_range_m_s is not None and not 0 < self.v_goal_range_m_s[0] <= self.v_goal_range_m_s[1]:
            raise ValueError(f"expected 0 < v_goal_range_m_s[0] <= [1], got {self.v_goal_range_m_s}")
        for k in ("mass_pct", "thrust_pct", "aero_pct"):
            if not 0 <= getattr(self, k) < 100:
                raise ValueError(f"expected {k} in [0, 100), got {getattr(self, k)!r}")
        if self.episode_steps < 1:
            raise ValueError(f"expected episode_steps >= 1, got {self.episode_steps!r}")
        get_reward(self.reward)  # validates

    def draw_start(self, rng: np.random.Generator, opts: dict[str, Any], v_range: tuple[float, float] = (42.0, 60.0),
                   **ctx: Any) -> tuple[dict[str, Any], bool]:
        """The goal pair and the start (V0, γ0); ``v_range``: the V-goal range."""
        lo, hi = self.goal_range_deg
        vlo, vhi = v_range
        got = {"theta_goal_deg": float(rng.uniform(lo, hi)), "v_goal_m_s": float(rng.uniform(vlo, vhi)),
               "v0_m_s": float(rng.uniform(vlo, vhi)),
               "gamma0_deg": float(rng.uniform(-self.start_gamma_deg, self.start_gamma_deg))
               if self.start == "random" else 0.0}
        env = self.envelope_deg
        for key, rng_lo, rng_hi in (("theta_goal_deg", -env, env), ("v_goal_m_s", vlo, vhi), ("v0_m_s", vlo, vhi),
                                    ("gamma0_deg", -env, env)):
            if key in opts:
                x = float(opts[key])
                if not rng_lo <= x <= rng_hi:
                    raise ValueError(f"expected {key} in [{rng_lo:g}, {rng_hi:g}], got {x!r}")
                got[key] = x
        nominal = bool(opts.get("nominal", False)) or "theta_goal_deg" in opts or "v_goal_m_s" in opts
        return {"goal": got["theta_goal_deg"] * RAD, "v_goal": got["v_goal_m_s"], "v0": got["v0_m_s"],
                "gamma0": got["gamma0_deg"] * RAD}, nominal

    def draw_scales(self, rng: np.random.Generator, nominal: bool, corner: bool) -> dict[str, float]:
        mass = 1.0 if nominal or self.mass_pct == 0 else float(1.0 + rng.uniform(-1, 1) * self.mass_pct / 100)
        thrust = 1.0 if nominal or self.thrust_pct == 0 else float(1.0 + rng.uniform(-1, 1) * self.thrust_pct / 100)
        if corner and self.corner_mass_thrust:
            mass = float(1.0 + rng.choice((-1.0, 1.0)) * self.mass_pct / 100)
            thrust = float(1.0 + rng.choice((-1.0, 1.0)) * self.thrust_pct / 100)
        return {"mass_scale": mass, "thrust_scale": thrust}

    def draw_goals2(self, rng: np.random.Generator, part: dict[str, Any], v_range: tuple[float, float] = (42.0, 60.0),
                    **ctx: Any) -> dict[str, float]:
        g2, vg2 = float(rng.uniform(*self.goal_range_deg)), float(rng.uniform(*v_range))
        return {"goal2": g2 * RAD, "v_goal2": vg2}


#: What the ``train`` preset (the shipped policy's task, ``rlpilot train --model
#: longitudinal``) sets unlike ``default`` (the env's default task; the goal range and the
#: randomisation are the same). They are choices of the shipped training (docs/training.md,
#: "The task"): the ``long_est`` observation (both trim estimators), the ``train`` reward (the
#: policy bar's precision bonuses) and level starts at 42..56 m/s (what every randomised plant
#: can hold); ``default`` keeps the plain ``long_default`` observation and ``default`` reward
#: and starts anywhere in the airspeed envelope, climbing or descending. ``task="train"`` is the
#: shipped policy's task. tests/test_task_defaults.py keeps this list equal to the presets.
TRAIN_ONLY_FIELDS = ("observation", "reward", "start", "v_goal_range_m_s")

TASK_PRESETS: dict[str, Task] = {
    # randomised as the pitch default (±20 % moment coefficients, corners, servo lag, gusts,
    # noise) plus mass ±10 % and thrust ±15 %.
    "default": Task(aero_pct=20.0, aero_corner_prob=0.25, lag_s_range=(0.0, 0.05), mass_pct=10.0,
                    thrust_pct=15.0, gust_prob=0.3, noise_prob=0.3),
    "default_nominal": Task(),
    # what `rlpilot train --model longitudinal` trains on: the default randomisation, the
    # pitch goals over the whole range the evaluation steps to (±8°, as the pitch task) and
    # the reward with the precision bonuses of the policy bar (rewards.py "train");
    # starts in level flight at 42..56 m/s (the evaluation flies 45..55), which every
    # randomised plant's engine can hold (at 60 m/s, or 56 m/s climbing 1°, the heavy
    # weak-engine corner cannot: docs/training.md). The observation is ``long_est``: both
    # trims estimated (the moment observer, τ 0.08 s, and the thrust observer): its files
    # fly 19-20 of the 20 perturbed cases within the off-nominal bar, ``long_default``'s
    # 4-11 (docs/training.md, "Both trims estimated" and "long_est as the preset").
    "train": Task(goal_range_deg=(-8.0, 8.0), reward="train", start="level",
                  observation=LongObservationSpec(layout="long_est", dist_tau_s=0.08),
                  v_goal_range_m_s=(42.0, 56.0), aero_pct=20.0,
                  aero_corner_prob=0.25, lag_s_range=(0.0, 0.05), mass_pct=10.0,
                  thrust_pct=15.0, gust_prob=0.3, noise_prob=0.3),
}
TASK_NOUN = "a longitudinal task preset"


def get_task(name: str) -> Task:
    if name not in TASK_PRESETS:
        raise ValueError(f"expected {TASK_NOUN} in {sorted(TASK_PRESETS)}, got {name!r}")
    return TASK_PRESETS[name]


# -- the env part ----------------------------------------------------------------------------

def holdable_start(plant: LongPlant, v0: Any, gamma0: Any) -> tuple[Any, Any]:
    """``(v0, gamma0)`` where the plant's engine can trim them (throttle within 0.02..0.98);
    else level flight at v0, else level flight at 50 m/s (elementwise for a batch: one value
    per aircraft of the plant)."""
    done = None
    out_v, out_g = v0, gamma0
    for v, g in ((v0, gamma0), (v0, 0.0 * gamma0), (50.0 + 0.0 * v0, 0.0 * gamma0)):
        _, thr = plant.trim_command(v, g)
        ok = (thr > 0.02) & (thr < 0.98) if isinstance(thr, np.ndarray) else 0.02 < thr < 0.98
        if isinstance(ok, np.ndarray):
            # each aircraft takes the first candidate its engine can trim (none: its own start)
            take = ok if done is None else ok & ~done
            out_v, out_g = np.where(take, v, out_v), np.where(take, g, out_g)
            done = ok if done is None else done | ok
            if done.all():
                break
        elif ok:
            return v, g
    return out_v, out_g


def aircraft_for(task: Task, aircraft: AircraftConfig | None = None) -> AircraftConfig:
    return aircraft or default_config()


def setup(env: Any) -> None:
    e = env.aircraft.envelope
    env.limits = ElevatorLimits.from_config(env.aircraft)
    env.throttle_limits = ThrottleLimits.from_config(env.aircraft)
    env.trim = trim_table(env.aircraft)
    env.v_range = env.task.v_goal_range_m_s or (e.airspeed_min_m_s, e.airspeed_max_m_s)
    env.alpha_limit = (env.task.alpha_limit_deg or e.alpha_max_deg) * RAD
    env.episode_ctx = {"v_range": env.v_range}


def make_plant(env: Any, n: int | None, rng: np.random.Generator) -> LongPlant:
    return LongPlant(env.aircraft, n=n, rng=rng)


def make_observer(env: Any, n: int | None) -> LongObserver:
    return LongObserver(env.task.observation, env.trim, env.dt, n=n)


def init_batch(env: Any, n: int) -> None:
    env.cmd, env.thr_cmd = np.zeros(n), np.zeros(n)
    env.airspeed, env.alpha = np.zeros(n), np.zeros(n)


def _flown(env: Any) -> None:
    """The plant's airspeed and angle of attack, which the step, the observation and the
    info read (computed once per step)."""
    env.airspeed, env.alpha = env.plant.airspeed_m_s, env.plant.alpha_rad


def start(env: Any, ep: Any) -> None:
    """One aircraft's reset: trimmed at a start its engine holds; the previous commands at
    the nominal model's trim."""
    p = env.plant
    p.reset(*holdable_start(p, ep.v0, ep.gamma0))
    de, thr, _ = env.trim.at(float(p.airspeed_m_s), float(p.theta))
    env.cmd, env.thr_cmd = float(de), float(thr)
    _flown(env)


def start_some(env: Any, idx: np.ndarray, eps: list, var: dict[str, list]) -> None:
    """:func:`start` for the aircraft ``idx`` of a batch (``var``: their plant variations)."""
    pl = env.plant
    pl.reset_some(idx, 50.0, 0.0, **var)  # the variations first: the start must suit them
    v, g = np.full(env.num_envs, 50.0), np.zeros(env.num_envs)
    v[idx], g[idx] = [ep.v0 for ep in eps], [ep.gamma0 for ep in eps]
    v, g = holdable_start(pl, v, g)
    pl.reset_some(idx, v[idx], g[idx], **var)
    de, thr, _ = env.trim.at(pl.airspeed_m_s, pl.theta)
    env.cmd[idx], env.thr_cmd[idx] = de[idx], thr[idx]
    _flown(env)


def advance(env: Any, acts: tuple) -> tuple[Any, Any]:
    """One step of the actions (elevator, throttle): (reward, terminated)."""
    ae, at = acts
    p = env.plant
    thr_prev = env.thr_cmd
    v_err_prev = env.v_goal - env.airspeed  # the airspeed the last step (or the reset) left
    env.cmd = cmd = env.action_spec.to_command(ae, env.cmd, env.limits)
    env.thr_cmd = thr = env.action_spec.to_throttle(at, thr_prev, env.throttle_limits)
    p.step(cmd, thr)
    _flown(env)
    theta = p.theta
    r = total(env.reward_plan, RewardInputs(env.goal - theta, env.v_goal - env.airspeed, p.q, acts,
                                            env.action_prev, thr, thr_prev, v_err_prev, env.dt))
    terminated = (abs(theta) > env.env_limit) | (abs(env.alpha + p.alpha_gust) > env.alpha_limit)
    return r, terminated


def goals_changed(env: Any, mask: Any) -> None:
    pass


def observe(env: Any, nt: Any, nq: Any) -> np.ndarray:
    p = env.plant
    return env.observer.observe(p.theta + nt, p.q + nq, env.airspeed, env.goal, env.v_goal,
                                env.cmd, env.thr_cmd, env.alpha)


def info(env: Any) -> dict[str, float]:
    p = env.plant
    return {"theta_rad": float(p.theta), "q_rad_s": float(p.q), "airspeed_m_s": float(env.airspeed),
            "alpha_rad": float(env.alpha), "h_m": float(p.h),
            "elevator_rad": float(p.elevator), "throttle": float(p.throttle),
            "theta_goal_rad": env.goal, "v_goal_m_s": env.v_goal,
            "elevator_cmd_rad": env.cmd, "throttle_cmd": env.thr_cmd}


# -- training ----------------------------------------------------------------------------------

from rlpilot.models.longitudinal.training import (EVAL_WORKERS, HYPERPARAMS_COMMENT, LOG_FIGURES,  # noqa: E402
                                                  PRESET_HINT, PRESET_NOTE, PRESETS, TRAIN_PRESETS, TRAIN_TASK,
                                                  TUNE_FIGURES, evaluate, meta_part, show, trained_line)

__all__ = ["EVAL_WORKERS", "HYPERPARAMS_COMMENT", "LOG_FIGURES", "PRESET_HINT", "PRESET_NOTE", "PRESETS", "RewardInputs",
           "TRAIN_ONLY_FIELDS", "TRAIN_PRESETS", "TRAIN_TASK", "TASK_PRESETS", "TUNE_FIGURES", "Task",
           "evaluate", "get_reward", "get_task", "holdable_start", "meta_part", "show", "trained_line"]
