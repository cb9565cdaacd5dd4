"""The one env and the one batched env fly as the two per-model envs they replaced: the
figures of a recorded rollout (200 random-action steps of the Gymnasium env and of a 3-env
VecEnv, noise, gusts and randomisation on, seeds fixed), recorded from the tree before
issue 26 (rlpilot/Pitch-v0's PitchEnv/PitchVecEnv, rlpilot/Longitudinal-v0's
LongitudinalEnv/LongVecEnv). Equal to the last digits on the machine that recorded them (the
comparison is to 1e-9, so that another CPU's numpy rounding does not fail it)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rlpilot.rl  # noqa: F401  (registers the envs)
from rlpilot import models
from rlpilot.rl.vec_env import AircraftVecEnv

RECORDED = {
    ('pitch', 'default'): [-566.7584986643124, 828.0379423425111, -596.2938460760264, 3, -171.00631302437978, 2273.1015931172296, -1221.6848931536078, 4],
    ('pitch', 'seed'): [1111.871083965525, 4572.141428625211, -77177.42997113337, 3, 5301.215012464047, 12909.512951164463, -201874.95398689806, 9],
    ('longitudinal', 'default'): [119.88155796189676, 1428.7121231889178, -577.4271333592303, 3, 426.396653218937, 3847.04721527746, -1623.5913861989975, 9],
    ('longitudinal', 'train'): [229.4778742075723, 1048.055377542245, -400.04325336009515, 3, 115.44701058758801, 3756.6033857061047, -1523.032231605379, 12],
}


def figures(model: str, task: str, steps: int = 200) -> list:
    k = models.get(model).n_commands
    rng = np.random.default_rng(11)
    env = gym.make(models.get(model).env_id, task=task)
    o, _ = env.reset(seed=5)
    obs, rew, ends = [o], [], 0
    for _ in range(steps):
        o, r, te, tr, _ = env.step(rng.uniform(-1, 1, k).astype(np.float32))
        obs.append(o)
        rew.append(r)
        if te or tr:
            ends += 1
            o, _ = env.reset()
            obs.append(o)
    v = AircraftVecEnv(model, 3, task, seed=5)
    vo, vr, vd = [v.reset()], [], 0
    for _ in range(steps):
        o, r, d, _ = v.step(rng.uniform(-1, 1, (3, k)).astype(np.float32))
        vo.append(o)
        vr.append(r)
        vd += int(d.sum())
    o = np.concatenate([np.ravel(x) for x in obs]).astype(np.float64)
    vo = np.concatenate([np.ravel(x) for x in vo]).astype(np.float64)
    return [float(o.sum()), float(np.abs(o).sum()), float(np.sum(rew)), ends,
            float(vo.sum()), float(np.abs(vo).sum()), float(np.sum(vr, dtype=np.float64)), vd]


@pytest.mark.parametrize("model,task", sorted(RECORDED))
def test_a_rollout_gives_the_figures_recorded_before_the_envs_were_one(model, task):
    got, want = figures(model, task), RECORDED[(model, task)]
    assert [got[3], got[7]] == [want[3], want[7]]  # the same episode ends
    assert got == pytest.approx(want, rel=1e-9, abs=1e-9)
