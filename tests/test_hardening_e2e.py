"""The hostile-input findings, end to end: real processes on loopback, a spoofer, replays,
a flood. Each test reproduces one finding of the hardening review and holds the fix."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from rlpilot.link.codec import Encoder
from rlpilot.link.gcs import GroundStation
from rlpilot.link.messages import Attitude, Heartbeat, ServoOutputRaw, StatusText, pitch_to_quaternion
from rlpilot.link.signing import passphrase_key
from rlpilot.link.trace import read_trace

from support import (BAR_SSE_DEG, ENV, RL, finish, gcs_url, local_port_of_sitl, sitl, start_autopilot,
                     servo_reply, sim_socket, statustext, latest_target_deg, wait_for)

HERE = Path(__file__).resolve().parent


# ------------------------------------------------------------------ 2. spoofed frames
def test_spoofed_attitude_ahead_of_every_frame_is_never_flown(procs, gs, tmp_path):
    """A second local process sends fake ATTITUDE (nose 40° down) for every coming frame
    time, ahead of the simulator, with the simulator's ids, the autopilot's own ids, a
    GCS's ids and as MAVLink 1. Before: the fakes poisoned the repeat cache and the
    aircraft went from 2° to -44°. Now they are dropped unread (foreign address)."""
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", "--stats", str(tmp_path / "ap.json"))
    assert gs.set_pitch(2.0).status == "ok"
    s = sitl(procs, "sitl", port, "--speedup", "2", "--duration", "6", tmp=tmp_path)
    wait_for(gs, lambda m: type(m) is Attitude and m.time_boot_ms >= 200, 20, "the flight under way")
    stop = threading.Event()
    sent = [0]

    def spoof():
        fake = sim_socket()
        encs = [Encoder(1, 25), Encoder(1, 1), Encoder(255, 190)]
        v1 = bytes([0xFE, 28, 0, 1, 25, 30]) + bytes(28) + b"\x00\x00"
        k = 0
        while not stop.is_set():
            for j in range(10):  # the next 10 frame times, again and again
                t_ms = 20 * (k + j)
                for e in encs:
                    fake.sendto(e.attitude(t_ms, math.radians(-40), 0.0), ("127.0.0.1", port))
                    sent[0] += 1
                fake.sendto(v1, ("127.0.0.1", port))
            k += 2
            time.sleep(0.002)
        fake.close()

    t = threading.Thread(target=spoof, daemon=True)
    t.start()
    try:
        assert finish(s) == 0
    finally:
        stop.set()
        t.join(2)
    assert sent[0] > 1000
    tr = read_trace(tmp_path / "sitl.npz")
    theta = np.degrees(tr["theta_rad"])
    assert theta.min() > -0.5 and abs(theta[-50:] - 2.0).max() < BAR_SSE_DEG
    assert procs.stop(ap) == 0
    st = json.loads((tmp_path / "ap.json").read_text())
    assert st["sim_foreign"] > 1000 and st["restarts"] == 0 and st["frames"] == 300


def test_a_repeated_frame_with_other_values_is_dropped_not_answered(procs, gs, tmp_path):
    ap, port = start_autopilot(procs, gs, "--controller", "pid", "--stats", str(tmp_path / "ap.json"))
    sim, enc = sim_socket(), Encoder(1, 25)
    try:
        addr = ("127.0.0.1", port)
        sim.sendto(enc.attitude(0, 0.0, 0.0), addr)
        assert servo_reply(sim) is not None
        sim.sendto(enc.attitude(20, 0.01, 0.0), addr)
        first = servo_reply(sim)
        sim.sendto(enc.attitude(20, -0.7, 0.0), addr)       # "repeat" with other values
        assert servo_reply(sim, 0.4) is None
        st = statustext(gs, "frame 20 ms repeated with other values")
        assert st.severity == 4
        sim.sendto(enc.attitude(20, 0.01, 0.0), addr)       # a true repeat: the cached answer
        again = servo_reply(sim)
        assert again is not None and again.servo2_raw == first.servo2_raw
        sim.sendto(Encoder(1, 1).attitude(40, 0.5, 0.0), addr)  # claims the autopilot's own ids
        assert servo_reply(sim, 0.4) is None
    finally:
        sim.close()
    assert procs.stop(ap) == 0
    st = json.loads((tmp_path / "ap.json").read_text())
    assert st["mismatched_repeats"] == 1 and st["repeated"] == 1 and st["rx_sim"]["spoofed"] == 1


# ------------------------------------------------------------------ 3. replays
def test_signed_frames_replayed_across_links_are_refused(procs, tmp_path):
    keyfile = tmp_path / "key.txt"
    keyfile.write_text("replay test\n")
    key = passphrase_key("replay test")
    a, b = GroundStation("udpin:127.0.0.1:0", key), GroundStation("udpin:127.0.0.1:0", key)
    try:
        ap, port = start_autopilot(procs, a, "--controller", "pid", "--signing-key", str(keyfile),
                                   "--gcs", gcs_url(a), "--gcs", gcs_url(b), "--stats", str(tmp_path / "ap.json"))
        wait_for(b, lambda m: type(m) is Heartbeat, 5, "B's heartbeat")
        captured = a.send_target_q(pitch_to_quaternion(math.radians(4.0)))  # on link A
        assert latest_target_deg(a) == pytest.approx(4.0, abs=1e-3)
        assert a.set_pitch(1.0).status == "ok"
        b.link.send(captured, b.autopilot)                    # the same signed bytes on link B
        time.sleep(0.2)
        assert latest_target_deg(b) == pytest.approx(1.0, abs=1e-3)
        s = sitl(procs, "sitl1", port, "--speedup", "0", "--duration", "1", "--signing-key", str(keyfile),
                 tmp=tmp_path)
        assert finish(s) == 0
        # the autopilot's own signed ATTITUDE (its GCS stream) replayed into its simulator port,
        # once the simulator is silent long enough to be re-pinned: refused as a spoof
        own = None
        while own is None:
            got = a.link.endpoint.recv(2.0)
            assert got is not None
            if any(type(m) is Attitude for m in a.link.decoder.decode(got[0])):
                own = got[0]
        time.sleep(2.2)
        fake = sim_socket()
        for _ in range(20):
            fake.sendto(own, ("127.0.0.1", port))
        assert servo_reply(fake, 0.4) is None
        fake.close()
        s = sitl(procs, "sitl2", port, "--speedup", "0", "--duration", "1", "--signing-key", str(keyfile),
                 tmp=tmp_path)
        assert finish(s) == 0
        assert procs.stop(ap) == 0
    finally:
        a.close()
        b.close()
    st = json.loads((tmp_path / "ap.json").read_text())
    assert st["rx_gcs"][1]["replayed"] >= 1 and st["targets_accepted"] == 2
    # the second simulator's restart is the only reset: the 20 replays reset nothing
    assert st["rx_sim"]["spoofed"] == 20 and st["restarts"] == 1 and st["frames"] == 100


def test_replayed_servo_outputs_never_fly_a_free_running_sitl(procs, gs, tmp_path):
    """The autopilot's signed SERVO_OUTPUT_RAW, captured from its GCS stream (another link
    id, so new to the simulator's replay table), replayed into a free-running sitl. Before:
    it flew them (pitch +13.6° with the target -5°)."""
    keyfile = tmp_path / "key.txt"
    keyfile.write_text("free running\n")
    key = passphrase_key("free running")
    g = GroundStation("udpin:127.0.0.1:0", key)
    try:
        ap, port = start_autopilot(procs, g, "--controller", "lqr", "--signing-key", str(keyfile))
        s = sitl(procs, "sitl", port, "--no-lockstep", "--duration", "4", "--signing-key", str(keyfile),
                 tmp=tmp_path)
        sitl_port = local_port_of_sitl(s.log)
        wait_for(g, lambda m: type(m) is Attitude and m.time_boot_ms >= 300, 10, "flight under way")
        captured = []
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            got = g.link.endpoint.recv(0.2)
            if got is not None and any(type(m) is ServoOutputRaw for m in g.link.decoder.decode(got[0])):
                captured.append(got[0])
        assert captured
        assert g.set_pitch(-5.0).status == "ok"
        rep = sim_socket()
        end = time.monotonic() + 2.5
        while time.monotonic() < end:
            for c in captured:
                rep.sendto(c, ("127.0.0.1", sitl_port))
            time.sleep(0.005)
        rep.close()
        assert finish(s) == 0
        assert procs.stop(ap) == 0
    finally:
        g.close()
    tr = read_trace(tmp_path / "sitl.npz")
    theta = np.degrees(tr["theta_rad"])
    assert theta.max() < 0.5 and abs(theta[-25:] + 5.0).max() < 0.1
    st = json.loads((tmp_path / "sitl.json").read_text())
    assert st["foreign"] > 100


# ------------------------------------------------------------------ 4. one source of truth
def test_an_elevator_authority_limit_limits_the_command_and_never_rescales_the_pwm_map(procs, gs, tmp_path):
    """Before: --elevator-limit-deg 5 rescaled the autopilot's PWM map while the sitl kept
    ±15°; the loop gain tripled and the flight settled 4.9° off."""
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", "--elevator-limit-deg", "5")
    assert gs.set_pitch(8.0).status == "ok"
    s = sitl(procs, "sitl", port, "--speedup", "0", "--duration", "5", tmp=tmp_path)
    assert finish(s) == 0
    assert procs.stop(ap) == 0
    tr = read_trace(tmp_path / "sitl.npz")
    cmd = np.degrees(tr["elevator_cmd_rad"])
    assert np.abs(cmd).max() <= 5.0 + 0.04  # one PWM µs is 0.0375°
    assert cmd.min() < -4.9                 # the step used the authority it has: nose-up stop
    assert abs(np.degrees(tr["theta_rad"][-50:]) - 8.0).max() < BAR_SSE_DEG


def test_a_policy_flies_only_the_goal_range_it_was_trained_on(procs, gs, tmp_path):
    """The shipped ddpg.safetensors was trained on the aircraft's whole ±10° envelope: nothing narrows
    it. The same weights with a ±8° trained range in their file: the autopilot narrows its
    envelope to ±8° and says so."""
    from rlpilot.autopilot.policy_file import load_policy, save_policy, shipped_policy

    pol = load_policy(shipped_policy())
    assert pol.goal_range_deg == (-10.0, 10.0)
    ap, _ = start_autopilot(procs, gs)
    assert "the policy was trained on goals" not in ap.log.read_text()
    res = gs.set_pitch(10.0)
    assert res.status == "ok" and res.active_deg == pytest.approx(10.0, abs=1e-3)
    assert procs.stop(ap) == 0
    meta = dict(pol.meta, task=dict(pol.meta["task"], goal_range_deg=[-8.0, 8.0]))
    narrow = tmp_path / "narrow.safetensors"
    save_policy(narrow, pol.weights, pol.activations, pol.output, meta)
    gs.heartbeat = None
    ap2, _ = start_autopilot(procs, gs, "--policy", str(narrow), name="autopilot2")
    assert "pitch envelope -8..8 deg: the policy was trained on goals" in ap2.log.read_text()
    res = gs.set_pitch(9.0)
    assert res.status == "clamped" and res.active_deg == pytest.approx(8.0, abs=1e-3)
    assert procs.stop(ap2) == 0


def _said(gs: GroundStation, start: str) -> StatusText:
    """A STATUSTEXT starting with ``start``: already heard, or within 5 s."""
    for m in gs.statustexts:
        if m.text.startswith(start):
            gs.statustexts.remove(m)
            return m
    return statustext(gs, start)


def test_the_active_target_is_announced_when_the_autopilot_starts_and_when_a_gcs_is_heard(procs, gs):
    ap, _ = start_autopilot(procs, gs, "--controller", "pid")
    _said(gs, "autopilot started: pitch target 0.00 deg")
    assert gs.set_pitch(4.0).status == "ok"
    assert procs.stop(ap) == 0
    gs.heartbeat = None
    ap2, _ = start_autopilot(procs, gs, "--controller", "pid", name="autopilot2")
    st = _said(gs, "autopilot started: pitch target 0.00 deg")  # the 4° are gone: said so
    assert st.severity == 5
    gs.send_heartbeat()
    _said(gs, "GCS heard: pitch target 0.00 deg")
    assert procs.stop(ap2) == 0


def _policy_with(tmp_path: Path, limit_deg: float) -> Path:
    from rlpilot.autopilot.observation import ObservationSpec
    from rlpilot.autopilot.policy_file import save_policy

    meta = {"observation": ObservationSpec().to_dict(),
            "action": {"mode": "rate", "limit_deg": limit_deg, "rate_limit_deg_s": 60, "dt_s": 0.02},
            "algo": "test", "preset": "test"}
    p = tmp_path / f"limit{limit_deg:g}.safetensors"
    save_policy(p, [(np.ones((4, 5)), np.zeros(4)), (np.ones((1, 4)), np.zeros(1))], ["relu", "none"], "tanh",
                meta)
    return p


@pytest.mark.parametrize("argv, expect", [
    (["autopilot", "--controller", "pid", "--pitch-limit-deg", "1000"], "expected --pitch-limit-deg"),
    (["autopilot", "--controller", "pid", "--elevator-limit-deg", "20"], "servo allows 15"),
    (["autopilot", "--controller", "pid", "--elevator-rate-limit-deg-s", "nan"], "rate limit in"),
    (["autopilot", "--controller", "pid", "--attitude-timeout-s", "0.0001"], "attitude timeout of 0.1"),
    (["autopilot", "--controller", "pid", "--run-time-s", "nan"], "expected --run-time-s"),
    (["autopilot", "--controller", "pid", "--stats", "/nonexistent/dir/ap.json"], "existing directory"),
    (["sitl", "--duration", "1e308"], "expected --duration"),
    (["sitl", "--stall-timeout-s", "nan"], "expected --stall-timeout-s"),
    (["sitl", "--speedup", "inf"], "expected --speedup"),
    (["sitl", "--initial-pitch-deg", "nan"], "expected --initial-pitch-deg"),
    (["sitl", "--trace", "/nonexistent/dir/t.npz"], "existing directory"),
])
def test_bad_arguments_are_one_line_before_anything_runs(argv, expect):
    out = subprocess.run(RL + argv, capture_output=True, text=True, timeout=60, env=ENV)
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and expect in lines[0], out.stderr


def test_a_policy_whose_limits_differ_from_the_aircraft_is_refused_showing_both(tmp_path):
    out = subprocess.run(RL + ["autopilot", "--policy", str(_policy_with(tmp_path, 10.0))], capture_output=True,
                         text=True, timeout=60, env=ENV)
    assert out.returncode == 2
    (line,) = [x for x in out.stderr.splitlines() if x.strip()]
    assert "limits mismatch" in line and "±15°" in line and "±10°" in line


def test_an_aircraft_file_sets_the_pwm_calibration_of_both_processes(procs, gs, tmp_path):
    """A reversed servo with its own end points, from one file both processes read."""
    from rlpilot.sim.aircraft import DATA_FILE

    text = DATA_FILE.read_text().replace("pwm_reversed = false", "pwm_reversed = true") \
        .replace("pwm_min_us = 1100", "pwm_min_us = 1000").replace("pwm_max_us = 1900", "pwm_max_us = 2000")
    assert "pwm_reversed = true" in text and "pwm_min_us = 1000" in text
    ac = tmp_path / "reversed.toml"
    ac.write_text(text)
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", "--aircraft", str(ac),
                               "--trace", str(tmp_path / "ap.npz"))
    assert gs.set_pitch(-3.0).status == "ok"
    s = sitl(procs, "sitl", port, "--speedup", "0", "--duration", "4", "--aircraft", str(ac), tmp=tmp_path)
    assert finish(s) == 0
    assert procs.stop(ap) == 0
    at, tr = read_trace(tmp_path / "ap.npz"), read_trace(tmp_path / "sitl.npz")
    elev = np.degrees(tr["elevator_cmd_rad"][-1])
    assert elev > 2.0 and (at["pwm_us"] < 1500).all()  # trailing edge down below 1500 µs: reversed
    assert at["pwm_us"][-20:].mean() == pytest.approx(1500 - elev / 15 * 500, abs=1.0)  # 500 µs per 15°
    assert abs(np.degrees(tr["theta_rad"][-50:]) + 3.0).max() < BAR_SSE_DEG


# ------------------------------------------------------------------ 1. the flood
class HeartbeatClock(threading.Thread):
    """A second ground station that only notes when each HEARTBEAT arrives."""

    def __init__(self, g: GroundStation):
        super().__init__(daemon=True)
        self.g, self.times, self.stop = g, [], threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            for m in self.g.poll(0.1):
                if type(m) is Heartbeat:
                    self.times.append(time.monotonic())


def _flood(seconds: float, count: int, *ports: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(HERE / "flood.py"), "--seconds", str(seconds), "--count",
                             str(count), *(f"127.0.0.1:{p}" for p in ports)], stdout=subprocess.PIPE, text=True,
                            env=ENV)


def _step_figures(tmp_path: Path, name: str, goal_deg: float):
    """Step figures of a flown trace from the frame the autopilot first flew ``goal_deg``."""
    from rlpilot.evaluate.metrics import step_metrics

    tr = read_trace(tmp_path / f"{name}.npz")
    at = read_trace(tmp_path / "ap.npz")
    on = at["t_s"][np.abs(np.degrees(at["theta_goal_rad"]) - goal_deg) < 1e-6]
    t0 = on[on >= tr["t_s"][0]][0] if name == "sitl" else tr["t_s"][0]
    sl = tr["t_s"] >= t0 - 1e-9
    return step_metrics(tr["t_s"][sl] - t0, tr["theta_rad"][sl], math.radians(goal_deg),
                        tr["elevator_rad"][sl])


@pytest.mark.slow  # 24 s: the whole flood; make test-all
@pytest.mark.timing
def test_a_flood_on_every_port_loses_no_frame_and_the_step_meets_the_bar(procs, gs, tmp_path):
    """100k mixed bad datagrams (random bytes, truncated, bad CRC, MAVLink 1, unknown ids,
    64 KB frame-start garbage and packed valid frames at 1 MB/s a port) to both autopilot
    ports and the sitl's, during a lockstep flight and then a free-running one, with the
    shipped policy flying a 3° step.

    Lockstep cannot lose a frame to timing: it must lose none. Free-running frames follow
    the wall clock, so what another process on the machine costs is measured by a control
    flight without the flood, in the same test: the flooded flight may miss at most one
    frame more than the control, and its heartbeats may pause at most 1 s longer."""
    watch = GroundStation("udpin:127.0.0.1:0")
    clock = HeartbeatClock(watch)
    try:
        ap, port = start_autopilot(procs, gs, "--gcs", gcs_url(gs), "--gcs", gcs_url(watch),
                                   "--trace", str(tmp_path / "ap.npz"), "--stats", str(tmp_path / "ap.json"))
        clock.start()
        gcs_port = gs.autopilot[1]
        # lockstep at real time, 8 s, flooded for 7 s
        s = sitl(procs, "sitl", port, "--speedup", "1", "--duration", "8", tmp=tmp_path)
        t_flood = [time.monotonic()]
        flood = _flood(7.0, 60_000, port, gcs_port, local_port_of_sitl(s.log))
        wait_for(gs, lambda m: type(m) is Attitude and m.time_boot_ms >= 1000, 20, "sim time 1 s")
        assert gs.set_pitch(3.0, timeout_s=5).status == "ok"
        assert finish(s) == 0
        report1 = json.loads(flood.communicate(timeout=30)[0])
        t_flood.append(time.monotonic())
        time.sleep(2.2)  # the simulator port re-pins a new simulator after 2 s of silence
        # the control: free-running, 5 s, no flood
        t_control = [time.monotonic()]
        s0 = sitl(procs, "sitl_control", port, "--no-lockstep", "--duration", "5", tmp=tmp_path)
        assert finish(s0) == 0
        t_control.append(time.monotonic())
        time.sleep(2.2)
        # free-running, 5 s, flooded throughout: the aircraft starts level, the target is 3°
        s2 = sitl(procs, "sitl_free", port, "--no-lockstep", "--duration", "5", tmp=tmp_path)
        t_flood.append(time.monotonic())
        flood = _flood(4.5, 40_000, port, gcs_port, local_port_of_sitl(s2.log))
        assert finish(s2) == 0
        report2 = json.loads(flood.communicate(timeout=30)[0])
        t_flood.append(time.monotonic())
        assert ap.poll() is None  # alive
        assert procs.stop(ap) == 0
    finally:
        clock.stop.set()
        clock.join(2)
        watch.close()
    assert report1["sent"] + report2["sent"] == 100_000 and report1["big"] > 300
    lock, control, free = (json.loads((tmp_path / f"{n}.json").read_text())
                           for n in ("sitl", "sitl_control", "sitl_free"))
    assert lock["frames"] == 400 and lock["stale"] == 0  # lockstep: no frame lost
    assert control["frames"] == free["frames"] == 250
    assert free["missed"] <= control["missed"] + 1, (free["missed"], control["missed"])
    assert lock["foreign"] > 1000 and free["foreign"] > 1000
    beats = np.asarray(clock.times)

    def worst_gap(a: float, b: float) -> float:
        inside = beats[(beats >= a) & (beats <= b)]
        return float(np.diff(np.concatenate([[a], inside, [b]])).max())

    control_gap = worst_gap(*t_control)
    flood_gap = max(worst_gap(t_flood[0], t_flood[1]), worst_gap(t_flood[2], t_flood[3]))
    assert flood_gap <= control_gap + 1.0, (flood_gap, control_gap)
    ap_st = json.loads((tmp_path / "ap.json").read_text())
    assert ap_st["sim_foreign"] > 10_000 and ap_st["rx_gcs"][0]["dropped"] > 10_000
    assert ap_st["targets_accepted"] == 1 and ap_st["frames"] == 900
    for name in ("sitl", "sitl_free"):
        m = _step_figures(tmp_path, name, 3.0)
        assert m.settling_time_s is not None and m.settling_time_s <= 1.5, (name, m)
        assert m.overshoot_pct <= 5.0 and m.sse_deg <= BAR_SSE_DEG, (name, m)
