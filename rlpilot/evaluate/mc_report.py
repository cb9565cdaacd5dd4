"""A Monte-Carlo run (rlpilot/evaluate/montecarlo.py) as text (percentile tables), as
markdown (docs/montecarlo.md) and as a PNG (the CDF of each figure, the controllers
overlaid), for any model's :class:`~rlpilot.evaluate.montecarlo.FigureSet`. matplotlib is
imported only to draw."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from rlpilot.evaluate.montecarlo import PERCENTILES, FigureSet


def _num(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isinf(v)):
        return "never"
    return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def table_rows(doc: dict[str, Any], column: str, fs: FigureSet) -> tuple[list[str], list[list[str]]]:
    """Headers and rows of one column's percentile table (one row per controller and figure):
    p50, p95, p99 [95 % interval], worst, and the worst plant."""
    heads = ["controller", "figure"] + [f"p{p:g} [95% CI]" for p in PERCENTILES] + ["worst", "worst plant (step)"]
    rows = []
    for label, st in doc["results"][column].items():
        for f in fs.figures:
            r = st[f]
            name, unit = fs.units[f]
            cells = [label, f"{name} [{unit}]"]
            for p in PERCENTILES:
                lo, hi = r[f"p{p:g}_ci"]
                cells.append(f"{_num(r[f'p{p:g}'])} [{_num(lo)}, {_num(hi)}]")
            cells += [_num(r["worst"]), f"{r['worst_case']['plant']} ({r['worst_case']['step']})"]
            rows.append(cells)
    return heads, rows


def bar_rows(doc: dict[str, Any], column: str, fs: FigureSet) -> tuple[list[str], list[list[str]]]:
    """Headers and rows of the share within the bar, and what the others missed."""
    heads = ["controller", "within bar [95% CI]", "plants"] + list(fs.miss_labels)
    rows = []
    for label, st in doc["results"][column].items():
        b = st["within_bar"]
        lo, hi = b["ci"]
        m = b["missing"]
        rows.append([label, f"{100 * b['share']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]", f"{b['plants']}/{b['of']}"]
                    + [f"{100 * m[k]:.1f} %" for k in fs.misses])
    return heads, rows


def format_text(doc: dict[str, Any], fs: FigureSet) -> str:
    """The run as terminal text: the distribution, then per column the tables."""
    from rlpilot.tables import render

    d = doc["distribution"]
    out = [f"Monte-Carlo, {fs.title}: {doc['plants']} plants, seed {doc['seed']}, stress {d['stress']:g}x "
           f"({doc['seconds']:.1f} s flying)", f"bar: {doc['bar']['text']}", ""]
    for column, what in doc["columns"].items():
        if column not in doc["results"]:
            continue
        out.append(render(*table_rows(doc, column, fs), align=["left", "left"] + ["right"] * 5,
                          title=f"{column}: {what}; a plant's figure is its {fs.per_plant}'s"))
        out.append("")
        out.append(render(*bar_rows(doc, column, fs), align=["left"] + ["right"] * (2 + len(fs.misses)),
                          title=f"{column}: share within the bar"))
        out.append("")
    return "\n".join(out).rstrip()


def plot_cdfs(raw: dict[str, dict[str, dict[str, np.ndarray]]], path: str | Path, fs: FigureSet) -> Path:
    """A PNG: one panel per figure and column, the empirical CDF over the plants of each
    controller (never-settled plants at the right edge, off the axis)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    columns = list(raw)
    nf = len(fs.figures)
    fig, axes = plt.subplots(len(columns), nf, figsize=(4.2 * nf, 3.4 * len(columns)), squeeze=False)
    for i, column in enumerate(columns):
        for j, f in enumerate(fs.figures):
            ax = axes[i, j]
            for label, figs in raw[column].items():
                v = np.sort(figs[f])
                y = np.arange(1, len(v) + 1) / len(v)
                fin = np.isfinite(v)
                ax.step(v[fin], y[fin], where="post", lw=1.2, label=label)
            name, unit = fs.units[f]
            ax.set_xlabel(f"{name} [{unit}] ({fs.per_plant} of a plant)")
            ax.set_ylabel(f"share of plants ({column})")
            ax.grid(alpha=0.3)
            if f in fs.symlog:
                ax.set_xscale("symlog", linthresh=fs.symlog[f])
            if i == 0 and j == 0:
                ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def markdown(doc: dict[str, Any], fs: FigureSet) -> str:
    """The run's tables in GitHub markdown (docs/montecarlo.md): per column the percentiles
    and the share within the bar."""
    out = []
    for column, what in doc["columns"].items():
        if column not in doc["results"]:
            continue
        for title, (heads, rows) in ((f"{column} ({what}): percentiles over the plants", table_rows(doc, column, fs)),
                                     (f"{column}: share within the bar", bar_rows(doc, column, fs))):
            out += [f"**{title}**", "", "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
            out += ["| " + " | ".join(r) + " |" for r in rows]
            out.append("")
    return "\n".join(out).rstrip() + "\n"


def write_run(args: Any, doc: dict[str, Any], raw: dict[str, Any], stem: str,
              fs: FigureSet) -> int:
    """``OUT/STEM.json`` and (unless ``--no-plot``) ``OUT/STEM.png``; the tables printed
    (``--json``: the JSON)."""
    from rlpilot.evaluate.report import dumps

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    doc["json"] = str(out / f"{stem}.json")
    if not args.no_plot:
        doc["png"] = str(plot_cdfs(raw, out / f"{stem}.png", fs))
    text = dumps(doc)
    Path(doc["json"]).write_text(json.dumps(json.loads(text), indent=1) + "\n", encoding="utf-8")
    if args.json:
        sys.stdout.write(text + "\n")
    else:
        sys.stdout.write(format_text(doc, fs) + f"\nwrote {doc['json']}"
                         + (f"\nwrote {doc['png']}" if "png" in doc else "") + "\n")
    return 0
