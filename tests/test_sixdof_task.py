"""The 6-DOF model's task (``rlpilot/Attitude-v0``, rlpilot/models/sixdof/learning.py), its
cascaded PID (pid.py), Bøhn et al.'s protocol on a small fixed subset (bohn.py; the
100-episode sets are ``python tools/bohn_eval.py``) and the env vectorised in processes
(vector.py)."""

from __future__ import annotations

import math
import multiprocessing

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlpilot.rl  # noqa: F401  (registers the env ids)
from rlpilot import models
from rlpilot.models.sixdof import bohn
from rlpilot.models.sixdof.pid import CascadedPid, gains_for
from rlpilot.models.sixdof.vector import env_factory, make_vec_env
from rlpilot.rl.env import AircraftEnv

pytest.importorskip("jsbsim")
AIRCRAFT = ("seed", "jsbsim:c172p")


@pytest.mark.parametrize("aircraft", AIRCRAFT)
def test_the_attitude_env_passes_check_env(aircraft):
    env = gymnasium.make("rlpilot/Attitude-v0", **({} if aircraft == "seed" else {"aircraft": aircraft}))
    check_env(env.unwrapped)
    assert env.action_space.shape == (4,) and env.observation_space.shape == (21,)
    assert env.unwrapped.aircraft_name == aircraft


def test_the_model_is_registered_with_the_layers_it_has():
    m = models.get("6dof")
    assert m.env_id == "rlpilot/Attitude-v0" and m.layers == ("physics", "learning", "evaluation", "flight")
    assert models.by_env_id("rlpilot/Attitude-v0") is m


def test_episodes_draw_goals_starts_turbulence_and_a_goal_change():
    env = AircraftEnv(model="6dof", task="default")
    seen = set()
    for seed in range(6):
        env.reset(seed=seed)
        ep = env._ep
        assert abs(env.phi_goal) <= math.radians(60) and abs(env.goal) <= math.radians(10)
        assert env.v_range[0] <= env.v_goal <= env.v_range[1]
        assert 0.9 <= ep.mass_scale <= 1.1 and 0 <= ep.lag_s <= 0.05
        seen.add(ep.turbulence)
        if ep.change_step > 0:
            g = (env.phi_goal2, env.goal2, env.v_goal2)
            for _ in range(ep.change_step):
                env.step(np.zeros(4, np.float32))
            assert (env.phi_goal, env.goal, env.v_goal) == g
    assert len(seen) > 1


def test_an_exact_case_and_the_terminal_conditions():
    env = AircraftEnv(model="6dof", aircraft="jsbsim:c172p")
    env.reset(seed=0, options={"phi_goal_deg": 30.0, "theta_goal_deg": 2.0, "v_goal_m_s": 45.0, "v0_m_s": 45.0,
                               "phi0_deg": 0.0, "theta0_deg": 0.0})
    assert env._ep.turbulence == "none" and abs(env.s["phi"]) < 1e-3 and abs(env.s["airspeed_m_s"] - 45) < 0.1
    ended = False
    for _ in range(500):  # full right aileron and up elevator: over the roll or pitch limit
        _, r, ended, _, _ = env.step(np.array([1.0, -1.0, 1.0, 0.0], np.float32))
        if ended:
            break
    assert ended and r < -40
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"bank": 1})
    with pytest.raises(ValueError, match="expected aircraft 'seed' or 'jsbsim:NAME'"):
        AircraftEnv(model="6dof", aircraft="c172p")


def test_the_batched_env_refuses_in_one_line():
    from rlpilot.rl.vec_env import AircraftVecEnv

    with pytest.raises(ValueError) as e:
        AircraftVecEnv("6dof", 2)
    assert "\n" not in str(e.value) and "one aircraft per FGFDMExec" in str(e.value)


@pytest.mark.parametrize("aircraft", AIRCRAFT)
def test_the_pid_holds_a_coordinated_45_deg_bank(aircraft):
    env = bohn.make_env(aircraft, "none")
    env.reset(seed=0, options={"phi_goal_deg": 45.0, "theta_goal_deg": 3.0, "v_goal_m_s": env.v_mid,
                               "v0_m_s": env.v_mid, "phi0_deg": -20.0, "theta0_deg": 0.0})
    ctl = CascadedPid(gains_for(aircraft), env.dt)
    ctl.reset(env.plant.plant.positions)
    for _ in range(500):  # 10 s
        a, e, t, r = ctl.command(env.s, (env.phi_goal, env.goal, env.v_goal))
        _, _, ended, _, _ = env.step(np.array([a, e, 2 * t - 1, r], np.float32))
        assert not ended
    s = env.s
    assert abs(math.degrees(s["phi"]) - 45) < 1.5 and abs(math.degrees(s["theta"]) - 3) < 1
    assert abs(s["airspeed_m_s"] - env.v_mid) < 2 and abs(math.degrees(s["beta"])) < 2


def test_the_protocol_converts_pyflys_steps():
    assert (bohn.SUCCESS_STEPS, bohn.MAX_STEPS) == (50, 750)  # 1 s and 15 s at 0.02 s


@pytest.mark.parametrize("aircraft", AIRCRAFT)
def test_the_protocol_on_five_episodes_per_level(aircraft):
    rows = [bohn.evaluate(aircraft, level, 5) for level in bohn.LEVELS]
    for r in rows:
        assert r["attitude success %"] >= (80 if r["turbulence"] == "severe" else 100), r
        assert r["success %"] <= r["attitude success %"]
        fails = round(r["episodes"] * (100 - r["success %"]) / 100)
        assert r["ended by the env"] <= (1 if r["turbulence"] == "severe" else 0)  # a gust past the stall α
        assert r["failed at a throttle stop"] <= fails
    assert rows[0]["success %"] >= 60 and rows[0]["pitch overshoot %"] < 30
    text = bohn.table(rows)
    assert "| Bøhn et al. (PyFly, X8) | PID | severe |" in text and text.count("\n") == len(rows) + 5


def test_the_seed_varies_its_mass_inertia_and_aero_groups():
    from rlpilot.models.sixdof.episode import AERO_GROUPS, seed_config
    from rlpilot.sim.aircraft import default_config

    cfg = default_config()
    part = {"mass_scale": 1.1, "inertia_scale": 0.9, **{f"aero_{g}_scale": 1.2 for g in AERO_GROUPS}}
    v = seed_config(cfg, part)
    assert v.airframe.mass_kg == pytest.approx(770.0) and v.airframe.ixz_kg_m2 == pytest.approx(0.9 * 1144.0)
    assert v.lateral.cl_p == pytest.approx(1.2 * cfg.lateral.cl_p) and v.aero.cm_de == pytest.approx(1.2 * cfg.aero.cm_de)
    assert seed_config(cfg, {}) is cfg
    env = AircraftEnv(model="6dof", task="default")
    seen = set()
    for seed in range(4):
        env.reset(seed=seed)
        fdm = env.plant.plant.fdm
        seen.add((round(fdm["inertia/mass-slugs"], 6), round(fdm["inertia/ixx-slugs_ft2"], 6)))
        assert abs(env._ep.aero_damping_scale - 1) <= 0.3 and env._ep.aero_damping_scale != 1.0
    assert len(seen) == 4


def _vec_run(seed: int) -> np.ndarray:
    """Observations of a 2-worker vector env over a seeded reset and 20 random steps."""
    envs = make_vec_env(2)
    try:
        obs, _ = envs.reset(seed=seed)
        assert obs.shape == (2, 21) and obs.dtype == np.float32
        rng, out = np.random.default_rng(seed), [obs]
        for _ in range(20):
            obs, r, term, trunc, _ = envs.step(rng.uniform(-1, 1, (2, 4)).astype(np.float32))
            assert obs.shape == (2, 21) and r.shape == term.shape == trunc.shape == (2,)
            out.append(obs)
        return np.stack(out)
    finally:
        envs.close()


def test_the_vectorised_env_steps_in_processes_reproducibly():
    before = set(multiprocessing.active_children())
    a, b = _vec_run(5), _vec_run(5)
    assert set(multiprocessing.active_children()) <= before  # closed: no worker left
    assert a.shape == (21, 2, 21) and np.array_equal(a, b)
    assert not np.allclose(a[:, 0], a[:, 1])  # worker i is seeded with 5 + i
    f = env_factory(seed=3)
    assert np.array_equal(f().reset()[0], f().reset()[0])  # the factory's seed: reproducible resets
    with pytest.raises(ValueError) as e:
        make_vec_env(0)
    assert str(e.value) == "expected n >= 1 workers, got 0"
