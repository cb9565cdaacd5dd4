"""Who is answered how much (review findings 9, 10, 15a), without processes: proven peers,
replies paced by what an address sent, PARAM_REQUEST_LIST paced per asker, no eviction of
an active ground station, log lines and event-sink entries bounded per kind."""

from __future__ import annotations

import logging
import math
import time

import pytest

from rlpilot.link import messages as M
from rlpilot.link.codec import Decoder, Encoder
from rlpilot.link.messages import Attitude, Heartbeat, ParamValue, pitch_to_quaternion
from rlpilot.link.peers import MAX_PEERS, REPLY_ALLOWANCE, REPLY_RATIO, PeerTable

from ground_rig import client, messages, pump, received, service

GCS = Encoder(255, 190)


def _hb(enc: Encoder = GCS) -> bytes:
    return enc.heartbeat(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID)


# ------------------------------------------------------------------ 10. eviction
def test_an_unproven_or_newer_peer_never_evicts_an_active_ground_station():
    """Before: nine ports heartbeating every 50 ms pushed the real GCS (1 Hz) out of the
    8-slot table, its ATTITUDE stream fell from 10 Hz to 0.1 Hz."""
    t = PeerTable(guarded=True)
    gcs = ("127.0.0.1", 5000)
    for k in range(3):  # the real GCS: 1 Hz, proven after its second HEARTBEAT
        t.note(gcs, float(k), 21, heartbeat=True)
    assert t.streams(2.0) == [gcs]
    flood = [("127.0.0.1", 6000 + i) for i in range(9)]
    now = 2.0
    for k in range(60):  # 3 s of HEARTBEATs every 50 ms from nine other ports
        now = 2.0 + 0.05 * k
        for a in flood:
            t.note(a, now, 21, heartbeat=True)
        if abs(now - round(now)) < 1e-9:
            t.note(gcs, now, 21, heartbeat=True)
        assert gcs in t.streams(now), now
    streams = t.streams(now)
    assert len(streams) == MAX_PEERS and gcs in streams  # the newcomers take only the free slots
    # a candidate that sends anything but HEARTBEATs is never a stream peer
    other = ("127.0.0.1", 7000)
    t.note(other, now, 500)
    assert other not in t.streams(now) and other not in t.candidates(now)


def test_a_heartbeat_proof_lapses_and_the_slot_is_freed():
    t = PeerTable(guarded=True)
    a = ("127.0.0.1", 5001)
    t.note(a, 0.0, 21, heartbeat=True)
    assert t.streams(0.5) == [] and t.candidates(0.5) == [a]  # one HEARTBEAT proves nothing
    t.note(a, 1.0, 21, heartbeat=True)
    assert t.streams(1.0) == [a]
    assert t.streams(6.5) == []                                # 5.5 s without one: lapsed
    signed = ("127.0.0.1", 5002)
    t.note(signed, 7.0, 40, signed=True)                       # a checked signature proves at once
    assert t.streams(7.0) == [signed]


def test_an_unproven_address_is_sent_at_most_a_few_times_what_it_sent():
    t = PeerTable(guarded=True)
    a = ("127.0.0.1", 5003)
    assert not t.admit(a, 10, 0.0)                             # never heard: nothing
    t.note(a, 0.0, 14)
    budget = REPLY_ALLOWANCE + REPLY_RATIO * 14
    sent = 0
    while t.admit(a, 37, 0.0):
        sent += 37
    assert sent <= budget and t.held == 2
    assert PeerTable().admit(a, 10**6, 0.0)                    # unguarded: no pacing


# ------------------------------------------------------------------ 9. amplification
@pytest.fixture
def rig():
    svcs = []

    def make(*urls):
        svcs.append(service(*urls))
        return svcs[-1]

    yield make
    for s in svcs:
        s.close()


def test_a_forged_param_request_list_reflects_at_most_a_few_times_its_size(rig):
    """One 448-byte datagram of 32 PARAM_REQUEST_LIST from an address that never sent a
    HEARTBEAT (a forged source): before, 24.2 KB (54x) went back and the address became
    a stream peer for 10 s. Now: at most REPLY_RATIO x its bytes (plus the allowance), no
    stream."""
    svc = rig()
    svc.last_ms, svc.frames = 20, 1  # a frame was flown: ATTITUDE is streamed
    port = svc.ground.ports[0].endpoint.local
    victim = client()
    try:
        blob = b"".join(GCS.param_request_list() for _ in range(32))
        assert len(blob) == 448
        victim.sendto(blob, port)
        pump(svc, seconds=1.5)
        back = received(victim)
        got = sum(len(d) for d in back)
        assert 0 < got <= REPLY_RATIO * len(blob) + REPLY_ALLOWANCE, got
        assert not any(type(m) is Attitude for m in messages(back))
        assert svc.ground.ports[0].endpoint.peers() == []
    finally:
        victim.close()


def test_param_lists_are_paced_per_asker_and_a_repeat_restarts_the_list(rig):
    gcs = client()
    try:
        svc = rig(f"udpout:127.0.0.1:{gcs.getsockname()[1]}")  # a configured ground station: proven
        n = len(svc.params)
        port = svc.ground.ports[0].endpoint.local
        gcs.sendto(GCS.param_request_list(), port)
        pump(svc, ticks=1)
        first = [m for m in messages(received(gcs)) if type(m) is ParamValue]
        assert [m.param_index for m in first] == [0, 1, 2, 3]
        for _ in range(5):  # five more requests in a row: one list, from the start
            gcs.sendto(GCS.param_request_list(), port)
        pump(svc, ticks=n)
        rest = [m.param_index for m in messages(received(gcs)) if type(m) is ParamValue]
        assert rest == list(range(n)), rest
    finally:
        gcs.close()


def test_a_ground_station_that_heartbeats_gets_its_parameters_from_its_first_second(rig):
    """MAVProxy's first second on a `--gcs udpin:` port: a HEARTBEAT, then PARAM_REQUEST_LIST
    at once. It sees our HEARTBEAT right away, part of the list within its credit, and the
    whole list once its HEARTBEATs have proven it; never a stream before."""
    svc = rig()
    svc.last_ms, svc.frames = 20, 1
    port = svc.ground.ports[0].endpoint.local
    gcs = client()
    try:
        gcs.sendto(_hb(), port)
        gcs.sendto(GCS.param_request_list(), port)
        pump(svc, seconds=1.0)
        early = messages(received(gcs))
        assert any(type(m) is Heartbeat for m in early) and not any(type(m) is Attitude for m in early)
        gcs.sendto(_hb(), port)  # 1 s later: proven
        pump(svc, seconds=0.5)
        later = messages(received(gcs))
        got = {m.param_index for m in early + later if type(m) is ParamValue}
        assert got == set(range(len(svc.params)))
        assert any(type(m) is Attitude for m in later)
    finally:
        gcs.close()


def test_a_one_shot_target_from_an_unproven_address_gets_its_answer(rig):
    """`rlpilot set-pitch --gcs udpout:` sends no HEARTBEAT: its target is confirmed, and a
    clamp is said to it, within its credit."""
    svc = rig()
    port = svc.ground.ports[0].endpoint.local
    one = client()
    try:
        one.sendto(GCS.set_attitude_target(pitch_to_quaternion(math.radians(25.0))), port)
        pump(svc, ticks=2)
        got = messages(received(one))
        assert [type(m).__name__ for m in got] == ["AttitudeTarget", "StatusText"], got
        assert got[1].text == "target 25.00 clamped to 10.00 deg"
    finally:
        one.close()


# ------------------------------------------------------------------ 15a. bounded logs
def test_ten_thousand_accepted_targets_cost_a_handful_of_log_lines_and_events(rig, caplog):
    """Before: every accepted target wrote a log line and a Rerun event (23k targets in
    10 s: 2.3 MB of log, 0.73 MB of .rrd)."""
    svc = rig()
    g = svc.ground
    sink = []
    g.event_sinks.append(lambda t, text, sev: sink.append(text))
    port, addr = g.ports[0], ("127.0.0.1", 9)
    caplog.set_level(logging.INFO, logger="rlpilot.autopilot")
    n = 10_000
    frames = [Decoder().decode(GCS.set_attitude_target(pitch_to_quaternion(math.radians(0.1 * (k % 50)))))[0]
              for k in range(50)]
    for k in range(n):
        g.set_target(port, frames[k % 50], addr)
    time.sleep(1.05)  # the limiter lets one more through: it counts what was held
    g.set_target(port, frames[3], addr)
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("pitch target")]
    assert g.targets_accepted == n + 1
    assert 1 < len(lines) <= 10 and len(sink) == len(lines)
    assert lines[-1].startswith("pitch target 0.30 deg (+") and lines[-1].endswith(" held) from 127.0.0.1:9 (sys 255)")
    held = [int(x.split("(+")[1].split(" held")[0]) for x in lines if "(+" in x]
    assert held[-1] > n - 20 and len(lines) + sum(held) == n + 1  # every target a line or counted in one
    assert sink[-1] == lines[-1].split(" from ")[0]
