"""Who is answered how much, end to end (review findings 9 and 10): an autopilot that
listens for its ground stations (``--gcs udpin:``), real clients connecting to it
(MAVProxy, MAVSDK), a forged-source PARAM_REQUEST_LIST, nine ports heartbeating."""

from __future__ import annotations

import math
import socket
import time

import pytest

from rlpilot.link import messages as M
from rlpilot.link.codec import Decoder, Encoder
from rlpilot.link.gcs import GroundStation
from rlpilot.link.messages import Attitude
from rlpilot.link.peers import REPLY_ALLOWANCE, REPLY_RATIO

from ground_rig import params
from support import MavProxy, free_port, sitl, start_autopilot


def _listening_autopilot(procs, tmp_path, seconds: float = 30.0):
    """An LQR autopilot listening on a GCS port, a sitl flying it at real time."""
    gport = free_port()
    _, port = start_autopilot(procs, None, "--controller", "lqr", "--gcs", f"udpin:127.0.0.1:{gport}", wait=False)
    sitl(procs, "sitl", port, "--speedup", "1", "--duration", f"{seconds:g}", tmp=tmp_path)
    return gport


def _fly_along(g: GroundStation, seconds: float, heartbeat: bool = True) -> list:
    """Everything ``g`` hears over ``seconds``, sending a GCS HEARTBEAT every second."""
    out, next_hb = [], time.monotonic()
    end = next_hb + seconds
    while (now := time.monotonic()) < end:
        if heartbeat and now >= next_hb:
            g.send_heartbeat()
            next_hb += 1.0
        out += g.poll(min(0.05, end - now))
    return out


def _attitudes(msgs) -> int:
    return sum(type(m) is Attitude for m in msgs)


def test_a_forged_param_request_list_reflects_a_few_times_its_size_and_no_stream(procs, tmp_path):
    """Before: one 448-byte datagram reflected 24.2 KB (54x) onto a bystander's port, which
    then got the telemetry streams for 10 s."""
    gport = _listening_autopilot(procs, tmp_path, 15)
    g = GroundStation(f"udpout:127.0.0.1:{gport}")
    victim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    victim.bind(("127.0.0.1", 0))
    victim.setblocking(False)
    try:
        deadline = time.monotonic() + 30
        while _attitudes(_fly_along(g, 1.0)) < 5:  # the real GCS, proven, gets the streams
            assert time.monotonic() < deadline, "no ATTITUDE stream to a heartbeating GCS"
        blob = b"".join(Encoder(255, 190).param_request_list() for _ in range(32))
        victim.sendto(blob, ("127.0.0.1", gport))
        back, end = [], time.monotonic() + 3.0
        while time.monotonic() < end:
            _fly_along(g, 0.05)
            while True:
                try:
                    back.append(victim.recvfrom(65536)[0])
                except BlockingIOError:
                    break
        got = sum(len(d) for d in back)
        assert 0 < got <= REPLY_RATIO * len(blob) + REPLY_ALLOWANCE, (got, len(blob))
        dec = Decoder()
        assert not any(type(m) is Attitude for d in back for m in dec.decode(d))
    finally:
        victim.close()
        g.close()


@pytest.mark.slow  # 9 s; make test-all
@pytest.mark.timing
def test_nine_ports_heartbeating_never_evict_the_ground_station_already_there(procs, tmp_path):
    """Before: nine ports sending a HEARTBEAT every 50 ms evicted the real GCS from the
    peer table (8 slots): its ATTITUDE stream fell from 10 Hz to 0.1 Hz."""
    gport = _listening_autopilot(procs, tmp_path, 20)
    g = GroundStation(f"udpout:127.0.0.1:{gport}")
    flood = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(9)]
    try:
        deadline = time.monotonic() + 30
        while _attitudes(_fly_along(g, 1.0)) < 5:
            assert time.monotonic() < deadline, "no ATTITUDE stream to a heartbeating GCS"
        before = _attitudes(_fly_along(g, 2.0))
        encs = [Encoder(255, 191 + i) for i in range(9)]
        out, next_hb, next_flood = [], time.monotonic(), time.monotonic()
        end = next_hb + 4.0
        while (now := time.monotonic()) < end:
            if now >= next_flood:
                for s, e in zip(flood, encs):
                    s.sendto(e.heartbeat(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID), ("127.0.0.1", gport))
                next_flood += 0.05
            if now >= next_hb:
                g.send_heartbeat()
                next_hb += 1.0
            if now > end - 2.0:  # the last 2 s of the flood
                out += g.poll(0.01)
            else:
                g.poll(0.01)
        during = _attitudes(out)
        assert before >= 10 and during >= 0.7 * before, (before, during)
    finally:
        for s in flood:
            s.close()
        g.close()


def test_mavproxy_downloads_every_parameter_from_a_listening_autopilot(procs, tmp_path):
    """MAVProxy talks first (``--master udpout:``): unproven for its first second, it still
    finds the vehicle, and the parameter download completes."""
    gport = _listening_autopilot(procs, tmp_path, 40)
    mp = MavProxy(procs, gport, tmp_path, scheme="udpout")
    try:
        n = int(mp.expect(r"Received (\d+) parameters", timeout=30).group(1))
        assert n == len(params())
        mp.send("param show FS_GCS_TIMEOUT")
        assert float(mp.expect(r"FS_GCS_TIMEOUT[ \t]+(-?\d+\.\d+)").group(1)) == pytest.approx(5.0)
    finally:
        mp.close()


def test_mavsdk_reads_a_parameter_from_a_listening_autopilot(procs, tmp_path):
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.param.param import Param
    from mavsdk.plugins.telemetry.telemetry import Telemetry

    gport = _listening_autopilot(procs, tmp_path, 40)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert int(sdk.add_any_connection(f"udpout://127.0.0.1:{gport}")) == 0
        system = sdk.first_autopilot(20.0)
        assert system is not None
        assert Param(system).get_param_float("FS_GCS_TIMEOUT") == pytest.approx(5.0)
        tel = Telemetry(system)
        deadline = time.monotonic() + 10
        while not math.isfinite(tel.attitude_euler().pitch_deg):
            assert time.monotonic() < deadline, "MAVSDK got no attitude"
            time.sleep(0.2)
    finally:
        sdk.destroy()
