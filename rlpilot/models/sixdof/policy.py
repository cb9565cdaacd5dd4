"""A 6-DOF policy file flown as a controller (``rlpilot eval --model 6dof -c FILE``, training's
ranking): ``command(s, goals)`` builds the task's observation (learning.py
:func:`~rlpilot.models.sixdof.learning.observation`) from the measured state, the goals, the
actuator positions and the start altitude the evaluation passes in ``s``, and returns the
actor's deterministic action as the four commands (throttle (a + 1)/2), as the env applies it.
"""

from __future__ import annotations

from typing import Any

from rlpilot.models.sixdof.learning import observation


class SixDofPolicyController:
    """A loaded 6-DOF :class:`~rlpilot.autopilot.policy_file.Policy` behind the controller API."""

    def __init__(self, policy: Any, name: str | None = None):
        meta = policy.meta
        lo, hi = meta["v_range_m_s"]
        self.policy, self.v_mid, self.bound = policy, 0.5 * (lo + hi), float(meta["observation"]["bound"])
        self.aircraft = meta["aircraft"]
        self.name = name or "policy"

    def reset(self, positions: Any = None) -> None:
        """No state of its own (the observation is the measurement's)."""

    def command(self, s: dict[str, Any], goals: tuple[float, float, float]) -> tuple[float, float, float, float]:
        o = observation(s, goals, s["positions"], s["h0"], self.v_mid, self.bound)
        a = self.policy.act(o)
        return float(a[0]), float(a[1]), 0.5 * (float(a[2]) + 1.0), float(a[3])


def load(path: Any) -> SixDofPolicyController:
    """The controller of the 6-DOF policy file at ``path`` (PolicyFileError: one line)."""
    from pathlib import Path

    from rlpilot.autopilot.policy_file import load_policy

    return SixDofPolicyController(load_policy(path, expect_model="6dof"), Path(str(path)).stem)
