"""The ``default_rel`` observation of a batch, compiled: the Monte-Carlo's policy observer.

:class:`RelObserver` is :class:`~rlpilot.autopilot.observation.Observer` for the
``default_rel`` layout (the shipped policy's: tracking error, pitch rate, error integral,
the command relative to the disturbance-corrected trim, the goal), one aircraft at a
time in a numba loop (:func:`observe_rows`) with the batched observer's arithmetic,
operation for operation (the float32 observations are equal to the bit:
tests/test_montecarlo.py), written straight into the policy's input buffer.
:func:`rel_observer` gives one where numba is installed and the layout is ``default_rel``,
else None (the policy then flies behind the :class:`Observer` itself).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rlpilot.autopilot.observation import DEG
from rlpilot.sim.jit import compiled


def observe_rows(theta, q, goal, cmd, integral, q_prev, theta_prev, dist, servo, fresh, out, k, cm0, cma, cmq,
                 cmde, beta, g, dt, band, imax, c, err_s, q_s, cmd_s, goal_s, deg):
    """One frame's observations of every aircraft into ``out[:, :5]`` (float32); the
    observer's memory arrays are advanced in place."""
    for i in range(theta.shape[0]):
        th, qq, gl, u0 = theta[i], q[i], goal[i], cmd[i]
        err = (gl - th) * deg
        if abs(err) < band:
            integral[i] = min(max(integral[i] + err * dt, -imax), imax)
        q_deg = qq * deg
        f = fresh[i]
        sv = u0 if f else servo[i]
        e1 = sv + (u0 - sv) * g
        e2 = e1 + (u0 - e1) * g
        servo[i] = e2
        qp = qq if f else q_prev[i]
        tp = th if f else theta_prev[i]
        qdot = (qq - qp) / dt
        r = (qdot / k - cm0 - cma * 0.5 * (th + tp) - cmq * 0.5 * (qq + qp)) / cmde - 0.5 * (e1 + e2)
        d = dist[i] + beta * (r - dist[i])
        trim = -(cm0 + cma * th) / cmde
        if f:
            d = trim - u0
        dist[i] = d
        u = u0 + d - trim
        out[i, 0] = min(max(err / err_s, -c), c)
        out[i, 1] = min(max(q_deg / q_s, -c), c)
        out[i, 2] = integral[i] / imax
        out[i, 3] = u * deg / cmd_s
        out[i, 4] = gl * deg / goal_s
        q_prev[i], theta_prev[i], fresh[i] = qq, th, False


def compiled_observe():
    """:func:`observe_rows` compiled by numba (rlpilot/sim/jit.py)."""
    return compiled(observe_rows)


class RelObserver:
    """The ``default_rel`` observer of ``n`` aircraft (spec ``spec``, period ``dt_s``)."""

    def __init__(self, spec: Any, dt_s: float, n: int, kernel: Any):
        self.spec, self.dt, self.n, self.kernel = spec, float(dt_s), n, kernel
        tau, lag = spec.dist_tau_s, spec.dist_lag_s
        self.beta = self.dt / (tau + self.dt)
        self.g = 1.0 - math.exp(-0.5 * self.dt / lag) if lag > 0 else 1.0
        self.model = tuple(float(v) for v in spec.model)
        self.reset()

    def reset(self) -> None:
        """Forget every aircraft's integral, previous state and disturbance estimate."""
        n = self.n
        self.integral, self.q_prev, self.theta_prev = np.zeros(n), np.zeros(n), np.zeros(n)
        self.dist, self.servo = np.zeros(n), np.zeros(n)
        self.fresh = np.ones(n, dtype=np.bool_)

    def observe_into(self, out: np.ndarray, theta, q, goal, cmd) -> None:
        """This frame's observations into ``out[:, :5]`` (float32, ``n`` rows)."""
        s = self.spec
        k, cm0, cma, cmq, cmde = self.model
        f64 = (lambda x: np.ascontiguousarray(x, dtype=float))
        self.kernel(f64(theta), f64(q), f64(goal), f64(cmd), self.integral, self.q_prev, self.theta_prev, self.dist,
                    self.servo, self.fresh, out, k, cm0, cma, cmq, cmde, self.beta, self.g, self.dt,
                    float(s.int_band_deg), float(s.int_max_deg_s), float(s.clip), float(s.err_scale_deg),
                    float(s.q_scale_deg_s), float(s.cmd_scale_deg), float(s.goal_scale_deg), DEG)


def rel_observer(spec: Any, dt_s: float, n: int) -> RelObserver | None:
    """A compiled observer for ``spec`` where it is ``default_rel``, else None."""
    if spec.layout != "default_rel":
        return None
    return RelObserver(spec, dt_s, n, compiled_observe())
