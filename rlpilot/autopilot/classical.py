"""Classical baselines behind the same :class:`~rlpilot.autopilot.controllers.Controller`
interface as the learned policy: a PID and an LQR with integral action for pure pitch,
and the longitudinal model's pair (below).

Both return an elevator command [rad] *before* limits; the
:class:`~rlpilot.autopilot.controllers.FlightComputer` saturates and rate-limits it exactly
as it does a policy's. Both know the limits too, for their anti-windup logic only.

Signs (docs/design.md): the elevator is positive trailing edge down (nose-down moment,
``cm_de < 0``), the tracking error is ``e = theta_goal - theta`` (positive: nose up
needed). A positive error therefore needs a *negative* elevator change::

    PID:  de = de_trim(goal) - (Kp*e + Ki*∫e dt) + Kd*q          (derivative on measurement)
    LQR:  de = de_trim(goal) - K · (theta - goal, q, ∫(theta - goal) dt)

``de_trim(goal)`` is :func:`rlpilot.sim.dynamics.trim_elevator` of the goal on the nominal
plant (feed-forward: the steady elevator that holds the goal, so the integrator only has
to correct model error). Gains are in SI: Kp [rad elevator / rad error], Ki [1/s],
Kd [s] (rad elevator per rad/s of pitch rate).

Anti-windup:

- ``clamp`` (conditional integration): the integrator does not move in a frame in which
  the command is limited (saturation or rate limit) and integrating would push the
  command further into the limit;
- ``back_calculation``: the integrator is pulled toward the limited command with
  tracking time constant ``Tt`` (Åström & Hägglund), ``dI/dt = e + (u - u_lim)/(Ki*Tt)``.

Either is combined with *conditional integration* near the goal
(:func:`integrate_now`): the integrator runs only while ``|e| < band`` and the aircraft
is not already closing the error quickly (it would need at least ``closing_time_s`` at
its current pitch rate). A step therefore never winds the integrator up — it only
removes the steady error left by model error or disturbances, after the transient.
The tuned PID and the LQR use a 1° band and a 1 s closing time; the seed PID integrates
always (band ∞, closing time 0), as a MATLAB-tuned PID would. Why 1° and not the
0.5° of docs/findings: on the ``perturbed`` scenario's ``soft`` plant the proportional
loop alone leaves 0.58° of error, which a 0.5° band never lets the integrator see.

The longitudinal model's baselines return ``(elevator [rad], throttle)`` before limits
(:class:`~rlpilot.autopilot.limits.LongLimits`; signs as above, ``e_V = V_goal − V``;
gains and weights: docs/evaluation.md, "Longitudinal"): :class:`LongPID`, pitch hold plus
an autothrottle (PI on airspeed), each with the nominal trim as feed-forward and
conditional integration near its goal; :class:`LongLQR`, one discrete LQR on (Δu, Δw, q,
Δθ) and both error integrals, scheduled on the airspeed goal. The designs and LQR gains of
both models: :mod:`rlpilot.autopilot.classical_design`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rlpilot.autopilot.classical_design import (LONG_LQR_Q, LONG_LQR_R, LQR_Q, LQR_R, LQR_SCHEDULE_M_S, Design,
                                                LongDesign, discretise, long_design, lqr_gain, lqr_gains,
                                                resolve_design, with_integrator)
from rlpilot.autopilot.controllers import Measurement
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.dynamics import PlantParams, linearised, trim_elevator

ANTI_WINDUP = ("clamp", "back_calculation", "none")

#: The thesis' MATLAB PID-tuner gains (seed §5.3): Kp, Ki, Kd (SI, see module docstring).
SEED_GAINS = (0.9059, 0.2738, 0.4407)

#: rlpilot's PID for the default flight condition (V = 50 m/s, Cmq on), from a grid
#: search on the ``nominal`` scenario (shortest worst-case settling time with < 2 %
#: overshoot under the ±15° / 60°/s limits) that also had to stay stable and settle on
#: ``perturbed`` (±20 % aero, 50 ms servo lag). Figures: docs/evaluation.md.
TUNED_GAINS = (1.6, 1.5, 0.4)
TUNED_BAND_DEG = 1.0
TUNED_CLOSING_TIME_S = 1.0
LQR_BAND_DEG = 1.0
LQR_CLOSING_TIME_S = 1.0

LONG_CLASSICAL = ("pid", "lqr")

#: Pitch-hold PID (Kp [rad/rad], Ki [1/s], Kd [s]) and autothrottle PI (Kp [1/(m/s)],
#: Ki [1/(m/s·s)]): grid-searched on the longitudinal ``nominal`` scenario (docs).
LONG_PITCH_GAINS = (2.5, 2.0, 0.5)
LONG_THROTTLE_GAINS = (0.6, 0.08)
#: Integrate the pitch error within 1° (closing time 1 s, as the pitch baselines) and the
#: airspeed error within 1 m/s, when not closing it faster than 4 s.
PITCH_BAND_DEG, PITCH_CLOSING_S = 1.0, 1.0
SPEED_BAND_M_S, SPEED_CLOSING_S = 1.0, 4.0


def integrate_now(error_rad: float, q_rad_s: float, band_rad: float, closing_time_s: float) -> bool:
    """Conditional integration gate: True while ``|e| < band`` and the aircraft is not
    already closing the error fast, i.e. it would need at least ``closing_time_s`` to close
    ``e`` at its current pitch rate (``closing_rate * T <= |e|``; ``T = 0``: band only).

    ``e = theta_goal - theta``; the error shrinks at ``q*sign(e)`` [rad/s]. Integrating
    only near a quasi-steady state keeps the integrator out of the step transient (no
    overshoot from integrated approach error) yet lets it remove a steady model error.
    """
    if not abs(error_rad) < band_rad:
        return False
    closing = q_rad_s if error_rad > 0 else -q_rad_s
    return closing * closing_time_s <= abs(error_rad)


def _gate(raw: float, limited: float, push: float) -> bool:
    """False when the command is limited and integrating (moving it by ``push``) would push
    it further into the limit (conditional-integration anti-windup)."""
    return not (limited != raw and (raw - limited) * push > 0)


class _Integrating:
    """What the pitch PID and LQR share: the design, the conditional-integration options,
    the name and the integrator (``integral``: ∫e dt for the PID, ∫(theta - goal) dt for the
    LQR [rad·s])."""

    def _setup(self, design: Design | None, integral_band_deg: float, closing_time_s: float, name: str) -> None:
        if not integral_band_deg > 0:
            raise ValueError(f"expected integral_band_deg > 0, got {integral_band_deg!r}")
        if not closing_time_s >= 0:
            raise ValueError(f"expected closing_time_s >= 0, got {closing_time_s!r}")
        self.design = design or resolve_design()
        self.integral_band_rad = math.radians(integral_band_deg)
        self.closing_time_s = float(closing_time_s)
        self.name = name
        self.reset()

    def reset(self) -> None:
        """Clear the integrator."""
        self.integral = 0.0
        self.last_raw = 0.0


class PID(_Integrating):
    """PID pitch controller with trim feed-forward, derivative on the measured pitch rate
    and anti-windup.

    Parameters
    ----------
    kp, ki, kd
        Gains: Kp [rad/rad], Ki [1/s] (rad elevator per rad·s of error), Kd [s].
    design
        Nominal plant (for the trim feed-forward), control period and command limits
        (for anti-windup), see :func:`resolve_design`.
    anti_windup
        ``clamp`` (conditional integration, default), ``back_calculation`` or ``none``.
    tracking_time_s
        Back-calculation time constant Tt [s]; default ``sqrt(Ti*Td)`` (Ti = Kp/Ki,
        Td = Kd/Kp), or Ti when Kd = 0.
    integral_band_deg
        Integrate only while |e| is below this [deg]; ``inf`` (default) = always.
    closing_time_s
        Integrate only when closing the error at the current pitch rate would take at
        least this long [s] (0, the default: no such condition), see :func:`integrate_now`.
    feedforward
        Add the nominal trim elevator of the goal (default True).
    """

    def __init__(self, kp: float, ki: float, kd: float, design: Design | None = None, *,
                 anti_windup: str = "clamp", tracking_time_s: float | None = None,
                 integral_band_deg: float = math.inf, closing_time_s: float = 0.0,
                 feedforward: bool = True, name: str = "pid"):
        for label, v in (("kp", kp), ("ki", ki), ("kd", kd)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"expected PID gain {label} >= 0 (finite), got {v!r}")
        if anti_windup not in ANTI_WINDUP:
            raise ValueError(f"expected anti_windup in {ANTI_WINDUP}, got {anti_windup!r}")
        self._setup(design, integral_band_deg, closing_time_s, name)
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.anti_windup = anti_windup
        if tracking_time_s is None:
            ti = self.kp / self.ki if self.ki > 0 else math.inf
            td = self.kd / self.kp if self.kp > 0 else 0.0
            tracking_time_s = math.sqrt(ti * td) if td > 0 else ti
        self.tracking_time_s = float(tracking_time_s)
        self.feedforward = feedforward

    # -- presets ----------------------------------------------------------------------
    @classmethod
    def seed(cls, cfg: AircraftConfig | None = None, params: PlantParams | None = None,
             dt_s: float | None = None, limits: ElevatorLimits | None = None,
             **options: Any) -> "PID":
        """The thesis' MATLAB gains (Kp 0.9059, Ki 0.2738, Kd 0.4407) with trim
        feed-forward and conditional-integration anti-windup."""
        options.setdefault("name", "pid_seed")
        return cls(*SEED_GAINS, resolve_design(cfg, params, dt_s, limits), **options)

    @classmethod
    def tuned(cls, cfg: AircraftConfig | None = None, params: PlantParams | None = None,
              dt_s: float | None = None, limits: ElevatorLimits | None = None,
              **options: Any) -> "PID":
        """rlpilot's gains for the default flight condition (:data:`TUNED_GAINS`),
        integrating only within :data:`TUNED_BAND_DEG` of the goal and when not closing
        fast (:data:`TUNED_CLOSING_TIME_S`), see :func:`integrate_now`."""
        options.setdefault("name", "pid")
        options.setdefault("integral_band_deg", TUNED_BAND_DEG)
        options.setdefault("closing_time_s", TUNED_CLOSING_TIME_S)
        return cls(*TUNED_GAINS, resolve_design(cfg, params, dt_s, limits), **options)

    # -- Controller protocol ------------------------------------------------------------
    def command(self, m: Measurement, previous_command_rad: float) -> float:
        """Elevator command [rad] (before limits) for measurement ``m``."""
        d = self.design
        e = m.theta_goal_rad - m.theta_rad
        ff = float(trim_elevator(m.theta_goal_rad, d.params)) if self.feedforward else 0.0
        base = ff - self.kp * e + self.kd * m.q_rad_s
        raw = base - self.ki * self.integral
        # integrator update for the next frame (this frame used the current state)
        if self.ki > 0 and integrate_now(e, m.q_rad_s, self.integral_band_rad, self.closing_time_s):
            lim = float(d.limits.apply(raw, previous_command_rad))
            if self.anti_windup == "back_calculation":
                self.integral += d.dt_s * (e + (raw - lim) / (self.ki * self.tracking_time_s))
            elif self.anti_windup == "none" or _gate(raw, lim, -e):  # integrating e moves it by -Ki*e*dt
                self.integral += e * d.dt_s
        self.last_raw = raw
        return raw

    def __repr__(self) -> str:
        return (f"PID(name={self.name!r}, kp={self.kp}, ki={self.ki}, kd={self.kd}, "
                f"anti_windup={self.anti_windup!r}, band_deg={math.degrees(self.integral_band_rad):g})")


class LQR(_Integrating):
    """State feedback on (theta - goal, q, ∫(theta - goal)) with trim feed-forward.

    ``de = de_trim(goal) - K · x`` with ``K`` from :func:`lqr_gain`. The integrator runs
    only while :func:`integrate_now` allows it (within ``integral_band_deg`` of the goal
    and not closing faster than ``closing_time_s``: a step never winds it up, so it only
    removes the steady-state error left by model error or disturbances) and not in a
    frame where the command is limited and integrating would push it further into the
    limit. Its contribution is clipped to ±``integral_limit_deg`` of elevator.
    """

    def __init__(self, gain: Any, design: Design | None = None, *,
                 integral_band_deg: float = LQR_BAND_DEG,
                 closing_time_s: float = LQR_CLOSING_TIME_S,
                 integral_limit_deg: float = 15.0,
                 name: str = "lqr", weights: tuple[Any, float] | None = None):
        k = np.asarray(gain, dtype=float).ravel()
        if k.shape != (3,) or not np.all(np.isfinite(k)):
            raise ValueError(f"expected 3 finite LQR gains (theta, q, integral), got {gain!r}")
        self._setup(design, integral_band_deg, closing_time_s, name)
        self.k_theta, self.k_q, self.k_int = (float(v) for v in k)
        self.integral_limit_rad = math.radians(integral_limit_deg)
        self.weights = weights

    @classmethod
    def design(cls, cfg: AircraftConfig | None = None, params: PlantParams | None = None,
               dt_s: float | None = None, limits: ElevatorLimits | None = None,
               q_weights=LQR_Q, r_weight: float = LQR_R, discrete: bool = True,
               **options: Any) -> "LQR":
        """Design from the linearised nominal plant with weights ``q_weights`` on
        (theta - goal [rad], q [rad/s], integral [rad·s]) and ``r_weight`` on the elevator."""
        d = resolve_design(cfg, params, dt_s, limits)
        k = lqr_gain(d.params, d.dt_s, q_weights, r_weight, discrete)
        return cls(k, d, weights=(tuple(q_weights), r_weight), **options)

    @property
    def gain(self) -> np.ndarray:
        return np.array([self.k_theta, self.k_q, self.k_int])

    def closed_loop_poles(self) -> np.ndarray:
        """Eigenvalues of the discrete closed loop (inside the unit circle when stable)."""
        a, b, _ = linearised(self.design.params)
        dt = self.design.dt_s
        aa, ba = with_integrator(*discretise(a, b, dt), dt)
        return np.linalg.eigvals(aa - ba @ self.gain[None, :])

    def command(self, m: Measurement, previous_command_rad: float) -> float:
        """Elevator command [rad] (before limits) for measurement ``m``."""
        d = self.design
        x0 = m.theta_rad - m.theta_goal_rad
        ff = float(trim_elevator(m.theta_goal_rad, d.params))
        raw = ff - self.k_theta * x0 - self.k_q * m.q_rad_s - self.k_int * self.integral
        if self.k_int != 0.0 and integrate_now(-x0, m.q_rad_s, self.integral_band_rad,
                                               self.closing_time_s):
            # integrating x0 moves the command by -k_int*x0*dt
            if _gate(raw, float(d.limits.apply(raw, previous_command_rad)), -self.k_int * x0):
                cap = self.integral_limit_rad / abs(self.k_int)
                self.integral = min(max(self.integral + x0 * d.dt_s, -cap), cap)
        self.last_raw = raw
        return raw

    def __repr__(self) -> str:
        return (f"LQR(name={self.name!r}, K=({self.k_theta:.4g}, {self.k_q:.4g}, {self.k_int:.4g}), "
                f"band_deg={math.degrees(self.integral_band_rad):g})")


class _Integrals:
    """A longitudinal controller's two error integrals and the airspeed it differentiates."""

    def reset(self) -> None:
        self.integral = 0.0    # ∫e dt (PID), ∫(θ − θ_goal) dt (LQR) [rad·s]
        self.v_integral = 0.0  # ∫e_V dt (PID), ∫(V − V_goal) dt (LQR) [m]
        self.v_prev = math.nan

    def _v_dot(self, v: float, dt_s: float) -> float:
        v_dot = 0.0 if self.v_prev != self.v_prev else (v - self.v_prev) / dt_s
        self.v_prev = v
        return v_dot


class LongPID(_Integrals):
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

    def command(self, m: Measurement, previous: tuple[float, float]) -> tuple[float, float]:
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
        if integrate_now(ev, self._v_dot(m.airspeed_m_s, d.dt_s), SPEED_BAND_M_S, SPEED_CLOSING_S) and \
                _gate(thr, d.throttle_limits.apply(thr, previous[1]), ev):
            self.v_integral += ev * d.dt_s
        return de, thr


class LongLQR(_Integrals):
    """u = u_trim(goals) − K(V_goal)·(Δu, Δw, q, Δθ, ∫Δθ, ∫ΔV), K interpolated over the
    designs at :data:`LQR_SCHEDULE_M_S`; the integrals run under the same conditional
    integration as :class:`LongPID` (near the goal, not closing fast, not into a limit)."""

    def __init__(self, design: LongDesign | None = None, q_weights=LONG_LQR_Q, r_weights=LONG_LQR_R,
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

    def _free(self, de: float, thr: float, previous: tuple[float, float], col: int, err: float) -> bool:
        """Integrating ``err`` (state ``col``) pushes neither command further into its limit."""
        k, d = self._k[1], self.design
        return _gate(de, d.elevator_limits.apply(de, previous[0]), -k[0][col] * -err) and \
            _gate(thr, d.throttle_limits.apply(thr, previous[1]), -k[1][col] * -err)

    def command(self, m: Measurement, previous: tuple[float, float]) -> tuple[float, float]:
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
        if integrate_now(e, m.q_rad_s, math.radians(PITCH_BAND_DEG), PITCH_CLOSING_S) and \
                self._free(de, thr, previous, 4, e):
            self.integral -= e * d.dt_s
        if integrate_now(ev, self._v_dot(v, d.dt_s), SPEED_BAND_M_S, SPEED_CLOSING_S) and \
                self._free(de, thr, previous, 5, ev):
            self.v_integral -= ev * d.dt_s
        return de, thr


def make_long_controller(name: str, cfg: AircraftConfig | None = None, **kwargs: Any) -> LongPID | LongLQR:
    """``pid`` or ``lqr`` for the longitudinal model, designed on ``cfg``'s nominal model."""
    design = long_design(cfg)
    if name == "pid":
        return LongPID(design, **kwargs)
    if name == "lqr":
        return LongLQR(design, **kwargs)
    raise ValueError(f"expected a longitudinal controller in {', '.join(LONG_CLASSICAL)}, got {name!r}")
