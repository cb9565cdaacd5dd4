"""Every model's physics layer (rlpilot/models/<name>/physics.py) offers the same names over
the sim engine: its plant (one aircraft, or a batch of the same kernel), its coefficients,
its trim and its linear model."""

import numpy as np
import pytest

from rlpilot import models

LAYER = ("Plant", "VARIATIONS", "make_plant", "trim", "linearise")
#: rlpilot's own kernels add their coefficients and fly a batch in one plant (JSBSim's 6-DOF
#: flies one aircraft per plant: tests/test_sixdof_physics.py)
KERNEL = ("params",)
KERNELS = [n for n in models.names("physics") if all(hasattr(models.get(n).physics, a) for a in KERNEL)]


@pytest.mark.parametrize("name", models.names("physics"))
def test_every_physics_layer_offers_the_interface(name):
    phys = models.get(name).physics
    assert all(hasattr(phys, a) for a in LAYER), [a for a in LAYER if not hasattr(phys, a)]


def test_the_kernel_models_are_the_3dof_ones():
    assert KERNELS == ["pitch", "longitudinal"]


@pytest.mark.parametrize("name", KERNELS)
def test_the_kernel_plants_fly_one_aircraft_or_a_batch(name):
    phys = models.get(name).physics
    one, batch = phys.make_plant(rng=np.random.default_rng(0)), phys.make_plant(n=3, rng=np.random.default_rng(0))
    assert isinstance(one, phys.Plant) and isinstance(batch, phys.Plant) and one.n is None and batch.n == 3
    n_cmd = models.get(name).n_commands
    cmds = (0.01, 0.5)[:n_cmd]
    for _ in range(50):
        one.step(*cmds)
        batch.step(*(np.full(3, c) for c in cmds))
    assert one.theta == batch.theta[0] == batch.theta[2] and type(one.theta) is float
    a = phys.linearise()
    assert a[0].shape[0] == a[0].shape[1] == (4 if n_cmd == 2 else 2) and a[1].shape[1] == n_cmd


def test_the_trims_hold_their_flight():
    pitch, longi = models.get("pitch").physics, models.get("longitudinal").physics
    p = pitch.params()
    de = pitch.trim(p, 0.05)
    assert abs(p.cm0 + p.cm_alpha * 0.05 + p.cm_de * de) < 1e-15
    t = longi.trim(None, 50.0, 0.0)
    assert longi.trim_command(longi.params(), 50.0, 0.0) == (t.elevator_rad, t.throttle)
    assert [r[0] for r in longi.trim_rows(None, 50.0, 0.0)][:2] == ["airspeed (m/s)", "flight-path angle γ (deg)"]
    assert not hasattr(pitch, "trim_rows")  # rlpilot trim tabulates the model that has them
