"""``rlpilot eval --monte-carlo N [--seed S] [--stress K]`` and ``--monte-carlo-case I``:
the command-line side of :mod:`rlpilot.models.pitch.montecarlo` (rlpilot/evaluate/cli.py
hands over to the evaluation layer's ``monte_carlo``, :func:`main_mc`, when either is given).

- ``--monte-carlo N``: N plants, every controller (``--controller``/``--compare``;
  default: pid, lqr and the shipped policy), calm and in light turbulence with sensor
  noise; prints the percentile tables, writes ``OUT/montecarlo_pitch.json`` and (unless
  ``--no-plot``) ``OUT/montecarlo_pitch.png``; ``--json`` prints the JSON instead of the tables.
- ``--monte-carlo-case I``: plant I of ``--seed`` (and ``--stress``) flown again through
  the normal runner, one case at a time (``--turbulent``: in the turbulent column's
  conditions): the usual per-step tables.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rlpilot.errors import CliError

CLASSICAL = ("pid", "pid_seed", "lqr")


def _specs(args: argparse.Namespace) -> list[str]:
    from rlpilot.autopilot.policy_file import shipped_policy
    from rlpilot.evaluate.montecarlo import specs

    return specs(args, shipped_policy)


def build(specs: list[str], cfg) -> list[tuple[str, Any, Any]]:
    """(label, controller, aircraft flown) per spec: a policy flies its own servo."""
    from rlpilot.evaluate.runner import resolve_controller
    from rlpilot.sim.actuator import with_servo

    out = []
    for spec in specs:
        if spec not in CLASSICAL and not Path(spec).is_file():
            raise CliError(f"expected a controller in {', '.join(CLASSICAL)} or a policy file path, got {spec!r}")
        try:
            ctl = resolve_controller(spec, cfg)
        except ValueError as exc:
            raise CliError(str(exc).splitlines()[0]) from None
        policy = getattr(ctl, "policy", None)
        servo = policy.servo if policy is not None else "real"
        label = spec if spec in CLASSICAL else Path(spec).stem
        out.append((f"{label}@ideal" if servo == "ideal" else label, ctl, with_servo(cfg, servo)))
    return out


def fly_all(built: list[tuple[str, Any, Any]], n: int, seed: int, dist) -> dict[str, Any]:
    """:func:`~rlpilot.models.pitch.montecarlo.run` for every controller, one batch per servo
    flown (the same plants in each), the results merged."""
    from rlpilot.models.pitch import montecarlo

    groups: dict[int, list[tuple[str, Any, Any]]] = {}
    for item in built:
        groups.setdefault(id(item[2]), []).append(item)
    merged: dict[str, Any] = {}
    for items in groups.values():
        res = montecarlo.run([c for _, c, _ in items], [lb for lb, _, _ in items], n, seed, dist, items[0][2])
        if not merged:
            merged = res
        else:
            merged["seconds"] += res["seconds"]
            for column, by_label in res["raw"].items():
                merged["raw"][column].update(by_label)
    order = [lb for lb, _, _ in built]
    merged["raw"] = {c: {lb: by[lb] for lb in order} for c, by in merged["raw"].items()}
    return merged


def main_mc(args: argparse.Namespace, cfg) -> int:
    """Run ``--monte-carlo`` or ``--monte-carlo-case``."""
    from rlpilot.evaluate.mc_report import write_run
    from rlpilot.models.pitch import montecarlo
    from rlpilot.models.pitch.mc_plants import Distribution

    try:
        dist = Distribution(stress=args.stress)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    built = build(_specs(args), cfg)
    if args.monte_carlo_case is not None:
        return _case(args, built, dist)
    if args.monte_carlo < 1:
        raise CliError(f"expected --monte-carlo N with N >= 1, got {args.monte_carlo}")
    res = fly_all(built, args.monte_carlo, args.seed, dist)
    doc = montecarlo.summary(res, dist, args.seed)
    doc["controllers"] = [lb for lb, _, _ in built]
    return write_run(args, doc, res["raw"], "montecarlo_pitch", montecarlo.FIGURE_SET)


def _case(args: argparse.Namespace, built, dist) -> int:
    from rlpilot.evaluate import report, step_report
    from rlpilot.evaluate.runner import jsonable, run_scenario
    from rlpilot.models.pitch.mc_plants import plant_scenario
    from rlpilot.evaluate.steps import summarise

    if args.monte_carlo_case < 0:
        raise CliError(f"expected --monte-carlo-case I with I >= 0, got {args.monte_carlo_case}")
    sc = plant_scenario(args.seed, args.monte_carlo_case, dist, "turbulent" if args.turbulent else "calm")
    text = [sc.description, ""]
    payload: dict[str, Any] = {"scenario": sc.name, "description": sc.description, "results": {}}
    summaries = []
    for label, ctl, flown in built:
        results = run_scenario(ctl, sc, flown, keep_traces=False)
        s = summarise(results)
        payload["results"][label] = jsonable({**s, "steps": [r.to_dict() for r in results]})
        s["controller"] = label
        summaries.append(s)
        text += [step_report.format_results(results), ""]
    if len(summaries) > 1:
        text.append(step_report.format_compare(summaries, duration_s=sc.duration_s))
    if args.json:
        sys.stdout.write(report.dumps(payload) + "\n")
    else:
        sys.stdout.write("\n".join(text).rstrip() + "\n")
    return 0
