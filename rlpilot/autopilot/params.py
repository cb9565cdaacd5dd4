"""The autopilot's parameters: the settings a ground station reads and writes with the
MAVLink parameter protocol (PARAM_REQUEST_LIST / _READ / PARAM_SET → PARAM_VALUE).

ArduPilot-style names (at most 16 characters), float32 values, each with a range, and
cross-parameter rules (``THR_MIN`` below ``THR_MAX``); a set outside them is refused
before anything is stored, and the value in force stays. A command-line flag sets a
parameter's start value (``rlpilot autopilot --help`` names the parameter beside each
flag); ``--params FILE`` loads the file over the defaults (explicit flags win over the
file) and saves the accepted sets to it, in MAVProxy's ``NAME VALUE`` format (``param
save`` / ``param load`` read and write the same).

Saving, as the autopilot process does it (:meth:`Params.start_writer`): a set takes effect
at once in memory; a writer thread saves the latest values at most once per
``SAVE_PERIOD_S`` (a PARAM_SET flood costs one file write a second, and a slow disk never
stalls the loop), and :meth:`Params.flush` writes what is pending at exit. Each save is
atomic: a new temporary file in FILE's directory (created with O_EXCL|O_NOFOLLOW, so no
pre-existing ``FILE.tmp`` or link is followed), fsynced, renamed over FILE, the directory
fsynced. A failed save (disk full, directory gone) never ends the process: the values stay
in force, only the file is stale; it is reported through :attr:`Params.report` (the
autopilot's STATUSTEXT) on the loop's thread (:meth:`Params.deliver`), and the next set
tries again. Without a writer (a library use), a set saves at once, with the same report.
"""

from __future__ import annotations

import collections
import errno
import logging
import math
import os
import struct
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Mapping

from rlpilot.errors import bounded_repr, read_small_file, write_atomic

log = logging.getLogger("rlpilot.autopilot")

MAX_FILE_BYTES = 1 << 20
SAVE_PERIOD_S = 1.0     # at most one file write per period while sets keep coming
FLUSH_TIMEOUT_S = 5.0   # how long an exit waits for the last save


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ``name`` (≤ 16 characters), its range [lo, hi], unit and meaning,
    and the command-line flag that sets its start value (if any)."""

    name: str
    default: float
    lo: float
    hi: float
    unit: str
    doc: str
    flag: str | None = None

    def __post_init__(self) -> None:
        if not (0 < len(self.name) <= 16 and self.name.isascii()):
            raise ValueError(f"expected a parameter name of 1..16 ASCII characters, got {bounded_repr(self.name)}")
        if not (self.lo <= self.default <= self.hi):
            raise ValueError(f"{self.name}: expected a default in {self.lo:g}..{self.hi:g}, got {self.default!r}")


@dataclass(frozen=True)
class Below:
    """A cross-parameter rule: ``lo``'s value stays strictly below ``hi``'s (ArduPlane's
    THR_MIN < THR_MAX: a throttle band of zero width, or upside down, is refused)."""

    lo: str
    hi: str

    def check(self, values: Mapping[str, float]) -> str | None:
        a, b = values.get(self.lo), values.get(self.hi)
        if a is None or b is None or a < b:
            return None
        return f"expected {self.lo} < {self.hi}, got {a:g} >= {b:g}"


def air_data_specs(cfg, note: str = "", v_range: tuple[float, float] | None = None,
                   cruise_m_s: float | None = None) -> tuple[ParamSpec, ...]:
    """The parameters of a model with air data and a throttle (``cfg`` an AircraftConfig):
    ARSPD_FBW_MIN/MAX (what DO_CHANGE_SPEED is clamped to: ``v_range``, default the aircraft
    file's envelope, each end on its side of ``cruise_m_s``, default its flight condition) and
    THR_MIN/MAX/SLEWRATE, each doc ending with ``note``."""
    v = cfg.flight_condition.airspeed_m_s if cruise_m_s is None else cruise_m_s
    lo, hi = (cfg.envelope.airspeed_min_m_s, cfg.envelope.airspeed_max_m_s) if v_range is None else v_range
    rate = 100.0 * cfg.throttle.rate_limit_per_s
    return (
        ParamSpec("ARSPD_FBW_MIN", min(lo, v), min(lo, v), v, "m/s", f"airspeed envelope, low end{note}"),
        ParamSpec("ARSPD_FBW_MAX", max(hi, v), v, max(hi, v), "m/s", f"airspeed envelope, high end{note}"),
        ParamSpec("THR_MIN", 0.0, 0.0, 100.0, "%", f"throttle command floor{note}"),
        ParamSpec("THR_MAX", 100.0, 0.0, 100.0, "%", f"throttle command ceiling{note}"),
        ParamSpec("THR_SLEWRATE", rate, 1.0, rate, "%/s", f"throttle command rate limit{note}"),
    )


class ParamsFileError(ValueError):
    """The parameter file cannot be written (one line); ``code`` the errno's name (ENOSPC)."""

    def __init__(self, path: Path, exc: OSError):
        super().__init__(f"params: save to {path} failed ({exc.strerror or type(exc).__name__})")
        self.code = errno.errorcode.get(exc.errno or 0, type(exc).__name__)


def f32(v: float) -> float:
    """``v`` as the float32 a PARAM_VALUE carries (what a ground station sees); beyond
    float32's range, ±inf (which no range admits)."""
    try:
        return struct.unpack("<f", struct.pack("<f", v))[0]
    except OverflowError:
        return math.copysign(math.inf, v)


class Params:
    """The parameter table: values by name and index, checked sets, persistence."""

    def __init__(self, specs: list[ParamSpec], path: str | os.PathLike[str] | None = None,
                 rules: Iterable[Below] = ()):
        self.specs = {s.name: s for s in specs}
        self.order = [s.name for s in specs]
        self.values = {s.name: float(s.default) for s in specs}
        self.path = Path(path) if path is not None else None
        self.rules = tuple(r for r in rules if r.lo in self.specs and r.hi in self.specs)
        self.listeners: list[Callable[[str, float], None]] = []
        #: ``report(text, severity)``: a save's failure (and recovery) for the ground station,
        #: called on the thread that calls :meth:`deliver` (the loop's); None: logged only
        self.report: Callable[[str, str], None] | None = None
        self.saves = 0          # files written
        self.save_errors = 0    # saves that failed
        self._reports: collections.deque[tuple[str, str]] = collections.deque(maxlen=16)
        self._failing = False
        self._writer: _Writer | None = None

    def __len__(self) -> int:
        return len(self.order)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def index(self, name: str) -> int:
        return self.order.index(name)

    # ------------------------------------------------------------------ checks
    def check_value(self, name: str, value: float) -> str | None:
        """``None`` if ``value`` is within ``name``'s own range, else why not (one line)."""
        spec = self.specs.get(name)
        if spec is None:
            return f"no parameter {bounded_repr(name, 20)}"
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            return f"{name}: expected a finite number, got {bounded_repr(value, 20)}"
        # a ground station sends float32: compare at that precision
        if not f32(spec.lo) <= f32(value) <= f32(spec.hi):
            return f"{name}: expected {spec.lo:g}..{spec.hi:g} {spec.unit}, got {value:g}"
        return None

    def check_rules(self, values: Mapping[str, float]) -> str | None:
        """``None`` if ``values`` keep every cross-parameter rule, else the first broken one."""
        for rule in self.rules:
            why = rule.check(values)
            if why is not None:
                return why
        return None

    def check(self, name: str, value: float) -> str | None:
        """``None`` if ``name`` may take ``value`` now (its range, then the rules with the
        other values in force), else why not (one line)."""
        why = self.check_value(name, value)
        if why is None and self.rules:
            why = self.check_rules({**self.values, name: min(max(float(value), self.specs[name].lo),
                                                             self.specs[name].hi)})
        return why

    def set(self, name: str, value: float, save: bool = True) -> str | None:
        """Set a value (tell the listeners, save); the reason if refused (nothing stored)."""
        why = self.check(name, value)
        if why is not None:
            return why
        self._store(name, value)
        if save and self.path is not None:
            if self._writer is not None:
                self._writer.request()
            else:
                self._save_reporting(dict(self.values))
                self.deliver()
        return None

    def _store(self, name: str, value: float) -> None:
        spec = self.specs[name]
        value = min(max(float(value), spec.lo), spec.hi)
        self.values[name] = value
        for fn in self.listeners:
            fn(name, value)

    # ------------------------------------------------------------------ saving
    def start_writer(self, period_s: float = SAVE_PERIOD_S) -> None:
        """Save from a writer thread, at most once per ``period_s`` (the autopilot process)."""
        if self._writer is None and self.path is not None:
            self._writer = _Writer(self, period_s)

    def flush(self, timeout_s: float = FLUSH_TIMEOUT_S) -> bool:
        """Write what a set left pending now and wait for it (at most ``timeout_s``);
        deliver the reports. False if a save was still running at the timeout. A file
        left stale by a failed save is written again."""
        if self._failing and self.path is not None:
            if self._writer is not None:
                self._writer.request()
            else:
                self._save_reporting(dict(self.values))
        done = self._writer.flush(timeout_s) if self._writer is not None else True
        if not done:
            log.warning("params: the save to %s still runs after %g s", self.path, timeout_s)
        self.deliver()
        return done

    def close(self, timeout_s: float = FLUSH_TIMEOUT_S) -> None:
        """Flush, then end the writer thread (sets save at once again)."""
        self.flush(timeout_s)
        w, self._writer = self._writer, None
        if w is not None:
            w.stop(timeout_s)

    def deliver(self) -> None:
        """Hand the writer's reports to :attr:`report` (call from the loop's thread)."""
        while self._reports:
            text, severity = self._reports.popleft()
            if self.report is not None:
                self.report(text, severity)

    def text(self, values: Mapping[str, float] | None = None) -> str:
        values = self.values if values is None else values
        width = max(len(n) for n in self.order)
        return "".join(f"{n:<{width}} {f32(values[n]):.9g}\n" for n in self.order)

    def save(self, values: Mapping[str, float] | None = None) -> None:
        """Write the file now, atomically; ParamsFileError (one line) if it cannot be."""
        if self.path is not None:
            self._write(self.text(values))

    def _write(self, text: str) -> None:
        try:
            write_atomic(self.path, text)
        except OSError as exc:
            raise ParamsFileError(self.path, exc) from None

    def _save_reporting(self, values: Mapping[str, float]) -> None:
        """Save ``values``; a failure is logged and queued for :meth:`deliver`, never raised."""
        try:
            self.save(values)
        except ParamsFileError as exc:
            self.save_errors += 1
            self._failing = True
            log.warning("%s: values in force, file not updated", exc)
            self._reports.append((f"params: save failed ({exc.code}), values in force", "warning"))
            return
        self.saves += 1
        if self._failing:
            self._failing = False
            log.info("params: saved to %s again", self.path)
            self._reports.append(("params: saved to file again", "notice"))

    # ------------------------------------------------------------------ loading
    def load(self, path: str | os.PathLike[str], keep: frozenset[str] = frozenset()) -> int:
        """Apply a ``NAME VALUE`` file (``#`` comments, blank lines allowed; names not in
        ``keep``); returns how many values it set. ValueError (one line) for a bad file:
        not a regular file of at most 1 MiB (checked before reading), a bad line, a value
        out of range, or values that together break a rule; then nothing is applied."""
        p = Path(path)
        raw = read_small_file(p, MAX_FILE_BYTES, "a parameter file (NAME VALUE lines)")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"{p}: expected UTF-8 NAME VALUE lines, got byte 0x{raw[exc.start]:02x} at offset "
                             f"{exc.start}") from None
        new: dict[str, float] = {}
        for lineno, line_raw in enumerate(text.splitlines(), 1):
            line = line_raw.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.replace(",", " ").split()
            if len(parts) != 2:
                raise ValueError(f"{p}:{lineno}: expected 'NAME VALUE', got {bounded_repr(line_raw.strip())}")
            name, value_s = parts
            try:
                value = float(value_s)
            except ValueError:
                raise ValueError(f"{p}:{lineno}: {bounded_repr(name, 20)}: expected a number, got "
                                 f"{bounded_repr(value_s, 30)}") from None
            if name in keep:
                continue
            why = self.check_value(name, value)
            if why is not None:
                raise ValueError(f"{p}:{lineno}: {why}")
            new[name] = value
        why = self.check_rules({**self.values, **new})
        if why is not None:
            raise ValueError(f"{p}: {why}")
        for name, value in new.items():
            self._store(name, value)
        return len(new)


class _Writer:
    """The writer thread: saves the table's latest values, at most once per period."""

    def __init__(self, params: Params, period_s: float):
        self.params = params
        self.period_s = period_s
        self.cond = threading.Condition()
        self.dirty = False     # a set is not on file yet
        self.busy = False      # a save runs now
        self.urgent = False    # flush: save now, no coalescing wait
        self.stopping = False
        self.last = -math.inf  # when the last save ended
        self.thread = threading.Thread(target=self._run, name="rlpilot-params", daemon=True)
        self.thread.start()

    def request(self) -> None:
        with self.cond:
            self.dirty = True
            self.cond.notify_all()

    def flush(self, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        with self.cond:
            self.urgent = True
            self.cond.notify_all()
            while self.dirty or self.busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.cond.wait(left)
            self.urgent = False
            return not (self.dirty or self.busy)

    def stop(self, timeout_s: float) -> None:
        with self.cond:
            self.stopping = True
            self.cond.notify_all()
        self.thread.join(timeout_s)

    def _run(self) -> None:
        cond = self.cond
        with cond:
            while True:
                while not self.dirty and not self.stopping:
                    cond.wait()
                if not self.dirty:
                    return
                while not (self.urgent or self.stopping):  # coalesce the sets of one period
                    wait = self.last + self.period_s - time.monotonic()
                    if wait <= 0:
                        break
                    cond.wait(wait)
                self.dirty, self.busy = False, True
                values = dict(self.params.values)  # the latest: every set until now
                cond.release()
                try:
                    self.params._save_reporting(values)
                finally:
                    cond.acquire()
                    self.busy = False
                    self.last = time.monotonic()
                    cond.notify_all()
