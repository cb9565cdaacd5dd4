"""The longitudinal flight computers for a batch of aircraft: the Monte-Carlo's twins of
:class:`LongPID`, :class:`LongLQR` and :class:`LongPolicyController` (the scalar ones of
rlpilot/autopilot/classical_speed.py and policy_speed.py, imported here and nowhere else in
the Monte-Carlo, so that a rename there is a one-line change here).

Each twin flies ``n`` aircraft with one scalar controller's gains, design and state, its
arithmetic written again as a numba loop over the aircraft, operation for operation as
the scalar Python runs it on floats (no fastmath: the same IEEE operations), the nominal
trim table read as :meth:`TrimTable.at` reads it for one aircraft (:func:`trim_at`). So a
row of the PID or the LQR gives the scalar controller's command to the bit. The policy's
observer (``long_est``: the two error integrals, the moment and the thrust observers of
rlpilot/autopilot/disturbance.py) is the scalar observer's arithmetic too, its float32
observation equal to the bit; its network runs as float32 matrix products over the batch
(:meth:`BatchLongPolicy.command`), which sum in another order than ``Policy.act``'s: the
actions agree to float32 rounding.

``command(theta, q, airspeed, alpha, theta_goal, v_goal, prev_e, prev_t, out_e, out_t)``
takes the measurement (θ and q with the sensor noise), the goals and the flight computer's
previous commands, arrays of ``n``, and writes the commands before the flight computer's
limits, as the scalar ``command(m, previous)`` returns them.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

# the one place the scalar longitudinal controllers are named (renames: change this line)
from rlpilot.autopilot.classical_speed import (LongLQR, LongPID, PITCH_BAND_DEG, PITCH_CLOSING_S,
                                               SPEED_BAND_M_S, SPEED_CLOSING_S)
from rlpilot.autopilot.policy_speed import LongPolicyController
from rlpilot.sim.longitudinal.kernel import cephes_atan2, cephes_sincos

njit = numba.njit(cache=True, fastmath=False, error_model="numpy")
DEG = 180.0 / math.pi


@njit
def clip(x, lo, hi):
    """rlpilot.sim.actuator.clip on floats: NaN passes through."""
    return x if x != x else (lo if x < lo else (hi if x > hi else x))


@njit
def trim_at(tab, v0, dv, vmax, t0, dth, tmax, v, theta):
    """:meth:`TrimTable.at` for one aircraft (its float path): (elevator, throttle, alpha)."""
    fv = (v - v0) / dv
    fv = 0.0 if fv < 0.0 else (vmax if fv > vmax else fv)
    ft = (theta - t0) / dth
    ft = 0.0 if ft < 0.0 else (tmax if ft > tmax else ft)
    i, j = int(fv), int(ft)
    a, b = fv - i, ft - j
    out = np.empty(3)
    for r in range(3):
        out[r] = (1 - a) * ((1 - b) * tab[r, i, j] + b * tab[r, i, j + 1]) + a * (
            (1 - b) * tab[r, i + 1, j] + b * tab[r, i + 1, j + 1])
    return out[0], out[1], out[2]


@njit
def limit(cmd, prev, lo, hi, step):
    """ElevatorLimits.apply / ThrottleLimits.apply: saturate, then the rate limit."""
    return clip(clip(cmd, lo, hi), prev - step, prev + step)


@njit
def gate(raw, limited, push):
    """classical_speed's conditional-integration anti-windup gate."""
    return not (limited != raw and (raw - limited) * push > 0)


@njit
def integrate_now(e, rate, band, closing_t):
    """rlpilot.autopilot.classical.integrate_now."""
    if not abs(e) < band:
        return False
    closing = rate if e > 0 else -rate
    return closing * closing_t <= abs(e)


@njit
def pid_rows(th, q, v, al, tg, vg, pe, pt, out_e, out_t, st, gains, lim, tab, tgrid):
    """:meth:`LongPID.command` of every aircraft; ``st`` (3, n): ∫e, ∫e_V, the previous V."""
    kp, ki, kd, kpv, kiv, dt, band, closing, vband, vclosing = gains
    elim, estep, tlo, thi, tstep = lim
    v0, dv, vmax, t0, dth, tmax = tgrid
    for i in range(th.shape[0]):
        e = tg[i] - th[i]
        ev = vg[i] - v[i]
        de_ff = trim_at(tab, v0, dv, vmax, t0, dth, tmax, v[i], tg[i])[0]
        thr_ff = trim_at(tab, v0, dv, vmax, t0, dth, tmax, vg[i], tg[i])[1]
        de = de_ff - kp * e + kd * q[i] - ki * st[0, i]
        thr = thr_ff + kpv * ev + kiv * st[1, i]
        if integrate_now(e, q[i], band, closing) and gate(de, limit(de, pe[i], -elim, elim, estep), -e):
            st[0, i] += e * dt
        vp = st[2, i]
        v_dot = 0.0 if vp != vp else (v[i] - vp) / dt
        st[2, i] = v[i]
        if integrate_now(ev, v_dot, vband, vclosing) and gate(thr, limit(thr, pt[i], tlo, thi, tstep), ev):
            st[1, i] += ev * dt
        out_e[i], out_t[i] = de, thr


@njit
def lqr_rows(th, q, v, al, tg, vg, pe, pt, out_e, out_t, st, k, gains, lim, tab, tgrid):
    """:meth:`LongLQR.command` of every aircraft; ``k`` (n, 2, 6) each one's gain at its goal."""
    dt, band, closing, vband, vclosing = gains
    elim, estep, tlo, thi, tstep = lim
    v0, dv, vmax, t0, dth, tmax = tgrid
    x = np.empty(6)
    for i in range(th.shape[0]):
        g, t = vg[i], tg[i]
        de0, thr0, a0 = trim_at(tab, v0, dv, vmax, t0, dth, tmax, g, t)
        vi, ai = v[i], al[i]
        x[0] = vi * math.cos(ai) - g * math.cos(a0)
        x[1] = vi * math.sin(ai) - g * math.sin(a0)
        x[2], x[3], x[4], x[5] = q[i], th[i] - t, st[0, i], st[1, i]
        s0 = 0.0
        s1 = 0.0
        for j in range(6):
            s0 += k[i, 0, j] * x[j]
        for j in range(6):
            s1 += k[i, 1, j] * x[j]
        de = de0 - s0
        thr = thr0 - s1
        e, ev = -x[3], g - vi
        if integrate_now(e, q[i], band, closing):
            if gate(de, limit(de, pe[i], -elim, elim, estep), -k[i, 0, 4] * -e) and \
                    gate(thr, limit(thr, pt[i], tlo, thi, tstep), -k[i, 1, 4] * -e):
                st[0, i] -= e * dt
        vp = st[2, i]
        v_dot = 0.0 if vp != vp else (vi - vp) / dt
        st[2, i] = vi
        if integrate_now(ev, v_dot, vband, vclosing):
            if gate(de, limit(de, pe[i], -elim, elim, estep), -k[i, 0, 5] * -ev) and \
                    gate(thr, limit(thr, pt[i], tlo, thi, tstep), -k[i, 1, 5] * -ev):
                st[1, i] -= ev * dt
        out_e[i], out_t[i] = de, thr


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


@njit
def limit_rows(raw_e, raw_t, pe, pt, lim):
    """LongFlightComputer.step's limits on every aircraft, in place on ``pe``, ``pt``;
    False where a command is not finite (nothing changed then)."""
    elim, estep, tlo, thi, tstep = lim
    for i in range(raw_e.shape[0]):
        if not (math.isfinite(raw_e[i]) and math.isfinite(raw_t[i])):
            return False
    for i in range(raw_e.shape[0]):
        pe[i] = limit(raw_e[i], pe[i], -elim, elim, estep)
        pt[i] = limit(raw_t[i], pt[i], tlo, thi, tstep)
    return True


@njit
def air_data(st, v, al):
    """Every aircraft's airspeed and body α of the state ``st`` (the kernel's (8, n)), as
    LongPlant's ``airspeed_m_s`` and ``alpha_rad`` read them."""
    for i in range(st.shape[1]):
        u, w = st[0, i], st[1, i]
        v[i] = math.sqrt(u * u + w * w)
        al[i] = cephes_atan2(w, u)


@njit
def gust_rows(w, vref, src, cmd):
    """The gust of each aircraft into ``cmd[2:5]`` (α_gust = w/V_ref of its plant, its sine
    and cosine; (0, 0, 1) where it is 0), as LongPlant's ``alpha_gust`` sets them."""
    for i in range(src.shape[0]):
        a = w[src[i]] / vref
        if a == 0.0:
            cmd[2, i], cmd[3, i], cmd[4, i] = 0.0, 0.0, 1.0
        else:
            sn, cs = cephes_sincos(a)
            cmd[2, i], cmd[3, i], cmd[4, i] = a, sn, cs


def limits_tuple(elevator: Any, throttle: Any) -> tuple[float, ...]:
    """(limit, step, low, high, step) of an ElevatorLimits and a ThrottleLimits, as ``apply`` reads them."""
    return (float(elevator.limit_rad), float(elevator.max_step_rad), float(throttle.low), float(throttle.high),
            float(throttle.max_step))


def table_of(trim: Any) -> tuple[np.ndarray, tuple[float, ...]]:
    """A TrimTable's values and grid as :func:`trim_at` reads them."""
    return (np.ascontiguousarray(trim.table, dtype=float),
            (trim.v0, trim.dv, trim.nv - 1.000001, trim.t0, trim.dth, trim.nt - 1.000001))


def _f64(x: Any) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float)


class BatchLongPID:
    """:class:`LongPID` for ``n`` aircraft."""

    def __init__(self, pid: LongPID, n: int):
        d = pid.design
        self.name, self.n = pid.name, n
        self.gains = (pid.kp, pid.ki, pid.kd, pid.kp_v, pid.ki_v, float(d.dt_s), math.radians(PITCH_BAND_DEG),
                      float(PITCH_CLOSING_S), float(SPEED_BAND_M_S), float(SPEED_CLOSING_S))
        self.lim = limits_tuple(d.elevator_limits, d.throttle_limits)
        self.tab, self.grid = table_of(d.trim)
        self.reset()

    def reset(self) -> None:
        self.st = np.zeros((3, self.n))
        self.st[2] = np.nan

    def segment(self, theta_goal: np.ndarray, v_goal: np.ndarray) -> None:
        """The goals change (nothing to do: the PID reads them each frame)."""

    def command(self, th, q, v, al, tg, vg, pe, pt, out_e, out_t) -> None:
        pid_rows(_f64(th), _f64(q), _f64(v), _f64(al), _f64(tg), _f64(vg), _f64(pe), _f64(pt), out_e, out_t,
                 self.st, self.gains, self.lim, self.tab, self.grid)


class BatchLongLQR(BatchLongPID):
    """:class:`LongLQR` for ``n`` aircraft (its gain per aircraft at its airspeed goal)."""

    def __init__(self, lqr: LongLQR, n: int):  # noqa: D107 - the PID's design fields, the LQR's gains
        super().__init__(_AsPid(lqr), n)
        self.scalar = lqr
        self.gains = self.gains[5:]
        self.k = np.zeros((n, 2, 6))

    def segment(self, theta_goal: np.ndarray, v_goal: np.ndarray) -> None:
        """Each aircraft's gain at its new airspeed goal (LongLQR.gain, as the scalar caches it)."""
        for g in np.unique(v_goal):
            self.k[v_goal == g] = np.array([[float(x) for x in row] for row in self.scalar.gain(float(g))])

    def command(self, th, q, v, al, tg, vg, pe, pt, out_e, out_t) -> None:
        lqr_rows(_f64(th), _f64(q), _f64(v), _f64(al), _f64(tg), _f64(vg), _f64(pe), _f64(pt), out_e, out_t,
                 self.st, self.k, self.gains, self.lim, self.tab, self.grid)


class _AsPid:
    """An LQR's design and name in the PID's fields (no gains of its own)."""

    def __init__(self, lqr: LongLQR):
        self.design, self.name = lqr.design, lqr.name
        self.kp = self.ki = self.kd = self.kp_v = self.ki_v = 0.0


class BatchLongPolicy:
    """:class:`LongPolicyController` (a ``long_est`` policy) for ``n`` aircraft: the compiled
    observer, the network as float32 matrix products, :data:`BLOCK` rows at a time."""

    BLOCK = 1024

    def __init__(self, ctl: LongPolicyController, n: int):
        obs = ctl.observer
        s = obs.spec
        if s.layout != "long_est":
            raise ValueError(f"expected a long_est policy to batch, got layout {s.layout!r}")
        self.name, self.n, self.policy = ctl.name, n, ctl.policy
        dt = float(obs.dt)
        mom, thr = obs.moment, obs.thrust
        self.spec = (dt, float(s.int_band_deg), float(s.int_max_deg_s), float(s.v_int_band_m_s),
                     float(s.v_int_max_m_s_s), float(s.clip), float(s.err_scale_deg), float(s.q_scale_deg_s),
                     float(s.v_err_scale_m_s), float(s.cmd_scale_deg), float(s.throttle_scale),
                     float(s.goal_scale_deg), float(s.v_goal_mid_m_s), float(s.v_goal_scale_m_s),
                     float(mom.beta), float(thr.beta), float(thr.max_step), float(thr.lag_gain))
        self.mom = np.array(mom.model, dtype=float)
        self.axial = np.array(thr.model, dtype=float)
        self.tab, self.grid = table_of(obs.trim)
        self.rate_mode = ctl.action.mode == "rate"
        self.lim = limits_tuple(ctl.elevator_limits, ctl.throttle_limits)
        self.layers = [(np.ascontiguousarray(w.T, dtype=np.float32), np.asarray(b, dtype=np.float32), act)
                       for (w, b), act in zip(ctl.policy.weights, ctl.policy.activations)]
        self.output = ctl.policy.output
        self.x = np.empty((n, s.size), np.float32)
        self.reset()

    def reset(self) -> None:
        self.st = np.zeros((14, self.n))
        self.st[2] = self.st[7] = 1.0  # fresh: no previous frame

    def segment(self, theta_goal: np.ndarray, v_goal: np.ndarray) -> None:
        """The goals change (nothing to do: the observer reads them each frame)."""

    def forward(self, x: np.ndarray) -> np.ndarray:
        """The network on observations ``x`` (m, d) float32: actions (m, 2) float32."""
        for w, b, act in self.layers:
            x = x @ w
            x += b
            if act == "relu":
                np.maximum(x, 0.0, out=x)
            elif act == "tanh":
                np.tanh(x, out=x)
        return np.tanh(x) if self.output == "tanh" else np.clip(x, -1.0, 1.0)

    def command(self, th, q, v, al, tg, vg, pe, pt, out_e, out_t) -> None:
        pe, pt = _f64(pe), _f64(pt)
        observe_rows(_f64(th), _f64(q), _f64(v), _f64(al), _f64(tg), _f64(vg), pe, pt, self.x, self.st,
                     self.spec, self.mom, self.axial, self.tab, self.grid)
        a = np.empty((self.n, self.layers[-1][0].shape[1]), np.float32)
        for s in range(0, self.n, self.BLOCK):
            a[s:s + self.BLOCK] = self.forward(self.x[s:s + self.BLOCK])
        action_rows(a, pe, pt, out_e, out_t, self.rate_mode, self.lim)


def batched(controller: Any, n: int) -> Any:
    """The batched twin of a scalar longitudinal controller (a LongPID, a LongLQR, a policy's)."""
    if isinstance(controller, LongLQR):
        return BatchLongLQR(controller, n)
    if isinstance(controller, LongPID):
        return BatchLongPID(controller, n)
    if isinstance(controller, LongPolicyController):
        return BatchLongPolicy(controller, n)
    raise TypeError(f"expected a LongPID, a LongLQR or a LongPolicyController to batch, got "
                    f"{type(controller).__name__}")
