"""End-to-end: real ``rlpilot sitl`` / ``rlpilot autopilot`` / ``rlpilot set-pitch``
processes on 127.0.0.1 with free ports, plus the test acting as simulator, autopilot or
ground station where it needs to see the wire. Every process is stopped in a finalizer.

The reference decoder for the wire format in these tests is pymavlink itself (an
independent check of rlpilot's codec), and MAVProxy for interop.
"""

from __future__ import annotations

import json
import math
import random
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from rlpilot.link import messages as wire
from rlpilot.link.codec import Encoder
from rlpilot.link.messages import Attitude, AttitudeTarget, Heartbeat, StatusText, pitch_to_quaternion, quaternion_pitch
from rlpilot.link.signing import load_signing_key, passphrase_key
from rlpilot.link.endpoint import Link
from rlpilot.link.gcs import GcsTimeout, GroundStation
from rlpilot.link.trace import read_trace

from support import (BAR_SSE_DEG, ENV, RL, finish, free_port, gcs_url, heartbeat, sitl,
                     local_port_of_sitl, start_autopilot, statustext, target_deg, wait_for)

def reference_decoder():
    from pymavlink.dialects.v20 import common as mavlink2

    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    return mav


# ================================================================== simulator link
def test_lockstep_frame_echo_repeated_frame_and_restart(procs, gs, tmp_path):
    """The test is the simulator: one reply per ATTITUDE with the frame echo; a repeated
    frame gets the same answer and moves no state; time going back resets the state."""
    ap, port = start_autopilot(procs, gs, "--controller", "pid", "--stats", str(tmp_path / "ap.json"))
    hb = heartbeat(gs)
    assert (hb.type, hb.autopilot, hb.system_status) == (wire.MAV_TYPE_FIXED_WING,
                                                         wire.MAV_AUTOPILOT_GENERIC, wire.MAV_STATE_STANDBY)
    ref = reference_decoder()
    sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sim.bind(("127.0.0.1", 0))
    sim.settimeout(2.0)
    enc = Encoder(wire.SIM_SYSTEM, wire.SIM_COMPONENT)
    theta = math.radians(0.3)  # inside the PID's integration band: its state moves each frame

    def frame(t_ms: int) -> int:
        sim.sendto(enc.attitude(t_ms, theta, 0.0), ("127.0.0.1", port))
        while True:
            data, _ = sim.recvfrom(4096)
            msgs = ref.parse_buffer(data) or []
            outs = [m for m in msgs if m.get_type() == "SERVO_OUTPUT_RAW"]
            if outs:
                break  # (HEARTBEATs on the sim link are allowed)
        (m,) = outs
        assert m.time_usec == t_ms * 1000 and m.port == 0
        assert (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)
        assert [m.servo1_raw, m.servo3_raw, m.servo4_raw, m.servo5_raw, m.servo6_raw, m.servo7_raw,
                m.servo8_raw] == [0] * 7
        assert 1100 <= m.servo2_raw <= 1900
        return m.servo2_raw

    first = [frame(20 * k) for k in range(40)]
    assert len(set(first)) > 3  # the state really moves
    second = []
    for k in range(40):  # restart (time back to 0) with frame 20 sent three times
        second.append(frame(20 * k))
        if k == 20:
            assert frame(20 * k) == second[-1] and frame(20 * k) == second[-1]
    assert second == first  # reset on restart, and the repeats advanced nothing
    sim.settimeout(0.3)
    with pytest.raises(socket.timeout):  # nothing extra: exactly one reply per ATTITUDE
        while True:
            data, _ = sim.recvfrom(4096)
            if any(m.get_type() == "SERVO_OUTPUT_RAW" for m in ref.parse_buffer(data) or []):
                break
    assert heartbeat(gs).system_status in (wire.MAV_STATE_ACTIVE, wire.MAV_STATE_CRITICAL)
    assert procs.stop(ap) == 0
    st = json.loads((tmp_path / "ap.json").read_text())
    assert (st["frames"], st["repeated"], st["restarts"]) == (80, 2, 1)
    sim.close()


def test_sitl_resends_ignores_stale_and_clamps_pwm(procs, tmp_path):
    """The test is the autopilot: sitl resends an unanswered frame after 0.5 s, ignores a
    reply with the wrong echo and clamps out-of-range PWM."""
    with Link("udpin:127.0.0.1:0", 1, 1) as ap:
        port = ap.endpoint.local[1]
        p = sitl(procs, "sitl", port, "--speedup", "0", "--duration", "0.2", tmp=tmp_path)
        seen: list[int] = []
        deadline = time.monotonic() + 20
        while p.poll() is None and time.monotonic() < deadline:
            for m, addr in ap.receive(0.2):
                if type(m) is not Attitude:
                    continue
                seen.append(m.time_boot_ms)
                if m.time_boot_ms == 40 and seen.count(40) == 1:
                    continue  # leave frame 2 unanswered once: it must come again after 0.5 s
                if m.time_boot_ms == 60 and seen.count(60) == 1:
                    ap.send(ap.encoder.servo_output_raw(999_000, 1500), addr)  # stale echo first
                ap.send(ap.encoder.servo_output_raw(m.time_boot_ms * 1000, 2500), addr)  # out of range
        assert finish(p) == 0
    st = json.loads((tmp_path / "sitl.json").read_text())
    assert st["frames"] == 10 and st["resent"] == 1 and st["stale"] == 1 and st["pwm_clamped"] >= 10
    assert seen.count(40) == 2
    tr = read_trace(tmp_path / "sitl.npz")
    assert np.allclose(np.degrees(tr["elevator_cmd_rad"]), 15.0)  # 2500 µs clamped to +15°
    assert np.all(np.abs(np.degrees(tr["elevator_rad"])) <= 15.0 + 1e-9)


@pytest.mark.timing
def test_set_pitch_confirmed_aircraft_converges_and_streams(procs, gs, tmp_path):
    cli_port = free_port()
    ap, port = start_autopilot(procs, gs, "--controller", "pid", "--gcs", gcs_url(gs), "--gcs",
                               f"udpout:127.0.0.1:{cli_port}", "--trace", str(tmp_path / "ap.npz"))
    s = sitl(procs, "sitl", port, "--speedup", "2", "--duration", "6", tmp=tmp_path)
    wait_for(gs, lambda m: type(m) is Attitude and m.time_boot_ms >= 600, 20, "sim time 0.6 s")
    out = subprocess.run(RL + ["set-pitch", "3", "--gcs", f"udpin:127.0.0.1:{cli_port}", "--timeout-s", "5"],
                         capture_output=True, text=True, timeout=60, env=ENV)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "pitch target 3.00 deg active"
    while gs.link.endpoint.recv_nowait() is not None:  # drop what queued meanwhile
        pass
    counts: dict[str, int] = {}
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        for m in gs.poll(t_end - time.monotonic()):
            counts[type(m).__name__] = counts.get(type(m).__name__, 0) + 1
    # the 1 Hz heartbeat: at most 2 in the second; none only when one fell just before the
    # window and the next just after it (timer jitter), so then one within another 0.5 s
    t_hb = time.monotonic() + 0.5
    while counts.get("Heartbeat", 0) == 0 and time.monotonic() < t_hb:
        for m in gs.poll(t_hb - time.monotonic()):
            if type(m).__name__ == "Heartbeat":
                counts["Heartbeat"] = 1
    assert 7 <= counts.get("Attitude", 0) <= 13 and 7 <= counts.get("AttitudeTarget", 0) <= 13
    assert 7 <= counts.get("ServoOutputRaw", 0) <= 13 and 1 <= counts.get("Heartbeat", 0) <= 2
    assert finish(s) == 0
    st = json.loads((tmp_path / "sitl.json").read_text())
    assert st["frames"] == 300 and st["resent"] == 0 and st["stale"] == 0
    assert st["speedup"] <= 2.1  # paced: never faster than --speedup 2 (a loaded machine may be slower)
    tr = read_trace(tmp_path / "sitl.npz")
    assert abs(np.degrees(tr["theta_rad"][-50:]) - 3.0).max() < BAR_SSE_DEG
    assert procs.stop(ap) == 0
    at = read_trace(tmp_path / "ap.npz")
    assert len(at["t_s"]) == 300 and np.allclose(at["t_s"], tr["t_s"])


def test_targets_clamped_malformed_and_not_for_us(procs, gs):
    cli_port = free_port()
    ap, _ = start_autopilot(procs, gs, "--controller", "pid", "--gcs", gcs_url(gs), "--gcs",
                            f"udpout:127.0.0.1:{cli_port}")
    out = subprocess.run(RL + ["set-pitch", "20", "--gcs", f"udpin:127.0.0.1:{cli_port}", "--timeout-s", "5"],
                         capture_output=True, text=True, timeout=60, env=ENV)
    # accepted but clamped: the clamped target is active, so the exit status is success
    assert out.returncode == 0 and "pitch target 10.00 deg active (asked for 20: clamped" in out.stdout
    assert gs.set_pitch(4.0).status == "ok"
    for q, mask, why in [((0.5, 0.0, 0.0, 0.0), wire.PITCH_ONLY_MASK, "|q|=0.500"),
                         ((math.nan, 0.0, 0.0, 0.0), wire.PITCH_ONLY_MASK, "NaN"),
                         (pitch_to_quaternion(0.1), wire.PITCH_ONLY_MASK | wire.IGNORE_ATTITUDE, "attitude")]:
        gs.send_target_q(q, mask)
        st = statustext(gs, "target refused")
        assert why in st.text and st.severity == wire.SEVERITY["warning"]
    gs.send_target_q(pitch_to_quaternion(math.radians(-2)), target_system=7)  # not for us: ignored
    gs.send_target_q(pitch_to_quaternion(math.radians(-2)), target_component=50)
    time.sleep(0.3)
    assert target_deg(gs) == pytest.approx(4.0, abs=1e-3)
    gs.send_target_q(pitch_to_quaternion(math.radians(-2)), target_system=0, target_component=0)  # broadcast
    m = wait_for(gs, lambda m: type(m) is AttitudeTarget and abs(math.degrees(quaternion_pitch(m.q)) + 2) < 1e-3,
                 2, "broadcast target accepted")
    assert m.type_mask == wire.PITCH_ONLY_MASK
    assert procs.stop(ap) == 0


def test_gcs_loss_failsafe_and_attitude_loss(procs, gs):
    ap, port = start_autopilot(procs, gs, "--controller", "pid", "--gcs-timeout-s", "1")
    enc = Encoder(wire.SIM_SYSTEM, wire.SIM_COMPONENT)
    sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stop, frames_on, heartbeats_on = threading.Event(), threading.Event(), threading.Event()
    frames_on.set()
    heartbeats_on.set()

    def background():  # a fake simulator at 50 Hz and the GCS heartbeat at 5 Hz
        k = i = 0
        while not stop.is_set():
            if frames_on.is_set():
                sim.sendto(enc.attitude(20 * k, 0.0, 0.0), ("127.0.0.1", port))
                k += 1
            if heartbeats_on.is_set() and i % 10 == 0:
                gs.send_heartbeat()
            i += 1
            time.sleep(0.02)

    t = threading.Thread(target=background, daemon=True)
    t.start()
    is_hb = (lambda status: lambda m: type(m) is Heartbeat and m.system_status == status)
    try:
        assert gs.set_pitch(4.0).status == "ok"
        wait_for(gs, is_hb(wire.MAV_STATE_ACTIVE), 3, "HEARTBEAT active")
        # GCS silent for > 1 s: target back to 0 with STATUSTEXT, HEARTBEAT critical
        heartbeats_on.clear()
        st = statustext(gs, "GCS lost", timeout=4)
        assert st.severity == wire.SEVERITY["critical"]
        wait_for(gs, is_hb(wire.MAV_STATE_CRITICAL), 3, "HEARTBEAT critical")
        assert target_deg(gs) == pytest.approx(0.0, abs=1e-6)
        heartbeats_on.set()
        statustext(gs, "GCS regained")
        wait_for(gs, is_hb(wire.MAV_STATE_ACTIVE), 3, "HEARTBEAT active again")
        assert target_deg(gs) == pytest.approx(0.0, abs=1e-6)  # not restored
        # attitude loss: 0.5 s without ATTITUDE -> critical; frames again -> cleared
        frames_on.clear()
        statustext(gs, "attitude lost", timeout=3)
        wait_for(gs, is_hb(wire.MAV_STATE_CRITICAL), 3, "HEARTBEAT critical (attitude)")
        frames_on.set()
        statustext(gs, "attitude regained", timeout=3)
        wait_for(gs, is_hb(wire.MAV_STATE_ACTIVE), 3, "HEARTBEAT active (attitude back)")
    finally:
        stop.set()
        t.join(2)
        sim.close()
    assert procs.stop(ap) == 0


def _nan_policy(path: Path) -> Path:
    from rlpilot.autopilot.observation import ObservationSpec
    from rlpilot.autopilot.policy_file import save_policy

    # finite weights (a NaN weight is refused at load) whose output is inf - inf = NaN as soon
    # as the tracking error is not 0: the fault happens in flight
    w1 = np.zeros((2, 5), dtype=np.float32)
    w1[0, 0], w1[1, 0] = 3e38, -3e38
    weights = [(w1, np.zeros(2)), (np.ones((1, 2)), np.zeros(1))]
    meta = {"observation": ObservationSpec().to_dict(),
            "action": {"mode": "rate", "limit_deg": 15, "rate_limit_deg_s": 60, "dt_s": 0.02},
            "algo": "nan", "preset": "test"}
    save_policy(path, weights, ["none", "none"], "tanh", meta)
    return path


def test_nan_policy_engages_the_fallback_and_still_tracks(procs, gs, tmp_path):
    policy = _nan_policy(tmp_path / "nan.safetensors")
    ap, port = start_autopilot(procs, gs, "--policy", str(policy), "--trace", str(tmp_path / "ap.npz"),
                               "--stats", str(tmp_path / "ap.json"))
    assert gs.set_pitch(3.0).status == "ok"
    s = sitl(procs, "sitl", port, "--speedup", "0", "--duration", "5", tmp=tmp_path)
    assert finish(s) == 0
    st = statustext(gs, "policy fault")
    assert "fallback lqr" in st.text
    time.sleep(0.3)
    assert not [m for m in gs.poll(0.2) if type(m) is StatusText and m.text.startswith("policy fault")]
    assert procs.stop(ap) == 0
    stats = json.loads((tmp_path / "ap.json").read_text())
    assert stats["mode"] == "FBWA" and "non-finite" in stats["fault"]
    at = read_trace(tmp_path / "ap.npz")
    assert np.all(at["mode"] == 5.0) and np.all(np.abs(np.degrees(at["elevator_cmd_rad"])) <= 15)
    tr = read_trace(tmp_path / "sitl.npz")
    assert len(tr["t_s"]) == 250
    assert abs(np.degrees(tr["theta_rad"][-50:]) - 3.0).max() < BAR_SSE_DEG


def test_signing(procs, tmp_path):
    keyfile = tmp_path / "key.txt"
    keyfile.write_text("rlpilot test passphrase\n")
    key = load_signing_key(keyfile)
    signed = GroundStation("udpin:127.0.0.1:0", key)
    plain = GroundStation("udpin:127.0.0.1:0")
    wrong = GroundStation("udpin:127.0.0.1:0", passphrase_key("not it"))
    try:
        ap, port = start_autopilot(procs, signed, "--controller", "pid", "--signing-key", str(keyfile),
                                   "--gcs", gcs_url(signed), "--gcs", gcs_url(plain), "--gcs", gcs_url(wrong),
                                   "--stats", str(tmp_path / "ap.json"))
        hb = heartbeat(signed)
        assert hb.signed
        assert signed.set_pitch(2.0).status == "ok"
        heartbeat(plain)  # no key: it hears the (signed) stream but cannot verify it
        with pytest.raises(GcsTimeout, match="signs its messages .*give --signing-key"):
            plain.set_pitch(5.0, timeout_s=1.2)  # unsigned: not acted on, and it says why
        got = wrong.link.endpoint.recv(3.0)  # the wrong key rejects all it hears; learn the address raw
        assert got is not None and wrong.link.decoder.decode(got[0]) == []
        wrong.autopilot = got[1]
        for _ in range(3):
            wrong.send_target_q(pitch_to_quaternion(math.radians(6.0)))  # wrongly signed: not acted on
        time.sleep(0.3)
        assert target_deg(signed) == pytest.approx(2.0, abs=1e-3)
        replay = signed.send_target_q(pitch_to_quaternion(math.radians(4.0)))
        wait_for(signed, lambda m: type(m) is AttitudeTarget and abs(math.degrees(quaternion_pitch(m.q)) - 4) < 1e-3,
                 2, "signed target 4 deg")
        assert signed.set_pitch(1.0).status == "ok"
        signed.link.send(replay, signed.autopilot)  # replayed: not acted on
        time.sleep(0.4)
        signed.poll(0.05)
        assert target_deg(signed) == pytest.approx(1.0, abs=1e-3)
        # the simulator link is signed too: a signed sitl flies, an unsigned one gets no reply
        s = sitl(procs, "sitl_signed", port, "--speedup", "0", "--duration", "1", "--signing-key", str(keyfile),
                 tmp=tmp_path)
        assert finish(s) == 0
        assert json.loads((tmp_path / "sitl_signed.json").read_text())["frames"] == 50
        s = sitl(procs, "sitl_plain", port, "--speedup", "0", "--duration", "1", "--stall-timeout-s", "1",
                 tmp=tmp_path)
        assert finish(s) == 3
        assert "expected a SERVO_OUTPUT_RAW" in s.log.read_text()
        assert procs.stop(ap) == 0
    finally:
        for g in (signed, plain, wrong):
            g.close()
    st = json.loads((tmp_path / "ap.json").read_text())
    gcs_rx = st["rx_gcs"]
    assert gcs_rx[0]["replayed"] >= 1 and gcs_rx[1]["unsigned"] >= 1 and gcs_rx[2]["bad_signature"] >= 1
    # the unsigned sitl was never answered: dropped as unsigned, or (within 2 s of the signed
    # simulator, still pinned) as a foreign sender
    assert st["rx_sim"]["unsigned"] + st["sim_foreign"] >= 1 and st["targets_accepted"] == 3


# ================================================================== robustness
class Flooder(threading.Thread):
    """Sends garbage, truncated frames, bad-CRC frames and valid unknown junk to ports."""

    def __init__(self, targets: list[tuple[str, int]], rate_hz: float = 1500.0):
        super().__init__(daemon=True)
        self.targets = targets
        self.period = 1.0 / rate_hz
        self.stop = threading.Event()
        self.sent = 0

    def run(self) -> None:
        rng = random.Random(7)
        enc = Encoder(1, 25)
        att = enc.attitude(0, 0.3, 0.0)
        sat = Encoder(255, 190).set_attitude_target(pitch_to_quaternion(0.1))
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        kinds = [
            lambda: bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 280))),
            lambda: att[: rng.randint(1, len(att) - 1)],
            lambda: sat[: rng.randint(1, len(sat) - 1)],
            lambda: att[:-2] + b"\x00\x00",                      # wrong CRC
            lambda: b"\xfd" + bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 60))),
            lambda: b"\xfe\xff" + bytes(300),                    # v1 header claiming 255 bytes
        ]
        next_t = time.monotonic()
        while not self.stop.is_set():
            for addr in self.targets:
                try:
                    s.sendto(rng.choice(kinds)(), addr)
                    self.sent += 1
                except OSError:
                    pass
            next_t += self.period
            d = next_t - time.monotonic()
            if d > 0:
                time.sleep(d)
        s.close()


@pytest.mark.timing
def test_garbage_flood_on_every_port_during_a_flight(procs, gs, tmp_path):
    ap, port = start_autopilot(procs, gs, "--controller", "pid", "--trace", str(tmp_path / "ap.npz"),
                               "--stats", str(tmp_path / "ap.json"))
    assert gs.autopilot is not None
    s = sitl(procs, "sitl", port, "--speedup", "2", "--duration", "6", tmp=tmp_path)
    sitl_port = local_port_of_sitl(s.log)
    flood = Flooder([("127.0.0.1", port), gs.autopilot, ("127.0.0.1", sitl_port)])
    flood.start()
    try:
        wait_for(gs, lambda m: type(m) is Attitude and m.time_boot_ms >= 1000, 20, "sim time 1 s")
        assert gs.set_pitch(3.0, timeout_s=5).status == "ok"
        assert finish(s) == 0
    finally:
        flood.stop.set()
        flood.join(2)
    assert flood.sent > 3000
    assert ap.poll() is None  # still alive
    st = json.loads((tmp_path / "sitl.json").read_text())
    assert st["frames"] == 300 and st["resent"] == 0 and st["stale"] == 0  # no frame lost
    assert st["rx"]["dropped"] + st["foreign"] > 100  # the flood comes from another address: foreign
    tr = read_trace(tmp_path / "sitl.npz")
    assert abs(np.degrees(tr["theta_rad"][-50:]) - 3.0).max() < BAR_SSE_DEG
    assert procs.stop(ap) == 0
    ap_st = json.loads((tmp_path / "ap.json").read_text())
    assert ap_st["sim_foreign"] > 100 and ap_st["rx_gcs"][0]["dropped"] > 100
    assert ap_st["frames"] == 300 and ap_st["targets_accepted"] == 1  # flood's truncated targets never act
    at = read_trace(tmp_path / "ap.npz")
    assert at["latency_ms"].max() < 20.0  # never more than one frame


@pytest.mark.slow  # 10 s: two processes' restart; make test-all
def test_free_running_autopilot_stopped_and_restarted(procs, gs, tmp_path):
    port = free_port()
    ap1, _ = start_autopilot(procs, gs, "--controller", "pid", name="autopilot1", sim_port=port)
    s = sitl(procs, "sitl", port, "--no-lockstep", "--duration", "9", "--initial-pitch-deg", "2", tmp=tmp_path)
    wait_for(gs, lambda m: type(m) is Attitude and m.time_boot_ms >= 1500, 20, "sim time 1.5 s")
    assert procs.stop(ap1) == 0
    time.sleep(1.5)
    gs.heartbeat = None
    ap2, _ = start_autopilot(procs, gs, "--controller", "pid", name="autopilot2", sim_port=port)
    assert gs.set_pitch(-2.0, timeout_s=5).status == "ok"
    assert finish(s) == 0
    assert procs.stop(ap2) == 0
    st = json.loads((tmp_path / "sitl.json").read_text())
    assert st["trim_holds"] == 1 and st["missed"] > 25
    log = s.log.read_text()
    assert "elevator to trim" in log and "replies again" in log
    tr = read_trace(tmp_path / "sitl.npz")
    th, cmd = tr["theta_rad"], tr["elevator_cmd_rad"]
    from rlpilot.sim.dynamics import PlantParams, trim_elevator

    trim = trim_elevator(th, PlantParams.from_config())
    held = np.flatnonzero(np.abs(cmd - trim) < 1e-12)
    assert held.size > 25  # frames flown at trim while no autopilot answered
    assert abs(np.degrees(th[60:75])).max() < 0.2  # the first autopilot pulled 2° to 0° by 1.2 s
    assert abs(np.degrees(th[-25:]) + 2.0).max() < 0.1  # the new autopilot took over and tracks -2°


# ================================================================== interop
def test_mavproxy_sees_the_vehicle_and_relays_a_pitch_target(procs, tmp_path):
    # MAVProxy is a pinned dev dependency (requirements.txt): missing, this test fails
    assert shutil.which("mavproxy.py", path=str(Path(sys.executable).parent)), \
        "expected mavproxy.py next to the interpreter (pip install -r requirements.txt)"
    from pymavlink import mavutil

    mp_in, mp_out = free_port(), free_port()
    ap, port = start_autopilot(procs, None, "--controller", "pid", "--gcs", f"udpout:127.0.0.1:{mp_in}",
                               wait=False)
    s = sitl(procs, "sitl", port, "--speedup", "1", "--duration", "30", tmp=tmp_path)
    mavproxy = str(Path(sys.executable).parent / "mavproxy.py")
    mp = procs.start("mavproxy", cmd=[sys.executable, mavproxy, "--master", f"udpin:127.0.0.1:{mp_in}",
                                      "--out", f"udpout:127.0.0.1:{mp_out}", "--daemon", "--non-interactive",
                                      "--no-state", "--default-modules", ""])
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{mp_out}", source_system=254, source_component=190)
    try:
        hb = conn.wait_heartbeat(timeout=30)
        assert hb is not None and conn.target_system == 1 and hb.type == wire.MAV_TYPE_FIXED_WING
        att = conn.recv_match(type="ATTITUDE", blocking=True, timeout=10)
        assert att is not None and att.get_srcSystem() == 1
        q = pitch_to_quaternion(math.radians(4.0))
        confirmed = None
        deadline = time.monotonic() + 15
        while confirmed is None and time.monotonic() < deadline:
            conn.mav.set_attitude_target_send(0, 1, 1, wire.PITCH_ONLY_MASK, list(q), 0, 0, 0, 0)
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                m = conn.recv_match(type="ATTITUDE_TARGET", blocking=True, timeout=0.2)
                if m is not None and abs(math.degrees(quaternion_pitch(m.q)) - 4.0) < 1e-3:
                    confirmed = m
                    break
        assert confirmed is not None, "no ATTITUDE_TARGET with the new pitch came back through MAVProxy"
        att = None
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            m = conn.recv_match(type="ATTITUDE", blocking=True, timeout=1)
            if m is not None and abs(math.degrees(m.pitch) - 4.0) < 0.2:
                att = m
                break
        assert att is not None, "the aircraft did not reach the target seen through MAVProxy"
    finally:
        conn.close()
        procs.stop(mp, timeout=5)
        procs.stop(s)
        procs.stop(ap)


# ================================================================== bad CLI input
def _busy_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


BUSY = _busy_port()
BUSY_PORT = BUSY.getsockname()[1]


@pytest.mark.parametrize("argv, rc, expect", [
    (["autopilot", "--controller", "pid", "--sim", "bogus"], 2, "expected a link URL"),
    (["autopilot", "--controller", "pid", "--gcs", "tcp:127.0.0.1:5"], 2, "scheme"),
    (["autopilot", "--policy", "/nonexistent/policy.safetensors"], 2, "expected a policy file"),
    (["autopilot", "--controller", "pid", "--sim", f"udpin:127.0.0.1:{BUSY_PORT}"], 2, "in use"),
    (["autopilot", "--controller", "pid", "--signing-key", "/nonexistent/key"], 2, "signing key"),
    (["sitl", "--autopilot", "udpout:127.0.0.1:0"], 2, "port number"),
    (["sitl", "--aero-scale", "1,2"], 2, "aero-scale"),
    (["sitl", "--trace", "out.txt"], 2, "trace path"),
    (["sitl", "--gusts", "hurricane"], 2, "invalid choice"),
    (["set-pitch", "abc"], 2, "expected a finite pitch"),
    (["set-pitch", "3", "--gcs", "udpin:127.0.0.1:99999"], 2, "port number"),
    (["set-pitch", "3", "--gcs", f"udpin:127.0.0.1:{BUSY_PORT}"], 2, "MAVProxy or QGroundControl may hold"),
    (["set-pitch", "3", "--gcs", "udpin:127.0.0.1:0", "--timeout-s", "0.3"], 3, "HEARTBEAT"),
    (["demo", "--policy", "/nonexistent/policy.safetensors"], 2, "expected a policy file"),
])
def test_bad_cli_input_is_one_line_and_nonzero(argv, rc, expect):
    out = subprocess.run(RL + argv, capture_output=True, text=True, timeout=60, env=ENV)
    assert out.returncode == rc, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and expect in lines[0], out.stderr


def test_autopilot_without_the_shipped_policy_says_so(monkeypatch, tmp_path):
    from rlpilot import cli
    from rlpilot.autopilot import service

    from rlpilot.autopilot.policy_file import PolicyFileError

    def missing(name="ddpg.safetensors"):
        raise PolicyFileError(f"expected a shipped policy in (none), got {name!r}")

    from rlpilot.autopilot import policy_file

    monkeypatch.setattr(policy_file, "shipped_policy", missing)  # read by the pure-pitch flight layer
    args = cli.build_parser("autopilot").parse_args(["autopilot"])
    with pytest.raises(cli.CliError, match="expected the shipped policy ddpg.safetensors, got none"):
        service.main(args)
