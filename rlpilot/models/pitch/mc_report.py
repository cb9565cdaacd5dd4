"""A pure-pitch Monte-Carlo run as text, markdown and a PNG of CDFs: the engine's
(rlpilot/evaluate/mc_report.py) with the pure-pitch figures."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rlpilot.evaluate import mc_report as engine
from rlpilot.models.pitch.montecarlo import FIGURE_SET

UNITS = FIGURE_SET.units


def table_rows(doc: dict[str, Any], column: str):
    return engine.table_rows(doc, column, FIGURE_SET)


def format_text(doc: dict[str, Any]) -> str:
    return engine.format_text(doc, FIGURE_SET)


def plot_cdfs(raw, path: str | Path) -> Path:
    return engine.plot_cdfs(raw, path, FIGURE_SET)


def markdown(doc: dict[str, Any]) -> str:
    return engine.markdown(doc, FIGURE_SET)
