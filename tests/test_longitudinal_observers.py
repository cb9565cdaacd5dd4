"""The ``long_rel`` and ``long_est`` observation layouts: the pitching-moment disturbance
observer (both) and the thrust observer (``long_est``) see a plant's trim error at once (0
in steady flight on any plant), follow an elevator or an engine the aircraft lacks, give one
aircraft and a batch the same values, and travel in a policy file's meta; the env and the
flight computer feed them α."""

import math
from functools import partial

import numpy as np
import pytest

from rlpilot.autopilot.disturbance import MomentObserver, ThrustObserver, long_axial_model, long_nominal_model
from rlpilot.autopilot.observation import LONG_LAYOUTS, LongObservationSpec, LongObserver
from rlpilot.autopilot.trim_table import trim_table
from rlpilot.sim.aircraft import default_config
from rlpilot.sim.longitudinal import LongPlant

CFG = default_config()
PLANTS = {"nominal": ((1.0, 1.0, 1.0, 1.0), 1.0, 1.0),
          "heavy-weak": ((1.2, 0.8, 0.8, 0.8), 1.1, 0.85),
          "light-strong": ((0.8, 1.2, 0.8, 1.2), 0.9, 1.15)}
ELEV = LONG_LAYOUTS["long_rel"].index("elevator_trim_rel_scaled")
THR = LONG_LAYOUTS["long_est"].index("throttle_trim_rel_scaled")
assert LONG_LAYOUTS["long_est"].index("elevator_trim_rel_scaled") == ELEV


def _plant(name, v=50.0):
    aero, m, t = PLANTS[name]
    pl = LongPlant(CFG)
    pl.configure(aero_scale=aero, mass_scale=m, thrust_scale=t)
    pl.reset(v, 0.0)
    return pl


def _fly(pl, obs, de, thr, frames, layout_alpha=True):
    o = None
    for _ in range(frames):
        args = (pl.theta, pl.q, pl.airspeed_m_s, 0.0, 50.0, de, thr)
        o = obs.observe(*args, pl.alpha_rad) if layout_alpha else obs.observe(*args)
        pl.step(de, thr)
    return o


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_steady_flight_reads_zero_on_every_plant_where_the_nominal_trim_term_does_not(name):
    pl = _plant(name)
    de, thr = pl.trim_command(50.0, 0.0)
    rel = _fly(pl, LongObserver(LongObservationSpec("long_rel"), trim_table(CFG)), de, thr, 150)
    pl = _plant(name)
    old = _fly(pl, LongObserver(LongObservationSpec(), trim_table(CFG)), de, thr, 150, False)
    assert abs(rel[ELEV]) * 15.0 < 0.01  # degrees of elevator
    if name != "nominal":  # the plant's trim error, which long_default's term carries
        assert abs(old[ELEV]) * 15.0 > 0.5


def test_the_estimate_follows_an_elevator_the_aircraft_lacks():
    """A plant whose elevator is 20 % weaker behaves, at a deflection δe, as if it lacked
    0.2 δe of it (the nominal model's elevator): the estimate comes to that while the
    aircraft moves, without waiting for a pitch error to build up."""
    pl = LongPlant(CFG)
    pl.configure(aero_scale=(1.0, 1.0, 1.0, 0.8))
    pl.reset(50.0, 0.0)
    de, thr = pl.trim_command(50.0, 0.0)
    mo = MomentObserver(long_nominal_model(), 0.2, 0.02)
    mo.update(pl.q, pl.airspeed_m_s, pl.alpha_rad, float(de))  # steady start: the trim error
    for _ in range(60):  # 1.2 s of a 1° pulse above trim
        pl.step(de + math.radians(1.0), thr)
        mo.update(pl.q, pl.airspeed_m_s, pl.alpha_rad, float(de) + math.radians(1.0))
    assert math.degrees(mo.dist) == pytest.approx(-0.2 * math.degrees(de + math.radians(1.0)), abs=0.05)


@pytest.mark.parametrize("name", sorted(PLANTS) + ["weak-engine"])
def test_long_est_takes_the_engine_error_out_of_the_throttle_term(name):
    """A climb at 50 m/s on a 2° flight path, trimmed on the plant itself, its pitch the goal:
    long_est's throttle term is 0 (to 0.001 of full throttle) on the nominal aircraft and on
    a 15 % weaker engine, where long_default's carries the engine's throttle trim error
    (0.12). A mass or moment change moves the plant's α at that pitch, and the nominal
    aircraft needs another throttle at another α: there the term is off by up to 0.02 of
    full throttle (the corner plants; long_default's: 0.09 and 0.135)."""
    aero, m, t = PLANTS.get(name, ((1.0, 1.0, 1.0, 1.0), 1.0, 0.85))
    pl = LongPlant(CFG)
    pl.configure(aero_scale=aero, mass_scale=m, thrust_scale=t)
    pl.reset(50.0, math.radians(2.0))  # the flight-path angle
    de, thr = pl.trim_command(50.0, math.radians(2.0))
    goal = float(pl.theta)
    est = LongObserver(LongObservationSpec("long_est"), trim_table(CFG))
    old = LongObserver(LongObservationSpec(), trim_table(CFG))
    for _ in range(150):
        args = (pl.theta, pl.q, pl.airspeed_m_s, goal, 50.0, float(de), float(thr))
        e, o = est.observe(*args, pl.alpha_rad), old.observe(*args)
        pl.step(de, thr)
    e_thr, o_thr = abs(e[THR]) * 0.5, abs(o[THR]) * 0.5  # fractions of full throttle
    assert abs(e[ELEV]) * 15.0 < 0.01
    if name in ("nominal", "weak-engine"):
        assert e_thr < 0.001
    else:
        assert e_thr < 0.02 and o_thr > 4 * e_thr
    if name != "nominal":
        assert o_thr > 0.08


def test_the_thrust_estimate_follows_an_engine_the_aircraft_lacks():
    """An engine 15 % weaker behaves, at an actual throttle a, as if it lacked 0.15 a of the
    nominal engine's: the estimate comes to that within a second of a throttle step, long
    before the airspeed error would tell."""
    pl = LongPlant(CFG)
    pl.configure(thrust_scale=0.85)
    pl.reset(50.0, 0.0)
    de, thr = (float(x) for x in pl.trim_command(50.0, 0.0))
    to = ThrustObserver(long_axial_model(), 0.3, 0.02)
    cmd = thr + 0.1
    for k in range(100):  # 2 s after a step of 0.1 in the command
        to.update(pl.theta, pl.q, pl.airspeed_m_s, pl.alpha_rad, de, thr if k == 0 else cmd)
        pl.step(de, cmd)
    assert to.actual == pytest.approx(float(pl.throttle), abs=0.002)  # the nominal actuator tracks the plant's
    assert to.dist == pytest.approx(-0.15 * to.actual, abs=0.01)
    assert abs(pl.airspeed_m_s - 50.0) < 1.0


@pytest.mark.parametrize("layout", ["long_rel", "long_est"])
def test_one_aircraft_and_a_batch_give_the_same_observations(layout):
    rng = np.random.default_rng(5)
    spec = LongObservationSpec(layout)
    one = LongObserver(spec, trim_table(CFG))
    batch = LongObserver(spec, trim_table(CFG), n=2)
    for k in range(200):
        th, q, v, al = rng.normal(0, 0.05), rng.normal(0, 0.1), rng.uniform(42, 60), rng.normal(0, 0.03)
        goal, vg = (0.02, 50.0) if k < 100 else (-0.03, 55.0)
        de, thr = rng.normal(-0.02, 0.05), rng.uniform(0, 1)
        if k == 120:
            one.reset()
            batch.reset(np.array([True, False]))
        a = one.observe(float(th), float(q), float(v), goal, vg, float(de), float(thr), float(al))
        b = batch.observe(np.full(2, th), np.full(2, q), np.full(2, v), np.full(2, goal), np.full(2, vg),
                          np.full(2, de), np.full(2, thr), np.full(2, al))
        np.testing.assert_allclose(b[0], a, rtol=1e-6, atol=1e-6)
        if k < 120:
            np.testing.assert_array_equal(b[0], b[1])


def test_the_spec_round_trips_and_refuses_bad_values_with_one_line():
    spec = LongObservationSpec("long_rel", dist_tau_s=0.3)
    d = spec.to_dict()
    assert d["model"] == list(long_nominal_model()) and d["dist_tau_s"] == 0.3
    assert LongObservationSpec.from_dict(d) == spec
    # the older layouts keep the keys they always had (the shipped files' meta)
    assert "model" not in LongObservationSpec().to_dict() and "dist_tau_s" not in LongObservationSpec().to_dict()
    with pytest.raises(ValueError, match=r"expected observation model = \(pitch_coef > 0"):
        LongObservationSpec("long_rel", model=(0.0, 0.0, -1.0, -1.0, -1.0))
    with pytest.raises(ValueError, match="expected observation dist_tau_s > 0"):
        LongObservationSpec("long_rel", dist_tau_s=-1.0)
    with pytest.raises(ValueError, match="expected alpha .* for the long_rel layout, got None"):
        LongObserver(spec, trim_table(CFG)).observe(0.0, 0.0, 50.0, 0.0, 50.0, 0.0, 0.5)
    assert "axial_model" not in d and "thrust_tau_s" not in d  # long_rel's files keep their keys
    est = LongObservationSpec("long_est", dist_tau_s=0.08, thrust_tau_s=0.7)
    e = est.to_dict()
    assert e["axial_model"] == list(long_axial_model()) and e["thrust_tau_s"] == 0.7
    assert LongObservationSpec.from_dict(e) == est
    with pytest.raises(ValueError, match=r"expected observation axial_model = 15 finite numbers"):
        LongObservationSpec("long_est", axial_model=(1.0,) * 14)
    with pytest.raises(ValueError, match="expected observation thrust_tau_s > 0"):
        LongObservationSpec("long_est", thrust_tau_s=0.0)


@pytest.mark.parametrize("layout", ["long_rel", "long_est"])
def test_the_env_and_its_batched_twin_feed_the_layout(layout):
    """rlpilot/Longitudinal-v0 and its batched twin with ``observation.layout`` an estimated
    layout start at 0 in the elevator term (steady flight), then follow the flight."""
    from rlpilot.rl.env import AircraftEnv
    from rlpilot.rl.task_options import task_of
    from rlpilot.rl.vec_env import AircraftVecEnv

    LongitudinalEnv, LongVecEnv = partial(AircraftEnv, "longitudinal"), partial(AircraftVecEnv, "longitudinal")

    task = task_of("longitudinal", "train").replace(observation=LongObservationSpec(layout))
    env = LongitudinalEnv(task)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (9,) and obs[ELEV] == 0.0
    vec = LongVecEnv(3, task, seed=1)
    o = vec.reset()
    assert o.shape == (3, 9) and np.all(o[:, ELEV] == 0.0)
    for _ in range(20):
        o, _, _, _ = vec.step(np.zeros((3, 2)))
    assert np.all(np.isfinite(o)) and np.any(o[:, ELEV] != 0.0)
