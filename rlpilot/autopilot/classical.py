"""Classical baselines behind the same :class:`~rlpilot.autopilot.controllers.Controller`
interface as the learned policy: a PID and an LQR with integral action.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlpilot.autopilot.controllers import Measurement
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.sim.aircraft import AircraftConfig, default_config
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

#: LQR weights on (theta - goal [rad], q [rad/s], ∫(theta - goal) [rad·s]) and on the
#: elevator [rad], for the discrete design at the control period. Chosen by a grid
#: search like the PID's: heavier theta or integral weights settle the nominal steps
#: faster but limit-cycle against the rate limit once a 50 ms servo lag is added.
LQR_Q = (3.0, 0.1, 3.0)
LQR_R = 1.0
LQR_BAND_DEG = 1.0
LQR_CLOSING_TIME_S = 1.0


@dataclass(frozen=True)
class Design:
    """What a controller was built from: nominal plant, control period, command limits."""

    params: PlantParams
    dt_s: float
    limits: ElevatorLimits


def resolve_design(cfg: AircraftConfig | None = None, params: PlantParams | None = None,
                   dt_s: float | None = None, limits: ElevatorLimits | None = None) -> Design:
    """Fill in the nominal plant, period and limits from ``cfg`` (default: the shipped
    aircraft) wherever they are not given explicitly."""
    if cfg is not None and not isinstance(cfg, AircraftConfig):
        raise TypeError(f"expected cfg to be an AircraftConfig, got {type(cfg).__name__}")
    cfg = cfg or default_config()
    params = params if params is not None else PlantParams.from_config(cfg)
    dt = float(dt_s) if dt_s is not None else cfg.timing.dt_s
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"expected a control period dt_s > 0, got {dt_s!r}")
    if limits is None:
        act = cfg.actuator
        limits = ElevatorLimits.from_degrees(act.limit_deg, act.rate_limit_deg_s, dt)
    return Design(params, dt, limits)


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


def _limited(limits: ElevatorLimits, raw: float, previous: float) -> float:
    return float(limits.apply(raw, previous))


class PID:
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
        if not integral_band_deg > 0:
            raise ValueError(f"expected integral_band_deg > 0, got {integral_band_deg!r}")
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.design = design or resolve_design()
        self.anti_windup = anti_windup
        if tracking_time_s is None:
            ti = self.kp / self.ki if self.ki > 0 else math.inf
            td = self.kd / self.kp if self.kp > 0 else 0.0
            tracking_time_s = math.sqrt(ti * td) if td > 0 else ti
        self.tracking_time_s = float(tracking_time_s)
        if not closing_time_s >= 0:
            raise ValueError(f"expected closing_time_s >= 0, got {closing_time_s!r}")
        self.integral_band_rad = math.radians(integral_band_deg)
        self.closing_time_s = float(closing_time_s)
        self.feedforward = feedforward
        self.name = name
        self.integral = 0.0  # ∫e dt [rad·s]
        self.last_raw = 0.0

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
    def reset(self) -> None:
        """Clear the integrator."""
        self.integral = 0.0
        self.last_raw = 0.0

    def command(self, m: Measurement, previous_command_rad: float) -> float:
        """Elevator command [rad] (before limits) for measurement ``m``."""
        d = self.design
        e = m.theta_goal_rad - m.theta_rad
        ff = float(trim_elevator(m.theta_goal_rad, d.params)) if self.feedforward else 0.0
        base = ff - self.kp * e + self.kd * m.q_rad_s
        raw = base - self.ki * self.integral
        # integrator update for the next frame (this frame used the current state)
        if self.ki > 0 and integrate_now(e, m.q_rad_s, self.integral_band_rad, self.closing_time_s):
            if self.anti_windup == "back_calculation":
                lim = _limited(d.limits, raw, previous_command_rad)
                self.integral += d.dt_s * (e + (raw - lim) / (self.ki * self.tracking_time_s))
            else:
                new_integral = self.integral + e * d.dt_s
                if self.anti_windup == "clamp":
                    lim = _limited(d.limits, raw, previous_command_rad)
                    # skip when limited and integrating pushes further into the limit
                    # (integrating e moves the command by -Ki*e*dt)
                    if lim != raw and (raw - lim) * e < 0:
                        new_integral = self.integral
                self.integral = new_integral
        self.last_raw = raw
        return raw

    def __repr__(self) -> str:
        return (f"PID(name={self.name!r}, kp={self.kp}, ki={self.ki}, kd={self.kd}, "
                f"anti_windup={self.anti_windup!r}, band_deg={math.degrees(self.integral_band_rad):g})")


def discretise(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of x' = A x + B u at period ``dt``: the matrix
    exponential of the block matrix [[A, B], [0, 0]] (what ``scipy.signal.cont2discrete``
    does for ``method="zoh"``; a test holds them equal). scipy.linalg, not scipy.signal:
    importing scipy.signal costs the flight computer about 0.5 s at start (it pulls in
    scipy.stats), for this one call."""
    from scipy.linalg import expm

    n, m = a.shape[0], b.shape[1]
    blk = np.zeros((n + m, n + m))
    blk[:n, :n] = a
    blk[:n, n:] = b
    e = expm(blk * dt)
    return e[:n, :n], e[:n, n:]


def dlqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Discrete LQR gain K (u = -K x) of x[k+1] = A x[k] + B u[k] for the cost
    sum(x'Qx + u'Ru): ``scipy.linalg.solve_discrete_are`` and K = (R + B'PB)^-1 B'PA."""
    from scipy.linalg import solve_discrete_are

    p = solve_discrete_are(a, b, q, r)
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)


def with_integrator(a: np.ndarray, b: np.ndarray, dt_s: float | None) -> tuple[np.ndarray, np.ndarray]:
    """The pitch model augmented with the tracking integral as a third state: its discrete
    forward-Euler sum (``dt_s``, what the controller runs) or, with ``dt_s`` None, the
    continuous ∫ (theta - goal) dt."""
    aa = np.zeros((3, 3))
    aa[:2, :2] = a
    ba = np.zeros((3, 1))
    ba[:2] = b
    if dt_s is None:
        aa[2, 0] = 1.0
    else:
        aa[2, 0] = dt_s
        aa[2, 2] = 1.0
    return aa, ba


def lqr_gain(params: PlantParams, dt_s: float, q_weights=LQR_Q, r_weight: float = LQR_R,
             discrete: bool = True) -> np.ndarray:
    """LQR gain K (shape (3,)) on x = (theta - goal, q, ∫(theta - goal) dt).

    The plant is :func:`~rlpilot.sim.dynamics.linearised` (exact: the pure-pitch model is
    linear) around the trim of the goal. ``discrete`` (default) solves the discrete
    Riccati equation of the ZOH model at ``dt_s`` with the integrator as the forward-Euler
    sum the controller actually runs (:func:`dlqr`); otherwise the continuous one.
    """
    from scipy.linalg import solve_continuous_are

    a, b, _ = linearised(params)
    qm = np.diag(np.asarray(q_weights, dtype=float))
    rm = np.array([[float(r_weight)]])
    if qm.shape != (3, 3) or np.any(np.diag(qm) < 0) or not r_weight > 0:
        raise ValueError(f"expected 3 weights >= 0 and r > 0, got {q_weights!r}, {r_weight!r}")
    if discrete:
        aa, ba = with_integrator(*discretise(a, b, dt_s), dt_s)
        k = dlqr(aa, ba, qm, rm)
    else:
        aa, ba = with_integrator(a, b, None)
        p = solve_continuous_are(aa, ba, qm, rm)
        k = np.linalg.solve(rm, ba.T @ p)
    return k.ravel()


class LQR:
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
        if not integral_band_deg > 0:
            raise ValueError(f"expected integral_band_deg > 0, got {integral_band_deg!r}")
        self.k_theta, self.k_q, self.k_int = (float(v) for v in k)
        self.design = design or resolve_design()
        if not closing_time_s >= 0:
            raise ValueError(f"expected closing_time_s >= 0, got {closing_time_s!r}")
        self.integral_band_rad = math.radians(integral_band_deg)
        self.integral_limit_rad = math.radians(integral_limit_deg)
        self.closing_time_s = float(closing_time_s)
        self.weights = weights
        self.name = name
        self.integral = 0.0  # ∫(theta - goal) dt [rad·s]
        self.last_raw = 0.0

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

    def reset(self) -> None:
        """Clear the integrator."""
        self.integral = 0.0
        self.last_raw = 0.0

    def command(self, m: Measurement, previous_command_rad: float) -> float:
        """Elevator command [rad] (before limits) for measurement ``m``."""
        d = self.design
        x0 = m.theta_rad - m.theta_goal_rad
        ff = float(trim_elevator(m.theta_goal_rad, d.params))
        raw = ff - self.k_theta * x0 - self.k_q * m.q_rad_s - self.k_int * self.integral
        if self.k_int != 0.0 and integrate_now(-x0, m.q_rad_s, self.integral_band_rad,
                                               self.closing_time_s):
            lim = _limited(d.limits, raw, previous_command_rad)
            # integrating x0 moves the command by -k_int*x0*dt
            if not (lim != raw and (raw - lim) * (-self.k_int * x0) > 0):
                cap = self.integral_limit_rad / abs(self.k_int)
                self.integral = min(max(self.integral + x0 * d.dt_s, -cap), cap)
        self.last_raw = raw
        return raw

    def __repr__(self) -> str:
        return (f"LQR(name={self.name!r}, K=({self.k_theta:.4g}, {self.k_q:.4g}, {self.k_int:.4g}), "
                f"band_deg={math.degrees(self.integral_band_rad):g})")
