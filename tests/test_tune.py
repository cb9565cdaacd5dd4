"""``rlpilot tune``: the search space, pruning from the periodic evaluations, a study on
SQLite through the real CLI, two workers on a real PostgreSQL server (one killed mid-trial),
and bad input. Trials are tiny (a few thousand steps): these test the plumbing, not the
search."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import optuna
import pytest
from optuna.trial import TrialState

from rlpilot.rl import tune, tune_space
from rlpilot.rl.hyperparams import load_hyperparams
from rlpilot.models.pitch.learning import get_reward
from rlpilot.models.pitch.rewards import PARAM_BLOCKS
from rlpilot.rl.train_config import get_train_config

from pg import PgServer, free_tcp_port
from support import RL

ENV = dict(os.environ, PYTHONUNBUFFERED="1")
TINY = ["--algo", "ddpg", "--n-envs", "4", "--no-progress"]
FIGURES = {"score", "settling_time_s", "overshoot_pct", "sse_deg", "elevator_tv_deg_s", "bar_ok", "best_step"}
FINISHED = (TrialState.COMPLETE, TrialState.PRUNED)


def tune_cmd(*args: str) -> list[str]:
    return RL + ["tune", *TINY, *args]


def reward_weights(text: str) -> dict[str, float]:
    return {tune_space.REWARD_PREFIX + (f"{t.block}@{t.param:g}" if t.block in PARAM_BLOCKS else t.block):
            t.weight for t in get_reward(text).terms}


# -- the search space and the pruning hook (in process) -----------------------------------------

def test_the_space_holds_the_default_preset_and_the_reward_goes_in_as_an_env_override():
    cfg = get_train_config("default", "ddpg")
    dims = tune_space.search_space(cfg)
    names = {d.name for d in dims}
    assert names == {"reward.abs_err", "reward.quad_q", "reward.action_sq", "reward.action_change",
                     "reward.inside@0.1", "reward.inside@0.02", "learning_rate", "gamma", "tau",
                     "batch_size", "action_noise", "caps_lambda_t", "caps_lambda_s"}
    for d in dims:
        if d.kind == "cat":
            assert d.default in d.choices
        else:
            assert d.low < d.default < d.high, d
    base = tune_space.defaults(dims)
    tcfg = tune_space.trial_config(cfg, base)
    assert get_reward(tcfg.env_kwargs["reward"]).terms == get_reward("default").terms  # the preset itself
    assert (tcfg.learning_rate, tcfg.gamma, tcfg.batch_size) == (cfg.learning_rate, cfg.gamma, cfg.batch_size)
    other = dict(base, **{"reward.abs_err": 0.5, "learning_rate": 3e-4, "batch_size": 64})
    tcfg = tune_space.trial_config(cfg, other)
    assert reward_weights(tcfg.env_kwargs["reward"])["reward.abs_err"] == 0.5
    assert (tcfg.learning_rate, tcfg.batch_size, tcfg.timesteps) == (3e-4, 64, cfg.timesteps)
    sac = {d.name for d in tune_space.search_space(get_train_config("default", "sac"))}
    assert "action_noise" not in sac and "tau" in sac  # SAC has no action noise


class FakeTrial:
    def __init__(self, prune_after: int):
        self.reports, self.attrs, self.prune_after = [], {}, prune_after

    def report(self, value, step):
        self.reports.append((step, value))

    def should_prune(self):
        return len(self.reports) >= self.prune_after

    def set_user_attr(self, k, v):
        self.attrs[k] = v


def evaluation(score, overshoot):
    return {"score": score, "bar": {"ok": False},
            "summary": {"worst": {"settling_time_s": None, "overshoot_pct": overshoot, "sse_deg": 0.1,
                                  "elevator_tv_deg_s": float("inf")}}}


def test_each_evaluation_is_reported_and_the_pruner_ends_the_run():
    trial, record = FakeTrial(prune_after=3), {}
    hook = tune.make_on_eval(trial, record)
    hook(1000, evaluation(2.0, 9.0))
    hook(2000, evaluation(1.5, 7.0))
    with pytest.raises(optuna.TrialPruned):
        hook(3000, evaluation(1.8, 8.0))
    assert trial.reports == [(1000, 2.0), (2000, 1.5), (3000, 1.5)]  # the best so far: the trial's value
    # the best evaluation's figures, JSON-safe (inf -> None), and where it was pruned
    assert trial.attrs["score"] == 1.5 and trial.attrs["overshoot_pct"] == 7.0 and trial.attrs["best_step"] == 2000
    assert trial.attrs["elevator_tv_deg_s"] is None and trial.attrs["pruned_at"] == 3000


# -- SQLite, the real CLI ---------------------------------------------------------------------

@pytest.mark.slow  # training: `make test-all`
def test_a_sqlite_study_records_its_trials_and_writes_the_best_as_a_hyperparameter_file(tmp_path):
    url = f"sqlite:///{tmp_path / 'db' / 'tune.db'}"  # the folder does not exist yet
    r = subprocess.run(tune_cmd("--study", "s", "--storage", url, "--trials", "3", "--timesteps", "2400",
                                "--eval-every", "800", "--sampler-seed", "1"),
                       capture_output=True, text=True, cwd=tmp_path, env=ENV, timeout=300)
    assert r.returncode == 0, r.stderr[-4000:]
    study = optuna.load_study(study_name="s", storage=url)
    trials = study.get_trials()
    assert sorted(t.number for t in trials) == [0, 1, 2] and all(t.state in FINISHED for t in trials)
    for t in trials:
        assert FIGURES | {"worker", "reward"} <= set(t.user_attrs), t.user_attrs
        assert (tmp_path / "runs" / "tune" / "s" / f"trial_{t.number}" / "policy.safetensors").is_file()
    # trial 0 is the preset itself (the baseline); the others are drawn
    base = trials[0]
    assert base.user_attrs["baseline"] is True
    assert base.params == tune_space.defaults(tune_space.search_space(get_train_config("default", "ddpg")))
    assert trials[1].params != base.params and trials[2].params != trials[1].params
    # the best trial as an rl-zoo3 file that reads back to its parameters
    best = study.best_trial
    path = tmp_path / "runs" / "tune" / "s" / "best.yml"
    text = path.read_text()
    assert f"study s, trial {best.number}" in text
    ov = load_hyperparams(path, "rlpilot/Pitch-v0", "ddpg")
    for k in ("learning_rate", "gamma", "tau", "batch_size", "action_noise", "caps_lambda_t", "caps_lambda_s"):
        assert ov[k] == pytest.approx(best.params[k], rel=1e-12), k
    weights = reward_weights(ov["env_kwargs"]["reward"])
    assert weights == pytest.approx({k: v for k, v in best.params.items() if k.startswith("reward.")}, rel=1e-5)
    assert (ov["timesteps"], ov["n_envs"], ov["eval_every"]) == (2400, 4, 800)  # the trial as it ran
    # the trial trained on its reward (the task in its policy file), and `rlpilot train` takes the file
    from rlpilot.autopilot.policy_file import load_policy

    pol = load_policy(tmp_path / "runs" / "tune" / "s" / f"trial_{best.number}" / "policy.safetensors")
    assert get_reward(pol.meta["task"]["reward"]).terms == get_reward(best.user_attrs["reward"]).terms
    t = subprocess.run(RL + ["train", "--hyperparams", str(path), "--timesteps", "500", "--out", "again.safetensors",
                             "--run-dir", "again", "--no-progress"],
                       capture_output=True, text=True, cwd=tmp_path, env=ENV, timeout=300)
    assert t.returncode == 0, t.stderr[-3000:]
    again = load_policy(tmp_path / "again.safetensors").meta
    assert get_reward(again["task"]["reward"]).terms == get_reward(ov["env_kwargs"]["reward"]).terms
    assert again["train"]["learning_rate"] == pytest.approx(best.params["learning_rate"], rel=1e-12)
    # the summary: every trial, and the best beside the preset
    assert "trial" in r.stdout and "baseline" in r.stdout and f"best (trial {best.number})" in r.stdout
    assert "preset (trial 0)" in r.stdout


# -- PostgreSQL: a real server, two workers, one killed ----------------------------------------

@pytest.fixture(scope="module")
def pg():
    try:
        server = PgServer()
    except RuntimeError as exc:
        pytest.fail(str(exc), pytrace=False)
    try:
        server.start()
    except BaseException:
        server.stop()
        raise
    try:
        yield server
    finally:
        server.stop()


@pytest.mark.slow  # training: `make test-all`
def test_two_workers_share_a_postgresql_study_and_a_killed_workers_trial_is_failed_and_retried(pg, tmp_path):
    target = 5
    cmd = tune_cmd("--study", "pg", "--storage", pg.url, "--trials", str(target), "--timesteps", "2000",
                   "--eval-every", "500", "--heartbeat-s", "1", "--grace-s", "5")
    logs = {n: open(tmp_path / f"{n}.log", "w") for n in ("a", "b")}
    procs = {n: subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=tmp_path, env=ENV)
             for n, f in logs.items()}
    storage = None
    try:
        # wait until b has finished a trial and is in the middle of its next one, then kill it
        b_worker, killed, deadline = f":{procs['b'].pid}", None, time.monotonic() + 120
        while killed is None:
            assert time.monotonic() < deadline, (tmp_path / "b.log").read_text()[-3000:]
            assert procs["b"].poll() is None, (tmp_path / "b.log").read_text()[-3000:]
            if storage is None:  # once a worker has made the tables and the study
                if any("study pg:" in (tmp_path / f"{n}.log").read_text() for n in procs):
                    storage = optuna.storages.RDBStorage(tune.storage_url(pg.url))
                time.sleep(0.2)
                continue
            mine = [t for t in optuna.load_study(study_name="pg", storage=storage).get_trials()
                    if t.user_attrs.get("worker", "").endswith(b_worker)]
            running = [t for t in mine if t.state == TrialState.RUNNING and t.intermediate_values]
            if running and any(t.state in FINISHED for t in mine):
                os.kill(procs["b"].pid, signal.SIGKILL)
                killed = running[0].number
            time.sleep(0.2)
        procs["b"].wait(10)
        assert procs["a"].wait(150) == 0, (tmp_path / "a.log").read_text()[-4000:]
        trials = optuna.load_study(study_name="pg", storage=storage).get_trials()
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(10)
        for f in logs.values():
            f.close()
        if storage is not None:
            storage.engine.dispose()
    numbers = [t.number for t in trials]
    assert len(numbers) == len(set(numbers)) == target + 1  # every trial once: 5 finished + the killed one
    assert [t.number for t in trials if t.state not in FINISHED] == [killed]
    assert trials[numbers.index(killed)].state == TrialState.FAIL  # not RUNNING: failed by its heartbeat
    retry = [t for t in trials if t.system_attrs.get("failed_trial") == killed]
    assert len(retry) == 1 and retry[0].state in FINISHED and retry[0].params == trials[numbers.index(killed)].params
    assert retry[0].user_attrs["worker"].endswith(f":{procs['a'].pid}")  # the survivor ran it
    workers = {t.user_attrs["worker"].rsplit(":", 1)[1] for t in trials if t.state in FINISHED}
    assert workers == {str(procs["a"].pid), str(procs["b"].pid)}  # both workers finished trials
    for t in trials:
        if t.state in FINISHED:
            assert FIGURES <= set(t.user_attrs) and t.intermediate_values
    assert (tmp_path / "runs" / "tune" / "pg" / "best.yml").is_file()


# -- bad input ------------------------------------------------------------------------------------

@pytest.mark.parametrize("args,says", [
    (["--storage", "nosuchdb://somewhere/x"], "--storage"),
    (["--storage", "not a url"], "--storage"),
    (["--storage", f"postgresql://postgres@127.0.0.1:{free_tcp_port()}/none"], "cannot open --storage"),
    (["--trials", "0"], "--trials"),
    (["--algo", "a3c"], "a3c"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, says):
    base = {"--storage": f"sqlite:///{tmp_path / 't.db'}", "--trials": "2", "--algo": "ddpg"}
    base.update(dict(zip(args[::2], args[1::2])))
    cmd = RL + ["tune", "--study", "bad", *[x for kv in base.items() for x in kv]]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, env=ENV, timeout=120)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rlpilot tune: error:") and says in lines[0], r.stderr
    assert not (tmp_path / "runs").exists()  # nothing started
