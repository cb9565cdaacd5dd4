"""What the two link processes (``rlpilot sitl``, ``rlpilot autopilot``) share around
their loops: the common arguments, checks that run before anything flies, the trace,
the Rerun recording, signal handling and the files written at exit.

It sits below both processes (:mod:`rlpilot.sitl` and :mod:`rlpilot.autopilot` import it;
neither imports the other) and above :mod:`rlpilot.sim` (the aircraft configuration both read),
:mod:`rlpilot.link` and :mod:`rlpilot.viz`.

Every bad argument or file is a :class:`~rlpilot.errors.CliError` (one line) raised by
:meth:`LinkProcess.prepare`, before a socket is opened: an unwritable ``--stats`` or
``--trace`` path fails at start, not after the flight with its data lost.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator

from rlpilot import viz
from rlpilot.errors import CliError
from rlpilot.link.messages import LinkError
from rlpilot.link.signing import Signing, load_signing_key
from rlpilot.link.trace import TraceWriter, check_trace_path
from rlpilot.sim.aircraft import AircraftConfig, ConfigError, default_config, load_config


def add_process_arguments(p: argparse.ArgumentParser, role: str) -> None:
    """``--aircraft``, ``--signing-key``, ``--trace``, ``--stats`` and the ``--rerun-*`` flags."""
    p.add_argument("--aircraft", metavar="TOML", default=None,
                   help="aircraft configuration: the servo's limits and PWM calibration, the pitch "
                        "envelope, ... (default: the shipped seed aircraft; give both processes the same); "
                        "--model 6dof also takes seed or jsbsim:NAME (an aircraft the jsbsim wheel ships, "
                        "e.g. jsbsim:c172p)")
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing on every link: passphrase on the file's first line")
    p.add_argument("--trace", metavar="PATH", help="write a per-frame trace (.csv or .npz) at exit")
    p.add_argument("--stats", metavar="PATH", help=f"write the {role}'s counters (JSON) at exit")
    viz.add_rerun_arguments(p)


def check_number(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False) -> float:
    """``value`` as a float within [lo, hi] (or (lo, hi] with ``lo_open``), else ValueError."""
    ok = isinstance(value, (int, float)) and math.isfinite(value) and \
        (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise ValueError(f"expected {name} in {rng}, got {value!r}")
    return float(value)


def check_output_path(path: str | os.PathLike[str], flag: str) -> Path:
    """A file we can write at exit: its directory exists, it is no directory, and it can
    be opened for writing now (a new file is created and removed again)."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"expected {flag} to name a file, got the directory {str(p)!r}")
    if not p.parent.is_dir():
        raise ValueError(f"expected {flag} in an existing directory, got {str(p)!r} "
                         f"({p.parent} does not exist)")
    existed = p.exists()
    try:
        with open(p, "a", encoding="utf-8"):
            pass
    except OSError as exc:
        raise ValueError(f"expected a writable {flag} path, got {str(p)!r} ({exc.strerror})") from None
    if not existed:
        p.unlink(missing_ok=True)
    return p


class LinkProcess:
    """The shared start and end of a link process (see the module docstring)."""

    def __init__(self, args: argparse.Namespace, role: str, trace_columns: tuple[str, ...]):
        self.args = args
        self.role = role
        self.trace_columns = trace_columns
        self.cfg: AircraftConfig = default_config()
        self.aircraft_name: str | None = None
        self.signing: Signing | None = None
        self.trace: TraceWriter | None = None
        self.rec = None

    def check_aircraft(self, flight) -> None:
        """A ``jsbsim:NAME`` aircraft only for a model that flies one (its flight layer's
        ``JSBSIM_AIRCRAFT``); CliError (one line) otherwise."""
        name = self.aircraft_name
        if name is not None and name != "seed" and not getattr(flight, "JSBSIM_AIRCRAFT", False):
            raise CliError(f"expected --aircraft TOML (an rlpilot aircraft file) for this model, got {name!r} "
                           "(a JSBSim aircraft flies with --model 6dof)")

    def prepare(self) -> None:
        """Every check that needs no socket: files, paths, the signing key."""
        a = self.args
        try:
            name = a.aircraft
            #: ``seed`` or ``jsbsim:NAME`` (a 6-DOF aircraft: the seed's configuration file): None for a file
            self.aircraft_name = name if name and (name == "seed" or name.startswith("jsbsim:")) else None
            self.cfg = load_config(name) if name and self.aircraft_name is None else default_config()
            if a.trace:
                check_trace_path(a.trace)
                check_output_path(a.trace, "--trace")
            if a.stats:
                check_output_path(a.stats, "--stats")
            if a.rerun_save:
                viz.check_save_path(a.rerun_save)
            self.signing = Signing(load_signing_key(a.signing_key)) if a.signing_key else None
        except (ConfigError, LinkError, ValueError, viz.RecordingError) as exc:
            raise CliError(str(exc)) from None

    def open_outputs(self, frame_sinks: list, to_row: Callable[[Any], tuple] | None) -> None:
        """The trace (rows from ``to_row(frame)``) and the Rerun recording."""
        if self.args.trace and to_row is not None:
            self.trace = TraceWriter(self.args.trace, self.trace_columns)
            rows = self.trace.rows
            frame_sinks.append(lambda f: rows.append(to_row(f)))
        try:
            self.rec = viz.open_recording(self.args, role=self.role)
        except viz.RecordingError as exc:
            raise CliError(str(exc)) from None

    @contextmanager
    def stoppable(self, stop: Callable[[], None]) -> Iterator[None]:
        """SIGTERM and SIGINT call ``stop()`` (the loop ends at its next pass)."""
        old = {s: signal.signal(s, lambda signum, frame: stop()) for s in (signal.SIGTERM, signal.SIGINT)}
        try:
            yield
        finally:
            for s, h in old.items():
                signal.signal(s, h)

    def finish(self, stats: dict, t_end_s: float, summary: str) -> None:
        """Write the trace and the stats, close the recording with a last event."""
        if self.rec is not None:
            self.rec.log_event(t_end_s, summary)
            self.rec.close()
        if self.trace is not None:
            self.trace.write()
        if self.args.stats:
            Path(self.args.stats).write_text(json.dumps(stats, indent=1), encoding="utf-8")
