"""Longitudinal flight, the evaluation layer (the names every model's layer provides are
listed in rlpilot/models/pitch/evaluation.py): the scenarios (``scenarios.py``), a flight in
segments and its figures (``segments.py``), the acceptance and the policy bar (``bar.py``),
the tables and the figure, training's ranking and the demo's airspeed table.

One frame (the engine's, rlpilot/evaluate/runner.py, with two commands)::

    measured θ, q (truth + sensor noise), V, α (truth)
    (δe, throttle) = FlightComputer.step(Measurement(...))   # controller + both limits (LongLimits)
    plant.step(δe, throttle)                                          # servo, engine, RK4, gusts

The plant is the scalar :class:`~rlpilot.sim.longitudinal.LongPlant`, started in trimmed
level flight at the case's airspeed on the plant being flown; the flight computer's previous
commands start at the nominal model's trim (what the autopilot knows). A pitch goal ``None``
holds the pitch the aircraft has when the case starts.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rlpilot.evaluate import runner
from rlpilot.evaluate.metrics import DEG
from rlpilot.evaluate.report import cell as _f
from rlpilot.evaluate.report import finish_traces_figure, traces_figure
from rlpilot.evaluate.runner import Flight, check_controller, jsonable
from rlpilot.models.longitudinal import bar
from rlpilot.models.longitudinal.scenarios import ALL, SCENARIOS, get_scenario
from rlpilot.models.longitudinal.segments import Result, Trace, segments_of, summarise, trace_segments
from rlpilot.tables import render

NAME = "longitudinal"
CONTROLLERS = ("pid", "lqr")
DEFAULT_CONTROLLER = "lqr"
UNKNOWN_CONTROLLER = "expected a longitudinal controller in {names}, got {spec!r} (or a policy file path)"
PLOT_PREFIX = "long_"
DETAIL = "cases_detail"  # the JSON's per-case records
KEEP_TRACES = True  # the policy bar counts envelope exits on the traces
# ALL, SCENARIOS, get_scenario (scenarios.py) and summarise (segments.py): layer names too


def monte_carlo(args, cfg) -> int:
    """``rlpilot eval --model longitudinal --monte-carlo N`` / ``--monte-carlo-case I`` (montecarlo.py)."""
    from rlpilot.models.longitudinal.montecarlo import main_mc

    return main_mc(args, cfg)


def monte_carlo_markdown(doc: dict) -> str:
    """A longitudinal ``--monte-carlo`` JSON's tables in markdown (docs/montecarlo.md)."""
    from rlpilot.evaluate.mc_report import markdown
    from rlpilot.models.longitudinal.montecarlo import FIGURE_SET

    return markdown(doc, FIGURE_SET)


def scenario_error(name: str, owner: str) -> str:
    return f"expected a longitudinal scenario in {', '.join(SCENARIOS)} or all, got {name!r}"


def resolve_controller(controller, cfg=None):
    """A controller object, or one built by name (``pid``, ``lqr``) or from a policy file."""
    if not isinstance(controller, (str, Path)):
        return check_controller(controller, "LongController")
    if str(controller) in CONTROLLERS:
        from rlpilot.autopilot.classical import make_long_controller

        return make_long_controller(str(controller), cfg)
    from rlpilot.autopilot.policy_file import LongPolicyController, load_long_policy

    return LongPolicyController(load_long_policy(controller), cfg)


def start(controller, case, cfg, duration_s, gust_rng) -> Flight:
    """The case behind the aircraft's elevator and throttle limits (``duration_s``: the
    case's own, its segments)."""
    from rlpilot.autopilot.controllers import FlightComputer, Measurement
    from rlpilot.autopilot.limits import ElevatorLimits, LongLimits, ThrottleLimits
    from rlpilot.autopilot.trim_table import trim_table
    from rlpilot.sim.longitudinal import LongPlant

    plant = LongPlant(cfg, aero_scale=case.aero_scale, mass_scale=case.mass_scale,
                      thrust_scale=case.thrust_scale, lag_s=case.lag_s, gust=case.gust, rng=gust_rng)
    plant.reset(case.v0_m_s, 0.0)
    theta_hold = float(plant.theta)
    fc = FlightComputer(controller, LongLimits(ElevatorLimits.from_config(cfg), ThrottleLimits.from_config(cfg)))
    de0, thr0, _ = trim_table(cfg).at(case.v0_m_s, theta_hold)
    fc.reset((float(de0), float(thr0)))
    per = int(round(case.segment_s / plant.dt))
    goals = [(theta_hold if g is None else math.radians(g), v) for g, v in case.segments]
    fc_step = fc.step

    def read():
        return (float(plant.theta), float(plant.q), float(plant.airspeed_m_s), float(plant.alpha_rad),
                float(plant.h), float(plant.elevator), float(plant.throttle))

    def frame(k, th, q, x):
        th_goal, v_goal = goals[k // per]
        de, thr = fc_step(Measurement(th, q, th_goal, x[2], x[3], v_goal))
        return (de, thr), (de, thr, th_goal, v_goal)

    def finish(t, states, logs):
        return Trace(t, *states, *logs, tuple(range(0, len(t) - 1, per)))

    return Flight(per * len(case.segments), plant.dt, read, frame, lambda c: plant.step(c[0], c[1]), finish)


def results(name: str, sc, traces, keep_traces: bool = True, cfg=None) -> list[Result]:
    return [Result(name, sc.name, case, trace_segments(tr, case, cfg), tr if keep_traces else None)
            for case, tr in zip(sc.cases, traces)]


def format_results(results: Sequence[Result]) -> str:
    """One table of pitch-step segments and one of airspeed-step segments (others: combined)."""
    s0 = results[0]
    out = [f"{s0.controller} - {s0.scenario} ({len(results)} cases)"]
    rows = [[r.case.label, _f(s.theta_step_deg, "{:+.2f}"), _f(s.theta_rise_s, "{:.3f}"), _f(s.theta_settle_s, "{:.3f}"),
             _f(s.theta_overshoot_pct, "{:.2f}"), _f(s.theta_sse_deg, "{:.4f}"), _f(s.v_dev_max_m_s, "{:.3f}"),
             _f(s.elevator_tv_deg_s, "{:.2f}"), _f(s.throttle_tv_per_s, "{:.3f}"), _f(s.altitude_change_m, "{:+.1f}")]
            for r, _, s in segments_of(results, "pitch")]
    if rows:
        out.append(render(["pitch step", "step deg", "rise s", "settle s", "OS %", "SSE deg", "|dV|max m/s",
                           "TV deg/s", "thr TV 1/s", "dh m"], rows))
    rows = []
    for kind in ("airspeed", "both"):
        for r, i, s in segments_of(results, kind):
            bound = s.speed_bound_s
            rows.append([f"{r.case.label} #{i + 1}", _f(s.v_step_m_s, "{:+.1f}"), _f(s.theta_step_deg, "{:+.2f}"),
                         _f(s.v_rise_s, "{:.2f}"), _f(s.v_settle_s, "{:.2f}"), _f(bound, "{:.2f}"),
                         _f(s.v_settle_s / bound if bound and s.v_settle_s is not None else None, "{:.3f}"),
                         _f(s.v_overshoot_pct, "{:.2f}"), _f(s.v_sse_m_s, "{:.3f}"),
                         _f(s.theta_dev_max_deg, "{:.3f}"), _f(s.theta_settle_s if kind == "both" else None, "{:.3f}"),
                         _f(s.elevator_tv_deg_s, "{:.2f}"), _f(s.throttle_tv_per_s, "{:.3f}"),
                         _f(s.altitude_change_m, "{:+.1f}")])
    if rows:
        out.append(render(["airspeed step", "dV m/s", "dtheta deg", "rise s", "settle s", "bound s", "settle/bound",
                           "OS %", "SSE m/s", "|dtheta|max deg", "theta settle s", "TV deg/s", "thr TV 1/s", "dh m"],
                          rows))
    return "\n".join(out)


def compare_text(summaries: Sequence[dict[str, Any]], scenario: str) -> str:
    names = [s["controller"] for s in summaries]
    rows = []
    for kind, label in (("pitch", "pitch steps"), ("airspeed", "airspeed steps"), ("both", "both at once")):
        figs = next((s[kind]["worst"] for s in summaries if kind in s), None)
        if figs is None:
            continue
        for f in figs:
            rows.append([f"{label}: {f}"] + [_f(s.get(kind, {}).get("worst", {}).get(f), "{:.4g}") for s in summaries])
    return f"comparison - {summaries[0]['scenario']} (worst case)\n" + render(["figure"] + names, rows, align="left")


def plot_results(results: Sequence[Result], path: str | Path) -> Path:
    """θ, V, h, the elevator and the throttle against time, one line per case."""
    rs, fig, axes = traces_figure(results, 5, 12)
    for r in rs:
        tr = r.trace
        line = axes[0].plot(tr.t_s, tr.theta_rad * DEG, lw=1.0)[0]
        axes[0].plot(tr.t_s[:-1], tr.theta_goal_rad * DEG, ls="--", lw=0.7, color=line.get_color())
        for ax, y, goal in ((axes[1], tr.airspeed_m_s, tr.v_goal_m_s), (axes[2], tr.h_m, None),
                            (axes[3], tr.elevator_rad * DEG, None), (axes[4], tr.throttle, None)):
            ax.plot(tr.t_s, y, lw=1.0, color=line.get_color())
            if goal is not None:
                ax.plot(tr.t_s[:-1], goal, ls="--", lw=0.7, color=line.get_color())
    return finish_traces_figure(fig, axes, ("θ, θ_goal [deg]", "V, V_goal [m/s]", "h [m]", "δe [deg]", "throttle"), f"{rs[0].controller} - longitudinal {rs[0].scenario}", path)


plot_compare = None  # no overlay figure: the comparison is a table
log_rerun = None  # Rerun logs the pure-pitch model only


def flights(args, specs, ctls, cfg):
    names = [n if n in CONTROLLERS else Path(n).stem for n in specs]
    return [(n, cfg, None) for n in names], {"model": NAME, "controllers": names}


def report(results, summary, scenario: str, label: str, cfg):
    """(text lines, JSON entries) of one controller's results: the table, the LQR acceptance
    on ``nominal``, the policy bar of issue 12 where one applies (baselines measured too)."""
    lines, entries = [format_results(results), ""], []
    if scenario == "nominal":
        acc = bar.acceptance(results, cfg)
        entries.append((("bar", label), acc))
        lines += [acc["text"], ""]
    pbar = bar.describe(results, scenario, cfg=cfg)
    if pbar["ok"] is not None:
        entries.append((("policy_bar", scenario, label), pbar))
        lines += [pbar["text"], ""]
    return lines, entries


# -- training's ranking of candidate weights (rlpilot/rl/evaluation.py) --------------------

OFF_NOMINAL_WITHIN = True  # the ranking's record: the penalty and "N of M" cases within
off_nominal_penalty, off_nominal_failures = bar.off_nominal_penalty, bar.off_nominal_failures
#: training's fixed Monte-Carlo sample (issue 29, item 2): plants, master seed (not the reported runs' 0 and 29)
RANK_PLANTS, RANK_SEED = 100, 2902  # 100: ~2.5 s a candidate (its evaluations come every 5k steps)


def distribution_penalty(pol, cfg) -> dict[str, Any] | None:
    """A candidate over training's fixed, seeded Monte-Carlo sample (:data:`RANK_PLANTS`
    plants of seed :data:`RANK_SEED`, calm, batched: montecarlo.py): the share within the
    off-nominal bar and the p95 pitch settling and airspeed SSE; the penalty is 10 × the
    share outside the bar plus the p95s' relative excess over the bar, each capped at 1.
    None for a candidate the batch cannot fly (an observation layout without a batched twin:
    the runner would take minutes)."""
    from rlpilot.evaluate.montecarlo import sample_penalty
    from rlpilot.models.longitudinal.montecarlo import can_batch, run

    ctl = policy_controller(pol)
    if not can_batch(ctl):
        return None
    raw = run([ctl], ["policy"], RANK_PLANTS, RANK_SEED, cfg=cfg, columns=("calm",), workers=1)["raw"]["calm"]["policy"]
    b = bar.Bar()
    return sample_penalty(raw, {"theta_settle_s": b.off_settle_s, "v_sse_m_s": b.off_v_sse_m_s}, RANK_PLANTS, RANK_SEED)


def prefly(pols, scenario: str, cfg) -> dict[str, Any]:
    return {}  # no batch: each candidate by the runner


def policy_controller(pol):
    from rlpilot.autopilot.policy_file import LongPolicyController

    return LongPolicyController(pol)


def rank(pol, scenario: str, cfg, flown=None):
    """(summary: the bar's values as the worst figures, bar check, score) of one candidate."""
    c = bar.check(runner.run_scenario(policy_controller(pol), scenario, cfg, keep_traces=False, model=NAME))
    figures = {k: v for k, v in c.items() if isinstance(v, dict)}
    return ({"worst": jsonable({k: v["value"] for k, v in figures.items()})},
            jsonable({"ok": c["ok"], **figures}), bar.score(c))


# -- rlpilot demo: a pitch step at constant airspeed, back, a speed change at constant pitch, both

DEMO_STEPS, DEMO_SPEEDS, DEMO_HOLD_S = "0,3,0,0,2", "50,50,50,45,50", 12.0
DEMO_BAR = bar.Bar()
DEMO_ATTITUDE, DEMO_RRD = False, None  # pitch steps flown with set-pitch; the recording where --rerun-save says
DEMO_PNG = "demo_longitudinal.png"  # the demo's figure (each model its own file)
DEMO_POLICY = "ddpg_longitudinal.safetensors"
DEMO_FALLBACK = ("note: no longitudinal policy is shipped yet: flying the longitudinal LQR", "lqr (longitudinal)")


def demo_tables(f) -> list[tuple[str, bool]]:
    """The airspeed steps of the flight: settling into ±0.5 m/s against the physical bound
    (throttle at its limit, pitch held) and the error over the last second."""
    from rlpilot.sim.longitudinal import speed_change_time_s

    g = f.airspeed_goal_m_s
    changes = np.flatnonzero(np.abs(np.diff(g)) > 1e-9) + 1
    bounds = list(changes) + [len(f.t_s)]
    cells, all_ok = [], True
    for i, start in enumerate(changes):
        sl = slice(start, bounds[i + 1])
        v, goal = f.airspeed_m_s[sl], float(g[start])
        out = np.flatnonzero(np.abs(v - goal) > 0.5)
        settle = (out[-1] + 1) * 0.02 if out.size else 0.0
        held = float(f.theta_goal_rad[sl][-1])  # the pitch held (set with it, or before)
        try:
            bound = speed_change_time_s(None, float(f.airspeed_m_s[start]), goal, theta_rad=held)
        except ValueError:
            bound = math.nan
        n1 = min(50, v.size)
        sse = float(np.abs(v[-n1:] - goal).max())
        ok = out.size < v.size - n1 and settle <= 1.3 * bound and sse <= 0.2
        all_ok &= ok
        cells.append((f"{float(g[start - 1]):.1f} -> {goal:.1f}", f"{float(f.t_s[start]):.2f}", f"{settle:.2f}",
                      f"{bound:.2f}", f"{sse:.3f}", f"{math.degrees(held):.1f}", "ok" if ok else "MISSED"))
    table = render(("airspeed [m/s]", "at [s]", "settle [s]", "bound [s]", "sse [m/s]", "pitch [deg]", "bar"),
                   cells, align=["right"] * 6 + ["left"])
    table += ("\nairspeed bar: settle (±0.5 m/s) within 1.3 x the bound (throttle at its limit, pitch held), "
              f"error <= 0.2 m/s over the last second: {'met' if all_ok else 'NOT met'}")
    return [(table, all_ok)]
