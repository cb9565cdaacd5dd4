"""Write a sample 6-DOF recording of an in-process flight (no MAVLink processes): the 3-D
view and the 6-DOF layout can be checked without the SITL.

Flies the seed aircraft on JSBSim with the 6-DOF LQR through the demo's schedule (30° left
bank, wings level, 20° right bank with 3° pitch, then +5 m/s), logging through the same
hooks as ``rlpilot sitl --model 6dof`` (body, path, series) and ``rlpilot autopilot --model
6dof`` (ghost, goals, commands) into one recording.

    python tools/viz_sample_6dof.py [--rerun-save sample_6dof.rrd | --rerun-spawn | --rerun-connect]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from types import SimpleNamespace

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rlpilot import models, viz  # noqa: E402

RAD = math.pi / 180.0
M_PER_FT = 0.3048


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    viz.add_rerun_arguments(ap)
    ap.add_argument("--hold-s", type=float, default=10.0, help="simulated seconds per step (default 10)")
    args = ap.parse_args(argv)
    if not viz.rerun_requested(args):
        args.rerun_save = "sample_6dof.rrd"
    rec = viz.open_recording(args, role="eval")
    if rec is None:
        return 1
    from rlpilot.sim.sixdof.plant import SixDofPlant

    ev = models.get("6dof").evaluation
    plant = SixDofPlant()
    ctl = ev.resolve_controller("lqr")
    v0 = plant.default_airspeed()
    plant.reset(v0)
    ctl.reset(plant.positions)
    th0 = plant.theta
    schedule = [(-30.0, th0, v0), (0.0, th0, v0), (20.0, 3.0 * RAD, v0), (0.0, th0, v0 + 5.0)]
    rec.set_layout(attitude3d=True, policy=False, figures=False)
    sim_sink = rec.sim_frame_sink(False, attitude3d=True, span_m=plant.cfg.airframe.span_m,
                                  chord_m=plant.cfg.airframe.mac_m)
    ap_sink = rec.autopilot_frame_sink(policy_modes=(), mode_labels={"FBWA": "FBWA: lqr (sample)"},
                                       attitude3d=True, span_m=plant.cfg.airframe.span_m,
                                       chord_m=plant.cfg.airframe.mac_m)
    fdm = plant.fdm
    h0 = plant.altitude_m
    n_hold = int(round(args.hold_s / plant.dt))
    k = 0
    for phi_deg, th_goal, v_goal in schedule:
        goals = (phi_deg * RAD, th_goal, v_goal)
        rec.log_event(k * plant.dt, f"sample: roll {phi_deg:g} deg, pitch {th_goal / RAD:.1f} deg, "
                                    f"airspeed {v_goal:g} m/s")
        for _ in range(n_hold):
            s = {key: plant.read(key) for key in ("phi", "theta", "psi", "p", "q", "r", "alpha", "beta",
                                                  "airspeed_m_s", "altitude_m", "ug", "vg", "wg")}
            s["positions"], s["h0"] = plant.positions, h0
            cmd = ctl.command(s, goals)
            pos = plant.positions
            t = k * plant.dt
            sim_sink(SimpleNamespace(
                k=k, t_s=t, phi_rad=s["phi"], theta_rad=s["theta"], psi_rad=s["psi"], p_rad_s=s["p"],
                q_rad_s=s["q"], r_rad_s=s["r"], airspeed_m_s=s["airspeed_m_s"], alpha_rad=s["alpha"],
                beta_rad=s["beta"], north_m=fdm["position/distance-from-start-lat-mt"] * _sign_n(fdm),
                east_m=fdm["position/distance-from-start-lon-mt"] * _sign_e(fdm), alt_m=s["altitude_m"] - h0,
                aileron=pos[0], elevator=pos[1], throttle=pos[2], rudder=pos[3],
                elevator_rad=plant.surface_deg("elevator", pos[1]) * RAD))
            ap_sink(SimpleNamespace(
                t_s=t, mode="FBWA", armed=True, latency_ms=None, phi_rad=s["phi"], theta_rad=s["theta"],
                psi_rad=s["psi"], airspeed_m_s=s["airspeed_m_s"], phi_goal_rad=goals[0], theta_goal_rad=goals[1],
                airspeed_goal_m_s=goals[2], aileron_cmd=cmd[0], elevator_cmd_rad=plant.surface_deg("elevator", cmd[1]) * RAD,
                throttle_cmd=cmd[2], rudder_cmd=cmd[3], policy_raw=None, obs=None))
            plant.step(*cmd)
            k += 1
    rec.close()
    print(f"wrote {args.rerun_save or 'the viewer'}: {k} frames, {k * plant.dt:.1f} s simulated")
    return 0


def _sign_n(fdm) -> float:
    """JSBSim's distance from the start is unsigned: north of the start is +."""
    return 1.0 if fdm["position/lat-geod-deg"] >= fdm["ic/lat-geod-deg"] else -1.0


def _sign_e(fdm) -> float:
    return 1.0 if fdm["position/long-gc-deg"] >= fdm["ic/long-gc-deg"] else -1.0


if __name__ == "__main__":
    raise SystemExit(main())
