"""rlpilot.viz: flags, recordings saved and read back with rerun's reader, two processes
in one recording, headless --rerun-spawn. No test starts a viewer (the spawn tests make
the start fail on purpose, or use a fake executable)."""

from __future__ import annotations

import argparse
import math
import os
import signal
import socket
import stat
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from rlpilot import viz

ROOT = Path(__file__).resolve().parents[1]
DT = 0.02
DEG = 180.0 / math.pi


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    viz.add_rerun_arguments(p)
    return p.parse_args(list(argv))


def _child_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["RERUN_ANALYTICS"] = "false"
    env.update(extra)
    return env


def _fake_trace(n: int = 300) -> dict[str, np.ndarray]:
    """A deterministic flight: a damped step toward 3°, a servo, a gust and a goal."""
    k = np.arange(n)
    t = k * DT
    theta = np.radians(3.0) * (1 - np.exp(-t / 0.4) * np.cos(5 * t))
    return {
        "t": t,
        "theta": theta,
        "q": np.gradient(theta, DT),
        "elev": np.radians(2.2) - 0.3 * theta,
        "gust": np.radians(0.5) * np.sin(0.7 * t),
        "goal": np.where(t >= 0.0, np.radians(3.0), 0.0),
        "cmd": np.radians(2.2) - 0.31 * theta,
        "raw": np.tanh(theta * 10),
        "lat": 0.1 + 0.01 * (k % 7),
    }


def _fly(rec: viz.Recorder, role: str, tr: dict[str, np.ndarray]) -> None:
    for i, t in enumerate(tr["t"]):
        if role in ("sitl", "eval"):
            rec.log_sim(t, tr["theta"][i], tr["q"][i], tr["elev"][i], tr["gust"][i])
        if role in ("autopilot", "eval"):
            mode = "policy" if t < 4.0 else "fallback"
            rec.log_autopilot(t, tr["goal"][i], tr["cmd"][i], np.array([tr["raw"][i]]),
                              tr["lat"][i], mode)


# --- flags ----------------------------------------------------------------------------------
def test_no_flag_no_recorder_and_rerun_not_imported():
    code = textwrap.dedent("""
        import argparse, sys
        from rlpilot import viz
        p = argparse.ArgumentParser(); viz.add_rerun_arguments(p)
        a = p.parse_args([])
        assert viz.open_recording(a, "sitl") is None
        assert not viz.rerun_requested(a)
        assert "rerun" not in sys.modules, "rerun imported without a flag"
        print("ok")
    """)
    res = subprocess.run([sys.executable, "-c", code], env=_child_env(), capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"


@pytest.mark.parametrize("argv, spawn, connect, save", [
    ([], False, None, None),
    (["--rerun-spawn"], True, None, None),
    (["--rerun-connect"], False, viz.DEFAULT_CONNECT_URL, None),
    (["--rerun-connect", "rerun+http://10.0.0.2:9000/proxy"], False,
     "rerun+http://10.0.0.2:9000/proxy", None),
    (["--rerun-save", "x.rrd", "--rerun-spawn"], True, None, "x.rrd"),
])
def test_flags(argv, spawn, connect, save):
    a = _args(*argv)
    assert (a.rerun_spawn, a.rerun_connect, a.rerun_save) == (spawn, connect, save)
    assert a.application_id == "rlpilot" and a.recording_id is None
    assert viz.rerun_requested(a) == bool(spawn or connect or save)


def test_rerun_args_for_child():
    a = _args("--rerun-spawn", "--recording-id", "F9")
    out = viz.rerun_args_for_child(a, save_path="/tmp/s.rrd")
    assert out == ["--rerun-connect", viz.DEFAULT_CONNECT_URL, "--rerun-save", "/tmp/s.rrd",
                   "--recording-id", "F9"]
    assert viz.rerun_args_for_child(_args()) == []
    # the viewers the parent really streams to win over its flags; none: no connect at all
    assert viz.rerun_args_for_child(a, viewer_urls=(), recording_id="F1") == ["--recording-id", "F1"]
    assert viz.rerun_args_for_child(a, viewer_urls=["rerun+http://127.0.0.1:9000/proxy"]) == [
        "--rerun-connect", "rerun+http://127.0.0.1:9000/proxy", "--recording-id", "F9"]


@pytest.mark.parametrize("path, msg", [("x.rr", "PATH.rrd"), ("/no/such/dir/x.rrd", "existing directory")])
def test_bad_save_path_is_a_recording_error(path, msg):
    with pytest.raises(viz.RecordingError, match=msg):
        viz.open_recording(_args("--rerun-save", path), "sitl")


# --- one process, read back -----------------------------------------------------------------
def test_saved_recording_reads_back_frame_for_frame(tmp_path):
    from rerun.chunk import RrdReader

    from rlpilot.viz.reader import recordings_in

    tr = _fake_trace()
    rid = f"test-{uuid.uuid4()}"
    path = tmp_path / "eval.rrd"
    rec = viz.open_recording(_args("--rerun-save", str(path), "--recording-id", rid), "eval")
    assert rec is not None and rec.recording_id == rid
    _fly(rec, "eval", tr)
    rec.log_event(2.5, "GCS lost: failsafe engaged", level="warning")
    rec.log_figures([{"step": "0→3°", "overshoot_pct": 1.25, "settling_s": 0.92}])
    rec.close()
    rec.close()  # idempotent

    assert recordings_in(path) == [("rlpilot", rid)]
    reader = RrdReader(path)
    assert reader.blueprints(), "the default blueprint travels with the recording"
    timelines = {tuple(c.timeline_names) for c in reader.stream() if not c.is_static}
    # every frame and every text on sim_time and, beside it, the wall clock
    assert timelines == {("sim_time", "wall_time")}, timelines

    d = viz.read_recording(path)
    assert set(d) == {viz.SIM_THETA, viz.SIM_Q, viz.SIM_ELEVATOR, viz.SIM_GUST,
                      viz.AP_THETA_GOAL, viz.AP_ELEVATOR_CMD, viz.AP_POLICY_RAW, viz.AP_LATENCY,
                      viz.AP_MODE, "events/eval", viz.FIGURES}
    n = len(tr["t"])
    for ent, key, scale in [(viz.SIM_THETA, "theta", DEG), (viz.SIM_Q, "q", DEG),
                            (viz.SIM_ELEVATOR, "elev", DEG), (viz.SIM_GUST, "gust", DEG),
                            (viz.AP_THETA_GOAL, "goal", DEG), (viz.AP_ELEVATOR_CMD, "cmd", DEG),
                            (viz.AP_POLICY_RAW, "raw", 1.0), (viz.AP_LATENCY, "lat", 1.0)]:
        t, v = d[ent]
        assert len(t) == n, ent
        np.testing.assert_allclose(t, tr["t"], rtol=0, atol=1e-9, err_msg=ent)
        np.testing.assert_allclose(v, tr[key] * scale, rtol=1e-12, atol=0, err_msg=ent)
    t, modes = d[viz.AP_MODE]
    assert modes == ["policy", "fallback"]  # logged on change only
    np.testing.assert_allclose(t, [0.0, 4.0], atol=1e-9)
    t, ev = d["events/eval"]
    assert ev == ["GCS lost: failsafe engaged"] and abs(t[0] - 2.5) < 1e-9
    t, fig = d[viz.FIGURES]
    assert np.isnan(t[0]) and "| step | overshoot_pct | settling_s |" in fig[0]
    assert "| 0→3° | 1.25 | 0.92 |" in fig[0]


def test_classical_controller_without_policy_or_latency(tmp_path):
    path = tmp_path / "ap.rrd"
    rec = viz.open_recording(_args("--rerun-save", str(path)), "autopilot")
    for k in range(10):
        rec.log_autopilot(k * DT, 0.05, 0.03, None, None, "lqr")
    rec.close()
    d = viz.read_recording(path)
    assert viz.AP_POLICY_RAW not in d and viz.AP_LATENCY not in d
    assert len(d[viz.AP_THETA_GOAL][0]) == 10 and d[viz.AP_MODE][1] == ["lqr"]


def test_frame_sinks_adapt_process_hooks(tmp_path):
    """The adapters the sitl/autopilot frame hooks use (duck-typed frame objects)."""
    from types import SimpleNamespace as NS

    path = tmp_path / "hooks.rrd"
    rec = viz.open_recording(_args("--rerun-save", str(path)), "demo")
    sim_nogust, sim_gust = rec.sim_frame_sink(gusts=False), rec.sim_frame_sink(gusts=True)
    ap, ev = rec.autopilot_frame_sink(), rec.event_sink()
    for k in range(20):
        f = NS(t_s=k * DT, theta_rad=0.01 * k, q_rad_s=0.0, elevator_rad=0.03, alpha_gust_rad=0.002)
        (sim_gust if k >= 10 else sim_nogust)(f)
        ap(NS(t_s=(20 * k) * 1e-3, theta_goal_rad=0.05, elevator_cmd_rad=0.03, policy_raw=0.2,
              latency_ms=0.1, mode="primary" if k < 15 else "fallback"))
    ev(0.3, "GCS lost", "critical")
    ev(0.4, "sim restarted", "notice")
    ev(0.5, "odd", "whatever")
    rec.close()
    d = viz.read_recording(path)
    assert len(d[viz.SIM_THETA][0]) == 20 and len(d[viz.SIM_GUST][0]) == 10
    # sitl's k*dt and the autopilot's time_boot_ms*1e-3 land on the same sim_time
    np.testing.assert_array_equal(d[viz.SIM_THETA][0], d[viz.AP_THETA_GOAL][0])
    assert d[viz.AP_MODE][1] == ["primary", "fallback"]
    assert d["events/demo"][1] == ["GCS lost", "sim restarted", "odd"]


def test_autopilot_sink_logs_policy_raw_only_while_a_policy_flies(tmp_path):
    from types import SimpleNamespace as NS

    path = tmp_path / "ap.rrd"
    rec = viz.open_recording(_args("--rerun-save", str(path)), "autopilot")
    ap = rec.autopilot_frame_sink(policy_modes=("primary",),
                                  mode_labels={"primary": "primary: policy p.safetensors",
                                               "fallback": "fallback: lqr"})
    for k in range(10):
        ap(NS(t_s=k * DT, theta_goal_rad=0.05, elevator_cmd_rad=0.03, policy_raw=0.1 * k,
              latency_ms=0.1, mode="primary" if k < 6 else "fallback"))
    rec.close()
    d = viz.read_recording(path)
    np.testing.assert_allclose(d[viz.AP_POLICY_RAW][1], 0.1 * np.arange(6))
    assert len(d[viz.AP_THETA_GOAL][0]) == 10
    assert d[viz.AP_MODE][1] == ["primary: policy p.safetensors", "fallback: lqr"]


def test_whole_traces_at_once(tmp_path):
    tr = _fake_trace(120)
    path = tmp_path / "trace.rrd"
    rec = viz.open_recording(_args("--rerun-save", str(path)), "eval")
    rec.log_sim_trace(tr["t"], tr["theta"], tr["q"], tr["elev"], tr["gust"])
    rec.log_autopilot_trace(tr["t"], math.radians(3.0), tr["cmd"], policy_raw=tr["raw"])
    with pytest.raises(ValueError, match="expected 120 values"):
        rec.log_sim_trace(tr["t"], tr["theta"][:-1], tr["q"], tr["elev"])
    rec.close()
    d = viz.read_recording(path)
    np.testing.assert_allclose(d[viz.SIM_THETA][1], tr["theta"] * DEG, rtol=1e-12)
    np.testing.assert_allclose(d[viz.SIM_GUST][1], tr["gust"] * DEG, rtol=1e-12)
    np.testing.assert_allclose(d[viz.AP_THETA_GOAL][1], 3.0, rtol=1e-12)
    assert len(d[viz.AP_POLICY_RAW][0]) == 120 and viz.AP_LATENCY not in d


def test_bad_event_level_is_an_error(tmp_path):
    rec = viz.open_recording(_args("--rerun-save", str(tmp_path / "e.rrd")), "sitl")
    try:
        with pytest.raises(ValueError, match="expected level"):
            rec.log_event(0.0, "x", level="loud")
    finally:
        rec.close()


# --- two processes, one recording ---------------------------------------------------------
_CHILD = textwrap.dedent("""
    import argparse, math, sys
    import numpy as np
    from rlpilot import viz
    role, rid = sys.argv[1:3]
    p = argparse.ArgumentParser(); viz.add_rerun_arguments(p)
    rec = viz.open_recording(p.parse_args(sys.argv[3:] + ["--recording-id", rid]), role)
    k = np.arange(250); t = k * 0.02
    theta = np.radians(3.0) * (1 - np.exp(-t / 0.4))
    for i in range(len(t)):
        if role == "sitl":
            rec.log_sim(t[i], theta[i], 0.1 * theta[i], 0.03, None)
        else:
            rec.log_autopilot(t[i], math.radians(3.0), 0.03 - 0.2 * theta[i], 0.1, 0.05,
                              "policy")
    rec.log_event(t[-1], role + " stopped")
    rec.close()
""")


def test_two_processes_make_one_recording(tmp_path):
    from rlpilot.viz.reader import recordings_in

    rid = f"flight-{uuid.uuid4()}"
    paths = {r: tmp_path / f"{r}.rrd" for r in ("sitl", "autopilot")}
    _run_children({r: ["--rerun-save", str(p)] for r, p in paths.items()}, rid)
    for p in paths.values():
        assert recordings_in(p) == [("rlpilot", rid)]

    merged = tmp_path / "flight.rrd"
    viz.merge_recordings([paths["sitl"], paths["autopilot"]], merged)
    assert recordings_in(merged) == [("rlpilot", rid)]  # ONE recording
    d = viz.read_recording(merged)
    _check_child_traces(d)


def _run_children(flags: dict[str, list[str]], rid: str) -> None:
    procs = [subprocess.Popen([sys.executable, "-c", _CHILD, role, rid, *f], env=_child_env(),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for role, f in flags.items()]
    for pr in procs:
        _, err = pr.communicate(timeout=120)
        assert pr.returncode == 0, err


def _check_child_traces(d: dict) -> None:
    assert {viz.SIM_THETA, viz.SIM_Q, viz.SIM_ELEVATOR, "events/sitl"} <= set(d)
    assert {viz.AP_THETA_GOAL, viz.AP_ELEVATOR_CMD, viz.AP_POLICY_RAW, viz.AP_LATENCY,
            viz.AP_MODE, "events/autopilot"} <= set(d)
    t = np.arange(250) * 0.02
    theta = np.radians(3.0) * (1 - np.exp(-t / 0.4))
    np.testing.assert_allclose(d[viz.SIM_THETA][0], t, atol=1e-9)
    np.testing.assert_allclose(d[viz.SIM_THETA][1], theta * DEG, rtol=1e-12)
    np.testing.assert_allclose(d[viz.AP_THETA_GOAL][0], t, atol=1e-9)  # same timeline


@pytest.mark.slow  # 21 s: two processes and a saving server
def test_two_processes_stream_into_one_saving_server(tmp_path):
    """Both processes --rerun-connect to `rerun --serve-grpc --save` (a proxy, no window)."""
    from rlpilot.viz.reader import recordings_in, rerun_cli
    from rlpilot.viz.viewer import port_open

    port = _free_port()
    out = tmp_path / "live.rrd"
    srv = subprocess.Popen([rerun_cli(), "--serve-grpc", "--port", str(port), "--save", str(out)],
                           env=_child_env(), stdin=subprocess.DEVNULL,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.monotonic()
        while not port_open(port) and time.monotonic() - t0 < 20:
            time.sleep(0.05)
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        rid = f"live-{uuid.uuid4()}"
        _run_children({"sitl": ["--rerun-connect", url],
                       "autopilot": ["--rerun-connect", url]}, rid)
    finally:
        srv.send_signal(signal.SIGINT)
        try:
            srv.wait(timeout=20)
        except subprocess.TimeoutExpired:
            srv.kill()
            srv.wait()
    assert recordings_in(out) == [("rlpilot", rid)]
    _check_child_traces(viz.read_recording(out))


def test_merge_missing_file_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="expected an .rrd file"):
        viz.merge_recordings([tmp_path / "nope.rrd"], tmp_path / "out.rrd")


# --- --rerun-spawn without a display ----------------------------------------------------------
_SPAWN_CHILD = textwrap.dedent("""
    import argparse, sys
    from rlpilot import viz
    p = argparse.ArgumentParser(); viz.add_rerun_arguments(p)
    rec = viz.open_recording(p.parse_args(sys.argv[1:]), "sitl")
    if rec is None:
        print("none"); sys.exit(0)
    for k in range(50):
        rec.log_sim(k * 0.02, 0.01 * k, 0.0, 0.03)
    rec.close()
    print("saved")
""")


def test_spawn_headless_warns_once_and_keeps_saving(tmp_path):
    path = tmp_path / "s.rrd"
    res = subprocess.run([sys.executable, "-c", _SPAWN_CHILD, "--rerun-spawn", "--rerun-save",
                          str(path)], env=_child_env(), capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "saved"
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert "--rerun-spawn: cannot start a Rerun viewer" in lines[0]
    assert "no display" in lines[0] and "--rerun-save" in lines[0]
    assert len(viz.read_recording(path)[viz.SIM_THETA][0]) == 50


def test_spawn_headless_alone_gives_no_recorder():
    res = subprocess.run([sys.executable, "-c", _SPAWN_CHILD, "--rerun-spawn"],
                         env=_child_env(), capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "none"
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "nothing will be logged" in lines[0], res.stderr


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            state = next(ln for ln in f if ln.startswith("State:"))
        return "Z" not in state.split()[1]
    except (FileNotFoundError, StopIteration):
        return False


@pytest.mark.parametrize("script, expect", [
    ("echo 'Error: winit EventLoopError: Failed to open connection to X server' >&2; exit 1",
     "exited with code 1: Error: winit EventLoopError"),
    # a wrapper whose child never listens: both must be gone afterwards
    ("sleep 60 & echo $! > {tmp}/child; wait", "did not listen on port"),
])
def test_spawn_viewer_failure_is_detected_and_cleaned_up(tmp_path, script, expect):
    """A viewer that dies at start (no X server) or never listens: a reason, no process left."""
    from rlpilot.viz.viewer import spawn_viewer

    fake = tmp_path / "rerun"
    fake.write_text(f"#!/bin/sh\necho $$ > {tmp_path}/pid\n" + script.format(tmp=tmp_path) + "\n")
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    reason = spawn_viewer(str(fake), _free_port(), timeout_s=1.0, alive_s=0.2)
    assert reason is not None and expect in reason
    for name in ("pid", "child"):
        if (tmp_path / name).exists():
            pid = int((tmp_path / name).read_text())
            t0 = time.monotonic()
            while _alive(pid) and time.monotonic() - t0 < 5:
                time.sleep(0.05)
            assert not _alive(pid), f"{name} {pid} left running"


# --- figures -------------------------------------------------------------------------------
@pytest.mark.parametrize("table", [
    [{"step": "a", "os": 1.0}, {"step": "b", "os": 2.5}],
    {"step": ["a", "b"], "os": [1.0, 2.5]},
])
def test_markdown_table(table):
    from rlpilot.tables import to_markdown

    assert to_markdown(table).splitlines() == ["| step | os |", "|---|---|", "| a | 1 |",
                                               "| b | 2.5 |"]


def test_markdown_named_rows():
    from rlpilot.tables import to_markdown

    md = to_markdown({"0→3°": {"overshoot_pct": 1.0, "settling_s": float("nan")}})
    assert md.splitlines()[2] == "| 0→3° | 1 | – |"


# --- what a pilot sees: measured θ/q, tracking error, mode/arming, the policy's inputs -------
OBS_NAMES = ("err_scaled", "q_scaled", "integral_scaled", "trim_rel_scaled", "goal_scaled")


def _ap_frame(k: int, mode: str, armed: bool, obs_on: bool):
    from types import SimpleNamespace as NS

    theta, q = 0.001 * k, 0.002 * k
    obs = np.arange(5, dtype=np.float32) + k if obs_on else None
    return NS(t_s=k * DT, theta_rad=theta, q_rad_s=q, theta_goal_rad=0.05, elevator_cmd_rad=0.03,
              pwm_us=1500, policy_raw=0.01 * k, latency_ms=0.1, mode=mode, armed=armed, obs=obs)


def test_autopilot_sink_logs_what_the_pilot_sees(tmp_path):
    """θ/q as received, θ_goal − θ, the mode number and armed every frame; the policy's
    inputs (one series per named component) and raw output only while it flies (GUIDED and
    armed); the mode text on each change of mode or arming; wall_time beside sim_time."""
    from rlpilot.viz.reader import timelines_in

    path = tmp_path / "ap.rrd"
    rec = viz.open_recording(_args("--rerun-save", str(path)), "autopilot")
    sink = rec.autopilot_frame_sink(policy_modes=("GUIDED",),
                                    mode_labels={"GUIDED": "GUIDED: policy p.safetensors", "FBWA": "FBWA: lqr"},
                                    obs_names=OBS_NAMES)
    # GUIDED 0-9, FBWA 10-19, MANUAL 20-24, GUIDED disarmed 25-29, GUIDED armed 30-39
    plan = [("GUIDED", True)] * 10 + [("FBWA", True)] * 10 + [("MANUAL", True)] * 5 + \
           [("GUIDED", False)] * 5 + [("GUIDED", True)] * 10
    w0 = time.time()
    for k, (mode, armed) in enumerate(plan):
        sink(_ap_frame(k, mode, armed, obs_on=mode == "GUIDED" and armed))
    w1 = time.time()
    rec.close()
    d = viz.read_recording(path)
    k = np.arange(len(plan))
    t = k * DT
    for ent, want in [(viz.AP_THETA_MEAS, 0.001 * k * DEG), (viz.AP_Q_MEAS, 0.002 * k * DEG),
                      (viz.AP_TRACKING_ERROR, (0.05 - 0.001 * k) * DEG),
                      (viz.AP_MODE_NUMBER, [viz.MODE_NUMBERS[m] for m, _ in plan]),
                      (viz.AP_ARMED, [float(a) for _, a in plan])]:
        np.testing.assert_allclose(d[ent][0], t, atol=1e-9, err_msg=ent)
        np.testing.assert_allclose(d[ent][1], want, rtol=1e-12, atol=1e-12, err_msg=ent)
    flying = np.array([m == "GUIDED" and a for m, a in plan])
    for i, name in enumerate(OBS_NAMES):
        tt, v = d[viz.policy_obs_path(name)]
        np.testing.assert_allclose(tt, t[flying], atol=1e-9, err_msg=name)
        np.testing.assert_allclose(v, i + k[flying], err_msg=name)
    np.testing.assert_allclose(d[viz.AP_POLICY_RAW][0], t[flying], atol=1e-9)
    assert d[viz.AP_MODE][1] == ["GUIDED: policy p.safetensors", "FBWA: lqr", "MANUAL",
                                 "GUIDED: policy p.safetensors, disarmed", "GUIDED: policy p.safetensors"]
    np.testing.assert_allclose(d[viz.AP_MODE][0], [0.0, 0.2, 0.4, 0.5, 0.6], atol=1e-9)
    assert timelines_in(path) == {"sim_time", "wall_time"}
    wt, _ = viz.read_recording(path, timeline=viz.WALL_TIMELINE)[viz.AP_THETA_MEAS]
    assert len(wt) == len(plan) and np.all(np.diff(wt) >= 0)
    assert w0 - 1e-3 <= wt[0] and wt[-1] <= w1 + 1e-3  # the wall clock of each frame


def test_mode_numbers_are_the_autopilots():
    from rlpilot.autopilot.modes import NAMES

    assert viz.MODE_NUMBERS == {name: num for num, name in NAMES.items()}


# --- the layout: no empty panels ----------------------------------------------------------
def _views(path) -> list[list[str]]:
    from rlpilot.viz.reader import blueprint_views

    return blueprint_views(path)


PILOT_VIEWS = {"Pitch θ: truth, received, goal (deg)", "Tracking error θ goal − θ (deg)",
               "Pitch rate q: truth, received (deg/s)", "Elevator: command vs servo (deg)",
               "Mode (0 MANUAL, 5 FBWA, 15 GUIDED)", "Armed (1) / disarmed (0)",
               "Decision latency (ms)", "Events and mode"}
GUST_VIEW = "Gust angle of attack (deg)"
POLICY_VIEWS = {"Policy inputs (observation, GUIDED)", "Policy raw output (-1…1)"}


@pytest.mark.parametrize("layout, extra", [
    ({}, POLICY_VIEWS),                                        # nobody said: the defaults
    ({"gusts": True}, POLICY_VIEWS | {GUST_VIEW}),             # the sitl with gusts
    ({"policy": False}, set()),                                # the autopilot flying the LQR
    ({"gusts": True, "policy": False, "figures": True}, {GUST_VIEW, "Step response"}),
])
def test_layout_has_the_panels_the_flight_has(tmp_path, layout, extra):
    path = tmp_path / "l.rrd"
    rec = viz.open_recording(_args("--rerun-save", str(path)), "sitl")
    if layout:
        rec.set_layout(**layout)
    rec.log_sim(0.0, 0.0, 0.0, 0.0)
    rec.close()
    (views,) = _views(path)  # exactly one layout in the file
    assert set(views) == PILOT_VIEWS | extra and len(views) == len(set(views))


def test_no_blueprint_flag_sends_no_layout(tmp_path):
    path = tmp_path / "child.rrd"
    a = _args("--rerun-save", str(path), "--rerun-no-blueprint")
    rec = viz.open_recording(a, "autopilot")
    rec.set_layout(policy=False)
    rec.log_autopilot(0.0, 0.0, 0.0, None, None, "FBWA")
    rec.close()
    assert _views(path) == []
    assert viz.AP_THETA_GOAL in viz.read_recording(path)
    child = viz.rerun_args_for_child(_args("--rerun-save", "x.rrd"), save_path="/tmp/p.rrd",
                                     blueprint=False)
    assert child == ["--rerun-save", "/tmp/p.rrd", "--rerun-no-blueprint"]


# --- eval: the controllers overlaid -------------------------------------------------------
def test_eval_compare_overlays_the_controllers_in_one_recording(tmp_path, capsys):
    from rlpilot.cli import main
    from rlpilot.viz.reader import recordings_in

    rrd = tmp_path / "eval.rrd"
    assert main(["eval", "--compare", "pid", "lqr", "--no-plot", "--rerun-save", str(rrd)]) == 0
    capsys.readouterr()
    assert len(recordings_in(rrd)) == 1
    d = viz.read_recording(rrd)
    n_cases, n = 33, 301  # the whole-envelope nominal scenario
    tg, goal = d[viz.EVAL_THETA_GOAL]
    assert len(tg) == n_cases * n  # the goal once, not once per controller
    for c in ("pid", "lqr"):
        for series in viz.EVAL_SERIES:
            assert viz.eval_path(c, series) in d, (c, series)
        t, th = d[viz.eval_path(c, "theta_deg")]
        np.testing.assert_array_equal(t, tg)  # every controller on the same case times
        np.testing.assert_allclose(d[viz.eval_path(c, "tracking_error_deg")][1], goal - th,
                                   rtol=1e-12, atol=1e-12)
        assert th[-1] == pytest.approx(goal[-1], abs=0.01)
        assert f"{viz.FIGURES}/{c}" in d
    assert not np.array_equal(d[viz.eval_path("pid", "theta_deg")][1],
                              d[viz.eval_path("lqr", "theta_deg")][1])
    assert not any(k.startswith(("sim/", "autopilot/")) for k in d)  # no one-after-another
    (views,) = _views(rrd)
    assert "Pitch θ: controllers and goal (deg)" in views
