"""``rlpilot eval --model longitudinal``: the longitudinal baselines and policy files through
the longitudinal scenarios (rlpilot/evaluate/long_scenarios.py), tables, the LQR acceptance
line, the policy bar of issue 12 (rlpilot/evaluate/long_quality.py), JSON, PNGs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rlpilot.errors import CliError

LONG_CONTROLLERS = ("pid", "lqr")


def _build_long(spec: str, cfg):
    """A baseline name, or a longitudinal policy file flown by LongPolicyController."""
    if spec in LONG_CONTROLLERS:
        return spec
    p = Path(spec)
    if not (p.suffix in (".safetensors", ".pt") or "/" in spec or "\\" in spec or p.exists()):
        raise CliError(f"expected a longitudinal controller in {', '.join(LONG_CONTROLLERS)}, got {spec!r} "
                       f"(or a policy file path)")
    from rlpilot.autopilot.policy_speed import LongPolicyController, load_long_policy

    try:
        return LongPolicyController(load_long_policy(p), cfg)
    except ValueError as exc:  # PolicyFileError: one line already
        raise CliError(str(exc).splitlines()[0]) from None


def main_long(args: argparse.Namespace, cfg) -> int:
    from rlpilot.evaluate import long_report as rep
    from rlpilot.evaluate.long_quality import describe_long
    from rlpilot.evaluate.long_runner import run_long_scenario, summarise_long
    from rlpilot.evaluate.long_scenarios import LONG_ALL, LONG_SCENARIOS
    from rlpilot.evaluate.report import dumps, safe_name

    names = ([args.controller] if args.controller else []) + list(args.compare or [])
    names = list(dict.fromkeys(names or ["lqr"]))
    ctls = [_build_long(n, cfg) for n in names]
    names = [n if n in LONG_CONTROLLERS else Path(n).stem for n in names]
    if getattr(args, "rerun_save", None) or getattr(args, "rerun_spawn", False) or getattr(args, "rerun_connect", None):
        raise CliError("expected no --rerun-* flag with --model longitudinal (Rerun logs the pitch model only)")
    if args.scenario == "all":
        scenarios = list(LONG_ALL)
    elif args.scenario in LONG_SCENARIOS:
        scenarios = [args.scenario]
    else:
        raise CliError(f"expected a longitudinal scenario in {', '.join(LONG_SCENARIOS)} or all, "
                       f"got {args.scenario!r}")
    payload: dict = {"model": "longitudinal", "controllers": names, "scenarios": {}, "plots": []}
    text: list[str] = []
    for sc in scenarios:
        summaries = []
        for name, ctl in zip(names, ctls):
            results = run_long_scenario(ctl, sc, cfg, keep_traces=True)
            summaries.append(summarise_long(results))
            summaries[-1]["controller"] = name
            payload["scenarios"].setdefault(sc, {})[name] = rep.long_json(results)
            if not args.json:
                text += [rep.format_long(results), ""]
            if sc == "nominal":
                bar = rep.acceptance(results, cfg)
                payload.setdefault("bar", {})[name] = bar
                if not args.json:
                    text += [bar["text"], ""]
            pbar = describe_long(results, sc, cfg=cfg)
            if pbar["ok"] is not None:  # the policy bar of issue 12 (baselines measured too)
                payload.setdefault("policy_bar", {}).setdefault(sc, {})[name] = pbar
                if not args.json:
                    text += [pbar["text"], ""]
            if not args.no_plot:
                png = rep.plot_long(results, Path(args.out) / f"long_{safe_name(name)}_{sc}.png")
                payload["plots"].append(str(png))
                if not args.json:
                    text += [f"wrote {png}", ""]
        if len(names) > 1 and not args.json:
            text += [rep.format_long_compare(summaries), ""]
    if args.json:
        sys.stdout.write(dumps(payload) + "\n")
    else:
        sys.stdout.write("\n".join(text).rstrip() + "\n")
    return 0
