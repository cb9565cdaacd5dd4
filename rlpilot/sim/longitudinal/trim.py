"""Trim, linearisation, modes and the engine's bounds of the longitudinal model.

- :func:`trim`: airspeed and flight-path angle -> alpha, theta, elevator, throttle (q = 0,
  no gust), checked; :func:`trim_arrays` the solver (:func:`~rlpilot.sim.longitudinal.kernel.trim_solve`,
  compiled) on floats or arrays of any shape (a batch's per-aircraft trims), unchecked.
- :func:`derivatives`: the ODE at a state, elevator and throttle; :func:`thrust_n`.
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
from rlpilot.sim.longitudinal.kernel import (LongParams, atan2_, cephes_atan2, cephes_sincos, consts,
                                            constants, jit, rates, sincos)

Number = Any
TRIM_ITERATIONS = 40


@dataclass(frozen=True)
class Trim:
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


# --- compiled: the trim solver, the ODE at one state, the speed change --------------------------
@jit
def _trim(k: tuple, v: float, gamma: float, iterations: int) -> tuple:
    """The trim of one aircraft (its :func:`constants` ``k``) at airspeed ``v`` and flight-path
    angle ``gamma`` by the fixed-point iteration of :mod:`rlpilot.sim.longitudinal.trim`:
    (alpha, elevator, throttle, thrust, cos alpha, sin alpha)."""
    cl0, cla, clde, cd0, cda, kin, cdde, cm0, cma, cmde = k[4], k[5], k[7], k[8], k[9], k[10], k[11], k[12], k[13], k[15]
    weight = k[24] * k[2]
    qs = k[25] * v * v
    sg, cg = cephes_sincos(gamma)
    a, b = cl0 - clde * cm0 / cmde, cla - clde * cma / cmde
    alpha = 0.0 * qs
    for _ in range(iterations):
        de = -(cm0 + cma * alpha) / cmde
        cl = cl0 + cla * alpha + clde * de
        drag = qs * (cd0 + cda * alpha + kin * cl * cl + cdde * abs(de))
        sa, ca = cephes_sincos(alpha)
        alpha = ((weight * cg - (drag + weight * sg) / ca * sa) / qs - a) / b
    de = -(cm0 + cma * alpha) / cmde
    cl = cl0 + cla * alpha + clde * de
    drag = qs * (cd0 + cda * alpha + kin * cl * cl + cdde * abs(de))
    sa, ca = cephes_sincos(alpha)
    thrust = (drag + weight * sg) / ca
    return alpha, de, thrust / (1.0 * k[16] / (v if v > k[18] else k[18])), thrust, ca, sa


@jit
def trim_solve(c: np.ndarray, v: np.ndarray, gamma: np.ndarray, iterations: int) -> np.ndarray:
    """:func:`_trim` of each aircraft (``c`` (K, n), ``v`` and ``gamma`` (n,)): (6, n)."""
    out = np.empty((6, v.shape[0]))
    for i in range(v.shape[0]):
        out[0, i], out[1, i], out[2, i], out[3, i], out[4, i], out[5, i] = _trim(
            constants(c[:, i], 0, 1), v[i], gamma[i], iterations)
    return out


@jit
def trim_one(c: np.ndarray, v: float, gamma: float, iterations: int) -> tuple:
    """:func:`_trim` of one aircraft (``c``: its (K,) :data:`CONSTS`)."""
    return _trim(constants(c, 0, 1), v, gamma, iterations)


@jit
def derivatives_one(c: np.ndarray, u: float, w: float, q: float, th: float, de: float, thr: float,
                    ag: float) -> tuple:
    """:func:`rates` at an elevator and throttle (``c``: the (K,) :data:`CONSTS`)."""
    k = constants(c, 0, 1)
    sg, cg = cephes_sincos(ag)
    return rates(u, w, q, th, k[4] + k[7] * de, k[8] + k[11] * abs(de), k[12] + k[15] * de,
                 thr * k[16] / k[24], ag, sg, cg, k)


@jit
def _held_pitch_rates(u: float, w: float, theta: float, pa: float, k: tuple) -> tuple:
    """(u', w') at pitch ``theta`` held (q = 0), the elevator holding Cm = 0 at this alpha."""
    de = -(k[12] + k[13] * cephes_atan2(w, u)) / k[15]
    r = rates(u, w, 0.0, theta, k[4] + k[7] * de, k[8] + k[11] * abs(de), k[12] + k[15] * de, pa, 0.0, 0.0, 1.0, k)
    return r[0], r[1]


@jit
def speed_change_steps(c: np.ndarray, u: float, w: float, thr: float, theta: float, cmd: float,
                       v_to: float, gain: float, step_max: float, h: float, substeps: int,
                       periods: int) -> int:
    """Control periods until the airspeed is within 0.5 m/s of ``v_to`` with the pitch held at
    ``theta`` and the throttle driven toward ``cmd`` (its rate limit ``step_max`` and lag
    ``gain`` per substep ``h``); -1 if not within ``periods``."""
    k = constants(c, 0, 1)
    for p in range(periods):
        if abs(math.sqrt(u * u + w * w) - v_to) <= 0.5:
            return p
        for _ in range(substeps):
            thr += min(max((cmd - thr) * gain, -step_max), step_max)
            pa = thr * k[16] / k[24]
            k1 = _held_pitch_rates(u, w, theta, pa, k)
            k2 = _held_pitch_rates(u + 0.5 * h * k1[0], w + 0.5 * h * k1[1], theta, pa, k)
            k3 = _held_pitch_rates(u + 0.5 * h * k2[0], w + 0.5 * h * k2[1], theta, pa, k)
            k4 = _held_pitch_rates(u + h * k3[0], w + h * k3[1], theta, pa, k)
            u += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            w += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return -1


def thrust_n(throttle: Number, airspeed_m_s: Number, p: LongParams) -> Number:
    """Propeller thrust [N]: ``throttle * power_w / max(V, min_speed_m_s)``."""
    v = airspeed_m_s
    if isinstance(v, np.ndarray) or isinstance(p.min_speed_m_s, np.ndarray):
        return throttle * p.power_w / np.maximum(v, p.min_speed_m_s)
    return throttle * p.power_w / (v if v > p.min_speed_m_s else p.min_speed_m_s)


def derivatives(u: float, w: float, q: float, theta: float, elevator: float, throttle: float,
                p: LongParams, alpha_gust: float = 0.0) -> tuple[float, ...]:
    """d/dt (u, w, q, theta, x, h) of one aircraft (floats; ``p`` of one aircraft) for the
    elevator [rad] and throttle (0..1; the thrust at this state's airspeed), as the kernel
    integrates them (the module docstring of :mod:`rlpilot.sim.longitudinal.kernel`)."""
    return derivatives_one(consts(p)[:, 0].copy(), float(u), float(w), float(q), float(theta),
                           float(elevator), float(throttle), float(alpha_gust))


def trim_arrays(p: LongParams, airspeed_m_s: Number, gamma_rad: Number) -> Trim:
    """The trim on floats or arrays (broadcast together with ``p``'s fields; any shape),
    unchecked (the throttle may fall outside 0..1)."""
    v, g, fields = airspeed_m_s, gamma_rad, p.__dict__.values()
    if not any(isinstance(x, np.ndarray) for x in (v, g, *fields)):  # one aircraft: floats
        v, g = float(v), float(g)
        al, de, thr, thrust, ca, sa = trim_one(consts(p)[:, 0].copy(), v, g, TRIM_ITERATIONS)
        return Trim(v, g, al, al + g, de, thr, thrust, v * ca, v * sa)
    shape = np.broadcast_shapes(np.shape(v), np.shape(g), *(np.shape(x) for x in fields))
    n = math.prod(shape)
    flat = [np.broadcast_to(np.asarray(x, dtype=np.float64), shape).reshape(n) for x in (v, g, *fields)]
    out = trim_solve(consts(LongParams(*flat[2:]), n=n), np.ascontiguousarray(flat[0]),
                     np.ascontiguousarray(flat[1]), TRIM_ITERATIONS)
    al, de, thr, thrust, ca, sa = (x.reshape(shape) for x in out)
    v, g = flat[0].reshape(shape), flat[1].reshape(shape)
    return Trim(v, g, al, al + g, de, thr, thrust, v * ca, v * sa)


def trim(cfg: AircraftConfig | None = None, airspeed_m_s: float | None = None,
         gamma_rad: float = 0.0, params: LongParams | None = None,
         unchecked: Trim | None = None) -> Trim:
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


def linearize(cfg: AircraftConfig | None = None, trim: Trim | None = None,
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
        return np.array(derivatives(x[0], x[1], x[2], x[3], uu[0], uu[1], p)[:4])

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
class Modes:
    """The two longitudinal oscillations: natural frequency [rad/s], damping ratio, period [s]
    (the damped period 2 pi / (wn sqrt(1 - zeta²)); inf if not oscillatory)."""

    short_period_wn: float
    short_period_zeta: float
    short_period_period_s: float
    phugoid_wn: float
    phugoid_zeta: float
    phugoid_period_s: float
    eigenvalues: tuple[complex, ...]


def mode_pair(l1: complex, l2: complex) -> tuple[float, float, float]:
    """Natural frequency [rad/s], damping ratio and period [s] (inf: not oscillatory) of a
    pair of eigenvalues (the longitudinal and the 6-DOF modes' tables)."""
    wn = math.sqrt(abs(float((l1 * l2).real)))
    zeta = -float((l1 + l2).real) / (2.0 * wn)
    wd = abs(float(l1.imag))
    return wn, zeta, (2 * math.pi / wd if wd > 0 else math.inf)


def modes(a: np.ndarray) -> Modes:
    """Short period (the fast pair) and phugoid (the slow pair) of a 4x4 longitudinal A."""
    a = np.asarray(a, dtype=float)
    if a.shape != (4, 4):
        raise ValueError(f"expected a 4x4 state matrix [u, w, q, theta], got shape {a.shape}")
    lam = sorted(np.linalg.eigvals(a), key=abs)
    ph, sp = mode_pair(lam[0], lam[1]), mode_pair(lam[2], lam[3])
    return Modes(*sp, *ph, tuple(complex(x) for x in lam))


def steady_at_throttle(p: LongParams, airspeed_m_s: float, throttle: float) -> tuple[float, float]:
    """(gamma, alpha) [rad] of the steady flight at ``airspeed_m_s`` with ``throttle`` fixed
    (one aircraft, floats)."""
    v = airspeed_m_s
    weight = p.mass_kg * p.gravity_m_s2
    qs = p.half_rho_s * v * v
    thrust = thrust_n(throttle, v, p)
    a = p.cl0 - p.cl_de * p.cm0 / p.cm_de  # CL = a + b alpha with the elevator at its moment trim
    b = p.cl_alpha - p.cl_de * p.cm_alpha / p.cm_de
    alpha = 0.0 * qs
    gamma = 0.0 * qs
    for _ in range(TRIM_ITERATIONS):
        de = -(p.cm0 + p.cm_alpha * alpha) / p.cm_de
        cl = p.cl0 + p.cl_alpha * alpha + p.cl_de * de
        drag = qs * (p.cd0 + p.cd_alpha * alpha + p.k_induced * cl * cl + p.cd_de * abs(de))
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
    steps = speed_change_steps(consts(p)[:, 0].copy(), float(t0.u), float(t0.w), float(t0.throttle), theta,
                               cmd, float(v_to_m_s), gain, step_max, h, n, int(round(max_time_s / dt)))
    return math.inf if steps < 0 else steps * dt
