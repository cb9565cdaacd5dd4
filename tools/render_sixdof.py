"""The 6-DOF model's generated tables (tools/render_docs.py renders them): trim and modes
(``rlpilot trim --model 6dof --json``), the step figures (``rlpilot eval --model 6dof
--json``) and Bøhn et al.'s protocol beside their table (``tools/bohn_eval.py --json``)."""

from __future__ import annotations

import math

#: result file -> the command that measures it: ``rlpilot ARGS`` (stdout is the file) or a
#: tool ``tools/X.py ARGS`` that writes the file itself
MEASURE = {
    "trim_6dof_seed.json": ["trim", "--model", "6dof", "--json"],
    "trim_6dof_c172p.json": ["trim", "--model", "6dof", "--aircraft", "jsbsim:c172p", "--json"],
    "trim_6dof_J3Cub.json": ["trim", "--model", "6dof", "--aircraft", "jsbsim:J3Cub", "--json"],
    "eval_6dof.json": ["eval", "--model", "6dof", "--compare", "pid", "lqr", "--scenario", "all", "--json",
                       "--no-plot"],
    "bohn_6dof.json": ["tools/bohn_eval.py", "--episodes", "100", "--json", "docs/results/bohn_6dof.json"],
}


def _f(v, fmt: str = "{:.3g}") -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def trim(doc: dict) -> list[str]:
    """``rlpilot trim --model 6dof --json`` as a markdown table."""
    rows = ["| " + " | ".join(doc["headers"]) + " |", "|---" * len(doc["headers"]) + "|"]
    rows += ["| " + " | ".join(r) + " |" for r in doc["rows"]]
    return rows


#: the README's trim rows (the docs' page has every row)
README_TRIM = ("α (deg)", "θ (deg)", "elevator (norm)", "throttle", "short period ωn (rad/s)", "short period ζ",
               "phugoid ζ", "roll subsidence τ (s)", "spiral τ (s; < 0 divergent)", "Dutch roll ωn (rad/s)",
               "Dutch roll ζ")


def trim_readme(doc: dict) -> list[str]:
    return trim({**doc, "rows": [r for r in doc["rows"] if r[0] in README_TRIM]})


#: the README's step rows (labels of :data:`STEP_ROWS`)
README_STEPS = ("roll steps: settling (s)", "roll steps: overshoot (%)", "roll steps: sideslip \\|β\\| max (°)",
                "pitch steps: settling (s)", "pitch steps: overshoot (%)", "airspeed steps: settling (s)",
                "aileron travel, roll steps (norm/s)")


def steps_readme(doc: dict) -> list[str]:
    rows = steps(doc)
    return rows[:2] + [r for r in rows[2:] if r.split(" | ")[0][2:] in README_STEPS]


#: the step table's rows: (label, step kind, figure, format)
STEP_ROWS = (("roll steps: settling (s)", "roll", "roll settle s", "{:.2f}"),
             ("roll steps: overshoot (%)", "roll", "roll overshoot %", "{:.1f}"),
             ("roll steps: pitch held within (°)", "roll", "pitch dev max", "{:.2f}"),
             ("roll steps: sideslip \\|β\\| max (°)", "roll", "beta max deg", "{:.1f}"),
             ("pitch steps: settling (s)", "pitch", "pitch settle s", "{:.2f}"),
             ("pitch steps: overshoot (%)", "pitch", "pitch overshoot %", "{:.1f}"),
             ("airspeed steps: settling (s)", "airspeed", "airspeed settle s", "{:.2f}"),
             ("airspeed steps: overshoot (%)", "airspeed", "airspeed overshoot %", "{:.1f}"),
             ("all three: roll settling (s)", "all", "roll settle s", "{:.2f}"),
             ("all three: pitch settling (s)", "all", "pitch settle s", "{:.2f}"),
             ("all three: airspeed error, last 1 s (m/s)", "all", "airspeed sse", "{:.2f}"),
             ("elevator travel, roll steps (norm/s)", "roll", "elevator tv", "{:.3f}"),
             ("aileron travel, roll steps (norm/s)", "roll", "aileron tv", "{:.3f}"))


def steps(doc: dict) -> list[str]:
    """The nominal steps' worst case per controller (``rlpilot eval --model 6dof``)."""
    nom = doc["scenarios"]["nominal"]
    names = list(nom)
    out = [f"| worst case, {doc['aircraft']}, {nom[names[0]]['cases']} nominal steps | "
           + " | ".join(f"`{n}`" for n in names) + " |", "|---" * (len(names) + 1) + "|"]
    for label, kind, fig, fmt in STEP_ROWS:
        vals = [nom[n].get(kind, {}).get("worst", {}).get(fig) for n in names]
        out.append(f"| {label} | " + " | ".join("never" if v is None and fig.endswith("settle s") else _f(v, fmt)
                                                for v in vals) + " |")
    return out


BOHN_COLS = (("success %", "{:.0f}"), ("attitude success %", "{:.0f}"), ("failed at a throttle stop", "{}"),
             ("ended by the env", "{}"), ("roll settling s", "{:.2f}"), ("pitch settling s", "{:.2f}"),
             ("airspeed settling s", "{:.2f}"), ("pitch overshoot %", "{:.0f}"), ("control variation", "{:.3f}"))
#: Bøhn et al.'s table (PyFly 0.1.2, the X8): (who, level, success, pitch settling, airspeed
#: settling, pitch overshoot, control variation)
BOHN = (("Bøhn PPO-MLP", "none", 100, 1.675, 2.308, 25, 0.410), ("Bøhn PID", "none", 100, 1.294, 2.203, 9, 0.291),
        ("Bøhn PPO-MLP (CNN: 97)", "severe", 91, None, None, None, None), ("Bøhn PID", "severe", 83, None, None, None,
                                                                           None))


def bohn(rows: list[dict]) -> list[str]:
    """``tools/bohn_eval.py --json``'s rows, Bøhn et al.'s beside them."""
    head = ["aircraft", "controller", "turbulence"] + [c for c, _ in BOHN_COLS]
    out = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for r in rows:
        out.append("| " + " | ".join([r["aircraft"], f"`{r['controller']}`", r["turbulence"]]
                                     + [_f(r.get(c), fmt) for c, fmt in BOHN_COLS]) + " |")
    for who, lvl, succ, ps, vs, pos, cv in BOHN:
        cells = {"success %": succ, "pitch settling s": ps, "airspeed settling s": vs, "pitch overshoot %": pos,
                 "control variation": cv}
        out.append("| " + " | ".join(["X8 (PyFly 0.1.2)", who, lvl]
                                     + [_f(cells.get(c), fmt) if c in cells else "—" for c, fmt in BOHN_COLS]) + " |")
    return out


def bohn_headline(rows: list[dict]) -> list[str]:
    """The README's: success (full / attitude alone) per level, both baselines, both aircraft."""
    levels = list(dict.fromkeys(r["turbulence"] for r in rows))
    keys = list(dict.fromkeys((r["aircraft"], r["controller"]) for r in rows))
    out = ["| success %, full / attitude alone | " + " | ".join(levels) + " |", "|---" * (len(levels) + 1) + "|"]
    for ac, ctl in keys:
        by = {r["turbulence"]: r for r in rows if r["aircraft"] == ac and r["controller"] == ctl}
        out.append(f"| {ac}, `{ctl}` | " + " | ".join(f"{by[lv]['success %']:.0f} / {by[lv]['attitude success %']:.0f}"
                                                     for lv in levels) + " |")
    out.append("| Bøhn et al., X8 (PyFly), PPO-MLP, full criterion | 100 | — | — | 91 (their CNN: 97) |")
    out.append("| Bøhn et al., X8 (PyFly), PID, full criterion | 100 | — | — | 83 |")
    return out


TABLES = {"sixdof-trim-seed": ("trim_6dof_seed.json", trim), "sixdof-trim-c172p": ("trim_6dof_c172p.json", trim),
          "sixdof-trim-J3Cub": ("trim_6dof_J3Cub.json", trim), "sixdof-steps": ("eval_6dof.json", steps),
          "sixdof-bohn": ("bohn_6dof.json", bohn), "sixdof-trim-readme": ("trim_6dof_seed.json", trim_readme),
          "sixdof-steps-readme": ("eval_6dof.json", steps_readme), "sixdof-bohn-headline": ("bohn_6dof.json", bohn_headline)}
