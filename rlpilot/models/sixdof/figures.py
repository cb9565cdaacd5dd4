"""The 6-DOF model's evaluation figures: one flight's trace, the figures of a step case and
of a Bøhn episode, and a scenario's summary.

**A step case** (scenarios.py), for each of roll, pitch and airspeed with error e = goal − y
(roll wrapped to ±180°):

- a stepped channel (|step| above :data:`STEP_FLOORS`): ``rise s`` (10 → 90 % of the step),
  ``settle s`` (the time after which |e| stays within :data:`SETTLE_BANDS` to the end; None
  if it ends outside), ``overshoot %`` (the largest excursion past the goal over the step) and
  ``sse`` (mean |e| over the last second; deg or m/s);
- a channel held: ``dev max`` (its largest |e|, the coupling);
- ``beta max deg`` (coordination), ``dh m`` (altitude change), ``tv`` per command (aileron,
  elevator, throttle, rudder: Σ|Δu| / T, norm/s) and ``ended`` (the aircraft left the
  envelope: the task's terminal conditions, learning.py).

**A Bøhn episode**: :func:`rlpilot.models.sixdof.bohn.score` (success, attitude success,
settling, overshoot, control variation); the summary is the protocol's row per turbulence
level (``bohn.evaluate``'s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from rlpilot.models.sixdof import bohn

DEG = 180.0 / math.pi
CHANNELS = ("roll", "pitch", "airspeed")
COMMANDS = ("aileron", "elevator", "throttle", "rudder")
UNITS = {"roll": DEG, "pitch": DEG, "airspeed": 1.0}
STEP_FLOORS = (1.0 / DEG, 0.5 / DEG, 0.5)
SETTLE_BANDS = (1.0 / DEG, 0.5 / DEG, 0.5)  # roll, pitch [rad], airspeed [m/s]


@dataclass
class Trace:
    """One flight: time [s] (N+1), roll, pitch, airspeed, β, altitude (N+1), the commands
    (N×4) and the goals (N×3: φ, θ, V), and the frame the envelope was left at (None)."""

    t_s: np.ndarray
    phi_rad: np.ndarray
    theta_rad: np.ndarray
    airspeed_m_s: np.ndarray
    beta_rad: np.ndarray
    h_m: np.ndarray
    commands: np.ndarray
    goals: np.ndarray
    ended_at: int | None

    def errors(self) -> np.ndarray:
        """(N+1)×3 goal − value (the last frame against the last goal; roll wrapped)."""
        g = np.vstack([self.goals, self.goals[-1:]])
        e = g - np.column_stack([self.phi_rad, self.theta_rad, self.airspeed_m_s])
        e[:, 0] = (e[:, 0] + math.pi) % (2 * math.pi) - math.pi
        return e


@dataclass
class Result:
    controller: str
    scenario: str
    case: Any
    figures: dict
    trace: Trace | None

    def to_dict(self) -> dict:
        return {"case": self.case.to_dict(), **self.figures}


def step_figures(tr: Trace, dt: float) -> dict[str, Any]:
    """The figures of one step case (module docstring)."""
    n = tr.commands.shape[0] if tr.ended_at is None else tr.ended_at
    e = tr.errors()[: n + 1]
    out: dict[str, Any] = {"ended": tr.ended_at is not None}
    last = max(1, round(1.0 / dt))
    for j, ch in enumerate(CHANNELS):
        k = UNITS[ch]
        step = float(e[0, j])
        if abs(step) > STEP_FLOORS[j]:
            frac = 1.0 - e[:, j] / step  # 0 at the start, 1 at the goal
            r10, r90 = np.flatnonzero(frac >= 0.1), np.flatnonzero(frac >= 0.9)
            out[f"{ch} rise s"] = float((r90[0] - r10[0]) * dt) if r10.size and r90.size else None
            outside = np.flatnonzero(np.abs(e[:, j]) > SETTLE_BANDS[j])
            inside_end = abs(e[-1, j]) <= SETTLE_BANDS[j]
            out[f"{ch} settle s"] = (float((outside[-1] + 1) * dt) if outside.size else 0.0) if inside_end else None
            out[f"{ch} overshoot %"] = float(max(0.0, np.max(-e[:, j] * np.sign(step))) / abs(step) * 100)
            out[f"{ch} sse"] = float(np.mean(np.abs(e[-last:, j])) * k)
        else:
            out[f"{ch} dev max"] = float(np.max(np.abs(e[:, j])) * k)
    out["beta max deg"] = float(np.max(np.abs(tr.beta_rad[: n + 1])) * DEG)
    out["dh m"] = float(tr.h_m[n] - tr.h_m[0])
    t_end = max(n, 1) * dt
    for i, c in enumerate(COMMANDS):
        out[f"{c} tv"] = float(np.sum(np.abs(np.diff(tr.commands[:n, i]))) / t_end) if n > 1 else 0.0
    return out


def bohn_figures(tr: Trace) -> dict[str, Any]:
    """The protocol's score of one episode (bohn.score), the throttle as flown (0..1)."""
    n = tr.commands.shape[0] if tr.ended_at is None else tr.ended_at + 1
    sc = bohn.score({"err": tr.errors()[:n], "cmd": tr.commands[:n, :3], "ended": tr.ended_at is not None})
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in sc.items()}


def _worst(values: list, key: str) -> Any:
    """The largest value; for a settling time None (never settled) where any case is None."""
    vals = [v for v in values if v is not None]
    if not vals or (key.endswith("settle s") and len(vals) < len(values)):
        return None
    return max(vals)


def summarise(results: Sequence[Result]) -> dict[str, Any]:
    """Step scenarios: the worst of each figure per step kind (None where a case never
    settles); ``bohn``: the protocol's row per turbulence level."""
    rs = list(results)
    if not rs:
        raise ValueError("expected at least one 6dof result to summarise, got none")
    out: dict[str, Any] = {"controller": rs[0].controller, "scenario": rs[0].scenario, "cases": len(rs),
                           "ended": sum(bool(r.figures.get("ended")) for r in rs)}
    if rs[0].case.kind == "bohn":
        for lvl in dict.fromkeys(r.case.turbulence for r in rs):
            out.setdefault("levels", {})[lvl] = bohn_row([r.figures for r in rs if r.case.turbulence == lvl])
        return out
    for kind in dict.fromkeys(r.case.kind for r in rs):
        group = [r.figures for r in rs if r.case.kind == kind]
        keys = dict.fromkeys(k for f in group for k in f if k != "ended")
        worst = {k: _worst([f[k] for f in group if k in f], k) for k in keys}
        out[kind] = {"cases": len(group), "worst": worst}
    return out


def bohn_row(scores: list[dict]) -> dict[str, Any]:
    """The protocol's figures over one level's episodes (``bohn.evaluate``'s row)."""
    n = len(scores)
    ok = [s for s in scores if s["success"]]
    row = {"episodes": n, "success %": 100.0 * len(ok) / n,
           "attitude success %": 100.0 * sum(bool(s["success_attitude"]) for s in scores) / n,
           "ended by the env": sum(bool(s["ended"]) for s in scores),
           "failed at a throttle stop": sum(not s["success"] and not s["ended"] and s["throttle_stop"] for s in scores)}
    for m in bohn.METRICS:
        vals = [s[m] for s in ok if s.get(m) is not None]
        row[m] = float(np.mean(vals)) if vals else None
    return row
