"""The longitudinal step fused: actuators + RK4 + the ODE in one function, one aircraft or a loop.

:func:`step_one` is :func:`rlpilot.sim.longitudinal.step_long` (the generic path: servo,
throttle, :func:`~rlpilot.sim.longitudinal_model.body_rates` per RK4 stage, on floats or
arrays) with every call unrolled and every constant taken once: the same IEEE operations in
the same order, so the same bits (a test holds it). It is plain Python arithmetic on floats
(``+ - * /``, ``math.sqrt``, comparisons) and therefore also valid numba source:
:func:`jit_kernels` compiles it (no fastmath: no reassociation, no fused multiply-add), and
:func:`step_batch` loops it over a batch held in preallocated arrays. One aircraft without
numba runs :func:`step_one` as Python; a batch without numba runs the generic numpy path.

The constants of one aircraft are a flat tuple/row, :data:`CONSTS` names its entries.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from rlpilot.sim.longitudinal_model import CEPHES

CONSTS = ("half_chord_m", "kv_coef", "gravity_m_s2", "pitch_coef", "cl0", "cl_alpha", "cl_q", "cl_de",
          "cd0", "cd_alpha", "k_induced", "cd_de", "cm0", "cm_alpha", "cm_q", "cm_de", "power_w",
          "inv_mass", "min_speed_m_s", "servo_limit", "servo_step", "servo_gain", "thr_step", "thr_gain")
STATE = ("u", "w", "q", "theta", "x", "h", "elevator", "throttle")

A0, A1, A2, A3, A4 = CEPHES["atan_p"]
B0, B1, B2, B3, B4 = CEPHES["atan_q"]
S0, S1, S2, S3, S4, S5 = CEPHES["sin"]
C0, C1, C2, C3, C4, C5 = CEPHES["cos"]
_DP1, _DP2, _DP3 = CEPHES["pi_4_parts"]
_T3P8, _MOREBITS, _PIO4 = CEPHES["tan_3pi_8"], CEPHES["morebits"], CEPHES["pi_4"]
PI = math.pi
HALF_PI = math.pi / 2
TWO_OVER_PI = 2.0 / math.pi
D1, D2, D3 = 2 * _DP1, 2 * _DP2, 2 * _DP3
MB, HMB = _MOREBITS, 0.5 * _MOREBITS


def consts(p: Any, sp: Any, tp: Any, n: int | None = None) -> Any:
    """The :data:`CONSTS` of a plant's LongParams ``p``, ServoParams ``sp`` and ThrottleParams
    ``tp``: a tuple of floats (``n`` None) or a C-contiguous (len(CONSTS), n) float64 array."""
    vals = (p.half_chord_m, p.half_rho_s / p.mass_kg, p.gravity_m_s2, p.pitch_coef, p.cl0,
            p.cl_alpha, p.cl_q, p.cl_de, p.cd0, p.cd_alpha, p.k_induced, p.cd_de, p.cm0, p.cm_alpha,
            p.cm_q, p.cm_de, p.power_w, 1.0 / p.mass_kg, p.min_speed_m_s, sp.limit_rad,
            sp.max_step_rad, sp.lag_gain, tp.max_step, tp.lag_gain)
    if n is None:
        return tuple(map(float, vals))
    return np.ascontiguousarray(np.stack([np.broadcast_to(np.asarray(v, dtype=np.float64), (n,))
                                          for v in vals]))


def step_one(u: float, w: float, q: float, th: float, x: float, z: float, de: float, thr: float,
             de_cmd: float, thr_cmd: float, c: Any, ag: float, sg: float, cg: float, gusty: bool,
             h: float, substeps: int) -> tuple:
    """One control period of one aircraft: returns (u, w, q, theta, x, h, elevator, throttle,
    alpha), alpha = ``atan2_(w, u)`` of the new state (handed back so that nobody computes it again).
    ``c``: its
    :data:`CONSTS`; ``gusty``: rotate by the gust (``ag``, ``sg = sin ag``, ``cg = cos ag``)
    as the generic path does when any gust of the batch is non-zero."""
    (hc, kvc, g, pc, cl0, cla, clq, clde, cd0, cda, kin, cdde, cm0, cma, cmq, cmde, pw, im, vmin,
     lim, smax, sgain, tmax, tgain) = (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9],
                                       c[10], c[11], c[12], c[13], c[14], c[15], c[16], c[17], c[18],
                                       c[19], c[20], c[21], c[22], c[23])
    hh = 0.5 * h
    h6 = h / 6.0
    target = de_cmd
    if target != target:
        pass
    elif target < -lim:
        target = -lim
    elif target > lim:
        target = lim
    tt = thr_cmd  # the throttle's saturation 0..1
    if tt != tt:
        pass
    elif tt < 0.0:
        tt = 0.0
    elif tt > 1.0:
        tt = 1.0
    for _ in range(substeps):
        m = (target - de) * sgain
        if m == m:
            m = -smax if m < -smax else (smax if m > smax else m)
        de = de + m
        m = (tt - thr) * tgain
        if m == m:
            m = -tmax if m < -tmax else (tmax if m > tmax else m)
        thr = thr + m
        cl_b = cl0 + clde * de
        cd_b = cd0 + cdde * abs(de)
        cm_b = cm0 + cmde * de
        pa = thr * pw * im
        su = sw = sq = st_ = sx = sz = 0.0
        ku = kw = kq = kt = 0.0
        for s in range(4):
            if s == 0:
                uu, ww, qq, tq = u, w, q, th
            else:
                f = h if s == 3 else hh
                uu, ww, qq, tq = u + f * ku, w + f * kw, q + f * kq, th + f * kt
            v2 = uu * uu + ww * ww
            v = math.sqrt(v2)
            ta = pa / (v if v > vmin else vmin)
            # alpha = atan2_(ww, uu): Cephes' atan of ww/uu, then the quadrant
            xa = ww / uu
            if -0.66 <= xa <= 0.66:
                zt = xa * xa
                pp = (((A0 * zt + A1) * zt + A2) * zt + A3) * zt + A4
                qp = ((((zt + B0) * zt + B1) * zt + B2) * zt + B3) * zt + B4
                al = xa * (zt * pp / qp) + xa
            else:
                aa = abs(xa)
                if aa > _T3P8:
                    r = -1.0 / aa
                    base, mb = HALF_PI, MB
                else:
                    r = (aa - 1.0) / (aa + 1.0)
                    base, mb = _PIO4, HMB
                zt = r * r
                pp = (((A0 * zt + A1) * zt + A2) * zt + A3) * zt + A4
                qp = ((((zt + B0) * zt + B1) * zt + B2) * zt + B3) * zt + B4
                al = base + ((r * (zt * pp / qp) + r) + mb)
                if xa < 0:
                    al = -al
            if uu < 0:
                al = al - PI if ww < 0 else al + PI
            if gusty:
                al = al + ag
                vs = ww * cg + uu * sg
                vc = uu * cg - ww * sg
            else:
                vs, vc = ww, uu
            qh = qq * hc / v
            cl = cl_b + cla * al + clq * qh
            cd = cd_b + cda * al + kin * cl * cl
            cm = cm_b + cma * al + cmq * qh
            # (sin, cos) of tq: Cephes' polynomials, reduced by multiples of pi/2 beyond pi/4
            if -_PIO4 <= tq <= _PIO4:
                k = 0
                r = tq
            else:
                kf = float(round(tq * TWO_OVER_PI))
                k = int(kf) & 3
                r = ((tq - kf * D1) - kf * D2) - kf * D3
            zz = r * r
            ps = ((((S0 * zz + S1) * zz + S2) * zz + S3) * zz + S4) * zz + S5
            pq = ((((C0 * zz + C1) * zz + C2) * zz + C3) * zz + C4) * zz + C5
            sn = r + r * zz * ps
            cs = 1.0 - 0.5 * zz + zz * zz * pq
            if k == 0:
                sn_, cs_ = sn, cs
            elif k == 1:
                sn_, cs_ = cs, -sn
            elif k == 2:
                sn_, cs_ = -sn, -cs
            else:
                sn_, cs_ = -cs, sn
            kv = kvc * v
            ku = kv * (cl * vs - cd * vc) + ta - g * sn_ - qq * ww
            kw = g * cs_ + qq * uu - kv * (cl * vc + cd * vs)
            kq = pc * v2 * cm
            kt = qq
            kx = uu * cs_ + ww * sn_
            kz = uu * sn_ - ww * cs_
            if s == 0:
                su, sw, sq, st_, sx, sz = ku, kw, kq, kt, kx, kz
            elif s == 3:
                su, sw, sq, st_, sx, sz = su + ku, sw + kw, sq + kq, st_ + kt, sx + kx, sz + kz
            else:
                su, sw, sq = su + 2.0 * ku, sw + 2.0 * kw, sq + 2.0 * kq
                st_, sx, sz = st_ + 2.0 * kt, sx + 2.0 * kx, sz + 2.0 * kz
        u = u + h6 * su
        w = w + h6 * sw
        q = q + h6 * sq
        th = th + h6 * st_
        x = x + h6 * sx
        z = z + h6 * sz
    # the new state's alpha = atan2_(w, u), as in the stages
    xa = w / u
    if -0.66 <= xa <= 0.66:
        zt = xa * xa
        pp = (((A0 * zt + A1) * zt + A2) * zt + A3) * zt + A4
        qp = ((((zt + B0) * zt + B1) * zt + B2) * zt + B3) * zt + B4
        al = xa * (zt * pp / qp) + xa
    else:
        aa = abs(xa)
        if aa > _T3P8:
            r, base, mb = -1.0 / aa, HALF_PI, MB
        else:
            r, base, mb = (aa - 1.0) / (aa + 1.0), _PIO4, HMB
        zt = r * r
        pp = (((A0 * zt + A1) * zt + A2) * zt + A3) * zt + A4
        qp = ((((zt + B0) * zt + B1) * zt + B2) * zt + B3) * zt + B4
        al = base + ((r * (zt * pp / qp) + r) + mb)
        if xa < 0:
            al = -al
    if u < 0:
        al = al - PI if w < 0 else al + PI
    return u, w, q, th, x, z, de, thr, al



BLOCK = 64  # aircraft per block of the batch kernel: its work arrays stay in the L1 cache


def step_batch(state: np.ndarray, c: np.ndarray, de_cmd: np.ndarray, thr_cmd: np.ndarray,
               ag: np.ndarray, sg: np.ndarray, cg: np.ndarray, gusty: bool, h: float,
               substeps: int) -> None:
    """:func:`step_one` for every aircraft of a batch, in place: ``state`` is (8, n) in
    :data:`STATE` order, ``c`` (len(CONSTS), n). Meant to run compiled (:func:`jit_kernels`).

    The same operations as :func:`step_one`, written for the compiler: blocks of
    :data:`BLOCK` aircraft, and inside a block each RK4 stage is one branch-free loop over its
    aircraft (the branches become selects; the two atan ranges share one division, the
    quotient of the chosen operands), so that it vectorises and overlaps aircraft instead of
    waiting on one aircraft's chain of divisions."""
    n = state.shape[1]
    hh = 0.5 * h
    h6 = h / 6.0
    wk = np.empty((20, BLOCK))
    u, w, q, th, x, z, de, thr = wk[0], wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7]
    ku, kw, kq, kt, su, sw, sq, st_ = wk[8], wk[9], wk[10], wk[11], wk[12], wk[13], wk[14], wk[15]
    sx, sz, tgt, tt = wk[16], wk[17], wk[18], wk[19]
    wk2 = np.empty((6, BLOCK))
    clb, cdb, cmb, pa, kx, kz = wk2[0], wk2[1], wk2[2], wk2[3], wk2[4], wk2[5]
    for b0 in range(0, n, BLOCK):
        m = min(BLOCK, n - b0)
        for j in range(m):
            i = b0 + j
            u[j], w[j], q[j], th[j] = state[0, i], state[1, i], state[2, i], state[3, i]
            x[j], z[j], de[j], thr[j] = state[4, i], state[5, i], state[6, i], state[7, i]
            lim = c[19, i]
            t = de_cmd[i]
            tgt[j] = t if t != t else (-lim if t < -lim else (lim if t > lim else t))
            t = thr_cmd[i]
            tt[j] = t if t != t else (0.0 if t < 0.0 else (1.0 if t > 1.0 else t))
        for _ in range(substeps):
            for j in range(m):
                i = b0 + j
                smax, tmax = c[20, i], c[22, i]
                mv = (tgt[j] - de[j]) * c[21, i]
                mv = mv if mv != mv else (-smax if mv < -smax else (smax if mv > smax else mv))
                e = de[j] + mv
                de[j] = e
                mv = (tt[j] - thr[j]) * c[23, i]
                mv = mv if mv != mv else (-tmax if mv < -tmax else (tmax if mv > tmax else mv))
                tq = thr[j] + mv
                thr[j] = tq
                clb[j] = c[4, i] + c[7, i] * e
                cdb[j] = c[8, i] + c[11, i] * abs(e)
                cmb[j] = c[12, i] + c[15, i] * e
                pa[j] = tq * c[16, i] * c[17, i]
            for s in range(4):
                f = h if s == 3 else hh
                for j in range(m):
                    i = b0 + j
                    if s == 0:
                        uu, ww, qq, tq = u[j], w[j], q[j], th[j]
                    else:
                        uu, ww, qq, tq = u[j] + f * ku[j], w[j] + f * kw[j], q[j] + f * kq[j], th[j] + f * kt[j]
                    v2 = uu * uu + ww * ww
                    v = math.sqrt(v2)
                    vmin = c[18, i]
                    ta = pa[j] / (v if v > vmin else vmin)
                    xa = ww / uu
                    aa = abs(xa)
                    direct = -0.66 <= xa <= 0.66
                    big = aa > _T3P8
                    r = (xa if direct else (-1.0 if big else aa - 1.0)) / (1.0 if direct else (aa if big else aa + 1.0))
                    zt = r * r
                    pp = (((A0 * zt + A1) * zt + A2) * zt + A3) * zt + A4
                    qp = ((((zt + B0) * zt + B1) * zt + B2) * zt + B3) * zt + B4
                    core = r * (zt * pp / qp) + r
                    red = (HALF_PI if big else _PIO4) + (core + (MB if big else HMB))
                    al = core if direct else (-red if xa < 0 else red)
                    al = al if not uu < 0 else (al - PI if ww < 0 else al + PI)
                    if gusty:
                        al = al + ag[i]
                        vs = ww * cg[i] + uu * sg[i]
                        vc = uu * cg[i] - ww * sg[i]
                    else:
                        vs, vc = ww, uu
                    qh = qq * c[0, i] / v
                    cl = clb[j] + c[5, i] * al + c[6, i] * qh
                    cd = cdb[j] + c[9, i] * al + c[10, i] * cl * cl
                    cm = cmb[j] + c[13, i] * al + c[14, i] * qh
                    inside = -_PIO4 <= tq <= _PIO4
                    kf = 0.0 if inside else np.rint(tq * TWO_OVER_PI)
                    r = tq if inside else ((tq - kf * D1) - kf * D2) - kf * D3
                    k = int(kf) & 3
                    zz = r * r
                    ps = ((((S0 * zz + S1) * zz + S2) * zz + S3) * zz + S4) * zz + S5
                    pq = ((((C0 * zz + C1) * zz + C2) * zz + C3) * zz + C4) * zz + C5
                    sn = r + r * zz * ps
                    cs = 1.0 - 0.5 * zz + zz * zz * pq
                    sn_ = sn if k == 0 else (cs if k == 1 else (-sn if k == 2 else -cs))
                    cs_ = cs if k == 0 else (-sn if k == 1 else (-cs if k == 2 else sn))
                    g = c[2, i]
                    kv = c[1, i] * v
                    a = kv * (cl * vs - cd * vc) + ta - g * sn_ - qq * ww
                    b = g * cs_ + qq * uu - kv * (cl * vc + cd * vs)
                    d = c[3, i] * v2 * cm
                    ex = uu * cs_ + ww * sn_
                    ez = uu * sn_ - ww * cs_
                    ku[j], kw[j], kq[j], kt[j] = a, b, d, qq
                    if s == 0:
                        su[j], sw[j], sq[j], st_[j], sx[j], sz[j] = a, b, d, qq, ex, ez
                    elif s == 3:
                        su[j], sw[j], sq[j] = su[j] + a, sw[j] + b, sq[j] + d
                        st_[j], sx[j], sz[j] = st_[j] + qq, sx[j] + ex, sz[j] + ez
                    else:
                        su[j], sw[j], sq[j] = su[j] + 2.0 * a, sw[j] + 2.0 * b, sq[j] + 2.0 * d
                        st_[j], sx[j], sz[j] = st_[j] + 2.0 * qq, sx[j] + 2.0 * ex, sz[j] + 2.0 * ez
            for j in range(m):
                u[j] = u[j] + h6 * su[j]
                w[j] = w[j] + h6 * sw[j]
                q[j] = q[j] + h6 * sq[j]
                th[j] = th[j] + h6 * st_[j]
                x[j] = x[j] + h6 * sx[j]
                z[j] = z[j] + h6 * sz[j]
        for j in range(m):
            i = b0 + j
            state[0, i], state[1, i], state[2, i], state[3, i] = u[j], w[j], q[j], th[j]
            state[4, i], state[5, i], state[6, i], state[7, i] = x[j], z[j], de[j], thr[j]


def trim_one(m: float, g: float, hrs: float, cl0: float, cla: float, clde: float, cd0: float,
             cda: float, kin: float, cdde: float, cm0: float, cma: float, cmde: float, pw: float,
             vmin: float, v: float, gamma: float, iterations: int) -> tuple:
    """:func:`rlpilot.sim.longitudinal_trim.trim_arrays` for one aircraft (the same bits):
    (alpha, elevator, throttle, thrust, cos alpha, sin alpha)."""
    def sc(x: float) -> tuple:  # sincos() of longitudinal_model, on a float
        if -_PIO4 <= x <= _PIO4:
            k, r = 0, x
        else:
            kf = float(round(x * TWO_OVER_PI))
            k, r = int(kf) & 3, ((x - kf * D1) - kf * D2) - kf * D3
        zz = r * r
        sn = r + r * zz * (((((S0 * zz + S1) * zz + S2) * zz + S3) * zz + S4) * zz + S5)
        cs = 1.0 - 0.5 * zz + zz * zz * (((((C0 * zz + C1) * zz + C2) * zz + C3) * zz + C4) * zz + C5)
        return (sn, cs) if k == 0 else ((cs, -sn) if k == 1 else ((-sn, -cs) if k == 2 else (-cs, sn)))

    weight = m * g
    qs = hrs * v * v
    sg, cg = sc(gamma)
    a, b = cl0 - clde * cm0 / cmde, cla - clde * cma / cmde
    alpha = 0.0 * qs
    for it in range(iterations + 1):
        de = -(cm0 + cma * alpha) / cmde
        cl = cl0 + cla * alpha + clde * de
        drag = qs * (cd0 + cda * alpha + kin * cl * cl + cdde * abs(de))
        sa, ca = sc(alpha)
        thrust = (drag + weight * sg) / ca
        if it == iterations:
            return alpha, de, thrust / (1.0 * pw / (v if v > vmin else vmin)), thrust, ca, sa
        alpha = ((weight * cg - thrust * sa) / qs - a) / b
    return alpha, 0.0, 0.0, 0.0, 1.0, 0.0  # not reached


_KERNELS: list = []


def jit_kernels() -> tuple | None:
    """(step_one, step_batch, trim_one) compiled by numba (cached on disk), or None where numba is not
    installed or ``RLPILOT_NO_JIT=1``. Imported on the first call only: nothing else pays for
    numba's import."""
    if not _KERNELS:
        kernels = None
        if os.environ.get("RLPILOT_NO_JIT", "") not in ("1", "true", "yes"):
            try:
                import numba
            except ImportError:
                numba = None
            if numba is not None:
                jit = numba.njit(cache=True, fastmath=False, error_model="numpy")
                one = jit(step_one)
                kernels = (one, jit(step_batch), jit(trim_one))
        _KERNELS.append(kernels)
    return _KERNELS[0]
