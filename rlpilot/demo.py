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
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rlpilot import viz

log = logging.getLogger("rlpilot.demo")

DEFAULT_STEPS = "0,3,-5,6,0"
STARTUP_TIMEOUT_S = 60.0


def configure_parser(p: argparse.ArgumentParser) -> None:
    what = p.add_mutually_exclusive_group()
    what.add_argument("--policy", metavar="PATH", help="policy file to fly (default: policies/ddpg.pt)")
    what.add_argument("--controller", choices=("pid", "pid_seed", "lqr"), help="fly a classical controller")
    p.add_argument("--out", default="out/demo", metavar="DIR",
                   help="where the traces, stats and process logs go (default out/demo)")
    p.add_argument("--png", default=None, metavar="PATH",
                   help="the figure (default demo.png; with --out: DIR/demo.png)")
    p.add_argument("--steps", default=DEFAULT_STEPS, metavar="DEG,DEG,...",
                   help=f"pitch targets in order [deg] (default {DEFAULT_STEPS})")
    p.add_argument("--hold-s", type=float, default=4.0, metavar="S",
                   help="simulated seconds to hold each target (default 4)")
    p.add_argument("--speedup", type=float, default=4.0, metavar="X",
                   help="lockstep pacing, X times real time (default 4)")
    p.add_argument("--check", action="store_true",
                   help="exit 1 if a flown step misses the quality bar")
    viz.add_rerun_arguments(p)


def _cli_error(msg: str):
    from rlpilot.errors import CliError

    return CliError(msg)


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that was free a moment ago (bind to port 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def rlpilot_cmd(*args: str) -> list[str]:
    """The command line of ``rlpilot ARGS...`` with this interpreter (not ``-m rlpilot.cli``:
    that would run cli.py as ``__main__``, a second copy whose CliError is not the one the
    verbs raise)."""
    return [sys.executable, "-c", "import sys; from rlpilot.cli import main; sys.exit(main())", *args]


def stop_process(proc: subprocess.Popen | None, timeout_s: float = 10.0) -> int | None:
    """SIGTERM, wait, then SIGKILL: the process is gone when this returns."""
    if proc is None:
        return None
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return proc.returncode


def _tail(path: Path, n: int = 1) -> str:
    try:
        lines = [line for line in path.read_text(encoding="utf-8", errors="replace").splitlines() if line.strip()]
    except OSError:
        return ""
    return " | ".join(lines[-n:])


@dataclass
class Flight:
    t_s: np.ndarray
    theta_rad: np.ndarray
    q_rad_s: np.ndarray
    elevator_rad: np.ndarray
    elevator_cmd_rad: np.ndarray
    theta_goal_rad: np.ndarray


def merge_traces(sim: dict, ap: dict) -> Flight:
    """Join the simulator's and the autopilot's traces on the frame time."""
    t = np.round(np.asarray(sim["t_s"]) * 1000).astype(np.int64)
    ta = np.round(np.asarray(ap["t_s"]) * 1000).astype(np.int64)
    # the autopilot answers each frame once (repeats are not traced); keep its last row per frame
    order = np.argsort(ta, kind="stable")
    ta_sorted = ta[order]
    idx = np.searchsorted(ta_sorted, t, side="right") - 1
    if (idx < 0).any() or not np.array_equal(ta_sorted[np.clip(idx, 0, None)], t):
        missing = int(np.sum(ta_sorted[np.clip(idx, 0, None)] != t))
        raise ValueError(f"expected an autopilot trace row for every simulator frame, got {missing} missing")
    goal = np.asarray(ap["theta_goal_rad"])[order][idx]
    return Flight(np.asarray(sim["t_s"]), np.asarray(sim["theta_rad"]), np.asarray(sim["q_rad_s"]),
                  np.asarray(sim["elevator_rad"]), np.asarray(sim["elevator_cmd_rad"]), goal)


def step_table(f: Flight):
    """One row per goal change: (from_deg, to_deg, t_step_s, StepMetrics)."""
    from rlpilot.evaluate.metrics import step_metrics

    changes = np.flatnonzero(np.abs(np.diff(f.theta_goal_rad)) > 1e-9) + 1
    bounds = list(changes) + [len(f.t_s)]
    rows = []
    for i, start in enumerate(changes):
        end = bounds[i + 1]
        if end - start < 3:
            continue
        sl = slice(start, end)
        goal = float(f.theta_goal_rad[start])
        m = step_metrics(f.t_s[sl] - f.t_s[start], f.theta_rad[sl], goal, f.elevator_rad[sl],
                         theta0=float(f.theta_rad[start]))
        rows.append((math.degrees(float(f.theta_goal_rad[start - 1])), math.degrees(goal),
                     float(f.t_s[start]), m))
    return rows


def _bar():
    try:
        from rlpilot.rl.quality import Bar

        b = Bar()
        return b.settle_s, b.overshoot_pct, b.sse_deg
    except Exception:  # pragma: no cover - the bar's numbers, should the module move
        return 1.5, 5.0, 0.05


def format_table(rows) -> tuple[str, bool]:
    settle_max, os_max, sse_max = _bar()
    head = (f"{'step [deg]':>14} {'at [s]':>7} {'rise [s]':>8} {'settle [s]':>10} {'overshoot':>9} "
            f"{'sse [deg]':>9} {'max de':>7} {'de TV':>7}  bar")
    lines = [head, "-" * len(head)]
    all_ok = True
    for a, b, t0, m in rows:
        settle = m.settling_time_s
        ok = (settle is not None and settle <= settle_max and (m.overshoot_pct or 0.0) <= os_max
              and m.sse_deg <= sse_max)
        all_ok &= ok
        fmt = (lambda v, spec: "-" if v is None else format(v, spec))
        lines.append(f"{a:+6.1f} -> {b:+5.1f} {t0:7.2f} {fmt(m.rise_time_s, '8.2f'):>8} "
                     f"{fmt(settle, '10.2f'):>10} {fmt(m.overshoot_pct, '8.1f') + '%':>9} "
                     f"{m.sse_deg:9.3f} {m.max_elevator_deg:7.2f} {m.elevator_tv_deg_s:7.2f}  "
                     f"{'ok' if ok else 'MISSED'}")
    lines.append(f"quality bar: settling <= {settle_max:g} s, overshoot <= {os_max:g} %, "
                 f"steady-state error <= {sse_max:g} deg: {'met' if all_ok else 'NOT met'}")
    return "\n".join(lines), all_ok


def plot(f: Flight, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    deg = 180.0 / math.pi
    fig, ax = plt.subplots(3, 1, figsize=(10, 7.5), sharex=True)
    ax[0].plot(f.t_s, f.theta_goal_rad * deg, "k--", lw=1.2, label="θ_goal")
    ax[0].plot(f.t_s, f.theta_rad * deg, lw=1.5, label="θ")
    ax[0].set_ylabel("pitch [deg]")
    ax[0].legend(loc="upper right")
    ax[1].plot(f.t_s, f.q_rad_s * deg, lw=1.2, color="tab:green")
    ax[1].set_ylabel("q [deg/s]")
    ax[2].plot(f.t_s, f.elevator_cmd_rad * deg, lw=0.8, color="tab:gray", label="δe command")
    ax[2].plot(f.t_s, f.elevator_rad * deg, lw=1.3, color="tab:red", label="δe servo")
    ax[2].set_ylabel("elevator [deg]")
    ax[2].set_xlabel("simulated time [s]")
    ax[2].legend(loc="upper right")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _what_flies(args) -> tuple[list[str], str]:
    from rlpilot.autopilot.service import DEFAULT_POLICY

    if args.controller:
        return ["--controller", args.controller], args.controller
    if args.policy:
        p = Path(args.policy)
        if not p.is_file():
            raise _cli_error(f"expected a policy file, got no file at {str(p)!r}")
        return ["--policy", str(p.resolve())], f"policy {p}"
    if DEFAULT_POLICY.is_file():
        return ["--policy", str(DEFAULT_POLICY)], f"policy {DEFAULT_POLICY.name}"
    print(f"note: the shipped policy {DEFAULT_POLICY} does not exist yet: flying the LQR instead",
          flush=True)
    return ["--controller", "lqr"], "lqr (no shipped policy yet)"


def main(args: argparse.Namespace) -> int:
    from rlpilot.link.codec import LinkError
    from rlpilot.link.gcs import GcsTimeout, GroundStation
    from rlpilot.link.trace import read_trace

    try:
        steps = [float(s) for s in args.steps.split(",") if s.strip()]
    except ValueError:
        raise _cli_error(f"expected --steps as comma-separated degrees, got {args.steps!r}") from None
    if not steps or not all(math.isfinite(s) for s in steps):
        raise _cli_error(f"expected --steps as comma-separated finite degrees, got {args.steps!r}")
    if not (args.hold_s >= 1.5 and math.isfinite(args.hold_s)):
        raise _cli_error(f"expected --hold-s >= 1.5 (room to settle and measure), got {args.hold_s!r}")
    if not (args.speedup > 0 and math.isfinite(args.speedup)):
        raise _cli_error(f"expected --speedup > 0, got {args.speedup!r}")
    if args.rerun_save:
        try:
            viz.check_save_path(args.rerun_save)
        except viz.RecordingError as exc:
            raise _cli_error(str(exc)) from None
    fly_args, what = _what_flies(args)
    out_given = args.out != "out/demo"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    parts = {role: out / f"rerun_{role}.rrd" for role in ("sitl", "autopilot", "demo")}
    for name in ("sitl.npz", "autopilot.npz", *(p.name for p in parts.values())):
        (out / name).unlink(missing_ok=True)
    rec, rerun_sim, rerun_ap = _open_rerun(args, parts)

    try:
        gs = GroundStation("udpin:127.0.0.1:0")
    except LinkError as exc:
        raise _cli_error(str(exc)) from None
    gcs_port = gs.link.endpoint.local[1]
    sim_port = free_udp_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    ap_cmd = rlpilot_cmd("autopilot", *fly_args, "--sim", f"udpin:127.0.0.1:{sim_port}",
                         "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--trace", str(out / "autopilot.npz"),
                         "--stats", str(out / "autopilot.json"), *rerun_ap)
    sim_cmd = rlpilot_cmd("sitl", "--autopilot", f"udpout:127.0.0.1:{sim_port}", "--speedup",
                          f"{args.speedup:g}", "--trace", str(out / "sitl.npz"), "--stats",
                          str(out / "sitl.json"), "--stall-timeout-s", "10", "--status-s", "2",
                          *rerun_sim)
    ap = sim = None
    ap_log = open(out / "autopilot.log", "w", encoding="utf-8")
    sim_log = open(out / "sitl.log", "w", encoding="utf-8")
    intro = (f"demo: flying {what}; steps {', '.join(f'{s:g}' for s in steps)} deg, {args.hold_s:g} s each, "
             f"lockstep at {args.speedup:g}x")
    print(intro, flush=True)
    if rec is not None:
        rec.log_event(0.0, intro)
    try:
        ap = subprocess.Popen(ap_cmd, stdout=ap_log, stderr=subprocess.STDOUT, env=env)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while gs.heartbeat is None:
            if ap.poll() is not None:
                raise _cli_error(f"the autopilot exited with code {ap.returncode}: "
                                 f"{_tail(out / 'autopilot.log')}")
            if time.monotonic() > deadline:
                raise _cli_error(f"expected a heartbeat from the autopilot within {STARTUP_TIMEOUT_S:g} s, got none")
            gs.poll(0.2)
        sim = subprocess.Popen(sim_cmd, stdout=sim_log, stderr=subprocess.STDOUT, env=env)
        _fly_schedule(gs, steps, args.hold_s, ap, sim, out, rec)
    except GcsTimeout as exc:
        raise _cli_error(f"ground-station link: {exc}") from None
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

    flight = merge_traces(read_trace(out / "sitl.npz"), read_trace(out / "autopilot.npz"))
    rows = step_table(flight)
    table, ok = format_table(rows)
    print(f"\nstep response over MAVLink ({what}; {flight.t_s[-1] + 0.02:.1f} s simulated, "
          f"{len(flight.t_s)} frames):")
    print(table)
    png = Path(args.png) if args.png else (out / "demo.png" if out_given else Path("demo.png"))
    png.parent.mkdir(parents=True, exist_ok=True)
    plot(flight, png, f"rlpilot demo: {what}, SITL lockstep over MAVLink")
    print(f"wrote {png} (traces and logs in {out}/)")
    if rec is not None:
        rec.log_figures(figure_rows(rows), title=f"Step response over MAVLink: {what} "
                                                 f"(quality bar {'met' if ok else 'NOT met'})")
        rec.close()
    if args.rerun_save:
        _merge_rerun_parts(parts, Path(args.rerun_save))
    return 1 if (args.check and not ok) else 0


def _open_rerun(args: argparse.Namespace, parts: dict[str, Path]):
    """demo's own recorder (events, the table) and the two children's Rerun flags.

    All three share one recording id. With ``--rerun-save`` each writes its part under
    ``--out`` (merged at the end); the children stream to the viewers demo really streams
    to (the one it spawned, or ``--rerun-connect``'s), to none where the spawn failed."""
    if not viz.rerun_requested(args):
        return None, [], []
    args.recording_id = args.recording_id or viz.new_recording_id()
    save = bool(args.rerun_save)
    own = argparse.Namespace(**vars(args))
    own.rerun_save = str(parts["demo"]) if save else None
    try:
        rec = viz.open_recording(own, role="demo")
    except viz.RecordingError as exc:
        raise _cli_error(str(exc)) from None
    urls = rec.viewer_urls if rec is not None else ()
    child = {role: viz.rerun_args_for_child(args, save_path=str(parts[role]) if save else None,
                                            viewer_urls=urls)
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
        raise _cli_error(f"could not write {dest}: {exc} (the parts are in {have[0].parent}/)") from None
    for p in have:
        p.unlink(missing_ok=True)
    print(f"wrote {dest}: sitl + autopilot in one Rerun recording (open it with `rerun {dest}`)")


def figure_rows(rows) -> list[dict]:
    """The step table as rows for ``Recorder.log_figures``."""
    settle_max, os_max, sse_max = _bar()
    out = []
    for a, b, t0, m in rows:
        settle = m.settling_time_s
        ok = (settle is not None and settle <= settle_max and (m.overshoot_pct or 0.0) <= os_max
              and m.sse_deg <= sse_max)
        nan = float("nan")
        out.append({"step [deg]": f"{a:+.1f} → {b:+.1f}", "at [s]": t0,
                    "rise [s]": nan if m.rise_time_s is None else m.rise_time_s,
                    "settle [s]": nan if settle is None else settle,
                    "overshoot [%]": nan if m.overshoot_pct is None else m.overshoot_pct,
                    "sse [deg]": m.sse_deg, "max δe [deg]": m.max_elevator_deg,
                    "δe TV [deg/s]": m.elevator_tv_deg_s, "bar": "ok" if ok else "MISSED"})
    return out


def _fly_schedule(gs, steps: list[float], hold_s: float, ap, sim, out: Path, rec=None) -> None:
    """Command each target when the simulated time says the previous one was held long
    enough; send GCS heartbeats at 1 Hz meanwhile."""
    sim_t = [0.0]

    def on_msg(m) -> None:
        if type(m).__name__ == "Attitude":
            sim_t[0] = m.time_boot_ms * 1e-3

    gs.handlers.append(on_msg)
    next_hb = 0.0
    started = False
    i = 0
    step_at = 0.0
    while True:
        now = time.monotonic()
        if now >= next_hb:
            gs.send_heartbeat()
            next_hb = now + 1.0
        for proc, name in ((ap, "autopilot"), (sim, "sitl")):
            if proc.poll() is not None:
                raise _cli_error(f"the {name} exited early with code {proc.returncode}: "
                                 f"{_tail(out / (name + '.log'))}")
        if not started and gs.last_attitude is not None:
            started = True
        if started:
            if i < len(steps) and (i == 0 or sim_t[0] >= step_at + hold_s):
                res = gs.set_pitch(steps[i], timeout_s=5.0)
                # the confirmation carries the frame time at which the target changed
                step_at = res.time_boot_ms * 1e-3 if res.time_boot_ms is not None else sim_t[0]
                msg = f"demo: t={sim_t[0]:6.2f} s  set-pitch {steps[i]:g} deg -> {res.status}"
                if res.status != "ok":
                    msg += f" ({res.reason})"
                print(msg, flush=True)
                if rec is not None:
                    rec.log_event(step_at, msg.replace(f"t={sim_t[0]:6.2f} s  ", ""),
                                  "info" if res.status == "ok" else "warning")
                i += 1
            elif i >= len(steps) and sim_t[0] >= step_at + hold_s:
                return
        gs.poll(0.05)
