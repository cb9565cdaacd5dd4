"""The autopilot's parameters: the settings a ground station reads and writes with the
MAVLink parameter protocol (PARAM_REQUEST_LIST / _READ / PARAM_SET → PARAM_VALUE).

ArduPilot-style names (at most 16 characters), float32 values, each with a range; a set
outside it is refused and the value stays. A command-line flag sets a parameter's start
value (``rlpilot autopilot --help`` names the parameter beside each flag); ``--params
FILE`` loads the file over the defaults (explicit flags win over the file) and saves
every accepted set at once, in MAVProxy's ``NAME VALUE`` format (``param save`` /
``param load`` read and write the same).
"""

from __future__ import annotations

import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

MAX_FILE_BYTES = 1 << 20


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
            raise ValueError(f"expected a parameter name of 1..16 ASCII characters, got {self.name!r}")
        if not (self.lo <= self.default <= self.hi):
            raise ValueError(f"{self.name}: expected a default in {self.lo:g}..{self.hi:g}, got {self.default!r}")


def f32(v: float) -> float:
    """``v`` as the float32 a PARAM_VALUE carries (what a ground station sees)."""
    return struct.unpack("<f", struct.pack("<f", v))[0]


class Params:
    """The parameter table: values by name and index, range-checked sets, persistence."""

    def __init__(self, specs: list[ParamSpec], path: str | os.PathLike[str] | None = None):
        self.specs = {s.name: s for s in specs}
        self.order = [s.name for s in specs]
        self.values = {s.name: float(s.default) for s in specs}
        self.path = Path(path) if path is not None else None
        self.listeners: list[Callable[[str, float], None]] = []

    def __len__(self) -> int:
        return len(self.order)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def index(self, name: str) -> int:
        return self.order.index(name)

    def check(self, name: str, value: float) -> str | None:
        """``None`` if ``name`` may take ``value``, else why not (one line)."""
        spec = self.specs.get(name)
        if spec is None:
            return f"no parameter {name!r}"
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            return f"{name}: expected a finite number, got {value!r}"
        # a ground station sends float32: compare at that precision
        if not f32(spec.lo) <= f32(value) <= f32(spec.hi):
            return f"{name}: expected {spec.lo:g}..{spec.hi:g} {spec.unit}, got {value:g}"
        return None

    def set(self, name: str, value: float, save: bool = True) -> str | None:
        """Set a value (and tell the listeners, and save); the reason if refused."""
        why = self.check(name, value)
        if why is not None:
            return why
        spec = self.specs[name]
        value = min(max(float(value), spec.lo), spec.hi)
        self.values[name] = value
        for fn in self.listeners:
            fn(name, value)
        if save and self.path is not None:
            self.save()
        return None

    # ------------------------------------------------------------------ files
    def text(self) -> str:
        width = max(len(n) for n in self.order)
        return "".join(f"{n:<{width}} {f32(self.values[n]):.9g}\n" for n in self.order)

    def save(self) -> None:
        if self.path is None:
            return
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(self.text(), encoding="utf-8")
        tmp.replace(self.path)

    def load(self, path: str | os.PathLike[str], keep: frozenset[str] = frozenset()) -> int:
        """Apply a ``NAME VALUE`` file (``#`` comments, blank lines allowed; names not in
        ``keep``); returns how many values it set. ValueError (one line) for a bad file."""
        p = Path(path)
        try:
            if p.stat().st_size > MAX_FILE_BYTES:
                raise ValueError(f"{p}: expected a parameter file of at most 1 MiB")
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"{p}: cannot read the parameter file ({exc})") from None
        n = 0
        for lineno, raw in enumerate(text.splitlines(), 1):
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.replace(",", " ").split()
            if len(parts) != 2:
                raise ValueError(f"{p}:{lineno}: expected 'NAME VALUE', got {raw.strip()!r:.60}")
            name, value_s = parts
            try:
                value = float(value_s)
            except ValueError:
                raise ValueError(f"{p}:{lineno}: {name}: expected a number, got {value_s!r:.30}") from None
            if name in keep:
                continue
            why = self.set(name, value, save=False)
            if why is not None:
                raise ValueError(f"{p}:{lineno}: {why}")
            n += 1
        return n
