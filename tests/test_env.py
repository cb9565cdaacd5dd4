"""The Gymnasium task: API conformance, determinism, scenarios, presets, the batched form."""

import math
from functools import partial

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlpilot  # noqa: F401  (registers the env)
from rlpilot.autopilot.observation import LAYOUTS, ObservationSpec
from rlpilot.models.pitch.learning import TASK_PRESETS, get_reward
from rlpilot.models.pitch.learning import Task as TaskConfig
from rlpilot.rl.env import AircraftEnv
from rlpilot.rl.vec_env import AircraftVecEnv

PitchEnv = partial(AircraftEnv, "pitch")
PitchVecEnv = partial(AircraftVecEnv, "pitch")


@pytest.mark.parametrize("task", sorted(TASK_PRESETS))
def test_check_env_passes(task):
    check_env(gym.make("rlpilot/Pitch-v0", task=task).unwrapped, skip_render_check=True)


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_every_observation_layout_has_its_size(layout):
    env = PitchEnv(TaskConfig(observation=ObservationSpec(layout)))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (len(LAYOUTS[layout]),)
    assert env.observation_space.contains(obs)


#: every random stream of the env switched on: start, goal change, aero, lag, gusts, noise;
#: short episodes so that one rollout spans several of them (reset without a seed in between)
NOISY = dict(noise_prob=1.0, gust_prob=1.0, goal_change_prob=1.0, episode_steps=60)


def _rollout(env, seed, n=200):
    """Observations, rewards and the true state of ``n`` steps after ``reset(seed=seed)``;
    later episodes start from ``reset()`` (no seed: the env's own generator goes on)."""
    obs, info = env.reset(seed=seed)
    out = [obs, [info["theta_rad"], info["elevator_rad"], info["theta_goal_rad"]]]
    rng = np.random.default_rng(123)  # the same actions for every rollout
    episodes = 1
    for _ in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
        out += [obs, [r, info["theta_rad"], info["q_rad_s"], info["elevator_rad"], info["theta_goal_rad"]]]
        if term or trunc:
            obs, info = env.reset()
            out.append(obs)
            episodes += 1
    return np.concatenate([np.ravel(np.asarray(o, dtype=np.float64)) for o in out]), episodes


@pytest.mark.parametrize("task", ["default", "seed"])
def test_same_seed_same_rollout_and_different_seeds_differ(task):
    make = lambda: gym.make("rlpilot/Pitch-v0", task=task, **NOISY)  # noqa: E731
    a, episodes = _rollout(make(), seed=7)
    b, _ = _rollout(make(), seed=7)
    c, _ = _rollout(make(), seed=8)
    assert episodes >= 3  # the unseeded resets are part of what must repeat
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    # the same env object, reseeded after other episodes, repeats the first rollout too
    env = make()
    _rollout(env, seed=8)
    assert np.array_equal(_rollout(env, seed=7)[0], a)


def test_a_rollout_does_not_touch_the_global_numpy_generator():
    state = np.random.get_state()[1].copy()
    _rollout(gym.make("rlpilot/Pitch-v0", **NOISY), seed=1)
    assert np.array_equal(np.random.get_state()[1], state)


def test_the_controller_memory_starts_at_the_nominal_trim_and_the_servo_at_the_true_one():
    """As in the autopilot: it knows the nominal model only (sim.dynamics.nominal_trim)."""
    from rlpilot.sim.dynamics import nominal_trim

    env = PitchEnv(TASK_PRESETS["default"].replace(aero_corner_prob=1.0))
    _, info = env.reset(seed=3)
    theta0 = info["theta_rad"]
    assert env.cmd == nominal_trim(env.aircraft)(theta0)
    assert info["elevator_rad"] == pytest.approx(env.plant.trim(theta0), abs=1e-15)
    assert abs(env.cmd - info["elevator_rad"]) > 1e-3  # a corner plant trims elsewhere
    v = PitchVecEnv(4, TASK_PRESETS["default"].replace(aero_corner_prob=1.0), seed=3)
    v.reset()
    assert np.array_equal(v.cmd, nominal_trim(v.aircraft)(v.plant.theta))


def test_reset_options_set_an_exact_scenario_and_info_is_si():
    env = PitchEnv("default")
    _, info = env.reset(seed=0, options={"theta_goal_deg": 3.0, "theta_deg": -2.0, "q_deg_s": 1.0})
    assert info["theta_goal_rad"] == pytest.approx(math.radians(3.0))
    assert info["theta_rad"] == pytest.approx(math.radians(-2.0))
    assert info["q_rad_s"] == pytest.approx(math.radians(1.0))
    # the servo starts at trim of the start attitude
    assert info["elevator_rad"] == pytest.approx(env.plant.trim(math.radians(-2.0)))


def test_goal_outside_range_is_a_clear_error():
    env = PitchEnv("default")
    with pytest.raises(ValueError, match=r"expected theta_goal_deg in \[-10, 10\] \(the pitch envelope\), got 12"):
        env.reset(options={"theta_goal_deg": 12.0})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"goal": 1.0})


@pytest.mark.parametrize("task,goal", [("default", 10.0), ("default", -10.0), ("seed", 9.0), ("seed", -9.5)])
def test_any_goal_the_autopilot_accepts_is_a_valid_reset(task, goal):
    """The env accepts every goal in the ±10° pitch envelope, also outside the trained range
    (the seed task trains on ±8°)."""
    env = PitchEnv(task)
    _, info = env.reset(seed=1, options={"theta_goal_deg": goal})
    assert info["theta_goal_rad"] == pytest.approx(math.radians(goal))
    for _ in range(5):
        env.step(env.action_space.sample())


def test_default_task_trains_the_whole_envelope():
    env = PitchEnv("default")
    goals = [env.reset(seed=s)[1]["theta_goal_rad"] for s in range(400)]
    assert max(goals) > math.radians(9.5) and min(goals) < math.radians(-9.5)
    assert env.task.envelope_deg > 10.0  # a +10° goal's overshoot does not end the episode


def test_unknown_preset_is_a_clear_error():
    with pytest.raises(ValueError, match="expected a task preset in"):
        PitchEnv("nope")


def test_leaving_the_envelope_terminates_with_penalty():
    env = PitchEnv("default")
    env.reset(seed=0, options={"theta_goal_deg": 0.0, "theta_deg": 8.0})
    for _ in range(400):
        _, r, term, trunc, info = env.step(np.array([-1.0], dtype=np.float32))  # nose up hard
        if term:
            break
    assert term and not trunc
    assert abs(math.degrees(info["theta_rad"])) > 10.0
    assert r < -env.task.terminal_penalty + 1.0


def test_episode_truncates_after_episode_steps():
    env = PitchEnv(TaskConfig(episode_steps=30, goal_change_prob=0.0))
    env.reset(seed=0, options={"theta_goal_deg": 0.0, "theta_deg": 0.0})
    for k in range(30):
        _, _, term, trunc, _ = env.step(np.zeros(1, dtype=np.float32))
    assert trunc and not term


def test_seed_start_follows_section_4_6():
    env = PitchEnv("seed")
    for s in range(40):
        _, info = env.reset(seed=s)
        d = math.degrees(info["theta_rad"] - info["theta_goal_rad"])
        assert -5.0 - 1e-9 <= d <= 5.0 + 1e-9 or abs(math.degrees(info["theta_rad"])) >= 9.4
        assert abs(info["q_rad_s"]) <= 0.01


def test_deflection_action_maps_to_fifteen_degrees_and_rate_action_to_rate_limit():
    env = PitchEnv("seed")
    env.reset(seed=0, options={"theta_goal_deg": 0.0, "theta_deg": 0.0})
    prev = env.cmd
    _, _, _, _, info = env.step(np.array([1.0], dtype=np.float32))
    # deflection mode: +1 asks for +15 deg but the command is rate limited (1.2 deg/frame)
    assert info["elevator_cmd_rad"] == pytest.approx(prev + math.radians(60.0) * 0.02)
    env = PitchEnv("default")
    env.reset(seed=0, options={"theta_goal_deg": 0.0, "theta_deg": 0.0})
    prev = env.cmd
    _, _, _, _, info = env.step(np.array([0.5], dtype=np.float32))
    assert info["elevator_cmd_rad"] == pytest.approx(prev + 0.5 * math.radians(60.0) * 0.02)


def test_vec_env_steps_and_autoresets():
    v = PitchVecEnv(4, "default", seed=3)
    obs = v.reset()
    assert obs.shape == (4, 5) and obs.dtype == np.float32
    dones_seen = 0
    for _ in range(450):
        obs, r, d, infos = v.step(np.random.default_rng(0).uniform(-1, 1, (4, 1)))
        assert np.all(np.isfinite(obs)) and r.shape == (4,)
        for i in np.flatnonzero(d):
            assert "terminal_observation" in infos[i]
            dones_seen += 1
    assert dones_seen >= 4  # every env finished at least one episode (400 steps)


def test_vec_env_matches_scalar_env_on_the_nominal_plant():
    """Same task, same start, same actions: the batched env reproduces the scalar env."""
    task = TASK_PRESETS["default_nominal"].replace(
        goal_change_prob=0.0, reward=get_reward("default").text + ",overshoot_rel:1")
    env = PitchEnv(task)
    v = PitchVecEnv(3, task, seed=0)
    v.reset()
    o, _ = env.reset(seed=0, options={"theta_goal_deg": 2.0, "theta_deg": -1.0})
    # put env 1 of the batch in the same state
    v.goal[1] = env.goal
    v.plant.theta[1], v.plant.q[1], v.plant.elevator[1] = env.plant.theta, env.plant.q, env.plant.elevator
    v.cmd[1] = env.cmd
    v.step_sign[1], v.step_size[1] = env.step_sign, env.step_size
    assert env.step_size == pytest.approx(math.radians(3.0))
    rng = np.random.default_rng(1)
    for _ in range(50):
        a = float(np.float32(rng.uniform(-1, 1)))
        o1, r1, *_ = env.step(np.array([a], dtype=np.float32))
        ob, rb, _, _ = v.step(np.array([[0.0], [a], [0.0]]))
        assert v.plant.theta[1] == env.plant.theta
        assert rb[1] == pytest.approx(r1, rel=1e-6, abs=1e-6)


def test_goal_change_sets_the_new_step_for_the_overshoot_blocks():
    task = TASK_PRESETS["default_nominal"].replace(goal_change_prob=1.0)
    env = PitchEnv(task)
    env.reset(seed=4)
    ep = env._ep
    assert env.step_size == pytest.approx(abs(ep.goal - ep.theta0))
    for _ in range(ep.change_step):
        env.step(np.zeros(1, dtype=np.float32))
    assert env.goal == ep.goal2
    assert env.step_size == pytest.approx(abs(ep.goal2 - env.plant.theta))
    assert env.step_sign == math.copysign(1.0, ep.goal2 - env.plant.theta)


def test_corner_plants_put_every_coefficient_at_the_randomisation_bound():
    from rlpilot.rl.task import sample_episode

    task = TASK_PRESETS["default"].replace(aero_corner_prob=0.5)
    eps = [sample_episode(task, np.random.default_rng(i)) for i in range(200)]
    corners = [e for e in eps if all(abs(abs(s - 1.0) - 0.2) < 1e-12 for s in e.aero_scale)]
    assert 60 < len(corners) < 140  # about half
    assert all(e.lag_s == task.lag_s_range[1] for e in corners)
    inner = [e for e in eps if e not in corners]
    assert all(all(abs(s - 1.0) < 0.2 for s in e.aero_scale) for e in inner)
    # off: uniform draws only, never a corner
    off = task.replace(aero_corner_prob=0.0)
    eps = [sample_episode(off, np.random.default_rng(i)) for i in range(200)]
    assert all(all(abs(s - 1.0) < 0.2 for s in e.aero_scale) for e in eps)
    assert TASK_PRESETS["default"].aero_corner_prob == 0.25
