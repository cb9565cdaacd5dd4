"""What every model's report shares: JSON, table cells, file names and writing a figure.

The tables and figures of a model are its evaluation layer's (``model.evaluation``); the
step-response ones are :mod:`rlpilot.evaluate.step_report`. Only the standard library and
numpy here; :func:`pyplot` imports matplotlib (Agg backend) when called, so importing this
module stays light.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

from rlpilot.evaluate.runner import jsonable


def cell(v: Any, spec: str) -> str:
    """One table cell: '-' when not applicable, 'never' for an infinite time."""
    if v is None:
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "never"
    return spec.format(v)


def dumps(obj: Any) -> str:
    return json.dumps(jsonable(obj), indent=None, sort_keys=False, allow_nan=False)


def safe_name(name: str) -> str:
    """A file-name-safe version of a controller name."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "controller"


def pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path, dpi: int = 90) -> Path:
    """Write ``fig`` to ``path`` (its folder made), close it; the path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    pyplot().close(fig)
    return out


def traces_figure(results: Any, rows: int, height: float):
    """(the results with traces, the figure, its ``rows`` axes sharing the time axis) of a
    model's per-case plot; a one-line ValueError where no result kept its trace."""
    rs = [r for r in results if r.trace is not None]
    if not rs:
        raise ValueError("expected results with traces to plot (keep_traces=True), got none")
    fig, axes = pyplot().subplots(rows, 1, figsize=(10, height), sharex=True)
    return rs, fig, axes


def finish_traces_figure(fig, axes, labels: Any, title: str, path: str | Path) -> Path:
    """Label and grid each axis, the time axis and the title; write the PNG."""
    for ax, lab in zip(axes, labels):
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    return save_figure(fig, path, dpi=80)
