"""Buffered scalar series (imports rerun): the per-frame calls append floats to lists, and
:meth:`SeriesGroup.send` hands them to rerun as columns (``send_columns``), on ``sim_time``
and, where the frames carried one, the wall clock."""

from __future__ import annotations

from typing import Any

import numpy as np
import rerun as rr

from rlpilot import viz as _v


class SeriesGroup:
    """Scalar series that share their times (one TimeColumn per flush).

    ``times`` are sim_time seconds; ``walls`` (seconds since the epoch, ``time.time()``)
    are either one per time or empty (whole traces from eval carry no wall clock).
    """

    __slots__ = ("paths", "times", "walls", "values")

    def __init__(self, *paths: str) -> None:
        self.paths = paths
        self.times: list[float] = []
        self.walls: list[float] = []
        self.values: tuple[list[float], ...] = tuple([] for _ in paths)

    def send(self, stream: rr.RecordingStream) -> None:
        if not self.times:
            return
        ns = np.asarray(self.times, dtype=np.float64) * 1e9
        indexes = [rr.TimeColumn(_v.TIMELINE, duration=np.rint(ns).astype(np.int64).view("m8[ns]"))]
        if len(self.walls) == len(self.times):
            indexes.append(rr.TimeColumn(_v.WALL_TIMELINE,
                                         timestamp=np.asarray(self.walls, dtype=np.float64)))
        for path, vals in zip(self.paths, self.values):
            stream.send_columns(path, indexes=indexes,
                                columns=rr.Scalars.columns(scalars=np.asarray(vals, np.float64)))
        self.times = []
        self.walls = []
        self.values = tuple([] for _ in self.paths)

    def extend(self, t: np.ndarray, cols: list[np.ndarray]) -> None:
        """Whole arrays at once (no wall clock)."""
        self.times.extend(t.tolist())
        for vals, c in zip(self.values, cols):
            vals.extend(c.tolist())


def as_array(x: Any, n: int) -> np.ndarray:
    """``x`` as ``n`` floats (a scalar is repeated); ValueError on another length."""
    a = np.asarray(x, dtype=np.float64).ravel()
    if a.size == 1 and n != 1:
        a = np.full(n, float(a[0]))
    if a.size != n:
        raise ValueError(f"expected {n} values (one per time), got {a.size}")
    return a
