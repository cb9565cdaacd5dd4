"""Flight modes and arming: who flies the targets, with ArduPlane's mode numbers.

- **GUIDED (15)**: the learned policy flies the targets (the start mode when a policy is
  loaded).
- **FBWA (5)**: the classical controller (LQR unless ``--controller`` names another)
  flies them; the start mode without a policy, and where a policy fault lands.
- **MANUAL (0)**: the elevator comes straight from the pilot (RC_CHANNELS_OVERRIDE
  channel 2 as PWM through the servo's map, or MANUAL_CONTROL's pitch stick x:
  ±1000 = ±the authority, forward = nose down); no input for 0.5 s → level trim.

In every mode the elevator limits hold (the same :class:`~rlpilot.autopilot.limits.ElevatorLimits`,
relative to the one previous command all modes share) and so does the envelope: in
MANUAL the stick's elevator is bounded by :mod:`rlpilot.autopilot.protection` only in the
frames where it would carry θ (and α, longitudinal) past its limit — no latch: a stick
command away from the limit flies at once. Disarmed, the elevator goes (rate limited) to
level trim.

**Decision deadline**: every decision's own compute is timed in thread CPU time (what
other load on the machine cannot inflate), in every mode. A policy that takes longer than
the budget (``budget_s``, the ``CTRL_BUDGET_MS`` parameter) on ``budget_frames``
(``CTRL_BUDGET_N``) frames in a row is dropped to FBWA with a CRITICAL STATUSTEXT, as a
NaN policy is; a classical controller or MANUAL that misses it is reported (there is
nothing slower-proof to fall back to).

A switch is bumpless: the previous command is shared, so no frame's elevator moves more
than the rate limit allows; the incoming controller's error integral is initialised
from the outgoing one's (policy observer ↔ PID/LQR integrator, in their units), so
neither starts from a cold integrator in the middle of a correction.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any, Callable

from rlpilot.autopilot.controllers import ControllerFault, FlightComputer, Measurement
from rlpilot.autopilot.failsafe import Event
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.link.pwm import PwmMap

log = logging.getLogger(__name__)

MANUAL, FBWA, GUIDED = 0, 5, 15
NAMES = {MANUAL: "MANUAL", FBWA: "FBWA", GUIDED: "GUIDED"}
NUMBERS = {v: k for k, v in NAMES.items()}
MANUAL_INPUT_TIMEOUT_S = 0.5
DEG = 180.0 / math.pi
FALLBACK_ENGAGED = "fallback_engaged"
DEADLINE_MISSED = "deadline_missed"
BUDGET_S = 0.005     # default decision budget [s] (thread CPU time): the shipped actor takes ~0.05 ms
BUDGET_FRAMES = 3    # misses in a row before a policy is dropped


def error_integral(ctrl) -> float | None:
    """The controller's integral of the tracking error e = goal - θ [rad·s], if it has one."""
    obs = getattr(ctrl, "observer", None)
    if obs is not None:
        return float(obs.integral) / DEG  # the observer integrates e in deg·s
    if hasattr(ctrl, "k_int"):
        return -float(ctrl.integral)      # the LQR integrates θ - goal
    if hasattr(ctrl, "ki"):
        return float(ctrl.integral)       # the PID integrates e
    return None


def set_error_integral(ctrl, value_rad_s: float) -> None:
    """Initialise the controller's error integral (clipped where the controller clips)."""
    obs = getattr(ctrl, "observer", None)
    if obs is not None:
        m = obs.spec.int_max_deg_s
        obs.integral = max(-m, min(m, value_rad_s * DEG))
    elif hasattr(ctrl, "k_int"):
        ctrl.integral = -value_rad_s
    elif hasattr(ctrl, "ki"):
        ctrl.integral = value_rad_s


class ModeManager:
    """The mode, the arming state and the shared previous command; :meth:`step` flies one
    frame and never raises (a policy fault switches to FBWA, see :attr:`events`)."""

    def __init__(self, classical: FlightComputer, learned: FlightComputer | None, pwm: PwmMap,
                 level_trim_rad: Any, pitch_range: Callable[[], tuple[float, float]],
                 armed: bool = True, disarmed_command: Any = None, throttle_pwm: Any = None,
                 protection: Any = None, budget_s: float = BUDGET_S, budget_frames: int = BUDGET_FRAMES):
        """``level_trim_rad``: the command at level trim (the elevator [rad]; for the
        longitudinal model (elevator, throttle), with ``disarmed_command`` (elevator, 0.0)
        and ``throttle_pwm`` the servo-3 map). The computers may be
        :class:`~rlpilot.autopilot.controllers.FlightComputer` or anything with the same
        ``limits``/``previous``/``reset``/``step`` (the longitudinal one)."""
        self.classical = classical
        self.learned = learned
        self.pwm = pwm
        self.throttle_pwm = throttle_pwm
        self.level_trim = level_trim_rad
        self.disarmed_command = level_trim_rad if disarmed_command is None else disarmed_command
        self.two_channels = isinstance(level_trim_rad, tuple)
        self.pitch_range = pitch_range
        self.mode = GUIDED if learned is not None else FBWA
        self.armed = armed
        self.previous = level_trim_rad
        self.limits = classical.limits
        self.manual: tuple[float, float] | None = None   # (elevator [rad], time received)
        self.manual_throttle: tuple[float, float] | None = None  # (throttle 0..1, time received)
        self.protecting = False
        self.fault_reason: str | None = None
        self.fallback_faults = 0
        self.events: list[Event] = []
        self.last_raw = 0.0
        if protection is None:
            from rlpilot import models  # the default model's (pure pitch)

            protection = models.get(models.DEFAULT).flight.protection(
                None, getattr(classical.limits, "elevator", classical.limits), pitch_range)
        self.protection = protection
        self.budget_s = float(budget_s)
        self.budget_frames = int(budget_frames)
        self.late = 0            # consecutive decisions over the budget
        self.deadline_misses = 0
        self.last_cpu_s = 0.0    # the last decision's thread CPU time [s]

    # ------------------------------------------------------------------ state
    @property
    def name(self) -> str:
        return NAMES[self.mode]

    @property
    def active(self) -> FlightComputer | None:
        return {GUIDED: self.learned, FBWA: self.classical}.get(self.mode)

    @property
    def controller_name(self) -> str:
        fc = self.active
        return "manual" if fc is None else fc.controller.name

    def set_limits(self, limits: ElevatorLimits) -> None:
        self.limits = limits
        self.protection.limits = getattr(limits, "elevator", limits)
        for fc in (self.classical, self.learned):
            if fc is not None:
                fc.limits = limits

    def reset(self, initial_command_rad: Any) -> None:
        """New flight (first frame or simulator restart): clear controller state."""
        for fc in (self.classical, self.learned):
            if fc is not None:
                fc.reset(initial_command_rad)
        self.previous = initial_command_rad

    # ------------------------------------------------------------------ commands
    def set_mode(self, mode: int) -> tuple[bool, str]:
        """Switch (bumpless); ``(done, what to say)``."""
        if type(mode) is not int or mode not in NAMES:
            return False, f"mode {mode} unknown: MANUAL 0, FBWA 5, GUIDED 15"
        if mode == GUIDED and self.learned is None:
            return False, "GUIDED needs a policy: none loaded"
        if mode == self.mode:
            return True, f"mode {NAMES[mode]}"
        out, inn = self.active, {GUIDED: self.learned, FBWA: self.classical}.get(mode)
        if inn is not None:
            inn.controller.reset()
            if out is not None and not self.two_channels:
                v = error_integral(out.controller)
                if v is not None:
                    set_error_integral(inn.controller, v)
            inn.previous = self.previous
        self.mode = mode
        self.protecting = False
        self.late = 0
        return True, f"mode {NAMES[mode]}"

    def arm(self, armed: bool) -> str:
        if armed and not self.armed:
            self.reset(self.previous)
        self.armed = armed
        return "armed" if armed else "disarmed"

    def rc_override(self, channels, now: float, air_data: bool) -> None:
        """RC_CHANNELS_OVERRIDE's channels (PWM; 0 and 65535: no value): ch 2 the elevator, ch 3
        the throttle where the model has one (``air_data``)."""
        ch2, ch3 = channels[1], channels[2]
        if 0 < ch2 < 65535:
            self.manual_elevator_pwm(ch2, now)
        if 0 < ch3 < 65535 and air_data:
            self.manual_throttle_pwm(ch3, now)

    def manual_control(self, m, now: float, air_data: bool) -> None:
        """MANUAL_CONTROL: x the pitch stick, z the throttle where the model has one."""
        self.manual_stick(m.x, now, m.z if air_data else None)

    def manual_elevator_pwm(self, pwm_us: int, now: float) -> None:
        if 800 <= pwm_us <= 2200:
            self.manual = (self.pwm.to_rad(pwm_us)[0], now)

    def manual_stick(self, x: int, now: float, z: int | None = None) -> None:
        if -1000 <= x <= 1000:
            self.manual = (x / 1000.0 * self.limits.limit_rad, now)
        if z is not None and 0 <= z <= 1000:
            self.manual_throttle = (z / 1000.0, now)

    def manual_throttle_pwm(self, pwm_us: int, now: float) -> None:
        if self.throttle_pwm is not None and 800 <= pwm_us <= 2200:
            self.manual_throttle = (self.throttle_pwm.to_throttle(pwm_us)[0], now)

    # ------------------------------------------------------------------ one frame
    def step(self, m: Any, now: float) -> Any:
        """One frame's command (the elevator [rad]; (elevator, throttle) longitudinal)."""
        prev = self.previous
        t0 = time.thread_time()
        if not self.armed:
            cmd = self.limits.apply(self.disarmed_command, prev)
            self.last_raw = self.disarmed_command
        elif self.mode == MANUAL:
            cmd = self._manual(m, now)
        else:
            cmd = self._auto(m)
        cpu = self.last_cpu_s = time.thread_time() - t0
        if cpu > self.budget_s and self.armed:
            cmd = self._late(m, cpu, cmd)
        else:
            self.late = 0
        cmd = tuple(float(c) for c in cmd) if self.two_channels else float(cmd)
        self.previous = cmd
        self.protection.observe(cmd[0] if self.two_channels else cmd)
        return cmd

    def _late(self, m: Any, cpu_s: float, cmd: Any) -> Any:
        """A decision over the budget: count it; a policy late ``budget_frames`` times in a
        row is dropped to FBWA (this frame already flies the classical controller)."""
        self.late += 1
        self.deadline_misses += 1
        who = self.controller_name
        if self.late < self.budget_frames:
            return cmd
        text = (f"{who} missed its {self.budget_s * 1e3:.1f} ms decision budget {self.late} frames "
                f"in a row ({cpu_s * 1e3:.1f} ms)")
        self.late = 0
        if self.mode == GUIDED:
            return self._fall_back(m, text, text)
        self.events.append(Event(DEADLINE_MISSED, text, "critical"))
        return cmd

    def _auto(self, m: Measurement) -> float:
        fc = self.active
        fc.previous = self.previous
        try:
            cmd = fc.step(m)
        except Exception as exc:  # ControllerFault (NaN/inf) or anything the controller raised
            if fc is self.learned:
                return self._fault(m, exc)
            self.fallback_faults += 1
            log.error("controller %s faulted (%s); holding the previous command", fc.controller.name, exc)
            return self.previous
        raw = getattr(fc.controller, "last_raw", cmd)
        self.last_raw = tuple(float(v) for v in raw) if isinstance(raw, tuple) else float(raw)
        return cmd

    def _fault(self, m: Measurement, exc: Exception) -> float:
        reason = str(exc) if isinstance(exc, ControllerFault) else f"{type(exc).__name__}: {exc}"
        return self._fall_back(m, reason, "policy fault")

    def _fall_back(self, m: Any, reason: str, headline: str) -> Any:
        """Drop the policy to FBWA (CRITICAL); this frame flies the classical controller."""
        self.fault_reason = reason
        self.set_mode(FBWA)
        name = self.classical.controller.name
        self.events.append(Event(FALLBACK_ENGAGED, f"{headline}: fallback {name} engaged (FBWA)", "critical"))
        log.error("%s (%s); fallback %s engaged in FBWA", headline, reason, name)
        return self._auto(m)

    def _manual(self, m: Any, now: float) -> Any:
        """The stick's command, bounded by envelope protection where it must be."""
        target = self._manual_target(now)
        self.last_raw = target
        two = self.two_channels
        pilot = target[0] if two else target
        prev = self.previous[0] if two else self.previous
        try:
            elev, acted = self.protection.limit(pilot, m, prev)
        except Exception as exc:  # noqa: BLE001 - never fly garbage: hold the nose where it is
            log.error("envelope protection failed (%s: %s); holding the previous elevator", type(exc).__name__, exc)
            elev, acted = prev, True
        if acted and not self.protecting:
            self.events.append(Event("envelope_protection", "MANUAL: envelope protection acting", "warning"))
        self.protecting = acted
        return self.limits.apply((elev, target[1]) if two else elev, self.previous)

    def _manual_target(self, now: float) -> Any:
        fresh = (lambda v: v is not None and now - v[1] <= MANUAL_INPUT_TIMEOUT_S)
        trim = self.level_trim
        if not self.two_channels:
            return self.manual[0] if fresh(self.manual) else trim
        elev = self.manual[0] if fresh(self.manual) else trim[0]
        thr = self.manual_throttle[0] if fresh(self.manual_throttle) else trim[1]
        return (elev, thr)
