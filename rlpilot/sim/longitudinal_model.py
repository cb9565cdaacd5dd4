"""Longitudinal (3-DOF) equations of motion of the seed's aircraft: parameters and the ODE.

Axes and signs (body axes, SI, radians): ``u`` forward and ``w`` down along the body x/z
axes [m/s]; pitch ``theta`` and pitch rate ``q`` positive nose up; elevator ``de`` positive
trailing edge down (nose-down moment, ``cm_de < 0``); ``x`` forward along the ground [m],
``h`` altitude, up [m]. Angle of attack ``alpha = atan2(w, u) + alpha_gust``, airspeed
``V = sqrt(u² + w²)``, flight-path angle ``gamma = theta - atan2(w, u)``.

The model (the thesis' eqs. 2.1-2.3 with v = p = r = phi = 0; Table 2.2's coefficients)::

    qbar = rho V² / 2,  qhat = q c / (2V)
    CL = cl0 + cl_alpha alpha + cl_q qhat + cl_de de
    CD = cd0 + cd_alpha alpha + CL² / (pi e AR) + cd_de |de|      (the drag reading, below)
    Cm = cm0 + cm_alpha alpha + cm_q qhat + cm_de de                (cm_q = 0 if not pitch_damping)
    L = qbar S CL, D = qbar S CD  (wind axes, rotated into body axes by alpha)
    X = L sin(alpha) - D cos(alpha),  Z = -L cos(alpha) - D sin(alpha)
    T = throttle P eta / max(V, V_min)  along body x, through the c.g.
    u' = (X + T)/m - g sin(theta) - q w
    w' = Z/m + g cos(theta) + q u
    q' = qbar S c Cm / Iyy,  theta' = q
    x' = u cos(theta) + w sin(theta),  h' = u sin(theta) - w cos(theta)

The drag reading of Table 2.2: ``CD0 + CDα·α`` is the profile drag, the Oswald factor ``e``
with the aspect ratio gives the induced drag ``CL²/(π e AR)`` (the thesis' eq. 2.9,
``K = 1/(π e AR)``), and ``CDδe`` is a deflection drag, symmetric in the deflection:
``CDδe·|δe|`` (a signed ``CDδe·δe`` would make an up elevator *reduce* drag). The gust
enters as an angle-of-attack disturbance (``alpha_gust = w_g/V_ref``, as in pure pitch):
it rotates the aerodynamic forces with the total alpha; airspeed is the inertial one.

Everything is plain arithmetic (``+ - * /``, ``sqrt``) so it runs unchanged on Python floats
(one aircraft) and numpy arrays (a batch) with bit-identical results: the arctangent, sine
and cosine are Cephes' polynomials (:func:`atan_`, :func:`sincos`), not libm/SIMD calls,
which differ in the last bit between ``math`` and numpy on some CPUs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlpilot.sim.aircraft import AircraftConfig, default_config

Number = Any

# --- Cephes' double-precision atan and sin/cos (about 1 ulp), arithmetic only ---------------
_AP = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
       -1.228866684490136173410e2, -6.485021904942025371773e1)
_AQ = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
       4.853903996359136964868e2, 1.945506571482613964425e2)
_T3P8 = 2.41421356237309504880
_MOREBITS = 6.123233995736765886130e-17
_SIN = (1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6,
        -1.98412698295895385996e-4, 8.33333333332211858878e-3, -1.66666666666666307295e-1)
_COS = (-1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7,
        2.48015872888517045348e-5, -1.38888888888730564116e-3, 4.16666666666665929218e-2)
_DP1, _DP2, _DP3 = 7.85398125648498535156e-1, 3.77489470793079817668e-8, 2.69515142907905952645e-15
_PIO4 = math.pi / 4.0
#: The constants above by name, for the fused step (:mod:`rlpilot.sim.longitudinal_fused`).
CEPHES = {"atan_p": _AP, "atan_q": _AQ, "tan_3pi_8": _T3P8, "morebits": _MOREBITS, "sin": _SIN,
          "cos": _COS, "pi_4_parts": (_DP1, _DP2, _DP3), "pi_4": _PIO4}


def _atan_core(x: Number) -> Number:
    z = x * x
    p = (((_AP[0] * z + _AP[1]) * z + _AP[2]) * z + _AP[3]) * z + _AP[4]
    q = ((((z + _AQ[0]) * z + _AQ[1]) * z + _AQ[2]) * z + _AQ[3]) * z + _AQ[4]
    return x * (z * p / q) + x


def _atan_reduced(x: Number) -> Number:
    """atan for |x| > 0.66 (Cephes' range reduction)."""
    a = abs(x)
    big = a > _T3P8
    if isinstance(a, np.ndarray):
        arg = np.where(big, -1.0 / a, (a - 1.0) / (a + 1.0))
        y = np.where(big, math.pi / 2, _PIO4) + (_atan_core(arg) + np.where(big, _MOREBITS, 0.5 * _MOREBITS))
        return np.where(x < 0, -y, y)
    if big:
        y = math.pi / 2 + (_atan_core(-1.0 / a) + _MOREBITS)
    else:
        y = _PIO4 + (_atan_core((a - 1.0) / (a + 1.0)) + 0.5 * _MOREBITS)
    return -y if x < 0 else y


def atan_(x: Number) -> Number:
    """arctan(x) [rad], floats or arrays, the same bits for both."""
    if isinstance(x, np.ndarray):
        direct = _atan_core(x)
        far = np.abs(x) > 0.66
        return np.where(far, _atan_reduced(x), direct) if far.any() else direct
    return _atan_core(x) if -0.66 <= x <= 0.66 else _atan_reduced(x)


def atan2_(y: Number, x: Number) -> Number:
    """atan2(y, x) [rad] for x != 0 (the aircraft's alpha: ``x = u``)."""
    a = atan_(y / x)
    if isinstance(a, np.ndarray):
        return np.where(x < 0, np.where(y < 0, a - math.pi, a + math.pi), a) if (x < 0).any() else a
    if x < 0:
        return a - math.pi if y < 0 else a + math.pi
    return a


def _sincos_core(r: Number) -> tuple[Number, Number]:
    zz = r * r
    ps = ((((_SIN[0] * zz + _SIN[1]) * zz + _SIN[2]) * zz + _SIN[3]) * zz + _SIN[4]) * zz + _SIN[5]
    pc = ((((_COS[0] * zz + _COS[1]) * zz + _COS[2]) * zz + _COS[3]) * zz + _COS[4]) * zz + _COS[5]
    return r + r * zz * ps, 1.0 - 0.5 * zz + zz * zz * pc


def sincos(x: Number) -> tuple[Number, Number]:
    """(sin x, cos x), floats or arrays, the same bits for both (reduced by multiples of π/2)."""
    if isinstance(x, np.ndarray):
        if (np.abs(x) <= _PIO4).all():
            return _sincos_core(x)
        k = np.rint(x * (2.0 / math.pi))
        s, c = _sincos_core(((x - k * (2 * _DP1)) - k * (2 * _DP2)) - k * (2 * _DP3))
        m = k.astype(np.int64) & 3
        return (np.select([m == 0, m == 1, m == 2], [s, c, -s], -c),
                np.select([m == 0, m == 1, m == 2], [c, -s, -c], s))
    if -_PIO4 <= x <= _PIO4:
        return _sincos_core(x)
    k = float(round(x * (2.0 / math.pi)))
    s, c = _sincos_core(((x - k * (2 * _DP1)) - k * (2 * _DP2)) - k * (2 * _DP3))
    return ((s, c), (c, -s), (-s, -c), (-c, s))[int(k) & 3]


# --- parameters -----------------------------------------------------------------------------
@dataclass(frozen=True)
class LongParams:
    """Coefficients of the longitudinal ODE, precomputed from an :class:`AircraftConfig`.

    Fields are floats or (N,) arrays (per-aircraft values of a batch).

    - ``half_rho_s`` [kg/m]: rho S / 2 (qbar S = half_rho_s V²); ``half_chord_m``: c/2
    - ``mass_kg``, ``gravity_m_s2``; ``pitch_coef`` [1/m²]: rho S c / (2 Iyy) (q' = pitch_coef V² Cm)
    - ``cl0, cl_alpha, cl_q, cl_de``; ``cd0, cd_alpha, k_induced`` (1/(pi e AR)), ``cd_de``
    - ``cm0, cm_alpha, cm_q, cm_de`` (scaled by ``aero_scale``; ``cm_q`` 0 without pitch damping)
    - ``power_w`` [W]: max power x propeller efficiency x thrust scale; ``min_speed_m_s``
    """

    half_rho_s: Number
    half_chord_m: Number
    mass_kg: Number
    gravity_m_s2: Number
    pitch_coef: Number
    cl0: Number
    cl_alpha: Number
    cl_q: Number
    cl_de: Number
    cd0: Number
    cd_alpha: Number
    k_induced: Number
    cd_de: Number
    cm0: Number
    cm_alpha: Number
    cm_q: Number
    cm_de: Number
    power_w: Number
    min_speed_m_s: Number

    @classmethod
    def from_config(cls, cfg: AircraftConfig | None = None, aero_scale: Number = 1.0,
                    mass_scale: Number = 1.0, thrust_scale: Number = 1.0) -> "LongParams":
        """``aero_scale`` multiplies the moment coefficients (cm0, cm_alpha, cm_q, cm_de) as in
        :meth:`rlpilot.sim.dynamics.PlantParams.from_config`: a float, 4 floats or an (N, 4)
        array. ``mass_scale`` (the mass only: payload at the c.g., Iyy unchanged) and
        ``thrust_scale`` (the engine's power) are floats or (N,) arrays."""
        cfg = cfg or default_config()
        af, ae, fc, pr = cfg.airframe, cfg.aero, cfg.flight_condition, cfg.propulsion
        base = (ae.cm0, ae.cm_alpha, ae.cm_q if cfg.pitch_damping else 0.0, ae.cm_de)
        if isinstance(aero_scale, np.ndarray) and aero_scale.ndim == 2:
            cm = [aero_scale[:, i] * base[i] for i in range(4)]
        elif isinstance(aero_scale, (tuple, list)):
            cm = [float(c * s) for c, s in zip(base, aero_scale)]
        else:
            cm = [c * aero_scale for c in base]
        mass = af.mass_kg * (mass_scale if not isinstance(mass_scale, (list, tuple))
                             else np.asarray(mass_scale, dtype=float))
        power = pr.max_power_w * pr.propeller_efficiency * (
            thrust_scale if not isinstance(thrust_scale, (list, tuple)) else np.asarray(thrust_scale, dtype=float))
        rho_s = 0.5 * fc.air_density_kg_m3 * af.wing_area_m2
        return cls(rho_s, 0.5 * af.mac_m, mass, fc.gravity_m_s2, rho_s * af.mac_m / af.iyy_kg_m2,
                   ae.cl0, ae.cl_alpha, ae.cl_q, ae.cl_de, ae.cd0, ae.cd_alpha,
                   1.0 / (math.pi * ae.oswald_e * af.aspect_ratio), ae.cd_de,
                   cm[0], cm[1], cm[2], cm[3], power, pr.min_speed_m_s)


def thrust_n(throttle: Number, airspeed_m_s: Number, p: LongParams) -> Number:
    """Propeller thrust [N]: ``throttle * power_w / max(V, min_speed_m_s)``."""
    v = airspeed_m_s
    if isinstance(v, np.ndarray) or isinstance(p.min_speed_m_s, np.ndarray):
        return throttle * p.power_w / np.maximum(v, p.min_speed_m_s)
    return throttle * p.power_w / (v if v > p.min_speed_m_s else p.min_speed_m_s)


def abs_(x: Number) -> Number:
    return np.abs(x) if isinstance(x, np.ndarray) else abs(x)


def body_rates(u: Number, w: Number, q: Number, theta: Number, cl_b: Number, cd_b: Number,
               cm_b: Number, p: LongParams, alpha_gust: Number, gust_sc: tuple[Number, Number] | None,
               thrust_acc: Number | None, power_acc: Number) -> tuple[Number, ...]:
    """The ODE's core, with the elevator folded into ``cl_b = cl0 + cl_de de``, ``cd_b = cd0 +
    cd_de |de|``, ``cm_b = cm0 + cm_de de`` and ``gust_sc = gust_sincos(alpha_gust)`` (None: no gust). Thrust per
    unit mass is ``thrust_acc`` [m/s²] or, if that is None, ``power_acc / max(V, V_min)`` with
    ``power_acc = throttle P eta / m``."""
    v2 = u * u + w * w
    if isinstance(v2, np.ndarray):
        v = np.sqrt(v2)
        if thrust_acc is None:
            thrust_acc = power_acc / np.maximum(v, p.min_speed_m_s)
    else:
        v = math.sqrt(v2)
        if thrust_acc is None:
            thrust_acc = power_acc / (v if v > p.min_speed_m_s else p.min_speed_m_s)
    alpha = atan2_(w, u) if gust_sc is None else atan2_(w, u) + alpha_gust
    qhat = q * p.half_chord_m / v
    cl = cl_b + p.cl_alpha * alpha + p.cl_q * qhat
    cd = cd_b + p.cd_alpha * alpha + p.k_induced * cl * cl
    cm = cm_b + p.cm_alpha * alpha + p.cm_q * qhat
    st, ct = sincos(theta)
    g = p.gravity_m_s2
    # V sin(alpha), V cos(alpha) of the total alpha (body alpha rotated by the gust's; with
    # no gust, gust_sc None, exactly w and u: w*1 + u*0 = w)
    if gust_sc is None:
        vs, vc = w, u
    else:
        sg, cg = gust_sc
        vs = w * cg + u * sg
        vc = u * cg - w * sg
    # (L sin a - D cos a)/m = (rho S/2m) V (CL V sin a - CD V cos a), the z force likewise
    kv = p.half_rho_s / p.mass_kg * v
    du = kv * (cl * vs - cd * vc) + thrust_acc - g * st - q * w
    dw = g * ct + q * u - kv * (cl * vc + cd * vs)
    dq = p.pitch_coef * v2 * cm
    return du, dw, dq, q, u * ct + w * st, u * st - w * ct


def gust_sincos(alpha_gust: Number) -> tuple[Number, Number] | None:
    """``sincos(alpha_gust)``, or None when every gust is 0 (the rotation is then skipped)."""
    if isinstance(alpha_gust, np.ndarray):
        return sincos(alpha_gust) if alpha_gust.any() else None
    return sincos(alpha_gust) if alpha_gust != 0.0 else None


def long_derivatives(u: Number, w: Number, q: Number, theta: Number, elevator: Number,
                     throttle_thrust_n: Number, p: LongParams,
                     alpha_gust: Number = 0.0) -> tuple[Number, ...]:
    """d/dt (u, w, q, theta, x, h) for elevator [rad] and thrust [N] (see the module docstring
    for axes, signs and the equations). A pure function of floats or arrays."""
    de = elevator
    return body_rates(u, w, q, theta, p.cl0 + p.cl_de * de, p.cd0 + p.cd_de * abs_(de),
                      p.cm0 + p.cm_de * de, p, alpha_gust, gust_sincos(alpha_gust),
                      throttle_thrust_n / p.mass_kg, 0.0)


def long_rates(u: Number, w: Number, q: Number, theta: Number, elevator: Number,
               throttle: Number, p: LongParams, alpha_gust: Number = 0.0) -> tuple[Number, ...]:
    """As :func:`long_derivatives` with the throttle (0..1) instead of the thrust: the thrust
    is :func:`thrust_n` at this state's airspeed (what the plant integrates)."""
    de = elevator
    return body_rates(u, w, q, theta, p.cl0 + p.cl_de * de, p.cd0 + p.cd_de * abs_(de),
                      p.cm0 + p.cm_de * de, p, alpha_gust, gust_sincos(alpha_gust), None,
                      throttle * p.power_w / p.mass_kg)
