"""Pure-pitch dynamics of the seed's aircraft: the ODE, its trim and its linear model (the
integration, RK4 written once for one and N aircraft, is :func:`rlpilot.sim.plant.step_physics`).

Model (seed eq. 2.7, 2.10-2.12, with the Cmq term of Table 2.2)::

    alpha = theta + alpha_gust                      (pure pitch: flight path stays level)
    Cm    = cm0 + cm_alpha*alpha + cm_q*q*c/(2V) + cm_de*de
    q_dot = qbar*S*c*Cm / Iyy
    theta_dot = q

``pitch_damping=False`` (the thesis' exact eq. 2.10) drops the ``cm_q`` term.

Every function here is written with plain arithmetic so it runs unchanged on Python
floats (one aircraft, fast) and on numpy arrays (a batch of N aircraft).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from rlpilot.sim.aircraft import AircraftConfig, default_config

Number = Any  # float or np.ndarray


@dataclass(frozen=True)
class PlantParams:
    """Coefficients of the pitch ODE, precomputed from an :class:`AircraftConfig`.

    Fields may be floats or arrays of shape (N,) (a batch with per-aircraft values).

    - ``k_per_s2``: qbar*S*c/Iyy [1/s^2]
    - ``cm0``, ``cm_alpha`` [1/rad], ``cm_q_eff`` [s/rad] (= cm_q*c/(2V), 0 for the seed-exact
      model), ``cm_de`` [1/rad]
    """

    k_per_s2: Number
    cm0: Number
    cm_alpha: Number
    cm_q_eff: Number
    cm_de: Number

    @classmethod
    def from_config(
        cls,
        cfg: AircraftConfig | None = None,
        aero_scale: Number = 1.0,
    ) -> "PlantParams":
        """``aero_scale`` multiplies the moment coefficients: a float (all alike), 4 floats
        (cm0, cm_alpha, cm_q, cm_de), or an (N, 4) array of per-aircraft scales."""
        cfg = cfg or default_config()
        fc, af, ae = cfg.flight_condition, cfg.airframe, cfg.aero
        k = fc.dynamic_pressure_pa * af.wing_area_m2 * af.mac_m / af.iyy_kg_m2
        cmq = ae.cm_q * af.mac_m / (2.0 * fc.airspeed_m_s) if cfg.pitch_damping else 0.0
        base = (ae.cm0, ae.cm_alpha, cmq, ae.cm_de)
        if isinstance(aero_scale, np.ndarray) and aero_scale.ndim == 2:
            cols = [aero_scale[:, i] * base[i] for i in range(4)]
            return cls(np.full(aero_scale.shape[0], k), *cols)
        if isinstance(aero_scale, (tuple, list)):
            return cls(k, *(float(c * s) for c, s in zip(base, aero_scale)))
        return cls(k, *(c * aero_scale for c in base))


def derivatives(theta: Number, q: Number, de: Number, p: PlantParams,
                alpha_gust: Number = 0.0) -> tuple[Number, Number]:
    """d/dt (theta, q) for elevator ``de`` [rad] and a gust angle of attack [rad].

    The moment reads like the equation (ArduPilot SIM_Plane):
    ``m = qbar*S*c*(cm0 + cm_alpha*alpha + cm_q*q*c/(2V) + cm_de*de)``.
    """
    alpha = theta + alpha_gust
    cm = p.cm0 + p.cm_alpha * alpha + p.cm_q_eff * q + p.cm_de * de
    return q, p.k_per_s2 * cm


def trim_elevator(theta: Number, p: PlantParams) -> Number:
    """Elevator [rad] that holds ``theta`` [rad] with q = 0 (Cm = 0)."""
    return -(p.cm0 + p.cm_alpha * theta) / p.cm_de


def nominal_trim(cfg: AircraftConfig | None = None) -> Callable[[Number], Number]:
    """The flight computer's trim law, ``theta`` [rad] -> elevator [rad]: :func:`trim_elevator`
    on the *nominal* model of ``cfg`` (default: the shipped aircraft).

    A flight computer cannot know the true plant, so the autopilot service, the env and
    ``rlpilot eval`` all start the controller's previous command from this (while the
    simulated servo starts at the true plant's trim, :meth:`rlpilot.sim.plant.Plant.reset`).
    """
    p = PlantParams.from_config(cfg)
    return lambda theta: trim_elevator(theta, p)


def linearised(p: PlantParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous model x' = A x + B de + c with x = (theta, q) (exact: the model is linear)."""
    a = np.array([[0.0, 1.0], [p.k_per_s2 * p.cm_alpha, p.k_per_s2 * p.cm_q_eff]])
    b = np.array([[0.0], [p.k_per_s2 * p.cm_de]])
    c = np.array([0.0, p.k_per_s2 * p.cm0])
    return a, b, c


def short_period(p: PlantParams) -> tuple[float, float]:
    """(natural frequency [rad/s], damping ratio) of the pitch oscillation."""
    wn = math.sqrt(-p.k_per_s2 * p.cm_alpha)
    zeta = -p.k_per_s2 * p.cm_q_eff / (2.0 * wn)
    return wn, zeta
