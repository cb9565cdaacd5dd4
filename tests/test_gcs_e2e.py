"""A ground station's autopilot, with real clients: MAVProxy (driven through a pty, as
a pilot types), MAVSDK-Python, and raw MAVLink for every command of the contract."""

from __future__ import annotations

import math
import subprocess
import time

import numpy as np
import pytest

from rlpilot.link import messages as wire
from rlpilot.link.gcs import GroundStation
from rlpilot.link.messages import AutopilotVersion, CommandAck, Heartbeat, ParamValue
from rlpilot.link.trace import read_trace

from ground_rig import params as param_table
from support import (BAR_SSE_DEG, RL, MavProxy, finish, free_port, gcs_url, latest_target_deg, sitl, start_autopilot,
                     statustext, wait_for)

N_PARAMS = len(param_table())  # the autopilot's table
#: `param show`'s line (a float), not an echoed command: `param set NAME 3` (an integer) or
#: `param show NAME` (a line end); MAVProxy's prompt may land in the middle of its output
#: (seen: "GUIDPTCH_LIM_MAX_DEG 3.0ED>"), so the name is not anchored to a line start.
SHOWN = r"(?<!set )PTCH_LIM_MAX_DEG[ \t]+(-?\d+\.\d+)"


def test_mavproxy_flies_modes_arming_and_parameters(procs, gs, tmp_path):
    mp_port = free_port()
    prm = tmp_path / "autopilot.parm"
    args = ("--gcs", f"udpout:127.0.0.1:{mp_port}", "--gcs", gcs_url(gs), "--params", str(prm))
    ap, port = start_autopilot(procs, gs, *args)  # the shipped policy: GUIDED
    s = sitl(procs, "sitl", port, "--speedup", "1", "--duration", "60", tmp=tmp_path)
    mp = MavProxy(procs, mp_port, tmp_path)
    try:
        mp.expect(r"GUIDED> ")                        # the prompt names the mode
        n = int(mp.expect(r"Received (\d+) parameters").group(1))  # MAVProxy fetches them on connect,
        assert n == N_PARAMS                                          # all of them (paced, per asker)
        for mode in ("FBWA", "GUIDED"):
            mp.send(f"mode {mode}")
            mp.expect(r"DO_SET_MODE: ACCEPTED")
            mp.expect(rf"{mode}> ")
        # a pitch target from MAVProxy's `attitude` command, the quaternion from `rlpilot set-pitch --quaternion`
        line = subprocess.run(RL + ["set-pitch", "2", "--quaternion"], capture_output=True, text=True,
                              timeout=30).stdout.strip()
        assert line.startswith("attitude 0.99")
        mp.send(line)
        deadline = time.monotonic() + 5
        while abs(latest_target_deg(gs, 0.2) - 2.0) > 1e-3:
            assert time.monotonic() < deadline, "MAVProxy's attitude command did not set the target"
        mp.send("disarm")                              # in flight: refused without the force code
        mp.expect(r"COMPONENT_ARM_DISARM: DENIED")
        mp.send("disarm force")                        # param2 21196, as ArduPlane wants in flight
        mp.expect(r"DISARMED")
        hb = wait_for(gs, lambda m: type(m) is Heartbeat and not m.base_mode & wire.MAV_MODE_FLAG_SAFETY_ARMED, 5,
                      "a disarmed HEARTBEAT")
        assert hb.custom_mode == 15
        mp.send("arm throttle")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
        mp.expect(r"\bARMED")
        mp.send("param fetch")
        n = int(mp.expect(r"Received (\d+) parameters").group(1))
        assert n == N_PARAMS
        mp.send("param show PTCH*")
        assert float(mp.expect(SHOWN).group(1)) == pytest.approx(10.0)  # ddpg.safetensors flies the whole ±10°
        mp.send("param set PTCH_LIM_MAX_DEG 3")
        wait_for(gs, lambda m: type(m) is ParamValue and m.param_id == "PTCH_LIM_MAX_DEG" and m.param_value == 3.0,
                 5, "the new value announced to every ground station")
        assert mp.show_until("PTCH_LIM_MAX_DEG", SHOWN, 3.0) == pytest.approx(3.0)
        res = gs.set_pitch(5.0)                        # the smaller envelope clamps the next target
        assert res.status == "clamped" and res.active_deg == pytest.approx(3.0, abs=1e-3)
        mp.send("param set PTCH_LIM_MAX_DEG 50")       # beyond the envelope: refused
        mp.expect(r"Failed to set PTCH_LIM_MAX_DEG")
        assert "PTCH_LIM_MAX_DEG 3" in " ".join(prm.read_text().split())
        # restart the autopilot on the same parameter file: the set value survives
        assert procs.stop(ap) == 0
        gs.heartbeat = None
        ap2, _ = start_autopilot(procs, gs, *args, name="autopilot2", sim_port=port)
        mp.send("param fetch")
        mp.expect(r"Received (\d+) parameters")
        assert mp.show_until("PTCH_LIM_MAX_DEG", SHOWN, 3.0) == pytest.approx(3.0)
        assert procs.stop(ap2) == 0
    finally:
        mp.close()
        procs.stop(s)


def test_mavsdk_connects_reads_telemetry_and_a_parameter(procs, tmp_path):
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.param.param import Param
    from mavsdk.plugins.telemetry.telemetry import Telemetry

    sdk_port = free_port()
    ap, port = start_autopilot(procs, None, "--controller", "lqr", "--gcs", f"udpout:127.0.0.1:{sdk_port}",
                               wait=False)
    s = sitl(procs, "sitl", port, "--speedup", "1", "--duration", "60", "--initial-pitch-deg", "2", tmp=tmp_path)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert int(sdk.add_any_connection(f"udpin://127.0.0.1:{sdk_port}")) == 0
        system = sdk.first_autopilot(20.0)
        assert system is not None
        tel, prm = Telemetry(system), Param(system)
        deadline = time.monotonic() + 15
        att = armed = None
        while time.monotonic() < deadline:
            att, armed = tel.attitude_euler(), tel.armed()
            if math.isfinite(att.pitch_deg) and armed:
                break
            time.sleep(0.2)
        assert armed is True and math.isfinite(att.pitch_deg) and abs(att.pitch_deg) < 5
        assert prm.get_param_float("FS_GCS_TIMEOUT") == pytest.approx(5.0)
        prm.set_param_float("FS_GCS_TIMEOUT", 7.5)
        assert prm.get_param_float("FS_GCS_TIMEOUT") == pytest.approx(7.5)
    finally:
        sdk.destroy()
        procs.stop(s)
        procs.stop(ap)


# ------------------------------------------------------------------ raw MAVLink
def _acks(g: GroundStation, listen_s: float = 0.35) -> list:
    out = []
    deadline = time.monotonic() + listen_s
    while time.monotonic() < deadline:
        out += [m for m in g.poll(deadline - time.monotonic()) if type(m) in (CommandAck, AutopilotVersion)]
    return out


@pytest.mark.parametrize("kind", ["long", "int"])
def test_every_command_of_the_contract_gets_exactly_one_ack(procs, gs, kind):
    ap, _ = start_autopilot(procs, gs)
    send = gs.enc.command_long if kind == "long" else gs.enc.command_int
    cases = [
        (wire.MAV_CMD_DO_SET_MODE, (1, 5), wire.MAV_RESULT_ACCEPTED),
        (wire.MAV_CMD_DO_SET_MODE, (1, 15), wire.MAV_RESULT_ACCEPTED),
        (wire.MAV_CMD_DO_SET_MODE, (1, 99), wire.MAV_RESULT_DENIED),
        (wire.MAV_CMD_COMPONENT_ARM_DISARM, (0,), wire.MAV_RESULT_ACCEPTED),
        (wire.MAV_CMD_COMPONENT_ARM_DISARM, (1,), wire.MAV_RESULT_ACCEPTED),
        (wire.MAV_CMD_DO_CHANGE_SPEED, (0, 55), wire.MAV_RESULT_UNSUPPORTED),  # pure pitch: no airspeed control
        (wire.MAV_CMD_REQUEST_MESSAGE, (148,), wire.MAV_RESULT_ACCEPTED),
        (wire.MAV_CMD_REQUEST_MESSAGE, (9999,), wire.MAV_RESULT_DENIED),
        (wire.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,), wire.MAV_RESULT_ACCEPTED),
        (wire.MAV_CMD_SET_MESSAGE_INTERVAL, (30, 50_000), wire.MAV_RESULT_ACCEPTED),
        (wire.MAV_CMD_SET_MESSAGE_INTERVAL, (253, 50_000), wire.MAV_RESULT_DENIED),
        (31_000, (), wire.MAV_RESULT_UNSUPPORTED),
    ]
    for cmd, params, result in cases:
        gs.send(send(cmd, params))
        got = _acks(gs)
        acks = [m for m in got if type(m) is CommandAck]
        assert [(a.command, a.result) for a in acks] == [(cmd, result)], (kind, cmd, params, got)
        if cmd in (wire.MAV_CMD_REQUEST_MESSAGE, wire.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES) and \
                result == wire.MAV_RESULT_ACCEPTED:
            (v,) = [m for m in got if type(m) is AutopilotVersion]
            caps = (wire.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | wire.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                    | wire.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | wire.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
            assert v.capabilities & caps == caps
    # SET_MODE, the message: answered too, and the HEARTBEAT says the mode
    gs.send(gs.enc.set_mode(5))
    assert [(a.command, a.result) for a in _acks(gs) if type(a) is CommandAck] == \
        [(wire.MSG_SET_MODE, wire.MAV_RESULT_ACCEPTED)]
    wait_for(gs, lambda m: type(m) is Heartbeat and m.custom_mode == 5
             and m.base_mode & wire.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3, "HEARTBEAT in FBWA")
    assert procs.stop(ap) == 0


def test_parameters_over_the_protocol_and_message_intervals(procs, gs, tmp_path):
    ap, _ = start_autopilot(procs, gs, "--controller", "pid", "--elevator-limit-deg", "12")
    gs.send(gs.enc.param_request_list())
    seen = {}
    deadline = time.monotonic() + 3
    while len(seen) < N_PARAMS and time.monotonic() < deadline:
        for m in gs.poll(0.2):
            if type(m) is ParamValue:
                seen[m.param_index] = m
    assert sorted(seen) == list(range(N_PARAMS)) and {m.param_count for m in seen.values()} == {N_PARAMS}
    by_name = {m.param_id: m.param_value for m in seen.values()}
    assert by_name["ELEV_LIM_DEG"] == pytest.approx(12.0) and by_name["PTCH_LIM_MAX_DEG"] == pytest.approx(10.0)
    gs.send(gs.enc.param_set("ELEV_LIM_DEG", 40.0))  # beyond the servo's travel: refused, unchanged
    m = wait_for(gs, lambda m: type(m) is ParamValue and m.param_id == "ELEV_LIM_DEG", 2, "PARAM_VALUE")
    assert m.param_value == pytest.approx(12.0)
    statustext(gs, "ELEV_LIM_DEG 40: not in 1..15")
    gs.send(gs.enc.param_request_read(index=0))
    m = wait_for(gs, lambda m: type(m) is ParamValue, 2, "PARAM_VALUE by index")
    assert m.param_index == 0 and m.param_id == "PTCH_LIM_MAX_DEG"
    # SYS_STATUS at 1 Hz and VFR_HUD at 10 Hz are streamed; an interval of -1 stops one
    wait_for(gs, lambda m: type(m).__name__ == "SysStatus", 3, "SYS_STATUS")
    wait_for(gs, lambda m: type(m).__name__ == "VfrHud" and m.airspeed == pytest.approx(50.0), 2, "VFR_HUD")
    gs.send(gs.enc.command_long(wire.MAV_CMD_SET_MESSAGE_INTERVAL, (74, -1)))
    time.sleep(0.3)
    gs.poll(0.05)
    got = []
    end = time.monotonic() + 0.6
    while time.monotonic() < end:
        got += gs.poll(end - time.monotonic())
    assert not [m for m in got if type(m).__name__ == "VfrHud"]
    assert procs.stop(ap) == 0


# ------------------------------------------------------------------ modes in flight
def test_a_mode_switch_during_a_5_deg_step_is_bumpless_and_the_step_meets_the_bar(procs, gs, tmp_path):
    from rlpilot.evaluate.metrics import step_metrics

    ap, port = start_autopilot(procs, gs, "--trace", str(tmp_path / "ap.npz"))
    s = sitl(procs, "sitl", port, "--speedup", "1", "--duration", "5", tmp=tmp_path)
    wait_for(gs, lambda m: type(m).__name__ == "Attitude" and m.time_boot_ms >= 500, 20, "the flight under way")
    assert gs.set_pitch(5.0).status == "ok"
    time.sleep(0.25)                                     # mid-step: GUIDED -> FBWA
    gs.send(gs.enc.command_long(wire.MAV_CMD_DO_SET_MODE, (1, 5)))
    statustext(gs, "mode FBWA")
    time.sleep(1.5)                                      # and back to the policy
    gs.send(gs.enc.set_mode(15))
    statustext(gs, "mode GUIDED")
    assert finish(s) == 0
    assert procs.stop(ap) == 0
    at, tr = read_trace(tmp_path / "ap.npz"), read_trace(tmp_path / "sitl.npz")
    mode = at["mode"]
    start = np.flatnonzero(np.abs(np.degrees(at["theta_goal_rad"]) - 5.0) < 1e-6)[0]
    switch = np.flatnonzero(mode[start:] == 5)[0] + start
    assert 0 < switch - start < 40  # the switch came during the step (within 0.8 s of it)
    assert np.any(mode[switch:] == 15)
    step = np.degrees(np.abs(np.diff(at["elevator_cmd_rad"])))
    assert step.max() <= 60.0 * 0.02 + 1e-6          # never beyond the rate limit, switches included
    t0 = at["t_s"][start]
    sl = tr["t_s"] >= t0 - 1e-9
    m = step_metrics(tr["t_s"][sl] - t0, tr["theta_rad"][sl], math.radians(5.0), tr["elevator_rad"][sl],
                     theta0=0.0)
    assert m.settling_time_s <= 1.0 and m.overshoot_pct <= 5.0 and m.sse_deg <= BAR_SSE_DEG, m


def test_disarmed_holds_level_trim_and_manual_flies_the_pilots_elevator(procs, gs, tmp_path):
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", "--start-disarmed",
                               "--trace", str(tmp_path / "ap.npz"))
    hb = wait_for(gs, lambda m: type(m) is Heartbeat, 3, "HEARTBEAT")
    assert not hb.base_mode & wire.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 5
    assert gs.set_pitch(3.0).status == "ok"
    s = sitl(procs, "sitl", port, "--speedup", "2", "--duration", "8", tmp=tmp_path)
    wait_for(gs, lambda m: type(m).__name__ == "Attitude" and m.time_boot_ms >= 1000, 20, "1 s flown disarmed")
    gs.send(gs.enc.command_long(wire.MAV_CMD_COMPONENT_ARM_DISARM, (1,)))
    statustext(gs, "armed")
    wait_for(gs, lambda m: type(m).__name__ == "Attitude" and m.time_boot_ms >= 3000, 20, "armed flight")
    gs.send(gs.enc.set_mode(0))
    statustext(gs, "mode MANUAL")
    end = time.monotonic() + 1.0
    while time.monotonic() < end:                     # the pilot holds 1550 µs = +1.9° (nose down)
        gs.send(gs.enc.rc_channels_override([0, 1550]))
        time.sleep(0.05)
    time.sleep(1.0)                                   # then lets go: level trim after 0.5 s
    assert finish(s) == 0
    assert procs.stop(ap) == 0
    at = read_trace(tmp_path / "ap.npz")
    cmd, mode, armed = np.degrees(at["elevator_cmd_rad"]), at["mode"], at["armed"]
    trim0 = 2.238
    assert np.allclose(cmd[armed == 0], trim0, atol=0.01)   # disarmed: level trim
    manual = np.flatnonzero(mode == 0)
    assert manual.size > 50
    held = cmd[manual]
    assert np.any(np.abs(held - 50 / 400 * 15) < 0.02)      # the pilot's elevator, through the PWM map
    assert abs(held[-1] - trim0) < 0.01                     # no input: level trim
