"""A stable-baselines3 ``VecEnv`` over N aircraft stepped as one numpy batch.

The same task, episode sampler, observer, limits and reward as :class:`PitchEnv`, with the
physics of all N aircraft advanced by one call of the batched :class:`~rlpilot.sim.plant.Plant`.
The task's servo (``ideal``: no rate limit, no lag) comes with the task, through the same
:func:`~rlpilot.rl.env.setup_task`, so the batch flies the elevator the scalar env does.
Each sub-environment has its own random generator (seeded ``seed + i``) and auto-resets
as SB3 expects (``terminal_observation`` and ``TimeLimit.truncated`` in its info).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from rlpilot.autopilot.observation import Observer
from rlpilot.rl.env import sample_episode, setup_task, step_sign
from rlpilot.rl.reward import RewardInputs, compute_reward
from rlpilot.rl.task import TaskConfig
from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.disturbance import NoiseConfig, sensor_noise
from rlpilot.sim.plant import Plant

RAD = math.pi / 180.0


class BatchedVecEnv(VecEnv):
    """What rlpilot's batched envs (one physics batch, no per-env objects) share of SB3's
    VecEnv interface: seeding one generator per env, attributes held once for all."""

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


class PitchVecEnv(BatchedVecEnv):
    """N pitch-tracking environments with batched physics."""

    def __init__(self, n_envs: int, task: TaskConfig | str | None = None,
                 aircraft: AircraftConfig | None = None, seed: int = 0, **task_overrides: Any):
        if n_envs < 1:
            raise ValueError(f"expected n_envs >= 1, got {n_envs}")
        setup_task(self, task, aircraft, task_overrides)
        spec = self.task.observation
        self.render_mode = None
        super().__init__(n_envs, self.observation_space, self.action_space)
        n = n_envs
        self._seed = seed
        self.rngs = [np.random.default_rng(seed + i) for i in range(n)]
        self.noise_rng = np.random.default_rng(seed + 1_000_003)
        self.plant = Plant(self.aircraft, n=n, rng=self.noise_rng)
        self.observer = Observer(spec, self.dt, n=n)
        self.env_limit = self.task.envelope_deg * RAD
        self.noise_theta_deg = np.zeros(n)  # per-env sensor noise, set at each env's reset
        self.noise_q_deg_s = np.zeros(n)
        self.noise = NoiseConfig(self.noise_theta_deg, self.noise_q_deg_s)  # views of the two
        self.goal = np.zeros(n)
        self.goal2 = np.zeros(n)
        self.change_step = np.full(n, -1)
        self.step_sign = np.zeros(n)
        self.step_size = np.zeros(n)
        self.cmd = np.zeros(n)
        self.action_prev = np.zeros(n)
        self.err_integral = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)
        self._actions = np.zeros(n)

    # -- episode bookkeeping ----------------------------------------------------------------
    def _reset_envs(self, idx: np.ndarray) -> None:
        eps = [sample_episode(self.task, self.rngs[i]) for i in idx]
        for i, ep in zip(idx, eps):
            self.noise_theta_deg[i] = ep.noise.theta_deg
            self.noise_q_deg_s[i] = ep.noise.q_deg_s
            self.goal[i], self.goal2[i], self.change_step[i] = ep.goal, ep.goal2, ep.change_step
        pl = self.plant
        pl.reset_some(idx, [ep.theta0 for ep in eps], [ep.q0 for ep in eps],
                      aero_scale=[ep.aero_scale for ep in eps], lag_s=[ep.lag_s for ep in eps],
                      gust_sigma_m_s=[ep.gust_sigma_m_s for ep in eps])
        self.cmd[idx] = self.nominal_trim(pl.theta[idx])  # as PitchEnv.reset
        self.step_sign[idx] = step_sign(self.goal[idx], pl.theta[idx])
        self.step_size[idx] = np.abs(self.goal[idx] - pl.theta[idx])
        self.action_prev[idx] = 0.0
        self.err_integral[idx] = 0.0
        self.steps[idx] = 0
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[idx] = True
        self.observer.reset(mask)

    def _observe(self) -> np.ndarray:
        pl = self.plant
        nt, nq = sensor_noise(self.noise, self.noise_rng, self.num_envs)
        return self.observer.observe(pl.theta + nt, pl.q + nq, self.goal, self.cmd)

    # -- VecEnv API -------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        self._reset_envs(np.arange(self.num_envs))
        return self._observe()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs)

    def step_wait(self):
        a = np.clip(np.nan_to_num(self._actions, nan=0.0), -1.0, 1.0)
        pl = self.plant
        cmd_prev = self.cmd
        err_prev = self.goal - pl.theta
        cmd = self.action_spec.to_command(a, cmd_prev, self.limits)
        pl.step(cmd)
        self.cmd = cmd
        self.steps += 1
        err = self.goal - pl.theta
        self.err_integral = self.err_integral + 0.5 * (err + err_prev) * self.dt
        qd = pl.q_dot() if self._needs_qdot else 0.0
        r = compute_reward(self.reward_spec, RewardInputs(
            err, err_prev, pl.q, qd, cmd, cmd_prev, a, self.action_prev, self.err_integral, self.dt,
            self.step_sign, self.step_size))
        r = np.broadcast_to(np.asarray(r, dtype=np.float64), (self.num_envs,)).copy()
        self.action_prev = a
        terminated = np.abs(pl.theta) > self.env_limit
        r[terminated] -= self.task.terminal_penalty
        truncated = (self.steps >= self.task.episode_steps) & ~terminated
        change = self.change_step == self.steps
        if change.any():
            self.goal = np.where(change, self.goal2, self.goal)
            self.step_sign = np.where(change, step_sign(self.goal, pl.theta), self.step_sign)
            self.step_size = np.where(change, np.abs(self.goal - pl.theta), self.step_size)
        obs, dones, infos = self.finish_step(terminated, truncated)
        return obs, r.astype(np.float32), dones, infos
