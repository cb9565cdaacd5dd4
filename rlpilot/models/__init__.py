"""The aircraft models rlpilot flies, and the one registry that names them.

A model is data and small functions (:class:`Model` here, plus one module per layer in the
model's own package, ``rlpilot/models/<name>/``):

- ``physics``: the plant factory (one aircraft or a batch), trim and linearisation;
- ``learning``: the task's model part, the observation layouts and reward blocks;
- ``evaluation``: the scenarios, the figures and the quality bar;
- ``flight``: the MAVLink frames both ways, the limits, the PWM map and the classical
  controllers the flight computer flies.

The engines (``sim``, ``rl``, ``evaluate``, ``autopilot``, ``sitl``) take a :class:`Model`
and never branch on its name; they reach a model only through :func:`get` (or
:func:`by_id`), which imports the model's package by name at run time, as Gymnasium's
registry imports an environment's entry point. So the model packages import the engines,
and no engine imports a model package (``tests/test_architecture.py``). This module itself
imports nothing of rlpilot's, so every package may use it.

A model declares the layers it has (``Model.layers``, default all four: a layer exists only
if it works); :func:`names` and :func:`all_models` with a layer list the models that have it,
which is what each engine's ``--model`` offers.

Adding a model: write ``rlpilot/models/<name>/`` (its ``__init__`` defines ``MODEL``) and
add one line to :data:`REGISTRY` (docs/design.md, "Adding a model"); a model kept outside
rlpilot is added at run time with :func:`register`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType

#: name -> the package defining it (``MODEL`` in its ``__init__``). The order is the order
#: the command line lists them; the first is the default.
REGISTRY: dict[str, str] = {
    "pitch": "rlpilot.models.pitch",
    "longitudinal": "rlpilot.models.longitudinal",
    "6dof": "rlpilot.models.sixdof",
}
#: Layers a model package provides, one module each.
LAYERS = ("physics", "learning", "evaluation", "flight")


@dataclass(frozen=True)
class Quantity:
    """One named quantity: ``theta`` in ``rad``, shown as ``deg`` to people."""

    name: str
    unit: str
    label: str = ""


@dataclass(frozen=True)
class Channel:
    """One actuator command and the servo output it goes out on (SERVO_OUTPUT_RAW)."""

    name: str
    unit: str
    servo: int


@dataclass(frozen=True)
class Model:
    """What every engine may know of a model without importing its layers."""

    name: str
    model_id: int  # the simulator link's announcement (NAMED_VALUE_INT RLP_MODEL)
    title: str  # one line for help texts and logs
    env_id: str  # its Gymnasium id
    states: tuple[Quantity, ...]
    goals: tuple[Quantity, ...]
    commands: tuple[Channel, ...]
    package: str
    #: the layers the model has (a subset of :data:`LAYERS`; a layer exists only if it works)
    layers: tuple[str, ...] = LAYERS

    def __post_init__(self) -> None:
        unknown = [x for x in self.layers if x not in LAYERS]
        if unknown:
            raise ValueError(f"expected layers among {', '.join(LAYERS)}, got {unknown[0]!r:.40}")

    def has(self, layer: str) -> bool:
        """Whether the model has the layer ``layer``."""
        return layer in self.layers

    @property
    def n_commands(self) -> int:
        return len(self.commands)

    def layer(self, name: str) -> ModuleType:
        """The model's ``physics``, ``learning``, ``evaluation`` or ``flight`` module."""
        if name not in LAYERS:
            raise ValueError(f"expected a model layer, one of {', '.join(LAYERS)}; got {name!r}")
        if name not in self.layers:
            raise ValueError(f"the model {self.name!r} has no {name} layer (it has {', '.join(self.layers)})")
        return importlib.import_module(f"{self.package}.{name}")

    @property
    def physics(self) -> ModuleType:
        return self.layer("physics")

    @property
    def learning(self) -> ModuleType:
        return self.layer("learning")

    @property
    def evaluation(self) -> ModuleType:
        return self.layer("evaluation")

    @property
    def flight(self) -> ModuleType:
        return self.layer("flight")


def register(name: str, package: str) -> None:
    """Add the model ``name`` defined by ``package`` (its ``__init__`` defines ``MODEL``),
    e.g. a model kept outside rlpilot; a one-line ValueError for a name already taken."""
    if not isinstance(name, str) or not name.isidentifier() and not name.replace("-", "").isalnum():
        raise ValueError(f"expected a model name (letters, digits), got {name!r:.40}")
    if name in REGISTRY and REGISTRY[name] != package:
        raise ValueError(f"expected a new model name, got {name!r}: already {REGISTRY[name]}")
    REGISTRY[name] = package


def _check_layer(layer: str | None) -> None:
    if layer is not None and layer not in LAYERS:
        raise ValueError(f"expected a model layer, one of {', '.join(LAYERS)}; got {layer!r:.40}")


def names(layer: str | None = None) -> tuple[str, ...]:
    """The registered model names, the default first; with ``layer``, those that have it
    (what an engine's ``--model`` offers: autopilot/sitl ``flight``, train ``learning``,
    eval ``evaluation``, trim ``physics``)."""
    _check_layer(layer)
    return tuple(n for n in REGISTRY if layer is None or get(n).has(layer))


DEFAULT = next(iter(REGISTRY))  # has every layer


def get(name: str | Model) -> Model:
    """The model called ``name`` (a :class:`Model` is returned as it is); a one-line
    ValueError names the models there are."""
    if isinstance(name, Model):
        return name
    if not isinstance(name, str) or name not in REGISTRY:
        shown = repr(name)[:40] if isinstance(name, str) else type(name).__name__
        raise ValueError(f"expected a model, one of {', '.join(REGISTRY)}; got {shown}")
    model = importlib.import_module(REGISTRY[name]).MODEL
    if not isinstance(model, Model) or model.name != name:
        raise ValueError(f"{REGISTRY[name]}.MODEL is not the model {name!r}")
    return model


def all_models(layer: str | None = None) -> tuple[Model, ...]:
    """The registered models (with ``layer``: those that have it), the default first."""
    return tuple(get(n) for n in names(layer))


def by_id(model_id: int) -> Model | None:
    """The model announced with ``model_id`` (RLP_MODEL), None for an unknown value."""
    for m in all_models():
        if m.model_id == model_id:
            return m
    return None


def by_env_id(env_id: str) -> Model | None:
    for m in all_models():
        if m.env_id == env_id:
            return m
    return None
