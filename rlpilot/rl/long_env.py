"""``rlpilot/Longitudinal-v0``: pitch and airspeed tracking with the elevator and the throttle.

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
``Box(-b, b, (d,), float32)``, a ``long_*`` layout of rlpilot.autopilot.observation:

| layout | components |
|---|---|
| long_default (default) | e/2°, q/(20°/s), I/I_max, e_V/(2 m/s), I_V/I_V_max, (δe_prev − δe_trim)/15°, (throttle_prev − throttle_trim)/0.5, θ_goal/10°, (V_goal − 51 m/s)/9 m/s |
| long_rel | long_default with the elevator term from the estimated trim: (δe_prev + d − δe_trim(α))/15° (d: the pitching-moment observer's estimate, equivalent elevator; needs α) |
| long_est (the ``train`` preset's: what ``rlpilot train --model longitudinal`` trains) | long_rel with the throttle term from the estimated trim too: (throttle_prev + d_T − throttle_trim)/0.5 (d_T: the thrust observer's estimate) |
| long_raw | q [deg/s], e [deg], θ [deg], e_V [m/s], V [m/s], δe_prev [deg], throttle_prev |

e = θ_goal − θ, e_V = V_goal − V; the trim is the nominal model's at the goal pair (the
observers: rlpilot.autopilot.disturbance).

## Rewards
A weighted sum of named blocks (rlpilot.rl.long_reward; ``default``: −0.25|e|° − 0.1|e_V| −
0.0005 q² − 0.05 Σa² − 0.2 Σ|Δa| + 0.3 inside 0.1° + 0.3 inside 0.5 m/s). An early end
subtracts ``terminal_penalty``.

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
``gymnasium.make("rlpilot/Longitudinal-v0", task="default"|"default_nominal"|"train"|LongTaskConfig,
aircraft=None, **task_overrides)``. The default task (``default``) has the shipped policy's goal
range (±8°) and randomisation; the shipped policy trained on ``task="train"``, which adds the
``long_est`` observation, the ``train`` reward and level starts at 42..56 m/s
(rl/long_task.py ``TRAIN_ONLY_FIELDS`` says why ``default`` keeps its own). Without
``import rlpilot.rl`` first: ``gymnasium.make("rlpilot:rlpilot/Longitudinal-v0")``. With SB3:
one torch thread, as for ``rlpilot/Pitch-v0``. ``info``: theta_rad, q_rad_s, airspeed_m_s, alpha_rad,
h_m, elevator_rad, throttle, theta_goal_rad, v_goal_m_s, elevator_cmd_rad, throttle_cmd.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from rlpilot.autopilot.limits import ActionSpec, ElevatorLimits, ThrottleLimits
from rlpilot.autopilot.trim_table import trim_table
from rlpilot.autopilot.observation import LongObserver
from rlpilot.rl.long_reward import get_long_reward, long_reward_codes, long_reward_float
from rlpilot.rl.long_task import LongTaskConfig, get_long_task
from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.disturbance import GustConfig, NoiseConfig, draw_aero_corner, draw_aero_scale, sensor_noise
from rlpilot.sim.longitudinal import LongPlant

RAD = math.pi / 180.0
OPTIONS = ("theta_goal_deg", "v_goal_m_s", "v0_m_s", "gamma0_deg", "nominal")


@dataclass
class LongEpisode:
    """What one episode's reset draws (SI)."""

    goal: float
    v_goal: float
    v0: float
    gamma0: float
    aero_scale: tuple[float, float, float, float]
    mass_scale: float
    thrust_scale: float
    lag_s: float
    gust_sigma_m_s: float
    noise: NoiseConfig
    change_step: int
    goal2: float
    v_goal2: float


def sample_long_episode(task: LongTaskConfig, v_range: tuple[float, float], rng: np.random.Generator,
                        options: dict | None = None) -> LongEpisode:
    """Draw an episode's goals, start and plant variation."""
    opts = dict(options or {})
    unknown = sorted(set(opts) - set(OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset option {unknown[0]!r}; expected {', '.join(OPTIONS)}")
    lo, hi = task.goal_range_deg
    vlo, vhi = v_range
    g = float(rng.uniform(lo, hi))
    vg = float(rng.uniform(vlo, vhi))
    v0 = float(rng.uniform(vlo, vhi))
    g0 = float(rng.uniform(-task.start_gamma_deg, task.start_gamma_deg)) if task.start == "random" else 0.0
    for key, rng_lo, rng_hi in (("theta_goal_deg", -task.envelope_deg, task.envelope_deg),
                                ("v_goal_m_s", vlo, vhi), ("v0_m_s", vlo, vhi),
                                ("gamma0_deg", -task.envelope_deg, task.envelope_deg)):
        if key in opts:
            x = float(opts[key])
            if not rng_lo <= x <= rng_hi:
                raise ValueError(f"expected {key} in [{rng_lo:g}, {rng_hi:g}], got {x!r}")
            if key == "theta_goal_deg":
                g = x
            elif key == "v_goal_m_s":
                vg = x
            elif key == "v0_m_s":
                v0 = x
            else:
                g0 = x
    nominal = bool(opts.get("nominal", False)) or "theta_goal_deg" in opts or "v_goal_m_s" in opts
    pct = task.aero_pct
    scale = (1.0, 1.0, 1.0, 1.0) if nominal or pct == 0 else draw_aero_scale(rng, pct)
    corner = not nominal and pct > 0 and task.aero_corner_prob > 0 and rng.uniform() < task.aero_corner_prob
    if corner:
        scale = draw_aero_corner(rng, pct)
    mass = 1.0 if nominal or task.mass_pct == 0 else float(1.0 + rng.uniform(-1, 1) * task.mass_pct / 100)
    thrust = 1.0 if nominal or task.thrust_pct == 0 else float(1.0 + rng.uniform(-1, 1) * task.thrust_pct / 100)
    if corner and task.corner_mass_thrust:
        mass = float(1.0 + rng.choice((-1.0, 1.0)) * task.mass_pct / 100)
        thrust = float(1.0 + rng.choice((-1.0, 1.0)) * task.thrust_pct / 100)
    lag = 0.0 if nominal else float(task.lag_s_range[1] if corner else rng.uniform(*task.lag_s_range))
    gust = 0.0
    if not nominal and task.gust_prob > 0 and rng.uniform() < task.gust_prob:
        gust = float(rng.uniform(0.0, task.gust_sigma_m_s))
    noise = NoiseConfig()
    if not nominal and task.noise_prob > 0 and rng.uniform() < task.noise_prob:
        noise = NoiseConfig(task.noise_theta_deg, task.noise_q_deg_s)
    change, g2, vg2 = -1, g, vg
    if not nominal and task.goal_change_prob > 0 and rng.uniform() < task.goal_change_prob:
        change = int(rng.integers(task.episode_steps // 4, task.episode_steps // 2))
        g2, vg2 = float(rng.uniform(lo, hi)), float(rng.uniform(vlo, vhi))
    return LongEpisode(g * RAD, vg, v0, g0 * RAD, scale, mass, thrust, lag, gust, noise, change,
                       g2 * RAD, vg2)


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


def setup_long_task(env: Any, task: LongTaskConfig | str | None, aircraft: AircraftConfig | None,
                    overrides: dict[str, Any]) -> None:
    """What the scalar and batched env share (set as attributes of ``env``)."""
    env.task = get_long_task(task, overrides)
    env.aircraft = aircraft or default_config()
    env.dt = env.aircraft.timing.dt_s
    env.limits = ElevatorLimits.from_config(env.aircraft)
    env.throttle_limits = ThrottleLimits.from_config(env.aircraft)
    env.trim = trim_table(env.aircraft)
    env.action_spec = ActionSpec(env.task.action_mode)
    env.reward_spec = get_long_reward(env.task.reward)
    e = env.aircraft.envelope
    env.v_range = env.task.v_goal_range_m_s or (e.airspeed_min_m_s, e.airspeed_max_m_s)
    env.env_limit = env.task.envelope_deg * RAD
    env.alpha_limit = (env.task.alpha_limit_deg or e.alpha_max_deg) * RAD
    b = env.task.observation.bound
    env.observation_space = gym.spaces.Box(-b, b, (env.task.observation.size,), np.float32)
    env.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


class LongitudinalEnv(gym.Env):
    """Longitudinal tracking (see the module docstring for the full description)."""

    metadata = {"render_modes": [], "render_fps": 50}

    def __init__(self, task: LongTaskConfig | str | None = None, aircraft: AircraftConfig | None = None,
                 render_mode: str | None = None, **task_overrides: Any):
        setup_long_task(self, task, aircraft, task_overrides)
        self.observer = LongObserver(self.task.observation, self.trim, self.dt)
        self.plant = LongPlant(self.aircraft, rng=np.random.default_rng(0))
        self.render_mode = render_mode
        self._ep: LongEpisode | None = None
        self._reward_codes = long_reward_codes(self.reward_spec)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        ep = sample_long_episode(self.task, self.v_range, rng, options)
        self._ep = ep
        p = self.plant
        p.rng = rng
        p.configure(aero_scale=ep.aero_scale, mass_scale=ep.mass_scale, thrust_scale=ep.thrust_scale,
                    lag_s=ep.lag_s, gust=GustConfig(ep.gust_sigma_m_s))
        v0, g0 = holdable_start(p, ep.v0, ep.gamma0)
        p.reset(v0, g0)
        self.goal, self.v_goal = ep.goal, ep.v_goal
        de, thr, _ = self.trim.at(float(p.airspeed_m_s), float(p.theta))  # the nominal model's
        self.cmd, self.thr_cmd = float(de), float(thr)
        self.action_prev = (0.0, 0.0)
        self.steps = 0
        self.noise = ep.noise
        self.observer.reset()
        return self._observe(), self._info()

    def step(self, action):
        if type(action) is np.ndarray and action.shape == (2,):  # the usual case, cheaply
            ae, at = action.tolist()
        else:
            a = np.asarray(action, dtype=np.float64).reshape(-1)
            if a.shape != (2,):
                raise ValueError(f"expected 2 finite actions in [-1, 1], got {action!r}")
            ae, at = float(a[0]), float(a[1])
        if not (math.isfinite(ae) and math.isfinite(at)):
            raise ValueError(f"expected 2 finite actions in [-1, 1], got {action!r}")
        ae = -1.0 if ae < -1.0 else (1.0 if ae > 1.0 else ae)
        at = -1.0 if at < -1.0 else (1.0 if at > 1.0 else at)
        thr_prev = self.thr_cmd
        p = self.plant
        v_err_prev = self.v_goal - math.sqrt(p.u * p.u + p.w * p.w)
        spec = self.action_spec
        self.cmd = cmd = spec.to_command(ae, self.cmd, self.limits)
        self.thr_cmd = thr = spec.to_throttle(at, thr_prev, self.throttle_limits)
        p.step(cmd, thr)
        self.steps += 1
        theta, q = p.theta, p.q
        v = math.sqrt(p.u * p.u + p.w * p.w)
        prev = self.action_prev
        r = long_reward_float(self._reward_codes, self.goal - theta, self.v_goal - v, q, ae, at,
                              prev[0], prev[1], thr, thr_prev, v_err_prev, self.dt)
        self.action_prev = (ae, at)
        alpha = p.alpha_rad
        terminated = abs(theta) > self.env_limit or abs(alpha + p.alpha_gust) > self.alpha_limit
        if terminated:
            r -= self.task.terminal_penalty
        truncated = self.steps >= self.task.episode_steps
        if self._ep.change_step == self.steps:
            self.goal, self.v_goal = self._ep.goal2, self._ep.v_goal2
        nt, nq = sensor_noise(self.noise, self.np_random)
        obs = self.observer.observe(theta + nt, q + nq, v, self.goal, self.v_goal, cmd, thr, alpha)
        return obs, float(r), bool(terminated), truncated, self._info(v, alpha)

    def _observe(self) -> np.ndarray:
        p = self.plant
        nt, nq = sensor_noise(self.noise, self.np_random)
        return self.observer.observe(p.theta + nt, p.q + nq, p.airspeed_m_s, self.goal, self.v_goal,
                                     self.cmd, self.thr_cmd, p.alpha_rad)

    def _info(self, airspeed: float | None = None, alpha: float | None = None) -> dict[str, float]:
        """``airspeed``/``alpha``: the plant's, where the caller has them already (floats)."""
        p = self.plant
        return {"theta_rad": float(p.theta), "q_rad_s": float(p.q),
                "airspeed_m_s": float(p.airspeed_m_s) if airspeed is None else airspeed,
                "alpha_rad": float(p.alpha_rad) if alpha is None else alpha, "h_m": float(p.h),
                "elevator_rad": float(p.elevator), "throttle": float(p.throttle),
                "theta_goal_rad": self.goal, "v_goal_m_s": self.v_goal,
                "elevator_cmd_rad": self.cmd, "throttle_cmd": self.thr_cmd}
