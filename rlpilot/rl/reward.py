"""Rewards as a weighted sum of named blocks: the grammar, the spec and the sum (the blocks
themselves are the model's: its learning layer's :class:`Blocks`).

A reward is written ``"block[@param]:weight, ..."``, e.g. the thesis' final reward for the
pitch model (§5.4/§6.1, angles in degrees)::

    quad_err:1, quad_q:1, elevator_change:1, bonus@1:10

A block is a function ``f(x, e, s, p)`` of the model's reward inputs ``x`` (floats for one
env, numpy arrays for the batched env), the pitch error ``e = x.err * s`` in the reward's
angle unit (``s``: 180/π for ``deg``, 1 for ``rad``) and its @parameter ``p`` (its default
where the text names none, None for a block that takes none). The reward is
``0 + w₁·f₁ + w₂·f₂ + ...`` in the order written. (``abs`` serves floats and arrays alike:
numpy's ``abs`` of an array is ``np.abs``.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple

import numpy as np

Number = Any
Block = Callable[[Any, Number, float, "float | None"], Number]
UNITS = {"deg": 180.0 / math.pi, "rad": 1.0}


def where(cond: Number, a: Number, b: Number) -> Number:
    if isinstance(cond, np.ndarray):
        return np.where(cond, a, b)
    return a if cond else b


class Term(NamedTuple):
    block: str
    weight: float
    param: float | None = None


def parse_terms(text: str, blocks: tuple[str, ...], param_blocks: dict[str, float], what: str
                ) -> list[tuple[str, float, float | None]]:
    """``"block[@param]:weight, ..."`` as (block, weight, param) triples, checked against
    ``blocks`` (``param_blocks``: those that take an @parameter, with its default). Errors
    name what was expected."""
    terms = []
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            continue
        name, _, weight = item.partition(":")
        block, _, param = name.strip().partition("@")
        if block not in blocks:
            raise ValueError(f"expected {what} in {', '.join(blocks)}, got {block!r}")
        if param and block not in param_blocks:
            raise ValueError(f"reward block {block!r} takes no @parameter, got {item!r}")
        try:
            w = float(weight) if weight.strip() else 1.0
            p = float(param) if param else param_blocks.get(block)
        except ValueError:
            raise ValueError(f"expected 'block[@number]:number', got {item!r}") from None
        terms.append((block, w, p))
    if not terms:
        raise ValueError(f"expected at least one reward block, got {text!r}")
    return terms


@dataclass(frozen=True)
class RewardSpec:
    """A weighted sum of ``blocks``' blocks; ``unit`` is the angle unit they see."""

    terms: tuple[Term, ...]
    unit: str = "deg"
    text: str = field(default="", compare=False)
    blocks: "Blocks | None" = field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {"text": ",".join(self._term_text(t) for t in self.terms), "unit": self.unit}

    def _term_text(self, t: Term) -> str:
        p = "" if t.param is None or t.block not in self.blocks.params else f"@{t.param!r}"
        return f"{t.block}{p}:{t.weight:g}"

    def labels(self) -> list[tuple[str, float]]:
        """(``block[@param]``, weight) of each term (the tuner's dimensions)."""
        return [(f"{t.block}@{t.param:g}" if t.block in self.blocks.params and t.param is not None else t.block,
                 float(t.weight)) for t in self.terms]


class Blocks:
    """A model's reward blocks (name -> :data:`Block`), the defaults of those that take an
    @parameter, its presets and what its messages call a block."""

    def __init__(self, blocks: dict[str, Block], params: dict[str, float], what: str = "a reward block",
                 units: tuple[str, ...] = ("deg", "rad")):
        self.fns, self.params, self.what, self.units = dict(blocks), dict(params), what, units
        self.names = tuple(blocks)
        self.presets: dict[str, RewardSpec] = {}

    def parse(self, text: str, unit: str = "deg") -> RewardSpec:
        """Parse ``"block[@param]:weight, ..."``; errors name the expected blocks."""
        if unit not in self.units:
            raise ValueError(f"expected reward unit {' or '.join(repr(u) for u in self.units)}, got {unit!r}")
        terms = tuple(Term(*t) for t in parse_terms(text, self.names, self.params, self.what))
        return RewardSpec(terms, unit, text, self)

    def from_dict(self, d: dict[str, Any]) -> RewardSpec:
        return self.parse(d["text"], d.get("unit", "deg"))

    def get(self, name_or_text: str, noun: str = "a reward preset") -> RewardSpec:
        """A preset name, or a block expression (angles in degrees)."""
        if name_or_text in self.presets:
            return self.presets[name_or_text]
        if ":" not in name_or_text and "," not in name_or_text:
            raise ValueError(f"expected {noun} in {sorted(self.presets)} or 'block:weight,...', "
                             f"got {name_or_text!r}")
        return self.parse(name_or_text)


def compiled(spec: RewardSpec) -> tuple[float, tuple[tuple[Block, float, float | None], ...]]:
    """(angle scale, ((block function, weight, param), ...)): ``spec`` ready for :func:`total`."""
    fns = spec.blocks.fns
    return UNITS[spec.unit], tuple((fns[t.block], t.weight, t.param) for t in spec.terms)


def total(plan: tuple[float, tuple], x: Any) -> Number:
    """The reward of one step (float) or of a batch (array) for the inputs ``x``."""
    s, terms = plan
    e = x.err * s
    out: Number = 0.0
    for fn, w, p in terms:
        out = out + w * fn(x, e, s, p)
    return out


def compute_reward(spec: RewardSpec, x: Any) -> Number:
    """:func:`total` of ``spec`` (compiling it on the way)."""
    return total(compiled(spec), x)
