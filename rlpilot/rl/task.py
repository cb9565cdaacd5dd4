"""The learning task as data: what the agent sees, does, is rewarded for, and meets.

:class:`TaskConfig` holds what every model's task has: the observation, the action mode,
the reward, the goal range and start mode, the episode (envelope, length, terminal penalty,
goal change) and the randomisation (aero coefficients and their corners, servo lag, gusts,
sensor noise). A model's task is a subclass in its learning layer
(``rlpilot/models/<name>/learning.py``, ``Task``) that adds its own fields (the model part)
and draws its own goals and start (:meth:`TaskConfig.draw_start`); :func:`sample_episode`
makes the shared draws around them, in one order for every model.

A task is stored in every policy file (``meta["task"]``: :meth:`TaskConfig.to_dict`), so a
policy always carries the task it was trained on.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from rlpilot import models
from rlpilot.autopilot.limits import ACTION_MODES
from rlpilot.sim.disturbance import NoiseConfig, draw_aero_corner, draw_aero_scale

RAD = math.pi / 180.0


def replace_checked(cfg: Any, kw: dict[str, Any]) -> Any:
    """``dataclasses.replace(cfg, **kw)``, an unknown option a one-line error naming the
    known ones."""
    known = {f.name for f in dataclasses.fields(cfg)}
    unknown = sorted(set(kw) - known)
    if unknown:
        raise ValueError(f"unknown task option {unknown[0]!r}; expected one of {sorted(known)}")
    return dataclasses.replace(cfg, **kw)


@dataclass(frozen=True)
class TaskConfig:
    """What every model's task has (a model's ``Task`` subclass adds its part).

    Attributes:
        observation: the observation layout and scaling (the model's observation spec).
        action_mode: ``deflection`` (action ±1 = the full command range) or ``rate``
            (action ±1 = ± the rate limit, integrated into the command).
        reward: a reward preset name or block expression (the model's reward blocks).
        goal_range_deg: θ_goal is drawn uniformly from this range each episode.
        start: how an episode starts (the model's ``START_MODES``).
        envelope_deg: |θ| beyond this ends the episode (terminated).
        episode_steps: steps until truncation (dt = 0.02 s each).
        terminal_penalty: subtracted from the reward when the episode ends early.
        goal_change_prob: chance per episode of one new goal at a random step in the
            middle of the episode (teaches steps from any attitude, as the autopilot flies).
        aero_pct: per-episode randomisation of cm0, cm_alpha, cm_q, cm_de by ± this %.
        aero_corner_prob: chance per randomised episode of a corner plant instead: every
            coefficient at +aero_pct or -aero_pct and the longest servo lag (the worst
            cases a uniform draw almost never makes).
        lag_s_range: servo first-order lag drawn uniformly from this range per episode.
        gust_prob, gust_sigma_m_s: chance per episode of gusts, and their max sigma.
        noise_prob, noise_theta_deg, noise_q_deg_s: chance per episode of sensor noise.
    """

    #: the start modes the model's task knows
    START_MODES: ClassVar[tuple[str, ...]] = ("level", "random")
    #: the reset options the model's task knows
    OPTIONS: ClassVar[tuple[str, ...]] = ("nominal",)
    #: whether a corner plant still draws the uniform lag it then replaces (as the pitch
    #: task always did; kept so that a seed gives the episodes it gave)
    LAG_DRAWN_ON_CORNER: ClassVar[bool] = False
    #: the goals an episode draws (``part`` keys; each changes to ``<name>2`` mid-episode)
    GOALS: ClassVar[tuple[str, ...]] = ("goal",)

    observation: Any = None
    action_mode: str = "rate"
    reward: str = "default"
    goal_range_deg: tuple[float, float] = (-8.0, 8.0)
    start: str = "random"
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

    def __post_init__(self) -> None:
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"expected action_mode in {ACTION_MODES}, got {self.action_mode!r}")
        if self.start not in self.START_MODES:
            raise ValueError(f"expected start in {self.START_MODES}, got {self.start!r}")
        lo, hi = self.goal_range_deg
        if not (lo <= hi and abs(lo) < self.envelope_deg and abs(hi) < self.envelope_deg):
            raise ValueError(f"expected a goal range inside ±{self.envelope_deg} deg, got {self.goal_range_deg}")
        self.check_part()

    # -- the model part (overridden by the model's Task) ------------------------------------
    def check_part(self) -> None:
        """The model's own checks (and the reward's, through the model's blocks)."""

    def draw_start(self, rng: np.random.Generator, opts: dict[str, Any], **ctx: Any) -> tuple[dict[str, Any], bool]:
        """(the episode's goals and start, whether the episode is nominal) from ``opts``
        and ``rng``; ``ctx``: what the env knows (limits, ranges). Every model's Task defines it."""
        raise TypeError(f"expected a model's Task (rlpilot/models/<name>/learning.py), got the shared "
                        f"{type(self).__name__}, which draws no start")

    def draw_scales(self, rng: np.random.Generator, nominal: bool, corner: bool) -> dict[str, float]:
        """The model's own plant scales (drawn after the aero coefficients)."""
        return {}

    def draw_goals2(self, rng: np.random.Generator, part: dict[str, Any], **ctx: Any) -> dict[str, float]:
        """The goals after the mid-episode change (``goal`` -> ``goal2``, ...). Every model's Task defines it."""
        raise TypeError(f"expected a model's Task (rlpilot/models/<name>/learning.py), got the shared "
                        f"{type(self).__name__}, which draws no goals")

    # -- data -------------------------------------------------------------------------------
    def replace(self, **kw: Any) -> "TaskConfig":
        return replace_checked(self, kw)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TaskConfig":
        d = dict(d)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - set(fields))
        if unknown:
            raise ValueError(f"task config: unknown key {unknown[0]!r}; expected one of {sorted(fields)}")
        if "observation" in d:
            d["observation"] = type(cls().observation).from_dict(d["observation"])
        for k, v in d.items():
            if isinstance(v, list) and str(fields[k].type).startswith("tuple"):
                d[k] = tuple(v)
        return cls(**d)


def model_task(model: models.Model | str, task: "TaskConfig | str | None" = None) -> "TaskConfig":
    """The task of ``model``: its preset ``task`` (default ``default``), or ``task`` itself
    if it is one of the model's task objects."""
    learning = models.get(model).learning
    return task if isinstance(task, learning.Task) else learning.get_task(task or "default")


@dataclass
class Episode:
    """What one episode's reset draws (SI units): the shared draws, and the model's (its
    goals and start: ``goal``, ``theta0``, ``v_goal`` ...) in ``part``, read as attributes."""

    part: dict[str, Any]
    aero_scale: tuple[float, float, float, float]
    lag_s: float
    gust_sigma_m_s: float
    noise: NoiseConfig
    change_step: int  # -1: no goal change

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["part"][name]
        except KeyError:
            raise AttributeError(name) from None

    @property
    def scales(self) -> dict[str, Any]:
        """The plant variation, as the plant's ``configure``/``reset_some`` take it."""
        return {"aero_scale": self.aero_scale, "lag_s": self.lag_s,
                **{k: v for k, v in self.part.items() if k.endswith("_scale")}}


def sample_episode(task: TaskConfig, rng: np.random.Generator, options: dict | None = None,
                   **ctx: Any) -> Episode:
    """Draw an episode's goals, start and plant variation: the model's goals and start
    (``task.draw_start``), then the aero coefficients (a corner plant with
    ``aero_corner_prob``), the model's plant scales, the servo lag, gusts, sensor noise and
    the goal change, in that order. ``ctx`` goes to the model's draws."""
    opts = dict(options or {})
    unknown = sorted(set(opts) - set(task.OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset option {unknown[0]!r}; expected {', '.join(task.OPTIONS)}")
    part, nominal = task.draw_start(rng, opts, **ctx)
    pct = task.aero_pct
    scale = (1.0, 1.0, 1.0, 1.0) if nominal or pct == 0 else draw_aero_scale(rng, pct)
    corner = not nominal and pct > 0 and task.aero_corner_prob > 0 and rng.uniform() < task.aero_corner_prob
    if corner:  # a worst case: every coefficient at ±aero_pct, the longest servo lag
        scale = draw_aero_corner(rng, pct)
    part.update(task.draw_scales(rng, nominal, corner))
    if nominal:
        lag = 0.0
    elif corner:
        if task.LAG_DRAWN_ON_CORNER:
            rng.uniform(*task.lag_s_range)
        lag = float(task.lag_s_range[1])
    else:
        lag = float(rng.uniform(*task.lag_s_range))
    gust = 0.0
    if not nominal and task.gust_prob > 0 and rng.uniform() < task.gust_prob:
        gust = float(rng.uniform(0.0, task.gust_sigma_m_s))
    noise = NoiseConfig()
    if not nominal and task.noise_prob > 0 and rng.uniform() < task.noise_prob:
        noise = NoiseConfig(task.noise_theta_deg, task.noise_q_deg_s)
    change = -1
    if not nominal and task.goal_change_prob > 0 and rng.uniform() < task.goal_change_prob:
        change = int(rng.integers(task.episode_steps // 4, task.episode_steps // 2))
        part.update(task.draw_goals2(rng, part, **ctx))
    else:
        part.update({f"{k}2": part[k] for k in task.GOALS})
    return Episode(part, scale, lag, gust, noise, change)

