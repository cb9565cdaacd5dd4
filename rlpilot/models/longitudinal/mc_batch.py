"""The longitudinal flight computers for a batch of aircraft: the Monte-Carlo's twins of
:class:`LongPID`, :class:`LongLQR` and :class:`LongPolicyController` (the scalar ones of
rlpilot/autopilot/classical.py and policy_file.py, imported here and nowhere else in
the Monte-Carlo, so that a rename there is a one-line change here); the policy's twin is
:mod:`rlpilot.models.longitudinal.mc_policy`.

Each twin flies ``n`` aircraft with one scalar controller's gains, design and state, its
arithmetic written again as a numba loop over the aircraft, operation for operation as
the scalar Python runs it on floats (no fastmath: the same IEEE operations), the nominal
trim table read as :meth:`TrimTable.at` reads it for one aircraft (:func:`trim_at`). So a
row of the PID or the LQR gives the scalar controller's command to the bit
(tests/test_montecarlo_batch_longitudinal.py).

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

# the one place the scalar longitudinal controllers are named (renames: change these lines)
# (FlightComputer, Measurement, LongPolicyController: for mc_policy and the tests)
from rlpilot.autopilot.classical import (LongLQR, LongPID, PITCH_BAND_DEG, PITCH_CLOSING_S,  # noqa: F401
                                         SPEED_BAND_M_S, SPEED_CLOSING_S)
from rlpilot.autopilot.controllers import FlightComputer, Measurement  # noqa: F401
from rlpilot.autopilot.policy_file import LongPolicyController  # noqa: F401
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
    """classical.py's conditional-integration anti-windup gate (the longitudinal controllers')."""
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
def limit_rows(raw_e, raw_t, pe, pt, lim):
    """FlightComputer.step's limits (the longitudinal pair's) on every aircraft, in place on ``pe``, ``pt``;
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


class _Twin:
    """What both classical twins share: the scalar one's name, its design's period, limits
    and trim table, and ``n`` aircraft's memory (∫e, ∫e_V, the previous airspeed)."""

    def __init__(self, scalar: Any, n: int):
        d = scalar.design
        self.name, self.n = scalar.name, n
        self.gates = (float(d.dt_s), math.radians(PITCH_BAND_DEG), float(PITCH_CLOSING_S), float(SPEED_BAND_M_S),
                      float(SPEED_CLOSING_S))
        self.lim = limits_tuple(d.elevator_limits, d.throttle_limits)
        self.tab, self.grid = table_of(d.trim)
        self.reset()

    def reset(self) -> None:
        self.st = np.zeros((3, self.n))
        self.st[2] = np.nan

    def segment(self, theta_goal: np.ndarray, v_goal: np.ndarray) -> None:
        """The goals change (nothing to do: the PID reads them each frame)."""


class BatchLongPID(_Twin):
    """:class:`LongPID` for ``n`` aircraft."""

    def __init__(self, pid: LongPID, n: int):
        super().__init__(pid, n)
        self.gains = (pid.kp, pid.ki, pid.kd, pid.kp_v, pid.ki_v) + self.gates

    def command(self, th, q, v, al, tg, vg, pe, pt, out_e, out_t) -> None:
        pid_rows(_f64(th), _f64(q), _f64(v), _f64(al), _f64(tg), _f64(vg), _f64(pe), _f64(pt), out_e, out_t,
                 self.st, self.gains, self.lim, self.tab, self.grid)


class BatchLongLQR(_Twin):
    """:class:`LongLQR` for ``n`` aircraft (its gain per aircraft at its airspeed goal)."""

    def __init__(self, lqr: LongLQR, n: int):
        super().__init__(lqr, n)
        self.scalar = lqr
        self.k = np.zeros((n, 2, 6))

    def segment(self, theta_goal: np.ndarray, v_goal: np.ndarray) -> None:
        """Each aircraft's gain at its new airspeed goal (LongLQR.gain, as the scalar caches it)."""
        for g in np.unique(v_goal):
            self.k[v_goal == g] = np.array([[float(x) for x in row] for row in self.scalar.gain(float(g))])

    def command(self, th, q, v, al, tg, vg, pe, pt, out_e, out_t) -> None:
        lqr_rows(_f64(th), _f64(q), _f64(v), _f64(al), _f64(tg), _f64(vg), _f64(pe), _f64(pt), out_e, out_t,
                 self.st, self.k, self.gates, self.lim, self.tab, self.grid)
