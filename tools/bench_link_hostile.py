"""The hostile-peer half of ``tools/bench_link.py``: what one datagram of each hostile kind
costs the autopilot, and what it gets back, beside a real ground station in the same run.

- ``bad_signature_cost``: decoding a datagram of 32 frames with a valid CRC and a wrong
  signature (and 32 replays of a genuine one) on a decoder with the key, the GCS port's
  and the simulator link's, beside a 64 KB garbage datagram on the same decoder.
- ``hostile_peers``: an autopilot listening on ``--gcs udpin:`` with a sitl flying it at
  real time and a real ground station heartbeating at 1 Hz; then, one after the other: a
  forged-source PARAM_REQUEST_LIST (32 in one 448-byte datagram, from a socket that never
  sent a HEARTBEAT) beside the real GCS's own PARAM_REQUEST_LIST (bytes back / bytes
  sent, ATTITUDE received); nine ports heartbeating every 50 ms (the real GCS's ATTITUDE
  rate before and during); a burst of accepted targets (autopilot log bytes per target).
"""

from __future__ import annotations

import math
import socket
import subprocess
import time
from pathlib import Path

import numpy as np

from rlpilot.demo import free_udp_port, rlpilot_cmd, stop_process


def _cost_ms(dec, datagrams: list[bytes]) -> tuple[float, float]:
    costs = []
    for d in datagrams:
        t0 = time.perf_counter()
        dec.decode(d)
        costs.append((time.perf_counter() - t0) * 1e3)
    return float(np.percentile(costs, 99)), float(np.max(costs))


def bad_signature_cost(garbage: list[bytes], n: int = 200) -> dict:
    """p99 and max [ms] per datagram: 32 wrongly signed frames, 32 replays, 64 KB garbage;
    with the key, on the GCS decoder (32 frames) and the simulator-link decoder (4)."""
    from rlpilot.link.codec import Decoder, Encoder
    from rlpilot.link.messages import pitch_to_quaternion
    from rlpilot.link.signing import Signing, passphrase_key

    key = passphrase_key("bench")
    forger = Encoder(255, 190, passphrase_key("not the key"))
    forger.signing.timestamp += 100_000_000  # 1000 s ahead: no frame is refused as a replay
    bad = [b"".join(forger.set_attitude_target(pitch_to_quaternion(0.001 * k)) for k in range(32))
           for _ in range(n)]
    out = {}
    for name, kw in (("gcs", {"max_frames": 32}), ("sim", {"max_frames": 4, "v1": False, "own": (1, 1)})):
        signing = Signing(key)
        real = Encoder(255, 190, signing).heartbeat(6, 8)
        dec = Decoder(signing, **kw)
        dec.decode(real)
        out[name] = {"bad_signature": _cost_ms(dec, bad), "replayed": _cost_ms(dec, [real * 32] * n),
                     "garbage_64k": _cost_ms(dec, garbage), "hashes_per_datagram": getattr(signing, "hashes", math.nan) / (2 * n)}
    return out


def _drain(sock: socket.socket) -> list[bytes]:
    out = []
    while True:
        try:
            out.append(sock.recvfrom(65536)[0])
        except BlockingIOError:
            return out


class _Gcs:
    """A ground station on its own socket that heartbeats at 1 Hz and counts what it hears."""

    def __init__(self, port: int):
        from rlpilot.link.codec import Decoder, Encoder

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.to = ("127.0.0.1", port)
        self.enc, self.dec = Encoder(255, 190), Decoder()
        self.next_hb = 0.0
        self.bytes: dict[str, int] = {}  # bytes heard per message type

    def run(self, seconds: float, also=None) -> list:
        """Messages heard over ``seconds`` (``also()`` called every 10 ms)."""
        msgs, end = [], time.monotonic() + seconds
        while (now := time.monotonic()) < end:
            if now >= self.next_hb:
                self.sock.sendto(self.enc.heartbeat(6, 8), self.to)
                self.next_hb = now + 1.0
            if also is not None:
                also()
            for d in _drain(self.sock):
                got = self.dec.decode(d)
                for m in got:
                    name = type(m).__name__
                    self.bytes[name] = self.bytes.get(name, 0) + len(d) // len(got)
                msgs += got
            time.sleep(0.01)
        return msgs


def _count(msgs, name: str) -> int:
    return sum(type(m).__name__ == name for m in msgs)


def hostile_peers(tmp: Path, targets: int = 5000) -> dict:
    """The figures of the module docstring, one autopilot + sitl run."""
    from rlpilot.link.codec import Encoder
    from rlpilot.link.messages import pitch_to_quaternion

    sim_port, gport = free_udp_port(), free_udp_port()
    log = tmp / "hostile.autopilot.log"
    with open(log, "w") as f:
        ap = subprocess.Popen(rlpilot_cmd("autopilot", "--controller", "lqr", "--sim", f"udpin:127.0.0.1:{sim_port}",
                                          "--gcs", f"udpin:127.0.0.1:{gport}"), stdout=f, stderr=subprocess.STDOUT)
    sim = None
    gcs = _Gcs(gport)
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    probe.setblocking(False)
    flood = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(9)]
    res: dict = {}
    try:
        time.sleep(1.5)
        sim = subprocess.Popen(rlpilot_cmd("sitl", "--autopilot", f"udpout:127.0.0.1:{sim_port}", "--speedup", "1",
                                           "--duration", "60"), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        gcs.run(3.0)
        res["gcs_attitude_hz_before"] = _count(gcs.run(2.0), "Attitude") / 2.0
        # forged source: 32 PARAM_REQUEST_LIST in one datagram, never a HEARTBEAT
        blob = b"".join(Encoder(255, 190).param_request_list() for _ in range(32))
        probe.sendto(blob, gcs.to)
        back: list[bytes] = []
        gcs.run(3.0, also=lambda: back.extend(_drain(probe)))
        from rlpilot.link.codec import Decoder

        dec = Decoder()
        res["forged_sent_bytes"], res["forged_back_bytes"] = len(blob), sum(map(len, back))
        res["forged_attitudes"] = sum(type(m).__name__ == "Attitude" for d in back for m in dec.decode(d))
        # the real GCS's own request: its PARAM_VALUE bytes against its 14
        req = gcs.enc.param_request_list()
        gcs.sock.sendto(req, gcs.to)
        before = gcs.bytes.get("ParamValue", 0)
        got = gcs.run(1.0)
        res["gcs_sent_bytes"] = len(req)
        res["gcs_param_values"] = _count(got, "ParamValue")
        res["gcs_back_bytes"] = gcs.bytes.get("ParamValue", 0) - before
        # nine ports, a HEARTBEAT every 50 ms each
        encs = [Encoder(255, 191 + i) for i in range(9)]
        due = [0.0]

        def heartbeats():
            if time.monotonic() >= due[0]:
                for s, e in zip(flood, encs):
                    s.sendto(e.heartbeat(6, 8), gcs.to)
                due[0] = time.monotonic() + 0.05

        gcs.run(2.0, also=heartbeats)
        res["gcs_attitude_hz_during_9_ports"] = _count(gcs.run(2.0, also=heartbeats), "Attitude") / 2.0
        # accepted targets: log bytes per target
        size0 = log.stat().st_size
        t0 = time.monotonic()
        for k in range(targets):
            gcs.sock.sendto(gcs.enc.set_attitude_target(pitch_to_quaternion(0.001 * (k % 50))), gcs.to)
            if k % 100 == 0:
                _drain(gcs.sock)
                time.sleep(0.005)
        gcs.run(1.0)
        res["targets_sent"], res["targets_s"] = targets, time.monotonic() - t0
        res["log_bytes_per_target"] = (log.stat().st_size - size0) / targets
    finally:
        for s in flood + [probe, gcs.sock]:
            s.close()
        stop_process(sim)
        stop_process(ap)
    return res


def render_rows(bad: dict, hostile: dict) -> tuple[list, list]:
    """The two tables' rows (for bench_link's output)."""
    rows1 = []
    for what, key in (("32 wrongly signed frames", "bad_signature"), ("32 replayed frames", "replayed"),
                      ("64 KB garbage", "garbage_64k")):
        rows1.append((f"{what}: p99", f"{bad['gcs'][key][0]:.4f}", f"{bad['sim'][key][0]:.4f}"))
        rows1.append((f"{what}: max", f"{bad['gcs'][key][1]:.4f}", f"{bad['sim'][key][1]:.4f}"))
    rows1.append(("SHA-256 per datagram (mean of signed and replayed)", f"{bad['gcs']['hashes_per_datagram']:.1f}",
                  f"{bad['sim']['hashes_per_datagram']:.1f}"))
    h = hostile
    ratio = (lambda back, sent: f"{back / sent:.1f}x" if sent else "")
    rows2 = [
        ("PARAM_REQUEST_LIST: bytes sent", f"{h['gcs_sent_bytes']}", f"{h['forged_sent_bytes']}"),
        ("  bytes back (3 s / 1 s)", f"{h['gcs_back_bytes']} ({h['gcs_param_values']} values)",
         f"{h['forged_back_bytes']}"),
        ("  amplification", ratio(h["gcs_back_bytes"], h["gcs_sent_bytes"]),
         ratio(h["forged_back_bytes"], h["forged_sent_bytes"])),
        ("  ATTITUDE received after it", "streams", f"{h['forged_attitudes']}"),
        ("ATTITUDE rate before 9 ports heartbeat [Hz]", f"{h['gcs_attitude_hz_before']:.1f}", ""),
        ("ATTITUDE rate during [Hz]", f"{h['gcs_attitude_hz_during_9_ports']:.1f}", ""),
        (f"log bytes per accepted target ({h['targets_sent']} in {h['targets_s']:.1f} s)",
         f"{h['log_bytes_per_target']:.2f}", ""),
    ]
    return rows1, rows2
