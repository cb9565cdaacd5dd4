"""Reading saved recordings back (tests, tools) and merging per-process files (imports rerun).

``read_recording`` uses rerun's own reader (``rerun.chunk.RrdReader``, rerun ≥ 0.30);
``merge_recordings`` uses rerun's CLI (``rerun rrd merge``), which combines stores with the
same application and recording id into one recording.
"""

from __future__ import annotations

import os
import subprocess
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from rerun.chunk import RrdReader

from rlpilot import viz as _v

# the data component of each archetype we log, in order of preference
_DATA_COLUMNS = ("Scalars:scalars", "TextLog:text", "TextDocument:text")


def recordings_in(path: str | os.PathLike[str]) -> list[tuple[str, str]]:
    """``[(application_id, recording_id), ...]`` of the recording stores in an .rrd file."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
    return [(s.application_id, s.recording_id) for s in reader.recordings()]


def blueprint_views(path: str | os.PathLike[str]) -> list[list[str]]:
    """The view names of every layout (blueprint store) in an .rrd file, in file order
    (the last one is the one the viewer makes active)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
    out: list[list[str]] = []
    for bp in reader.blueprints():
        names: list[tuple[bytes, str]] = []
        for chunk in reader.stream(store=bp):
            rb = chunk.to_record_batch()
            if "ViewBlueprint:display_name" not in rb.schema.names:
                continue
            rows = rb.column("rerun.controls.RowId").to_pylist()
            for row, v in zip(rows, rb.column("ViewBlueprint:display_name").to_pylist()):
                if v:
                    names.append((row, v[0] if isinstance(v, list) else v))
        out.append([n for _, n in sorted(names)])
    return out


def timelines_in(path: str | os.PathLike[str]) -> set[str]:
    """The timelines of the temporal data in an .rrd file (e.g. sim_time, wall_time)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
    return {name for c in reader.stream() if not c.is_static for name in c.timeline_names}


def read_recording(path: str | os.PathLike[str], *, recording_id: str | None = None,
                   timeline: str = _v.TIMELINE) -> dict[str, tuple[np.ndarray, Any]]:
    """``{entity_path: (times_s, values)}`` of one recording in an .rrd file.

    Entity paths are written without the leading slash (``"sim/theta_deg"``), as in
    :mod:`rlpilot.viz`. ``times_s`` is a float array of ``timeline`` in seconds (NaN for
    static data), sorted; ``values`` is a float array for scalar entities and a list of str
    for text logs and documents. Entities that carry only styling are left out.
    ``recording_id`` picks a store when the file holds several (default: the only one;
    an error if there are several).
    """
    with warnings.catch_warnings():  # files saved by `rerun --save` have no footer: fine here
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
    stores = reader.recordings()
    if not stores:
        raise ValueError(f"expected a recording in {path}, found none")
    if recording_id is None:
        if len({s.recording_id for s in stores}) > 1:
            ids = sorted(s.recording_id for s in stores)
            raise ValueError(f"{path} holds several recordings {ids}; pass recording_id=")
        store = stores[0]
    else:
        matches = [s for s in stores if s.recording_id == str(recording_id)]
        if not matches:
            ids = sorted(s.recording_id for s in stores)
            raise ValueError(f"expected recording {recording_id!r} in {path}, found {ids}")
        store = matches[0]

    parts: dict[str, list[tuple[bytes, np.ndarray, list[Any] | np.ndarray]]] = {}
    for chunk in reader.stream(store=store):
        rb = chunk.to_record_batch()
        names = rb.schema.names
        col = next((c for c in _DATA_COLUMNS if c in names), None)
        if col is None:
            continue
        n = rb.num_rows
        if timeline in names:
            t = rb.column(timeline).cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9
        else:
            t = np.full(n, np.nan)
        # RowIds are time-ordered (TUIDs): the first one orders chunks by log order
        first_row = rb.column("rerun.controls.RowId")[0].as_py() if (
            n and "rerun.controls.RowId" in names) else b""
        data = rb.column(col)
        if col == "Scalars:scalars":
            # one scalar per row; NaN where a row holds none
            lens = pc.list_value_length(data).fill_null(0).to_numpy(zero_copy_only=False)
            flat = pc.list_flatten(data).to_numpy(zero_copy_only=False).astype(float)
            vals = np.full(n, np.nan)
            starts = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(int)
            has = lens > 0
            vals[has] = flat[starts[has]]
        else:
            vals = [(x[0] if isinstance(x, list) and x else x) for x in data.to_pylist()]
        parts.setdefault(chunk.entity_path.lstrip("/"), []).append((first_row, t, vals))

    out: dict[str, tuple[np.ndarray, Any]] = {}
    for path_, chunks in parts.items():
        chunks.sort(key=lambda c: c[0])
        t = np.concatenate([c[1] for c in chunks])
        # by time (static first), ties in log order
        order = np.argsort(np.where(np.isnan(t), -np.inf, t), kind="stable")
        if all(isinstance(c[2], np.ndarray) for c in chunks):
            out[path_] = (t[order], np.concatenate([c[2] for c in chunks])[order])
        else:
            vals_l = [v for c in chunks for v in c[2]]
            out[path_] = (t[order], [vals_l[i] for i in order])
    return out


def read_entity(path: str | os.PathLike[str], entity: str, *, recording_id: str | None = None,
                timeline: str = _v.TIMELINE) -> dict[str, tuple[np.ndarray, list[Any]]]:
    """Every component logged on ``entity`` (e.g. ``"world/aircraft/body"``) of one recording:
    ``{"Transform3D:quaternion": (times_s, [row, ...]), ...}``, each row as rerun stores it
    (a list of the row's instances), sorted by time (static rows first, time NaN)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
    stores = reader.recordings()
    if recording_id is not None:
        stores = [s for s in stores if s.recording_id == str(recording_id)]
    if not stores:
        raise ValueError(f"expected a recording{'' if recording_id is None else ' ' + repr(recording_id)} "
                         f"in {path}, found none")
    want = "/" + entity.lstrip("/")
    found: dict[str, list[tuple[float, Any]]] = {}
    for chunk in reader.stream(store=stores[0]):
        if chunk.entity_path != want:
            continue
        rb = chunk.to_record_batch()
        names = rb.schema.names
        n = rb.num_rows
        t = (rb.column(timeline).cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9
             if timeline in names else np.full(n, np.nan))
        for name in names:
            if ":" in name:
                found.setdefault(name, []).extend(zip(t.tolist(), rb.column(name).to_pylist()))
    out: dict[str, tuple[np.ndarray, list[Any]]] = {}
    for name, rows in found.items():
        rows.sort(key=lambda r: -np.inf if np.isnan(r[0]) else r[0])
        out[name] = (np.array([r[0] for r in rows], dtype=float), [r[1] for r in rows])
    return out


def rerun_cli() -> str:
    """Path of the ``rerun`` CLI (PATH, else next to this interpreter)."""
    exe = _v.rerun_executable()
    if exe is None:
        raise FileNotFoundError("expected the `rerun` CLI (from rerun-sdk) on PATH or next "
                                "to the Python interpreter, found none")
    return exe


def merge_recordings(paths: list[str | os.PathLike[str]], out_path: str | os.PathLike[str],
                     *, timeout_s: float = 120.0) -> None:
    """Merge .rrd files into ``out_path`` with ``rerun rrd merge`` (same ids → one recording)."""
    if not paths:
        raise ValueError("expected at least one .rrd file to merge, got none")
    for p in paths:
        if not Path(p).is_file():
            raise FileNotFoundError(f"expected an .rrd file at {p}, found none")
    env = dict(os.environ, RERUN_ANALYTICS="false")
    cmd = [rerun_cli(), "rrd", "merge", *[str(p) for p in paths], "-o", str(out_path)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env,
                         stdin=subprocess.DEVNULL)
    if res.returncode != 0:
        tail = (res.stderr or res.stdout).strip().splitlines()[-3:]
        raise RuntimeError(f"`rerun rrd merge` failed (exit {res.returncode}): {' | '.join(tail)}")
