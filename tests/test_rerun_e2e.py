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

    from rlpilot.viz.reader import recordings_in

    rid = f"e2e-{uuid.uuid4()}"
    port = free_port()
    policy = small_policy(tmp_path / "small.pt")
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
                      "--seed", "7", "--stall-timeout-s", "10", "--trace", str(tmp_path / "sim.npz"),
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
    assert timelines == {("sim_time",)}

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
    from rlpilot.viz.reader import recordings_in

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
    st = read_trace(out / "sitl.npz")
    np.testing.assert_allclose(d[viz.SIM_THETA][1], st["theta_rad"] * DEG, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(d[viz.AP_THETA_GOAL][0], d[viz.SIM_THETA][0])
    goal = d[viz.AP_THETA_GOAL][1]
    assert goal[0] == 0.0 and goal[-1] == pytest.approx(3.0)
    ev = d["events/demo"][1]
    assert "demo: set-pitch 3 deg -> ok" in ev, ev
    (fig,) = d[viz.FIGURES][1]
    assert "Step response over MAVLink: lqr" in fig and "+0.0 → +3.0" in fig and "| ok |" in fig


def test_bad_rerun_save_path_is_one_line_error(tmp_path):
    for verb, extra in (("sitl", []), ("autopilot", ["--controller", "lqr"])):
        res = subprocess.run(RL + [verb, *extra, "--rerun-save", str(tmp_path / "no" / "x.rrd")],
                             capture_output=True, text=True, timeout=60, env=ENV)
        assert res.returncode == 2, res.stderr
        assert res.stderr.strip().splitlines() == [
            f"rlpilot {verb}: error: expected --rerun-save in an existing directory, got "
            f"'{tmp_path / 'no' / 'x.rrd'}' ({tmp_path / 'no'} does not exist)"]


def test_process_modules_do_not_import_rerun_without_a_flag():
    code = ("import sys, rlpilot.sim.sitl, rlpilot.autopilot.service, rlpilot.demo, "
            "rlpilot.evaluate.cli; assert 'rerun' not in sys.modules; print('ok')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         env=ENV)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr
