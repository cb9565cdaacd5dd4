"""The longitudinal baselines and the LQR acceptance of issue 11 on the nominal plant:
pitch steps of the pitch task's bar with the airspeed held within ±1 m/s for every pitch the
engine can hold, and the 50 → 55 → 45 → 50 m/s steps with the pitch held within ±0.5°,
settling within 25 s and 1.3 × the physical bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlpilot.autopilot.classical import LongLQR, make_long_controller
from rlpilot.autopilot.classical_design import LQR_SCHEDULE_M_S, discretise, long_design, lqr_gains
from rlpilot.autopilot.controllers import FlightComputer, Measurement
from rlpilot.autopilot.limits import ActionSpec, ElevatorLimits, LongLimits, ThrottleLimits
from rlpilot.models.longitudinal.bar import acceptance, holdable_deg
from rlpilot.models.longitudinal.scenarios import ACCEPTANCE_SEQUENCE, SPEED_SEQUENCES, Scenario, pitch_cases, speed_cases
from support import run_long


def test_throttle_limits_saturate_and_rate_limit():
    lim = ThrottleLimits(rate_limit_per_s=0.5, dt_s=0.02)
    assert lim.apply(1.7, 0.995) == 1.0 and lim.apply(-0.3, 0.005) == 0.0
    assert lim.apply(0.9, 0.5) == pytest.approx(0.51) and lim.apply(0.1, 0.5) == pytest.approx(0.49)
    arr = lim.apply(np.array([2.0, -1.0, 0.5]), np.array([0.5, 0.5, 0.5]))
    np.testing.assert_allclose(arr, [0.51, 0.49, 0.5])
    assert ActionSpec("deflection").to_throttle(1.0, 1.0, lim) == 1.0
    assert ActionSpec("deflection").to_throttle(-1.0, 0.0, lim) == 0.0
    assert ActionSpec("rate").to_throttle(1.0, 0.3, lim) == pytest.approx(0.31)
    for bad in ({"low": 0.5, "high": 0.4}, {"rate_limit_per_s": 0.0}, {"high": 1.5}):
        with pytest.raises(ValueError, match="expected"):
            ThrottleLimits(**bad)
    # the elevator's limits are what they were
    e = ElevatorLimits()
    assert e.apply(1.0, 0.0) == pytest.approx(math.radians(1.2))


def test_holdable_pitch_range_covers_four_degrees():
    lo, hi = holdable_deg()
    assert lo <= -4.0 and hi >= 4.0


def test_lqr_designs_are_stable_at_every_schedule_point():
    from rlpilot.sim.longitudinal import linearize, trim

    for v in LQR_SCHEDULE_M_S:
        k = lqr_gains(None, v)
        a, b = linearize(None, trim(None, v, 0.0))
        ad, bd = discretise(np.asarray(a), np.asarray(b), 0.02)
        assert np.max(np.abs(np.linalg.eigvals(ad - bd @ k[:, :4]))) < 1.0
    ctl = LongLQR()
    np.testing.assert_allclose(ctl.gain(50.0), ctl.gains[2])
    np.testing.assert_allclose(ctl.gain(48.0), 0.5 * (ctl.gains[1] + ctl.gains[2]))


def test_flight_computer_holds_trim_and_limits_both_commands():
    d = long_design()
    fc = FlightComputer(make_long_controller("lqr"), LongLimits(d.elevator_limits, d.throttle_limits))
    de0, thr0, a0 = d.trim.at(50.0, -0.005)
    fc.reset((float(de0), float(thr0)))
    de, thr = fc.step(Measurement(-0.005, 0.0, -0.005, 50.0, a0, 50.0))
    assert de == pytest.approx(de0, abs=1e-4) and thr == pytest.approx(thr0, abs=1e-3)
    de, thr = fc.step(Measurement(-0.005, 0.0, math.radians(8), 40.0, a0, 58.0))  # far from both goals
    assert abs(de - de0) <= d.elevator_limits.max_step_rad + 1e-12 and abs(thr - thr0) <= 0.02 + 1e-4
    with pytest.raises(ValueError, match="expected a longitudinal controller in pid, lqr, got 'mpc'"):
        make_long_controller("mpc")


def subset() -> Scenario:
    """The representative subset: the holdable range's edges (floored to 0.5°), ±4°, a small
    step, and the acceptance's airspeed sequence."""
    lo, hi = holdable_deg()
    goals = (math.ceil(lo * 2) / 2, -4.0, -1.0, 0.5, 4.0, math.floor(hi * 2) / 2)
    return Scenario("nominal", "acceptance subset",
                        tuple(pitch_cases(goals)) + tuple(speed_cases((SPEED_SEQUENCES[1],))))


@pytest.mark.parametrize("controller", ["lqr", "pid"])
def test_acceptance_on_a_representative_subset(controller):
    res = run_long(controller, subset())
    bar = acceptance(res)
    assert len(bar["pitch"]) == 6 and len(bar["airspeed"]) == 3, bar["text"]
    assert bar["ok"], bar["text"]
    for x in bar["airspeed"]:  # the physical bound is real: no controller beats it by much
        assert x["settle_s"] >= 0.9 * x["bound_s"] and x["limit_s"] <= 25.0


@pytest.mark.slow
def test_lqr_acceptance_over_the_whole_holdable_range():
    lo, hi = holdable_deg()
    goals = [g / 4 for g in range(math.ceil(lo * 4), math.floor(hi * 4) + 1)]
    sc = Scenario("nominal", "every 0.25 deg", tuple(pitch_cases(goals)) + tuple(speed_cases()))
    bar = acceptance(run_long("lqr", sc))
    from rlpilot.sim.longitudinal import trim

    theta0 = math.degrees(trim(None, 50.0).theta_rad)  # a goal within 0.05 deg of it is no step
    assert bar["ok"] and len(bar["pitch"]) == sum(abs(g - theta0) >= 0.05 for g in goals), bar["text"]
    assert {x["case"].split(" #")[0] for x in bar["airspeed"]} == {ACCEPTANCE_SEQUENCE}
