"""Bøhn et al.'s attitude protocol (fixed-wing-gym's ``evaluate_controller.py`` rule) on the
6-DOF model, flown through ``rlpilot/Attitude-v0`` itself (:class:`rlpilot.rl.env.AircraftEnv`).

- **Episodes**: a fixed, seeded set (episode k of a level is ``reset(seed=seed0 + k)``): the
  task's random start (trimmed at V0 in the envelope, bank ±30°, pitch kicked ±5°), one
  random target per episode (no goal change): roll ±60°, pitch ±:data:`PITCH_DEG`, airspeed
  over the aircraft's envelope (the learning layer's ``v_range_of``). Their ranges are for
  the X8: roll is kept; pitch ±25° is scaled to ±10° (the X8's thrust-to-weight climbs at
  25°; a light aircraft's engine holds about a third of that); airspeed is each aircraft's
  own range. The same targets and starts at every turbulence level (the draws do not depend
  on the level); JSBSim's turbulence is seeded per episode. No mass or lag variation.
- **Steps**: PyFly's step is 0.01 s, rlpilot's 0.02 s: 100 steps (1 s) within the bands is
  :data:`SUCCESS_STEPS` = 50 of ours, the 1500-step limit (15 s) :data:`MAX_STEPS` = 750.
- **Success**: |e_φ| < 5°, |e_θ| < 5° and |e_V| < 2 m/s for SUCCESS_STEPS consecutive steps
  within MAX_STEPS (``attitude``: the first two alone). An episode the env terminates
  (envelope, stall, attitude) fails.
- **Why an episode fails**: ``ended by the env`` (terminated) and ``failed at a throttle
  stop`` (the throttle at 0 or 1 at the end: the airspeed goal out of the engine's reach at
  that pitch).
- **Metrics over the successful episodes** (of the full criterion): settling time of each
  goal (the time after which its error stays inside its band to the end of the 15 s),
  overshoot (the largest excursion past the target against the initial error, %, where the
  initial error exceeds 1° or 1 m/s) and control variation (the mean |Δu| per step of the
  aileron, elevator and throttle norms, averaged over the three and scaled to PyFly's
  0.01 s: ÷2; PyFly's commands are in radians, so the figure is indicative only).
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np

from rlpilot.models.sixdof.pid import CascadedPid, gains_for
from rlpilot.rl.task import RAD

PYFLY_STEP_S = 0.01
STEP_S = 0.02
SUCCESS_STEPS = round(100 * PYFLY_STEP_S / STEP_S)  # 50
MAX_STEPS = round(1500 * PYFLY_STEP_S / STEP_S)  # 750
BANDS = (5.0 * RAD, 5.0 * RAD, 2.0)  # roll, pitch, airspeed
PITCH_DEG = 10.0
LEVELS = ("none", "light", "moderate", "severe")
#: Bøhn et al.'s table (PyFly 0.1.2): (PPO-MLP, PID)
BOHN = {"none": {"success": (100.0, 100.0), "pitch settling s": (1.675, 1.294), "airspeed settling s": (2.308, 2.203),
                 "pitch overshoot %": (25.0, 9.0), "control variation": (0.410, 0.291)},
        "severe": {"success": (91.0, 83.0)}}  # CNN policy: 97 %


def make_env(aircraft: str, level: str) -> Any:
    from rlpilot.rl.env import AircraftEnv

    return AircraftEnv(model="6dof", aircraft=aircraft, task="default_nominal", goal_change_prob=0.0,
                       goal_range_deg=(-PITCH_DEG, PITCH_DEG), roll_range_deg=(-60.0, 60.0),
                       turbulence_levels=(level,), episode_steps=MAX_STEPS)


def pid_for(env: Any) -> CascadedPid:
    return CascadedPid(gains_for(env.aircraft_name), env.dt)


def lqr_for(env: Any) -> Any:
    from rlpilot.models.sixdof.lqr import lqr_for as make

    return make(env)


#: the protocol's controllers by name: a factory of ``env``
CONTROLLERS: dict[str, Callable[[Any], Any]] = {"pid": pid_for, "lqr": lqr_for}


def fly(env: Any, controller: Any, seed: int) -> dict[str, Any]:
    """One episode of the protocol: the errors, commands and whether the env ended it."""
    env.reset(seed=seed)
    controller.reset(env.plant.plant.positions)
    goals = (env.phi_goal, env.goal, env.v_goal)
    errs, cmds, ended = [], [], False
    for _ in range(MAX_STEPS):
        s = env.s
        errs.append(((goals[0] - s["phi"] + math.pi) % (2 * math.pi) - math.pi, goals[1] - s["theta"],
                     goals[2] - s["airspeed_m_s"]))
        a, e, t, r = controller.command(s, goals)
        cmds.append((a, e, t))
        _, _, ended, _, _ = env.step(np.array([a, e, 2.0 * t - 1.0, r], dtype=np.float32))
        if ended:
            break
    return {"err": np.array(errs), "cmd": np.array(cmds), "ended": bool(ended)}


def _streak(inside: np.ndarray) -> bool:
    run = 0
    for ok in inside:
        run = run + 1 if ok else 0
        if run >= SUCCESS_STEPS:
            return True
    return False


def score(ep: dict[str, Any]) -> dict[str, Any]:
    err, cmd = ep["err"], ep["cmd"]
    inside = np.abs(err) < np.array(BANDS)
    out = {"success": not ep["ended"] and _streak(inside.all(axis=1)),
           "success_attitude": not ep["ended"] and _streak(inside[:, :2].all(axis=1)),
           "ended": ep["ended"], "throttle_stop": bool(cmd[-1, 2] <= 1e-3 or cmd[-1, 2] >= 1 - 1e-3)}
    for j, name in enumerate(("roll", "pitch", "airspeed")):
        outside = np.flatnonzero(~inside[:, j])
        out[f"{name} settling s"] = (0.0 if outside.size == 0 else (outside[-1] + 1) * STEP_S) \
            if inside[-1, j] else math.nan
        e0 = err[0, j]
        floor = 1.0 if j == 2 else 1.0 * RAD
        out[f"{name} overshoot %"] = (max(0.0, float(np.max(-err[:, j] * np.sign(e0)))) / abs(e0) * 100
                                      if abs(e0) > floor else math.nan)
    out["control variation"] = float(np.mean(np.abs(np.diff(cmd, axis=0)))) / STEP_S if len(cmd) > 1 else 0.0
    return out


METRICS = ("roll settling s", "pitch settling s", "airspeed settling s", "roll overshoot %", "pitch overshoot %",
           "airspeed overshoot %", "control variation")


def evaluate(aircraft: str, level: str, n: int, seed0: int = 0,
             controller: Callable[[Any], Any] = pid_for) -> dict[str, Any]:
    """The protocol at one turbulence level over episodes seed0 .. seed0 + n − 1."""
    env = make_env(aircraft, level)
    ctl = controller(env)
    t0 = time.perf_counter()
    scores = [score(fly(env, ctl, seed0 + k)) for k in range(n)]
    ok = [s for s in scores if s["success"]]
    row = {"aircraft": aircraft, "turbulence": level, "episodes": n,
           "success %": 100.0 * len(ok) / n,
           "attitude success %": 100.0 * sum(s["success_attitude"] for s in scores) / n,
           "ended by the env": sum(s["ended"] for s in scores),
           "failed at a throttle stop": sum(not s["success"] and not s["ended"] and s["throttle_stop"] for s in scores),
           "seconds": time.perf_counter() - t0}
    for m in METRICS:
        vals = [s[m] for s in ok if not math.isnan(s[m])]
        row[m] = float(np.mean(vals)) if vals else math.nan
    return row


def table(rows: list[dict[str, Any]]) -> str:
    """A Markdown table of :func:`evaluate` rows, Bøhn's PID and PPO beside them."""
    cols = ("aircraft", "controller", "turbulence", "episodes", "success %", "attitude success %", "failed at a throttle stop",
            "ended by the env", "pitch settling s",
            "airspeed settling s", "roll settling s", "pitch overshoot %", "control variation")
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]

    def cell(v: Any) -> str:
        return f"{v:.3g}" if isinstance(v, float) and not math.isnan(v) else ("–" if isinstance(v, float) else str(v))

    for r in rows:
        lines.append("| " + " | ".join(cell(r.get(c, math.nan)) for c in cols) + " |")
    for lvl, vals in BOHN.items():
        for i, who in enumerate(("PPO-MLP", "PID")):
            r = {"aircraft": "Bøhn et al. (PyFly, X8)", "controller": who, "turbulence": lvl, "episodes": "–", "success %": vals["success"][i],
                 **{k: v[i] for k, v in vals.items() if k != "success"}}
            lines.append("| " + " | ".join(cell(r.get(c, math.nan)) for c in cols) + " |")
    return "\n".join(lines)
