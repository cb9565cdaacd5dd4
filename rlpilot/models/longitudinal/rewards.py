"""The longitudinal model's reward blocks and presets, for the reward engine of
:mod:`rlpilot.rl.reward` (``"block[@param]:weight, ..."``; angles in degrees, airspeed in m/s):

=====================  ===========================================================
block                  value (before its weight)
=====================  ===========================================================
``abs_err``            −|e| (e = θ_goal − θ) [deg]
``quad_err``           −e² [deg²]
``abs_v_err``          −|e_V| (e_V = V_goal − V) [m/s]
``quad_v_err``         −e_V² [(m/s)²]
``quad_q``             −q² [(deg/s)²]
``inside@T``           1 while |e| < T deg (default 0.1)
``v_inside@T``         1 while |e_V| < T m/s (default 0.5)
``action_sq``          −(a_e² + a_t²): both raw actions
``action_change``      −(|Δa_e| + |Δa_t|)
``throttle_change``    −|Δthrottle command| (0..1 units)
``v_sat@T``            −min(|e_V|, T) [m/s] (default 2): the airspeed error, bounded, so
                       that a long speed change does not swamp the pitch terms
``v_progress``         (|e_V| before the step − |e_V| after it) / dt [m/s²]: how fast the
                       airspeed closes on its goal (potential-based shaping, Φ = −|e_V|,
                       with γ = 1), a signal as immediate as the throttle's effect on the
                       acceleration, where the error itself changes over seconds
``away_rate``          −max(0, −sign(e)·q) [deg/s]: the pitch rate away from the goal
                       (0 while θ closes on it): an overshoot costs from its first
                       degree-fraction on, however small the step (a function of the
                       observed e and q, so the critic can know it). Tried at 0.3 on
                       top of ``train`` ("v6"): worse, as gusts make it a large
                       penalty everywhere (docs/training.md, "Runs")
=====================  ===========================================================

Every block is plain arithmetic on floats (one env) or numpy arrays (the batched env).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rlpilot.rl.reward import Blocks, compute_reward

Number = Any


@dataclass(slots=True)
class RewardInputs:
    """What a block reads (floats or arrays): errors after the step, the raw actions of this
    and the previous step (elevator, throttle), the throttle commands of this and the
    previous step, the airspeed error before the step (against the same goal), dt [s]."""

    err: Number  # [rad]
    v_err: Number  # [m/s]
    q: Number  # [rad/s]
    action: tuple
    action_prev: tuple
    throttle_cmd: Number
    throttle_prev: Number
    v_err_prev: Number = 0.0
    dt: float = 0.02


def _quad_q(x, e, s, p):
    qd = x.q * s
    return -(qd * qd)


def _v_sat(x, e, s, p):
    return -np.minimum(abs(x.v_err), p) if isinstance(x.v_err, np.ndarray) else -min(abs(x.v_err), p)


def _away_rate(x, e, s, p):
    qd = x.q * s
    return -np.maximum(0.0, -np.sign(e) * qd) if isinstance(e, np.ndarray) else \
        -max(0.0, -(qd if e > 0 else (-qd if e < 0 else 0.0)))


REWARDS = Blocks({
    "abs_err": lambda x, e, s, p: -abs(e),
    "quad_err": lambda x, e, s, p: -(e * e),
    "abs_v_err": lambda x, e, s, p: -abs(x.v_err),
    "quad_v_err": lambda x, e, s, p: -(x.v_err * x.v_err),
    "quad_q": _quad_q,
    "inside": lambda x, e, s, p: (abs(e) < p) * 1.0,  # 1.0 or 0.0 (floats or arrays)
    "v_inside": lambda x, e, s, p: (abs(x.v_err) < p) * 1.0,
    "action_sq": lambda x, e, s, p: -(x.action[0] * x.action[0] + x.action[1] * x.action[1]),
    "action_change": lambda x, e, s, p: -(abs(x.action[0] - x.action_prev[0])
                                          + abs(x.action[1] - x.action_prev[1])),
    "throttle_change": lambda x, e, s, p: -abs(x.throttle_cmd - x.throttle_prev),
    "v_sat": _v_sat,
    "v_progress": lambda x, e, s, p: (abs(x.v_err_prev) - abs(x.v_err)) / x.dt,
    "away_rate": _away_rate,
}, {"inside": 0.1, "v_inside": 0.5, "v_sat": 2.0}, "a longitudinal reward block", units=("deg",))
BLOCKS = REWARDS.names
PARAM_BLOCKS = REWARDS.params

REWARD_PRESETS = REWARDS.presets
REWARD_PRESETS.update({
    # the pitch default's shape on both errors: linear errors, light rate and action costs,
    # sparse precision bonuses (0.1 deg, 0.5 m/s).
    "default": REWARDS.parse(
        "abs_err:0.25,abs_v_err:0.1,quad_q:0.0005,action_sq:0.05,action_change:0.2,"
        "inside@0.1:0.3,v_inside@0.5:0.3"),
    # training (the longitudinal preset, "v5" in docs/training.md): the pitch default's
    # blocks and precision bonuses (0.1 and 0.02 deg) as they are; for the airspeed, its
    # error bounded at 2 m/s (a long speed change no longer swamps the pitch terms and the
    # critic's scale) plus the rate at which it closes on the goal (shaping whose signal is
    # as immediate as the throttle's effect on the acceleration), and the precision bonuses
    # 0.5 and 0.1 m/s for the policy bar's 0.2 m/s SSE.
    "train": REWARDS.parse(
        "abs_err:0.25,quad_q:0.0005,action_sq:0.05,action_change:0.2,inside@0.1:0.3,inside@0.02:0.3,"
        "v_sat@2:0.1,v_progress:0.2,v_inside@0.5:0.3,v_inside@0.1:0.3"),
    # v5 with a third precision bonus, 0.01 deg ("v7", docs/training.md, "Runs"): v5's
    # policies came within a hair of the bar but for the overshoot of the smallest step
    # (0.014 deg on the 0.28 deg step from trim to level), which the 0.02 deg bonus does not
    # see: inside it, getting there first pays and going past costs nothing.
    "train_v7": REWARDS.parse(
        "abs_err:0.25,quad_q:0.0005,action_sq:0.05,action_change:0.2,inside@0.1:0.3,inside@0.02:0.3,"
        "inside@0.01:0.3,v_sat@2:0.1,v_progress:0.2,v_inside@0.5:0.3,v_inside@0.1:0.3"),
    # the previous training reward ("v2"): the airspeed error unbounded and weighed 0.2.
    "train_v2": REWARDS.parse(
        "abs_err:0.25,abs_v_err:0.2,quad_q:0.0005,action_sq:0.05,action_change:0.2,"
        "inside@0.1:0.3,inside@0.02:0.3,v_inside@0.5:0.3,v_inside@0.1:0.3"),
    # quadratic errors only (an ablation).
    "quadratic": REWARDS.parse("quad_err:0.1,quad_v_err:0.05,quad_q:0.0005,action_sq:0.05"),
})


def get_reward(name_or_text: str):
    return REWARDS.get(name_or_text, "a longitudinal reward preset")


def reward(spec, err: Number, v_err: Number, q: Number, action: tuple, action_prev: tuple,
           throttle_cmd: Number, throttle_prev: Number, v_err_prev: Number = 0.0, dt: float = 0.02) -> Number:
    """The reward of one step (see :class:`RewardInputs` for the arguments)."""
    return compute_reward(spec, RewardInputs(err, v_err, q, action, action_prev, throttle_cmd, throttle_prev,
                                             v_err_prev, dt))
