"""The pitch model's learning layer: ``rlpilot/Pitch-v0``, pure-pitch tracking of the seed's
aircraft with the elevator (what :mod:`rlpilot.rl` flies and trains for this model).

## Description
The agent flies the seed thesis' 700 kg aircraft in pure pitch (α = θ) with the elevator,
to hold a pitch goal θ_goal drawn per episode. Physics: rlpilot.sim (RK4, servo saturation
±15°, rate limit 60°/s, optional lag, gusts, sensor noise, aero randomisation), the same
code the SITL process flies. With the task's ``servo="ideal"`` (preset ``seed_ideal``, the
thesis' own elevator) the servo has no rate limit and no lag, and neither has the flight
computer: a command inside ±15° is applied at once.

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
A weighted sum of named blocks (:mod:`rlpilot.models.pitch.rewards`); the ``seed`` preset is
the thesis' final reward −Δθ² − q² − |Δδe| + 10·(1 − Δθ²) inside 1° (degrees). Leaving the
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
``gymnasium.make("rlpilot/Pitch-v0", task="default"|"seed"|Task, **task_overrides)``.
``info`` carries the true state in SI: theta_rad, q_rad_s, elevator_rad, theta_goal_rad,
elevator_cmd_rad. The default task (``default``) is the shipped ``ddpg.safetensors``'s.

## The layer (what the engines of rlpilot.rl read)
- the task: :class:`Task` (the shared fields of :class:`rlpilot.rl.task.TaskConfig` plus
  the pitch part: ``start_offset_deg``, ``start_q_rad_s``, ``pitch_damping``, ``servo``),
  :data:`TASK_PRESETS`, :func:`get_task`; the reward: :func:`get_reward` (rewards.py);
- the env part (rl/env.py, rl/vec_env.py; each function serves the scalar env, floats,
  and the batched env, arrays): :func:`aircraft_for`, :func:`setup`, :func:`make_plant`,
  :func:`make_observer`, :func:`init_batch`, :func:`start` / :func:`start_some` (a reset),
  :func:`advance` (one step: commands, physics, reward, termination), :func:`goals_changed`,
  :func:`observe`, :func:`info`;
- training (rl/train.py, rl/train_config.py, rl/export.py, rl/tune.py, rl/hyperparams.py):
  :data:`TRAIN_PRESETS` and their names, :data:`TRAIN_TASK`, :func:`meta_part`,
  :func:`evaluate`, :func:`show`, :data:`LOG_FIGURES`, :func:`trained_line`,
  :data:`TUNE_FIGURES`, :data:`HYPERPARAMS_COMMENT`, :data:`EVAL_WORKERS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.observation import ObservationSpec, Observer
from rlpilot.models.pitch.rewards import RewardInputs, get_reward
from rlpilot.rl.env import pick
from rlpilot.rl.reward import total
from rlpilot.rl.task import RAD, TaskConfig
from rlpilot.rl.train_config import TrainConfig
from rlpilot.sim.actuator import SERVOS, with_servo
from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.dynamics import nominal_trim
from rlpilot.sim.plant import Plant

__all__ = ["RewardInputs", "Task", "TASK_PRESETS", "TRAIN_PRESETS", "get_reward", "get_task"]


# -- the task ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Task(TaskConfig):
    """One pitch-tracking task: the shared fields (rl/task.py) and the pitch part.

    Attributes:
        observation: observation layout and scaling (autopilot/observation.py).
        start: ``seed`` = θ0 = θ_goal ± U(start_offset_deg), q0 = ±U(start_q_rad_s) (§4.6);
            ``level`` = θ0 = 0; ``random`` = θ0 uniform in the goal range. The servo starts
            at the trim of θ0 in every mode.
        start_offset_deg, start_q_rad_s: the §4.6 ranges.
        pitch_damping: False = the seed-exact model (no Cmq term).
        servo: ``real`` = the aircraft's elevator servo (±15°, 60°/s, its lag) and the flight
            computer's rate limit; ``ideal`` = the thesis' (its §6.2.3): the command is
            applied with no rate limit and no lag, saturation ±15° kept
            (rlpilot.sim.actuator.with_servo). Ideal needs the ``deflection`` action (a rate
            action is scaled by the rate limit it removes) and no servo lag.
    """

    START_MODES = ("seed", "level", "random")
    OPTIONS = ("theta_goal_deg", "theta_deg", "q_deg_s", "nominal")
    LAG_DRAWN_ON_CORNER = True

    observation: ObservationSpec = field(default_factory=ObservationSpec)
    start_offset_deg: float = 5.0
    start_q_rad_s: float = 0.01
    pitch_damping: bool = True
    servo: str = "real"

    def check_part(self) -> None:
        get_reward(self.reward)  # validates
        if self.servo not in SERVOS:
            raise ValueError(f"expected servo in {SERVOS}, got {self.servo!r}")
        if self.servo == "ideal" and (self.action_mode != "deflection" or tuple(self.lag_s_range) != (0.0, 0.0)):
            raise ValueError(f"expected action_mode 'deflection' and lag_s_range (0, 0) with servo 'ideal' "
                             f"(no rate limit, no lag), got {self.action_mode!r} and {tuple(self.lag_s_range)}")

    def draw_start(self, rng: np.random.Generator, opts: dict[str, Any], goal_limit_deg: float = 10.0,
                   **ctx: Any) -> tuple[dict[str, Any], bool]:
        """A goal in ``opts`` may be anything the autopilot accepts (``|goal| <=
        goal_limit_deg``, the aircraft's pitch envelope, and inside the task's), not only
        the trained range."""
        lo, hi = self.goal_range_deg
        if "theta_goal_deg" in opts:
            g = float(opts["theta_goal_deg"])
            lim = min(goal_limit_deg, self.envelope_deg)
            if not (abs(g) <= lim and abs(g) < self.envelope_deg):
                raise ValueError(f"expected theta_goal_deg in [-{lim:g}, {lim:g}] (the pitch envelope), got {g:g}")
        else:
            g = float(rng.uniform(lo, hi))
        if self.start == "seed":
            t0 = g + float(rng.uniform(-self.start_offset_deg, self.start_offset_deg))
            t0 = max(min(t0, self.envelope_deg * 0.95), -self.envelope_deg * 0.95)
            q0 = float(rng.uniform(-self.start_q_rad_s, self.start_q_rad_s))
        elif self.start == "level":
            t0, q0 = 0.0, 0.0
        else:
            t0 = float(rng.uniform(lo, hi))
            q0 = float(rng.uniform(-self.start_q_rad_s, self.start_q_rad_s))
        if "theta_deg" in opts:
            t0 = float(opts["theta_deg"])
            if not abs(t0) < self.envelope_deg:
                raise ValueError(f"expected |theta_deg| < {self.envelope_deg}, got {t0}")
        if "q_deg_s" in opts:
            q0 = float(opts["q_deg_s"]) * RAD
        nominal = bool(opts.get("nominal", False)) or "theta_goal_deg" in opts
        return {"goal": g * RAD, "theta0": t0 * RAD, "q0": q0}, nominal

    def draw_goals2(self, rng: np.random.Generator, part: dict[str, Any], **ctx: Any) -> dict[str, float]:
        return {"goal2": float(rng.uniform(*self.goal_range_deg)) * RAD}


TASK_PRESETS: dict[str, Task] = {
    # The thesis' final agent (§5.4): state (q, Δθ, θ), elevator deflection as the action,
    # its final reward in degrees, θ_goal drawn per episode, start per §4.6, nominal plant.
    # The thesis does not say what leaving the envelope costs; with no cost, DDPG learns to
    # end its negative-reward episodes by diving out of the envelope (measured: it did, at
    # the rate limit, for 60k steps), so the episode end costs 1000 (docs/training.md).
    "seed": Task(
        observation=ObservationSpec("seed"), action_mode="deflection", reward="seed",
        goal_range_deg=(-8.0, 8.0), start="seed", episode_steps=400, terminal_penalty=1000.0,
        goal_change_prob=0.0),
    # rlpilot's: rate action, integral-aware observation whose elevator term is measured
    # from the estimated trim (a disturbance observer, autopilot/observation.py), linear-
    # error reward with precision bonuses, mid-episode goal changes, domain randomisation.
    "default": Task(
        observation=ObservationSpec("default_rel", dist_tau_s=0.2), action_mode="rate", reward="default",
        goal_range_deg=(-10.0, 10.0), envelope_deg=15.0, start="random", episode_steps=400,
        terminal_penalty=50.0,
        goal_change_prob=0.5, aero_pct=20.0, aero_corner_prob=0.25, lag_s_range=(0.0, 0.05), gust_prob=0.3,
        gust_sigma_m_s=1.5, noise_prob=0.3),
    # The thesis' agent on the elevator it trained with: no rate limit, no lag (§6.2.3).
    "seed_ideal": Task(
        observation=ObservationSpec("seed"), action_mode="deflection", reward="seed",
        goal_range_deg=(-8.0, 8.0), start="seed", episode_steps=400, terminal_penalty=1000.0,
        goal_change_prob=0.0, servo="ideal"),
    # The same task without randomisation (for ablations and fast tests).
    "default_nominal": Task(),
}
TASK_NOUN = "a task preset"


def get_task(name: str) -> Task:
    try:
        return TASK_PRESETS[name]
    except KeyError:
        raise ValueError(f"expected {TASK_NOUN} in {sorted(TASK_PRESETS)}, got {name!r}") from None


# -- the env part ----------------------------------------------------------------------------

def step_sign(goal: Any, theta: Any) -> Any:
    """+1 / -1: the direction of a step to ``goal``; 0 for a hold (within 0.1 deg)."""
    d = goal - theta
    return np.where(np.abs(d) > 0.1 * RAD, np.sign(d), 0.0) if isinstance(d, np.ndarray) else (
        0.0 if abs(d) <= 0.1 * RAD else math.copysign(1.0, d))


def aircraft_for(task: Task, aircraft: AircraftConfig | None = None) -> AircraftConfig:
    """The aircraft the task flies: ``aircraft`` (default: the shipped one) with the task's
    pitch damping and servo (``ideal``: no rate limit, no lag; rlpilot.sim.actuator)."""
    cfg = aircraft or default_config()
    if cfg.pitch_damping != task.pitch_damping:
        cfg = cfg.replace(pitch_damping=task.pitch_damping)
    return with_servo(cfg, task.servo)


def setup(env: Any) -> None:
    act = env.aircraft.actuator
    env.limits = ElevatorLimits.from_degrees(act.limit_deg, act.rate_limit_deg_s, env.dt)
    env.nominal_trim = nominal_trim(env.aircraft)  # where the controller's memory starts
    env._needs_qdot = any(t.block == "quad_qdot" for t in env.reward_spec.terms)
    env.episode_ctx = {"goal_limit_deg": env.aircraft.envelope.pitch_limit_deg}


def make_plant(env: Any, n: int | None, rng: np.random.Generator) -> Plant:
    return Plant(env.aircraft, n=n, rng=rng)


def make_observer(env: Any, n: int | None) -> Observer:
    return Observer(env.task.observation, env.dt, n=n)


def init_batch(env: Any, n: int) -> None:
    env.step_sign, env.step_size = np.zeros(n), np.zeros(n)
    env.cmd, env.err_integral = np.zeros(n), np.zeros(n)


def start(env: Any, ep: Any) -> None:
    """One aircraft's reset: the plant at the episode's start; the controller's previous
    command at the nominal model's trim (what the autopilot knows), the servo at the true
    plant's (Plant.reset)."""
    env.plant.reset(ep.theta0, ep.q0)
    env.step_sign = step_sign(ep.goal, ep.theta0)
    env.step_size = abs(ep.goal - ep.theta0)
    env.cmd = env.nominal_trim(ep.theta0)
    env.err_integral = 0.0


def start_some(env: Any, idx: np.ndarray, eps: list, var: dict[str, list]) -> None:
    """:func:`start` for the aircraft ``idx`` of a batch (``var``: their plant variations)."""
    pl = env.plant
    pl.reset_some(idx, [ep.theta0 for ep in eps], [ep.q0 for ep in eps], **var)
    env.cmd[idx] = env.nominal_trim(pl.theta[idx])
    env.step_sign[idx] = step_sign(env.goal[idx], pl.theta[idx])
    env.step_size[idx] = np.abs(env.goal[idx] - pl.theta[idx])
    env.err_integral[idx] = 0.0


def advance(env: Any, acts: tuple) -> tuple[Any, Any]:
    """One step of the action ``acts[0]``: (reward, terminated)."""
    a, p = acts[0], env.plant
    cmd_prev = env.cmd
    err_prev = env.goal - p.theta
    cmd = env.action_spec.to_command(a, cmd_prev, env.limits)
    p.step(cmd)
    env.cmd = cmd
    err = env.goal - p.theta
    env.err_integral = env.err_integral + 0.5 * (err + err_prev) * env.dt
    r = total(env.reward_plan, RewardInputs(
        err, err_prev, p.q, p.q_dot() if env._needs_qdot else 0.0, cmd, cmd_prev, a, env.action_prev[0],
        env.err_integral, env.dt, env.step_sign, env.step_size))
    return r, abs(p.theta) > env.env_limit


def goals_changed(env: Any, mask: Any) -> None:
    """The overshoot blocks' step, from where the aircraft is when the goal changes."""
    theta = env.plant.theta
    env.step_sign = pick(mask, step_sign(env.goal, theta), env.step_sign)
    env.step_size = pick(mask, abs(env.goal - theta), env.step_size)


def observe(env: Any, nt: Any, nq: Any) -> np.ndarray:
    p = env.plant
    return env.observer.observe(p.theta + nt, p.q + nq, env.goal, env.cmd)


def info(env: Any) -> dict[str, float]:
    p = env.plant
    return {"theta_rad": p.theta, "q_rad_s": p.q, "elevator_rad": p.elevator,
            "theta_goal_rad": env.goal, "elevator_cmd_rad": env.cmd}


# -- training ----------------------------------------------------------------------------------

from rlpilot.models.pitch.training import (EVAL_WORKERS, HYPERPARAMS_COMMENT, LOG_FIGURES, PRESET_HINT, PRESET_NOTE,  # noqa: E402
                                           PRESETS, TRAIN_PRESETS, TRAIN_TASK, TUNE_FIGURES, evaluate,
                                           meta_part, show, trained_line)

__all__ += ["EVAL_WORKERS", "HYPERPARAMS_COMMENT", "LOG_FIGURES", "PRESET_HINT", "PRESET_NOTE", "PRESETS", "TRAIN_TASK",
            "TUNE_FIGURES", "TrainConfig", "evaluate", "meta_part", "show", "trained_line"]
