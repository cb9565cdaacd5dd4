"""Each model's flight layer (rlpilot/models/<name>/flight.py) gives the one autopilot
service and the one simulator loop what they read (rlpilot/autopilot/vehicle.py)."""

from __future__ import annotations

import pytest

from rlpilot import models
from rlpilot.autopilot.observation import flies_airspeed
from rlpilot.sim.aircraft import default_config

NAMES = ("AIR_DATA", "TRACE_COLUMNS", "SIM_TRACE_COLUMNS", "PARAM_RULES", "param_specs", "limits_text", "limits",
         "default_policy", "flyable_policy", "fly", "protection", "sim_plant", "simulator")


@pytest.mark.parametrize("name", models.names("flight"))
def test_every_flight_layer_has_what_the_engines_read(name):
    model = models.get(name)
    fl = model.flight
    assert [n for n in NAMES if not hasattr(fl, n)] == []
    assert fl.AIR_DATA == flies_airspeed(model)  # VFR_HUD in exactly where there is a throttle to fly
    specs = [s.name for s in fl.param_specs(default_config())]
    # the airspeed envelope and the throttle; a model with more surfaces adds their limits (LIMIT_PARAMS)
    # and, with ailerons, the bank limit
    own = getattr(fl, "LIMIT_PARAMS", ()) + (("ROLL_LIMIT_DEG",) if model.n_commands == 4 else ())
    assert bool(specs) == fl.AIR_DATA and all(s.startswith(("ARSPD_", "THR_")) or s in own for s in specs)
    assert bool(fl.TRACE_COLUMNS) == bool(fl.SIM_TRACE_COLUMNS) == fl.AIR_DATA


def test_the_link_announces_the_registry_ids():
    from rlpilot.link.codec import Decoder, Encoder

    for model in models.all_models():  # every model has an id, flown or not
        (m,) = Decoder().decode(Encoder(1, 2).model(model.model_id))
        assert models.by_id(m.value) is model
