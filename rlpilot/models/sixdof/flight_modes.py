"""The 6-DOF flight computer's four channels: their limits, the controllers behind the
flight computer's API, MANUAL's envelope protection and the mode manager's 6-DOF part.

Commands are (aileron, elevator, throttle, rudder): the surfaces in JSBSim norms (−1..1; the
elevator positive nose down, the rudder positive nose left, as JSBSim's FCS), the throttle
0..1. Pilot input (RC_CHANNELS_OVERRIDE channels 1–4, MANUAL_CONTROL's y, x, z, r):

- **MANUAL**: each RC channel through its servo's PWM map straight to its surface (RC 3: the
  throttle's map); MANUAL_CONTROL y roll (right +), x pitch (forward = nose down), z throttle
  0..1000, r yaw (right = nose right); a channel with no input for 0.5 s goes to level trim.
  Behind :class:`SixDofProtection`.
- **FBWA**: RC 1 and 2 are angle demands (RC 1 high = right bank, ±ROLL_LIMIT_DEG at full
  travel; RC 2 as the elevator's map: high = nose down, full travel = PTCH_LIM_MIN_DEG, low =
  nose up to PTCH_LIM_MAX_DEG); a stick without input for :data:`STICK_TIMEOUT_S` (ArduPilot's
  RC_OVERRIDE_TIME, 3 s: MAVProxy repeats its overrides once a second) hands its axis back to
  the ground station's target. RC 3 (or z) flies the throttle while it is fresh (and the
  controller's airspeed goal is then the airspeed flown: it flies the attitude alone, as
  ArduPlane's FBWA); without RC 3 the classical controller's throttle holds the airspeed target
  (DO_CHANGE_SPEED).
- RC value 0 releases a channel (as ArduPilot); 65535 and values outside 800..2200 µs are ignored.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Callable

from rlpilot.autopilot.failsafe import Event
from rlpilot.autopilot.modes import FBWA, MANUAL_INPUT_TIMEOUT_S, ModeManager
from rlpilot.link.pwm import PwmMap

log = logging.getLogger("rlpilot.autopilot")

THROTTLE = 2
STICK_TIMEOUT_S = 3.0
BANK_MARGIN_DEG = 5.0    # MANUAL: the bank edge beyond ROLL_LIMIT_DEG
PITCH_MARGIN_DEG = 5.0   # MANUAL: the pitch edges beyond PTCH_LIM_*
ALPHA_MARGIN_DEG = 1.0   # MANUAL: the α edge below the stall limit
ROLL_DECEL_DEG_S2 = 120.0  # the protection acts once the attitude plus its stopping distance at this
PITCH_DECEL_DEG_S2 = 60.0  # deceleration (rate² / 2a) reaches within BAND_DEG of an edge
BAND_DEG = 2.0


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


@dataclass(frozen=True)
class ChannelLimit:
    """One channel's command limits: saturation to ``low..high`` (norms), then ``rate_per_s``."""

    low: float
    high: float
    rate_per_s: float

    def apply(self, command: float, previous: float, dt_s: float) -> float:
        step = self.rate_per_s * dt_s
        return _clip(_clip(command, self.low, self.high), previous - step, previous + step)


class SixDofLimits:
    """The four channels' limits, applied to (aileron, elevator, throttle, rudder)."""

    def __init__(self, channels: tuple[ChannelLimit, ChannelLimit, ChannelLimit, ChannelLimit], dt_s: float):
        self.channels = channels
        self.dt_s = dt_s

    @property
    def elevator(self) -> "SixDofLimits":  # what the mode manager hands its protection
        return self

    @property
    def limit_rad(self) -> float:  # the engine's MANUAL_CONTROL scale (not used by this model)
        return self.channels[1].high

    def apply(self, command, previous) -> tuple[float, float, float, float]:
        dt = self.dt_s
        return tuple(float(c.apply(x, p, dt)) for c, x, p in zip(self.channels, command, previous))


@dataclass(frozen=True, slots=True)
class SixDofMeasurement:
    """A frame for the 6-DOF controllers: the state ``s`` (phi, theta, psi, p, q, r, alpha,
    beta, airspeed_m_s, ug, vg, wg, altitude_m) and the goals (φ, θ, V)."""

    s: dict
    goals: tuple[float, float, float]

    @property
    def theta_rad(self) -> float:
        return self.s["theta"]

    @property
    def airspeed_m_s(self) -> float:
        return self.s["airspeed_m_s"]


class Flown:
    """A 6-DOF controller (``command(s, goals)``, ``reset(positions)``: PID, LQR, a policy)
    behind the flight computer's API: engaged (after a reset) it starts from the command the
    actuators were last given (bumpless: integrators, a policy's previous action)."""

    def __init__(self, inner: Any, name: str):
        self.inner = inner
        self.name = name
        self.policy = getattr(inner, "policy", None)
        self.fresh = True
        self.last_raw: tuple = (0.0, 0.0, 0.0, 0.0)

    @property
    def last_obs(self):
        return getattr(self.inner, "last_obs", None)

    def reset(self, positions: Any = None) -> None:
        self.fresh = True

    def command(self, m: SixDofMeasurement, previous) -> tuple[float, float, float, float]:
        if self.fresh:
            self.inner.reset(tuple(previous))
            self.fresh = False
        out = tuple(float(x) for x in self.inner.command(m.s, m.goals))
        self.last_raw = tuple(getattr(self.inner, "last_raw", out)) if self.policy is not None else out
        return out


class SixDofProtection:
    """MANUAL's envelope protection: bank (ROLL_LIMIT_DEG + :data:`BANK_MARGIN_DEG`), pitch
    (PTCH_LIM_* + :data:`PITCH_MARGIN_DEG`) and α (the stall limit − :data:`ALPHA_MARGIN_DEG`).

    A surface is bounded only in a frame where the stick would carry the aircraft past an
    edge: the attitude plus its stopping distance (rate² / 2a, a = :data:`ROLL_DECEL_DEG_S2`,
    :data:`PITCH_DECEL_DEG_S2`) reaches within :data:`BAND_DEG` of the edge, and the stick
    asks for more than the hold law — the PID's rate loop
    (``gains``: ArduPlane's RLL/PTCH_RATE_FF + P, rate demand (edge − x)/TCONST within the rate
    limit) — would, toward the edge. No latch: a stick away from the edge flies at once. The
    rudder and the throttle are the pilot's."""

    def __init__(self, limits: SixDofLimits, gains: Any, trim: tuple, pitch_range: Callable[[], tuple[float, float]],
                 alpha_max_rad: float, roll_limit_rad: float):
        self.limits = limits
        self.k = gains
        self.trim = trim
        self.pitch_range = pitch_range
        self.alpha_edge = alpha_max_rad - math.radians(ALPHA_MARGIN_DEG)
        self.roll_limit_rad = roll_limit_rad

    def observe(self, cmd) -> None:  # the mode manager's hook (a predictor's memory): nothing kept
        pass

    def _law(self, x: float, rate: float, edge: float, tconst: float, rate_max: float, ff_p: float, p: float,
             scaler: float) -> float:
        """The rate loop's command (toward + x) that holds ``x`` at ``edge``."""
        lim = math.radians(rate_max)
        d = _clip((edge - x) / tconst, -lim, lim)
        return scaler * (ff_p * d - p * rate)

    def limit(self, pilot, m: SixDofMeasurement, prev) -> tuple[tuple[float, float, float, float], bool]:
        s, k = m.s, self.k
        ail, elev, thr, rud = (float(x) for x in pilot)
        v = max(float(s["airspeed_m_s"]), 5.0)
        scaler = _clip(k.scaling_speed_m_s / v, 0.5, 2.0)
        band = math.radians(BAND_DEG)
        ahead = (lambda rate, decel: rate * abs(rate) / (2.0 * math.radians(decel)))  # the stopping distance
        acted = False
        # roll: aileron + rolls right (φ +)
        edge = self.roll_limit_rad + math.radians(BANK_MARGIN_DEG)
        phi, p = s["phi"], s["p"]
        ff_p = k.roll_ff + k.roll_p
        for sign in (1.0, -1.0):
            if sign * (phi + ahead(p, ROLL_DECEL_DEG_S2)) >= edge - band:
                bound = self.trim[0] + sign * self._law(sign * phi, sign * p, edge, k.roll_tconst_s,
                                                        k.roll_rate_max_deg_s, ff_p, k.roll_p, scaler)
                if sign * ail > sign * bound:
                    ail, acted = bound, True
        # pitch and α: nose up is elevator − (JSBSim's norm is positive nose down)
        lo, hi = self.pitch_range()
        over = math.radians(PITCH_MARGIN_DEG)
        th, q, alpha = s["theta"], s["q"], s["alpha"]
        ff_p = k.pitch_ff + k.pitch_p
        law = (lambda x, rate, e: self._law(x, rate, e, k.pitch_tconst_s, k.pitch_rate_max_deg_s, ff_p, k.pitch_p,
                                            scaler))
        up = -elev
        up_trim = -self.trim[1]
        stop = ahead(q, PITCH_DECEL_DEG_S2)
        if th + stop >= hi + over - band:                   # nose-up edge: θ
            b = up_trim + law(th, q, hi + over)
            if up > b:
                up, acted = b, True
        if math.isfinite(alpha) and alpha + stop >= self.alpha_edge - band:  # nose-up edge: α (the stall)
            b = up_trim + law(alpha, q, self.alpha_edge)
            if up > b:
                up, acted = b, True
        if -(th + stop) >= -(lo - over) - band:             # nose-down edge: θ
            b = up_trim - law(-th, -q, -(lo - over))
            if up < b:
                up, acted = b, True
        return (ail, -up, thr, rud), acted


class SixDofModes(ModeManager):
    """The mode manager with four channels (module docstring): RC 1–4 and MANUAL_CONTROL's
    four axes, FBWA's stick demands and throttle, MANUAL behind :class:`SixDofProtection`."""

    def __init__(self, classical, learned, level_cmd: tuple, pitch_range, *, surfaces, throttle_pwm,
                 protection: SixDofProtection, armed: bool = True, disarmed_command: tuple | None = None,
                 roll_limit_rad: float = math.radians(45.0)):
        super().__init__(classical, learned, PwmMap(), level_cmd, pitch_range, armed=armed,
                         disarmed_command=disarmed_command, throttle_pwm=throttle_pwm, protection=protection)
        self.surfaces = surfaces  # aileron, elevator, rudder: SurfacePwm
        self.sticks: list[tuple[float, float] | None] = [None, None, None, None]  # (value, time) per channel
        self.roll_limit_rad = roll_limit_rad

    # ------------------------------------------------------------------ pilot input
    def rc_override(self, channels, now: float, air_data: bool = True) -> None:
        for i in range(4):
            us = channels[i]
            if us == 0:
                self.sticks[i] = None
            elif 800 <= us <= 2200:
                if i == THROTTLE:
                    value = self.throttle_pwm.to_throttle(us)[0]
                else:
                    value = self.surfaces[(0, 1, None, 2)[i]].to_norm(us)[0]
                self.sticks[i] = (value, now)

    def manual_control(self, m, now: float, air_data: bool = True) -> None:
        for i, raw, scale, lo in ((0, m.y, 1e-3, -1000), (1, m.x, 1e-3, -1000), (2, m.z, 1e-3, 0),
                                  (3, m.r, -1e-3, -1000)):
            if lo <= raw <= 1000:
                self.sticks[i] = (raw * scale, now)

    def _stick(self, i: int, now: float, timeout_s: float) -> float | None:
        v = self.sticks[i]
        return v[0] if v is not None and now - v[1] <= timeout_s else None

    # ------------------------------------------------------------------ one frame
    def step(self, m: SixDofMeasurement, now: float):
        prev = self.previous
        fbwa = self.mode == FBWA and self.armed
        if fbwa:
            m = self._stick_goals(m, now)
        cmd = super().step(m, now)
        thr = self._stick(THROTTLE, now, STICK_TIMEOUT_S) if fbwa and self.mode == FBWA else None
        if thr is not None:  # FBWA: the throttle stick, behind the throttle's limits
            t = self.limits.channels[THROTTLE].apply(thr, prev[THROTTLE], self.limits.dt_s)
            cmd = (cmd[0], cmd[1], float(t), cmd[3])
            self.previous = cmd
        return cmd

    def _stick_goals(self, m: SixDofMeasurement, now: float) -> SixDofMeasurement:
        """FBWA: the roll and pitch sticks that are fresh as angle demands."""
        roll, elev = self._stick(0, now, STICK_TIMEOUT_S), self._stick(1, now, STICK_TIMEOUT_S)
        thr = self._stick(THROTTLE, now, STICK_TIMEOUT_S)
        if roll is None and elev is None and thr is None:
            return m
        phi_g, th_g, v_g = m.goals
        if thr is not None:  # the pilot flies the throttle: no airspeed error for the controller to fly
            v_g = m.s["airspeed_m_s"]
        if roll is not None:
            phi_g = _clip(roll, -1.0, 1.0) * self.roll_limit_rad
        if elev is not None:
            lo, hi = self.pitch_range()
            e = _clip(elev, -1.0, 1.0)
            th_g = -e * hi if e < 0 else e * -lo
        return SixDofMeasurement(m.s, (phi_g, th_g, v_g))

    def _manual(self, m: SixDofMeasurement, now: float):
        target = tuple(v if v is not None else t for v, t in
                       ((self._stick(i, now, MANUAL_INPUT_TIMEOUT_S), self.level_trim[i]) for i in range(4)))
        self.last_raw = target
        try:
            cmd, acted = self.protection.limit(target, m, self.previous)
        except Exception as exc:  # noqa: BLE001 - never fly garbage: hold the surfaces where they are
            log.error("envelope protection failed (%s: %s); holding the previous command", type(exc).__name__, exc)
            cmd, acted = self.previous, True
        if acted and not self.protecting:
            self.events.append(Event("envelope_protection", "MANUAL: envelope protection acting", "warning"))
        self.protecting = acted
        return self.limits.apply(cmd, self.previous)
