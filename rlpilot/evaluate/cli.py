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

from rlpilot import models
from rlpilot.errors import CliError

CONTROLLER_HELP = "pid (tuned), pid_seed (the thesis' MATLAB gains), lqr, or a policy file path"


def scenario_choices() -> list[str]:
    """The default model's scenarios and ``all``, then the other models' own."""
    out: list[str] = []
    for i, m in enumerate(models.all_models("evaluation")):
        out += [n for n in m.evaluation.SCENARIOS if n not in out] + (["all"] if i == 0 else [])
    return out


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
    p.add_argument("--model", choices=models.names("evaluation"), default=None,
                   help="pitch: the pure-pitch thesis model; longitudinal: the 3-DOF aircraft with "
                        "elevator and throttle (controllers pid, lqr); 6dof: roll, pitch and airspeed on "
                        "JSBSim (pid, lqr; --aircraft jsbsim:NAME); default: the model the policy "
                        "files fly (their meta), else pitch")
    p.add_argument("--scenario", "-s", choices=scenario_choices(), default="nominal",
                   help="nominal: the seed's goals from trim; gusty: light turbulence + sensor "
                        "noise; perturbed: ±20%% aero and 50 ms servo lag; turbulent: moderate "
                        "turbulence (no bar); all: the four (default: nominal). With --model "
                        "longitudinal: nominal (pitch + airspeed steps, the LQR acceptance), pitch, "
                        "airspeed, combined, perturbed, gusty, all. With --model 6dof: nominal, "
                        "perturbed, gusty, bohn (Bøhn et al.'s protocol), all")
    p.add_argument("--servo", choices=("real", "ideal"), default=None,
                   help="the elevator servo flown: real (the aircraft's: rate limit, lag) or ideal (the "
                        "thesis': no rate limit, no lag, saturation kept); default: a policy its own "
                        "(its task's servo), pid/lqr the real one")
    p.add_argument("--aircraft", metavar="TOML|NAME", default=None,
                   help="aircraft file (default: the shipped seed aircraft); with --model 6dof also "
                        "seed or jsbsim:NAME, an aircraft the jsbsim wheel ships (jsbsim:c172p)")
    p.add_argument("--out", metavar="DIR", default="out",
                   help="directory for the PNG figures (default: out/)")
    p.add_argument("--no-plot", action="store_true", help="do not write PNG figures")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (summaries, per-goal and per-case figures, "
                        "PNG paths) instead of the tables")
    from rlpilot import viz

    add_monte_carlo_arguments(p)
    viz.add_rerun_arguments(p)
    p.epilog = ("With a --rerun-* flag the flights are also logged to Rerun, the controllers "
                "overlaid (eval/<controller>/theta_deg, .../tracking_error_deg, .../elevator_deg, "
                "the goal once as eval/theta_goal_deg), the cases one after the other on the "
                "sim_time timeline, each controller's per-goal table under "
                "figures/step_response/<controller>.")


def _controllers(args: argparse.Namespace, default: str = "lqr") -> list[str]:
    names = ([args.controller] if args.controller else []) + list(args.compare or [])
    if not names:
        names = [default]
    seen: list[str] = []
    for n in names:
        if n not in seen:
            seen.append(n)
    return seen


def _file_models(specs: list[str]) -> dict[str, str]:
    """The model each policy file among ``specs`` flies, from its meta (a file that does not
    load is left to the model's ``build_controller``, which says why)."""
    from rlpilot.autopilot.make import CLASSICAL
    from rlpilot.autopilot.policy_file import load_policy

    out = {}
    for spec in specs:
        if spec in CLASSICAL or not Path(spec).is_file():
            continue
        try:
            out[spec] = str(load_policy(spec).meta.get("model", models.DEFAULT))
        except ValueError:
            continue
    return out


def resolve_model(args: argparse.Namespace) -> str:
    """``--model``, else the model the policy files fly (as ``rlpilot autopilot --policy``
    does), else pitch; a policy file of another model than ``--model``, or files of two
    models, is a one-line error."""
    found = _file_models(_controllers(args))
    if args.model is None:
        kinds = sorted(set(found.values()))
        if len(kinds) > 1:
            raise CliError("expected policy files of one model, got "
                           + ", ".join(f"{spec} ({m})" for spec, m in found.items()))
        return kinds[0] if kinds else models.DEFAULT
    for spec, m in found.items():
        if m != args.model:
            raise CliError(f"expected a {args.model} policy file with --model {args.model}, got {spec} "
                           f"(a {m} policy: leave --model out to fly the file's model)")
    return args.model


def _build(ev, spec: str, cfg):
    """``ev``'s controller ``spec``: one of its names, or a policy file (one-line errors)."""
    from rlpilot.evaluate.runner import is_path

    if spec not in ev.CONTROLLERS:
        p = Path(spec)
        if not is_path(spec) and not p.exists():
            raise CliError(ev.UNKNOWN_CONTROLLER.format(names=", ".join(ev.CONTROLLERS), spec=spec))
        if not p.is_file():
            raise CliError(f"expected a policy file, got no file at {spec!r}")
    try:
        return ev.resolve_controller(spec, cfg)
    except ValueError as exc:  # PolicyFileError and friends: one line already
        raise CliError(str(exc).splitlines()[0]) from None


def _wrote(png, payload: dict, text: list, as_json: bool) -> None:
    """Record a written PNG in the JSON payload and, for text output, say so."""
    payload["plots"].append(str(png))
    if not as_json:
        text.append(f"wrote {png}")
        text.append("")


def add_monte_carlo_arguments(p: argparse.ArgumentParser) -> None:
    """The Monte-Carlo options of ``rlpilot eval``."""
    g = p.add_argument_group("Monte-Carlo (docs/montecarlo.md)")
    g.add_argument("--monte-carlo", type=int, metavar="N", default=None,
                   help="fly N plants drawn from the training uncertainty (coefficients ±20 %%, 25 %% corners, "
                        "servo lag 0-50 ms; longitudinal: also mass ±10 %%, thrust ±15 %%; 6dof: mass, inertia, "
                        "aero groups, actuator lag, on JSBSim), each through the "
                        "nominal scenario's steps, calm and in light turbulence with sensor noise; report "
                        "p50/p95/p99/worst with bootstrap intervals")
    g.add_argument("--seed", type=int, default=0, help="master seed of the plant draws (default 0)")
    g.add_argument("--stress", type=float, default=1.0, metavar="K",
                   help="widen every range K times beyond training (default 1; K x 20 %% < 100 %%)")
    g.add_argument("--monte-carlo-case", type=int, metavar="I", default=None,
                   help="fly plant I of --seed/--stress again through the normal runner (the worst case's "
                        "index is in the JSON)")
    g.add_argument("--turbulent", action="store_true",
                   help="with --monte-carlo-case: in the turbulent column's gusts and noise")



def main(args: argparse.Namespace) -> int:
    from rlpilot import viz
    from rlpilot.evaluate import report
    from rlpilot.evaluate.runner import jsonable, run_scenario
    from rlpilot.sim.aircraft import ConfigError, default_config, load_config

    model = models.get(resolve_model(args))
    load = getattr(model.evaluation, "load_aircraft", None)  # a model's own aircraft names (6dof: jsbsim:NAME)
    try:
        cfg = load(args.aircraft) if load else load_config(args.aircraft) if args.aircraft else default_config()
    except (ConfigError, ValueError) as exc:
        raise CliError(str(exc).splitlines()[0]) from None
    if args.monte_carlo is not None or args.monte_carlo_case is not None:  # the model's Monte-Carlo
        built_for = [m.name for m in models.all_models("evaluation") if m.evaluation.monte_carlo is not None]
        if model.evaluation.monte_carlo is None:
            raise CliError(f"expected --model {' or '.join(built_for)} with --monte-carlo (not built yet for the "
                           f"others), got {model.name}")
        return model.evaluation.monte_carlo(args, cfg)
    ev = model.evaluation
    if ev.log_rerun is None and viz.rerun_requested(args):
        for spec in _controllers(args, ev.DEFAULT_CONTROLLER):
            _build(ev, spec, cfg)  # a controller's error first
        raise CliError(f"expected no --rerun-* flag with --model {model.name} (Rerun logs the "
                       f"{models.DEFAULT} model only)")
    if args.scenario != "all" and args.scenario not in ev.SCENARIOS:
        owner = next(m.name for m in models.all_models("evaluation") if args.scenario in m.evaluation.SCENARIOS)
        raise CliError(ev.scenario_error(args.scenario, owner))
    specs = _controllers(args, ev.DEFAULT_CONTROLLER)
    ctls = [_build(ev, spec, cfg) for spec in specs]
    flights, payload = ev.flights(args, specs, ctls, cfg)
    labels = [label for label, _, _ in flights]
    scenarios = list(ev.ALL) if args.scenario == "all" else [args.scenario]
    out_dir = Path(args.out)
    try:
        rec = viz.open_recording(args, role="eval")
    except viz.RecordingError as exc:
        raise CliError(str(exc)) from None
    t_offset = 0.0
    overlay = None if rec is None else rec.eval_overlay(labels)
    payload.update({"scenarios": {}, "plots": []})
    keep = ev.KEEP_TRACES or not args.no_plot or rec is not None
    text: list[str] = []
    for sc in scenarios:
        by_ctl = {}
        summaries = []
        sc_t0 = t_offset  # every controller flies the scenario's cases on the same times
        for ctl, (label, flown, note) in zip(ctls, flights):
            results = run_scenario(ctl, sc, flown, keep_traces=keep, model=model)
            by_ctl[label] = results
            summaries.append(ev.summarise(results))
            if rec is not None:
                t_offset = max(t_offset, ev.log_rerun(rec, overlay, label, sc, results, summaries[-1],
                                                      sc_t0, first=len(summaries) == 1))
            detail = {ev.DETAIL: [r.to_dict() for r in results]}  # the summary, then one record per case
            payload["scenarios"].setdefault(sc, {})[label] = jsonable({**summaries[-1], **detail})
            lines, entries = ev.report(results, summaries[-1], sc, label, cfg)
            for path, value in entries:
                node = payload
                for key in path[:-1]:
                    node = node.setdefault(key, {})
                node[path[-1]] = value
            if not args.json:
                text += ([note] if note else []) + lines
            if not args.no_plot:
                png = out_dir / f"{ev.PLOT_PREFIX}{report.safe_name(label)}_{sc}.png"
                _wrote(ev.plot_results(results, png), payload, text, args.json)
        if len(ctls) > 1:
            for s, label in zip(summaries, by_ctl):
                s["controller"] = label
            if not args.json:
                text += [ev.compare_text(summaries, sc), ""]
            if not args.no_plot and ev.plot_compare is not None:
                _wrote(ev.plot_compare(by_ctl, out_dir / f"compare_{sc}.png"), payload, text, args.json)
    if rec is not None:
        rec.close()
    if args.json:
        sys.stdout.write(report.dumps(payload) + "\n")
    else:
        sys.stdout.write("\n".join(text).rstrip() + "\n")
    return 0
