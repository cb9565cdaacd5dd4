"""rl/fused_update.py: the fused TD3/DDPG update is SB3's ``TD3.train`` (with CAPS through
its optimiser hook), to rounding, from the same random state; and it is what training runs.

This file is what verifies a (torch, stable-baselines3) pair for the fused update: its
models force ``fused_update = True`` whatever the installed versions, so that it tests the
fused update on any pair; where it passes, the pair may join ``fused_update.VERIFIED``
(tests/test_fused_versions.py: what happens on the other pairs)."""

from __future__ import annotations

import copy
from functools import partial

import numpy as np
import pytest
import torch as th

from rlpilot.rl.caps import CapsDDPG, CapsTD3
from rlpilot.models.pitch.learning import Task as TaskConfig
from rlpilot.rl.vec_env import AircraftVecEnv

PitchVecEnv = partial(AircraftVecEnv, "pitch")


def _model(cls, caps, batch=64, **kw):
    env = PitchVecEnv(4, TaskConfig(), seed=3)
    m = cls("MlpPolicy", env, learning_starts=0, batch_size=batch, buffer_size=4000, seed=1,
            device="cpu", policy_kwargs=dict(net_arch=dict(pi=[16, 16], qf=[32, 32])), **kw)
    m.configure_caps(*caps)
    m.fused_update = True  # forced: on an unverified pair too (see the docstring)
    # a buffer of real transitions (random actions), some of them terminal
    obs = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(150):
        act = rng.uniform(-1, 1, size=(4, 1)).astype(np.float32)
        nxt, rew, done, infos = env.step(act)
        m.replay_buffer.add(obs, nxt, act, rew, done, infos)
        obs = nxt
    from stable_baselines3.common.logger import Logger
    m.set_logger(Logger(None, []))
    return m


def _params(m):
    return {k: v.detach().clone() for k, v in m.policy.state_dict().items()}


@pytest.mark.parametrize("cls,caps,kw", [
    (CapsDDPG, (0.5, 0.3, 0.05), {}),
    (CapsDDPG, (0.0, 0.4, 0.05), {}),          # one CAPS term only
    (CapsDDPG, (0.0, 0.0, 0.05), {}),          # no CAPS
    (CapsTD3, (0.2, 0.3, 0.05), {"policy_delay": 2}),
    # a buffer the fused gather does not read (memory-optimised): ReplayBuffer.sample per minibatch
    (CapsDDPG, (0.5, 0.3, 0.05), {"optimize_memory_usage": True,
                                  "replay_buffer_kwargs": dict(handle_timeout_termination=False)}),
])
def test_fused_update_is_sb3s_update(cls, caps, kw):
    ref = _model(cls, caps, **kw)
    fused = copy.deepcopy(ref)
    ref.fused_update = False
    assert fused.fused_update
    for m in (ref, fused):  # the same random state for both: numpy (the buffer draws) and torch
        np.random.seed(7)
        th.manual_seed(7)
        m.train(gradient_steps=5, batch_size=64)
        m.train(gradient_steps=3, batch_size=64)
    a, b = _params(ref), _params(fused)
    before = _params(_model(cls, caps, **kw))
    moved = 0
    for k in a:
        assert th.allclose(a[k], b[k], rtol=1e-4, atol=1e-6), k
        moved += not th.equal(a[k], before[k])
    assert moved == len(a)  # every tensor (actor, critic, both targets) was updated
    assert ref._n_updates == fused._n_updates == 8
    for name in ("actor", "critic"):  # Adam's step counts advanced once per update on both paths
        steps_a = [st["step"] for st in getattr(ref, name).optimizer.state.values()]
        steps_b = [st["step"] for st in getattr(fused, name).optimizer.state.values()]
        assert [float(x) for x in steps_a] == [float(x) for x in steps_b] and steps_b
    # the optimisers' state too (Adam's moments), so the next update is the same again
    for name in ("actor", "critic"):
        sa = getattr(ref, name).optimizer.state_dict()["state"]
        sb = getattr(fused, name).optimizer.state_dict()["state"]
        for i in sa:
            assert th.allclose(sa[i]["exp_avg"], sb[i]["exp_avg"], rtol=1e-4, atol=1e-7)


def test_a_different_random_state_gives_a_different_update():
    """The comparison above can tell updates apart: other minibatches, other weights."""
    ref = _model(CapsDDPG, (0.5, 0.3, 0.05))
    other = copy.deepcopy(ref)
    np.random.seed(7), th.manual_seed(7)
    ref.train(gradient_steps=5, batch_size=64)
    np.random.seed(8), th.manual_seed(8)
    other.train(gradient_steps=5, batch_size=64)
    a, b = _params(ref), _params(other)
    assert not all(th.allclose(a[k], b[k], rtol=1e-4, atol=1e-6) for k in a)


def test_caps_pulls_the_actor_towards_smoothness():
    """With only CAPS' spatial term large, the fused update makes nearby states' actions
    closer (the term's gradient reaches the actor)."""
    m = _model(CapsDDPG, (0.0, 50.0, 0.2))
    obs = th.as_tensor(m.replay_buffer.observations[:100, 0, :])
    noise = 0.2 * th.randn(obs.shape, generator=th.Generator().manual_seed(0))

    def spread():
        with th.no_grad():
            return float((m.actor(obs) - m.actor(obs + noise)).norm(dim=1).mean())

    s0 = spread()
    for _ in range(20):
        m.train(gradient_steps=5, batch_size=64)
    assert spread() < 0.7 * s0


def test_the_fused_update_keeps_adams_fused_kernel_after_a_checkpoint_load(tmp_path):
    m = _model(CapsDDPG, (0.5, 0.3, 0.05))
    m.train(gradient_steps=2, batch_size=64)
    m.save(tmp_path / "c.zip")
    back = CapsDDPG.load(tmp_path / "c.zip", env=m.get_env(), device="cpu")
    back.replay_buffer = m.replay_buffer
    back.fused_update = True  # forced, as in _model
    from stable_baselines3.common.logger import Logger
    back.set_logger(Logger(None, []))
    back.train(gradient_steps=2, batch_size=64)
    assert all(g["fused"] for g in back.actor.optimizer.param_groups + back.critic.optimizer.param_groups)


def test_the_fused_update_steps_adam_through_its_kernel_after_the_first_update(monkeypatch):
    """After the first update made Adam's state, each update calls the fused kernel itself
    (rl/fused_update.py ``_adam_step``), not ``Optimizer.step``; with an optimiser hook it
    falls back to ``Optimizer.step``, and both give SB3's update (above)."""
    m = _model(CapsDDPG, (0.5, 0.3, 0.05))
    calls = {"step": 0, "kernel": 0}
    for opt in (m.actor.optimizer, m.critic.optimizer):
        inner = opt._unwrapped_step if hasattr(opt, "_unwrapped_step") else opt.step

        def counted(*a, inner=inner, **k):
            calls["step"] += 1
            return inner(*a, **k)
        if hasattr(opt, "_unwrapped_step"):
            opt._unwrapped_step = counted
        else:
            opt.step = counted
    kernel = th._fused_adam_
    monkeypatch.setattr(th, "_fused_adam_", lambda *a, **k: calls.__setitem__("kernel", calls["kernel"] + 1) or kernel(*a, **k))
    m.train(gradient_steps=1, batch_size=64)
    assert calls == {"step": 2, "kernel": 2}  # the first update: through Optimizer.step (it makes the state)
    m.train(gradient_steps=4, batch_size=64)
    assert calls == {"step": 2, "kernel": 10}  # then the kernel alone, for actor and critic
    m.critic.optimizer.register_step_post_hook(lambda *a: None)
    m.train(gradient_steps=2, batch_size=64)
    assert calls == {"step": 4, "kernel": 14}  # a hook: Optimizer.step for the critic again
