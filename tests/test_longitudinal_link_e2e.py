"""The longitudinal aircraft flown over MAVLink: `rlpilot sitl --model longitudinal` and
`rlpilot autopilot --model longitudinal` (VFR_HUD + ATTITUDE each frame, elevator and
throttle back), targets from set-pitch and set-speed, the VFR_HUD failsafe, MAVProxy."""

from __future__ import annotations

import json
import re
import math
import subprocess
import time

import numpy as np
import pytest

from rlpilot.link import messages as wire
from rlpilot.link.codec import Encoder
from rlpilot.link.messages import Attitude, Heartbeat, VfrHud
from rlpilot.link.trace import read_trace

from support import (BAR_SSE_DEG, ENV, RL, finish, free_port, gcs_url, servo_reply, sim_socket, sitl,
                     start_autopilot, statustext, wait_for)

LONG = ("--model", "longitudinal")


def _cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(RL + list(argv), capture_output=True, text=True, timeout=60, env=ENV)


def _check_pitch_then_speed_step(tmp_path, pitch_until_s: float, theta0: float | None) -> None:
    """The flight of the two tests below, from its traces: the pitch step (0 -> 2 deg at
    50 m/s, before ``pitch_until_s``) within the pitch bar with the airspeed within 1 m/s;
    the speed step (50 -> 54 m/s at 2 deg) settled (+-0.5 m/s) within 1.3 x the physical
    bound (the throttle at full, pitch held), its error <= 0.2 m/s at the end, pitch held
    within 0.5 deg, and the throttle commands within 0..1."""
    from rlpilot.evaluate.metrics import step_metrics
    from rlpilot.sim.longitudinal import speed_change_time_s

    tr, at = read_trace(tmp_path / "sitl.npz"), read_trace(tmp_path / "ap.npz")
    t = tr["t_s"]
    first = t < pitch_until_s
    m = step_metrics(t[first], tr["theta_rad"][first], math.radians(2.0), tr["elevator_rad"][first],
                     theta0=float(tr["theta_rad"][0]) if theta0 is None else theta0)
    assert m.settling_time_s is not None and m.settling_time_s <= 1.5, m
    assert m.overshoot_pct <= 5.0 and m.sse_deg <= BAR_SSE_DEG, m
    assert np.abs(tr["airspeed_m_s"][first] - 50.0).max() <= 1.0
    t0 = at["t_s"][np.flatnonzero(at["airspeed_goal_m_s"] == 54.0)[0]]
    after = t >= t0
    v = tr["airspeed_m_s"][after]
    out_of_band = np.flatnonzero(np.abs(v - 54.0) > 0.5)
    settle = (out_of_band[-1] + 1) * 0.02 if out_of_band.size else 0.0
    bound = speed_change_time_s(None, 50.0, 54.0, theta_rad=math.radians(2.0))
    assert settle <= 1.3 * bound and settle < t[-1] - t0 - 1.0, (settle, bound)
    assert np.abs(v[-50:] - 54.0).mean() <= 0.2
    assert np.abs(np.degrees(tr["theta_rad"][after]) - 2.0).max() <= 0.5
    assert np.all((at["throttle_cmd"] >= 0) & (at["throttle_cmd"] <= 1))


def test_lqr_flies_a_pitch_step_then_a_speed_step_over_mavlink(procs, gs, tmp_path):
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", *LONG, "--trace", str(tmp_path / "ap.npz"))
    assert gs.set_pitch(2.0).status == "ok"
    s = sitl(procs, "sitl", port, *LONG, "--speedup", "4", "--duration", "24", tmp=tmp_path)
    hud = wait_for(gs, lambda m: type(m) is VfrHud and m.airspeed > 40, 20, "VFR_HUD relayed to the GCS")
    assert abs(hud.airspeed - 50.0) < 1.0
    wait_for(gs, lambda m: type(m) is Attitude and m.time_boot_ms >= 6000, 30, "6 s flown")
    gs.send(gs.enc.command_long(wire.MAV_CMD_DO_CHANGE_SPEED, (0, 54, -1)))
    ack = wait_for(gs, lambda m: type(m).__name__ == "CommandAck" and m.command == wire.MAV_CMD_DO_CHANGE_SPEED,
                   3, "the DO_CHANGE_SPEED ACK")
    assert ack.result == wire.MAV_RESULT_ACCEPTED
    assert finish(s) == 0
    assert procs.stop(ap) == 0
    _check_pitch_then_speed_step(tmp_path, 6.0, theta0=0.0)


def test_the_shipped_policy_flies_set_pitch_and_set_speed_over_mavlink(procs, gs, tmp_path):
    """`rlpilot autopilot --model longitudinal` flies the shipped ddpg_longitudinal.safetensors by
    default; targets come from the `set-pitch` and `set-speed` commands (separate
    processes); the same flight and figures as the LQR's above."""
    cli_port = free_port()
    ap, port = start_autopilot(procs, gs, *LONG, "--gcs", gcs_url(gs), "--gcs", f"udpout:127.0.0.1:{cli_port}",
                               "--trace", str(tmp_path / "ap.npz"))
    hb_log = ap.log.read_text()
    assert "ddpg_longitudinal.safetensors" in hb_log, hb_log[-1000:]
    cli = ("--gcs", f"udpin:127.0.0.1:{cli_port}", "--timeout-s", "5")
    out = _cli("set-pitch", "2", *cli)
    assert out.returncode == 0, out.stderr
    s = sitl(procs, "sitl", port, *LONG, "--speedup", "4", "--duration", "40", tmp=tmp_path)
    wait_for(gs, lambda m: type(m) is Attitude and m.time_boot_ms >= 10000, 40, "10 s flown")
    out = _cli("set-speed", "54", *cli)
    assert out.returncode == 0 and "airspeed target 54.00 m/s active" in out.stdout, (out.stdout, out.stderr)
    assert finish(s, 90) == 0
    assert procs.stop(ap) == 0
    _check_pitch_then_speed_step(tmp_path, 10.0, theta0=None)


def test_set_speed_clamps_refuses_and_a_pitch_autopilot_says_unsupported(procs, gs):
    cli_port = free_port()
    ap, _ = start_autopilot(procs, gs, "--controller", "pid", *LONG, "--gcs", gcs_url(gs), "--gcs",
                            f"udpout:127.0.0.1:{cli_port}")
    out = _cli("set-speed", "80", "--gcs", f"udpin:127.0.0.1:{cli_port}")
    assert out.returncode == 0 and "airspeed target 60.00 m/s active (asked for 80: clamped" in out.stdout
    out = _cli("set-speed", "55", "--gcs", f"udpin:127.0.0.1:{cli_port}")
    assert out.returncode == 0 and out.stdout.strip() == "airspeed target 55.00 m/s active"
    gs.send(gs.enc.command_long(wire.MAV_CMD_DO_CHANGE_SPEED, (0, math.nan, -1)))
    ack = wait_for(gs, lambda m: type(m).__name__ == "CommandAck" and m.command == wire.MAV_CMD_DO_CHANGE_SPEED,
                   3, "ACK")
    assert ack.result == wire.MAV_RESULT_DENIED
    assert procs.stop(ap) == 0
    cli2 = free_port()
    ap2, _ = start_autopilot(procs, gs, "--controller", "pid", "--gcs", gcs_url(gs), "--gcs",
                             f"udpout:127.0.0.1:{cli2}", name="pitch_autopilot")
    out = _cli("set-speed", "55", "--gcs", f"udpin:127.0.0.1:{cli2}")
    assert out.returncode == 4 and "unsupported" in out.stderr
    assert procs.stop(ap2) == 0


def test_vfr_hud_loss_holds_the_throttle_and_repeats_must_repeat_both(procs, gs, tmp_path):
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", *LONG, "--stats", str(tmp_path / "ap.json"))
    sim = sim_socket(0.2)
    enc, addr = Encoder(1, 25), ("127.0.0.1", port)
    try:
        def frame(k, v=50.0, hud=True):
            data = (enc.vfr_hud(v, v, 0, 52, 0.0, 0.0) if hud else b"") + enc.attitude(20 * k, -0.005, 0.0)
            sim.sendto(data, addr)
            return servo_reply(sim)

        r0 = frame(0)
        assert r0 is not None and 1100 < r0.servo3_raw < 1900  # trim throttle near 52 %
        r1 = frame(1)
        sim.sendto(enc.vfr_hud(45.0, 45.0, 0, 52, 0.0, 0.0) + enc.attitude(20, -0.005, 0.0), addr)
        assert servo_reply(sim, 0.3) is None                          # "repeat" with another VFR_HUD: dropped
        again = frame(1)                                         # a true repeat: the same answer
        assert (again.servo2_raw, again.servo3_raw) == (r1.servo2_raw, r1.servo3_raw)
        for k in range(2, 60):                                   # ATTITUDE only for 1.2 s
            r = frame(k, hud=False)
            time.sleep(0.02)
        st = statustext(gs, "VFR_HUD lost")
        assert st.severity == wire.SEVERITY["critical"]
        wait_for(gs, lambda m: type(m) is Heartbeat and m.system_status == wire.MAV_STATE_CRITICAL, 3,
                 "HEARTBEAT critical")
        held = [frame(k, hud=False).servo3_raw for k in range(60, 70)]
        assert len(set(held)) == 1 and abs(held[0] - r.servo3_raw) <= 1  # the throttle is held
        frame(70)
        statustext(gs, "VFR_HUD regained")
    finally:
        sim.close()
    assert procs.stop(ap) == 0
    assert json.loads((tmp_path / "ap.json").read_text())["mismatched_repeats"] == 1


@pytest.mark.parametrize("argv, expect", [
    (["autopilot", "--model", "pitch", "--policy", "policies/ddpg_longitudinal.safetensors"],
     "expected a pitch policy, got a longitudinal policy"),
    (["autopilot", *LONG, "--controller", "pid_seed"],
     "expected --controller in pid, lqr or onnx:FILE.onnx with --model longitudinal"),
    (["autopilot", *LONG, "--policy", "policies/ddpg.safetensors"], "expected a longitudinal policy, got a pitch policy"),
    (["sitl", *LONG, "--initial-airspeed-m-s", "90"], "expected --initial-airspeed-m-s"),
    (["sitl", "--initial-airspeed-m-s", "50"], "with --model longitudinal only"),
    (["set-speed", "-3"], "expected an airspeed > 0 m/s"),
])
def test_bad_longitudinal_arguments_are_one_line(argv, expect):
    out = _cli(*argv)
    assert out.returncode == 2, out.stderr
    lines = [x for x in out.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and expect in lines[0], out.stderr


def test_mavproxy_shows_airspeed_and_altitude_from_vfr_hud(procs, tmp_path):
    from support import MavProxy

    mp_port = free_port()
    ap, port = start_autopilot(procs, None, "--controller", "lqr", *LONG, "--gcs", f"udpout:127.0.0.1:{mp_port}",
                               wait=False)
    s = sitl(procs, "sitl", port, *LONG, "--speedup", "1", "--duration", "60", tmp=tmp_path)
    mp = MavProxy(procs, mp_port, tmp_path)
    try:
        mp.expect(r"FBWA> ")
        deadline = time.monotonic() + 20.0  # the simulator's first frames (a slow start on a busy machine)
        while True:
            time.sleep(1.0)
            mp.send("status VFR_HUD")
            m = mp.expect(r"VFR_HUD \{airspeed : ([-0-9.e]+), groundspeed : [-0-9.e]+, heading : \d+, "
                          r"throttle : (\d+), alt : ([-0-9.e]+), climb : ([-0-9.e]+)\}")
            airspeed, throttle, alt = float(m.group(1)), int(m.group(2)), float(m.group(3))
            if throttle > 0 or time.monotonic() > deadline:  # before the first frame: the HUD's zero throttle
                break
        assert abs(airspeed - 50.0) < 1.0 and 30 <= throttle <= 80 and abs(alt) < 5.0
    finally:
        mp.close()
        procs.stop(s)
        procs.stop(ap)


def test_throttle_parameters_limit_the_throttle_and_a_params_file_applies_at_start(procs, gs, tmp_path):
    prm = tmp_path / "ap.parm"
    prm.write_text("THR_MAX 60\nELEV_LIM_DEG 8\n")
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", *LONG, "--params", str(prm),
                               "--trace", str(tmp_path / "ap.npz"))
    gs.send(gs.enc.command_long(wire.MAV_CMD_DO_CHANGE_SPEED, (0, 60, -1)))  # wants full throttle
    assert gs.set_pitch(-3.0).status == "ok"                               # and a big elevator move
    s = sitl(procs, "sitl", port, *LONG, "--speedup", "0", "--duration", "6", tmp=tmp_path)
    assert finish(s) == 0
    assert procs.stop(ap) == 0
    at = read_trace(tmp_path / "ap.npz")
    assert at["throttle_cmd"].max() <= 0.60 + 1e-9 and at["throttle_cmd"].max() > 0.59
    assert np.abs(np.degrees(at["elevator_cmd_rad"])).max() <= 8.0 + 1e-9


@pytest.mark.timing
def test_free_running_longitudinal_flight_holds_its_frames_and_the_target(procs, gs, tmp_path):
    ap, port = start_autopilot(procs, gs, "--controller", "pid", *LONG)
    assert gs.set_pitch(1.0).status == "ok"
    s = sitl(procs, "sitl", port, *LONG, "--no-lockstep", "--duration", "4", tmp=tmp_path)
    assert finish(s) == 0
    assert procs.stop(ap) == 0
    st = json.loads((tmp_path / "sitl.json").read_text())
    assert st["frames"] == 200 and st["missed"] <= 2 and st["trim_holds"] == 0
    tr = read_trace(tmp_path / "sitl.npz")
    assert abs(np.degrees(tr["theta_rad"][-25:]) - 1.0).max() < 0.1 and np.abs(tr["airspeed_m_s"] - 50).max() < 1


def test_a_longitudinal_flight_is_one_rerun_recording_with_airspeed_and_throttle(procs, gs, tmp_path):
    from rlpilot import viz

    rid = "long-e2e"
    ap_rrd, sim_rrd = tmp_path / "ap.rrd", tmp_path / "sim.rrd"
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", *LONG, "--rerun-save", str(ap_rrd),
                               "--recording-id", rid)
    gs.send(gs.enc.command_long(wire.MAV_CMD_DO_CHANGE_SPEED, (0, 53, -1)))
    s = sitl(procs, "sitl", port, *LONG, "--speedup", "0", "--duration", "3", "--rerun-save", str(sim_rrd),
             "--recording-id", rid, tmp=tmp_path)
    assert finish(s) == 0
    assert procs.stop(ap) == 0
    sim, apd = viz.read_recording(sim_rrd), viz.read_recording(ap_rrd)
    for d, ent in ((sim, viz.SIM_AIRSPEED), (sim, viz.SIM_ALT), (sim, viz.SIM_CLIMB), (sim, viz.SIM_ALPHA),
                   (sim, viz.SIM_THROTTLE), (apd, viz.AP_AIRSPEED_GOAL), (apd, viz.AP_AIRSPEED_MEAS),
                   (apd, viz.AP_THROTTLE_CMD)):
        assert len(d[ent][0]) == 150, ent
    assert np.allclose(apd[viz.AP_AIRSPEED_GOAL][1], 53.0)
    assert abs(sim[viz.SIM_AIRSPEED][1][0] - 50.0) < 1e-6 and sim[viz.SIM_AIRSPEED][1][-1] > 50.3
    thr = np.asarray(apd[viz.AP_THROTTLE_CMD][1])
    assert thr.max() > 60 and np.all((thr >= 0) & (thr <= 100))


@pytest.mark.slow  # 8 s: the demo's schedule (the pitch demo's is in the fast tier); make test-all
def test_demo_flies_the_longitudinal_schedule_and_reports_pitch_and_airspeed(tmp_path):
    """The shipped longitudinal policy flies by default, and --check holds it to both bars."""
    out = subprocess.run(RL + ["demo", "--model", "longitudinal", "--speedup", "10", "--out", str(tmp_path),
                               "--steps", "0,3,0,2", "--speeds", "50,50,45,50", "--hold-s", "10", "--check"],
                         capture_output=True, text=True, timeout=180, env=ENV, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    text = out.stdout
    assert "set-speed 45 m/s -> airspeed target 45.00 m/s active" in text
    assert re.search(r"\+0\.0 ->  \+3\.0 .* ok", text) and re.search(r"50\.0 -> 45\.0 .* ok", text), text
    assert "airspeed bar: " in text and (tmp_path / "demo_longitudinal.png").exists()
    assert not (tmp_path / "demo.png").exists()  # the pure-pitch demo's figure is its own
    assert "demo: flying policy ddpg_longitudinal.safetensors" in text
    assert re.search(r"45\.0 -> 50\.0 .* ok", text) and re.search(r"\+0\.0 ->  \+2\.0 .* ok", text), text
