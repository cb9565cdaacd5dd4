"""Physics against closed-form answers: short-period response, trim, servo limits,
batched == scalar stepping, the seed-exact (undamped) model, and config errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlpilot.sim.actuator import ServoParams, servo_step
from rlpilot.sim.aircraft import ConfigError, config_from_dict, default_config, load_config
from rlpilot.sim.dynamics import PlantParams, linearised, short_period, trim_elevator
from rlpilot.sim.plant import Plant

DEG = math.pi / 180.0


def fast_servo_config(**extra):
    """The default aircraft with a servo so fast that an elevator step is a true step."""
    return default_config().replace(actuator={"rate_limit_deg_s": 1e9, "limit_deg": 15.0}, **extra)


def closed_form_step(t, wn, zeta, gain):
    """theta(t) - theta(0) of theta'' + 2 zeta wn theta' + wn^2 theta = wn^2 * gain (unit
    step input scaled to a final value ``gain``), from rest."""
    wd = wn * math.sqrt(1.0 - zeta**2)
    return gain * (1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)))


def fly_elevator_step(cfg, d_elevator_rad, seconds=4.0):
    plant = Plant(cfg)
    plant.reset(0.0, 0.0)
    trim = plant.elevator
    n = int(round(seconds / plant.dt))
    theta = [plant.theta]
    for _ in range(n):
        plant.step(trim + d_elevator_rad)
        theta.append(plant.theta)
    return np.arange(n + 1) * plant.dt, np.array(theta), plant


def test_short_period_values_match_design_doc():
    wn, zeta = short_period(PlantParams.from_config())
    assert wn == pytest.approx(3.672, abs=5e-4)
    assert zeta == pytest.approx(0.244, abs=5e-4)


def test_small_elevator_step_matches_closed_form_linear_response():
    cfg = fast_servo_config()
    p = PlantParams.from_config(cfg)
    wn, zeta = short_period(p)
    dde = -0.5 * DEG  # half a degree trailing edge up: nose up
    t, theta, _ = fly_elevator_step(cfg, dde)
    gain = -p.cm_de * dde / p.cm_alpha  # steady pitch change for the elevator change
    assert gain > 0
    expected = closed_form_step(t, wn, zeta, gain)
    # RK4 at h = 5 ms: agreement to ~1e-7 of the step
    assert np.max(np.abs(theta - expected)) < 1e-6 * abs(gain) + 1e-12


def test_fitted_frequency_and_damping_of_simulated_step():
    """Identify wn and zeta from the trace alone (peak time, overshoot, period)."""
    cfg = fast_servo_config()
    t, theta, plant = fly_elevator_step(cfg, -0.3 * DEG, seconds=6.0)
    final = -plant.params.cm_de * (-0.3 * DEG) / plant.params.cm_alpha
    y = theta / final
    # interpolate the first peak with a parabola through the three samples around it
    i = int(np.argmax(y[: int(2.0 / plant.dt)]))
    y0, y1, y2 = y[i - 1], y[i], y[i + 1]
    off = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    t_peak = t[i] + off * plant.dt
    peak = y1 - 0.25 * (y0 - y2) * off
    overshoot = peak - 1.0
    zeta = -math.log(overshoot) / math.sqrt(math.pi**2 + math.log(overshoot) ** 2)
    wd = math.pi / t_peak
    wn = wd / math.sqrt(1 - zeta**2)
    assert wn == pytest.approx(3.672, rel=2e-3)
    assert zeta == pytest.approx(0.244, rel=5e-3)


def test_trim_elevator_at_zero_alpha_is_minus_cm0_over_cmde():
    cfg = default_config()
    p = PlantParams.from_config(cfg)
    expected = -cfg.aero.cm0 / cfg.aero.cm_de
    assert trim_elevator(0.0, p) == pytest.approx(expected, rel=1e-15)
    assert math.degrees(expected) == pytest.approx(2.238, abs=1e-3)
    plant = Plant(cfg)
    plant.reset(0.0, 0.0)
    assert plant.elevator == pytest.approx(expected, rel=1e-15)
    for _ in range(500):  # 10 s in trim: nothing moves
        plant.step(expected)
    assert abs(plant.theta) < 1e-12 and abs(plant.q) < 1e-12


@pytest.mark.parametrize("theta_deg", [-8.0, -2.0, 3.0, 8.0])
def test_trim_at_pitch_holds_that_pitch(theta_deg):
    p = PlantParams.from_config()
    th = theta_deg * DEG
    de = trim_elevator(th, p)
    a, b, c = linearised(p)
    qdot = (a @ np.array([th, 0.0]) + b[:, 0] * de + c)[1]
    assert abs(qdot) < 1e-12


@pytest.mark.parametrize("lag_s", [0.0, 0.05, 0.2])
def test_servo_never_exceeds_saturation_or_rate_limit(lag_s):
    act = default_config().actuator
    h = 0.005
    sp = ServoParams.from_actuator(act, h, lag_s)
    rng = np.random.default_rng(int(lag_s * 1000) + 1)
    pos = 0.0
    lim = act.limit_rad
    max_step = act.rate_limit_rad_s * h
    # wild commands: far beyond the limits, steps, noise
    cmds = np.concatenate([rng.uniform(-1.0, 1.0, 2000), np.repeat(rng.uniform(-0.5, 0.5, 40), 50),
                           rng.normal(0.0, 0.05, 2000)])
    for c in cmds:
        new = servo_step(pos, float(c), sp)
        assert -lim <= new <= lim
        assert abs(new - pos) <= max_step * (1 + 1e-12)
        pos = new


def test_servo_limits_hold_in_batched_plant_over_random_commands():
    cfg = default_config()
    n = 64
    rng = np.random.default_rng(3)
    plant = Plant(cfg, n=n, lag_s=rng.uniform(0.0, 0.1, n))
    plant.reset(0.0, 0.0)
    lim = cfg.actuator.limit_rad
    max_frame = cfg.actuator.rate_limit_rad_s * cfg.timing.dt_s
    prev = plant.elevator.copy()
    for _ in range(300):
        plant.step(rng.uniform(-0.6, 0.6, n))
        assert np.all(np.abs(plant.elevator) <= lim)
        assert np.all(np.abs(plant.elevator - prev) <= max_frame * (1 + 1e-12))
        prev = plant.elevator.copy()


def test_servo_lag_is_first_order():
    """With no rate limit, a small step settles like 1 - exp(-t/tau) at the substeps."""
    act = default_config().replace(actuator={"rate_limit_deg_s": 1e9}).actuator
    h, tau = 0.005, 0.05
    sp = ServoParams.from_actuator(act, h, tau)
    pos = 0.0
    for k in range(1, 41):
        pos = servo_step(pos, 0.01, sp)
        assert pos == pytest.approx(0.01 * (1 - math.exp(-k * h / tau)), rel=1e-9)


def test_batched_and_scalar_stepping_agree_exactly():
    cfg = default_config()
    n = 6
    rng = np.random.default_rng(11)
    scales = 1.0 + rng.uniform(-0.2, 0.2, (n, 4))
    lags = np.array([0.0, 0.02, 0.05, 0.0, 0.1, 0.03])
    theta0 = rng.uniform(-0.05, 0.05, n)
    q0 = rng.uniform(-0.01, 0.01, n)
    batch = Plant(cfg, n=n, aero_scale=scales, lag_s=lags)
    batch.reset(theta0, q0)
    singles = []
    for i in range(n):
        p = Plant(cfg, aero_scale=tuple(float(x) for x in scales[i]), lag_s=float(lags[i]))
        p.reset(float(theta0[i]), float(q0[i]))
        singles.append(p)
    cmds = rng.uniform(-0.3, 0.3, (200, n))
    for k in range(200):
        batch.step(cmds[k])
        for i, p in enumerate(singles):
            p.step(float(cmds[k, i]))
        got = np.array([[p.theta, p.q, p.elevator] for p in singles])
        want = np.stack([batch.theta, batch.q, batch.elevator], axis=1)
        assert np.array_equal(got, want), f"frame {k}: scalar and batched differ by {np.abs(got - want).max()}"


def test_seed_exact_model_has_no_damping_term():
    cfg = default_config().replace(pitch_damping=False)
    p = PlantParams.from_config(cfg)
    assert p.cm_q_eff == 0.0
    wn, zeta = short_period(p)
    assert zeta == 0.0 and wn == pytest.approx(3.672, abs=5e-4)
    a, _, _ = linearised(p)
    assert a[1, 1] == 0.0
    # free oscillation about trim keeps its amplitude: the oscillator's energy
    # q^2 + wn^2 theta^2 is conserved over ~12 periods (RK4's own drift is ~1e-9 here)
    plant = Plant(cfg)
    plant.reset(1.0 * DEG, 0.0, elevator=trim_elevator(0.0, p))
    trim = plant.elevator
    energy0 = (wn * plant.theta) ** 2
    energies = []
    for _ in range(int(20.0 / plant.dt)):
        plant.step(trim)
        energies.append(plant.q**2 + (wn * plant.theta) ** 2)
    assert np.max(np.abs(np.array(energies) / energy0 - 1.0)) < 1e-6
    # ... whereas the default model damps it
    damped = Plant(default_config())
    damped.reset(1.0 * DEG, 0.0, elevator=trim)
    for _ in range(int(20.0 / damped.dt)):
        damped.step(trim)
    assert abs(damped.theta) < 1e-3 * DEG


def test_default_config_loads_the_seed_tables():
    cfg = load_config()
    assert cfg.aero.cm0 == 0.05 and cfg.aero.cm_alpha == -0.529 and cfg.aero.cm_de == -1.28
    assert cfg.airframe.iyy_kg_m2 == 907.0 and cfg.pitch_damping is True
    assert cfg.actuator.limit_deg == 15.0 and cfg.actuator.rate_limit_deg_s == 60.0


@pytest.mark.parametrize("text, expected", [
    ("[aero\ncm0 = 0.05\n", "expected valid TOML"),
    ("[aero]\ncm0 = \n", "expected valid TOML"),
    ("[aero]\ncm_zz = 1.0\n", "unknown key 'cm_zz'; expected one of"),
    ("[wings]\nspan_m = 3.0\n", "unknown section 'wings'; expected one of"),
    ("[aero]\ncm0 = \"high\"\n", "cm0: expected a number, got 'high'"),
    ("[timing]\nphysics_substeps = 2.5\n", "physics_substeps: expected an integer"),
    ("[flight_condition]\nairspeed_m_s = -5.0\n", "airspeed_m_s: expected a positive number"),
    ("pitch_damping = 3\n", "pitch_damping: expected true or false"),
    ("aero = 5\n", "[aero]: expected a table"),
])
def test_config_errors_are_one_line_and_say_what_was_expected(tmp_path, text, expected):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_config(f)
    msg = str(exc.value)
    assert expected in msg
    assert "\n" not in msg


def test_missing_config_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read aircraft file"):
        load_config(tmp_path / "nope.toml")


def test_partial_config_overrides_keep_defaults():
    cfg = config_from_dict({"flight_condition": {"airspeed_m_s": 60.0}, "pitch_damping": False})
    assert cfg.flight_condition.airspeed_m_s == 60.0
    assert cfg.aero == default_config().aero and cfg.pitch_damping is False


# -- the one RK4 of sim/plant.py (stages written out) is the textbook RK4 of derivatives() --

def _textbook_step(theta, q, elev, cmd, p, sp, gust, h, substeps):
    """servo_step, then classical RK4 of dynamics.derivatives, per substep (the reference)."""
    from rlpilot.sim.dynamics import derivatives

    for _ in range(substeps):
        elev = servo_step(elev, cmd, sp)
        k1 = derivatives(theta, q, elev, p, gust)
        k2 = derivatives(theta + 0.5 * h * k1[0], q + 0.5 * h * k1[1], elev, p, gust)
        k3 = derivatives(theta + 0.5 * h * k2[0], q + 0.5 * h * k2[1], elev, p, gust)
        k4 = derivatives(theta + h * k3[0], q + h * k3[1], elev, p, gust)
        theta = theta + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        q = q + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return theta, q, elev


def _random_case(rng, n=None):
    size = None if n is None else n
    u = (lambda lo, hi: float(rng.uniform(lo, hi))) if n is None else (lambda lo, hi: rng.uniform(lo, hi, size))
    scale = tuple(float(x) for x in rng.uniform(0.7, 1.3, 4)) if n is None else rng.uniform(0.7, 1.3, (n, 4))
    lag = u(0.0, 0.08)
    cfg = default_config()
    p = PlantParams.from_config(cfg, scale)
    sp = ServoParams.from_actuator(cfg.actuator, 0.01, lag)
    state = (u(-0.3, 0.3), u(-1.0, 1.0), u(-0.3, 0.3), u(-0.4, 0.4), u(-0.05, 0.05))
    return p, sp, state


@pytest.mark.parametrize("n", [None, 64])
def test_the_kernel_is_the_textbook_rk4_on_random_states(n):
    from rlpilot.sim.plant import step_physics

    rng = np.random.default_rng(2024)
    for _ in range(200):
        p, sp, (theta, q, elev, cmd, gust) = _random_case(rng, n)
        substeps = int(rng.integers(1, 5))
        h = 0.02 / substeps
        fused = step_physics(theta, q, elev, cmd, p, sp, gust, h, substeps)
        generic = _textbook_step(theta, q, elev, cmd, p, sp, gust, h, substeps)
        for a, b in zip(fused, generic):
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12), (a, b)


def test_the_kernel_on_a_batch_is_the_kernel_on_each_aircraft_bit_for_bit():
    from rlpilot.sim.plant import step_physics

    rng = np.random.default_rng(7)
    p, sp, (theta, q, elev, cmd, gust) = _random_case(rng, 32)
    batch = step_physics(theta, q, elev, cmd, p, sp, gust, 0.01, 2)
    for i in range(32):
        pi = PlantParams(p.k_per_s2[i], p.cm0[i], p.cm_alpha[i], p.cm_q_eff[i], p.cm_de[i])
        spi = ServoParams(sp.limit_rad, sp.max_step_rad, float(sp.lag_gain[i]))
        one = step_physics(float(theta[i]), float(q[i]), float(elev[i]), float(cmd[i]), pi, spi,
                           float(gust[i]), 0.01, 2)
        assert one == tuple(float(x[i]) for x in batch)


def test_batched_reset_some_restarts_only_those_aircraft_at_their_own_trim():
    from rlpilot.sim.dynamics import trim_elevator

    plant = Plant(default_config(), n=4, rng=np.random.default_rng(0))
    plant.reset(0.01, 0.0)
    for _ in range(10):
        plant.step(np.full(4, 0.03))
    before = (plant.theta.copy(), plant.q.copy(), plant.elevator.copy())
    scale = (1.2, 0.8, 1.0, 1.1)
    plant.reset_some([1, 3], [0.05, -0.02], [0.0, 0.1], aero_scale=[scale, (1.0,) * 4],
                     lag_s=[0.05, 0.0], gust_sigma_m_s=[1.5, 0.0])
    for i in (0, 2):  # the others fly on untouched
        assert (plant.theta[i], plant.q[i], plant.elevator[i]) == tuple(x[i] for x in before)
    assert plant.theta[1] == 0.05 and plant.q[3] == 0.1
    p1 = PlantParams.from_config(default_config(), scale)
    assert plant.elevator[1] == pytest.approx(trim_elevator(0.05, p1), abs=1e-15)
    assert plant.params.cm_de[1] == pytest.approx(default_config().aero.cm_de * 1.1, rel=1e-15)
    assert plant.gust.sigma[1] == 1.5 and plant.gust.sigma[3] == 0.0 and plant.alpha_gust[3] == 0.0
    assert plant.servo.lag_gain[1] < 1.0 and plant.servo.lag_gain[3] == 1.0
    with pytest.raises(ValueError, match="expected a batched plant"):
        Plant(default_config()).reset_some([0], [0.0], [0.0])
