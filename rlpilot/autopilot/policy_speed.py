"""Flying a policy file of a model with a throttle (the longitudinal one): two outputs
(elevator, throttle) behind both limits.

Such a file (its meta's ``model`` a model with a throttle channel) carries the
``long_*`` observation layout (:class:`~rlpilot.autopilot.observation.LongObservationSpec`),
the elevator block ``action`` (mode, limit, rate, dt, as a pitch policy) and the
``throttle`` block (low, high, rate_limit_per_s, dt_s). :class:`LongPolicyController` is a
:class:`~rlpilot.autopilot.classical_speed.LongController`: the same observer (with the
nominal trim table of the aircraft) and action scaling as ``rlpilot/Longitudinal-v0``.
"""

from __future__ import annotations

import math
from pathlib import Path

from rlpilot import models
from rlpilot.autopilot.classical_speed import LongMeasurement
from rlpilot.autopilot.limits import ActionSpec, ElevatorLimits, ThrottleLimits
from rlpilot.autopilot.trim_table import trim_table
from rlpilot.autopilot.observation import LongObservationSpec, LongObserver, flies_airspeed
from rlpilot.autopilot.policy_file import Policy, load_policy
from rlpilot.sim.aircraft import AircraftConfig


def airspeed_model() -> str:
    """The registered model whose policies this module flies: the one with a throttle."""
    (name,) = [m.name for m in models.all_models("flight") if flies_airspeed(m)]
    return name


def long_obs_spec(policy: Policy) -> LongObservationSpec:
    return LongObservationSpec.from_dict(policy.meta["observation"])


def long_limits(policy: Policy) -> tuple[ElevatorLimits, ThrottleLimits]:
    """(elevator limits, throttle limits) the policy was trained behind."""
    a, t = policy.meta["action"], policy.meta["throttle"]
    return (ElevatorLimits.from_degrees(a["limit_deg"], a["rate_limit_deg_s"], a["dt_s"]),
            ThrottleLimits(t["low"], t["high"], t["rate_limit_per_s"], t["dt_s"]))


def load_long_policy(path: str | Path) -> Policy:
    """:func:`~rlpilot.autopilot.policy_file.load_policy` expecting a longitudinal policy."""
    return load_policy(path, expect_model=airspeed_model())


class LongPolicyController:
    """Flies a longitudinal :class:`Policy`: ``command(m, previous) -> (elevator, throttle)``."""

    def __init__(self, policy: Policy, cfg: AircraftConfig | None = None):
        model = policy.meta.get("model", models.DEFAULT)
        if not (model in models.names("flight") and flies_airspeed(models.get(model))):
            raise ValueError(f"expected a longitudinal policy, got model {model!r:.40}")
        self.policy = policy
        self.name = f"policy:{policy.meta.get('algo', '?')}/{policy.meta.get('preset', '?')}"
        self.elevator_limits, self.throttle_limits = long_limits(policy)
        self.action = ActionSpec(policy.meta["action"]["mode"])
        self.observer = LongObserver(long_obs_spec(policy), trim_table(cfg), self.elevator_limits.dt_s)
        self.last_raw: tuple[float, float] = (0.0, 0.0)

    def reset(self) -> None:
        self.observer.reset()
        self.last_raw = (0.0, 0.0)

    def command(self, m: LongMeasurement, previous: tuple[float, float]) -> tuple[float, float]:
        pe, pt = previous
        obs = self.observer.observe(m.theta_rad, m.q_rad_s, m.airspeed_m_s, m.theta_goal_rad,
                                    m.airspeed_goal_m_s, pe, pt, m.alpha_rad)
        a = self.policy.act(obs)
        ae, at = float(a[0]), float(a[1])
        self.last_raw = (ae, at)
        if not (math.isfinite(ae) and math.isfinite(at)):
            return ae, at
        return (float(self.action.to_command(ae, pe, self.elevator_limits)),
                float(self.action.to_throttle(at, pt, self.throttle_limits)))

