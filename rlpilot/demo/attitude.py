"""``rlpilot demo`` for a model whose steps are attitudes (the evaluation layer's
``DEMO_ATTITUDE``: the 6-DOF model, ``rlpilot demo --model 6dof``).

``--steps`` is a list of ``ROLL:PITCH`` pairs [deg] (a pitch ``trim``: the model's level-trim
pitch at the step's airspeed, ``demo_trim_pitch_deg``), ``--speeds`` the airspeed of each step.
The ground station sends each step with the ``set-attitude`` code path (SET_ATTITUDE_TARGET,
waiting for the confirming ATTITUDE_TARGET) and, where the airspeed changes, ``set-speed``
(DO_CHANGE_SPEED), holding each for ``--hold-s`` simulated seconds. The flown trace (the
simulator's, with the autopilot's goals joined on its frames) goes to the model's
``demo_report`` (the figures against its bar) and ``demo_plot``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rlpilot.demo.flight import Pacer, parse_speeds
from rlpilot.errors import CliError


@dataclass(frozen=True)
class Target:
    roll_deg: float
    pitch_deg: float
    airspeed_m_s: float

    def label(self) -> str:
        return f"roll {self.roll_deg:+g}, pitch {self.pitch_deg:+.2f} deg, {self.airspeed_m_s:g} m/s"


def parse_plan(steps_text: str, speeds_text: str | None, ev: Any) -> list[Target]:
    """The targets of ``--steps ROLL:PITCH,...`` and ``--speeds M_S,...`` (CliError, one line);
    without ``--speeds``: the model's (its own steps), else its first airspeed for every step."""
    pairs = [s.strip() for s in steps_text.split(",") if s.strip()]
    if speeds_text is None:
        first = ev.DEMO_SPEEDS.split(",")[0]
        speeds_text = ev.DEMO_SPEEDS if steps_text == ev.DEMO_STEPS else ",".join([first] * len(pairs))
    speeds = parse_speeds(speeds_text, len(pairs))
    out = []
    for pair, v in zip(pairs, speeds):
        roll, _, pitch = pair.partition(":")
        try:
            r = float(roll)
            p = ev.demo_trim_pitch_deg(v) if pitch.strip() == "trim" else float(pitch)
        except ValueError:
            r = p = math.nan
        if not (math.isfinite(r) and math.isfinite(p)):
            raise CliError(f"expected --steps as comma-separated ROLL:PITCH degrees (PITCH a number or trim), "
                           f"got {pair!r} in {steps_text!r}")
        out.append(Target(r, p, v))
    if not out:
        raise CliError(f"expected at least one ROLL:PITCH step in --steps, got {steps_text!r}")
    return out


def fly_plan(gs, plan: list[Target], hold_s: float, ap, sim, out: Path, rec=None) -> None:
    """Command each target when the simulated time says the previous one was held long enough
    (heartbeats at 1 Hz meanwhile); the airspeed (DO_CHANGE_SPEED) first where it changes."""
    from rlpilot.link.set_attitude import set_attitude
    from rlpilot.link.set_speed import set_speed

    pace = Pacer(gs, ap, sim, out)
    started, i, step_at = False, 0, 0.0
    while True:
        started = pace.tick() or started
        if started:
            if i < len(plan) and (i == 0 or pace.sim_t >= step_at + hold_s):
                tg = plan[i]
                step_at = pace.sim_t
                lines = []
                if i == 0 or tg.airspeed_m_s != plan[i - 1].airspeed_m_s:
                    _, line = set_speed(gs, tg.airspeed_m_s, 5.0)
                    lines.append(f"set-speed {tg.airspeed_m_s:g} m/s -> {line}")
                status, roll, pitch = set_attitude(gs, tg.roll_deg, tg.pitch_deg, 5.0)
                lines.append(f"set-attitude {tg.roll_deg:g} {tg.pitch_deg:.2f} -> {status}"
                             + ("" if status == "ok" else f" (active roll {roll:.2f} pitch {pitch:.2f} deg)"))
                for line in lines:
                    print(f"demo: t={step_at:6.2f} s  {line}", flush=True)
                    if rec is not None:
                        rec.log_event(step_at, line, "info" if status == "ok" else "warning")
                if status == "refused":
                    raise CliError(f"the autopilot refused the target {tg.label()}")
                i += 1
            elif i >= len(plan) and pace.sim_t >= step_at + hold_s:
                return
        gs.poll(0.05)


def join_on_frames(sim: dict, ap: dict) -> dict[str, np.ndarray]:
    """The autopilot's trace columns on the simulator's frames (its last row per frame time)."""
    t = np.round(np.asarray(sim["t_s"]) * 1000).astype(np.int64)
    ta = np.round(np.asarray(ap["t_s"]) * 1000).astype(np.int64)
    order = np.argsort(ta, kind="stable")
    ta_sorted = ta[order]
    idx = np.searchsorted(ta_sorted, t, side="right") - 1
    if (idx < 0).any() or not np.array_equal(ta_sorted[np.clip(idx, 0, None)], t):
        missing = int(np.sum((idx < 0) | (ta_sorted[np.clip(idx, 0, None)] != t)))
        raise ValueError(f"expected an autopilot trace row for every simulator frame, got {missing} missing")
    return {k: np.asarray(v)[order][idx] for k, v in ap.items() if np.ndim(v) == 1 and len(v) == len(ta)}


def report(out: Path, ev: Any, what: str, png: Path, title: str, rec=None) -> bool:
    """Print the model's figures of the flown trace, write its figure; True where the bar is met."""
    from rlpilot.link.trace import read_trace

    sim = read_trace(out / "sitl.npz")
    ap = join_on_frames(sim, read_trace(out / "autopilot.npz"))
    text, ok, rows = ev.demo_report(sim, ap)
    t = np.asarray(sim["t_s"])
    print(f"\nattitude steps over MAVLink ({what}; {t[-1] + 0.02:.1f} s simulated, {len(t)} frames):")
    print(text)
    png.parent.mkdir(parents=True, exist_ok=True)
    ev.demo_plot(sim, ap, png, title)
    print(f"wrote {png} (traces and logs in {out}/)")
    if rec is not None:
        rec.log_figures(rows, title=f"Attitude steps over MAVLink: {what} (bar {'met' if ok else 'NOT met'})")
    return ok
