"""What a ground-station user meets first (issue 30, item 2): the default ports of a GCS and
``set-pitch`` side by side, SYS_STATUS bits and MAVProxy's fence line, long STATUSTEXTs
in chunks, the start line's limits, no losses before the first frame, one parameter
table per model, and MAVSDK's view of modes and refused parameter sets. The decisions
(a generic autopilot, no arming checks claimed) are in rlpilot/link/README.md."""

from __future__ import annotations

import argparse
import subprocess
import time

import pytest

from rlpilot.autopilot.modes import MANUAL
from rlpilot.autopilot.service import DEFAULT_GCS_URLS, autopilot_params
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.link import messages as wire
from rlpilot.link.codec import Decoder, Encoder
from rlpilot.link.endpoint import parse_url
from rlpilot.link.gcs import DEFAULT_URL
from rlpilot.link.messages import Heartbeat, StatusText
from rlpilot.sim.aircraft import default_config

from ground_rig import service
from support import RL, MavProxy, free_port, sim_socket, sitl, start_autopilot, wait_for

LOSSES = ("VFR_HUD lost", "attitude lost", "GCS lost")


# ------------------------------------------------------------------ ports
def test_set_pitch_listens_where_the_autopilot_streams_beside_a_ground_station():
    outs = [parse_url(u) for u in DEFAULT_GCS_URLS]
    mine = parse_url(DEFAULT_URL)
    assert mine.listens and not any(u.listens for u in outs)
    assert (mine.host, mine.port) in [(u.host, u.port) for u in outs]   # set-pitch hears the autopilot
    assert 14550 in [u.port for u in outs] and mine.port != 14550        # and leaves 14550 to a GCS


def test_mavproxy_and_set_pitch_work_at_once_on_the_default_layout(procs, tmp_path):
    """The default layout (a GCS output and a set-pitch output, as the test above holds the
    defaults to), on ephemeral ports: MAVProxy on the first, set-pitch on the second."""
    gcs_port, cli_port = free_port(), free_port()
    ap = procs.start("autopilot", "autopilot", "--controller", "lqr", "--sim", f"udpin:127.0.0.1:{free_port()}",
                     "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--gcs", f"udpout:127.0.0.1:{cli_port}",
                     "--run-time-s", "60")
    mp = MavProxy(procs, gcs_port, tmp_path)
    try:
        mp.expect(r"FBWA> ", timeout=30)
        mp.expect(r"Received \d+ parameters", timeout=30)
        for deg in ("2", "-3"):                       # set-pitch, MAVProxy connected
            r = subprocess.run(RL + ["set-pitch", deg, "--gcs", f"udpin:127.0.0.1:{cli_port}"],
                               capture_output=True, text=True, timeout=30)
            assert r.returncode == 0 and f"pitch target {float(deg):.2f} deg active" in r.stdout, r.stderr
        mp.send("param show FS_GCS_TIMEOUT")          # and MAVProxy still talks to the vehicle
        mp.expect(r"FS_GCS_TIMEOUT[ \t]+5\.0")
    finally:
        mp.close()
    assert procs.stop(ap) == 0


# ------------------------------------------------------------------ SYS_STATUS, fence, chunked STATUSTEXT
def _sys_status(svc):
    from pymavlink.dialects.v20 import common

    (m,) = common.MAVLink(None).parse_buffer(svc.ground.encode(Encoder(1, 1), wire.MSG_SYS_STATUS))
    return common, m


def test_sys_status_says_attitude_stabilisation_and_no_fence():
    svc = service()
    try:
        c, m = _sys_status(svc)
        stab, rate, fence = (c.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION, c.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL,
                             c.MAV_SYS_STATUS_GEOFENCE)
        assert m.onboard_control_sensors_present & stab and m.onboard_control_sensors_enabled & stab
        assert m.onboard_control_sensors_present & c.MAV_SYS_STATUS_SENSOR_3D_GYRO
        assert not m.onboard_control_sensors_present & rate      # no inner rate loop here
        assert not (m.onboard_control_sensors_present | m.onboard_control_sensors_enabled) & fence
        assert m.onboard_control_sensors_health & fence           # no fence: none breached
        assert not m.onboard_control_sensors_health & c.MAV_SYS_STATUS_SENSOR_3D_GYRO  # no frame yet
        assert svc.modes.set_mode(MANUAL)[0]
        c, m = _sys_status(svc)
        assert m.onboard_control_sensors_present & stab and not m.onboard_control_sensors_enabled & stab
    finally:
        svc.close()


def test_a_long_statustext_goes_in_chunks_that_pymavlink_reassembles():
    from pymavlink.dialects.v20 import common

    text = "mode refused: mode 10 unknown: MANUAL 0, FBWA 5, GUIDED 15 (a longer text for three chunks)"
    for t, n in ((text, 2), ("x" * 100, 3), ("y" * 1000, wire.STATUSTEXT_MAX_CHUNKS), ("short", 1)):
        msgs = common.MAVLink(None).parse_buffer(Encoder(1, 1).statustext(t, "warning"))
        assert [m.chunk_seq for m in msgs] == list(range(n))
        assert len({m.id for m in msgs}) == 1 and (msgs[0].id != 0) == (n > 1)
        assert len(msgs[-1].text) < wire.STATUSTEXT_LEN or n == 1     # the last chunk ends with a NUL
        assert "".join(m.text for m in msgs) == t[:wire.STATUSTEXT_LEN * wire.STATUSTEXT_MAX_CHUNKS - 1]
    ours = Decoder().decode(Encoder(1, 1).statustext(text))
    assert [(type(m), m.chunk_seq) for m in ours] == [(StatusText, 0), (StatusText, 1)]
    assert ours[0].id == ours[1].id != 0 and ours[0].text + ours[1].text == text


@pytest.mark.slow  # 8 s: a MAVProxy session; make test-all
def test_mavproxy_prints_no_fence_breach_and_the_whole_of_a_long_statustext(procs, tmp_path):
    mp_port = free_port()
    _, port = start_autopilot(procs, None, "--controller", "lqr", "--gcs", f"udpout:127.0.0.1:{mp_port}", wait=False)
    s = sitl(procs, "sitl", port, "--speedup", "1", "--duration", "40", tmp=tmp_path)
    mp = MavProxy(procs, mp_port, tmp_path, modules="param,mode,arm,cmdlong,signing,fence")
    try:
        mp.expect(r"FBWA> ", timeout=30)
        mp.read_for(3.0)                               # SYS_STATUS at 1 Hz: three of them
        mp.send("disarm force")
        mp.expect(r"DISARMED")
        mp.send("arm throttle")
        mp.expect(r"\bARMED")
        mp.send("mode 10")                             # refused: the reason is longer than one STATUSTEXT
        mp.expect(r"mode refused: mode 10 unknown: MANUAL 0, FBWA 5, GUIDED 15")
        mp.read_for(2.0)
        assert "fence breach" not in mp.out and "fence present" not in mp.out, mp.out[-2000:]
        # rlpilot runs no pre-arm checks and claims none (no ARMING_CHECK): MAVProxy says so, truly
        assert "Arming checks disabled" in mp.out
    finally:
        mp.close()
        procs.stop(s)


# ------------------------------------------------------------------ the start line, losses before a frame
def test_the_start_line_shows_the_limits_loaded_from_params(procs, gs, tmp_path):
    prm = tmp_path / "ap.parm"
    prm.write_text("ELEV_LIM_DEG 12\nELEV_RATE_DEGS 40\nPTCH_LIM_MAX_DEG 6\n")
    ap, _ = start_autopilot(procs, gs, "--controller", "lqr", "--params", str(prm))
    assert procs.stop(ap) == 0
    line = next(x for x in ap.log.read_text().splitlines() if "autopilot: flying" in x)
    assert "envelope -10..6 deg; elevator ±12 deg, 40 deg/s" in line, line


@pytest.mark.parametrize("model", ["pitch", "longitudinal"])
def test_no_loss_is_declared_before_the_first_frame(procs, gs, model):
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", "--model", model)
    fake = sim_socket()
    enc = Encoder(wire.SIM_SYSTEM, wire.SIM_COMPONENT)
    try:  # air data alone (no ATTITUDE: no frame flown) for a second, then silence
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            fake.sendto(enc.vfr_hud(50.0, 50.0, 0, 50, 0.0, 0.0), ("127.0.0.1", port))
            gs.poll(0.02)
        end = time.monotonic() + 2.5                    # five attitude timeouts
        while time.monotonic() < end:
            gs.poll(0.1)
        hb = wait_for(gs, lambda m: type(m) is Heartbeat, 3, "HEARTBEAT")
        assert hb.system_status == wire.MAV_STATE_STANDBY
        assert not [m.text for m in gs.statustexts if m.text.startswith(LOSSES)]
    finally:
        fake.close()
    assert procs.stop(ap) == 0
    assert not [x for x in ap.log.read_text().splitlines() if any(w in x for w in LOSSES)]


# ------------------------------------------------------------------ one table per model
def _table(model: str):
    cfg = default_config()
    args = argparse.Namespace(gcs_timeout_s=None, attitude_timeout_s=None, params=None)
    return autopilot_params(cfg, (-10.0, 10.0), (-10.0, 10.0), ElevatorLimits.from_config(cfg), args, model)


def test_the_pure_pitch_model_lists_no_airspeed_or_throttle_parameter():
    pitch, long = set(_table("pitch").order), set(_table("longitudinal").order)
    assert not [n for n in pitch if n.startswith(("ARSPD_", "THR_"))]
    assert long - pitch == {"ARSPD_FBW_MIN", "ARSPD_FBW_MAX", "THR_MIN", "THR_MAX", "THR_SLEWRATE"}


def test_a_throttle_parameter_set_on_the_pure_pitch_model_does_not_exist(procs, gs):
    start_autopilot(procs, gs, "--controller", "lqr")
    seen = []
    gs.handlers.append(seen.append)
    gs.send(gs.enc.param_set("THR_MAX", 50.0))
    wait_for(gs, lambda m: type(m) is StatusText and "THR_MAX" in m.text, 3, "the refusal")
    assert any(type(m).__name__ == "Other" and m.msg_id == wire.MSG_PARAM_ERROR for m in seen)
    assert not any(type(m).__name__ == "ParamValue" and m.param_id == "THR_MAX" for m in seen)


# ------------------------------------------------------------------ MAVSDK
def test_mavsdk_has_no_fbwa_or_guided_to_report_so_rlpilot_stays_a_generic_autopilot(procs, gs):
    """MAVSDK decodes custom modes for PX4 and ArduPilot only, and its public FlightMode has no
    FBWA or GUIDED: announced as ArduPilot, FBWA and GUIDED would still read UNKNOWN (only
    MANUAL would read MANUAL). rlpilot stays MAV_AUTOPILOT_GENERIC (see rlpilot/link/README.md);
    this fails, to reconsider, the day MAVSDK can name the modes."""
    from mavsdk.plugins.telemetry.telemetry import FlightMode

    assert not {"FBWA", "GUIDED"} & set(FlightMode.__members__)
    start_autopilot(procs, gs, "--controller", "lqr")
    assert gs.heartbeat.autopilot == wire.MAV_AUTOPILOT_GENERIC and gs.heartbeat.type == wire.MAV_TYPE_FIXED_WING


def test_mavsdk_sees_an_out_of_range_parameter_set_refused(procs, tmp_path):
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.param.param import Param, ParamError

    sdk_port = free_port()
    ap, _ = start_autopilot(procs, None, "--controller", "lqr", "--gcs", f"udpout:127.0.0.1:{sdk_port}", wait=False)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert int(sdk.add_any_connection(f"udpin://127.0.0.1:{sdk_port}")) == 0
        system = sdk.first_autopilot(20.0)
        assert system is not None
        prm = Param(system)
        assert prm.get_param_float("FS_GCS_TIMEOUT") == pytest.approx(5.0)
        with pytest.raises(ParamError) as err:          # 1..3600 s: refused on the wire (PARAM_ERROR)
            prm.set_param_float("FS_GCS_TIMEOUT", 10_000.0)
        print("MAVSDK reports:", err.value)  # MAVSDK's words (4.1.0: VALUE_OUT_OF_RANGE); before PARAM_ERROR: TIMEOUT
        assert not str(err.value).startswith("TIMEOUT")       # an answer came: a refusal, not silence
        assert prm.get_param_float("FS_GCS_TIMEOUT") == pytest.approx(5.0)   # the value in force
    finally:
        sdk.destroy()
    assert procs.stop(ap) == 0
