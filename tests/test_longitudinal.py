"""The longitudinal model: trim (it stays trimmed), the linear model's modes against the
nonlinear response, one aircraft = a batch bit for bit (the one kernel), the actuators'
limits, the engine's bounds (holdable pitch, speed-change time) and the ``rlpilot trim``
command."""

import math

import numpy as np
import pytest
from scipy.optimize import curve_fit

from rlpilot.cli import main as cli_main
from rlpilot.sim.aircraft import default_config
from rlpilot.sim.disturbance import GustConfig
from rlpilot.sim.longitudinal import (LongParams, LongPlant, derivatives, holdable_pitch_range,
                                      linearize, modes, speed_change_time_s, thrust_n, trim,
                                      trim_arrays)

RAD = math.pi / 180


@pytest.mark.parametrize("v, gamma_deg", [(42, 0), (50, 0), (60, 0), (50, 3), (50, -3)])
def test_a_trimmed_aircraft_stays_trimmed_for_60_s(v, gamma_deg):
    plant = LongPlant()
    plant.reset(v, gamma_deg * RAD)
    th0, de, thr = plant.theta, plant.elevator, plant.throttle
    worst_theta = worst_v = 0.0
    for _ in range(3000):
        plant.step(de, thr)
        worst_theta = max(worst_theta, abs(plant.theta - th0))
        worst_v = max(worst_v, abs(plant.airspeed_m_s - v))
    assert math.degrees(worst_theta) < 0.01 and worst_v < 0.01
    assert plant.time_s == pytest.approx(60.0)
    assert plant.h == pytest.approx(v * math.sin(gamma_deg * RAD) * 60.0, abs=0.05)
    assert plant.gamma_rad == pytest.approx(gamma_deg * RAD, abs=1e-9)


def test_the_trim_balances_every_force_and_moment_and_matches_the_reference_model():
    p = LongParams.from_config()
    for v in (42.0, 50.0, 60.0):
        t = trim(airspeed_m_s=v)
        d = derivatives(t.u, t.w, 0.0, t.theta_rad, t.elevator_rad, t.throttle, p)
        assert max(abs(x) for x in d[:3]) < 1e-9 and d[3] == 0.0 and abs(d[5]) < 1e-9
        assert thrust_n(t.throttle, v, p) == pytest.approx(t.thrust_n, rel=1e-12)
    t = trim()  # the independent model of findings: alpha -0.28 deg, elevator +2.36 deg at 50 m/s
    assert math.degrees(t.alpha_rad) == pytest.approx(-0.285, abs=0.01)
    assert math.degrees(t.elevator_rad) == pytest.approx(2.356, abs=0.01)
    assert 0.45 <= t.throttle <= 0.55  # the engine is sized for about half throttle at 50 m/s
    # lift carries the weight less the thrust's share; qbar S CL0 alone is 1.5 % over it
    assert t.airspeed_m_s == 50.0 and t.gamma_rad == 0.0 and t.theta_rad == t.alpha_rad


def test_the_trim_refuses_what_the_engine_cannot_hold_with_one_line():
    for gamma_deg, word in ((10.0, "too steep a climb"), (-12.0, "too steep a descent")):
        with pytest.raises(ValueError) as e:
            trim(airspeed_m_s=50.0, gamma_rad=gamma_deg * RAD)
        assert "expected a trim throttle in 0..1" in str(e.value) and word in str(e.value)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="expected a positive, finite airspeed"):
        trim(airspeed_m_s=-5.0)


def _fit_short_period(t, q):
    def model(t, a, sigma, wd, phi, c0, c1):
        return a * np.exp(-sigma * t) * np.cos(wd * t + phi) + c0 + c1 * t
    popt, _ = curve_fit(model, t, q, p0=(q[0], 2.0, 3.0, 0.0, 0.0, 0.0), maxfev=20000)
    sigma, wd = popt[1], abs(popt[2])
    wn = math.hypot(sigma, wd)
    return wn, sigma / wn


def test_the_linear_modes_match_the_nonlinear_response_to_a_small_doublet():
    m = modes(linearize()[0])
    plant = LongPlant()
    de0, thr0, v0 = plant.elevator, plant.throttle, plant.airspeed_m_s
    ts, q, v = [], [], []
    for k in range(6000):  # 120 s: a 0.3 deg doublet of 0.2 + 0.2 s, then hands off
        tk = k * plant.dt
        cmd = de0 + 0.3 * RAD * ((0.2 <= tk < 0.4) - (0.4 <= tk < 0.6))
        plant.step(cmd, thr0)
        ts.append(plant.time_s)
        q.append(plant.q)
        v.append(plant.airspeed_m_s - v0)
    ts, q, v = np.array(ts), np.array(q), np.array(v)
    # short period: q over the 3 s after the doublet
    sel = (ts >= 0.62) & (ts <= 3.6)
    wn, zeta = _fit_short_period(ts[sel] - ts[sel][0], q[sel])
    assert wn == pytest.approx(m.short_period_wn, rel=0.03)
    assert zeta == pytest.approx(m.short_period_zeta, abs=0.03)
    # phugoid: the airspeed's peaks after the short period has died out
    late = ts > 5.0
    vv, tt = v[late], ts[late]
    peaks = [i for i in range(1, len(vv) - 1) if vv[i] > vv[i - 1] and vv[i] >= vv[i + 1] and vv[i] > 0]
    assert len(peaks) >= 3
    period = np.mean(np.diff(tt[peaks]))
    assert period == pytest.approx(m.phugoid_period_s, rel=0.02)
    dec = math.log(vv[peaks[0]] / vv[peaks[1]])
    zeta_ph = dec / math.sqrt(4 * math.pi**2 + dec**2)
    assert zeta_ph == pytest.approx(m.phugoid_zeta, abs=0.01)
    # the published orientation figures of an independent model
    assert m.short_period_wn == pytest.approx(4.1, abs=0.1) and m.short_period_zeta == pytest.approx(0.56, abs=0.02)
    assert m.phugoid_period_s == pytest.approx(26.0, abs=1.0) and m.phugoid_zeta == pytest.approx(0.10, abs=0.02)


def test_one_aircraft_and_a_batch_agree_bit_for_bit():
    rng = np.random.default_rng(3)
    n = 4
    aero = rng.uniform(0.8, 1.2, (n, 4))
    mass, thrust = rng.uniform(0.9, 1.1, n), rng.uniform(0.85, 1.15, n)
    lag, tlag = np.array([0.0, 0.05, 0.02, 0.0]), np.array([0.3, 0.0, 0.5, 0.1])
    batch = LongPlant(n=n, aero_scale=aero, mass_scale=mass, thrust_scale=thrust, lag_s=lag,
                      throttle_lag_s=tlag, gust=GustConfig(1.5), rng=np.random.default_rng(0))
    speeds, gammas = np.array([42.0, 50.0, 55.0, 60.0]), np.array([0.0, 0.03, -0.04, 0.0])
    batch.reset(speeds, gammas)
    ones = [LongPlant(aero_scale=tuple(aero[i]), mass_scale=float(mass[i]),
                      thrust_scale=float(thrust[i]), lag_s=float(lag[i]),
                      throttle_lag_s=float(tlag[i])) for i in range(n)]
    for i, p in enumerate(ones):
        p.reset(float(speeds[i]), float(gammas[i]))
    for k in range(400):
        de = rng.uniform(-0.2, 0.2, n)  # beyond the servo's limits and rate, and the throttle's
        thr = rng.uniform(-0.5, 1.5, n)
        gust = batch.alpha_gust
        for i, p in enumerate(ones):
            p.alpha_gust = float(gust[i])
            p.step(float(de[i]), float(thr[i]))
        batch.step(de, thr)
        for i, p in enumerate(ones):
            for name in ("u", "w", "q", "theta", "x", "h", "elevator", "throttle"):
                assert getattr(p, name) == getattr(batch, name)[i], (k, i, name)
    assert all(type(p.theta) is float and type(p.h) is float for p in ones)


def test_reset_some_retrims_only_the_chosen_aircraft():
    batch = LongPlant(n=3)
    batch.reset(np.array([45.0, 50.0, 55.0]))
    for _ in range(50):
        batch.step(batch.elevator + 0.01, np.full(3, 0.9))
    before = batch.u.copy()
    batch.reset_some([1], 52.0, 0.02, mass_scale=1.1, thrust_scale=0.9)
    one = LongPlant(mass_scale=1.1, thrust_scale=0.9)
    one.reset(52.0, 0.02)
    assert batch.u[1] == one.u and batch.theta[1] == one.theta and batch.throttle[1] == one.throttle
    assert batch.u[0] == before[0] and batch.u[2] == before[2]
    u_before = batch.u.copy()
    with pytest.raises(ValueError, match="expected a trim throttle in 0..1"):
        batch.reset_some([2], 60.0, 0.1, mass_scale=1.1)
    assert np.array_equal(batch.u, u_before) and batch.mass_scale[2] == 1.0  # nothing changed
    with pytest.raises(ValueError, match="expected a batched plant"):
        LongPlant().reset_some([0], 50.0, 0.0)


def test_the_actuators_never_leave_their_limits_or_move_faster():
    cfg = default_config()
    plant = LongPlant(n=64)
    rng = np.random.default_rng(2)
    lim, rate = cfg.actuator.limit_rad, cfg.actuator.rate_limit_rad_s * plant.dt
    trate = cfg.throttle.rate_limit_per_s * plant.dt
    for _ in range(300):
        e0, t0 = plant.elevator.copy(), plant.throttle.copy()
        plant.step(rng.uniform(-1, 1, 64), rng.uniform(-2, 3, 64))
        assert np.all(np.abs(plant.elevator) <= lim) and np.all((plant.throttle >= 0) & (plant.throttle <= 1))
        assert np.all(np.abs(plant.elevator - e0) <= rate + 1e-15)
        assert np.all(np.abs(plant.throttle - t0) <= trate + 1e-15)


def test_the_engine_holds_at_least_4_deg_either_way_at_50_m_s_and_no_more():
    lo, hi = holdable_pitch_range(None, 50.0)
    assert math.degrees(lo) <= -4.0 and math.degrees(hi) >= 4.0
    t_hi = trim(airspeed_m_s=50.0, gamma_rad=hi - trim().alpha_rad - 0.01 * RAD)
    assert t_hi.throttle <= 1.0
    with pytest.raises(ValueError):
        trim(airspeed_m_s=50.0, gamma_rad=hi - trim().alpha_rad + 0.3 * RAD)
    with pytest.raises(ValueError):
        trim(airspeed_m_s=50.0, gamma_rad=lo - trim().alpha_rad - 0.3 * RAD)


def test_speed_change_times_are_finite_and_physically_plausible():
    cfg = default_config()
    p = LongParams.from_config(cfg)
    up, down = speed_change_time_s(cfg, 50.0, 55.0), speed_change_time_s(cfg, 55.0, 50.0)
    up10, down10 = speed_change_time_s(cfg, 45.0, 55.0), speed_change_time_s(cfg, 55.0, 45.0)
    for t in (up, down, up10, down10):
        assert 2.0 < t < 30.0
    assert up10 > up and down10 > down
    # never faster than the largest excess force allows (full thrust at 45 m/s, no drag)
    t45 = trim(cfg, 45.0)
    a_max = thrust_n(1.0, 45.0, p) / p.mass_kg
    assert up10 > 9.5 / a_max
    assert t45.throttle < 1.0
    # 100 m/s is out of the engine's reach at constant pitch
    assert speed_change_time_s(cfg, 50.0, 100.0, max_time_s=60.0) == math.inf


def test_the_thrust_is_the_throttles_at_the_states_airspeed():
    p = LongParams.from_config()
    a = derivatives(50.0, 1.0, 0.1, 0.05, 0.03, 0.6, p, 0.01)
    b = derivatives(50.0, 1.0, 0.1, 0.05, 0.03, 0.0, p, 0.01)
    assert a[0] - b[0] == pytest.approx(thrust_n(0.6, math.hypot(50.0, 1.0), p) / p.mass_kg, rel=1e-12)
    assert a[1:] == b[1:]


def test_rlpilot_trim_prints_the_table_and_refuses_bad_input(capsys):
    assert cli_main(["trim", "--table"]) == 0
    out = capsys.readouterr().out
    for text in ("42 m/s", "50 m/s", "60 m/s", "-0.285", "2.356", "phugoid period (s)", "holdable"):
        assert text in out
    assert cli_main(["trim", "--airspeed", "50", "--gamma-deg", "9"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rlpilot trim: error: expected a trim throttle in 0..1") and err.count("\n") == 1
    assert cli_main(["trim", "--airspeed", "-3"]) == 2
    assert "expected --airspeed in (0, 150]" in capsys.readouterr().err


# --- the one kernel: a batch of one is one aircraft ------------------------------------------
@pytest.mark.parametrize("gust", [0.0, 1.5])
def test_a_batch_of_one_is_one_aircraft_bit_for_bit(gust):
    rng = np.random.default_rng(7)
    kw = dict(aero_scale=(0.9, 1.1, 1.05, 0.95), mass_scale=1.05, thrust_scale=0.9, lag_s=0.02,
              throttle_lag_s=0.2, gust=GustConfig(gust))
    one = LongPlant(rng=np.random.default_rng(0), **kw)
    batch = LongPlant(n=1, rng=np.random.default_rng(0), **kw)
    one.reset(47.0, 0.01)
    batch.reset(47.0, 0.01)
    names = ("u", "w", "q", "theta", "x", "h", "elevator", "throttle", "alpha_rad", "climb_m_s")
    for k in range(300):
        de, thr = float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.5, 1.5))
        one.alpha_gust = float(batch.alpha_gust[0])
        one.step(de, thr)
        batch.step(np.array([de]), np.array([thr]))
        for name in names:
            assert getattr(one, name) == getattr(batch, name)[0], (k, name)
    assert all(type(getattr(one, name)) is float for name in names)


def test_one_aircrafts_trim_is_its_row_of_a_batchs_trim_and_is_remembered():
    rng = np.random.default_rng(2)
    aero, mass = rng.uniform(0.8, 1.2, (50, 4)), rng.uniform(0.9, 1.1, 50)
    v, g = rng.uniform(40, 62, 50), rng.uniform(-0.08, 0.08, 50)
    batch = trim_arrays(LongParams.from_config(None, aero, mass), v, g)
    for i in range(50):
        p = LongPlant(aero_scale=tuple(aero[i]), mass_scale=float(mass[i]))
        t = p._trim_arrays(float(v[i]), float(g[i]))
        assert (t.alpha_rad, t.elevator_rad, t.throttle, t.u, t.w) == tuple(
            float(x[i]) for x in (batch.alpha_rad, batch.elevator_rad, batch.throttle, batch.u, batch.w))
        assert type(t.throttle) is float and t is p._trim_arrays(float(v[i]), float(g[i]))  # remembered
    grid = trim_arrays(LongParams.from_config(), v[:5, None] + 0.0 * g[None, :3], g[None, :3])
    assert grid.throttle.shape == (5, 3) and grid.throttle[2, 1] == trim_arrays(
        LongParams.from_config(), float(v[2]), float(g[1])).throttle


def test_the_pitch_flight_processes_do_not_import_numba():
    import subprocess
    import sys

    code = ("import sys, rlpilot, rlpilot.autopilot.service, rlpilot.sitl.cli, rlpilot.sim.plant\n"
            "from rlpilot.sim.plant import Plant; Plant().step(0.0)\n"
            "print('numba' in sys.modules)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip().splitlines()[-1] == "False"
