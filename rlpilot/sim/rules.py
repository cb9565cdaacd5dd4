"""The value rules of the aircraft file: a :class:`Rule` per field (its kind and range), the
one-line :class:`ConfigError` a bad value raises, and :func:`ruled`, the dataclass field that
carries its rule (``rlpilot/sim/aircraft.py`` and the sections beside it use them)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any


class ConfigError(ValueError):
    """A parameter file or override that does not fit the expected schema."""


@dataclass(frozen=True)
class Rule:
    """The accepted values of one field: its kind and an optional range.

    ``lo``/``hi`` are inclusive bounds unless ``lo_open`` (then ``v > lo``); ``nonzero``
    refuses 0. Non-finite numbers are always refused."""

    kind: str = "float"  # float | int | bool
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    nonzero: bool = False

    def expected(self) -> str:
        if self.kind == "bool":
            return "true or false"
        noun = "an integer" if self.kind == "int" else "a number"
        if self.lo is not None and self.hi is not None:
            if self.kind == "int":
                return f"{noun} in {self.lo:g}..{self.hi:g}"
            return f"{noun} in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"
        if self.lo == 0 and self.lo_open:
            return "a positive number" if self.kind == "float" else "a positive integer"
        if self.lo is not None:
            return f"{noun} >= {self.lo:g}"
        if self.nonzero:
            return f"{noun} other than 0"
        return "a finite number"

    def check(self, value: Any, where: str) -> Any:
        """``value`` converted to the field's type, or a :class:`ConfigError`."""
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"{where}: expected true or false, got {value!r:.60}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected {'an integer' if self.kind == 'int' else 'a number'}"
                              f", got {value!r:.60}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        came = value
        if self.kind == "int":
            if int(value) != value:
                raise ConfigError(f"{where}: expected {self.expected()}, got {came!r}")
            value = int(value)
        else:
            value = float(value)
        ok = ((self.lo is None or (value > self.lo if self.lo_open else value >= self.lo))
              and (self.hi is None or value <= self.hi) and not (self.nonzero and value == 0))
        if not ok:
            raise ConfigError(f"{where}: expected {self.expected()}, got {came!r}")
        return value


FINITE = Rule()
POSITIVE = Rule(lo=0.0, lo_open=True)
PWM_US = Rule("int", 800, 2200)


def ruled(default: Any, rule: Rule = FINITE) -> Any:
    """A dataclass field with ``default`` whose values ``rule`` checks."""
    return field(default=default, metadata={"rule": rule})


def rule_of(cls: type, name: str) -> Rule:
    """The :class:`Rule` of field ``name`` of section class ``cls`` (for other checkers)."""
    return {f.name: f for f in fields(cls)}[name].metadata.get("rule", FINITE)
