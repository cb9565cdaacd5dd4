"""The 6-DOF model's flight layer: roll, pitch and airspeed on the aileron, elevator, throttle
and rudder of a JSBSim aircraft, over MAVLink as ArduPlane flies them.

The names the flight engines read are listed in :mod:`rlpilot.autopilot.vehicle`. This model's:

- ``AIR_DATA`` True and the frames of :mod:`rlpilot.models.sixdof.flight_frames` (VFR_HUD,
  GLOBAL_POSITION_INT and ATTITUDE in, servos 1-4 out; the simulator
  :class:`~rlpilot.sitl.sixdof.SixDofSimulator`); ``JSBSIM_AIRCRAFT`` (``--aircraft seed|
  jsbsim:NAME``) and ``TURBULENCE`` (``rlpilot sitl --turbulence``);
- the four-channel computers behind :class:`~rlpilot.models.sixdof.flight_modes.SixDofLimits`:
  AIL_LIM_DEG/AIL_RATE_DEGS, ELEV_LIM_DEG/ELEV_RATE_DEGS, RUD_LIM_DEG/RUD_RATE_DEGS (degrees of
  the aircraft file's servo travel: a norm of 1 is its ``limit_deg``) and THR_MIN/MAX/SLEWRATE;
- ROLL_LIMIT_DEG (default 45, ArduPlane's; 0..60, the trained roll-goal range): GUIDED's roll
  targets are clamped to it, FBWA's roll stick spans it, MANUAL's bank protection sits 5° beyond;
- the modes (:mod:`rlpilot.models.sixdof.flight_modes`): GUIDED the policy, FBWA the LQR (or
  ``--controller pid``) with RC 1/2 as angle demands and RC 3 the throttle (without RC 3: the
  controller's throttle holds the airspeed target), MANUAL RC 1-4 to the surfaces behind the
  envelope protection;
- the shipped policy ``ppo_6dof.safetensors`` where the installation has it (:func:`default_policy`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

from rlpilot.autopilot.params import Below, ParamSpec, air_data_specs
from rlpilot.errors import CliError
from rlpilot.sim.aircraft import AircraftConfig

AIR_DATA = True
ATTITUDE_3D = True  # Rerun's 3-D view: the body, its path and the target ghost (rlpilot.viz.attitude3d; viz_shape)
JSBSIM_AIRCRAFT = True
TURBULENCE = True
SHIPPED_POLICY = "ppo_6dof.safetensors"
CLASSICAL = ("lqr", "pid")
ROLL_LIMIT_DEG = 45.0
ROLL_GOAL_RANGE_DEG = 60.0
TRACE_COLUMNS = ("airspeed_m_s", "airspeed_goal_m_s", "throttle_cmd", "phi_rad", "phi_goal_rad", "aileron_cmd",
                 "rudder_cmd")
SIM_TRACE_COLUMNS = ("phi_rad", "psi_rad", "p_rad_s", "r_rad_s", "airspeed_m_s", "alpha_rad", "beta_rad", "north_m",
                     "east_m", "alt_m", "lat_deg", "lon_deg", "aileron", "elevator", "throttle", "rudder",
                     "aileron_cmd", "elevator_cmd", "throttle_cmd", "rudder_cmd")
PARAM_RULES = (Below("THR_MIN", "THR_MAX"),)
#: the parameters that change the limits the computers fly behind (beyond the engine's)
LIMIT_PARAMS = ("AIL_LIM_DEG", "AIL_RATE_DEGS", "RUD_LIM_DEG", "RUD_RATE_DEGS")
#: the policy's 21 inputs (rlpilot/models/sixdof/learning.py, "Observation Space")
OBS_NAMES = ("e_phi", "e_theta", "e_v", "p", "q", "r", "phi", "theta", "v", "alpha_k", "beta_k", "prev_aileron",
             "prev_elevator", "prev_throttle", "prev_rudder", "phi_goal", "theta_goal", "v_goal", "int_phi",
             "int_theta", "int_v")


def aircraft_name(args) -> str:
    """``--aircraft``'s 6-DOF aircraft: ``seed`` (also for an rlpilot aircraft file) or ``jsbsim:NAME``."""
    name = getattr(args, "aircraft", None)
    return name if name and name.startswith("jsbsim:") else "seed"


def viz_shape(args, cfg: AircraftConfig, plant=None) -> dict[str, float]:
    """The span and the chord Rerun's 3-D view draws the aircraft with: the seed's from the
    aircraft file, a JSBSim aircraft's from its metrics (``plant``'s, else a plant built here)."""
    name = aircraft_name(args)
    if name == "seed":
        return {"span_m": cfg.airframe.span_m, "chord_m": cfg.airframe.mac_m}
    if plant is None:
        from rlpilot.sim.sixdof.plant import SixDofPlant

        plant = SixDofPlant(name, cfg)
    from rlpilot.sim.sixdof.fdm import FT

    return {"span_m": plant.fdm["metrics/bw-ft"] * FT, "chord_m": plant.fdm["metrics/cbarw-ft"] * FT}


def param_specs(cfg: AircraftConfig, args=None) -> tuple[ParamSpec, ...]:
    """ROLL_LIMIT_DEG, the aileron's and the rudder's limits, the airspeed envelope (``--aircraft``'s
    airspeed range about its cruise, :func:`cruise_airspeed_m_s`), the throttle."""
    from rlpilot.models.sixdof.aircraft import v_range_of

    out = [ParamSpec("ROLL_LIMIT_DEG", ROLL_LIMIT_DEG, 0.0, ROLL_GOAL_RANGE_DEG, "deg",
                     "largest bank target (GUIDED, FBWA's stick); MANUAL protects 5 deg beyond")]
    for name, servo, what in (("AIL", cfg.aileron, "aileron"), ("RUD", cfg.rudder, "rudder")):
        out += [ParamSpec(f"{name}_LIM_DEG", servo.limit_deg, 1.0, servo.limit_deg, "deg", f"{what} command authority"),
                ParamSpec(f"{name}_RATE_DEGS", servo.rate_limit_deg_s, 1.0, servo.rate_limit_deg_s, "deg/s",
                          f"{what} command rate limit")]
    name = aircraft_name(args)
    return (*out, *air_data_specs(cfg, "", v_range_of(name, cfg), cruise_airspeed_m_s(args, cfg)))


def cruise_airspeed_m_s(args, cfg: AircraftConfig) -> float:
    """The airspeed goal a flight starts with: the ``--aircraft``'s trim airspeed (the one the
    simulator starts at without --initial-airspeed-m-s)."""
    from rlpilot.sim.sixdof.plant import default_airspeed

    return default_airspeed(aircraft_name(args), cfg)


def limits_text(params) -> str:
    return (f"; roll ±{params['ROLL_LIMIT_DEG']:g} deg; aileron ±{params['AIL_LIM_DEG']:g} deg, "
            f"{params['AIL_RATE_DEGS']:g} deg/s; rudder ±{params['RUD_LIM_DEG']:g} deg, {params['RUD_RATE_DEGS']:g} "
            f"deg/s; throttle {params['THR_MIN']:g}..{params['THR_MAX']:g} %, {params['THR_SLEWRATE']:g} %/s; "
            f"airspeed {params['ARSPD_FBW_MIN']:g}..{params['ARSPD_FBW_MAX']:g} m/s")


def channel_limits(cfg: AircraftConfig, values: dict[str, float]):
    """:class:`SixDofLimits` from the parameter values (ValueError while THR_MIN >= THR_MAX)."""
    from rlpilot.models.sixdof.flight_modes import ChannelLimit, SixDofLimits

    if not values["THR_MIN"] < values["THR_MAX"]:
        raise ValueError("THR_MIN must stay below THR_MAX")
    out = []
    for name, servo in (("AIL", cfg.aileron), ("ELEV", cfg.actuator), ("THR", None), ("RUD", cfg.rudder)):
        if servo is None:
            out.append(ChannelLimit(values["THR_MIN"] / 100.0, values["THR_MAX"] / 100.0,
                                    values["THR_SLEWRATE"] / 100.0))
            continue
        lim = values[f"{name}_LIM_DEG"] / servo.limit_deg
        out.append(ChannelLimit(-lim, lim, values[f"{name}_RATE_DEGS"] / servo.limit_deg))
    return SixDofLimits(tuple(out), cfg.timing.dt_s)


def limits(name: str, params, current, aircraft, cfg: AircraftConfig):
    """The four channels' limits once ``name`` (an AIL_/ELEV_/RUD_/THR_ parameter) is set."""
    return channel_limits(cfg, params.values)


def default_policy() -> Path:
    """The shipped 6-DOF policy (package data ``ppo_6dof.safetensors``); CliError where absent."""
    from rlpilot.autopilot.policy_file import shipped_policies, shipped_policy

    if SHIPPED_POLICY not in shipped_policies():
        raise CliError(f"expected --policy PATH (a 6dof policy) or --controller lqr|pid with --model 6dof, got "
                       f"neither (this installation ships no {SHIPPED_POLICY})")
    return shipped_policy(SHIPPED_POLICY)


def flyable_policy(path: Path, cfg: AircraftConfig, aircraft: str = "seed"):
    """The 6-DOF policy at ``path`` as a controller, if it was trained on ``aircraft`` (CliError,
    one line, if not, or if the file is not a 6-DOF policy)."""
    from rlpilot.autopilot.policy_file import PolicyFileError
    from rlpilot.models.sixdof.policy import load

    try:
        pol = load(path)
    except PolicyFileError as exc:
        raise CliError(str(exc)) from None
    if pol.aircraft != aircraft:
        raise CliError(f"{path}: expected a policy for the aircraft {aircraft}, got one trained on {pol.aircraft} "
                       "(give the autopilot the policy's --aircraft)")
    return pol


def fly(args, cfg: AircraftConfig, lim, pwm, policy_path: Path | None, envelope: Callable):
    """The four-channel computers, the mode manager and the frames (module docstring)."""
    from rlpilot.autopilot.controllers import FlightComputer
    from rlpilot.autopilot.vehicle import Flight
    from rlpilot.link.pwm import PwmQuantizer
    from rlpilot.models.sixdof.aircraft import Aircraft
    from rlpilot.models.sixdof.evaluation import resolve_controller
    from rlpilot.models.sixdof.flight_frames import SixDofFrames
    from rlpilot.models.sixdof.flight_modes import Flown, SixDofModes
    from rlpilot.sim.sixdof.plant import SixDofPlant

    name = aircraft_name(args)
    if args.controller and args.controller not in CLASSICAL:
        raise CliError(f"expected --controller in {', '.join(CLASSICAL)} with --model 6dof, got {args.controller!r}")
    fbwa_name = args.controller or "lqr"
    ac = Aircraft(name, cfg)
    try:
        classical_ctl = resolve_controller(fbwa_name, ac)
        level = tuple(float(x) for x in SixDofPlant(name, cfg).trim.controls)
    except ValueError as exc:
        raise CliError(f"--aircraft {name}: {exc}") from None
    policy = None if args.controller else flyable_policy(policy_path, cfg, name)
    values = {s.name: s.default for s in param_specs(cfg, args)}
    values.update(ELEV_LIM_DEG=math.degrees(lim.limit_rad), ELEV_RATE_DEGS=math.degrees(lim.rate_limit_rad_s))
    four = channel_limits(cfg, values)
    classical = FlightComputer(Flown(classical_ctl, fbwa_name), four)
    learned = None if policy is None else FlightComputer(Flown(policy, f"policy {Path(str(policy_path)).name}"), four)
    surfaces, throttle_pwm = surface_pwms(cfg)
    prot = protection(cfg, four, envelope, name, level)
    disarmed = (level[0], level[1], 0.0, level[3])
    modes = SixDofModes(classical, learned, level, envelope, surfaces=surfaces, throttle_pwm=throttle_pwm,
                        protection=prot, armed=not args.start_disarmed, disarmed_command=disarmed)
    dither = not args.no_pwm_dither
    frames = SixDofFrames(tuple(PwmQuantizer(s, dither) for s in surfaces), throttle_pwm, level,
                          cfg.actuator.limit_deg, name)
    what = fbwa_name if policy is None else f"policy {policy_path}"
    primary = learned.controller if learned is not None else classical.controller
    return Flight(modes, frames, what, fbwa_name, primary, () if policy is None else OBS_NAMES)


def protection(cfg: AircraftConfig, limits, pitch_range: Callable, aircraft: str = "seed", trim: tuple | None = None):
    """MANUAL's envelope protection (:class:`~rlpilot.models.sixdof.flight_modes.SixDofProtection`):
    the aircraft's PID gains for the hold law, about ``trim`` (default: the nominal level trim),
    its stall limit (the seed's ``[envelope] alpha_max_deg``, else the task's 16°)."""
    from rlpilot.models.sixdof.flight_modes import SixDofProtection
    from rlpilot.models.sixdof.pid import gains_for

    if trim is None:
        from rlpilot.sim.sixdof.plant import SixDofPlant

        trim = tuple(float(x) for x in SixDofPlant(aircraft, cfg).trim.controls)
    alpha = (cfg.envelope.alpha_max_deg if aircraft == "seed" else 16.0) * math.pi / 180.0
    return SixDofProtection(limits, gains_for(aircraft), trim, pitch_range, alpha, math.radians(ROLL_LIMIT_DEG))


def surface_pwms(cfg: AircraftConfig):
    """((aileron, elevator, rudder) SurfacePwm, the throttle's ThrottlePwm): the aircraft file's
    servo calibrations; the rudder flipped (the wire's positive is nose right)."""
    from rlpilot.link.pwm import PwmMap, SurfacePwm, ThrottlePwm

    return ((SurfacePwm(PwmMap.from_actuator(cfg.aileron)), SurfacePwm(PwmMap.from_actuator(cfg.actuator)),
             SurfacePwm(PwmMap.from_actuator(cfg.rudder), -1.0)), ThrottlePwm.from_throttle(cfg.throttle))


def sim_plant(args, cfg: AircraftConfig, options: Callable[[], dict]):
    """The simulator's JSBSim plant (``--aircraft``), trimmed in level flight at
    ``--initial-airspeed-m-s``, with ``--turbulence`` seeded by ``--seed``."""
    from rlpilot.models.sixdof.aircraft import v_range_of
    from rlpilot.process import check_number
    from rlpilot.sim.sixdof.fdm import Settings
    from rlpilot.sim.sixdof.plant import SixDofPlant

    for flag, value, default in (("--initial-pitch-deg", args.initial_pitch_deg, 0.0), ("--gusts", args.gusts, "off"),
                                 ("--noise", args.noise, "off"), ("--aero-scale", args.aero_scale, "1"),
                                 ("--servo-rate-deg-s", args.servo_rate_deg_s, None),
                                 ("--servo-lag-s", args.servo_lag_s, None)):
        if value != default:
            raise ValueError(f"expected no {flag} with --model 6dof (it starts in level trim at "
                             f"--initial-airspeed-m-s; --turbulence disturbs it), got {value}")
    name = aircraft_name(args)
    lo, hi = v_range_of(name, cfg)
    seed = 0 if args.seed is None else int(args.seed) % (2 ** 31)
    plant = SixDofPlant(name, cfg, Settings(turbulence=args.turbulence, seed=seed))
    v = None if args.initial_airspeed_m_s is None else check_number(
        f"--initial-airspeed-m-s (the {name} aircraft's airspeed range)", args.initial_airspeed_m_s, lo, hi)
    plant.reset(v)
    return plant


def simulator(cfg: AircraftConfig):
    """The simulator loop (called with the plant, the endpoint and its options)."""
    from functools import partial

    from rlpilot.sitl.sixdof import SixDofSimulator

    surfaces, throttle_pwm = surface_pwms(cfg)
    return partial(SixDofSimulator, surfaces=surfaces, throttle_pwm=throttle_pwm)
