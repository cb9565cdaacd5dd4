"""Reward blocks of the longitudinal task, composable by name with weights (as rl/reward.py).

A reward is ``"block[@param]:weight, ..."``; angles in degrees, airspeed in m/s:

=====================  ===========================================================
block                  value (before its weight)
=====================  ===========================================================
``abs_err``            −|e| (e = θ_goal − θ) [deg]
``quad_err``           −e² [deg²]
``abs_v_err``          −|e_V| (e_V = V_goal − V) [m/s]
``v_sat@T``            −min(|e_V|, T) [m/s] (default 2): the airspeed error, bounded, so
                       that a long speed change does not swamp the pitch terms
``v_progress``         (|e_V| before the step − |e_V| after it) / dt [m/s²]: how fast the
                       airspeed closes on its goal (potential-based shaping, Φ = −|e_V|,
                       with γ = 1), a signal as immediate as the throttle's effect on the
                       acceleration, where the error itself changes over seconds
``quad_v_err``         −e_V² [(m/s)²]
``quad_q``             −q² [(deg/s)²]
``away_rate``          −max(0, −sign(e)·q) [deg/s]: the pitch rate away from the goal
                       (0 while θ closes on it): an overshoot costs from its first
                       degree-fraction on, however small the step (a function of the
                       observed e and q, so the critic can know it). Tried at 0.3 on
                       top of ``train`` ("v6"): worse, as gusts make it a large
                       penalty everywhere (docs/training.md, "Runs")
``inside@T``           1 while |e| < T deg (default 0.1)
``v_inside@T``         1 while |e_V| < T m/s (default 0.5)
``action_sq``          −(a_e² + a_t²): both raw actions
``action_change``      −(|Δa_e| + |Δa_t|)
``throttle_change``    −|Δthrottle command| (0..1 units)
=====================  ===========================================================

Every block is plain arithmetic on floats (one env) or numpy arrays (the batched env).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rlpilot.rl.reward import parse_terms

Number = Any
DEG = 57.29577951308232
BLOCKS = ("abs_err", "quad_err", "abs_v_err", "quad_v_err", "quad_q", "inside", "v_inside",
          "action_sq", "action_change", "throttle_change", "v_sat", "v_progress", "away_rate")
PARAM_BLOCKS = {"inside": 0.1, "v_inside": 0.5, "v_sat": 2.0}


@dataclass(frozen=True)
class LongRewardSpec:
    """A weighted sum of blocks: ``terms`` = ((block, weight, param), ...)."""

    terms: tuple[tuple[str, float, float | None], ...]
    text: str = ""

    @classmethod
    def parse(cls, text: str) -> "LongRewardSpec":
        return cls(tuple(parse_terms(text, BLOCKS, PARAM_BLOCKS, "a longitudinal reward block")), text)


LONG_REWARD_PRESETS: dict[str, LongRewardSpec] = {
    # the pitch default's shape on both errors: linear errors, light rate and action costs,
    # sparse precision bonuses (0.1 deg, 0.5 m/s).
    "default": LongRewardSpec.parse(
        "abs_err:0.25,abs_v_err:0.1,quad_q:0.0005,action_sq:0.05,action_change:0.2,"
        "inside@0.1:0.3,v_inside@0.5:0.3"),
    # training (rl/train_long.py, the longitudinal preset, "v5" in docs/training.md): the
    # pitch default's blocks and precision bonuses (0.1 and 0.02 deg) as they are; for the
    # airspeed, its error bounded at 2 m/s (a long speed change no longer swamps the pitch
    # terms and the critic's scale) plus the rate at which it closes on the goal (shaping
    # whose signal is as immediate as the throttle's effect on the acceleration), and the
    # precision bonuses 0.5 and 0.1 m/s for the policy bar's 0.2 m/s SSE.
    "train": LongRewardSpec.parse(
        "abs_err:0.25,quad_q:0.0005,action_sq:0.05,action_change:0.2,inside@0.1:0.3,inside@0.02:0.3,"
        "v_sat@2:0.1,v_progress:0.2,v_inside@0.5:0.3,v_inside@0.1:0.3"),
    # v5 with a third precision bonus, 0.01 deg ("v7", docs/training.md, "Runs"): v5's
    # policies came within a hair of the bar but for the overshoot of the smallest step
    # (0.014 deg on the 0.28 deg step from trim to level), which the 0.02 deg bonus does not
    # see: inside it, getting there first pays and going past costs nothing.
    "train_v7": LongRewardSpec.parse(
        "abs_err:0.25,quad_q:0.0005,action_sq:0.05,action_change:0.2,inside@0.1:0.3,inside@0.02:0.3,"
        "inside@0.01:0.3,v_sat@2:0.1,v_progress:0.2,v_inside@0.5:0.3,v_inside@0.1:0.3"),
    # the previous training reward ("v2"): the airspeed error unbounded and weighed 0.2.
    "train_v2": LongRewardSpec.parse(
        "abs_err:0.25,abs_v_err:0.2,quad_q:0.0005,action_sq:0.05,action_change:0.2,"
        "inside@0.1:0.3,inside@0.02:0.3,v_inside@0.5:0.3,v_inside@0.1:0.3"),
    # quadratic errors only (an ablation).
    "quadratic": LongRewardSpec.parse("quad_err:0.1,quad_v_err:0.05,quad_q:0.0005,action_sq:0.05"),
}


def get_long_reward(name_or_text: str) -> LongRewardSpec:
    if name_or_text in LONG_REWARD_PRESETS:
        return LONG_REWARD_PRESETS[name_or_text]
    if ":" not in name_or_text and "," not in name_or_text:
        raise ValueError(f"expected a longitudinal reward preset in {sorted(LONG_REWARD_PRESETS)} or "
                         f"'block:weight,...', got {name_or_text!r}")
    return LongRewardSpec.parse(name_or_text)


def _abs(x: Number) -> Number:
    return np.abs(x) if isinstance(x, np.ndarray) else abs(x)


def _ind(cond: Number) -> Number:
    return cond.astype(float) if isinstance(cond, np.ndarray) else (1.0 if cond else 0.0)


def long_reward(spec: LongRewardSpec, err: Number, v_err: Number, q: Number, action: tuple,
                action_prev: tuple, throttle_cmd: Number, throttle_prev: Number,
                v_err_prev: Number = 0.0, dt: float = 0.02) -> Number:
    """The reward of one step: ``err`` [rad], ``v_err`` [m/s], ``q`` [rad/s] after the step,
    the two raw actions (elevator, throttle) of this and the previous step, the throttle
    commands of this and the previous step, ``v_err_prev`` the airspeed error before the
    step (against the same goal) and ``dt`` the step [s]."""
    e = err * DEG
    total: Number = 0.0
    for block, w, p in spec.terms:
        if block == "abs_err":
            v = -_abs(e)
        elif block == "quad_err":
            v = -(e * e)
        elif block == "abs_v_err":
            v = -_abs(v_err)
        elif block == "quad_v_err":
            v = -(v_err * v_err)
        elif block == "quad_q":
            qd = q * DEG
            v = -(qd * qd)
        elif block == "inside":
            v = _ind(_abs(e) < p)
        elif block == "v_inside":
            v = _ind(_abs(v_err) < p)
        elif block == "action_sq":
            v = -(action[0] * action[0] + action[1] * action[1])
        elif block == "action_change":
            v = -(_abs(action[0] - action_prev[0]) + _abs(action[1] - action_prev[1]))
        elif block == "v_sat":
            v = -np.minimum(_abs(v_err), p) if isinstance(v_err, np.ndarray) else -min(abs(v_err), p)
        elif block == "v_progress":
            v = (_abs(v_err_prev) - _abs(v_err)) / dt
        elif block == "away_rate":
            qd = q * DEG
            v = -np.maximum(0.0, -np.sign(e) * qd) if isinstance(e, np.ndarray) else \
                -max(0.0, -(qd if e > 0 else (-qd if e < 0 else 0.0)))
        else:  # throttle_change
            v = -_abs(throttle_cmd - throttle_prev)
        total = total + w * v
    return total


_CODES = {b: i for i, b in enumerate(BLOCKS)}


def long_reward_codes(spec: LongRewardSpec) -> tuple[tuple[int, float, float | None], ...]:
    """``spec.terms`` with each block as its index in :data:`BLOCKS` (for :func:`long_reward_float`)."""
    return tuple((_CODES[b], w, p) for b, w, p in spec.terms)


def long_reward_float(codes: tuple, err: float, v_err: float, q: float, a_e: float, a_t: float,
                      prev_e: float, prev_t: float, throttle_cmd: float, throttle_prev: float,
                      v_err_prev: float = 0.0, dt: float = 0.02) -> float:
    """:func:`long_reward` for one env (Python floats), the same arithmetic in the same order:
    ``codes`` from :func:`long_reward_codes`, the actions as four floats."""
    e = err * DEG
    total = 0.0
    for code, w, p in codes:
        if code == 0:
            v = -abs(e)
        elif code == 1:
            v = -(e * e)
        elif code == 2:
            v = -abs(v_err)
        elif code == 3:
            v = -(v_err * v_err)
        elif code == 4:
            qd = q * DEG
            v = -(qd * qd)
        elif code == 5:
            v = 1.0 if abs(e) < p else 0.0
        elif code == 6:
            v = 1.0 if abs(v_err) < p else 0.0
        elif code == 7:
            v = -(a_e * a_e + a_t * a_t)
        elif code == 8:
            v = -(abs(a_e - prev_e) + abs(a_t - prev_t))
        elif code == 9:
            v = -abs(throttle_cmd - throttle_prev)
        elif code == 10:
            v = -min(abs(v_err), p)
        elif code == 11:
            v = (abs(v_err_prev) - abs(v_err)) / dt
        else:
            qd = q * DEG
            v = -max(0.0, -(qd if e > 0 else (-qd if e < 0 else 0.0)))
        total = total + w * v
    return total
