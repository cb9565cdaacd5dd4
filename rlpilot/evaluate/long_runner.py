"""Fly a longitudinal controller through the longitudinal scenarios.

One frame (as in the pitch runner, with two commands)::

    measured θ, q (truth + sensor noise), V, α (truth)
    (δe, throttle) = LongFlightComputer.step(LongMeasurement(...))   # controller + both limits
    plant.step(δe, throttle)                                          # servo, engine, RK4, gusts

The plant is the scalar :class:`~rlpilot.sim.longitudinal.LongPlant`, started in trimmed
level flight at the case's airspeed on the plant being flown; the flight computer's previous
commands start at the nominal model's trim (what the autopilot knows). A pitch goal ``None``
holds the pitch the aircraft has when the case starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from rlpilot.autopilot.classical_speed import (LongController, LongFlightComputer, LongMeasurement,
                                              make_long_controller)
from rlpilot.autopilot.limits import ElevatorLimits, ThrottleLimits
from rlpilot.autopilot.trim_table import trim_table
from rlpilot.evaluate.long_metrics import SegmentMetrics, segment_metrics
from rlpilot.evaluate.long_scenarios import LongCase, LongScenario, get_long_scenario
from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.disturbance import sensor_noise


@dataclass
class LongTrace:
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
class LongResult:
    controller: str
    scenario: str
    case: LongCase
    segments: list[SegmentMetrics]
    trace: LongTrace | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"controller": self.controller, "scenario": self.scenario, "case": self.case.label,
                "kind": self.case.kind, "segments": [s.to_dict() for s in self.segments]}


def resolve_long_controller(controller: LongController | str, cfg: AircraftConfig | None = None
                            ) -> LongController:
    if isinstance(controller, str):
        return make_long_controller(controller, cfg)
    for attr in ("reset", "command"):
        if not callable(getattr(controller, attr, None)):
            raise TypeError(f"expected a LongController with reset() and command(), got "
                            f"{type(controller).__name__} without {attr}()")
    return controller


def simulate_long(controller: LongController, case: LongCase, cfg: AircraftConfig | None = None
                  ) -> LongTrace:
    """Fly ``case`` with ``controller`` behind the aircraft's elevator and throttle limits."""
    from rlpilot.sim.longitudinal import LongPlant

    cfg = cfg or default_config()
    gust_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(case.seed).spawn(2))
    plant = LongPlant(cfg, aero_scale=case.aero_scale, mass_scale=case.mass_scale,
                      thrust_scale=case.thrust_scale, lag_s=case.lag_s, gust=case.gust, rng=gust_rng)
    plant.reset(case.v0_m_s, 0.0)
    theta_hold = float(plant.theta)
    fc = LongFlightComputer(controller, ElevatorLimits.from_config(cfg), ThrottleLimits.from_config(cfg))
    de0, thr0, _ = trim_table(cfg).at(case.v0_m_s, theta_hold)
    fc.reset(de0, thr0)
    per = int(round(case.segment_s / plant.dt))
    n = per * len(case.segments)
    cols = [[0.0] * (n + 1) for _ in range(8)]
    cmd_e, cmd_t, g_th, g_v = ([0.0] * n for _ in range(4))
    noisy = case.noise.enabled
    step, fc_step = plant.step, fc.step
    for k in range(n):
        th_goal, v_goal = case.segments[k // per]
        th_goal = theta_hold if th_goal is None else math.radians(th_goal)
        th, q, v, a = float(plant.theta), float(plant.q), float(plant.airspeed_m_s), float(plant.alpha_rad)
        for c, x in zip(cols, (th, q, v, a, float(plant.h), float(plant.elevator), float(plant.throttle))):
            c[k] = x
        if noisy:
            nt, nq = sensor_noise(case.noise, noise_rng)
            th, q = th + nt, q + nq
        de, thr = fc_step(LongMeasurement(th, q, v, a, th_goal, v_goal))
        cmd_e[k], cmd_t[k], g_th[k], g_v[k] = de, thr, th_goal, v_goal
        step(de, thr)
    for c, x in zip(cols, (plant.theta, plant.q, plant.airspeed_m_s, plant.alpha_rad, plant.h,
                           plant.elevator, plant.throttle)):
        c[n] = float(x)
    arr = [np.array(c) for c in cols[:7]]
    return LongTrace(np.arange(n + 1) * plant.dt, *arr, np.array(cmd_e), np.array(cmd_t),
                     np.array(g_th), np.array(g_v), tuple(range(0, n, per)))


def trace_segments(trace: LongTrace, case: LongCase, cfg: AircraftConfig | None = None
                   ) -> list[SegmentMetrics]:
    """The figures of each segment of a flown case (the airspeed steps with the nominal
    model's physical bound, ``speed_change_time_s`` at the held pitch)."""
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


def run_long_scenario(controller: LongController | str, scenario: str | LongScenario = "nominal",
                      cfg: AircraftConfig | None = None, keep_traces: bool = True) -> list[LongResult]:
    """Fly every case of a longitudinal scenario; one :class:`LongResult` per case."""
    cfg = cfg or default_config()
    ctl = resolve_long_controller(controller, cfg)
    sc = get_long_scenario(scenario)
    out = []
    for case in sc.cases:
        ctl.reset()
        tr = simulate_long(ctl, case, cfg)
        out.append(LongResult(getattr(ctl, "name", type(ctl).__name__), sc.name, case,
                              trace_segments(tr, case, cfg), tr if keep_traces else None))
    return out


#: Worst-case figures per kind of segment (all: larger is worse).
PITCH_FIGURES = ("theta_rise_s", "theta_settle_s", "theta_overshoot_pct", "theta_sse_deg", "v_dev_max_m_s",
                 "elevator_tv_deg_s", "throttle_tv_per_s", "altitude_change_m")
SPEED_FIGURES = ("v_rise_s", "v_settle_s", "v_overshoot_pct", "v_sse_m_s", "theta_dev_max_deg",
                 "elevator_tv_deg_s", "throttle_tv_per_s", "altitude_change_m")


def segments_of(results: Sequence[LongResult], kind: str) -> list[tuple[LongResult, int, SegmentMetrics]]:
    """(result, segment index, figures) of every segment of ``kind`` (pitch: the pitch
    goal steps and the airspeed goal does not; airspeed: the reverse; both)."""
    return [(r, i, s) for r in results for i, s in enumerate(r.segments) if s.kind == kind]


def worst(segs: Sequence[tuple[LongResult, int, SegmentMetrics]], figures: Sequence[str]) -> dict[str, Any]:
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


def summarise_long(results: Sequence[LongResult]) -> dict[str, Any]:
    """Worst-case figures over the pitch, airspeed and combined segments."""
    rs = list(results)
    if not rs:
        raise ValueError("expected at least one longitudinal result to summarise, got none")
    out: dict[str, Any] = {"controller": rs[0].controller, "scenario": rs[0].scenario, "cases": len(rs)}
    for kind, figs in (("pitch", PITCH_FIGURES), ("airspeed", SPEED_FIGURES),
                       ("both", PITCH_FIGURES[:4] + SPEED_FIGURES[:4] + SPEED_FIGURES[5:])):
        segs = segments_of(rs, kind)
        if segs:
            out[kind] = {"segments": len(segs), "worst": worst(segs, figs)}
    return out
