"""A hostile sender for the flood test, run as its own process:

    python tests/flood.py --seconds S --count N --big-per-s B HOST:PORT ...

Sends N datagrams spread evenly over S seconds, round robin over the targets, of these
kinds: random bytes, truncated frames, frames with a wrong CRC, MAVLink 1 frames, frames
with unknown message ids; and B times a second per target a 64 KB datagram: frame-start
bytes (0xFD/0xFE runs) or valid frames packed that must not act (foreign ATTITUDE and
SERVO_OUTPUT_RAW, targets for another system): 1 MB/s per target at the default 16/s.
Prints one JSON line at the end.
"""

from __future__ import annotations

import argparse
import json
import random
import socket
import sys
import time

from rlpilot.link.codec import Encoder
from rlpilot.link.messages import pitch_to_quaternion

BIG = 65507


def kinds(rng: random.Random):
    sim, ap, gcs = Encoder(1, 25), Encoder(1, 1), Encoder(255, 190)
    att = sim.attitude(20, -0.7, 0.0)
    sat = gcs.set_attitude_target(pitch_to_quaternion(0.1))
    servo = ap.servo_output_raw(20000, 1900)
    v1 = bytes([0xFE, 28, 0, 1, 25, 30]) + bytes(28) + b"\x00\x00"       # MAVLink 1 ATTITUDE framing
    unknown = bytearray(sim.attitude(0, 0, 0))
    unknown[7:10] = (42000).to_bytes(3, "little")                        # no such message id
    packed_att = att * (60000 // len(att))    # foreign ATTITUDE, SERVO_OUTPUT_RAW, targets for system 7
    packed_servo = servo * (60000 // len(servo))
    other_sys = gcs.set_attitude_target(pitch_to_quaternion(0.3), target_system=7) * 1200
    return [
        lambda: rng.randbytes(rng.randint(0, 280)),
        lambda: att[: rng.randint(1, len(att) - 1)],
        lambda: sat[: rng.randint(1, len(sat) - 1)],
        lambda: att[:-2] + b"\x00\x00",
        lambda: sat[:-1] + b"\x00",
        lambda: v1,
        lambda: bytes(unknown),
        lambda: b"\xfd" + rng.randbytes(rng.randint(0, 60)),
    ], [packed_att, packed_servo, other_sys]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, required=True)
    p.add_argument("--count", type=int, required=True)
    p.add_argument("--big-per-s", type=float, default=16.0)
    p.add_argument("targets", nargs="+")
    a = p.parse_args(argv)
    targets = [(h, int(port)) for h, port in (t.rsplit(":", 1) for t in a.targets)]
    rng = random.Random(11)
    ks, packed = kinds(rng)
    bigs = [b"\xfe" * BIG, b"\xfd" * BIG, (b"\xfd\x00" * (BIG // 2)), bytes([0xFD, 0xFF, 0x01]) * (BIG // 3)]
    bigs += packed  # valid frames packed into one datagram, that must not act
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 22)
    sent = errors = big = 0
    t0 = time.monotonic()
    period = a.seconds / a.count
    big_period = 1.0 / a.big_per_s if a.big_per_s > 0 else float("inf")
    next_big = t0
    i = 0
    while sent + errors < a.count:
        now = time.monotonic()
        if now >= next_big:
            next_big += big_period
            for addr in targets:
                try:
                    s.sendto(bigs[big % len(bigs)], addr)
                    big += 1
                except OSError:
                    errors += 1
        due = t0 + i * period
        if due > now:
            time.sleep(min(due - now, 0.01))
            continue
        try:
            s.sendto(ks[i % len(ks)](), targets[i % len(targets)])
            sent += 1
        except OSError:
            errors += 1
        i += 1
    s.close()
    print(json.dumps({"sent": sent, "big": big, "errors": errors, "wall_s": time.monotonic() - t0}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
