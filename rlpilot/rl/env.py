"""The Gymnasium env of every model: ``rlpilot/Pitch-v0``, ``rlpilot/Longitudinal-v0``, ...

:class:`AircraftEnv` takes a model (``rlpilot.models.get(name)``) and flies it with the
model's learning layer (``rlpilot/models/<name>/learning.py``, whose docstring is the env's
description: spaces, rewards, starting state, episode end). ``rlpilot.rl`` registers each
model's ``env_id`` with ``kwargs={"model": name}``::

    import gymnasium as gym
    import rlpilot.rl                          # registers every model's env id
    env = gym.make("rlpilot/Pitch-v0", task="default")
    env = gym.make("rlpilot:rlpilot/Longitudinal-v0", task="train")   # without the import

The env itself, for every model: the task (a preset name or task object, with overrides),
the action spec and the reward, the spaces (one action in [-1, 1] per command channel), the
episode draws (:func:`rlpilot.rl.task.sample_episode`), the action checks, the terminal
penalty, the truncation and the mid-episode goal change. The batched
:class:`rlpilot.rl.vec_env.AircraftVecEnv` does the same over N aircraft; this one steps the
model's one-aircraft plant on Python floats (a batch of one is several times slower and
rounds otherwise), through the same model functions (written for floats and arrays alike).
With SB3, train on one torch thread (``torch_threads``, 1 in every preset).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from rlpilot import models
from rlpilot.autopilot.limits import ActionSpec
from rlpilot.rl.reward import compiled
from rlpilot.rl.task import RAD, Episode, TaskConfig, model_task, sample_episode
from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.disturbance import GustConfig, sensor_noise


_LEARNING: dict[str, Any] = {}


def learning_of(model: models.Model) -> Any:
    """The model's learning layer, looked up once (``Model.learning`` imports it by name)."""
    layer = _LEARNING.get(model.name)
    if layer is None:
        layer = _LEARNING[model.name] = model.learning
    return layer


def setup_task(env: Any, model: models.Model | str, task: TaskConfig | str | None,
               aircraft: AircraftConfig | None, overrides: dict[str, Any]) -> None:
    """What the scalar and the batched env share: model, task, aircraft, action scaling,
    reward, spaces and the model's own setup (set as attributes of ``env``)."""
    env.model = models.get(model)
    learning = learning_of(env.model)
    env.task = model_task(env.model, task)
    if overrides:
        env.task = env.task.replace(**overrides)
    env.aircraft = learning.aircraft_for(env.task, aircraft)
    env.dt = env.aircraft.timing.dt_s
    env.action_spec = ActionSpec(env.task.action_mode)
    env.reward_spec = learning.get_reward(env.task.reward)
    env.reward_plan = compiled(env.reward_spec)
    b = env.task.observation.bound
    env.observation_space = gym.spaces.Box(-b, b, (env.task.observation.size,), np.float32)
    env.action_space = gym.spaces.Box(-1.0, 1.0, (env.model.n_commands,), np.float32)
    env.env_limit = env.task.envelope_deg * RAD
    env._advance, env._observe_part, env._info = learning.advance, learning.observe, learning.info  # per step
    learning.setup(env)


def pick(mask: Any, new: Any, old: Any) -> Any:
    """``new`` where ``mask`` (a bool for one env, an array for a batch), else ``old``."""
    return np.where(mask, new, old) if isinstance(mask, np.ndarray) else (new if mask else old)


def change_goals(env: Any, mask: Any) -> None:
    """The mid-episode goal change where ``mask``: each goal to its second value, then the
    model's own bookkeeping (``learning.goals_changed``)."""
    for k in env.task.GOALS:
        setattr(env, k, pick(mask, getattr(env, k + "2"), getattr(env, k)))
    env.learning.goals_changed(env, mask)


class AircraftEnv(gym.Env):
    """One aircraft of ``model`` on its task (module docstring; the model's learning layer
    describes its spaces, rewards, starts and ends)."""

    metadata = {"render_modes": [], "render_fps": 50}

    @property
    def learning(self) -> Any:
        """The model's learning layer (a module: looked up, not held, so the env copies)."""
        return learning_of(self.model)

    def __init__(self, model: models.Model | str = models.DEFAULT, task: TaskConfig | str | None = None,
                 aircraft: AircraftConfig | None = None, render_mode: str | None = None, **task_overrides: Any):
        setup_task(self, model, task, aircraft, task_overrides)
        self.observer = self.learning.make_observer(self, None)
        self.plant = self.learning.make_plant(self, None, np.random.default_rng(0))
        self.render_mode = render_mode
        self._ep: Episode | None = None
        self._n = self.model.n_commands

    # -- gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        ep = sample_episode(self.task, rng, options, **self.episode_ctx)
        self._ep = ep
        p = self.plant
        p.rng = rng
        p.configure(**ep.scales, gust=GustConfig(ep.gust_sigma_m_s))
        for k in self.task.GOALS:
            setattr(self, k, ep.part[k])
            setattr(self, k + "2", ep.part[k + "2"])
        self.learning.start(self, ep)
        self.noise = ep.noise
        self.action_prev = (0.0,) * self._n
        self.steps = 0
        self.observer.reset()
        return self._observe(), self._info(self)

    def step(self, action):
        acts = self._actions(action)
        r, terminated = self._advance(self, acts)
        self.action_prev = acts
        self.steps += 1
        if terminated:
            r -= self.task.terminal_penalty
        truncated = self.steps >= self.task.episode_steps
        if self._ep.change_step == self.steps:
            change_goals(self, True)
        return self._observe(), float(r), bool(terminated), truncated, self._info(self)

    # -- helpers ---------------------------------------------------------------------------
    def _actions(self, action: Any) -> tuple[float, ...]:
        """The actions as floats in [-1, 1] (one per command channel)."""
        n = self._n
        if type(action) is np.ndarray and action.shape == (n,):  # the usual case, cheaply
            acts = action.tolist()
        else:
            flat = np.asarray(action, dtype=np.float64).reshape(-1)
            if flat.size != n and not (n == 1 and flat.size > 1):
                raise ValueError(f"expected {n} finite actions in [-1, 1], got {action!r}")
            acts = [float(flat[i]) for i in range(n)]
        out = []
        for a in acts:
            if not math.isfinite(a):
                raise ValueError(f"expected a finite action in [-1, 1], got {a!r}" if n == 1 else
                                 f"expected {n} finite actions in [-1, 1], got {action!r}")
            out.append(-1.0 if a < -1.0 else (1.0 if a > 1.0 else a))
        return tuple(out)

    def _observe(self) -> np.ndarray:
        nt, nq = sensor_noise(self.noise, self.np_random)
        return self._observe_part(self, nt, nq)
