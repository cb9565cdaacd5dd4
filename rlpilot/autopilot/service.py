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
from pathlib import Path

from rlpilot import models
from rlpilot.autopilot.controllers import Controller
from rlpilot.autopilot.failsafe import Event, check_timeouts
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.make import CONTROLLER_HELP, controller_arg
from rlpilot.autopilot.loop import AutopilotService, ServiceConfig
from rlpilot.autopilot.modes import BUDGET_FRAMES, BUDGET_S, NAMES
from rlpilot.autopilot.params import Params, ParamSpec
from rlpilot.autopilot.vehicle import policy_model
from rlpilot.errors import CliError
from rlpilot.link.endpoint import UdpEndpoint, parse_url
from rlpilot.link.messages import LinkError
from rlpilot.link.pwm import PwmMap
from rlpilot.process import LinkProcess, add_process_arguments, check_number
from rlpilot.sim.aircraft import AircraftConfig

log = logging.getLogger("rlpilot.autopilot")

DEFAULT_SIM_URL = "udpin:127.0.0.1:14560"
#: a ground station on 14550 and set-pitch/set-speed on 14551, as ArduPilot's sim_vehicle.py
DEFAULT_GCS_URLS = ("udpout:127.0.0.1:14550", "udpout:127.0.0.1:14551")
DEFAULT_GCS_TIMEOUT_S = 5.0
DEFAULT_ATTITUDE_TIMEOUT_S = 0.5

TRACE_COLUMNS = ("t_s", "theta_rad", "q_rad_s", "theta_goal_rad", "elevator_cmd_rad", "pwm_us",
                 "policy_raw", "latency_ms", "mode", "armed")
MODE_NUMBER = {v: k for k, v in NAMES.items()}
#: the parameters that change the limits the computers fly behind (the model's flight layer
#: builds them: ``limits``); THR_* exist only where the model has a throttle
LIMIT_PARAMS = ("ELEV_LIM_DEG", "ELEV_RATE_DEGS", "THR_MIN", "THR_MAX", "THR_SLEWRATE")


def configure_parser(p: argparse.ArgumentParser) -> None:
    what = p.add_mutually_exclusive_group()
    what.add_argument("--policy", metavar="PATH",
                      help="policy file to fly (default: the shipped ddpg.safetensors)")
    what.add_argument("--controller", type=controller_arg, metavar="{pid,pid_seed,lqr,onnx:FILE}", help=CONTROLLER_HELP)
    p.add_argument("--model", choices=models.names("flight"), default=None,
                   help="pitch (the thesis' pure-pitch model), longitudinal (pitch on the elevator, airspeed "
                        "on the throttle) or 6dof (roll, pitch and airspeed on JSBSim: aileron, elevator, throttle, "
                        "rudder); the sitl must fly the same; default: the policy file's model, else pitch")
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


def load_flyable_policy(path: Path, cfg: AircraftConfig, model: str | models.Model = models.DEFAULT):
    """The policy at ``path`` as ``model``'s controller, if it fits ``cfg`` (CliError
    showing both sides if not)."""
    return models.get(model).flight.flyable_policy(path, cfg)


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
                     limits: ElevatorLimits, args: argparse.Namespace,
                     model: str | models.Model = models.DEFAULT) -> Params:
    """The parameter table of ``model``: start values from the flags, ranges from the aircraft
    (and a policy's goal range); the model's own (ARSPD_*, THR_* where they act) from its
    flight layer."""
    flight = models.get(model).flight
    travel, rate, _ = ElevatorLimits.from_config(cfg).degrees()
    lim, rl, _ = limits.degrees()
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
        *flight.param_specs(cfg, args),
        ParamSpec("CTRL_BUDGET_MS", 1e3 * BUDGET_S, 0.5, 20.0, "ms", "decision budget (thread CPU time)"),
        ParamSpec("CTRL_BUDGET_N", float(BUDGET_FRAMES), 1.0, 50.0, "frames",
                  "decisions over the budget in a row before a policy is dropped to FBWA"),
    ]
    specs += [ParamSpec(name, hz, 0.0, 50.0, "Hz", f"{what} stream rate (0 = off)")
         for name, hz, what in (("SR_ATTITUDE_HZ", 10.0, "ATTITUDE"), ("SR_SERVO_HZ", 10.0, "SERVO_OUTPUT_RAW"),
                                ("SR_ATT_TGT_HZ", 10.0, "ATTITUDE_TARGET"), ("SR_VFR_HUD_HZ", 10.0, "VFR_HUD"),
                                ("SR_SYS_STAT_HZ", 1.0, "SYS_STATUS"))]
    return Params(specs, args.params, rules=flight.PARAM_RULES)


def limits_in_force(params: Params, model: str | models.Model = models.DEFAULT) -> str:
    """The start line's limits: the parameters in force (after --params and the flags)."""
    return (f"envelope {params['PTCH_LIM_MIN_DEG']:g}..{params['PTCH_LIM_MAX_DEG']:g} deg; elevator "
            f"±{params['ELEV_LIM_DEG']:g} deg, {params['ELEV_RATE_DEGS']:g} deg/s"
            + models.get(model).flight.limits_text(params))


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
    model = models.get(args.model) if args.model else (
        policy_model(policy_path) if policy_path is not None else models.get(models.DEFAULT))
    fl = model.flight
    proc.check_aircraft(fl)
    if not args.controller and policy_path is None:
        policy_path = fl.default_policy()
    envelope = (lambda: (math.radians(params["PTCH_LIM_MIN_DEG"]), math.radians(params["PTCH_LIM_MAX_DEG"])))
    flight = fl.fly(args, cfg, limits, pwm, policy_path, envelope)
    modes, what, fbwa = flight.modes, flight.what, flight.fbwa
    try:
        widest, start, note = pitch_range(cfg, args.pitch_limit_deg, flight.primary)
        params = autopilot_params(cfg, widest, start, limits, args, model)
        if args.params and Path(args.params).exists():
            params.load(args.params, keep=explicit_params(args, params))
        if args.params:
            from rlpilot.process import check_output_path

            check_output_path(args.params, "--params")
            params.save()
    except ValueError as exc:
        raise CliError(str(exc)) from None
    cruise = getattr(fl, "cruise_airspeed_m_s", lambda a, c: c.flight_condition.airspeed_m_s)(args, cfg)
    scfg = ServiceConfig(pwm, not args.no_pwm_dither, proc.signing, cruise)
    proc.trace_columns = TRACE_COLUMNS + fl.TRACE_COLUMNS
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
    svc = AutopilotService(modes, params, endpoints[0], endpoints[1:], scfg, frames=flight.frames, model=model)

    limit_params = LIMIT_PARAMS + tuple(getattr(fl, "LIMIT_PARAMS", ()))  # the model's own (AIL_*, RUD_*)

    def apply(name: str, value: float) -> None:  # a parameter set by a ground station takes effect
        if name in limit_params:
            try:
                modes.set_limits(fl.limits(name, params, modes.limits, aircraft_limits, cfg))
            except ValueError as exc:  # (THR_MIN >= THR_MAX): keep the limits flying now, say so
                svc.ground.event(Event("param_refused", str(exc), "warning"))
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
    extra = (lambda f: tuple(getattr(f, c) for c in fl.TRACE_COLUMNS))
    try:
        proc.open_outputs(svc.frame_sinks, lambda f: (
            f.t_s, f.theta_rad, f.q_rad_s, f.theta_goal_rad, f.elevator_cmd_rad, f.pwm_us,
            f.policy_raw if isinstance(f.policy_raw, float) else f.policy_raw[0], f.latency_ms,
            float(MODE_NUMBER[f.mode]), float(f.armed)) + extra(f))
    except CliError:
        svc.close()
        raise
    rec = proc.rec
    if rec is not None:
        # policy_raw is the actor's output only while a policy flies (PID/LQR: absent)
        # the layout: the policy's panels only with a policy (the sitl's side: no gusts, its default)
        a3d = getattr(fl, "ATTITUDE_3D", False)  # the target attitude as a ghost (rlpilot.viz.attitude3d)
        rec.set_layout(policy=not args.controller, airspeed=fl.AIR_DATA, attitude3d=a3d)
        svc.frame_sinks.append(rec.autopilot_frame_sink(
            policy_modes=() if args.controller else ("GUIDED",),
            mode_labels={"GUIDED": f"GUIDED: {what}", "FBWA": f"FBWA: {fbwa}", "MANUAL": "MANUAL"},
            obs_names=flight.obs_names, airspeed=fl.AIR_DATA, attitude3d=a3d,
            **(fl.viz_shape(args, cfg) if a3d else {})))
        svc.event_sinks.append(rec.event_sink())

    log.info("autopilot: flying %s (%s) in %s%s (FBWA: %s); sim %s; gcs %s; %s%s", what, model.name, modes.name,
             "" if modes.armed else ", disarmed", fbwa, sim_url, ", ".join(str(u) for u in gcs_urls),
             limits_in_force(params, model), "; signing on" if proc.signing else "")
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
