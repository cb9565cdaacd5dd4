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

from rlpilot.autopilot.controllers import CLASSICAL, Controller, FlightComputer, make_controller
from rlpilot.autopilot.failsafe import GuardedFlightComputer, check_timeouts
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.loop import ApFrame, AutopilotService, ServiceConfig
from rlpilot.autopilot.policy_file import PolicyController, PolicyFileError, load_policy, shipped_policy
from rlpilot.errors import CliError
from rlpilot.link.endpoint import UdpEndpoint, parse_url
from rlpilot.link.messages import LinkError
from rlpilot.link.pwm import PwmMap
from rlpilot.sim.process import LinkProcess, add_process_arguments, check_number
from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.dynamics import PlantParams, trim_elevator

log = logging.getLogger("rlpilot.autopilot")

DEFAULT_SIM_URL = "udpin:127.0.0.1:14560"
DEFAULT_GCS_URL = "udpout:127.0.0.1:14550"
MODEL_RTOL = 1e-6

TRACE_COLUMNS = ("t_s", "theta_rad", "q_rad_s", "theta_goal_rad", "elevator_cmd_rad", "pwm_us",
                 "policy_raw", "latency_ms", "fallback")


def configure_parser(p: argparse.ArgumentParser) -> None:
    what = p.add_mutually_exclusive_group()
    what.add_argument("--policy", metavar="PATH",
                      help="policy file to fly (default: the shipped ddpg.pt)")
    what.add_argument("--controller", choices=CLASSICAL, help="fly a classical controller instead of a policy")
    p.add_argument("--sim", default=DEFAULT_SIM_URL, metavar="URL",
                   help=f"simulator link (default {DEFAULT_SIM_URL})")
    p.add_argument("--gcs", action="append", metavar="URL",
                   help=f"ground-station link, may repeat (default {DEFAULT_GCS_URL})")
    p.add_argument("--pitch-limit-deg", type=float, default=None, metavar="L",
                   help="pitch-target envelope ±L deg, targets beyond are clamped (default and maximum: "
                        "the aircraft's [envelope] pitch_limit_deg, 10; never beyond the goal range a "
                        "policy was trained on)")
    p.add_argument("--elevator-limit-deg", type=float, default=None, metavar="D",
                   help="elevator command authority ±D deg (default and maximum: the servo's travel, 15); "
                        "limits the command, never rescales the PWM map")
    p.add_argument("--elevator-rate-limit-deg-s", type=float, default=None, metavar="R",
                   help="elevator command rate limit (default and maximum: the servo's, 60 deg/s)")
    p.add_argument("--gcs-timeout-s", type=float, default=5.0, metavar="T",
                   help="GCS-loss failsafe after T s without a GCS heartbeat (1..3600, default 5)")
    p.add_argument("--attitude-timeout-s", type=float, default=0.5, metavar="T",
                   help="attitude-loss failsafe after T s without ATTITUDE (0.1..3600, default 0.5)")
    p.add_argument("--no-pwm-dither", action="store_true",
                   help="round PWM plainly instead of with error feedback")
    p.add_argument("--run-time-s", type=float, default=None, metavar="S",
                   help="exit after S seconds of wall time (default: run until interrupted)")
    add_process_arguments(p, "autopilot")
    p.epilog = ("With a --rerun-* flag every decision goes to Rerun (autopilot/theta_goal_deg, "
                "autopilot/elevator_cmd_deg, autopilot/policy_raw, autopilot/decision_latency_ms, "
                "autopilot/mode) and every failsafe / STATUSTEXT / target to events/autopilot, on "
                "the sim_time timeline; give the sitl the same --recording-id for one recording.")


def nominal_model_of(cfg: AircraftConfig) -> tuple[float, ...]:
    """(k, cm0, cm_alpha, cm_q_eff, cm_de) of ``cfg``'s nominal plant (the observer's model)."""
    p = PlantParams.from_config(cfg)
    return (float(p.k_per_s2), float(p.cm0), float(p.cm_alpha), float(p.cm_q_eff), float(p.cm_de))


def load_flyable_policy(path: Path, cfg: AircraftConfig) -> PolicyController:
    """The policy at ``path`` if it fits ``cfg`` (CliError showing both sides if not)."""
    try:
        policy = load_policy(path, expect_limits=ElevatorLimits.from_config(cfg))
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


def pitch_range(cfg: AircraftConfig, limit_deg: float | None, ctrl: Controller
                ) -> tuple[tuple[float, float], str | None]:
    """The active envelope [rad] and, if a policy narrowed it, a line saying so."""
    top = cfg.envelope.pitch_limit_deg
    lim = top if limit_deg is None else check_number("--pitch-limit-deg (the aircraft's envelope)",
                                                     limit_deg, 0.0, top, lo_open=True)
    lo, hi = -lim, lim
    note = None
    goal_range = getattr(getattr(ctrl, "policy", None), "meta", {}).get("task", {}).get("goal_range_deg")
    if goal_range is not None:
        glo, ghi = float(goal_range[0]), float(goal_range[1])
        if glo > lo or ghi < hi:
            lo, hi = max(lo, glo), min(hi, ghi)
            note = (f"pitch envelope {lo:g}..{hi:g} deg: the policy was trained on goals "
                    f"{glo:g}..{ghi:g} deg (asked for ±{lim:g})")
    return (math.radians(lo), math.radians(hi)), note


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
            raise CliError(f"expected the shipped policy ddpg.pt, got none ({exc}); train one, or fly "
                           f"--policy PATH or --controller lqr") from None
    return load_flyable_policy(path, cfg), f"policy {path}"


def main(args: argparse.Namespace) -> int:
    proc = LinkProcess(args, "autopilot", TRACE_COLUMNS)
    proc.prepare()
    cfg = proc.cfg
    try:
        sim_url = parse_url(args.sim)
        gcs_urls = [parse_url(u) for u in (args.gcs or [DEFAULT_GCS_URL])]
        limits = ElevatorLimits.from_config(cfg).tightened(args.elevator_limit_deg,
                                                          args.elevator_rate_limit_deg_s)
        check_timeouts(args.gcs_timeout_s, args.attitude_timeout_s)
        if args.run_time_s is not None:
            check_number("--run-time-s", args.run_time_s, 0.0, 1e7, lo_open=True)
        pwm = PwmMap.from_actuator(cfg.actuator)
    except (LinkError, ValueError) as exc:
        raise CliError(str(exc)) from None
    primary, what = build_controller(args, cfg, limits)
    try:
        prange, note = pitch_range(cfg, args.pitch_limit_deg, primary)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    scfg = ServiceConfig(prange, args.gcs_timeout_s, args.attitude_timeout_s, pwm, not args.no_pwm_dither,
                         proc.signing)
    fallback = make_controller("lqr", limits, cfg=cfg)
    computer = GuardedFlightComputer(FlightComputer(primary, limits), FlightComputer(fallback, limits))

    endpoints: list[UdpEndpoint] = []
    try:
        for u in [sim_url, *gcs_urls]:
            endpoints.append(UdpEndpoint(u))
    except LinkError as exc:
        for ep in endpoints:
            ep.close()
        raise CliError(str(exc)) from None
    limit_blas_threads(1)
    params = PlantParams.from_config(cfg)
    svc = AutopilotService(computer, endpoints[0], endpoints[1:], scfg,
                           trim=lambda th: float(trim_elevator(th, params)))
    try:
        proc.open_outputs(svc.frame_sinks, lambda f: (
            f.t_s, f.theta_rad, f.q_rad_s, f.theta_goal_rad, f.elevator_cmd_rad, f.pwm_us, f.policy_raw,
            f.latency_ms, 0.0 if f.mode == "primary" else 1.0))
    except CliError:
        svc.close()
        raise
    rec = proc.rec
    if rec is not None:
        # policy_raw is the actor's output only while a policy flies (PID/LQR: absent)
        svc.frame_sinks.append(rec.autopilot_frame_sink(
            policy_modes=() if args.controller else ("primary",),
            mode_labels={"primary": f"primary: {what}", "fallback": "fallback: lqr"}))
        svc.event_sinks.append(rec.event_sink())

    lo, hi = (math.degrees(v) for v in prange)
    lim_deg, rate_deg, _ = limits.degrees()
    log.info("autopilot: flying %s (fallback lqr); sim %s; gcs %s; envelope %g..%g deg; elevator ±%g deg, "
             "%g deg/s%s", what, sim_url, ", ".join(str(u) for u in gcs_urls), lo, hi, lim_deg, rate_deg,
             "; signing on" if proc.signing else "")
    if note:
        log.warning("%s", note)
    if rec is not None:
        rec.log_event(0.0, f"autopilot: flying {what} (fallback lqr)")
        if note:
            rec.log_event(0.0, note, "warning")
    try:
        with proc.stoppable(lambda: setattr(svc, "stop_requested", True)):
            svc.run(args.run_time_s)
    finally:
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
