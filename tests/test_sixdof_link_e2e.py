"""The 6-DOF aircraft flown over MAVLink: `rlpilot sitl --model 6dof` (JSBSim) and `rlpilot
autopilot --model 6dof` as real processes on loopback, lockstep (so that the machine's load
cannot change a verdict): FBWA's LQR steps within the 6-DOF bar, GUIDED's plumbing with a policy
file (the attitude target's echo, the policy flying, a NaN policy dropped to FBWA), FBWA's sticks
over RC_CHANNELS_OVERRIDE, MAVProxy's `attitude` and `rc 1`, MAVSDK, a mismatched model, garbage."""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest

from rlpilot.link import messages as wire
from rlpilot.link.codec import Encoder
from rlpilot.link.messages import Attitude, AttitudeTarget, Heartbeat, euler_to_quaternion, quaternion_roll
from rlpilot.link.set_attitude import set_attitude
from rlpilot.link.trace import read_trace
from rlpilot.models.sixdof.bar import Bar
from rlpilot.models.sixdof.flight_frames import POSITION_LOST, THRUST_NOTE

from support import (MavProxy, finish, free_port, gcs_url, servo_reply, sim_socket, sitl, start_autopilot,
                     statustext, wait_for)

pytestmark = pytest.mark.slow
pytest.importorskip("jsbsim")
SIX = ("--model", "6dof")
BAR = Bar()


def _settle_s(t, x, goal: float, band: float) -> float | None:
    """Time to stay within ``band`` of ``goal`` (None if the trace ends outside it)."""
    out = np.flatnonzero(np.abs(x - goal) > band)
    if out.size and out[-1] == len(x) - 1:
        return None
    return float(t[out[-1] + 1] - t[0]) if out.size else 0.0


def _policy_file(tmp_path, nan: bool = False):
    """A 6-DOF policy file (random weights: plumbing, not quality; ``nan``: finite weights whose
    output is inf - inf = NaN once the roll error is beyond 4°)."""
    from rlpilot import models
    from rlpilot.autopilot.policy_file import save_policy
    from rlpilot.models.sixdof import learning
    from rlpilot.rl.export import train_meta
    from rlpilot.rl.task_options import task_of
    from rlpilot.rl.train import get_train_config

    m = models.get("6dof")
    cfg = get_train_config("default", "td3", "6dof")
    task = task_of(m, cfg.task, cfg.env_kwargs)
    meta = train_meta(m, task, cfg, learning.aircraft_for(task, None).cfg, "test")
    if nan:
        w1 = np.zeros((2, 21), dtype=np.float32)
        w1[0, 0], w1[1, 0] = 3e38, -3e38  # the roll error's input (e_φ/30°): beyond 4° the sums overflow
        w = [(w1, np.array([3e38, -3e38])), (np.ones((4, 2)), np.zeros(4))]
    else:
        rng = np.random.default_rng(0)
        w = [(rng.normal(0, 0.05, (16, 21)), np.zeros(16)), (rng.normal(0, 0.05, (4, 16)), np.zeros(4))]
    path = tmp_path / ("nan.safetensors" if nan else "p.safetensors")
    save_policy(path, [(a.astype(np.float32), b.astype(np.float32)) for a, b in w], ["none" if nan else "relu", "none"],
                "tanh", meta)
    return path


def test_fbwa_lqr_flies_a_roll_step_and_a_pitch_step_within_the_bar(procs, gs, tmp_path):
    at = _steps_within_the_bar(procs, gs, tmp_path, "--controller", "lqr", mode=5)  # no policy: FBWA
    assert np.isfinite(at["aileron_cmd"]).all() and np.isfinite(at["rudder_cmd"]).all()


def _steps_within_the_bar(procs, gs, tmp_path, *args: str, mode: int):
    """Two flights (the simulator restarted between them): roll 0 -> 30 deg, then pitch to 3 deg
    at wings level, each settled within the 6-DOF bar (rlpilot/models/sixdof/bar.py: roll 1 deg
    band within 4.5 s, pitch 0.5 deg within 1.5 s), the autopilot in ``mode`` throughout (the
    shipped policy's GUIDED test: ``"--policy", PATH, mode=15``); the autopilot's trace."""
    ap, port = start_autopilot(procs, gs, *args, *SIX, "--trace", str(tmp_path / "ap.npz"))
    assert gs.heartbeat.custom_mode == mode
    status, roll, pitch = set_attitude(gs, 30.0, 0.0)
    assert status == "ok" and roll == pytest.approx(30.0, abs=1e-3) and pitch == pytest.approx(0.0, abs=1e-3)
    s = sitl(procs, "roll", port, *SIX, "--speedup", "0", "--duration", "8", tmp=tmp_path)
    assert finish(s, 120) == 0
    tr = read_trace(tmp_path / "roll.npz")
    settle = _settle_s(tr["t_s"], np.degrees(tr["phi_rad"]), 30.0, 1.0)
    assert settle is not None and settle <= BAR.roll_settle_s, settle
    assert abs(np.degrees(tr["theta_rad"][-50:])).max() < 0.5   # pitch held through the turn
    assert abs(tr["beta_rad"]).max() < math.radians(3.0)        # coordinated (the rudder flies)
    # a second flight (the simulator restarted): a pitch step
    assert set_attitude(gs, 0.0, 3.0)[0] == "ok"
    s = sitl(procs, "pitch", port, *SIX, "--speedup", "0", "--duration", "5", tmp=tmp_path)
    assert finish(s, 120) == 0
    tr = read_trace(tmp_path / "pitch.npz")
    settle = _settle_s(tr["t_s"], np.degrees(tr["theta_rad"]), 3.0, 0.5)
    assert settle is not None and settle <= BAR.pitch_settle_s, settle
    assert abs(np.degrees(tr["phi_rad"])).max() < 1.0
    assert procs.stop(ap) == 0
    at = read_trace(tmp_path / "ap.npz")
    assert np.all(at["mode"] == float(mode)) and len(at["t_s"]) == 650
    assert set(np.round(np.degrees(at["phi_goal_rad"]), 6)) == {30.0, 0.0}
    return at


def test_guided_echoes_the_attitude_target_and_the_policy_flies_it(procs, gs, tmp_path):
    pol = _policy_file(tmp_path)
    ap, port = start_autopilot(procs, gs, "--policy", str(pol), *SIX, "--trace", str(tmp_path / "ap.npz"))
    assert gs.heartbeat.custom_mode == 15  # a policy: GUIDED
    status, roll, pitch = set_attitude(gs, 20.0, 2.0)
    assert status == "ok" and (roll, pitch) == (pytest.approx(20.0, abs=1e-3), pytest.approx(2.0, abs=1e-3))
    # the yaw part of a quaternion is ignored (as ArduPlane's GUIDED): the echo has roll and pitch only
    gs.send_target_q(euler_to_quaternion(math.radians(-10.0), math.radians(1.0), math.radians(90.0)))
    echo = wait_for(gs, lambda m: type(m) is AttitudeTarget and abs(math.degrees(quaternion_roll(m.q)) + 10) < 1e-3, 3,
                    "the echo of roll -10")
    assert echo.q == pytest.approx(euler_to_quaternion(math.radians(-10.0), math.radians(1.0)), abs=1e-6)
    s = sitl(procs, "sitl", port, *SIX, "--speedup", "0", "--duration", "2", tmp=tmp_path)
    assert finish(s, 120) == 0
    assert procs.stop(ap) == 0
    at = read_trace(tmp_path / "ap.npz")
    assert len(at["t_s"]) == 100 and np.all(at["mode"] == 15.0)
    assert np.degrees(at["phi_goal_rad"]) == pytest.approx(-10.0)
    # the policy's own outputs fly (its raw action changes frame to frame), behind the limits
    assert np.ptp(at["policy_raw"]) > 1e-4 and np.all(np.abs(at["aileron_cmd"]) <= 1.0)
    assert np.all((at["throttle_cmd"] >= 0) & (at["throttle_cmd"] <= 1))


def test_a_nan_policy_drops_to_fbwa_and_the_lqr_flies_on(procs, gs, tmp_path):
    pol = _policy_file(tmp_path, nan=True)
    ap, port = start_autopilot(procs, gs, "--policy", str(pol), *SIX, "--trace", str(tmp_path / "ap.npz"),
                               "--stats", str(tmp_path / "ap.json"))
    assert set_attitude(gs, 10.0, 0.0)[0] == "ok"
    s = sitl(procs, "sitl", port, *SIX, "--speedup", "0", "--duration", "6", tmp=tmp_path)
    st = statustext(gs, "policy fault", 30)
    assert "fallback lqr engaged (FBWA)" in st.text
    assert finish(s, 120) == 0
    hb = wait_for(gs, lambda m: type(m) is Heartbeat, 3, "HEARTBEAT")
    assert hb.custom_mode == 5
    assert procs.stop(ap) == 0
    stats = json.loads((tmp_path / "ap.json").read_text())
    assert stats["mode"] == "FBWA" and "non-finite" in stats["fault"]
    tr = read_trace(tmp_path / "sitl.npz")
    assert abs(np.degrees(tr["phi_rad"][-50:]) - 10.0).max() < 1.0  # the LQR took the target over


def test_fbwa_sticks_over_rc_channels_override_are_angle_demands_and_rc3_the_throttle(procs, gs, tmp_path):
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", *SIX, "--trace", str(tmp_path / "ap.npz"))
    stop = threading.Event()
    rc = (1700, 1300, 1600, 65535) + (65535,) * 14  # half right, half nose up, throttle 62.5 %

    def pilot():  # a transmitter: the override repeated (an FBWA stick holds 3 s)
        while not stop.is_set():
            gs.send(gs.enc.rc_channels_override(rc))
            stop.wait(0.3)

    gs.send(gs.enc.rc_channels_override(rc))
    t = threading.Thread(target=pilot, daemon=True)
    t.start()
    try:
        s = sitl(procs, "sitl", port, *SIX, "--speedup", "0", "--duration", "10", tmp=tmp_path)
        assert finish(s, 120) == 0
    finally:
        stop.set()
        t.join(2)
    assert procs.stop(ap) == 0
    tr, at = read_trace(tmp_path / "sitl.npz"), read_trace(tmp_path / "ap.npz")
    assert abs(np.degrees(tr["phi_rad"][-50:]) - 22.5).max() < 1.0
    assert abs(np.degrees(tr["theta_rad"][-50:]) - 5.0).max() < 0.5
    assert at["throttle_cmd"][-1] == pytest.approx(0.625) and tr["throttle"][-1] == pytest.approx(0.625, abs=0.01)


def test_manual_full_aileron_is_stopped_at_the_bank_edge_and_flies_again_away_from_it(procs, gs, tmp_path):
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", *SIX, "--trace", str(tmp_path / "ap.npz"))
    gs.send(gs.enc.set_mode(0))
    wait_for(gs, lambda m: type(m) is Heartbeat and m.custom_mode == 0, 5, "MANUAL")
    stop = threading.Event()
    rc = [1900] + [65535] * 17  # full right aileron; the other channels silent: level trim

    def pilot():  # MANUAL: a channel silent for 0.5 s goes to trim, so the transmitter repeats
        while not stop.is_set():
            gs.send(gs.enc.rc_channels_override(tuple(rc)))
            stop.wait(0.1)

    t = threading.Thread(target=pilot, daemon=True)
    t.start()
    try:
        s = sitl(procs, "sitl", port, *SIX, "--speedup", "0", "--duration", "4", tmp=tmp_path)
        assert finish(s, 120) == 0
        st = statustext(gs, "MANUAL: envelope protection acting", 10)
        assert st.severity == wire.SEVERITY["warning"]
    finally:
        stop.set()
        t.join(2)
    assert procs.stop(ap) == 0
    tr = read_trace(tmp_path / "sitl.npz")
    phi = np.degrees(tr["phi_rad"])
    assert phi.max() <= 45.0 + 5.0 + 2.0 and phi[-50:].min() >= 45.0  # held at the edge (ROLL_LIMIT_DEG + 5)
    k = int(np.argmax(phi > 20.0))
    assert tr["aileron"][k] > 0.9  # far from the edge the stick flies unbounded


def test_mavproxy_flies_attitude_with_a_30_degree_bank_and_fbwa_with_rc_1(procs, gs, tmp_path):
    mp_port = free_port()
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", *SIX, "--gcs", f"udpout:127.0.0.1:{mp_port}",
                               "--gcs", gcs_url(gs))
    s = sitl(procs, "sitl", port, *SIX, "--speedup", "1", "--duration", "90", tmp=tmp_path)
    mp = MavProxy(procs, mp_port, tmp_path, modules="param,mode,arm,cmdlong,signing,rc")
    try:
        mp.expect(r"FBWA> ")
        w, x, y, z = euler_to_quaternion(math.radians(30.0), 0.0)
        mp.send(f"attitude {w:.6f} {x:.6f} {y:.6f} {z:.6f} 0.5")  # type_mask 7: the thrust 0.5 not ignored
        mp.expect(THRUST_NOTE)
        wait_for(gs, lambda m: type(m) is AttitudeTarget and abs(math.degrees(quaternion_roll(m.q)) - 30) < 0.01, 5,
                 "the 30 deg roll target")
        wait_for(gs, lambda m: type(m) is Attitude and abs(math.degrees(m.roll) - 30) < 1.5, 20, "a 30 deg bank")
        assert "thrust ignored" not in mp.read_for(1.0)  # said once
        mp.send("status GLOBAL_POSITION_INT")            # the position a map shows: CMAC plus the track
        mp.expect(r"GLOBAL_POSITION_INT \{time_boot_ms : \d+, lat : -3536\d+, lon : 14916\d+")
        mp.send("mode FBWA")
        mp.expect(r"FBWA> ")
        mp.send("rc 1 1700")                  # the roll stick: half of ROLL_LIMIT_DEG's 45
        wait_for(gs, lambda m: type(m) is Attitude and abs(math.degrees(m.roll) - 22.5) < 1.5, 20, "a 22.5 deg bank")
    finally:
        mp.close()
        procs.stop(s)
        procs.stop(ap)


def test_mavsdk_reads_roll_pitch_and_the_mode(procs, tmp_path):
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mavlink_direct.mavlink_direct import MavlinkDirect
    from mavsdk.plugins.telemetry.telemetry import Telemetry

    sdk_port = free_port()
    ap, port = start_autopilot(procs, None, "--controller", "lqr", *SIX, "--gcs", f"udpout:127.0.0.1:{sdk_port}",
                               wait=False)
    s = sitl(procs, "sitl", port, *SIX, "--speedup", "1", "--duration", "60", tmp=tmp_path)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert int(sdk.add_any_connection(f"udpin://127.0.0.1:{sdk_port}")) == 0
        system = sdk.first_autopilot(30.0)
        assert system is not None
        tel, direct = Telemetry(system), MavlinkDirect(system)
        modes = []
        direct.subscribe_message("HEARTBEAT", lambda m, _ud: modes.append(json.loads(m.fields_json)["custom_mode"]))
        deadline = time.monotonic() + 20
        att = None
        while time.monotonic() < deadline:
            att = tel.attitude_euler()
            if math.isfinite(att.roll_deg) and math.isfinite(att.pitch_deg) and modes:
                break
            time.sleep(0.2)
        assert modes and modes[-1] == 5                         # FBWA (ArduPlane's number)
        assert abs(att.roll_deg) < 2 and abs(att.pitch_deg) < 3  # level flight
        direct.destroy()
    finally:
        sdk.destroy()
        procs.stop(s)
        procs.stop(ap)


def test_a_pitch_simulator_is_refused_by_the_6dof_autopilot(procs, gs, tmp_path):
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", *SIX, "--stats", str(tmp_path / "ap.json"))
    s = sitl(procs, "sitl", port, "--speedup", "0", "--duration", "1", "--stall-timeout-s", "3", tmp=tmp_path)
    assert finish(s, 60) == 3  # refused both ways: the lockstep simulator waits, then gives up
    log = s.log.read_text()
    assert "the autopilot flies the 6dof model, this simulator the pitch model: refused" in log
    assert procs.stop(ap) == 0
    stats = json.loads((tmp_path / "ap.json").read_text())
    assert stats["model_refused"] and stats["frames"] == 0


def test_a_simulator_flying_another_aircraft_is_refused_at_both_ends_and_the_same_aircraft_flies(procs, gs,
                                                                                                   tmp_path):
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", *SIX, "--stats", str(tmp_path / "ap.json"))
    s = sitl(procs, "sitl", port, *SIX, "--aircraft", "jsbsim:c172p", "--speedup", "0", "--duration", "1",
             "--stall-timeout-s", "3", tmp=tmp_path)
    assert finish(s, 90) == 3  # refused both ways: the lockstep simulator waits, then gives up
    assert sum("the autopilot flies the aircraft seed, this simulator jsbsim:c172p: refused" in ln
               for ln in s.log.read_text().splitlines()) == 1, s.log.read_text()[-2000:]
    assert procs.stop(ap) == 0
    assert sum("the simulator flies the aircraft jsbsim:c172p, this autopilot seed: its frames are refused" in ln
               for ln in ap.log.read_text().splitlines()) == 1, ap.log.read_text()[-2000:]
    stats = json.loads((tmp_path / "ap.json").read_text())
    assert stats["model_refused"] and stats["frames"] == 0 and stats["refused_frames"] > 0
    # the control: the same simulator beside an autopilot for its aircraft flies
    ap2, port2 = start_autopilot(procs, None, "--controller", "lqr", *SIX, "--aircraft", "jsbsim:c172p",
                                 "--stats", str(tmp_path / "ap2.json"), "--gcs", f"udpout:127.0.0.1:{free_port()}",
                                 name="autopilot2")
    deadline = time.monotonic() + 60  # listening, so that no frame is sent before its socket is bound
    while "autopilot started" not in ap2.log.read_text():
        assert ap2.poll() is None and time.monotonic() < deadline, ap2.log.read_text()[-2000:]
        time.sleep(0.1)
    s2 = sitl(procs, "sitl", port2, *SIX, "--aircraft", "jsbsim:c172p", "--speedup", "0", "--duration", "1.5",
              "--stall-timeout-s", "3", "--stats", str(tmp_path / "sim2.json"), tmp=tmp_path)
    assert finish(s2, 90) == 0, s2.log.read_text()[-2000:]
    assert procs.stop(ap2) == 0
    stats2 = json.loads((tmp_path / "ap2.json").read_text())
    assert not stats2["model_refused"] and stats2["frames"] >= 75
    assert "airspeed 35..55 m/s" in ap2.log.read_text()  # the c172p's envelope, not the seed's
    sim2 = json.loads((tmp_path / "sim2.json").read_text())  # every frame answered, the announced ones too
    assert (sim2["frames"], sim2["resent"], sim2["aircraft_refused"]) == (75, 0, False), s2.log.read_text()[-3000:]


def test_garbage_and_nan_on_the_6dof_links_never_stop_the_autopilot(procs, gs, tmp_path):
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", *SIX, "--stats", str(tmp_path / "ap.json"))
    sim = sim_socket()
    enc = Encoder(wire.SIM_SYSTEM, wire.SIM_COMPONENT)
    addr = ("127.0.0.1", port)
    try:
        sim.sendto(enc.model(3) + enc.attitude(0, 0.0, 0.0), addr)
        first = servo_reply(sim, 5.0)
        assert first is not None and 1100 <= first.servo1_raw <= 1900 and 1100 <= first.servo4_raw <= 1900
        rng = np.random.default_rng(1)
        for k in range(1, 40):
            junk = bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8))
            nan = math.nan if k % 3 == 0 else 0.0
            sim.sendto(junk, addr)
            sim.sendto(enc.vfr_hud(50.0 if k % 4 else math.nan, 50, 0, 50, 0.0, 0.0)
                       + enc.global_position_int(20 * k, -35.0, 149.0, 500.0, 0.0, 50.0, 0.0, 0.0, 0.0)
                       + enc.attitude(20 * k, 0.0, 0.0, roll=nan, yaw=nan), addr)
            gs.send(junk)
            gs.send(gs.enc.set_attitude_target((math.nan, 0.0, 0.0, 0.0)))
            gs.send(gs.enc.rc_channels_override((70000 % 65536, 0, 99, 3000) + (65535,) * 14))
            assert servo_reply(sim, 5.0) is not None  # every frame answered, none skipped
        end = time.monotonic() + 1.0  # the refusals of the NaN targets above, said (rate limited) before ours
        while time.monotonic() < end:
            gs.poll(0.1)
        said = [m.text for m in gs.statustexts]  # frame 0 came without its position, the others with it
        assert POSITION_LOST in said and "GLOBAL_POSITION_INT regained" in said
        status, roll, _ = set_attitude(gs, 10.0, 0.0)
        assert status == "ok" and roll == pytest.approx(10.0, abs=1e-3)
    finally:
        sim.close()
    assert procs.stop(ap) == 0
    stats = json.loads((tmp_path / "ap.json").read_text())
    assert stats["frames"] == 40 and stats["bad_attitude"] > 0 and stats["targets_refused"] >= 39


def test_roll_limit_deg_clamps_the_roll_target_and_a_bad_value_is_refused(procs, gs):
    from rlpilot.link.messages import CommandAck, ParamValue

    start_autopilot(procs, gs, "--controller", "lqr", *SIX)
    gs.send(gs.enc.param_set("ROLL_LIMIT_DEG", 70.0))  # beyond the trained roll-goal range (60)
    pv = wait_for(gs, lambda m: type(m) is ParamValue and m.param_id == "ROLL_LIMIT_DEG", 5, "the value in force")
    assert pv.param_value == 45.0
    assert "ROLL_LIMIT_DEG 70: not in 0..60" in statustext(gs, "ROLL_LIMIT_DEG").text
    gs.send(gs.enc.param_set("ROLL_LIMIT_DEG", 30.0))
    wait_for(gs, lambda m: type(m) is ParamValue and m.param_id == "ROLL_LIMIT_DEG" and m.param_value == 30.0, 5,
             "ROLL_LIMIT_DEG 30")
    status, roll, pitch = set_attitude(gs, 40.0, 1.0)
    assert status == "clamped" and roll == pytest.approx(30.0, abs=1e-3) and pitch == pytest.approx(1.0, abs=1e-3)
    said = [m for m in gs.statustexts if m.text == "roll 40.00 deg clamped to 30.00"]  # heard by set_attitude
    assert (said[0] if said else statustext(gs, "roll 40.00 deg clamped to 30.00")).severity == \
        wire.SEVERITY["warning"]
    gs.send(gs.enc.command_long(wire.MAV_CMD_DO_CHANGE_SPEED, (0, 80, -1)))  # the airspeed target, clamped
    ack = wait_for(gs, lambda m: type(m) is CommandAck and m.command == wire.MAV_CMD_DO_CHANGE_SPEED, 3, "the ACK")
    assert ack.result == wire.MAV_RESULT_ACCEPTED
    assert any(m.text == "speed 80.00 clamped to 60.00 m/s" for m in gs.statustexts)  # said before the ACK


def test_set_attitude_says_when_the_autopilot_flies_pitch_alone(procs, gs):
    from rlpilot.link.gcs import GcsTimeout

    start_autopilot(procs, gs, "--controller", "lqr")  # the pure-pitch model: its echo holds roll 0
    with pytest.raises(GcsTimeout, match=r"confirming roll 20 pitch 2 deg within 1.5 s, got none \(its echoes hold "
                                         r"roll 0: an autopilot that flies pitch alone\?"):
        set_attitude(gs, 20.0, 2.0, timeout_s=1.5)
