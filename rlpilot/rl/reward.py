"""Reward blocks of the seed's chapters 4-5, composable by name with weights.

A reward is a sum of weighted blocks, written ``"name[@param]:weight,..."``, e.g. the
thesis' final reward (§5.4/§6.1, angles in degrees)::

    quad_err:1, quad_q:1, elevator_change:1, bonus@1:10

=====================  ======================================================  ========
block                  value (before its weight)                               seed §
=====================  ======================================================  ========
``quad_err``           -e^2                                                    4.3.1
``quad_q``             -q^2                                                    4.3.1
``quad_qdot``          -q_dot^2                                                5.2
``abs_err``            -|e|                                                    (ours)
``bonus@T``            T - e^2 while |e| < T  (T in the reward's angle unit)   4.3.1
``penalty@T``          -e^2 while |e| > T                                      5.3
``inside@T``           1 while |e| < T degrees (a sparse precision bonus)      (ours)
``elevator_change``    -|de_k - de_{k-1}|  (elevator command)                  4.3.2
``action_change``      -|a_k - a_{k-1}|  (raw policy action)                   (ours)
``action_sq``          -a^2                                                    (ours)
``pid``                -|PID(e) - de|  (seed MATLAB gains)                     4.3.3
``gaussian``           exp(-e^2)                                               4.3.4
``integral``           -|(e_k + e_{k-1})/2 * dt|                               4.3.3
``overshoot``          -max(0, -e * s): error past the goal, s = sign of the   (ours)
                       step when the goal was set (0 for a hold)
``overshoot_rel@F``    -max(0, -e * s) / max(|S|, F): the same, as a fraction     (ours)
                       of the step S (degrees; floored at F, default 0.5 deg):
                       the overshoot figure, so small steps count as much
=====================  ======================================================  ========

``e = theta_goal - theta`` after the step, ``q`` the pitch rate, angles in ``unit``
(``deg``: degrees, deg/s, deg/s^2; ``rad``: SI). Every block is plain arithmetic that
works on floats (one env) and numpy arrays (the batched env).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rlpilot.autopilot.classical import SEED_GAINS

Number = Any

BLOCKS = ("quad_err", "quad_q", "quad_qdot", "abs_err", "bonus", "penalty", "inside",
          "elevator_change", "action_change", "action_sq", "pid", "gaussian", "integral",
          "overshoot", "overshoot_rel")
PARAM_BLOCKS = {"bonus": 1.0, "penalty": 3.0, "inside": 0.1, "overshoot_rel": 0.5}
DEG = 180.0 / math.pi


@dataclass(frozen=True)
class Term:
    block: str
    weight: float
    param: float | None = None


def parse_terms(text: str, blocks: tuple[str, ...], param_blocks: dict[str, float], what: str
                ) -> list[tuple[str, float, float | None]]:
    """``"block[@param]:weight, ..."`` as (block, weight, param) triples, checked against
    ``blocks`` (``param_blocks``: those that take an @parameter, with its default); the
    pitch and the longitudinal rewards share this grammar. Errors name what was expected."""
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
    """A weighted sum of blocks; ``unit`` is the angle unit the blocks see."""

    terms: tuple[Term, ...]
    unit: str = "deg"
    text: str = field(default="", compare=False)

    @classmethod
    def parse(cls, text: str, unit: str = "deg") -> "RewardSpec":
        """Parse ``"block[@param]:weight, ..."``; errors name the expected blocks."""
        if unit not in ("deg", "rad"):
            raise ValueError(f"expected reward unit 'deg' or 'rad', got {unit!r}")
        terms = tuple(Term(*t) for t in parse_terms(text, BLOCKS, PARAM_BLOCKS, "a reward block"))
        return cls(terms, unit, text)

    def to_dict(self) -> dict[str, Any]:
        return {"text": ",".join(_term_text(t) for t in self.terms), "unit": self.unit}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RewardSpec":
        return cls.parse(d["text"], d.get("unit", "deg"))


def _term_text(t: Term) -> str:
    p = "" if t.param is None or t.block not in PARAM_BLOCKS else f"@{t.param!r}"
    return f"{t.block}{p}:{t.weight:g}"


REWARD_PRESETS: dict[str, RewardSpec] = {
    # §5.4 / §6.1: the thesis' final DDPG reward, theta (and q, de) in degrees.
    "seed": RewardSpec.parse("quad_err:1,quad_q:1,elevator_change:1,bonus@1:10", "deg"),
    # §5.1: -20*dtheta^2 - q^2, +100*(1deg - dtheta^2) inside 1 deg, radians.
    "seed_5_1": RewardSpec.parse(f"quad_err:20,quad_q:1,bonus@{math.radians(1):.10g}:100", "rad"),
    # §5.2: -1e4*dtheta^2 - 1e4*q^2 - qdot^2, +10*(1deg - dtheta^2), radians.
    "seed_5_2": RewardSpec.parse(
        f"quad_err:10000,quad_q:10000,quad_qdot:1,bonus@{math.radians(1):.10g}:10", "rad"),
    # §5.3: the PID-based reward.
    "seed_pid": RewardSpec.parse("pid:1", "rad"),
    # §5.3: with the penalty beyond 3 deg, degrees.
    "seed_5_3": RewardSpec.parse("quad_err:1,quad_q:1,elevator_change:1,bonus@1:10,penalty@3:10", "deg"),
    # rlpilot's default (rate action): linear error, light rate and action costs,
    # sparse precision bonuses at 0.1 and 0.02 deg.
    "default": RewardSpec.parse(
        "abs_err:0.25,quad_q:0.0005,action_sq:0.05,action_change:0.2,inside@0.1:0.3,inside@0.02:0.3",
        "deg"),
}


def get_reward(name_or_text: str) -> RewardSpec:
    """A preset name, or a block expression (angles in degrees)."""
    if name_or_text in REWARD_PRESETS:
        return REWARD_PRESETS[name_or_text]
    if ":" not in name_or_text and "," not in name_or_text:
        raise ValueError(f"expected a reward preset in {sorted(REWARD_PRESETS)} or 'block:weight,...', "
                         f"got {name_or_text!r}")
    return RewardSpec.parse(name_or_text)


@dataclass
class RewardInputs:
    """Everything a block may read, SI units (floats or arrays)."""

    err: Number          # theta_goal - theta after the step [rad]
    err_prev: Number     # before the step [rad]
    q: Number            # [rad/s]
    q_dot: Number        # [rad/s^2]
    cmd: Number          # elevator command this step [rad]
    cmd_prev: Number     # previous command [rad]
    action: Number       # raw action this step, in [-1, 1]
    action_prev: Number
    err_integral: Number  # integral of err [rad*s] (for the PID block)
    dt: float
    step_sign: Number = 0.0  # sign(goal - theta) when the goal was set; 0 for a hold
    step_size: Number = 0.0  # |goal - theta| when the goal was set [rad]


def _abs(x: Number) -> Number:
    return np.abs(x) if isinstance(x, np.ndarray) else abs(x)


def _where(cond: Number, a: Number, b: Number) -> Number:
    if isinstance(cond, np.ndarray):
        return np.where(cond, a, b)
    return a if cond else b


def compute_reward(spec: RewardSpec, x: RewardInputs) -> Number:
    """The reward for one step (float), or for a batch (array)."""
    s = 180.0 / math.pi if spec.unit == "deg" else 1.0
    e = x.err * s
    total: Number = 0.0
    for t in spec.terms:
        b = t.block
        if b == "quad_err":
            v = -(e * e)
        elif b == "quad_q":
            qq = x.q * s
            v = -(qq * qq)
        elif b == "quad_qdot":
            qd = x.q_dot * s
            v = -(qd * qd)
        elif b == "abs_err":
            v = -_abs(e)
        elif b == "bonus":
            v = _where(_abs(e) < t.param, t.param - e * e, 0.0)
        elif b == "penalty":
            v = _where(_abs(e) > t.param, -(e * e), 0.0)
        elif b == "inside":
            v = _where(_abs(x.err) < math.radians(t.param), 1.0, 0.0)
        elif b == "elevator_change":
            v = -_abs((x.cmd - x.cmd_prev) * s)
        elif b == "action_change":
            v = -_abs(x.action - x.action_prev)
        elif b == "action_sq":
            v = -(x.action * x.action)
        elif b == "pid":
            kp, ki, kd = SEED_GAINS  # the thesis' PID (autopilot.classical)
            pid = -(kp * x.err + ki * x.err_integral) + kd * x.q
            v = -_abs((pid - x.cmd) * s)
        elif b == "gaussian":
            v = np.exp(-(e * e)) if isinstance(e, np.ndarray) else math.exp(-(e * e))
        elif b == "integral":
            v = -_abs(0.5 * (e + x.err_prev * s) * x.dt)
        elif b == "overshoot":
            past = -e * x.step_sign
            v = -_where(past > 0.0, past, 0.0)
        else:  # overshoot_rel: degrees past the goal over the step's degrees (unit-free)
            past = -x.err * x.step_sign * DEG
            size = x.step_size * DEG
            v = -_where(past > 0.0, past, 0.0) / _where(size > t.param, size, t.param)
        total = total + t.weight * v
    return total
