"""``rlpilot/Pitch-v0``: pure-pitch tracking of the seed's aircraft with the elevator.

## Description
The agent flies the seed thesis' 700 kg aircraft in pure pitch (α = θ) with the
elevator, to hold a pitch goal θ_goal drawn per episode. Physics: rlpilot.sim (RK4,
servo saturation ±15°, rate limit 60°/s, optional lag, gusts, sensor noise, aero
randomisation), the same code the SITL process flies. With the task's ``servo="ideal"``
(preset ``seed_ideal``, the thesis' own elevator) the servo has no rate limit and no lag,
and neither has the flight computer: a command inside ±15° is applied at once.

## Action Space
``Box(-1, 1, (1,), float32)``. ``deflection`` mode (the seed's): elevator command =
action × 15°. ``rate`` mode (default preset): elevator rate = action × 60°/s, integrated
into the command. Either way the command passes rlpilot.autopilot.limits, as in flight.

## Observation Space
``Box(-b, b, (d,), float32)`` per the layout (rlpilot.autopilot.observation):

| layout | components |
|---|---|
| seed | q [deg/s], e = θ_goal − θ [deg], θ [deg] |
| seed_goal | q [deg/s], e [deg], θ_goal [deg] |
| seed_qdot | q [deg/s], e [deg], q̇ [deg/s²] |
| default | e/2°, q/(20°/s), I/I_max, previous command/15°, θ_goal/10° |
| default_dist | default + d/1° (d: the disturbance observer's estimate, equivalent elevator) |
| default_rel | e/2°, q/(20°/s), I/I_max, (previous command + d − nominal trim(θ))/15°, θ_goal/10° (default preset) |

## Rewards
A weighted sum of named blocks (rlpilot.rl.reward); the ``seed`` preset is the thesis'
final reward −Δθ² − q² − |Δδe| + 10·(1 − Δθ²) inside 1° (degrees). Leaving the
envelope subtracts ``terminal_penalty``.

## Starting State
θ_goal ~ U(goal_range_deg). ``seed`` start: θ0 = θ_goal + U(−5°, 5°), q0 ~ U(±0.01 rad/s)
(§4.6); ``level``: θ0 = 0; ``random``: θ0 ~ U(goal range). Servo at the true plant's trim
of θ0; the previous elevator command at the nominal model's trim of θ0 (as in the autopilot).
``reset(options={"theta_goal_deg": g, "theta_deg": t0, "q_deg_s": q0, "nominal": True})``
sets an exact scenario (``nominal`` switches randomisation off for that episode).

## Episode End
Terminated when |θ| > envelope_deg (10°); truncated after ``episode_steps``.

## Arguments
``gymnasium.make("rlpilot/Pitch-v0", task="default"|"seed"|TaskConfig, **task_overrides)``.
``info`` carries the true state in SI: theta_rad, q_rad_s, elevator_rad, theta_goal_rad,
elevator_cmd_rad. Without ``import rlpilot.rl`` first: ``gymnasium.make("rlpilot:rlpilot/Pitch-v0")``.
The default task (``default``) is the shipped ``ddpg.safetensors``'s.

## Training it with SB3
Its networks are small: train on one torch thread (``torch.set_num_threads(1)`` before
``learn``; torch's default, one per core, is several times slower). ``rlpilot train`` and
``rlpilot tune`` set it from the hyper-parameter ``torch_threads`` (1 in every preset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from rlpilot.autopilot.limits import ActionSpec, ElevatorLimits
from rlpilot.autopilot.observation import Observer
from rlpilot.rl.reward import RewardInputs, compute_reward, get_reward
from rlpilot.rl.task import TaskConfig, get_task
from rlpilot.sim.actuator import with_servo
from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.disturbance import (GustConfig, NoiseConfig, draw_aero_corner, draw_aero_scale,
                                     sensor_noise)
from rlpilot.sim.dynamics import nominal_trim
from rlpilot.sim.plant import Plant

RAD = math.pi / 180.0


@dataclass
class Episode:
    """What one episode's reset draws (SI units)."""

    goal: float
    theta0: float
    q0: float
    aero_scale: tuple[float, float, float, float]
    lag_s: float
    gust_sigma_m_s: float
    noise: NoiseConfig
    change_step: int  # -1: no goal change
    goal2: float


def sample_episode(task: TaskConfig, rng: np.random.Generator, options: dict | None = None,
                   goal_limit_deg: float = 10.0) -> Episode:
    """Draw an episode's goal, start and plant variation (the seed's second methodology).
    A goal in ``options`` may be anything the autopilot accepts (``|goal| <=
    goal_limit_deg``, the aircraft's pitch envelope, and inside the task's), not only the
    trained range."""
    opts = dict(options or {})
    unknown = sorted(set(opts) - {"theta_goal_deg", "theta_deg", "q_deg_s", "nominal"})
    if unknown:
        raise ValueError(f"unknown reset option {unknown[0]!r}; expected theta_goal_deg, theta_deg, "
                         f"q_deg_s, nominal")
    lo, hi = task.goal_range_deg
    if "theta_goal_deg" in opts:
        g = float(opts["theta_goal_deg"])
        lim = min(goal_limit_deg, task.envelope_deg)
        if not (abs(g) <= lim and abs(g) < task.envelope_deg):
            raise ValueError(f"expected theta_goal_deg in [-{lim:g}, {lim:g}] (the pitch envelope), got {g:g}")
    else:
        g = float(rng.uniform(lo, hi))
    if task.start == "seed":
        t0 = g + float(rng.uniform(-task.start_offset_deg, task.start_offset_deg))
        t0 = max(min(t0, task.envelope_deg * 0.95), -task.envelope_deg * 0.95)
        q0 = float(rng.uniform(-task.start_q_rad_s, task.start_q_rad_s))
    elif task.start == "level":
        t0, q0 = 0.0, 0.0
    else:
        t0 = float(rng.uniform(lo, hi))
        q0 = float(rng.uniform(-task.start_q_rad_s, task.start_q_rad_s))
    if "theta_deg" in opts:
        t0 = float(opts["theta_deg"])
        if not abs(t0) < task.envelope_deg:
            raise ValueError(f"expected |theta_deg| < {task.envelope_deg}, got {t0}")
    if "q_deg_s" in opts:
        q0 = float(opts["q_deg_s"]) * RAD
    nominal = bool(opts.get("nominal", False)) or "theta_goal_deg" in opts
    pct = task.aero_pct
    if nominal or pct == 0:
        scale = (1.0, 1.0, 1.0, 1.0)
    else:
        scale = draw_aero_scale(rng, pct)
    corner = (not nominal and pct > 0 and task.aero_corner_prob > 0
              and rng.uniform() < task.aero_corner_prob)
    if corner:  # a worst case: every coefficient at ±aero_pct, the longest servo lag
        scale = draw_aero_corner(rng, pct)
    lag = 0.0 if nominal else float(rng.uniform(*task.lag_s_range))
    if corner:
        lag = float(task.lag_s_range[1])
    gust = 0.0
    if not nominal and task.gust_prob > 0 and rng.uniform() < task.gust_prob:
        gust = float(rng.uniform(0.0, task.gust_sigma_m_s))
    noise = NoiseConfig()
    if not nominal and task.noise_prob > 0 and rng.uniform() < task.noise_prob:
        noise = NoiseConfig(task.noise_theta_deg, task.noise_q_deg_s)
    change, g2 = -1, g
    if not nominal and task.goal_change_prob > 0 and rng.uniform() < task.goal_change_prob:
        change = int(rng.integers(task.episode_steps // 4, task.episode_steps // 2))
        g2 = float(rng.uniform(lo, hi))
    return Episode(g * RAD, t0 * RAD, q0, scale, lag, gust, noise, change, g2 * RAD)


def step_sign(goal: Any, theta: Any) -> Any:
    """+1 / -1: the direction of a step to ``goal``; 0 for a hold (within 0.1 deg)."""
    d = goal - theta
    return np.where(np.abs(d) > 0.1 * RAD, np.sign(d), 0.0) if isinstance(d, np.ndarray) else (
        0.0 if abs(d) <= 0.1 * RAD else math.copysign(1.0, d))


def resolve_task(task: TaskConfig | str | None, overrides: dict[str, Any]) -> TaskConfig:
    t = get_task(task or "default") if not isinstance(task, TaskConfig) else task
    return t.replace(**overrides) if overrides else t


def aircraft_for(task: TaskConfig, aircraft: AircraftConfig | None = None) -> AircraftConfig:
    """The aircraft the task flies: ``aircraft`` (default: the shipped one) with the task's
    pitch damping and servo (``ideal``: no rate limit, no lag; rlpilot.sim.actuator)."""
    cfg = aircraft or default_config()
    if cfg.pitch_damping != task.pitch_damping:
        cfg = cfg.replace(pitch_damping=task.pitch_damping)
    return with_servo(cfg, task.servo)


def setup_task(env: Any, task: TaskConfig | str | None, aircraft: AircraftConfig | None,
               overrides: dict[str, Any]) -> None:
    """What the scalar and the batched env share: task, aircraft, limits, action scaling,
    reward, spaces (set as attributes of ``env``)."""
    env.task = resolve_task(task, overrides)
    env.aircraft = aircraft_for(env.task, aircraft)
    env.dt = env.aircraft.timing.dt_s
    act = env.aircraft.actuator
    env.limits = ElevatorLimits.from_degrees(act.limit_deg, act.rate_limit_deg_s, env.dt)
    env.nominal_trim = nominal_trim(env.aircraft)  # where the controller's memory starts
    env.action_spec = ActionSpec(env.task.action_mode)
    env.reward_spec = get_reward(env.task.reward)
    env._needs_qdot = any(t.block == "quad_qdot" for t in env.reward_spec.terms)
    b = env.task.observation.bound
    env.observation_space = gym.spaces.Box(-b, b, (env.task.observation.size,), np.float32)
    env.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)


class PitchEnv(gym.Env):
    """Pure-pitch tracking (see the module docstring for the full description)."""

    metadata = {"render_modes": [], "render_fps": 50}

    def __init__(self, task: TaskConfig | str | None = None, aircraft: AircraftConfig | None = None,
                 render_mode: str | None = None, **task_overrides: Any):
        setup_task(self, task, aircraft, task_overrides)
        spec = self.task.observation
        self.observer = Observer(spec, self.dt)
        self.plant = Plant(self.aircraft, rng=np.random.default_rng(0))
        self.env_limit = self.task.envelope_deg * RAD
        self.render_mode = render_mode
        self._ep: Episode | None = None

    # -- gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        ep = sample_episode(self.task, rng, options, self.aircraft.envelope.pitch_limit_deg)
        self._ep = ep
        self.plant.rng = rng
        self.plant.configure(aero_scale=ep.aero_scale, lag_s=ep.lag_s,
                             gust=GustConfig(ep.gust_sigma_m_s))
        self.plant.reset(ep.theta0, ep.q0)
        self.goal = ep.goal
        self.step_sign = step_sign(ep.goal, ep.theta0)
        self.step_size = abs(ep.goal - ep.theta0)
        self.noise = ep.noise
        # the controller's previous command starts at the nominal model's trim (what the
        # autopilot knows), the servo at the true plant's (Plant.reset)
        self.cmd = self.nominal_trim(ep.theta0)
        self.action_prev = 0.0
        self.err_integral = 0.0
        self.steps = 0
        self.observer.reset()
        obs = self._observe()
        return obs, self._info()

    def step(self, action):
        try:
            a = float(action[0])
        except (TypeError, IndexError):
            a = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        if not math.isfinite(a):
            raise ValueError(f"expected a finite action in [-1, 1], got {a!r}")
        a = -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)
        cmd_prev = self.cmd
        err_prev = self.goal - self.plant.theta
        cmd = self.action_spec.to_command(a, cmd_prev, self.limits)
        self.plant.step(cmd)
        self.cmd = cmd
        self.steps += 1
        p = self.plant
        err = self.goal - p.theta
        self.err_integral += 0.5 * (err + err_prev) * self.dt
        r = compute_reward(self.reward_spec, RewardInputs(
            err, err_prev, p.q, p.q_dot() if self._needs_qdot else 0.0, cmd, cmd_prev, a,
            self.action_prev, self.err_integral, self.dt, self.step_sign, self.step_size))
        self.action_prev = a
        terminated = abs(p.theta) > self.env_limit
        if terminated:
            r -= self.task.terminal_penalty
        truncated = self.steps >= self.task.episode_steps
        if self._ep.change_step == self.steps:
            self.goal = self._ep.goal2
            self.step_sign = step_sign(self.goal, p.theta)
            self.step_size = abs(self.goal - p.theta)
        obs = self._observe()
        return obs, float(r), terminated, truncated, self._info()

    # -- helpers ---------------------------------------------------------------------------
    def _observe(self) -> np.ndarray:
        p = self.plant
        nt, nq = sensor_noise(self.noise, self.np_random)
        return self.observer.observe(p.theta + nt, p.q + nq, self.goal, self.cmd)

    def _info(self) -> dict[str, float]:
        p = self.plant
        return {"theta_rad": p.theta, "q_rad_s": p.q, "elevator_rad": p.elevator,
                "theta_goal_rad": self.goal, "elevator_cmd_rad": self.cmd}
