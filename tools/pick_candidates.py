"""Which longitudinal policy files meet every bar: nominal, off-nominal, and the demo.

    python tools/pick_candidates.py FILE_OR_DIR ... [--jobs N] [--json]

Training keeps the candidate with the best score on the nominal scenario (plus a share of
its off-nominal penalty) and, beside it, every candidate that met the nominal bar as
``RUN/met/STEP.safetensors`` (and ``STEP-WHICH.safetensors``: the other weights flown at that step that met
it). This flies each file given (a directory: its ``*.safetensors``) on

- ``nominal``: the longitudinal policy bar (``check_long``);
- ``perturbed`` and ``gusty``: the off-nominal bar, case by case;
- three demo schedules (:data:`DEMO_SCHEDULES`): the one ``rlpilot demo --model
  longitudinal`` flies by default (pitch 0, 3, 0, 0, 2° at 50, 50, 50, 45, 50 m/s, 12 s
  each) and a shorter one whose speed changes both come with a pitch change (0, 3, 0, 2° at
  50, 50, 45, 50 m/s, 10 s each: what tests/test_longitudinal_link_e2e.py flies over MAVLink), and
  a speed change while holding a climb (0, 2, 2° at 50, 50, 54 m/s, 30 s each: the e2e test's
  ``set-pitch 2``, ``set-speed 54``),
  simulated here without the link, judged as the demo judges them (``rlpilot.demo.report``:
  each pitch step within the pitch bar; each airspeed change settled within 1.3 × its
  bound and within 0.2 m/s over the last second of its hold),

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


#: name -> (pitch targets [deg], airspeed targets [m/s], hold [s]), as ``rlpilot demo`` takes them.
DEMO_SCHEDULES = {"default": None,  # the demo's own defaults (rlpilot.demo)
                  "combined": ("0,3,0,2", "50,50,45,50", 10.0),
                  # holding a climb, a speed change (tests/test_longitudinal_link_e2e.py's set-pitch 2, set-speed 54)
                  "climb": ("0,2,2", "50,50,54", 30.0)}


def demo_case(name: str = "default"):
    """A demo schedule (:data:`DEMO_SCHEDULES`) as an evaluation case (nominal plant)."""
    from rlpilot.models import get

    ev = get("longitudinal").evaluation
    steps_text, speeds_text, hold = DEMO_SCHEDULES[name] or (ev.DEMO_STEPS, ev.DEMO_SPEEDS, ev.DEMO_HOLD_S)
    steps = [float(s) for s in steps_text.split(",")]
    speeds = [float(s) for s in speeds_text.split(",")]
    from rlpilot.models.longitudinal.scenarios import Case

    return Case(f"demo {name}", speeds[0], tuple(zip(steps, speeds)), hold, "combined")


def demo_flight(controller, name: str = "default"):
    """A demo schedule flown in simulation, as the demo's :class:`Flight`."""
    from rlpilot.demo.flight import Flight
    from rlpilot.evaluate import resolve_controller, simulate

    tr = simulate(resolve_controller(controller, model="longitudinal"), demo_case(name), model="longitudinal")
    n = len(tr.theta_goal_rad)  # the frames; the states have one more sample
    return Flight(tr.t_s[:n], tr.theta_rad[:n], tr.q_rad_s[:n], tr.elevator_rad[:n], tr.elevator_cmd_rad,
                  tr.theta_goal_rad, tr.airspeed_m_s[:n], tr.v_goal_m_s)


def judge_demo(controller, name: str = "default") -> dict:
    """The demo's two bars on a simulated schedule: pitch steps, airspeed changes."""
    from rlpilot.demo.report import format_table, step_table
    from rlpilot.models import get

    ev = get("longitudinal").evaluation

    if hasattr(controller, "reset"):
        controller.reset()
    f = demo_flight(controller, name)
    rows = step_table(f)
    _, pitch_ok = format_table(rows, ev.DEMO_BAR)
    ((_, speed_ok),) = ev.demo_tables(f)
    g = f.airspeed_goal_m_s
    last = np.flatnonzero(np.abs(np.diff(g)) > 1e-9)[-1] + 1
    n1 = min(50, len(g) - last)
    v_err = float(np.abs(f.airspeed_m_s[-n1:] - g[-1]).max())
    return {"pitch_ok": bool(pitch_ok), "speed_ok": bool(speed_ok),
            "worst_pitch_sse_deg": max((m.sse_deg for *_, m in rows), default=0.0), "last_speed_err_m_s": v_err}


def judge(path: str) -> dict:
    """Every bar for one policy file (``path``), as a dict of figures and booleans."""
    from rlpilot.autopilot.policy_file import LongPolicyController, load_long_policy
    from rlpilot.evaluate import run_scenario
    from rlpilot.models.longitudinal.bar import check, envelope_exits, off_nominal_failures

    pol = load_long_policy(path)
    ctl = LongPolicyController(pol)
    out: dict = {"file": str(path), "timesteps": pol.meta.get("timesteps")}
    c = check(run_scenario(ctl, "nominal", keep_traces=False, model="longitudinal"))
    out["nominal_ok"] = bool(c["ok"])
    out["nominal_missed"] = [k for k, v in c.items() if isinstance(v, dict) and not v["ok"]]
    for sc in ("perturbed", "gusty"):
        res = run_scenario(ctl, sc, keep_traces=False, model="longitudinal")
        fails, exits = off_nominal_failures(res), envelope_exits(res)
        out[sc] = {"within": len(res) - fails, "cases": len(res), "exits": exits}
    out["demo"] = {name: judge_demo(ctl, name) for name in DEMO_SCHEDULES}
    out["all"] = bool(out["nominal_ok"] and all(out[s]["within"] == out[s]["cases"] and out[s]["exits"] == 0
                                                for s in ("perturbed", "gusty"))
                      and all(d["pitch_ok"] and d["speed_ok"] for d in out["demo"].values()))
    return out


def files_of(args: list[str]) -> list[Path]:
    out: list[Path] = []
    for a in args:
        p = Path(a)
        if p.is_dir():
            out += sorted(p.glob("*.safetensors"))
        elif p.is_file():
            out.append(p)
        else:
            raise SystemExit(f"pick_candidates: expected a policy file or a directory of them, got {a!r} (no such path)")
    if not out:
        raise SystemExit(f"pick_candidates: expected at least one .safetensors file, got none in {' '.join(args)}")
    return out


def _demo_cell(d: dict) -> str:
    missed = [k for k, ok in (("pitch", d["pitch_ok"]), ("airspeed", d["speed_ok"])) if not ok]
    return "met" if not missed else "missed " + ",".join(missed) + f" ({d['worst_pitch_sse_deg']:.3f}°, " \
        f"{d['last_speed_err_m_s']:.2f} m/s)"


def row(r: dict) -> tuple[str, ...]:
    return (Path(r["file"]).name, str(r["timesteps"]), "met" if r["nominal_ok"] else "missed " + ",".join(r["nominal_missed"]),
            f"{r['perturbed']['within']}/{r['perturbed']['cases']}", f"{r['gusty']['within']}/{r['gusty']['cases']}",
            *(_demo_cell(r["demo"][name]) for name in DEMO_SCHEDULES), "yes" if r["all"] else "no")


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

        head = ("file", "step", "nominal", "perturbed", "gusty", *(f"demo {n}" for n in DEMO_SCHEDULES), "all")
        print(render(head, [row(r) for r in results]))
        print(f"{sum(r['all'] for r in results)} of {len(results)} meet every bar")
    return 0 if any(r["all"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
