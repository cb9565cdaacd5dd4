"""The 6-DOF model's second classical baseline: an LQR on the linearised JSBSim aircraft,
lateral and longitudinal together, with integral action on roll, pitch and airspeed.

**Design** (:func:`design`, once per aircraft, on its nominal model):

- the aircraft is trimmed level at :data:`SCHEDULE_POINTS` airspeeds over its envelope and
  linearised there (:func:`rlpilot.sim.sixdof.modes.linearize`: x = [u, v, w, p, q, r, φ, θ],
  u = [aileron, elevator, throttle, rudder] in JSBSim norms, finite differences on JSBSim);
- the state is augmented with the four actuators as first-order lags and the integrals of the
  roll, pitch and airspeed errors (y = [φ, θ, V], V linearised as (u₀u + w₀w)/V₀); a piston
  engine's throttle column, which the linearisation's held rpm zeroes, is measured
  (:func:`throttle_effect`); discretised at the 0.02 s control period
  (zero-order hold, ``scipy.linalg.expm``) and the gain is the discrete LQR's
  (``scipy.linalg.solve_discrete_are``) with Bryson weights (:class:`LqrWeights`: the
  largest acceptable value of each state, integral and command);
- the gains, trims and reference states are interpolated linearly in the airspeed goal
  between the schedule points (clamped at the ends) and in the goal bank between the turns.

**Law** (:meth:`SixDofLqr.command`): u = u_trim − K_x (x − x_ref) − K_a (a − u_trim) − K_z z:
the trim, gain and reference of the schedule at the airspeed goal and the goal bank (trimmed
level and in coordinated turns at :data:`SCHEDULE_BANKS_DEG`, mirrored for a left turn), so
that a steady turn is not fought; x_ref is that trimmed turn with the goal's φ and θ and the α
trimmed at the airspeed flown; a the actuator positions as the controller's own first-order
model of them predicts (:func:`actuator_taus`); the roll error seen is clipped to
:data:`ROLL_ERROR_MAX`; z integrates y − y_goal within :data:`INTEGRATE_WITHIN` of the goal and
stops integrating a channel whose command is at its stop and would push further (anti-windup).
The measured x comes from the airspeed, α and β (air-relative, as the aircraft's pitot and
vanes give) and the body rates and attitude. :meth:`reset` zeroes the integrators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

G = 9.80665
RAD = math.pi / 180.0
#: level-flight linearisations across the airspeed range (the gain schedule)
SCHEDULE_POINTS = 3
#: the roll error the law sees, at most (a reference governor: a 90° reversal flies at the rate
#: of a 20° step; unclipped, the full-aileron roll rate built 18° of sideslip on the seed)
ROLL_ERROR_MAX = 20.0 * RAD
#: the integrators run only this close to the goal (roll, pitch [rad], airspeed [m/s]): a large
#: step is the proportional part's (conditional integration, no wind-up on the way)
INTEGRATE_WITHIN = (10.0 * RAD, 3.0 * RAD, 3.0)


@dataclass(frozen=True)
class LqrWeights:
    """Bryson's rule: the largest acceptable excursion of each quantity (SI, rad)."""

    u_m_s: float = 2.0
    v_m_s: float = 1.0  # sideslip: coordination
    w_m_s: float = 5.0
    p_deg_s: float = 40.0
    q_deg_s: float = 20.0
    r_deg_s: float = 20.0
    phi_deg: float = 4.0
    theta_deg: float = 2.0
    int_phi_deg_s: float = 4.0
    int_theta_deg_s: float = 1.0
    int_v_m: float = 2.0
    aileron: float = 0.3
    elevator: float = 0.3
    throttle: float = 0.3
    rudder: float = 0.3
    position: float = 1.0  # each actuator's position away from its trim (norm)

    def q_r(self) -> tuple[np.ndarray, np.ndarray]:
        x = (self.u_m_s, self.v_m_s, self.w_m_s, self.p_deg_s * RAD, self.q_deg_s * RAD, self.r_deg_s * RAD,
             self.phi_deg * RAD, self.theta_deg * RAD, *(self.position,) * 4, self.int_phi_deg_s * RAD,
             self.int_theta_deg_s * RAD, self.int_v_m)
        u = (self.aileron, self.elevator, self.throttle, self.rudder)
        return np.diag(1.0 / np.square(x)), np.diag(1.0 / np.square(u))


#: the coordinated turns trimmed at each schedule airspeed [deg] (the reference between them)
SCHEDULE_BANKS_DEG = (0.0, 30.0, 60.0)


@dataclass(frozen=True)
class Point:
    """One schedule point: the airspeed, the gain (4×11, level flight's) and, per bank of
    :data:`SCHEDULE_BANKS_DEG` that trims, the trimmed state x (8) and controls (4)."""

    airspeed_m_s: float
    alpha_rad: float
    k: np.ndarray
    banks_rad: np.ndarray
    states: np.ndarray
    controls: np.ndarray


def gain(a: np.ndarray, b: np.ndarray, v0: float, alpha0: float, dt: float, weights: LqrWeights,
         tau_s: np.ndarray) -> np.ndarray:
    """The discrete LQR gain (4×15) of the aircraft (A 8×8, B 8×4) behind four first-order
    actuators (time constants ``tau_s``) with the three integrators: [x, positions, z]."""
    from scipy.linalg import expm, solve_discrete_are

    c = np.zeros((3, 8))
    c[0, 6] = c[1, 7] = 1.0
    c[2, 0], c[2, 2] = math.cos(alpha0), math.sin(alpha0)  # dV = (u0 du + w0 dw) / V0
    n, m = 15, 4
    aa = np.zeros((n, n))
    aa[:8, :8], aa[:8, 8:12], aa[12:, :8] = a, b, c
    aa[8:12, 8:12] = -np.diag(1.0 / tau_s)
    ba = np.zeros((n, m))
    ba[8:12] = np.diag(1.0 / tau_s)
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = aa, ba
    e = expm(big * dt)
    ad, bd = e[:n, :n], e[:n, n:]
    qm, rm = weights.q_r()
    p = solve_discrete_are(ad, bd, qm, rm)
    return np.linalg.solve(rm + bd.T @ p @ bd, bd.T @ p @ ad)


def design(aircraft: str, v_range: tuple[float, float], cfg: Any = None, weights: LqrWeights | None = None,
           points: int = SCHEDULE_POINTS) -> list[Point]:
    """The gain schedule of ``aircraft``'s nominal model at ``points`` airspeeds over ``v_range``."""
    from rlpilot.sim.sixdof.fdm import Settings
    from rlpilot.sim.sixdof.modes import linearize, trim_state
    from rlpilot.sim.sixdof.plant import SixDofPlant

    weights = weights or LqrWeights()
    plant = SixDofPlant(aircraft, cfg, Settings())
    tau = actuator_taus(plant)
    out = []
    for v in np.linspace(v_range[0], v_range[1], points):
        t = plant.reset(float(v))
        a, b = linearize(plant.fdm, t, plant.settings.altitude_m)
        if abs(b[0, 2]) < 0.05:  # an engine whose thrust follows its rpm, which the linearisation holds
            b[0, 2] = throttle_effect(plant, t)
        k = gain(a, b, t.airspeed_m_s, t.alpha_rad, plant.dt, weights, tau)
        banks, states, controls = [], [], []
        for bank in SCHEDULE_BANKS_DEG:
            try:
                tb = plant.reset(float(v), bank * RAD)
            except ValueError:
                break  # no steady turn this steep at this airspeed: the last one holds beyond
            banks.append(bank * RAD)
            states.append(trim_state(tb))
            controls.append(tb.controls)
        out.append(Point(t.airspeed_m_s, t.alpha_rad, k, np.array(banks), np.array(states), np.array(controls)))
    return out


def throttle_effect(plant: Any, t: Any, d_throttle: float = 0.1, settle_s: float = 1.0) -> float:
    """∂u̇/∂throttle [m/s² per norm] of a JSBSim engine whose thrust follows its rpm: the
    thrust (``forces/fbx-prop-lbs``) after ``settle_s`` at the trimmed throttle and at
    ``d_throttle`` more, over the mass (the aircraft barely moves in a second). The plant is
    left re-trimmed at ``t``."""
    thrust = []
    for dthr in (0.0, d_throttle):
        plant.reset(t.airspeed_m_s, t.bank_rad)
        c = list(t.controls)
        c[2] = min(1.0, c[2] + dthr)
        for _ in range(round(settle_s / plant.dt)):
            plant.step(*c)
        thrust.append(plant.fdm["forces/fbx-prop-lbs"] * LBF_N)
    plant.reset(t.airspeed_m_s, t.bank_rad)
    return (thrust[1] - thrust[0]) / d_throttle / (plant.fdm["inertia/mass-slugs"] * SLUG_KG)


LBF_N, SLUG_KG = 4.4482216152605, 14.593902937206


#: the smallest time constant an actuator is designed with [s]: a rate-limited servo follows
#: a small command about this fast, though its lag is 0 (the seed's elevator: 60 deg/s)
MIN_TAU_S = 0.05


def actuator_taus(plant: Any) -> np.ndarray:
    """Each channel's design time constant: its lag, at least :data:`MIN_TAU_S`."""
    return np.array([max(sp.lag_s, MIN_TAU_S) for sp in plant.specs])


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


class SixDofLqr:
    """``command(s, goals) -> (aileron, elevator, throttle, rudder)`` in JSBSim norms, as
    :class:`rlpilot.models.sixdof.pid.CascadedPid`: ``s`` holds phi, theta, p, q, r, alpha,
    beta, airspeed_m_s [SI]; ``goals`` is (φ_goal, θ_goal, V_goal)."""

    name = "lqr"
    LIMITS = ((-1.0, 1.0), (-1.0, 1.0), (0.0, 1.0), (-1.0, 1.0))

    def __init__(self, schedule: list[Point], dt: float = 0.02, tau_s: Any = None):
        if not schedule:
            raise ValueError("expected at least one schedule point, got none")
        self.points, self.dt = schedule, dt
        self.tau = np.full(4, MIN_TAU_S) if tau_s is None else np.asarray(tau_s, dtype=float)
        self.vs = np.array([p.airspeed_m_s for p in schedule])
        self.reset()

    @staticmethod
    def _turn(p: Point, bank: float) -> tuple[np.ndarray, np.ndarray]:
        """The trimmed state and controls of ``p`` at |bank| (linear between its banks),
        mirrored for a left turn (v, p, r, φ, aileron and rudder change sign)."""
        b = min(abs(bank), float(p.banks_rad[-1]))
        x = np.array([np.interp(b, p.banks_rad, p.states[:, j]) for j in range(8)])
        u = np.array([np.interp(b, p.banks_rad, p.controls[:, j]) for j in range(4)])
        if bank < 0:
            x[[1, 3, 5, 6]] *= -1.0
            u[[0, 3]] = 2 * p.controls[0, [0, 3]] - u[[0, 3]]  # about the level trim's
        return x, u

    def _at(self, v: float, bank: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """K, the trimmed state and controls at airspeed ``v`` and ``bank`` (linear between points)."""
        pts, vs = self.points, self.vs
        if len(pts) == 1 or v <= vs[0] or v >= vs[-1]:
            p = pts[0] if len(pts) == 1 or v <= vs[0] else pts[-1]
            return (p.k, *self._turn(p, bank))
        i = int(np.searchsorted(vs, v)) - 1
        f = (v - vs[i]) / (vs[i + 1] - vs[i])
        (xa, ua), (xb, ub) = self._turn(pts[i], bank), self._turn(pts[i + 1], bank)
        return (1 - f) * pts[i].k + f * pts[i + 1].k, (1 - f) * xa + f * xb, (1 - f) * ua + f * ub

    def reset(self, positions: Any = None) -> None:
        """Integrators at zero (``positions``, the commands the actuators hold, are not
        needed: the law starts from the trim of the goal airspeed)."""
        self.z = np.zeros(3)
        self.pos = None if positions is None else np.array([float(x) for x in positions])

    def command(self, s: dict[str, float], goals: tuple[float, float, float]) -> tuple[float, float, float, float]:
        phi_g, theta_g, v_g = goals
        k, ref, u0 = self._at(v_g, phi_g)
        v, al, be = max(s["airspeed_m_s"], 5.0), s["alpha"], s["beta"]
        x = np.array([v * math.cos(al) * math.cos(be), v * math.sin(be), v * math.sin(al) * math.cos(be),
                      s["p"], s["q"], s["r"], s["phi"], s["theta"]])
        ref[2] = self._at(v, phi_g)[1][2]  # the α trimmed at the airspeed flown, not the goal's
        ref[6], ref[7] = phi_g, theta_g
        dx = x - ref
        dx[6] = (dx[6] + math.pi) % (2 * math.pi) - math.pi
        dx[6] = _clip(dx[6], -ROLL_ERROR_MAX, ROLL_ERROR_MAX)  # a large roll step at a bounded rate
        e = np.array([dx[6], dx[7], v - v_g])
        if self.pos is None:
            self.pos = u0.copy()
        u = u0 - k[:, :8] @ dx - k[:, 8:12] @ (self.pos - u0) - k[:, 12:] @ self.z
        out = [_clip(float(c), lo, hi) for c, (lo, hi) in zip(u, self.LIMITS)]
        self.pos += (np.array(out) - self.pos) * (1.0 - np.exp(-self.dt / self.tau))  # the actuators' model
        # anti-windup: freeze an integrator whose command is at a stop and would go further
        du_dz = -k[:, 12:] * self.dt
        for j in range(3):
            step = du_dz[:, j] * e[j]
            blocked = any((out[i] <= self.LIMITS[i][0] and step[i] < 0) or (out[i] >= self.LIMITS[i][1] and step[i] > 0)
                          for i in range(4) if abs(k[i, 12 + j]) > 1e-9 and u[i] != out[i])
            if not blocked and abs(e[j]) < INTEGRATE_WITHIN[j]:
                self.z[j] += e[j] * self.dt
        return out[0], out[1], out[2], out[3]


def lqr_for(env: Any, weights: LqrWeights | None = None) -> SixDofLqr:
    """The LQR of ``env``'s aircraft (an ``rlpilot/Attitude-v0`` env: its name and airspeed range)."""
    from rlpilot.sim.sixdof.plant import SixDofPlant

    return SixDofLqr(design(env.aircraft_name, env.v_range, env.aircraft.cfg, weights), env.dt,
                     actuator_taus(SixDofPlant(env.aircraft_name, env.aircraft.cfg)))
