"""Longitudinal observation layouts, shared by ``rlpilot/Longitudinal-v0`` and the autopilot.

Layouts (:class:`LongObservationSpec`, :class:`LongObserver`; the pitch layouts are
:mod:`rlpilot.autopilot.observation`, which re-exports these names); e_V = V_goal − V, "trim" = the nominal model's trim at the goal
pair (V_goal, θ_goal), :mod:`rlpilot.autopilot.trim_table`):

================  ===============================================================
``long_default``  (e/2°, q/(20°/s), I/I_max, e_V/(2 m/s), I_V/I_V_max,
                  (δe_prev − δe_trim)/15°, (throttle_prev − throttle_trim)/0.5,
                  θ_goal/10°, (V_goal − 51 m/s)/9 m/s) — 9 components, clipped to ±5
``long_rel``      ``long_default`` with the elevator term measured from the *estimated*
                  trim of the aircraft being flown, (δe_prev + d − δe_trim(α))/15°: a
                  pitching-moment disturbance observer (:mod:`rlpilot.autopilot.disturbance`),
                  0 in steady flight on any plant; needs α
``long_est``      ``long_rel`` with the throttle term measured from the estimated trim
                  too, (throttle_prev + d_T − throttle_trim)/0.5: an axial-force (thrust)
                  disturbance observer (:class:`~rlpilot.autopilot.disturbance.ThrustObserver`)
                  beside the moment one: the engine's (and drag's) trim error taken
                  out (a mass change leaves a little, see the module); needs α
``long_raw``      (q [deg/s], e [deg], θ [deg], e_V [m/s], V [m/s], δe_prev [deg],
                  throttle_prev) — unscaled, for ablations
================  ===============================================================

``I_V`` is the airspeed-error integral [m/s·s], integrated only while |e_V| <
``v_int_band_m_s`` and clipped to ±``v_int_max_m_s_s`` (as ``I`` for the pitch error).

All code is plain arithmetic on floats (one aircraft: a path without numpy until the final
array) or numpy arrays (a batch), with the same values.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from rlpilot.sim.actuator import clip

Number = Any
DEG = 180.0 / math.pi


LONG_LAYOUTS = {
    "long_default": ("err_scaled", "q_scaled", "integral_scaled", "v_err_scaled", "v_integral_scaled",
                     "elevator_rel_scaled", "throttle_rel_scaled", "goal_scaled", "v_goal_scaled"),
    "long_rel": ("err_scaled", "q_scaled", "integral_scaled", "v_err_scaled", "v_integral_scaled",
                 "elevator_trim_rel_scaled", "throttle_rel_scaled", "goal_scaled", "v_goal_scaled"),
    "long_est": ("err_scaled", "q_scaled", "integral_scaled", "v_err_scaled", "v_integral_scaled",
                 "elevator_trim_rel_scaled", "throttle_trim_rel_scaled", "goal_scaled", "v_goal_scaled"),
    "long_raw": ("q_deg_s", "err_deg", "theta_deg", "v_err_m_s", "airspeed_m_s", "elevator_deg",
                 "throttle"),
}

#: The layouts with the estimators (the moment observer; ``long_est`` also the thrust one).
ESTIMATED = ("long_rel", "long_est")


class KeyedSpec:
    """A spec read back from its dict (a policy file's meta): unknown keys refused."""

    @classmethod
    def from_dict(cls, d: dict[str, Any]):
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"observation spec: unknown key {unknown[0]!r}; expected {sorted(known)}")
        return cls(**d)


@dataclass(frozen=True)
class LongObservationSpec(KeyedSpec):
    """A longitudinal observation layout and its scaling (module docstring)."""

    layout: str = "long_default"
    err_scale_deg: float = 2.0
    q_scale_deg_s: float = 20.0
    goal_scale_deg: float = 10.0
    cmd_scale_deg: float = 15.0
    int_max_deg_s: float = 3.0
    int_band_deg: float = 1.0
    v_err_scale_m_s: float = 2.0
    v_int_max_m_s_s: float = 5.0
    v_int_band_m_s: float = 2.0
    throttle_scale: float = 0.5
    v_goal_mid_m_s: float = 51.0
    v_goal_scale_m_s: float = 9.0
    clip: float = 5.0
    dist_tau_s: float = 0.2
    model: tuple[float, float, float, float, float] | None = None
    thrust_tau_s: float = 0.5
    axial_model: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.layout not in LONG_LAYOUTS:
            raise ValueError(f"expected a longitudinal observation layout in {sorted(LONG_LAYOUTS)}, "
                             f"got {self.layout!r}")
        bad = [(k, v) for k, v in asdict(self).items() if k not in ("layout", "v_goal_mid_m_s", "model", "axial_model")
               and not (isinstance(v, (int, float)) and v > 0 and math.isfinite(v))]
        if bad:
            raise ValueError(f"expected observation {bad[0][0]} > 0 (finite), got {bad[0][1]!r}")
        if self.layout == "long_est":
            from rlpilot.autopilot.disturbance import long_axial_model

            m = long_axial_model() if self.axial_model is None else self.axial_model
            ok = isinstance(m, (list, tuple)) and len(m) == 15 and all(
                isinstance(v, (int, float)) and math.isfinite(v) for v in m)
            if not ok or not (m[0] > 0 and m[1] > 0 and m[11] > 0 and m[13] > 0 and m[14] >= 0):
                raise ValueError("expected observation axial_model = 15 finite numbers (rho_s/2 > 0, "
                                 f"mass > 0, ..., power > 0, ..., rate > 0, lag >= 0), got {self.axial_model!r:.80}")
            object.__setattr__(self, "axial_model", tuple(float(v) for v in m))
        if self.layout in ESTIMATED:
            from rlpilot.autopilot.disturbance import long_nominal_model

            m = long_nominal_model() if self.model is None else self.model
            ok = isinstance(m, (list, tuple)) and len(m) == 5 and all(
                isinstance(v, (int, float)) and math.isfinite(v) for v in m)
            if not ok or m[0] <= 0 or m[4] == 0:
                raise ValueError("expected observation model = (pitch_coef > 0, cm0, cm_alpha, cm_q_c, "
                                 f"cm_de != 0), got {self.model!r:.80}")
            object.__setattr__(self, "model", tuple(float(v) for v in m))

    names = property(lambda self: LONG_LAYOUTS[self.layout])
    size = property(lambda self: len(LONG_LAYOUTS[self.layout]))
    bound = property(lambda self: self.clip if self.layout != "long_raw" else 1000.0)

    def to_dict(self) -> dict[str, Any]:
        """The layout's keys only: each layout keeps the keys it always had (``long_default``
        none of the estimators', ``long_rel`` the moment observer's)."""
        d = asdict(self)
        if self.layout not in ESTIMATED:
            d.pop("dist_tau_s"), d.pop("model")
        else:
            d["model"] = list(self.model)
        if self.layout != "long_est":
            d.pop("thrust_tau_s"), d.pop("axial_model")
        else:
            d["axial_model"] = list(self.axial_model)
        return d



class LongObserver:
    """Longitudinal observations and their memory (the two error integrals). ``trim`` is
    a :class:`~rlpilot.autopilot.trim_table.TrimTable` (the nominal model's); call
    :meth:`reset` at the start of a flight and :meth:`observe` once per frame."""

    def __init__(self, spec: LongObservationSpec, trim: Any, dt_s: float = 0.02, n: int | None = None):
        self.spec, self.trim, self.dt, self.n = spec, trim, dt_s, n
        self._goals: tuple | None = None
        self.moment = self.thrust = None
        if spec.layout in ESTIMATED:
            from rlpilot.autopilot.disturbance import MomentObserver, ThrustObserver

            self.moment = MomentObserver(spec.model, spec.dist_tau_s, dt_s, n)
            if spec.layout == "long_est":
                self.thrust = ThrustObserver(spec.axial_model, spec.thrust_tau_s, dt_s, n)
        self.reset()

    def reset(self, mask: Any = None) -> None:
        """Forget both integrals and the disturbance estimate (all, or where ``mask`` is True)."""
        if self.moment is not None:
            self.moment.reset(mask)
        if self.thrust is not None:
            self.thrust.reset(mask)
        if self.n is None or mask is None:
            self.integral, self.v_integral = (0.0, 0.0) if self.n is None else (np.zeros(self.n),) * 2
        else:
            self.integral = np.where(mask, 0.0, self.integral)
            self.v_integral = np.where(mask, 0.0, self.v_integral)

    def trim_at(self, v_goal: Number, theta_goal: Number) -> tuple[Number, Number]:
        """(elevator [rad], throttle) of the nominal trim at the goals (cached for one
        aircraft while the goals stay the same)."""
        if self.n is None:
            if self._goals is None or self._goals[:2] != (v_goal, theta_goal):
                de, thr, _ = self.trim.at(v_goal, theta_goal)
                self._goals = (v_goal, theta_goal, float(de), float(thr))
            return self._goals[2], self._goals[3]
        de, thr, _ = self.trim.at(v_goal, theta_goal)
        return de, thr

    def observe(self, theta: Number, q: Number, airspeed: Number, theta_goal: Number, v_goal: Number,
                elevator_prev: Number, throttle_prev: Number, alpha: Number | None = None) -> np.ndarray:
        """Observation for measured θ [rad], q [rad/s], V [m/s], the goals [rad, m/s] and
        the previous commands (elevator [rad], throttle); advances the integrals (and, for
        ``long_rel`` and ``long_est``, the disturbance estimates, which need the estimated α [rad])."""
        s = self.spec
        if self.moment is not None and alpha is None:
            raise ValueError(f"expected alpha (the estimated angle of attack) for the {s.layout} layout, got None")
        err_deg = (theta_goal - theta) * DEG
        v_err = v_goal - airspeed
        if self.n is None and s.layout != "long_raw":  # the hot path: floats, no clip() calls
            return self._observe_float(s, err_deg, v_err, theta, q, theta_goal, v_goal, elevator_prev,
                                       throttle_prev, airspeed, alpha)
        if self.n is None:
            if -s.int_band_deg < err_deg < s.int_band_deg:
                self.integral = clip(self.integral + err_deg * self.dt, -s.int_max_deg_s, s.int_max_deg_s)
            if -s.v_int_band_m_s < v_err < s.v_int_band_m_s:
                self.v_integral = clip(self.v_integral + v_err * self.dt, -s.v_int_max_m_s_s,
                                       s.v_int_max_m_s_s)
        else:
            self.integral = np.where(np.abs(err_deg) < s.int_band_deg, clip(
                self.integral + err_deg * self.dt, -s.int_max_deg_s, s.int_max_deg_s), self.integral)
            self.v_integral = np.where(np.abs(v_err) < s.v_int_band_m_s, clip(
                self.v_integral + v_err * self.dt, -s.v_int_max_m_s_s, s.v_int_max_m_s_s), self.v_integral)
        if s.layout == "long_raw":
            vals = (q * DEG, err_deg, theta * DEG, v_err, airspeed, elevator_prev * DEG, throttle_prev)
        else:
            c = s.clip
            de_trim, thr_trim = self.trim_at(v_goal, theta_goal)
            de_rel = (elevator_prev - de_trim if self.moment is None
                      else self.moment.update(q, airspeed, alpha, elevator_prev))
            thr_est = (throttle_prev if self.thrust is None
                       else self.thrust.update(theta, q, airspeed, alpha, elevator_prev, throttle_prev))
            vals = (clip(err_deg / s.err_scale_deg, -c, c),
                    clip(q * DEG / s.q_scale_deg_s, -c, c),
                    self.integral / s.int_max_deg_s,
                    clip(v_err / s.v_err_scale_m_s, -c, c),
                    self.v_integral / s.v_int_max_m_s_s,
                    clip(de_rel * DEG / s.cmd_scale_deg, -c, c),
                    clip((thr_est - thr_trim) / s.throttle_scale, -c, c),
                    theta_goal * DEG / s.goal_scale_deg,
                    (v_goal - s.v_goal_mid_m_s) / s.v_goal_scale_m_s)
        if self.n is None:
            return np.array(vals, dtype=np.float32)
        return np.stack(np.broadcast_arrays(*vals), axis=1).astype(np.float32)

    def _observe_float(self, s: LongObservationSpec, err_deg: float, v_err: float, theta: float, q: float,
                       theta_goal: float, v_goal: float, elevator_prev: float,
                       throttle_prev: float, airspeed: float, alpha: float | None) -> np.ndarray:
        """The scaled layouts for one aircraft: the batch path's arithmetic on floats."""
        if -s.int_band_deg < err_deg < s.int_band_deg:
            i, m = self.integral + err_deg * self.dt, s.int_max_deg_s
            self.integral = i if i != i else (-m if i < -m else (m if i > m else i))
        if -s.v_int_band_m_s < v_err < s.v_int_band_m_s:
            i, m = self.v_integral + v_err * self.dt, s.v_int_max_m_s_s
            self.v_integral = i if i != i else (-m if i < -m else (m if i > m else i))
        g = self._goals
        if g is None or g[0] != v_goal or g[1] != theta_goal:
            self.trim_at(v_goal, theta_goal)
            g = self._goals
        c = s.clip
        a = err_deg / s.err_scale_deg
        a = a if a != a else (-c if a < -c else (c if a > c else a))
        b = q * DEG / s.q_scale_deg_s
        b = b if b != b else (-c if b < -c else (c if b > c else b))
        d = v_err / s.v_err_scale_m_s
        d = d if d != d else (-c if d < -c else (c if d > c else d))
        rel = (elevator_prev - g[2] if self.moment is None
               else self.moment.update(q, airspeed, alpha, elevator_prev))
        e = rel * DEG / s.cmd_scale_deg
        e = e if e != e else (-c if e < -c else (c if e > c else e))
        thr = (throttle_prev if self.thrust is None
               else self.thrust.update(theta, q, airspeed, alpha, elevator_prev, throttle_prev))
        f = (thr - g[3]) / s.throttle_scale
        f = f if f != f else (-c if f < -c else (c if f > c else f))
        return np.array((a, b, self.integral / s.int_max_deg_s, d, self.v_integral / s.v_int_max_m_s_s,
                         e, f, theta_goal * DEG / s.goal_scale_deg,
                         (v_goal - s.v_goal_mid_m_s) / s.v_goal_scale_m_s), dtype=np.float32)
