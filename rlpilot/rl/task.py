"""The learning task as data: what the agent sees, does, is rewarded for, and meets.

``TaskConfig`` is stored in every policy file, so a policy always carries the task it
was trained on. Presets: ``seed`` (the thesis' final setting), ``seed_ideal`` (the same on
the ideal elevator the thesis trained with) and ``default`` (rlpilot's).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from rlpilot.autopilot.limits import ACTION_MODES
from rlpilot.autopilot.observation import ObservationSpec
from rlpilot.rl.reward import get_reward
from rlpilot.sim.actuator import SERVOS

START_MODES = ("seed", "level", "random")


def replace_checked(cfg: Any, kw: dict[str, Any]) -> Any:
    """``dataclasses.replace(cfg, **kw)``, an unknown option a one-line error naming the
    known ones (the pitch and the longitudinal task configs share it)."""
    known = {f.name for f in dataclasses.fields(cfg)}
    unknown = sorted(set(kw) - known)
    if unknown:
        raise ValueError(f"unknown task option {unknown[0]!r}; expected one of {sorted(known)}")
    return dataclasses.replace(cfg, **kw)


@dataclass(frozen=True)
class TaskConfig:
    """One pitch-tracking task.

    Attributes:
        observation: observation layout and scaling (see autopilot/observation.py).
        action_mode: ``deflection`` (action ±1 = ±15° elevator, the seed's) or ``rate``
            (action ±1 = ± the rate limit, integrated into the command).
        reward: a reward preset name or block expression (rl/reward.py).
        goal_range_deg: θ_goal is drawn uniformly from this range each episode (the seed's
            second methodology); reset options must lie inside it.
        start: ``seed`` = θ0 = θ_goal ± U(start_offset_deg), q0 = ±U(start_q_rad_s) (§4.6);
            ``level`` = θ0 = 0; ``random`` = θ0 uniform in the goal range. The servo starts
            at the trim of θ0 in every mode.
        start_offset_deg, start_q_rad_s: the §4.6 ranges.
        envelope_deg: |θ| beyond this ends the episode (terminated).
        episode_steps: steps until truncation (dt = 0.02 s each).
        terminal_penalty: subtracted from the reward when the envelope is left.
        goal_change_prob: chance per episode of one new θ_goal at a random step in the
            middle of the episode (teaches steps from any attitude, as the autopilot flies).
        aero_pct: per-episode randomisation of cm0, cm_alpha, cm_q, cm_de by ± this %.
        aero_corner_prob: chance per randomised episode of a corner plant instead: every
            coefficient at +aero_pct or -aero_pct and the longest servo lag (the
            worst cases a uniform draw almost never makes).
        lag_s_range: servo first-order lag drawn uniformly from this range per episode.
        gust_prob, gust_sigma_m_s: chance per episode of gusts, and their max sigma.
        noise_prob, noise_theta_deg, noise_q_deg_s: chance per episode of sensor noise.
        pitch_damping: False = the seed-exact model (no Cmq term).
        servo: ``real`` = the aircraft's elevator servo (±15°, 60°/s, its lag) and the flight
            computer's rate limit; ``ideal`` = the thesis' (its §6.2.3): the command is
            applied with no rate limit and no lag, saturation ±15° kept
            (rlpilot.sim.actuator.with_servo). Ideal needs the ``deflection`` action (a rate
            action is scaled by the rate limit it removes) and no servo lag.
    """

    observation: ObservationSpec = field(default_factory=ObservationSpec)
    action_mode: str = "rate"
    reward: str = "default"
    goal_range_deg: tuple[float, float] = (-8.0, 8.0)
    start: str = "random"
    start_offset_deg: float = 5.0
    start_q_rad_s: float = 0.01
    envelope_deg: float = 10.0
    episode_steps: int = 400
    terminal_penalty: float = 50.0
    goal_change_prob: float = 0.5
    aero_pct: float = 0.0
    aero_corner_prob: float = 0.0
    lag_s_range: tuple[float, float] = (0.0, 0.0)
    gust_prob: float = 0.0
    gust_sigma_m_s: float = 1.5
    noise_prob: float = 0.0
    noise_theta_deg: float = 0.02
    noise_q_deg_s: float = 0.1
    pitch_damping: bool = True
    servo: str = "real"

    def __post_init__(self) -> None:
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"expected action_mode in {ACTION_MODES}, got {self.action_mode!r}")
        if self.start not in START_MODES:
            raise ValueError(f"expected start in {START_MODES}, got {self.start!r}")
        lo, hi = self.goal_range_deg
        if not (lo <= hi and abs(lo) < self.envelope_deg and abs(hi) < self.envelope_deg):
            raise ValueError(f"expected a goal range inside ±{self.envelope_deg} deg, got {self.goal_range_deg}")
        get_reward(self.reward)  # validates
        if self.servo not in SERVOS:
            raise ValueError(f"expected servo in {SERVOS}, got {self.servo!r}")
        if self.servo == "ideal" and (self.action_mode != "deflection" or tuple(self.lag_s_range) != (0.0, 0.0)):
            raise ValueError(f"expected action_mode 'deflection' and lag_s_range (0, 0) with servo 'ideal' "
                             f"(no rate limit, no lag), got {self.action_mode!r} and {tuple(self.lag_s_range)}")

    def replace(self, **kw: Any) -> "TaskConfig":
        return replace_checked(self, kw)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["goal_range_deg"] = list(self.goal_range_deg)
        d["lag_s_range"] = list(self.lag_s_range)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TaskConfig":
        d = dict(d)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"task config: unknown key {unknown[0]!r}; expected one of {sorted(known)}")
        if "observation" in d:
            d["observation"] = ObservationSpec.from_dict(d["observation"])
        for k in ("goal_range_deg", "lag_s_range"):
            if k in d:
                d[k] = tuple(d[k])
        return cls(**d)


TASK_PRESETS: dict[str, TaskConfig] = {
    # The thesis' final agent (§5.4): state (q, Δθ, θ), elevator deflection as the action,
    # its final reward in degrees, θ_goal drawn per episode, start per §4.6, nominal plant.
    # The thesis does not say what leaving the envelope costs; with no cost, DDPG learns to
    # end its negative-reward episodes by diving out of the envelope (measured: it did, at
    # the rate limit, for 60k steps), so the episode end costs 1000 (docs/training.md).
    "seed": TaskConfig(
        observation=ObservationSpec("seed"), action_mode="deflection", reward="seed",
        goal_range_deg=(-8.0, 8.0), start="seed", episode_steps=400, terminal_penalty=1000.0,
        goal_change_prob=0.0),
    # rlpilot's: rate action, integral-aware observation whose elevator term is measured
    # from the estimated trim (a disturbance observer, autopilot/observation.py), linear-
    # error reward with precision bonuses, mid-episode goal changes, domain randomisation.
    "default": TaskConfig(
        observation=ObservationSpec("default_rel", dist_tau_s=0.2), action_mode="rate", reward="default",
        goal_range_deg=(-10.0, 10.0), envelope_deg=15.0, start="random", episode_steps=400,
        terminal_penalty=50.0,
        goal_change_prob=0.5, aero_pct=20.0, aero_corner_prob=0.25, lag_s_range=(0.0, 0.05), gust_prob=0.3,
        gust_sigma_m_s=1.5, noise_prob=0.3),
    # The thesis' agent on the elevator it trained with: no rate limit, no lag (§6.2.3).
    "seed_ideal": TaskConfig(
        observation=ObservationSpec("seed"), action_mode="deflection", reward="seed",
        goal_range_deg=(-8.0, 8.0), start="seed", episode_steps=400, terminal_penalty=1000.0,
        goal_change_prob=0.0, servo="ideal"),
    # The same task without randomisation (for ablations and fast tests).
    "default_nominal": TaskConfig(),
}


def get_task(name: str) -> TaskConfig:
    try:
        return TASK_PRESETS[name]
    except KeyError:
        raise ValueError(f"expected a task preset in {sorted(TASK_PRESETS)}, got {name!r}") from None


def deg(x: float) -> float:
    return math.degrees(x)
