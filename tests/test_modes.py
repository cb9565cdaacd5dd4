"""Modes, arming and parameters, without processes: the ModeManager and the Params table."""

from __future__ import annotations

import math

import pytest

from rlpilot.autopilot.controllers import FlightComputer, Measurement
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.make import make_controller
from rlpilot.autopilot.modes import FBWA, GUIDED, MANUAL, ModeManager, error_integral, set_error_integral
from rlpilot.autopilot.params import Params, ParamSpec
from rlpilot.autopilot.policy_file import PolicyController, load_policy, shipped_policy
from rlpilot.link.pwm import PwmMap

TRIM = math.radians(2.238)
ENV = (math.radians(-8), math.radians(8))


def _modes(learned=True) -> ModeManager:
    lim = ElevatorLimits()
    pol = FlightComputer(PolicyController(load_policy(shipped_policy())), lim) if learned else None
    return ModeManager(FlightComputer(make_controller("lqr", lim), lim), pol, PwmMap(), TRIM, lambda: ENV)


def test_start_modes_and_guided_needs_a_policy():
    assert _modes().mode == GUIDED and _modes(learned=False).mode == FBWA
    m = _modes(learned=False)
    done, why = m.set_mode(GUIDED)
    assert not done and "needs a policy" in why and m.mode == FBWA
    assert m.set_mode(42) == (False, "mode 42 unknown: MANUAL 0, FBWA 5, GUIDED 15")


def test_disarmed_goes_to_level_trim_within_the_rate_limit_and_arming_is_bumpless():
    m = _modes()
    m.reset(math.radians(-6.0))
    m.arm(False)
    cmds = [m.step(Measurement(0.0, 0.0, math.radians(5)), 0.02 * k) for k in range(20)]
    steps = [abs(b - a) for a, b in zip([math.radians(-6.0)] + cmds, cmds)]
    assert max(steps) <= math.radians(60.0) * 0.02 + 1e-12
    assert cmds[-1] == pytest.approx(TRIM)
    m.arm(True)
    nxt = m.step(Measurement(0.0, 0.0, math.radians(5)), 0.5)
    assert abs(nxt - cmds[-1]) <= math.radians(1.2) + 1e-12


def test_manual_takes_rc_pwm_or_the_stick_and_falls_back_to_level_trim():
    m = _modes()
    m.reset(TRIM)
    assert m.set_mode(MANUAL)[0]
    m.manual_elevator_pwm(1700, 0.0)            # +7.5° through the PWM map
    cmds = [m.step(Measurement(0.0, 0.0, 0.0), 0.02 * k) for k in range(10)]
    assert cmds[-1] == pytest.approx(math.radians(7.5))
    m.manual_stick(-500, 0.2)                   # stick back: nose up, -7.5°
    cmds = [m.step(Measurement(0.0, 0.0, 0.0), 0.2 + 0.02 * k) for k in range(20)]
    assert cmds[-1] == pytest.approx(math.radians(-7.5))
    cmds = [m.step(Measurement(0.0, 0.0, 0.0), 0.8 + 0.02 * k) for k in range(20)]  # no input for 0.5 s
    assert cmds[-1] == pytest.approx(TRIM)
    m.manual_elevator_pwm(5000, 2.0)            # not a PWM: ignored
    assert m.manual[0] != pytest.approx(math.radians(15.0))


def test_manual_beyond_the_envelope_protection_pushes_the_nose_back_and_lets_go_inside():
    m = _modes()
    m.reset(TRIM)
    m.set_mode(MANUAL)
    m.manual_stick(-1000, 0.0)                  # full nose up
    cmd = m.step(Measurement(math.radians(9.0), 0.0, 0.0), 0.02)   # already beyond +8°
    assert [e.kind for e in m.events] == ["envelope_protection"]
    assert cmd > TRIM - math.radians(1.2) - 1e-9  # the protection pushes nose down, not the stick
    later = [m.step(Measurement(math.radians(9.0), 0.0, 0.0), 0.02 * k) for k in range(2, 12)]
    from rlpilot.sim.dynamics import PlantParams, trim_elevator

    trim9 = float(trim_elevator(math.radians(9.0), PlantParams.from_config()))
    assert later[-1] > trim9 + math.radians(1.0)  # more nose-down than holding 9° needs: back to the edge
    m.step(Measurement(math.radians(5.0), 0.0, 0.0), 0.3)  # inside again: the stick flies
    assert not m.protecting


def test_error_integrals_are_handed_over_between_policy_pid_and_lqr():
    lim = ElevatorLimits()
    pid, lqr = make_controller("pid", lim), make_controller("lqr", lim)
    pol = PolicyController(load_policy(shipped_policy()))
    set_error_integral(pid, math.radians(0.01))
    for dst in (lqr, pol, pid):
        set_error_integral(dst, error_integral(pid))
        assert error_integral(dst) == pytest.approx(math.radians(0.01), rel=1e-9)
    set_error_integral(pol, 1.0)  # far beyond what the observer holds: clipped to its ±int_max
    assert error_integral(pol) == pytest.approx(math.radians(pol.observer.spec.int_max_deg_s))


def test_params_ranges_files_and_listeners(tmp_path):
    specs = [ParamSpec("PTCH_LIM_MAX_DEG", 8.0, 0.5, 8.0, "deg", "envelope"),
             ParamSpec("FS_GCS_TIMEOUT", 5.0, 1.0, 3600.0, "s", "gcs loss")]
    f = tmp_path / "ap.parm"
    p = Params(specs, f)
    seen = []
    p.listeners.append(lambda n, v: seen.append((n, v)))
    assert p.set("PTCH_LIM_MAX_DEG", 9.0) == "PTCH_LIM_MAX_DEG: expected 0.5..8 deg, got 9"
    assert p.set("PTCH_LIM_MAX_DEG", math.nan).startswith("PTCH_LIM_MAX_DEG: expected a finite number")
    assert p.set("NOPE", 1.0) == "no parameter 'NOPE'"
    assert p["PTCH_LIM_MAX_DEG"] == 8.0 and not f.exists() and not seen
    assert p.set("PTCH_LIM_MAX_DEG", 3.0) is None and seen == [("PTCH_LIM_MAX_DEG", 3.0)]
    assert f.read_text().split() == ["PTCH_LIM_MAX_DEG", "3", "FS_GCS_TIMEOUT", "5"]
    q = Params(specs)
    assert q.load(f) == 2 and q["PTCH_LIM_MAX_DEG"] == 3.0
    q2 = Params(specs)
    assert q2.load(f, keep=frozenset({"PTCH_LIM_MAX_DEG"})) == 1 and q2["PTCH_LIM_MAX_DEG"] == 8.0
    for text, why in (("PTCH_LIM_MAX_DEG\n", "expected 'NAME VALUE'"), ("FS_GCS_TIMEOUT x\n", "expected a number"),
                      ("FS_GCS_TIMEOUT 0.1\n", "expected 1..3600 s"), ("BOGUS 1\n", "no parameter")):
        (tmp_path / "bad.parm").write_text("# a comment\n\n" + text)
        with pytest.raises(ValueError, match=why):
            Params(specs).load(tmp_path / "bad.parm")
    with pytest.raises(ValueError, match="expected a default in"):
        ParamSpec("X", 9.0, 0.0, 1.0, "", "")
    with pytest.raises(ValueError, match="1..16 ASCII"):
        ParamSpec("A_VERY_LONG_PARAMETER_NAME", 0.0, 0.0, 1.0, "", "")
