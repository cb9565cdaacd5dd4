"""ArduPlane's parameter and command semantics on a running autopilot (a real process;
the test is both the ground station and, where frames must flow, the simulator): a
failed save, refused sets, disarming in flight, non-integer modes, and --params files
that are refused at start."""

from __future__ import annotations

import math
import os
import shutil
import socket
import subprocess
import time

import pytest

from rlpilot.link import messages as wire
from rlpilot.link.codec import Encoder
from rlpilot.link.messages import CommandAck, Heartbeat, Other, ParamValue

from support import RL, start_autopilot, statustext, wait_for


class FakeSim:
    """ATTITUDE frames to the autopilot's simulator port, as the sitl sends them."""

    def __init__(self, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.enc = Encoder(wire.SIM_SYSTEM, wire.SIM_COMPONENT)
        self.port = port
        self.t_ms = 0

    def fly(self, frames: int = 10) -> None:
        for _ in range(frames):
            self.t_ms += 20
            self.sock.sendto(self.enc.attitude(self.t_ms, math.radians(2.0), 0.0), ("127.0.0.1", self.port))
            time.sleep(0.002)
        try:
            while True:
                self.sock.recv(4096)
        except BlockingIOError:
            pass

    def close(self) -> None:
        self.sock.close()


def ack_of(gs, command: int, timeout: float = 5.0) -> int:
    return wait_for(gs, lambda m: type(m) is CommandAck and m.command == command, timeout,
                    f"COMMAND_ACK {command}").result


def said(gs, start: str, timeout: float = 5.0) -> None:
    """A STATUSTEXT starting with ``start``, heard already (while waiting for an ack) or soon."""
    if not any(m.text.startswith(start) for m in gs.statustexts):
        statustext(gs, start, timeout)


def armed(gs) -> bool:
    hb = wait_for(gs, lambda m: type(m) is Heartbeat, 3, "HEARTBEAT")
    return bool(hb.base_mode & wire.MAV_MODE_FLAG_SAFETY_ARMED)


# ------------------------------------------------------------------ finding 3
def test_a_failed_save_in_flight_is_a_statustext_and_the_value_stays_in_force(procs, gs, tmp_path):
    folder = tmp_path / "params"
    folder.mkdir()
    prm = folder / "ap.parm"
    ap, _ = start_autopilot(procs, gs, "--controller", "lqr", "--params", str(prm))
    assert prm.is_file()
    shutil.rmtree(folder)  # the directory removed (a full disk reads the same: the save fails)
    gs.send(gs.enc.param_set("PTCH_LIM_MAX_DEG", 4.0))
    pv = wait_for(gs, lambda m: type(m) is ParamValue and m.param_id == "PTCH_LIM_MAX_DEG", 5, "PARAM_VALUE")
    assert pv.param_value == 4.0  # the value in force
    statustext(gs, "params: save failed (ENOENT), values in force")
    assert ap.poll() is None, ap.log.read_text()  # still flying
    gs.send(gs.enc.param_request_read("PTCH_LIM_MAX_DEG"))
    pv = wait_for(gs, lambda m: type(m) is ParamValue and m.param_id == "PTCH_LIM_MAX_DEG", 5, "PARAM_VALUE")
    assert pv.param_value == 4.0
    folder.mkdir()  # back: the exit's flush writes the values in force
    assert procs.stop(ap) == 0, ap.log.read_text()
    assert "PTCH_LIM_MAX_DEG 4" in " ".join(prm.read_text().split())
    assert "Traceback" not in ap.log.read_text()


# ------------------------------------------------------------------ finding 4: refused sets
@pytest.mark.parametrize("name, value, text", [
    ("THR_MAX", 0.0, "THR_MAX 0: needs THR_MIN < THR_MAX"),
    ("THR_MAX", 250.0, "THR_MAX 250: not in 0..100"),
])
def test_a_refused_set_is_neither_saved_nor_shown(procs, gs, tmp_path, name, value, text):
    prm = tmp_path / "ap.parm"  # the throttle parameters: the longitudinal model's
    ap, _ = start_autopilot(procs, gs, "--controller", "lqr", "--model", "longitudinal", "--params", str(prm))
    gs.send(gs.enc.param_set(name, value))
    seen = []
    gs.handlers.append(seen.append)
    statustext(gs, text)
    pvs = [m for m in seen if type(m) is ParamValue and m.param_id == name]
    assert pvs and all(m.param_value == 100.0 for m in pvs)  # the value in force, never the refused one
    assert any(type(m) is Other and m.msg_id == wire.MSG_PARAM_ERROR for m in seen)
    assert procs.stop(ap) == 0
    assert f"{name} 100" in " ".join(prm.read_text().split())


def test_an_unknown_parameter_gets_a_param_error(procs, gs):
    start_autopilot(procs, gs, "--controller", "lqr")
    seen = []
    gs.handlers.append(seen.append)
    gs.send(gs.enc.param_set("NO_SUCH_PARAM", 1.0))
    statustext(gs, "param 'NO_SUCH_PARAM': no such parameter")
    assert any(type(m) is Other and m.msg_id == wire.MSG_PARAM_ERROR for m in seen)
    assert not any(type(m) is ParamValue and m.param_id == "NO_SUCH_PARAM" for m in seen)


# ------------------------------------------------------------------ finding 4: disarm, modes
def test_disarm_in_flight_needs_the_force_code(procs, gs):
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", "--attitude-timeout-s", "2")
    sim = FakeSim(port)
    try:
        sim.fly(25)
        gs.send(gs.enc.command_long(wire.MAV_CMD_COMPONENT_ARM_DISARM, (0,)))  # MAVProxy's `disarm`
        assert ack_of(gs, wire.MAV_CMD_COMPONENT_ARM_DISARM) == wire.MAV_RESULT_DENIED
        statustext(gs, "disarm refused: in flight; force with 21196")
        assert armed(gs)
        sim.fly(5)
        gs.send(gs.enc.command_long(wire.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196)))  # `disarm force`
        assert ack_of(gs, wire.MAV_CMD_COMPONENT_ARM_DISARM) == wire.MAV_RESULT_ACCEPTED
        statustext(gs, "disarmed")
        gs.send(gs.enc.command_long(wire.MAV_CMD_COMPONENT_ARM_DISARM, (1,)))  # arming stays as it was
        assert ack_of(gs, wire.MAV_CMD_COMPONENT_ARM_DISARM) == wire.MAV_RESULT_ACCEPTED
        statustext(gs, "armed")
        statustext(gs, "attitude lost", timeout=10)  # frames stopped: no longer in flight
        gs.send(gs.enc.command_long(wire.MAV_CMD_COMPONENT_ARM_DISARM, (0,)))
        assert ack_of(gs, wire.MAV_CMD_COMPONENT_ARM_DISARM) == wire.MAV_RESULT_ACCEPTED
    finally:
        sim.close()
    assert ap.poll() is None


@pytest.mark.parametrize("custom", [-0.9, 5.5, math.nan, math.inf])
def test_a_non_integer_mode_is_denied(procs, gs, custom):
    start_autopilot(procs, gs, "--controller", "lqr")
    mode = wait_for(gs, lambda m: type(m) is Heartbeat, 3, "HEARTBEAT").custom_mode
    gs.send(gs.enc.command_long(wire.MAV_CMD_DO_SET_MODE, (1, custom)))
    assert ack_of(gs, wire.MAV_CMD_DO_SET_MODE) == wire.MAV_RESULT_DENIED
    said(gs, f"mode {custom:g} refused: not an integer")
    gs.send(gs.enc.command_long(wire.MAV_CMD_DO_SET_MODE, (math.nan, 0)))  # a NaN base mode: no crash
    assert ack_of(gs, wire.MAV_CMD_DO_SET_MODE) == wire.MAV_RESULT_DENIED
    assert wait_for(gs, lambda m: type(m) is Heartbeat, 3, "HEARTBEAT").custom_mode == mode  # not MANUAL


# ------------------------------------------------------------------ finding 11: --params at start
@pytest.mark.timeout(60)
@pytest.mark.parametrize("kind", ["fifo", "device", "directory"])
def test_params_that_is_no_regular_file_is_a_one_line_error(tmp_path, kind):
    if kind == "fifo":
        path = tmp_path / "ap.parm"
        os.mkfifo(path)
    else:
        path = "/dev/zero" if kind == "device" else tmp_path
    r = subprocess.run(RL + ["autopilot", "--controller", "lqr", "--sim", "udpin:127.0.0.1:0", "--gcs",
                             "udpout:127.0.0.1:9", "--params", str(path), "--run-time-s", "1"],
                       capture_output=True, text=True, timeout=50)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "expected a parameter file (NAME VALUE lines) (a regular file)" in lines[0]
    assert {"fifo": "a FIFO", "device": "a device", "directory": "a directory"}[kind] in lines[0]
