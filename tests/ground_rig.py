"""An autopilot service in the test process, not flying: its ground side with real GCS
sockets on loopback, driven by hand (datagrams in, housekeeping ticks), for the tests of
who is answered how much."""

from __future__ import annotations

import argparse
import math
import socket
import time

from rlpilot.autopilot.controllers import FlightComputer
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.loop import AutopilotService, ServiceConfig
from rlpilot.autopilot.make import make_controller
from rlpilot.autopilot.modes import ModeManager
from rlpilot.autopilot.service import autopilot_params
from rlpilot.link.codec import Decoder
from rlpilot.link.endpoint import UdpEndpoint
from rlpilot.link.pwm import PwmMap
from rlpilot.sim.aircraft import default_config

ENVELOPE = (math.radians(-10.0), math.radians(10.0))


def params():
    """The autopilot's parameter table with its default start values."""
    cfg = default_config()
    args = argparse.Namespace(gcs_timeout_s=None, attitude_timeout_s=None, params=None)
    return autopilot_params(cfg, (-10.0, 10.0), (-10.0, 10.0), ElevatorLimits.from_config(cfg), args)


def service(*gcs_urls: str, signing=None) -> AutopilotService:
    """An LQR-only service with one GCS endpoint per URL (``udpin:127.0.0.1:0`` by default)."""
    lim = ElevatorLimits.from_config(default_config())
    modes = ModeManager(FlightComputer(make_controller("lqr", lim), lim), None, PwmMap(), 0.0, lambda: ENVELOPE)
    sim = UdpEndpoint("udpin:127.0.0.1:0")
    gcs = [UdpEndpoint(u) for u in (gcs_urls or ("udpin:127.0.0.1:0",))]
    return AutopilotService(modes, params(), sim, gcs, ServiceConfig(signing=signing))


def client() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def pump(svc: AutopilotService, seconds: float = 0.0, ticks: int = 1) -> None:
    """Hand every queued GCS datagram to the ground side, then housekeeping; ``ticks``
    times, at least over ``seconds`` (20 ms apart)."""
    end = time.monotonic() + seconds
    k = 0
    while k < ticks or time.monotonic() < end:
        for p in svc.ground.ports:
            while (got := p.endpoint.recv(0.005 if k == 0 else 0.0)) is not None:
                svc.ground.on_datagram(p, got[0], got[1])
        svc.housekeeping(time.monotonic())
        k += 1
        time.sleep(0.02)


def received(sock: socket.socket) -> list[bytes]:
    out = []
    while True:
        try:
            out.append(sock.recvfrom(65536)[0])
        except BlockingIOError:
            return out


def messages(datagrams: list[bytes]) -> list:
    dec = Decoder()
    return [m for d in datagrams for m in dec.decode(d)]
