"""A stable-baselines3 ``VecEnv`` over N aircraft of one model, stepped as one numpy batch.

The same task, episode sampler, observer, limits and reward as
:class:`~rlpilot.rl.env.AircraftEnv` (:func:`~rlpilot.rl.env.setup_task`, the model's
learning layer), with the physics of all N aircraft advanced by one call of the model's
batched plant; resets go through its ``reset_some``. Sub-environment i draws its episodes
from its own generator (seeded ``seed + i``); sensor noise and gusts come from one shared
generator (``seed + 1_000_003``). Ended aircraft auto-reset as SB3 expects
(``terminal_observation`` and ``TimeLimit.truncated`` in their info).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from rlpilot import models
from rlpilot.rl.env import change_goals, learning_of, setup_task
from rlpilot.rl.task import TaskConfig, sample_episode
from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.disturbance import NoiseConfig, sensor_noise


class BatchedVecEnv(VecEnv):
    """What a batched env (one physics batch, no per-env objects) has of SB3's VecEnv
    interface: seeding one generator per env, attributes held once for all."""

    def finish_step(self, terminated: np.ndarray, truncated: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """The observation, dones and infos of a step: ended aircraft report their last
        observation (SB3's ``terminal_observation``) and start their next episode."""
        obs = self._observe()
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            idx = np.flatnonzero(dones)
            for i in idx:
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i])
            self._reset_envs(idx)
            obs[idx] = self._observe()[idx]
        return obs, dones, infos

    def close(self) -> None:
        pass

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        s = self._seed if seed is None else seed
        self.rngs = [np.random.default_rng(s + i) for i in range(self.num_envs)]
        return [s + i for i in range(self.num_envs)]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        raise AttributeError(f"{type(self).__name__} has no per-env method {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


class AircraftVecEnv(BatchedVecEnv):
    """N environments of ``model`` with batched physics."""

    @property
    def learning(self) -> Any:
        """The model's learning layer (a module: looked up, not held, so the env copies)."""
        return learning_of(self.model)

    def __init__(self, model: models.Model | str, n_envs: int, task: TaskConfig | str | None = None,
                 aircraft: AircraftConfig | None = None, seed: int = 0, **task_overrides: Any):
        if n_envs < 1:
            raise ValueError(f"expected n_envs >= 1, got {n_envs}")
        setup_task(self, model, task, aircraft, task_overrides)
        self.render_mode = None
        super().__init__(n_envs, self.observation_space, self.action_space)
        n = n_envs
        self._seed = seed
        self.rngs = [np.random.default_rng(seed + i) for i in range(n)]
        self.noise_rng = np.random.default_rng(seed + 1_000_003)
        self.plant = self.learning.make_plant(self, n, self.noise_rng)
        self.observer = self.learning.make_observer(self, n)
        self.noise_theta_deg, self.noise_q_deg_s = np.zeros(n), np.zeros(n)  # per env, set at its reset
        self.noise = NoiseConfig(self.noise_theta_deg, self.noise_q_deg_s)  # views of the two
        for k in self.task.GOALS:
            setattr(self, k, np.zeros(n))
            setattr(self, k + "2", np.zeros(n))
        self.change_step = np.full(n, -1)
        self._n = self.model.n_commands
        self.action_prev = tuple(np.zeros(n) for _ in range(self._n))
        self.steps = np.zeros(n, dtype=np.int64)
        self._actions = np.zeros((n, self._n))
        self.learning.init_batch(self, n)  # the model's own per-env arrays

    # -- episode bookkeeping ----------------------------------------------------------------
    def _reset_envs(self, idx: np.ndarray) -> None:
        eps = [sample_episode(self.task, self.rngs[i], **self.episode_ctx) for i in idx]
        for i, ep in zip(idx, eps):
            self.noise_theta_deg[i], self.noise_q_deg_s[i] = ep.noise.theta_deg, ep.noise.q_deg_s
            for k in self.task.GOALS:
                getattr(self, k)[i], getattr(self, k + "2")[i] = ep.part[k], ep.part[k + "2"]
            self.change_step[i] = ep.change_step
        var = {k: [ep.scales[k] for ep in eps] for k in (eps[0].scales if eps else ())}
        var["gust_sigma_m_s"] = [ep.gust_sigma_m_s for ep in eps]
        self.learning.start_some(self, idx, eps, var)
        for a in self.action_prev:
            a[idx] = 0.0
        self.steps[idx] = 0
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[idx] = True
        self.observer.reset(mask)

    def _observe(self) -> np.ndarray:
        nt, nq = sensor_noise(self.noise, self.noise_rng, self.num_envs)
        return self._observe_part(self, nt, nq)

    # -- VecEnv API -------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        self._reset_envs(np.arange(self.num_envs))
        return self._observe()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, self._n)

    def step_wait(self):
        a = np.clip(np.nan_to_num(self._actions, nan=0.0), -1.0, 1.0)
        acts = tuple(a[:, k].copy() for k in range(self._n))
        r, terminated = self._advance(self, acts)
        r = np.broadcast_to(np.asarray(r, dtype=np.float64), (self.num_envs,)).copy()
        self.action_prev = acts
        self.steps += 1
        r[terminated] -= self.task.terminal_penalty
        truncated = (self.steps >= self.task.episode_steps) & ~terminated
        change = self.change_step == self.steps
        if change.any():
            change_goals(self, change)
        obs, dones, infos = self.finish_step(terminated, truncated)
        return obs, r.astype(np.float32), dones, infos
