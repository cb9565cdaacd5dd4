"""The one rollout: fly a controller through a model's scenarios and collect its figures.

The frame is the one of docs/design.md, identical to the env's and the autopilot's::

    measured state_k (truth; θ and q + sensor noise)
    commands_k = flight computer.step(measurement_k)   # controller + limits
    plant.step(commands_k)                              # servo(s), RK4, gusts

The engine knows no model: the model's evaluation layer (``model.evaluation``,
rlpilot/models/<name>/evaluation.py) builds each case's :class:`Flight` (its plant, flight
computer, what a frame measures and logs, the trace it makes) and turns traces into results.
Any controller of the model flies: PID, LQR, or a policy file's controller. The plants are
the scalar ones (Python floats), so a case costs a few ms. Nothing here imports matplotlib.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rlpilot import models
from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.disturbance import NoiseConfig, sensor_noise


@dataclass
class Flight:
    """One case ready to fly, as a model's ``evaluation.start`` sets it up.

    ``read()``: the recorded state of this frame, θ and q first (the two the sensor noise is
    added to); ``frame(k, theta, q, state)``: the flight computer's step on the measurement,
    returning (the commands, what this frame logs); ``advance(commands)``: the plant's step;
    ``finish(t_s, states, logs)``: the model's trace, from the time stamps, the state
    columns (N+1 samples) and the logged columns (N)."""

    frames: int
    dt_s: float
    read: Callable[[], tuple]
    frame: Callable[[int, float, float, tuple], tuple[Any, tuple]]
    advance: Callable[[Any], None]
    finish: Callable[[np.ndarray, list, list], Any]


def check_controller(controller: Any, what: str = "Controller") -> Any:
    """``controller`` if it has reset() and command(); else a one-line TypeError."""
    for attr in ("reset", "command"):
        if not callable(getattr(controller, attr, None)):
            raise TypeError(f"expected a {what} with reset() and command(), got "
                            f"{type(controller).__name__} without {attr}()")
    return controller


def resolve_controller(controller: Any, cfg: AircraftConfig | None = None,
                       model: str | models.Model = models.DEFAULT) -> Any:
    """A controller object, or one of ``model``'s built by name (its classical controllers,
    a policy path) designed for ``cfg``'s nominal plant."""
    return models.get(model).evaluation.resolve_controller(controller, cfg)


def get_scenario(name: Any, model: str | models.Model = models.DEFAULT) -> Any:
    """``model``'s scenario called ``name`` (or ``name`` itself, a scenario object)."""
    return models.get(model).evaluation.get_scenario(name)


def pick_scenario(scenarios: dict[str, Callable[[], Any]], name: Any, cls: type, what: str = "a scenario") -> Any:
    """``name`` itself where it is a ``cls`` (a scenario object), else the scenario the factory
    ``scenarios[name]`` makes; a one-line ValueError names the ones there are."""
    if isinstance(name, cls):
        return name
    try:
        return scenarios[name]()
    except KeyError:
        raise ValueError(f"expected {what} in {', '.join(scenarios)}, got {name!r}") from None


def simulate(controller: Any, case: Any, cfg: AircraftConfig | None = None,
             duration_s: float | None = None, model: str | models.Model = models.DEFAULT) -> Any:
    """Fly ``case`` with ``controller`` behind the aircraft's limits (for ``duration_s``
    where the model's cases take it); the model's trace."""
    cfg = cfg or default_config()
    gust_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(case.seed).spawn(2))
    f: Flight = models.get(model).evaluation.start(controller, case, cfg, duration_s, gust_rng)
    noise: NoiseConfig = case.noise
    noisy = noise.enabled
    n = f.frames
    states: list = [()] * (n + 1)
    logs: list = [()] * n
    read, frame, advance = f.read, f.frame, f.advance
    for k in range(n):
        x = states[k] = read()
        th, q = x[0], x[1]
        if noisy:
            nt, nq = sensor_noise(noise, noise_rng)
            th, q = th + nt, q + nq
        c, logs[k] = frame(k, th, q, x)
        advance(c)
    states[n] = read()
    return f.finish(np.arange(n + 1) * f.dt_s, [np.array(c) for c in zip(*states)],
                    [np.array(c) for c in zip(*logs)])


def run_scenario(controller: Any, scenario: Any = "nominal", cfg: AircraftConfig | None = None,
                 keep_traces: bool = True, model: str | models.Model = models.DEFAULT) -> list:
    """Fly every case of ``model``'s ``scenario``; one result per case (the model's).

    ``controller`` is a controller object or a name/path for :func:`resolve_controller`.
    ``cfg``: the aircraft (default: the shipped one). The controller is reset before each
    case."""
    m = models.get(model)
    ev = m.evaluation
    cfg = cfg or default_config()
    ctl = ev.resolve_controller(controller, cfg)
    sc = ev.get_scenario(scenario)
    traces = []
    for case in sc.cases:
        ctl.reset()
        traces.append(simulate(ctl, case, cfg, getattr(sc, "duration_s", None), m))
    return ev.results(getattr(ctl, "name", type(ctl).__name__), sc, traces, keep_traces, cfg)


def jsonable(obj: Any) -> Any:
    """``obj`` with non-finite floats replaced by None (strict JSON) and numpy scalars
    made Python numbers."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def is_path(spec: str) -> bool:
    """Does a controller spec look like a policy file path (rather than a name)?"""
    p = Path(spec)
    return p.suffix in (".safetensors", ".pt") or "/" in spec or "\\" in spec
