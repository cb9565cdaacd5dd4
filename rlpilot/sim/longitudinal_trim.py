"""Trim, linearisation, modes and the engine's bounds of the longitudinal model.

- :func:`trim`: airspeed and flight-path angle -> alpha, theta, elevator, throttle (q = 0,
  no gust); :func:`trim_arrays` is the same solver on arrays (a batch's per-aircraft trims).
- :func:`linearize`: (A, B) at a trim for states [u, w, q, theta], inputs [elevator, throttle]
  (x and h do not feed back: rho is constant); :func:`modes`: short period and phugoid.
- :func:`holdable_pitch_range`: the steady pitch the engine holds at constant airspeed.
- :func:`speed_change_time_s`: the physical bound of an airspeed change at constant pitch.

The trim solves, in wind axes with theta = alpha + gamma and Cm = 0 (elevator from alpha)::

    T cos(alpha) - D(alpha) - W sin(gamma) = 0
    T sin(alpha) + L(alpha) - W cos(gamma) = 0

by a fixed-point iteration on alpha (the lift equation is linear in alpha once the elevator is
eliminated; T sin(alpha) is a small correction): 40 iterations converge to the last bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.longitudinal_model import (LongParams, abs_, atan2_, long_rates, sincos,
                                            thrust_n)

Number = Any
TRIM_ITERATIONS = 40


@dataclass(frozen=True)
class LongTrim:
    """A steady, wings-level flight condition (SI, rad): q = 0, no gust."""

    airspeed_m_s: Number
    gamma_rad: Number
    alpha_rad: Number
    theta_rad: Number
    elevator_rad: Number
    throttle: Number
    thrust_n: Number
    u: Number
    w: Number


def _aero_at(alpha: Number, p: LongParams, qs: Number) -> tuple[Number, Number, Number]:
    """(elevator with Cm = 0 at q = 0, lift [N], drag [N]) at ``alpha``."""
    de = -(p.cm0 + p.cm_alpha * alpha) / p.cm_de
    cl = p.cl0 + p.cl_alpha * alpha + p.cl_de * de
    cd = p.cd0 + p.cd_alpha * alpha + p.k_induced * cl * cl + p.cd_de * abs_(de)
    return de, qs * cl, qs * cd


def _lift_slope(p: LongParams) -> tuple[Number, Number]:
    """CL = a + b alpha with the elevator at its moment trim."""
    return p.cl0 - p.cl_de * p.cm0 / p.cm_de, p.cl_alpha - p.cl_de * p.cm_alpha / p.cm_de


def trim_arrays(p: LongParams, airspeed_m_s: Number, gamma_rad: Number) -> LongTrim:
    """The trim on floats or arrays, unchecked (throttle may fall outside 0..1)."""
    v = airspeed_m_s
    weight = p.mass_kg * p.gravity_m_s2
    qs = p.half_rho_s * v * v
    sg, cg = sincos(gamma_rad)
    a, b = _lift_slope(p)
    alpha = 0.0 * qs
    for _ in range(TRIM_ITERATIONS):
        _, _, drag = _aero_at(alpha, p, qs)
        sa, ca = sincos(alpha)
        thrust = (drag + weight * sg) / ca
        alpha = ((weight * cg - thrust * sa) / qs - a) / b
    de, _, drag = _aero_at(alpha, p, qs)
    sa, ca = sincos(alpha)
    thrust = (drag + weight * sg) / ca
    throttle = thrust / thrust_n(1.0, v, p)
    return LongTrim(v, gamma_rad, alpha, alpha + gamma_rad, de, throttle, thrust, v * ca, v * sa)


def trim(cfg: AircraftConfig | None = None, airspeed_m_s: float | None = None,
         gamma_rad: float = 0.0, params: LongParams | None = None,
         unchecked: LongTrim | None = None) -> LongTrim:
    """Trim at ``airspeed_m_s`` (default: the config's) and flight-path angle ``gamma_rad``
    (positive climbing). ValueError if the throttle needed is outside 0..1 or the elevator
    outside the servo's limits. ``unchecked``: :func:`trim_arrays` of these very inputs,
    where the caller has it already (it is checked, not computed again)."""
    cfg = cfg or default_config()
    p = params if params is not None else LongParams.from_config(cfg)
    v = cfg.flight_condition.airspeed_m_s if airspeed_m_s is None else airspeed_m_s
    if unchecked is not None and type(v) is float and type(unchecked.throttle) is float:  # one, cheaply
        t = unchecked
        if (0.0 < v < math.inf and 0.0 <= t.throttle <= 1.0
                and abs(t.elevator_rad) <= cfg.actuator.limit_rad):
            return t  # else the checks below say what is wrong
    if not np.all(np.asarray(v) > 0) or not np.all(np.isfinite(np.asarray(v))):
        raise ValueError(f"expected a positive, finite airspeed [m/s], got {v!r}")
    t = trim_arrays(p, v, gamma_rad) if unchecked is None else unchecked
    thr = np.asarray(t.throttle)
    if not np.all((thr >= 0.0) & (thr <= 1.0)):
        bad = float(thr.flat[int(np.argmax((thr < 0) | (thr > 1)))])
        raise ValueError(f"expected a trim throttle in 0..1 at {_cond(v, gamma_rad)}, got {bad:.3f} "
                         f"(the engine cannot hold it: {'too steep a climb' if bad > 1 else 'too steep a descent'})")
    de = np.asarray(t.elevator_rad)
    lim = cfg.actuator.limit_rad
    if not np.all(np.abs(de) <= lim):
        bad = float(de.flat[int(np.argmax(np.abs(de) > lim))])
        raise ValueError(f"expected a trim elevator within ±{cfg.actuator.limit_deg:g} deg at "
                         f"{_cond(v, gamma_rad)}, got {math.degrees(bad):.2f} deg")
    return t


def _cond(v: Number, gamma: Number) -> str:
    if np.ndim(v) == 0 and np.ndim(gamma) == 0:
        return f"V = {float(v):g} m/s, gamma = {math.degrees(float(gamma)):g} deg"
    return "one of the requested airspeeds/flight-path angles"


def linearize(cfg: AircraftConfig | None = None, trim: LongTrim | None = None,
              params: LongParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of x' = A x + B u at ``trim`` (default: level at the config's airspeed), states
    x = [u, w, q, theta] (m/s, m/s, rad/s, rad), inputs [elevator_rad, throttle] (thrust
    follows the throttle at the state's airspeed). Central differences on the nonlinear ODE."""
    cfg = cfg or default_config()
    p = params if params is not None else LongParams.from_config(cfg)
    t = trim if trim is not None else trim_arrays(p, cfg.flight_condition.airspeed_m_s, 0.0)
    x0 = np.array([t.u, t.w, 0.0, t.theta_rad], dtype=float)
    u0 = np.array([t.elevator_rad, t.throttle], dtype=float)

    def f(x: np.ndarray, uu: np.ndarray) -> np.ndarray:
        return np.array(long_rates(float(x[0]), float(x[1]), float(x[2]), float(x[3]),
                                   float(uu[0]), float(uu[1]), p)[:4])

    a = np.zeros((4, 4))
    b = np.zeros((4, 2))
    for i, step in enumerate((1e-4, 1e-4, 1e-6, 1e-6)):
        e = np.zeros(4)
        e[i] = step
        a[:, i] = (f(x0 + e, u0) - f(x0 - e, u0)) / (2 * step)
    for i, step in enumerate((1e-6, 1e-6)):
        e = np.zeros(2)
        e[i] = step
        b[:, i] = (f(x0, u0 + e) - f(x0, u0 - e)) / (2 * step)
    return a, b


@dataclass(frozen=True)
class LongModes:
    """The two longitudinal oscillations: natural frequency [rad/s], damping ratio, period [s]
    (the damped period 2 pi / (wn sqrt(1 - zeta²)); inf if not oscillatory)."""

    short_period_wn: float
    short_period_zeta: float
    short_period_period_s: float
    phugoid_wn: float
    phugoid_zeta: float
    phugoid_period_s: float
    eigenvalues: tuple[complex, ...]


def _pair(l1: complex, l2: complex) -> tuple[float, float, float]:
    wn = math.sqrt(abs(float((l1 * l2).real)))
    zeta = -float((l1 + l2).real) / (2.0 * wn)
    wd = abs(float(l1.imag))
    return wn, zeta, (2 * math.pi / wd if wd > 0 else math.inf)


def modes(a: np.ndarray) -> LongModes:
    """Short period (the fast pair) and phugoid (the slow pair) of a 4x4 longitudinal A."""
    a = np.asarray(a, dtype=float)
    if a.shape != (4, 4):
        raise ValueError(f"expected a 4x4 state matrix [u, w, q, theta], got shape {a.shape}")
    lam = sorted(np.linalg.eigvals(a), key=abs)
    ph, sp = _pair(lam[0], lam[1]), _pair(lam[2], lam[3])
    return LongModes(*sp, *ph, tuple(complex(x) for x in lam))


def steady_at_throttle(p: LongParams, airspeed_m_s: Number, throttle: Number) -> tuple[Number, Number]:
    """(gamma, alpha) [rad] of the steady flight at ``airspeed_m_s`` with ``throttle`` fixed."""
    v = airspeed_m_s
    weight = p.mass_kg * p.gravity_m_s2
    qs = p.half_rho_s * v * v
    thrust = thrust_n(throttle, v, p)
    a, b = _lift_slope(p)
    alpha = 0.0 * qs
    gamma = 0.0 * qs
    for _ in range(TRIM_ITERATIONS):
        _, _, drag = _aero_at(alpha, p, qs)
        sa, ca = sincos(alpha)
        sgm = (thrust * ca - drag) / weight
        cgm = (1.0 - sgm * sgm) ** 0.5
        gamma = atan2_(sgm, cgm)
        alpha = ((weight * cgm - thrust * sa) / qs - a) / b
    return gamma, alpha


def holdable_pitch_range(cfg: AircraftConfig | None = None,
                         airspeed_m_s: float | None = None, aero_scale: Any = 1.0,
                         mass_scale: float = 1.0, thrust_scale: float = 1.0) -> tuple[float, float]:
    """(theta_min, theta_max) [rad]: the steady pitch attitudes at constant airspeed, from the
    idle descent (drag = W sin|gamma|) to the full-throttle climb (T = D + W sin gamma); of
    the shipped aircraft, or of a perturbed one (the scales of :class:`LongParams`)."""
    cfg = cfg or default_config()
    p = LongParams.from_config(cfg, aero_scale, mass_scale, thrust_scale)
    v = cfg.flight_condition.airspeed_m_s if airspeed_m_s is None else float(airspeed_m_s)
    g_lo, a_lo = steady_at_throttle(p, v, 0.0)
    g_hi, a_hi = steady_at_throttle(p, v, 1.0)
    return float(g_lo + a_lo), float(g_hi + a_hi)


def speed_change_time_s(cfg: AircraftConfig | None, v_from_m_s: float, v_to_m_s: float,
                        theta_rad: float | None = None, max_time_s: float = 300.0) -> float:
    """The physical bound of an airspeed change: seconds from a level trim at ``v_from_m_s`` to
    within 0.5 m/s of ``v_to_m_s`` with the throttle commanded to its limit (full to speed up,
    idle to slow down; through the throttle actuator's rate limit and lag) and the pitch held
    exactly (q = 0, theta fixed at the start trim's, or ``theta_rad``; the elevator holds
    Cm = 0). ``inf`` if the airspeed is not reached within ``max_time_s`` (beyond what the
    engine and drag allow at that pitch)."""
    cfg = cfg or default_config()
    p = LongParams.from_config(cfg)
    t0 = trim(cfg, v_from_m_s, 0.0, params=p)
    theta = t0.theta_rad if theta_rad is None else float(theta_rad)
    cmd = 1.0 if v_to_m_s > v_from_m_s else 0.0
    dt, n = cfg.timing.dt_s, cfg.timing.physics_substeps
    h = dt / n
    tl = cfg.throttle
    gain = -math.expm1(-h / tl.lag_s) if tl.lag_s > 0 else 1.0
    step_max = tl.rate_limit_per_s * h
    u, w, thr = float(t0.u), float(t0.w), float(t0.throttle)

    def rates(u: float, w: float) -> tuple[float, float]:
        de = -(p.cm0 + p.cm_alpha * atan2_(w, u)) / p.cm_de
        du, dw = long_rates(u, w, 0.0, theta, de, thr, p)[:2]
        return du, dw

    for k in range(int(round(max_time_s / dt))):
        if abs(math.sqrt(u * u + w * w) - v_to_m_s) <= 0.5:
            return k * dt
        for _ in range(n):
            thr += min(max((cmd - thr) * gain, -step_max), step_max)
            k1 = rates(u, w)
            k2 = rates(u + 0.5 * h * k1[0], w + 0.5 * h * k1[1])
            k3 = rates(u + 0.5 * h * k2[0], w + 0.5 * h * k2[1])
            k4 = rates(u + h * k3[0], w + h * k3[1])
            u += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            w += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return math.inf
