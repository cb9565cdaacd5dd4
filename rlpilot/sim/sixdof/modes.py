"""Linear modes of the 6-DOF aircraft, from finite differences on the JSBSim model itself.

:func:`linearize` perturbs the trimmed state x = [u, v, w, p, q, r, φ, θ] (body axes; m/s,
rad/s, rad) and the controls (aileron, elevator, throttle, rudder; norms) one at a time,
puts JSBSim there (``ic/*``, ``run_ic()``) and reads its derivatives
(``accelerations/udot-ft_sec2`` .. ``rdot-rad_sec2``, ``velocities/phidot-rad_sec``,
``thetadot-rad_sec``): central differences, A (8×8) and B (8×4). Heading, position and
altitude do not feed back over a mode's time (the density gradient is left out); an engine's
rpm is held at its trim value (JSBSim's own ``FGLinearization`` carries it as a state, and
crashes on an aircraft without an engine, such as the seed's).

:func:`modes` names the eigenvalues of A's longitudinal block (u, w, q, θ) and lateral block
(v, p, r, φ): the longitudinal pair of larger modulus is the short period, the other the
phugoid; the lateral complex pair is the Dutch roll, the faster real root the roll subsidence
and the slower the spiral (time constants −1/λ: negative means divergent, the e-folding time of
its growth). Wings level the blocks are the whole A (the cross terms are a propeller's
asymmetry, ~10^-3); in the 30° turn the cross terms are real coupling, left out of the names,
kept in ``Modes.eigenvalues`` (the full A's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlpilot.sim.longitudinal.trim import mode_pair
from rlpilot.sim.sixdof.actuators import FCS_INPUT, NAMES
from rlpilot.sim.sixdof.fdm import FT
from rlpilot.sim.sixdof.trim import Trim

STATES = ("u", "v", "w", "p", "q", "r", "phi", "theta")
LONGITUDINAL = (0, 2, 4, 7)
LATERAL = (1, 3, 5, 6)
_DERIVS = ("accelerations/udot-ft_sec2", "accelerations/vdot-ft_sec2", "accelerations/wdot-ft_sec2",
           "accelerations/pdot-rad_sec2", "accelerations/qdot-rad_sec2", "accelerations/rdot-rad_sec2",
           "velocities/phidot-rad_sec", "velocities/thetadot-rad_sec")


def trim_state(trim: Trim) -> np.ndarray:
    """The trimmed x = [u, v, w, p, q, r, φ, θ] (SI, rad)."""
    a, b, phi, th, om, v = trim.alpha_rad, trim.beta_rad, trim.bank_rad, trim.theta_rad, trim.turn_rate_rad_s, trim.airspeed_m_s
    return np.array([v * math.cos(a) * math.cos(b), v * math.sin(b), v * math.sin(a) * math.cos(b),
                     -om * math.sin(th), om * math.sin(phi) * math.cos(th), om * math.cos(phi) * math.cos(th), phi, th])


def derivatives(fdm: Any, altitude_m: float, x: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """JSBSim's ẋ at state ``x`` and ``controls`` (SI; the FDM is left there)."""
    for key, value in (("ic/h-sl-ft", altitude_m / FT), ("ic/lat-geod-deg", 0.0), ("ic/long-gc-deg", 0.0),
                       ("ic/psi-true-deg", 0.0), ("ic/phi-rad", x[6]), ("ic/theta-rad", x[7]),
                       ("ic/u-fps", x[0] / FT), ("ic/v-fps", x[1] / FT), ("ic/w-fps", x[2] / FT),
                       ("ic/p-rad_sec", x[3]), ("ic/q-rad_sec", x[4]), ("ic/r-rad_sec", x[5])):
        fdm[key] = float(value)
    for name, c in zip(NAMES, controls):
        fdm[FCS_INPUT[name]] = float(c)
    fdm.run_ic()
    d = np.array([fdm[k] for k in _DERIVS])
    d[:3] *= FT
    return d


def linearize(fdm: Any, trim: Trim, altitude_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of ẋ = A x + B u about ``trim`` (module docstring); the FDM is left at the trim."""
    x0, u0 = trim_state(trim), np.array(trim.controls, dtype=float)
    level = fdm["atmosphere/turb-type"]
    fdm["atmosphere/turb-type"] = 0
    try:
        a = np.zeros((8, 8))
        for i, h in enumerate((1e-3, 1e-3, 1e-3, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4)):
            e = np.zeros(8)
            e[i] = h
            a[:, i] = (derivatives(fdm, altitude_m, x0 + e, u0) - derivatives(fdm, altitude_m, x0 - e, u0)) / (2 * h)
        b = np.zeros((8, 4))
        for i in range(4):
            e = np.zeros(4)
            e[i] = 1e-4
            b[:, i] = (derivatives(fdm, altitude_m, x0, u0 + e) - derivatives(fdm, altitude_m, x0, u0 - e)) / 2e-4
        derivatives(fdm, altitude_m, x0, u0)
    finally:
        fdm["atmosphere/turb-type"] = level
    return a, b


@dataclass(frozen=True)
class Modes:
    """The five classical modes: natural frequency [rad/s] and damping ratio of the short
    period, phugoid and Dutch roll; the phugoid's period [s]; time constants [s] of the roll
    subsidence and spiral (−1/λ; negative: divergent)."""

    short_period_wn: float
    short_period_zeta: float
    phugoid_wn: float
    phugoid_zeta: float
    phugoid_period_s: float
    roll_tau_s: float
    spiral_tau_s: float
    dutch_roll_wn: float
    dutch_roll_zeta: float
    eigenvalues: tuple[complex, ...]


def modes(a: np.ndarray) -> Modes:
    """The modes of an 8×8 A (module docstring): those of its longitudinal block (u, w, q, θ)
    and of its lateral block (v, p, r, φ); ``eigenvalues`` are the full A's."""
    a = np.asarray(a, dtype=float)
    if a.shape != (8, 8):
        raise ValueError(f"expected an 8x8 state matrix [{', '.join(STATES)}], got shape {a.shape}")
    lon = sorted(np.linalg.eigvals(a[np.ix_(LONGITUDINAL, LONGITUDINAL)]), key=abs)
    ph, sp = mode_pair(lon[0], lon[1]), mode_pair(lon[2], lon[3])
    lat = sorted(np.linalg.eigvals(a[np.ix_(LATERAL, LATERAL)]), key=lambda x: -abs(x.imag))
    dr = mode_pair(lat[0], lat[1])
    spiral, roll = (float(x.real) for x in sorted(lat[2:], key=abs))
    return Modes(sp[0], sp[1], ph[0], ph[1], ph[2], -1.0 / roll, -1.0 / spiral if spiral else math.inf,
                 dr[0], dr[1], tuple(complex(x) for x in np.linalg.eigvals(a)))
