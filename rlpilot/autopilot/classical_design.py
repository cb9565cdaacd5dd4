"""What the classical controllers (:mod:`rlpilot.autopilot.classical`) are built from: the
nominal model, the control period and the command limits (:class:`Design` for pure pitch,
:class:`LongDesign` for the longitudinal model), and their LQR designs: the ZOH
discretisation, the discrete Riccati gain and the gains of both models' LQRs with their
weights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rlpilot.autopilot.limits import ElevatorLimits, ThrottleLimits
from rlpilot.autopilot.trim_table import TrimTable, trim_table
from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.dynamics import PlantParams, linearised

#: LQR weights on (theta - goal [rad], q [rad/s], ∫(theta - goal) [rad·s]) and on the
#: elevator [rad], for the discrete design at the control period. Chosen by a grid
#: search like the PID's: heavier theta or integral weights settle the nominal steps
#: faster but limit-cycle against the rate limit once a 50 ms servo lag is added.
LQR_Q = (3.0, 0.1, 3.0)
LQR_R = 1.0
#: LQR weights on (Δu [m/s], Δw [m/s], q [rad/s], Δθ [rad], ∫Δθ [rad·s], ∫ΔV [m]) and on
#: (elevator [rad], throttle); designs at these airspeeds, gains interpolated in V_goal.
LONG_LQR_Q = (0.005, 0.0, 0.1, 3.0, 3.0, 0.0001)
LONG_LQR_R = (1.0, 0.001)
LQR_SCHEDULE_M_S = (42.0, 46.0, 50.0, 55.0, 60.0)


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


def lqr_gains(cfg: AircraftConfig | None = None, airspeed_m_s: float | None = None,
              q_weights=LONG_LQR_Q, r_weights=LONG_LQR_R, dt_s: float | None = None) -> np.ndarray:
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

