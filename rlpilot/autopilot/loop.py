"""The autopilot process's loop: the simulator link, the flight computer, housekeeping.

Simulator link: every ATTITUDE is answered with exactly one SERVO_OUTPUT_RAW carrying
the frame echo and the elevator PWM. The decision is the same code as training:
:class:`~rlpilot.autopilot.controllers.FlightComputer` (controller behind
:class:`~rlpilot.autopilot.limits.ElevatorLimits`). A repeated frame gets the cached
answer without advancing any state; a frame time that goes backwards resets the
controllers (the simulator restarted).

Who may speak on the simulator link (:class:`SimPort`): MAVLink 2 frames from system 1
with a component other than 1, from one pinned address (the ``udpout`` target, or with
``udpin`` the first address that sent such a frame, re-pinned only after
``REPIN_AFTER_S`` of silence from it). A datagram from anyone else is dropped and counted
before it is decoded. A "repeated" frame whose values differ from the first is not a
repeat: it is dropped and counted, and the cached reply stays.

One thread, one ``poll`` loop. Work per pass is bounded in frames: the simulator socket
is drained (at most ``SIM_BATCH`` datagrams) before each GCS datagram, a GCS port gives
at most ``GCS_FRAMES_PER_PASS`` frames a pass, and housekeeping (failsafes, HEARTBEAT,
streams) runs every ``TICK_S`` whatever arrives. After answering a frame the loop
busy-waits up to 0.3 ms for the next one before it sleeps
(:func:`~rlpilot.link.endpoint.spin_budget_s`: lockstep is a ping-pong, and waking a
sleeping process costs more than the spin).
"""

from __future__ import annotations

import gc
import math
import select
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from rlpilot.autopilot.failsafe import GCS_LOST, Event, EventLimiter, LinkWatch
from rlpilot import models
from rlpilot.autopilot.frames import AttitudeFrames
from rlpilot.autopilot.ground import GroundSide
from rlpilot.autopilot.modes import ModeManager
from rlpilot.autopilot.params import Params
from rlpilot.autopilot.sim_port import SimPort
from rlpilot.link import messages as M
from rlpilot.link.endpoint import Spinner, UdpEndpoint, spin_budget_s
from rlpilot.link.messages import Attitude, GlobalPositionInt, NamedValueInt, VfrHud, euler_to_quaternion
from rlpilot.link.pwm import PwmMap, PwmQuantizer
from rlpilot.link.signing import Signing

HEARTBEAT_PERIOD_S = 1.0
TICK_S = 0.02            # housekeeping (failsafes, streams) granularity
SIM_BATCH = 256          # datagrams read from the sim socket per wake-up
GCS_FRAMES_PER_PASS = 32  # frames taken from each GCS socket per pass
LATENCY_RING = 1 << 17


@dataclass(frozen=True)
class ServiceConfig:
    """Autopilot settings that no ground station changes (the rest are :class:`Params`)."""

    pwm: PwmMap = PwmMap()
    pwm_error_feedback: bool = True
    signing: Signing | None = field(default=None, compare=False)
    airspeed_m_s: float = 50.0   # what VFR_HUD says on the pure-pitch model (its flight condition)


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
    mode: str        # MANUAL, FBWA, GUIDED
    armed: bool
    obs: np.ndarray | None = None  # the policy's observation this frame; None when no policy flies
    airspeed_m_s: float = math.nan      # longitudinal: the frame's VFR_HUD airspeed
    airspeed_goal_m_s: float = math.nan
    throttle_cmd: float = math.nan      # longitudinal: the throttle commanded (0..1)
    phi_rad: float = math.nan           # 6-DOF: roll as received, its goal, the aileron and rudder commands (norms)
    phi_goal_rad: float = math.nan
    aileron_cmd: float = math.nan
    rudder_cmd: float = math.nan


class AutopilotService:
    """The autopilot process's state and loop (construct, then :meth:`run`)."""

    def __init__(self, modes: ModeManager, params: Params, sim: UdpEndpoint, gcs: list[UdpEndpoint],
                 cfg: ServiceConfig = ServiceConfig(), trim: Callable[[float], float] | None = None,
                 frames=None, model: models.Model | None = None):
        self.modes = modes
        self.params = params
        self.cfg = cfg
        self.trim = trim or (lambda theta: 0.0)
        self.sim = SimPort(sim, cfg.signing)
        self.watch = LinkWatch(params["FS_GCS_TIMEOUT"], params["FS_ATT_TIMEOUT"])
        self.ground = GroundSide(self, gcs, cfg.signing, EventLimiter())
        self.airspeed_m_s = cfg.airspeed_m_s
        self._load = (time.monotonic(), time.process_time(), 0)
        self.quant = PwmQuantizer(cfg.pwm, cfg.pwm_error_feedback)
        #: the model flown (announced on the simulator link) and what a frame is for it
        #: (rlpilot.autopilot.frames: ATTITUDE alone, or with VFR_HUD and the throttle)
        self.model = model if model is not None else models.get(models.DEFAULT)
        self.frame_model = frames if frames is not None else AttitudeFrames(self.quant, self.trim)
        self.air_data = self.frame_model.air_data
        #: the frame takes GLOBAL_POSITION_INT in (and relays it, with roll and yaw, to the GCS)
        self.position = getattr(self.frame_model, "position", False)
        self.gpos: GlobalPositionInt | None = None        # the last GLOBAL_POSITION_INT from the simulator
        self.frame_gpos: GlobalPositionInt | None = None  # the one the last frame flew with
        self.last_att: Attitude | None = None             # the last frame's ATTITUDE
        self.speed_goal = cfg.airspeed_m_s
        self.hud: VfrHud | None = None        # the last VFR_HUD from the simulator
        self.frame_hud: VfrHud | None = None  # the one the last frame flew with
        self.hold_throttle = 0.0              # the trim throttle, held while VFR_HUD is lost
        self.last_pwm3 = 0
        self.goal = 0.0
        self.roll_goal = 0.0
        self.goal_q = euler_to_quaternion(0.0, 0.0)
        # last frame
        self.last_ms: int | None = None
        self.last_raw = b""
        self.last_pwm = cfg.pwm.trim_us
        self.last_servos: tuple[int, ...] = (cfg.pwm.trim_us, 0)  # servo_output_raw's (servo2, servo3[, servo1, servo4])
        self.last_theta = 0.0
        self.last_q = 0.0
        self.last_cmd = 0.0
        # counters
        self.frames = 0
        self.repeated = 0
        self.mismatched_repeats = 0
        self.restarts = 0
        self.bad_attitude = 0
        self.refused_frames = 0
        self.latency_ns = np.zeros(LATENCY_RING, dtype=np.int64)
        self.latency_n = 0
        # hooks: per-frame sinks (trace, recorder); event sinks live on the ground side
        self.frame_sinks: list[Callable[[ApFrame], None]] = []
        self.stop_requested = False
        now = time.monotonic()
        self.next_tick = now
        self.next_heartbeat = now

    @property
    def event_sinks(self) -> list[Callable[[float, str, str], None]]:
        return self.ground.event_sinks

    def set_goal(self, pitch_rad: float, roll_rad: float = 0.0) -> None:
        """The attitude target: pitch (and roll, a model with ailerons; 0 on the others)."""
        self.goal = pitch_rad
        self.roll_goal = roll_rad
        self.goal_q = euler_to_quaternion(roll_rad, pitch_rad)

    def pitch_range(self) -> tuple[float, float]:
        """The active envelope [rad] (the PTCH_LIM_* parameters)."""
        p = self.params
        return math.radians(p["PTCH_LIM_MIN_DEG"]), math.radians(p["PTCH_LIM_MAX_DEG"])

    def load_permille(self) -> int:
        """CPU time over wall time since the last call [‰] (SYS_STATUS's load)."""
        t0, c0, last = self._load
        t, c = time.monotonic(), time.process_time()
        if t - t0 < 0.5:
            return last
        val = int(min(1000, max(0, 1000 * (c - c0) / (t - t0))))
        self._load = (t, c, val)
        return val

    # ------------------------------------------------------------------ hot path
    def on_sim(self, data: bytes, addr, t0_ns: int) -> None:
        sim = self.sim
        now = time.monotonic()
        if not sim.admits(addr, now):
            return
        for m in sim.dec.decode(data):
            tm = type(m)
            if m.src_system != M.SIM_SYSTEM or m.src_component == M.AUTOPILOT_COMPONENT:
                sim.not_sim += 1
            elif tm is Attitude:
                sim.heard(addr, now)
                self._frame(m, addr, t0_ns)
            elif tm is VfrHud and self.air_data:
                if math.isfinite(m.airspeed) and math.isfinite(m.climb) and 0.0 <= m.airspeed < 1e3 \
                        and abs(m.climb) <= m.airspeed + 1e-9:
                    self.hud = m
                    self.watch.hud_seen(now)
                else:  # air data that cannot be right: as if lost (the throttle is held)
                    self.bad_attitude += 1
            elif tm is GlobalPositionInt and self.position:
                self.gpos = m
            elif tm is NamedValueInt and m.name in (M.MODEL_VALUE_NAME, M.AIRCRAFT_VALUE_NAME):
                sim.heard(addr, now)
                self._sim_announced(m.name, m.value)
            else:
                sim.not_sim += 1

    def _sim_announced(self, name: str, value: int) -> None:
        ev = (self.sim.announced(value, self.model) if name == M.MODEL_VALUE_NAME
              else self.sim.announced_aircraft(value, self.frame_model))
        if ev is not None:
            self.ground.event(ev)

    @property
    def model_refused(self) -> bool:
        return self.sim.refused

    def _frame(self, m: Attitude, addr, t0_ns: int) -> None:
        if self.model_refused:
            self.refused_frames += 1
            return
        t_ms = m.time_boot_ms
        last = self.last_ms
        ep, enc = self.sim.ep, self.sim.enc
        hud, gpos = self.hud, self.gpos
        raw = m.raw if hud is None else m.raw + hud.raw
        if gpos is not None:
            raw += gpos.raw
        if t_ms == last:  # repeated frame: same answer, no state change, if it *is* a repeat
            if raw != self.last_raw:
                self.mismatched_repeats += 1
                if self.mismatched_repeats == 1:
                    self.ground.event(Event("repeat_mismatch", f"frame {t_ms} ms repeated with other "
                                                               "values: dropped", "warning"))
                return
            ep.sendto(enc.servo_output_raw(t_ms * 1000, *self.last_servos), addr)
            self.repeated += 1
            self._attitude_seen()
            return
        theta, q = m.pitch, m.pitchspeed
        if not (math.isfinite(theta) and math.isfinite(q)):
            self.bad_attitude += 1  # still answer exactly once: hold the last command
            ep.sendto(enc.servo_output_raw(t_ms * 1000, *self.last_servos), addr)
            return
        new_flight = last is None or t_ms < last
        modes = self.modes
        frames = self.frame_model
        if new_flight:
            modes.reset(frames.initial(m, hud))
            frames.reset()
            if last is not None:
                self.restarts += 1
        self.frame_gpos = gpos
        cmd = frames.command(self, m, hud)
        servos = frames.pwm(cmd)
        pwm, pwm3 = servos[0], servos[1]
        reply = enc.servo_output_raw(t_ms * 1000, *servos)
        ep.sendto(reply + self.sim.announcement(self.model, frames, t_ms) if new_flight else reply, addr)
        lat = time.perf_counter_ns() - t0_ns
        # ---- bookkeeping after the answer is on its way
        self.latency_ns[self.latency_n & (LATENCY_RING - 1)] = lat
        self.latency_n += 1
        self.frames += 1
        self.last_ms, self.last_raw, self.last_pwm, self.last_pwm3 = t_ms, raw, pwm, pwm3
        self.last_servos, self.last_att = servos, m
        self.frame_hud = hud
        self.last_theta, self.last_q, self.last_cmd = theta, q, cmd
        if new_flight and last is not None:
            self.ground.event(Event("sim_restart", f"sim restarted (t {last}->{t_ms} ms): reset", "notice"))
        self._attitude_seen()
        if modes.events:
            events, modes.events = modes.events, []
            for ev in events:
                self.ground.event(ev)
        if self.frame_sinks:  # trace, Rerun recorder (rlpilot.viz: buffered, never waits)
            name = modes.name
            obs = getattr(modes.learned.controller, "last_obs", None) \
                if name == "GUIDED" and modes.armed else None
            elevator, air = frames.record(cmd, hud, self.speed_goal)
            f = ApFrame(t_ms * 1e-3, theta, q, self.goal, elevator, pwm, modes.last_raw, lat * 1e-6, name,
                        modes.armed, obs, *air)
            for sink in self.frame_sinks:
                sink(f)

    def _attitude_seen(self) -> None:
        w = self.watch
        if w.attitude_lost:
            for ev in w.attitude(time.monotonic()):
                self.ground.event(ev)
        else:
            w.last_attitude = time.monotonic()

    # ------------------------------------------------------------------ housekeeping
    def housekeeping(self, now: float) -> None:
        for ev in self.watch.update(now):
            if ev.kind == GCS_LOST:
                self.set_goal(0.0)
            self.ground.event(ev)
        if now >= self.next_heartbeat:
            self.next_heartbeat = max(self.next_heartbeat + HEARTBEAT_PERIOD_S, now)
            self._send_heartbeats(now)
        self.ground.streams(now)
        self.params.deliver()  # what the parameter writer thread has to say (a failed save)

    def system_status(self) -> int:
        if self.watch.critical or self.model_refused:
            return M.MAV_STATE_CRITICAL
        if self.last_ms is None:
            return M.MAV_STATE_STANDBY
        return M.MAV_STATE_ACTIVE

    def _send_heartbeats(self, now: float) -> None:
        status = self.system_status()
        self.ground.heartbeats(now, status)
        sim = self.sim
        if sim.pinned is not None:
            sim.ep.sendto(self.ground.heartbeat(sim.enc, status) + sim.announcement(self.model, self.frame_model),
                          sim.pinned)

    # ------------------------------------------------------------------ loop
    def run(self, run_time_s: float | None = None) -> None:
        poller = select.poll()
        poller.register(self.sim.ep.fileno(), select.POLLIN)
        ports = self.ground.ports
        for p in ports:
            poller.register(p.endpoint.fileno(), select.POLLIN)
        end = None if run_time_s is None else time.monotonic() + run_time_s
        sim_ep = self.sim.ep
        sim_recv = sim_ep.recv_nowait
        spinner, answered = Spinner(spin_budget_s()), -1
        on_gcs = self.ground.on_datagram
        self.ground.announce_target("autopilot started")
        gc.collect()
        gc.freeze()  # keep full collections away from the hot path
        while not self.stop_requested:
            now = time.monotonic()
            if now >= self.next_tick:
                self.next_tick = now + TICK_S
                self.housekeeping(now)
                if end is not None and now >= end:
                    break
            if self.frames != answered:  # a frame was just answered: the next one may be near
                answered = self.frames
                got = spinner.recv(sim_ep)
                if got is not None:
                    self.on_sim(got[0], got[1], time.perf_counter_ns())
                    continue
            timeout_ms = max(0, int(math.ceil((self.next_tick - time.monotonic()) * 1000.0)))
            if not poller.poll(timeout_ms):
                continue
            self._drain_sim(sim_recv)
            for p in ports:
                recv = p.endpoint.recv_nowait
                budget = GCS_FRAMES_PER_PASS
                while budget > 0:
                    got = recv()
                    if got is None:
                        break
                    budget -= max(1, on_gcs(p, got[0], got[1]))
                    self._drain_sim(sim_recv)  # a frame that arrived meanwhile goes first

    def _drain_sim(self, sim_recv) -> None:
        on_sim = self.on_sim
        for _ in range(SIM_BATCH):
            got = sim_recv()
            if got is None:
                return
            on_sim(got[0], got[1], time.perf_counter_ns())

    # ------------------------------------------------------------------ reporting
    def latency_ms(self) -> np.ndarray:
        n = min(self.latency_n, LATENCY_RING)
        return self.latency_ns[:n] * 1e-6

    def stats(self) -> dict:
        lat = self.latency_ms()
        pct = (lambda p: float(np.percentile(lat, p)) if lat.size else None)
        sim = self.sim
        g = self.ground.stats()
        return {
            "frames": self.frames, "repeated": self.repeated, "restarts": self.restarts,
            "mismatched_repeats": self.mismatched_repeats, "bad_attitude": self.bad_attitude,
            "model_refused": self.model_refused, "refused_frames": self.refused_frames,
            "mode": self.modes.name, "armed": self.modes.armed, "controller": self.modes.controller_name,
            "fault": self.modes.fault_reason, "params": dict(self.params.values),
            "command_acks": g["command_acks"],
            "targets_accepted": g["targets_accepted"], "targets_clamped": g["targets_clamped"],
            "targets_refused": g["targets_refused"], "ignored": g["ignored"] + sim.not_sim,
            "events_held": g["events_held"],
            "sim_foreign": sim.foreign, "sim_not_sim": sim.not_sim, "sim_repins": sim.repins,
            "theta_goal_deg": math.degrees(self.goal),
            "gcs_lost": self.watch.gcs_lost, "attitude_lost": self.watch.attitude_lost,
            "latency_p50_ms": pct(50), "latency_p99_ms": pct(99), "latency_max_ms": pct(100),
            "rx_sim": sim.dec.counters.as_dict(), "rx_gcs": g["rx_gcs"],
            "tx_errors": sim.ep.tx_errors + g["gcs_tx_errors"],
        }

    def close(self) -> None:
        self.sim.ep.close()
        self.ground.close()
