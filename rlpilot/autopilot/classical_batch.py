"""The classical baselines for a batch of ``n`` aircraft: :class:`BatchPID` and
:class:`BatchLQR`, the vectorised :class:`~rlpilot.autopilot.classical.PID` and
:class:`~rlpilot.autopilot.classical.LQR`.

Each one flies ``n`` aircraft with the gains, design (nominal plant, period, limits) and
options of one scalar controller (:func:`batch_controller` copies them from a
:class:`PID` built by ``PID.tuned``/``PID.seed`` or an :class:`LQR` from ``LQR.design``),
its integrator an ``(n,)`` array. The arithmetic is the scalar one, operation for
operation, as a compiled loop over the aircraft (:func:`pid_rows`, :func:`lqr_rows`,
compiled by :func:`rlpilot.sim.jit.compiled`), so row ``i`` of the batch gives the command
the scalar controller gives aircraft ``i``: tests/test_montecarlo.py holds them equal to
1e-12 (they agree to the bit).

``command(theta, q, goal, previous)`` takes the measured pitch [rad], pitch rate [rad/s],
the goal [rad] and the flight computer's previous command [rad] (arrays of ``n``) and
returns the command before the flight computer's limits, as the scalar ``command`` does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rlpilot.autopilot.classical import LQR, PID
from rlpilot.autopilot.classical_design import Design
from rlpilot.sim.jit import compiled


AW_MODES = {"clamp": 0, "back_calculation": 1, "none": 2}


def pid_rows(theta, q, goal, prev, integral, out, kp, ki, kd, cm0, cma, cmde, ff_on, band, closing_t,
             mode, tt, dt, lim, step):
    """:meth:`BatchPID.command`'s arithmetic, one aircraft at a time (compiled by numba);
    ``integral`` is advanced in place, the raw commands written to ``out``."""
    for i in range(theta.shape[0]):
        e = goal[i] - theta[i]
        ff = -(cm0 + cma * goal[i]) / cmde if ff_on else 0.0
        base = ff - kp * e + kd * q[i]
        raw = base - ki * integral[i]
        if ki > 0:
            ae = abs(e)
            closing = q[i] if e > 0 else -q[i]
            if ae < band and closing * closing_t <= ae:
                c = min(max(raw, -lim), lim)
                lo = min(max(c, prev[i] - step), prev[i] + step)
                if mode == 1:
                    integral[i] = integral[i] + dt * (e + (raw - lo) / (ki * tt))
                else:
                    new = integral[i] + e * dt
                    if mode == 0 and lo != raw and (raw - lo) * e < 0:
                        new = integral[i]
                    integral[i] = new
        out[i] = raw


def lqr_rows(theta, q, goal, prev, integral, out, kt, kq, ki, cm0, cma, cmde, band, closing_t, cap, dt, lim, step):
    """:meth:`BatchLQR.command`'s arithmetic, one aircraft at a time (compiled by numba)."""
    for i in range(theta.shape[0]):
        x0 = theta[i] - goal[i]
        ff = -(cm0 + cma * goal[i]) / cmde
        raw = ff - kt * x0 - kq * q[i] - ki * integral[i]
        if ki != 0.0:
            e = -x0
            ae = abs(e)
            closing = q[i] if e > 0 else -q[i]
            c = min(max(raw, -lim), lim)
            lo = min(max(c, prev[i] - step), prev[i] + step)
            pushes = lo != raw and (raw - lo) * (-ki * x0) > 0
            if ae < band and closing * closing_t <= ae and not pushes:
                integral[i] = min(max(integral[i] + x0 * dt, -cap), cap)
        out[i] = raw


def kernels():
    """(pid_rows, lqr_rows) compiled by numba (rlpilot/sim/jit.py)."""
    return compiled(pid_rows), compiled(lqr_rows)


def _f64(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float)


class _Batched:
    """What both batched controllers share: the scalar one's design and name, ``n``
    integrators, the compiled loop over them."""

    def __init__(self, scalar: PID | LQR, n: int):
        self.design: Design = scalar.design
        self.integral_band_rad = scalar.integral_band_rad
        self.closing_time_s = scalar.closing_time_s
        self.name = scalar.name
        self.n = int(n)
        self.reset()

    def reset(self) -> None:
        """Clear every integrator."""
        self.integral = np.zeros(self.n)
        self.last_raw = np.zeros(self.n)

    def _run(self, kernel, theta, q, goal, previous, *args) -> np.ndarray:
        """The compiled loop: the raw commands of every aircraft, the integrators advanced."""
        raw = np.empty(self.n)
        kernel(_f64(theta), _f64(q), _f64(goal), _f64(prev_or(previous, self.n)), self.integral, raw, *args)
        self.last_raw = raw
        return raw


class BatchPID(_Batched):
    """:class:`~rlpilot.autopilot.classical.PID` for ``n`` aircraft (same gains and options)."""

    def __init__(self, pid: PID, n: int):
        self.kp, self.ki, self.kd = pid.kp, pid.ki, pid.kd
        self.anti_windup = pid.anti_windup
        self.tracking_time_s = pid.tracking_time_s
        self.feedforward = pid.feedforward
        super().__init__(pid, n)

    def command(self, theta: np.ndarray, q: np.ndarray, goal: np.ndarray, previous: np.ndarray
                ) -> np.ndarray:
        """Elevator commands [rad] (before limits), one per aircraft."""
        d = self.design
        p, lim = d.params, d.limits
        return self._run(kernels()[0], theta, q, goal, previous, self.kp, self.ki, self.kd, float(p.cm0),
                         float(p.cm_alpha), float(p.cm_de), bool(self.feedforward), self.integral_band_rad,
                         self.closing_time_s, AW_MODES[self.anti_windup], self.tracking_time_s, float(d.dt_s),
                         float(lim.limit_rad), float(lim.max_step_rad))


class BatchLQR(_Batched):
    """:class:`~rlpilot.autopilot.classical.LQR` for ``n`` aircraft (same gain and options)."""

    def __init__(self, lqr: LQR, n: int):
        self.k_theta, self.k_q, self.k_int = lqr.k_theta, lqr.k_q, lqr.k_int
        self.integral_limit_rad = lqr.integral_limit_rad
        super().__init__(lqr, n)

    def command(self, theta: np.ndarray, q: np.ndarray, goal: np.ndarray, previous: np.ndarray
                ) -> np.ndarray:
        """Elevator commands [rad] (before limits), one per aircraft."""
        d = self.design
        p, lim = d.params, d.limits
        cap = self.integral_limit_rad / abs(self.k_int) if self.k_int != 0.0 else 0.0
        return self._run(kernels()[1], theta, q, goal, previous, self.k_theta, self.k_q, self.k_int, float(p.cm0),
                         float(p.cm_alpha), float(p.cm_de), self.integral_band_rad, self.closing_time_s, cap,
                         float(d.dt_s), float(lim.limit_rad), float(lim.max_step_rad))


def prev_or(previous: Any, n: int) -> np.ndarray:
    """The previous commands as ``n`` floats (a scalar broadcast)."""
    return np.broadcast_to(np.asarray(previous, dtype=float), (n,))


def batch_controller(controller: Any, n: int) -> BatchPID | BatchLQR:
    """The batched twin of a scalar :class:`PID` or :class:`LQR` for ``n`` aircraft."""
    if isinstance(controller, PID):
        return BatchPID(controller, n)
    if isinstance(controller, LQR):
        return BatchLQR(controller, n)
    raise TypeError(f"expected a PID or an LQR to batch, got {type(controller).__name__}")

