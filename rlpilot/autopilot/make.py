"""The controller a name or a file names: ``make_controller("pid" | "pid_seed" | "lqr" | PATH)``.

It sits above the controllers it builds (:mod:`~rlpilot.autopilot.classical`,
:mod:`~rlpilot.autopilot.policy_file`), which sit above the interface they fly behind
(:mod:`~rlpilot.autopilot.controllers`); both are imported only for the one asked for.
"""

from __future__ import annotations

from pathlib import Path

from rlpilot.autopilot.controllers import Controller
from rlpilot.autopilot.limits import ElevatorLimits

CLASSICAL = ("pid", "pid_seed", "lqr")


def make_controller(spec: str | Path, limits: ElevatorLimits | None = None, **kwargs) -> Controller:
    """``pid`` (tuned for the default flight condition), ``pid_seed`` (the thesis' MATLAB
    gains), ``lqr``, or a path to a policy file."""
    from rlpilot.autopilot import classical

    name = str(spec)
    if limits is not None and name in CLASSICAL:
        kwargs["limits"] = limits
    if name == "pid":
        return classical.PID.tuned(**kwargs)
    if name == "pid_seed":
        return classical.PID.seed(**kwargs)
    if name == "lqr":
        return classical.LQR.design(**kwargs)
    p = Path(name)
    if p.suffix in (".safetensors", ".pt") or p.exists():  # a .pt: load_policy names its conversion
        from rlpilot.autopilot.policy_file import PolicyController, load_policy

        return PolicyController(load_policy(p))
    raise ValueError(f"expected a controller in {CLASSICAL} or a policy file path, got {name!r}")
