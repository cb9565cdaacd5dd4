"""``rlpilot demo --model 6dof``: the schedule's parsing, the figures against the 6-DOF bar on
synthetic flights (fast), and the demo end to end over MAVLink (slow: JSBSim processes)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from rlpilot import models
from rlpilot.demo import attitude
from rlpilot.errors import CliError

RL = [sys.executable, "-c", "import sys; from rlpilot.cli import main; sys.exit(main())"]
DT = 0.02
EV = models.get("6dof").evaluation


def _ev(**kw):
    return SimpleNamespace(DEMO_STEPS="-30:trim,0:1", DEMO_SPEEDS="50,55",
                           demo_trim_pitch_deg=lambda v: 0.01 * v, **kw)


def test_the_plan_reads_roll_pitch_pairs_and_trim():
    plan = attitude.parse_plan("-30:trim,0:1", None, _ev())
    assert plan == [attitude.Target(-30.0, 0.5, 50.0), attitude.Target(0.0, 1.0, 55.0)]
    plan = attitude.parse_plan("10:2,20:trim,0:0", None, _ev())  # own steps: the first airspeed for each
    assert [t.airspeed_m_s for t in plan] == [50.0] * 3 and plan[1].pitch_deg == pytest.approx(0.5)
    assert attitude.parse_plan("5:1", "48", _ev()) == [attitude.Target(5.0, 1.0, 48.0)]


@pytest.mark.parametrize("steps,speeds,msg", [
    ("-30", "50", "ROLL:PITCH"), ("a:1", "50", "ROLL:PITCH"), ("1:nan", "50", "ROLL:PITCH"),
    ("1:2,3:4", "50", "2 comma-separated airspeeds"), ("1:2", "-5", "airspeeds > 0"), ("1:2", "x", "airspeeds")])
def test_a_bad_plan_is_one_line(steps, speeds, msg):
    with pytest.raises(CliError, match=msg) as e:
        attitude.parse_plan(steps, speeds, _ev())
    assert "\n" not in str(e.value)


def test_the_autopilot_trace_joins_on_the_simulator_frames():
    t = np.arange(10) * DT
    ap = {"t_s": t[::-1].copy(), "phi_goal_rad": np.arange(10.0)[::-1].copy()}
    j = attitude.join_on_frames({"t_s": t}, ap)
    np.testing.assert_array_equal(j["phi_goal_rad"], np.arange(10.0))
    with pytest.raises(ValueError, match="2 missing"):
        attitude.join_on_frames({"t_s": t}, {"t_s": t[:-2], "phi_goal_rad": np.zeros(8)})


def _flight(tau_roll: float = 0.5, alpha_deg: float = 2.0) -> tuple[dict, dict]:
    """Two steps: 30° left bank at 1 s, +5 m/s at 11 s (first-order responses)."""
    n = 1000
    t = np.arange(n) * DT
    phi_g = np.where(t >= 1.0, math.radians(-30), 0.0)
    v_g = np.where(t >= 11.0, 55.0, 50.0)
    phi = np.where(t >= 1.0, math.radians(-30) * (1 - np.exp(-(t - 1.0) / tau_roll)), 0.0)
    v = np.where(t >= 11.0, 55.0 - 5.0 * np.exp(-(t - 11.0) / 1.0), 50.0)
    z = np.zeros(n)
    sim = {"t_s": t, "phi_rad": phi, "theta_rad": z + 0.004, "airspeed_m_s": v, "beta_rad": z, "alt_m": z,
           "alpha_rad": z + math.radians(alpha_deg), "aileron_cmd": np.gradient(phi), "elevator_cmd": z,
           "throttle_cmd": z + 0.5, "rudder_cmd": z}
    return sim, {"phi_goal_rad": phi_g, "theta_goal_rad": z + 0.004, "airspeed_goal_m_s": v_g}


def test_the_figures_meet_the_bar_per_step_and_channel():
    text, ok, rows = EV.demo_report(*_flight())
    assert ok, text
    assert "6-DOF bar:" in text and text.rstrip().endswith("met")
    roll = [r for r in rows if r["channel"] == "roll" and r["stepped"] == "step"]
    assert len(roll) == 1 and roll[0]["settle [s]"] == pytest.approx(0.5 * math.log(30), abs=0.03)  # band 1°
    speed = [r for r in rows if r["channel"] == "airspeed" and r["stepped"] == "step"]
    assert len(speed) == 1 and speed[0]["settle [s]"] == pytest.approx(math.log(10), abs=0.03)  # band 0.5 m/s
    assert "control travel" in text and "aileron" in text
    assert {r["bar"] for r in rows} <= {"ok", "-"}


def test_set_speed_then_set_attitude_a_few_frames_apart_is_one_airspeed_step():
    sim, ap = _flight()
    k = int(round(11.0 / DT))
    ap["theta_goal_rad"][k + 5:] = math.radians(-0.57)  # the pitch goal 0.1 s after the airspeed's
    sim["theta_rad"][k + 5:] = math.radians(-0.57) + math.radians(3.0) * np.exp(-np.arange(len(sim["t_s"]) - k - 5) * DT)
    text, ok, rows = EV.demo_report(sim, ap)
    assert ok, text  # the pitch it trims to (1.9 s into 0.5°) is shown, not held: an airspeed step
    step2 = [r for r in rows if r["step"].startswith("2:")]
    assert [r["channel"] for r in step2] == ["roll", "pitch", "airspeed"]
    pitch = step2[1]
    assert pitch["stepped"] == "step" and pitch["bar [s]"] == "-" and pitch["settle [s]"] > 1.5


def test_a_slow_roll_and_a_stall_are_named():
    text, ok, _ = EV.demo_report(*_flight(tau_roll=2.0))
    assert not ok and "NOT met (step 1 roll: settles in 6.8" in text and "(bar 4.5 s))" in text
    text, ok, _ = EV.demo_report(*_flight(alpha_deg=20.0))
    assert not ok and "left the envelope at t = 0.00 s" in text


def test_the_6dof_demo_has_its_own_files():
    assert EV.DEMO_PNG == "demo_6dof.png" and EV.DEMO_RRD == "demo_6dof.rrd"
    assert EV.DEMO_POLICY == models.get("6dof").flight.SHIPPED_POLICY  # the demo flies what the autopilot would
    pitch = models.get("pitch").evaluation
    assert pitch.DEMO_PNG == "demo.png" and pitch.DEMO_RRD is None and not pitch.DEMO_ATTITUDE
    plan = attitude.parse_plan(EV.DEMO_STEPS, None, SimpleNamespace(
        DEMO_STEPS=EV.DEMO_STEPS, DEMO_SPEEDS=EV.DEMO_SPEEDS, demo_trim_pitch_deg=lambda v: 0.0))
    assert [(t.roll_deg, t.pitch_deg, t.airspeed_m_s) for t in plan] == [
        (-30, 0, 50), (0, 0, 50), (20, 3, 50), (0, 0, 50), (0, 0, 55)]  # the schedule


@pytest.mark.slow
def test_demo_6dof_check_flies_the_schedule_and_writes_its_png_and_rrd(tmp_path):
    from rlpilot.demo import default_policy_path
    from rlpilot.viz import attitude3d as a3
    from rlpilot.viz.reader import blueprint_views, read_entity, recordings_in

    out = subprocess.run(RL + ["demo", "--model", "6dof", "--speedup", "8", "--out", str(tmp_path), "--check"],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path,
                         env=dict(os.environ, PYTHONUNBUFFERED="1", RERUN_ANALYTICS="false"))
    assert out.returncode == 0, out.stdout + out.stderr
    text = out.stdout
    if default_policy_path("6dof") is None:  # no shipped 6-DOF policy yet: the LQR, and it says so
        assert "no 6-DOF policy is shipped yet" in text and "demo: flying lqr" in text
    else:
        assert f"demo: flying policy {EV.DEMO_POLICY}" in text
    assert text.count("set-attitude") == 5 and "set-attitude 20 3.00 -> ok" in text
    assert "set-speed 55 m/s -> airspeed target 55.00 m/s active" in text
    assert "6-DOF bar:" in text and text.split("6-DOF bar:")[1].split("\n")[0].rstrip().endswith("met")
    png, rrd = tmp_path / "demo_6dof.png", tmp_path / "demo_6dof.rrd"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (tmp_path / "demo.png").exists() and not (tmp_path / "demo.rrd").exists()
    assert len(recordings_in(rrd)) == 1  # sitl + autopilot + demo: one recording
    (views,) = blueprint_views(rrd)  # one layout, the demo's: the 3-D views and the table
    assert views[:2] == ["Attitude: aircraft, target ghost (orange), path", "Flight path (north, east, altitude)"]
    assert "Step response" in views
    assert ("Policy inputs (observation, GUIDED)" in views) == (default_policy_path("6dof") is not None)
    body, ghost, path = (read_entity(rrd, e) for e in (a3.BODY, a3.GHOST, a3.PATH))
    n = len(body["Transform3D:quaternion"][1])
    assert n > 2000 and len(ghost["Transform3D:quaternion"][1]) >= n - 5  # the sitl's body, the autopilot's ghost
    assert len(path["LineStrips3D:strips"][1]) >= n // 5 - 2
    assert "Boxes3D:half_sizes" in body and "Boxes3D:half_sizes" in ghost
    assert "sitl: done:" in (tmp_path / "sitl.log").read_text()
    assert "autopilot: done:" in (tmp_path / "autopilot.log").read_text()


@pytest.mark.parametrize("argv,msg", [
    (["--steps=1:x"], "expected --steps as comma-separated ROLL:PITCH"),
    (["--steps=1:2,3:4", "--speeds=50"], "expected --speeds as 2 comma-separated airspeeds"),
    (["--hold-s", "1"], "expected --hold-s >= 1.5"),
    (["--rerun-save", "/nonexistent/x.rrd"], "existing directory")])
def test_bad_6dof_demo_input_is_one_line_before_anything_starts(argv, msg, tmp_path):
    import argparse

    from rlpilot import demo

    p = argparse.ArgumentParser()
    demo.configure_parser(p)
    out = tmp_path / "out"
    args = p.parse_args(["--model", "6dof", "--out", str(out), *argv])
    with pytest.raises(CliError, match=msg) as e:
        demo.main(args)
    assert "\n" not in str(e.value) and not out.exists()  # nothing started, nothing written


def test_the_6dof_demo_saves_its_recording_beside_a_live_view(tmp_path, monkeypatch):
    import argparse

    from rlpilot import demo

    seen = {}
    monkeypatch.setattr(demo, "_fly", lambda args, *a: seen.setdefault("save", args.rerun_save) and 0)
    p = argparse.ArgumentParser()
    demo.configure_parser(p)
    for extra, want in (([], tmp_path / "o" / "demo_6dof.rrd"), (["--rerun-spawn"], tmp_path / "o" / "demo_6dof.rrd"),
                        (["--rerun-save", str(tmp_path / "mine.rrd")], tmp_path / "mine.rrd")):
        seen.clear()
        demo.main(p.parse_args(["--model", "6dof", "--out", str(tmp_path / "o"), *extra]))
        assert seen["save"] == str(want), extra
    seen.clear()
    demo.main(p.parse_args(["--out", str(tmp_path / "p")]))  # the pitch demo: a recording only where asked
    assert seen["save"] is None
