"""The longitudinal aircraft (3 DOF: u, w, q, theta, x, h), one or a batch, stepped per period.

The physics is :mod:`rlpilot.sim.longitudinal_model` (axes, signs, equations, the drag
reading), the trim and linear model :mod:`rlpilot.sim.longitudinal_trim`; every public name
of both is importable from here. :class:`LongPlant` is :class:`rlpilot.sim.plant.Plant`'s
longitudinal twin: the same elevator servo (:mod:`rlpilot.sim.actuator`), the same gust
process (:mod:`rlpilot.sim.disturbance`, entering as an angle-of-attack disturbance), RK4 with
``cfg.timing.physics_substeps`` substeps, and a throttle actuator (saturation 0..1, rate
limit, first-order lag: ``[throttle]``). One aircraft (``n=None``: Python floats) and a
batch (``n=N``: numpy arrays) run the same arithmetic and agree to the last bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlpilot.sim.actuator import ServoParams, clip
from rlpilot.sim.aircraft import AircraftConfig, Throttle, default_config
from rlpilot.sim.disturbance import GustConfig, GustProcess
from rlpilot.sim import longitudinal_fused as fused
from rlpilot.sim.longitudinal_model import (LongParams, abs_, atan2_, atan_, body_rates, gust_sincos,
                                            long_derivatives, long_rates, sincos, thrust_n)
from rlpilot.sim.longitudinal_trim import (TRIM_ITERATIONS, LongModes, LongTrim, holdable_pitch_range, linearize,
                                           modes, speed_change_time_s, steady_at_throttle, trim,
                                           trim_arrays)

__all__ = ["LongParams", "LongPlant", "LongTrim", "LongModes", "ThrottleParams", "long_derivatives",
           "long_rates", "thrust_n", "trim", "trim_arrays", "linearize", "modes",
           "holdable_pitch_range", "speed_change_time_s", "steady_at_throttle", "step_long",
           "throttle_step", "sincos", "atan_", "atan2_"]

Number = Any


@dataclass(frozen=True)
class ThrottleParams:
    """Throttle actuator constants for one physics substep ``h``: ``max_step`` = rate limit x h,
    ``lag_gain`` = 1 - exp(-h/tau) (1 without lag; an array for a batch)."""

    max_step: float
    lag_gain: Number

    @classmethod
    def from_config(cls, thr: Throttle, h: float, lag_s: Number | None = None) -> "ThrottleParams":
        tau = thr.lag_s if lag_s is None else lag_s
        if isinstance(tau, np.ndarray):
            gain = np.where(tau > 0, -np.expm1(-h / np.maximum(tau, 1e-12)), 1.0)
        else:
            gain = -math.expm1(-h / tau) if tau > 0 else 1.0
        return cls(thr.rate_limit_per_s * h, gain)


def throttle_step(position: Number, command: Number, tp: ThrottleParams) -> Number:
    """Advance the throttle one substep toward ``command`` (saturated to 0..1 first; the lag's
    share of the gap, clipped to the rate limit: never outside 0..1, never faster)."""
    target = clip(command, 0.0, 1.0)
    return position + clip((target - position) * tp.lag_gain, -tp.max_step, tp.max_step)


def step_long(state: tuple[Number, ...], elevator: Number, throttle: Number, de_cmd: Number,
              thr_cmd: Number, p: LongParams, sp: ServoParams, tp: ThrottleParams,
              alpha_gust: Number, gust_sc: tuple[Number, Number] | None, h: float,
              substeps: int) -> tuple[tuple[Number, ...], Number, Number]:
    """Advance ((u, w, q, theta, x, h), elevator, throttle) by ``substeps`` RK4 steps of ``h``.

    Each substep first moves both actuators toward their (held) commands, then integrates the
    rigid body with them held (zero-order hold within the substep); the thrust follows the
    airspeed inside the RK4 stages."""
    u, w, q, th, x, z = state
    lim = sp.limit_rad
    target = clip(de_cmd, -lim, lim)
    im = 1.0 / p.mass_kg
    hh = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        elevator = elevator + clip((target - elevator) * sp.lag_gain, -sp.max_step_rad, sp.max_step_rad)
        throttle = throttle_step(throttle, thr_cmd, tp)
        cl_b = p.cl0 + p.cl_de * elevator
        cd_b = p.cd0 + p.cd_de * abs_(elevator)
        cm_b = p.cm0 + p.cm_de * elevator
        pa = throttle * p.power_w * im
        a1 = body_rates(u, w, q, th, cl_b, cd_b, cm_b, p, alpha_gust, gust_sc, None, pa)
        a2 = body_rates(u + hh * a1[0], w + hh * a1[1], q + hh * a1[2], th + hh * a1[3],
                        cl_b, cd_b, cm_b, p, alpha_gust, gust_sc, None, pa)
        a3 = body_rates(u + hh * a2[0], w + hh * a2[1], q + hh * a2[2], th + hh * a2[3],
                        cl_b, cd_b, cm_b, p, alpha_gust, gust_sc, None, pa)
        a4 = body_rates(u + h * a3[0], w + h * a3[1], q + h * a3[2], th + h * a3[3],
                        cl_b, cd_b, cm_b, p, alpha_gust, gust_sc, None, pa)
        u = u + h6 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0])
        w = w + h6 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1])
        q = q + h6 * (a1[2] + 2.0 * a2[2] + 2.0 * a3[2] + a4[2])
        th = th + h6 * (a1[3] + 2.0 * a2[3] + 2.0 * a3[3] + a4[3])
        x = x + h6 * (a1[4] + 2.0 * a2[4] + 2.0 * a3[4] + a4[4])
        z = z + h6 * (a1[5] + 2.0 * a2[5] + 2.0 * a3[5] + a4[5])
    return (u, w, q, th, x, z), elevator, throttle


def _vec(value: Any, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()


class LongPlant:
    """One aircraft (``n=None``) or ``n`` aircraft in longitudinal flight.

    State (SI, body axes; see :mod:`rlpilot.sim.longitudinal_model`): ``u``, ``w`` [m/s],
    ``q`` [rad/s], ``theta`` [rad], ``x`` [m] forward, ``h`` [m] up (from 0 at reset),
    ``elevator`` [rad] (servo position), ``throttle`` (0..1, actuator position), ``alpha_gust``
    [rad]; ``steps`` counts control periods since reset, ``time_s = steps * dt``.

    Per-aircraft variations (``aero_scale`` as :class:`rlpilot.sim.plant.Plant`; ``mass_scale``,
    ``thrust_scale``; the servo lag ``lag_s`` and throttle lag ``throttle_lag_s``, default the
    config's) and a gust process (off by default).

    ``kernel`` picks the code that steps it, all giving the same bits: ``generic``
    (:func:`step_long`), ``fused`` (:func:`rlpilot.sim.longitudinal_fused.step_one` in Python
    for one aircraft; the generic numpy path for a batch), ``jit`` (the fused step compiled by
    numba, one aircraft or a loop over the batch; ValueError without numba) and ``auto``
    (default: ``jit`` where numba is installed, else ``fused``)."""

    def __init__(self, cfg: AircraftConfig | None = None, n: int | None = None, *,
                 aero_scale: Number = 1.0, mass_scale: Number = 1.0, thrust_scale: Number = 1.0,
                 lag_s: Number | None = None, throttle_lag_s: Number | None = None,
                 gust: GustConfig | None = None, rng: np.random.Generator | None = None,
                 kernel: str = "auto"):
        self.cfg = cfg or default_config()
        self.n = n
        self._alpha: tuple | None = None
        self._jit = _pick_kernel(kernel)
        self.kernel = "jit" if self._jit else kernel if kernel != "auto" else "fused"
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
        c = fused.consts(self.params, self.servo, self.throttle_params, self.n)
        self._consts = np.asarray(c, dtype=np.float64) if self._jit and self.n is None else c

    def trim_command(self, airspeed_m_s: Number | None = None, gamma_rad: Number = 0.0) -> tuple[Number, Number]:
        """(elevator [rad], throttle) of this plant's trim (unchecked, see :func:`trim`)."""
        v = self.cfg.flight_condition.airspeed_m_s if airspeed_m_s is None else airspeed_m_s
        t = self._trim_arrays(v, gamma_rad)
        return t.elevator_rad, t.throttle

    def _trim_arrays(self, v: Number, gamma_rad: Number) -> LongTrim:
        """:func:`trim_arrays` on this plant; one aircraft remembers its last few (an env's
        reset asks for the same trim twice: is it holdable, then fly it)."""
        if self.n is not None or type(v) is not float or type(gamma_rad) is not float:
            return trim_arrays(self.params, v, gamma_rad)
        memo = self._trim_memo
        t = memo.get((v, gamma_rad))
        if t is None:
            if len(memo) > 8:
                memo.clear()
            if self._jit:  # the same bits, compiled
                pp = self.params
                al, de, thr, thrust, ca, sa = self._jit[2](
                    pp.mass_kg, pp.gravity_m_s2, pp.half_rho_s, pp.cl0, pp.cl_alpha, pp.cl_de, pp.cd0,
                    pp.cd_alpha, pp.k_induced, pp.cd_de, pp.cm0, pp.cm_alpha, pp.cm_de, pp.power_w,
                    pp.min_speed_m_s, v, gamma_rad, TRIM_ITERATIONS)
                t = LongTrim(v, gamma_rad, al, al + gamma_rad, de, thr, thrust, v * ca, v * sa)
            else:
                t = trim_arrays(self.params, v, gamma_rad)
            memo[(v, gamma_rad)] = t
        return t

    def _trimmed(self, airspeed_m_s: Number, gamma_rad: Number) -> LongTrim:
        return trim(self.cfg, airspeed_m_s, gamma_rad, params=self.params,
                    unchecked=self._trim_arrays(airspeed_m_s, gamma_rad))

    def reset(self, airspeed_m_s: Number | None = None, gamma_rad: Number = 0.0) -> None:
        """Trimmed flight at ``airspeed_m_s`` (default: the config's) and flight-path angle
        ``gamma_rad``, at x = h = 0 (ValueError if the engine or elevator cannot trim it)."""
        v = self.cfg.flight_condition.airspeed_m_s if airspeed_m_s is None else airspeed_m_s
        if self.n is not None:
            v, gamma_rad = _vec(v, self.n), _vec(gamma_rad, self.n)
        else:
            v, gamma_rad = float(v), float(gamma_rad)
        t = self._trimmed(v, gamma_rad)
        zero = 0.0 if self.n is None else np.zeros(self.n)
        if self.n is None:
            self.u, self.w, self.theta = float(t.u), float(t.w), float(t.theta_rad)
            self.elevator, self.throttle = float(t.elevator_rad), float(t.throttle)
            self.q, self.x, self.h = 0.0, 0.0, 0.0
        else:
            self.u, self.w, self.theta = _vec(t.u, self.n), _vec(t.w, self.n), _vec(t.theta_rad, self.n)
            self.elevator, self.throttle = _vec(t.elevator_rad, self.n), _vec(t.throttle, self.n)
            self.q, self.x, self.h = zero.copy(), zero.copy(), zero.copy()
        self._set_gust(self.gust.alpha())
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
            trim(self.cfg, v[idx], g[idx], params=_take(params, idx))  # refuses what cannot trim
        except ValueError:
            self.aero_scale, self.mass_scale, self.thrust_scale, self.lag_s = old  # nothing changed
            raise
        self._rebuild()
        self.gust.reset(idx, 0.0 if gust_sigma_m_s is None else gust_sigma_m_s)
        t = trim_arrays(self.params, v, g)
        for name, value in (("u", t.u), ("w", t.w), ("theta", t.theta_rad),
                            ("elevator", t.elevator_rad), ("throttle", t.throttle)):
            getattr(self, name)[idx] = value[idx]
        self.q[idx] = 0.0
        self.x[idx] = 0.0
        self.h[idx] = 0.0
        self._set_gust(self.gust.alpha())

    def _set_gust(self, alpha_gust: Number) -> None:
        self.alpha_gust = alpha_gust

    @property
    def alpha_gust(self) -> Number:
        """The gust angle of attack [rad], held over the next control period (settable)."""
        return self._alpha_gust

    @alpha_gust.setter
    def alpha_gust(self, value: Number) -> None:
        self._alpha_gust = value
        self._gust_sc = sc = gust_sincos(value)
        if sc is None:
            self._gust_args = (value, 0.0, 1.0, False)
        elif self.n is None:
            self._gust_args = (value, sc[0], sc[1], True)
        else:
            self._gust_args = tuple(np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64),
                                                                         (self.n,))) for a in (value, *sc)) + (True,)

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
        a = self._alpha  # one aircraft: the step's, while u and w are the step's
        if a is not None and a[0] == self.u and a[1] == self.w and self.n is None:
            return a[2]
        return atan2_(self.w, self.u)

    @property
    def gamma_rad(self) -> Number:
        """Flight-path angle theta - alpha [rad], positive climbing."""
        return self.theta - self.alpha_rad

    @property
    def climb_m_s(self) -> Number:
        """Rate of climb dh/dt [m/s]."""
        st, ct = sincos(self.theta)
        return self.u * st - self.w * ct

    def step(self, elevator_cmd_rad: Number, throttle_cmd: Number) -> None:
        """Fly one control period with the elevator command [rad] (servo: saturation, rate,
        lag) and the throttle command (0..1; actuator: saturation, rate limit, lag)."""
        if self.n is None and self.kernel != "generic":
            one = self._jit[0] if self._jit else fused.step_one
            ag, sg, cg, gusty = self._gust_args
            (self.u, self.w, self.q, self.theta, self.x, self.h, self.elevator, self.throttle,
             alpha) = one(
                self.u, self.w, self.q, self.theta, self.x, self.h, self.elevator, self.throttle,
                float(elevator_cmd_rad), float(throttle_cmd), self._consts, ag, sg, cg, gusty,
                self.h_step, self.substeps)
            self._alpha = (self.u, self.w, alpha)
        elif self._jit:
            n = self.n
            state = np.stack((self.u, self.w, self.q, self.theta, self.x, self.h, self.elevator,
                              self.throttle)).astype(np.float64, copy=False)
            ag, sg, cg, gusty = self._gust_args
            if not gusty:
                ag = sg = cg = _zeros(n)
            self._jit[1](state, self._consts, _arg(elevator_cmd_rad, n), _arg(throttle_cmd, n),
                         ag, sg, cg, gusty, self.h_step, self.substeps)
            self.u, self.w, self.q, self.theta, self.x, self.h, self.elevator, self.throttle = state
        else:
            state, self.elevator, self.throttle = step_long(
                (self.u, self.w, self.q, self.theta, self.x, self.h), self.elevator, self.throttle,
                elevator_cmd_rad, throttle_cmd, self.params, self.servo, self.throttle_params,
                self.alpha_gust, self._gust_sc, self.h_step, self.substeps)
            self.u, self.w, self.q, self.theta, self.x, self.h = state
        self._set_gust(self.gust.advance())
        self.steps += 1

    @property
    def h_step(self) -> float:
        """The physics substep [s] (``dt / physics_substeps``)."""
        return self.dt / self.substeps


KERNELS = ("auto", "generic", "fused", "jit")


def _pick_kernel(kernel: str) -> tuple | None:
    """The compiled (step_one, step_batch) for ``jit``/``auto`` where numba is there, else None."""
    if kernel not in KERNELS:
        raise ValueError(f"expected kernel in {KERNELS}, got {kernel!r}")
    if kernel not in ("auto", "jit"):
        return None
    jitted = fused.jit_kernels()
    if jitted is None and kernel == "jit":
        raise ValueError("kernel 'jit' needs numba (pip install numba; RLPILOT_NO_JIT unset)")
    return jitted


def _arg(x: Number, n: int) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    return a if a.shape == (n,) and a.flags.c_contiguous else np.ascontiguousarray(np.broadcast_to(a, (n,)))


_ZEROS: dict[int, np.ndarray] = {}


def _zeros(n: int) -> np.ndarray:
    """Zeros for the gust arguments of a batch without gusts (the kernel only reads them)."""
    z = _ZEROS.get(n)
    if z is None:
        z = _ZEROS[n] = np.zeros(n)
    return z


def _take(p: LongParams, idx: np.ndarray) -> LongParams:
    return LongParams(*(v[idx] if isinstance(v, np.ndarray) else v for v in p.__dict__.values()))
