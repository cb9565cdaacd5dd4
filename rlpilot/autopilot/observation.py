"""Observation layouts, shared by the training env and the autopilot process.

The tracking error is ``e = theta_goal - theta`` (positive: the nose must come up).
Layouts (angles in degrees where the seed used degrees):

==============  ================================================================
``seed``        (q [deg/s], e [deg], theta [deg]) — the thesis' final state (§5.4)
``seed_goal``   (q [deg/s], e [deg], theta_goal [deg]) — its first state (§5)
``seed_qdot``   (q [deg/s], e [deg], q_dot [deg/s^2]) — its second state (§5.2)
``default``     (e/2°, q/(20°/s), I/I_max, previous command/limit, theta_goal/10°)
==============  ================================================================

``I`` is the integral of the error [deg·s], integrated only while |e| < ``int_band_deg``
(conditional integration, so a large step does not wind it up) and clipped to
``±int_max_deg_s``. Because an integral that keeps changing cannot be a steady state,
a policy that sees it can only settle where e = 0.

All code is plain arithmetic on floats or numpy arrays (one aircraft or a batch).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from rlpilot.sim.actuator import clip

Number = Any

LAYOUTS = {
    "seed": ("q_deg_s", "err_deg", "theta_deg"),
    "seed_goal": ("q_deg_s", "err_deg", "theta_goal_deg"),
    "seed_qdot": ("q_deg_s", "err_deg", "q_dot_deg_s2"),
    "default": ("err_scaled", "q_scaled", "integral_scaled", "cmd_prev_scaled", "goal_scaled"),
}

DEG = 180.0 / math.pi


@dataclass(frozen=True)
class ObservationSpec:
    """An observation layout and its scaling (stored in the policy file)."""

    layout: str = "default"
    err_scale_deg: float = 2.0
    q_scale_deg_s: float = 20.0
    goal_scale_deg: float = 10.0
    cmd_scale_deg: float = 15.0
    int_max_deg_s: float = 3.0
    int_band_deg: float = 1.0
    clip: float = 5.0

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ValueError(f"expected observation layout in {sorted(LAYOUTS)}, got {self.layout!r}")

    @property
    def names(self) -> tuple[str, ...]:
        return LAYOUTS[self.layout]

    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def bound(self) -> float:
        """Observation space bound (every component lies in ±bound)."""
        return self.clip if self.layout == "default" else 1000.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ObservationSpec":
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"observation spec: unknown key {unknown[0]!r}; expected {sorted(known)}")
        return cls(**d)


class Observer:
    """Builds observations and keeps their memory (error integral, previous q).

    Call :meth:`reset` at the start of a flight and :meth:`observe` exactly once per
    control frame. ``n`` = None for one aircraft, or the batch size.
    """

    def __init__(self, spec: ObservationSpec, dt_s: float = 0.02, n: int | None = None):
        self.spec = spec
        self.dt = dt_s
        self.n = n
        self.reset()

    def reset(self, mask: Any = None) -> None:
        """Forget the integral and the previous q (all, or where ``mask`` is True)."""
        if self.n is None or mask is None:
            zero = 0.0 if self.n is None else np.zeros(self.n)
            self.integral = zero if self.n is None else zero.copy()
            self.q_prev = None if self.n is None else np.full(self.n, np.nan)
        else:
            self.integral = np.where(mask, 0.0, self.integral)
            self.q_prev = np.where(mask, np.nan, self.q_prev)

    def observe(self, theta: Number, q: Number, theta_goal: Number, cmd_prev: Number) -> np.ndarray:
        """Observation for measured ``theta`` [rad], ``q`` [rad/s], the goal [rad] and the
        previous elevator command [rad]; advances the integral by one frame."""
        s = self.spec
        if self.n is None and s.layout == "default":  # the hot path: one aircraft, floats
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
                             cmd_prev * DEG / s.cmd_scale_deg,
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
        if layout == "default":
            c = s.clip
            vals = (clip(err_deg / s.err_scale_deg, -c, c),
                    clip(q_deg / s.q_scale_deg_s, -c, c),
                    self.integral / s.int_max_deg_s,
                    cmd_prev * DEG / s.cmd_scale_deg,
                    theta_goal * DEG / s.goal_scale_deg)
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
        if layout == "seed_qdot":
            self.q_prev = q if self.n is None else np.asarray(q, dtype=float).copy()
        if self.n is None:
            return np.array(vals, dtype=np.float32)
        return np.stack(np.broadcast_arrays(*vals), axis=1).astype(np.float32)
