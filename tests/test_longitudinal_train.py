"""rlpilot train --model longitudinal with a tiny budget: the preset, the exported policy file
(model, both limits blocks, layout, the command), its round trip, its refusal where a pitch
policy is expected, the same commands as the env's, and a flight in rlpilot eval."""

from __future__ import annotations

import json
import math
from functools import partial

import numpy as np
import pytest

from rlpilot.autopilot.controllers import Measurement
from rlpilot.autopilot.policy_file import LongPolicyController, load_long_policy
from rlpilot.autopilot.policy_file import PolicyFileError, load_policy, save_policy
from rlpilot.models.longitudinal.learning import TRAIN_PRESETS as LONG_TRAIN_PRESETS
from rlpilot.models.pitch.learning import TRAIN_PRESETS
from rlpilot.rl.train_config import get_train_config


def get_long_train_config(preset, algo, **kw):
    return get_train_config(preset, algo, "longitudinal", **kw)


def cli(capsys, *args):
    from rlpilot.cli import main

    try:
        rc = main(list(args))
    except SystemExit as exc:
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


pytestmark = pytest.mark.slow  # a real (tiny) training run: `make test-all`


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One tiny run through the CLI (3000 steps: learning starts at 2000)."""
    import sys

    from rlpilot.cli import main

    d = tmp_path_factory.mktemp("long_train")
    out = d / "long.safetensors"
    argv = ["train", "--model", "longitudinal", "--algo", "ddpg", "--timesteps", "3000",
            "--eval-every", "1500", "--n-envs", "4", "--out", str(out), "--run-dir", str(d / "run"),
            "--no-progress"]
    old = sys.argv
    sys.argv = ["rlpilot", *argv]
    try:
        assert main(argv) == 0
    finally:
        sys.argv = old
    return out, d / "run"


def test_the_preset_is_data_and_the_pitch_presets_are_untouched():
    cfg = get_long_train_config("default", "ddpg")
    assert cfg.task == "train" and cfg.caps_lambda_t == cfg.caps_lambda_s == 0.5 and cfg.gamma == 0.98
    from rlpilot.models.longitudinal.learning import get_task as get_long_task
    from rlpilot.models.longitudinal.rewards import REWARD_PRESETS as LONG_REWARD_PRESETS

    blocks = {b for b, _, _ in LONG_REWARD_PRESETS[get_long_task(cfg.task).reward].terms}
    assert {"v_sat", "v_progress", "inside", "v_inside"} <= blocks and "abs_v_err" not in blocks
    pitch = TRAIN_PRESETS[("default", "ddpg")]
    assert pitch.task == "default" and pitch.timesteps == 200_000 and pitch.eval_every == 1_000
    assert set(LONG_TRAIN_PRESETS) == {("default", a) for a in ("ddpg", "td3", "sac", "ppo", "a2c")}
    with pytest.raises(ValueError, match="expected --preset in default for --model longitudinal"):
        get_long_train_config("seed", "ddpg")


def test_the_seed_preset_is_refused_for_longitudinal_with_one_line(capsys, tmp_path):
    rc, _, err = cli(capsys, "train", "--model", "longitudinal", "--preset", "seed", "--out", str(tmp_path / "x.safetensors"))
    assert rc == 2 and "expected --preset in default for --model longitudinal" in err and err.count("\n") == 1


def test_tiny_run_exports_a_longitudinal_policy_file(trained):
    out, run = trained
    pol = load_policy(out)
    m = pol.meta
    assert m["model"] == "longitudinal" and m["algo"] == "ddpg" and m["preset"] == "default"
    assert m["observation"]["layout"] == "long_est" and m["observation"]["dist_tau_s"] == 0.08
    assert m["task"]["goal_range_deg"] == [-8.0, 8.0]
    assert m["action"] == {"mode": "rate", "limit_deg": 15.0, "rate_limit_deg_s": 60.0, "dt_s": 0.02}
    assert m["throttle"] == {"low": 0.0, "high": 1.0, "rate_limit_per_s": 0.5, "dt_s": 0.02}
    assert m["command"].startswith("rlpilot train --model longitudinal --algo ddpg --timesteps 3000")
    assert m["train"]["task"] == "train" and m["timesteps"] >= 1500
    assert set(m["eval"]) >= {"theta_settle_s", "theta_sse_deg", "speed_settle_vs_limit", "throttle_tv_per_s"}
    assert m["bar"]["ok"] is False  # 3000 steps do not fly
    assert [w.shape for w, _ in pol.weights] == [(64, 9), (64, 64), (2, 64)]
    rep = json.loads((run / "report.json").read_text())
    assert rep["model"] == "longitudinal" and rep["timesteps"] >= 3000


def test_the_file_round_trips_and_a_pitch_expectation_refuses_it(trained, tmp_path):
    out, _ = trained
    pol = load_long_policy(out)
    again = tmp_path / "again.safetensors"
    meta = {k: v for k, v in pol.meta.items() if k not in ("layers", "output")}
    assert save_policy(again, pol.weights, pol.activations, pol.output, meta) == pol.sha256
    back = load_long_policy(again)
    obs = np.random.default_rng(0).uniform(-2, 2, (32, 9)).astype(np.float32)
    np.testing.assert_array_equal(back.act(obs), pol.act(obs))
    with pytest.raises(PolicyFileError) as e:
        load_policy(out, expect_model="pitch")
    assert str(e.value) == f"{out}: expected a pitch policy, got a longitudinal policy"


def test_the_controller_commands_what_the_env_commands(trained):
    from rlpilot.rl.env import AircraftEnv

    LongitudinalEnv = partial(AircraftEnv, "longitudinal")

    out, _ = trained
    pol = load_long_policy(out)
    from rlpilot.rl.task_options import task_of

    o = pol.meta["observation"]  # the env observes as the policy was trained to
    env = LongitudinalEnv(task_of("longitudinal", "default_nominal",
                                  {"observation": {"layout": o["layout"], "dist_tau_s": o["dist_tau_s"]}}))
    assert env.task.observation.to_dict() == o
    obs, info = env.reset(seed=0, options={"theta_goal_deg": 2.0, "v_goal_m_s": 52.0, "v0_m_s": 50.0})
    ctl = LongPolicyController(pol)
    prev = (info["elevator_cmd_rad"], info["throttle_cmd"])
    for _ in range(60):
        a = pol.act(obs)
        m = Measurement(info["theta_rad"], info["q_rad_s"], info["theta_goal_rad"], info["airspeed_m_s"],
                        info["alpha_rad"], info["v_goal_m_s"])
        de, thr = ctl.command(m, prev)
        obs, _, term, _, info = env.step(a)
        assert (info["elevator_cmd_rad"], info["throttle_cmd"]) == pytest.approx((de, thr), abs=1e-9)
        prev = (info["elevator_cmd_rad"], info["throttle_cmd"])
        if term:
            break


def test_eval_flies_the_policy_beside_the_baselines(trained, capsys):
    out, _ = trained
    rc, text, err = cli(capsys, "eval", "--model", "longitudinal", "--compare", "lqr", str(out),
                        "--scenario", "airspeed", "--no-plot", "--json")
    assert rc == 0, err
    obj = json.loads(text.strip().splitlines()[-1])
    assert obj["controllers"] == ["lqr", "long"]
    assert set(obj["scenarios"]["airspeed"]) == {"lqr", "long"}
    rc, text, _ = cli(capsys, "eval", "--model", "longitudinal", "-c", str(out), "--scenario", "nominal", "--no-plot")
    assert rc == 0 and "longitudinal policy bar (nominal, issue 12): not met" in text


def test_eval_refuses_a_pitch_policy_for_the_longitudinal_model(capsys):
    from rlpilot.autopilot.policy_file import shipped_policy

    rc, _, err = cli(capsys, "eval", "--model", "longitudinal", "-c", str(shipped_policy()), "--no-plot")
    assert rc == 2 and "expected a longitudinal policy file with --model longitudinal" in err \
        and "(a pitch policy: leave --model out" in err and err.count("\n") == 1


def test_the_policy_bar_grades_the_baselines():
    from rlpilot.models.longitudinal.bar import check, score
    from support import run_long

    c = check(run_long("lqr", "nominal", keep_traces=False))
    # the LQR is its own travel reference and holds the holdable range, but trades pitch
    # for airspeed beyond it (+8°: SSE 0.066°)
    assert c["elevator_tv_deg_s"]["ok"] and c["throttle_tv_per_s"]["ok"] and c["v_dev_max_m_s"]["ok"]
    assert not c["theta_sse_deg"]["ok"] and not c["ok"] and "theta_sse_deg" in c["text"]
    assert 0 < score(c) < 1 and math.isfinite(score(c))


def test_the_training_log_line_says_how_many_off_nominal_cases_are_within():
    from rlpilot.models.longitudinal.learning import show as show_long

    worst = {"theta_settle_s": 0.92, "theta_sse_deg": 0.049}
    line = show_long({"summary": {"worst": worst}, "off_nominal_within": "16 of 25"})
    assert line.startswith("settle 0.92 s") and "SSE 0.049 deg" in line and "|dV| - m/s" in line
    assert line.endswith(", off-nominal cases within 16 of 25")
    assert "off-nominal" not in show_long({"summary": {"worst": worst}, "off_nominal_within": None})
