"""A 6-DOF policy file flown as a controller (``rlpilot eval --model 6dof -c FILE``, training's
ranking): ``command(s, goals)`` builds the task's observation (learning.py
:func:`~rlpilot.models.sixdof.learning.observation`) from the measured state, the goals, the
actuator positions and the start altitude the evaluation passes in ``s``, and returns the
actor's deterministic action as the four commands (throttle (a + 1)/2), as the env applies it.
"""

from __future__ import annotations

import math
from typing import Any

from rlpilot.models.sixdof.learning import Integrals, actions_of, observation


class SixDofPolicyController:
    """A loaded 6-DOF :class:`~rlpilot.autopilot.policy_file.Policy` behind the controller API,
    with the observation's memory: the error integrals and its own previous action."""

    def __init__(self, policy: Any, name: str | None = None, dt: float = 0.02):
        meta = policy.meta
        lo, hi = meta["v_range_m_s"]
        self.policy, self.v_mid, self.bound = policy, 0.5 * (lo + hi), float(meta["observation"]["bound"])
        self.aircraft = meta["aircraft"]
        self.name = name or "policy"
        self.integrals = Integrals(dt)
        self.prev = [0.0, 0.0, 0.0, 0.0]
        self.last_raw: tuple = (0.0, 0.0, 0.0, 0.0)
        self.last_obs = None  # the last observation (what the autopilot records as the policy's inputs)

    def reset(self, positions: Any = None) -> None:
        """A new flight: the integrals at 0, the previous action from the actuator
        ``positions`` (aileron, elevator, throttle 0..1, rudder; None: keep the last)."""
        self.integrals.reset()
        if positions is not None:
            self.prev = actions_of(positions)

    def command(self, s: dict[str, Any], goals: tuple[float, float, float]) -> tuple[float, float, float, float]:
        """The four commands for the measured state ``s`` (φ, θ, p, q, r, airspeed_m_s and
        ug/vg/wg, the velocity over the ground in body axes) and the goals (φ, θ, V)."""
        o = observation(s, goals, self.prev, self.integrals, self.v_mid, self.bound)
        self.last_obs = o
        raw = [float(x) for x in self.policy.act(o)]
        if not all(math.isfinite(x) for x in raw):  # never clipped into a full deflection: the caller falls back
            raise ValueError(f"{self.name} returned a non-finite action {raw!r}")
        a = [max(-1.0, min(1.0, x)) for x in raw]
        self.prev = a
        self.last_raw = tuple(a)
        return a[0], a[1], 0.5 * (a[2] + 1.0), a[3]


def load(path: Any) -> SixDofPolicyController:
    """The controller of the 6-DOF policy file at ``path`` (PolicyFileError: one line)."""
    from pathlib import Path

    from rlpilot.autopilot.policy_file import load_policy

    return SixDofPolicyController(load_policy(path, expect_model="6dof"), Path(str(path)).stem)
