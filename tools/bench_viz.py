"""Micro-benchmark: cost of Rerun logging in a control loop (rlpilot.viz).

Runs the same in-process frame loop (plant step + a P controller: the sitl and autopilot
work of one frame, without the UDP hops) N times

  none    no recorder (what a process does without a --rerun-* flag)
  save    Recorder with --rerun-save: log_sim + log_autopilot every frame (buffered columns:
          what the sitl and the autopilot log while a policy flies, its five inputs included)
  naive   for comparison: one ``rr.log(path, rr.Scalars(x))`` per entity per frame

and prints frames/s, the logging cost per frame (µs) and the speed ratio against ``none``.
Lockstep flight over UDP costs far more per frame than this loop, so the ratio here is a
lower bound of the ratio ``tools/bench_link.py`` sees with --rerun-save.

    python tools/bench_viz.py [--frames N] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from rlpilot import viz  # noqa: E402
from rlpilot.sim.plant import Plant  # noqa: E402


def _loop(frames: int, rec=None, naive=None) -> float:
    """Fly ``frames`` frames; return wall seconds."""
    plant = Plant()
    plant.reset(theta=0.0)
    goal = math.radians(3.0)
    cmd = float(plant.elevator)
    obs = np.zeros(5, dtype=np.float32)  # the policy's five inputs, as the autopilot logs them
    if rec is not None:
        rec.set_obs_names(("err_scaled", "q_scaled", "integral_scaled", "trim_rel_scaled",
                           "goal_scaled"))
    t0 = time.perf_counter()
    for k in range(frames):
        t = plant.time_s
        if k % 250 == 0:
            goal = -goal
        # "autopilot": a P controller with a rate limit, then "sitl": the plant step
        raw = max(-1.0, min(1.0, -2.0 * (goal - plant.theta) + 0.3 * plant.q))
        d0 = time.perf_counter()
        cmd = cmd + max(-0.02, min(0.02, 0.26 * raw - cmd))
        plant.step(cmd)
        lat_ms = (time.perf_counter() - d0) * 1e3
        if rec is not None:
            rec.log_sim(t, plant.theta, plant.q, plant.elevator, plant.alpha_gust)
            rec.log_autopilot(t, goal, cmd, raw, lat_ms, "GUIDED", theta_rad=plant.theta,
                              q_rad_s=plant.q, armed=True, obs=obs)
        elif naive is not None:
            naive(t, plant, goal, cmd, raw, lat_ms)
    return time.perf_counter() - t0


def _naive_logger(path: str):
    import rerun as rr

    stream = rr.RecordingStream(viz.APPLICATION_ID)
    stream.save(path)
    deg = 180.0 / math.pi

    def log(t, plant, goal, cmd, raw, lat_ms):
        stream.set_time(viz.TIMELINE, duration=t)
        stream.log(viz.SIM_THETA, rr.Scalars(plant.theta * deg))
        stream.log(viz.SIM_Q, rr.Scalars(plant.q * deg))
        stream.log(viz.SIM_ELEVATOR, rr.Scalars(plant.elevator * deg))
        stream.log(viz.SIM_GUST, rr.Scalars(plant.alpha_gust * deg))
        stream.log(viz.AP_THETA_GOAL, rr.Scalars(goal * deg))
        stream.log(viz.AP_ELEVATOR_CMD, rr.Scalars(cmd * deg))
        stream.log(viz.AP_POLICY_RAW, rr.Scalars(raw))
        stream.log(viz.AP_LATENCY, rr.Scalars(lat_ms))

    return log, stream


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=50_000)
    ap.add_argument("--json", action="store_true", help="one JSON object on the last line")
    args = ap.parse_args(argv)
    n = args.frames
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        _loop(2000)  # warm up
        wall_none = min(_loop(n) for _ in range(3))

        p = argparse.ArgumentParser()
        viz.add_rerun_arguments(p)
        rec = viz.open_recording(p.parse_args(["--rerun-save", os.path.join(tmp, "s.rrd")]),
                                 role="bench")
        wall_save = _loop(n, rec=rec)
        c0 = time.perf_counter()
        rec.close()
        close_s = time.perf_counter() - c0
        size = os.path.getsize(os.path.join(tmp, "s.rrd"))

        nn = max(1000, n // 10)
        log, stream = _naive_logger(os.path.join(tmp, "n.rrd"))
        wall_naive = _loop(nn, naive=log) * n / nn
        stream.flush()
        stream.disconnect()

    out = {
        "frames": n,
        "fps_none": n / wall_none,
        "fps_save": n / wall_save,
        "fps_naive": n / wall_naive,
        "log_cost_us_per_frame_save": (wall_save - wall_none) / n * 1e6,
        "log_cost_us_per_frame_naive": (wall_naive - wall_none) / n * 1e6,
        "speed_ratio_save": wall_none / wall_save,
        "speed_ratio_naive": wall_none / wall_naive,
        "close_s": close_s,
        "rrd_bytes_per_frame": size / n,
    }
    from rlpilot.tables import render

    rows = [("none", f"{out['fps_none']:.0f}", f"{0.0:.2f}", f"{1.0:.2f}")]
    rows += [(m, f"{out['fps_' + m]:.0f}", f"{out['log_cost_us_per_frame_' + m]:.2f}",
              f"{out['speed_ratio_' + m]:.2f}") for m in ("save", "naive")]
    print(render(["mode", "frames/s", "log µs/frame", "speed vs none"], rows,
                 align=["left", "right", "right", "right"]))
    print(f"close (flush + footer): {close_s * 1e3:.0f} ms; file: {out['rrd_bytes_per_frame']:.0f}"
          " bytes/frame")
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
