"""The simulator loop behind ``rlpilot sitl``: it steps :class:`rlpilot.sim.plant.Plant`
(the physics the training env steps) and talks to the autopilot over MAVLink 2 / UDP.

Each control frame k (dt = 0.02 s): send ATTITUDE (``time_boot_ms`` = 20·k, the
measured pitch and pitch rate), get the autopilot's SERVO_OUTPUT_RAW whose ``time_usec``
echoes that frame, turn its ``servo2_raw`` PWM into an elevator command and step the
plant one period with it.

- Lockstep (default): frame k is stepped only with the reply to frame k; while waiting,
  the same ATTITUDE is resent every 0.5 s (and a warning says so). ``speedup`` paces it
  to X × real time (0: as fast as the two processes go).
- Free-running: frames follow the wall clock; each step uses the newest reply; with no
  reply for 0.5 s the elevator goes to trim (warning), and back to the autopilot's
  command when replies return.

Who may answer: SERVO_OUTPUT_RAW from system 1, component 1, from the autopilot's
address (the ``udpout`` target; with ``udpin`` the first to answer, re-pinned after 2 s
of silence), once, for a frame this simulator sent and newer than the newest used (the
frame echo). Unsigned, a local process that forges that address is believed: sign both
ends (rlpilot/link/README.md, "What the simulator link trusts").
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable


from rlpilot import models
from rlpilot.link import messages as M
from rlpilot.link.codec import Decoder, Encoder
from rlpilot.link.endpoint import Spinner, UdpEndpoint, spin_budget_s
from rlpilot.link.messages import NamedValueInt, ServoOutputRaw
from rlpilot.link.pwm import PwmMap
from rlpilot.link.signing import Signing
from rlpilot.sim.disturbance import NoiseConfig, sensor_noise
from rlpilot.sim.plant import Plant
from rlpilot.sitl.stats import SitlStats

log = logging.getLogger("rlpilot.sitl")

DEFAULT_AUTOPILOT_URL = "udpout:127.0.0.1:14560"
RESEND_S = 0.5
NO_REPLY_TRIM_S = 0.5
REPIN_AFTER_S = 2.0
ANNOUNCE_FOR_MS = 1000      # the model announcement precedes every frame of the first second
ECHO_WINDOW = 64            # free-running: replies are taken for the last 64 frames sent (1.3 s)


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


class StallError(RuntimeError):
    """Lockstep: no reply from the autopilot for longer than the stall timeout."""


class Simulator:
    """The simulator loop; :meth:`run` flies ``n_frames`` frames (None: until stopped).

    The link's model announcement (NAMED_VALUE_INT ``RLP_MODEL``) goes in front of every
    frame of the first second and of every whole second after it; an autopilot announcing
    another model is refused in one error line (its replies are not flown: it refuses our
    frames too, so a lockstep run waits). ``model``: the one flown (default: the default
    model); a model with other frames flies a subclass (:mod:`rlpilot.sitl.air_data`)."""

    def __init__(self, plant: Plant, endpoint: UdpEndpoint, *, model: models.Model | None = None,
                 key: "bytes | Signing | None" = None,
                 noise: NoiseConfig = NoiseConfig(), pwm: PwmMap = PwmMap(), lockstep: bool = True,
                 speedup: float = 0.0, status_period_s: float = 5.0, stall_timeout_s: float | None = None,
                 status: Callable[[str], None] | None = None):
        self.plant = plant
        self.ep = endpoint
        self.model = model if model is not None else models.get(models.DEFAULT)
        signing = Signing.of(key)
        self.enc = Encoder(M.SIM_SYSTEM, M.SIM_COMPONENT, signing)
        self.dec = Decoder(signing, v1=False, own=(M.SIM_SYSTEM, M.SIM_COMPONENT), max_frames=4)
        self.pinned = endpoint.target       # udpout: the autopilot, for good
        self._last_heard = -math.inf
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
        self.peer_model: int | None = None   # the autopilot's announced model id
        self._model_logged = -math.inf

    # -------------------------------------------------------------- the model's side (a subclass flies another)
    def _measure(self) -> tuple:
        """What the frame sends: (θ, q) as measured (with the sensor noise)."""
        p = self.plant
        if self.noise.enabled:
            nt, nq = sensor_noise(self.noise, p.rng)
            return p.theta + nt, p.q + nq
        return p.theta, p.q

    def _encode(self, t_ms: int, meas: tuple) -> bytes:
        """The frame's datagram: ATTITUDE."""
        return self.enc.attitude(t_ms, meas[0], meas[1])

    def _datagram(self, t_ms: int, meas: tuple) -> bytes:
        """The frame's datagram, behind the model announcement where it is due."""
        if t_ms < ANNOUNCE_FOR_MS or t_ms % 1000 == 0:  # encoded first: signed timestamps rise in order
            return self._announcement(t_ms) + self._encode(t_ms, meas)
        return self._encode(t_ms, meas)

    def _announcement(self, t_ms: int) -> bytes:
        """The model announcement (a model whose aircraft varies adds the aircraft's)."""
        return self.enc.model(self.model.model_id, t_ms)

    def _peer_aircraft(self, value: int) -> None:
        """The autopilot announced aircraft id ``value`` (a model whose aircraft varies checks it)."""

    def _peer_announced(self, value: int) -> None:
        """The autopilot's model id: another model than ours is refused (one error line)."""
        if value != self.peer_model:
            self.peer_model, ours = value, self.model.model_id
            now = time.monotonic()
            if (value != ours or self.stats.model_refused) and now - self._model_logged >= 5.0:
                self._model_logged = now  # announcements flipping cost one line per 5 s
                known = models.by_id(value)
                theirs = f"unknown ({value})" if known is None else known.name
                log.log(logging.ERROR if value != ours else logging.WARNING, "sitl: the autopilot flies the %s "
                        "model, this simulator the %s model: %s", theirs, self.model.name,
                        "refused (start both with the same --model)" if value != ours else "accepted")
            self.stats.model_refused = value != ours

    def _command(self, reply: ServoOutputRaw):
        """The command a reply carries: the elevator [rad] from servo2."""
        return self._elevator(reply.servo2_raw)

    def _hold_command(self):
        """The command flown while the autopilot is silent (free-running): trim."""
        p = self.plant
        return p.trim(p.theta)

    def _elevator(self, pwm_us: int) -> float:
        rad, clamped = self.pwm.to_rad(pwm_us)
        if clamped:
            self.stats.pwm_clamped += 1
            if self.stats.pwm_clamped in (1, 10, 100, 1000):
                log.warning("servo2_raw %d outside %d..%d: clamped (%d so far)", pwm_us, self.pwm.min_us,
                            self.pwm.max_us, self.stats.pwm_clamped)
        return rad

    def _fly(self, k: int, cmd, meas: tuple) -> None:
        p = self.plant
        if self.frame_sinks:  # trace, Rerun recorder (rlpilot.viz: buffered, never waits)
            f = SimFrame(k, k * self.dt, p.theta, p.q, p.elevator, cmd, p.alpha_gust, meas[0], meas[1])
            for sink in self.frame_sinks:
                sink(f)
        p.step(cmd)
        self._count(k)

    def _count(self, k: int) -> None:
        self.stats.frames = k + 1
        self.stats.sim_s = (k + 1) * self.dt

    # -------------------------------------------------------------- helpers

    def _replies(self, data: bytes, addr) -> list[ServoOutputRaw]:
        """The autopilot's SERVO_OUTPUT_RAW frames in a datagram from ``addr`` (none if
        ``addr`` is not the pinned autopilot)."""
        now = time.monotonic()
        if addr != self.pinned and (self.ep.target is not None
                                    or (self.pinned is not None and now - self._last_heard <= REPIN_AFTER_S)):
            self.stats.foreign += 1
            return []
        ours = [m for m in self.dec.decode(data)
                if m.src_system == M.AUTOPILOT_SYSTEM and m.src_component == M.AUTOPILOT_COMPONENT]
        if ours:  # the autopilot (its HEARTBEAT, its replies): pin its address
            self.pinned, self._last_heard = addr, now
        for m in ours:
            if type(m) is NamedValueInt and m.name == M.MODEL_VALUE_NAME:
                self._peer_announced(m.value)
            elif type(m) is NamedValueInt and m.name == M.AIRCRAFT_VALUE_NAME:
                self._peer_aircraft(m.value)
        if self.stats.model_refused or self.stats.aircraft_refused:
            return []
        return [m for m in ours if type(m) is ServoOutputRaw]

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
        ep, st, dt = self.ep, self.stats, self.dt
        target = ep.target
        send = ep.sendto
        recv_nowait, recv = ep.recv_nowait, ep.recv
        spinner = Spinner(spin_budget_s())
        pace = self.speedup > 0
        period = dt / self.speedup if pace else 0.0
        pace0 = self._wall0
        k = 0
        while (n_frames is None or k < n_frames) and not self.stop_requested:
            if target is None:  # udpin: answer the autopilot that pinned itself
                if self.pinned is None:
                    self._wait_for_peer()
                    continue
                dest = self.pinned
            else:
                dest = target
            t_ms = k * 20 if dt == 0.02 else int(round(k * dt * 1000))
            echo = (t_ms * 1000) % M.FRAME_ECHO_MODULO
            meas = self._measure()
            send(self._datagram(t_ms, meas), dest)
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
                        send(self._datagram(t_ms, meas), dest)  # encoded again: signed, the same
                        sent_at = now                                # bytes would be a replay
                        self._maybe_status(now)
                        continue
                    got = spinner.recv(ep)  # the reply is ~0.1 ms away: a short spin catches it awake
                    if got is None:
                        got = recv(remaining)
                    if got is None:
                        continue
                for m in self._replies(got[0], got[1]):
                    if m.time_usec == echo:
                        reply = m
                    else:
                        st.stale += 1
            self._fly(k, self._command(reply), meas)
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
        """udpin: wait for the autopilot's HEARTBEAT (system 1, component 1) to learn its address."""
        got = self.ep.recv(0.5)
        if got is None:
            return
        self._replies(got[0], got[1])

    def _run_free(self, n_frames: int | None) -> None:
        ep, st, dt = self.ep, self.stats, self.dt
        t0 = time.monotonic()
        newest_cmd = self._hold_command()
        last_reply_at = t0
        holding = False
        got_own = False
        awaited_echo = None
        sent = deque(maxlen=ECHO_WINDOW)   # echoes of the frames sent, oldest first
        newest_used = -1                   # index in frame numbers of the newest reply flown
        prev_meas: tuple = ()  # set before its first use (frame 0 is sent before any is flown)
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
                for m in self._replies(got[0], got[1]):
                    frame = _frame_of(sent, m.time_usec)
                    if frame is None or frame <= newest_used:  # not ours, or not newer: fly nothing
                        st.stale += 1
                        continue
                    newest_used = frame
                    newest_cmd = self._command(m)
                    last_reply_at = time.monotonic()
                    if m.time_usec == awaited_echo:
                        got_own = True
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
                    cmd = self._hold_command()
                    if not holding:
                        holding = True
                        st.trim_holds += 1
                        log.warning("no reply from the autopilot for %.1f s: elevator to trim (%s)",
                                    now - last_reply_at, _fmt_cmd(cmd))
                else:
                    cmd = newest_cmd
                    if holding:
                        holding = False
                        log.warning("autopilot replies again: elevator back under its command")
                self._fly(k - 1, cmd, prev_meas)
                if k == n_frames:
                    break
            t_ms = k * 20 if dt == 0.02 else int(round(k * dt * 1000))
            awaited_echo = (t_ms * 1000) % M.FRAME_ECHO_MODULO
            got_own = False
            prev_meas = self._measure()
            # udpin: only to an autopilot heard within REPIN_AFTER_S (a forged HEARTBEAT pins a
            # bystander for 2 s at most, not a 50 Hz stream for good)
            dest = ep.target if ep.target is not None else (
                self.pinned if now - self._last_heard <= REPIN_AFTER_S else None)
            if dest is not None:
                ep.sendto(self._datagram(t_ms, prev_meas), dest)
                sent.append((k, awaited_echo))
            k += 1
            self._maybe_status(now)




def _frame_of(sent: deque, echo: int) -> int | None:
    """The frame number whose echo is ``echo`` among the frames ``sent`` (newest first)."""
    for k, e in reversed(sent):
        if e == echo:
            return k
    return None


def _fmt_cmd(cmd) -> str:
    if isinstance(cmd, tuple) and len(cmd) == 4:  # the 6-DOF model's, in JSBSim norms
        return "aileron {:.3f}, elevator {:.3f}, throttle {:.2f}, rudder {:.3f} (norms)".format(*cmd)
    if isinstance(cmd, tuple):
        return f"{math.degrees(cmd[0]):.2f} deg, throttle {cmd[1]:.2f}"
    return f"{math.degrees(cmd):.2f} deg"
