"""6-DOF policy files: what ``rlpilot train --model 6dof`` writes (training.py), loaded and
flown by ``rlpilot eval`` (policy.py), checked like every policy file (policy_meta.py), and
refused in one line where no flight layer flies them yet. The fast tests build a file from
random weights with the meta training writes; the tiny real training run is ``slow``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rlpilot import models
from rlpilot.autopilot.policy_file import PolicyFileError, load_policy, save_policy
from rlpilot.cli import main as cli_main
from rlpilot.models.sixdof import learning
from rlpilot.rl.env import AircraftEnv
from rlpilot.rl.export import train_meta
from rlpilot.rl.task_options import task_of
from rlpilot.rl.train import get_train_config

pytest.importorskip("jsbsim")


def _file(tmp_path, meta_change=None, out_dim=4, name="p.safetensors", preset="default"):
    m = models.get("6dof")
    cfg = get_train_config(preset, "td3", "6dof")
    task = task_of(m, cfg.task, cfg.env_kwargs)
    meta = train_meta(m, task, cfg, learning.aircraft_for(task, None).cfg, "test")
    if meta_change:
        meta_change(meta)
    rng = np.random.default_rng(0)
    w = [(rng.normal(0, 0.1, (16, 21)), np.zeros(16)), (rng.normal(0, 0.1, (out_dim, 16)), np.zeros(out_dim))]
    path = tmp_path / name
    save_policy(path, [(a.astype(np.float32), b.astype(np.float32)) for a, b in w], ["relu", "none"], "tanh", meta)
    return path


@pytest.mark.parametrize("preset", ["default", "coordinated"])
def test_a_6dof_policy_file_round_trips_and_flies_like_the_env(tmp_path, preset):
    """Frame by frame, the flight computer's controller commands what the env flies: the
    observation's memory and, with the turn coordinator, the rudder."""
    from rlpilot.models.sixdof.policy import load

    path = _file(tmp_path, preset=preset)
    pol = load_policy(path, expect_model="6dof")
    assert pol.meta["model"] == "6dof" and pol.meta["aircraft"] == "seed" and pol.meta["v_range_m_s"] == [42.0, 60.0]
    ctl = load(path)
    coordinated = preset == "coordinated"
    assert pol.meta["rudder"] == ("coordinator" if coordinated else "policy")
    env = AircraftEnv(model="6dof", task="default_nominal", rudder=pol.meta["rudder"])
    obs, _ = env.reset(seed=3)
    ctl.reset(env.plant.plant.positions)
    goals = (env.phi_goal, env.goal, env.v_goal)
    rudders = []
    for k in range(60):  # the integrals and the previous action, frame by frame, as the env keeps them
        a = pol.act(obs)
        cmd = ctl.command(dict(env.s), goals)
        obs, *_ = env.step(a)
        flown = env.observer.prev
        assert cmd == pytest.approx((a[0], a[1], 0.5 * (a[2] + 1), flown[3] if coordinated else a[3]), abs=1e-6), k
        rudders.append(flown[3] - a[3])
    assert any(abs(x) > 0 for x in ctl.integrals.values)
    assert bool(max(abs(x) for x in rudders) > 1e-3) is coordinated  # the coordinator's rudder, not the action's


@pytest.mark.parametrize("change, msg", [
    (lambda m: m.update(aircraft="c172p"), "meta aircraft: expected 'seed' or 'jsbsim:NAME'"),
    (lambda m: m.update(v_range_m_s=[60, 40]), "meta v_range_m_s: expected [low, high]"),
    (lambda m: m.update(observation={"layout": "default"}), "meta observation: expected"),
])
def test_a_bad_6dof_meta_is_one_line(tmp_path, change, msg):
    path = _file(tmp_path, change)
    with pytest.raises(PolicyFileError) as e:
        load_policy(path)
    assert msg in str(e.value) and "\n" not in str(e.value)


def test_a_wrong_action_size_is_refused(tmp_path):
    with pytest.raises(PolicyFileError, match="expected a 4-dimensional action"):
        load_policy(_file(tmp_path, out_dim=2))


def test_eval_flies_the_file_and_the_autopilot_takes_it_as_a_6dof_policy(tmp_path, capsys):
    path = _file(tmp_path)
    assert cli_main(["eval", "-c", str(path), "--scenario", "nominal", "--json", "--no-plot"]) == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert doc["model"] == "6dof" and doc["controllers"] == ["p"] and doc["scenarios"]["nominal"]["p"]["cases"] == 10
    from rlpilot.autopilot.vehicle import policy_model

    assert policy_model(path).name == "6dof"  # `rlpilot autopilot --policy FILE` flies the 6-DOF model


def test_the_ranking_grades_the_baselines_against_the_bar():
    """The bar is set from part 1's baselines: neither meets it on every figure, and the
    score grades them (0 only when met)."""
    from rlpilot.evaluate.runner import run_scenario
    from rlpilot.models.sixdof import bar, evaluation as ev

    scores = {}
    for name in ("pid", "lqr"):
        s = ev.summarise(run_scenario(name, "nominal", ev.load_aircraft(None), keep_traces=False, model="6dof"))
        c = bar.check(s)
        scores[name] = bar.score(c)
        assert c["ok"] is False and scores[name] > 0.0 and c["ended"]["ok"]
    assert scores["lqr"] < scores["pid"]  # the PID's roll never settles within 1°: 20 s counted


def test_of_two_candidates_that_settle_nothing_the_closer_one_ranks_first():
    from rlpilot.models.sixdof import bar

    def summary(sse: float) -> dict:
        kinds = {k: {"worst": {f"{k} settle s": None, f"{k} sse": sse}} for k in ("roll", "pitch", "airspeed")}
        return {"ended": 0, **kinds, "all": {"worst": {"roll settle s": None, "roll sse": sse,
                                                       "pitch settle s": None, "pitch sse": sse}}}

    near, far, lost = (bar.score(bar.check(summary(x))) for x in (0.6, 3.0, 1e6))
    assert near < far < lost and lost == bar.score(bar.check({"ended": 0}))  # capped: as bad as nothing flown
    settled = summary(0.1)
    settled["pitch"]["worst"]["pitch settle s"] = 1.2
    assert bar.score(bar.check(settled)) < bar.score(bar.check(summary(0.1)))


@pytest.mark.slow
def test_a_tiny_training_run_writes_a_6dof_policy(tmp_path, capsys):
    out = tmp_path / "tiny.safetensors"
    assert cli_main(["train", "--model", "6dof", "--algo", "td3", "--timesteps", "2500", "--eval-every", "2500",
                     "--out", str(out), "--run-dir", str(tmp_path / "run")]) == 0
    assert "wrote" in capsys.readouterr().out
    pol = load_policy(out, expect_model="6dof")
    assert pol.meta["timesteps"] >= 2500 and pol.meta["algo"] == "td3"


def test_the_kinematic_alpha_and_beta_are_the_aerodynamic_ones_in_still_air():
    """What a flight computer computes from GLOBAL_POSITION_INT's NED velocity and the
    attitude is what JSBSim's aerodynamics sees, where there is no wind (a sideslipping turn)."""
    env = AircraftEnv(model="6dof", task="default_nominal")
    env.reset(options={"phi_goal_deg": 40.0, "theta_goal_deg": 3.0, "v_goal_m_s": 55.0, "phi0_deg": 20.0})
    fdm = env.plant.plant.fdm
    for _ in range(40):
        env.step(np.array([0.3, -0.1, 0.2, 0.25], dtype=np.float32))  # rudder: a sideslip
    s = env.s
    ned = [fdm[f"velocities/v-{k}-fps"] * 0.3048 for k in ("north", "east", "down")]
    u, v, w = learning.body_ground_velocity(s["phi"], s["theta"], fdm["attitude/psi-rad"], *ned)
    assert (u, v, w) == pytest.approx((s["ug"], s["vg"], s["wg"]), abs=1e-6)
    alpha, beta = learning.kinematic_alpha_beta(u, v, w)
    assert abs(s["beta"]) > 0.02 and alpha == pytest.approx(s["alpha"], abs=1e-6) and beta == pytest.approx(s["beta"], abs=1e-6)


def test_the_integrals_integrate_inside_their_bands_only_and_clip():
    ints = learning.Integrals(0.02)
    assert ints.step((0.1, 0.01, 1.0)) == [0.0, 0.0, 0.0]  # a flight's first call: nothing to integrate yet
    rad = math.pi / 180
    ints.step((20 * rad, 2 * rad, 5.0))  # roll and airspeed outside their bands (10°, 3 m/s): not integrated
    assert ints.values == pytest.approx([0.0, 0.04, 0.0])
    for _ in range(1000):
        ints.step((-9 * rad, 4 * rad, 2.9))
    assert ints.values == pytest.approx([-20.0, 10.0, 20.0])  # clipped: ±20°·s, ±10°·s, ±20 m/s·s
    assert ints.step((0.0, 0.0, 0.0)) == pytest.approx([-2.0, 2.0, 2.0])  # the observation's scales
