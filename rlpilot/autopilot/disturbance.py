"""The disturbance observers of the estimated-trim observation layouts: the pitching-moment
one of ``long_rel`` and ``long_est``, and the axial-force (thrust) one of ``long_est``; the
longitudinal counterpart of the pure-pitch ``default_rel`` estimator
(:mod:`rlpilot.autopilot.observation`), on the 3-DOF moment equation.

Each frame the pitch acceleration measured by differencing q is compared with what the
*nominal* aircraft's moment equation (sim/longitudinal/kernel.py,
``q' = pitch_coef · V² · (cm0 + cm_α·α + cm_q·q·c/(2V) + cm_δe·δe)``) predicts for the
frame's mean V, α, q and the elevator command of that frame; the mismatch, divided by the
nominal elevator effectiveness, is the elevator the aircraft behaves as if it were missing::

    r = (q'/(pitch_coef·V̄²) − cm0 − cm_α·ᾱ − cm_q_c·q̄/V̄) / cm_δe − δe_prev
    d = d + dt/(τ + dt) · (r − d),     τ = ``dist_tau_s``

with ``model = (pitch_coef, cm0, cm_α, cm_q_c = cm_q·c/2, cm_δe)`` the shipped aircraft's.
The layout's elevator term is then the command's distance from the estimated trim,
``δe_prev + d − δe_trim(α)`` with ``δe_trim(α) = −(cm0 + cm_α·α)/cm_δe``: 0 in steady flight
on *any* plant (heavier, a weaker engine, other moment coefficients), where the
``long_default`` term (the command's distance from the nominal trim at the goals) is off by
the plant's trim error, which only the slow pitch-error integral can take out. α is the
flight computer's estimate (θ minus the flight-path angle; in still air the body α).

**The thrust observer** (``long_est``, :class:`ThrustObserver`) does the same for the
throttle on the along-path equation ``m·V' = T·cos α − D − W·sin γ`` (γ = θ − α): each frame
the throttle the *nominal* aircraft would need to explain the measured V' (differenced V)
at the frame's mean V, α, θ, q and the elevator, less the throttle the nominal actuator
(rate limit, lag; the command of that frame) has reached, low-passed with τ =
``thrust_tau_s``, is the throttle the aircraft behaves as if it lacked::

    r = (m·V' + D(V̄, ᾱ, q̄, δe) + m·g·sin(θ̄ − ᾱ))·max(V̄, V_min) / (P·cos ᾱ) − throttle_actual
    d_T = d_T + dt/(τ_T + dt) · (r − d_T)

and the layout's throttle term is the command's distance from the estimated trim,
``throttle_prev + d_T − throttle_trim(goals)``: on the nominal aircraft d_T stays 0 and the
term is ``long_default``'s; on a stronger or weaker engine (or more drag) it is 0 when
the airspeed holds at the goals, where ``long_default``'s is off by the plant's throttle
trim error, which only the slow airspeed-error integral takes out. A mass or moment change
moves the plant's α at the goal pitch, and the trim at the goals is the nominal
aircraft's, at its own α: there the term is off by that difference (up to 0.02 of full
throttle on the corner plants of the perturbed scenario, against 0.09–0.135 for
``long_default``; tests/test_longitudinal_observers.py). ``axial_model =
(ρS/2, m, g, cl0, cl_α, cl_q·c/2, cl_δe, cd0, cd_α, k_induced, cd_δe, P·η, V_min,
throttle rate limit [1/s], throttle lag [s])`` is the shipped aircraft's.

One aircraft (floats) or a batch (arrays), with the same values.
"""

from __future__ import annotations

from typing import Any

import math

import numpy as np

from rlpilot.sim.actuator import clip
from rlpilot.sim.longitudinal.kernel import abs_, sincos

Number = Any


def long_nominal_model() -> tuple[float, float, float, float, float]:
    """(pitch_coef [1/m²], cm0, cm_α, cm_q·c/2 [m], cm_δe) of the shipped aircraft."""
    from rlpilot.sim.longitudinal.kernel import LongParams

    p = LongParams.from_config()
    return (float(p.pitch_coef), float(p.cm0), float(p.cm_alpha), float(p.cm_q * p.half_chord_m),
            float(p.cm_de))


def long_axial_model(cfg=None) -> tuple[float, ...]:
    """The 15 numbers of the thrust observer's nominal aircraft (module docstring)."""
    from rlpilot.sim.aircraft import default_config
    from rlpilot.sim.longitudinal.kernel import LongParams

    cfg = cfg or default_config()
    p = LongParams.from_config(cfg)
    return tuple(float(v) for v in (
        p.half_rho_s, p.mass_kg, p.gravity_m_s2, p.cl0, p.cl_alpha, p.cl_q * p.half_chord_m, p.cl_de,
        p.cd0, p.cd_alpha, p.k_induced, p.cd_de, p.power_w, p.min_speed_m_s,
        cfg.throttle.rate_limit_per_s, cfg.throttle.lag_s))


class MomentObserver:
    """``update(q, airspeed, alpha, elevator_prev)`` once per frame returns the layout's
    elevator term [rad] (module docstring); ``dist`` is the estimate d. ``n`` = None for
    one aircraft, or the batch size."""

    def __init__(self, model: tuple[float, ...], tau_s: float, dt_s: float, n: int | None = None):
        self.model, self.dt, self.n = tuple(model), dt_s, n
        self.beta = dt_s / (tau_s + dt_s)
        self.reset()

    def reset(self, mask: Any = None) -> None:
        """Forget the estimate and the previous frame (all, or where ``mask`` is True)."""
        if self.n is None:
            self.prev, self.dist = None, 0.0
        elif mask is None:
            self.prev = (np.full(self.n, np.nan), np.zeros(self.n), np.zeros(self.n))
            self.dist = np.zeros(self.n)
        else:
            q, v, a = self.prev
            self.prev = (np.where(mask, np.nan, q), v, a)
            self.dist = np.where(mask, 0.0, self.dist)

    def trim(self, alpha: Number) -> Number:
        """The nominal aircraft's zero-moment elevator [rad] at ``alpha`` (q = 0)."""
        _, cm0, cm_a, _, cm_de = self.model
        return -(cm0 + cm_a * alpha) / cm_de

    def update(self, q: Number, airspeed: Number, alpha: Number, elevator_prev: Number) -> Number:
        """Advance the estimate by one frame; returns the trim distance
        ``elevator_prev + d − trim(alpha)`` [rad]. The first frame after a reset assumes
        steady flight (the distance starts at 0; a plant error shows as the aircraft answers)."""
        pc, cm0, cm_a, cm_qc, cm_de = self.model
        if self.n is None:
            if self.prev is None:
                self.dist = self.trim(alpha) - elevator_prev
            else:
                q0, v0, a0 = self.prev
                vm = 0.5 * (airspeed + v0)
                vm = vm if vm > 1.0 else 1.0
                r = (((q - q0) / self.dt) / (pc * vm * vm) - cm0 - cm_a * 0.5 * (alpha + a0)
                     - cm_qc * 0.5 * (q + q0) / vm) / cm_de - elevator_prev
                self.dist += self.beta * (r - self.dist)
            self.prev = (q, airspeed, alpha)
            return elevator_prev + self.dist - self.trim(alpha)
        q, airspeed, alpha, elevator_prev = (np.broadcast_to(np.asarray(x, dtype=float), (self.n,))
                                             for x in (q, airspeed, alpha, elevator_prev))
        q0, v0, a0 = self.prev
        fresh = np.isnan(q0)
        q0, v0, a0 = np.where(fresh, q, q0), np.where(fresh, airspeed, v0), np.where(fresh, alpha, a0)
        vm = np.maximum(0.5 * (airspeed + v0), 1.0)
        r = (((q - q0) / self.dt) / (pc * vm * vm) - cm0 - cm_a * 0.5 * (alpha + a0)
             - cm_qc * 0.5 * (q + q0) / vm) / cm_de - elevator_prev
        self.dist = np.where(fresh, self.trim(alpha) - elevator_prev, self.dist + self.beta * (r - self.dist))
        self.prev = (q.copy(), airspeed.copy(), alpha.copy())
        return elevator_prev + self.dist - self.trim(alpha)


class ThrustObserver:
    """``update(theta, q, airspeed, alpha, elevator_prev, throttle_prev)`` once per frame
    returns ``throttle_prev + d_T`` (module docstring); ``dist`` is d_T and ``actual`` the
    nominal actuator's throttle. ``n`` = None for one aircraft, or the batch size."""

    SUBSTEPS = 2  # the actuator model's steps per frame (the plant's physics substeps)

    def __init__(self, model: tuple[float, ...], tau_s: float, dt_s: float, n: int | None = None):
        self.model, self.dt, self.n = tuple(model), dt_s, n
        self.beta = dt_s / (tau_s + dt_s)
        h = dt_s / self.SUBSTEPS
        rate, lag = self.model[13], self.model[14]
        self.max_step = rate * h
        self.lag_gain = -math.expm1(-h / lag) if lag > 0 else 1.0
        self.reset()

    def reset(self, mask: Any = None) -> None:
        """Forget the estimate, the actuator and the previous frame (all, or where ``mask``)."""
        if self.n is None:
            self.prev, self.dist, self.actual = None, 0.0, 0.0
        elif mask is None:
            self.prev = (np.full(self.n, np.nan), np.zeros(self.n), np.zeros(self.n), np.zeros(self.n))
            self.dist, self.actual = np.zeros(self.n), np.zeros(self.n)
        else:
            v, a, th, q = self.prev
            self.prev = (np.where(mask, np.nan, v), a, th, q)
            self.dist = np.where(mask, 0.0, self.dist)

    def _needed(self, vdot, v, alpha, theta, q, de):
        """The nominal aircraft's throttle for the acceleration ``vdot`` at (v, α, θ, q, δe)."""
        rs, m, g, cl0, cl_a, cl_qc, cl_de, cd0, cd_a, k, cd_de, power, vmin = self.model[:13]
        cl = cl0 + cl_a * alpha + cl_qc * q / v + cl_de * de
        drag = rs * v * v * (cd0 + cd_a * alpha + k * cl * cl + cd_de * abs_(de))
        s_gam, _ = sincos(theta - alpha)
        _, c_a = sincos(alpha)
        vt = np.maximum(v, vmin) if self.n is not None else (v if v > vmin else vmin)
        return (m * vdot + drag + m * g * s_gam) * vt / (power * c_a)

    def _actuate(self, pos, cmd):
        target = clip(cmd, 0.0, 1.0)
        mean = 0.5 * pos
        for _ in range(self.SUBSTEPS):
            pos = pos + clip((target - pos) * self.lag_gain, -self.max_step, self.max_step)
        return pos, mean + 0.5 * pos

    def update(self, theta: Number, q: Number, airspeed: Number, alpha: Number, elevator_prev: Number,
               throttle_prev: Number) -> Number:
        """Advance the actuator and the estimate by one frame; returns ``throttle_prev + d_T``.
        The first frame after a reset assumes steady flight (V' = 0) with the actuator at the
        command."""
        if self.n is None:
            if self.prev is None:
                self.actual = throttle_prev
                vm = airspeed if airspeed > 1.0 else 1.0
                self.dist = self._needed(0.0, vm, alpha, theta, q, elevator_prev) - self.actual
            else:
                v0, a0, th0, q0 = self.prev
                self.actual, mean = self._actuate(self.actual, throttle_prev)
                vm = 0.5 * (airspeed + v0)
                vm = vm if vm > 1.0 else 1.0
                r = self._needed((airspeed - v0) / self.dt, vm, 0.5 * (alpha + a0), 0.5 * (theta + th0),
                                 0.5 * (q + q0), elevator_prev) - mean
                self.dist += self.beta * (r - self.dist)
            self.prev = (airspeed, alpha, theta, q)
            return throttle_prev + self.dist
        theta, q, airspeed, alpha, elevator_prev, throttle_prev = (
            np.broadcast_to(np.asarray(x, dtype=float), (self.n,))
            for x in (theta, q, airspeed, alpha, elevator_prev, throttle_prev))
        v0, a0, th0, q0 = self.prev
        fresh = np.isnan(v0)
        v0, a0, th0, q0 = (np.where(fresh, x, x0) for x, x0 in ((airspeed, v0), (alpha, a0), (theta, th0), (q, q0)))
        pos, mean = self._actuate(np.where(fresh, throttle_prev, self.actual), throttle_prev)
        self.actual = np.where(fresh, throttle_prev, pos)
        mean = np.where(fresh, throttle_prev, mean)
        vm = np.maximum(0.5 * (airspeed + v0), 1.0)
        r = self._needed((airspeed - v0) / self.dt, vm, 0.5 * (alpha + a0), 0.5 * (theta + th0),
                         0.5 * (q + q0), elevator_prev) - mean
        self.dist = np.where(fresh, r, self.dist + self.beta * (r - self.dist))
        self.prev = (airspeed.copy(), alpha.copy(), theta.copy(), q.copy())
        return throttle_prev + self.dist
