"""Write a sample recording of an in-process flight (no MAVLink processes): the viewer's
layout can be checked without the SITL.

Flies the nominal plant with a simple PD loop through the demo's pitch steps
(0 → 3 → −5 → 6 → 0°), logging through rlpilot.viz exactly like sitl + autopilot do (a
sensor's noise on θ/q, and the five inputs a policy would see, for the layout).

    python tools/viz_sample.py [--rerun-save sample.rrd | --rerun-spawn | --rerun-connect]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from rlpilot import viz  # noqa: E402
from rlpilot.sim.disturbance import GustConfig  # noqa: E402
from rlpilot.sim.plant import Plant  # noqa: E402

STEPS_DEG = [(0.0, 0.0), (2.0, 3.0), (6.0, -5.0), (10.0, 6.0), (14.0, 0.0)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    viz.add_rerun_arguments(ap)
    ap.add_argument("--duration-s", type=float, default=18.0)
    ap.add_argument("--gust-sigma-m-s", type=float, default=0.5, help="0: no gusts")
    args = ap.parse_args(argv)
    if not viz.rerun_requested(args):
        args.rerun_save = "sample.rrd"
    rec = viz.open_recording(args, role="eval")
    if rec is None:
        return 1
    gust = GustConfig(sigma_m_s=args.gust_sigma_m_s) if args.gust_sigma_m_s > 0 else None
    plant = Plant(gust=gust, rng=np.random.default_rng(0))
    plant.reset(theta=0.0)
    trim = float(plant.elevator)
    cmd = trim
    lim = math.radians(15.0)
    rate = math.radians(60.0) * plant.dt
    n = int(args.duration_s / plant.dt)
    rng = np.random.default_rng(1)
    integral = 0.0
    rec.set_layout(gusts=gust is not None, policy=True, figures=True)
    rec.set_obs_names(("err_scaled", "q_scaled", "integral_scaled", "trim_rel_scaled",
                       "goal_scaled"))
    rec.log_event(0.0, "sample flight: PD loop on the nominal plant")
    goal_deg = 0.0
    for _ in range(n):
        t = plant.time_s
        for t_step, g in STEPS_DEG:
            if abs(t - t_step) < 1e-9:
                goal_deg = g
                rec.log_event(t, f"pitch target {g:+.1f}°")
        goal = math.radians(goal_deg)
        t0 = time.perf_counter()
        e = goal - plant.theta
        raw = max(-1.0, min(1.0, -(4.0 * e - 0.9 * plant.q)))
        want = plant.trim(goal) + 0.26 * raw
        cmd = max(-lim, min(lim, cmd + max(-rate, min(rate, want - cmd))))
        lat_ms = (time.perf_counter() - t0) * 1e3
        rec.log_sim(t, plant.theta, plant.q, plant.elevator,
                    plant.alpha_gust if gust is not None else None)
        th_m = plant.theta + math.radians(0.02) * rng.standard_normal()  # what a sensor says
        q_m = plant.q + math.radians(0.1) * rng.standard_normal()
        err = math.degrees(goal - th_m)
        integral = max(-3.0, min(3.0, integral + err * plant.dt)) if abs(err) < 1.0 else integral
        obs = (err / 2.0, math.degrees(q_m) / 20.0, integral / 3.0,
               math.degrees(cmd - trim) / 15.0, goal_deg / 10.0)
        rec.log_autopilot(t, goal, cmd, raw, lat_ms, "GUIDED", theta_rad=th_m, q_rad_s=q_m,
                          armed=True, obs=obs)
        plant.step(cmd)
    rec.log_figures([{"step": f"{a:+.0f}→{b:+.0f}°", "note": "sample, not measured"}
                     for (_, a), (_, b) in zip(STEPS_DEG, STEPS_DEG[1:])],
                    title="Step response (sample)")
    rec.close()
    print(f"wrote {args.rerun_save}" if args.rerun_save else "done")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
