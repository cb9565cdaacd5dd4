"""The 6-DOF model's classical baseline: an ArduPlane-style cascaded PID (ArduPlane's
``AP_RollController`` / ``AP_PitchController`` / ``AP_YawController`` structure, its
parameter names in :class:`PidGains`' comments), flying all four channels in JSBSim norms.

- **Roll**: demanded roll rate p_d = (φ_goal − φ) / ``RLL2SRV_TCONST``, limited to
  ``RLL_RATE_MAX``, less the body roll rate of a coordinated turn at φ, −(g/V) tan φ sin θ
  (without it a climbing turn holds a standing roll error); aileron = scaler × (FF·p_d + P·(p_d − p) + I·∫(p_d − p) dt), the
  integrator starting at the aileron the actuator holds (bumpless engagement).
- **Pitch**: demanded pitch rate q_d = (θ_goal − θ) / ``PTCH2SRV_TCONST`` + the coordinated
  turn's pitch rate (g/V) tan φ sin φ (ArduPlane's turn compensation), limited to
  ``PTCH_RATE_MAX``; elevator (norm positive nose down) = −scaler × (FF·q_d + P·(q_d − q) +
  I·∫(q_d − q) dt), the integrator starting at the elevator held.
- **Rudder**: a turn coordinator with a yaw damper (``YAW2SRV_*``): the coordinated yaw rate
  r_c = (g/V) sin φ cos θ; rudder (norm positive nose left) = −(DAMP·(r_c − r) + SLIP·β +
  INT·∫β dt).
- **Airspeed on the throttle**: PI, throttle = ∫ (KI·e_V) + KP·e_V, the integrator starting
  at the throttle held, clamped to 0..1 (no wind-up at the stops).

The scaler is ArduPlane's airspeed scaling, ``SCALING_SPEED`` / V (surface effect grows with
V²; the rate loop gains with V). Gains are per aircraft (:data:`GAINS`), tuned on the Bøhn
protocol's no-turbulence set (tools/bohn_eval.py; docs/sixdof.md, "The cascaded PID").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

G = 9.80665
RAD = math.pi / 180.0


@dataclass(frozen=True)
class PidGains:
    """One aircraft's gains (norm per rad/s unless stated)."""

    roll_tconst_s: float = 0.5  # RLL2SRV_TCONST
    roll_rate_max_deg_s: float = 60.0  # RLL_RATE_MAX
    roll_ff: float = 0.25  # RLL_RATE_FF
    roll_p: float = 0.3  # RLL_RATE_P
    roll_i: float = 0.3  # RLL_RATE_I
    pitch_tconst_s: float = 0.5  # PTCH2SRV_TCONST
    pitch_rate_max_deg_s: float = 30.0  # PTCH_RATE_MAX
    pitch_ff: float = 0.4  # PTCH_RATE_FF
    pitch_p: float = 0.6  # PTCH_RATE_P
    pitch_i: float = 0.8  # PTCH_RATE_I
    yaw_damp: float = 0.5  # YAW2SRV_DAMP
    yaw_slip: float = 1.0  # YAW2SRV_SLIP (norm per rad of sideslip)
    yaw_int: float = 1.0  # YAW2SRV_INT
    thr_p: float = 0.2  # TECS-free airspeed PI: throttle per m/s
    thr_i: float = 0.05  # throttle per m·s⁻¹·s
    scaling_speed_m_s: float = 50.0  # SCALING_SPEED


#: per aircraft (the seed's and the JSBSim ones'); others take the default
GAINS: dict[str, PidGains] = {
    "seed": PidGains(roll_ff=0.4, roll_i=0.3),
    "jsbsim:c172p": PidGains(roll_rate_max_deg_s=45.0, roll_ff=0.5, roll_i=0.3, pitch_p=1.2),
}


def gains_for(aircraft: str) -> PidGains:
    return GAINS.get(aircraft, PidGains())


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


class TurnCoordinator:
    """The PID's rudder (module docstring): a turn coordinator with a yaw damper, also the
    rudder of a policy trained with ``rudder="coordinator"`` (learning.py). ``command(s,
    beta)`` reads phi, theta, r and airspeed_m_s from ``s``; β is the caller's (the
    aerodynamic one, or the kinematic one a flight computer has)."""

    def __init__(self, gains: PidGains, dt: float = 0.02, rudder: float = 0.0):
        self.k, self.dt = gains, dt
        self.i_yaw = -float(rudder)  # the integrator at the rudder held (bumpless)

    def command(self, s: dict[str, float], beta: float) -> float:
        k = self.k
        v, phi = max(s["airspeed_m_s"], 5.0), s["phi"]
        r_c = G / v * math.sin(phi) * math.cos(s["theta"])  # the norm is positive nose left
        yaw = k.yaw_damp * (r_c - s["r"]) + k.yaw_slip * beta + self.i_yaw
        if -1.0 < yaw < 1.0 or yaw * beta < 0:
            self.i_yaw += k.yaw_int * beta * self.dt
        return _clip(-yaw, -1.0, 1.0)


class CascadedPid:
    """``command(s, goals) -> (aileron, elevator, throttle, rudder)`` in JSBSim norms, one
    control period ``dt`` each; ``s`` holds phi, theta, p, q, r, beta, airspeed_m_s [SI];
    ``goals`` is (φ_goal, θ_goal, V_goal). :meth:`reset` takes the positions the actuators
    hold (the integrators start there)."""

    name = "pid"

    def __init__(self, gains: PidGains, dt: float = 0.02):
        self.k, self.dt = gains, dt
        self.reset((0.0, 0.0, 0.5, 0.0))

    def reset(self, positions: Any = (0.0, 0.0, 0.5, 0.0)) -> None:
        """The integrators at the ``positions`` the actuators hold (bumpless engagement)."""
        a, e, t, r = (float(x) for x in positions)
        self.i_roll, self.i_pitch, self.i_thr = a, -e, t
        self.yaw = TurnCoordinator(self.k, self.dt, r)

    def command(self, s: dict[str, float], goals: tuple[float, float, float]) -> tuple[float, float, float, float]:
        k, dt = self.k, self.dt
        phi_g, theta_g, v_g = goals
        v = max(s["airspeed_m_s"], 5.0)
        scaler = _clip(k.scaling_speed_m_s / v, 0.5, 2.0)
        # roll
        err = (phi_g - s["phi"] + math.pi) % (2 * math.pi) - math.pi
        lim = k.roll_rate_max_deg_s * RAD
        phi, theta = s["phi"], s["theta"]
        turn_rate = G / v * math.tan(_clip(phi, -1.4, 1.4))  # a coordinated turn's heading rate
        p_d = _clip(err / k.roll_tconst_s, -lim, lim) - turn_rate * math.sin(theta)
        e_p = p_d - s["p"]
        aileron = scaler * (k.roll_ff * p_d + k.roll_p * e_p) + self.i_roll
        if -1.0 < aileron < 1.0 or aileron * e_p < 0:
            self.i_roll += scaler * k.roll_i * e_p * dt
        aileron = _clip(aileron, -1.0, 1.0)
        # pitch (the elevator norm is positive nose down)
        lim = k.pitch_rate_max_deg_s * RAD
        turn = turn_rate * math.sin(phi) * math.cos(theta)
        q_d = _clip((theta_g - theta) / k.pitch_tconst_s + turn, -lim, lim)
        e_q = q_d - s["q"]
        up = scaler * (k.pitch_ff * q_d + k.pitch_p * e_q) + self.i_pitch
        if -1.0 < up < 1.0 or up * e_q < 0:
            self.i_pitch += scaler * k.pitch_i * e_q * dt
        elevator = _clip(-up, -1.0, 1.0)
        rudder = self.yaw.command(s, s["beta"])
        # airspeed on the throttle
        e_v = v_g - s["airspeed_m_s"]
        thr = self.i_thr + k.thr_p * e_v
        if 0.0 < thr < 1.0 or thr * e_v < 0 or (thr >= 1.0 and e_v < 0) or (thr <= 0.0 and e_v > 0):
            self.i_thr = _clip(self.i_thr + k.thr_i * e_v * dt, 0.0, 1.0)
        return aileron, elevator, _clip(thr, 0.0, 1.0), rudder
