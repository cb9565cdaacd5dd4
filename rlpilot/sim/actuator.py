"""The elevator servo: position saturation, rate limit and an optional first-order lag; the
throttle actuator (longitudinal model) likewise, saturated to 0..1.

Works on floats and numpy arrays alike (same operations, bit-identical results).

Two servos (:data:`SERVOS`): ``real``, the aircraft file's (±15°, 60°/s, its lag), and
``ideal``, the thesis' elevator (its §6.2.3: saturation kept, rate limit and lag ignored):
:func:`with_servo` gives the aircraft with the ideal servo, whose rate limit
(:data:`IDEAL_RATE_LIMIT_DEG_S`) never binds and whose lag is 0, so a command inside the
travel is where the elevator is from the first physics substep on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlpilot.sim.aircraft import Actuator, AircraftConfig, Throttle

Number = Any

#: The elevator servos a task or an evaluation can fly: the aircraft's own, or the ideal one.
SERVOS = ("real", "ideal")
#: The ideal servo's rate limit [deg/s]: it never binds (a 90° swing, ±45°, the widest travel an
#: aircraft file allows, in one substep of 1/64 of the shortest 1 ms period: 5.8e6 deg/s).
IDEAL_RATE_LIMIT_DEG_S = 1e7


def with_servo(cfg: AircraftConfig, servo: str = "real") -> AircraftConfig:
    """``cfg`` flying ``servo``: ``real`` = as it is; ``ideal`` = its actuator's travel
    (saturation) with no rate limit in effect and no lag."""
    if servo not in SERVOS:
        raise ValueError(f"expected a servo in {', '.join(SERVOS)}, got {servo!r:.40}")
    if servo == "real":
        return cfg
    return cfg.replace(actuator={"rate_limit_deg_s": IDEAL_RATE_LIMIT_DEG_S, "lag_s": 0.0})


def is_ideal_rate(rate_limit_deg_s: float) -> bool:
    """Whether a rate limit [deg/s] is the ideal servo's (none in effect)."""
    return rate_limit_deg_s >= IDEAL_RATE_LIMIT_DEG_S * (1 - 1e-9)


def clip(x: Number, lo: Number, hi: Number) -> Number:
    """``min(max(x, lo), hi)`` for floats, ``np.minimum(np.maximum(...))`` for arrays
    (identical results; NaN propagates in both)."""
    if type(x) is float and type(lo) is float and type(hi) is float:
        if x != x:
            return x
        return lo if x < lo else (hi if x > hi else x)
    if isinstance(x, np.ndarray) or isinstance(lo, np.ndarray) or isinstance(hi, np.ndarray):
        return np.minimum(np.maximum(x, lo), hi)
    if x != x:
        return x
    return min(max(x, lo), hi)


@dataclass(frozen=True)
class ServoParams:
    """Servo constants for one physics substep ``h``.

    ``lag_gain`` = 1 - exp(-h/tau) (1 when there is no lag); may be an array for a batch.
    """

    limit_rad: float
    max_step_rad: float  # rate limit * h
    lag_gain: Number

    @classmethod
    def from_actuator(cls, act: Actuator, h: float, lag_s: Number | None = None) -> "ServoParams":
        return cls(act.limit_rad, act.rate_limit_rad_s * h, _lag_gain(h, act.lag_s if lag_s is None else lag_s))


def servo_step(position: Number, command: Number, sp: ServoParams) -> Number:
    """Advance the servo one substep toward ``command`` [rad]; returns the new position.

    The command is saturated first, the move is the lag's share of the gap, clipped to the
    rate limit. Because the target is inside the limits and the move never passes it, the
    position never leaves ``±limit_rad`` and never moves faster than the rate limit.
    """
    target = clip(command, -sp.limit_rad, sp.limit_rad)
    move = (target - position) * sp.lag_gain
    return position + clip(move, -sp.max_step_rad, sp.max_step_rad)


def _lag_gain(h: float, tau: Number) -> Number:
    """1 - exp(-h/tau) per substep ``h`` (1 without lag); an array for a batch."""
    if isinstance(tau, np.ndarray):
        return np.where(tau > 0, -np.expm1(-h / np.maximum(tau, 1e-12)), 1.0)
    return -math.expm1(-h / tau) if tau > 0 else 1.0


@dataclass(frozen=True)
class ThrottleParams:
    """Throttle actuator constants for one physics substep ``h``: ``max_step`` = rate limit x h,
    ``lag_gain`` = 1 - exp(-h/tau) (1 without lag; an array for a batch)."""

    max_step: float
    lag_gain: Number

    @classmethod
    def from_config(cls, thr: Throttle, h: float, lag_s: Number | None = None) -> "ThrottleParams":
        return cls(thr.rate_limit_per_s * h, _lag_gain(h, thr.lag_s if lag_s is None else lag_s))


def throttle_step(position: Number, command: Number, tp: ThrottleParams) -> Number:
    """Advance the throttle one substep toward ``command`` (saturated to 0..1 first; the lag's
    share of the gap, clipped to the rate limit: never outside 0..1, never faster)."""
    target = clip(command, 0.0, 1.0)
    return position + clip((target - position) * tp.lag_gain, -tp.max_step, tp.max_step)
