"""The pitch model's reward blocks (the seed's chapters 4-5) and presets, for the reward
engine of :mod:`rlpilot.rl.reward` (``"name[@param]:weight,..."``).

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
from dataclasses import dataclass

import numpy as np

from rlpilot.autopilot.classical import SEED_GAINS
from rlpilot.rl.reward import Blocks, where

Number = object
DEG = 180.0 / math.pi


@dataclass(slots=True)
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


def _quad_q(x, e, s, p):
    qq = x.q * s
    return -(qq * qq)


def _quad_qdot(x, e, s, p):
    qd = x.q_dot * s
    return -(qd * qd)


def _pid(x, e, s, p):
    kp, ki, kd = SEED_GAINS  # the thesis' PID (autopilot.classical)
    pid = -(kp * x.err + ki * x.err_integral) + kd * x.q
    return -abs((pid - x.cmd) * s)


def _overshoot(x, e, s, p):
    past = -e * x.step_sign
    return -where(past > 0.0, past, 0.0)


def _overshoot_rel(x, e, s, p):  # degrees past the goal over the step's degrees (unit-free)
    past = -x.err * x.step_sign * DEG
    size = x.step_size * DEG
    return -where(past > 0.0, past, 0.0) / where(size > p, size, p)


REWARDS = Blocks({
    "quad_err": lambda x, e, s, p: -(e * e),
    "quad_q": _quad_q,
    "quad_qdot": _quad_qdot,
    "abs_err": lambda x, e, s, p: -abs(e),
    "bonus": lambda x, e, s, p: where(abs(e) < p, p - e * e, 0.0),
    "penalty": lambda x, e, s, p: where(abs(e) > p, -(e * e), 0.0),
    "inside": lambda x, e, s, p: where(abs(x.err) < math.radians(p), 1.0, 0.0),
    "elevator_change": lambda x, e, s, p: -abs((x.cmd - x.cmd_prev) * s),
    "action_change": lambda x, e, s, p: -abs(x.action - x.action_prev),
    "action_sq": lambda x, e, s, p: -(x.action * x.action),
    "pid": _pid,
    "gaussian": lambda x, e, s, p: np.exp(-(e * e)) if isinstance(e, np.ndarray) else math.exp(-(e * e)),
    "integral": lambda x, e, s, p: -abs(0.5 * (e + x.err_prev * s) * x.dt),
    "overshoot": _overshoot,
    "overshoot_rel": _overshoot_rel,
}, {"bonus": 1.0, "penalty": 3.0, "inside": 0.1, "overshoot_rel": 0.5})
BLOCKS = REWARDS.names
PARAM_BLOCKS = REWARDS.params

REWARD_PRESETS = REWARDS.presets
REWARD_PRESETS.update({
    # §5.4 / §6.1: the thesis' final DDPG reward, theta (and q, de) in degrees.
    "seed": REWARDS.parse("quad_err:1,quad_q:1,elevator_change:1,bonus@1:10", "deg"),
    # §5.1: -20*dtheta^2 - q^2, +100*(1deg - dtheta^2) inside 1 deg, radians.
    "seed_5_1": REWARDS.parse(f"quad_err:20,quad_q:1,bonus@{math.radians(1):.10g}:100", "rad"),
    # §5.2: -1e4*dtheta^2 - 1e4*q^2 - qdot^2, +10*(1deg - dtheta^2), radians.
    "seed_5_2": REWARDS.parse(
        f"quad_err:10000,quad_q:10000,quad_qdot:1,bonus@{math.radians(1):.10g}:10", "rad"),
    # §5.3: the PID-based reward.
    "seed_pid": REWARDS.parse("pid:1", "rad"),
    # §5.3: with the penalty beyond 3 deg, degrees.
    "seed_5_3": REWARDS.parse("quad_err:1,quad_q:1,elevator_change:1,bonus@1:10,penalty@3:10", "deg"),
    # rlpilot's default (rate action): linear error, light rate and action costs,
    # sparse precision bonuses at 0.1 and 0.02 deg.
    "default": REWARDS.parse(
        "abs_err:0.25,quad_q:0.0005,action_sq:0.05,action_change:0.2,inside@0.1:0.3,inside@0.02:0.3",
        "deg"),
})


def get_reward(name_or_text: str):
    """A preset name, or a block expression (angles in degrees)."""
    return REWARDS.get(name_or_text)
