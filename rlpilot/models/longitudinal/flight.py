"""The longitudinal model's flight layer: pitch on the elevator, airspeed on the throttle.

The names the flight engines read are listed in :mod:`rlpilot.autopilot.vehicle` (the
pure-pitch model's ``flight.py`` has the same ones). This model's:

- ``AIR_DATA``: True: VFR_HUD + ATTITUDE in, servos 2 and 3 out
  (:class:`~rlpilot.autopilot.frames.AirDataFrames`; the simulator:
  :class:`~rlpilot.sitl.air_data.AirDataSimulator`);
- the two-output computers behind both limits (the aircraft's elevator limits, tightened
  by the flags, and its throttle limits, the THR_* parameters);
- the trims: level flight at the flight condition's airspeed; disarmed: throttle 0 %;
- the parameters ARSPD_FBW_MIN/MAX (the DO_CHANGE_SPEED range) and THR_MIN/MAX/SLEWRATE;
- FBWA: the longitudinal LQR unless ``--controller pid``; the shipped policy
  ``ddpg_longitudinal.safetensors`` where the installation has it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from rlpilot.autopilot.params import Below, ParamSpec, air_data_specs
from rlpilot.errors import CliError
from rlpilot.models.longitudinal import MODEL
from rlpilot.sim.aircraft import AircraftConfig, default_config

if TYPE_CHECKING:  # pragma: no cover
    from rlpilot.autopilot.limits import ElevatorLimits, LongLimits, ThrottleLimits
    from rlpilot.autopilot.policy_file import LongPolicyController
    from rlpilot.autopilot.protection import EnvelopeProtection
    from rlpilot.autopilot.vehicle import Flight

# the autopilot's pieces are imported where they are used: the simulator process reads this
# layer too (its plant and loop) and starts without them

AIR_DATA = True
TRACE_COLUMNS = ("airspeed_m_s", "airspeed_goal_m_s", "throttle_cmd")
SIM_TRACE_COLUMNS = ("airspeed_m_s", "alpha_rad", "alt_m", "climb_m_s", "throttle", "throttle_cmd")
PARAM_RULES = (Below("THR_MIN", "THR_MAX"),)


def param_specs(cfg: AircraftConfig, args=None) -> tuple[ParamSpec, ...]:
    """The airspeed envelope (what DO_CHANGE_SPEED is clamped to) and the throttle limits."""
    return air_data_specs(cfg, " (longitudinal)")


def limits_text(params) -> str:
    return (f"; throttle {params['THR_MIN']:g}..{params['THR_MAX']:g} %, {params['THR_SLEWRATE']:g} %/s; "
            f"airspeed {params['ARSPD_FBW_MIN']:g}..{params['ARSPD_FBW_MAX']:g} m/s")


def throttle_limits(params, cfg: AircraftConfig) -> ThrottleLimits | None:
    """The THR_* parameters as ThrottleLimits (None while THR_MIN is not below THR_MAX)."""
    from rlpilot.autopilot.limits import ThrottleLimits

    lo, hi = params["THR_MIN"] / 100.0, params["THR_MAX"] / 100.0
    if not lo < hi:
        return None
    return ThrottleLimits(lo, hi, params["THR_SLEWRATE"] / 100.0, cfg.timing.dt_s)


def limits(name: str, params, current: LongLimits, aircraft: ElevatorLimits, cfg: AircraftConfig) -> LongLimits:
    """Both limits once ``name`` (ELEV_* or THR_*) is set; THR_MIN >= THR_MAX is refused."""
    from rlpilot.autopilot.limits import LongLimits

    if name.startswith("ELEV_"):
        return LongLimits(aircraft.tightened(params["ELEV_LIM_DEG"], params["ELEV_RATE_DEGS"]), current.throttle)
    thr = throttle_limits(params, cfg)
    if thr is None:
        raise ValueError("THR_MIN must stay below THR_MAX")
    return LongLimits(current.elevator, thr)


def default_policy() -> Path:
    from rlpilot.autopilot.policy_file import shipped_long_policy

    path = shipped_long_policy()
    if path is None:
        raise CliError("expected --policy PATH (a longitudinal policy) or --controller lqr|pid with --model "
                       "longitudinal, got neither (this installation ships no ddpg_longitudinal.safetensors)")
    return path


def flyable_policy(path: Path, cfg: AircraftConfig) -> LongPolicyController:
    """The longitudinal policy at ``path`` (a policy file, or ``onnx:FILE.onnx``: the exported
    actor, run by onnxruntime) if its limits are the aircraft's (CliError, one line showing
    both sides, if not)."""
    from rlpilot.autopilot.limits import ElevatorLimits, ThrottleLimits
    from rlpilot.autopilot.make import ONNX_PREFIX
    from rlpilot.autopilot.policy_file import LongPolicyController, PolicyFileError, load_policy, long_limits

    try:
        if str(path).startswith(ONNX_PREFIX):
            from rlpilot.autopilot.onnx_policy import load_onnx_policy

            path = Path(str(path)[len(ONNX_PREFIX):])
            policy = load_onnx_policy(path, ElevatorLimits.from_config(cfg), MODEL.name)
        else:
            policy = load_policy(path, expect_model=MODEL.name, expect_limits=ElevatorLimits.from_config(cfg))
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


def fly(args, cfg: AircraftConfig, lim: ElevatorLimits, pwm, policy_path: Path | None, envelope) -> Flight:
    """The two-output computers behind both limits, the mode manager and the frames."""
    from rlpilot.autopilot.classical import LONG_CLASSICAL, make_long_controller
    from rlpilot.autopilot.controllers import FlightComputer
    from rlpilot.autopilot.frames import AirDataFrames
    from rlpilot.autopilot.limits import LongLimits, ThrottleLimits
    from rlpilot.autopilot.modes import ModeManager
    from rlpilot.autopilot.policy_file import long_obs_spec
    from rlpilot.autopilot.trim_table import trim_table
    from rlpilot.autopilot.vehicle import Flight
    from rlpilot.link.pwm import PwmQuantizer, ThrottlePwm
    from rlpilot.sim.longitudinal import trim

    from rlpilot.autopilot.make import ONNX_PREFIX

    onnx = bool(args.controller) and args.controller.startswith(ONNX_PREFIX)
    if args.controller and not onnx and args.controller not in LONG_CLASSICAL:
        raise CliError(f"expected --controller in {', '.join(LONG_CLASSICAL)} or onnx:FILE.onnx with --model "
                       f"longitudinal, got {args.controller!r}")
    both = LongLimits(lim, ThrottleLimits.from_config(cfg))
    fbwa_name = "lqr" if onnx or not args.controller else args.controller
    classical = FlightComputer(make_long_controller(fbwa_name, cfg), both)
    policy = flyable_policy(args.controller if onnx else policy_path, cfg) if onnx or not args.controller else None
    if onnx:
        policy.name = f"onnx:{policy.name}"
    learned = None if policy is None else FlightComputer(policy, both)
    level = trim(cfg, cfg.flight_condition.airspeed_m_s)
    level_cmd = (float(level.elevator_rad), float(level.throttle))
    throttle_pwm = ThrottlePwm.from_throttle(cfg.throttle)
    modes = ModeManager(classical, learned, pwm, level_cmd, envelope, armed=not args.start_disarmed,
                        disarmed_command=(level_cmd[0], 0.0), throttle_pwm=throttle_pwm,
                        protection=protection(cfg, lim, envelope))
    frames = AirDataFrames(PwmQuantizer(pwm, not args.no_pwm_dither), throttle_pwm, trim_table(cfg).at)
    what = args.controller if onnx else (fbwa_name if policy is None else f"policy {policy_path}")
    obs = () if policy is None else long_obs_spec(policy.policy).names
    return Flight(modes, frames, what, fbwa_name, policy, obs)


def protection(cfg: AircraftConfig | None, limits: ElevatorLimits, pitch_range: Callable[[], tuple[float, float]],
               speeds_m_s=(34.0, 38.0, 42.0, 46.0, 50.0, 55.0, 60.0)) -> EnvelopeProtection:
    """MANUAL's envelope protection (:mod:`rlpilot.autopilot.protection`): θ and α, on the
    model linearised about level trim at the scheduled airspeed nearest the measured one (throttle held where it is over the horizon). Air
    data that cannot be right (non-finite, airspeed outside half the slowest to twice the
    fastest schedule point, |α| ≥ 1 rad) is not flown on: θ is protected on the nominal
    airspeed's model, α not at all, until it is plausible again."""
    import numpy as np

    from rlpilot.autopilot import protection as P
    from rlpilot.autopilot.trim_table import trim_table
    from rlpilot.sim.longitudinal import LongParams
    from rlpilot.sim.longitudinal.trim import linearize, trim_arrays

    cfg = cfg or default_config()
    dt = cfg.timing.dt_s
    steps = int(round(P.HORIZON_S / dt))
    alpha_max = math.radians(cfg.envelope.alpha_max_deg)
    over = math.radians(P.THETA_OVERSHOOT_DEG)
    a_edge, a_rest = alpha_max - math.radians(P.ALPHA_MARGIN_DEG), alpha_max - math.radians(P.ALPHA_HOLD_MARGIN_DEG)
    table = []
    for v in speeds_m_s:
        t = trim_arrays(LongParams.from_config(cfg), v, 0.0)  # the throttle may be past 1: a model only
        a, b = linearize(cfg, t)
        ad, bd, _ = P.discrete_model(a, b[:, :1], np.zeros(4), dt)
        ca, sa = math.cos(t.alpha_rad), math.sin(t.alpha_rad)
        outs = [P.Output("theta", np.array([0.0, 0.0, 0.0, 1.0]), float(t.theta_rad)),
                P.Output("alpha", np.array([-sa, ca, 0.0, 0.0]) / v, float(t.alpha_rad))]
        # elevator deviations: the predictor's input is δ - δ*, so shift by δ* (d = -B δ*)
        pred = P.Predictor(ad, bd, -bd.ravel() * float(t.elevator_rad), outs, steps, **P.assumed_servo(cfg))
        de_da = -a[2, 1] * v / b[2, 0]  # dδ/dα holding q' = 0: -(∂q'/∂α)/(∂q'/∂δ), α ≈ w/V
        table.append((v, t, pred, de_da))
    tt = trim_table(cfg)

    v_lo, v_hi = 0.5 * speeds_m_s[0], 2.0 * speeds_m_s[-1]
    v_nominal = cfg.flight_condition.airspeed_m_s
    air = {"known": True}

    def model(m):
        v, a = m.airspeed_m_s, m.alpha_rad
        air["known"] = math.isfinite(v) and math.isfinite(a) and v_lo <= v <= v_hi and abs(a) < 1.0
        if not air["known"]:  # no air data to trust (lost, garbage): θ protection on the nominal airspeed
            v = v_nominal
            a = float(tt.at(v, m.theta_rad)[2])
        _, t, pred, de_da = min(table, key=lambda r: abs(r[0] - v))
        u, w = v * math.cos(a), v * math.sin(a)
        x0 = np.array([u - t.u, w - t.w, m.q_rad_s, m.theta_rad - t.theta_rad])

        def trim_at(name, y):
            if name == "theta":
                return float(tt.at(v, y)[0])
            de, _thr, alpha = tt.at(v, m.theta_rad)
            return float(de) + de_da * (y - float(alpha))

        return pred, x0, trim_at, {"theta": m.theta_rad, "alpha": a}

    def edges(m):
        lo, hi = pitch_range()
        alpha = P.Edge(-a_edge, a_edge, -a_rest, a_rest) if air["known"] else \
            P.Edge(-math.inf, math.inf, -math.inf, math.inf)
        return {"theta": P.Edge(lo - over, hi + over, lo, hi), "alpha": alpha}

    return P.EnvelopeProtection(limits, model, edges, *P.hold_gains(cfg))


def sim_plant(args, cfg: AircraftConfig, options: Callable[[], dict]):
    """The simulator's plant, trimmed in level flight at ``--initial-airspeed-m-s``."""
    from rlpilot.process import check_number
    from rlpilot.sim.longitudinal import LongPlant

    if args.initial_pitch_deg != 0.0:
        raise ValueError("expected no --initial-pitch-deg with --model longitudinal (it starts in level "
                         "trim at --initial-airspeed-m-s), got "
                         f"{args.initial_pitch_deg:g}")
    env = cfg.envelope
    v = cfg.flight_condition.airspeed_m_s if args.initial_airspeed_m_s is None else check_number(
        "--initial-airspeed-m-s (the aircraft's airspeed envelope)", args.initial_airspeed_m_s,
        env.airspeed_min_m_s, env.airspeed_max_m_s)
    plant = LongPlant(cfg, **options())
    plant.reset(v)
    return plant


def simulator(cfg: AircraftConfig):
    """The simulator loop (called with the plant, the endpoint and its options): VFR_HUD +
    ATTITUDE out, servos 2 and 3 in (the throttle's PWM map: the aircraft's)."""
    from functools import partial

    from rlpilot.link.pwm import ThrottlePwm
    from rlpilot.sitl.air_data import AirDataSimulator

    return partial(AirDataSimulator, throttle_pwm=ThrottlePwm.from_throttle(cfg.throttle))
