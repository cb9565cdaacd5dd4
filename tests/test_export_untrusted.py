"""``rlpilot export`` never deserialises an SB3 checkpoint's cloudpickled fields (issue 25,
finding 2): a crafted zip whose ``data`` carries ``:serialized:`` payloads that would
create a marker file exports from the plain fields and the weights alone, the marker
never appears; a ``policy.pth`` with code in it is refused by ``torch.load(weights_only=True)``."""

import base64
import json
import logging
import pickle
import zipfile
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest
import torch


class Touch:
    """Unpickling this creates ``path`` (what cloudpickle.loads of a crafted field would run)."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (Path.touch, (self.path,))


def evil_field(marker, **plain):
    """An SB3 ``data`` entry as SB3 writes one it cannot store as JSON: the pickle, and its
    printed attributes beside it."""
    return {":type:": "<class 'abc.ABCMeta'>", ":serialized:": base64.b64encode(pickle.dumps(Touch(marker))).decode(),
            **plain}


def ddpg_state(dims, seed=0):
    rng = np.random.default_rng(seed)
    sd = {}
    for prefix in ("actor.mu.", "actor_target.mu."):
        for i, (a, b) in enumerate(zip(dims, dims[1:])):
            sd[f"{prefix}{2 * i}.weight"] = torch.from_numpy(rng.normal(0, 0.5, (b, a)).astype(np.float32))
            sd[f"{prefix}{2 * i}.bias"] = torch.from_numpy(rng.normal(0, 0.1, b).astype(np.float32))
    sd["critic.qf0.0.weight"] = torch.zeros(4, dims[0] + 1)
    return sd


def crafted_zip(path, marker, state, policy_kwargs=None, policy_pth=None):
    data = {"policy_class": evil_field(marker, __module__="stable_baselines3.td3.policies"),
            "target_noise_clip": 0.0, "num_timesteps": 1234,
            "observation_space": evil_field(marker, _shape=[5], dtype="float32"),
            "action_space": evil_field(marker, _shape=[1], dtype="float32"),
            "policy_kwargs": policy_kwargs if policy_kwargs is not None else evil_field(marker, net_arch=[16, 8]),
            "lr_schedule": evil_field(marker), "replay_buffer_class": evil_field(marker)}
    buf = BytesIO()
    torch.save(state, buf)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps(data))
        z.writestr("policy.pth", policy_pth if policy_pth is not None else buf.getvalue())
        z.writestr("pytorch_variables.pth", pickle.dumps(Touch(marker)))
    return path


def export(capsys, *argv):
    from rlpilot.cli import main

    rc = main(["export", *map(str, argv)])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def forward(weights, acts, x):
    for (w, b), a in zip(weights, acts):
        x = x @ w.T + b
        x = np.maximum(x, 0) if a == "relu" else np.tanh(x) if a == "tanh" else x
    return np.tanh(x)


def test_a_crafted_checkpoint_exports_without_running_its_payloads(tmp_path, capsys, caplog):
    from rlpilot.autopilot.policy_file import load_policy

    marker = tmp_path / "pwned"
    state = ddpg_state([5, 16, 8, 1])
    ckpt = crafted_zip(tmp_path / "evil.zip", marker, state)
    with caplog.at_level(logging.INFO, logger="rlpilot.rl.export_cli"):
        rc, out, err = export(capsys, ckpt, "--out", tmp_path / "p.safetensors")
    assert not marker.exists()
    assert rc == 0, err
    assert "pitch ddpg actor" in out and "(1234 steps)" in out
    assert "actor activation relu: from stable-baselines3's default for ddpg" in caplog.text
    pol = load_policy(tmp_path / "p.safetensors", expect_model="pitch")
    assert pol.activations == ["relu", "relu", "none"] and pol.output == "tanh" and pol.meta["timesteps"] == 1234
    obs = np.random.default_rng(1).uniform(-2, 2, (64, 5)).astype(np.float32)
    ref = forward([(state[f"actor.mu.{i}.weight"].numpy(), state[f"actor.mu.{i}.bias"].numpy()) for i in (0, 2, 4)],
                  pol.activations, obs)
    np.testing.assert_array_equal(pol.act(obs), ref)
    # the target actor, and the printed activation_fn beside a serialised policy_kwargs
    kw = evil_field(marker, net_arch=[16, 8], activation_fn="<class 'torch.nn.modules.activation.Tanh'>")
    crafted_zip(tmp_path / "tanh.zip", marker, state, policy_kwargs=kw)
    with caplog.at_level(logging.INFO, logger="rlpilot.rl.export_cli"):
        rc, _, err = export(capsys, tmp_path / "tanh.zip", "--out", tmp_path / "t.safetensors", "--weights",
                            "actor_target")
    assert rc == 0, err
    assert "actor activation tanh: from the checkpoint's policy_kwargs" in caplog.text
    t = load_policy(tmp_path / "t.safetensors")
    assert t.activations == ["tanh", "tanh", "none"] and t.meta["weights"] == "actor_target"
    assert np.array_equal(t.weights[0][0], state["actor_target.mu.0.weight"].numpy())
    assert not marker.exists()


def test_the_activation_of_a_run_comes_from_its_config_json(tmp_path, capsys, caplog):
    from rlpilot.autopilot.policy_file import load_policy
    from rlpilot.rl.train_config import TrainConfig

    marker = tmp_path / "pwned"
    run = tmp_path / "run"
    run.mkdir()
    crafted_zip(run / "checkpoint.zip", marker, ddpg_state([5, 16, 1]), policy_kwargs={"net_arch": [16]})
    cfg = TrainConfig(algo="ddpg", task="default", actor_net=(16,))
    (run / "config.json").write_text(json.dumps({"model": "pitch", "train": cfg.to_dict(), "activation": "tanh"}))
    with caplog.at_level(logging.INFO, logger="rlpilot.rl.export_cli"):
        rc, _, err = export(capsys, run / "checkpoint.zip", "--out", tmp_path / "p.safetensors")
    assert rc == 0, err
    assert "actor activation tanh: from the run's config.json" in caplog.text
    assert load_policy(tmp_path / "p.safetensors").activations == ["tanh", "none"]
    assert not marker.exists()


def test_code_in_policy_pth_is_refused_in_one_line(tmp_path, capsys):
    marker = tmp_path / "pwned"
    ckpt = crafted_zip(tmp_path / "evil.zip", marker, {}, policy_pth=pickle.dumps(Touch(marker)))
    rc, _, err = export(capsys, ckpt, "--out", tmp_path / "p.safetensors")
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "expected policy.pth that torch.load(weights_only=True) reads" in err
    assert not marker.exists() and not (tmp_path / "p.safetensors").exists()


@pytest.mark.parametrize("state, kw, expected", [
    ({"actor.mu.0.weight": torch.zeros(1, 5)}, None, "expected a linear layer actor.mu.0.weight/bias"),
    ({**ddpg_state([5, 16, 1]), "actor.mu.1.weight": torch.zeros(3)}, None, "linear layers 0, 2, 4, ...), got [0, 1, 2]"),
    ({**ddpg_state([5, 16, 1]), "actor.mu.0.running_mean": torch.zeros(3)}, None, "expected only linear layers"),
    (ddpg_state([5, 16, 1]), {"activation_fn": "<class 'torch.nn.modules.activation.GELU'>"},
     "expected the checkpoint's activation_fn ReLU or Tanh, got"),
])
def test_checkpoints_export_cannot_read_are_refused_in_one_line(tmp_path, capsys, state, kw, expected):
    marker = tmp_path / "pwned"
    ckpt = crafted_zip(tmp_path / "x.zip", marker, state, policy_kwargs=None if kw is None else evil_field(marker, **kw))
    rc, _, err = export(capsys, ckpt, "--out", tmp_path / "p.safetensors")
    assert rc == 2 and expected in err and len(err.strip().splitlines()) == 1, err
    assert not marker.exists()
