"""The 6-DOF flight layer's pieces, without processes: the quaternion's roll and pitch, the
surface PWM maps, the parameters and their ranges, the new frames on the wire, GUIDED's target
(roll clamp, the thrust note once), MANUAL's envelope protection and the RC channels."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from rlpilot import models
from rlpilot.autopilot.params import Params
from rlpilot.link import messages as M
from rlpilot.link.codec import Decoder, Encoder
from rlpilot.link.messages import (GlobalPositionInt, ServoOutputRaw, SetAttitudeTarget, euler_to_quaternion,
                                   pitch_to_quaternion, quaternion_pitch, quaternion_roll)
from rlpilot.link.pwm import PwmMap, SurfacePwm, ThrottlePwm
from rlpilot.sim.aircraft import default_config

D = math.radians


def _flight():
    return models.get("6dof").flight


def test_the_6dof_model_has_a_flight_layer_the_engines_offer():
    assert "6dof" in models.names("flight")
    fl = _flight()
    assert fl.AIR_DATA and fl.JSBSIM_AIRCRAFT and len(fl.OBS_NAMES) == 21


@pytest.mark.parametrize("roll,pitch", [(30.0, 0.0), (-45.0, 5.0), (20.0, -8.0), (0.0, 3.0), (59.0, 9.9)])
def test_a_quaternion_gives_back_its_roll_and_pitch(roll, pitch):
    q = euler_to_quaternion(D(roll), D(pitch))
    assert math.degrees(quaternion_roll(q)) == pytest.approx(roll, abs=1e-9)
    assert math.degrees(quaternion_pitch(q)) == pytest.approx(pitch, abs=1e-9)
    # a yaw part changes neither (GUIDED ignores it, as ArduPlane's)
    qy = euler_to_quaternion(D(roll), D(pitch), D(123.0))
    assert math.degrees(quaternion_roll(qy)) == pytest.approx(roll, abs=1e-9)
    assert math.degrees(quaternion_pitch(qy)) == pytest.approx(pitch, abs=1e-9)


def test_a_pitch_only_target_is_the_same_quaternion_as_before():
    for p in (-0.1, 0.0, 0.05, 0.17):
        assert euler_to_quaternion(0.0, p) == pitch_to_quaternion(p)


def test_surface_pwm_maps_norms_with_the_rudder_flipped_to_nose_right():
    surfaces, thr = _flight().surface_pwms(default_config())
    ail, elev, rud = surfaces
    for s in (ail, elev):
        assert (s.to_pwm(-1.0), s.to_pwm(0.0), s.to_pwm(1.0)) == (1100, 1500, 1900)
        assert s.to_norm(1700) == (pytest.approx(0.5), False)
    # JSBSim's rudder norm is positive nose left; on the wire positive (high PWM) is nose right
    assert rud.to_pwm(-1.0) == 1900 and rud.to_pwm(1.0) == 1100
    assert rud.to_norm(1900)[0] == pytest.approx(-1.0)
    assert rud.to_norm(2500) == (pytest.approx(-1.0), True)  # clamped, and says so
    assert isinstance(thr, ThrottlePwm) and thr.to_pwm(0.5) == 1500
    rev = SurfacePwm(PwmMap(reversed=True))
    assert rev.to_pwm(0.5) == 1300 and rev.to_norm(1300)[0] == pytest.approx(0.5)


def test_the_parameters_and_their_ranges():
    cfg = default_config()
    specs = {s.name: s for s in _flight().param_specs(cfg)}
    assert specs["ROLL_LIMIT_DEG"].default == 45.0 and (specs["ROLL_LIMIT_DEG"].lo, specs["ROLL_LIMIT_DEG"].hi) == (0, 60)
    assert specs["AIL_LIM_DEG"].hi == cfg.aileron.limit_deg and specs["RUD_LIM_DEG"].hi == cfg.rudder.limit_deg
    assert specs["AIL_RATE_DEGS"].hi == cfg.aileron.rate_limit_deg_s
    assert all(len(n) <= 16 for n in specs)
    prm = Params(list(specs.values()), None, rules=_flight().PARAM_RULES)
    assert prm.set("ROLL_LIMIT_DEG", 61.0) is not None and prm["ROLL_LIMIT_DEG"] == 45.0  # refused, unchanged
    assert prm.set("ROLL_LIMIT_DEG", math.nan) is not None
    assert prm.set("ROLL_LIMIT_DEG", 30.0) is None and prm["ROLL_LIMIT_DEG"] == 30.0
    assert prm.set("AIL_LIM_DEG", 25.0) is not None  # beyond the servo's travel
    assert prm.set("THR_MIN", 100.0) is not None     # a rule: THR_MIN < THR_MAX


@pytest.mark.parametrize("aircraft,lo,hi,cruise", [(None, 42.0, 60.0, 50.0), ("jsbsim:c172p", 35.0, 55.0, 50.0),
                                                   ("jsbsim:J3Cub", 25.0, 35.0, 30.0)])
def test_the_airspeed_envelope_and_the_cruise_are_the_aircrafts(aircraft, lo, hi, cruise):
    cfg, args = default_config(), SimpleNamespace(aircraft=aircraft)
    if aircraft is None:  # the seed's: its aircraft file's envelope about its flight condition
        env = cfg.envelope
        lo, hi, cruise = env.airspeed_min_m_s, env.airspeed_max_m_s, cfg.flight_condition.airspeed_m_s
    specs = {s.name: s for s in _flight().param_specs(cfg, args)}
    assert (specs["ARSPD_FBW_MIN"].default, specs["ARSPD_FBW_MAX"].default) == (lo, hi)
    assert _flight().cruise_airspeed_m_s(args, cfg) == cruise and lo <= cruise <= hi


def test_channel_limits_saturate_and_rate_limit_each_channel_in_its_units():
    cfg = default_config()
    vals = {s.name: s.default for s in _flight().param_specs(cfg)}
    vals.update(ELEV_LIM_DEG=7.5, ELEV_RATE_DEGS=60.0, AIL_LIM_DEG=10.0)
    lim = _flight().channel_limits(cfg, vals)
    out = lim.apply((1.0, 1.0, 2.0, -1.0), (0.0, 0.0, 0.5, 0.0))
    # aileron ±10/20 norm, 60 deg/s of 20 deg travel = 3 norm/s: 0.06 a frame; elevator 0.08; rudder 0.048
    assert out == pytest.approx((0.06, 0.08, 0.51, -0.048))
    out = lim.apply((1.0, 1.0, 2.0, -1.0), (0.49, 0.49, 1.0, -0.99))
    assert out == pytest.approx((0.5, 0.5, 1.0, -1.0))  # each at its stop
    vals["THR_MIN"] = 100.0
    with pytest.raises(ValueError, match="THR_MIN must stay below THR_MAX"):
        _flight().channel_limits(cfg, vals)


def test_global_position_int_and_four_servos_round_trip_through_pymavlink():
    from pymavlink.dialects.v20 import common as ref

    enc, dec = Encoder(1, 25), Decoder()
    data = enc.global_position_int(40, -35.363261, 149.16523, 584.25, 1.5, 50.0, -2.5, 0.75, D(271.0))
    g = dec.decode(data)[0]
    assert type(g) is GlobalPositionInt and g.time_boot_ms == 40
    assert (g.lat_deg, g.lon_deg) == pytest.approx((-35.363261, 149.16523), abs=1e-7)
    assert (g.alt_m, g.relative_alt_m, g.vn_m_s, g.ve_m_s, g.vd_m_s) == pytest.approx((584.25, 1.5, 50, -2.5, 0.75))
    assert math.degrees(g.heading_rad) == pytest.approx(271.0)
    r = ref.MAVLink(None).decode(bytearray(data))
    assert (r.lat, r.lon, r.alt, r.relative_alt, r.vx, r.vy, r.vz, r.hdg) == (-353632610, 1491652300, 584250, 1500,
                                                                             5000, -250, 75, 27100)
    s = dec.decode(enc.servo_output_raw(20_000, 1600, 1300, 1450, 1550))[0]
    assert type(s) is ServoOutputRaw and (s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw) == (1450, 1600, 1300,
                                                                                                       1550)
    r = ref.MAVLink(None).decode(bytearray(enc.servo_output_raw(20_000, 1600, 1300, 1450, 1550)))
    assert (r.servo1_raw, r.servo2_raw, r.servo3_raw, r.servo4_raw) == (1450, 1600, 1300, 1550)
    a = ref.MAVLink(None).decode(bytearray(enc.attitude(20, 0.1, 0.2, 0.3, -0.4, 0.5, 0.6)))
    assert (a.roll, a.pitch, a.yaw, a.rollspeed, a.pitchspeed, a.yawspeed) == pytest.approx((0.3, 0.1, -0.4, 0.5, 0.2,
                                                                                             0.6))


def test_the_autopilot_decodes_a_whole_announced_6dof_frame_and_the_aircraft_ids():
    from rlpilot.autopilot.sim_port import SimPort
    from rlpilot.sim.sixdof.fdm import aircraft_id, aircraft_named

    frames = SimpleNamespace(aircraft="jsbsim:c172p", aircraft_id=aircraft_id("jsbsim:c172p"),
                             aircraft_named=aircraft_named)
    sim_enc = Encoder(M.SIM_SYSTEM, M.SIM_COMPONENT)
    port = SimPort(SimpleNamespace(target=None), None)
    ann = port.announcement(models.get("6dof"), frames, 0)
    data = (sim_enc.model(3) + sim_enc.named_value_int(M.AIRCRAFT_VALUE_NAME, aircraft_id("seed"))
            + sim_enc.vfr_hud(50.0, 50.0, 90, 40, 100.0, 0.0) + sim_enc.global_position_int(0, -35.0, 149.0, 500.0, 0.0,
                                                                                             50.0, 0.0, 0.0, 0.0)
            + sim_enc.attitude(0, 0.01, 0.0))
    got = port.dec.decode(data)  # the simulator's first-second datagram: all five
    assert [type(m).__name__ for m in got][-1] == "Attitude" and len(got) == 5
    assert [(m.name, m.value) for m in Decoder().decode(ann)] == [("RLP_MODEL", 3), ("RLP_ACFT", frames.aircraft_id)]
    assert port.announced_aircraft(aircraft_id("seed"), frames).severity == "critical" and port.refused
    assert port.announced_aircraft(aircraft_id("seed"), frames) is None  # the same again: nothing new to say
    assert port.announced_aircraft(frames.aircraft_id, frames).severity == "notice" and not port.refused
    assert aircraft_named(aircraft_id("jsbsim:c172p")) == "jsbsim:c172p" and aircraft_named(12345) == "unknown (12345)"
    assert -2**31 <= aircraft_id("jsbsim:c172p") < 2**31 and aircraft_id("seed") != aircraft_id("jsbsim:c172p")


def _frames():
    from rlpilot.models.sixdof.flight_frames import SixDofFrames

    return SixDofFrames((), ThrottlePwm(), (0.0, 0.1, 0.5, 0.0), 15.0)


def _svc(roll_limit: float = 45.0):
    svc = SimpleNamespace(params={"ROLL_LIMIT_DEG": roll_limit}, goal=None, roll_goal=None)
    svc.set_goal = lambda pitch, roll=0.0: (setattr(svc, "goal", pitch), setattr(svc, "roll_goal", roll))
    return svc


def test_guided_takes_roll_from_the_quaternion_clamps_it_and_notes_the_thrust_once():
    from rlpilot.models.sixdof.flight_frames import THRUST_NOTE

    fr, svc = _frames(), _svc()
    mavproxy = 7  # MAVProxy's `attitude`: the body rates ignored, the thrust not
    m = SetAttitudeTarget(type_mask=mavproxy, q=euler_to_quaternion(D(30.0), D(2.0), D(90.0)), thrust=0.9)
    ev = fr.attitude_target(svc, m, D(2.0))
    assert math.degrees(svc.roll_goal) == pytest.approx(30.0) and math.degrees(svc.goal) == pytest.approx(2.0)
    assert [e.text for e in ev] == [THRUST_NOTE]
    assert fr.attitude_target(svc, m, D(2.0)) == []  # said once
    m = SetAttitudeTarget(type_mask=M.PITCH_ONLY_MASK, q=euler_to_quaternion(D(-70.0), 0.0))
    ev = fr.attitude_target(svc, m, 0.0)
    assert math.degrees(svc.roll_goal) == pytest.approx(-45.0)
    assert [e.text for e in ev] == ["roll -70.00 deg clamped to -45.00"]
    fr2 = _frames()
    assert fr2.attitude_target(svc, SetAttitudeTarget(type_mask=M.PITCH_ONLY_MASK, q=pitch_to_quaternion(0.0)),
                               0.0) == []  # the thrust ignored by its own bit: nothing to say


def _protection(roll_limit=45.0):
    from rlpilot.models.sixdof.flight_modes import SixDofProtection
    from rlpilot.models.sixdof.pid import gains_for

    cfg = default_config()
    vals = {s.name: s.default for s in _flight().param_specs(cfg)}
    vals.update(ELEV_LIM_DEG=15.0, ELEV_RATE_DEGS=60.0)
    lim = _flight().channel_limits(cfg, vals)
    return SixDofProtection(lim, gains_for("seed"), (0.0, 0.14, 0.47, 0.0), lambda: (D(-10), D(10)), D(12.0),
                            D(roll_limit))


def _m(**kw):
    from rlpilot.models.sixdof.flight_modes import SixDofMeasurement

    s = dict(phi=0.0, theta=0.0, psi=0.0, p=0.0, q=0.0, r=0.0, alpha=D(2.0), beta=0.0, airspeed_m_s=50.0)
    s.update(kw)
    return SixDofMeasurement(s, (0.0, 0.0, 50.0))


def test_manual_protection_leaves_the_stick_alone_away_from_the_edges():
    prot = _protection()
    for m in (_m(), _m(phi=D(30), p=D(5)), _m(theta=D(5), q=D(2)), _m(phi=D(-40))):
        for stick in ((1.0, -1.0, 1.0, 1.0), (-1.0, 1.0, 0.0, -1.0), (0.3, -0.2, 0.5, 0.0)):
            if m.s["phi"] < D(-30) and stick[0] < 0:
                continue  # rolling further left at -40 deg: the edge is near (below)
            assert prot.limit(stick, m, stick) == (stick, False)


def test_manual_protection_bounds_the_aileron_rolling_past_the_bank_limit_only_that_way():
    prot = _protection(45.0)
    m = _m(phi=D(48), p=D(20))  # the edge is 50: rolling right into it
    (ail, elev, thr, rud), acted = prot.limit((1.0, 0.1, 0.6, 0.2), m, (1.0, 0.1, 0.6, 0.2))
    assert acted and ail < 0.0 and (elev, thr, rud) == (0.1, 0.6, 0.2)  # it rolls back; the rest untouched
    assert prot.limit((-0.5, 0.1, 0.6, 0.2), m, (0, 0, 0, 0)) == ((-0.5, 0.1, 0.6, 0.2), False)  # away: at once
    (ail, *_), acted = _protection(45.0).limit((-1.0, 0.0, 0.5, 0.0), _m(phi=D(-48), p=D(-20)), (0, 0, 0, 0))
    assert acted and ail > 0.0  # the mirror image
    prot.roll_limit_rad = D(20.0)  # ROLL_LIMIT_DEG set lower: the edge moves with it
    assert prot.limit((1.0, 0.0, 0.5, 0.0), _m(phi=D(30)), (0, 0, 0, 0))[1]


def test_manual_protection_stops_the_nose_at_the_pitch_edges_and_short_of_the_stall():
    prot = _protection()
    (_, elev, *_), acted = prot.limit((0.0, -1.0, 0.5, 0.0), _m(theta=D(14), q=D(5)), (0, 0, 0, 0))
    assert acted and elev > 0.0  # full nose-up stick near θ = 15: the elevator pushes the nose down
    (_, elev, *_), acted = prot.limit((0.0, 1.0, 0.5, 0.0), _m(theta=D(-14), q=D(-5)), (0, 0, 0, 0))
    assert acted and elev < 0.14  # full nose-down stick near θ = -15: less nose down than level trim
    (_, elev, *_), acted = prot.limit((0.0, -1.0, 0.5, 0.0), _m(theta=D(2), alpha=D(10.5), q=D(3)), (0, 0, 0, 0))
    assert acted and elev > -1.0  # α 10.5 rising, the edge 11: the stick is bounded
    assert prot.limit((0.0, 1.0, 0.5, 0.0), _m(theta=D(2), alpha=D(10.5), q=D(3)), (0, 0, 0, 0))[1] is False


class _Fc:
    def __init__(self, limits):
        self.limits = limits
        self.controller = SimpleNamespace(name="lqr", reset=lambda: None)
        self.previous = None

    def reset(self, initial=None):
        self.previous = initial

    def step(self, m):
        return (0.0, 0.1, 0.5, 0.0)


def _modes():
    from rlpilot.models.sixdof.flight_modes import SixDofModes

    prot = _protection()
    surfaces, thr = _flight().surface_pwms(default_config())
    level = (0.0, 0.14, 0.47, 0.0)
    modes = SixDofModes(_Fc(prot.limits), None, level, lambda: (D(-10), D(10)), surfaces=surfaces, throttle_pwm=thr,
                        protection=prot)
    modes.reset(level)
    return modes


def _rc(ch1=65535, ch2=65535, ch3=65535, ch4=65535):
    return (ch1, ch2, ch3, ch4) + (65535,) * 14


def test_fbwa_sticks_are_angle_demands_and_rc3_the_throttle():
    from rlpilot.models.sixdof.flight_modes import STICK_TIMEOUT_S

    modes = _modes()
    modes.rc_override(_rc(1700, 1300, 1500), 100.0)
    m = modes._stick_goals(_m(), 100.5)
    assert [math.degrees(g) for g in m.goals[:2]] == pytest.approx([22.5, 5.0])  # half right, half nose up
    assert modes._stick_goals(_m(), 100.0 + STICK_TIMEOUT_S + 0.1).goals == (0.0, 0.0, 50.0)  # gone: the target's
    cmd = modes.step(_m(), 100.1)
    assert cmd[2] == pytest.approx(0.48)  # 0.47 toward RC 3's 0.5, at the throttle's rate limit (0.5/s)
    modes.rc_override(_rc(0, 0, 0), 100.2)  # 0 releases a channel (as ArduPilot)
    assert modes._stick_goals(_m(), 100.3).goals == (0.0, 0.0, 50.0)


def test_manual_passes_rc_1_to_4_to_the_surfaces_and_trims_a_silent_channel():
    from rlpilot.autopilot.modes import MANUAL

    modes = _modes()
    modes.set_mode(MANUAL)
    modes.rc_override(_rc(1540, 1460, 1900, 1560), 10.0)
    t = modes._manual(_m(), 10.1)
    # rate limited from the level trim: aileron 0.1 (3/s), elevator -0.1 (4/s), throttle +0.01, rudder -0.15 nose right
    assert t == pytest.approx((0.06, 0.14 - 0.08, 0.48, -0.048))
    assert modes.last_raw == pytest.approx((0.1, -0.1, 1.0, -0.15))
    modes.previous = (0.0, 0.14, 0.47, 0.0)
    assert modes._manual(_m(), 10.7) == pytest.approx((0.0, 0.14, 0.47, 0.0))  # 0.6 s silent: trim


def test_a_nan_policy_raises_instead_of_flying_full_deflection():
    from rlpilot.models.sixdof.policy import SixDofPolicyController

    pol = SimpleNamespace(meta={"v_range_m_s": [42.0, 60.0], "observation": {"bound": 10.0}, "aircraft": "seed"},
                          act=lambda o: np.array([np.nan, 0.0, 0.0, 0.0]))
    ctl = SixDofPolicyController(pol)
    s = dict(phi=0.0, theta=0.0, p=0.0, q=0.0, r=0.0, airspeed_m_s=50.0, ug=50.0, vg=0.0, wg=0.0)
    with pytest.raises(ValueError, match="non-finite"):
        ctl.command(s, (0.0, 0.0, 50.0))


def test_set_attitude_refuses_bad_input_in_one_line(capsys):
    from rlpilot.cli import main

    assert main(["set-attitude", "nan", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "rlpilot set-attitude: error: expected a finite roll in degrees, got 'nan'"
    assert main(["set-attitude", "10", "x"]) == 2
    assert "expected a finite pitch in degrees, got 'x'" in capsys.readouterr().err
