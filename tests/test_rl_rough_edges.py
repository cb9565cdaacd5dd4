"""The RL rough edges of issue 30: SB3's ``rollout/`` metrics in the run's log, the figures a
training log line shows equal to the recorded ones, the torch thread count, ``gymnasium.make``
with the module prefix, ``rlpilot eval`` taking the model from the policy file, the
longitudinal task's default goal range, and the optuna-dashboard command ``tune`` prints."""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import subprocess
import sys
from functools import partial

import pytest

from rlpilot.autopilot.policy_file import load_policy, shipped_policy

LONG_POLICY = shipped_policy("ddpg_longitudinal.safetensors")
PITCH_POLICY = shipped_policy("ddpg.safetensors")


# -- one tiny training run, read by the tests below ------------------------------------------

class _Lines(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """DDPG for 300 steps on 20-step episodes (two torch threads), every evaluation's score
    made lower than the one before it, so that the evaluation after the last update is the
    best: what the run records must be what its log says."""
    import torch

    from rlpilot import models
    from rlpilot.rl import train as train_mod
    from rlpilot.rl.train_config import get_train_config

    learning = models.get("pitch").learning  # the model's checkpoint ranking, which train() calls

    cfg = dataclasses.replace(get_train_config("default", "ddpg"), timesteps=300, eval_every=150, n_envs=2,
                              learning_starts=64, batch_size=32, buffer_size=2000, gradient_steps=1,
                              ema_steps=0, torch_threads=2, env_kwargs={"episode_steps": 20})
    real, seen = learning.evaluate, []

    def evaluate(model, meta, *a, **k):
        res = dict(real(model, meta, *a, **k))
        res["score"] = 100.0 - len(seen)  # each evaluation better than the one before
        seen.append({"step": model.num_timesteps, "score": res["score"], "threads": torch.get_num_threads()})
        return res

    tmp = tmp_path_factory.mktemp("tiny")
    handler, logger, threads = _Lines(), logging.getLogger("rlpilot.rl.train"), torch.get_num_threads()
    logger.addHandler(handler)
    old_level = logger.level
    logger.setLevel(logging.INFO)
    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(learning, "evaluate", evaluate)
            rep = train_mod.train(cfg, tmp / "p.safetensors", tmp / "run", progress_bar=False)
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)
        torch.set_num_threads(threads)
    with open(tmp / "run" / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return {"rep": rep, "evals": seen, "lines": handler.lines, "rows": rows, "out": tmp / "p.safetensors"}


def _num(text: str | None) -> float | None:
    try:
        return float(text) if text not in (None, "") else None
    except ValueError:
        return None


def test_a_tiny_run_logs_sb3s_rollout_metrics(tiny_run):
    """SB3 logs rollout/ep_rew_mean from info["episode"], which its VecMonitor writes."""
    rew = [_num(r.get("rollout/ep_rew_mean")) for r in tiny_run["rows"]]
    length = [_num(r.get("rollout/ep_len_mean")) for r in tiny_run["rows"]]
    rew, length = [v for v in rew if v is not None], [v for v in length if v is not None]
    assert rew and all(math.isfinite(v) for v in rew), tiny_run["rows"][:3]
    assert length and all(0 < v <= 20 for v in length)  # 20-step episodes (or ended early)


def test_the_log_line_of_every_evaluation_shows_the_recorded_figures(tiny_run):
    from rlpilot.models.pitch.learning import show as show_pitch

    rep, evals, lines = tiny_run["rep"], tiny_run["evals"], tiny_run["lines"]
    assert len(evals) == 3  # at 150, at 300 and after the last update (at 300 too)
    shown = [ln for ln in lines if ln.startswith("eval @")]
    assert len(shown) == len(evals), lines  # each evaluation has its line
    best = min(evals, key=lambda e: e["score"])
    assert best is evals[-1] and rep["best_score"] == best["score"] and rep["best_step"] == best["step"]
    figures = show_pitch({"summary": {"worst": rep["best"]}})
    assert any(ln.startswith(f"eval @{rep['best_step']} (") and f"score {rep['best_score']:.3f} {figures}" in ln
               for ln in shown), (shown, figures)
    # the policy file carries the same evaluation; progress.csv the periodic ones, one row each
    assert load_policy(tiny_run["out"]).meta["eval"] == rep["best"]
    scores = [_num(r.get("eval/score")) for r in tiny_run["rows"]]
    assert [s for s in scores if s is not None] == [e["score"] for e in evals[:-1]]


def test_training_runs_on_the_configured_torch_threads(tiny_run):
    assert {e["threads"] for e in tiny_run["evals"]} == {2}


# -- gymnasium.make in a fresh interpreter ---------------------------------------------------

def test_gym_make_with_the_module_prefix_works_in_a_fresh_interpreter(tmp_path):
    code = ("import sys, gymnasium as gym\n"
            "assert 'rlpilot' not in sys.modules\n"
            "a = gym.make('rlpilot:rlpilot/Pitch-v0')\n"
            "b = gym.make('rlpilot:rlpilot/Longitudinal-v0')\n"
            "print(type(a.unwrapped).__name__, type(b.unwrapped).__name__, a.spec.id, b.spec.id)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["AircraftEnv", "AircraftEnv", "rlpilot/Pitch-v0", "rlpilot/Longitudinal-v0"]


# -- rlpilot eval takes the model from the policy file -----------------------------------------

def _eval(capsys, *args):
    from rlpilot.cli import main

    rc = main(["eval", *args])
    out, err = capsys.readouterr()
    return rc, out, err


def test_eval_flies_a_longitudinal_policy_without_model(capsys):
    rc, out, err = _eval(capsys, "-c", str(LONG_POLICY), "--no-plot", "--json")
    assert rc == 0, err
    payload = json.loads(out)
    assert payload["model"] == "longitudinal" and payload["controllers"] == [LONG_POLICY.stem]


@pytest.mark.parametrize("args, says", [
    (["-c", str(LONG_POLICY), "--model", "pitch"],
     f"expected a pitch policy file with --model pitch, got {LONG_POLICY} (a longitudinal policy"),
    (["-c", str(PITCH_POLICY), "--model", "longitudinal"],
     f"expected a longitudinal policy file with --model longitudinal, got {PITCH_POLICY} (a pitch policy"),
    (["--compare", str(PITCH_POLICY), str(LONG_POLICY)],
     f"expected policy files of one model, got {PITCH_POLICY} (pitch), {LONG_POLICY} (longitudinal)"),
])
def test_eval_refuses_a_policy_of_another_model_in_one_line(capsys, args, says):
    rc, _, err = _eval(capsys, *args, "--no-plot")
    assert rc == 2 and says in err and err.count("\n") == 1, err


def test_eval_of_a_pitch_policy_without_model_is_the_pitch_model(capsys):
    from rlpilot.evaluate.cli import resolve_model
    from argparse import Namespace

    assert resolve_model(Namespace(model=None, controller=str(PITCH_POLICY), compare=None)) == "pitch"
    assert resolve_model(Namespace(model=None, controller="lqr", compare=None)) == "pitch"
    assert resolve_model(Namespace(model="longitudinal", controller="lqr", compare=None)) == "longitudinal"


# -- the task defaults are the shipped policies' -----------------------------------------------

def _plain(d):
    return json.loads(json.dumps(d, default=list))


def test_the_pitch_envs_default_task_is_the_shipped_policys():
    from rlpilot.rl.env import AircraftEnv

    PitchEnv = partial(AircraftEnv, "pitch")

    assert _plain(PitchEnv().task.to_dict()) == _plain(load_policy(PITCH_POLICY).meta["task"])


def test_the_longitudinal_envs_default_goal_range_is_the_shipped_policys_and_only_the_listed_fields_differ():
    from rlpilot.models.longitudinal.learning import TASK_PRESETS as LONG_TASK_PRESETS
    from rlpilot.models.longitudinal.learning import TRAIN_ONLY_FIELDS
    from rlpilot.rl.env import AircraftEnv

    LongitudinalEnv = partial(AircraftEnv, "longitudinal")

    shipped = load_policy(LONG_POLICY).meta
    env = LongitudinalEnv()
    assert shipped["train"]["task"] == "train" and not shipped["train"]["env_kwargs"]
    assert list(env.task.goal_range_deg) == shipped["task"]["goal_range_deg"] == [-8.0, 8.0]
    default, train = env.task, LONG_TASK_PRESETS["train"]
    differ = {f.name for f in dataclasses.fields(default) if getattr(default, f.name) != getattr(train, f.name)}
    assert differ == set(TRAIN_ONLY_FIELDS)  # what the longitudinal learning layer says, and why


# -- the optuna-dashboard command tune prints ---------------------------------------------------

def test_tune_prints_the_storage_url_with_the_driver_it_opens():
    import importlib.util

    from rlpilot.rl.tune import dashboard_command, storage_url

    url = "postgresql://rl:pw@127.0.0.1:5432/study"
    line = dashboard_command(url)
    assert line == f"optuna-dashboard {storage_url(url)}"  # the URL open_storage opens
    if importlib.util.find_spec("psycopg") is None:  # the pinned SQLAlchemy would ask for psycopg 3
        assert line == "optuna-dashboard postgresql+psycopg2://rl:pw@127.0.0.1:5432/study"
    assert dashboard_command("sqlite:///runs/tune.db") == "optuna-dashboard sqlite:///runs/tune.db"
    assert dashboard_command("postgresql+psycopg2://rl@h/db") == "optuna-dashboard postgresql+psycopg2://rl@h/db"
