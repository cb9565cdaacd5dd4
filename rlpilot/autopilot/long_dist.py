"""The pitching-moment disturbance observer of the ``long_rel`` observation layout: the
longitudinal counterpart of the pure-pitch ``default_rel`` estimator
(:mod:`rlpilot.autopilot.observation`), on the 3-DOF moment equation.

Each frame the pitch acceleration measured by differencing q is compared with what the
*nominal* aircraft's moment equation (sim/longitudinal_model.py,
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

One aircraft (floats) or a batch (arrays), with the same values.
"""

from __future__ import annotations

from typing import Any

import numpy as np

Number = Any


def long_nominal_model() -> tuple[float, float, float, float, float]:
    """(pitch_coef [1/m²], cm0, cm_α, cm_q·c/2 [m], cm_δe) of the shipped aircraft."""
    from rlpilot.sim.longitudinal_model import LongParams

    p = LongParams.from_config()
    return (float(p.pitch_coef), float(p.cm0), float(p.cm_alpha), float(p.cm_q * p.half_chord_m),
            float(p.cm_de))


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
