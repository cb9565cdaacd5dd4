"""``rlpilot autopilot`` flying the longitudinal model: pitch with the elevator and
airspeed with the throttle (``--model longitudinal``, or a longitudinal policy file).

The same loop, modes, parameters and failsafes as pure pitch (:mod:`rlpilot.autopilot.service`);
what differs is built here: the two-output computers behind both limits (the aircraft's
elevator limits, tightened by the flags, and its throttle limits), the frame model
(VFR_HUD + ATTITUDE in, servos 2 and 3 out, :mod:`rlpilot.autopilot.frames`) and the
trims (level flight at the flight condition's airspeed; disarmed: throttle 0 %).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from rlpilot.autopilot.classical_long import LONG_CLASSICAL, make_long_controller
from rlpilot.autopilot.frames import LongComputer, LongFrames, LongLimits
from rlpilot.autopilot.limits import ElevatorLimits, ThrottleLimits
from rlpilot.autopilot.long_policy import LongPolicyController, long_limits
from rlpilot.autopilot.long_trim import trim_table
from rlpilot.autopilot.modes import ModeManager
from rlpilot.autopilot.policy_file import PolicyFileError, load_policy
from rlpilot.errors import CliError
from rlpilot.link.pwm import PwmMap, PwmQuantizer, ThrottlePwm
from rlpilot.sim.aircraft import AircraftConfig

LONG_TRACE_COLUMNS = ("t_s", "theta_rad", "q_rad_s", "theta_goal_rad", "elevator_cmd_rad", "pwm_us",
                      "policy_raw", "latency_ms", "mode", "armed", "airspeed_m_s", "airspeed_goal_m_s",
                      "throttle_cmd")


@dataclass
class LongSetup:
    modes: ModeManager
    frames: LongFrames
    what: str          # what flies, one line
    fbwa: str          # the classical controller's name
    policy: object | None


def flyable_long_policy(path: Path, cfg: AircraftConfig) -> LongPolicyController:
    """The longitudinal policy at ``path`` if its limits are the aircraft's (CliError, one
    line showing both sides, if not)."""
    try:
        policy = load_policy(path, expect_model="longitudinal", expect_limits=ElevatorLimits.from_config(cfg))
    except PolicyFileError as exc:
        raise CliError(str(exc)) from None
    _, thr = long_limits(policy)
    ours = ThrottleLimits.from_config(cfg)
    if not all(math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) for a, b in
               ((thr.low, ours.low), (thr.high, ours.high), (thr.rate_limit_per_s, ours.rate_limit_per_s),
                (thr.dt_s, ours.dt_s))):
        raise CliError(f"{path}: throttle limits mismatch: the aircraft has {ours.low:g}..{ours.high:g}, "
                       f"{ours.rate_limit_per_s:g}/s, dt {ours.dt_s:g} s; the policy has {thr.low:g}..{thr.high:g}, "
                       f"{thr.rate_limit_per_s:g}/s, dt {thr.dt_s:g} s")
    return LongPolicyController(policy, cfg)


def long_setup(args: argparse.Namespace, cfg: AircraftConfig, limits: ElevatorLimits, pwm: PwmMap,
               policy_path: Path | None, pitch_range: Callable[[], tuple[float, float]]) -> LongSetup:
    from rlpilot.sim.longitudinal import trim

    if args.controller and args.controller not in LONG_CLASSICAL:
        raise CliError(f"expected --controller in {', '.join(LONG_CLASSICAL)} with --model longitudinal, "
                       f"got {args.controller!r}")
    both = LongLimits(limits, ThrottleLimits.from_config(cfg))
    fbwa_name = args.controller or "lqr"
    classical = LongComputer(make_long_controller(fbwa_name, cfg), both)
    policy = None if args.controller else flyable_long_policy(policy_path, cfg)
    learned = None if policy is None else LongComputer(policy, both)
    level = trim(cfg, cfg.flight_condition.airspeed_m_s)
    level_cmd = (float(level.elevator_rad), float(level.throttle))
    throttle_pwm = ThrottlePwm.from_throttle(cfg.throttle)
    from rlpilot.autopilot.protection import longitudinal_protection

    modes = ModeManager(classical, learned, pwm, level_cmd, pitch_range, armed=not args.start_disarmed,
                        disarmed_command=(level_cmd[0], 0.0), throttle_pwm=throttle_pwm,
                        protection=longitudinal_protection(cfg, limits, pitch_range))
    frames = LongFrames(PwmQuantizer(pwm, not args.no_pwm_dither), throttle_pwm, trim_table(cfg).at)
    what = fbwa_name if policy is None else f"policy {policy_path}"
    return LongSetup(modes, frames, what, fbwa_name, policy)


def policy_model(path: Path) -> str:
    """The model a policy file flies (``pitch`` for files from before the longitudinal model)."""
    try:
        return str(load_policy(path).meta.get("model", "pitch"))
    except PolicyFileError as exc:
        raise CliError(str(exc)) from None
