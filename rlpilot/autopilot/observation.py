"""The observers: observations and their memory, one aircraft (floats) or a batch (numpy
arrays) with the same values, for the training envs and the autopilot process alike.

The layouts and their specs are :mod:`rlpilot.autopilot.layouts` (their names are
importable from here too): :class:`Observer` builds the layouts of a model with the
elevator alone, :class:`LongObserver` those of a model with a throttle.

``I`` is the integral of the error [deg·s], integrated only while |e| < ``int_band_deg``
(conditional integration, so a large step does not wind it up) and clipped to
``±int_max_deg_s``. Because an integral that keeps changing cannot be a steady state,
a policy that sees it can only settle where e = 0.

``d`` is a disturbance observer's output, not a controller: each frame, the pitch
acceleration measured by differencing q is compared with what the *nominal* model
(``model`` = k, cm0, cm_α, cm_q_eff, cm_δe of the shipped aircraft unless given) predicts
for the measured θ, q (trapezoidal over the frame) and the elevator command of that frame;
the mismatch, divided by the nominal elevator effectiveness, is the elevator the aircraft
behaves as if it were missing::

    r = ((q_k - q_{k-1})/dt / k - cm0 - cm_α·θ̄ - cm_q_eff·q̄) / cm_δe - δ̄e
    d = d + dt/(τ + dt) · (r - d),   τ = ``dist_tau_s``

where δ̄e is the frame's mean elevator of a first-order servo model with the lag
``dist_lag_s`` driven by the commands, advanced in two half-frame steps like the
simulator's servo (sim/actuator.py; the command itself for a lag of 0).

On the nominal plant d stays near 0; a plant whose trim differs (scaled coefficients)
shows as a steady d, a gust as d ≈ cm_α·α_gust/cm_δe, a servo lag as d during elevator
motion. With the integral it lets a policy tell a plant error from a tracking error
without waiting for the error to build up.

All code is plain arithmetic on floats or numpy arrays (one aircraft or a batch).

``I_V`` is the airspeed-error integral [m/s·s], integrated only while |e_V| <
``v_int_band_m_s`` and clipped to ±``v_int_max_m_s_s`` (as ``I`` for the pitch error).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rlpilot.autopilot.layouts import (ESTIMATED, LAYOUTS, LONG_LAYOUTS, MODEL_LAYOUTS, LongObservationSpec,
                                       ObservationSpec, flies_airspeed, flies_long, nominal_model,
                                       own_policy_files, spec_class)
from rlpilot.sim.actuator import clip
from rlpilot.sim.dynamics import PlantParams, trim_elevator

__all__ = ["LAYOUTS", "MODEL_LAYOUTS", "ObservationSpec", "Observer", "nominal_model", "LONG_LAYOUTS",
           "LongObservationSpec", "LongObserver", "flies_airspeed", "flies_long", "own_policy_files",
           "spec_class"]

Number = Any
DEG = 180.0 / math.pi


class Observer:
    """Builds observations and keeps their memory (error integral, previous q).

    Call :meth:`reset` at the start of a flight and :meth:`observe` exactly once per
    control frame. ``n`` = None for one aircraft, or the batch size.
    """

    def __init__(self, spec: ObservationSpec, dt_s: float = 0.02, n: int | None = None):
        self.spec = spec
        self.dt = dt_s
        self.n = n
        if spec.layout in MODEL_LAYOUTS:  # the estimator's constants, once
            tau, lag = spec.dist_tau_s, spec.dist_lag_s
            self._dist_const = (*spec.model, dt_s / (tau + dt_s),
                                1.0 - math.exp(-0.5 * dt_s / lag) if lag > 0 else 1.0)
            self._model = PlantParams(*spec.model)  # the policy's nominal model (for its trim)
        self.reset()

    def reset(self, mask: Any = None) -> None:
        """Forget the integral and the previous q (all, or where ``mask`` is True)."""
        if self.n is None or mask is None:
            zero = 0.0 if self.n is None else np.zeros(self.n)
            self.integral = zero if self.n is None else zero.copy()
            self.q_prev = None if self.n is None else np.full(self.n, np.nan)
            self.theta_prev = zero if self.n is None else zero.copy()
            self.dist = zero if self.n is None else zero.copy()
            self.servo = zero if self.n is None else zero.copy()
        else:
            self.integral = np.where(mask, 0.0, self.integral)
            self.q_prev = np.where(mask, np.nan, self.q_prev)
            self.dist = np.where(mask, 0.0, self.dist)

    def observe(self, theta: Number, q: Number, theta_goal: Number, cmd_prev: Number) -> np.ndarray:
        """Observation for measured ``theta`` [rad], ``q`` [rad/s], the goal [rad] and the
        previous elevator command [rad]; advances the integral by one frame."""
        s = self.spec
        if self.n is None and s.layout in ("default", "default_rel"):  # the hot path: floats
            if s.layout == "default":
                u = cmd_prev
            else:
                self._update_dist(theta, q, cmd_prev)
                self.q_prev, self.theta_prev = q, theta
                u = cmd_prev + self.dist - self._nominal_trim(theta)
            err_deg = (theta_goal - theta) * DEG
            if -s.int_band_deg < err_deg < s.int_band_deg:
                i = self.integral + err_deg * self.dt
                m = s.int_max_deg_s
                self.integral = i = m if i > m else (-m if i < -m else i)
            else:
                i = self.integral
            c = s.clip
            e = err_deg / s.err_scale_deg
            qs = q * DEG / s.q_scale_deg_s
            return np.array((c if e > c else (-c if e < -c else e),
                             c if qs > c else (-c if qs < -c else qs),
                             i / s.int_max_deg_s,
                             u * DEG / s.cmd_scale_deg,
                             theta_goal * DEG / s.goal_scale_deg), dtype=np.float32)
        err_deg = (theta_goal - theta) * DEG
        inside = abs(err_deg) < s.int_band_deg
        if self.n is None:
            if inside:
                self.integral = clip(self.integral + err_deg * self.dt, -s.int_max_deg_s, s.int_max_deg_s)
        else:
            self.integral = np.where(
                inside, clip(self.integral + err_deg * self.dt, -s.int_max_deg_s, s.int_max_deg_s),
                self.integral)
        q_deg = q * DEG
        layout = s.layout
        if layout in ("default", "default_dist", "default_rel"):
            c = s.clip
            if layout != "default":
                self._update_dist(theta, q, cmd_prev)
            u = cmd_prev + self.dist - self._nominal_trim(theta) if layout == "default_rel" else cmd_prev
            vals = (clip(err_deg / s.err_scale_deg, -c, c),
                    clip(q_deg / s.q_scale_deg_s, -c, c),
                    self.integral / s.int_max_deg_s,
                    u * DEG / s.cmd_scale_deg,
                    theta_goal * DEG / s.goal_scale_deg)
            if layout == "default_dist":
                vals = vals + (clip(self.dist * DEG / s.dist_scale_deg, -c, c),)
        elif layout == "seed":
            vals = (q_deg, err_deg, theta * DEG)
        elif layout == "seed_goal":
            vals = (q_deg, err_deg, theta_goal * DEG)
        else:  # seed_qdot
            if self.n is None:
                qd = 0.0 if self.q_prev is None else (q - self.q_prev) / self.dt
            else:
                qd = np.where(np.isnan(self.q_prev), 0.0, (q - self.q_prev) / self.dt)
            vals = (q_deg, err_deg, qd * DEG)
        if layout in ("seed_qdot", "default_dist", "default_rel"):
            self.q_prev = q if self.n is None else np.asarray(q, dtype=float).copy()
            self.theta_prev = theta if self.n is None else np.asarray(theta, dtype=float).copy()
        if self.n is None:
            return np.array(vals, dtype=np.float32)
        return np.stack(np.broadcast_arrays(*vals), axis=1).astype(np.float32)

    def _nominal_trim(self, theta: Number) -> Number:
        """The nominal model's trim elevator [rad] at ``theta``."""
        return trim_elevator(theta, self._model)

    def _update_dist(self, theta: Number, q: Number, cmd_prev: Number) -> None:
        """Advance the disturbance estimate by one frame (module docstring). The first
        frame after a reset has no previous q: ``default_dist`` leaves the estimate at 0,
        ``default_rel`` sets it to its steady-flight value (the trim distance then starts
        at 0, and a plant error shows only as the aircraft answers)."""
        k, cm0, cm_a, cm_q, cm_de, beta, g = self._dist_const  # g: servo model, per half-frame
        dt = self.dt
        rel = self.spec.layout == "default_rel"
        if self.n is None:
            if self.q_prev is None:
                self.servo = cmd_prev
                if rel:  # assume steady flight at the first frame
                    self.dist = self._nominal_trim(theta) - cmd_prev
                return
            e1 = self.servo + (cmd_prev - self.servo) * g
            self.servo = e2 = e1 + (cmd_prev - e1) * g
            r = (((q - self.q_prev) / dt) / k - cm0 - cm_a * 0.5 * (theta + self.theta_prev)
                 - cm_q * 0.5 * (q + self.q_prev)) / cm_de - 0.5 * (e1 + e2)
            self.dist += beta * (r - self.dist)
            return
        fresh = np.isnan(self.q_prev)
        servo = np.where(fresh, cmd_prev, self.servo)
        e1 = servo + (cmd_prev - servo) * g
        self.servo = e2 = e1 + (cmd_prev - e1) * g
        q_prev = np.where(fresh, q, self.q_prev)
        th_prev = np.where(fresh, theta, self.theta_prev)
        qdot = (q - q_prev) / dt
        r = (qdot / k - cm0 - cm_a * 0.5 * (theta + th_prev) - cm_q * 0.5 * (q + q_prev)) / cm_de \
            - 0.5 * (e1 + e2)
        self.dist = self.dist + beta * (r - self.dist)
        if fresh.any():  # a reset aircraft: default_rel starts at steady flight, default_dist at 0
            steady = self._nominal_trim(theta) - cmd_prev if rel else 0.0
            self.dist = np.where(fresh, steady, self.dist)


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
