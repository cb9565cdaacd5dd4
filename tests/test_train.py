"""Tiny-budget training for every algorithm: the pipeline, the export round trip, resume."""

import dataclasses
import json
from functools import partial

import numpy as np
import pytest

from rlpilot.autopilot.policy_file import PolicyController, load_policy
from rlpilot.models.pitch.learning import get_task
from rlpilot.rl.env import AircraftEnv
from rlpilot.rl.train import ALGOS, get_train_config, load_model, train
from rlpilot.rl.vec_env import AircraftVecEnv

PitchEnv, PitchVecEnv = partial(AircraftEnv, "pitch"), partial(AircraftVecEnv, "pitch")


def tiny(algo, preset="default", **kw):
    cfg = get_train_config(preset, algo)
    base = dict(timesteps=320, eval_every=160, n_envs=2, learning_starts=64, batch_size=32,
                buffer_size=2000, gradient_steps=1, n_steps=16)
    base.update(kw)
    return dataclasses.replace(cfg, **base)


@pytest.mark.parametrize("algo", ALGOS)
def test_tiny_training_exports_a_policy_that_acts_like_sb3(algo, tmp_path):
    cfg = tiny(algo)
    out = tmp_path / f"{algo}.safetensors"
    rep = train(cfg, out, tmp_path / "run", progress_bar=False)
    assert out.is_file() and rep["timesteps"] >= 320
    pol = load_policy(out)
    assert pol.meta["algo"] == algo and pol.meta["preset"] == "default"
    assert pol.meta["observation"]["layout"] == "default_rel" and pol.meta["action"]["mode"] == "rate"
    assert "eval" in pol.meta and "settling_time_s" in pol.meta["eval"]
    assert (tmp_path / "run" / "progress.csv").is_file()
    # the exported actor equals SB3's deterministic predict on the final model
    model = load_model(cfg, tmp_path / "run" / "checkpoint.zip", env=None)
    from rlpilot.rl.export import to_policy
    final = to_policy(model, pol.meta)
    obs = np.random.default_rng(0).uniform(-2, 2, (64, 5)).astype(np.float32)
    sb3, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(final.act(obs), sb3, atol=1e-6)


def test_policy_flies_with_the_same_observation_and_action_code_as_training(tmp_path):
    cfg = tiny("td3")
    out = tmp_path / "p.safetensors"
    train(cfg, out, tmp_path / "run", progress_bar=False)
    pol = load_policy(out)
    assert pol.obs_spec.layout == "default_rel"  # the estimator's memory must match too
    env = PitchEnv(get_task("default_nominal").replace(observation=pol.obs_spec))
    obs, info = env.reset(seed=0, options={"theta_goal_deg": 2.0, "theta_deg": 0.0})
    ctl = PolicyController(pol)
    from rlpilot.autopilot.controllers import Measurement
    prev = info["elevator_cmd_rad"]
    for _ in range(50):
        a = pol.act(obs)
        cmd = ctl.command(Measurement(info["theta_rad"], info["q_rad_s"], info["theta_goal_rad"]), prev)
        obs, _, _, _, info = env.step(a)
        assert info["elevator_cmd_rad"] == pytest.approx(cmd, abs=1e-9)
        prev = info["elevator_cmd_rad"]


def test_resume_continues_from_the_checkpoint(tmp_path):
    cfg = tiny("ddpg")
    train(cfg, tmp_path / "a.safetensors", tmp_path / "run", progress_bar=False)
    more = dataclasses.replace(cfg, timesteps=480)
    rep = train(more, tmp_path / "a.safetensors", tmp_path / "run", resume=True, progress_bar=False)
    assert rep["timesteps"] >= 480
    state = json.loads((tmp_path / "run" / "state.json").read_text())
    assert state["best_step"] is not None
    # the first part's training log is kept next to the new one
    assert list((tmp_path / "run").glob("progress.until_*.csv"))
    assert (tmp_path / "run" / "progress.csv").is_file()


def test_resume_without_a_replay_buffer_refills_it_before_learning_again(tmp_path):
    """A resume whose buffer was set aside (a phase with another observation layout): the
    actor collects learning_starts steps, no update in between, then learning goes on."""
    import torch

    cfg = tiny("ddpg")
    train(cfg, tmp_path / "a.safetensors", tmp_path / "run", progress_bar=False)
    (tmp_path / "run" / "replay_buffer.pkl").unlink()
    before = load_model(cfg, tmp_path / "run" / "checkpoint.zip", env=None)
    w0 = [p.detach().clone() for p in before.actor.parameters()]
    refill = dataclasses.replace(cfg, timesteps=480, learning_starts=400)  # 320 -> 480: all refill
    train(refill, tmp_path / "a.safetensors", tmp_path / "run", resume=True, progress_bar=False)
    after = load_model(refill, tmp_path / "run" / "checkpoint.zip", env=None)
    assert after.num_timesteps >= 480
    assert all(torch.equal(a, b) for a, b in zip(w0, after.actor.parameters()))

    model = load_model(refill, tmp_path / "run" / "checkpoint.zip", PitchVecEnv(2, cfg.task))
    model.load_replay_buffer(tmp_path / "run" / "replay_buffer.pkl")
    assert model.replay_buffer.size() >= 160 // 2  # the refill's transitions, per env
    (tmp_path / "run" / "replay_buffer.pkl").unlink()
    longer = dataclasses.replace(cfg, timesteps=800, learning_starts=160)  # 160 refill, then updates
    train(longer, tmp_path / "a.safetensors", tmp_path / "run", resume=True, progress_bar=False)
    moved = load_model(longer, tmp_path / "run" / "checkpoint.zip", env=None)
    assert not all(torch.equal(a, b) for a, b in zip(w0, moved.actor.parameters()))


def test_resume_takes_the_configs_learning_rate_and_noise_over_the_checkpoints(tmp_path):
    """``--resume --hyperparams FILE`` goes on with the file's lr and noise (a fine-tuning phase)."""

    cfg = tiny("ddpg")
    train(cfg, tmp_path / "a.safetensors", tmp_path / "run", progress_bar=False)
    env = PitchVecEnv(cfg.n_envs, cfg.task)
    same = load_model(cfg, tmp_path / "run" / "checkpoint.zip", env)
    assert same.lr_schedule(1.0) == pytest.approx(cfg.learning_rate)
    np.testing.assert_allclose(same.action_noise._sigma, cfg.action_noise)
    fine = dataclasses.replace(cfg, learning_rate=1e-4, action_noise=0.05, timesteps=480)
    model = load_model(fine, tmp_path / "run" / "checkpoint.zip", env)
    assert model.lr_schedule(1.0) == pytest.approx(1e-4) and model.lr_schedule(0.0) == pytest.approx(1e-4)
    np.testing.assert_allclose(model.action_noise._sigma, 0.05)
    rep = train(fine, tmp_path / "a.safetensors", tmp_path / "run", resume=True, progress_bar=False)
    assert rep["timesteps"] >= 480
    after = load_model(fine, tmp_path / "run" / "checkpoint.zip", env)
    for opt in (after.actor.optimizer, after.critic.optimizer):
        assert opt.param_groups[0]["lr"] == pytest.approx(1e-4)


def test_seed_preset_is_the_thesis_agent():
    cfg = get_train_config("seed", "ddpg")
    assert cfg.gamma == 0.99 and cfg.buffer_size == 1_000_000 and cfg.learning_rate == 1e-4
    assert cfg.actor_net == (300, 300) and cfg.critic_net == (400, 400)
    env = PitchEnv(cfg.task)
    assert env.task.observation.layout == "seed" and env.task.reward == "seed"
    assert env.task.action_mode == "deflection"


def test_bad_algo_or_preset_is_a_clear_error():
    with pytest.raises(ValueError, match="expected --algo in"):
        get_train_config("default", "a3c")
    with pytest.raises(ValueError, match="expected --preset in"):
        get_train_config("fancy", "ddpg")


def test_ema_actor_is_a_moving_average_flown_as_a_candidate_and_not_saved(tmp_path):
    import torch

    from rlpilot.rl.train import evaluate_model, make_callback, make_model

    cfg = tiny("ddpg", ema_steps=8)  # 2 envs: rate 2/8 per vector step
    env = PitchVecEnv(cfg.n_envs, cfg.task, seed=0)
    model = make_model(cfg, env)
    cb = make_callback(cfg, {}, tmp_path, tmp_path / "x.safetensors", {})
    cb.init_callback(model)
    cb._update_ema()  # the first call copies the actor
    before = [p.detach().clone() for p in model.actor_ema.parameters()]
    with torch.no_grad():
        for p in model.actor.parameters():
            p.add_(1.0)
    cb._update_ema()
    for pe, p0 in zip(model.actor_ema.parameters(), before):
        torch.testing.assert_close(pe, p0 + 0.25)
    assert not any(p.requires_grad for p in model.actor_ema.parameters())
    # an evaluation flies it; a checkpoint does not carry it
    meta = load_policy_meta_for(cfg)
    res = evaluate_model(model, meta, off_nominal=None)
    assert res["weights"] in ("actor", "actor_target", "actor_ema")
    model.save(tmp_path / "ckpt.zip")
    again = load_model(cfg, tmp_path / "ckpt.zip", env=None)
    assert getattr(again, "actor_ema", None) is None


def load_policy_meta_for(cfg):
    from rlpilot.rl.export import policy_meta

    return policy_meta(get_task(cfg.task), cfg.algo, cfg.preset, (15.0, 60.0, 0.02), {})


OTHER = {"actor": "actor_target", "actor_target": "actor"}


@pytest.mark.slow  # training: `make test-all`
def test_stop_at_bar_ends_the_run_at_the_first_evaluation_that_meets_it(tmp_path, monkeypatch):
    from rlpilot.models.pitch import bar as quality

    cfg = tiny("ddpg", timesteps=480, eval_every=160, ema_steps=0)  # two candidates per evaluation
    monkeypatch.setattr(quality, "check", lambda summary, bar=None, scenario="nominal": {"ok": True})
    rep = train(cfg, tmp_path / "a.safetensors", tmp_path / "run", progress_bar=False, stop_at_bar=True)
    assert rep["bar_met_at"]["timesteps"] < 320 and rep["timesteps"] < 320 and rep["bar_ok"]
    # without it, the same run goes the whole budget
    rep = train(cfg, tmp_path / "b.safetensors", tmp_path / "run2", progress_bar=False)
    assert rep["timesteps"] >= 480
    # every evaluation that met the bar kept its candidates, named by its step: STEP.safetensors the
    # best of the weights flown, STEP-WHICH.safetensors each other one that met it (here: all of them)
    kept = sorted((tmp_path / "run2" / "met").glob("*.safetensors"))
    best = [f for f in kept if "-" not in f.stem]
    assert len(best) == 3 and len(kept) == 6, kept
    for f in best:
        pol, other = load_policy(f), load_policy(f.with_name(f"{f.stem}-{OTHER[load_policy(f).meta['weights']]}.safetensors"))
        for p in (pol, other):
            assert p.meta["timesteps"] == int(f.stem) and p.meta["bar"]["ok"] and p.meta["wall_s"] > 0
        assert {pol.meta["weights"], other.meta["weights"]} == {"actor", "actor_target"}
        assert not np.array_equal(pol.weights[0][0], other.weights[0][0])  # two different networks
    assert [int(f.stem) for f in best] == sorted({int(f.stem) for f in best})


def test_a_run_that_misses_the_bar_keeps_no_met_candidates(tmp_path):
    train(tiny("ddpg"), tmp_path / "a.safetensors", tmp_path / "run", progress_bar=False)
    assert (tmp_path / "a.safetensors").is_file() and not (tmp_path / "run" / "met").exists()


def test_a_ddpg_policy_delay_from_a_hyperparameter_file_updates_the_actor_every_other_step(tmp_path):
    """``policy_delay: 2`` (rl-zoo3's TD3 name) on DDPG: the critic steps every gradient step,
    the actor and the targets every second; kept through a checkpoint and read back as DDPG;
    a bad value is a one-line error."""
    from rlpilot.rl.export import checkpoint_algo, checkpoint_data
    from rlpilot.rl.hyperparams import resolve_train_config
    from rlpilot.rl.sb3_models import make_model

    f = tmp_path / "pd.yml"
    f.write_text("rlpilot/Pitch-v0:\n  algo: ddpg\n  policy_delay: 2\n  n_timesteps: 320\n")
    cfg = resolve_train_config("pitch", None, "ddpg", str(f))
    assert cfg.policy_delay == 2 and get_train_config("default", "ddpg").policy_delay == 0
    cfg = dataclasses.replace(tiny("ddpg"), policy_delay=2)
    env = PitchVecEnv(cfg.n_envs, cfg.task)
    m = make_model(cfg, env)
    assert m.policy_delay == 2 and make_model(tiny("ddpg"), env).policy_delay == 1
    assert make_model(tiny("td3"), env).policy_delay == 2  # 0: the algorithm's own
    m.learn(200)
    steps = {n: [float(s["step"]) for s in getattr(m, n).optimizer.state.values()] for n in ("actor", "critic")}
    assert steps["critic"] and steps["actor"]
    assert max(steps["critic"]) == m._n_updates and max(steps["actor"]) == m._n_updates // 2
    rep = train(cfg, tmp_path / "a.safetensors", tmp_path / "run", progress_bar=False)
    assert rep["timesteps"] >= 320
    data = checkpoint_data(tmp_path / "run" / "checkpoint.zip")
    assert data["policy_delay"] == 2 and checkpoint_algo(data) == "ddpg"
    assert load_model(cfg, tmp_path / "run" / "checkpoint.zip", env).policy_delay == 2
    assert load_policy(tmp_path / "a.safetensors").meta["train"]["policy_delay"] == 2
    f.write_text("rlpilot/Pitch-v0:\n  algo: ddpg\n  policy_delay: -1\n")
    with pytest.raises(ValueError, match="policy_delay: expected an integer >= 0, got int -1"):
        resolve_train_config("pitch", None, "ddpg", str(f))
    f.write_text("rlpilot/Pitch-v0:\n  algo: sac\n  policy_delay: 2\n")
    with pytest.raises(ValueError, match="policy_delay"):
        resolve_train_config("pitch", None, "sac", str(f))


@pytest.mark.slow  # training: `make test-all`
def test_evaluations_in_a_second_process_give_the_runs_own_results(tmp_path):
    """``eval_workers: 1``: the same evaluations at the same steps, the same best policy and
    checkpoint as in the training loop (the evaluation draws no random numbers); the worker is
    gone after the run. Not for the longitudinal model, not more than one worker."""
    import csv
    import multiprocessing

    from rlpilot.rl.hyperparams import resolve_train_config

    runs = {}
    for workers in (0, 1):
        cfg = tiny("ddpg", timesteps=960, eval_every=240, eval_workers=workers)
        rep = train(cfg, tmp_path / f"p{workers}.safetensors", tmp_path / f"run{workers}", progress_bar=False)
        rows = list(csv.DictReader(open(tmp_path / f"run{workers}" / "progress.csv")))
        evals = [r["eval/score"] for r in rows if r.get("eval/score")]
        runs[workers] = (rep, evals, load_policy(tmp_path / f"p{workers}.safetensors"))
    (rep0, ev0, pol0), (rep1, ev1, pol1) = runs[0], runs[1]
    assert len(ev0) == 4 and ev1 == ev0
    assert (rep1["best_step"], rep1["best_score"]) == (rep0["best_step"], rep0["best_score"])
    assert all(np.array_equal(a, b) for (a, _), (b, _) in zip(pol0.weights, pol1.weights))
    assert pol1.meta["timesteps"] == pol0.meta["timesteps"] == rep0["best_step"]
    assert not multiprocessing.active_children()
    with pytest.raises(ValueError, match="expected eval_workers 0 for the longitudinal model"):
        train(dataclasses.replace(get_train_config("default", "ddpg", "longitudinal"), eval_workers=1),
              tmp_path / "l.safetensors", tmp_path / "l", progress_bar=False, model_kind="longitudinal")
    f = tmp_path / "w.yml"
    f.write_text("rlpilot/Pitch-v0:\n  algo: ddpg\n  eval_workers: 2\n")
    with pytest.raises(ValueError, match="eval_workers: expected an integer <= 1, got int 2"):
        resolve_train_config("pitch", None, "ddpg", str(f))
