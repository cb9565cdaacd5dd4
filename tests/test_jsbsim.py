"""rlpilot's longitudinal model against JSBSim (the field's reference FDM): the same aircraft
(an XML generated from aircraft.toml), the same open-loop elevator and throttle doublets from
the same trim, 20 s: pitch within 0.25°, airspeed within 0.5 m/s, altitude within 3 m."""

import importlib.util
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("jsbsim_compare", ROOT / "tools" / "jsbsim_compare.py")
jsbsim_compare = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(jsbsim_compare)


def test_rlpilot_and_jsbsim_fly_the_same_doublets_alike():
    diff, ours, ref = jsbsim_compare.compare(seconds=20.0)
    assert diff["theta_deg"] <= 0.25, diff
    assert diff["airspeed_m_s"] <= 0.5, diff
    assert diff["altitude_m"] <= 3.0, diff
    # the flights are not trivial: the doublets move pitch, airspeed and altitude
    for f in (ours, ref):
        assert np.ptp(np.degrees(f.theta)) > 1.0
        assert np.ptp(f.airspeed) > 2.0
        assert np.ptp(f.altitude) > 10.0
    assert len(ours.t) == len(ref.t) == 1001 and math.isclose(ours.t[-1], 20.0)


def test_the_generated_aircraft_carries_the_config():
    from rlpilot.sim.aircraft import default_config

    cfg = default_config().replace(aero={"cm_alpha": -0.6}, propulsion={"max_power_w": 80000.0})
    xml = jsbsim_compare.aircraft_xml(cfg)
    assert "<value>-0.6</value>" in xml
    assert repr(80000.0 * 0.8 / (jsbsim_compare.LBF * jsbsim_compare.FT)) in xml
    assert "<rotation_rate unit=\"RAD/SEC\">0.0</rotation_rate>" in xml
