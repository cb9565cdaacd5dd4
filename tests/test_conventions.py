"""The conventions of the field (rl-zoo3): hyper-parameter files, env_kwargs, TensorBoard
logs, the tuner's evaluation hook, ``rlpilot export`` of SB3 checkpoints, and the loaders'
message for a checkpoint handed over as a policy file. Tiny budgets, real files."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from rlpilot.rl.hyperparams import (ENV_IDS, dump_hyperparams, literal, load_hyperparams, relevant_fields,
                                    resolve_train_config, write_example_files)
from rlpilot.rl.task_options import parse_env_kwargs, task_of
from rlpilot.models.longitudinal.learning import TRAIN_PRESETS as LONG_TRAIN_PRESETS
from rlpilot.models.pitch.learning import TRAIN_PRESETS
from rlpilot.rl.train_config import ALGOS, TrainConfig

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / "rlpilot" / "data" / "hyperparams"
PRESETS = {"pitch": TRAIN_PRESETS, "longitudinal": LONG_TRAIN_PRESETS}
TINY = dict(timesteps=320, eval_every=160, n_envs=2, learning_starts=64, batch_size=32, buffer_size=2000,
            gradient_steps=1, n_steps=16)


def tiny(algo: str = "td3", **kw) -> TrainConfig:
    return dataclasses.replace(TRAIN_PRESETS[("default", algo)], **{**TINY, **kw})


def rlpilot(*argv: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rlpilot", *argv], capture_output=True, text=True, cwd=cwd,
                          timeout=240)


def one_line_error(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    return lines[0]


# -- 1. hyper-parameter files -----------------------------------------------------------------

@pytest.mark.parametrize("model", ["pitch", "longitudinal"])
@pytest.mark.parametrize("algo", ALGOS)
def test_shipped_files_reproduce_the_default_presets(algo, model):
    over = load_hyperparams(SHIPPED / f"{algo}.yml", ENV_IDS[model], algo)
    assert set(over) == set(relevant_fields(algo))  # every value the algorithm uses is in the file
    from_file = dataclasses.replace(TrainConfig(algo=algo), **over)  # not the preset underneath
    preset = PRESETS[model][("default", algo)]
    assert {f: getattr(from_file, f) for f in over} == {f: getattr(preset, f) for f in over}, \
        "a default preset changed: rewrite the examples with hyperparams.write_example_files()"


def test_the_examples_are_what_write_example_files_writes(tmp_path):
    write_example_files(tmp_path)
    for algo in ALGOS:
        assert (tmp_path / f"{algo}.yml").read_text() == (SHIPPED / f"{algo}.yml").read_text()


def test_the_examples_are_package_data():
    import tomllib

    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["rlpilot"]
    assert "data/hyperparams/*.yml" in data


@pytest.mark.parametrize("model", ["pitch", "longitudinal"])
@pytest.mark.parametrize("algo", ALGOS)
def test_dump_then_load_gives_the_config_back(algo, model, tmp_path):
    base = PRESETS[model][("default", algo)]
    changed = dict(timesteps=12_345, seed=7, gamma=0.95, learning_rate=2.5e-5, actor_net=(32, 16),
                   critic_net=(128,), env_kwargs={"goal_range_deg": (-6.0, 6.5), "reward": "train"
                                                  if model == "longitudinal" else "abs_err:0.25,quad_q:0.0005"},
                   lr_final_fraction=0.3, eval_every=777)
    changed.update({"ddpg": dict(action_noise=0.11, caps_lambda_s=0.0, tau=0.01, action_noise_final=0.05),
                    "td3": dict(action_noise=0.3, ema_steps=0, buffer_size=5000, train_freq=2),
                    "sac": dict(gradient_steps=-1, learning_starts=0, caps_sigma_s=0.1),
                    "ppo": dict(n_steps=64, ent_coef=0.01, batch_size=128),
                    "a2c": dict(n_steps=5, ent_coef=0.001)}[algo])
    cfg = dataclasses.replace(base, **changed)
    path = tmp_path / "best.yml"
    dump_hyperparams(cfg, ENV_IDS[model], path, comment="trial 3 of study x\nscore 0.12")
    text = path.read_text()
    assert text.startswith("# trial 3 of study x\n# score 0.12\n")
    back = dataclasses.replace(base, **load_hyperparams(path, ENV_IDS[model], algo))
    assert back == cfg
    # a second env id joins the file; the first entry is kept as it was
    other = "pitch" if model == "longitudinal" else "longitudinal"
    dump_hyperparams(PRESETS[other][("default", algo)], ENV_IDS[other], path)
    assert path.read_text().startswith(text.rstrip("\n"))
    assert dataclasses.replace(base, **load_hyperparams(path, ENV_IDS[model], algo)) == cfg
    # rewriting an entry replaces it in place
    dump_hyperparams(dataclasses.replace(cfg, seed=8), ENV_IDS[model], path, comment="again")
    assert load_hyperparams(path, ENV_IDS[model], algo)["seed"] == 8
    assert path.read_text().count(ENV_IDS[model] + ":") == 1


def test_rl_zoo_spellings_are_read(tmp_path):
    p = tmp_path / "zoo.yml"
    p.write_text("rlpilot/Pitch-v0:\n  n_timesteps: !!float 2e4\n  policy: 'MlpPolicy'\n"
                 "  learning_rate: lin_7.3e-4\n  noise_type: 'normal'\n  noise_std: 0.1\n"
                 "  batch_size: 64\n  tau: 1e-2\n  policy_kwargs: \"dict(net_arch=[400, 300])\"\n"
                 "  env_kwargs:\n    goal_range_deg: [-10, 10]\n    lag_s_range: [0, 0.02]\n")
    over = load_hyperparams(p, "rlpilot/Pitch-v0", "ddpg")
    assert over == {"timesteps": 20_000, "learning_rate": 7.3e-4, "lr_final_fraction": 0.0, "action_noise": 0.1,
                    "batch_size": 64, "tau": 0.01, "actor_net": (400, 300), "critic_net": (400, 300),
                    "env_kwargs": {"goal_range_deg": (-10.0, 10.0), "lag_s_range": (0.0, 0.02)}}
    task = task_of("pitch", "default", over["env_kwargs"])
    assert task.goal_range_deg == (-10.0, 10.0) and task.lag_s_range == (0.0, 0.02)


def test_policy_kwargs_are_parsed_without_running_anything(tmp_path):
    assert literal("dict(net_arch=dict(pi=[64, 64], vf=[32]))") == {"net_arch": {"pi": [64, 64], "vf": [32]}}
    assert literal("{'a': (1, -2.5), 'b': None}") == {"a": [1, -2.5], "b": None}
    marker = tmp_path / "ran"
    for text in (f"__import__('pathlib').Path({str(marker)!r}).touch()", "dict(net_arch=nn.Tanh)",
                 "dict(activation_fn=open('x'))", "dict(**x)", "[x for x in 'ab']", "lambda: 1"):
        with pytest.raises(ValueError, match="policy_kwargs") as e:
            literal(text)
        assert "\n" not in str(e.value)
    assert not marker.exists()


@pytest.mark.parametrize("body,algo,expected", [
    ("  n_timesteps: 100\n  normalize: true\n", "ddpg", "unknown key 'normalize'"),
    ("  timesteps: 100\n", "ddpg", "rl-zoo3 name: n_timesteps"),
    ("  n_timesteps: ten\n", "ddpg", "n_timesteps: expected an integer >= 1, got str 'ten'"),
    ("  n_envs: 2.5\n", "sac", "n_envs: expected an integer >= 1, got float 2.5"),
    ("  gamma: 1.5\n", "td3", "gamma: expected a number in (0, 1], got 1.5"),
    ("  buffer_size: 1000\n", "ppo", "buffer_size: expected hyper-parameters of ppo, got a ddpg/td3/sac key"),
    ("  n_steps: 8\n", "ddpg", "n_steps: expected hyper-parameters of ddpg, got a ppo/a2c key"),
    ("  noise_std: 0.1\n", "sac", "expected hyper-parameters of sac, got a ddpg/td3 key"),
    ("  algo: td3\n", "ddpg", "expected hyper-parameters for algo ddpg, got algo: str 'td3'"),
    ("  noise_type: ornstein-uhlenbeck\n", "ddpg", "expected normal (Gaussian action noise)"),
    ("  policy: CnnPolicy\n", "ddpg", "expected MlpPolicy, got str 'CnnPolicy'"),
    ("  policy_kwargs: \"dict(net_arch=dict(pi=[64], vf=[64]))\"\n", "td3", "dict(pi=[...], qf=[...]) for td3"),
    ("  policy_kwargs: \"dict(net_arch=[64], activation_fn='tanh')\"\n", "ppo", "net_arch=...) and nothing else"),
    ("  env_kwargs: {goal_rang_deg: [-1, 1]}\n", "ddpg", "unknown pitch task option 'goal_rang_deg'"),
    ("  env_kwargs: {goal_range_deg: 5}\n", "ddpg", "goal_range_deg: expected tuple[float, float], got int 5"),
    ("  task: nope\n", "ddpg", "task: expected a pitch task preset in"),
])
def test_bad_files_are_one_line_errors_saying_what_was_expected(tmp_path, body, algo, expected):
    p = tmp_path / "h.yml"
    p.write_text("rlpilot/Pitch-v0:\n" + body)
    with pytest.raises(ValueError) as e:
        load_hyperparams(p, "rlpilot/Pitch-v0", algo)
    assert expected in str(e.value) and "\n" not in str(e.value)


def test_a_missing_env_id_a_file_named_for_another_algo_and_bad_yaml(tmp_path):
    with pytest.raises(ValueError, match=r"expected an entry 'rlpilot/Longitudinal-v0', got entries \['rlpilot/Pitch-v0'\]"):
        load_hyperparams(_pitch_only(tmp_path), "rlpilot/Longitudinal-v0", "ddpg")
    with pytest.raises(ValueError, match="expected hyper-parameters for algo td3, got a file named for ddpg"):
        load_hyperparams(SHIPPED / "ddpg.yml", "rlpilot/Pitch-v0", "td3")
    with pytest.raises(ValueError, match="expected an env id in"):
        load_hyperparams(SHIPPED / "ddpg.yml", "Pendulum-v1", "ddpg")
    bad = tmp_path / "bad.yml"
    bad.write_text("rlpilot/Pitch-v0:\n  gamma: [1\n")
    with pytest.raises(ValueError, match="expected YAML") as e:
        load_hyperparams(bad, "rlpilot/Pitch-v0", "ddpg")
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="cannot read it"):
        load_hyperparams(tmp_path / "none.yml", "rlpilot/Pitch-v0", "ddpg")


def _pitch_only(tmp_path: Path) -> Path:
    p = tmp_path / "only.yml"
    dump_hyperparams(TRAIN_PRESETS[("default", "ddpg")], "rlpilot/Pitch-v0", p)
    return p


# -- 2. env_kwargs, 3. the CLI's resolution --------------------------------------------------

def test_env_kwargs_replace_the_task_preset_and_travel_in_the_train_config():
    kw = parse_env_kwargs(["goal_range_deg=[-10,10]", "reward=abs_err:0.25,quad_q:0.0005"], "pitch")
    assert kw == {"goal_range_deg": (-10.0, 10.0), "reward": "abs_err:0.25,quad_q:0.0005"}
    t = task_of("pitch", "default", kw)
    assert t.goal_range_deg == (-10.0, 10.0) and t.reward == "abs_err:0.25,quad_q:0.0005"
    assert t.aero_pct == 20.0  # the rest is the preset's
    cfg = TrainConfig(env_kwargs=kw)
    assert cfg.to_dict()["env_kwargs"] == {"goal_range_deg": [-10.0, 10.0], "reward": "abs_err:0.25,quad_q:0.0005"}
    assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))).env_kwargs["goal_range_deg"] == [-10.0, 10.0]
    lt = task_of("longitudinal", "train", {"v_goal_range_m_s": [44, 54], "mass_pct": 5})
    assert lt.v_goal_range_m_s == (44.0, 54.0) and lt.mass_pct == 5.0 and lt.reward == "train"
    with pytest.raises(ValueError, match="expected --env-kwargs KEY=VALUE, got 'goal_range_deg'"):
        parse_env_kwargs(["goal_range_deg"], "pitch")
    with pytest.raises(ValueError, match="unknown longitudinal task option 'pitch_damping'"):
        parse_env_kwargs(["pitch_damping=false"], "longitudinal")


def test_the_file_replaces_the_preset_the_cli_env_kwargs_and_flags_win(tmp_path):
    p = tmp_path / "f.yml"
    p.write_text("rlpilot/Pitch-v0:\n  n_timesteps: 5000\n  gamma: 0.9\n  n_envs: 3\n  preset: seed\n"
                 "  env_kwargs: {goal_range_deg: [-7, 7], episode_steps: 200}\n")
    cfg = resolve_train_config("pitch", None, "ddpg", p, {"episode_steps": 300}, timesteps=None, n_envs=4)
    assert cfg.timesteps == 5000 and cfg.gamma == 0.9 and cfg.n_envs == 4
    assert cfg.preset == "seed" and cfg.buffer_size == 1_000_000  # the file's preset is the base
    assert cfg.env_kwargs == {"goal_range_deg": (-7.0, 7.0), "episode_steps": 300}
    assert resolve_train_config("pitch", "default", "ddpg", p).buffer_size == 300_000
    with pytest.raises(ValueError, match="goal range inside"):
        resolve_train_config("pitch", None, "ddpg", None, {"goal_range_deg": (-40.0, 40.0)})


def test_the_files_preset_may_offer_an_algorithm_the_default_preset_has_not(tmp_path):
    p = tmp_path / "f.yml"
    p.write_text("rlpilot/Attitude-v0:\n  algo: ppo\n  preset: coordinated\n  n_timesteps: 1000\n")
    cfg = resolve_train_config("6dof", None, "ppo", p)
    assert (cfg.preset, cfg.algo, cfg.timesteps) == ("coordinated", "ppo", 1000)
    with pytest.raises(ValueError, match=r"expected --algo in ddpg, sac, td3 for --preset default.*got 'ppo'"):
        resolve_train_config("6dof", "default", "ppo", None)


def test_gsde_from_a_file_reaches_ppo_and_its_deterministic_actor_is_the_exported_one(tmp_path):
    import numpy as np

    from rlpilot.rl.export import actor_layers
    from rlpilot.rl.train import make_model
    from rlpilot.rl.vec_env import AircraftVecEnv

    p = tmp_path / "f.yml"
    p.write_text("rlpilot/Pitch-v0:\n  algo: ppo\n  use_sde: true\n  sde_sample_freq: 4\n  n_envs: 2\n")
    cfg = resolve_train_config("pitch", None, "ppo", p)
    assert (cfg.use_sde, cfg.sde_sample_freq) == (True, 4)
    model = make_model(cfg, AircraftVecEnv("pitch", 2, cfg.task, seed=0))
    assert model.use_sde and model.sde_sample_freq == 4
    w, acts, out = actor_layers(model)
    obs = np.random.default_rng(0).normal(size=(5, w[0][0].shape[1])).astype(np.float32)
    x = obs
    for (wt, b), a in zip(w, acts):
        x = x @ wt.T + b
        x = np.tanh(x) if a == "tanh" else x
    want, _ = model.predict(obs, deterministic=True)  # SB3's deterministic action: the mean, clipped
    assert out == "clip" and np.allclose(np.clip(x, -1, 1), want, atol=1e-5)
    for bad in ("maybe", 1):  # (YAML 1.1 reads yes as true)
        p.write_text(f"rlpilot/Pitch-v0:\n  algo: ppo\n  use_sde: {bad}\n")
        with pytest.raises(ValueError, match="use_sde: expected true or false"):
            resolve_train_config("pitch", None, "ppo", p)


def test_rlpilot_train_with_a_file_env_kwargs_and_flags(tmp_path):
    hp = tmp_path / "small.yml"
    dump_hyperparams(tiny("ddpg", timesteps=99_999, seed=3, actor_net=(8,), critic_net=(16,),
                          env_kwargs={"episode_steps": 100}), ENV_IDS["pitch"], hp)
    r = rlpilot("train", "--hyperparams", str(hp), "--env-kwargs", "goal_range_deg=[-5,5]",
                "reward=abs_err:0.25,quad_q:0.0005", "--timesteps", "160", "--out", str(tmp_path / "x.safetensors"),
                "--run-dir", str(tmp_path / "run"), "--no-progress")
    assert r.returncode == 0, r.stderr[-2000:]
    train = json.loads((tmp_path / "run" / "config.json").read_text())["train"]
    assert train["timesteps"] == 160 and train["seed"] == 3 and train["actor_net"] == [8] and train["n_envs"] == 2
    assert train["env_kwargs"] == {"episode_steps": 100, "goal_range_deg": [-5.0, 5.0],
                                   "reward": "abs_err:0.25,quad_q:0.0005"}
    assert "rlpilot train --hyperparams" in json.loads((tmp_path / "run" / "config.json").read_text())["command"]
    bad = tmp_path / "bad.yml"
    bad.write_text("rlpilot/Pitch-v0:\n  n_timestep: 10\n")
    line = one_line_error(rlpilot("train", "--hyperparams", str(bad), "--out", str(tmp_path / "y.safetensors")))
    assert "unknown key 'n_timestep'" in line
    line = one_line_error(rlpilot("train", "--env-kwargs", "goal_range_deg=[-5", "--out", str(tmp_path / "y.safetensors")))
    assert "--env-kwargs goal_range_deg: expected a YAML value" in line


# -- 3. TensorBoard, 4. the evaluation hook and config.json -----------------------------------

def test_a_run_logs_tensorboard_calls_on_eval_and_writes_its_config(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from rlpilot.autopilot.policy_file import load_policy
    from rlpilot.rl.train import train

    seen = []
    cfg = tiny("td3", env_kwargs={"goal_range_deg": (-6.0, 6.0)})
    rep = train(cfg, tmp_path / "p.safetensors", tmp_path / "run", progress_bar=False,
                on_eval=lambda n, res: seen.append((n, res)))
    assert [n for n, _ in seen] == [160, 320]
    assert all({"score", "bar", "summary"} <= set(res) for _, res in seen)
    assert rep["best_score"] == min(res["score"] for _, res in seen) or rep["best_step"] == 320
    conf = json.loads((tmp_path / "run" / "config.json").read_text())
    assert conf["model"] == "pitch" and conf["env_id"] == "rlpilot/Pitch-v0"
    assert TrainConfig.from_dict(conf["train"]) == dataclasses.replace(cfg, env_kwargs={"goal_range_deg": [-6.0, 6.0]})
    assert load_policy(tmp_path / "p.safetensors").meta["task"]["goal_range_deg"] == [-6.0, 6.0]
    events = list((tmp_path / "run").glob("events.out.tfevents.*"))
    assert len(events) == 1
    acc = EventAccumulator(str(events[0]))
    acc.Reload()
    scores = acc.Scalars("eval/score")
    assert [e.step for e in scores] == [160, 320]
    np.testing.assert_allclose([e.value for e in scores], [res["score"] for _, res in seen], rtol=1e-6)


def test_an_exception_from_on_eval_ends_the_run_and_propagates(tmp_path):
    from rlpilot.rl.train import train

    class Pruned(Exception):
        pass

    calls = []

    def prune(n, res):
        calls.append(n)
        raise Pruned(f"pruned at {n}")

    cfg = tiny("ppo", timesteps=2000, eval_every=64)
    with pytest.raises(Pruned, match="pruned at 64"):
        train(cfg, tmp_path / "p.safetensors", tmp_path / "run", progress_bar=False, on_eval=prune)
    assert calls == [64]
    assert (tmp_path / "run" / "config.json").is_file() and not (tmp_path / "run" / "report.json").exists()


# -- 5. rlpilot export, 6. a checkpoint handed over as a policy file ------------------------

@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    """Untrained SB3 checkpoints of every algorithm on the pitch task (plain SB3, no run
    dir) and one DDPG on the longitudinal task."""
    from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3

    from rlpilot.models.pitch.learning import get_task
    from rlpilot.rl.vec_env import AircraftVecEnv

    LongVecEnv, PitchVecEnv = partial(AircraftVecEnv, "longitudinal"), partial(AircraftVecEnv, "pitch")

    d = tmp_path_factory.mktemp("sb3")
    env = PitchVecEnv(1, get_task("default"))
    out = {}
    for algo, cls in (("ddpg", DDPG), ("td3", TD3), ("sac", SAC), ("ppo", PPO), ("a2c", A2C)):
        kw = dict(n_steps=8, batch_size=8) if algo == "ppo" else dict(n_steps=8) if algo == "a2c" else {}
        cls("MlpPolicy", env, device="cpu", seed=1, policy_kwargs=dict(net_arch=[16, 8]), **kw).save(d / f"{algo}.zip")
        out[algo] = d / f"{algo}.zip"
    DDPG("MlpPolicy", LongVecEnv(1, "train"), device="cpu", seed=1,
         policy_kwargs=dict(net_arch=[16])).save(d / "long_ddpg.zip")
    out["long"] = d / "long_ddpg.zip"
    return out


def export_in_process(capsys, *argv: str) -> tuple[int, str, str]:
    from rlpilot.cli import main

    rc = main(["export", *argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def acts_like_sb3(policy_path: Path, ckpt: Path, algo: str, n_obs: int) -> None:
    from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3

    from rlpilot.autopilot.policy_file import load_policy

    pol = load_policy(policy_path)
    # the test's own checkpoint: SB3's load (which unpickles) is the reference, export never uses it
    sb3 = {"ddpg": DDPG, "td3": TD3, "sac": SAC, "ppo": PPO, "a2c": A2C}[algo].load(ckpt, device="cpu")
    obs = np.random.default_rng(0).uniform(-2, 2, (32, n_obs)).astype(np.float32)
    np.testing.assert_allclose(pol.act(obs), sb3.predict(obs, deterministic=True)[0], atol=1e-6)


@pytest.mark.parametrize("algo", ALGOS)
def test_export_reads_the_algorithm_from_any_sb3_checkpoint(checkpoints, algo, tmp_path, capsys):
    from rlpilot.autopilot.policy_file import load_policy

    out = tmp_path / f"{algo}.safetensors"
    rc, text, err = export_in_process(capsys, str(checkpoints[algo]), "--out", str(out))
    assert rc == 0, err
    assert f"pitch {algo} actor" in text
    pol = load_policy(out, expect_model="pitch")
    assert pol.meta["algo"] == algo and pol.meta["train"]["algo"] == algo  # DDPG and TD3 told apart
    from rlpilot.models.pitch.learning import get_task

    assert pol.meta["observation"]["layout"] == "default_rel"
    assert pol.meta["task"] == json.loads(json.dumps(get_task("default").to_dict()))
    assert pol.meta["exported_from"] == str(checkpoints[algo])
    acts_like_sb3(out, checkpoints[algo], algo, 5)


def test_export_of_a_longitudinal_checkpoint(checkpoints, tmp_path, capsys):
    from rlpilot.autopilot.policy_file import load_policy

    out = tmp_path / "long.safetensors"
    rc, _, err = export_in_process(capsys, str(checkpoints["long"]), "--out", str(out), "--model", "longitudinal")
    assert rc == 0, err
    pol = load_policy(out, expect_model="longitudinal")
    assert pol.meta["model"] == "longitudinal" and pol.meta["train"]["task"] == "train"
    acts_like_sb3(out, checkpoints["long"], "ddpg", 9)


def test_export_of_a_run_dir_takes_model_algo_task_and_env_kwargs_from_its_config(tmp_path):
    from rlpilot.autopilot.policy_file import load_policy
    from rlpilot.rl.train import train

    cfg = tiny("ddpg", timesteps=160, eval_every=160, env_kwargs={"goal_range_deg": (-6.0, 6.0)},
               actor_net=(8,), critic_net=(16,))
    train(cfg, tmp_path / "best.safetensors", tmp_path / "run", progress_bar=False)
    ckpt = tmp_path / "run" / "checkpoint.zip"
    r = rlpilot("export", str(ckpt), "--out", str(tmp_path / "last.safetensors"))
    assert r.returncode == 0, r.stderr[-2000:]
    assert "pitch ddpg actor" in r.stdout and '"goal_range_deg": [-6.0, 6.0]' in r.stdout
    pol = load_policy(tmp_path / "last.safetensors")
    assert pol.meta["task"]["goal_range_deg"] == [-6.0, 6.0] and pol.meta["train"]["caps_lambda_t"] == 0.5
    assert pol.meta["timesteps"] >= 160 and pol.meta["preset"] == "default"
    acts_like_sb3(tmp_path / "last.safetensors", ckpt, "ddpg", 5)
    # the flags win over the config: another goal range, the target actor
    r = rlpilot("export", str(ckpt), "--out", str(tmp_path / "t.safetensors"), "--env-kwargs", "goal_range_deg=[-5,5]",
                "--weights", "actor_target")
    assert r.returncode == 0, r.stderr[-2000:]
    t = load_policy(tmp_path / "t.safetensors")
    assert t.meta["task"]["goal_range_deg"] == [-5.0, 5.0] and t.meta["weights"] == "actor_target"


@pytest.mark.parametrize("argv,expected", [
    (["--model", "longitudinal"], "observation/action size mismatch: the checkpoint observes 5 and acts on 1; "
                                  "the longitudinal task 'train' observes 9"),
    (["--algo", "sac"], "expected a sac checkpoint (SACPolicy), got SB3's TD3Policy (a ddpg/td3 checkpoint)"),
    (["--algo", "ppo", "--weights", "actor_target"], "got SB3's TD3Policy"),
    (["--env-kwargs", "observation={layout: seed}"], "the checkpoint observes 5 and acts on 1; the pitch task "
                                                     "'default' observes 3 (layout seed)"),
    (["--task", "nope"], "expected a task preset in"),
])
def test_export_refuses_a_checkpoint_that_does_not_fit_saying_both_sides(checkpoints, tmp_path, capsys, argv,
                                                                         expected):
    rc, _, err = export_in_process(capsys, str(checkpoints["td3"]), "--out", str(tmp_path / "x.safetensors"), *argv)
    assert rc == 2 and expected in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "x.safetensors").exists()


def test_export_refuses_what_is_not_an_sb3_checkpoint_with_one_line(tmp_path, capsys):
    import zipfile

    text = tmp_path / "notes.zip"
    text.write_text("not a zip")
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("readme.txt", "hello")
    for path, expected in ((text, "expected a stable-baselines3 checkpoint (a zip archive), got a file that is not"),
                           (other, "expected a stable-baselines3 checkpoint (a zip with data and policy.pth), got a "
                                   "zip of ['readme.txt']"),
                           (tmp_path / "none.zip", "got no file at")):
        rc, _, err = export_in_process(capsys, str(path), "--out", str(tmp_path / "x.safetensors"))
        assert rc == 2 and expected in err and len(err.strip().splitlines()) == 1, err
    rc, _, err = export_in_process(capsys, str(text), "--out", str(tmp_path / "x.zip"))
    assert rc == 2 and "expected --out to name a .safetensors policy file" in err


@pytest.mark.parametrize("verb", [["eval", "-c"], ["autopilot", "--policy"]])
def test_eval_and_the_autopilot_point_at_rlpilot_export_for_a_checkpoint(checkpoints, tmp_path, verb):
    import shutil

    ckpt = tmp_path / "runs" / "checkpoint.zip"
    ckpt.parent.mkdir()
    shutil.copy(checkpoints["ddpg"], ckpt)
    r = rlpilot(*verb, "runs/checkpoint.zip", cwd=tmp_path)
    line = one_line_error(r)
    assert "runs/checkpoint.zip: expected an rlpilot policy file (.safetensors); got a stable-baselines3 checkpoint" in line
    assert "run `rlpilot export runs/checkpoint.zip --out runs/checkpoint.safetensors` first" in line


def test_the_policy_loader_names_a_checkpoint_without_importing_the_learning_stack(checkpoints):
    code = ("import sys\nfrom rlpilot.autopilot.policy_file import PolicyFileError, load_policy\n"
            f"try:\n    load_policy({str(checkpoints['sac'])!r})\nexcept PolicyFileError as e:\n    print(e)\n"
            "print([m for m in ('torch', 'stable_baselines3', 'gymnasium') if m in sys.modules])\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    out = r.stdout.strip().splitlines()
    assert "got a stable-baselines3 checkpoint" in out[0] and out[-1] == "[]", r.stdout + r.stderr


def test_the_shipped_fast_preset_is_the_tune_studys_best_trial():
    """rlpilot/data/hyperparams/ddpg_fast.yml: the 20-trial study's best (docs/training.md),
    read as rlpilot train reads it; it differs from the default where the study moved it."""
    from rlpilot.rl.hyperparams import resolve_train_config
    from rlpilot.rl.train_config import get_train_config

    path = Path(__file__).resolve().parent.parent / "rlpilot" / "data" / "hyperparams" / "ddpg_fast.yml"
    fast = resolve_train_config("pitch", None, "ddpg", path)
    base = get_train_config("default", "ddpg")
    assert fast.algo == "ddpg" and fast.task == "default" and fast.timesteps == 200_000
    assert fast.batch_size == 512 and fast.gamma == pytest.approx(0.9646, abs=1e-4) and base.gamma == 0.98
    assert fast.env_kwargs["reward"].startswith("abs_err:0.53") and "action_change:0.05" in fast.env_kwargs["reward"]
    assert (fast.actor_net, fast.critic_net, fast.n_envs) == (base.actor_net, base.critic_net, base.n_envs)
