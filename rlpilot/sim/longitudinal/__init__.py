"""The longitudinal aircraft (3 DOF: u, w, q, theta, x, h), one or a batch, stepped per period.

The physics and its one kernel are :mod:`rlpilot.sim.longitudinal.kernel` (axes, signs,
equations, the drag reading), the trim and linear model :mod:`rlpilot.sim.longitudinal.trim`;
the names other packages use of both are importable from here. :class:`LongPlant` is
:class:`rlpilot.sim.plant.Plant`'s longitudinal twin: the same elevator servo
(:mod:`rlpilot.sim.actuator`), the same gust process (:mod:`rlpilot.sim.disturbance`, entering
as an angle-of-attack disturbance), RK4 with ``cfg.timing.physics_substeps`` substeps, and a
throttle actuator (saturation 0..1, rate limit, first-order lag: ``[throttle]``). One
aircraft (``n=None``: Python floats) is the kernel's batch of one
(:func:`~rlpilot.sim.longitudinal.kernel.step_one`, the same substep), so both agree to the bit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rlpilot.sim.actuator import ServoParams, ThrottleParams, throttle_step
from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.disturbance import GustConfig, GustProcess
from rlpilot.sim.longitudinal.kernel import STATE, LongParams, atan2_, consts, sincos, step, step_one
from rlpilot.sim.longitudinal.trim import (TRIM_ITERATIONS, Modes, Trim, derivatives, holdable_pitch_range,
                                           linearize, modes, speed_change_time_s, steady_at_throttle,
                                           thrust_n, trim, trim_arrays, trim_one)

__all__ = ["LongParams", "LongPlant", "Trim", "Modes", "ThrottleParams", "derivatives", "thrust_n",
           "trim", "trim_arrays", "linearize", "modes", "holdable_pitch_range", "speed_change_time_s",
           "steady_at_throttle", "throttle_step", "sincos", "atan2_"]

Number = Any


def _vec(value: Any, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()


class LongPlant:
    """One aircraft (``n=None``) or ``n`` aircraft in longitudinal flight.

    State (SI, body axes; see :mod:`rlpilot.sim.longitudinal.kernel`): ``u``, ``w`` [m/s],
    ``q`` [rad/s], ``theta`` [rad], ``x`` [m] forward, ``h`` [m] up (from 0 at reset),
    ``elevator`` [rad] (servo position), ``throttle`` (0..1, actuator position), ``alpha_gust``
    [rad]; ``steps`` counts control periods since reset, ``time_s = steps * dt``.

    Per-aircraft variations (``aero_scale`` as :class:`rlpilot.sim.plant.Plant`; ``mass_scale``,
    ``thrust_scale``; the servo lag ``lag_s`` and throttle lag ``throttle_lag_s``, default the
    config's) and a gust process (off by default)."""

    def __init__(self, cfg: AircraftConfig | None = None, n: int | None = None, *,
                 aero_scale: Number = 1.0, mass_scale: Number = 1.0, thrust_scale: Number = 1.0,
                 lag_s: Number | None = None, throttle_lag_s: Number | None = None,
                 gust: GustConfig | None = None, rng: np.random.Generator | None = None):
        self.cfg = cfg or default_config()
        self.n = n
        self._alpha: tuple | None = None
        self.dt = self.cfg.timing.dt_s
        self.substeps = self.cfg.timing.physics_substeps
        self.rng = rng if rng is not None else np.random.default_rng()
        self.configure(aero_scale=aero_scale, mass_scale=mass_scale, thrust_scale=thrust_scale,
                       lag_s=lag_s, throttle_lag_s=throttle_lag_s, gust=gust)
        self.reset()

    def configure(self, aero_scale: Number = 1.0, mass_scale: Number = 1.0,
                  thrust_scale: Number = 1.0, lag_s: Number | None = None,
                  throttle_lag_s: Number | None = None, gust: GustConfig | None = None) -> None:
        """Set per-episode plant variations (takes effect now; reset() re-trims)."""
        cfg = self.cfg
        if self.n is not None:
            n = self.n
            aero_scale = np.broadcast_to(np.asarray(aero_scale, dtype=float), (n, 4)).copy()
            mass_scale, thrust_scale = _vec(mass_scale, n), _vec(thrust_scale, n)
            lag_s = _vec(cfg.actuator.lag_s if lag_s is None else lag_s, n)
            throttle_lag_s = _vec(cfg.throttle.lag_s if throttle_lag_s is None else throttle_lag_s, n)
        self.aero_scale, self.mass_scale, self.thrust_scale = aero_scale, mass_scale, thrust_scale
        self.lag_s, self.throttle_lag_s = lag_s, throttle_lag_s
        self._rebuild()
        self.gust_cfg = gust or GustConfig()
        self.gust = GustProcess(self.gust_cfg, cfg.flight_condition.airspeed_m_s, self.dt,
                                self.rng, self.n)

    def _rebuild(self) -> None:
        self.params = LongParams.from_config(self.cfg, self.aero_scale, self.mass_scale,
                                             self.thrust_scale)
        self._trim_memo: dict = {}
        self.servo = ServoParams.from_actuator(self.cfg.actuator, self.h_step, self.lag_s)
        self.throttle_params = ThrottleParams.from_config(self.cfg.throttle, self.h_step,
                                                          self.throttle_lag_s)
        c = consts(self.params, self.servo, self.throttle_params, self.n)
        self._consts = c[:, 0].copy() if self.n is None else c

    def trim_command(self, airspeed_m_s: Number | None = None, gamma_rad: Number = 0.0) -> tuple[Number, Number]:
        """(elevator [rad], throttle) of this plant's trim (unchecked, see :func:`trim`)."""
        v = self.cfg.flight_condition.airspeed_m_s if airspeed_m_s is None else airspeed_m_s
        t = self._trim_arrays(v, gamma_rad)
        return t.elevator_rad, t.throttle

    def _trim_arrays(self, v: Number, gamma_rad: Number) -> Trim:
        """:func:`trim_arrays` on this plant; one aircraft remembers its last few (an env's
        reset asks for the same trim twice: is it holdable, then fly it)."""
        if self.n is not None or type(v) is not float or type(gamma_rad) is not float:
            return trim_arrays(self.params, v, gamma_rad)
        memo = self._trim_memo
        t = memo.get((v, gamma_rad))
        if t is None:
            if len(memo) > 8:
                memo.clear()
            al, de, thr, thrust, ca, sa = trim_one(self._consts, v, gamma_rad, TRIM_ITERATIONS)  # = trim_arrays
            t = memo[(v, gamma_rad)] = Trim(v, gamma_rad, al, al + gamma_rad, de, thr, thrust, v * ca, v * sa)
        return t

    def _trimmed(self, airspeed_m_s: Number, gamma_rad: Number) -> Trim:
        return trim(self.cfg, airspeed_m_s, gamma_rad, params=self.params,
                    unchecked=self._trim_arrays(airspeed_m_s, gamma_rad))

    def reset(self, airspeed_m_s: Number | None = None, gamma_rad: Number = 0.0) -> None:
        """Trimmed flight at ``airspeed_m_s`` (default: the config's) and flight-path angle
        ``gamma_rad``, at x = h = 0 (ValueError if the engine or elevator cannot trim it)."""
        v = self.cfg.flight_condition.airspeed_m_s if airspeed_m_s is None else airspeed_m_s
        n = self.n
        v, gamma_rad = (float(v), float(gamma_rad)) if n is None else (_vec(v, n), _vec(gamma_rad, n))
        t = self._trimmed(v, gamma_rad)
        one = float if n is None else (lambda x: _vec(x, n))
        self.u, self.w, self.theta = one(t.u), one(t.w), one(t.theta_rad)
        self.elevator, self.throttle = one(t.elevator_rad), one(t.throttle)
        self.q, self.x, self.h = one(0.0), one(0.0), one(0.0)
        self.alpha_gust = self.gust.alpha()
        self.steps = 0

    def reset_some(self, idx: Any, airspeed_m_s: Any, gamma_rad: Any, aero_scale: Any = None,
                   mass_scale: Any = None, thrust_scale: Any = None, lag_s: Any = None,
                   gust_sigma_m_s: Any = None) -> None:
        """Batch only: start aircraft ``idx`` again, trimmed at ``airspeed_m_s`` [m/s] and
        ``gamma_rad``; the others fly on. A variation left None takes its nominal value (aero,
        mass and thrust scale 1, the config's servo lag, no gust), as :meth:`Plant.reset_some`
        takes its defaults. ``steps`` is left as is."""
        if self.n is None:
            raise ValueError("expected a batched plant (n aircraft) for reset_some(); use reset()")
        idx = np.asarray(idx)
        old = (self.aero_scale.copy(), self.mass_scale.copy(), self.thrust_scale.copy(), self.lag_s.copy())
        self.aero_scale[idx] = 1.0 if aero_scale is None else aero_scale
        self.mass_scale[idx] = 1.0 if mass_scale is None else mass_scale
        self.thrust_scale[idx] = 1.0 if thrust_scale is None else thrust_scale
        self.lag_s[idx] = self.cfg.actuator.lag_s if lag_s is None else lag_s
        v = _vec(self.airspeed_m_s, self.n)
        g = _vec(0.0, self.n)
        v[idx], g[idx] = airspeed_m_s, gamma_rad
        params = LongParams.from_config(self.cfg, self.aero_scale, self.mass_scale, self.thrust_scale)
        try:
            sub = LongParams(*(x[idx] if isinstance(x, np.ndarray) else x for x in params.__dict__.values()))
            trim(self.cfg, v[idx], g[idx], params=sub)  # refuses what cannot trim
        except ValueError:
            self.aero_scale, self.mass_scale, self.thrust_scale, self.lag_s = old  # nothing changed
            raise
        self._rebuild()
        self.gust.reset(idx, 0.0 if gust_sigma_m_s is None else gust_sigma_m_s)
        t = trim_arrays(self.params, v, g)
        for name, value in (("u", t.u), ("w", t.w), ("theta", t.theta_rad),
                            ("elevator", t.elevator_rad), ("throttle", t.throttle)):
            getattr(self, name)[idx] = value[idx]
        for name in ("q", "x", "h"):
            getattr(self, name)[idx] = 0.0
        self.alpha_gust = self.gust.alpha()

    @property
    def alpha_gust(self) -> Number:
        """The gust angle of attack [rad], held over the next control period (settable)."""
        return self._alpha_gust

    @alpha_gust.setter
    def alpha_gust(self, value: Number) -> None:
        self._alpha_gust = value
        if self.n is None:
            self._gust = (float(value), *sincos(float(value))) if value else (0.0, 0.0, 1.0)
        else:
            g = self._gust = np.empty((3, self.n))
            g[0] = value
            g[1:] = sincos(g[0]) if g[0].any() else ((0.0,), (1.0,))

    @property
    def time_s(self) -> float:
        return self.steps * self.dt

    @property
    def airspeed_m_s(self) -> Number:
        v2 = self.u * self.u + self.w * self.w
        return np.sqrt(v2) if isinstance(v2, np.ndarray) else math.sqrt(v2)

    @property
    def alpha_rad(self) -> Number:
        """Body angle of attack atan2(w, u) [rad] (the gust's ``alpha_gust`` not included)."""
        if self.n is not None:
            return atan2_(np.asarray(self.w, dtype=float), np.asarray(self.u, dtype=float))
        a = self._alpha  # the step's, while u and w are the step's
        return a[2] if a is not None and a[0] == self.u and a[1] == self.w else atan2_(self.w, self.u)

    @property
    def gamma_rad(self) -> Number:
        """Flight-path angle theta - alpha [rad], positive climbing."""
        return self.theta - self.alpha_rad

    @property
    def climb_m_s(self) -> Number:
        """Rate of climb dh/dt [m/s]."""
        st, ct = sincos(self.theta if self.n is None else np.asarray(self.theta, dtype=float))
        return self.u * st - self.w * ct

    def step(self, elevator_cmd_rad: Number, throttle_cmd: Number) -> None:
        """Fly one control period with the elevator command [rad] (servo: saturation, rate,
        lag) and the throttle command (0..1; actuator: saturation, rate limit, lag)."""
        if self.n is None:
            ag, sg, cg = self._gust
            (self.u, self.w, self.q, self.theta, self.x, self.h, self.elevator, self.throttle,
             alpha) = step_one(self.u, self.w, self.q, self.theta, self.x, self.h, self.elevator,
                               self.throttle, float(elevator_cmd_rad), float(throttle_cmd), ag, sg, cg,
                               self._consts, self.h_step, self.substeps)
            self._alpha = (self.u, self.w, alpha)
        else:
            n = self.n
            s = np.stack([getattr(self, k) for k in STATE]).astype(np.float64, copy=False)
            cmd = np.empty((5, n))
            cmd[0], cmd[1], cmd[2:] = elevator_cmd_rad, throttle_cmd, self._gust
            step(s, self._consts, cmd, self.h_step, self.substeps)
            self.u, self.w, self.q, self.theta, self.x, self.h, self.elevator, self.throttle = s
        self.alpha_gust = self.gust.advance()
        self.steps += 1

    @property
    def h_step(self) -> float:
        """The physics substep [s] (``dt / physics_substeps``)."""
        return self.dt / self.substeps
