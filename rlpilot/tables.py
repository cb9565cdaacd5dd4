"""Tables, rendered in one place: terminal text (through rich) and markdown (for Rerun's
figures document).

- :func:`render` - a plain-text table (column headers, a rule, right-aligned numbers by
  default), the one renderer for ``rlpilot eval``, ``rlpilot demo`` and the benchmarks;
- :func:`to_markdown` - rows, columns or named rows as a GitHub markdown table.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any


def render(headers: Sequence[str], rows: Iterable[Sequence[Any]], *, align: str | Sequence[str] = "right",
           title: str | None = None, rule_before_last: bool = False) -> str:
    """A plain-text table: ``headers``, a rule, one line per row (cells already formatted as
    text or numbers, shown with ``str``). ``align``: one of left/right/center for every
    column or one per column. ``rule_before_last`` draws a rule above the last row (a total
    or worst-case row). No colour, no box: the text is the same on a terminal and in a file.
    """
    from rich.box import Box
    from rich.console import Console
    from rich.table import Table

    heads = [str(h) for h in headers]
    aligns = [align] * len(heads) if isinstance(align, str) else list(align)
    if len(aligns) != len(heads):
        raise ValueError(f"expected {len(heads)} alignments, got {len(aligns)}")
    rules = Box("    \n    \n -  \n    \n -  \n -  \n    \n    \n", ascii=True)  # dashes under the header
    t = Table(box=rules, show_edge=False, pad_edge=False, title=title, title_justify="left",
              title_style=None, header_style=None, padding=(0, 1, 0, 0), collapse_padding=True)
    for h, a in zip(heads, aligns):
        t.add_column(h, justify=a, no_wrap=True)
    body = [[str(c) for c in r] for r in rows]
    for i, r in enumerate(body):
        if len(r) != len(heads):
            raise ValueError(f"expected {len(heads)} cells per row, got {len(r)} in row {i}")
        t.add_row(*r, end_section=rule_before_last and i == len(body) - 2)
    console = Console(width=10_000, color_system=None, force_terminal=False, record=True,
                      file=_Null(), emoji=False, highlight=False, markup=False)
    console.print(t)
    lines = [ln.rstrip() for ln in console.export_text().splitlines()]
    while lines and not lines[-1]:
        lines.pop()
    return "\n".join(lines)


class _Null:
    def write(self, _s: str) -> int:
        return 0

    def flush(self) -> None:
        pass


def _md_cell(v: Any) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "–"
        return f"{v:.4g}"
    return str(v)


def to_markdown(table: Mapping[str, Any] | Iterable[Mapping[str, Any]]) -> str:
    """Render rows / columns / named rows as a GitHub markdown table."""
    rows: list[dict[str, Any]]
    if isinstance(table, Mapping):
        vals = list(table.values())
        if vals and all(isinstance(v, Mapping) for v in vals):
            rows = [{"": k, **dict(v)} for k, v in table.items()]
        elif vals and all(isinstance(v, (list, tuple)) or hasattr(v, "__len__") and
                          not isinstance(v, str) for v in vals):
            n = max(len(v) for v in vals)
            rows = [{k: (v[i] if i < len(v) else "") for k, v in table.items()} for i in range(n)]
        else:
            rows = [dict(table)]
    else:
        rows = [dict(r) for r in table]
    if not rows:
        return "(no rows)\n"
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    lines = ["| " + " | ".join(str(k) for k in keys) + " |",
             "|" + "|".join("---" for _ in keys) + "|"]
    lines += ["| " + " | ".join(_md_cell(r.get(k, "")) for k in keys) + " |" for r in rows]
    return "\n".join(lines) + "\n"
