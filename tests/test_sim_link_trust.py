"""What the simulator link trusts, tested: the model both ends announce, and a local
process forging the simulator's source address.

Unsigned, the link believes any local process that sends from the pinned address (the
control run shows the forgery landing); signed (``--signing-key`` on both), a forged
frame without a valid signature changes nothing.
"""

from __future__ import annotations

import json
import os
import socket
import struct
import threading
import time

import pytest

from rlpilot.link.codec import Encoder
from rlpilot.link import messages as M
from tests.support import finish, local_port_of_sitl, sitl, start_autopilot


@pytest.mark.parametrize("ap_model,sim_model", [("pitch", "longitudinal"), ("longitudinal", "pitch")])
def test_a_mismatched_pair_is_refused_in_one_line_at_both_ends(procs, tmp_path, ap_model, sim_model):
    ap_args = ["--controller", "lqr", "--stats", str(tmp_path / "ap.json")]
    ap, port = start_autopilot(procs, None, *ap_args, *(["--model", "longitudinal"] if ap_model != "pitch" else []))
    time.sleep(1.0)
    s = sitl(procs, "sitl", port, "--speedup", "1", "--duration", "2", "--stall-timeout-s", "3",
             *(["--model", "longitudinal"] if sim_model != "pitch" else []), tmp=tmp_path)
    finish(s, 30)
    assert procs.stop(ap) == 0
    ap_log, sim_log = ap.log.read_text(), s.log.read_text()
    line = f"the simulator flies the {sim_model} model, this autopilot the {ap_model} model"
    assert sum(line in ln for ln in ap_log.splitlines()) == 1, ap_log[-2000:]
    assert sum(f"the autopilot flies the {ap_model} model, this simulator the {sim_model} model: refused" in ln
               for ln in sim_log.splitlines()) == 1, sim_log[-2000:]
    stats = json.loads((tmp_path / "ap.json").read_text())
    assert stats["model_refused"] and stats["frames"] == 0 and stats["refused_frames"] > 0


def _raw_udp(src: tuple[str, int], dst: tuple[str, int], payload: bytes) -> bytes:
    """An IPv4 + UDP datagram from ``src`` (what a raw socket lets a local process forge)."""
    udp = struct.pack("!HHHH", src[1], dst[1], 8 + len(payload), 0) + payload  # checksum 0: none (IPv4)
    total = 20 + len(udp)
    ip = struct.pack("!BBHHHBBH4s4s", 0x45, 0, total, 0, 0, 64, socket.IPPROTO_UDP, 0,
                     socket.inet_aton(src[0]), socket.inet_aton(dst[0]))
    return ip + udp


def _forge(src, dst, stop: threading.Event, sent: list[int]) -> None:
    """Frame k+1..k+50 ahead of the real simulator, unsigned, from its own address (a raw
    socket as root; otherwise from another port, which is what an unprivileged process can)."""
    enc = Encoder(M.SIM_SYSTEM, M.SIM_COMPONENT)
    raw = os.geteuid() == 0
    sock = socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW) if raw else \
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        k = 0
        while not stop.is_set() and k < 3000:
            frame = enc.attitude(20 * k, 0.7, 0.0)   # 40° nose up, as the runaway forgery
            if raw:
                sock.sendto(_raw_udp(src, dst, frame), (dst[0], 0))
            else:
                sock.sendto(frame, dst)
            sent[0] += 1
            k += 1
            time.sleep(0.002)
    finally:
        sock.close()


@pytest.mark.parametrize("signed", [False, True])
def test_a_forged_simulator_address_lands_unsigned_and_changes_nothing_signed(procs, tmp_path, signed):
    key = tmp_path / "key.txt"
    key.write_text("the pair's passphrase\n")
    sign = ["--signing-key", str(key)] if signed else []
    ap, port = start_autopilot(procs, None, "--controller", "lqr", "--stats", str(tmp_path / "ap.json"), *sign)
    time.sleep(1.0)
    s = sitl(procs, "sitl", port, "--speedup", "1", "--duration", "3", *sign, tmp=tmp_path)
    src = ("127.0.0.1", local_port_of_sitl(s.log))
    stop, sent = threading.Event(), [0]
    t = threading.Thread(target=_forge, args=(src, ("127.0.0.1", port), stop, sent))
    time.sleep(0.3)
    t.start()
    try:
        assert finish(s, 60) == 0
    finally:
        stop.set()
        t.join(10)
    assert procs.stop(ap) == 0
    st = json.loads((tmp_path / "ap.json").read_text())
    sim = json.loads((tmp_path / "sitl.json").read_text())
    assert sent[0] > 100 and sim["frames"] == 150
    if os.geteuid() != 0:  # no raw socket: the forgery comes from another port, dropped unread
        assert st["sim_foreign"] >= sent[0] - 5 and st["frames"] == sim["frames"], st
        return
    if not signed:  # the control run: an unsigned link believes the forgery (frames taken as its own)
        assert st["mismatched_repeats"] > 0 or st["frames"] > sim["frames"], st
        return
    rx = st["rx_sim"]
    assert rx["unsigned"] + rx["bad_signature"] >= sent[0] - 5, rx       # every forgery dropped undecoded
    assert st["mismatched_repeats"] == 0 and st["frames"] == sim["frames"] and st["restarts"] == 0, st
    assert sim["stale"] == 0 and sim["resent"] == 0, sim
