"""``rlpilot sitl``: the simulator process. It steps :class:`rlpilot.sim.plant.Plant` (the
physics the training env steps) and talks to the autopilot over MAVLink 2 / UDP.

Each control frame k (dt = 0.02 s): send ATTITUDE (``time_boot_ms`` = 20·k, the
measured pitch and pitch rate), get the autopilot's SERVO_OUTPUT_RAW whose ``time_usec``
echoes that frame, turn its ``servo2_raw`` PWM into an elevator command and step the
plant one period with it.

- Lockstep (default): frame k is stepped only with the reply to frame k; while waiting,
  the same ATTITUDE is resent every 0.5 s (and a warning says so). ``--speedup X`` paces
  it to X × real time (0: as fast as the two processes go).
- Free-running (``--no-lockstep``): frames follow the wall clock; each step uses the
  newest reply; with no reply for 0.5 s the elevator goes to trim (warning), and back to
  the autopilot's command when replies return.

The aircraft starts trimmed at ``--initial-pitch-deg`` (q = 0, elevator at trim); gusts
and sensor noise are off unless asked for.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from rlpilot import viz
from rlpilot.link import codec
from rlpilot.link.codec import (Decoder, Encoder, LinkError, PwmMap, ServoOutputRaw)
from rlpilot.link.endpoint import UdpEndpoint, parse_url
from rlpilot.link.trace import TraceWriter, check_trace_path
from rlpilot.sim.aircraft import default_config
from rlpilot.sim.disturbance import GUST_PRESETS, NOISE_PRESETS, NoiseConfig, sensor_noise
from rlpilot.sim.plant import Plant

log = logging.getLogger("rlpilot.sitl")

DEFAULT_AUTOPILOT_URL = "udpout:127.0.0.1:14560"
RESEND_S = 0.5
NO_REPLY_TRIM_S = 0.5
TRACE_COLUMNS = ("t_s", "theta_rad", "q_rad_s", "elevator_rad", "elevator_cmd_rad", "alpha_gust_rad",
                 "theta_meas_rad", "q_meas_rad_s")


@dataclass(slots=True)
class SimFrame:
    """One simulated frame: the state sent (truth and measured) and the command flown."""

    k: int
    t_s: float
    theta_rad: float
    q_rad_s: float
    elevator_rad: float          # servo position at the frame's start
    elevator_cmd_rad: float      # what the servo was commanded during the frame
    alpha_gust_rad: float
    theta_meas_rad: float
    q_meas_rad_s: float


@dataclass
class SitlStats:
    frames: int = 0
    resent: int = 0
    missed: int = 0             # free-running: frames stepped without their own reply
    stale: int = 0              # replies for another frame than the one awaited
    pwm_clamped: int = 0
    trim_holds: int = 0         # free-running: times the elevator went to trim
    wall_s: float = 0.0
    sim_s: float = 0.0
    jitter_ms: list[float] = field(default_factory=list)  # free-running: send time - schedule

    def speedup(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0

    def as_dict(self) -> dict:
        j = np.asarray(self.jitter_ms) if self.jitter_ms else None
        return {
            "frames": self.frames, "resent": self.resent, "missed": self.missed, "stale": self.stale,
            "pwm_clamped": self.pwm_clamped, "trim_holds": self.trim_holds, "wall_s": self.wall_s,
            "sim_s": self.sim_s, "speedup": self.speedup(),
            "jitter_p50_ms": None if j is None else float(np.percentile(j, 50)),
            "jitter_p99_ms": None if j is None else float(np.percentile(j, 99)),
            "jitter_max_ms": None if j is None else float(j.max()),
        }


class StallError(RuntimeError):
    """Lockstep: no reply from the autopilot for longer than the stall timeout."""


class Simulator:
    """The simulator loop; :meth:`run` flies ``n_frames`` frames (None: until stopped)."""

    def __init__(self, plant: Plant, endpoint: UdpEndpoint, *, key: bytes | None = None,
                 noise: NoiseConfig = NoiseConfig(), pwm: PwmMap = PwmMap(), lockstep: bool = True,
                 speedup: float = 0.0, status_period_s: float = 5.0, stall_timeout_s: float | None = None,
                 status: Callable[[str], None] | None = None):
        self.plant = plant
        self.ep = endpoint
        self.enc = Encoder(codec.SIM_SYSTEM, codec.SIM_COMPONENT, key)
        self.dec = Decoder(key, self.enc)
        self.noise = noise
        self.pwm = pwm
        self.lockstep = lockstep
        self.speedup = speedup
        self.status_period_s = status_period_s
        self.stall_timeout_s = stall_timeout_s
        self.status = status or (lambda line: log.info("%s", line))
        self.stats = SitlStats()
        self.frame_sinks: list[Callable[[SimFrame], None]] = []
        self.stop_requested = False
        self.dt = plant.dt
        self._wall0 = 0.0
        self._next_status = 0.0

    # -------------------------------------------------------------- helpers
    def _measure(self) -> tuple[float, float]:
        p = self.plant
        if self.noise.enabled:
            nt, nq = sensor_noise(self.noise, p.rng)
            return p.theta + nt, p.q + nq
        return p.theta, p.q

    def _replies(self, data: bytes):
        for m in self.dec.decode(data):
            if (type(m) is ServoOutputRaw and m.src_system == codec.AUTOPILOT_SYSTEM
                    and m.src_component == codec.AUTOPILOT_COMPONENT):
                yield m

    def _command(self, pwm_us: int) -> float:
        rad, clamped = self.pwm.to_rad(pwm_us)
        if clamped:
            self.stats.pwm_clamped += 1
            if self.stats.pwm_clamped in (1, 10, 100, 1000):
                log.warning("servo2_raw %d outside %d..%d: clamped (%d so far)", pwm_us, self.pwm.min_us,
                            self.pwm.max_us, self.stats.pwm_clamped)
        return rad

    def _fly(self, k: int, cmd: float, theta_m: float, q_m: float) -> None:
        p = self.plant
        if self.frame_sinks:  # trace, Rerun recorder (rlpilot.viz: buffered, never waits)
            f = SimFrame(k, k * self.dt, p.theta, p.q, p.elevator, cmd, p.alpha_gust, theta_m, q_m)
            for sink in self.frame_sinks:
                sink(f)
        p.step(cmd)
        self.stats.frames = k + 1
        self.stats.sim_s = (k + 1) * self.dt

    def _maybe_status(self, now: float) -> None:
        if now >= self._next_status:
            self._next_status = now + self.status_period_s
            self.status(self.status_line(now))

    def status_line(self, now: float | None = None) -> str:
        s = self.stats
        s.wall_s = (time.monotonic() if now is None else now) - self._wall0
        c = self.dec.counters
        return (f"sitl: t={s.sim_s:.1f} s  {s.speedup():.1f}x real time  frames={s.frames}  "
                f"resent={s.resent}  missed={s.missed}  stale={s.stale}  pwm_clamped={s.pwm_clamped}  "
                f"rx_dropped={c.dropped}  theta={math.degrees(self.plant.theta):+.2f} deg")

    # -------------------------------------------------------------- loops
    def run(self, n_frames: int | None = None) -> SitlStats:
        self._wall0 = time.monotonic()
        self._next_status = self._wall0 + self.status_period_s
        try:
            if self.lockstep:
                self._run_lockstep(n_frames)
            else:
                self._run_free(n_frames)
        finally:
            self.stats.wall_s = time.monotonic() - self._wall0
        return self.stats

    def _run_lockstep(self, n_frames: int | None) -> None:
        ep, enc, st, dt = self.ep, self.enc, self.stats, self.dt
        target = ep.target
        send = ep.sendto
        recv_nowait, recv = ep.recv_nowait, ep.recv
        pace = self.speedup > 0
        period = dt / self.speedup if pace else 0.0
        pace0 = self._wall0
        k = 0
        while (n_frames is None or k < n_frames) and not self.stop_requested:
            if target is None:  # udpin: answer whoever talked to us last
                peers = ep.peers()
                if not peers:
                    self._wait_for_peer()
                    continue
                dest = peers[-1]
            else:
                dest = target
            t_ms = k * 20 if dt == 0.02 else int(round(k * dt * 1000))
            echo = (t_ms * 1000) % codec.FRAME_ECHO_MODULO
            theta_m, q_m = self._measure()
            buf = enc.attitude(t_ms, theta_m, q_m)
            send(buf, dest)
            sent_at = time.monotonic()
            waited_since = sent_at
            reply = None
            while reply is None:
                got = recv_nowait()
                if got is None:
                    now = time.monotonic()
                    remaining = sent_at + RESEND_S - now
                    if remaining <= 0:
                        if self.stop_requested:
                            return
                        if self.stall_timeout_s is not None and now - waited_since > self.stall_timeout_s:
                            raise StallError(f"expected a SERVO_OUTPUT_RAW for frame {k} (t={t_ms} ms), "
                                             f"got none for {now - waited_since:.1f} s")
                        st.resent += 1
                        if st.resent <= 3 or st.resent % 20 == 0:
                            log.warning("no reply to frame %d (t=%d ms) for %.1f s: resending ATTITUDE "
                                        "(%d resends so far)", k, t_ms, now - waited_since, st.resent)
                        send(buf, dest)
                        sent_at = now
                        self._maybe_status(now)
                        continue
                    got = recv(remaining)
                    if got is None:
                        continue
                for m in self._replies(got[0]):
                    if m.time_usec == echo:
                        reply = m
                    else:
                        st.stale += 1
            if target is None:
                ep.note_peer(got[1])
            self._fly(k, self._command(reply.servo2_raw), theta_m, q_m)
            k += 1
            now = time.monotonic()
            if pace:
                delay = pace0 + k * period - now
                if delay > 0:
                    time.sleep(delay)
                    now = time.monotonic()
                elif delay < -0.25:  # fell behind (a stall): re-anchor rather than race to catch up
                    pace0 = now - k * period
            if now >= self._next_status:
                self._maybe_status(now)

    def _wait_for_peer(self) -> None:
        got = self.ep.recv(0.5)
        if got is not None and self.dec.decode(got[0]):
            self.ep.note_peer(got[1])

    def _run_free(self, n_frames: int | None) -> None:
        ep, enc, st, dt, p = self.ep, self.enc, self.stats, self.dt, self.plant
        t0 = time.monotonic()
        newest_cmd = p.trim(p.theta)
        last_reply_at = t0
        holding = False
        got_own = False
        awaited_echo = None
        prev_meas = (0.0, 0.0)
        k = 0
        while (n_frames is None or k <= n_frames) and not self.stop_requested:
            deadline = t0 + k * dt
            # collect replies until this frame's deadline
            while True:
                now = time.monotonic()
                remaining = deadline - now
                got = ep.recv(remaining) if remaining > 0 else ep.recv_nowait()
                if got is None:
                    if remaining <= 0:
                        break
                    continue
                for m in self._replies(got[0]):
                    newest_cmd = self._command(m.servo2_raw)
                    last_reply_at = time.monotonic()
                    if m.time_usec == awaited_echo:
                        got_own = True
                    if ep.target is None:
                        ep.note_peer(got[1])
            now = time.monotonic()
            if now - deadline > 0.25:  # the process was held up: re-anchor the clock, don't race
                log.warning("free-running: %.2f s behind the wall clock at frame %d; re-anchoring",
                            now - deadline, k)
                t0 = now - k * dt
            if k > 0:
                st.jitter_ms.append((now - deadline) * 1e3)
                if not got_own:
                    st.missed += 1
                if now - last_reply_at > NO_REPLY_TRIM_S:
                    cmd = p.trim(p.theta)
                    if not holding:
                        holding = True
                        st.trim_holds += 1
                        log.warning("no reply from the autopilot for %.1f s: elevator to trim (%.2f deg)",
                                    now - last_reply_at, math.degrees(cmd))
                else:
                    cmd = newest_cmd
                    if holding:
                        holding = False
                        log.warning("autopilot replies again: elevator back under its command")
                self._fly(k - 1, cmd, *prev_meas)
                if k == n_frames:
                    break
            t_ms = k * 20 if dt == 0.02 else int(round(k * dt * 1000))
            awaited_echo = (t_ms * 1000) % codec.FRAME_ECHO_MODULO
            got_own = False
            prev_meas = self._measure()
            dest = ep.target if ep.target is not None else (ep.peers() or [None])[-1]
            if dest is not None:
                ep.sendto(enc.attitude(t_ms, *prev_meas), dest)
            k += 1
            self._maybe_status(now)


# ====================================================================== CLI
def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("--autopilot", default=DEFAULT_AUTOPILOT_URL, metavar="URL",
                   help=f"autopilot link (default {DEFAULT_AUTOPILOT_URL})")
    p.add_argument("--no-lockstep", action="store_true",
                   help="free-running at wall-clock rate with the newest reply (default: lockstep)")
    p.add_argument("--speedup", type=float, default=1.0, metavar="X",
                   help="lockstep pacing: X times real time; 0 = as fast as possible (default 1)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="simulated seconds to fly, then exit (default: until interrupted)")
    p.add_argument("--initial-pitch-deg", type=float, default=0.0, metavar="D",
                   help="start trimmed at this pitch (q = 0, elevator at trim; default 0)")
    p.add_argument("--gusts", choices=sorted(GUST_PRESETS), default="off", help="vertical gusts (default off)")
    p.add_argument("--noise", choices=sorted(NOISE_PRESETS), default="off", help="sensor noise (default off)")
    p.add_argument("--aero-scale", default="1", metavar="S|S0,SA,SQ,SDE",
                   help="multiply the moment coefficients (cm0, cm_alpha, cm_q, cm_de): one factor "
                        "or four, comma-separated (default 1)")
    p.add_argument("--servo-rate-deg-s", type=float, default=None, metavar="R",
                   help="servo rate limit (default: the aircraft file's, 60 deg/s)")
    p.add_argument("--servo-lag-s", type=float, default=None, metavar="T",
                   help="servo first-order lag time constant (default: none)")
    p.add_argument("--seed", type=int, default=None, help="random seed for gusts and noise")
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing: passphrase on the file's first line")
    p.add_argument("--pwm-min", type=int, default=1100, help="elevator PWM at -15 deg (default 1100)")
    p.add_argument("--pwm-trim", type=int, default=1500, help="elevator PWM at 0 deg (default 1500)")
    p.add_argument("--pwm-max", type=int, default=1900, help="elevator PWM at +15 deg (default 1900)")
    p.add_argument("--pwm-reversed", action="store_true", help="reverse the elevator PWM direction")
    p.add_argument("--status-s", type=float, default=5.0, metavar="S",
                   help="print a status line every S wall seconds (default 5)")
    p.add_argument("--stall-timeout-s", type=float, default=None, metavar="T",
                   help="lockstep: give up (exit 3) after T s without a reply (default: wait forever)")
    p.add_argument("--trace", metavar="PATH", help="write a per-frame trace (.csv or .npz) at exit")
    p.add_argument("--stats", metavar="PATH", help="write counters (JSON) at exit")
    viz.add_rerun_arguments(p)
    p.epilog = ("With a --rerun-* flag every frame's truth goes to Rerun (sim/theta_deg, "
                "sim/q_deg_s, sim/elevator_deg, sim/gust_deg with gusts) on the sim_time "
                "timeline; give the autopilot the same --recording-id for one recording.")


def _cli_error(msg: str):
    from rlpilot.errors import CliError

    return CliError(msg)


def parse_aero_scale(text: str):
    parts = [s.strip() for s in str(text).split(",")]
    try:
        vals = [float(s) for s in parts]
    except ValueError:
        raise ValueError(f"expected --aero-scale as one number or four comma-separated numbers, "
                         f"got {text!r}") from None
    if len(vals) not in (1, 4) or not all(v > 0 and math.isfinite(v) for v in vals):
        raise ValueError(f"expected --aero-scale as 1 or 4 positive numbers, got {text!r}")
    return vals[0] if len(vals) == 1 else tuple(vals)


def build_plant(args: argparse.Namespace) -> Plant:
    cfg = default_config()
    if args.servo_rate_deg_s is not None:
        if not (args.servo_rate_deg_s > 0 and math.isfinite(args.servo_rate_deg_s)):
            raise ValueError(f"expected --servo-rate-deg-s > 0, got {args.servo_rate_deg_s!r}")
        cfg = cfg.replace(actuator={"rate_limit_deg_s": args.servo_rate_deg_s})
    lag = args.servo_lag_s
    if lag is not None and not (lag >= 0 and math.isfinite(lag)):
        raise ValueError(f"expected --servo-lag-s >= 0, got {lag!r}")
    if not math.isfinite(args.initial_pitch_deg) or abs(args.initial_pitch_deg) > 45:
        raise ValueError(f"expected --initial-pitch-deg within ±45, got {args.initial_pitch_deg!r}")
    plant = Plant(cfg, aero_scale=parse_aero_scale(args.aero_scale), lag_s=lag,
                  gust=GUST_PRESETS[args.gusts], rng=np.random.default_rng(args.seed))
    plant.reset(math.radians(args.initial_pitch_deg))
    return plant


def main(args: argparse.Namespace) -> int:
    try:
        if not (args.speedup >= 0 and math.isfinite(args.speedup)):
            raise ValueError(f"expected --speedup >= 0, got {args.speedup!r}")
        if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
            raise ValueError(f"expected --duration > 0 s, got {args.duration!r}")
        if args.trace:
            check_trace_path(args.trace)
        if args.rerun_save:
            viz.check_save_path(args.rerun_save)
        key = codec.load_signing_key(args.signing_key) if args.signing_key else None
        url = parse_url(args.autopilot)
        pwm = PwmMap(args.pwm_min, args.pwm_trim, args.pwm_max, 15.0, args.pwm_reversed)
        plant = build_plant(args)
        ep = UdpEndpoint(url)
    except (LinkError, ValueError) as exc:
        raise _cli_error(str(exc)) from None

    def _print(line: str) -> None:
        print(line, flush=True)

    sim = Simulator(plant, ep, key=key, noise=NOISE_PRESETS[args.noise], pwm=pwm,
                    lockstep=not args.no_lockstep, speedup=args.speedup, status_period_s=args.status_s,
                    stall_timeout_s=args.stall_timeout_s, status=_print)
    trace = TraceWriter(args.trace, TRACE_COLUMNS) if args.trace else None
    if trace is not None:
        def _trace(f: SimFrame, rows=trace.rows) -> None:
            rows.append((f.t_s, f.theta_rad, f.q_rad_s, f.elevator_rad, f.elevator_cmd_rad, f.alpha_gust_rad,
                         f.theta_meas_rad, f.q_meas_rad_s))
        sim.frame_sinks.append(_trace)
    try:
        rec = viz.open_recording(args, role="sitl")
    except viz.RecordingError as exc:
        ep.close()
        raise _cli_error(str(exc)) from None
    if rec is not None:
        sim.frame_sinks.append(rec.sim_frame_sink(gusts=args.gusts != "off"))

    def _stop(signum, frame):
        sim.stop_requested = True

    old = {s: signal.signal(s, _stop) for s in (signal.SIGTERM, signal.SIGINT)}
    n = None if args.duration is None else int(round(args.duration / plant.dt))
    mode = "lockstep" + (f" at {args.speedup:g}x" if args.speedup > 0 else " as fast as possible") \
        if not args.no_lockstep else "free-running (real time)"
    log.info("sitl: %s; autopilot %s (local %s:%d)%s; initial pitch %.2f deg; gusts %s; noise %s",
             mode, url, ep.local[0], ep.local[1], "; signing on" if key else "", args.initial_pitch_deg,
             args.gusts, args.noise)
    if rec is not None:
        rec.log_event(0.0, f"sitl: start, {mode}; initial pitch {args.initial_pitch_deg:g} deg; "
                           f"gusts {args.gusts}; noise {args.noise}")
    rc = 0
    try:
        sim.run(n)
    except StallError as exc:
        print(f"rlpilot sitl: error: {exc}", file=sys.stderr)
        rc = 3
        if rec is not None:
            rec.log_event(sim.stats.sim_s, f"sitl: stalled: {exc}", "error")
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        done = sim.status_line().replace("sitl:", "sitl: done:", 1)
        _print(done)
        if rec is not None:
            rec.log_event(sim.stats.sim_s, done)
            rec.close()
        if trace is not None:
            trace.write()
        if args.stats:
            d = sim.stats.as_dict()
            d["rx"] = sim.dec.counters.as_dict()
            Path(args.stats).write_text(json.dumps(d, indent=1), encoding="utf-8")
        ep.close()
    return rc
