"""Figures of one longitudinal segment (one constant goal pair), pure numpy.

Pitch figures are those of :mod:`rlpilot.evaluate.metrics` (rise 10-90 %, settling into
±max(0.1°, 2 % of the step), overshoot, SSE = mean |e| over the last 1 s). Airspeed figures
are the same with the acceptance's band: settling into ±``SPEED_BAND_M_S`` (0.5 m/s). A
figure of a quantity that does not step in the segment (|step| below 0.05° or 0.05 m/s) is
its *hold* figure instead: the largest deviation from its goal over the segment
(``theta_dev_max_deg`` during airspeed steps, ``v_dev_max_m_s`` during pitch steps).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from rlpilot.evaluate.metrics import (DEG, overshoot_pct, rise_time, settling_time,
                                      steady_state_error_deg, total_variation_deg_s)

SPEED_BAND_M_S = 0.5
PITCH_STEP_MIN_DEG = 0.05
SPEED_STEP_MIN_M_S = 0.05
SSE_WINDOW_S = 1.0


@dataclass(frozen=True)
class SegmentMetrics:
    """The figures of one segment (``None``: not applicable / never reached)."""

    theta_step_deg: float
    theta_rise_s: float | None
    theta_settle_s: float | None
    theta_overshoot_pct: float | None
    theta_sse_deg: float
    theta_dev_max_deg: float | None  # hold figure: only when the pitch goal does not step
    v_step_m_s: float
    v_rise_s: float | None
    v_settle_s: float | None
    v_overshoot_pct: float | None
    v_sse_m_s: float
    v_dev_max_m_s: float | None      # hold figure: only when the airspeed goal does not step
    elevator_tv_deg_s: float
    throttle_tv_per_s: float
    max_elevator_deg: float
    throttle_min: float
    throttle_max: float
    altitude_change_m: float
    speed_bound_s: float | None      # speed_change_time_s of the nominal model (airspeed steps)

    @property
    def kind(self) -> str:
        p = abs(self.theta_step_deg) >= PITCH_STEP_MIN_DEG
        v = abs(self.v_step_m_s) >= SPEED_STEP_MIN_M_S
        return "both" if p and v else ("pitch" if p else ("airspeed" if v else "hold"))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, **asdict(self)}


def band_settling_time(t: np.ndarray, y: np.ndarray, goal: float, band: float) -> float | None:
    """Time [s] from ``t[0]`` after which |y − goal| stays within ``band`` (interpolated
    crossing); 0 if never outside; None if outside at the end."""
    err = np.abs(np.asarray(y, dtype=float) - goal)
    outside = np.flatnonzero(err > band)
    if outside.size == 0:
        return 0.0
    i = int(outside[-1])
    if i == len(err) - 1:
        return None
    e0, e1 = err[i], err[i + 1]
    frac = (e0 - band) / (e0 - e1) if e0 != e1 else 1.0
    return float(t[i] + frac * (t[i + 1] - t[i]) - t[0])


def segment_metrics(t: np.ndarray, theta: np.ndarray, v: np.ndarray, h: np.ndarray,
                    elevator: np.ndarray, throttle: np.ndarray, theta_goal: float, v_goal: float,
                    speed_bound_s: float | None = None) -> SegmentMetrics:
    """All figures of one segment: samples at ``t`` [s] (uniform, from the segment's start)
    of θ [rad], V [m/s], h [m], the servo elevator [rad] and the actual throttle."""
    t, theta, v = (np.asarray(a, dtype=float) for a in (t, theta, v))
    if not (t.shape == theta.shape == v.shape) or t.ndim != 1 or t.size < 3:
        raise ValueError(f"expected t, theta, v of one equal 1-D shape (>= 3 samples), got "
                         f"{t.shape}, {theta.shape}, {v.shape}")
    duration = float(t[-1] - t[0])
    th_step = (theta_goal - theta[0]) * DEG
    v_step = v_goal - v[0]
    th_steps = abs(th_step) >= PITCH_STEP_MIN_DEG
    v_steps = abs(v_step) >= SPEED_STEP_MIN_M_S
    last = t >= t[-1] - SSE_WINDOW_S + 1e-9
    return SegmentMetrics(
        theta_step_deg=th_step,
        theta_rise_s=rise_time(t, theta, theta_goal) if th_steps else None,
        theta_settle_s=settling_time(t, theta, theta_goal),
        theta_overshoot_pct=overshoot_pct(theta, theta_goal) if th_steps else None,
        theta_sse_deg=steady_state_error_deg(t, theta, theta_goal, SSE_WINDOW_S),
        theta_dev_max_deg=None if th_steps else float(np.max(np.abs(theta - theta_goal)) * DEG),
        v_step_m_s=v_step,
        v_rise_s=rise_time(t, v, v_goal) if v_steps else None,
        v_settle_s=band_settling_time(t, v, v_goal, SPEED_BAND_M_S),
        v_overshoot_pct=overshoot_pct(v, v_goal) if v_steps else None,
        v_sse_m_s=float(np.mean(np.abs(v[last] - v_goal))),
        v_dev_max_m_s=None if v_steps else float(np.max(np.abs(v - v_goal))),
        elevator_tv_deg_s=total_variation_deg_s(elevator, duration),
        throttle_tv_per_s=float(np.sum(np.abs(np.diff(np.asarray(throttle, dtype=float)))) / duration),
        max_elevator_deg=float(np.max(np.abs(elevator)) * DEG),
        throttle_min=float(np.min(throttle)),
        throttle_max=float(np.max(throttle)),
        altitude_change_m=float(h[-1] - h[0]),
        speed_bound_s=speed_bound_s if v_steps else None,
    )


def within(value: float | None, limit: float) -> bool:
    """``value <= limit`` with None (never settled / not applicable) failing."""
    return value is not None and math.isfinite(value) and value <= limit
