"""``rlpilot autopilot``: the flight computer as a process, talking MAVLink 2 over UDP.

Simulator link (``--sim``, default ``udpin:127.0.0.1:14560``): every ATTITUDE is answered
with exactly one SERVO_OUTPUT_RAW carrying the frame echo and the elevator PWM. The
decision is the same code as training: :class:`~rlpilot.autopilot.controllers.FlightComputer`
(controller behind :class:`~rlpilot.autopilot.limits.ElevatorLimits`), the policy's
observations built by :mod:`rlpilot.autopilot.observation`. A repeated frame gets the
cached answer without advancing any state; a frame time that goes backwards resets the
controllers (the simulator restarted).

Ground stations (``--gcs``, may repeat, default ``udpout:127.0.0.1:14550``): HEARTBEAT at
1 Hz, ATTITUDE / SERVO_OUTPUT_RAW / ATTITUDE_TARGET at 10 Hz (wall clock), STATUSTEXT
for every event; SET_ATTITUDE_TARGET sets the pitch target (clamped to the envelope or
refused, and answered at once with ATTITUDE_TARGET). Failsafes are in
:mod:`rlpilot.autopilot.failsafe`. The wire contract: ``rlpilot/link/README.md``.

One thread, one ``poll`` loop; the simulator socket is always drained before the GCS
sockets, and a GCS socket is read at most ``GCS_BATCH`` datagrams at a time, so no
amount of GCS traffic can hold a control frame back for long.
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import math
import select
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from rlpilot import viz
from rlpilot.autopilot.controllers import CLASSICAL, Controller, FlightComputer, Measurement, make_controller
from rlpilot.autopilot.failsafe import (GCS_LOST, Event, GuardedFlightComputer,
                                        LinkWatch, check_target)
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.link import codec
from rlpilot.link.codec import (Attitude, CommandLong, Decoder, Encoder, Heartbeat, LinkError, PwmMap,
                                PwmQuantizer, SetAttitudeTarget, pitch_to_quaternion)
from rlpilot.link.endpoint import UdpEndpoint, parse_url
from rlpilot.link.trace import TraceWriter, check_trace_path

log = logging.getLogger("rlpilot.autopilot")

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_POLICY = REPO_ROOT / "policies" / "ddpg.pt"
DEFAULT_SIM_URL = "udpin:127.0.0.1:14560"
DEFAULT_GCS_URL = "udpout:127.0.0.1:14550"

HEARTBEAT_PERIOD_S = 1.0
STREAM_PERIOD_S = 0.1
TICK_S = 0.02            # housekeeping (failsafes, streams) granularity
SIM_BATCH = 256          # datagrams read from the sim socket per wake-up
GCS_BATCH = 16           # ... and from each GCS socket
LATENCY_RING = 1 << 17

TRACE_COLUMNS = ("t_s", "theta_rad", "q_rad_s", "theta_goal_rad", "elevator_cmd_rad", "pwm_us",
                 "policy_raw", "latency_ms", "fallback")


@dataclass(frozen=True)
class ServiceConfig:
    """Autopilot settings (SI inside; the CLI converts degrees)."""

    pitch_limit_rad: float = math.radians(10.0)
    gcs_timeout_s: float = 5.0
    attitude_timeout_s: float = 0.5
    pwm: PwmMap = PwmMap()
    pwm_error_feedback: bool = True
    key: bytes | None = None


@dataclass(slots=True)
class ApFrame:
    """What the autopilot decided in one frame (the one place per-frame values live)."""

    t_s: float
    theta_rad: float
    q_rad_s: float
    theta_goal_rad: float
    elevator_cmd_rad: float
    pwm_us: int
    policy_raw: float
    latency_ms: float
    mode: str


class _GcsPort:
    __slots__ = ("endpoint", "encoder", "decoder")

    def __init__(self, endpoint: UdpEndpoint, key: bytes | None, link_id: int):
        self.endpoint = endpoint
        self.encoder = Encoder(codec.AUTOPILOT_SYSTEM, codec.AUTOPILOT_COMPONENT, key, link_id)
        self.decoder = Decoder(key, self.encoder)


class AutopilotService:
    """The autopilot process's state and loop (construct, then :meth:`run`)."""

    def __init__(self, computer: GuardedFlightComputer, sim: UdpEndpoint, gcs: list[UdpEndpoint],
                 cfg: ServiceConfig = ServiceConfig(), trim: Callable[[float], float] | None = None):
        self.fc = computer
        self.cfg = cfg
        self.trim = trim or (lambda theta: 0.0)
        self.sim = sim
        self.sim_enc = Encoder(codec.AUTOPILOT_SYSTEM, codec.AUTOPILOT_COMPONENT, cfg.key, 0)
        self.sim_dec = Decoder(cfg.key, self.sim_enc)
        self.gcs = [_GcsPort(ep, cfg.key, i + 1) for i, ep in enumerate(gcs)]
        self.watch = LinkWatch(cfg.gcs_timeout_s, cfg.attitude_timeout_s)
        self.quant = PwmQuantizer(cfg.pwm, cfg.pwm_error_feedback)
        self.goal = 0.0
        self.goal_q = pitch_to_quaternion(0.0)
        # last frame
        self.last_ms: int | None = None
        self.last_addr = None
        self.last_pwm = cfg.pwm.trim_us
        self.last_theta = 0.0
        self.last_q = 0.0
        self.last_cmd = 0.0
        # counters
        self.frames = 0
        self.repeated = 0
        self.restarts = 0
        self.bad_attitude = 0
        self.targets_accepted = 0
        self.targets_clamped = 0
        self.targets_refused = 0
        self.ignored = 0
        self.latency_ns = np.zeros(LATENCY_RING, dtype=np.int64)
        self.latency_n = 0
        # hooks: per-frame sinks (trace, recorder) and event sinks
        self.frame_sinks: list[Callable[[ApFrame], None]] = []
        self.event_sinks: list[Callable[[float, str, str], None]] = []
        self.stop_requested = False
        now = time.monotonic()
        self.next_tick = now
        self.next_heartbeat = now
        self.next_stream = now

    # ------------------------------------------------------------------ hot path
    def _on_sim(self, data: bytes, addr, t0_ns: int) -> None:
        for m in self.sim_dec.decode(data):
            if type(m) is Attitude:
                self._frame(m, addr, t0_ns)
            else:
                self.ignored += 1

    def _frame(self, m: Attitude, addr, t0_ns: int) -> None:
        t_ms = m.time_boot_ms
        last = self.last_ms
        if t_ms == last:  # repeated frame: same answer, no state change
            self.sim.sendto(self.sim_enc.servo_output_raw(t_ms * 1000, self.last_pwm), addr)
            self.repeated += 1
            self.sim.note_peer(addr)
            self._attitude_seen()
            return
        theta, q = m.pitch, m.pitchspeed
        if not (math.isfinite(theta) and math.isfinite(q)):
            self.bad_attitude += 1  # still answer exactly once: hold the last command
            self.sim.sendto(self.sim_enc.servo_output_raw(t_ms * 1000, self.last_pwm), addr)
            return
        new_flight = last is None or t_ms < last
        if new_flight:
            self.fc.reset(self.trim(theta))
            self.quant.reset()
            if last is not None:
                self.restarts += 1
        cmd = self.fc.step(Measurement(theta, q, self.goal))
        pwm = self.quant(cmd)
        self.sim.sendto(self.sim_enc.servo_output_raw(t_ms * 1000, pwm), addr)
        lat = time.perf_counter_ns() - t0_ns
        # ---- bookkeeping after the answer is on its way
        self.latency_ns[self.latency_n & (LATENCY_RING - 1)] = lat
        self.latency_n += 1
        self.frames += 1
        self.last_ms, self.last_addr, self.last_pwm = t_ms, addr, pwm
        self.last_theta, self.last_q, self.last_cmd = theta, q, cmd
        self.sim.note_peer(addr)
        if new_flight:
            if last is not None:
                self._event(Event("sim_restart", f"sim restarted (t {last}->{t_ms} ms): reset", "notice"))
        self._attitude_seen()
        fc = self.fc
        if fc.pending_event is not None:
            ev, fc.pending_event = fc.pending_event, None
            self._event(ev)
        if self.frame_sinks:  # trace, Rerun recorder (rlpilot.viz: buffered, never waits)
            f = ApFrame(t_ms * 1e-3, theta, q, self.goal, cmd, pwm, fc.last_raw, lat * 1e-6, fc.mode)
            for sink in self.frame_sinks:
                sink(f)

    def _attitude_seen(self) -> None:
        w = self.watch
        if w.attitude_lost:
            for ev in w.attitude(time.monotonic()):
                self._event(ev)
        else:
            w.last_attitude = time.monotonic()

    # ------------------------------------------------------------------ GCS side
    def _on_gcs(self, port: _GcsPort, data: bytes, addr) -> None:
        msgs = port.decoder.decode(data)
        if not msgs:
            return
        now = time.monotonic()
        port.endpoint.note_peer(addr, now)
        for m in msgs:
            tm = type(m)
            if tm is Heartbeat:
                if m.type == codec.MAV_TYPE_GCS:
                    for ev in self.watch.gcs_heartbeat(now):
                        self._event(ev)
            elif tm is SetAttitudeTarget:
                if m.target_system in (0, codec.AUTOPILOT_SYSTEM) and \
                        m.target_component in (0, codec.AUTOPILOT_COMPONENT):
                    self._set_target(port, m, addr)
                else:
                    self.ignored += 1
            elif tm is CommandLong:
                if m.target_system in (0, codec.AUTOPILOT_SYSTEM) and \
                        m.target_component in (0, codec.AUTOPILOT_COMPONENT):
                    port.endpoint.sendto(port.encoder.command_ack(
                        m.command, codec.MAV_RESULT_UNSUPPORTED, m.src_system, m.src_component), addr)
                else:
                    self.ignored += 1
            else:
                self.ignored += 1

    def _set_target(self, port: _GcsPort, m: SetAttitudeTarget, addr) -> None:
        d = check_target(m.q, m.type_mask, self.cfg.pitch_limit_rad, codec.IGNORE_ATTITUDE)
        if not d.accepted:
            self.targets_refused += 1
            self._event(Event("target_refused", f"target refused: {d.reason}", "warning"))
            return
        self.targets_accepted += 1
        self.goal = d.pitch_rad
        self.goal_q = pitch_to_quaternion(d.pitch_rad)
        port.endpoint.sendto(port.encoder.attitude_target(self.last_ms or 0, self.goal_q), addr)
        if d.clamped:
            self.targets_clamped += 1
            self._event(Event("target_clamped", f"target {math.degrees(d.requested_rad):.2f} clamped to "
                                                f"{math.degrees(d.pitch_rad):.2f} deg", "warning"))
        else:
            log.info("pitch target %.2f deg from %s:%d (sys %d)", math.degrees(d.pitch_rad), addr[0],
                     addr[1], m.src_system)
            self._note(f"pitch target {math.degrees(d.pitch_rad):.2f} deg", "info")

    def _event(self, ev: Event) -> None:
        level = {"critical": logging.WARNING, "warning": logging.WARNING, "error": logging.ERROR}.get(
            ev.severity, logging.INFO)
        log.log(level, "%s", ev.text)
        now = time.monotonic()
        for p in self.gcs:
            p.endpoint.send_all(p.encoder.statustext(ev.text, ev.severity), now)
        self._note(ev.text, ev.severity)

    def _note(self, text: str, severity: str) -> None:
        """To the event sinks only (the Rerun recorder), at the last frame's time."""
        t_s = (self.last_ms or 0) * 1e-3
        for sink in self.event_sinks:
            sink(t_s, text, severity)

    # ------------------------------------------------------------------ housekeeping
    def _housekeeping(self, now: float) -> None:
        for ev in self.watch.update(now):
            if ev.kind == GCS_LOST:
                self.goal = 0.0
                self.goal_q = pitch_to_quaternion(0.0)
            self._event(ev)
        if now >= self.next_heartbeat:
            self.next_heartbeat = max(self.next_heartbeat + HEARTBEAT_PERIOD_S, now)
            self._send_heartbeats(now)
        if now >= self.next_stream:
            self.next_stream = max(self.next_stream + STREAM_PERIOD_S, now)
            self._send_streams(now)

    def system_status(self) -> int:
        if self.watch.critical:
            return codec.MAV_STATE_CRITICAL
        if self.last_ms is None:
            return codec.MAV_STATE_STANDBY
        return codec.MAV_STATE_ACTIVE

    def _send_heartbeats(self, now: float) -> None:
        status = self.system_status()
        mode = (codec.MAV_MODE_FLAG_SAFETY_ARMED | codec.MAV_MODE_FLAG_STABILIZE_ENABLED
                | codec.MAV_MODE_FLAG_GUIDED_ENABLED)
        for p in self.gcs:
            p.endpoint.send_all(p.encoder.heartbeat(codec.MAV_TYPE_FIXED_WING, codec.MAV_AUTOPILOT_GENERIC,
                                                    mode, 0, status), now)
        self.sim.send_all(self.sim_enc.heartbeat(codec.MAV_TYPE_FIXED_WING, codec.MAV_AUTOPILOT_GENERIC,
                                                 mode, 0, status), now)

    def _send_streams(self, now: float) -> None:
        t_ms = self.last_ms or 0
        for p in self.gcs:
            ep, enc = p.endpoint, p.encoder
            if self.last_ms is not None:
                ep.send_all(enc.attitude(t_ms, self.last_theta, self.last_q), now)
                ep.send_all(enc.servo_output_raw(t_ms * 1000, self.last_pwm), now)
            ep.send_all(enc.attitude_target(t_ms, self.goal_q), now)

    # ------------------------------------------------------------------ loop
    def run(self, run_time_s: float | None = None) -> None:
        poller = select.poll()
        sim_fd = self.sim.fileno()
        poller.register(sim_fd, select.POLLIN)
        for p in self.gcs:
            poller.register(p.endpoint.fileno(), select.POLLIN)
        end = None if run_time_s is None else time.monotonic() + run_time_s
        sim_recv = self.sim.recv_nowait
        gc.collect()
        gc.freeze()  # keep full collections away from the hot path
        while not self.stop_requested:
            now = time.monotonic()
            if now >= self.next_tick:
                self.next_tick = now + TICK_S
                self._housekeeping(now)
                if end is not None and now >= end:
                    break
            timeout_ms = max(0, int(math.ceil((self.next_tick - time.monotonic()) * 1000.0)))
            ready = poller.poll(timeout_ms)
            if not ready:
                continue
            self._drain_sim(sim_recv)
            for p in self.gcs:
                recv = p.endpoint.recv_nowait
                for _ in range(GCS_BATCH):
                    got = recv()
                    if got is None:
                        break
                    self._on_gcs(p, got[0], got[1])
                    self._drain_sim(sim_recv)  # a frame that arrived meanwhile goes first

    def _drain_sim(self, sim_recv) -> None:
        for _ in range(SIM_BATCH):
            got = sim_recv()
            if got is None:
                return
            self._on_sim(got[0], got[1], time.perf_counter_ns())

    # ------------------------------------------------------------------ reporting
    def latency_ms(self) -> np.ndarray:
        n = min(self.latency_n, LATENCY_RING)
        return self.latency_ns[:n] * 1e-6

    def stats(self) -> dict:
        lat = self.latency_ms()
        pct = (lambda p: float(np.percentile(lat, p)) if lat.size else None)
        return {
            "frames": self.frames, "repeated": self.repeated, "restarts": self.restarts,
            "bad_attitude": self.bad_attitude, "mode": self.fc.mode,
            "controller": self.fc.controller_name, "fault": self.fc.fault_reason,
            "targets_accepted": self.targets_accepted, "targets_clamped": self.targets_clamped,
            "targets_refused": self.targets_refused, "ignored": self.ignored,
            "theta_goal_deg": math.degrees(self.goal),
            "gcs_lost": self.watch.gcs_lost, "attitude_lost": self.watch.attitude_lost,
            "latency_p50_ms": pct(50), "latency_p99_ms": pct(99), "latency_max_ms": pct(100),
            "rx_sim": self.sim_dec.counters.as_dict(),
            "rx_gcs": [p.decoder.counters.as_dict() for p in self.gcs],
            "tx_errors": self.sim.tx_errors + sum(p.endpoint.tx_errors for p in self.gcs),
        }

    def close(self) -> None:
        self.sim.close()
        for p in self.gcs:
            p.endpoint.close()


def limit_blas_threads(n: int = 1) -> int:
    """Pin the BLAS numpy loaded (OpenBLAS) to ``n`` threads; returns how many libraries
    were set.

    The policy's 256-wide matrix-vector products are above OpenBLAS's threading
    threshold, and its worker threads spin-wait: on a small machine they fight the
    simulator process for the cores and the decision latency's tail grows by
    milliseconds. One frame's forward pass is ~10 µs on one thread.
    """
    import ctypes

    try:
        with open("/proc/self/maps", encoding="utf-8") as f:
            libs = sorted({line.split()[-1] for line in f if "openblas" in line.lower() and "/" in line})
    except OSError:  # not Linux
        return 0
    done = 0
    for lib in libs:
        try:
            dll = ctypes.CDLL(lib)
        except OSError:
            continue
        for sym in ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                    "openblas_set_num_threads64_", "openblas_set_num_threads"):
            fn = getattr(dll, sym, None)
            if fn is not None:
                fn(ctypes.c_int(n))
                done += 1
                break
    return done


# ====================================================================== CLI
def configure_parser(p: argparse.ArgumentParser) -> None:
    what = p.add_mutually_exclusive_group()
    what.add_argument("--policy", metavar="PATH",
                      help="policy file to fly (default: the shipped policies/ddpg.pt)")
    what.add_argument("--controller", choices=CLASSICAL, help="fly a classical controller instead of a policy")
    p.add_argument("--sim", default=DEFAULT_SIM_URL, metavar="URL",
                   help=f"simulator link (default {DEFAULT_SIM_URL})")
    p.add_argument("--gcs", action="append", metavar="URL",
                   help=f"ground-station link, may repeat (default {DEFAULT_GCS_URL})")
    p.add_argument("--pitch-limit-deg", type=float, default=10.0, metavar="L",
                   help="pitch-target envelope ±L deg: targets beyond are clamped (default 10)")
    p.add_argument("--elevator-limit-deg", type=float, default=15.0, metavar="D",
                   help="elevator command saturation ±D deg (default 15)")
    p.add_argument("--elevator-rate-limit-deg-s", type=float, default=60.0, metavar="R",
                   help="elevator command rate limit (default 60 deg/s)")
    p.add_argument("--gcs-timeout-s", type=float, default=5.0, metavar="T",
                   help="GCS-loss failsafe after T s without a GCS heartbeat (default 5)")
    p.add_argument("--attitude-timeout-s", type=float, default=0.5, metavar="T",
                   help="attitude-loss failsafe after T s without ATTITUDE (default 0.5)")
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing on every link: passphrase on the file's first line")
    p.add_argument("--pwm-min", type=int, default=1100, help="elevator PWM at -limit (default 1100)")
    p.add_argument("--pwm-trim", type=int, default=1500, help="elevator PWM at 0 deg (default 1500)")
    p.add_argument("--pwm-max", type=int, default=1900, help="elevator PWM at +limit (default 1900)")
    p.add_argument("--pwm-reversed", action="store_true", help="reverse the elevator PWM direction")
    p.add_argument("--no-pwm-dither", action="store_true",
                   help="round PWM plainly instead of with error feedback")
    p.add_argument("--trace", metavar="PATH", help="write a per-frame trace (.csv or .npz) at exit")
    p.add_argument("--stats", metavar="PATH", help="write counters and latency figures (JSON) at exit")
    p.add_argument("--run-time-s", type=float, default=None, metavar="S",
                   help="exit after S seconds of wall time (default: run until interrupted)")
    viz.add_rerun_arguments(p)
    p.epilog = ("With a --rerun-* flag every decision goes to Rerun (autopilot/theta_goal_deg, "
                "autopilot/elevator_cmd_deg, autopilot/policy_raw, autopilot/decision_latency_ms, "
                "autopilot/mode) and every failsafe / STATUSTEXT / target to events/autopilot, on "
                "the sim_time timeline; give the sitl the same --recording-id for one recording.")


def _cli_error(msg: str):
    from rlpilot.errors import CliError

    return CliError(msg)


def build_controllers(args: argparse.Namespace, limits: ElevatorLimits) -> tuple[Controller, str]:
    """The primary controller and a one-line description of what flies."""
    from rlpilot.autopilot.policy_file import PolicyFileError

    if args.controller:
        return make_controller(args.controller), args.controller
    path = Path(args.policy) if args.policy else DEFAULT_POLICY
    if not args.policy and not path.is_file():
        raise _cli_error(f"expected the shipped policy at {path}, got no file "
                         f"(train one, or fly --policy PATH or --controller lqr)")
    try:
        ctrl = make_controller(path)
    except PolicyFileError as exc:
        raise _cli_error(str(exc)) from None
    return ctrl, f"policy {path}"


def main(args: argparse.Namespace) -> int:
    try:
        key = codec.load_signing_key(args.signing_key) if args.signing_key else None
        sim_url = parse_url(args.sim)
        gcs_urls = [parse_url(u) for u in (args.gcs or [DEFAULT_GCS_URL])]
        pwm = PwmMap(args.pwm_min, args.pwm_trim, args.pwm_max, args.elevator_limit_deg, args.pwm_reversed)
        limits = ElevatorLimits.from_degrees(args.elevator_limit_deg, args.elevator_rate_limit_deg_s)
        if not (args.pitch_limit_deg > 0 and math.isfinite(args.pitch_limit_deg)):
            raise ValueError(f"expected --pitch-limit-deg > 0, got {args.pitch_limit_deg!r}")
        if args.trace:
            check_trace_path(args.trace)
        if args.rerun_save:
            viz.check_save_path(args.rerun_save)
        cfg = ServiceConfig(math.radians(args.pitch_limit_deg), args.gcs_timeout_s, args.attitude_timeout_s,
                            pwm, not args.no_pwm_dither, key)
        watch_check = LinkWatch(cfg.gcs_timeout_s, cfg.attitude_timeout_s)  # validates timeouts
        del watch_check
    except (LinkError, ValueError) as exc:
        raise _cli_error(str(exc)) from None

    primary, what = build_controllers(args, limits)
    fallback = make_controller("lqr")
    from rlpilot.sim.dynamics import PlantParams, trim_elevator

    params = PlantParams.from_config()
    computer = GuardedFlightComputer(FlightComputer(primary, limits), FlightComputer(fallback, limits))

    endpoints: list[UdpEndpoint] = []
    try:
        sim = UdpEndpoint(sim_url)
        endpoints.append(sim)
        gcs = []
        for u in gcs_urls:
            gcs.append(UdpEndpoint(u))
            endpoints.append(gcs[-1])
    except LinkError as exc:
        for ep in endpoints:
            ep.close()
        raise _cli_error(str(exc)) from None

    limit_blas_threads(1)
    svc = AutopilotService(computer, sim, gcs, cfg, trim=lambda th: float(trim_elevator(th, params)))
    trace = TraceWriter(args.trace, TRACE_COLUMNS) if args.trace else None
    if trace is not None:
        def _trace(f: ApFrame, rows=trace.rows) -> None:
            rows.append((f.t_s, f.theta_rad, f.q_rad_s, f.theta_goal_rad, f.elevator_cmd_rad, f.pwm_us,
                         f.policy_raw, f.latency_ms, 0.0 if f.mode == "primary" else 1.0))
        svc.frame_sinks.append(_trace)
    try:
        rec = viz.open_recording(args, role="autopilot")
    except viz.RecordingError as exc:
        svc.close()
        raise _cli_error(str(exc)) from None
    if rec is not None:
        # policy_raw is the actor's output only while a policy flies (PID/LQR: absent)
        svc.frame_sinks.append(rec.autopilot_frame_sink(
            policy_modes=() if args.controller else ("primary",),
            mode_labels={"primary": f"primary: {what}", "fallback": "fallback: lqr"}))
        svc.event_sinks.append(rec.event_sink())

    def _stop(signum, frame):
        svc.stop_requested = True

    old = {s: signal.signal(s, _stop) for s in (signal.SIGTERM, signal.SIGINT)}
    log.info("autopilot: flying %s (fallback lqr); sim %s; gcs %s%s", what, sim_url,
             ", ".join(str(u) for u in gcs_urls), "; signing on" if key else "")
    if rec is not None:
        rec.log_event(0.0, f"autopilot: flying {what} (fallback lqr)")
    try:
        svc.run(args.run_time_s)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        st = svc.stats()
        log.info("autopilot: done: frames=%d repeated=%d restarts=%d mode=%s latency p50=%s p99=%s ms "
                 "rx_sim_dropped=%d rx_gcs_dropped=%d", st["frames"], st["repeated"], st["restarts"],
                 st["mode"], _fmt(st["latency_p50_ms"]), _fmt(st["latency_p99_ms"]),
                 st["rx_sim"]["dropped"], sum(g["dropped"] for g in st["rx_gcs"]))
        if trace is not None:
            trace.write()
        if args.stats:
            Path(args.stats).write_text(json.dumps(st, indent=1), encoding="utf-8")
        if rec is not None:
            rec.log_event((svc.last_ms or 0) * 1e-3,
                          f"autopilot: done: frames={st['frames']} mode={st['mode']} "
                          f"latency p99={_fmt(st['latency_p99_ms'])} ms")
            rec.close()
        svc.close()
    return 0


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.3f}"
