"""The 6-DOF observation's pieces (layout ``att2``, learning.py's module docstring): the
error integrals, the kinematic α and β, the NED velocity in body axes and the 21 values, shared
by the env (learning.py) and a policy's flight computer (policy.py)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rlpilot.rl.task import RAD

DEG = 1.0 / RAD
#: the error integrals: (band inside which it integrates, clip, observation scale), deg or m/s
INT_SPEC = ((10.0, 20.0, 10.0), (5.0, 10.0, 5.0), (3.0, 20.0, 10.0))


class Integrals:
    """The observation's three error integrals (module docstring), in deg·s and m/s·s: the
    env's observer and a policy's flight computer keep one each, stepped once per frame."""

    __slots__ = ("values", "primed", "dt")

    def __init__(self, dt: float = 0.02):
        self.dt = float(dt)
        self.reset()

    def reset(self) -> None:
        self.values, self.primed = [0.0, 0.0, 0.0], False

    def step(self, errors: tuple[float, float, float]) -> list[float]:
        """Integrate (e_φ [rad], e_θ [rad], e_V [m/s]) over one frame (not on a flight's first
        call) and return the integrals' observation values."""
        if self.primed:
            vals = self.values
            for i, (e, (band, clip, _s)) in enumerate(zip((errors[0] * DEG, errors[1] * DEG, errors[2]), INT_SPEC)):
                if abs(e) < band:
                    x = vals[i] + e * self.dt
                    vals[i] = -clip if x < -clip else (clip if x > clip else x)
        self.primed = True
        return [v / sc for v, (_b, _c, sc) in zip(self.values, INT_SPEC)]


def kinematic_alpha_beta(u: float, v: float, w: float) -> tuple[float, float]:
    """α and β [rad] from the velocity over the ground in body axes (x forward, y right, z down)."""
    vt = math.sqrt(u * u + v * v + w * w)
    return math.atan2(w, u if abs(u) > 1e-6 else 1e-6), (math.asin(max(-1.0, min(1.0, v / vt))) if vt > 1e-6 else 0.0)


def body_ground_velocity(phi: float, theta: float, psi: float, vn: float, ve: float, vd: float
                         ) -> tuple[float, float, float]:
    """The NED velocity (GLOBAL_POSITION_INT's vx, vy, vz [m/s]) in body axes, ZYX Euler angles."""
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    u = ct * cp * vn + ct * sp * ve - st * vd
    v = (sf * st * cp - cf * sp) * vn + (sf * st * sp + cf * cp) * ve + sf * ct * vd
    w = (cf * st * cp + sf * sp) * vn + (cf * st * sp - sf * cp) * ve + cf * ct * vd
    return u, v, w


def actions_of(positions: Any) -> list[float]:
    """Commands (aileron, elevator, throttle 0..1, rudder) as the actions that give them."""
    a, e, t, r = (float(x) for x in positions)
    return [a, e, 2.0 * t - 1.0, r]


def observation(s: dict[str, float], goals: tuple[float, float, float], prev_action: Any, integrals: Integrals,
                v_mid: float, bound: float = 10.0) -> np.ndarray:
    """The 21 scaled values of the module docstring from the state ``s`` as measured (φ, θ,
    p, q, r, airspeed, and ug/vg/wg: the velocity over the ground in body axes [m/s]), the
    goals (φ, θ, V), the previous action and the airspeed range's middle, stepping
    ``integrals`` one frame: what the env observes and what a policy's flight computer builds."""
    d = RAD
    phi_g, th_g, v_g = goals
    e_phi, e_th, e_v = wrap(phi_g - s["phi"]), th_g - s["theta"], v_g - s["airspeed_m_s"]
    alpha, beta = kinematic_alpha_beta(s["ug"], s["vg"], s["wg"])
    ints = integrals.step((e_phi, e_th, e_v))
    a = prev_action
    o = np.array([e_phi / (30 * d), e_th / (10 * d), e_v / 5.0, s["p"] / (60 * d), s["q"] / (30 * d),
                  s["r"] / (30 * d), s["phi"] / (60 * d), s["theta"] / (20 * d), (s["airspeed_m_s"] - v_mid) / 10.0,
                  alpha / (10 * d), beta / (10 * d), a[0], a[1], a[2], a[3],
                  phi_g / (60 * d), th_g / (20 * d), (v_g - v_mid) / 10.0, ints[0], ints[1], ints[2]])
    return np.clip(o, -bound, bound).astype(np.float32)


def wrap(x: float) -> float:
    return (x + math.pi) % (2 * math.pi) - math.pi
