"""``rlpilot autopilot``: the flight computer as a process, talking MAVLink 2 over UDP.

The loop is :mod:`rlpilot.autopilot.loop` (simulator link, flight computer,
housekeeping), the ground-station side :mod:`rlpilot.autopilot.ground`; this module is
the command line: it reads the aircraft configuration once and hands every limit from
it to the flight computer, the PWM map and the envelope.

One source of truth: the servo's travel, rate and PWM calibration and the pitch envelope
come from the aircraft configuration (``--aircraft``, default the shipped aircraft);
``--elevator-limit-deg``, ``--elevator-rate-limit-deg-s`` and ``--pitch-limit-deg`` may
only tighten them. A policy is flown only if its action block (travel, rate, period)
and its observer's nominal model are the aircraft's (else a one-line error showing both
sides), and the pitch envelope never exceeds the goal range the policy was trained on
(it is clamped to it, and the start says so). The wire contract: ``rlpilot/link/README.md``.
"""

from __future__ import annotations

import argparse
import logging
import math
from functools import partial
from pathlib import Path

from rlpilot.autopilot.controllers import Controller, FlightComputer
from rlpilot.autopilot.failsafe import Event, check_timeouts
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.make import CONTROLLER_HELP, controller_arg, make_controller
from rlpilot.autopilot.loop import AutopilotService, ServiceConfig
from rlpilot.autopilot.frames import LongLimits
from rlpilot.autopilot.long_policy import long_obs_spec
from rlpilot.autopilot.long_service import LONG_TRACE_COLUMNS, long_setup, policy_model
from rlpilot.autopilot.modes import BUDGET_FRAMES, BUDGET_S, NAMES, ModeManager
from rlpilot.autopilot.params import Below, Params, ParamSpec
from rlpilot.autopilot.policy_file import (PolicyController, PolicyFileError, load_policy, shipped_long_policy,
                                           shipped_policy)
from rlpilot.errors import CliError
from rlpilot.link.endpoint import UdpEndpoint, parse_url
from rlpilot.link.messages import LinkError
from rlpilot.link.pwm import PwmMap
from rlpilot.process import LinkProcess, add_process_arguments, check_number
from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.dynamics import PlantParams, trim_elevator
from rlpilot.viz.sinks import long_autopilot_frame_sink

log = logging.getLogger("rlpilot.autopilot")

DEFAULT_SIM_URL = "udpin:127.0.0.1:14560"
#: a ground station on 14550 and set-pitch/set-speed on 14551, as ArduPilot's sim_vehicle.py
DEFAULT_GCS_URLS = ("udpout:127.0.0.1:14550", "udpout:127.0.0.1:14551")
MODEL_RTOL = 1e-6
DEFAULT_GCS_TIMEOUT_S = 5.0
DEFAULT_ATTITUDE_TIMEOUT_S = 0.5

TRACE_COLUMNS = ("t_s", "theta_rad", "q_rad_s", "theta_goal_rad", "elevator_cmd_rad", "pwm_us",
                 "policy_raw", "latency_ms", "mode", "armed")
MODE_NUMBER = {v: k for k, v in NAMES.items()}


def configure_parser(p: argparse.ArgumentParser) -> None:
    what = p.add_mutually_exclusive_group()
    what.add_argument("--policy", metavar="PATH",
                      help="policy file to fly (default: the shipped ddpg.safetensors)")
    what.add_argument("--controller", type=controller_arg, metavar="{pid,pid_seed,lqr,onnx:FILE}", help=CONTROLLER_HELP)
    p.add_argument("--model", choices=("pitch", "longitudinal"), default=None,
                   help="pitch (the thesis' pure-pitch model) or longitudinal (pitch on the elevator, airspeed "
                        "on the throttle; the sitl must fly the same); default: the policy file's model, "
                        "else pitch")
    p.add_argument("--sim", default=DEFAULT_SIM_URL, metavar="URL",
                   help=f"simulator link (default {DEFAULT_SIM_URL})")
    p.add_argument("--gcs", action="append", metavar="URL",
                   help=f"ground-station link, may repeat (default {' and '.join(DEFAULT_GCS_URLS)}: a ground "
                        "station on 14550, rlpilot set-pitch/set-speed on 14551)")
    p.add_argument("--pitch-limit-deg", type=float, default=None, metavar="L",
                   help="parameters PTCH_LIM_MAX_DEG / PTCH_LIM_MIN_DEG: pitch-target envelope ±L deg, "
                        "targets beyond are clamped (default and maximum: the aircraft's [envelope] "
                        "pitch_limit_deg, 10; never beyond the goal range a policy was trained on)")
    p.add_argument("--elevator-limit-deg", type=float, default=None, metavar="D",
                   help="parameter ELEV_LIM_DEG: elevator command authority ±D deg (default and maximum: "
                        "the servo's travel, 15); limits the command, never rescales the PWM map")
    p.add_argument("--elevator-rate-limit-deg-s", type=float, default=None, metavar="R",
                   help="parameter ELEV_RATE_DEGS: elevator command rate limit (default and maximum: the "
                        "servo's, 60 deg/s)")
    p.add_argument("--gcs-timeout-s", type=float, default=None, metavar="T",
                   help="parameter FS_GCS_TIMEOUT: GCS-loss failsafe after T s without a GCS heartbeat "
                        "(1..3600, default 5)")
    p.add_argument("--attitude-timeout-s", type=float, default=None, metavar="T",
                   help="parameter FS_ATT_TIMEOUT: attitude-loss failsafe after T s without ATTITUDE "
                        "(0.1..3600, default 0.5)")
    p.add_argument("--params", metavar="FILE",
                   help="parameter file (MAVProxy's NAME VALUE format): loaded at start over the defaults "
                        "(flags given explicitly win); accepted PARAM_SETs saved to it atomically, at most "
                        "once a second and at exit (a failed save is a STATUSTEXT: the values stay in force)")
    p.add_argument("--start-disarmed", action="store_true",
                   help="start disarmed (elevator at level trim until MAV_CMD_COMPONENT_ARM_DISARM arms)")
    p.add_argument("--no-pwm-dither", action="store_true",
                   help="round PWM plainly instead of with error feedback")
    p.add_argument("--run-time-s", type=float, default=None, metavar="S",
                   help="exit after S seconds of wall time (default: run until interrupted)")
    add_process_arguments(p, "autopilot")
    p.epilog = ("With a --rerun-* flag every decision goes to Rerun under autopilot/ (goal, tracking error, "
                "θ/q as received, elevator command, mode and arming, decision latency, and while the policy "
                "flies its inputs and raw output) and every event to events/autopilot, on the sim_time and "
                "wall_time timelines; give the sitl the same --recording-id for one recording (docs/viz.md).")


def nominal_model_of(cfg: AircraftConfig) -> tuple[float, ...]:
    """(k, cm0, cm_alpha, cm_q_eff, cm_de) of ``cfg``'s nominal plant (the observer's model)."""
    p = PlantParams.from_config(cfg)
    return (float(p.k_per_s2), float(p.cm0), float(p.cm_alpha), float(p.cm_q_eff), float(p.cm_de))


def load_flyable_policy(path: Path, cfg: AircraftConfig) -> PolicyController:
    """The policy at ``path`` if it fits ``cfg`` (CliError showing both sides if not)."""
    try:
        policy = load_policy(path, expect_limits=ElevatorLimits.from_config(cfg), expect_model="pitch")
    except PolicyFileError as exc:
        raise CliError(str(exc)) from None
    model = policy.obs_spec.model
    if model is not None:
        ours = nominal_model_of(cfg)
        if not all(math.isclose(a, b, rel_tol=MODEL_RTOL, abs_tol=1e-12) for a, b in zip(model, ours)):
            raise CliError(f"{path}: observer model mismatch: the aircraft has (k, cm0, cm_alpha, cm_q_eff, "
                           f"cm_de) = {_fmt_tuple(ours)}, the policy has {_fmt_tuple(model)}")
    return PolicyController(policy)


def _fmt_tuple(v) -> str:
    return "(" + ", ".join(f"{x:.6g}" for x in v) + ")"


def pitch_range(cfg: AircraftConfig, limit_deg: float | None, ctrl: Controller | None
                ) -> tuple[tuple[float, float], tuple[float, float], str | None]:
    """The widest envelope allowed [deg] (the aircraft's, narrowed to a policy's trained goal
    range), the start envelope [deg] (``--pitch-limit-deg`` within it) and, if the policy
    narrowed it, a line saying so."""
    top = cfg.envelope.pitch_limit_deg
    lim = top if limit_deg is None else check_number("--pitch-limit-deg (the aircraft's envelope)",
                                                     limit_deg, 0.0, top, lo_open=True)
    widest = (-top, top)
    note = None
    goal_range = getattr(getattr(ctrl, "policy", None), "meta", {}).get("task", {}).get("goal_range_deg")
    if goal_range is not None:
        glo, ghi = float(goal_range[0]), float(goal_range[1])
        if glo > -top or ghi < top:
            widest = (max(-top, glo), min(top, ghi))
            if glo > -lim or ghi < lim:
                note = (f"pitch envelope {max(-lim, glo):g}..{min(lim, ghi):g} deg: the policy was trained "
                        f"on goals {glo:g}..{ghi:g} deg (asked for ±{lim:g})")
    start = (max(-lim, widest[0]), min(lim, widest[1]))
    return widest, start, note


def autopilot_params(cfg: AircraftConfig, widest: tuple[float, float], start: tuple[float, float],
                     limits: ElevatorLimits, args: argparse.Namespace, model: str = "pitch") -> Params:
    """The parameter table of ``model``: start values from the flags, ranges from the aircraft
    (and a policy's goal range); ARSPD_* and THR_* only where they act (longitudinal)."""
    travel, rate, _ = ElevatorLimits.from_config(cfg).degrees()
    lim, rl, _ = limits.degrees()
    v = cfg.flight_condition.airspeed_m_s
    env = cfg.envelope
    specs = [
        ParamSpec("PTCH_LIM_MAX_DEG", start[1], 0.5, widest[1], "deg", "largest nose-up pitch target",
                  "--pitch-limit-deg"),
        ParamSpec("PTCH_LIM_MIN_DEG", start[0], widest[0], -0.5, "deg", "largest nose-down pitch target",
                  "--pitch-limit-deg"),
        ParamSpec("ELEV_LIM_DEG", lim, 1.0, travel, "deg", "elevator command authority", "--elevator-limit-deg"),
        ParamSpec("ELEV_RATE_DEGS", rl, 1.0, rate, "deg/s", "elevator command rate limit",
                  "--elevator-rate-limit-deg-s"),
        ParamSpec("FS_GCS_TIMEOUT", gcs_timeout_s(args), 1.0, 3600.0, "s", "GCS-loss failsafe", "--gcs-timeout-s"),
        ParamSpec("FS_ATT_TIMEOUT", attitude_timeout_s(args), 0.1, 3600.0, "s", "attitude-loss failsafe",
                  "--attitude-timeout-s"),
        ParamSpec("ARSPD_FBW_MIN", min(env.airspeed_min_m_s, v), min(env.airspeed_min_m_s, v), v, "m/s",
                  "airspeed envelope, low end (longitudinal)"),
        ParamSpec("ARSPD_FBW_MAX", max(env.airspeed_max_m_s, v), v, max(env.airspeed_max_m_s, v), "m/s",
                  "airspeed envelope, high end (longitudinal)"),
        ParamSpec("THR_MIN", 0.0, 0.0, 100.0, "%", "throttle command floor (longitudinal)"),
        ParamSpec("THR_MAX", 100.0, 0.0, 100.0, "%", "throttle command ceiling (longitudinal)"),
        ParamSpec("THR_SLEWRATE", 100.0 * cfg.throttle.rate_limit_per_s, 1.0, 100.0 * cfg.throttle.rate_limit_per_s,
                  "%/s", "throttle command rate limit (longitudinal)"),
        ParamSpec("CTRL_BUDGET_MS", 1e3 * BUDGET_S, 0.5, 20.0, "ms", "decision budget (thread CPU time)"),
        ParamSpec("CTRL_BUDGET_N", float(BUDGET_FRAMES), 1.0, 50.0, "frames",
                  "decisions over the budget in a row before a policy is dropped to FBWA"),
    ]
    if model != "longitudinal":  # pure pitch: airspeed is the flight condition's, no throttle
        specs = [s for s in specs if not s.name.startswith(("ARSPD_", "THR_"))]
    specs += [ParamSpec(name, hz, 0.0, 50.0, "Hz", f"{what} stream rate (0 = off)")
         for name, hz, what in (("SR_ATTITUDE_HZ", 10.0, "ATTITUDE"), ("SR_SERVO_HZ", 10.0, "SERVO_OUTPUT_RAW"),
                                ("SR_ATT_TGT_HZ", 10.0, "ATTITUDE_TARGET"), ("SR_VFR_HUD_HZ", 10.0, "VFR_HUD"),
                                ("SR_SYS_STAT_HZ", 1.0, "SYS_STATUS"))]
    return Params(specs, args.params, rules=(Below("THR_MIN", "THR_MAX"),))  # (a rule of absent names: none)


def limits_in_force(params: Params) -> str:
    """The start line's limits: the parameters in force (after --params and the flags)."""
    text = (f"envelope {params['PTCH_LIM_MIN_DEG']:g}..{params['PTCH_LIM_MAX_DEG']:g} deg; elevator "
            f"±{params['ELEV_LIM_DEG']:g} deg, {params['ELEV_RATE_DEGS']:g} deg/s")
    if "THR_MAX" in params.specs:
        text += (f"; throttle {params['THR_MIN']:g}..{params['THR_MAX']:g} %, {params['THR_SLEWRATE']:g} %/s; "
                 f"airspeed {params['ARSPD_FBW_MIN']:g}..{params['ARSPD_FBW_MAX']:g} m/s")
    return text


def throttle_limits(params: Params, cfg: AircraftConfig):
    """The THR_* parameters as ThrottleLimits (None while THR_MIN is not below THR_MAX)."""
    from rlpilot.autopilot.limits import ThrottleLimits

    lo, hi = params["THR_MIN"] / 100.0, params["THR_MAX"] / 100.0
    if not lo < hi:
        return None
    return ThrottleLimits(lo, hi, params["THR_SLEWRATE"] / 100.0, cfg.timing.dt_s)


def gcs_timeout_s(args: argparse.Namespace) -> float:
    return DEFAULT_GCS_TIMEOUT_S if args.gcs_timeout_s is None else args.gcs_timeout_s


def attitude_timeout_s(args: argparse.Namespace) -> float:
    return DEFAULT_ATTITUDE_TIMEOUT_S if args.attitude_timeout_s is None else args.attitude_timeout_s


def explicit_params(args: argparse.Namespace, params: Params) -> frozenset[str]:
    """Parameters whose start value the command line gave explicitly (they win over --params)."""
    given = {flag for flag, value in (("--pitch-limit-deg", args.pitch_limit_deg),
                                      ("--elevator-limit-deg", args.elevator_limit_deg),
                                      ("--elevator-rate-limit-deg-s", args.elevator_rate_limit_deg_s),
                                      ("--gcs-timeout-s", args.gcs_timeout_s),
                                      ("--attitude-timeout-s", args.attitude_timeout_s)) if value is not None}
    return frozenset(n for n, spec in params.specs.items() if spec.flag in given)


def build_controller(args: argparse.Namespace, cfg: AircraftConfig, limits: ElevatorLimits
                     ) -> tuple[Controller, str]:
    """The primary controller and a one-line description of what flies."""
    if args.controller:
        return make_controller(args.controller, limits, cfg=cfg), args.controller
    if args.policy:
        path = Path(args.policy)
    else:
        try:
            path = shipped_policy()
        except PolicyFileError as exc:
            raise CliError(f"expected the shipped policy ddpg.safetensors, got none ({exc}); train one, or fly "
                           f"--policy PATH or --controller lqr") from None
    return load_flyable_policy(path, cfg), f"policy {path}"


def main(args: argparse.Namespace) -> int:
    proc = LinkProcess(args, "autopilot", TRACE_COLUMNS)
    proc.prepare()
    cfg = proc.cfg
    try:
        sim_url = parse_url(args.sim)
        gcs_urls = [parse_url(u) for u in (args.gcs or DEFAULT_GCS_URLS)]
        limits = ElevatorLimits.from_config(cfg).tightened(args.elevator_limit_deg,
                                                          args.elevator_rate_limit_deg_s)
        check_timeouts(gcs_timeout_s(args), attitude_timeout_s(args))
        if args.run_time_s is not None:
            check_number("--run-time-s", args.run_time_s, 0.0, 1e7, lo_open=True)
        pwm = PwmMap.from_actuator(cfg.actuator)
    except (LinkError, ValueError) as exc:
        raise CliError(str(exc)) from None
    policy_path = None if args.controller else (Path(args.policy) if args.policy else None)
    model = args.model or (policy_model(policy_path) if policy_path is not None else "pitch")
    if model == "longitudinal" and not args.controller and policy_path is None:
        policy_path = shipped_long_policy()
        if policy_path is None:
            raise CliError("expected --policy PATH (a longitudinal policy) or --controller lqr|pid with --model "
                           "longitudinal, got neither (this installation ships no ddpg_longitudinal.safetensors)")
    envelope = (lambda: (math.radians(params["PTCH_LIM_MIN_DEG"]), math.radians(params["PTCH_LIM_MAX_DEG"])))
    frames = setup = None
    if model == "longitudinal":
        setup = long_setup(args, cfg, limits, pwm, policy_path, envelope)
        primary, what = setup.policy, setup.what
    else:
        primary, what = build_controller(args, cfg, limits)
    try:
        widest, start, note = pitch_range(cfg, args.pitch_limit_deg, primary)
        params = autopilot_params(cfg, widest, start, limits, args, model)
        if args.params and Path(args.params).exists():
            params.load(args.params, keep=explicit_params(args, params))
        if args.params:
            from rlpilot.process import check_output_path

            check_output_path(args.params, "--params")
            params.save()
    except ValueError as exc:
        raise CliError(str(exc)) from None
    scfg = ServiceConfig(pwm, not args.no_pwm_dither, proc.signing, cfg.flight_condition.airspeed_m_s)
    params_trim = PlantParams.from_config(cfg)
    if setup is not None:
        modes, frames, fbwa = setup.modes, setup.frames, setup.fbwa
        proc.trace_columns = LONG_TRACE_COLUMNS
    else:
        classical = make_controller("lqr", limits, cfg=cfg) if not args.controller else primary
        fbwa = classical.name
        learned = None if args.controller else FlightComputer(primary, limits)
        from rlpilot.autopilot.protection import pitch_protection

        modes = ModeManager(FlightComputer(classical, limits), learned, pwm, float(trim_elevator(0.0, params_trim)),
                            envelope, armed=not args.start_disarmed, protection=pitch_protection(cfg, limits, envelope))
    aircraft_limits = ElevatorLimits.from_config(cfg)

    endpoints: list[UdpEndpoint] = []
    try:
        for u in [sim_url, *gcs_urls]:
            endpoints.append(UdpEndpoint(u))
    except LinkError as exc:
        for ep in endpoints:
            ep.close()
        raise CliError(str(exc)) from None
    limit_blas_threads(1)
    svc = AutopilotService(modes, params, endpoints[0], endpoints[1:], scfg,
                           trim=lambda th: float(trim_elevator(th, params_trim)), frames=frames)

    def apply(name: str, value: float) -> None:  # a parameter set by a ground station takes effect
        if name in ("ELEV_LIM_DEG", "ELEV_RATE_DEGS"):
            elev = aircraft_limits.tightened(params["ELEV_LIM_DEG"], params["ELEV_RATE_DEGS"])
            modes.set_limits(elev if frames is None else LongLimits(elev, modes.limits.throttle))
        elif name in ("THR_MIN", "THR_MAX", "THR_SLEWRATE") and frames is not None:
            thr = throttle_limits(params, cfg)
            if thr is None:  # THR_MIN >= THR_MAX: keep the limits flying now, say so
                svc.ground.event(Event("param_refused", "THR_MIN must stay below THR_MAX", "warning"))
            else:
                modes.set_limits(LongLimits(modes.limits.elevator, thr))
        elif name == "CTRL_BUDGET_MS":
            modes.budget_s = 1e-3 * value
        elif name == "CTRL_BUDGET_N":
            modes.budget_frames = int(round(value))
        elif name == "FS_GCS_TIMEOUT":
            svc.watch.gcs_timeout_s = value
        elif name == "FS_ATT_TIMEOUT":
            svc.watch.attitude_timeout_s = value

    params.listeners.append(apply)
    # a failed save is a STATUSTEXT (from the loop's thread), never the end of the process
    params.report = lambda text, severity: svc.ground.event(Event("params_save", text, severity))
    params.start_writer()  # PARAM_SETs saved at most once a second, off the control path
    for name in ("ELEV_LIM_DEG", "THR_MIN", "FS_GCS_TIMEOUT", "FS_ATT_TIMEOUT", "CTRL_BUDGET_MS",
                 "CTRL_BUDGET_N"):  # what --params loaded
        if name in params.specs:
            apply(name, params[name])
    try:
        proc.open_outputs(svc.frame_sinks, lambda f: (
            f.t_s, f.theta_rad, f.q_rad_s, f.theta_goal_rad, f.elevator_cmd_rad, f.pwm_us,
            f.policy_raw if isinstance(f.policy_raw, float) else f.policy_raw[0], f.latency_ms,
            float(MODE_NUMBER[f.mode]), float(f.armed)) + ((f.airspeed_m_s, f.airspeed_goal_m_s, f.throttle_cmd)
                                                          if frames is not None else ()))
    except CliError:
        svc.close()
        raise
    rec = proc.rec
    if rec is not None:
        # policy_raw is the actor's output only while a policy flies (PID/LQR: absent)
        # the layout: the policy's panels only with a policy (the sitl's side: no gusts, its default)
        rec.set_layout(policy=not args.controller, longitudinal=frames is not None)
        make_sink = rec.autopilot_frame_sink if frames is None else partial(long_autopilot_frame_sink, rec)
        svc.frame_sinks.append(make_sink(
            policy_modes=() if args.controller else ("GUIDED",),
            mode_labels={"GUIDED": f"GUIDED: {what}", "FBWA": f"FBWA: {fbwa}", "MANUAL": "MANUAL"},
            obs_names=() if args.controller else (primary.policy.obs_spec.names if frames is None
                                                  else long_obs_spec(primary.policy).names)))
        svc.event_sinks.append(rec.event_sink())

    log.info("autopilot: flying %s (%s) in %s%s (FBWA: %s); sim %s; gcs %s; %s%s", what, model, modes.name,
             "" if modes.armed else ", disarmed", fbwa, sim_url, ", ".join(str(u) for u in gcs_urls),
             limits_in_force(params), "; signing on" if proc.signing else "")
    if note:
        log.warning("%s", note)
    if rec is not None:
        rec.log_event(0.0, f"autopilot: flying {what} in {modes.name} (FBWA: {fbwa})")
        if note:
            rec.log_event(0.0, note, "warning")
    try:
        with proc.stoppable(lambda: setattr(svc, "stop_requested", True)):
            svc.run(args.run_time_s)
    finally:
        params.flush()  # the last sets on file before the process ends
        st = svc.stats()
        log.info("autopilot: done: frames=%d repeated=%d restarts=%d mode=%s latency p50=%s p99=%s ms "
                 "rx_sim_dropped=%d sim_foreign=%d rx_gcs_dropped=%d", st["frames"], st["repeated"],
                 st["restarts"], st["mode"], _fmt(st["latency_p50_ms"]), _fmt(st["latency_p99_ms"]),
                 st["rx_sim"]["dropped"], st["sim_foreign"], sum(g["dropped"] for g in st["rx_gcs"]))
        proc.finish(st, (svc.last_ms or 0) * 1e-3,
                    f"autopilot: done: frames={st['frames']} mode={st['mode']} "
                    f"latency p99={_fmt(st['latency_p99_ms'])} ms")
        svc.close()
    return 0


def limit_blas_threads(n: int = 1) -> None:
    """One BLAS thread: the policy's small matrix-vector products gain nothing from more,
    and spin-waiting worker threads fight the simulator process for the cores."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=n, user_api="blas")


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.3f}"
