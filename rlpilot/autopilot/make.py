"""The controller a name or a file names: ``make_controller("pid" | "pid_seed" | "lqr" | PATH |
"onnx:PATH")``.

It sits above the controllers it builds (:mod:`~rlpilot.autopilot.classical`,
:mod:`~rlpilot.autopilot.policy_file`), which sit above the interface they fly behind
(:mod:`~rlpilot.autopilot.controllers`); both are imported only for the one asked for.
"""

from __future__ import annotations

from pathlib import Path

from rlpilot import models
from rlpilot.autopilot.controllers import Controller
from rlpilot.autopilot.limits import ElevatorLimits

CLASSICAL = ("pid", "pid_seed", "lqr")
#: ``onnx:X.onnx``: an actor exported by ``rlpilot export POLICY --onnx X.onnx``
#: (:mod:`~rlpilot.autopilot.onnx_policy`), flown by onnxruntime behind the policy's observer
ONNX_PREFIX = "onnx:"
#: ``rlpilot autopilot --controller``'s help
CONTROLLER_HELP = ("fly a classical controller instead of a policy, or onnx:FILE.onnx: an actor exported by "
                   "rlpilot export POLICY --onnx FILE.onnx, behind its policy's observer and limits")


def controller_arg(text: str) -> str:
    """``--controller``'s value: one of :data:`CLASSICAL` or ``onnx:PATH`` (argparse type)."""
    import argparse

    if text in CLASSICAL or (text.startswith(ONNX_PREFIX) and len(text) > len(ONNX_PREFIX)):
        return text
    raise argparse.ArgumentTypeError(f"expected one of {', '.join(CLASSICAL)} or onnx:FILE.onnx, got {text!r:.80}")


def onnx_controller(path: Path, cfg=None) -> Controller:
    """The ONNX actor at ``path`` behind its policy's observer, action scaling and limits
    (:class:`~rlpilot.autopilot.policy_file.PolicyController`); with ``cfg``, only if its
    limits and observer model are that aircraft's. PolicyFileError (one line) otherwise."""
    from rlpilot.autopilot.onnx_policy import load_onnx_policy
    from rlpilot.autopilot.policy_file import PolicyController, PolicyFileError

    # the controllers built here fly the elevator alone: the default (pure-pitch) model's policies
    policy = load_onnx_policy(path, None if cfg is None else ElevatorLimits.from_config(cfg), models.DEFAULT)
    model = policy.obs_spec.model
    if cfg is not None and model is not None:
        import math

        from rlpilot.sim.dynamics import PlantParams

        p = PlantParams.from_config(cfg)
        ours = (p.k_per_s2, p.cm0, p.cm_alpha, p.cm_q_eff, p.cm_de)
        if not all(math.isclose(a, float(b), rel_tol=1e-6, abs_tol=1e-12) for a, b in zip(model, ours)):
            raise PolicyFileError(f"{path}: observer model mismatch: the aircraft has (k, cm0, cm_alpha, cm_q_eff, "
                                  f"cm_de) = {tuple(round(float(x), 6) for x in ours)}, the policy has {tuple(model)}")
    ctrl = PolicyController(policy)
    ctrl.name = f"onnx:{ctrl.name}"
    return ctrl


def make_controller(spec: str | Path, limits: ElevatorLimits | None = None, **kwargs) -> Controller:
    """``pid`` (tuned for the default flight condition), ``pid_seed`` (the thesis' MATLAB
    gains), ``lqr``, a path to a policy file, or ``onnx:PATH`` (an exported actor: a
    :class:`~rlpilot.autopilot.onnx_policy.OnnxPolicy`; with ``cfg``, checked against it;
    a bad file is a CliError, one line)."""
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
    if name.startswith(ONNX_PREFIX):
        from rlpilot.autopilot.policy_file import PolicyFileError
        from rlpilot.errors import CliError

        try:
            return onnx_controller(Path(name[len(ONNX_PREFIX):]), kwargs.get("cfg"))
        except PolicyFileError as exc:
            raise CliError(str(exc)) from None
    p = Path(name)
    if p.suffix in (".safetensors", ".pt") or p.exists():  # a .pt: load_policy names its conversion
        from rlpilot.autopilot.policy_file import PolicyController, load_policy

        return PolicyController(load_policy(p))
    raise ValueError(f"expected a controller in {CLASSICAL}, a policy file path or onnx:PATH, got {name!r}")
