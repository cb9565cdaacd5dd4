"""The batched pure-pitch step compiled: :func:`step_physics`' fused RK4 and servo, one
aircraft at a time in a numba loop (the Monte-Carlo's plant, rlpilot/models/pitch/mc_fly.py).

:func:`step_rows` is the same arithmetic as the fused path of
:func:`rlpilot.sim.plant.step_physics`, operation for operation and in the same order
(numba with ``fastmath=False`` rounds every ``+ - *`` as numpy does), so a batch stepped
here equals one stepped by :meth:`~rlpilot.sim.plant.Plant.step` to the bit
(tests/test_montecarlo.py). It is compiled by :func:`rlpilot.sim.jit.compiled`.
"""

from __future__ import annotations

import numpy as np

from rlpilot.sim.jit import compiled


def step_rows(theta, q, elevator, command, k, cm0, ca, cq, cde, alpha_gust, lim, step_max, gain, h, substeps):
    """Advance every aircraft ``i`` (arrays of n, changed in place) by ``substeps`` RK4 steps."""
    hh = 0.5 * h
    h6 = h / 6.0
    for i in range(theta.shape[0]):
        t = command[i]
        target = min(max(t, -lim), lim)
        cai, cqi, ki, cdei, gi = ca[i], cq[i], k[i], cde[i], gain[i]
        cg = cm0[i] + cai * alpha_gust[i]
        th, qq, el = theta[i], q[i], elevator[i]
        for _ in range(substeps):
            el = el + min(max((target - el) * gi, -step_max), step_max)
            c = cg + cdei * el
            k1q = ki * (c + cai * th + cqi * qq)
            t2 = th + hh * qq
            q2 = qq + hh * k1q
            k2q = ki * (c + cai * t2 + cqi * q2)
            t3 = th + hh * q2
            q3 = qq + hh * k2q
            k3q = ki * (c + cai * t3 + cqi * q3)
            t4 = th + h * q3
            q4 = qq + h * k3q
            k4q = ki * (c + cai * t4 + cqi * q4)
            th = th + h6 * (qq + 2.0 * q2 + 2.0 * q3 + q4)
            qq = qq + h6 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
        theta[i], q[i], elevator[i] = th, qq, el


def compiled_step():
    """:func:`step_rows` compiled by numba (rlpilot/sim/jit.py)."""
    return compiled(step_rows)


def _full(x, n: int) -> np.ndarray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), (n,)), dtype=float)


class CompiledStep:
    """Steps a batched :class:`~rlpilot.sim.plant.Plant` (rk4; its aero scales and lags as
    they are now) one control period at a time, compiled: call it
    with the command [rad] and the gust angle of attack [rad] (None: none). The plant's
    state arrays are advanced in place; its gust process is left alone."""

    def __init__(self, plant):
        self.plant = plant
        self.kernel = compiled_step()
        n = plant.n
        p, sp = plant.params, plant.servo
        self.coeffs = tuple(_full(v, n) for v in (p.k_per_s2, p.cm0, p.cm_alpha, p.cm_q_eff, p.cm_de))
        self.gain = _full(sp.lag_gain, n)
        self.servo = (float(sp.limit_rad), float(sp.max_step_rad))
        self.zero = np.zeros(n)
        plant.theta, plant.q, plant.elevator = (_full(x, n).copy() for x in (plant.theta, plant.q, plant.elevator))

    def __call__(self, command: np.ndarray, alpha_gust: np.ndarray | None = None) -> None:
        pl = self.plant
        gust = self.zero if alpha_gust is None else alpha_gust
        k, cm0, ca, cq, cde = self.coeffs
        self.kernel(pl.theta, pl.q, pl.elevator, _full(command, pl.n), k, cm0, ca, cq, cde, _full(gust, pl.n),
                    *self.servo, self.gain, float(pl.h), int(pl.substeps))
        pl.steps += 1
