"""rlpilot eval --model longitudinal: segment figures on signals with known answers, the
scenarios, the CLI (tables with the physical bound, JSON, bad input), and --model pitch
unchanged."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rlpilot.evaluate.metrics import band_settling_time
from rlpilot.models.longitudinal.scenarios import PERTURBATIONS, get_scenario
from rlpilot.models.longitudinal.segments import segment_metrics


def test_segment_figures_of_a_first_order_airspeed_step():
    t = np.arange(0, 30.0001, 0.02)
    tau = 3.0
    v = 50.0 + 5.0 * (1 - np.exp(-t / tau))
    theta = np.full_like(t, 0.01)
    h = 2.0 * t
    m = segment_metrics(t, theta, v, h, np.zeros_like(t), np.full_like(t, 0.5), 0.01, 55.0, speed_bound_s=6.0)
    assert m.kind == "airspeed"
    assert m.v_settle_s == pytest.approx(tau * math.log(10.0), abs=0.02)   # |e| = 0.5 m/s
    assert m.v_rise_s == pytest.approx(tau * math.log(9.0), abs=0.02)      # 10 % -> 90 %
    assert m.v_overshoot_pct == 0.0 and m.theta_dev_max_deg == pytest.approx(0.0)
    assert m.altitude_change_m == pytest.approx(60.0) and m.speed_bound_s == 6.0
    assert m.v_dev_max_m_s is None and m.theta_rise_s is None
    assert band_settling_time(t, v, 55.0, 10.0) == 0.0
    assert band_settling_time(t, v, 60.0, 0.5) is None


def test_scenarios():
    nom = get_scenario("nominal")
    assert [c.label for c in nom.cases if c.kind == "airspeed"] == ["speed 45-55-45", "speed 50-55-45-50"]
    assert len([c for c in nom.cases if c.kind == "pitch"]) == 19
    per = get_scenario("perturbed")
    assert len(per.cases) == 5 * len(PERTURBATIONS)
    assert {c.mass_scale for c in per.cases} >= {1.1, 0.9} and {c.thrust_scale for c in per.cases} >= {0.85, 1.15}
    assert all(c.lag_s == 0.05 for c in per.cases)
    assert all(c.gust.sigma_m_s > 0 and c.noise.enabled for c in get_scenario("gusty").cases)
    with pytest.raises(ValueError, match="expected a longitudinal scenario in nominal, pitch, airspeed"):
        get_scenario("windy")


def eval_main(capsys, *args):
    from rlpilot.cli import main

    try:
        rc = main(["eval", *args])
    except SystemExit as exc:
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_airspeed_table_prints_the_bound(capsys, tmp_path):
    rc, out, _ = eval_main(capsys, "--model", "longitudinal", "-c", "lqr", "--scenario", "airspeed",
                           "--out", str(tmp_path))
    assert rc == 0
    assert "bound s" in out and "settle/bound" in out and "speed 50-55-45-50 #2" in out
    assert (tmp_path / "long_lqr_airspeed.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_json_carries_segments_bounds_and_the_bar(capsys):
    rc, out, _ = eval_main(capsys, "--model", "longitudinal", "--compare", "lqr", "pid", "--json", "--no-plot")
    assert rc == 0
    obj = json.loads(out.strip().splitlines()[-1])
    assert obj["model"] == "longitudinal" and obj["plots"] == []
    lqr = obj["scenarios"]["nominal"]["lqr"]
    segs = [s for c in lqr["cases_detail"] if c["case"] == "speed 50-55-45-50" for s in c["segments"]]
    assert len(segs) == 3 and all(s["speed_bound_s"] > 0 for s in segs)
    assert obj["bar"]["lqr"]["ok"] is True and obj["bar"]["lqr"]["holdable_deg"][1] >= 4.0


@pytest.mark.parametrize("args, expected", [
    (["--model", "longitudinal", "-c", "pid_seed"], "expected a longitudinal controller in pid, lqr, got 'pid_seed'"),
    (["--model", "longitudinal", "-s", "turbulent"], "expected a longitudinal scenario in"),
    (["--scenario", "airspeed"], "for --model pitch, got 'airspeed'"),
    (["--model", "sideways"], "invalid choice: 'sideways'"),
])
def test_bad_input_is_one_line_exit_2(capsys, args, expected):
    rc, _, err = eval_main(capsys, *args, "--no-plot")
    assert rc == 2 and expected in err and err.count("\n") == 1


def test_model_pitch_is_the_default_and_unchanged(capsys):
    rc1, a, _ = eval_main(capsys, "-c", "lqr", "--no-plot", "--json")
    rc2, b, _ = eval_main(capsys, "-c", "lqr", "--no-plot", "--json", "--model", "pitch")
    assert rc1 == rc2 == 0 and a == b and "lqr" in json.loads(a)["scenarios"]["nominal"]


def test_the_off_nominal_airspeed_sse_is_not_barred_beyond_the_plants_holdable_pitch():
    """The heavy-weak plant (10 % heavier, 15 % less thrust) holds 50 m/s only up to 3.5°
    of pitch (the shipped aircraft: 5.5°): on its +4° step the LQR sits at full throttle and
    still loses airspeed, so that step's airspeed SSE is reported, not barred; its pitch
    figures and every other step's airspeed SSE still count."""
    from rlpilot.models.longitudinal.bar import Bar, beyond_holdable, describe, off_nominal_failures
    from support import run_long
    from rlpilot.sim.longitudinal.trim import holdable_pitch_range

    aero, mass, thrust = next((a, m, t) for label, a, m, t in PERTURBATIONS if label == "heavy-weak")
    hi = math.degrees(holdable_pitch_range(None, 50.0, aero, mass, thrust)[1])
    assert 3.0 < hi < 4.0 < math.degrees(holdable_pitch_range(None, 50.0)[1])
    res = run_long("lqr", "perturbed", keep_traces=True)
    beyond = beyond_holdable(res)
    assert [c for c, _ in beyond] == ["pitch +4 (heavy-weak)"] and beyond[0][1] > 0.5
    seg = next(r for r in res if r.case.label == "pitch +4 (heavy-weak)").segments[0]
    assert seg.throttle_max == pytest.approx(1.0)
    # the LQR misses that case on its pitch settling anyway (12 of 20); a tighter airspeed
    # bar still counts the other steps' airspeed SSE
    assert off_nominal_failures(res) == 12
    assert off_nominal_failures(res, Bar(off_v_sse_m_s=0.01)) > 12
    assert "beyond the plant's holdable pitch (airspeed SSE reported, not barred): pitch +4 (heavy-weak)" \
        in describe(res, "perturbed")["text"]


def test_the_holdable_range_is_the_flown_aircrafts():
    """With a stronger engine in the aircraft file (``--aircraft``), the heavy-weak plant
    holds 50 m/s at +4° too, and nothing is left beyond its holdable pitch."""
    from dataclasses import replace

    from rlpilot.models.longitudinal.bar import beyond_holdable
    from support import run_long
    from rlpilot.sim.aircraft import default_config

    cfg = default_config()
    strong = replace(cfg, propulsion=replace(cfg.propulsion, max_power_w=1.5 * cfg.propulsion.max_power_w))
    res = run_long("lqr", "perturbed", keep_traces=False)
    assert [c for c, _ in beyond_holdable(res)] == ["pitch +4 (heavy-weak)"]
    assert beyond_holdable(res, strong) == []
