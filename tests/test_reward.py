"""Reward blocks: the seed's formulas, composition by name, presets and errors."""

import math

import numpy as np
import pytest

from rlpilot.models.pitch.rewards import BLOCKS, REWARD_PRESETS, RewardInputs, get_reward
from rlpilot.models.pitch.rewards import REWARDS as RewardSpec
from rlpilot.rl.reward import compute_reward

D = math.radians


def inputs(err_deg=0.0, q_deg_s=0.0, cmd_deg=0.0, cmd_prev_deg=0.0, **kw):
    base = dict(err=D(err_deg), err_prev=D(err_deg), q=D(q_deg_s), q_dot=0.0, cmd=D(cmd_deg),
                cmd_prev=D(cmd_prev_deg), action=0.0, action_prev=0.0, err_integral=0.0, dt=0.02)
    base.update(kw)
    return RewardInputs(**base)


def test_seed_final_reward_matches_the_thesis_formula():
    spec = REWARD_PRESETS["seed"]
    # R = -dtheta^2 - q^2 - |d delta_e| (+ 10*(1 - dtheta^2) inside 1 deg), degrees
    assert compute_reward(spec, inputs(2.0, 1.0, 1.5, 1.0)) == pytest.approx(-4 - 1 - 0.5)
    assert compute_reward(spec, inputs(0.5, 0.0, 1.0, 1.0)) == pytest.approx(-0.25 + 10 * (1 - 0.25))


def test_section_5_1_reward_in_radians():
    spec = REWARD_PRESETS["seed_5_1"]
    e = D(0.5)
    assert compute_reward(spec, inputs(0.5)) == pytest.approx(-20 * e * e + 100 * (D(1) - e * e))


def test_penalty_beyond_three_degrees():
    spec = RewardSpec.parse("penalty@3:10")
    assert compute_reward(spec, inputs(2.9)) == 0.0
    assert compute_reward(spec, inputs(4.0)) == pytest.approx(-160.0)


def test_pid_gaussian_integral_blocks():
    assert compute_reward(RewardSpec.parse("gaussian:1"), inputs(0.0)) == pytest.approx(1.0)
    x = inputs(1.0, err_prev=D(3.0))
    assert compute_reward(RewardSpec.parse("integral:1"), x) == pytest.approx(-0.5 * (1 + 3) * 0.02)
    # PID reward is zero when the elevator equals the seed PID's output
    e, i, q = D(1.0), D(0.2), D(0.5)
    pid = -(0.9059 * e + 0.2738 * i) + 0.4407 * q
    x = RewardInputs(e, e, q, 0.0, pid, 0.0, 0.0, 0.0, i, 0.02)
    assert compute_reward(RewardSpec.parse("pid:1", "rad"), x) == pytest.approx(0.0, abs=1e-12)


def test_blocks_work_on_batches_like_on_floats():
    spec = RewardSpec.parse(",".join(f"{b}:1" for b in BLOCKS))
    rng = np.random.default_rng(0)
    vals = rng.uniform(-0.1, 0.1, (10, 10))
    sign, size = np.sign(vals[9]), np.abs(vals[9])  # the overshoot blocks see a step too
    batch = RewardInputs(*vals[:9], dt=0.02, step_sign=sign, step_size=size)
    r = compute_reward(spec, batch)
    assert np.count_nonzero(compute_reward(RewardSpec.parse("overshoot_rel:1"), batch)) > 0
    for i in range(10):
        one = RewardInputs(*[float(v[i]) for v in vals[:9]], dt=0.02, step_sign=float(sign[i]),
                           step_size=float(size[i]))
        assert r[i] == pytest.approx(compute_reward(spec, one), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("bad, msg", [
    ("nonsense:1", "expected a reward block in"),
    ("quad_err:x", "expected 'block"),
    ("quad_q@2:1", "takes no @parameter"),
    ("nope", "expected a reward preset in"),
])
def test_bad_reward_text_is_a_clear_error(bad, msg):
    with pytest.raises(ValueError, match=msg):
        get_reward(bad)


def test_round_trip_through_dict():
    for spec in REWARD_PRESETS.values():
        again = RewardSpec.from_dict(spec.to_dict())
        assert again.terms == spec.terms and again.unit == spec.unit


def test_overshoot_block_counts_only_error_past_the_goal():
    spec = RewardSpec.parse("overshoot:1")
    # stepping up (sign +1): theta below the goal (e > 0) costs nothing, above it costs |e|
    assert compute_reward(spec, inputs(0.5, step_sign=1.0)) == 0.0
    assert compute_reward(spec, inputs(-0.5, step_sign=1.0)) == pytest.approx(-0.5)
    assert compute_reward(spec, inputs(0.5, step_sign=-1.0)) == pytest.approx(-0.5)
    assert compute_reward(spec, inputs(0.5, step_sign=0.0)) == 0.0


def test_relative_overshoot_block_is_the_overshoot_fraction_of_the_step():
    spec = RewardSpec.parse("overshoot_rel:1")  # floor 0.5 deg
    up4 = dict(step_sign=1.0, step_size=D(4.0))
    assert compute_reward(spec, inputs(0.2, **up4)) == 0.0  # short of the goal: free
    assert compute_reward(spec, inputs(-0.2, **up4)) == pytest.approx(-0.05)  # 0.2 past a 4 deg step
    # a 0.2 deg step (below the 0.5 deg floor) counts as 0.5 deg; a hold costs nothing
    assert compute_reward(spec, inputs(-0.1, step_sign=1.0, step_size=D(0.2))) == pytest.approx(-0.2)
    assert compute_reward(RewardSpec.parse("overshoot_rel@1:1"),
                          inputs(-0.1, step_sign=1.0, step_size=D(0.5))) == pytest.approx(-0.1)
    assert compute_reward(spec, inputs(-0.5, step_sign=0.0, step_size=0.0)) == 0.0
    # the same in a radian-unit reward: the block is a fraction, unit-free
    rad = RewardSpec.parse("overshoot_rel:1", "rad")
    assert compute_reward(rad, inputs(-0.2, **up4)) == pytest.approx(-0.05)
