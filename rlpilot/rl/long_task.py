"""The longitudinal task as data (``rlpilot/Longitudinal-v0``): what the agent sees, does,
is rewarded for and meets. Presets: ``default`` (randomised) and ``default_nominal``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rlpilot.autopilot.limits import ACTION_MODES
from rlpilot.autopilot.observation import LongObservationSpec
from rlpilot.rl.long_reward import get_long_reward
from rlpilot.rl.task import replace_checked

LONG_START_MODES = ("level", "random")


@dataclass(frozen=True)
class LongTaskConfig:
    """One longitudinal task.

    Attributes:
        observation: layout and scaling (autopilot/observation.py, ``long_*`` layouts).
        action_mode: ``rate`` or ``deflection`` for both actions (autopilot/limits.py
            ``ActionSpec``: elevator as the pitch task, throttle 0..1 alike).
        reward: a preset of rl/long_reward.py or a block expression.
        goal_range_deg: θ_goal ~ U(range) per episode (inside the pitch envelope); ±8°, the
            range the evaluation steps to and the ``train`` preset (the shipped policy's) uses.
        v_goal_range_m_s: V_goal ~ U(range); None = the aircraft's ``[envelope]`` airspeeds.
        start: ``level`` = trimmed level flight at V0 ~ U(V-goal range); ``random`` = trimmed
            at V0 and a flight-path angle ~ U(±start_gamma_deg) (clipped to what the engine holds).
        start_gamma_deg: see ``start``.
        envelope_deg: |θ| beyond this ends the episode (terminated).
        alpha_limit_deg: |α| beyond this is a stall and ends the episode; None = the
            aircraft's ``[envelope] alpha_max_deg`` (12°).
        episode_steps: steps until truncation (dt = 0.02 s).
        terminal_penalty: subtracted when the episode ends early.
        goal_change_prob: chance of one new goal pair at a random step mid-episode.
        aero_pct, aero_corner_prob, lag_s_range: as the pitch task (moment coefficients,
            corners, servo lag).
        mass_pct, thrust_pct: per-episode mass and thrust scale drawn in 1 ± this %.
        corner_mass_thrust: on a corner plant (``aero_corner_prob``), the mass and thrust
            scales at their corners too (1 ± ``mass_pct``, 1 ± ``thrust_pct``, random
            signs): the evaluation's ``heavy-weak`` and ``light-strong`` plants are such
            corners (without it, each aero corner comes in 1 of 64 episodes at any
            mass and thrust).
        gust_prob, gust_sigma_m_s, noise_prob, noise_theta_deg, noise_q_deg_s: as the pitch task.
    """

    observation: LongObservationSpec = field(default_factory=LongObservationSpec)
    action_mode: str = "rate"
    reward: str = "default"
    goal_range_deg: tuple[float, float] = (-8.0, 8.0)
    v_goal_range_m_s: tuple[float, float] | None = None
    start: str = "random"
    start_gamma_deg: float = 3.0
    envelope_deg: float = 10.0
    alpha_limit_deg: float | None = None
    episode_steps: int = 1000
    terminal_penalty: float = 50.0
    goal_change_prob: float = 0.5
    aero_pct: float = 0.0
    aero_corner_prob: float = 0.0
    lag_s_range: tuple[float, float] = (0.0, 0.0)
    mass_pct: float = 0.0
    thrust_pct: float = 0.0
    corner_mass_thrust: bool = False
    gust_prob: float = 0.0
    gust_sigma_m_s: float = 1.5
    noise_prob: float = 0.0
    noise_theta_deg: float = 0.02
    noise_q_deg_s: float = 0.1

    def __post_init__(self) -> None:
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"expected action_mode in {ACTION_MODES}, got {self.action_mode!r}")
        if self.start not in LONG_START_MODES:
            raise ValueError(f"expected start in {LONG_START_MODES}, got {self.start!r}")
        lo, hi = self.goal_range_deg
        if not (lo <= hi and abs(lo) < self.envelope_deg and abs(hi) < self.envelope_deg):
            raise ValueError(f"expected a goal range inside ±{self.envelope_deg} deg, got {self.goal_range_deg}")
        if self.v_goal_range_m_s is not None and not 0 < self.v_goal_range_m_s[0] <= self.v_goal_range_m_s[1]:
            raise ValueError(f"expected 0 < v_goal_range_m_s[0] <= [1], got {self.v_goal_range_m_s}")
        for k in ("mass_pct", "thrust_pct", "aero_pct"):
            if not 0 <= getattr(self, k) < 100:
                raise ValueError(f"expected {k} in [0, 100), got {getattr(self, k)!r}")
        if self.episode_steps < 1:
            raise ValueError(f"expected episode_steps >= 1, got {self.episode_steps!r}")
        get_long_reward(self.reward)  # validates

    def replace(self, **kw: Any) -> "LongTaskConfig":
        return replace_checked(self, kw)


#: What the ``train`` preset (the shipped policy's task, ``rlpilot train --model
#: longitudinal``) sets unlike ``default`` (the env's default task; the goal range and the
#: randomisation are the same). They are choices of the shipped training (docs/training.md,
#: "The task"): the ``long_est`` observation (both trim estimators), the ``train`` reward (the
#: policy bar's precision bonuses) and level starts at 42..56 m/s (what every randomised plant
#: can hold); ``default`` keeps the plain ``long_default`` observation and ``default`` reward
#: and starts anywhere in the airspeed envelope, climbing or descending. ``task="train"`` is the
#: shipped policy's task. tests/test_task_defaults.py keeps this list equal to the presets.
TRAIN_ONLY_FIELDS = ("observation", "reward", "start", "v_goal_range_m_s")

LONG_TASK_PRESETS: dict[str, LongTaskConfig] = {
    # randomised as the pitch default (±20 % moment coefficients, corners, servo lag, gusts,
    # noise) plus mass ±10 % and thrust ±15 %.
    "default": LongTaskConfig(aero_pct=20.0, aero_corner_prob=0.25, lag_s_range=(0.0, 0.05), mass_pct=10.0,
                              thrust_pct=15.0, gust_prob=0.3, noise_prob=0.3),
    "default_nominal": LongTaskConfig(),
    # what `rlpilot train --model longitudinal` trains on: the default randomisation, the
    # pitch goals over the whole range the evaluation steps to (±8°, as the pitch task) and
    # the reward with the precision bonuses of the policy bar (rl/long_reward.py "train");
    # starts in level flight at 42..56 m/s (the evaluation flies 45..55), which every
    # randomised plant's engine can hold (at 60 m/s, or 56 m/s climbing 1°, the heavy
    # weak-engine corner cannot: docs/training.md). The observation is ``long_est``: both
    # trims estimated (the moment observer, τ 0.08 s, and the thrust observer): its files
    # fly 19-20 of the 20 perturbed cases within the off-nominal bar, ``long_default``'s
    # 4-11 (docs/training.md, "Both trims estimated" and "long_est as the preset").
    "train": LongTaskConfig(goal_range_deg=(-8.0, 8.0), reward="train", start="level",
                            observation=LongObservationSpec(layout="long_est", dist_tau_s=0.08),
                            v_goal_range_m_s=(42.0, 56.0), aero_pct=20.0,
                            aero_corner_prob=0.25, lag_s_range=(0.0, 0.05), mass_pct=10.0,
                            thrust_pct=15.0, gust_prob=0.3, noise_prob=0.3),
}


def get_long_task(task: LongTaskConfig | str | None, overrides: dict[str, Any] | None = None) -> LongTaskConfig:
    if isinstance(task, LongTaskConfig):
        t = task
    else:
        name = task or "default"
        if name not in LONG_TASK_PRESETS:
            raise ValueError(f"expected a longitudinal task preset in {sorted(LONG_TASK_PRESETS)}, got {name!r}")
        t = LONG_TASK_PRESETS[name]
    return t.replace(**overrides) if overrides else t
