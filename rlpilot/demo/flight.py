"""The flight of ``rlpilot demo``: the two processes, the ground station's schedule of
pitch targets, and the flown traces joined frame by frame."""

from __future__ import annotations

import math
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rlpilot.errors import CliError


def parse_speeds(text: str, n: int) -> list[float]:
    """``--speeds M_S,...``: ``n`` airspeeds > 0 m/s, one per step (CliError, one line)."""
    try:
        speeds = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        speeds = []
    if len(speeds) != n or not all(math.isfinite(v) and v > 0 for v in speeds):
        raise CliError(f"expected --speeds as {n} comma-separated airspeeds > 0 m/s (one per step), got {text!r}")
    return speeds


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


def tail(path: Path, n: int = 1) -> str:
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
    airspeed_m_s: np.ndarray | None = None       # longitudinal only
    airspeed_goal_m_s: np.ndarray | None = None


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
    v = v_goal = None
    if "airspeed_m_s" in sim and "airspeed_goal_m_s" in ap:
        v, v_goal = np.asarray(sim["airspeed_m_s"]), np.asarray(ap["airspeed_goal_m_s"])[order][idx]
    return Flight(np.asarray(sim["t_s"]), np.asarray(sim["theta_rad"]), np.asarray(sim["q_rad_s"]),
                  np.asarray(sim["elevator_rad"]), np.asarray(sim["elevator_cmd_rad"]), goal, v, v_goal)


class Pacer:
    """A demo's clock and watch: the simulated time (the frames' ATTITUDE time), the ground
    station's heartbeats at 1 Hz, and both processes (CliError with the log's tail if one exits)."""

    def __init__(self, gs, ap, sim, out: Path):
        self.gs, self.out, self.procs = gs, out, ((ap, "autopilot"), (sim, "sitl"))
        self.sim_t, self.next_hb = 0.0, 0.0
        gs.handlers.append(self._on_msg)

    def _on_msg(self, m) -> None:
        if type(m).__name__ == "Attitude":
            self.sim_t = m.time_boot_ms * 1e-3

    def tick(self) -> bool:
        """A heartbeat when one is due and the processes checked; whether frames have come."""
        now = time.monotonic()
        if now >= self.next_hb:
            self.gs.send_heartbeat()
            self.next_hb = now + 1.0
        for proc, name in self.procs:
            if proc.poll() is not None:
                raise CliError(f"the {name} exited early with code {proc.returncode}: "
                               f"{tail(self.out / (name + '.log'))}")
        return self.gs.last_attitude is not None


def fly_schedule(gs, steps: list[float], hold_s: float, ap, sim, out: Path, rec=None,
                 speeds: list[float] | None = None) -> None:
    """Command each target when the simulated time says the previous one was held long
    enough; send GCS heartbeats at 1 Hz meanwhile. ``speeds`` (longitudinal): the airspeed
    target of each step, sent (MAV_CMD_DO_CHANGE_SPEED) when it changes."""
    pace = Pacer(gs, ap, sim, out)
    started, i, step_at = False, 0, 0.0
    while True:
        started = pace.tick() or started
        if started:
            if i < len(steps) and (i == 0 or pace.sim_t >= step_at + hold_s):
                if speeds is not None and (i == 0 or speeds[i] != speeds[i - 1]):
                    from rlpilot.link.set_speed import set_speed

                    _, line = set_speed(gs, speeds[i], 5.0)
                    print(f"demo: t={pace.sim_t:6.2f} s  set-speed {speeds[i]:g} m/s -> {line}", flush=True)
                res = gs.set_pitch(steps[i], timeout_s=5.0)
                # the confirmation carries the frame time at which the target changed
                step_at = res.time_boot_ms * 1e-3 if res.time_boot_ms is not None else pace.sim_t
                msg = f"demo: t={pace.sim_t:6.2f} s  set-pitch {steps[i]:g} deg -> {res.status}"
                if res.status != "ok":
                    msg += f" ({res.reason})"
                print(msg, flush=True)
                if rec is not None:
                    rec.log_event(step_at, msg.replace(f"t={pace.sim_t:6.2f} s  ", ""),
                                  "info" if res.status == "ok" else "warning")
                i += 1
            elif i >= len(steps) and pace.sim_t >= step_at + hold_s:
                return
        gs.poll(0.05)
