"""The ``long_rel`` observation layout: its pitching-moment disturbance observer sees a
plant's trim error at once (0 in steady flight on any plant), follows an elevator the
aircraft lacks, gives one aircraft and a batch the same values, and travels in a policy
file's meta; the env and the flight computer feed it α."""

import math

import numpy as np
import pytest

from rlpilot.autopilot.long_dist import MomentObserver, long_nominal_model
from rlpilot.autopilot.long_observation import LONG_LAYOUTS, LongObservationSpec, LongObserver
from rlpilot.autopilot.long_trim import trim_table
from rlpilot.sim.aircraft import default_config
from rlpilot.sim.longitudinal import LongPlant

CFG = default_config()
PLANTS = {"nominal": ((1.0, 1.0, 1.0, 1.0), 1.0, 1.0),
          "heavy-weak": ((1.2, 0.8, 0.8, 0.8), 1.1, 0.85),
          "light-strong": ((0.8, 1.2, 0.8, 1.2), 0.9, 1.15)}
ELEV = LONG_LAYOUTS["long_rel"].index("elevator_trim_rel_scaled")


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


def test_one_aircraft_and_a_batch_give_the_same_observations():
    rng = np.random.default_rng(5)
    spec = LongObservationSpec("long_rel")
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


def test_the_env_and_its_batched_twin_feed_the_layout():
    """rlpilot/Longitudinal-v0 and its batched twin with ``observation.layout=long_rel``
    start at 0 in the elevator term (steady flight), and the batched one equals the single."""
    from rlpilot.rl.long_env import LongitudinalEnv
    from rlpilot.rl.long_task import get_long_task
    from rlpilot.rl.long_vec_env import LongVecEnv

    task = get_long_task("train", {"observation": LongObservationSpec("long_rel")})
    env = LongitudinalEnv(task)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (9,) and obs[ELEV] == 0.0
    vec = LongVecEnv(3, task, seed=1)
    o = vec.reset()
    assert o.shape == (3, 9) and np.all(o[:, ELEV] == 0.0)
    for _ in range(20):
        o, _, _, _ = vec.step(np.zeros((3, 2)))
    assert np.all(np.isfinite(o)) and np.any(o[:, ELEV] != 0.0)
