"""Longitudinal classical baselines: two outputs (elevator, throttle) behind two limits.

- :class:`LongPID`: pitch-attitude hold (the pitch task's PID structure) plus an
  autothrottle (airspeed hold on the throttle, PI), each with the nominal trim as
  feed-forward and conditional integration near its goal;
- :class:`LongLQR`: one multivariable discrete LQR on the longitudinal state
  (Δu, Δw, q, Δθ) plus the integrals of both errors, designed on the nominal model's
  ``linearize`` (sim/longitudinal.py) and scheduled on the airspeed goal.

Both implement :class:`LongController` (``reset()``, ``command(m, previous) -> (elevator
[rad], throttle)``, before limits); :class:`LongFlightComputer` puts a controller behind
:class:`~rlpilot.autopilot.limits.ElevatorLimits` and
:class:`~rlpilot.autopilot.limits.ThrottleLimits`. Signs as in classical.py: elevator
positive nose down, e = θ_goal − θ, e_V = V_goal − V. Gains, weights and the reasons for
them: docs/evaluation.md, "Longitudinal".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from rlpilot.autopilot.classical import discretise, dlqr, integrate_now
from rlpilot.autopilot.limits import ElevatorLimits, LongLimits, ThrottleLimits
from rlpilot.autopilot.trim_table import TrimTable, trim_table
from rlpilot.sim.aircraft import AircraftConfig, default_config

LONG_CLASSICAL = ("pid", "lqr")

#: Pitch-hold PID (Kp [rad/rad], Ki [1/s], Kd [s]) and autothrottle PI (Kp [1/(m/s)],
#: Ki [1/(m/s·s)]): grid-searched on the longitudinal ``nominal`` scenario (docs).
LONG_PITCH_GAINS = (2.5, 2.0, 0.5)
LONG_THROTTLE_GAINS = (0.6, 0.08)
#: Integrate the pitch error within 1° (closing time 1 s, as the pitch baselines) and the
#: airspeed error within 1 m/s, when not closing it faster than 4 s.
PITCH_BAND_DEG, PITCH_CLOSING_S = 1.0, 1.0
SPEED_BAND_M_S, SPEED_CLOSING_S = 1.0, 4.0
#: LQR weights on (Δu [m/s], Δw [m/s], q [rad/s], Δθ [rad], ∫Δθ [rad·s], ∫ΔV [m]) and on
#: (elevator [rad], throttle); designs at these airspeeds, gains interpolated in V_goal.
LQR_Q = (0.005, 0.0, 0.1, 3.0, 3.0, 0.0001)
LQR_R = (1.0, 0.001)
LQR_SCHEDULE_M_S = (42.0, 46.0, 50.0, 55.0, 60.0)


@dataclass(frozen=True)
class LongMeasurement:
    """What the flight computer knows at one frame (SI): attitude, rate, air data, goals."""

    theta_rad: float
    q_rad_s: float
    airspeed_m_s: float
    alpha_rad: float
    theta_goal_rad: float
    airspeed_goal_m_s: float


class LongController(Protocol):
    """``reset()`` and ``command(m, (elevator_prev, throttle_prev)) -> (elevator, throttle)``."""

    name: str

    def reset(self) -> None: ...

    def command(self, m: LongMeasurement, previous: tuple[float, float]) -> tuple[float, float]: ...


@dataclass(frozen=True)
class LongDesign:
    """What a longitudinal controller is built from: the nominal trim table, the period
    and both command limits."""

    cfg: AircraftConfig
    trim: TrimTable
    dt_s: float
    elevator_limits: ElevatorLimits
    throttle_limits: ThrottleLimits


def long_design(cfg: AircraftConfig | None = None) -> LongDesign:
    cfg = cfg or default_config()
    return LongDesign(cfg, trim_table(cfg), cfg.timing.dt_s, ElevatorLimits.from_config(cfg),
                      ThrottleLimits.from_config(cfg))


class LongFlightComputer:
    """A longitudinal controller behind the elevator and throttle limits; the previous
    commands are its memory."""

    def __init__(self, controller: LongController, elevator_limits: ElevatorLimits,
                 throttle_limits: ThrottleLimits):
        self.controller = controller
        self.elevator_limits, self.throttle_limits = elevator_limits, throttle_limits
        self.previous = (0.0, 0.0)

    def reset(self, elevator_rad: float, throttle: float) -> None:
        self.controller.reset()
        self.previous = (float(elevator_rad), float(throttle))

    def step(self, m: LongMeasurement) -> tuple[float, float]:
        de, thr = self.controller.command(m, self.previous)
        if not (math.isfinite(de) and math.isfinite(thr)):
            raise ValueError(f"{self.controller.name} returned a non-finite command {(de, thr)!r}")
        pe, pt = self.previous
        out = (float(self.elevator_limits.apply(de, pe)), float(self.throttle_limits.apply(thr, pt)))
        self.previous = out
        return out


class LongComputer(LongFlightComputer):
    """A longitudinal controller behind both limits, as the mode manager sees computers."""

    def __init__(self, controller, limits: LongLimits):
        super().__init__(controller, limits.elevator, limits.throttle)
        self._limits = limits

    @property
    def limits(self) -> LongLimits:
        return self._limits

    @limits.setter
    def limits(self, value: LongLimits) -> None:
        self._limits = value
        self.elevator_limits, self.throttle_limits = value.elevator, value.throttle

    def reset(self, initial: tuple[float, float]) -> None:  # type: ignore[override]
        super().reset(*initial)


def _gate(raw: float, limited: float, push: float) -> bool:
    """False when the command is limited and integrating (moving it by ``push``) would push
    it further into the limit (conditional-integration anti-windup)."""
    return not (limited != raw and (raw - limited) * push > 0)


class LongPID:
    """Pitch-attitude hold (PID, derivative on q) and autothrottle (PI on airspeed), each
    with the nominal trim feed-forward: δe_ff at (V measured, θ_goal), throttle_ff at the
    goals."""

    def __init__(self, design: LongDesign | None = None, pitch_gains=LONG_PITCH_GAINS,
                 throttle_gains=LONG_THROTTLE_GAINS, name: str = "pid"):
        self.design = design or long_design()
        self.kp, self.ki, self.kd = (float(g) for g in pitch_gains)
        self.kp_v, self.ki_v = (float(g) for g in throttle_gains)
        if not all(math.isfinite(g) and g >= 0 for g in (self.kp, self.ki, self.kd, self.kp_v, self.ki_v)):
            raise ValueError(f"expected PID gains >= 0, got {pitch_gains!r}, {throttle_gains!r}")
        self.name = name
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0    # ∫e dt [rad·s]
        self.v_integral = 0.0  # ∫e_V dt [m]
        self.v_prev = math.nan

    def command(self, m: LongMeasurement, previous: tuple[float, float]) -> tuple[float, float]:
        d = self.design
        e = m.theta_goal_rad - m.theta_rad
        ev = m.airspeed_goal_m_s - m.airspeed_m_s
        de_ff, _, _ = d.trim.at(m.airspeed_m_s, m.theta_goal_rad)
        _, thr_ff, _ = d.trim.at(m.airspeed_goal_m_s, m.theta_goal_rad)
        de = de_ff - self.kp * e + self.kd * m.q_rad_s - self.ki * self.integral
        thr = thr_ff + self.kp_v * ev + self.ki_v * self.v_integral
        if integrate_now(e, m.q_rad_s, math.radians(PITCH_BAND_DEG), PITCH_CLOSING_S) and \
                _gate(de, d.elevator_limits.apply(de, previous[0]), -e):
            self.integral += e * d.dt_s
        v_dot = 0.0 if self.v_prev != self.v_prev else (m.airspeed_m_s - self.v_prev) / d.dt_s
        self.v_prev = m.airspeed_m_s
        if integrate_now(ev, v_dot, SPEED_BAND_M_S, SPEED_CLOSING_S) and \
                _gate(thr, d.throttle_limits.apply(thr, previous[1]), ev):
            self.v_integral += ev * d.dt_s
        return de, thr


def lqr_gains(cfg: AircraftConfig | None = None, airspeed_m_s: float | None = None,
              q_weights=LQR_Q, r_weights=LQR_R, dt_s: float | None = None) -> np.ndarray:
    """The (2, 6) discrete LQR gain on (Δu, Δw, q, Δθ, ∫Δθ, ∫ΔV) at the level trim of
    ``airspeed_m_s``: ZOH model of ``linearize`` at the control period, the integrals as
    the forward-Euler sums the controller runs (ΔV = cos α*·Δu + sin α*·Δw)."""
    from rlpilot.sim.longitudinal import linearize, trim

    cfg = cfg or default_config()
    dt = dt_s or cfg.timing.dt_s
    t = trim(cfg, airspeed_m_s, 0.0)
    a, b = linearize(cfg, t)
    ad, bd = discretise(np.asarray(a, dtype=float), np.asarray(b, dtype=float), dt)
    aa = np.zeros((6, 6))
    aa[:4, :4] = ad
    aa[4, 3], aa[4, 4] = dt, 1.0
    aa[5, 0], aa[5, 1], aa[5, 5] = dt * math.cos(t.alpha_rad), dt * math.sin(t.alpha_rad), 1.0
    ba = np.zeros((6, 2))
    ba[:4] = bd
    qm, rm = np.diag(np.asarray(q_weights, dtype=float)), np.diag(np.asarray(r_weights, dtype=float))
    if qm.shape != (6, 6) or rm.shape != (2, 2) or np.any(np.diag(qm) < 0) or np.any(np.diag(rm) <= 0):
        raise ValueError(f"expected 6 weights >= 0 and 2 > 0, got {q_weights!r}, {r_weights!r}")
    return dlqr(aa, ba, qm, rm)


class LongLQR:
    """u = u_trim(goals) − K(V_goal)·(Δu, Δw, q, Δθ, ∫Δθ, ∫ΔV), K interpolated over the
    designs at :data:`LQR_SCHEDULE_M_S`; the integrals run under the same conditional
    integration as :class:`LongPID` (near the goal, not closing fast, not into a limit)."""

    def __init__(self, design: LongDesign | None = None, q_weights=LQR_Q, r_weights=LQR_R,
                 schedule_m_s=LQR_SCHEDULE_M_S, name: str = "lqr"):
        self.design = design or long_design()
        self.schedule = np.asarray(schedule_m_s, dtype=float)
        self.gains = np.stack([lqr_gains(self.design.cfg, float(v), q_weights, r_weights, self.design.dt_s)
                               for v in self.schedule])
        self.weights = (tuple(q_weights), tuple(r_weights))
        self.name = name
        self._k: tuple[float, Any] | None = None
        self.reset()

    def gain(self, airspeed_goal_m_s: float) -> np.ndarray:
        """The (2, 6) gain at the airspeed goal (linear between the design points)."""
        s = self.schedule
        v = min(max(airspeed_goal_m_s, s[0]), s[-1])
        i = int(min(np.searchsorted(s, v, side="right") - 1, len(s) - 2))
        f = (v - s[i]) / (s[i + 1] - s[i])
        return (1 - f) * self.gains[i] + f * self.gains[i + 1]

    def reset(self) -> None:
        self.integral = 0.0    # ∫(θ − θ_goal) dt [rad·s]
        self.v_integral = 0.0  # ∫(V − V_goal) dt [m]
        self.v_prev = math.nan

    def command(self, m: LongMeasurement, previous: tuple[float, float]) -> tuple[float, float]:
        d = self.design
        vg, tg = m.airspeed_goal_m_s, m.theta_goal_rad
        if self._k is None or self._k[0] != vg:
            self._k = (vg, [[float(x) for x in row] for row in self.gain(vg)])
        k = self._k[1]
        de0, thr0, a0 = d.trim.at(vg, tg)
        v, a = m.airspeed_m_s, m.alpha_rad
        x = (v * math.cos(a) - vg * math.cos(a0), v * math.sin(a) - vg * math.sin(a0), m.q_rad_s,
             m.theta_rad - tg, self.integral, self.v_integral)
        de = de0 - sum(ki * xi for ki, xi in zip(k[0], x))
        thr = thr0 - sum(ki * xi for ki, xi in zip(k[1], x))
        e, ev = -x[3], vg - v
        if integrate_now(e, m.q_rad_s, math.radians(PITCH_BAND_DEG), PITCH_CLOSING_S):
            push = (-k[0][4] * -e, -k[1][4] * -e)  # what integrating moves each command by
            if _gate(de, d.elevator_limits.apply(de, previous[0]), push[0]) and \
                    _gate(thr, d.throttle_limits.apply(thr, previous[1]), push[1]):
                self.integral -= e * d.dt_s
        v_dot = 0.0 if self.v_prev != self.v_prev else (v - self.v_prev) / d.dt_s
        self.v_prev = v
        if integrate_now(ev, v_dot, SPEED_BAND_M_S, SPEED_CLOSING_S):
            push = (-k[0][5] * -ev, -k[1][5] * -ev)
            if _gate(de, d.elevator_limits.apply(de, previous[0]), push[0]) and \
                    _gate(thr, d.throttle_limits.apply(thr, previous[1]), push[1]):
                self.v_integral -= ev * d.dt_s
        return de, thr


def make_long_controller(name: str, cfg: AircraftConfig | None = None, **kwargs: Any) -> LongController:
    """``pid`` or ``lqr`` for the longitudinal model, designed on ``cfg``'s nominal model."""
    design = long_design(cfg)
    if name == "pid":
        return LongPID(design, **kwargs)
    if name == "lqr":
        return LongLQR(design, **kwargs)
    raise ValueError(f"expected a longitudinal controller in {', '.join(LONG_CLASSICAL)}, got {name!r}")
