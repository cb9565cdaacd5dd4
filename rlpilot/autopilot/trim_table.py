"""The nominal longitudinal model's trim as a table: what the flight computer knows.

The autopilot cannot know the plant it flies, only the nominal model (sim/longitudinal.py
``trim``). For a goal pair (airspeed V_goal, pitch θ_goal) in steady straight flight it
needs the elevator, the throttle and the angle of attack that hold them: the controllers'
feed-forward, the LQR's reference state and the longitudinal observation's "command
relative to trim" all read them from one :class:`TrimTable`.

The table is solved once per aircraft configuration (cached): trims
(``trim_arrays``, unchecked) at flight-path angles γ on a grid for each airspeed, re-sampled onto a uniform pitch grid (θ = γ + α), then read
by bilinear interpolation in (V, θ) — plain arithmetic, floats or numpy arrays alike.
Throttle is *not* clipped to 0..1 (beyond the holdable pitch range the trim throttle is
outside it: the limits clip the command, not the table).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from rlpilot.sim.aircraft import AircraftConfig, default_config

Number = Any

V_GRID_M_S = tuple(float(v) for v in range(34, 71, 2))       # 34 .. 70 m/s
THETA_GRID_DEG = tuple(float(t) for t in range(-16, 17, 1))  # -16 .. 16 deg
_GAMMA_GRID_DEG = tuple(float(g) for g in range(-22, 23, 2))


class TrimTable:
    """Nominal trim (elevator [rad], throttle [0..1, unclipped], α [rad]) over (V, θ).

    ``at(v, theta)`` -> (elevator, throttle, alpha) for floats or arrays; outside the grid
    the values are held at its edge (the envelope lies well inside it).
    """

    def __init__(self, cfg: AircraftConfig | None = None):
        from rlpilot.sim.longitudinal import LongParams, trim_arrays

        self.cfg = cfg or default_config()
        vs = np.array(V_GRID_M_S)
        ths = np.radians(np.array(THETA_GRID_DEG))
        gam = np.radians(np.array(_GAMMA_GRID_DEG))
        grid = trim_arrays(LongParams.from_config(self.cfg), vs[:, None] + 0.0 * gam, gam[None, :] + 0.0 * vs[:, None])
        tab = np.zeros((3, vs.size, ths.size))
        for i in range(vs.size):
            th = np.asarray(grid.theta_rad)[i]
            order = np.argsort(th)
            for j, key in enumerate(("elevator_rad", "throttle", "alpha_rad")):
                tab[j, i] = np.interp(ths, th[order], np.asarray(getattr(grid, key))[i][order])
        self.v0, self.dv, self.nv = float(vs[0]), float(vs[1] - vs[0]), vs.size
        self.t0, self.dth, self.nt = float(ths[0]), float(ths[1] - ths[0]), ths.size
        self.table = tab
        self._rows = [[[float(x) for x in tab[j, i]] for i in range(vs.size)] for j in range(3)]

    def at(self, v: Number, theta: Number) -> tuple[Number, Number, Number]:
        """(elevator [rad], throttle, alpha [rad]) of the nominal trim at airspeed ``v``
        [m/s] and pitch ``theta`` [rad], bilinear in the table."""
        if isinstance(v, np.ndarray) or isinstance(theta, np.ndarray):
            fv = np.clip((np.asarray(v, dtype=float) - self.v0) / self.dv, 0.0, self.nv - 1.000001)
            ft = np.clip((np.asarray(theta, dtype=float) - self.t0) / self.dth, 0.0, self.nt - 1.000001)
            i, j = fv.astype(int), ft.astype(int)
            a, b = fv - i, ft - j
            tab = self.table
            return tuple((1 - a) * (1 - b) * t[i, j] + a * (1 - b) * t[i + 1, j]
                         + (1 - a) * b * t[i, j + 1] + a * b * t[i + 1, j + 1] for t in tab)
        fv = (v - self.v0) / self.dv
        fv = 0.0 if fv < 0.0 else (self.nv - 1.000001 if fv > self.nv - 1.000001 else fv)
        ft = (theta - self.t0) / self.dth
        ft = 0.0 if ft < 0.0 else (self.nt - 1.000001 if ft > self.nt - 1.000001 else ft)
        i, j = int(fv), int(ft)
        a, b = fv - i, ft - j
        out = []
        for rows in self._rows:
            r0, r1 = rows[i], rows[i + 1]
            out.append((1 - a) * ((1 - b) * r0[j] + b * r0[j + 1]) + a * ((1 - b) * r1[j] + b * r1[j + 1]))
        return out[0], out[1], out[2]


@lru_cache(maxsize=8)
def trim_table(cfg: AircraftConfig | None = None) -> TrimTable:
    """The (cached) :class:`TrimTable` of ``cfg``'s nominal longitudinal model."""
    return TrimTable(cfg or default_config())
