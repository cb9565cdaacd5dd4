"""Step-response figures of one flight (pure numpy; no plotting).

Every function takes SI inputs (s, rad) and returns the figure in the unit its name says.
For a step of size ``S = theta_goal - theta(0)``:

- ``rise_time_s``: time from the first 10 % crossing to the first 90 % crossing of the
  step (linear interpolation between samples); ``None`` for a zero step or when 90 % is
  never reached.
- ``settling_time_s``: the time after which ``|theta - goal|`` enters and stays within
  ``±max(0.1°, 2 % of |S|)`` until the end of the record (interpolated crossing of the
  band's edge; 0 if the record starts inside and never leaves); ``None`` if it is outside
  the band at the end of the record (never settled).
- ``overshoot_pct``: the largest excursion past the goal, in the step's direction, as a
  percentage of ``|S|`` (>= 0); ``None`` for a zero step.
- ``sse_deg``: steady-state error, the mean of ``|theta - goal|`` over the samples of the
  last 1 s, ``t`` in (T − 1 s, T] [deg].
- ``elevator_tv_deg_s``: total variation of the actual (servo) elevator divided by the
  duration, ``sum |Δδ| / T`` [deg/s] — how much the elevator travels per second.
- ``smoothness``: CAPS' Sm (Mysore et al. 2021, "Regularizing action policies for smooth
  control with RL"): ``Sm = 2/(n·fs) · Σ M_i f_i`` over the one-sided FFT of the elevator
  [deg] with ``M_i`` the amplitude spectrum (2|X_i|/N), ``f_i`` its frequencies [Hz],
  ``n`` the number of bins and ``fs`` the sample rate: an amplitude-weighted mean of the
  frequency normalised by Nyquist, in deg. Lower is smoother; a constant signal gives 0.

A "zero step" is one with ``|S|`` below ``ZERO_STEP_RAD`` (1e-6 rad).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

DEG = 180.0 / math.pi
ZERO_STEP_RAD = 1e-6
BAND_MIN_DEG = 0.1
BAND_FRACTION = 0.02
SSE_WINDOW_S = 1.0


@dataclass(frozen=True)
class StepMetrics:
    """The figures of one step response (``None``: not applicable / not reached)."""

    step_deg: float
    rise_time_s: float | None
    settling_time_s: float | None
    overshoot_pct: float | None
    sse_deg: float
    elevator_tv_deg_s: float
    smoothness: float
    max_elevator_deg: float
    max_elevator_rate_deg_s: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def settle_band_rad(step_rad: float) -> float:
    """Half-width of the settling band [rad]: max(0.1°, 2 % of |step|)."""
    return max(math.radians(BAND_MIN_DEG), BAND_FRACTION * abs(step_rad))


def _crossing_time(t: np.ndarray, y: np.ndarray, level: float) -> float | None:
    """First time ``y`` reaches ``level`` (y rising), interpolated; None if never."""
    idx = np.flatnonzero(y >= level)
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    y0, y1 = y[i - 1], y[i]
    frac = (level - y0) / (y1 - y0) if y1 != y0 else 1.0
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def rise_time(t: np.ndarray, theta: np.ndarray, goal: float, theta0: float | None = None
              ) -> float | None:
    """10-90 % rise time [s] of ``theta`` [rad] toward ``goal`` [rad]; None if not applicable."""
    theta0 = float(theta[0]) if theta0 is None else theta0
    step = goal - theta0
    if abs(step) < ZERO_STEP_RAD:
        return None
    y = (np.asarray(theta) - theta0) / step  # normalised: 0 at start, 1 at the goal
    t10 = _crossing_time(t, y, 0.1)
    t90 = _crossing_time(t, y, 0.9)
    if t10 is None or t90 is None:
        return None
    return t90 - t10


def band_settling_time(t: np.ndarray, y: np.ndarray, goal: float, band: float) -> float | None:
    """Time [s] from ``t[0]`` after which |y − goal| stays within ``band`` (interpolated
    crossing of the band's edge); 0 if never outside; None if outside at the end."""
    err = np.abs(np.asarray(y, dtype=float) - goal)
    outside = np.flatnonzero(err > band)
    if outside.size == 0:
        return 0.0
    i = int(outside[-1])
    if i == len(err) - 1:
        return None
    e0, e1 = err[i], err[i + 1]  # e0 > band >= e1: interpolate the band crossing
    frac = (e0 - band) / (e0 - e1) if e0 != e1 else 1.0
    return float(t[i] + frac * (t[i + 1] - t[i]) - t[0])


def settling_time(t: np.ndarray, theta: np.ndarray, goal: float, theta0: float | None = None
                  ) -> float | None:
    """Time [s] from ``t[0]`` after which |theta - goal| stays within the band; None if
    outside it at the end."""
    theta0 = float(theta[0]) if theta0 is None else theta0
    return band_settling_time(t, theta, goal, settle_band_rad(goal - theta0))


def within(value: float | None, limit: float) -> bool:
    """``value <= limit`` with None (never settled / not applicable) failing."""
    return value is not None and math.isfinite(value) and value <= limit


def overshoot_pct(theta: np.ndarray, goal: float, theta0: float | None = None) -> float | None:
    """Peak excursion past ``goal`` in the step's direction, in % of |step|; None for a
    zero step."""
    theta0 = float(theta[0]) if theta0 is None else theta0
    step = goal - theta0
    if abs(step) < ZERO_STEP_RAD:
        return None
    past = (np.asarray(theta) - goal) * math.copysign(1.0, step)
    return float(max(0.0, past.max()) / abs(step) * 100.0)


def steady_state_error_deg(t: np.ndarray, theta: np.ndarray, goal: float,
                           window_s: float = SSE_WINDOW_S) -> float:
    """Mean |theta - goal| over the last ``window_s`` of the record [deg]."""
    t = np.asarray(t)
    sel = t >= t[-1] - window_s + 1e-9
    return float(np.mean(np.abs(np.asarray(theta)[sel] - goal)) * DEG)


def total_variation_deg_s(signal_rad: np.ndarray, duration_s: float) -> float:
    """``sum |Δx| / duration`` [deg/s] for a signal in rad."""
    if not duration_s > 0:
        raise ValueError(f"expected a duration > 0 s, got {duration_s!r}")
    x = np.asarray(signal_rad, dtype=float)
    return float(np.sum(np.abs(np.diff(x))) * DEG / duration_s)


def caps_smoothness(signal: np.ndarray, fs_hz: float) -> float:
    """CAPS' Sm = 2/(n·fs)·Σ M_i f_i over the one-sided amplitude spectrum of ``signal``.

    ``M_i = 2|X_i|/N`` (the amplitude of the i-th component, ``N`` samples), ``f_i`` its
    frequency [Hz], ``n`` the number of one-sided bins. Same unit as ``signal``.
    For ``A·sin(2π f_k t)`` on bin ``k`` this is exactly ``2·A·f_k/(n·fs)``.
    """
    x = np.asarray(signal, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise ValueError(f"expected a 1-D signal of >= 2 samples, got shape {x.shape}")
    if not fs_hz > 0:
        raise ValueError(f"expected a sample rate > 0 Hz, got {fs_hz!r}")
    spec = np.fft.rfft(x)
    amp = 2.0 * np.abs(spec) / x.size
    freqs = np.fft.rfftfreq(x.size, 1.0 / fs_hz)
    return float(2.0 / (amp.size * fs_hz) * np.sum(amp * freqs))


def step_metrics(t: np.ndarray, theta: np.ndarray, goal: float, elevator: np.ndarray,
                 theta0: float | None = None) -> StepMetrics:
    """All figures for one record: times ``t`` [s] (uniform), ``theta`` [rad], the goal
    [rad] and the actual elevator position ``elevator`` [rad] sampled at ``t``."""
    t = np.asarray(t, dtype=float)
    theta = np.asarray(theta, dtype=float)
    elevator = np.asarray(elevator, dtype=float)
    if not (t.shape == theta.shape == elevator.shape) or t.ndim != 1 or t.size < 3:
        raise ValueError(f"expected t, theta, elevator of one equal 1-D shape (>= 3 samples), "
                         f"got {t.shape}, {theta.shape}, {elevator.shape}")
    theta0 = float(theta[0]) if theta0 is None else float(theta0)
    duration = float(t[-1] - t[0])
    dt = duration / (t.size - 1)
    rate = np.abs(np.diff(elevator)) / dt
    return StepMetrics(
        step_deg=(goal - theta0) * DEG,
        rise_time_s=rise_time(t, theta, goal, theta0),
        settling_time_s=settling_time(t, theta, goal, theta0),
        overshoot_pct=overshoot_pct(theta, goal, theta0),
        sse_deg=steady_state_error_deg(t, theta, goal),
        elevator_tv_deg_s=total_variation_deg_s(elevator, duration),
        smoothness=caps_smoothness(elevator * DEG, 1.0 / dt),
        max_elevator_deg=float(np.max(np.abs(elevator)) * DEG),
        max_elevator_rate_deg_s=float(rate.max() * DEG),
    )
