"""A third model in under 150 lines (tests/toy_model/: pure pitch behind a slow servo, with
its own bar and its own simulator plant), registered at run time, flown by the engines that
never name it: ``rlpilot eval``, the Gymnasium env, the simulator's plant, the autopilot's
start line. docs/design.md, "Adding a model", walks through it."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from rlpilot import models

TOY = Path(__file__).resolve().parent / "toy_model"


@pytest.fixture
def toy(monkeypatch):
    monkeypatch.setattr(models, "REGISTRY", dict(models.REGISTRY))
    models.register("toy", "toy_model")
    return models.get("toy")


def test_the_toy_is_under_150_lines_and_no_engine_names_it():
    lines = sum(len(p.read_text(encoding="utf-8").splitlines()) for p in TOY.glob("*.py"))
    assert lines < 150, lines
    root = TOY.parent.parent / "rlpilot"
    r = subprocess.run(["grep", "-rlw", "toy", str(root), "--include=*.py"], capture_output=True, text=True)
    assert r.stdout == "", r.stdout


def test_registering_refuses_a_name_taken(toy):
    assert models.names()[-1] == "toy" and models.by_id(9) is toy
    with pytest.raises(ValueError, match="expected a new model name, got 'pitch'"):
        models.register("pitch", "toy_model")


def test_eval_flies_the_toy_behind_its_servo_and_holds_it_to_its_bar(toy, capsys):
    from rlpilot.cli import main

    def worst(model):
        assert main(["eval", "--model", model, "-c", "lqr", "--json", "--no-plot"]) == 0
        out = json.loads(capsys.readouterr().out)
        return out, out["scenarios"]["nominal"]["lqr"]["worst"]

    toy_out, toy_w = worst("toy")
    _, pitch_w = worst("pitch")
    assert toy_out["bar"]["nominal"]["lqr"]["text"].startswith("toy quality bar (nominal)")
    assert toy_out["bar"]["nominal"]["lqr"]["items"]["settling_time_s"]["limit"] == 2.0
    # half the rate: the elevator's worst rate is the toy servo's, and the big steps settle later
    assert 29.0 < toy_w["max_elevator_rate_deg_s"] <= 30.0 + 1e-9
    assert pitch_w["max_elevator_rate_deg_s"] > 59.0
    toy_nominal = toy_out["scenarios"]["nominal"]["lqr"]
    assert toy_nominal["unsettled"] > 0 or toy_w["settling_time_s"] > pitch_w["settling_time_s"]
    assert toy_w["overshoot_pct"] > pitch_w["overshoot_pct"]  # the LQR was designed for the fast servo


def test_the_env_trains_on_the_toy_servo(toy):
    from gymnasium.utils.env_checker import check_env

    from rlpilot.rl.env import AircraftEnv

    env = AircraftEnv(model="toy")
    check_env(env, skip_render_check=True)
    env.reset(seed=1)
    moves = []
    for _ in range(50):
        _, _, term, trunc, info = env.step(np.ones(1, dtype=np.float32))
        moves.append(info["elevator_rad"])
        if term or trunc:
            break
    step = np.abs(np.diff(moves)).max()
    assert math.degrees(step) <= 30.0 * 0.02 + 1e-9 and math.degrees(step) > 0.3


def test_the_simulator_and_the_autopilot_take_the_toys_pieces(toy):
    from types import SimpleNamespace

    from rlpilot.sim.aircraft import default_config

    args = SimpleNamespace(initial_airspeed_m_s=None, initial_pitch_deg=2.0)
    plant = toy.flight.sim_plant(args, default_config(), dict)
    assert plant.servo.max_step_rad == pytest.approx(math.radians(30.0) * plant.dt / plant.substeps)
    assert toy.flight.limits_text is not models.get("pitch").flight.limits_text
    assert toy.physics.make_plant(None).servo.max_step_rad == plant.servo.max_step_rad
