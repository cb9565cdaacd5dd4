"""Unit tests of the link layer and the autopilot's pure logic (no processes)."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest

from rlpilot.autopilot.controllers import FlightComputer, Measurement
from rlpilot.autopilot.failsafe import (ATTITUDE_LOST, ATTITUDE_REGAINED, GCS_LOST, GCS_REGAINED, LinkWatch,
                                        check_target)
from rlpilot.autopilot.modes import FALLBACK_ENGAGED, FBWA, GUIDED, ModeManager
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.link import messages as wire
from rlpilot.link.codec import Decoder, Encoder
from rlpilot.link.messages import (Attitude, LinkError, ServoOutputRaw, SetAttitudeTarget, StatusText,
                                   pitch_to_quaternion, quaternion_pitch)
from rlpilot.link.pwm import PwmMap, PwmQuantizer
from rlpilot.link.signing import load_signing_key, passphrase_key
from rlpilot.link.endpoint import Link, UdpEndpoint, parse_url
from rlpilot.link.trace import read_trace, write_trace

KEY = passphrase_key("correct horse battery staple")


# ------------------------------------------------------------------ codec
def test_round_trip_of_every_contract_message():
    enc, dec = Encoder(1, 25), Decoder()
    msgs = dec.decode(enc.attitude(1234, 0.1, -0.2))
    assert len(msgs) == 1 and type(msgs[0]) is Attitude
    a = msgs[0]
    assert (a.src_system, a.src_component, a.time_boot_ms) == (1, 25, 1234)
    assert a.pitch == pytest.approx(0.1, abs=1e-7) and a.pitchspeed == pytest.approx(-0.2, abs=1e-7)
    assert a.roll == a.yaw == a.rollspeed == a.yawspeed == 0.0
    (s,) = dec.decode(enc.servo_output_raw(1234 * 1000, 1623))
    assert type(s) is ServoOutputRaw and (s.time_usec, s.port, s.servo2_raw) == (1234000, 0, 1623)
    (t,) = dec.decode(enc.set_attitude_target(pitch_to_quaternion(0.05)))
    assert type(t) is SetAttitudeTarget and t.type_mask == 1 | 2 | 4 | 64
    assert quaternion_pitch(t.q) == pytest.approx(0.05, abs=1e-6)
    st, st2 = dec.decode(enc.statustext("x" * 80, "warning"))  # over 50: two chunks of one id
    assert type(st) is StatusText and st.text == "x" * 50 and st.severity == wire.SEVERITY["warning"]
    assert st.id == st2.id != 0 and (st.chunk_seq, st2.chunk_seq) == (0, 1) and st2.text == "x" * 30
    assert dec.counters.dropped == 0 and dec.counters.messages == 5


def test_frame_echo_wraps_at_32_bits():
    enc, dec = Encoder(1, 1), Decoder()
    t_ms = 5_000_000  # 83 min: × 1000 exceeds 2^32
    (s,) = dec.decode(enc.servo_output_raw(t_ms * 1000, 1500))
    assert s.time_usec == (t_ms * 1000) % 2**32


def test_several_frames_in_one_datagram():
    enc, dec = Encoder(1, 25), Decoder()
    data = enc.attitude(0, 0, 0) + enc.attitude(20, 0, 0) + enc.heartbeat(1, 0)
    assert [type(m).__name__ for m in dec.decode(data)] == ["Attitude", "Attitude", "Heartbeat"]


@pytest.mark.parametrize("data, counter", [
    (b"", "garbage"),
    (b"hello world", "garbage"),
    (b"\xfd\x05", "truncated"),
    (b"\xfe", "truncated"),
])
def test_garbage_is_dropped_and_counted(data, counter):
    dec = Decoder()
    assert dec.decode(data) == []
    assert getattr(dec.counters, counter) >= 1 and dec.counters.bad_datagrams == 1


def test_truncated_corrupted_and_surrounded_frames():
    enc, dec = Encoder(1, 25), Decoder()
    good = enc.attitude(40, 0.01, 0.0)
    assert dec.decode(good[:-4]) == [] and dec.counters.truncated == 1
    bad = bytearray(good)
    bad[14] ^= 0x55
    assert dec.decode(bytes(bad)) == [] and dec.counters.bad_crc == 1
    # garbage before and after a good frame: the frame survives, the garbage is counted
    (m,) = dec.decode(b"\x00\x01junk" + good + b"\xfd\xff")
    assert m.time_boot_ms == 40 and dec.counters.garbage >= 1


def test_random_bytes_never_raise():
    rng = np.random.default_rng(1)
    dec = Decoder(KEY)
    enc = Encoder(1, 25)
    good = enc.attitude(0, 0, 0)
    for i in range(2000):
        n = int(rng.integers(0, 300))
        blob = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        if i % 3 == 0:
            blob = b"\xfd" + blob
        if i % 7 == 0:
            blob = good[: int(rng.integers(0, len(good)))] + blob
        dec.decode(blob)
    assert dec.counters.datagrams == 2000 and dec.counters.messages == 0


def test_signing_accepts_signed_and_drops_unsigned_bad_and_replayed():
    good, other = Encoder(255, 190, KEY), Encoder(255, 190, passphrase_key("wrong"))
    plain = Encoder(255, 190)
    dec = Decoder(KEY)
    first = good.set_attitude_target(pitch_to_quaternion(0.02))
    (m,) = dec.decode(first)
    assert m.signed
    assert dec.decode(plain.set_attitude_target(pitch_to_quaternion(0.02))) == []
    assert dec.decode(other.set_attitude_target(pitch_to_quaternion(0.02))) == []
    assert dec.decode(first) == []  # replay of an accepted message
    assert len(dec.decode(good.set_attitude_target(pitch_to_quaternion(0.03)))) == 1
    c = dec.counters
    assert (c.unsigned, c.bad_signature, c.replayed, c.messages) == (1, 1, 1, 2)


def test_forged_message_does_not_block_the_genuine_stream():
    good = Encoder(255, 190, KEY)
    dec = Decoder(KEY)
    msg = bytearray(good.heartbeat(6, 8))
    msg[-12:-6] = (2**48 - 1).to_bytes(6, "little")  # far-future timestamp, signature now wrong
    assert dec.decode(bytes(msg)) == [] and dec.counters.bad_signature == 1
    assert len(dec.decode(good.heartbeat(6, 8))) == 1


def test_signing_key_file(tmp_path):
    f = tmp_path / "key.txt"
    f.write_text("  correct horse battery staple  \nsecond line ignored\n")
    assert load_signing_key(f) == KEY
    (tmp_path / "empty.txt").write_text("\n")
    with pytest.raises(LinkError, match="expected a passphrase"):
        load_signing_key(tmp_path / "empty.txt")
    with pytest.raises(LinkError, match="no file"):
        load_signing_key(tmp_path / "missing.txt")


# ------------------------------------------------------------------ PWM, quaternions
@pytest.mark.parametrize("deg, pwm", [(-15, 1100), (-7.5, 1300), (0, 1500), (7.5, 1700), (15, 1900),
                                      (20, 1900), (-20, 1100)])
def test_pwm_mapping(deg, pwm):
    assert PwmMap().to_pwm(math.radians(deg)) == pwm


@pytest.mark.parametrize("pwm, deg, clamped", [(1100, -15, False), (1500, 0, False), (1900, 15, False),
                                               (1000, -15, True), (2200, 15, True), (1560, 2.25, False)])
def test_pwm_to_elevator(pwm, deg, clamped):
    rad, c = PwmMap().to_rad(pwm)
    assert math.degrees(rad) == pytest.approx(deg) and c is clamped


def test_pwm_reversed_and_custom_range():
    m = PwmMap(1000, 1520, 2000, 15.0, reversed=True)
    assert m.to_pwm(math.radians(15)) == 1000 and m.to_pwm(math.radians(-15)) == 2000
    assert math.degrees(m.to_rad(1260)[0]) == pytest.approx(7.5)


def test_pwm_error_feedback_has_the_commanded_mean():
    q = PwmQuantizer(PwmMap())
    cmd = math.radians(2.2379)  # between two PWM steps
    pwms = [q(cmd) for _ in range(1000)]
    mean_deg = (np.mean(pwms) - 1500) / 400 * 15
    assert mean_deg == pytest.approx(2.2379, abs=1e-3)
    assert set(pwms) <= {1559, 1560}


@pytest.mark.parametrize("deg", [-30, -10, -0.5, 0, 3, 10, 45])
def test_pitch_quaternion_round_trip(deg):
    assert math.degrees(quaternion_pitch(pitch_to_quaternion(math.radians(deg)))) == pytest.approx(deg)


# ------------------------------------------------------------------ URLs and endpoints
@pytest.mark.parametrize("url, scheme, port", [("udpin:127.0.0.1:14560", "udpin", 14560),
                                                ("udpout:localhost:14550", "udpout", 14550),
                                                ("udp:0.0.0.0:0", "udpin", 0)])
def test_parse_url(url, scheme, port):
    u = parse_url(url)
    assert (u.scheme, u.port) == (scheme, port)


@pytest.mark.parametrize("url, match", [("bogus", "expected a link URL"), ("tcp:1.2.3.4:5", "scheme"),
                                         ("udpin:127.0.0.1:x", "port number"),
                                         ("udpin:127.0.0.1:70000", "port number"),
                                         ("udpout:127.0.0.1:0", "port number"), ("udpin::5", "host")])
def test_parse_url_errors(url, match):
    with pytest.raises(LinkError, match=match):
        parse_url(url)


def test_port_in_use_is_a_one_line_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(LinkError, match="cannot listen on udpin:127.0.0.1:.*in use"):
            UdpEndpoint(f"udpin:127.0.0.1:{port}")


def test_endpoints_talk_and_every_receive_times_out():
    with Link("udpin:127.0.0.1:0", 1, 1) as server:
        port = server.endpoint.local[1]
        assert server.receive(0.05) == []  # a timeout is an empty answer, never a hang
        with Link(f"udpout:127.0.0.1:{port}", 1, 25) as client:
            client.send(client.encoder.attitude(20, 0.0, 0.0))
            got = server.receive(1.0)
            assert len(got) == 1 and got[0][0].time_boot_ms == 20
            # the server learnt the client's address and can answer
            server.send(server.encoder.servo_output_raw(20000, 1500))
            (m, _), = client.receive(1.0)
            assert m.servo2_raw == 1500


# ------------------------------------------------------------------ failsafes and targets
def test_gcs_loss_only_after_a_heartbeat_and_cleared_by_one():
    w = LinkWatch(gcs_timeout_s=5.0, attitude_timeout_s=0.5)
    assert w.update(100.0) == [] and not w.critical  # never heard a GCS: no failsafe
    w.gcs_heartbeat(0.0)
    assert w.update(4.9) == []
    (ev,) = w.update(5.1)
    assert ev.kind == GCS_LOST and w.critical and len(ev.text) <= 50
    assert w.update(6.0) == []  # once
    (ev,) = w.gcs_heartbeat(7.0)
    assert ev.kind == GCS_REGAINED and not w.critical


def test_attitude_loss():
    w = LinkWatch()
    w.attitude(0.0)
    assert w.update(0.4) == []
    (ev,) = w.update(0.6)
    assert ev.kind == ATTITUDE_LOST and w.critical
    (ev,) = w.attitude(0.7)
    assert ev.kind == ATTITUDE_REGAINED and not w.critical


M = wire.PITCH_ONLY_MASK


@pytest.mark.parametrize("q, mask, accepted, pitch_deg, clamped, reason", [
    (pitch_to_quaternion(math.radians(3)), M, True, 3.0, False, ""),
    (pitch_to_quaternion(math.radians(20)), M, True, 10.0, True, ""),
    (pitch_to_quaternion(math.radians(10) + 5e-7), M, True, 10.0, False, ""),  # at the limit: no warning
    (pitch_to_quaternion(math.radians(-25)), M, True, -10.0, True, ""),
    (tuple(1.005 * v for v in pitch_to_quaternion(math.radians(3))), M, True, 3.0, False, ""),
    ((0.5, 0.0, 0.0, 0.0), M, False, None, False, "|q|=0.500"),
    ((math.nan, 0.0, 0.0, 0.0), M, False, None, False, "NaN"),
    (pitch_to_quaternion(0.0), M | 128, False, None, False, "attitude ignored"),
])
def test_check_target(q, mask, accepted, pitch_deg, clamped, reason):
    d = check_target(q, mask, math.radians(10))
    assert d.accepted is accepted and d.clamped is clamped and reason in d.reason
    if accepted:
        assert math.degrees(d.pitch_rad) == pytest.approx(pitch_deg, abs=1e-6)


class _Const:
    def __init__(self, value, name="const"):
        self.value, self.name, self.last_raw, self.calls = value, name, 0.0, 0

    def reset(self):
        pass

    def command(self, m, previous):
        self.calls += 1
        if isinstance(self.value, Exception):
            raise self.value
        self.last_raw = self.value
        return self.value


def _modes(primary, fallback, lim=ElevatorLimits()) -> ModeManager:
    env = (-math.radians(10), math.radians(10))
    return ModeManager(FlightComputer(fallback, lim), FlightComputer(primary, lim), PwmMap(), 0.0, lambda: env)


@pytest.mark.parametrize("bad", [math.nan, math.inf, RuntimeError("boom")])
def test_a_policy_fault_switches_to_fbwa_once_and_for_good(bad):
    primary, fallback = _Const(0.0, "policy"), _Const(math.radians(1.0), "lqr")
    g = _modes(primary, fallback)
    g.reset(0.0)
    assert g.step(Measurement(0.0, 0.0, 0.0), 0.0) == 0.0 and g.mode == GUIDED
    primary.value = bad
    cmd = g.step(Measurement(0.0, 0.0, 0.0), 0.02)
    assert g.mode == FBWA and [e.kind for e in g.events] == [FALLBACK_ENGAGED]
    assert cmd == pytest.approx(math.radians(1.0))  # within the 1.2°/frame rate limit
    g.events.clear()
    primary.value = 0.0
    g.step(Measurement(0.0, 0.0, 0.0), 0.04)
    assert g.mode == FBWA and not g.events and primary.calls == 2


def test_fallback_respects_the_rate_limit_at_the_switch():
    primary, fallback = _Const(math.radians(5.0)), _Const(math.radians(-15.0))
    g = _modes(primary, fallback)
    g.reset(math.radians(5.0))
    g.step(Measurement(0.0, 0.0, 0.0), 0.0)
    primary.value = math.nan
    cmd = g.step(Measurement(0.0, 0.0, 0.0), 0.02)
    assert math.degrees(cmd) == pytest.approx(5.0 - 60.0 * 0.02)


# ------------------------------------------------------------------ traces
@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_trace_round_trip(tmp_path, suffix):
    cols = {"t_s": np.arange(5) * 0.02, "theta_rad": np.linspace(0, 0.1, 5)}
    write_trace(tmp_path / f"t{suffix}", cols)
    back = read_trace(tmp_path / f"t{suffix}")
    assert list(back) == ["t_s", "theta_rad"]
    np.testing.assert_allclose(back["theta_rad"], cols["theta_rad"], rtol=1e-9)


# ------------------------------------------------------------------ payload layouts
def test_every_payload_layout_is_pymavlinks():
    from pymavlink.dialects.v20 import common as mavlink2

    from rlpilot.link.codec import WIRE
    from rlpilot.link.payloads import LAYOUTS

    for msg_id, layout in LAYOUTS.items():
        cls = mavlink2.mavlink_map[msg_id]
        assert layout.size == cls.unpacker.size == WIRE[msg_id].size, cls.msgname
        assert WIRE[msg_id].crc_extra == bytes((cls.crc_extra,)), cls.msgname


def test_new_contract_messages_round_trip_through_the_reference_decoder():
    from pymavlink.dialects.v20 import common as mavlink2

    ref = mavlink2.MAVLink(None)
    g, ap = Encoder(255, 190), Encoder(1, 1)
    cases = [
        (g.set_mode(15), "SET_MODE", {"custom_mode": 15, "base_mode": 1}),
        (g.command_int(176, (1, 5)), "COMMAND_INT", {"command": 176, "param2": 5.0}),
        (g.param_request_list(), "PARAM_REQUEST_LIST", {"target_system": 1}),
        (g.param_request_read("PTCH_LIM_MAX_DEG"), "PARAM_REQUEST_READ", {"param_id": "PTCH_LIM_MAX_DEG"}),
        (g.param_set("ELEV_LIM_DEG", 12.5), "PARAM_SET", {"param_id": "ELEV_LIM_DEG", "param_value": 12.5}),
        (ap.param_value("FS_GCS_TIMEOUT", 5.0, 3, 11), "PARAM_VALUE", {"param_index": 3, "param_count": 11}),
        (g.rc_channels_override([0, 1700, 1200]), "RC_CHANNELS_OVERRIDE", {"chan2_raw": 1700, "chan3_raw": 1200}),
        (g.manual_control(-300, 500), "MANUAL_CONTROL", {"x": -300, "z": 500}),
        (ap.vfr_hud(50.0, 50.0, 0, 42, 12.5, -0.5), "VFR_HUD", {"airspeed": 50.0, "throttle": 42, "alt": 12.5}),
        (ap.sys_status(0x23, 120), "SYS_STATUS", {"load": 120, "onboard_control_sensors_health": 0x23}),
        (ap.autopilot_version(8202, 0x00030000), "AUTOPILOT_VERSION", {"capabilities": 8202}),
    ]
    dec = Decoder()
    for buf, name, fields in cases:
        m = ref.decode(bytearray(buf))
        assert m.get_type() == name
        for k, v in fields.items():
            assert getattr(m, k) == pytest.approx(v) if isinstance(v, float) else getattr(m, k) == v, (name, k)
        (ours,) = dec.decode(buf)
        assert type(ours).__name__.lower().replace("_", "") == name.lower().replace("_", ""), (ours, name)
