"""rlpilot/Longitudinal-v0 and its batched VecEnv: the Gymnasium contract, determinism,
batched = scalar, the envelope and stall ends, randomisation ranges, both command limits."""

from __future__ import annotations

import math
from functools import partial

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlpilot.rl  # noqa: F401  (registers the envs)
from rlpilot.models.longitudinal.learning import TASK_PRESETS as LONG_TASK_PRESETS
from rlpilot.models.longitudinal.learning import Task as LongTaskConfig
from rlpilot.rl.env import AircraftEnv
from rlpilot.rl.task import sample_episode
from rlpilot.rl.vec_env import AircraftVecEnv

LongitudinalEnv = partial(AircraftEnv, "longitudinal")
LongVecEnv = partial(AircraftVecEnv, "longitudinal")


def sample_long_episode(task, v_range, rng, options=None):
    return sample_episode(task, rng, options, v_range=v_range)


@pytest.mark.parametrize("kw", [{}, {"task": "default_nominal"}, {"action_mode": "deflection"},
                                {"observation": __import__("rlpilot.autopilot.observation", fromlist=["x"])
                                 .LongObservationSpec("long_raw")}])
def test_check_env_passes(kw):
    env = gym.make("rlpilot/Longitudinal-v0", **kw)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs) and env.action_space.shape == (2,)
    assert {"airspeed_m_s", "alpha_rad", "h_m", "throttle", "v_goal_m_s"} <= set(info)


def rollout(seed, steps=150):
    env = LongitudinalEnv("default")  # every random stream on: plant draws, gusts, noise
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(99)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(rng.uniform(-0.3, 0.3, 2))
        out.append(np.append(obs, r))
        if term or trunc:
            obs, _ = env.reset()
    return np.concatenate(out)


def test_same_seed_same_rollout_other_seed_differs():
    a, b, c = rollout(5), rollout(5), rollout(6)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_batched_equals_scalar():
    n = 3
    kw = dict(task="default", noise_prob=0.0, gust_prob=0.0)  # the noise/gust streams differ by design
    ve = LongVecEnv(n, seed=20, **kw)
    envs = [LongitudinalEnv(**kw) for _ in range(n)]
    obs = ve.reset()
    ref = np.stack([e.reset(seed=20 + i)[0] for i, e in enumerate(envs)])
    np.testing.assert_array_equal(obs, ref)
    rng = np.random.default_rng(1)
    for k in range(200):
        a = rng.uniform(-0.2, 0.2, (n, 2)).astype(np.float32)
        obs, r, done, _ = ve.step(a)
        outs = [e.step(a[i]) for i, e in enumerate(envs)]
        if done.any():
            break
        np.testing.assert_allclose(obs, np.stack([o[0] for o in outs]), atol=1e-6)
        np.testing.assert_allclose(r, [o[1] for o in outs], rtol=1e-5, atol=1e-6)
    assert k > 50


def test_vec_env_auto_resets_with_terminal_observation():
    ve = LongVecEnv(4, task="default_nominal", seed=0, episode_steps=5)
    ve.reset()
    for _ in range(5):
        obs, r, done, infos = ve.step(np.zeros((4, 2)))
    assert done.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert all(i["terminal_observation"].shape == (9,) for i in infos)


def test_envelope_and_stall_end_the_episode():
    env = LongitudinalEnv("default_nominal")
    env.reset(seed=0, options={"theta_goal_deg": 0.0, "v_goal_m_s": 50.0, "v0_m_s": 50.0})
    p = env.plant
    v = p.airspeed_m_s
    lim = env.aircraft.envelope.alpha_max_deg
    assert lim == 12.0 and env.alpha_limit == pytest.approx(math.radians(12.0))
    for alpha_deg, theta_deg, ends in ((11.0, 5.0, False), (13.0, 5.0, True), (-13.0, 0.0, True),
                                       (0.0, 10.5, True), (0.0, 9.0, False)):
        env.reset(seed=0, options={"theta_goal_deg": 0.0, "v_goal_m_s": 50.0, "v0_m_s": 50.0})
        a = math.radians(alpha_deg)
        p.u, p.w, p.theta, p.q = v * math.cos(a), v * math.sin(a), math.radians(theta_deg), 0.0
        _, r, term, trunc, _ = env.step(np.zeros(2))
        assert term is ends, (alpha_deg, theta_deg)
        if ends:
            assert r < -env.task.terminal_penalty + 1.0


def test_randomisation_ranges():
    task = LONG_TASK_PRESETS["default"]
    rng = np.random.default_rng(0)
    eps = [sample_long_episode(task, (42.0, 60.0), rng) for _ in range(2000)]
    mass = np.array([e.mass_scale for e in eps])
    thrust = np.array([e.thrust_scale for e in eps])
    aero = np.array([e.aero_scale for e in eps])
    lag = np.array([e.lag_s for e in eps])
    assert 0.9 <= mass.min() < 0.92 and 1.08 < mass.max() <= 1.1
    assert 0.85 <= thrust.min() < 0.87 and 1.13 < thrust.max() <= 1.15
    assert 0.8 - 1e-12 <= aero.min() and aero.max() <= 1.2 + 1e-12 and np.isclose(aero, 0.8).any()
    assert 0.0 <= lag.min() and lag.max() <= 0.05
    goals = np.degrees([e.goal for e in eps])
    vg = np.array([e.v_goal for e in eps])
    assert -8 <= goals.min() < -7.9 and 7.9 < goals.max() <= 8 and 42 <= vg.min() < 42.2 and 59.8 < vg.max() <= 60
    nominal = sample_long_episode(task, (42.0, 60.0), rng, {"theta_goal_deg": 2.0, "v_goal_m_s": 55.0})
    assert (nominal.mass_scale, nominal.thrust_scale, nominal.lag_s, nominal.gust_sigma_m_s) == (1.0, 1.0, 0.0, 0.0)


def test_corner_mass_thrust_puts_corner_plants_at_every_corner():
    task = LONG_TASK_PRESETS["train"].replace(aero_corner_prob=0.6, corner_mass_thrust=True)
    rng = np.random.default_rng(1)
    eps = [sample_long_episode(task, (42.0, 56.0), rng) for _ in range(3000)]
    corner = np.array([np.allclose(np.abs(np.array(e.aero_scale) - 1.0), 0.2) for e in eps])
    mt = np.array([(e.mass_scale, e.thrust_scale) for e in eps])
    assert 0.55 < corner.mean() < 0.65
    # every corner plant at a mass and thrust corner, all four of them drawn
    assert np.allclose(np.abs(mt[corner] - 1.0), (0.1, 0.15))
    assert len({(round(m, 2), round(t, 2)) for m, t in mt[corner]}) == 4
    # the soft, heavy, weak-engine plant of the evaluation's "heavy-weak" comes about 1 in 110
    hw = [c and e.aero_scale == (1.2, 0.8, 0.8, 0.8) and e.mass_scale == 1.1 and e.thrust_scale == 0.85
          for c, e in zip(corner, eps)]
    assert 10 <= sum(hw) <= 50
    # the others draw mass and thrust uniformly, as without the option
    assert not np.allclose(np.abs(mt[~corner] - 1.0), (0.1, 0.15))
    rng = np.random.default_rng(1)
    eps = [sample_long_episode(task.replace(corner_mass_thrust=False), (42.0, 56.0), rng) for _ in range(300)]
    mt = np.array([(e.mass_scale, e.thrust_scale) for e in eps])
    assert not np.isclose(np.abs(mt - 1.0), (0.1, 0.15)).all(axis=1).any()


def test_every_start_is_trimmable_and_commands_respect_both_limits():
    env = LongitudinalEnv("default")
    rng = np.random.default_rng(2)
    for seed in range(30):  # heavy, weak-engine plants at 60 m/s start level instead of climbing
        env.reset(seed=seed)
        assert 0.0 <= env.plant.throttle <= 1.0
    lim = env.throttle_limits
    prev = env.thr_cmd
    for _ in range(100):
        env.step(rng.choice([-1.0, 1.0], 2))
        assert 0.0 <= env.thr_cmd <= 1.0 and abs(env.thr_cmd - prev) <= lim.max_step + 1e-12
        assert abs(env.cmd) <= env.limits.limit_rad + 1e-12
        prev = env.thr_cmd


@pytest.mark.parametrize("bad, msg", [
    ({"options": {"wind": 1}}, "unknown reset option 'wind'"),
    ({"options": {"v_goal_m_s": 80.0}}, "expected v_goal_m_s in [42, 60], got 80.0"),
])
def test_bad_reset_options_are_one_line_errors(bad, msg):
    env = LongitudinalEnv()
    with pytest.raises(ValueError) as exc:
        env.reset(seed=0, **bad)
    assert msg in str(exc.value) and "\n" not in str(exc.value)


def test_bad_task_values_are_errors():
    with pytest.raises(ValueError, match="expected mass_pct in"):
        LongTaskConfig(mass_pct=-1.0)
    with pytest.raises(ValueError, match="unknown task option 'masss'"):
        LongitudinalEnv(masss=3)
    with pytest.raises(ValueError, match="expected a longitudinal reward block"):
        LongTaskConfig(reward="abs_err:1,wobble:2")
    env = LongitudinalEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="expected 2 finite actions"):
        env.step(np.array([np.nan, 0.0]))


def test_the_float_paths_of_reward_and_observer_equal_the_batch_paths():
    from rlpilot.autopilot.trim_table import trim_table
    from rlpilot.autopilot.observation import LongObservationSpec, LongObserver
    from rlpilot.models.longitudinal.rewards import REWARD_PRESETS as LONG_REWARD_PRESETS
    from rlpilot.models.longitudinal.rewards import REWARDS
    from rlpilot.models.longitudinal.rewards import reward as long_reward
    from rlpilot.sim.aircraft import default_config

    rng = np.random.default_rng(4)
    specs = list(LONG_REWARD_PRESETS.values()) + [
        REWARDS.parse("throttle_change:2,quad_v_err:1"), REWARDS.parse("v_sat@1.5:0.3,v_progress:0.2"),
        REWARDS.parse("away_rate:0.7,abs_err:1")]
    for spec in specs:  # one env's floats and a batch's arrays: the same arithmetic
        for _ in range(200):
            x = rng.normal(0, [0.02, 2.0, 0.2, 0.5, 0.5, 0.5, 0.5, 0.3, 0.3, 2.0])
            xs = [float(v) for v in x]
            ref = long_reward(spec, xs[0], xs[1], xs[2], (xs[3], xs[4]), (xs[5], xs[6]), 0.5 + xs[7], 0.5 + xs[8],
                              xs[9])
            assert isinstance(ref, float)
            batch = long_reward(spec, np.array([x[0]]), np.array([x[1]]), np.array([x[2]]),
                                (np.array([x[3]]), np.array([x[4]])), (np.array([x[5]]), np.array([x[6]])),
                                np.array([0.5 + x[7]]), np.array([0.5 + x[8]]), np.array([x[9]]))
            assert float(np.asarray(batch).reshape(-1)[0]) == pytest.approx(ref, rel=1e-12, abs=1e-12)
    trim = trim_table(default_config())
    one = LongObserver(LongObservationSpec(), trim)
    batch = LongObserver(LongObservationSpec(), trim, n=1)
    for k in range(300):
        th, q, v = rng.normal(0, 0.05), rng.normal(0, 0.1), rng.uniform(42, 60)
        goal, vg = (0.02, 50.0) if k < 150 else (-0.03, 55.0)
        de, thr = rng.normal(-0.02, 0.05), rng.uniform(0, 1)
        a = one.observe(float(th), float(q), float(v), goal, vg, float(de), float(thr))
        b = batch.observe(np.array([th]), np.array([q]), np.array([v]), np.array([goal]), np.array([vg]),
                          np.array([de]), np.array([thr]))
        np.testing.assert_array_equal(a, b[0])


def test_airspeed_progress_rewards_closing_on_the_goal_and_the_bounded_error_saturates():
    from rlpilot.models.longitudinal.rewards import REWARDS as LongRewardSpec
    from rlpilot.models.longitudinal.rewards import reward as long_reward

    prog = LongRewardSpec.parse("v_progress:1")
    args = (0.0, (0.0, 0.0), (0.0, 0.0), 0.5, 0.5)
    # 0.02 m/s closer in one 0.02 s step: +1 m/s^2; away: -1; from either side alike
    assert long_reward(prog, 0.0, 2.98, *args, v_err_prev=3.0) == pytest.approx(1.0)
    assert long_reward(prog, 0.0, -2.98, *args, v_err_prev=-3.0) == pytest.approx(1.0)
    assert long_reward(prog, 0.0, 3.02, *args, v_err_prev=3.0) == pytest.approx(-1.0)
    sat = LongRewardSpec.parse("v_sat@2:1")
    assert long_reward(sat, 0.0, 1.5, *args) == pytest.approx(-1.5)
    assert long_reward(sat, 0.0, -9.0, *args) == pytest.approx(-2.0)
    # in the env: full throttle from trim below the goal speed earns progress, idle loses it
    env = LongitudinalEnv(task="default_nominal", reward="v_progress:1")
    totals = []
    for a_t in (1.0, -1.0):
        env.reset(seed=0, options={"theta_goal_deg": 0.0, "v_goal_m_s": 55.0, "v0_m_s": 48.0, "gamma0_deg": 0.0})
        totals.append(sum(env.step(np.array([0.0, a_t], dtype=np.float32))[1] for _ in range(100)))
    assert totals[0] > 0.5 > -0.5 > totals[1]


def test_the_rate_away_from_the_pitch_goal_is_penalised_and_closing_on_it_is_not():
    from rlpilot.models.longitudinal.rewards import REWARDS as LongRewardSpec
    from rlpilot.models.longitudinal.rewards import reward as long_reward

    away = LongRewardSpec.parse("away_rate:1")
    args = (0.0, (0.0, 0.0), (0.0, 0.0), 0.5, 0.5)
    d = math.radians
    # below the goal (e > 0): climbing closes on it (free), descending moves away (its rate)
    assert long_reward(away, d(0.5), 0.0, d(2.0), *args) == 0.0
    assert long_reward(away, d(0.5), 0.0, d(-2.0), *args) == pytest.approx(-2.0)
    # past it (an overshoot of 0.01 deg): still climbing costs the rate, however small the error
    assert long_reward(away, d(-0.01), 0.0, d(0.3), *args) == pytest.approx(-0.3)
    assert long_reward(away, d(-0.01), 0.0, d(-0.3), *args) == 0.0
    assert long_reward(away, 0.0, 0.0, d(5.0), *args) == 0.0  # on the goal
    e = np.array([d(0.5), d(0.5), d(-0.01), 0.0])
    q = np.array([d(2.0), d(-2.0), d(0.3), d(5.0)])
    z = np.zeros(4)
    np.testing.assert_allclose(long_reward(away, e, z, q, (z, z), (z, z), z + 0.5, z + 0.5), [0, -2, -0.3, 0])
    assert [long_reward(away, float(a), 0.0, float(b), (0.0, 0.0), (0.0, 0.0), 0.5, 0.5) for a, b in zip(e, q)] == \
        pytest.approx([0, -2, -0.3, 0])


def test_holdable_start_takes_for_each_aircraft_the_first_start_its_engine_can_trim():
    import numpy as np

    from rlpilot.models.longitudinal.learning import holdable_start
    from rlpilot.sim.longitudinal import LongPlant

    plant = LongPlant(n=3)
    v0 = np.array([50.0, 50.0, 50.0])
    g0 = np.radians(np.array([1.0, 30.0, -30.0]))  # a climb it holds; one too steep up, one too steep down
    v, g = holdable_start(plant, v0, g0)
    assert np.allclose(v, 50.0) and g[0] == g0[0] and g[1] == 0.0 and g[2] == 0.0
    _, thr = plant.trim_command(v, g)
    assert np.all((thr > 0.02) & (thr < 0.98))
    sv, sg = holdable_start(LongPlant(), 50.0, float(g0[1]))   # the scalar path agrees
    assert (sv, sg) == (50.0, 0.0)
