"""The pure-pitch model's flight layer: what ``rlpilot autopilot`` and ``rlpilot sitl`` fly.

The names the flight engines read are listed in :mod:`rlpilot.autopilot.vehicle`. This
model: ATTITUDE in, servo 2 out (:class:`~rlpilot.autopilot.frames.AttitudeFrames`, the
simulator :class:`~rlpilot.sitl.loop.Simulator`), no VFR_HUD, airspeed goal or throttle,
so no parameter of its own (no ARSPD_*/THR_*); GUIDED flies the shipped
``ddpg.safetensors`` unless told otherwise, FBWA the LQR (or ``--controller``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from rlpilot.errors import CliError
from rlpilot.models.pitch import MODEL
from rlpilot.sim.aircraft import AircraftConfig, default_config

if TYPE_CHECKING:  # pragma: no cover
    from rlpilot.autopilot.limits import ElevatorLimits
    from rlpilot.autopilot.policy_file import PolicyController
    from rlpilot.autopilot.protection import EnvelopeProtection
    from rlpilot.autopilot.vehicle import Flight

# the autopilot's pieces are imported where they are used: the simulator process reads this
# layer too (its plant and loop) and starts without them

AIR_DATA = False
MODEL_RTOL = 1e-6
TRACE_COLUMNS: tuple[str, ...] = ()
SIM_TRACE_COLUMNS: tuple[str, ...] = ()
SHIPPED_POLICY = "ddpg.safetensors"
PARAM_RULES: tuple = ()


def param_specs(cfg: AircraftConfig, args=None) -> tuple:
    """Pure pitch adds no parameter: airspeed is the flight condition's, no throttle."""
    return ()


def limits_text(params) -> str:
    return ""


def limits(name: str, params, current, aircraft: ElevatorLimits, cfg: AircraftConfig):
    """The limits after the parameter ``name`` was set (ELEV_LIM_DEG, ELEV_RATE_DEGS)."""
    return aircraft.tightened(params["ELEV_LIM_DEG"], params["ELEV_RATE_DEGS"])


def nominal_model_of(cfg: AircraftConfig) -> tuple[float, ...]:
    """(k, cm0, cm_alpha, cm_q_eff, cm_de) of ``cfg``'s nominal plant (the observer's model)."""
    from rlpilot.sim.dynamics import PlantParams

    p = PlantParams.from_config(cfg)
    return (float(p.k_per_s2), float(p.cm0), float(p.cm_alpha), float(p.cm_q_eff), float(p.cm_de))


def default_policy() -> Path:
    from rlpilot.autopilot.policy_file import PolicyFileError, shipped_policy

    try:
        return shipped_policy(SHIPPED_POLICY)
    except PolicyFileError as exc:
        raise CliError(f"expected the shipped policy {SHIPPED_POLICY}, got none ({exc}); train one, or fly "
                       f"--policy PATH or --controller lqr") from None


def flyable_policy(path: Path, cfg: AircraftConfig) -> PolicyController:
    """The policy at ``path`` if it fits ``cfg`` (CliError showing both sides if not)."""
    from rlpilot.autopilot.limits import ElevatorLimits
    from rlpilot.autopilot.policy_file import PolicyController, PolicyFileError, load_policy

    try:
        policy = load_policy(path, expect_limits=ElevatorLimits.from_config(cfg), expect_model=MODEL.name)
    except PolicyFileError as exc:
        raise CliError(str(exc)) from None
    model = policy.obs_spec.model
    if model is not None:
        ours = nominal_model_of(cfg)
        if not all(math.isclose(a, b, rel_tol=MODEL_RTOL, abs_tol=1e-12) for a, b in zip(model, ours)):
            show = (lambda v: "(" + ", ".join(f"{x:.6g}" for x in v) + ")")
            raise CliError(f"{path}: observer model mismatch: the aircraft has (k, cm0, cm_alpha, cm_q_eff, "
                           f"cm_de) = {show(ours)}, the policy has {show(model)}")
    return PolicyController(policy)


def fly(args, cfg: AircraftConfig, lim: ElevatorLimits, pwm, policy_path: Path | None, envelope) -> Flight:
    """The mode manager (GUIDED: the policy; FBWA: the LQR, or ``--controller``), the frames."""
    from rlpilot.autopilot.controllers import FlightComputer
    from rlpilot.autopilot.frames import AttitudeFrames
    from rlpilot.autopilot.make import make_controller
    from rlpilot.autopilot.modes import ModeManager
    from rlpilot.autopilot.vehicle import Flight
    from rlpilot.link.pwm import PwmQuantizer
    from rlpilot.sim.dynamics import PlantParams, trim_elevator

    if args.controller:
        primary, what = make_controller(args.controller, lim, cfg=cfg), args.controller
    else:
        primary, what = flyable_policy(policy_path, cfg), f"policy {policy_path}"
    classical = make_controller("lqr", lim, cfg=cfg) if not args.controller else primary
    learned = None if args.controller else FlightComputer(primary, lim)
    p = PlantParams.from_config(cfg)
    modes = ModeManager(FlightComputer(classical, lim), learned, pwm, float(trim_elevator(0.0, p)), envelope,
                        armed=not args.start_disarmed, protection=protection(cfg, lim, envelope))
    frames = AttitudeFrames(PwmQuantizer(pwm, not args.no_pwm_dither), lambda th: float(trim_elevator(th, p)))
    obs = () if args.controller else primary.policy.obs_spec.names
    return Flight(modes, frames, what, classical.name, primary, obs)


def protection(cfg: AircraftConfig | None, limits: ElevatorLimits, pitch_range: Callable[[], tuple[float, float]]
               ) -> EnvelopeProtection:
    """MANUAL's envelope protection (:mod:`rlpilot.autopilot.protection`)."""
    # pure pitch: θ only (α = θ in this model); the model is exact (linear)
    import numpy as np

    from rlpilot.autopilot import protection as P
    from rlpilot.sim.dynamics import PlantParams, linearised, trim_elevator

    cfg = cfg or default_config()
    p = PlantParams.from_config(cfg)
    a, b, c = linearised(p)
    ad, bd, dd = P.discrete_model(a, b, c, cfg.timing.dt_s)
    steps = int(round(P.HORIZON_S / cfg.timing.dt_s))
    pred = P.Predictor(ad, bd, dd, [P.Output("theta", np.array([1.0, 0.0]), 0.0)], steps, **P.assumed_servo(cfg))
    trim_at = (lambda name, y: float(trim_elevator(y, p)))
    over = math.radians(P.THETA_OVERSHOOT_DEG)

    def model(m):
        return pred, np.array([m.theta_rad, m.q_rad_s]), trim_at, {"theta": m.theta_rad}

    def edges(m):
        lo, hi = pitch_range()
        return {"theta": P.Edge(lo - over, hi + over, lo, hi)}

    return P.EnvelopeProtection(limits, model, edges, *P.hold_gains(cfg))


def sim_plant(args, cfg: AircraftConfig, options: Callable[[], dict]):
    """The simulator's plant, trimmed at ``--initial-pitch-deg``."""
    from rlpilot.sim.plant import Plant

    if args.initial_airspeed_m_s is not None:
        raise ValueError(f"expected --initial-airspeed-m-s with --model longitudinal only, got "
                         f"{args.initial_airspeed_m_s:g} with --model pitch")
    plant = Plant(cfg, **options())
    plant.reset(math.radians(args.initial_pitch_deg))
    return plant


def simulator(cfg: AircraftConfig):
    """The simulator loop (a class, called with the plant, the endpoint and its options):
    ATTITUDE out, servo2 in."""
    from rlpilot.sitl.loop import Simulator

    return Simulator
