"""MANUAL envelope protection, flown in closed loop: the mode manager the autopilot runs,
on the simulator's own plants (pure pitch and longitudinal), with either classical
controller as FBWA's. The stick moves the elevator; protection may only bound it near
the limits: θ never leaves the envelope by more than 0.5°, α never reaches the stall
limit, and a stick command away from the limit flies at once (no latch, no limit cycle).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlpilot.autopilot.classical import make_long_controller
from rlpilot.autopilot.controllers import FlightComputer, Measurement
from rlpilot.autopilot.limits import ElevatorLimits, LongLimits, ThrottleLimits
from rlpilot.autopilot.make import make_controller
from rlpilot.autopilot.modes import MANUAL, ModeManager
from rlpilot import models
from rlpilot.link.pwm import PwmMap, ThrottlePwm
from rlpilot.sim.aircraft import default_config
from rlpilot.sim.dynamics import PlantParams, trim_elevator
from rlpilot.sim.longitudinal import LongPlant, trim
from rlpilot.sim.plant import Plant

pitch_protection = models.get("pitch").flight.protection  # each model's flight layer builds its own
longitudinal_protection = models.get("longitudinal").flight.protection
DT = 0.02
ENV_DEG = 10.0
ENVELOPE = (math.radians(-ENV_DEG), math.radians(ENV_DEG))
ALPHA_STALL_DEG = default_config().envelope.alpha_max_deg


class Flight:
    """One aircraft and the autopilot's mode manager in MANUAL, stepped frame by frame."""

    def __init__(self, model: str, controller: str, throttle: float | None = None):
        cfg = default_config()
        elev = ElevatorLimits.from_config(cfg)
        self.model = model
        if model == "pitch":
            self.plant = Plant(cfg)
            self.plant.reset(0.0)
            trim0 = float(trim_elevator(0.0, PlantParams.from_config(cfg)))
            self.modes = ModeManager(FlightComputer(make_controller(controller, elev, cfg=cfg), elev), None,
                                     PwmMap(), trim0, lambda: ENVELOPE,
                                     protection=pitch_protection(cfg, elev, lambda: ENVELOPE))
            self.modes.reset(trim0)
        else:
            self.plant = LongPlant(cfg)
            self.plant.reset(50.0)
            level = trim(cfg, 50.0)
            cmd = (float(level.elevator_rad), float(level.throttle))
            both = LongLimits(elev, ThrottleLimits.from_config(cfg))
            self.modes = ModeManager(FlightComputer(make_long_controller(controller, cfg), both), None, PwmMap(),
                                     cmd, lambda: ENVELOPE, disarmed_command=(cmd[0], 0.0),
                                     throttle_pwm=ThrottlePwm.from_throttle(cfg.throttle),
                                     protection=longitudinal_protection(cfg, elev, lambda: ENVELOPE))
            self.modes.reset(cmd)
        assert self.modes.set_mode(MANUAL)[0]
        self.throttle = throttle
        self.t = 0.0
        self.theta, self.alpha, self.cmd, self.acting = [], [], [], []

    def measurement(self):
        p = self.plant
        if self.model == "pitch":
            return Measurement(p.theta, p.q, 0.0)
        return Measurement(float(p.theta), float(p.q), 0.0, float(p.airspeed_m_s), float(p.alpha_rad), 50.0)

    def fly(self, seconds: float, stick) -> None:
        """``stick(t) -> x`` (MANUAL_CONTROL's pitch stick, -1000 full nose up .. 1000)."""
        for _ in range(int(round(seconds / DT))):
            x = stick(self.t)
            if x is not None:
                self.modes.manual_stick(int(x), self.t, None if self.throttle is None else int(1000 * self.throttle))
            cmd = self.modes.step(self.measurement(), self.t)
            if self.model == "pitch":
                self.plant.step(cmd)
                self.cmd.append(cmd)
                self.alpha.append(self.plant.theta)
            else:
                self.plant.step(*cmd)
                self.cmd.append(cmd[0])
                self.alpha.append(float(self.plant.alpha_rad))
            self.theta.append(float(self.plant.theta))
            self.acting.append(self.modes.protecting)
            self.t += DT

    def deg(self, what: str, since_s: float = 0.0) -> np.ndarray:
        return np.degrees(np.asarray(getattr(self, what))[int(round(since_s / DT)):])


CASES = [("pitch", "lqr", None), ("pitch", "pid", None), ("longitudinal", "lqr", None),
         ("longitudinal", "pid", None), ("longitudinal", "lqr", 0.0), ("longitudinal", "lqr", 1.0)]


@pytest.mark.parametrize("model,controller,throttle", CASES)
@pytest.mark.parametrize("x", [-1000, 1000])
def test_full_stick_held_20_s_stays_inside_the_envelope_and_below_the_stall(model, controller, throttle, x):
    f = Flight(model, controller, throttle)
    f.fly(20.0, lambda t: x)
    theta, alpha = f.deg("theta"), f.deg("alpha")
    assert theta.max() <= ENV_DEG + 0.5 and theta.min() >= -ENV_DEG - 0.5, (theta.min(), theta.max())
    assert np.abs(alpha).max() < ALPHA_STALL_DEG, np.abs(alpha).max()
    edge = ENV_DEG if x < 0 else -ENV_DEG
    held = theta[-int(5.0 / DT):]
    # it holds where protection stops it (the θ edge, or below it where α is the limit),
    # steadily: no elevator chatter (an idle-throttle glide still slows, so θ may drift)
    assert np.abs(np.diff(f.deg("cmd", 15.0))).max() < 0.1
    assert np.ptp(held) < 1.0, np.ptp(held)
    assert any(f.acting) and (abs(held[-1] - edge) < 0.3 or np.abs(f.deg("alpha", 15.0)).max() > ALPHA_STALL_DEG - 1.5)


@pytest.mark.parametrize("model,controller,throttle", CASES[:4])
@pytest.mark.parametrize("x,back", [(-1000, 300), (1000, -300), (-1000, 1000), (1000, -1000)])
def test_after_holding_the_limit_the_sticks_command_flies_within_0_2_s(model, controller, throttle, x, back):
    f = Flight(model, controller, throttle)
    f.fly(8.0, lambda t: x)
    assert f.acting[-1], "protection holds the edge while the stick is held into it"
    f.fly(1.0, lambda t: back)
    want = math.degrees(back / 1000.0 * f.modes.limits.limit_rad)
    cmd = f.deg("cmd", 8.0)
    if abs(back) < 1000:   # a moderate stick: flown within 0.2 s (behind the 60°/s rate limit)
        hit = np.flatnonzero(np.abs(cmd - want) < 1e-6)
        assert hit.size and hit[0] * DT <= 0.2, cmd[:12]
    else:                  # full reversal: the elevator moves toward it at the rate limit at once
        before = math.degrees(f.cmd[int(8.0 / DT) - 1])
        steps = np.diff(np.concatenate([[before], cmd[:8]]))
        assert np.allclose(steps, np.sign(back) * 1.2, atol=1e-9), steps


def test_release_after_the_limit_hands_the_elevator_back_through_the_pwm_map_and_level_trim():
    """The finding: after protection held the nose at -10°, RC 1500/1400/1300 and a release
    changed nothing for 20 s. Now each takes effect at once (a release: level trim after 0.5 s)."""
    f = Flight("pitch", "lqr")
    for _ in range(int(6.0 / DT)):
        f.modes.manual_elevator_pwm(1700, f.t)
        f.fly(DT, lambda t: None)
    assert f.acting[-1]
    for pwm in (1500, 1400, 1300):
        start = len(f.cmd)
        for _ in range(10):
            f.modes.manual_elevator_pwm(pwm, f.t)
            f.fly(DT, lambda t: None)
        want = math.degrees(f.modes.pwm.to_rad(pwm)[0])
        # it flies within 0.2 s (later the upper edge's protection may act: 1300 pulls hard)
        assert np.any(np.abs(f.deg("cmd")[start:] - want) < 1e-6), (pwm, f.deg("cmd")[start:])
        f.fly(1.0, lambda t: None)
    f.fly(1.0, lambda t: None)  # no input: level trim
    trim0 = math.degrees(f.modes.level_trim)
    assert abs(math.degrees(f.cmd[-1]) - trim0) < 1e-6


@pytest.mark.parametrize("model,controller,throttle", CASES[:4])
def test_a_1_hz_full_stick_oscillation_gives_no_exceedance_and_no_limit_cycle(model, controller, throttle):
    f = Flight(model, controller, throttle)
    f.fly(10.0, lambda t: -1000 if (t % 1.0) < 0.5 else 1000)
    theta, alpha = f.deg("theta"), f.deg("alpha")
    assert np.abs(theta).max() <= ENV_DEG + 0.5, np.abs(theta).max()
    assert np.abs(alpha).max() < ALPHA_STALL_DEG
    # the stick released afterwards (level trim after 0.5 s): it flies, and the motion dies out
    f.fly(6.0, lambda t: None)
    assert not any(f.acting[int(12.0 / DT):])
    assert np.ptp(f.deg("cmd", 12.0)) < 1e-9
    if model != "pitch":
        return  # the longitudinal aircraft's own phugoid, excited by the manoeuvre, swings on
    theta = f.deg("theta", 12.0)
    swing = [np.ptp(theta[i:i + 50]) for i in range(0, theta.size - 49, 50)]
    assert all(b <= a + 1e-9 for a, b in zip(swing, swing[1:])), swing   # each second's swing smaller


def test_protection_stays_out_of_the_way_inside_the_envelope():
    """Gentle stick inside the envelope: the pilot's elevator, unchanged, every frame."""
    f = Flight("pitch", "lqr")
    trim_x = round(1000 * f.modes.level_trim / f.modes.limits.limit_rad)
    f.fly(6.0, lambda t: trim_x + int(100 * math.sin(2 * math.pi * 0.5 * t)))
    assert np.abs(f.deg("theta")).max() < 8.0
    assert not any(f.acting)


@pytest.mark.parametrize("airspeed,alpha", [(math.nan, 0.02), (math.inf, 0.02), (1e6, 0.02), (50.0, math.nan),
                                            (0.0, 0.02)])
def test_air_data_that_cannot_be_right_never_drives_the_nose_down(airspeed, alpha):
    """Finding of the review: NaN/absurd VFR_HUD air data made both edges infeasible and
    protection stepped the elevator nose down every frame. Now θ is protected on the
    nominal airspeed's model and the stick flies inside the envelope."""
    cfg = default_config()
    elev = ElevatorLimits.from_config(cfg)
    prot = longitudinal_protection(cfg, elev, lambda: ENVELOPE)
    prev = 0.0
    for _ in range(50):   # level, no rate: a neutral stick is nowhere near a limit
        cmd, acted = prot.limit(0.0, Measurement(0.0, 0.0, 0.0, airspeed, alpha, 50.0), prev)
        assert cmd == 0.0 and not acted
    # at the upper edge, full nose-up stick: still bounded, nose down only as much as θ needs
    cmd, acted = prot.limit(-elev.limit_rad, Measurement(math.radians(10.0), 0.0, 0.0, airspeed, alpha, 50.0),
                            -0.05)
    assert acted and -elev.limit_rad < cmd < 0.05
