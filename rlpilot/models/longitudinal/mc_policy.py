"""The shipped longitudinal policy for a batch of aircraft: the Monte-Carlo's twin of
:class:`LongPolicyController` (imported from :mod:`rlpilot.models.longitudinal.mc_batch`, the
one place the scalar controllers are named).

Its observer (``long_est``: the two error integrals, the moment and the thrust observers of
rlpilot/autopilot/disturbance.py) is the scalar observer's arithmetic, written again as a
numba loop over the aircraft (:func:`observe_rows`): the float32 observation is equal to the
bit. Its network (:func:`net_rows`) runs each aircraft's layers as ``Policy.act`` runs them
for one observation, the same BLAS matrix-vector product (``cblas_sgemv`` of the library
numpy calls, found by :func:`blas_sgemv`), the bias and the ReLU in float32, the output's
tanh numpy's: the actions are equal to ``act``'s to the bit wherever numpy's matmul takes
that BLAS route; numpy picks its own loop instead for some array alignments, so a run's
actions can differ from another's in the last float32 bits (measured: 6e-10 on one throttle
in a full test run; the tests hold the policy to 1e-6 relative). Where the library's
``cblas_sgemv`` is not found, the network runs as float32 matrix products over the batch,
which sum in another order than ``act``'s (float32 rounding).
"""

from __future__ import annotations

import ctypes
import math
from functools import lru_cache
from typing import Any

import numba
import numpy as np

from rlpilot.models.longitudinal.mc_batch import (DEG, LongPolicyController, clip, limit, limits_tuple, njit,
                                                  table_of, trim_at)
from rlpilot.sim.longitudinal.kernel import cephes_sincos


@njit
def needed(m, vdot, v, alpha, theta, q, de):
    """ThrustObserver._needed: the nominal aircraft's throttle for ``vdot``."""
    rs, mass, g, cl0, cl_a, cl_qc, cl_de, cd0, cd_a, kk, cd_de, power, vmin = (
        m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8], m[9], m[10], m[11], m[12])
    cl = cl0 + cl_a * alpha + cl_qc * q / v + cl_de * de
    drag = rs * v * v * (cd0 + cd_a * alpha + kk * cl * cl + cd_de * abs(de))
    s_gam = cephes_sincos(theta - alpha)[0]
    c_a = cephes_sincos(alpha)[1]
    vt = v if v > vmin else vmin
    return (mass * vdot + drag + mass * g * s_gam) * vt / (power * c_a)


@njit
def observe_rows(th, q, v, al, tg, vg, pe, pt, out, st, spec, mom, axial, tab, tgrid):
    """:meth:`LongObserver.observe` (``long_est``, one aircraft's float path) of every aircraft
    into ``out[:, :9]`` (float32). ``st`` (14, n): ∫e, ∫e_V, the moment observer's fresh flag,
    q0, V0, α0, d; the thrust observer's fresh flag, V0, α0, θ0, q0, d_T, actuator."""
    (dt, band, imax, vband, vimax, c, err_s, q_s, verr_s, cmd_s, thr_s, goal_s, vmid, vscale,
     mbeta, tbeta, tmax_step, tlag) = spec
    pc, cm0, cm_a, cm_qc, cm_de = mom[0], mom[1], mom[2], mom[3], mom[4]
    v0g, dv, vmax, t0g, dth, tmax = tgrid
    for i in range(th.shape[0]):
        theta, qq, air, alpha, tgi, vgi, e_prev, t_prev = th[i], q[i], v[i], al[i], tg[i], vg[i], pe[i], pt[i]
        err_deg = (tgi - theta) * DEG
        v_err = vgi - air
        if -band < err_deg < band:
            x = st[0, i] + err_deg * dt
            st[0, i] = x if x != x else (-imax if x < -imax else (imax if x > imax else x))
        if -vband < v_err < vband:
            x = st[1, i] + v_err * dt
            st[1, i] = x if x != x else (-vimax if x < -vimax else (vimax if x > vimax else x))
        g_e, g_t, _ = trim_at(tab, v0g, dv, vmax, t0g, dth, tmax, vgi, tgi)
        # the moment observer (MomentObserver.update, one aircraft)
        trim = -(cm0 + cm_a * alpha) / cm_de
        if st[2, i] != 0.0:
            st[6, i] = trim - e_prev
        else:
            q0, vv0, a0 = st[3, i], st[4, i], st[5, i]
            vm = 0.5 * (air + vv0)
            vm = vm if vm > 1.0 else 1.0
            r = (((qq - q0) / dt) / (pc * vm * vm) - cm0 - cm_a * 0.5 * (alpha + a0)
                 - cm_qc * 0.5 * (qq + q0) / vm) / cm_de - e_prev
            st[6, i] += mbeta * (r - st[6, i])
        st[2, i], st[3, i], st[4, i], st[5, i] = 0.0, qq, air, alpha
        rel = e_prev + st[6, i] - trim
        # the thrust observer (ThrustObserver.update, one aircraft)
        if st[7, i] != 0.0:
            st[13, i] = t_prev
            vm = air if air > 1.0 else 1.0
            st[12, i] = needed(axial, 0.0, vm, alpha, theta, qq, e_prev) - st[13, i]
        else:
            vv0, a0, th0, q0 = st[8, i], st[9, i], st[10, i], st[11, i]
            pos = st[13, i]
            target = clip(t_prev, 0.0, 1.0)
            mean = 0.5 * pos
            for _ in range(2):
                pos = pos + clip((target - pos) * tlag, -tmax_step, tmax_step)
            st[13, i] = pos
            mean = mean + 0.5 * pos
            vm = 0.5 * (air + vv0)
            vm = vm if vm > 1.0 else 1.0
            r = needed(axial, (air - vv0) / dt, vm, 0.5 * (alpha + a0), 0.5 * (theta + th0), 0.5 * (qq + q0),
                       e_prev) - mean
            st[12, i] += tbeta * (r - st[12, i])
        st[7, i], st[8, i], st[9, i], st[10, i], st[11, i] = 0.0, air, alpha, theta, qq
        thr = t_prev + st[12, i]
        out[i, 0] = clip(err_deg / err_s, -c, c)
        out[i, 1] = clip(qq * DEG / q_s, -c, c)
        out[i, 2] = st[0, i] / imax
        out[i, 3] = clip(v_err / verr_s, -c, c)
        out[i, 4] = st[1, i] / vimax
        out[i, 5] = clip(rel * DEG / cmd_s, -c, c)
        out[i, 6] = clip((thr - g_t) / thr_s, -c, c)
        out[i, 7] = tgi * DEG / goal_s
        out[i, 8] = (vgi - vmid) / vscale


@njit
def action_rows(a, pe, pt, out_e, out_t, rate_mode, lim):
    """ActionSpec.to_command / to_throttle of every aircraft's action (NaN passes through)."""
    elim, estep, tlo, thi, tstep = lim
    for i in range(a.shape[0]):
        ae, at = np.float64(a[i, 0]), np.float64(a[i, 1])
        if not (math.isfinite(ae) and math.isfinite(at)):
            out_e[i], out_t[i] = ae, at
            continue
        x = clip(ae, -1.0, 1.0)
        y = clip(at, -1.0, 1.0)
        if rate_mode:
            ce = pe[i] + x * estep
            ct = pt[i] + y * tstep
        else:
            ce = x * elim
            ct = tlo + (y + 1.0) * 0.5 * (thi - tlo)
        out_e[i] = limit(ce, pe[i], -elim, elim, estep)
        out_t[i] = limit(ct, pt[i], tlo, thi, tstep)


@lru_cache(maxsize=1)
def blas_sgemv() -> tuple[Any, int] | None:
    """(ctypes ``cblas_sgemv`` of the BLAS numpy uses, its integer size in bytes), or None."""
    try:
        from threadpoolctl import threadpool_info

        paths = [i["filepath"] for i in threadpool_info() if i.get("user_api") == "blas"]
    except Exception:  # noqa: BLE001 - no threadpoolctl, no BLAS: the matrix products
        return None
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name, size in (("scipy_cblas_sgemv64_", 8), ("cblas_sgemv64_", 8), ("scipy_cblas_sgemv", 4),
                           ("cblas_sgemv", 4)):
            fn = getattr(lib, name, None)
            if fn is None:
                continue
            i = ctypes.c_int64 if size == 8 else ctypes.c_int32
            vp = ctypes.c_void_p
            fn.argtypes = [ctypes.c_int, ctypes.c_int, i, i, ctypes.c_float, vp, i, vp, i, ctypes.c_float, vp, i]
            fn.restype = None
            return fn, size
    return None


@lru_cache(maxsize=1)
def net_rows() -> Any:
    """The compiled network loop over the rows (None without :func:`blas_sgemv`): three
    layers ``y = W x`` (``cblas_sgemv``, row-major, W as ``Policy.weights`` has it), ``+ b``
    in float32, ReLU as ``np.maximum(y, 0)`` between them; the raw output into ``out``."""
    found = blas_sgemv()
    if found is None:
        return None
    sgemv = found[0]

    def run(x, w1, b1, w2, b2, w3, b3, out, h1, h2):  # pragma: no cover - compiled
        zero = np.float32(0.0)
        for r in range(x.shape[0]):
            sgemv(101, 111, w1.shape[0], w1.shape[1], 1.0, w1.ctypes.data, w1.shape[1], x[r].ctypes.data, 1, 0.0,
                  h1.ctypes.data, 1)
            for j in range(h1.shape[0]):
                y = h1[j] + b1[j]
                h1[j] = y if (y >= zero or y != y) else zero
            sgemv(101, 111, w2.shape[0], w2.shape[1], 1.0, w2.ctypes.data, w2.shape[1], h1.ctypes.data, 1, 0.0,
                  h2.ctypes.data, 1)
            for j in range(h2.shape[0]):
                y = h2[j] + b2[j]
                h2[j] = y if (y >= zero or y != y) else zero
            sgemv(101, 111, w3.shape[0], w3.shape[1], 1.0, w3.ctypes.data, w3.shape[1], h2.ctypes.data, 1, 0.0,
                  out[r].ctypes.data, 1)
            for j in range(out.shape[1]):
                out[r, j] = out[r, j] + b3[j]

    return numba.njit(fastmath=False, error_model="numpy")(run)  # not cached: the BLAS pointer is this process'


def _f64(x: Any) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float)


class BatchLongPolicy:
    """:class:`LongPolicyController` (a ``long_est`` policy) for ``n`` aircraft: the compiled
    observer, the network per row as ``act`` runs it (:func:`net_rows`; ``exact`` False, or
    another network than three ReLU layers: float32 matrix products, :data:`BLOCK` rows at
    a time), the action scaled and limited."""

    BLOCK = 1024

    def __init__(self, ctl: LongPolicyController, n: int, exact: bool = True):
        obs = ctl.observer
        s = obs.spec
        if s.layout != "long_est":
            raise ValueError(f"expected a long_est policy to batch, got layout {s.layout!r}")
        self.name, self.n, self.policy = ctl.name, n, ctl.policy
        mom, thr = obs.moment, obs.thrust
        self.spec = (float(obs.dt), float(s.int_band_deg), float(s.int_max_deg_s), float(s.v_int_band_m_s),
                     float(s.v_int_max_m_s_s), float(s.clip), float(s.err_scale_deg), float(s.q_scale_deg_s),
                     float(s.v_err_scale_m_s), float(s.cmd_scale_deg), float(s.throttle_scale),
                     float(s.goal_scale_deg), float(s.v_goal_mid_m_s), float(s.v_goal_scale_m_s),
                     float(mom.beta), float(thr.beta), float(thr.max_step), float(thr.lag_gain))
        self.mom = np.array(mom.model, dtype=float)
        self.axial = np.array(thr.model, dtype=float)
        self.tab, self.grid = table_of(obs.trim)
        self.rate_mode = ctl.action.mode == "rate"
        self.lim = limits_tuple(ctl.elevator_limits, ctl.throttle_limits)
        pol = ctl.policy
        self.layers = [(np.ascontiguousarray(w, dtype=np.float32), np.ascontiguousarray(b, dtype=np.float32), act)
                       for (w, b), act in zip(pol.weights, pol.activations)]
        self.output = pol.output
        fits = len(self.layers) == 3 and [a for _, _, a in self.layers] == ["relu", "relu", "none"]
        self.net = net_rows() if exact and fits else None
        if self.net is not None:
            self.hidden = [np.empty(w.shape[0], np.float32) for w, _, _ in self.layers[:2]]
        self.x = np.empty((n, s.size), np.float32)
        self.a = np.empty((n, self.layers[-1][0].shape[0]), np.float32)
        self.reset()

    def reset(self) -> None:
        self.st = np.zeros((14, self.n))
        self.st[2] = self.st[7] = 1.0  # fresh: no previous frame

    def segment(self, theta_goal: np.ndarray, v_goal: np.ndarray) -> None:
        """The goals change (nothing to do: the observer reads them each frame)."""

    def forward(self, x: np.ndarray) -> np.ndarray:
        """The network on observations ``x`` (m, d) float32: actions (m, 2) float32."""
        if self.net is not None:
            raw = np.empty((len(x), self.a.shape[1]), np.float32)
            (w1, b1, _), (w2, b2, _), (w3, b3, _) = self.layers
            self.net(np.ascontiguousarray(x), w1, b1, w2, b2, w3, b3, raw, *self.hidden)
            x = raw
        else:
            for w, b, act in self.layers:
                x = x @ w.T + b
                if act == "relu":
                    x = np.maximum(x, 0.0)
                elif act == "tanh":
                    x = np.tanh(x)
        return np.tanh(x) if self.output == "tanh" else np.clip(x, -1.0, 1.0)

    def command(self, th, q, v, al, tg, vg, pe, pt, out_e, out_t) -> None:
        pe, pt = _f64(pe), _f64(pt)
        observe_rows(_f64(th), _f64(q), _f64(v), _f64(al), _f64(tg), _f64(vg), pe, pt, self.x, self.st,
                     self.spec, self.mom, self.axial, self.tab, self.grid)
        for s in range(0, self.n, self.BLOCK):
            self.a[s:s + self.BLOCK] = self.forward(self.x[s:s + self.BLOCK])
        action_rows(self.a, pe, pt, out_e, out_t, self.rate_mode, self.lim)
