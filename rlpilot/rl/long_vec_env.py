"""A stable-baselines3 ``VecEnv`` over N longitudinal aircraft stepped as one numpy batch.

The same task, episode sampler, observer, limits and reward as
:class:`~rlpilot.rl.long_env.LongitudinalEnv`; the physics of all N aircraft advances in one
call of the batched :class:`~rlpilot.sim.longitudinal.LongPlant`, resets go through its
``reset_some``. Sub-environment i draws its episodes from its own generator (``seed + i``)
and auto-resets as SB3 expects (``terminal_observation``, ``TimeLimit.truncated``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rlpilot.autopilot.observation import LongObserver
from rlpilot.rl.long_env import holdable_start, sample_long_episode, setup_long_task
from rlpilot.rl.long_reward import long_reward
from rlpilot.rl.long_task import LongTaskConfig
from rlpilot.rl.vec_env import BatchedVecEnv
from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.disturbance import NoiseConfig, sensor_noise
from rlpilot.sim.longitudinal import LongPlant


class LongVecEnv(BatchedVecEnv):
    """N longitudinal environments with batched physics."""

    def __init__(self, n_envs: int, task: LongTaskConfig | str | None = None,
                 aircraft: AircraftConfig | None = None, seed: int = 0, **task_overrides: Any):
        if n_envs < 1:
            raise ValueError(f"expected n_envs >= 1, got {n_envs}")
        setup_long_task(self, task, aircraft, task_overrides)
        self.render_mode = None
        super().__init__(n_envs, self.observation_space, self.action_space)
        n = n_envs
        self._seed = seed
        self.rngs = [np.random.default_rng(seed + i) for i in range(n)]
        self.noise_rng = np.random.default_rng(seed + 1_000_003)
        self.plant = LongPlant(self.aircraft, n=n, rng=self.noise_rng)
        self.observer = LongObserver(self.task.observation, self.trim, self.dt, n=n)
        self.noise_theta_deg, self.noise_q_deg_s = np.zeros(n), np.zeros(n)
        self.noise = NoiseConfig(self.noise_theta_deg, self.noise_q_deg_s)
        z = np.zeros(n)
        self.goal, self.v_goal, self.goal2, self.v_goal2 = z.copy(), z.copy(), z.copy(), z.copy()
        self.cmd, self.thr_cmd = z.copy(), z.copy()
        self.action_prev = (z.copy(), z.copy())
        self.change_step = np.full(n, -1)
        self.steps = np.zeros(n, dtype=np.int64)
        self._actions = np.zeros((n, 2))

    def _reset_envs(self, idx: np.ndarray) -> None:
        eps = [sample_long_episode(self.task, self.v_range, self.rngs[i]) for i in idx]
        for i, ep in zip(idx, eps):
            self.noise_theta_deg[i], self.noise_q_deg_s[i] = ep.noise.theta_deg, ep.noise.q_deg_s
            self.goal[i], self.v_goal[i], self.goal2[i], self.v_goal2[i] = ep.goal, ep.v_goal, ep.goal2, ep.v_goal2
            self.change_step[i] = ep.change_step
        pl = self.plant
        var = dict(aero_scale=[ep.aero_scale for ep in eps], mass_scale=[ep.mass_scale for ep in eps],
                   thrust_scale=[ep.thrust_scale for ep in eps], lag_s=[ep.lag_s for ep in eps],
                   gust_sigma_m_s=[ep.gust_sigma_m_s for ep in eps])
        pl.reset_some(idx, 50.0, 0.0, **var)  # the variations first: the start must suit them
        v, g = np.full(self.num_envs, 50.0), np.zeros(self.num_envs)
        v[idx], g[idx] = [ep.v0 for ep in eps], [ep.gamma0 for ep in eps]
        v, g = holdable_start(pl, v, g)
        pl.reset_some(idx, v[idx], g[idx], **var)
        de, thr, _ = self.trim.at(pl.airspeed_m_s, pl.theta)
        self.cmd[idx], self.thr_cmd[idx] = de[idx], thr[idx]
        self.action_prev[0][idx] = 0.0
        self.action_prev[1][idx] = 0.0
        self.steps[idx] = 0
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[idx] = True
        self.observer.reset(mask)

    def _observe(self) -> np.ndarray:
        pl = self.plant
        nt, nq = sensor_noise(self.noise, self.noise_rng, self.num_envs)
        return self.observer.observe(pl.theta + nt, pl.q + nq, pl.airspeed_m_s, self.goal, self.v_goal,
                                     self.cmd, self.thr_cmd, pl.alpha_rad)

    def reset(self) -> np.ndarray:
        self._reset_envs(np.arange(self.num_envs))
        return self._observe()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)

    def step_wait(self):
        a = np.clip(np.nan_to_num(self._actions, nan=0.0), -1.0, 1.0)
        ae, at = a[:, 0].copy(), a[:, 1].copy()
        pl = self.plant
        thr_prev = self.thr_cmd
        v_err_prev = self.v_goal - pl.airspeed_m_s
        self.cmd = cmd = self.action_spec.to_command(ae, self.cmd, self.limits)
        self.thr_cmd = thr = self.action_spec.to_throttle(at, thr_prev, self.throttle_limits)
        pl.step(cmd, thr)
        self.steps += 1
        err = self.goal - pl.theta
        r = long_reward(self.reward_spec, err, self.v_goal - pl.airspeed_m_s, pl.q, (ae, at),
                        self.action_prev, thr, thr_prev, v_err_prev, self.dt)
        r = np.broadcast_to(np.asarray(r, dtype=np.float64), (self.num_envs,)).copy()
        self.action_prev = (ae, at)
        terminated = (np.abs(pl.theta) > self.env_limit) | (np.abs(pl.alpha_rad + pl.alpha_gust) > self.alpha_limit)
        r[terminated] -= self.task.terminal_penalty
        truncated = (self.steps >= self.task.episode_steps) & ~terminated
        change = self.change_step == self.steps
        if change.any():
            self.goal = np.where(change, self.goal2, self.goal)
            self.v_goal = np.where(change, self.v_goal2, self.v_goal)
        obs, dones, infos = self.finish_step(terminated, truncated)
        return obs, r.astype(np.float32), dones, infos
