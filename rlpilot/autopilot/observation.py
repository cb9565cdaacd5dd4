"""Observation layouts, shared by the training env and the autopilot process.

The tracking error is ``e = theta_goal - theta`` (positive: the nose must come up).
Layouts (angles in degrees where the seed used degrees):

==============  ================================================================
``seed``        (q [deg/s], e [deg], theta [deg]) — the thesis' final state (§5.4)
``seed_goal``   (q [deg/s], e [deg], theta_goal [deg]) — its first state (§5)
``seed_qdot``   (q [deg/s], e [deg], q_dot [deg/s^2]) — its second state (§5.2)
``default``     (e/2°, q/(20°/s), I/I_max, previous command/limit, theta_goal/10°)
``default_dist`` ``default`` plus d/1°: a low-passed estimate of the pitching-moment
                disturbance, in degrees of equivalent elevator (see below)
``default_rel``  ``default`` with the previous command replaced by its distance from the
                estimated trim of the aircraft being flown, (δe + d - δe_trim(θ))/15°,
                δe_trim the nominal model's: 0 in steady flight on any plant
==============  ================================================================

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

Longitudinal layouts (``long_*``, the task ``rlpilot/Longitudinal-v0``): see
:mod:`rlpilot.autopilot.observation_speed`; its names are importable from here too.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from rlpilot.autopilot.observation_speed import LONG_LAYOUTS, KeyedSpec, LongObservationSpec, LongObserver
from rlpilot.sim.actuator import clip
from rlpilot.sim.dynamics import PlantParams, trim_elevator

__all__ = ["LAYOUTS", "MODEL_LAYOUTS", "ObservationSpec", "Observer", "nominal_model", "LONG_LAYOUTS",
           "LongObservationSpec", "LongObserver", "flies_airspeed", "spec_class"]

Number = Any

LAYOUTS = {
    "seed": ("q_deg_s", "err_deg", "theta_deg"),
    "seed_goal": ("q_deg_s", "err_deg", "theta_goal_deg"),
    "seed_qdot": ("q_deg_s", "err_deg", "q_dot_deg_s2"),
    "default": ("err_scaled", "q_scaled", "integral_scaled", "cmd_prev_scaled", "goal_scaled"),
    "default_dist": ("err_scaled", "q_scaled", "integral_scaled", "cmd_prev_scaled", "goal_scaled",
                     "dist_scaled"),
    "default_rel": ("err_scaled", "q_scaled", "integral_scaled", "trim_rel_scaled", "goal_scaled"),
}
#: Layouts that carry the disturbance estimate (and so a nominal model).
MODEL_LAYOUTS = ("default_dist", "default_rel")


def nominal_model() -> tuple[float, float, float, float, float]:
    """(k [1/s^2], cm0, cm_alpha, cm_q_eff, cm_de) of the shipped aircraft."""
    p = PlantParams.from_config()
    return (float(p.k_per_s2), float(p.cm0), float(p.cm_alpha), float(p.cm_q_eff), float(p.cm_de))

DEG = 180.0 / math.pi


def flies_airspeed(model) -> bool:
    """Whether ``model`` (an :class:`rlpilot.models.Model`) commands a throttle, and so flies
    an airspeed goal: its policies see the pitch-and-airspeed layouts and carry a throttle block."""
    return any(c.name == "throttle" for c in model.commands)


def spec_class(model) -> type:
    """The observation spec class of ``model``'s policies."""
    return LongObservationSpec if flies_airspeed(model) else ObservationSpec


@dataclass(frozen=True)
class ObservationSpec(KeyedSpec):
    """An observation layout and its scaling (stored in the policy file)."""

    layout: str = "default"
    err_scale_deg: float = 2.0
    q_scale_deg_s: float = 20.0
    goal_scale_deg: float = 10.0
    cmd_scale_deg: float = 15.0
    int_max_deg_s: float = 3.0
    int_band_deg: float = 1.0
    clip: float = 5.0
    dist_scale_deg: float = 1.0
    dist_tau_s: float = 0.1
    dist_lag_s: float = 0.0
    model: tuple[float, float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ValueError(f"expected observation layout in {sorted(LAYOUTS)}, got {self.layout!r}")
        if self.layout in MODEL_LAYOUTS:
            model = nominal_model() if self.model is None else tuple(float(v) for v in self.model)
            if len(model) != 5 or not all(math.isfinite(v) for v in model) or model[0] <= 0 \
                    or model[4] == 0:
                raise ValueError("expected model = (k > 0, cm0, cm_alpha, cm_q_eff, cm_de != 0), "
                                 f"got {self.model!r}")
            object.__setattr__(self, "model", model)
        if not (self.dist_tau_s >= 0 and self.dist_lag_s >= 0 and self.dist_scale_deg > 0):
            raise ValueError(f"expected dist_tau_s >= 0, dist_lag_s >= 0 and dist_scale_deg > 0, "
                             f"got {self.dist_tau_s!r}, {self.dist_lag_s!r}, {self.dist_scale_deg!r}")

    @property
    def names(self) -> tuple[str, ...]:
        return LAYOUTS[self.layout]

    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def bound(self) -> float:
        """Observation space bound (every component lies in ±bound)."""
        return self.clip if self.layout.startswith("default") else 1000.0

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        if self.layout not in MODEL_LAYOUTS:  # the layouts without an estimator keep the
            for k in ("dist_scale_deg", "dist_tau_s", "dist_lag_s", "model"):  # keys they always had
                d.pop(k)
        else:
            d["model"] = list(self.model)
        return d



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

