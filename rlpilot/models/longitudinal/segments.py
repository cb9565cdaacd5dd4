"""The longitudinal model's figures: a flight in segments, one constant goal pair each
(pure numpy): one segment's figures, a flight's, and the worst case per kind of segment.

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
from typing import Any, Sequence

import numpy as np

from rlpilot.evaluate.metrics import (DEG, band_settling_time, overshoot_pct, rise_time, settling_time,
                                      steady_state_error_deg, total_variation_deg_s)
from rlpilot.models.longitudinal.scenarios import Case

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


@dataclass
class Trace:
    """One flight, SI: states at the frames ``t_s`` (N+1 samples), commands and goals at the
    N frames where they were issued; ``starts`` the first frame of each segment."""

    t_s: np.ndarray
    theta_rad: np.ndarray
    q_rad_s: np.ndarray
    airspeed_m_s: np.ndarray
    alpha_rad: np.ndarray
    h_m: np.ndarray
    elevator_rad: np.ndarray
    throttle: np.ndarray
    elevator_cmd_rad: np.ndarray
    throttle_cmd: np.ndarray
    theta_goal_rad: np.ndarray
    v_goal_m_s: np.ndarray
    starts: tuple[int, ...]


@dataclass
class Result:
    controller: str
    scenario: str
    case: Case
    segments: list[SegmentMetrics]
    trace: Trace | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"controller": self.controller, "scenario": self.scenario, "case": self.case.label,
                "kind": self.case.kind, "segments": [s.to_dict() for s in self.segments]}


def trace_segments(trace: Trace, case: Case, cfg=None) -> list[SegmentMetrics]:
    """The figures of each segment of a flown case (the airspeed steps with the nominal
    model's physical bound, ``speed_change_time_s`` at the held pitch)."""
    from rlpilot.sim.aircraft import default_config
    from rlpilot.sim.longitudinal import speed_change_time_s

    cfg = cfg or default_config()
    out = []
    ends = trace.starts[1:] + (len(trace.t_s) - 1,)
    for i0, i1 in zip(trace.starts, ends):
        sl = slice(i0, i1 + 1)
        tg, vg = float(trace.theta_goal_rad[i0]), float(trace.v_goal_m_s[i0])
        v_from = float(trace.airspeed_m_s[i0])
        bound = None
        if abs(vg - v_from) >= 0.05 and case.kind == "airspeed":
            try:
                bound = float(speed_change_time_s(cfg, v_from, vg, tg))
            except ValueError:  # a segment started where the engine cannot trim (a bad flight)
                bound = None
        out.append(segment_metrics(trace.t_s[sl] - trace.t_s[i0], trace.theta_rad[sl],
                                   trace.airspeed_m_s[sl], trace.h_m[sl], trace.elevator_rad[sl],
                                   trace.throttle[sl], tg, vg, bound))
    return out


#: Worst-case figures per kind of segment (all: larger is worse).
PITCH_FIGURES = ("theta_rise_s", "theta_settle_s", "theta_overshoot_pct", "theta_sse_deg", "v_dev_max_m_s",
                 "elevator_tv_deg_s", "throttle_tv_per_s", "altitude_change_m")
SPEED_FIGURES = ("v_rise_s", "v_settle_s", "v_overshoot_pct", "v_sse_m_s", "theta_dev_max_deg",
                 "elevator_tv_deg_s", "throttle_tv_per_s", "altitude_change_m")
KINDS = (("pitch", PITCH_FIGURES), ("airspeed", SPEED_FIGURES),
         ("both", PITCH_FIGURES[:4] + SPEED_FIGURES[:4] + SPEED_FIGURES[5:]))


def segments_of(results: Sequence[Result], kind: str) -> list[tuple[Result, int, SegmentMetrics]]:
    """(result, segment index, figures) of every segment of ``kind`` (pitch: the pitch
    goal steps and the airspeed goal does not; airspeed: the reverse; both)."""
    return [(r, i, s) for r in results for i, s in enumerate(r.segments) if s.kind == kind]


def worst(segs: Sequence[tuple[Result, int, SegmentMetrics]], figures: Sequence[str]) -> dict[str, Any]:
    """The worst (largest; |·| for the altitude change) of each figure; a segment that never
    settles makes its settling time inf."""
    out: dict[str, Any] = {}
    for f in figures:
        vals = []
        for _, _, s in segs:
            v = getattr(s, f)
            if v is None and f.endswith("settle_s"):
                v = math.inf
            if v is not None:
                vals.append(abs(v) if f == "altitude_change_m" else v)
        out[f] = max(vals) if vals else None
    return out


def summarise(results: Sequence[Result]) -> dict[str, Any]:
    """Worst-case figures over the pitch, airspeed and combined segments."""
    rs = list(results)
    if not rs:
        raise ValueError("expected at least one longitudinal result to summarise, got none")
    out: dict[str, Any] = {"controller": rs[0].controller, "scenario": rs[0].scenario, "cases": len(rs)}
    for kind, figs in KINDS:
        segs = segments_of(rs, kind)
        if segs:
            out[kind] = {"segments": len(segs), "worst": worst(segs, figs)}
    return out
