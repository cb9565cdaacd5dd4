"""The hostile-input findings, reproduced at the unit level (no processes): bounded
decoding, who may speak, per-process replay protection, one source of truth for limits,
rate-limited announcements, checks at start. End-to-end versions: test_hardening_e2e.py."""

from __future__ import annotations

import math
import socket
import threading

import numpy as np
import pytest

from rlpilot.autopilot.failsafe import EventLimiter, LinkWatch, check_target
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.sim_port import REPIN_AFTER_S, SimPort
from rlpilot.link import codec
from rlpilot.link.codec import Decoder, Encoder
from rlpilot.link.endpoint import UdpEndpoint
from rlpilot.link.messages import ServoOutputRaw, pitch_to_quaternion
from rlpilot.link.pwm import PwmMap
from rlpilot.link.signing import Signing, passphrase_key
from rlpilot.sim.aircraft import default_config
from rlpilot.sim.plant import Plant
from rlpilot.sitl.loop import Simulator

KEY = passphrase_key("hardening")


# ------------------------------------------------------------------ 1. bounded work
@pytest.mark.parametrize("blob", [b"\xfe" * 65507, b"\xfd" * 65507, b"\xfd\x00\x00" * 21835,
                                  bytes(np.random.default_rng(3).integers(0, 256, 65507, dtype=np.uint8))])
def test_a_64k_garbage_datagram_costs_a_bounded_number_of_candidates(blob):
    """The old parser retried a full decode at every byte that could start a frame (65k
    tries for 0xFE bytes); now at most MAX_BAD candidates are checked, the rest dropped."""
    for dec in (Decoder(), Decoder(KEY), Decoder(v1=False, max_frames=4)):
        assert dec.decode(blob) == []
        c = dec.counters
        tried = c.bad_crc + c.truncated + c.unknown + c.mavlink1
        assert tried <= codec.MAX_BAD + 1 + dec.max_frames, c
        assert c.bad_datagrams == 1


def test_a_datagram_packed_with_valid_targets_is_cut_at_the_frame_cap():
    """~1,300 valid targets in one datagram used to be acted on one by one (136 ms)."""
    one = Encoder(255, 190).set_attitude_target(pitch_to_quaternion(math.radians(25)))
    packed = one * (65000 // len(one))
    dec = Decoder(max_frames=32)
    msgs = dec.decode(packed)
    assert len(msgs) == 32 and dec.counters.excess == 1


def test_frames_after_garbage_still_decode_but_only_a_few_bad_candidates_are_tried():
    good = Encoder(1, 25).attitude(40, 0.01, 0.0)
    dec = Decoder()
    (m,) = dec.decode(b"junk" + good)
    assert m.time_boot_ms == 40
    # more failed candidates than MAX_BAD before it: the good frame is dropped with the rest
    bad = bytearray(good)
    bad[14] ^= 0x55
    assert dec.decode(bytes(bad) * (codec.MAX_BAD + 2) + good) == []
    assert dec.counters.excess >= 1


def test_encoder_and_reference_decoder_agree_on_every_contract_message():
    from pymavlink.dialects.v20 import common as mavlink2

    ref = mavlink2.MAVLink(None)
    enc = Encoder(1, 1, Signing(KEY), 3)
    ref.signing.secret_key = KEY
    for buf, name in [(enc.heartbeat(1, 0, 128, 5, 4), "HEARTBEAT"), (enc.attitude(20, 0.1, -0.2), "ATTITUDE"),
                      (enc.servo_output_raw(20000, 1600, 1200), "SERVO_OUTPUT_RAW"),
                      (enc.attitude_target(20, pitch_to_quaternion(0.1)), "ATTITUDE_TARGET"),
                      (enc.set_attitude_target(pitch_to_quaternion(0.1)), "SET_ATTITUDE_TARGET"),
                      (enc.statustext("hello", "warning"), "STATUSTEXT"), (enc.command_ack(176, 3), "COMMAND_ACK"),
                      (enc.command_long(176, (1.0, 15.0)), "COMMAND_LONG")]:
        m = ref.decode(bytearray(buf))
        assert m.get_type() == name and ref.signing.badsig_count == 0
    assert ref.signing.goodsig_count == 8


# ------------------------------------------------------------------ 2. who may speak
def test_frames_claiming_our_own_ids_or_mavlink1_are_dropped_on_the_sim_link():
    from pymavlink.dialects.v10 import common as mavlink1

    dec = Decoder(v1=False, own=(1, 1))
    assert dec.decode(Encoder(1, 1).attitude(0, 0.5, 0.0)) == [] and dec.counters.spoofed == 1

    class Sink:
        def write(self, data):
            pass

    v1 = mavlink1.MAVLink(Sink(), 1, 25).attitude_encode(0, 0, 0.5, 0, 0, 0, 0).pack(mavlink1.MAVLink(Sink(), 1, 25))
    assert dec.decode(bytes(v1)) == [] and dec.counters.mavlink1 == 1
    assert len(dec.decode(Encoder(1, 25).attitude(0, 0.5, 0.0))) == 1


def test_sim_port_pins_the_first_simulator_and_repins_only_after_silence():
    ep = UdpEndpoint("udpin:127.0.0.1:0")
    try:
        port = SimPort(ep, None)
        a, b = ("127.0.0.1", 40001), ("127.0.0.1", 40002)
        assert port.admits(a, 0.0)
        port.heard(a, 0.0)
        assert port.admits(a, 0.1) and not port.admits(b, 0.1) and port.foreign == 1
        assert not port.admits(b, REPIN_AFTER_S)  # 2 s of silence exactly: still pinned
        assert port.admits(b, REPIN_AFTER_S + 0.01)
        port.heard(b, REPIN_AFTER_S + 0.01)
        assert port.pinned == b and port.repins == 1 and not port.admits(a, REPIN_AFTER_S + 0.02)
    finally:
        ep.close()
    out = UdpEndpoint("udpout:127.0.0.1:40003")
    try:
        fixed = SimPort(out, None)
        assert not fixed.admits(("127.0.0.1", 40004), 1e6) and fixed.admits(("127.0.0.1", 40003), 1e6)
    finally:
        out.close()


# ------------------------------------------------------------------ 3. replay across links
def test_a_signed_frame_accepted_on_one_link_is_a_replay_on_another():
    signing = Signing(KEY)  # the process's: shared by its two GCS decoders
    link_a, link_b = Decoder(signing), Decoder(signing)
    frame = Encoder(255, 190, KEY).set_attitude_target(pitch_to_quaternion(0.07))
    assert len(link_a.decode(frame)) == 1
    assert link_b.decode(frame) == [] and link_b.counters.replayed == 1
    # per-socket state (the old design) would have taken it:
    assert len(Decoder(KEY).decode(frame)) == 1


def test_one_signing_clock_for_all_links_never_repeats_a_timestamp():
    s = Signing(KEY)
    encs = [Encoder(1, 1, s, i) for i in range(3)]
    stamps = [int.from_bytes(e.heartbeat(1, 0)[-12:-6], "little") for _ in range(50) for e in encs]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))


def fake_autopilot(ap, sim_ep, enc, dec, stop, answer) -> None:
    """A hand-driven autopilot: HEARTBEAT to the sitl, then ``answer(m, addr)`` for each
    ATTITUDE it sends (the model announcement rides along, ignored) until ``stop``."""
    ap.sendto(enc.heartbeat(1, 0), sim_ep.local)
    while not stop.is_set():
        try:
            data, addr = ap.recvfrom(65536)
        except OSError:
            continue
        for m in dec.decode(data):
            if type(m).__name__ == "Attitude":
                answer(m, addr)


def test_free_running_sitl_flies_only_fresh_replies_to_its_own_frames():
    """A fake autopilot answers each frame, and also sends a reply for an older frame and
    one for a frame never sent, both with full nose-down elevator: never flown."""
    sim_ep = UdpEndpoint("udpin:127.0.0.1:0")
    ap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ap.bind(("127.0.0.1", 0))
    ap.settimeout(0.2)
    enc, dec = Encoder(1, 1), Decoder()
    stop = threading.Event()

    seen = []

    def answer(m, addr):
        echo = m.time_boot_ms * 1000
        ap.sendto(enc.servo_output_raw(echo, 1500), addr)
        if seen:
            ap.sendto(enc.servo_output_raw(seen[0], 1900), addr)       # an old frame again
        ap.sendto(enc.servo_output_raw(echo + 7000, 1900), addr)       # never sent
        seen.append(echo)

    t = threading.Thread(target=fake_autopilot, args=(ap, sim_ep, enc, dec, stop, answer), daemon=True)
    t.start()
    try:
        cfg = default_config()
        plant = Plant(cfg)
        plant.reset(0.0)
        sim = Simulator(plant, sim_ep, pwm=PwmMap.from_actuator(cfg.actuator), lockstep=False,
                        status_period_s=100.0)
        cmds = []
        sim.frame_sinks.append(lambda f: cmds.append(f.elevator_cmd_rad))
        st = sim.run(25)
    finally:
        stop.set()
        t.join(2)
        ap.close()
        sim_ep.close()
    assert st.frames == 25 and st.stale >= 20
    assert max(abs(c) for c in cmds[1:]) < math.radians(1.0)  # 1500 µs = 0°; 1900 = +15° never flown


# ------------------------------------------------------------------ 4. one source of truth
def test_limits_come_from_the_aircraft_and_flags_only_tighten():
    cfg = default_config()
    lim = ElevatorLimits.from_config(cfg)
    assert lim.degrees() == pytest.approx((cfg.actuator.limit_deg, cfg.actuator.rate_limit_deg_s, cfg.timing.dt_s))
    t = lim.tightened(5.0, 30.0)
    assert t.degrees() == pytest.approx((5.0, 30.0, 0.02))
    for bad in (20.0, 0.0, -3.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="expected an elevator limit in"):
            lim.tightened(bad)
    with pytest.raises(ValueError, match="rate limit in"):
        lim.tightened(None, 61.0)


def test_the_pwm_map_is_the_servos_calibration_not_the_authority_limit():
    cfg = default_config()
    pwm = PwmMap.from_actuator(cfg.actuator)
    assert (pwm.min_us, pwm.trim_us, pwm.max_us, pwm.limit_deg) == (1100, 1500, 1900, 15.0)
    # 5° of authority still maps 5° to 1633 µs, as the simulator reads it
    assert pwm.to_pwm(math.radians(5.0)) == 1633
    assert math.degrees(pwm.to_rad(1633)[0]) == pytest.approx(5.0, abs=0.02)


def test_check_target_clamps_to_an_asymmetric_range():
    rng = (math.radians(-8.0), math.radians(6.0))
    d = check_target(pitch_to_quaternion(math.radians(7.0)), 71, rng)
    assert d.accepted and d.clamped and math.degrees(d.pitch_rad) == pytest.approx(6.0)
    d = check_target(pitch_to_quaternion(math.radians(-9.0)), 71, rng)
    assert d.clamped and math.degrees(d.pitch_rad) == pytest.approx(-8.0)


# ------------------------------------------------------------------ 5. announcements, timeouts
def test_event_limiter_holds_back_a_flood_and_counts_it():
    lim = EventLimiter(burst=3, per_s=1.0)
    got = [lim.allow("flap", 0.0 + i * 1e-3) for i in range(100)]
    assert sum(ok for ok, _ in got) == 3
    ok, held = lim.allow("flap", 1.2)
    assert ok and held == 97
    assert lim.allow("other", 0.0) == (True, 0)  # per kind


@pytest.mark.parametrize("gcs, att, match", [(5.0, 0.0001, "attitude timeout"), (5.0, math.nan, "attitude"),
                                             (0.2, 0.5, "GCS timeout"), (math.inf, 0.5, "GCS timeout")])
def test_failsafe_timeouts_that_would_flap_are_refused(gcs, att, match):
    with pytest.raises(ValueError, match=match):
        LinkWatch(gcs, att)


def test_a_process_checks_its_output_paths_before_it_flies(tmp_path):
    from rlpilot import cli
    from rlpilot.errors import CliError
    from rlpilot.process import LinkProcess

    for argv, match in ((["--stats", str(tmp_path / "no" / "dir.json")], "existing directory"),
                        (["--stats", str(tmp_path)], "name a file"),
                        (["--trace", str(tmp_path / "missing" / "t.npz")], "existing directory")):
        args = cli.build_parser("sitl").parse_args(["sitl", *argv])
        with pytest.raises(CliError, match=match):
            LinkProcess(args, "sitl", ("t_s",)).prepare()
    ok = cli.build_parser("sitl").parse_args(["sitl", "--stats", str(tmp_path / "s.json")])
    LinkProcess(ok, "sitl", ("t_s",)).prepare()
    assert not (tmp_path / "s.json").exists()  # checked, not left behind


def test_servo_output_echo_of_the_contract_round_trips():
    (m,) = Decoder().decode(Encoder(1, 1).servo_output_raw(5_000_000_000, 1623, 1200))
    assert type(m) is ServoOutputRaw and m.time_usec == 5_000_000_000 % 2**32 and m.servo3_raw == 1200


def test_the_lockstep_spin_backs_off_when_it_does_not_pay():
    from rlpilot.link.endpoint import Spinner

    ep = UdpEndpoint("udpin:127.0.0.1:0")
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sp = Spinner(0.0005)
        assert sp.recv(ep) is None and sp.skip == 2          # an empty spin: the next two do not spin
        assert sp.recv(ep) is None and sp.recv(ep) is None and sp.skip == 0
        assert sp.recv(ep) is None and sp.skip == 4          # and again: twice as long
        tx.sendto(b"x", ep.local)
        for _ in range(4):
            got = sp.recv(ep)
            if got is not None:
                break
        assert got is not None and got[0] == b"x"
        tx.sendto(b"y", ep.local)
        sp.skip = 0
        assert sp.recv(ep) is not None and sp.misses == 0    # a spin that catches its datagram resets it
        assert Spinner(0.0).recv(ep) is None                 # no budget: never spins
    finally:
        tx.close()
        ep.close()


# ------------------------------------------------------------------ 7. bad signatures cost the budget
def test_a_datagram_of_wrongly_signed_frames_is_cut_at_the_bad_frame_budget():
    """32 frames with a valid CRC and a wrong signature in one datagram: each cost a SHA-256
    before (0.61 ms a datagram in the review). Now a frame refused by signing is a failed
    candidate: at most MAX_BAD + 1 signatures are checked, the rest is dropped unread, and
    the real ground station's signed frame still gets through."""
    signing = Signing(KEY)
    dec = Decoder(signing, max_frames=32)
    forger = Encoder(255, 190, passphrase_key("not the key"))
    forger.signing.timestamp += 100_000_000  # 1000 s ahead: none is refused as a replay
    blob = b"".join(forger.set_attitude_target(pitch_to_quaternion(0.01 * k)) for k in range(32))
    assert dec.decode(blob) == []
    c = dec.counters
    assert signing.hashes <= codec.MAX_BAD + 1 and c.bad_signature == signing.hashes
    assert c.excess == 1 and c.bad_datagrams == 1
    unsigned = Encoder(255, 190).heartbeat(6, 8) * 32  # unsigned frames: no signature to check at all
    assert dec.decode(unsigned) == [] and c.unsigned <= codec.MAX_BAD + 1 and c.excess == 2
    before = signing.hashes
    (m,) = dec.decode(Encoder(255, 190, KEY).set_attitude_target(pitch_to_quaternion(0.05)))
    assert m.signed and signing.hashes == before + 1
    # a captured genuine frame replayed 32 times: refused on its timestamp, before any SHA-256
    real = Encoder(255, 190, signing).heartbeat(6, 8)
    assert len(dec.decode(real)) == 1
    before = signing.hashes
    assert dec.decode(real * 32) == [] and signing.hashes == before and c.replayed <= codec.MAX_BAD + 1


def test_a_forged_heartbeat_pins_a_free_running_udpin_sitl_to_a_bystander_for_2_s_at_most():
    """One HEARTBEAT forged with the autopilot's ids from a bystander's port: the sitl
    streams to it only while it was heard within 2 s, not for good (150 frames = 3 s)."""
    sim_ep = UdpEndpoint("udpin:127.0.0.1:0")
    bystander = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    bystander.bind(("127.0.0.1", 0))
    bystander.settimeout(0.05)
    try:
        bystander.sendto(Encoder(1, 1).heartbeat(1, 0), sim_ep.local)
        cfg = default_config()
        plant = Plant(cfg)
        plant.reset(0.0)
        sim = Simulator(plant, sim_ep, pwm=PwmMap.from_actuator(cfg.actuator), lockstep=False,
                        status_period_s=100.0)
        got, stop = [0], threading.Event()

        def count():
            while not stop.is_set():
                try:
                    bystander.recvfrom(65536)
                    got[0] += 1
                except OSError:
                    pass

        t = threading.Thread(target=count, daemon=True)
        t.start()
        sim.run(150)
        stop.set()
        t.join(2)
    finally:
        bystander.close()
        sim_ep.close()
    assert 0 < got[0] <= 2.0 / 0.02 + 5, got[0]   # 2 s of frames, not the run's 150


def test_a_signed_lockstep_sitl_recovers_a_lost_reply_its_resend_is_no_replay():
    """The first reply is lost: the sitl resends frame 0. Signed, the same bytes again
    would be a replay and the run would stall; the resend is encoded afresh."""
    key = passphrase_key("pair")
    sim_ep = UdpEndpoint("udpin:127.0.0.1:0")
    ap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ap.bind(("127.0.0.1", 0))
    ap.settimeout(0.2)
    enc, dec = Encoder(1, 1, Signing.of(key)), Decoder(Signing.of(key))
    stop, dropped = threading.Event(), [0]

    def answer(m, addr):
        if dropped[0] == 0:   # the first frame's reply is lost
            dropped[0] += 1
            return
        ap.sendto(enc.servo_output_raw(m.time_boot_ms * 1000, 1500), addr)

    t = threading.Thread(target=fake_autopilot, args=(ap, sim_ep, enc, dec, stop, answer), daemon=True)
    t.start()
    try:
        cfg = default_config()
        plant = Plant(cfg)
        plant.reset(0.0)
        sim = Simulator(plant, sim_ep, key=key, pwm=PwmMap.from_actuator(cfg.actuator), lockstep=True,
                        status_period_s=100.0, stall_timeout_s=3.0)
        st = sim.run(10)
    finally:
        stop.set()
        t.join(2)
        ap.close()
        sim_ep.close()
    assert st.frames == 10 and st.resent >= 1 and dec.counters.replayed == 0
