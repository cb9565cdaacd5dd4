"""``rlpilot eval``: fly controllers through the step-response scenarios.

Examples::

    rlpilot eval --controller lqr                       # nominal table + out/lqr_nominal.png
    rlpilot eval --compare pid_seed pid lqr --scenario all
    rlpilot eval --controller policies/default.safetensors --json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rlpilot.errors import CliError

SCENARIO_CHOICES = ("nominal", "gusty", "perturbed", "turbulent", "all")
#: the longitudinal model's own scenarios (--model longitudinal; nominal, gusty, perturbed
#: and all are shared names)
LONG_ONLY_SCENARIOS = ("pitch", "airspeed", "combined")
MODELS = ("pitch", "longitudinal")
CONTROLLER_HELP = "pid (tuned), pid_seed (the thesis' MATLAB gains), lqr, or a policy file path"


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.description = (
        "Step-response evaluation: fly each controller behind the elevator limits through a "
        "scenario's steps and report rise time (10-90 %), settling time (±max(0.1°, 2 %)), "
        "overshoot, steady-state error (mean |e| over the last 1 s), elevator total variation "
        "and CAPS smoothness, per goal and worst case; writes a PNG per controller.")
    p.add_argument("--controller", "-c", metavar="NAME|PATH", default=None,
                   help=f"controller to evaluate: {CONTROLLER_HELP} (default: lqr)")
    p.add_argument("--compare", nargs="+", metavar="NAME|PATH", default=None,
                   help="evaluate several controllers and print them side by side "
                        "(with --controller, that one comes first)")
    p.add_argument("--model", choices=MODELS, default=None,
                   help="pitch: the pure-pitch thesis model; longitudinal: the 3-DOF aircraft with "
                        "elevator and throttle (controllers pid, lqr); default: the model the policy "
                        "files fly (their meta), else pitch")
    p.add_argument("--scenario", "-s", choices=SCENARIO_CHOICES + LONG_ONLY_SCENARIOS, default="nominal",
                   help="nominal: the seed's goals from trim; gusty: light turbulence + sensor "
                        "noise; perturbed: ±20%% aero and 50 ms servo lag; turbulent: moderate "
                        "turbulence (no bar); all: the four (default: nominal). With --model "
                        "longitudinal: nominal (pitch + airspeed steps, the LQR acceptance), pitch, "
                        "airspeed, combined, perturbed, gusty, all")
    p.add_argument("--servo", choices=("real", "ideal"), default=None,
                   help="the elevator servo flown: real (the aircraft's: rate limit, lag) or ideal (the "
                        "thesis': no rate limit, no lag, saturation kept); default: a policy its own "
                        "(its task's servo), pid/lqr the real one")
    p.add_argument("--aircraft", metavar="TOML", default=None,
                   help="aircraft file (default: the shipped seed aircraft)")
    p.add_argument("--out", metavar="DIR", default="out",
                   help="directory for the PNG figures (default: out/)")
    p.add_argument("--no-plot", action="store_true", help="do not write PNG figures")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (summaries, per-goal and per-case figures, "
                        "PNG paths) instead of the tables")
    from rlpilot import viz
    from rlpilot.evaluate.mc_cli import add_arguments as add_monte_carlo_arguments

    add_monte_carlo_arguments(p)  # issue 29: --monte-carlo N, --seed, --stress, --monte-carlo-case
    viz.add_rerun_arguments(p)
    p.epilog = ("With a --rerun-* flag the flights are also logged to Rerun, the controllers "
                "overlaid (eval/<controller>/theta_deg, .../tracking_error_deg, .../elevator_deg, "
                "the goal once as eval/theta_goal_deg), the cases one after the other on the "
                "sim_time timeline, each controller's per-goal table under "
                "figures/step_response/<controller>.")


def _controllers(args: argparse.Namespace) -> list[str]:
    names = ([args.controller] if args.controller else []) + list(args.compare or [])
    if not names:
        names = ["lqr"]
    seen: list[str] = []
    for n in names:
        if n not in seen:
            seen.append(n)
    return seen


def _file_models(specs: list[str]) -> dict[str, str]:
    """The model each policy file among ``specs`` flies, from its meta (a file that does not
    load is left to :func:`_build`, which says why)."""
    from rlpilot.autopilot.make import CLASSICAL
    from rlpilot.autopilot.policy_file import load_policy

    out = {}
    for spec in specs:
        if spec in CLASSICAL or not Path(spec).is_file():
            continue
        try:
            out[spec] = str(load_policy(spec).meta.get("model", "pitch"))
        except ValueError:
            continue
    return out


def resolve_model(args: argparse.Namespace) -> str:
    """``--model``, else the model the policy files fly (as ``rlpilot autopilot --policy``
    does), else pitch; a policy file of another model than ``--model``, or files of two
    models, is a one-line error."""
    models = _file_models(_controllers(args))
    if args.model is None:
        kinds = sorted(set(models.values()))
        if len(kinds) > 1:
            raise CliError("expected policy files of one model, got "
                           + ", ".join(f"{spec} ({m})" for spec, m in models.items()))
        return kinds[0] if kinds else "pitch"
    for spec, m in models.items():
        if m != args.model:
            raise CliError(f"expected a {args.model} policy file with --model {args.model}, got {spec} "
                           f"(a {m} policy: leave --model out to fly the file's model)")
    return args.model


def _build(spec: str, cfg):
    from rlpilot.autopilot.make import CLASSICAL
    from rlpilot.evaluate.runner import resolve_controller

    if spec not in CLASSICAL:
        p = Path(spec)
        looks_like_path = p.suffix in (".safetensors", ".pt") or "/" in spec or "\\" in spec
        if not looks_like_path and not p.exists():
            raise CliError(f"expected a controller in {', '.join(CLASSICAL)} or a policy file path, "
                           f"got {spec!r}")
        if not p.is_file():
            raise CliError(f"expected a policy file, got no file at {spec!r}")
    try:
        return resolve_controller(spec, cfg)
    except ValueError as exc:  # PolicyFileError and friends: one line already
        raise CliError(str(exc).splitlines()[0]) from None


def _servo_of(args: argparse.Namespace, ctl) -> str:
    """The servo ``ctl`` flies: --servo, else a policy's own, else the real one."""
    policy = getattr(ctl, "policy", None)
    return args.servo or (policy.servo if policy is not None else "real")


def _label(spec: str, servo: str, args: argparse.Namespace) -> str:
    """A controller's name in the tables; ``@ideal`` when it flies the ideal servo by default."""
    base = spec if spec in ("pid", "pid_seed", "lqr") else Path(spec).stem
    return f"{base}@ideal" if servo == "ideal" and args.servo is None else base


def _log_rerun(rec, overlay, label: str, scenario: str, results, summary: dict, t0: float,
               first: bool) -> float:
    """Log every case's trace one after the other from ``t0`` (every controller from the
    same ``t0``: overlaid); returns the next free time."""
    t = t0
    for r in results:
        tr = r.trace
        if tr is None:
            continue
        if first:
            rec.log_event(t, f"{scenario}: theta_goal {r.goal_deg:g} deg ({r.case.label})")
        overlay.log_case(label, tr.t_s + t, tr.theta_rad, tr.theta_goal_rad, tr.t_s[:-1] + t,
                         tr.command_rad)
        t += float(tr.t_s[-1]) + 1.0
    rows = [{k: v for k, v in row.items() if k in ("goal_deg", "rise_time_s", "settling_time_s",
                                                    "overshoot_pct", "sse_deg", "elevator_tv_deg_s")}
            for row in summary["per_goal"]]
    rec.log_figures(rows, title=f"Step response: {label}, {scenario}", path=overlay.figures_path(label),
                    t_s=t0)  # at the scenario's start: the table follows the time cursor
    return t



def _wrote(png, payload: dict, text: list, as_json: bool) -> None:
    """Record a written PNG in the JSON payload and, for text output, say so."""
    payload["plots"].append(str(png))
    if not as_json:
        text.append(f"wrote {png}")
        text.append("")

def main(args: argparse.Namespace) -> int:
    from rlpilot.evaluate import report
    from rlpilot.evaluate import quality  # plain arithmetic on the summaries: no SB3, no torch
    from rlpilot.evaluate.runner import run_scenario, summarise
    from rlpilot.evaluate.scenarios import SCENARIOS, get_scenario
    from rlpilot.sim.aircraft import ConfigError, default_config, load_config

    try:
        cfg = load_config(args.aircraft) if args.aircraft else default_config()
    except ConfigError as exc:
        raise CliError(str(exc)) from None
    if args.monte_carlo is not None or args.monte_carlo_case is not None:  # issue 29: evaluate/mc_cli.py
        from rlpilot.evaluate.mc_cli import main_mc

        return main_mc(args, cfg, resolve_model(args))
    if resolve_model(args) == "longitudinal":
        from rlpilot.evaluate.long_cli import main_long

        return main_long(args, cfg)
    if args.scenario in LONG_ONLY_SCENARIOS:
        raise CliError(f"expected --scenario in {', '.join(SCENARIO_CHOICES)} for --model pitch, got "
                       f"{args.scenario!r} (a --model longitudinal scenario)")
    from rlpilot.sim.actuator import with_servo

    specs = _controllers(args)
    controllers = [(spec, _build(spec, cfg)) for spec in specs]
    servos = [_servo_of(args, ctl) for _, ctl in controllers]
    labels = [_label(spec, sv, args) for spec, sv in zip(specs, servos)]
    flown = {sv: with_servo(cfg, sv) for sv in set(servos)}  # the aircraft with each servo
    scenarios = list(SCENARIOS) if args.scenario == "all" else [args.scenario]
    out_dir = Path(args.out)
    from rlpilot import viz

    try:
        rec = viz.open_recording(args, role="eval")
    except viz.RecordingError as exc:
        raise CliError(str(exc)) from None
    t_offset = 0.0
    overlay = None if rec is None else rec.eval_overlay(labels)
    payload: dict = {"controllers": specs, "servo": dict(zip(labels, servos)), "scenarios": {}, "plots": []}
    text: list[str] = []
    for sc in scenarios:
        by_ctl = {}
        summaries = []
        sc_t0 = t_offset  # every controller flies the scenario's cases on the same times
        for (spec, ctl), servo, label in zip(controllers, servos, labels):
            results = run_scenario(ctl, sc, flown[servo], keep_traces=not args.no_plot or rec is not None)
            by_ctl[label] = results
            summaries.append(summarise(results))
            if rec is not None:
                t_offset = max(t_offset, _log_rerun(rec, overlay, label, sc, results, summaries[-1],
                                                    sc_t0, first=len(summaries) == 1))
            payload["scenarios"].setdefault(sc, {})[label] = report.results_json(results)
            # the policy quality bar of issue 3 (the baselines are measured against it too)
            bar = quality.describe(summaries[-1], results, sc)
            payload.setdefault("bar", {}).setdefault(sc, {})[label] = bar
            if not args.json:
                if servo == "ideal":
                    text.append(f"{label}: the ideal elevator servo (no rate limit, no lag, ±"
                                f"{cfg.actuator.limit_deg:g}° travel)")
                text.append(report.format_results(results))
                text.append(bar["text"])
                text.append("")
            if not args.no_plot:
                _wrote(report.plot_results(results, out_dir / f"{report.safe_name(label)}_{sc}.png"),
                       payload, text, args.json)
        if len(controllers) > 1:
            for s, label in zip(summaries, by_ctl):
                s["controller"] = label
            if not args.json:
                text.append(report.format_compare(summaries, duration_s=get_scenario(sc).duration_s))
                text.append("")
            if not args.no_plot:
                _wrote(report.plot_compare(by_ctl, out_dir / f"compare_{sc}.png"), payload, text, args.json)
    if rec is not None:
        rec.close()
    if args.json:
        sys.stdout.write(report.dumps(payload) + "\n")
    else:
        sys.stdout.write("\n".join(text).rstrip() + "\n")
    return 0
