"""Longitudinal (3-DOF) equations of motion of the seed's aircraft: parameters, the ODE and
the one kernel that integrates it (numba), for one aircraft or a batch.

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

The kernel: :func:`step` advances a batch held in a (8, n) state array (:data:`STATE`) by
one control period, RK4 over :func:`rates`, written once; one aircraft is a batch of one
(:func:`step_one`). It is compiled by numba without fastmath (no reassociation, no fused
multiply-add), so its bits do not depend on the batch size. Its arctangent, sine and cosine
are Cephes' polynomials (:func:`cephes_atan2`, :func:`cephes_sincos`, branch-free; for
Python's floats and arrays :func:`atan2_`, :func:`sincos`) rather than libm calls:
inlined, they let the compiler run the batch's aircraft side by side in SIMD lanes, which a
call into libm forbids. :data:`CONSTS` names the per-aircraft constants (a (K, n) array).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from rlpilot.sim.aircraft import AircraftConfig, default_config

Number = Any
jit = numba.njit(cache=True, fastmath=False, error_model="numpy")
inlined = numba.njit(cache=True, fastmath=False, error_model="numpy", inline="always")  # for the SIMD loop

# --- Cephes' double-precision atan and sin/cos (about 1 ulp) ----------------------------------
A0, A1, A2, A3, A4 = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
                      -1.228866684490136173410e2, -6.485021904942025371773e1)
B0, B1, B2, B3, B4 = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
                      4.853903996359136964868e2, 1.945506571482613964425e2)
S0, S1, S2, S3, S4, S5 = (1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6,
                          -1.98412698295895385996e-4, 8.33333333332211858878e-3, -1.66666666666666307295e-1)
C0, C1, C2, C3, C4, C5 = (-1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7,
                          2.48015872888517045348e-5, -1.38888888888730564116e-3, 4.16666666666665929218e-2)
D1, D2, D3 = 2 * 7.85398125648498535156e-1, 2 * 3.77489470793079817668e-8, 2 * 2.69515142907905952645e-15
T3P8, MB, HMB = 2.41421356237309504880, 6.123233995736765886130e-17, 0.5 * 6.123233995736765886130e-17
PI, HALF_PI, PI_4, TWO_OVER_PI = math.pi, math.pi / 2, math.pi / 4.0, 2.0 / math.pi
#: The sine and cosine constants by name, for code written from them elsewhere (the C export).
CEPHES = {"sin": (S0, S1, S2, S3, S4, S5), "cos": (C0, C1, C2, C3, C4, C5), "pi_4": PI_4,
          "pi_4_parts": (0.5 * D1, 0.5 * D2, 0.5 * D3)}


@jit
def cephes_atan2(y: float, x: float) -> float:
    """atan2(y, x) [rad] for x != 0 (the aircraft's alpha: ``x = u``): Cephes' atan of y/x
    (the two reduced ranges share one division), then the quadrant."""
    xa = y / x
    aa = abs(xa)
    direct = -0.66 <= xa <= 0.66
    big = aa > T3P8
    r = (xa if direct else (-1.0 if big else aa - 1.0)) / (1.0 if direct else (aa if big else aa + 1.0))
    zt = r * r
    pp = (((A0 * zt + A1) * zt + A2) * zt + A3) * zt + A4
    qp = ((((zt + B0) * zt + B1) * zt + B2) * zt + B3) * zt + B4
    core = r * (zt * pp / qp) + r
    red = (HALF_PI if big else PI_4) + (core + (MB if big else HMB))
    a = core if direct else (-red if xa < 0 else red)
    return a if not x < 0 else (a - PI if y < 0 else a + PI)


@jit
def cephes_sincos(x: float) -> tuple[float, float]:
    """(sin x, cos x): Cephes' polynomials, reduced by multiples of π/2 beyond π/4."""
    inside = -PI_4 <= x <= PI_4
    kf = 0.0 if inside else np.rint(x * TWO_OVER_PI)
    r = x if inside else ((x - kf * D1) - kf * D2) - kf * D3
    k = int(kf) & 3
    zz = r * r
    sn = r + r * zz * (((((S0 * zz + S1) * zz + S2) * zz + S3) * zz + S4) * zz + S5)
    cs = 1.0 - 0.5 * zz + zz * zz * (((((C0 * zz + C1) * zz + C2) * zz + C3) * zz + C4) * zz + C5)
    a = sn if k & 1 == 0 else cs  # quadrant k: (sn, cs), (cs, -sn), (-sn, -cs), (-cs, sn)
    b = cs if k & 1 == 0 else sn
    return (a if k & 2 == 0 else -a), (b if (k + 1) & 2 == 0 else -b)


@jit
def _trig_many(f: int, y: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.empty((2, y.shape[0]))
    for i in range(y.shape[0]):
        if f == 0:
            out[0, i] = cephes_atan2(y[i], x[i])
        else:
            out[0, i], out[1, i] = cephes_sincos(y[i])
    return out


def _many(f: int, y: Any, x: Any = 0.0) -> np.ndarray:
    y, x = np.broadcast_arrays(np.asarray(y, dtype=np.float64), np.asarray(x, dtype=np.float64))
    out = _trig_many(f, np.ascontiguousarray(y).reshape(-1), np.ascontiguousarray(x).reshape(-1))
    return out.reshape((2,) + y.shape)


def atan2_(y: Number, x: Number) -> Number:
    """:func:`cephes_atan2` of floats (a float) or arrays (elementwise)."""
    if isinstance(y, np.ndarray) or isinstance(x, np.ndarray):
        return _many(0, y, x)[0]
    return cephes_atan2(float(y), float(x))


def sincos(x: Number) -> tuple[Number, Number]:
    """:func:`cephes_sincos` of a float (two floats) or an array (two arrays, elementwise)."""
    if isinstance(x, np.ndarray):
        s, c = _many(1, x)
        return s, c
    return cephes_sincos(float(x))


def abs_(x: Number) -> Number:
    return np.abs(x) if isinstance(x, np.ndarray) else abs(x)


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


#: The kernel's per-aircraft constants, the rows of the (len(CONSTS), n) array of :func:`consts`.
CONSTS = ("half_chord_m", "kv_coef", "gravity_m_s2", "pitch_coef", "cl0", "cl_alpha", "cl_q", "cl_de",
          "cd0", "cd_alpha", "k_induced", "cd_de", "cm0", "cm_alpha", "cm_q", "cm_de", "power_w",
          "inv_mass", "min_speed_m_s", "servo_limit", "servo_step", "servo_gain", "thr_step", "thr_gain",
          "mass_kg", "half_rho_s")
#: The rows of the kernel's (8, n) state array.
STATE = ("u", "w", "q", "theta", "x", "h", "elevator", "throttle")
K = len(CONSTS)


def consts(p: LongParams, sp: Any = None, tp: Any = None, n: int | None = None) -> np.ndarray:
    """The :data:`CONSTS` of LongParams ``p``, ServoParams ``sp`` and ThrottleParams ``tp``
    (None: no actuators, for the ODE alone) as a C-contiguous (len(CONSTS), n) float64 array
    (``n`` None: one aircraft, n = 1)."""
    act = (sp.limit_rad, sp.max_step_rad, sp.lag_gain, tp.max_step, tp.lag_gain) if sp is not None else (0.0,) * 5
    vals = (p.half_chord_m, p.half_rho_s / p.mass_kg, p.gravity_m_s2, p.pitch_coef, p.cl0,
            p.cl_alpha, p.cl_q, p.cl_de, p.cd0, p.cd_alpha, p.k_induced, p.cd_de, p.cm0, p.cm_alpha,
            p.cm_q, p.cm_de, p.power_w, 1.0 / p.mass_kg, p.min_speed_m_s) + act + (p.mass_kg, p.half_rho_s)
    if n is None and not any(isinstance(v, np.ndarray) for v in vals):
        return np.array(vals, dtype=np.float64)[:, None]
    shape = (1 if n is None else n,)
    return np.ascontiguousarray(np.stack([np.broadcast_to(np.asarray(v, dtype=np.float64), shape) for v in vals]))


# --- the ODE and its integration -----------------------------------------------------------
@jit
def constants(a: np.ndarray, b: int, st: int) -> tuple:
    """The :data:`CONSTS` of one aircraft as a tuple, read from ``a[b + r * st]`` (r = row)."""
    return (a[b], a[b + st], a[b + 2 * st], a[b + 3 * st], a[b + 4 * st], a[b + 5 * st], a[b + 6 * st],
            a[b + 7 * st], a[b + 8 * st], a[b + 9 * st], a[b + 10 * st], a[b + 11 * st], a[b + 12 * st],
            a[b + 13 * st], a[b + 14 * st], a[b + 15 * st], a[b + 16 * st], a[b + 17 * st], a[b + 18 * st],
            a[b + 19 * st], a[b + 20 * st], a[b + 21 * st], a[b + 22 * st], a[b + 23 * st], a[b + 24 * st],
            a[b + 25 * st])


@inlined
def rates(u: float, w: float, q: float, th: float, clb: float, cdb: float, cmb: float, pa: float,
          ag: float, sg: float, cg: float, k: tuple) -> tuple:
    """d/dt (u, w, q, theta, x, h) with the elevator folded into ``clb = cl0 + cl_de de``,
    ``cdb = cd0 + cd_de |de|``, ``cmb = cm0 + cm_de de``, the engine into ``pa = throttle P
    eta / m`` (thrust per mass = pa / max(V, V_min)), the gust ``ag`` (``sg, cg`` = its sin,
    cos) and the aircraft's :func:`constants` ``k``."""
    v2 = u * u + w * w
    v = math.sqrt(v2)
    ta = pa / (v if v > k[18] else k[18])
    al = cephes_atan2(w, u) + ag
    vs = w * cg + u * sg  # V sin(alpha), V cos(alpha) of the total alpha (no gust: w, u)
    vc = u * cg - w * sg
    qh = q * k[0] / v
    cl = clb + k[5] * al + k[6] * qh
    cd = cdb + k[9] * al + k[10] * cl * cl
    cm = cmb + k[13] * al + k[14] * qh
    sn, cs = cephes_sincos(th)
    g = k[2]
    # (L sin a - D cos a)/m = (rho S/2m) V (CL V sin a - CD V cos a), the z force likewise
    kv = k[1] * v
    return (kv * (cl * vs - cd * vc) + ta - g * sn - q * w, g * cs + q * u - kv * (cl * vc + cd * vs),
            k[3] * v2 * cm, q, u * cs + w * sn, u * sn - w * cs)


@jit
def clip(x: float, lo: float, hi: float) -> float:
    """``min(max(x, lo), hi)``, NaN passing through."""
    return x if x != x else (lo if x < lo else (hi if x > hi else x))


@inlined
def substep(u: float, w: float, q: float, th: float, x: float, z: float, de: float, thr: float,
            t: float, tt: float, ag: float, sg: float, cg: float, k: tuple, h: float) -> tuple:
    """One RK4 step of ``h`` of one aircraft: both actuators first move toward their saturated
    commands (``t`` elevator, ``tt`` throttle: the lag's share of the gap, clipped to the rate
    limit), then the body is integrated with them held; the thrust follows the airspeed inside
    the stages. Returns the new (u, w, q, theta, x, h, elevator, throttle)."""
    de = de + clip((t - de) * k[21], -k[20], k[20])
    thr = thr + clip((tt - thr) * k[23], -k[22], k[22])
    clb, cdb, cmb, pa = k[4] + k[7] * de, k[8] + k[11] * abs(de), k[12] + k[15] * de, thr * k[16] * k[17]
    hh = 0.5 * h
    h6 = h / 6.0
    k1 = rates(u, w, q, th, clb, cdb, cmb, pa, ag, sg, cg, k)
    k2 = rates(u + hh * k1[0], w + hh * k1[1], q + hh * k1[2], th + hh * k1[3], clb, cdb, cmb, pa, ag, sg, cg, k)
    k3 = rates(u + hh * k2[0], w + hh * k2[1], q + hh * k2[2], th + hh * k2[3], clb, cdb, cmb, pa, ag, sg, cg, k)
    k4 = rates(u + h * k3[0], w + h * k3[1], q + h * k3[2], th + h * k3[3], clb, cdb, cmb, pa, ag, sg, cg, k)
    return (u + h6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]), w + h6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            q + h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]), th + h6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
            x + h6 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]), z + h6 * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
            de, thr)


BLOCK = 64  # aircraft per block of :func:`step`: its work array stays in the L1 cache


@jit
def step(s: np.ndarray, c: np.ndarray, cmd: np.ndarray, h: float, substeps: int) -> None:
    """One control period of every aircraft, in place: ``s`` (8, n) its :data:`STATE`, ``c``
    (K, n) its :data:`CONSTS`, ``cmd`` (5, n) its elevator and throttle commands and its gust
    (alpha, sin, cos), held over the period: ``substeps`` :func:`substep` of ``h``.

    For the compiler: blocks of :data:`BLOCK` aircraft are copied into one work array whose
    rows lie a constant distance apart, so that the loop over a block's aircraft (innermost)
    has no aliasing to check at run time and runs its aircraft side by side in SIMD lanes."""
    n = s.shape[1]
    B = BLOCK
    R = 8 + K  # the work array's rows: state, constants, then the 5 commands
    wk = np.empty((R + 5) * B)
    for b0 in range(0, n, B):
        m = min(B, n - b0)
        for j in range(m):
            for r in range(8):
                wk[r * B + j] = s[r, b0 + j]
            for r in range(K):
                wk[(8 + r) * B + j] = c[r, b0 + j]
            wk[R * B + j] = clip(cmd[0, b0 + j], -c[19, b0 + j], c[19, b0 + j])
            wk[(R + 1) * B + j] = clip(cmd[1, b0 + j], 0.0, 1.0)
            for r in range(2, 5):
                wk[(R + r) * B + j] = cmd[r, b0 + j]
        for _ in range(substeps):
            for j in range(m):
                y = substep(wk[j], wk[B + j], wk[2 * B + j], wk[3 * B + j], wk[4 * B + j], wk[5 * B + j],
                            wk[6 * B + j], wk[7 * B + j], wk[R * B + j], wk[(R + 1) * B + j],
                            wk[(R + 2) * B + j], wk[(R + 3) * B + j], wk[(R + 4) * B + j],
                            constants(wk, 8 * B + j, B), h)
                wk[j], wk[B + j], wk[2 * B + j], wk[3 * B + j] = y[0], y[1], y[2], y[3]
                wk[4 * B + j], wk[5 * B + j], wk[6 * B + j], wk[7 * B + j] = y[4], y[5], y[6], y[7]
        for j in range(m):
            for r in range(8):
                s[r, b0 + j] = wk[r * B + j]


@jit
def step_one(u: float, w: float, q: float, th: float, x: float, z: float, de: float, thr: float,
             de_cmd: float, thr_cmd: float, ag: float, sg: float, cg: float, c: np.ndarray, h: float,
             substeps: int) -> tuple:
    """:func:`step` for one aircraft held in floats (``c``: its (K,) :data:`CONSTS`), the same
    :func:`substep` without the batch's copies: (u, w, q, theta, x, h, elevator, throttle,
    alpha), alpha = ``atan2_(w, u)`` of the new state."""
    k = constants(c, 0, 1)
    t, tt = clip(de_cmd, -k[19], k[19]), clip(thr_cmd, 0.0, 1.0)
    for _ in range(substeps):
        u, w, q, th, x, z, de, thr = substep(u, w, q, th, x, z, de, thr, t, tt, ag, sg, cg, k, h)
    return u, w, q, th, x, z, de, thr, cephes_atan2(w, u)
