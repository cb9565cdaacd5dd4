"""Per-frame traces of the link processes (``--trace PATH`` on sitl and autopilot).

A trace is a table of named float columns, one row per control frame, written as CSV
(header line, then rows) or ``.npz`` (one array per column) by the file's extension.
``t_s`` (simulated time of the frame) is always the first column.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

SUFFIXES = (".csv", ".npz")


def check_trace_path(path: str | Path) -> Path:
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise ValueError(f"expected a trace path ending in {' or '.join(SUFFIXES)}, got {str(p)!r}")
    return p


class TraceWriter:
    """Collects rows in memory and writes them once at the end (cheap per frame)."""

    def __init__(self, path: str | Path, columns: tuple[str, ...]):
        self.path = check_trace_path(path)
        self.columns = columns
        self.rows: list[tuple[float, ...]] = []

    def append(self, row: tuple[float, ...]) -> None:
        self.rows.append(row)

    def write(self) -> Path:
        data = np.asarray(self.rows, dtype=float).reshape(-1, len(self.columns))
        write_trace(self.path, {c: data[:, i] for i, c in enumerate(self.columns)})
        return self.path


def write_trace(path: str | Path, columns: dict[str, np.ndarray]) -> None:
    p = check_trace_path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp" + p.suffix)
    if p.suffix.lower() == ".npz":
        with open(tmp, "wb") as f:
            np.savez(f, **{k: np.asarray(v, dtype=float) for k, v in columns.items()})
    else:
        names = list(columns)
        arr = np.column_stack([np.asarray(columns[n], dtype=float) for n in names]) if names else np.zeros((0, 0))
        np.savetxt(tmp, arr, delimiter=",", header=",".join(names), comments="", fmt="%.10g")
    tmp.replace(p)


def read_trace(path: str | Path) -> dict[str, np.ndarray]:
    p = check_trace_path(path)
    if p.suffix.lower() == ".npz":
        with np.load(p) as z:
            return {k: np.asarray(z[k]) for k in z.files}
    with open(p, encoding="utf-8") as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        return {h: np.zeros(0) for h in header}
    return {h: data[:, i] for i, h in enumerate(header)}
