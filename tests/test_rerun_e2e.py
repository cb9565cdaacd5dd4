"""Rerun from the real processes: ``rlpilot sitl`` + ``rlpilot autopilot`` in lockstep on
127.0.0.1 (free ports) with ``--rerun-save`` and one ``--recording-id``, read back with
rerun's own reader; ``rlpilot demo --rerun-save`` (one merged recording); ``--rerun-spawn``
headless. No test starts a viewer: DISPLAY/WAYLAND_DISPLAY are removed from the children's
environment, so ``--rerun-spawn`` fails before starting anything. Every process is stopped
in a fixture.
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from rlpilot import viz
from rlpilot.link.gcs import GroundStation
from rlpilot.link.trace import read_trace

from support import RL, Procs, free_port

DEG = 180.0 / math.pi
ENV = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
ENV.update(PYTHONUNBUFFERED="1", RERUN_ANALYTICS="false")


def _tcp_open(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


@pytest.fixture
def procs(tmp_path):
    ps = Procs(tmp_path, ENV)
    yield ps
    ps.close()
    print(ps.logs())  # shown when the test failed


@pytest.fixture
def gs():
    g = GroundStation("udpin:127.0.0.1:0")
    yield g
    g.close()


def small_policy(path: Path) -> Path:
    """A 5-16-1 policy with small weights: it flies gently and its raw output varies."""
    from rlpilot.autopilot.observation import ObservationSpec
    from rlpilot.autopilot.policy_file import save_policy

    rng = np.random.default_rng(3)
    n_in = ObservationSpec().size
    weights = [(0.05 * rng.standard_normal((16, n_in)), np.zeros(16)),
               (0.05 * rng.standard_normal((1, 16)), np.zeros(1))]
    meta = {"observation": ObservationSpec().to_dict(),
            "action": {"mode": "rate", "limit_deg": 15, "rate_limit_deg_s": 60, "dt_s": 0.02},
            "algo": "test", "preset": "test"}
    save_policy(path, weights, ["relu", "none"], "tanh", meta)
    return path


def test_lockstep_flight_is_one_recording_frame_for_frame(procs, gs, tmp_path):
    from rerun.chunk import RrdReader

    from rlpilot.viz.reader import blueprint_views, recordings_in

    rid = f"e2e-{uuid.uuid4()}"
    port = free_port()
    policy = small_policy(tmp_path / "small.safetensors")
    ap_rrd, sim_rrd, merged = tmp_path / "autopilot.rrd", tmp_path / "sitl.rrd", tmp_path / "flight.rrd"
    ap = procs.start("autopilot", "autopilot", "--policy", str(policy),
                     "--sim", f"udpin:127.0.0.1:{port}",
                     "--gcs", f"udpout:127.0.0.1:{gs.link.endpoint.local[1]}",
                     "--trace", str(tmp_path / "ap.npz"), "--run-time-s", "120",
                     "--rerun-save", str(ap_rrd), "--recording-id", rid)
    res = gs.set_pitch(3.0, timeout_s=30.0)  # waits for the autopilot's heartbeat first
    assert res.status == "ok", procs.logs()
    sim = procs.start("sitl", "sitl", "--autopilot", f"udpout:127.0.0.1:{port}", "--speedup", "0",
                      "--duration", "3", "--initial-pitch-deg", "1", "--gusts", "light",
                      "--noise", "low", "--seed", "7", "--stall-timeout-s", "10", "--trace", str(tmp_path / "sim.npz"),
                      "--rerun-save", str(sim_rrd), "--recording-id", rid)
    assert sim.wait(60) == 0, procs.logs()
    # the autopilot sees the simulator go: its attitude-loss failsafe (0.5 s) is an event
    t0 = time.monotonic()
    while "attitude lost" not in ap.log.read_text() and time.monotonic() - t0 < 30:
        gs.poll(0.1)
    assert procs.stop(ap) == 0, procs.logs()

    # each process wrote its part of the same recording
    assert recordings_in(sim_rrd) == [("rlpilot", rid)]
    assert recordings_in(ap_rrd) == [("rlpilot", rid)]
    viz.merge_recordings([sim_rrd, ap_rrd], merged)
    assert recordings_in(merged) == [("rlpilot", rid)]  # ONE recording, both processes

    reader = RrdReader(merged)
    assert reader.blueprints(), "the default blueprint travels with the recording"
    timelines = {tuple(c.timeline_names) for c in reader.stream() if not c.is_static}
    assert timelines == {("sim_time", "wall_time")}  # every frame and text on both
    # each process sent the layout of its side: the sitl's has the gust panel (gusts fly)
    sim_views, ap_views = blueprint_views(sim_rrd), blueprint_views(ap_rrd)
    assert len(sim_views) == len(ap_views) == 1
    assert "Gust angle of attack (deg)" in sim_views[0]
    assert {"Policy inputs (observation, GUIDED)", "Policy raw output (-1…1)"} <= set(ap_views[0])

    d = viz.read_recording(merged)
    assert {viz.SIM_THETA, viz.SIM_Q, viz.SIM_ELEVATOR, viz.SIM_GUST, viz.AP_THETA_GOAL,
            viz.AP_ELEVATOR_CMD, viz.AP_POLICY_RAW, viz.AP_LATENCY, viz.AP_MODE,
            "events/sitl", "events/autopilot"} <= set(d), sorted(d)

    # sim/* equals the simulator's own trace, frame for frame, on sim_time = k * 0.02 s
    st = read_trace(tmp_path / "sim.npz")
    n = len(st["t_s"])
    assert n == 150
    for ent, col in [(viz.SIM_THETA, "theta_rad"), (viz.SIM_Q, "q_rad_s"),
                     (viz.SIM_ELEVATOR, "elevator_rad"), (viz.SIM_GUST, "alpha_gust_rad")]:
        t, v = d[ent]
        assert len(t) == n, ent
        np.testing.assert_allclose(t, st["t_s"], rtol=0, atol=1e-9, err_msg=ent)
        np.testing.assert_allclose(v, st[col] * DEG, rtol=1e-12, atol=1e-15, err_msg=ent)
    assert np.ptp(d[viz.SIM_GUST][1]) > 0  # gusts on: a real gust signal

    # autopilot/* on the same frames (truth and commands line up) and equal its own trace
    at = read_trace(tmp_path / "ap.npz")
    for ent, col, scale in [(viz.AP_THETA_GOAL, "theta_goal_rad", DEG),
                            (viz.AP_ELEVATOR_CMD, "elevator_cmd_rad", DEG),
                            (viz.AP_POLICY_RAW, "policy_raw", 1.0),
                            (viz.AP_LATENCY, "latency_ms", 1.0)]:
        t, v = d[ent]
        np.testing.assert_array_equal(t, d[viz.SIM_THETA][0], err_msg=ent)
        np.testing.assert_allclose(v, at[col] * scale, rtol=1e-12, atol=1e-15, err_msg=ent)
    np.testing.assert_allclose(d[viz.AP_THETA_GOAL][1], 3.0, rtol=0, atol=1e-6)  # via a quaternion
    assert np.ptp(d[viz.AP_POLICY_RAW][1]) > 0 and np.all(np.abs(d[viz.AP_POLICY_RAW][1]) <= 1)
    assert d[viz.AP_MODE][1] == [f"GUIDED: policy {policy}"]

    # what the autopilot received (noise on: not the truth) and the tracking error
    t_sim = d[viz.SIM_THETA][0]
    for ent, col in [(viz.AP_THETA_MEAS, "theta_rad"), (viz.AP_Q_MEAS, "q_rad_s")]:
        np.testing.assert_array_equal(d[ent][0], t_sim, err_msg=ent)
        np.testing.assert_allclose(d[ent][1], at[col] * DEG, rtol=1e-12, atol=1e-15, err_msg=ent)
    np.testing.assert_allclose(d[viz.AP_THETA_MEAS][1], st["theta_meas_rad"] * DEG, rtol=1e-6,
                               atol=1e-6)  # ATTITUDE carries float32
    assert np.max(np.abs(d[viz.AP_THETA_MEAS][1] - d[viz.SIM_THETA][1])) > 1e-3  # noise
    np.testing.assert_allclose(d[viz.AP_TRACKING_ERROR][1], (at["theta_goal_rad"] - at["theta_rad"]) * DEG,
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(d[viz.AP_MODE_NUMBER][1], 15.0)  # GUIDED, armed, throughout
    np.testing.assert_array_equal(d[viz.AP_ARMED][1], 1.0)
    # the policy's inputs: one series per component, equal to its observer replayed on the trace
    from rlpilot.autopilot.observation import ObservationSpec, Observer
    from rlpilot.sim.dynamics import PlantParams, trim_elevator

    spec = ObservationSpec()
    obs_obs = Observer(spec, 0.02)
    prev = float(trim_elevator(at["theta_rad"][0], PlantParams.from_config()))
    want = []
    for th, q, goal, cmd in zip(at["theta_rad"], at["q_rad_s"], at["theta_goal_rad"], at["elevator_cmd_rad"]):
        want.append(obs_obs.observe(th, q, goal, prev))
        prev = cmd
    want = np.array(want, dtype=np.float64)
    for i, name in enumerate(spec.names):
        t, v = d[viz.policy_obs_path(name)]
        np.testing.assert_array_equal(t, t_sim, err_msg=name)
        np.testing.assert_allclose(v, want[:, i], rtol=1e-6, atol=1e-7, err_msg=name)
    # the wall clock of each frame: increasing, and within the flight
    wall = viz.read_recording(merged, timeline=viz.WALL_TIMELINE)
    for ent in (viz.SIM_THETA, viz.AP_THETA_MEAS):
        w = wall[ent][0]
        assert len(w) == n and np.all(np.diff(w) >= 0) and w[0] > 1.7e9, ent

    ev_ap = d["events/autopilot"][1]
    assert any(e.startswith("autopilot: flying policy") for e in ev_ap), ev_ap
    assert "pitch target 3.00 deg" in ev_ap
    assert any(e.startswith("attitude lost") for e in ev_ap), ev_ap  # a failsafe, as text
    ev_sim = d["events/sitl"][1]
    assert ev_sim[0].startswith("sitl: start") and ev_sim[-1].startswith("sitl: done"), ev_sim


def test_demo_rerun_save_with_headless_spawn_is_one_recording(tmp_path):
    """``demo --rerun-spawn --rerun-save`` where no viewer can start: one line, the flight
    goes on, and the file holds both processes (and demo's events and table) in one
    recording."""
    from rlpilot.viz.reader import blueprint_views, recordings_in

    viewer_was_up = _tcp_open(viz.DEFAULT_VIEWER_PORT)
    rrd = tmp_path / "demo.rrd"
    out = tmp_path / "out"
    res = subprocess.run(RL + ["demo", "--controller", "lqr", "--steps", "0,3", "--hold-s", "1.5",
                               "--speedup", "10", "--out", str(out), "--rerun-spawn",
                               "--rerun-save", str(rrd), "--recording-id", "demo-test"],
                         capture_output=True, text=True, timeout=120, env=ENV)
    text = res.stdout + res.stderr
    assert res.returncode == 0, text
    spawn_lines = [ln for ln in text.splitlines() if "rerun-spawn" in ln]
    assert len(spawn_lines) == 1, text
    assert "cannot start a Rerun viewer" in spawn_lines[0] and "--rerun-save" in spawn_lines[0]
    for name in ("sitl.log", "autopilot.log"):  # the children were not told to connect
        child = (out / name).read_text()
        assert "rerun-spawn" not in child and "rerun-connect" not in child, child
    assert f"wrote {rrd}" in res.stdout
    assert not list(out.glob("*.rrd"))  # the parts were merged and removed
    if not viewer_was_up:
        assert not _tcp_open(viz.DEFAULT_VIEWER_PORT)  # no viewer left running

    assert recordings_in(rrd) == [("rlpilot", "demo-test")]
    d = viz.read_recording(rrd)
    assert {viz.SIM_THETA, viz.SIM_Q, viz.SIM_ELEVATOR, viz.AP_THETA_GOAL, viz.AP_ELEVATOR_CMD,
            viz.AP_LATENCY, viz.AP_MODE, viz.FIGURES, "events/sitl", "events/autopilot",
            "events/demo"} <= set(d), sorted(d)
    assert viz.SIM_GUST not in d and viz.AP_POLICY_RAW not in d  # no gusts; LQR has no raw
    assert not any(k.startswith(viz.AP_POLICY_OBS) for k in d)  # and no policy inputs
    np.testing.assert_array_equal(d[viz.AP_MODE_NUMBER][1], 5.0)  # FBWA: the LQR flies
    # one layout, demo's (the children send none): no gust panel, no policy panels
    (views,) = blueprint_views(rrd)
    assert "Gust angle of attack (deg)" not in views and not any("Policy" in v for v in views)
    assert {"Tracking error θ goal − θ (deg)", "Mode (0 MANUAL, 5 FBWA, 15 GUIDED)",
            "Armed (1) / disarmed (0)", "Step response"} <= set(views)
    st = read_trace(out / "sitl.npz")
    np.testing.assert_allclose(d[viz.SIM_THETA][1], st["theta_rad"] * DEG, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(d[viz.AP_THETA_GOAL][0], d[viz.SIM_THETA][0])
    goal = d[viz.AP_THETA_GOAL][1]
    assert goal[0] == 0.0 and goal[-1] == pytest.approx(3.0)
    ev = d["events/demo"][1]
    assert "demo: set-pitch 3 deg -> ok" in ev, ev
    (fig,) = d[viz.FIGURES][1]
    assert "Step response over MAVLink: lqr" in fig and "+0.0 → +3.0" in fig and "| ok |" in fig


def test_make_demo_recording_holds_what_a_pilot_sees(tmp_path):
    """``rlpilot demo --rerun-save`` as ``make demo`` runs it (the shipped policy, the default
    steps; only paced faster): the merged recording holds the tracking error, θ/q as
    received beside the truth, the policy's inputs (the shipped policy's names) and raw
    output, mode and arming as series, the wall clock; its one layout has the policy panels
    and no gust panel (no gusts fly)."""
    from rlpilot.autopilot.policy_file import load_policy, shipped_policy
    from rlpilot.viz.reader import blueprint_views, recordings_in, timelines_in

    rrd, out = tmp_path / "demo.rrd", tmp_path / "out"
    res = subprocess.run(RL + ["demo", "--rerun-save", str(rrd), "--out", str(out), "--speedup", "20"],
                         capture_output=True, text=True, timeout=180, env=ENV)
    assert res.returncode == 0, res.stdout + res.stderr
    assert len(recordings_in(rrd)) == 1
    d = viz.read_recording(rrd)
    names = load_policy(shipped_policy()).obs_spec.names
    new = {viz.AP_THETA_MEAS, viz.AP_Q_MEAS, viz.AP_TRACKING_ERROR, viz.AP_MODE_NUMBER, viz.AP_ARMED,
           viz.AP_POLICY_RAW, *(viz.policy_obs_path(n) for n in names)}
    assert new <= set(d), sorted(new - set(d))
    st, at = read_trace(out / "sitl.npz"), read_trace(out / "autopilot.npz")
    t = d[viz.SIM_THETA][0]
    assert len(t) == len(st["t_s"]) > 20 * 50 - 5  # 5 targets, 4 s each
    for ent in new:
        np.testing.assert_array_equal(d[ent][0], t, err_msg=ent)  # every frame: GUIDED throughout
    np.testing.assert_allclose(d[viz.AP_THETA_MEAS][1], d[viz.SIM_THETA][1], atol=1e-5)  # no noise
    np.testing.assert_allclose(d[viz.AP_TRACKING_ERROR][1],
                               d[viz.AP_THETA_GOAL][1] - d[viz.AP_THETA_MEAS][1], atol=1e-9)
    assert np.max(np.abs(d[viz.AP_TRACKING_ERROR][1])) > 5.0  # the steps show (−5 → 6°)
    np.testing.assert_array_equal(d[viz.AP_MODE_NUMBER][1], 15.0)
    np.testing.assert_array_equal(d[viz.AP_ARMED][1], 1.0)
    np.testing.assert_allclose(d[viz.AP_POLICY_RAW][1], at["policy_raw"], rtol=1e-12)
    assert timelines_in(rrd) == {"sim_time", "wall_time"}
    (views,) = blueprint_views(rrd)
    assert {"Policy inputs (observation, GUIDED)", "Policy raw output (-1…1)", "Step response"} <= set(views)
    assert "Gust angle of attack (deg)" not in views


def test_policy_inputs_only_while_the_policy_flies(procs, gs, tmp_path):
    """A real flight GUIDED → FBWA → GUIDED → disarmed → armed (commands from a ground
    station): the mode and arming series follow, and the policy's inputs and raw output are
    in exactly the frames flown by the policy (GUIDED and armed)."""
    from rlpilot.link import messages as wire

    port = free_port()
    ap_rrd = tmp_path / "autopilot.rrd"
    ap = procs.start("autopilot", "autopilot", "--sim", f"udpin:127.0.0.1:{port}",
                     "--gcs", f"udpout:127.0.0.1:{gs.link.endpoint.local[1]}", "--run-time-s", "120",
                     "--trace", str(tmp_path / "ap.npz"), "--rerun-save", str(ap_rrd))
    gs.wait_heartbeat(30.0)
    sim = procs.start("sitl", "sitl", "--autopilot", f"udpout:127.0.0.1:{port}", "--speedup", "2",
                      "--duration", "4", "--stall-timeout-s", "10")
    plan = [(0.5, gs.enc.set_mode(5), "mode FBWA"), (1.2, gs.enc.set_mode(15), "mode GUIDED"),
            (1.9, gs.enc.command_long(wire.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196)), "disarmed"),  # in flight: forced
            (2.6, gs.enc.command_long(wire.MAV_CMD_COMPONENT_ARM_DISARM, (1,)), "armed")]
    for at_s, msg, said in plan:
        _wait_sim_time(gs, at_s)
        gs.send(msg)
        _wait_text(gs, said)
    assert sim.wait(60) == 0, procs.logs()
    assert procs.stop(ap) == 0, procs.logs()
    d = viz.read_recording(ap_rrd)
    at = read_trace(tmp_path / "ap.npz")
    t, mode = d[viz.AP_MODE_NUMBER]
    np.testing.assert_array_equal(mode, at["mode"])
    np.testing.assert_array_equal(d[viz.AP_ARMED][1], at["armed"])
    assert set(mode) == {5.0, 15.0} and set(d[viz.AP_ARMED][1]) == {0.0, 1.0}
    flying = (mode == 15) & (d[viz.AP_ARMED][1] == 1)
    assert 0 < flying.sum() < len(t)
    for name in ("err_scaled", "q_scaled", "integral_scaled", "trim_rel_scaled", "goal_scaled"):
        np.testing.assert_array_equal(d[viz.policy_obs_path(name)][0], t[flying], err_msg=name)
    np.testing.assert_array_equal(d[viz.AP_POLICY_RAW][0], t[flying])
    texts = d[viz.AP_MODE][1]
    assert [x.split(":")[0].split(",")[0] for x in texts] == ["GUIDED", "FBWA", "GUIDED", "GUIDED", "GUIDED"]
    assert texts[3].endswith(", disarmed") and not texts[4].endswith(", disarmed")


def _wait_sim_time(gs, t_s: float) -> None:
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        for m in gs.poll(0.05):
            if type(m).__name__ == "Attitude" and m.time_boot_ms >= t_s * 1000:
                return
    raise AssertionError(f"expected the flight at {t_s} s within 30 s")


def _wait_text(gs, start: str) -> None:
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        for m in gs.poll(0.05):
            if type(m).__name__ == "StatusText" and m.text.startswith(start):
                return
    raise AssertionError(f"expected STATUSTEXT {start!r} within 10 s")


def test_bad_rerun_save_path_is_one_line_error(tmp_path):
    for verb, extra in (("sitl", []), ("autopilot", ["--controller", "lqr"])):
        res = subprocess.run(RL + [verb, *extra, "--rerun-save", str(tmp_path / "no" / "x.rrd")],
                             capture_output=True, text=True, timeout=60, env=ENV)
        assert res.returncode == 2, res.stderr
        assert res.stderr.strip().splitlines() == [
            f"rlpilot {verb}: error: expected --rerun-save in an existing directory, got "
            f"'{tmp_path / 'no' / 'x.rrd'}' ({tmp_path / 'no'} does not exist)"]


def test_process_modules_do_not_import_rerun_without_a_flag():
    code = ("import sys, rlpilot.sitl.cli, rlpilot.autopilot.service, rlpilot.demo, "
            "rlpilot.evaluate.cli; assert 'rerun' not in sys.modules; print('ok')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         env=ENV)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr
