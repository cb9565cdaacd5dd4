"""The ``default_dist`` observation: its disturbance estimate on known plant errors."""

import math

import numpy as np
import pytest

from rlpilot.autopilot.observation import ObservationSpec, Observer, nominal_model
from rlpilot.sim.disturbance import GustConfig
from rlpilot.sim.plant import Plant

DIST = ObservationSpec("default_dist")
I_DIST = DIST.names.index("dist_scaled")


def _fly(plant, observer, commands_rad, goal_rad=0.0):
    """Fly ``commands_rad`` frame by frame; the estimate [deg] after each frame."""
    out = []
    observer.observe(plant.theta, plant.q, goal_rad, plant.elevator)
    for c in commands_rad:
        plant.step(c)
        obs = observer.observe(plant.theta, plant.q, goal_rad, c)
        out.append(obs[I_DIST] * DIST.dist_scale_deg)
    return np.array(out)


def _doublet(n=150):
    """An elevator doublet about the nominal trim, well inside the servo's rate limit."""
    t = np.arange(n) * 0.02
    return Plant().trim(0.0) + math.radians(2.0) * np.sin(2.0 * t) * (t < math.pi)  # one period: ends where it began


def test_estimate_stays_near_zero_on_the_nominal_plant_while_the_elevator_moves():
    plant = Plant()
    d = _fly(plant, Observer(DIST), _doublet())
    assert math.degrees(plant.q) != 0.0
    assert np.max(np.abs(d)) < 0.02  # deg of elevator: only the trapezoid's and the servo step's error


def test_estimate_converges_to_the_trim_error_of_a_plant_with_another_cm0():
    plant = Plant(aero_scale=(1.2, 1.0, 1.0, 1.0))
    k, cm0, cm_a, cm_q, cm_de = nominal_model()
    expected_deg = math.degrees(0.2 * cm0 / cm_de)  # the elevator the extra cm0 is worth
    d = _fly(plant, Observer(DIST), _doublet())
    assert abs(expected_deg) > 0.4
    assert d[-1] == pytest.approx(expected_deg, abs=0.02)
    assert abs(d[0]) < abs(expected_deg) / 2  # a low-pass: it takes frames to build up


def test_estimate_follows_a_gust_as_its_equivalent_elevator():
    rng = np.random.default_rng(5)
    plant = Plant(gust=GustConfig(1.5), rng=rng)
    k, cm0, cm_a, cm_q, cm_de = nominal_model()
    obs, d, gust = Observer(DIST), [], []
    obs.observe(plant.theta, plant.q, 0.0, plant.elevator)
    for _ in range(500):
        gust.append(math.degrees(cm_a * plant.alpha_gust / cm_de))
        plant.step(plant.elevator)
        d.append(obs.observe(plant.theta, plant.q, 0.0, plant.elevator)[I_DIST])
    d, gust = np.array(d[50:]), np.array(gust[50:])
    assert np.std(gust) > 0.3
    assert np.corrcoef(d, gust)[0, 1] > 0.95


def test_batched_estimate_equals_the_scalar_one_and_resets_per_aircraft():
    scales = np.array([(1.0, 1.0, 1.0, 1.0), (1.2, 0.8, 0.8, 0.8), (0.8, 1.2, 1.2, 1.2)])
    cmds = _doublet(60)
    batch = Plant(n=3, aero_scale=scales)
    ob = Observer(DIST, n=3)
    ob.observe(batch.theta, batch.q, np.zeros(3), batch.elevator)
    for c in cmds:
        batch.step(np.full(3, c))
        got = ob.observe(batch.theta, batch.q, np.zeros(3), np.full(3, c))
    for i in range(3):
        plant = Plant(aero_scale=tuple(scales[i]))
        want = _fly(plant, Observer(DIST), cmds)[-1]
        assert got[i, I_DIST] * DIST.dist_scale_deg == pytest.approx(want, abs=1e-5)
    ob.reset(np.array([False, True, False]))
    after = ob.observe(batch.theta, batch.q, np.zeros(3), np.full(3, cmds[-1]))
    assert after[1, I_DIST] == 0.0 and after[2, I_DIST] != 0.0


def test_spec_round_trips_with_its_model_and_refuses_a_bad_one():
    spec = ObservationSpec("default_dist", model=(30.0, 0.0, -0.5, -0.1, -1.0))
    again = ObservationSpec.from_dict(spec.to_dict())
    assert again == spec and again.model == (30.0, 0.0, -0.5, -0.1, -1.0)
    assert ObservationSpec("default_dist").model == nominal_model()
    assert "model" not in ObservationSpec("default").to_dict()  # old files stay byte-identical
    with pytest.raises(ValueError, match="expected model"):
        ObservationSpec("default_dist", model=(1.0, 2.0))
    with pytest.raises(ValueError, match="expected model"):
        ObservationSpec("default_dist", model=(30.0, 0.0, -0.5, -0.1, 0.0))


def test_a_servo_lag_shows_in_the_estimate_unless_the_model_has_it():
    trim = Plant().trim(0.0)  # a 5 deg, 1.3 Hz elevator wave (40 deg/s at its fastest), then hold
    fast = np.r_[trim + math.radians(5.0) * np.sin(np.arange(40) * 0.02 * 8.0), np.full(40, trim)]
    lagged = {}
    for model_lag in (0.0, 0.04):
        spec = ObservationSpec("default_dist", dist_lag_s=model_lag)
        ob = Observer(spec)
        d, plant = [], Plant(lag_s=0.04)
        ob.observe(plant.theta, plant.q, 0.0, plant.elevator)
        for c in fast:
            plant.step(c)
            d.append(ob.observe(plant.theta, plant.q, 0.0, c)[I_DIST])
        lagged[model_lag] = np.max(np.abs(d))
    assert lagged[0.0] > 0.5  # deg: a 40 ms lag on a 40 deg/s doublet looks like a disturbance
    assert lagged[0.04] < 0.01  # the model's servo is the simulator's: nothing left


def test_trim_distance_is_zero_in_steady_flight_on_any_plant_and_the_deflection_on_nominal():
    rel = ObservationSpec("default_rel", dist_tau_s=0.2)
    i_rel = rel.names.index("trim_rel_scaled")
    for scale in ((1.0, 1.0, 1.0, 1.0), (1.2, 0.8, 0.8, 0.8), (0.8, 1.2, 1.2, 1.2)):
        plant = Plant(aero_scale=scale)
        plant.reset(math.radians(3.0))  # in trim at 3 deg: the plant's trim, not the model's
        if scale != (1.0, 1.0, 1.0, 1.0):  # the model's trim is not this plant's
            assert abs(plant.elevator - Plant().trim(math.radians(3.0))) > math.radians(0.3)
        ob = Observer(rel)
        for _ in range(100):
            obs = ob.observe(plant.theta, plant.q, math.radians(3.0), plant.elevator)
            assert abs(obs[i_rel]) < 1e-9
            plant.step(plant.elevator)
    plant, ob = Plant(), Observer(rel)
    ob.observe(plant.theta, plant.q, 0.0, plant.elevator)
    for c in _doublet(60):
        plant.step(c)
        obs = ob.observe(plant.theta, plant.q, 0.0, c)
        deflection = c - plant.trim(plant.theta)
        assert obs[i_rel] * rel.cmd_scale_deg == pytest.approx(math.degrees(deflection), abs=0.02)


# -- the observer's fast path (one aircraft, floats) agrees with its general path ----------

def _measurements(rng, n=400):
    """A flown-looking sequence (theta, q, goal, previous command) with goal steps and
    errors inside and outside the integration band, plus two resets."""
    theta = np.cumsum(rng.normal(0.0, 0.002, n)) + 0.02 * np.sin(np.arange(n) * 0.05)
    q = np.gradient(theta, 0.02) + rng.normal(0.0, 0.001, n)
    goal = np.where(np.arange(n) < n // 2, 0.03, -0.05)
    cmd = 0.04 + 0.02 * np.sin(np.arange(n) * 0.11)
    return theta, q, goal, cmd, {n // 3, 2 * n // 3}


@pytest.mark.parametrize("layout", ["seed", "seed_goal", "seed_qdot", "default", "default_dist", "default_rel"])
def test_the_scalar_observer_agrees_with_the_batched_general_path(layout):
    """The scalar observer (``default``/``default_rel`` take a hand-inlined fast path) and a
    batch of one (the general numpy path) see the same frames: same observations."""
    spec = ObservationSpec(layout)
    one, batch = Observer(spec), Observer(spec, n=1)
    theta, q, goal, cmd, resets = _measurements(np.random.default_rng(11))
    for k in range(len(theta)):
        if k in resets:
            one.reset()
            batch.reset(np.array([True]))
        a = one.observe(float(theta[k]), float(q[k]), float(goal[k]), float(cmd[k]))
        b = batch.observe(theta[k:k + 1], q[k:k + 1], goal[k:k + 1], cmd[k:k + 1])[0]
        assert a.dtype == b.dtype == np.float32 and a.shape == b.shape
        assert np.allclose(a, b, rtol=1e-6, atol=1e-6), (k, a, b)
        assert one.integral == pytest.approx(float(np.asarray(batch.integral).ravel()[0]), rel=1e-12, abs=1e-12)
        if layout in ("default_dist", "default_rel"):
            assert one.dist == pytest.approx(float(batch.dist[0]), rel=1e-9, abs=1e-12)
