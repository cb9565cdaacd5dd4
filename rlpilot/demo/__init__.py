"""``rlpilot demo``: the whole loop in one command.

Starts ``rlpilot autopilot`` (the shipped policy, or ``--policy``/``--controller``) and
``rlpilot sitl`` (lockstep) as subprocesses on free loopback ports, becomes their ground
station, commands a series of pitch steps (default 0 → 3 → −5 → 6 → 0°) over the GCS link
with the ``set-pitch`` code path, holding each for ``--hold-s`` simulated seconds, then
stops both processes, prints the step-response table computed from the flown trace and
writes ``demo.png`` (θ and θ_goal, q, δe; ``--png``). Traces, stats and the two
processes' logs go to ``--out`` (default ``out/demo``).

With ``--rerun-save PATH.rrd`` (``make demo`` writes ``demo.rrd``) both processes log into
ONE Rerun recording: demo gives them the same ``--recording-id``, each saves its own part
under ``--out`` while flying, and demo merges the parts, with its own events (targets) and
the step-response table, into PATH.rrd at the end. ``--rerun-spawn`` / ``--rerun-connect``
stream the same recording live (demo spawns the viewer, the processes connect to it).

``--model 6dof`` (a model whose evaluation layer says ``DEMO_ATTITUDE``) flies attitude steps
instead (:mod:`rlpilot.demo.attitude`): ``ROLL:PITCH`` targets with the ``set-attitude`` code
path and the airspeeds with ``set-speed``; the model reports the figures against its bar and
writes its own figure and recording (``demo_6dof.png``, ``demo_6dof.rrd``: without
``--rerun-save`` too), never the pitch demo's.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import subprocess
import sys
import time
from pathlib import Path

from rlpilot import models, viz
from rlpilot.demo import attitude
from rlpilot.demo.flight import (Flight, fly_schedule, free_udp_port, merge_traces, parse_speeds, rlpilot_cmd,
                                  stop_process, tail)
from rlpilot.demo.report import figure_rows, format_table, plot, step_table
from rlpilot.errors import CliError

__all__ = ["Flight", "configure_parser", "figure_rows", "fly_schedule", "format_table", "free_udp_port",
           "main", "merge_traces", "plot", "rlpilot_cmd", "step_table", "stop_process"]

log = logging.getLogger("rlpilot.demo")

STARTUP_TIMEOUT_S = 60.0


def demo_models() -> dict:
    """name -> evaluation layer of the models the demo flies: a flight layer and demo steps
    (``DEMO_STEPS`` in the evaluation layer)."""
    return {m.name: m.evaluation for m in models.all_models("flight") if hasattr(m.evaluation, "DEMO_STEPS")}


def configure_parser(p: argparse.ArgumentParser) -> None:
    ev = demo_models()
    first, *others = ev
    classical = list(dict.fromkeys(n for e in ev.values() for n in e.CONTROLLERS))
    what = p.add_mutually_exclusive_group()
    what.add_argument("--policy", metavar="PATH", help="policy file to fly (default: policies/ddpg.safetensors)")
    what.add_argument("--controller", choices=classical, help="fly a classical controller")
    p.add_argument("--out", default="out/demo", metavar="DIR",
                   help="where the traces, stats and process logs go (default out/demo)")
    p.add_argument("--png", default=None, metavar="PATH",
                   help="the figure (default demo.png, demo_longitudinal.png with --model longitudinal, "
                        "demo_6dof.png with --model 6dof; with --out: in DIR)")
    p.add_argument("--model", choices=tuple(ev), default=models.DEFAULT,
                   help="pitch (default), longitudinal (pitch and airspeed targets, elevator and throttle) or "
                        "6dof (roll, pitch and airspeed targets on JSBSim; also writes demo_6dof.rrd)")
    p.add_argument("--steps", default=None, metavar="DEG,DEG,...",
                   help=f"pitch targets in order [deg]; 6dof: ROLL:PITCH pairs, PITCH a number or trim (default "
                        f"{ev[first].DEMO_STEPS}; "
                        + "; ".join(f"{m} {ev[m].DEMO_STEPS}" for m in others) + ")")
    speeds = [(m, e.DEMO_SPEEDS) for m, e in ev.items() if e.DEMO_SPEEDS]
    p.add_argument("--speeds", default=None, metavar="M_S,M_S,...",
                   help=", ".join(m for m, _ in speeds) + ": the airspeed target of each step [m/s] (default "
                        + ", ".join(v for _, v in speeds) + ")")
    p.add_argument("--hold-s", type=float, default=None, metavar="S",
                   help=f"simulated seconds to hold each target (default {ev[first].DEMO_HOLD_S:g}; "
                        + "; ".join(f"{m} {ev[m].DEMO_HOLD_S:g}" for m in others) + ")")
    p.add_argument("--speedup", type=float, default=4.0, metavar="X",
                   help="lockstep pacing, X times real time (default 4)")
    p.add_argument("--check", action="store_true",
                   help="exit 1 if a flown step misses the quality bar")
    viz.add_rerun_arguments(p)


def default_policy_path(model: str = models.DEFAULT) -> Path | None:
    """The policy ``rlpilot autopilot`` flies by default for ``model`` (shipped with the
    package: its evaluation layer's ``DEMO_POLICY``); None if this installation has none."""
    from rlpilot.autopilot.policy_file import shipped_policies, shipped_policy

    name = models.get(model).evaluation.DEMO_POLICY
    return shipped_policy(name) if name in shipped_policies() else None


def _what_flies(args) -> tuple[list[str], str]:
    if args.controller:
        return ["--controller", args.controller], args.controller
    if args.policy:
        p = Path(args.policy)
        if not p.is_file():
            raise CliError(f"expected a policy file, got no file at {str(p)!r}")
        from rlpilot.autopilot.policy_file import PolicyFileError, load_policy

        try:  # before anything starts: a .pt or a checkpoint gets the one line naming its command
            load_policy(p)
        except PolicyFileError as exc:
            raise CliError(str(exc)) from None
        return ["--policy", str(p.resolve())], f"policy {p}"
    model = getattr(args, "model", models.DEFAULT)
    default_policy = default_policy_path() if model == models.DEFAULT else default_policy_path(model)
    if default_policy is not None and default_policy.is_file():
        return ["--policy", str(default_policy)], f"policy {default_policy.name}"
    ev = models.get(model).evaluation
    note, what = ev.DEMO_FALLBACK
    print(note.format(path=default_policy or ev.DEMO_POLICY), flush=True)
    return ["--controller", ev.DEFAULT_CONTROLLER], what


def new_link_key(out: Path) -> Path:
    """A fresh random passphrase for this demo's link, in ``out/link.key`` (owner-only)."""
    import secrets

    path = out / "link.key"
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(secrets.token_urlsafe(24) + "\n")
    return path


def main(args: argparse.Namespace) -> int:
    model = models.get(args.model)
    ev = model.evaluation
    args.steps = args.steps or ev.DEMO_STEPS
    args.hold_s = args.hold_s if args.hold_s is not None else ev.DEMO_HOLD_S
    plan = None  # a model whose steps are attitudes (ROLL:PITCH pairs, set-attitude): rlpilot/demo/attitude.py
    if ev.DEMO_ATTITUDE:
        plan = attitude.parse_plan(args.steps, args.speeds, ev)
        steps, speeds = [t.pitch_deg for t in plan], [t.airspeed_m_s for t in plan]
    else:
        steps, speeds = _pitch_steps(args, ev)
    if not (args.hold_s >= 1.5 and math.isfinite(args.hold_s)):
        raise CliError(f"expected --hold-s >= 1.5 (room to settle and measure), got {args.hold_s!r}")
    if not (args.speedup > 0 and math.isfinite(args.speedup)):
        raise CliError(f"expected --speedup > 0, got {args.speedup!r}")
    out_given = args.out != "out/demo"
    out = Path(args.out)
    if ev.DEMO_RRD and not args.rerun_save:  # this model's own recording, beside its figure (live views: too)
        args.rerun_save = str(out / ev.DEMO_RRD if out_given else Path(ev.DEMO_RRD))
        out.mkdir(parents=True, exist_ok=True)
    if args.rerun_save:
        try:
            viz.check_save_path(args.rerun_save)
        except viz.RecordingError as exc:
            raise CliError(str(exc)) from None
    return _fly(args, model, plan, steps, speeds, out, out_given)


def _pitch_steps(args: argparse.Namespace, ev) -> tuple[list[float], list[float] | None]:
    """``--steps`` (pitch targets [deg]) and ``--speeds`` of a pitch-step model (CliError, one line)."""
    try:
        steps = [float(s) for s in args.steps.split(",") if s.strip()]
    except ValueError:
        raise CliError(f"expected --steps as comma-separated degrees, got {args.steps!r}") from None
    if not steps or not all(math.isfinite(s) for s in steps):
        raise CliError(f"expected --steps as comma-separated finite degrees, got {args.steps!r}")
    speeds = None
    if ev.DEMO_SPEEDS:
        text = args.speeds or (ev.DEMO_SPEEDS if args.steps == ev.DEMO_STEPS else ",".join(["50"] * len(steps)))
        speeds = parse_speeds(text, len(steps))
    elif args.speeds:
        with_speeds = [m.name for m in models.all_models("flight") if m.evaluation.DEMO_SPEEDS]
        raise CliError(f"expected --speeds with --model {' or '.join(with_speeds)} only, got {args.speeds!r}")
    return steps, speeds


def _fly(args: argparse.Namespace, model, plan, steps, speeds, out: Path, out_given: bool) -> int:
    """Start the pair, fly the steps (``plan``: the attitude targets), report; the exit code."""
    from rlpilot.link.messages import LinkError
    from rlpilot.link.gcs import GcsTimeout, GroundStation
    from rlpilot.link.signing import load_signing_key
    from rlpilot.link.trace import read_trace

    ev = model.evaluation
    fly_args, what = _what_flies(args)
    out.mkdir(parents=True, exist_ok=True)
    parts = {role: out / f"rerun_{role}.rrd" for role in ("sitl", "autopilot", "demo")}
    for name in ("sitl.npz", "autopilot.npz", *(p.name for p in parts.values())):
        (out / name).unlink(missing_ok=True)
    rec, rerun_sim, rerun_ap = _open_rerun(args, parts)
    model_args = [] if model.name == models.DEFAULT else ["--model", model.name]
    fly_args = fly_args + model_args
    if rec is not None:  # demo knows both sides: no gusts, a policy unless --controller/lqr
        rec.set_layout(gusts=False, policy=fly_args[0] == "--policy", figures=True,
                       longitudinal=model.n_commands > 1, attitude3d=getattr(model.flight, "ATTITUDE_3D", False))

    key_file = new_link_key(out)  # the pair (and the demo's GCS) sign: no local process can fly them
    try:
        gs = GroundStation("udpin:127.0.0.1:0", load_signing_key(key_file))
    except LinkError as exc:
        raise CliError(str(exc)) from None
    gcs_port = gs.link.endpoint.local[1]
    sim_port = free_udp_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    ap_cmd = rlpilot_cmd("autopilot", *fly_args, "--sim", f"udpin:127.0.0.1:{sim_port}",
                         "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--trace", str(out / "autopilot.npz"),
                         "--stats", str(out / "autopilot.json"), "--signing-key", str(key_file), *rerun_ap)
    sim_cmd = rlpilot_cmd("sitl", "--autopilot", f"udpout:127.0.0.1:{sim_port}", "--speedup",
                          f"{args.speedup:g}", "--trace", str(out / "sitl.npz"), "--stats",
                          str(out / "sitl.json"), "--stall-timeout-s", "10", "--status-s", "2",
                          "--signing-key", str(key_file),
                          *model_args, *rerun_sim)
    ap = sim = None
    ap_log = open(out / "autopilot.log", "w", encoding="utf-8")
    sim_log = open(out / "sitl.log", "w", encoding="utf-8")
    shown = "; ".join(t.label() for t in plan) if plan else f"{', '.join(f'{s:g}' for s in steps)} deg"
    intro = f"demo: flying {what}; steps {shown}, {args.hold_s:g} s each, lockstep at {args.speedup:g}x"
    print(intro, flush=True)
    if rec is not None:
        rec.log_event(0.0, intro)
    try:
        ap = subprocess.Popen(ap_cmd, stdout=ap_log, stderr=subprocess.STDOUT, env=env)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while gs.heartbeat is None:
            if ap.poll() is not None:
                raise CliError(f"the autopilot exited with code {ap.returncode}: "
                                 f"{tail(out / 'autopilot.log')}")
            if time.monotonic() > deadline:
                raise CliError(f"expected a heartbeat from the autopilot within {STARTUP_TIMEOUT_S:g} s, got none")
            gs.poll(0.2)
        sim = subprocess.Popen(sim_cmd, stdout=sim_log, stderr=subprocess.STDOUT, env=env)
        if plan:
            attitude.fly_plan(gs, plan, args.hold_s, ap, sim, out, rec)
        else:
            fly_schedule(gs, steps, args.hold_s, ap, sim, out, rec, speeds)
    except GcsTimeout as exc:
        raise CliError(f"ground-station link: {exc}") from None
    finally:
        # a recording's close can wait seconds on a viewer that never listened: give it room
        grace = 10.0 if rec is None else 20.0
        rc_sim = stop_process(sim, grace)
        rc_ap = stop_process(ap, grace)
        gs.close()
        ap_log.close()
        sim_log.close()
        if rec is not None and sys.exc_info()[0] is not None:
            rec.close()  # a failed flight: the parts stay in --out
    if rc_sim not in (0, None) or rc_ap not in (0, None):
        log.warning("process exit codes: sitl %s, autopilot %s", rc_sim, rc_ap)

    png = Path(args.png) if args.png else (out / ev.DEMO_PNG if out_given else Path(ev.DEMO_PNG))
    if plan:
        ok = attitude.report(out, ev, what, png, f"rlpilot demo --model {model.name}: {what}, SITL lockstep over "
                             "MAVLink", rec)
        return _finish(args, rec, parts, ok)
    flight = merge_traces(read_trace(out / "sitl.npz"), read_trace(out / "autopilot.npz"))
    rows = step_table(flight)
    table, ok = format_table(rows, ev.DEMO_BAR)
    print(f"\nstep response over MAVLink ({what}; {flight.t_s[-1] + 0.02:.1f} s simulated, "
          f"{len(flight.t_s)} frames):")
    print(table)
    for extra, extra_ok in ev.demo_tables(flight):
        print(extra)
        ok = ok and extra_ok
    png.parent.mkdir(parents=True, exist_ok=True)
    plot(flight, png, f"rlpilot demo: {what}, SITL lockstep over MAVLink")
    print(f"wrote {png} (traces and logs in {out}/)")
    if rec is not None:
        rec.log_figures(figure_rows(rows, ev.DEMO_BAR), title=f"Step response over MAVLink: {what} "
                                                 f"(quality bar {'met' if ok else 'NOT met'})")
    return _finish(args, rec, parts, ok)


def _finish(args: argparse.Namespace, rec, parts: dict[str, Path], ok: bool) -> int:
    if rec is not None:
        rec.close()
    if args.rerun_save:
        _merge_rerun_parts(parts, Path(args.rerun_save))
    return 1 if (args.check and not ok) else 0


def _open_rerun(args: argparse.Namespace, parts: dict[str, Path]):
    """demo's own recorder (events, the table) and the two children's Rerun flags.

    All three share one recording id. With ``--rerun-save`` each writes its part under
    ``--out`` (merged at the end); the children stream to the viewers demo really streams
    to (the one it spawned, or ``--rerun-connect``'s), to none where the spawn failed.
    The children send no layout (``--rerun-no-blueprint``): demo sends the one that fits
    both."""
    if not viz.rerun_requested(args):
        return None, [], []
    args.recording_id = args.recording_id or viz.new_recording_id()
    save = bool(args.rerun_save)
    own = argparse.Namespace(**vars(args))
    own.rerun_save = str(parts["demo"]) if save else None
    try:
        rec = viz.open_recording(own, role="demo")
    except viz.RecordingError as exc:
        raise CliError(str(exc)) from None
    urls = rec.viewer_urls if rec is not None else ()
    child = {role: viz.rerun_args_for_child(args, save_path=str(parts[role]) if save else None,
                                            viewer_urls=urls, blueprint=False)
             for role in ("sitl", "autopilot")}
    return rec, child["sitl"], child["autopilot"]


def _merge_rerun_parts(parts: dict[str, Path], dest: Path) -> None:
    have = [p for p in parts.values() if p.is_file()]
    missing = [role for role, p in parts.items() if not p.is_file()]
    if missing:
        log.warning("rerun: no recording from %s; %s holds the others", ", ".join(missing), dest)
    if not have:
        return
    try:
        viz.merge_recordings(have, dest)
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
        raise CliError(f"could not write {dest}: {exc} (the parts are in {have[0].parent}/)") from None
    for p in have:
        p.unlink(missing_ok=True)
    print(f"wrote {dest}: sitl + autopilot in one Rerun recording (open it with `rerun {dest}`)")


