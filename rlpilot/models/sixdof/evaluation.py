"""Six degrees of freedom, the evaluation layer (the rollout's and ``rlpilot eval``'s names of
rlpilot/models/pitch/evaluation.py; the demo's: demo.py): ``rlpilot eval --model 6dof
[--aircraft jsbsim:NAME] --compare pid lqr``.

One frame (the engine's, rlpilot/evaluate/runner.py)::

    measured φ, θ, p, q, r, α, β, V (JSBSim's; θ and q + sensor noise where a case has it)
    (aileron, elevator, throttle, rudder) = controller.command(state, (φ_goal, θ_goal, V_goal))
    plant.step(...)                       # rlpilot's four actuators, then JSBSim at 300 Hz

The plant is the learning layer's (:class:`rlpilot.models.sixdof.episode.AttitudePlant`: the
case's variation, trimmed start, lag and turbulence); a Bøhn case is the protocol's episode
as its env draws it (bohn.py). Once the aircraft leaves the task's envelope (learning.py,
"Episode End") the flight stops there and the case counts as ended. Controllers: ``pid``
(the ArduPlane-style cascade, pid.py) and ``lqr`` (lqr.py), each designed for the aircraft.
The scenarios: scenarios.py; the figures: figures.py.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rlpilot.evaluate.report import cell as _f
from rlpilot.evaluate.report import finish_traces_figure, traces_figure
from rlpilot.evaluate.runner import Flight, check_controller
from rlpilot.models.sixdof import bohn
from rlpilot.models.sixdof.figures import (CHANNELS, COMMANDS, DEG, Result, Trace, bohn_figures, step_figures,
                                           summarise)
from rlpilot.models.sixdof.aircraft import Aircraft, v_range_of
from rlpilot.models.sixdof.demo import (DEMO_ATTITUDE, DEMO_BAR, DEMO_FALLBACK, DEMO_HOLD_S, DEMO_PNG,
                                        DEMO_POLICY, DEMO_RRD, DEMO_SPEEDS, DEMO_STEPS, demo_plot, demo_report,
                                        demo_tables, demo_trim_pitch_deg)
from rlpilot.models.sixdof.learning import READ_KEYS, outside
from rlpilot.models.sixdof.scenarios import ALL, SCENARIOS, get_scenario
from rlpilot.rl.task import RAD
from rlpilot.tables import render

NAME = "6dof"
CONTROLLERS = ("pid", "lqr")
DEFAULT_CONTROLLER = "lqr"
UNKNOWN_CONTROLLER = "expected a 6dof controller in {names} or a 6-DOF policy file path, got {spec!r}"
PLOT_PREFIX = "6dof_"
DETAIL = "cases_detail"  # the JSON's per-case records
KEEP_TRACES = False
plot_compare = None  # the comparison is a table
log_rerun = None  # Rerun logs the pure-pitch model only


def monte_carlo(args: Any, aircraft: Any) -> int:
    """``rlpilot eval --model 6dof --monte-carlo N`` / ``--monte-carlo-case I`` (montecarlo.py)."""
    from rlpilot.models.sixdof.montecarlo import main_mc

    return main_mc(args, aircraft)


def monte_carlo_markdown(doc: dict) -> str:
    """A 6-DOF ``--monte-carlo`` JSON's tables in markdown (docs/montecarlo.md)."""
    from rlpilot.evaluate.mc_report import markdown
    from rlpilot.models.sixdof.montecarlo import FIGURE_SET

    return markdown(doc, FIGURE_SET)

__all__ = ["ALL", "SCENARIOS", "get_scenario", "summarise", "load_aircraft", "resolve_controller", "start", "results",
           "DEMO_ATTITUDE", "DEMO_BAR", "DEMO_FALLBACK", "DEMO_HOLD_S", "DEMO_PNG", "DEMO_POLICY", "DEMO_RRD",
           "DEMO_SPEEDS", "DEMO_STEPS", "demo_plot", "demo_report", "demo_tables", "demo_trim_pitch_deg"]


def load_aircraft(text: str | None) -> Aircraft:
    """``--aircraft``: ``seed`` or ``jsbsim:NAME`` (None: the seed), or an rlpilot aircraft
    file (the seed aircraft with it)."""
    from rlpilot.models.sixdof.aircraft import aircraft_for
    from rlpilot.sim.aircraft import load_config
    from rlpilot.sim.sixdof.fdm import SEED, is_jsbsim

    if text is None or text == SEED or is_jsbsim(text):
        return aircraft_for(None, text)
    return aircraft_for(None, load_config(text))


def _aircraft(cfg: Any) -> Aircraft:
    return cfg if isinstance(cfg, Aircraft) else load_aircraft(None) if cfg is None else Aircraft("seed", cfg)


def scenario_error(name: str, owner: str) -> str:
    return f"expected a 6dof scenario in {', '.join(SCENARIOS)} or all, got {name!r}"


def resolve_controller(controller: Any, cfg: Any = None) -> Any:
    """A controller object, or ``pid``/``lqr`` designed for the aircraft ``cfg``."""
    if not isinstance(controller, (str, Path)):
        return check_controller(controller)
    ac = _aircraft(cfg)
    name = str(controller)
    if name == "pid":
        from rlpilot.models.sixdof.pid import CascadedPid, gains_for

        return CascadedPid(gains_for(ac.name), ac.cfg.timing.dt_s)
    if name == "lqr":
        return _lqr(ac)
    from rlpilot.evaluate.runner import is_path

    if is_path(name) or Path(name).is_file():
        from rlpilot.models.sixdof.policy import load

        return load(name)
    raise ValueError(UNKNOWN_CONTROLLER.format(names=", ".join(CONTROLLERS), spec=name))


def _lqr(ac: Aircraft) -> Any:
    from rlpilot.models.sixdof.lqr import SixDofLqr, actuator_taus, design
    from rlpilot.sim.sixdof.plant import SixDofPlant

    return SixDofLqr(design(ac.name, v_range_of(ac.name, ac.cfg), ac.cfg), ac.cfg.timing.dt_s,
                     actuator_taus(SixDofPlant(ac.name, ac.cfg)))


@lru_cache(maxsize=32)
def _level_theta(name: str, v: float) -> float:
    """The nominal aircraft's level-trim pitch at ``v`` (an airspeed step's pitch goal)."""
    from rlpilot.models.sixdof.episode import AttitudePlant
    from rlpilot.sim.aircraft import default_config

    return AttitudePlant(name, default_config()).plant.reset(v).theta_rad


@lru_cache(maxsize=8)
def _bohn_env(name: str, level: str) -> Any:
    return bohn.make_env(name, level)


def _step_start(case: Any, ac: Aircraft) -> tuple[Any, tuple[float, float, float], dict]:
    from rlpilot.models.sixdof.episode import AttitudePlant

    lo, hi = v_range_of(ac.name, ac.cfg)
    v0 = 0.5 * (lo + hi)
    ap = AttitudePlant(ac.name, ac.cfg)
    ap.configure(**case.scales)
    plant = ap.start({"v0": v0, "phi0": case.phi0_deg * RAD, "theta0": 0.0, "turbulence": case.turbulence,
                      "turb_seed": case.seed + 1}, v0)
    th0 = plant.trim.theta_rad
    if case.kind == "airspeed":
        th_goal = _level_theta(ac.name, v0 + case.dv_m_s)
    else:
        th_goal = th0 + case.dtheta_deg * RAD
    alpha = (ac.envelope.alpha_max_deg if ac.name == "seed" else 16.0) * RAD
    limits = {"roll_limit": 90 * RAD, "pitch_limit": 45 * RAD, "alpha_limit": alpha, "v_range": (lo, hi)}
    return plant, (case.phi_goal_deg * RAD, th_goal, v0 + case.dv_m_s), limits


def _bohn_start(case: Any, ac: Aircraft) -> tuple[Any, tuple[float, float, float], dict]:
    env = _bohn_env(ac.name, case.turbulence)
    env.reset(seed=case.seed)
    limits = {"roll_limit": env.roll_limit, "pitch_limit": env.env_limit, "alpha_limit": env.alpha_limit,
              "v_range": env.v_range}
    return env.plant.plant, (env.phi_goal, env.goal, env.v_goal), limits


def start(controller: Any, case: Any, cfg: Any, duration_s: float | None, gust_rng: Any) -> Flight:
    """The case on its plant (module docstring); JSBSim's turbulence is seeded by the case."""
    ac = _aircraft(cfg)
    plant, goals, lim = (_bohn_start if case.kind == "bohn" else _step_start)(case, ac)
    if hasattr(controller, "reset"):
        try:
            controller.reset(plant.positions)
        except TypeError:
            controller.reset()
    h0 = plant.altitude_m
    frames = round((duration_s or 10.0) / plant.dt)
    if case.kind == "bohn":
        frames = bohn.MAX_STEPS
    state = {"ended": None, "k": 0}
    read_keys = ("theta", "q", *(k for k in READ_KEYS if k not in ("theta", "q")))  # the runner reads θ, q first

    def read():
        return tuple(plant.read(k) for k in read_keys)

    def frame(k, th, q, x):
        s = dict(zip(read_keys, x))
        s["theta"], s["q"] = th, q
        s["positions"], s["h0"] = plant.positions, h0  # what a policy's observation also reads
        state["k"] = k
        c = controller.command(s, goals)
        return c, (*c, *goals)

    def advance(c):
        if state["ended"] is not None:
            return
        plant.step(*c)
        s = {k: plant.read(k) for k in ("phi", "theta", "alpha", "airspeed_m_s", "altitude_m")}
        if outside(s, h0, lim["roll_limit"], lim["pitch_limit"], lim["alpha_limit"], lim["v_range"]):
            state["ended"] = state["k"]

    def finish(t, states, logs):
        cols = dict(zip(read_keys, states))
        return Trace(t, cols["phi"], cols["theta"], cols["airspeed_m_s"], cols["beta"], cols["altitude_m"],
                     np.column_stack(logs[:4]), np.column_stack(logs[4:7]), state["ended"])

    return Flight(frames, plant.dt, read, frame, advance, finish)


def results(name: str, sc: Any, traces: list, keep_traces: bool = True, cfg: Any = None) -> list[Result]:
    out = []
    for case, tr in zip(sc.cases, traces):
        figs = bohn_figures(tr) if case.kind == "bohn" else step_figures(tr, float(tr.t_s[1] - tr.t_s[0]))
        out.append(Result(name, sc.name, case, figs, tr if keep_traces else None))
    return out


STEP_COLUMNS = ("roll settle s", "roll overshoot %", "pitch settle s", "pitch overshoot %", "airspeed settle s",
                "airspeed overshoot %", "pitch dev max", "roll dev max", "beta max deg", "aileron tv",
                "elevator tv", "throttle tv", "rudder tv")
BOHN_COLUMNS = ("success %", "attitude success %", "ended by the env", "failed at a throttle stop",
                "roll settling s", "pitch settling s", "airspeed settling s", "pitch overshoot %", "control variation")


def format_results(results: Sequence[Result], summary: dict) -> str:
    r0 = results[0]
    out = [f"{r0.controller} - 6dof {r0.scenario} ({len(results)} cases)"]
    if r0.case.kind == "bohn":
        rows = [[lvl] + [_f(row.get(c), "{:.3g}") for c in BOHN_COLUMNS] for lvl, row in summary["levels"].items()]
        out.append(render(["turbulence"] + list(BOHN_COLUMNS), rows))
        return "\n".join(out)
    rows = [[r.case.label + (" ENDED" if r.figures.get("ended") else "")]
            + [_f(r.figures.get(c), "{:.3g}") for c in STEP_COLUMNS] for r in results]
    out.append(render(["case"] + list(STEP_COLUMNS), rows))
    return "\n".join(out)


def report(results: Sequence[Result], summary: dict, scenario: str, label: str, cfg: Any):
    """(text lines, JSON entries): the cases' table (no bar: part 2 sets it from these)."""
    return [format_results(results, summary), ""], []


def compare_text(summaries: Sequence[dict[str, Any]], scenario: str) -> str:
    names = [s["controller"] for s in summaries]
    rows = []
    if "levels" in summaries[0]:
        for lvl in summaries[0]["levels"]:
            for c in BOHN_COLUMNS:
                rows.append([f"{lvl}: {c}"] + [_f(s["levels"][lvl].get(c), "{:.4g}") for s in summaries])
    else:
        kinds = [k for k in summaries[0] if isinstance(summaries[0][k], dict) and "worst" in summaries[0][k]]
        for kind in kinds:
            for f in summaries[0][kind]["worst"]:
                rows.append([f"{kind}: {f}"] + [_f(s.get(kind, {}).get("worst", {}).get(f), "{:.4g}")
                                                for s in summaries])
    head = f"comparison - 6dof {summaries[0]['scenario']} ({'per level' if 'levels' in summaries[0] else 'worst case'})"
    return head + "\n" + render(["figure"] + names, rows, align="left")


def plot_results(results: Sequence[Result], path: str | Path) -> Path:
    """Roll, pitch, airspeed and the four commands against time, one line per case."""
    rs, fig, axes = traces_figure(results, 4, 11)
    for r in rs:
        tr = r.trace
        for j, (y, k) in enumerate(((tr.phi_rad, DEG), (tr.theta_rad, DEG), (tr.airspeed_m_s, 1.0))):
            line = axes[j].plot(tr.t_s, y * k, lw=1.0)[0]
            axes[j].plot(tr.t_s[:-1], tr.goals[:, j] * k, ls="--", lw=0.7, color=line.get_color())
        axes[3].plot(tr.t_s[:-1], tr.commands, lw=0.6)
    return finish_traces_figure(fig, axes, ("φ [deg]", "θ [deg]", "V [m/s]", "commands (norm): " + ", ".join(COMMANDS)), f"{rs[0].controller} - 6dof {rs[0].scenario}", path)


# -- training's ranking of candidate weights (rlpilot/rl/evaluation.py; the bar: bar.py) ---------

OFF_NOMINAL_WITHIN = True  # the ranking's record: "N of M" off-nominal cases within
distribution_penalty = None  # no ranking on a Monte-Carlo sample (JSBSim: seconds a plant)


def prefly(pols: dict[str, Any], scenario: str, cfg: Any) -> dict[str, Any]:
    return {}  # no batch: JSBSim flies one aircraft per FGFDMExec


def policy_controller(pol: Any) -> Any:
    from rlpilot.models.sixdof.policy import SixDofPolicyController

    return SixDofPolicyController(pol)


def rank(pol: Any, scenario: str, cfg: Any, flown: Any = None):
    """(summary: the worst figures, bar check, score) of one candidate on ``scenario``."""
    from rlpilot.evaluate.runner import jsonable, run_scenario
    from rlpilot.models.sixdof import bar

    res = run_scenario(policy_controller(pol), scenario, _aircraft(cfg), keep_traces=False, model=NAME)
    s = summarise(res)
    c = bar.check(s)
    return {"worst": jsonable(bar.worst_flat(s))}, jsonable(c), bar.score(c)


def off_nominal_penalty(results: Any) -> float:
    from rlpilot.models.sixdof import bar

    return bar.off_nominal_penalty(results)


def off_nominal_failures(results: Any) -> int:
    from rlpilot.models.sixdof import bar

    return bar.off_nominal_failures(results)


def flights(args: Any, specs: list[str], ctls: list, cfg: Any):
    names = [n if n in CONTROLLERS else Path(n).stem for n in specs]
    ac = _aircraft(cfg)
    return [(n, ac, None) for n in names], {"model": NAME, "aircraft": ac.name, "controllers": names,
                                            "channels": list(CHANNELS)}
