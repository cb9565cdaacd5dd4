"""rl/fused_update.py runs only on the (torch, stable-baselines3) pairs its equivalence test
(tests/test_fused_update.py) passed on: on any other pair a model built by the project's
factory trains with SB3's own ``train()``, and one log line says why."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import logging
import re
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import TD3
from stable_baselines3.common.logger import Logger

from rlpilot.rl import fused_update as fu
from rlpilot.rl.sb3_models import load_model, make_model
from rlpilot.models.pitch.learning import TRAIN_PRESETS
from rlpilot.models.pitch.learning import Task as TaskConfig
from rlpilot.rl.vec_env import AircraftVecEnv

PitchVecEnv = partial(AircraftVecEnv, "pitch")

ROOT = Path(__file__).resolve().parent.parent
UNVERIFIED = {"torch": "2.14.1+cpu", "stable-baselines3": "2.9.2"}
LINE = ("fused update off: verified on torch 2.13.0 / stable-baselines3 2.9.2, "
        "found torch 2.14.1+cpu / SB3 2.9.2: SB3's own update")


def pins() -> dict[str, str]:
    text = (ROOT / "requirements.txt").read_text()
    return {name: re.search(rf"^{re.escape(name)}==(\S+)", text, re.M)[1] for name in ("torch", "stable-baselines3")}


def tiny_model(algo: str):
    cfg = dataclasses.replace(TRAIN_PRESETS[("default", algo)], buffer_size=2000, learning_starts=0, batch_size=32,
                              actor_net=(8, 8), critic_net=(16, 16), caps_lambda_t=0.5, caps_lambda_s=0.3)
    env = PitchVecEnv(2, TaskConfig(), seed=3)
    m = make_model(cfg, env)
    obs = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(40):
        act = rng.uniform(-1, 1, size=(2, 1)).astype(np.float32)
        nxt, rew, done, infos = env.step(act)
        m.replay_buffer.add(obs, nxt, act, rew, done, infos)
        obs = nxt
    m.set_logger(Logger(None, []))
    return cfg, m


@pytest.fixture
def sb3_trains(monkeypatch):
    """Counts the calls of SB3's own ``TD3.train`` (DDPG's too) and of the fused path."""
    calls = {"sb3": 0, "fused": 0}
    sb3, fused = TD3.train, fu.FusedTD3Mixin._minibatches

    def counted_sb3(self, *a, **k):
        calls["sb3"] += 1
        return sb3(self, *a, **k)

    def counted_fused(self, *a, **k):
        calls["fused"] += 1
        return fused(self, *a, **k)
    monkeypatch.setattr(TD3, "train", counted_sb3)
    monkeypatch.setattr(fu.FusedTD3Mixin, "_minibatches", counted_fused)
    return calls


@pytest.fixture
def unverified(monkeypatch):
    """The installed versions read as an unverified pair, checked as at import."""
    real = importlib.metadata.version
    monkeypatch.setattr(importlib.metadata, "version", lambda d: UNVERIFIED.get(d) or real(d))
    monkeypatch.setattr(fu, "GATE", fu.VersionGate(fu.installed_versions()))


@pytest.mark.parametrize("algo", ["ddpg", "td3"])
def test_on_an_unverified_pair_the_factorys_model_uses_sb3s_update_and_says_so_once(algo, unverified, sb3_trains,
                                                                                   caplog, tmp_path):
    caplog.set_level(logging.INFO, logger=fu.__name__)
    cfg, m = tiny_model(algo)
    _, again = tiny_model(algo)
    assert m.fused_update is False and again.fused_update is False
    m.train(gradient_steps=2, batch_size=32)
    assert sb3_trains == {"sb3": 1, "fused": 0}
    m.save(tmp_path / "c.zip")  # a checkpoint: the loading versions decide
    assert load_model(cfg, tmp_path / "c.zip", m.get_env()).fused_update is False
    lines = [r.getMessage() for r in caplog.records if "fused update" in r.getMessage()]
    assert lines == [LINE]


@pytest.mark.parametrize("algo", ["ddpg", "td3"])
def test_on_the_installed_pinned_versions_the_factorys_model_is_fused(algo, sb3_trains, caplog):
    found = fu.installed_versions()
    assert fu.GATE.found == found  # read from the installed metadata at import
    if tuple(fu.release(v) for v in found) == tuple(fu.release(v) for v in pins().values()):
        assert fu.GATE.why_off is None, "requirements.txt's pins are not in fused_update.VERIFIED"
    caplog.set_level(logging.INFO, logger=fu.__name__)
    _, m = tiny_model(algo)
    m.train(gradient_steps=2, batch_size=32)
    if fu.GATE.why_off is None:
        assert m.fused_update is True
        assert sb3_trains == {"sb3": 0, "fused": 1}
        assert not [r for r in caplog.records if "fused update" in r.getMessage()]
    else:  # an environment with other versions than the pins: SB3's update, told why
        assert m.fused_update is False and sb3_trains == {"sb3": 1, "fused": 0}


def test_a_checkpoint_does_not_carry_the_switch(tmp_path):
    """The versions that load a checkpoint decide, not those that saved it."""
    cfg, m = tiny_model("ddpg")
    m.fused_update = not m.fused_update
    m.save(tmp_path / "c.zip")
    assert load_model(cfg, tmp_path / "c.zip", m.get_env()).fused_update is (fu.GATE.why_off is None)


def test_the_pinned_pair_is_a_verified_pair():
    p = pins()
    assert fu.off_reason((p["torch"], p["stable-baselines3"])) is None
    assert fu.off_reason(("2.13.0+cpu", "2.9.2")) is None  # the CPU build's local label does not count


@pytest.mark.parametrize("found, why", [
    (("2.13.1", "2.9.2"), "found torch 2.13.1 / SB3 2.9.2"),  # a patch release is another release
    (("2.13.0", "2.10.0"), "found torch 2.13.0 / SB3 2.10.0"),
    (("2.12.0", "2.9.2"), "found torch 2.12.0 / SB3 2.9.2"),
    (("unknown", "2.9.2"), "found torch unknown / SB3 2.9.2"),
    (("nightly", "2.9.2"), "found torch nightly / SB3 2.9.2"),
])
def test_any_other_pair_is_off_with_one_line_naming_both(found, why):
    line = fu.off_reason(found)
    assert line == f"fused update off: verified on torch 2.13.0 / stable-baselines3 2.9.2, {why}: SB3's own update"


def test_the_gate_tells_once():
    gate = fu.VersionGate(("2.0.0", "2.0.0"))
    assert fu.release("2.13") == (2, 13, 0) and fu.release("x") is None
    records = []
    handler = logging.Handler()
    handler.emit = records.append
    fu.log.addHandler(handler)
    try:
        assert [gate.allows() for _ in range(3)] == [False, False, False]
    finally:
        fu.log.removeHandler(handler)
    assert len(records) == 1
