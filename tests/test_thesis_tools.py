"""The ideal elevator (the thesis' own conditions) and the two tools that train and
tabulate: tools/reproduce_thesis.py and tools/compare_algos.py, end to end on tiny budgets."""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from rlpilot.autopilot.policy_file import PolicyFileError, load_policy, save_policy
from rlpilot.autopilot.policy_meta import MetaError, check_task
from rlpilot.models.pitch.learning import TASK_PRESETS, get_task
from rlpilot.models.pitch.learning import Task as TaskConfig
from rlpilot.rl.env import AircraftEnv
from rlpilot.rl.export import policy_meta
from rlpilot.rl.vec_env import AircraftVecEnv
from rlpilot.sim.actuator import IDEAL_RATE_LIMIT_DEG_S, with_servo
from rlpilot.sim.aircraft import default_config

PitchEnv, PitchVecEnv = partial(AircraftEnv, "pitch"), partial(AircraftVecEnv, "pitch")

ROOT = Path(__file__).resolve().parent.parent
TOOLS = ROOT / "tools"
RAD = math.pi / 180


# -- the ideal servo -----------------------------------------------------------------------

@pytest.mark.parametrize("task, first_frame_deg", [("seed_ideal", 15.0), ("seed", 60.0 * 0.02)])
def test_the_ideal_elevator_jumps_in_one_frame_where_the_real_one_is_rate_limited(task, first_frame_deg):
    env = PitchEnv(task)
    _, info = env.reset(seed=0, options={"theta_goal_deg": 2.0, "theta_deg": 0.0})
    trim = info["elevator_rad"]
    _, _, _, _, info = env.step(np.array([1.0], dtype=np.float32))  # full deflection, +15°
    moved = (info["elevator_rad"] - trim) / RAD
    if task == "seed_ideal":
        assert info["elevator_rad"] / RAD == pytest.approx(first_frame_deg, abs=1e-9)
        _, _, _, _, info = env.step(np.array([-1.0], dtype=np.float32))  # and back: -30° in one frame
        assert info["elevator_rad"] / RAD == pytest.approx(-15.0, abs=1e-9)
    else:
        assert moved == pytest.approx(first_frame_deg, abs=1e-9)


def test_ideal_servo_scalar_and_batched_envs_agree():
    task = get_task("seed_ideal")
    env = PitchEnv(task)
    v = PitchVecEnv(3, task, seed=0)
    v.reset()
    env.reset(seed=0, options={"theta_goal_deg": 3.0, "theta_deg": -1.0})
    v.goal[1] = env.goal
    v.plant.theta[1], v.plant.q[1], v.plant.elevator[1] = env.plant.theta, env.plant.q, env.plant.elevator
    v.cmd[1], v.step_sign[1], v.step_size[1] = env.cmd, env.step_sign, env.step_size
    rng = np.random.default_rng(4)
    big_moves = 0
    for _ in range(60):
        a = float(np.float32(rng.uniform(-1, 1)))
        e_prev = env.plant.elevator
        o1, r1, *_ = env.step(np.array([a], dtype=np.float32))
        ob, rb, _, _ = v.step(np.array([[0.3], [a], [-0.3]]))
        assert v.plant.theta[1] == env.plant.theta and v.plant.elevator[1] == env.plant.elevator
        np.testing.assert_allclose(ob[1], o1, rtol=1e-6, atol=1e-6)
        assert rb[1] == pytest.approx(r1, rel=1e-6, abs=1e-6)
        assert env.plant.elevator == pytest.approx(a * 15 * RAD, abs=1e-12)  # the command, at once
        big_moves += abs(env.plant.elevator - e_prev) > 1.2 * RAD  # beyond the real servo's frame
    assert big_moves > 20


def test_the_ideal_servo_is_part_of_the_task_and_needs_the_deflection_action():
    ideal, seed = TASK_PRESETS["seed_ideal"], TASK_PRESETS["seed"]
    assert ideal == seed.replace(servo="ideal") and seed.servo == "real"
    assert TaskConfig.from_dict(ideal.to_dict()) == ideal and ideal.to_dict()["servo"] == "ideal"
    d = ideal.to_dict()
    del d["servo"]  # a task written before the option: the real servo
    assert TaskConfig.from_dict(d) == seed
    with pytest.raises(ValueError, match="expected action_mode 'deflection' and lag_s_range"):
        TASK_PRESETS["default"].replace(servo="ideal")
    with pytest.raises(ValueError, match="expected servo in"):
        seed.replace(servo="perfect")
    cfg = with_servo(default_config(), "ideal")
    assert cfg.actuator.rate_limit_deg_s == IDEAL_RATE_LIMIT_DEG_S and cfg.actuator.lag_s == 0.0
    assert cfg.actuator.limit_deg == 15.0 and with_servo(default_config(), "real") is default_config()


def _ideal_policy(path: Path, servo: str = "ideal") -> Path:
    task = get_task("seed_ideal" if servo == "ideal" else "seed")
    meta = policy_meta(task, "ddpg", "seed", (15.0, 60.0, 0.02), {"command": "test"})  # what train.py writes
    rng = np.random.default_rng(0)
    w = [(rng.normal(size=(16, 3)) * 0.5, rng.normal(size=16)), (rng.normal(size=(1, 16)) * 2, np.zeros(1))]
    save_policy(path, w, ["relu", "none"], "tanh", meta)
    return path


def test_an_ideal_servo_policy_records_it_and_flies_without_a_rate_limit(tmp_path):
    pol = load_policy(_ideal_policy(tmp_path / "ideal.safetensors"))
    assert pol.servo == "ideal" and pol.meta["task"]["servo"] == "ideal"
    assert pol.limits.rate_limit_rad_s == pytest.approx(IDEAL_RATE_LIMIT_DEG_S * RAD)
    assert load_policy(_ideal_policy(tmp_path / "real.safetensors", "real")).limits.rate_limit_rad_s == pytest.approx(60 * RAD)
    with pytest.raises(MetaError, match=r"meta task.servo: expected one of real, ideal, got str 'perfect'"):
        check_task({"servo": "perfect"})


def test_the_autopilot_refuses_an_ideal_servo_policy_with_one_line(tmp_path):
    from rlpilot.autopilot.limits import ElevatorLimits
    from rlpilot.autopilot.service import load_flyable_policy
    from rlpilot.errors import CliError

    path = _ideal_policy(tmp_path / "ideal.safetensors")
    with pytest.raises(CliError) as e:
        load_flyable_policy(path, default_config())
    msg = str(e.value)
    assert "\n" not in msg and "elevator limits mismatch: autopilot has ±15°, 60°/s, dt 0.02 s; policy has ±15°, " \
        "no rate limit, dt 0.02 s (trained on the ideal elevator" in msg
    with pytest.raises(PolicyFileError):
        load_policy(path, expect_limits=ElevatorLimits.from_config(default_config()))
    # on an aircraft whose servo is the ideal one it flies
    assert load_flyable_policy(path, with_servo(default_config(), "ideal")).policy.servo == "ideal"
    assert load_flyable_policy(_ideal_policy(tmp_path / "real.safetensors", "real"), default_config())


def _eval(capsys, *args):
    from rlpilot.cli import main

    rc = main(["eval", "--no-plot", "--json", *args])
    out = capsys.readouterr().out
    assert rc == 0, out
    return json.loads(out)


def test_eval_flies_a_policy_on_its_own_servo_unless_told(tmp_path, capsys):
    path = str(_ideal_policy(tmp_path / "ideal.safetensors"))
    own = _eval(capsys, "-c", path)
    real = _eval(capsys, "-c", path, "--servo", "real")
    lqr_ideal = _eval(capsys, "-c", "lqr", "--servo", "ideal")
    assert own["servo"] == {"ideal@ideal": "ideal"} and real["servo"] == {"ideal": "real"}
    rate = lambda p, label: p["scenarios"]["nominal"][label]["worst"]["max_elevator_rate_deg_s"]  # noqa: E731
    assert rate(own, "ideal@ideal") > 100.0  # a random actor's bang-bang, unlimited
    assert rate(real, "ideal") <= 60.0 + 1e-6
    assert lqr_ideal["servo"] == {"lqr": "ideal"}


# -- the tools -----------------------------------------------------------------------------

def _tool(name, *args, timeout=600):
    p = subprocess.run([sys.executable, str(TOOLS / name), *args], capture_output=True, text=True, cwd=ROOT,
                       timeout=timeout)
    assert p.returncode == 0, p.stdout + p.stderr
    return p.stdout


def _md_rows(path: Path) -> list[list[str]]:
    lines = [ln for ln in path.read_text().splitlines() if ln.startswith("| ")]
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in lines[1:]]


@pytest.mark.slow  # training: `make test-all`
def test_reproduce_thesis_trains_tabulates_and_tabulates_again_from_the_runs(tmp_path):
    runs, md = tmp_path / "runs", tmp_path / "thesis.md"
    out = _tool("reproduce_thesis.py", "--algos", "ddpg,a2c", "--seeds", "0", "--servo", "ideal",
                "--timesteps", "600", "--runs", str(runs), "--md", str(md))
    assert out.count("train ") == 2
    rows = _md_rows(md)
    assert [r[:3] for r in rows] == [["ddpg", "ideal", "ideal"], ["ddpg", "ideal", "real"], ["a2c", "ideal", "ideal"],
                                     ["a2c", "ideal", "real"], ["thesis: DDPG (§5.4, §6.1)", "ideal", "ideal"]]
    assert all(r[3] == "1" and r[-1] in ("0 of 1", "1 of 1") for r in rows[:4])
    pol = load_policy(runs / "ideal" / "ddpg_s0" / "policy.safetensors")
    assert pol.servo == "ideal" and pol.meta["preset"] == "seed" and pol.meta["timesteps"] == 600
    # the file names the limits it trained behind, and training ranked it on the ideal servo
    assert pol.meta["action"]["rate_limit_deg_s"] == IDEAL_RATE_LIMIT_DEG_S
    from rlpilot.autopilot.policy_file import PolicyController
    from rlpilot.evaluate import run_scenario, summarise

    flown = {sv: summarise(run_scenario(PolicyController(pol), "nominal", with_servo(default_config(), sv),
                                        keep_traces=False))["worst"] for sv in ("ideal", "real")}
    assert pol.meta["eval"]["elevator_tv_deg_s"] == pytest.approx(flown["ideal"]["elevator_tv_deg_s"], rel=1e-9)
    assert flown["real"]["elevator_tv_deg_s"] != pytest.approx(flown["ideal"]["elevator_tv_deg_s"], rel=1e-3)
    first = md.read_text()
    md.unlink()
    logs = {p: p.stat().st_mtime_ns for p in runs.rglob("train.log")}
    again = _tool("reproduce_thesis.py", "--algos", "ddpg,a2c", "--seeds", "0", "--servo", "ideal",
                  "--runs", str(runs), "--md", str(md), "--from-runs")
    assert "train " not in again and md.read_text() == first
    assert {p: p.stat().st_mtime_ns for p in runs.rglob("train.log")} == logs


@pytest.mark.slow  # training: `make test-all`
def test_compare_algos_draws_the_learning_curves_and_the_final_table(tmp_path):
    runs, png = tmp_path / "runs", tmp_path / "algos.png"
    _tool("compare_algos.py", "--algos", "ddpg,ppo", "--seeds", "0", "--timesteps", "600", "--eval-every", "200",
          "--runs", str(runs), "--out", str(png))
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and 20_000 < len(data) < 2_000_000
    w, h = struct.unpack(">II", data[16:24])
    assert (w, h) == (1200, 800)
    rows = _md_rows(png.with_suffix(".md"))
    assert [r[0] for r in rows] == ["ddpg", "ppo"] and all(r[1] == "1" for r in rows)
    from rlpilot.models.pitch.scenarios import get_scenario

    off = sum(len(get_scenario(sc).cases) for sc in ("perturbed", "gusty"))
    assert rows[0][2] == "600" and int(rows[1][2]) >= 600 and rows[0][-1].endswith(f"of {off}")
    sys.path.insert(0, str(TOOLS))
    try:
        from train_runs import read_evals
    finally:
        sys.path.remove(str(TOOLS))
    for algo, n_envs in (("ddpg", 8), ("ppo", 16)):  # evaluations every 200 steps, also for PPO
        steps = [e["step"] for e in read_evals(runs / f"{algo}_s0")]
        assert len(steps) >= 3 and all(k * 200 <= s < k * 200 + n_envs for k, s in enumerate(steps[:3], 1))
    first = png.with_suffix(".md").read_text()
    png.unlink()
    again = _tool("compare_algos.py", "--algos", "ddpg,ppo", "--seeds", "0", "--timesteps", "600",
                  "--runs", str(runs), "--out", str(png), "--from-runs")
    assert "train " not in again and png.is_file() and png.with_suffix(".md").read_text() == first


def test_without_env_kwargs_a_run_trains_its_task_preset_through_train():
    sys.path.insert(0, str(TOOLS))
    try:
        from train_runs import Run
    finally:
        sys.path.remove(str(TOOLS))
    r = Run("sac", 2, Path("/tmp/x"), preset="seed", timesteps=900, env_kwargs={"servo": "ideal"}, task="seed_ideal")
    cli = r.command(with_env_kwargs=True)
    assert cli[1:4] == ["-m", "rlpilot", "train"] and cli[-2:] == ["--env-kwargs", "servo=ideal"]
    code = r.command(with_env_kwargs=False)[-1]
    compile(code, "worker", "exec")
    assert "get_train_config('seed', 'sac', **{'task': 'seed_ideal', 'seed': 2, 'timesteps': 900" in code
