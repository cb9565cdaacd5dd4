"""tools/relabel_buffer.py: the precision bonuses it adds to a longitudinal run's replay
buffer are the env's own reward blocks on the stored next observations."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from functools import partial
from pathlib import Path

import numpy as np

from rlpilot.models.longitudinal.rewards import REWARDS as LongRewardSpec
from rlpilot.models.longitudinal.rewards import reward as long_reward
from rlpilot.rl.env import AircraftEnv

LongitudinalEnv = partial(AircraftEnv, "longitudinal")

ROOT = Path(__file__).resolve().parent.parent


def test_relabelled_rewards_gain_exactly_the_bonus_the_env_would_pay(tmp_path):
    from stable_baselines3.common.buffers import ReplayBuffer

    env = LongitudinalEnv(task="default_nominal")
    buf = ReplayBuffer(64, env.observation_space, env.action_space, device="cpu", n_envs=1)
    _, info = env.reset(seed=3, options={"theta_goal_deg": 0.0, "v_goal_m_s": 50.0})
    # goals just off the start, so that the flight goes in and out of both bands
    obs, _ = env.reset(seed=3, options={"theta_goal_deg": float(np.degrees(info["theta_rad"])) + 0.05,
                                        "v_goal_m_s": info["airspeed_m_s"] + 0.1})
    errs = []
    for k in range(40):
        a = np.array([0.3 * np.sin(k / 4), 0.0], dtype=np.float32)
        nxt, r, term, trunc, info = env.step(a)
        buf.add(obs[None], nxt[None], a[None], np.array([r]), np.array([term]), [info])
        errs.append((info["theta_goal_rad"] - info["theta_rad"], info["v_goal_m_s"] - info["airspeed_m_s"]))
        obs = nxt
    before = buf.rewards[:40, 0].copy()
    (tmp_path / "config.json").write_text(json.dumps({"model": "longitudinal", "train": {"env_kwargs": {}}}))
    with (tmp_path / "replay_buffer.pkl").open("wb") as f:
        pickle.dump(buf, f)
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "relabel_buffer.py"), str(tmp_path),
                          "--add", "inside@0.1:0.3", "--add", "v_inside@0.2:0.5"],
                         capture_output=True, text=True, check=True).stdout
    assert "inside@0.1:0.3: paid on" in out and "v_inside@0.2:0.5: paid on" in out
    with (tmp_path / "replay_buffer.pkl").open("rb") as f:
        after = pickle.load(f).rewards[:40, 0]
    spec = LongRewardSpec.parse("inside@0.1:0.3,v_inside@0.2:0.5")
    want = np.array([long_reward(spec, e, ev, 0.0, (0.0, 0.0), (0.0, 0.0), 0.5, 0.5) for e, ev in errs])
    assert len(set(want.tolist())) > 1  # the flight crosses a band
    np.testing.assert_allclose(after - before, want, atol=1e-6)


def test_relabel_refuses_what_it_cannot_compute(tmp_path):
    (tmp_path / "config.json").write_text(json.dumps({"model": "longitudinal", "train": {"env_kwargs": {}}}))
    (tmp_path / "replay_buffer.pkl").write_bytes(b"")
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "relabel_buffer.py"), str(tmp_path),
                          "--add", "abs_err:1"], capture_output=True, text=True)
    assert out.returncode != 0 and "expected inside@T:W or v_inside@T:W, got 'abs_err:1'" in out.stderr
