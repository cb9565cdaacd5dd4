"""The results tables of the docs, rendered from the committed JSON of the tool that
measured them (docs/results/*.json), between ``<!-- generated: NAME -->`` and
``<!-- end: NAME -->`` in the docs' pages.

    python tools/render_docs.py            # write the tables into the pages
    python tools/render_docs.py --check    # exit 1 naming each table that differs
    python tools/render_docs.py --measure  # measure again (rlpilot eval --json), then write

Measuring is the tools' job (``--measure`` runs them); rendering never measures.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import render_domination  # noqa: E402  (the Monte-Carlo domination tables, beside this file)
import render_sixdof  # noqa: E402  (the 6-DOF tables, beside this file)

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
RESULTS = DOCS / "results"
#: result file -> the command that measures it (run from the checkout's root)
MEASURE = {
    "eval_pitch.json": ["eval", "--compare", "pid_seed", "pid", "lqr", "policies/ddpg.safetensors",
                        "--scenario", "all", "--json", "--no-plot"],
    "eval_longitudinal.json": ["eval", "--model", "longitudinal", "--compare", "pid", "lqr",
                               "policies/ddpg_longitudinal.safetensors", "--scenario", "all", "--json", "--no-plot"],
    **render_sixdof.MEASURE,
}


def _f(v, digits: int) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


def _head(names: list[str], first: str) -> list[str]:
    return [f"| {first} | " + " | ".join(f"`{n}`" for n in names) + " |", "|---" * (len(names) + 1) + "|"]


def _command(name: str) -> str:
    cmd = MEASURE[name]
    return f"python {' '.join(cmd)}" if cmd[0].endswith(".py") else "rlpilot " + " ".join(cmd)


def pitch_nominal(r: dict) -> list[str]:
    names = list(r["scenarios"]["nominal"])
    rows = _head(names, f"worst case (nominal, {r['scenarios']['nominal'][names[0]]['cases']} steps)")

    def row(label, fn):
        rows.append(f"| {label} | " + " | ".join(fn(r["scenarios"]["nominal"][n], n) for n in names) + " |")

    row("rise time (s)", lambda s, n: _f(s["worst"]["rise_time_s"], 3))
    row("settling time (s)", lambda s, n: _f(s["worst"]["settling_time_s"], 3) if not s["unsettled"]
        else f">6 ({s['unsettled']} of {s['cases']} unsettled)")
    row("overshoot (%)", lambda s, n: _f(s["worst"]["overshoot_pct"], 2))
    row("steady-state error (°)", lambda s, n: _f(s["worst"]["sse_deg"], 4))
    row("elevator TV (°/s)", lambda s, n: _f(s["worst"]["elevator_tv_deg_s"], 2))
    row("CAPS smoothness Sm", lambda s, n: _f(s["worst"]["smoothness"], 4))
    row("max \\|δe\\| (°)", lambda s, n: _f(s["worst"]["max_elevator_deg"], 2))
    row("quality bar (nominal)", lambda s, n: "**met**" if r["bar"]["nominal"][n]["ok"] else "not met")
    return rows


def pitch_off_nominal(r: dict) -> list[str]:
    names = list(r["scenarios"]["nominal"])
    rows = _head(names, "worst case")
    for sc in ("perturbed", "gusty", "turbulent"):
        sel = r["scenarios"][sc]

        def cell(n, key, digits):
            s = sel[n]
            if key == "settling_time_s" and s["unsettled"]:
                return f">6 ({s['unsettled']} of {s['cases']} unsettled)"
            return _f(s["worst"][key], digits)
        for label, key, digits in (("settling (s)", "settling_time_s", 3), ("overshoot (%)", "overshoot_pct", 2),
                                   ("SSE (°)", "sse_deg", 4), ("elevator TV (°/s)", "elevator_tv_deg_s", 2)):
            rows.append(f"| {sc}: {label} | " + " | ".join(cell(n, key, digits) for n in names) + " |")
        b = r["bar"][sc]
        label = "cases within the off-nominal bar" if sc != "turbulent" else "cases that would be within the bar"
        rows.append(f"| {sc}: {label} | " + " | ".join(
            f"{b[n]['cases'] - b[n]['failing']} of {b[n]['cases']}" for n in names) + " |")
    return rows


def longitudinal(r: dict) -> list[str]:
    names = list(r["scenarios"]["nominal"])
    rows = _head(names, "worst case")
    nom = r["scenarios"]["nominal"]
    bar = r["policy_bar"]
    rows.append("| nominal: policy bar | " + " | ".join(
        "**met**" if bar["nominal"][n]["ok"] else "not met: " + bar["nominal"][n]["text"].split("not met: ", 1)[-1]
        for n in names) + " |")
    rows.append("| nominal pitch steps: settling (s) / overshoot (%) / SSE (°) | " + " | ".join(
        f"{_f(nom[n]['pitch']['worst']['theta_settle_s'], 2)} / {_f(nom[n]['pitch']['worst']['theta_overshoot_pct'], 2)}"
        f" / {_f(nom[n]['pitch']['worst']['theta_sse_deg'], 4)}" for n in names) + " |")
    rows.append("| nominal airspeed steps: V SSE (m/s) / pitch held within (°) | " + " | ".join(
        f"{_f(nom[n]['airspeed']['worst']['v_sse_m_s'], 5)} / {_f(nom[n]['airspeed']['worst']['theta_dev_max_deg'], 2)}"
        for n in names) + " |")
    rows.append("| nominal: elevator TV (°/s) / throttle TV (1/s) | " + " | ".join(
        f"{_f(max(nom[n]['pitch']['worst']['elevator_tv_deg_s'], nom[n]['airspeed']['worst']['elevator_tv_deg_s']), 2)}"
        f" / {_f(max(nom[n]['pitch']['worst']['throttle_tv_per_s'], nom[n]['airspeed']['worst']['throttle_tv_per_s']), 3)}"
        for n in names) + " |")
    comb = r["scenarios"]["combined"]
    rows.append("| combined (no bar): pitch settling (s) / V SSE (m/s) | " + " | ".join(
        f"{_f(comb[n]['both']['worst']['theta_settle_s'], 2)} / {_f(comb[n]['both']['worst']['v_sse_m_s'], 5)}"
        for n in names) + " |")
    for sc in ("perturbed", "gusty"):
        b = bar[sc]
        rows.append(f"| {sc}: cases within the off-nominal bar | " + " | ".join(
            f"{b[n]['cases'] - b[n]['failing']} of {b[n]['cases']}" for n in names) + " |")
    return rows


def headline(results: dict) -> list[str]:
    """The README's table: each model's shipped policy beside its LQR."""
    pitch, longi = results["eval_pitch.json"], results["eval_longitudinal.json"]
    cols = [(pitch, "ddpg", "`ddpg.safetensors` (pure pitch)"), (pitch, "lqr", "LQR (pure pitch)"),
            (longi, "ddpg_longitudinal", "`ddpg_longitudinal.safetensors`"), (longi, "lqr", "LQR (longitudinal)")]
    rows = ["| | " + " | ".join(c[2] for c in cols) + " |", "|---" * (len(cols) + 1) + "|"]

    def worst(r, n, pitch_key, long_key):
        nom = r["scenarios"]["nominal"][n]
        return nom["worst"][pitch_key] if "worst" in nom else nom["pitch"]["worst"][long_key]

    def tv(r, n):
        nom = r["scenarios"]["nominal"][n]
        return nom["worst"]["elevator_tv_deg_s"] if "worst" in nom else max(
            nom["pitch"]["worst"]["elevator_tv_deg_s"], nom["airspeed"]["worst"]["elevator_tv_deg_s"])

    def steps(r, n):
        nom = r["scenarios"]["nominal"][n]
        return f"{nom['cases']}" if "worst" in nom else \
            f"{nom['pitch']['segments']} pitch, {nom['airspeed']['segments']} airspeed"

    def bar(r, n):
        b = r["bar"]["nominal"][n] if "policy_bar" not in r else r["policy_bar"]["nominal"][n]
        return "**met**" if b["ok"] else "not met"

    def cases(r, n, sc):
        b = (r["policy_bar"] if "policy_bar" in r else r["bar"])[sc][n]
        return f"{b['cases'] - b['failing']} of {b['cases']}"
    for label, fn in (("nominal steps", steps),
                      ("settling (s)", lambda r, n: _f(worst(r, n, "settling_time_s", "theta_settle_s"), 2)),
                      ("overshoot (%)", lambda r, n: _f(worst(r, n, "overshoot_pct", "theta_overshoot_pct"), 1)),
                      ("steady-state error (°)", lambda r, n: _f(worst(r, n, "sse_deg", "theta_sse_deg"), 4)),
                      ("elevator travel, TV (°/s)", lambda r, n: _f(tv(r, n), 2)),
                      ("quality bar (nominal)", bar),
                      ("perturbed plants within the off-nominal bar", lambda r, n: cases(r, n, "perturbed")),
                      ("gusty flights within the off-nominal bar", lambda r, n: cases(r, n, "gusty"))):
        rows.append(f"| {label} | " + " | ".join(fn(r, n) for r, n, _ in cols) + " |")
    return rows


MONTE_CARLO = ROOT / "docs" / "montecarlo" / "montecarlo_pitch.json"  # rlpilot eval --monte-carlo 10000 ...
MONTE_CARLO_LONG = ROOT / "docs" / "montecarlo" / "montecarlo_longitudinal.json"
#: result file -> the command that measured it
MEASURED = {MONTE_CARLO: "rlpilot eval --monte-carlo 10000 --compare pid lqr policies/ddpg.safetensors "
                         "--out docs/montecarlo",
            MONTE_CARLO_LONG: "rlpilot eval --model longitudinal --monte-carlo 1000 --compare pid lqr "
                              "policies/ddpg_longitudinal.safetensors --out docs/montecarlo"}


def _mc(v) -> str:
    return "never" if v is None else f"{v:.3g}"


def montecarlo_pitch(doc: dict) -> list[str]:
    """docs/montecarlo.md's tables: every column's percentiles and shares (the pitch model's report)."""
    from rlpilot import models

    return models.get("pitch").evaluation.monte_carlo_markdown(doc).rstrip("\n").split("\n")


def montecarlo_longitudinal(doc: dict) -> list[str]:
    """docs/montecarlo.md's longitudinal tables (the longitudinal model's report)."""
    from rlpilot import models

    return models.get("longitudinal").evaluation.monte_carlo_markdown(doc).rstrip("\n").split("\n")


#: the README's Monte-Carlo rows per model: (label, the JSON's figure key)
HEADLINE_FIGURES = {
    "pitch": (("settling (s)", "settling_time_s"), ("overshoot (%)", "overshoot_pct"),
              ("steady-state error (°)", "sse_deg"), ("elevator travel, TV (°/s)", "elevator_tv_deg_s")),
    "longitudinal": (("pitch settling (s)", "theta_settle_s"), ("pitch SSE (°)", "theta_sse_deg"),
                     ("airspeed SSE (m/s)", "v_sse_m_s"), ("elevator TV (°/s)", "elevator_tv_deg_s"),
                     ("throttle TV (1/s)", "throttle_tv_per_s")),
}


def montecarlo_headline(doc: dict) -> list[str]:
    """The README's: p50 / p95 / worst of the calm column, and the share within the bar."""
    calm, names = doc["results"]["calm"], list(doc["results"]["calm"])
    rows = [f"| {doc['model']}, {doc['plants']:,} plants | " + " | ".join(f"`{n}`" for n in names) + " |",
            "|---" * (len(names) + 1) + "|"]
    for label, key in HEADLINE_FIGURES[doc["model"]]:
        rows.append(f"| {label} | " + " | ".join(" / ".join(_mc(calm[n][key][p]) for p in ("p50", "p95", "worst"))
                                                for n in names) + " |")
    rows.append("| within the off-nominal bar | " + " | ".join(f"{100 * calm[n]['within_bar']['share']:.1f} %"
                                                              for n in names) + " |")
    return rows


#: table name -> (result file, renderer)
TABLES = {
    "montecarlo-pitch": (MONTE_CARLO, montecarlo_pitch),
    "montecarlo-headline": (MONTE_CARLO, montecarlo_headline),
    "montecarlo-longitudinal": (MONTE_CARLO_LONG, montecarlo_longitudinal),
    "montecarlo-longitudinal-headline": (MONTE_CARLO_LONG, montecarlo_headline),
    "domination-pitch": (MONTE_CARLO, render_domination.table),
    "domination-longitudinal": (MONTE_CARLO_LONG, render_domination.table),
    "headline": (None, headline),
    "eval-pitch-nominal": ("eval_pitch.json", pitch_nominal),
    "eval-pitch-off-nominal": ("eval_pitch.json", pitch_off_nominal),
    "eval-longitudinal": ("eval_longitudinal.json", longitudinal),
    **render_sixdof.TABLES,
}
BLOCK = re.compile(r"(<!-- generated: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- end: (?P=name) -->)", re.S)


def render(name: str) -> str:
    file, fn = TABLES[name]
    if isinstance(file, Path):  # a result file elsewhere (the Monte-Carlo's, beside its PNG)
        return "\n".join(fn(json.loads(file.read_text(encoding="utf-8")))
                         + ["", f"Rendered by `python tools/render_docs.py` from {file.relative_to(ROOT)}, measured by "
                                f"`{MEASURED[file]}`."]) + "\n"
    if file is None:  # every result file
        return "\n".join(fn({f: json.loads((RESULTS / f).read_text(encoding="utf-8")) for f in MEASURE})
                         + ["", "Rendered by `python tools/render_docs.py` from docs/results/*.json."]) + "\n"
    result = json.loads((RESULTS / file).read_text(encoding="utf-8"))
    return "\n".join(fn(result) + ["", f"Rendered by `python tools/render_docs.py` from docs/results/{file}, "
                                       f"measured by `{_command(file)}`."]) + "\n"


def rendered_pages() -> dict[Path, tuple[str, str]]:
    """page -> (its text now, its text with every table rendered)."""
    out = {}
    for page in [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]:
        text = page.read_text(encoding="utf-8")
        new = BLOCK.sub(lambda m: m.group(1) + render(m.group("name")) + m.group(4), text)
        if "<!-- generated:" in text:
            out[page] = (text, new)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = p.add_mutually_exclusive_group()
    g.add_argument("--check", action="store_true", help="exit 1 where a page differs from its JSON")
    g.add_argument("--measure", action="store_true", help="run the measuring commands first")
    args = p.parse_args(argv)
    if args.measure:
        for file, cmd in MEASURE.items():
            tool = cmd[0].endswith(".py")  # a tool writes its file itself
            r = subprocess.run([sys.executable, *cmd] if tool else [sys.executable, "-m", "rlpilot", *cmd],
                               capture_output=True, text=True, cwd=ROOT, check=True)
            if not tool:
                (RESULTS / file).write_text(r.stdout, encoding="utf-8")
            print(f"measured docs/results/{file}")
    pages = rendered_pages()
    stale = [pg for pg, (old, new) in pages.items() if old != new]
    if args.check:
        for pg in stale:
            print(f"{pg.relative_to(ROOT)}: a generated table differs from docs/results (python tools/render_docs.py)")
        return 1 if stale else 0
    for pg in stale:
        pg.write_text(pages[pg][1], encoding="utf-8")
        print(f"wrote {pg.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
