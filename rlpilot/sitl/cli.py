"""``rlpilot sitl``: the simulator process (the loop is :mod:`rlpilot.sitl.loop`).

The aircraft comes from the aircraft configuration (``--aircraft``, default the shipped
seed aircraft): its servo, its PWM calibration, its period. It starts trimmed at
``--initial-pitch-deg`` (q = 0, elevator at trim); gusts and sensor noise are off unless
asked for. Every argument is checked before the socket opens (one-line errors).
"""

from __future__ import annotations

import argparse
import logging
import math
import operator
import sys

import numpy as np

from rlpilot import models
from rlpilot.errors import CliError
from rlpilot.link.endpoint import UdpEndpoint, parse_url
from rlpilot.link.messages import LinkError
from rlpilot.link.pwm import PwmMap
from rlpilot.process import LinkProcess, add_process_arguments, check_number
from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.disturbance import GUST_PRESETS, NOISE_PRESETS
from rlpilot.sitl.loop import StallError

log = logging.getLogger("rlpilot.sitl")

DEFAULT_AUTOPILOT_URL = "udpout:127.0.0.1:14560"
MAX_DURATION_S = 1e7       # 116 days of simulated time
MAX_SPEEDUP = 1e4
TRACE_COLUMNS = ("t_s", "theta_rad", "q_rad_s", "elevator_rad", "elevator_cmd_rad", "alpha_gust_rad",
                 "theta_meas_rad", "q_meas_rad_s")


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("--autopilot", default=DEFAULT_AUTOPILOT_URL, metavar="URL",
                   help=f"autopilot link (default {DEFAULT_AUTOPILOT_URL})")
    p.add_argument("--model", choices=models.names("flight"), default=models.DEFAULT,
                   help="pitch: the thesis' pure-pitch model (default); longitudinal: 3 DOF with throttle "
                        "(VFR_HUD + ATTITUDE each frame, servo3 = throttle); 6dof: JSBSim, --aircraft seed|jsbsim:NAME "
                        "(VFR_HUD + GLOBAL_POSITION_INT + ATTITUDE each frame, servos 1-4)")
    p.add_argument("--initial-airspeed-m-s", type=float, default=None, metavar="V",
                   help="longitudinal, 6dof: start trimmed in level flight at V (default: the flight condition's, 50; "
                        "6dof: the aircraft's, 50 on the seed)")
    p.add_argument("--turbulence", choices=("none", "light", "moderate", "severe"), default="none",
                   help="6dof: JSBSim's turbulence (Milspec; default none; seeded by --seed)")
    p.add_argument("--no-lockstep", action="store_true",
                   help="free-running at wall-clock rate with the newest reply (default: lockstep)")
    p.add_argument("--speedup", type=float, default=1.0, metavar="X",
                   help=f"lockstep pacing: X times real time; 0 = as fast as possible (0..{MAX_SPEEDUP:g}, "
                        "default 1)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help=f"simulated seconds to fly, then exit (up to {MAX_DURATION_S:g}; default: until "
                        "interrupted)")
    p.add_argument("--initial-pitch-deg", type=float, default=0.0, metavar="D",
                   help="start trimmed at this pitch (q = 0, elevator at trim; within ±45, default 0)")
    p.add_argument("--gusts", choices=sorted(GUST_PRESETS), default="off", help="vertical gusts (default off)")
    p.add_argument("--noise", choices=sorted(NOISE_PRESETS), default="off", help="sensor noise (default off)")
    p.add_argument("--aero-scale", default="1", metavar="S|S0,SA,SQ,SDE",
                   help="multiply the moment coefficients (cm0, cm_alpha, cm_q, cm_de): one factor "
                        "or four, comma-separated (default 1)")
    p.add_argument("--servo-rate-deg-s", type=float, default=None, metavar="R",
                   help="servo rate limit (default: the aircraft file's, 60 deg/s)")
    p.add_argument("--servo-lag-s", type=float, default=None, metavar="T",
                   help="servo first-order lag time constant (default: none)")
    p.add_argument("--seed", type=int, default=None, help="random seed for gusts and noise")
    p.add_argument("--status-s", type=float, default=5.0, metavar="S",
                   help="print a status line every S wall seconds (default 5)")
    p.add_argument("--stall-timeout-s", type=float, default=None, metavar="T",
                   help="lockstep: give up (exit 3) after T s without a reply (default: wait forever)")
    add_process_arguments(p, "sitl")
    p.epilog = ("With a --rerun-* flag every frame's truth goes to Rerun under sim/ (θ, q, elevator, gusts "
                "when they fly) on the sim_time and wall_time timelines; give the autopilot the same "
                "--recording-id for one recording (docs/viz.md).")


def parse_aero_scale(text: str):
    parts = [s.strip() for s in str(text).split(",")]
    try:
        vals = [float(s) for s in parts]
    except ValueError:
        raise ValueError(f"expected --aero-scale as one number or four comma-separated numbers, "
                         f"got {text!r}") from None
    if len(vals) not in (1, 4) or not all(0 < v <= 100 and math.isfinite(v) for v in vals):
        raise ValueError(f"expected --aero-scale as 1 or 4 numbers in (0, 100], got {text!r}")
    return vals[0] if len(vals) == 1 else tuple(vals)


def build_plant(args: argparse.Namespace, cfg: AircraftConfig):
    if args.servo_rate_deg_s is not None:
        check_number("--servo-rate-deg-s", args.servo_rate_deg_s, 0.0, 1e4, lo_open=True)
        cfg = cfg.replace(actuator={"rate_limit_deg_s": args.servo_rate_deg_s})
    lag = args.servo_lag_s
    if lag is not None:
        check_number("--servo-lag-s", lag, 0.0, 10.0)
    check_number("--initial-pitch-deg", args.initial_pitch_deg, -45.0, 45.0)
    return models.get(args.model).flight.sim_plant(args, cfg, lambda: dict(  # after the model's own checks
        aero_scale=parse_aero_scale(args.aero_scale), lag_s=lag, gust=GUST_PRESETS[args.gusts],
        rng=np.random.default_rng(args.seed)))


def main(args: argparse.Namespace) -> int:
    proc = LinkProcess(args, "sitl", TRACE_COLUMNS)
    proc.prepare()
    try:
        check_number("--speedup", args.speedup, 0.0, MAX_SPEEDUP)
        if args.duration is not None:
            check_number("--duration (simulated seconds)", args.duration, 0.0, MAX_DURATION_S, lo_open=True)
        if args.stall_timeout_s is not None:
            check_number("--stall-timeout-s", args.stall_timeout_s, 0.0, 1e6, lo_open=True)
        check_number("--status-s", args.status_s, 0.0, 1e6, lo_open=True)
        if args.seed is not None and not 0 <= args.seed < 2**63:
            raise ValueError(f"expected --seed in 0..2^63-1, got {args.seed}")
        url = parse_url(args.autopilot)
        pwm = PwmMap.from_actuator(proc.cfg.actuator)
        fl = models.get(args.model).flight
        proc.check_aircraft(fl)
        if args.turbulence != "none" and not getattr(fl, "TURBULENCE", False):
            raise ValueError(f"expected --turbulence none with --model {args.model} (--gusts sets its "
                             f"disturbance), got {args.turbulence}")
        plant = build_plant(args, proc.cfg)
        ep = UdpEndpoint(url)
    except (LinkError, ValueError) as exc:
        raise CliError(str(exc)) from None

    def _print(line: str) -> None:
        print(line, flush=True)

    kw = dict(key=proc.signing, noise=NOISE_PRESETS[args.noise], pwm=pwm, lockstep=not args.no_lockstep,
              speedup=args.speedup, status_period_s=args.status_s, stall_timeout_s=args.stall_timeout_s,
              status=_print)
    model = models.get(args.model)
    fl = model.flight
    proc.trace_columns = TRACE_COLUMNS + fl.SIM_TRACE_COLUMNS
    sim = fl.simulator(proc.cfg)(plant, ep, model=model, **kw)
    row = operator.attrgetter(*proc.trace_columns)
    try:
        proc.open_outputs(sim.frame_sinks, row)
    except CliError:
        ep.close()
        raise
    rec = proc.rec
    if rec is not None:
        # the layout: the gust panel only with gusts (the autopilot's side: a policy, its default)
        gusts = args.gusts != "off"
        a3d = getattr(fl, "ATTITUDE_3D", False)  # the 3-D view of the body and its path (rlpilot.viz.attitude3d)
        shape = fl.viz_shape(args, proc.cfg, plant) if a3d else {}
        rec.set_layout(gusts=gusts, airspeed=fl.AIR_DATA, attitude3d=a3d)
        sim.frame_sinks.append(rec.sim_frame_sink(gusts=gusts, airspeed=fl.AIR_DATA, attitude3d=a3d, **shape))
    n = None if args.duration is None else int(round(args.duration / plant.dt))
    mode = "lockstep" + (f" at {args.speedup:g}x" if args.speedup > 0 else " as fast as possible") \
        if not args.no_lockstep else "free-running (real time)"
    log.info("sitl: %s; autopilot %s (local %s:%d)%s; initial pitch %.2f deg; gusts %s; noise %s",
             mode, url, ep.local[0], ep.local[1], "; signing on" if proc.signing else "",
             args.initial_pitch_deg, args.gusts, args.noise)
    if rec is not None:
        rec.log_event(0.0, f"sitl: start, {mode}; initial pitch {args.initial_pitch_deg:g} deg; "
                           f"gusts {args.gusts}; noise {args.noise}")
    rc = 0
    try:
        with proc.stoppable(lambda: setattr(sim, "stop_requested", True)):
            sim.run(n)
    except StallError as exc:
        print(f"rlpilot sitl: error: {exc}", file=sys.stderr)
        rc = 3
        if rec is not None:
            rec.log_event(sim.stats.sim_s, f"sitl: stalled: {exc}", "error")
    finally:
        done = sim.status_line().replace("sitl:", "sitl: done:", 1)
        _print(done)
        d = sim.stats.as_dict()
        d["rx"] = sim.dec.counters.as_dict()
        proc.finish(d, sim.stats.sim_s, done)
        ep.close()
    return rc
