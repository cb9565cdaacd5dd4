"""Check rlpilot's longitudinal model against JSBSim, the field's reference FDM.

Usage::

    python tools/jsbsim_compare.py [--aircraft FILE] [--png docs/jsbsim.png] [--json] [--seconds 20]

Writes the seed aircraft (``rlpilot/data/aircraft.toml``) as a JSBSim aircraft XML
(:func:`rlpilot.sim.sixdof.seed_xml.aircraft_xml`, shared with the 6-DOF model), flies the
same open-loop elevator doublet (±1° about trim, 1-3 s) and throttle doublet (±0.2 about trim,
6-12 s) from the same level trim in both, and prints the largest differences in pitch,
airspeed and altitude (``tests/test_jsbsim.py`` holds the targets: 0.25°, 0.5 m/s, 3 m).

What makes the two comparable (each removes a difference that is not the aircraft's):

- the same atmosphere: JSBSim's density is overridden with the config's constant rho
  (``atmosphere/override/density``); the standard atmosphere would differ by degrees;
- the same earth: a ``<planet>`` in the aircraft file that does not rotate, has no J2 and a
  radius of 10^5 km (flat within 10^-5 of g over the flight), with GM chosen so that
  g = the config's gravity at the start altitude;
- the same inputs: both fly the *positions* of rlpilot's elevator servo and throttle actuator
  (computed once from the commands with rlpilot's actuator code, one value per physics
  substep); JSBSim runs four steps per rlpilot substep with the position held, and, since
  its ``run()`` integrates first and then computes the forces, each input is set before the
  call that lands on the start of its substep;
- the same force model: lift, drag and moment as functions of qbar, S, alpha, q, c/(2V) and
  the elevator position, with CL written out inside the drag (a top-level function would be
  one step stale); thrust is an external BODY +x force at the c.g. whose magnitude is the same
  propulsion law of throttle and true airspeed; c.g., aerodynamic reference and thrust point
  coincide; inertia in SLUG*FT2;
- integrators: Adams-Bashforth 3 for rates and positions at 1600 Hz (rlpilot: RK4 at 100 Hz).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rlpilot.sim.actuator import ServoParams, servo_step
from rlpilot.sim.aircraft import AircraftConfig, default_config, load_config
from rlpilot.sim.longitudinal import LongPlant, ThrottleParams, throttle_step, trim
from rlpilot.sim.sixdof.seed_xml import FT, LBF, SLUG, START_ALT_M, aircraft_xml  # the one generator

JSB_STEPS_PER_SUBSTEP = 16


@dataclass(frozen=True)
class Flight:
    """Time histories at the control period: t [s], theta [rad], airspeed [m/s], altitude [m]
    (relative to the start), elevator [rad] and throttle (actuator positions)."""

    t: np.ndarray
    theta: np.ndarray
    airspeed: np.ndarray
    altitude: np.ndarray
    elevator: np.ndarray
    throttle: np.ndarray


def commands(cfg: AircraftConfig, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Per control period: the elevator doublet (±1° about trim, 1-2 s up, 2-3 s down) and the
    throttle doublet (+0.2 at 6-9 s, -0.2 at 9-12 s about trim)."""
    t0 = trim(cfg)
    n = int(round(seconds / cfg.timing.dt_s))
    t = np.arange(n) * cfg.timing.dt_s
    de = t0.elevator_rad + math.radians(1.0) * (((t >= 1) & (t < 2)) * 1.0 - ((t >= 2) & (t < 3)))
    thr = t0.throttle + 0.2 * (((t >= 6) & (t < 9)) * 1.0 - ((t >= 9) & (t < 12)))
    return de, thr


def actuator_positions(cfg: AircraftConfig, de_cmd: np.ndarray, thr_cmd: np.ndarray) -> tuple[list, list]:
    """The servo and throttle positions in each physics substep (rlpilot's actuator code)."""
    n = cfg.timing.physics_substeps
    h = cfg.timing.dt_s / n
    sp = ServoParams.from_actuator(cfg.actuator, h)
    tp = ThrottleParams.from_config(cfg.throttle, h)
    t0 = trim(cfg)
    de, thr = float(t0.elevator_rad), float(t0.throttle)
    de_pos, thr_pos = [], []
    for dc, tc in zip(de_cmd, thr_cmd):
        for _ in range(n):
            de = servo_step(de, float(dc), sp)
            thr = throttle_step(thr, float(tc), tp)
            de_pos.append(de)
            thr_pos.append(thr)
    return de_pos, thr_pos


def fly_rlpilot(cfg: AircraftConfig, seconds: float = 20.0) -> Flight:
    de_cmd, thr_cmd = commands(cfg, seconds)
    plant = LongPlant(cfg)
    rows = [(0.0, plant.theta, plant.airspeed_m_s, plant.h, plant.elevator, plant.throttle)]
    for k, (dc, tc) in enumerate(zip(de_cmd, thr_cmd)):
        plant.step(float(dc), float(tc))
        rows.append(((k + 1) * plant.dt, plant.theta, plant.airspeed_m_s, plant.h, plant.elevator, plant.throttle))
    return Flight(*(np.array(c) for c in zip(*rows)))


def fly_jsbsim(cfg: AircraftConfig, seconds: float = 20.0) -> Flight:
    os.environ.setdefault("JSBSIM_DEBUG", "0")  # no start-up banner
    import jsbsim

    de_cmd, thr_cmd = commands(cfg, seconds)
    de_pos, thr_pos = actuator_positions(cfg, de_cmd, thr_cmd)
    t0 = trim(cfg)
    n = cfg.timing.physics_substeps
    with tempfile.TemporaryDirectory() as root:
        (Path(root) / "aircraft" / "seed").mkdir(parents=True)
        (Path(root) / "aircraft" / "seed" / "seed.xml").write_text(aircraft_xml(cfg))
        fdm = jsbsim.FGFDMExec(root, None)
        fdm.set_debug_level(0)
        if not fdm.load_model("seed"):
            raise RuntimeError("JSBSim could not load the generated aircraft")
    fdm.set_dt(cfg.timing.dt_s / n / JSB_STEPS_PER_SUBSTEP)
    for name in ("rate/rotational", "rate/translational", "position/rotational", "position/translational"):
        fdm[f"simulation/integrator/{name}"] = 4  # Adams-Bashforth 3
    fdm["atmosphere/override/density"] = cfg.flight_condition.air_density_kg_m3 / SLUG * FT**3
    for key, value in (("ic/h-sl-ft", START_ALT_M / FT), ("ic/lat-geod-deg", 0.0),
                       ("ic/long-gc-deg", 0.0), ("ic/psi-true-deg", 0.0),
                       ("ic/u-fps", float(t0.u) / FT), ("ic/v-fps", 0.0), ("ic/w-fps", float(t0.w) / FT),
                       ("ic/theta-rad", float(t0.theta_rad)), ("ic/phi-rad", 0.0),
                       ("ic/q-rad_sec", 0.0), ("ic/p-rad_sec", 0.0), ("ic/r-rad_sec", 0.0)):
        fdm[key] = value
    fdm["fcs/elevator-pos-rad"] = de_pos[0]
    fdm["rlpilot/throttle"] = thr_pos[0]
    fdm.run_ic()

    def sample() -> tuple[float, ...]:
        return (fdm["attitude/theta-rad"], fdm["velocities/vt-fps"] * FT,
                fdm["position/h-sl-ft"] * FT - START_ALT_M)

    rows = [(0.0, *sample(), float(t0.elevator_rad), float(t0.throttle))]
    m = len(de_pos)
    for i in range(m):
        for j in range(JSB_STEPS_PER_SUBSTEP):
            # the call landing on the next step computes the forces the step after it uses
            nxt = i + 1 if j == JSB_STEPS_PER_SUBSTEP - 1 else i
            fdm["fcs/elevator-pos-rad"] = de_pos[min(nxt, m - 1)]
            fdm["rlpilot/throttle"] = thr_pos[min(nxt, m - 1)]
            fdm.run()
        if (i + 1) % n == 0:
            rows.append(((i + 1) // n * cfg.timing.dt_s, *sample(), de_pos[i], thr_pos[i]))
    return Flight(*(np.array(c) for c in zip(*rows)))


def compare(cfg: AircraftConfig | None = None, seconds: float = 20.0) -> tuple[dict, Flight, Flight]:
    """(max |difference| per channel, rlpilot's flight, JSBSim's flight)."""
    cfg = cfg or default_config()
    ours, ref = fly_rlpilot(cfg, seconds), fly_jsbsim(cfg, seconds)
    diff = {"theta_deg": float(np.max(np.abs(np.degrees(ours.theta - ref.theta)))),
            "airspeed_m_s": float(np.max(np.abs(ours.airspeed - ref.airspeed))),
            "altitude_m": float(np.max(np.abs(ours.altitude - ref.altitude))),
            "seconds": seconds}
    return diff, ours, ref


def plot(ours: Flight, ref: Flight, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    for a, key, scale, label in ((ax[0], "theta", 180 / math.pi, "θ (deg)"),
                                 (ax[1], "airspeed", 1.0, "airspeed (m/s)"),
                                 (ax[2], "altitude", 1.0, "altitude change (m)")):
        a.plot(ref.t, getattr(ref, key) * scale, "k-", lw=2.5, alpha=0.4, label="JSBSim 1.3.3")
        a.plot(ours.t, getattr(ours, key) * scale, "r--", lw=1.2, label="rlpilot")
        a.set_ylabel(label)
        a.grid(alpha=0.3)
    ax[0].legend(loc="upper right")
    ax[3].plot(ours.t, np.degrees(ours.elevator), label="elevator (deg)")
    ax[3].plot(ours.t, ours.throttle * 10, label="throttle × 10")
    ax[3].set_ylabel("inputs")
    ax[3].set_xlabel("t (s)")
    ax[3].legend(loc="upper right")
    ax[3].grid(alpha=0.3)
    fig.suptitle("Seed aircraft, open-loop elevator and throttle doublets from level trim at 50 m/s")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aircraft", help="aircraft TOML file (default: the shipped seed aircraft)")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--png", help="write the overlay plot here")
    ap.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    args = ap.parse_args(argv)
    cfg = load_config(args.aircraft) if args.aircraft else default_config()
    diff, ours, ref = compare(cfg, args.seconds)
    print(f"rlpilot vs JSBSim, {args.seconds:g} s of elevator and throttle doublets from level trim")
    print(f"{'channel':<14}{'max |diff|':>12}{'target':>10}")
    for key, target in (("theta_deg", 0.25), ("airspeed_m_s", 0.5), ("altitude_m", 3.0)):
        print(f"{key:<14}{diff[key]:>12.5f}{target:>10g}")
    if args.png:
        plot(ours, ref, args.png)
        print(f"wrote {args.png}")
    if args.json:
        print(json.dumps(diff))
    return 0


if __name__ == "__main__":
    sys.exit(main())
