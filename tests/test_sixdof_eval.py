"""``rlpilot eval --model 6dof``: the step scenarios and Bøhn et al.'s protocol, flown by the
one rollout with the two classical baselines (rlpilot/models/sixdof/evaluation.py), and the
LQR's design (lqr.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rlpilot.cli import main as cli_main
from rlpilot.evaluate.runner import run_scenario
from rlpilot.models.sixdof import evaluation as ev
from rlpilot.models.sixdof.lqr import SixDofLqr, design, throttle_effect
from rlpilot.models.sixdof.scenarios import Scenario, get_scenario

pytest.importorskip("jsbsim")


def _eval_json(capsys, *argv):
    assert cli_main(["eval", "--model", "6dof", "--json", "--no-plot", *argv]) == 0
    # the JSON is the last line (under pytest's capture JSBSim's C++ turn-trim prints can land before it;
    # a shell's stdout gets the JSON alone: fdm.quiet)
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.mark.slow  # 17 s of JSBSim: every scenario, both baselines
def test_eval_all_flies_both_baselines_through_every_scenario(capsys):
    doc = _eval_json(capsys, "--compare", "pid", "lqr", "--scenario", "all")
    assert doc["model"] == "6dof" and doc["aircraft"] == "seed" and doc["controllers"] == ["pid", "lqr"]
    assert set(doc["scenarios"]) == {"nominal", "perturbed", "gusty", "bohn"}
    for name in ("pid", "lqr"):
        nominal = doc["scenarios"]["nominal"][name]
        assert nominal["cases"] == 10 and nominal["ended"] == 0
        roll = nominal["roll"]["worst"]
        # every roll step reaches its goal: within 2° over the last second, never outside ±45° past it
        assert roll["roll sse"] < 2.0 and roll["roll overshoot %"] < 15.0
        assert nominal["pitch"]["worst"]["pitch settle s"] is not None
        levels = doc["scenarios"]["bohn"][name]["levels"]
        assert list(levels) == ["none", "light", "moderate", "severe"]
        assert all(r["episodes"] == 10 for r in levels.values())
        assert levels["none"]["attitude success %"] == 100.0  # the attitude criteria in calm air
    # the LQR settles the roll steps faster than the cascaded PID, which keeps a slow integrator
    pid, lqr = (doc["scenarios"]["nominal"][n]["roll"]["worst"]["roll settle s"] for n in ("pid", "lqr"))
    assert lqr is not None and (pid is None or lqr < pid)


def test_a_jsbsim_aircraft_by_name_and_one_line_errors(capsys):
    doc = _eval_json(capsys, "--aircraft", "jsbsim:c172p", "-c", "lqr", "--scenario", "nominal")
    assert doc["aircraft"] == "jsbsim:c172p" and doc["scenarios"]["nominal"]["lqr"]["ended"] == 0
    for argv, msg in ((["--aircraft", "jsbsim:nope"], "nope"), (["-c", "mpc"], "expected a 6dof controller in pid, lqr"),
                      (["--scenario", "turbulent"], "expected a 6dof scenario")):
        try:
            code = cli_main(["eval", "--model", "6dof", "--no-plot", *argv])
        except SystemExit as e:  # argparse's own errors
            code = e.code
        err = capsys.readouterr().err.strip().splitlines()
        assert code != 0 and len(err) == 1 and msg in err[0], err


def test_the_step_figures_of_one_case():
    sc = get_scenario("nominal")
    one = Scenario("nominal", "one", (sc.cases[0],))
    [r] = run_scenario("pid", one, ev.load_aircraft(None), keep_traces=True, model="6dof")
    f, tr = r.figures, r.trace
    assert r.case.label == "roll 0 -> +30" and not f["ended"]
    assert math.degrees(tr.goals[0, 0]) == pytest.approx(30.0) and abs(math.degrees(tr.phi_rad[0])) < 0.5
    assert abs(math.degrees(tr.phi_rad[-1]) - 30.0) < 2.0 and f["roll sse"] < 2.0
    assert 0.0 < f["roll rise s"] < f["roll settle s"] if f["roll settle s"] else 0.0 < f["roll rise s"]
    assert f["aileron tv"] > 0 and "pitch dev max" in f and "pitch settle s" not in f


def test_the_lqr_holds_the_trim_it_was_designed_at():
    """At the trim of its goal airspeed, with no error, the LQR commands that trim: its
    reference, signs and schedule agree with the aircraft (a wrong sign diverges here)."""
    from rlpilot.sim.sixdof.plant import SixDofPlant

    plant = SixDofPlant("seed")
    schedule = design("seed", (42.0, 58.0))
    assert [round(p.airspeed_m_s) for p in schedule] == [42, 50, 58] and schedule[0].k.shape == (4, 15)
    ctl = SixDofLqr(schedule)
    t = plant.reset(50.0)
    ctl.reset(plant.positions)
    goals = (0.0, t.theta_rad, 50.0)
    for _ in range(250):
        s = {k: plant.read(k) for k in ("phi", "theta", "p", "q", "r", "alpha", "beta", "airspeed_m_s")}
        plant.step(*ctl.command(s, goals))
    assert abs(plant.phi) < 0.2 * math.pi / 180 and abs(plant.theta - t.theta_rad) < 0.2 * math.pi / 180
    assert abs(plant.airspeed_m_s - 50.0) < 0.2
    assert np.allclose(plant.positions, t.controls, atol=0.02)


def test_a_piston_engine_s_throttle_effect_is_measured():
    """JSBSim's c172p engine holds its rpm in the linearisation (no thrust change there):
    the design measures the throttle's push instead, and it pushes forward."""
    from rlpilot.sim.sixdof.plant import SixDofPlant

    plant = SixDofPlant("jsbsim:c172p")
    t = plant.reset(45.0)
    assert 0.3 < throttle_effect(plant, t) < 5.0  # m/s² per unit throttle


def test_the_monte_carlo_draws_are_seeded_and_stress_widens_them():
    from rlpilot.models.sixdof.montecarlo import AERO_GROUPS, Uncertainty, draw_one

    a, b = draw_one(Uncertainty(), 5, 3), draw_one(Uncertainty(), 5, 3)
    assert a == b and a != draw_one(Uncertainty(), 5, 4)
    wide = [draw_one(Uncertainty(3.0), 0, i) for i in range(200)]
    assert max(abs(p["aero_damping_scale"] - 1) for p in wide) > 0.30  # beyond the task's ±30 %
    assert all(abs(p["aero_damping_scale"] - 1) <= 0.90 and 0.0 <= p["lag_s"] <= 0.15 for p in wide)
    assert set(f"aero_{g}_scale" for g in AERO_GROUPS) <= set(a)
    with pytest.raises(ValueError, match="expected a stress factor"):
        Uncertainty(4.0)


def test_the_monte_carlo_figures_are_the_runners_worst_step(tmp_path, capsys):
    from rlpilot.models.sixdof.montecarlo import FIGURES, plant_figures, plant_scenario, run

    res = run([ev.resolve_controller("pid")], ["pid"], 2, seed=7, columns=("calm",), workers=1)
    raw = res["raw"]["calm"]["pid"]
    assert set(FIGURES) <= set(raw) and raw["within_bar"].shape == (2,)
    again = plant_figures(run_scenario("pid", plant_scenario(7, 1), ev.load_aircraft(None), keep_traces=False,
                                       model="6dof"))
    for f in FIGURES:
        assert raw[f][1] == again[f] and raw[f + ":step"][1] == again[f + ":step"]
    assert cli_main(["eval", "--model", "6dof", "--monte-carlo", "1", "-c", "pid", "--json", "--out",
                     str(tmp_path), "--no-plot"]) == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert doc["model"] == "6dof" and doc["plants"] == 1 and set(doc["results"]) == {"calm", "turbulent"}
    assert (tmp_path / "montecarlo_6dof.json").is_file()
    assert "--monte-carlo-case 0 --seed 0" in doc["results"]["calm"]["pid"]["roll_settle_s"]["worst_case"]["fly_again"]
