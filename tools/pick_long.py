"""Which longitudinal policy files meet every bar: nominal, off-nominal, and the demo.

    python tools/pick_long.py FILE_OR_DIR ... [--jobs N] [--json]

Training keeps the candidate with the best score on the nominal scenario (plus a share of
its off-nominal penalty) and, beside it, every candidate that met the nominal bar as
``RUN/met/STEP.pt``. This flies each file given (a directory: its ``*.pt``) on

- ``nominal``: the longitudinal policy bar (``check_long``);
- ``perturbed`` and ``gusty``: the off-nominal bar, case by case;
- the schedule ``rlpilot demo --model longitudinal`` flies (pitch 0, 3, 0, 0, 2° at 50, 50,
  50, 45, 50 m/s, 12 s each), simulated here without the link, judged as the demo judges
  it (``rlpilot.demo.report``: each pitch step within the pitch bar; each airspeed change
  settled within 1.3 × its bound and within 0.2 m/s over the last second of its hold),

and prints one row per file with ``all`` = every one met. The demo over MAVLink
(``rlpilot demo --model longitudinal --policy FILE --check``) remains the last word: the
link's quantisation can move a figure that sits on its bar.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def demo_case():
    """The demo's default longitudinal schedule as an evaluation case (nominal plant)."""
    from rlpilot.demo import LONG_HOLD_S, LONG_SPEEDS, LONG_STEPS
    from rlpilot.evaluate.long_scenarios import LongCase

    steps = [float(s) for s in LONG_STEPS.split(",")]
    speeds = [float(s) for s in LONG_SPEEDS.split(",")]
    return LongCase("demo", speeds[0], tuple(zip(steps, speeds)), LONG_HOLD_S, "combined")


def demo_flight(controller):
    """The demo's schedule flown in simulation, as the demo's :class:`Flight`."""
    from rlpilot.demo.flight import Flight
    from rlpilot.evaluate.long_runner import resolve_long_controller, simulate_long

    tr = simulate_long(resolve_long_controller(controller), demo_case())
    n = len(tr.theta_goal_rad)  # the frames; the states have one more sample
    return Flight(tr.t_s[:n], tr.theta_rad[:n], tr.q_rad_s[:n], tr.elevator_rad[:n], tr.elevator_cmd_rad,
                  tr.theta_goal_rad, tr.airspeed_m_s[:n], tr.v_goal_m_s)


def judge_demo(controller) -> dict:
    """The demo's two bars on its simulated schedule: pitch steps, airspeed changes."""
    from rlpilot.demo.report import format_table, speed_table, step_table

    f = demo_flight(controller)
    rows = step_table(f)
    _, pitch_ok = format_table(rows)
    _, speed_ok = speed_table(f)
    g = f.airspeed_goal_m_s
    last = np.flatnonzero(np.abs(np.diff(g)) > 1e-9)[-1] + 1
    n1 = min(50, len(g) - last)
    v_err = float(np.abs(f.airspeed_m_s[-n1:] - g[-1]).max())
    return {"pitch_ok": bool(pitch_ok), "speed_ok": bool(speed_ok),
            "worst_pitch_sse_deg": max(m.sse_deg for *_, m in rows), "last_speed_err_m_s": v_err}


def judge(path: str) -> dict:
    """Every bar for one policy file (``path``), as a dict of figures and booleans."""
    from rlpilot.autopilot.long_policy import LongPolicyController, load_long_policy
    from rlpilot.evaluate.long_quality import check_long, envelope_exits, long_off_nominal_failures
    from rlpilot.evaluate.long_runner import run_long_scenario

    pol = load_long_policy(path)
    ctl = LongPolicyController(pol)
    out: dict = {"file": str(path), "timesteps": pol.meta.get("timesteps")}
    c = check_long(run_long_scenario(ctl, "nominal", keep_traces=False))
    out["nominal_ok"] = bool(c["ok"])
    out["nominal_missed"] = [k for k, v in c.items() if isinstance(v, dict) and not v["ok"]]
    for sc in ("perturbed", "gusty"):
        res = run_long_scenario(ctl, sc, keep_traces=False)
        fails, exits = long_off_nominal_failures(res), envelope_exits(res)
        out[sc] = {"within": len(res) - fails, "cases": len(res), "exits": exits}
    out["demo"] = judge_demo(ctl)
    out["all"] = bool(out["nominal_ok"] and all(out[s]["within"] == out[s]["cases"] and out[s]["exits"] == 0
                                                for s in ("perturbed", "gusty"))
                      and out["demo"]["pitch_ok"] and out["demo"]["speed_ok"])
    return out


def files_of(args: list[str]) -> list[Path]:
    out: list[Path] = []
    for a in args:
        p = Path(a)
        if p.is_dir():
            out += sorted(p.glob("*.pt"))
        elif p.is_file():
            out.append(p)
        else:
            raise SystemExit(f"pick_long: expected a policy file or a directory of them, got {a!r} (no such path)")
    if not out:
        raise SystemExit(f"pick_long: expected at least one .pt file, got none in {' '.join(args)}")
    return out


def row(r: dict) -> tuple[str, ...]:
    d = r["demo"]
    return (Path(r["file"]).name, str(r["timesteps"]), "met" if r["nominal_ok"] else "missed " + ",".join(r["nominal_missed"]),
            f"{r['perturbed']['within']}/{r['perturbed']['cases']}", f"{r['gusty']['within']}/{r['gusty']['cases']}",
            "met" if d["pitch_ok"] else "missed", f"{d['last_speed_err_m_s']:.3f}" + ("" if d["speed_ok"] else " missed"),
            "yes" if r["all"] else "no")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("paths", nargs="+", help="policy files or directories of them (e.g. runs/NAME/met)")
    p.add_argument("--jobs", type=int, default=1, help="files flown in parallel (processes, default 1)")
    p.add_argument("--json", action="store_true", help="one JSON list instead of the table")
    a = p.parse_args(argv)
    if a.jobs < 1:
        p.error(f"expected --jobs >= 1, got {a.jobs}")
    files = [str(f) for f in files_of(a.paths)]
    if a.jobs == 1:
        results = [judge(f) for f in files]
    else:
        with ProcessPoolExecutor(a.jobs) as ex:
            results = list(ex.map(judge, files))
    if a.json:
        print(json.dumps(results, indent=1))
    else:
        from rlpilot.tables import render

        head = ("file", "step", "nominal", "perturbed", "gusty", "demo pitch", "demo last V err [m/s]", "all")
        print(render(head, [row(r) for r in results]))
        print(f"{sum(r['all'] for r in results)} of {len(results)} meet every bar")
    return 0 if any(r["all"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
