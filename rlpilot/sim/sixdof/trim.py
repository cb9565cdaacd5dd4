"""Trim of the 6-DOF aircraft: level flight or a steady, coordinated, level turn.

- The seed aircraft: rlpilot's own trim (its thrust is an external force, which JSBSim's trim
  cannot move): Newton's method with a finite-difference Jacobian on the six body
  accelerations JSBSim computes (``accelerations/udot-ft_sec2`` .. ``rdot-rad_sec2``, read
  after ``run_ic()`` with the candidate state and controls), unknowns α, β, elevator,
  aileron, rudder and throttle. The state: true airspeed V, bank φ, level flight path
  (tan θ = (sin φ sin β + cos φ sin α cos β) / (cos α cos β)), turn rate ω = g tan φ / V
  about the vertical (p = −ω sin θ, q = ω sin φ cos θ, r = ω cos φ cos θ).
- A JSBSim aircraft: JSBSim's own trim (``simulation/do_simple_trim``: 1 = tFull for level
  flight, 5 = tTurn for the turn), engine running, mixture rich; its pitch, roll and yaw trim
  commands are folded into the elevator, aileron and rudder commands.

Both leave the FDM at the trimmed state; turbulence is off while trimming.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.sixdof.actuators import FCS_INPUT, NAMES
from rlpilot.sim.sixdof.fdm import FT, SEED, Settings, quiet

ACCELERATIONS = ("accelerations/udot-ft_sec2", "accelerations/vdot-ft_sec2", "accelerations/wdot-ft_sec2",
                 "accelerations/pdot-rad_sec2", "accelerations/qdot-rad_sec2", "accelerations/rdot-rad_sec2")
TRIM_TOLERANCE = 1e-9  # largest |residual| of the seed's trim (accelerations / g, rad/s^2)


@dataclass(frozen=True)
class Trim:
    """A trimmed flight: true airspeed [m/s], bank φ, α, β, θ [rad], turn rate [rad/s],
    the controls (aileron, elevator, throttle, rudder) in JSBSim norms, and the method."""

    airspeed_m_s: float
    bank_rad: float
    alpha_rad: float
    beta_rad: float
    theta_rad: float
    turn_rate_rad_s: float
    controls: tuple[float, float, float, float]
    method: str


def level_theta(alpha: float, beta: float, phi: float) -> float:
    """θ of a level flight path at α, β and bank φ (Stevens & Lewis' rate-of-climb constraint, γ = 0)."""
    a = math.cos(alpha) * math.cos(beta)
    b = math.sin(phi) * math.sin(beta) + math.cos(phi) * math.sin(alpha) * math.cos(beta)
    return math.atan2(b, a)


def set_state(fdm: Any, altitude_m: float, airspeed_m_s: float, alpha: float, beta: float, phi: float,
              turn_rate: float, controls: tuple[float, ...]) -> None:
    """Put the FDM at this steady-turn state (level flight path) with these controls, ``run_ic()``."""
    theta = level_theta(alpha, beta, phi)
    v = airspeed_m_s / FT
    for key, value in (("ic/h-sl-ft", altitude_m / FT), ("ic/lat-geod-deg", 0.0), ("ic/long-gc-deg", 0.0),
                       ("ic/psi-true-deg", 0.0), ("ic/phi-rad", phi), ("ic/theta-rad", theta),
                       ("ic/u-fps", v * math.cos(alpha) * math.cos(beta)), ("ic/v-fps", v * math.sin(beta)),
                       ("ic/w-fps", v * math.sin(alpha) * math.cos(beta)),
                       ("ic/p-rad_sec", -turn_rate * math.sin(theta)),
                       ("ic/q-rad_sec", turn_rate * math.sin(phi) * math.cos(theta)),
                       ("ic/r-rad_sec", turn_rate * math.cos(phi) * math.cos(theta))):
        fdm[key] = value
    for name, c in zip(NAMES, controls):
        fdm[FCS_INPUT[name]] = c
    fdm.run_ic()


def _residual(fdm: Any, settings: Settings, v: float, phi: float, x: np.ndarray, g: float) -> np.ndarray:
    """Body accelerations (u, v, w in g; p, q, r in rad/s^2) at the candidate ``x``; ``g`` [ft/s^2]."""
    omega = g * FT * math.tan(phi) / v
    alpha, beta, de, da, dr, thr = (float(e) for e in x)
    set_state(fdm, settings.altitude_m, v, alpha, beta, phi, omega, (da, de, thr, dr))
    acc = np.array([fdm[k] for k in ACCELERATIONS])
    acc[:3] /= g
    return acc


def trim_seed(fdm: Any, cfg: AircraftConfig, settings: Settings, airspeed_m_s: float,
              bank_rad: float = 0.0) -> Trim:
    """rlpilot's trim of the seed aircraft (module docstring); ValueError where it has none
    (a control beyond its travel, no convergence)."""
    from rlpilot.sim.longitudinal import trim as long_trim

    t0 = long_trim(cfg, airspeed_m_s)  # the 3-DOF trim at the config's density: the first guess
    x = np.array([t0.alpha_rad, 0.0, t0.elevator_rad / cfg.actuator.limit_rad, 0.0, 0.0, t0.throttle])
    steps = np.array([1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6])
    set_state(fdm, settings.altitude_m, airspeed_m_s, float(x[0]), 0.0, 0.0, 0.0, (0.0, float(x[2]), float(x[5]), 0.0))
    g = fdm["accelerations/gravity-ft_sec2"]  # at the trim's altitude
    for _ in range(30):
        r = _residual(fdm, settings, airspeed_m_s, bank_rad, x, g)
        if np.max(np.abs(r)) < TRIM_TOLERANCE:
            break
        jac = np.empty((6, 6))
        for i in range(6):
            e = np.zeros(6)
            e[i] = steps[i]
            jac[:, i] = (_residual(fdm, settings, airspeed_m_s, bank_rad, x + e, g) - r) / steps[i]
        x = x - np.linalg.solve(jac, r)
    r = _residual(fdm, settings, airspeed_m_s, bank_rad, x, g)
    if np.max(np.abs(r)) > 1e-6:
        raise ValueError(f"expected the seed aircraft to trim at V = {airspeed_m_s:g} m/s, bank "
                         f"{math.degrees(bank_rad):g} deg; the largest acceleration left is {np.max(np.abs(r)):.2g}")
    alpha, beta, de, da, dr, thr = (float(e) for e in x)
    _check_controls(airspeed_m_s, bank_rad, (da, de, thr, dr))
    return Trim(airspeed_m_s, bank_rad, alpha, beta, level_theta(alpha, beta, bank_rad),
                g * FT * math.tan(bank_rad) / airspeed_m_s, (da, de, thr, dr), "rlpilot")


def _check_controls(v: float, bank: float, controls: tuple[float, ...]) -> None:
    for name, c in zip(NAMES, controls):
        lo = 0.0 if name == "throttle" else -1.0
        if not lo <= c <= 1.0:
            raise ValueError(f"expected a trim {name} in {lo:g}..1 at V = {v:g} m/s, bank "
                             f"{math.degrees(bank):g} deg, got {c:.3f}")


def trim_jsbsim(fdm: Any, settings: Settings, airspeed_m_s: float, bank_rad: float = 0.0) -> Trim:
    """JSBSim's own trim of a shipped aircraft (module docstring); ValueError if it fails."""
    # the flight-path angle last: setting an attitude or sideslip after it would move it
    for key, value in (("ic/h-sl-ft", settings.altitude_m / FT), ("ic/lat-geod-deg", 0.0), ("ic/long-gc-deg", 0.0),
                       ("ic/psi-true-deg", 0.0), ("ic/phi-rad", bank_rad), ("ic/beta-rad", 0.0),
                       ("ic/alpha-rad", 0.0), ("ic/p-rad_sec", 0.0), ("ic/q-rad_sec", 0.0), ("ic/r-rad_sec", 0.0),
                       ("ic/vt-fps", airspeed_m_s / FT), ("ic/gamma-deg", 0.0)):
        fdm[key] = value
    for axis in ("pitch", "roll", "yaw"):
        fdm[f"fcs/{axis}-trim-cmd-norm"] = 0.0
    fdm.run_ic()
    fdm["propulsion/set-running"] = -1
    fdm["fcs/mixture-cmd-norm"] = 1.0
    try:
        with quiet():
            fdm["simulation/do_simple_trim"] = 1 if bank_rad == 0.0 else 5
    except Exception as exc:  # jsbsim.TrimFailureError, or a BaseError from an untrimmable axis
        raise ValueError(f"expected JSBSim to trim {fdm.get_model_name()} at V = {airspeed_m_s:g} m/s, "
                         f"bank {math.degrees(bank_rad):g} deg; it says: {str(exc).strip()[:80]}") from None
    folded = []
    for name, axis in (("aileron", "roll"), ("elevator", "pitch"), ("throttle", None), ("rudder", "yaw")):
        c = fdm[FCS_INPUT[name]] + (fdm[f"fcs/{axis}-trim-cmd-norm"] if axis else 0.0)
        if axis:
            fdm[f"fcs/{axis}-trim-cmd-norm"] = 0.0
            fdm[FCS_INPUT[name]] = c
        folded.append(float(c))
    _check_controls(airspeed_m_s, bank_rad, folded)
    climb = fdm["velocities/v-down-fps"] * FT
    if abs(climb) > 1e-3 * airspeed_m_s:
        raise ValueError(f"expected JSBSim's trim of {fdm.get_model_name()} to fly level at V = {airspeed_m_s:g} m/s, "
                         f"got a vertical speed of {-climb:.3f} m/s")
    return Trim(airspeed_m_s, bank_rad, fdm["aero/alpha-rad"], fdm["aero/beta-rad"], fdm["attitude/theta-rad"],
                fdm["velocities/psidot-rad_sec"], tuple(folded), "jsbsim")


def trim(fdm: Any, aircraft: str, cfg: AircraftConfig, settings: Settings, airspeed_m_s: float,
         bank_rad: float = 0.0) -> Trim:
    """Trim ``aircraft`` (``seed`` or ``jsbsim:NAME``) in ``fdm``: level flight (bank 0) or a
    coordinated level turn at ``bank_rad``; the FDM is left at the trimmed state."""
    level = fdm["atmosphere/turb-type"]
    fdm["atmosphere/turb-type"] = 0
    try:
        if aircraft == SEED:
            return trim_seed(fdm, cfg, settings, airspeed_m_s, bank_rad)
        return trim_jsbsim(fdm, settings, airspeed_m_s, bank_rad)
    finally:
        fdm["atmosphere/turb-type"] = level
