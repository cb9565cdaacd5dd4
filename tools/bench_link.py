"""Benchmark the MAVLink loop: ``rlpilot sitl`` + ``rlpilot autopilot`` as two processes.

Measures, side by side in one run:

- lockstep speed (simulated seconds per wall second, ``--speedup 0``) with the policy and
  with the LQR, and the longitudinal model's with its LQR (``--model longitudinal`` on
  both processes) beside the pure-pitch LQR;
- the autopilot's decision latency (ATTITUDE received → SERVO_OUTPUT_RAW sent, measured
  inside the autopilot) p50/p99, for both;
- real-time (``--no-lockstep``) frame jitter p99: how late each frame's ATTITUDE leaves
  the simulator against its wall-clock schedule;
- the cost of rejecting a 64 KB datagram of garbage (``garbage_64k_cost_ms``: p99 over 200
  datagrams of frame-start runs, random bytes, packed bad-CRC and packed valid frames, on
  the autopilot's GCS decoder and its simulator-link decoder), beside pymavlink's own
  parser on a few of the same datagrams (what the autopilot used before);
- the cost of rejecting a datagram of 32 frames with a valid CRC and a wrong signature,
  and of 32 replays, beside the 64 KB garbage datagram, on decoders with a key; an
  autopilot listening on ``--gcs udpin:`` with a real ground station beside a forged-source
  PARAM_REQUEST_LIST (bytes back per byte sent), nine ports heartbeating (the real
  station's ATTITUDE rate before and during) and a burst of accepted targets (log bytes
  per target): ``tools/bench_link_hostile.py``;
- the autopilot's start time to its first HEARTBEAT (``autopilot_start_s``, median of
  three) with the policy loaded, beside the LQR and a bare ``python -c pass``;
- the cost of Rerun logging: lockstep speed with the policy and ``--rerun-save`` on both
  processes (one shared ``--recording-id``) against the same flight without, runs
  interleaved (``--repeats`` pairs), and the ratio (target ≥ 0.70). Each speed is the best
  of its runs (the one least disturbed by other load on the machine; the ratio of the
  medians is reported too). The saved recordings are read back to check every frame was
  logged.

The policy is ``policies/ddpg.safetensors`` if present, else a randomly initialised policy of the
default shape (5 → 256 → 256 → 1, made with ``save_policy``; same forward-pass cost).

    python tools/bench_link.py [--json] [--sim-s 120] [--realtime-s 5] [--repeats 3] [--only hostile]

Targets: lockstep ≥ 200× real time with the policy; decision latency p99 ≤ 1 ms;
lockstep speed with ``--rerun-save`` ≥ 0.70 × the speed without; a 64 KB garbage datagram
≤ 2 ms; the autopilot up (first HEARTBEAT) in ≤ 1.5 s with a policy loaded.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from rlpilot.demo import free_udp_port, rlpilot_cmd, stop_process  # noqa: E402
from rlpilot.tables import render  # noqa: E402


def random_policy(path: Path) -> Path:
    import numpy as np

    from rlpilot.autopilot.observation import ObservationSpec
    from rlpilot.autopilot.policy_file import save_policy

    rng = np.random.default_rng(0)
    sizes = [ObservationSpec().size, 256, 256, 1]
    weights = [(rng.standard_normal((o, i)) / np.sqrt(i), np.zeros(o)) for i, o in zip(sizes[:-1], sizes[1:])]
    meta = {"observation": ObservationSpec().to_dict(),
            "action": {"mode": "rate", "limit_deg": 15, "rate_limit_deg_s": 60, "dt_s": 0.02},
            "algo": "random", "preset": "bench"}
    save_policy(path, weights, ["relu", "relu", "none"], "tanh", meta)
    return path


def wait_ready(log: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"autopilot exited: {log.read_text()[-500:]}")
        if "autopilot: flying" in log.read_text(errors="replace"):
            return
        time.sleep(0.05)
    raise RuntimeError("autopilot did not start in time")


def fly(tmp: Path, name: str, fly_args: list[str], sim_args: list[str]) -> tuple[dict, dict]:
    """One autopilot + one sitl run; returns (sitl stats, autopilot stats)."""
    port = free_udp_port()
    gcs = free_udp_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    ap_log = tmp / f"{name}.autopilot.log"
    with open(ap_log, "w") as f_ap:
        ap = subprocess.Popen(rlpilot_cmd("autopilot", *fly_args, "--sim", f"udpin:127.0.0.1:{port}",
                                          "--gcs", f"udpout:127.0.0.1:{gcs}", "--stats",
                                          str(tmp / f"{name}.ap.json")),
                              stdout=f_ap, stderr=subprocess.STDOUT, env=env)
        try:
            wait_ready(ap_log, ap)
            subprocess.run(rlpilot_cmd("sitl", "--autopilot", f"udpout:127.0.0.1:{port}", "--stats",
                                       str(tmp / f"{name}.sim.json"), "--status-s", "1000",
                                       "--stall-timeout-s", "10", *sim_args),
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                           timeout=600)
        finally:
            stop_process(ap)
    return (json.loads((tmp / f"{name}.sim.json").read_text()),
            json.loads((tmp / f"{name}.ap.json").read_text()))


def garbage_datagrams(n: int = 200, size: int = 65507) -> list[bytes]:
    """``n`` hostile 64 KB datagrams, in five kinds."""
    import numpy as np

    from rlpilot.link.codec import Encoder
    from rlpilot.link.messages import pitch_to_quaternion

    rng = np.random.default_rng(0)
    att = Encoder(1, 25).attitude(20, 0.1, 0.0)
    bad = att[:-8] + bytes(8)
    sat = Encoder(255, 190).set_attitude_target(pitch_to_quaternion(0.1), target_system=7)
    kinds = [lambda: b"\xfe" * size, lambda: b"\xfd" * size,
             lambda: rng.integers(0, 256, size, dtype=np.uint8).tobytes(),
             lambda: (bad * (size // len(bad) + 1))[:size], lambda: (sat * (size // len(sat) + 1))[:size]]
    return [kinds[i % len(kinds)]() for i in range(n)]


def garbage_cost(datagrams: list[bytes]) -> dict:
    """Per-datagram decode cost [ms] of rlpilot's decoders and of pymavlink's parser."""
    import numpy as np
    from pymavlink.dialects.v20 import common as mavlink2

    from rlpilot.link.codec import Decoder

    out = {}
    for name, dec in (("gcs", Decoder()), ("sim", Decoder(v1=False, own=(1, 1), max_frames=4))):
        costs = []
        for d in datagrams:
            t0 = time.perf_counter()
            dec.decode(d)
            costs.append((time.perf_counter() - t0) * 1e3)
        out[name] = (float(np.percentile(costs, 99)), float(np.max(costs)))
    ref = []
    for d in datagrams[:10]:  # pymavlink's parser is slow on these: ten are enough to see it
        mav = mavlink2.MAVLink(None)
        mav.robust_parsing = True
        t0 = time.perf_counter()
        try:
            mav.parse_buffer(d)
        except Exception:  # noqa: BLE001 - a parser error is also a rejection
            pass
        ref.append((time.perf_counter() - t0) * 1e3)
    out["pymavlink"] = (float(np.percentile(ref, 99)), float(np.max(ref)))
    return out


def start_time(args: list[str], repeats: int = 3) -> float:
    """Median seconds from starting ``rlpilot autopilot ARGS`` to its first HEARTBEAT."""
    from rlpilot.link.endpoint import Link
    from rlpilot.link.messages import Heartbeat

    times = []
    for _ in range(repeats):
        with Link("udpin:127.0.0.1:0", 255, 190) as g:
            t0 = time.monotonic()
            ap = subprocess.Popen(rlpilot_cmd("autopilot", *args, "--sim", f"udpin:127.0.0.1:{free_udp_port()}",
                                              "--gcs", f"udpout:127.0.0.1:{g.endpoint.local[1]}"),
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            try:
                while time.monotonic() - t0 < 30:
                    if any(type(m) is Heartbeat for m, _ in g.receive(1.0)):
                        times.append(time.monotonic() - t0)
                        break
            finally:
                stop_process(ap)
    return statistics.median(times) if times else float("nan")


def bare_python_start() -> float:
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    return time.monotonic() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    p.add_argument("--sim-s", type=float, default=120.0, help="simulated seconds per lockstep run")
    p.add_argument("--realtime-s", type=float, default=5.0, help="seconds of the real-time run")
    p.add_argument("--repeats", type=int, default=3,
                   help="policy lockstep runs without and with --rerun-save, interleaved; the "
                        "best of each is reported, and the ratio of the medians (default 3)")
    p.add_argument("--only", choices=("all", "hostile"), default="all",
                   help="hostile: only the hostile-input figures (decoders, hostile peers; ~30 s)")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"expected --repeats >= 1, got {args.repeats}")
    if args.only == "hostile":
        return _hostile_only(args)

    from rlpilot.autopilot.policy_file import shipped_policy

    shipped = shipped_policy()
    import bench_link_hostile as hostile

    garbage = garbage_cost(garbage_datagrams())
    badsig = hostile.bad_signature_cost(garbage_datagrams())
    with tempfile.TemporaryDirectory(prefix="bench_link_") as td:
        tmp = Path(td)
        if shipped.is_file():
            policy, policy_note = shipped, f"shipped policy {shipped.name}"
        else:
            policy = random_policy(tmp / "random.safetensors")
            policy_note = "randomly initialised 5-256-256-1 policy (policies/ddpg.safetensors not found)"
        lock = ["--speedup", "0", "--duration", f"{args.sim_s:g}"]
        plain: list[tuple[dict, dict]] = []
        logged: list[tuple[dict, dict]] = []
        rerun_frames: list[int] = []
        for i in range(args.repeats):  # interleaved, alternating which goes first
            def _plain(i=i):
                plain.append(fly(tmp, f"policy{i}", ["--policy", str(policy)], lock))

            def _logged(i=i):
                rid = f"bench-link-{i}"
                ap_rrd, sim_rrd = tmp / f"rerun{i}.autopilot.rrd", tmp / f"rerun{i}.sitl.rrd"
                logged.append(fly(tmp, f"rerun{i}",
                                  ["--policy", str(policy), "--rerun-save", str(ap_rrd),
                                   "--recording-id", rid],
                                  lock + ["--rerun-save", str(sim_rrd), "--recording-id", rid]))
                rerun_frames.append(_frames_logged(sim_rrd, ap_rrd))

            for run in ((_plain, _logged) if i % 2 == 0 else (_logged, _plain)):
                run()
        sim_pol, ap_pol = _best_run(plain)
        sim_rr, ap_rr = _best_run(logged)
        med_pol, med_rr = _median_run(plain)[0]["speedup"], _median_run(logged)[0]["speedup"]
        sim_lqr, ap_lqr = fly(tmp, "lqr", ["--controller", "lqr"], lock)
        long_args = ["--model", "longitudinal"]
        sim_long, ap_long = fly(tmp, "long_lqr", ["--controller", "lqr", *long_args], lock + long_args)
        sim_rt, ap_rt = fly(tmp, "realtime", ["--policy", str(policy)],
                            ["--no-lockstep", "--duration", f"{args.realtime_s:g}"])
        start_policy = start_time(["--policy", str(policy)])
        start_lqr = start_time(["--controller", "lqr"])
        start_bare = bare_python_start()

    ratio = sim_rr["speedup"] / sim_pol["speedup"] if sim_pol["speedup"] else 0.0
    ratio_med = med_rr / med_pol if med_pol else 0.0
    res = {
        "lockstep_speedup_policy": sim_pol["speedup"],
        "lockstep_speedup_policy_rerun": sim_rr["speedup"],
        "rerun_speed_ratio": ratio,
        "rerun_speed_ratio_median": ratio_med,
        "rerun_decision_latency_p99_ms": ap_rr["latency_p99_ms"],
        "rerun_frames_logged": min(rerun_frames),
        "repeats": args.repeats,
        "lockstep_speedup_lqr": sim_lqr["speedup"],
        "lockstep_speedup_longitudinal_lqr": sim_long["speedup"],
        "decision_latency_longitudinal_lqr_p99_ms": ap_long["latency_p99_ms"],
        "decision_latency_p50_ms": ap_pol["latency_p50_ms"],
        "decision_latency_p99_ms": ap_pol["latency_p99_ms"],
        "decision_latency_lqr_p50_ms": ap_lqr["latency_p50_ms"],
        "decision_latency_lqr_p99_ms": ap_lqr["latency_p99_ms"],
        "realtime_jitter_p50_ms": sim_rt["jitter_p50_ms"],
        "realtime_jitter_p99_ms": sim_rt["jitter_p99_ms"],
        "realtime_missed_frames": sim_rt["missed"],
        "realtime_frames": sim_rt["frames"],
        "garbage_64k_cost_ms": max(garbage["gcs"][0], garbage["sim"][0]),
        "garbage_64k_cost_gcs_p99_ms": garbage["gcs"][0], "garbage_64k_cost_sim_p99_ms": garbage["sim"][0],
        "garbage_64k_cost_max_ms": max(garbage["gcs"][1], garbage["sim"][1]),
        "garbage_64k_cost_pymavlink_p99_ms": garbage["pymavlink"][0],
        "bad_signature_cost_ms": max(badsig["gcs"]["bad_signature"][0], badsig["sim"]["bad_signature"][0]),
        "autopilot_start_s": start_policy, "autopilot_start_lqr_s": start_lqr,
        "python_start_s": start_bare,
        "policy": policy_note,
        "cpus": os.cpu_count(),
    }
    print(f"bench_link: {policy_note}; {os.cpu_count()} CPUs")
    rows = [
        ("lockstep speed [x real time]", sim_pol["speedup"], sim_lqr["speedup"], ">= 200 (policy)"),
        ("decision latency p50 [ms]", ap_pol["latency_p50_ms"], ap_lqr["latency_p50_ms"], ""),
        ("decision latency p99 [ms]", ap_pol["latency_p99_ms"], ap_lqr["latency_p99_ms"], "<= 1"),
        ("decision latency max [ms]", ap_pol["latency_max_ms"], ap_lqr["latency_max_ms"], ""),
        ("autopilot start to first HEARTBEAT [s]", start_policy, start_lqr, "<= 1.5 (policy)"),
        ("frames", sim_pol["frames"], sim_lqr["frames"], ""),
    ]
    print(render(["", "policy", "lqr", "ratio", "target"],
                 [(name, f"{a:.3f}", f"{b:.3f}", f"{a / b:.2f}" if isinstance(a, float) and b else "", target)
                  for name, a, b, target in rows], align=["left", "right", "right", "right", "left"]))
    print(f"(a bare `python -c pass` starts in {start_bare:.3f} s)")
    print(render(["lockstep, LQR", "pure pitch", "longitudinal", "ratio", "target"],
                 [("speed [x real time]", f"{sim_lqr['speedup']:.1f}", f"{sim_long['speedup']:.1f}",
                   f"{sim_long['speedup'] / sim_lqr['speedup']:.2f}" if sim_lqr["speedup"] else "", ">= 100 (longitudinal)"),
                  ("decision latency p99 [ms]", f"{ap_lqr['latency_p99_ms']:.3f}", f"{ap_long['latency_p99_ms']:.3f}",
                   "", "")], align=["left", "right", "right", "right", "left"]))
    print(render(["64 KB garbage datagram [ms]", "GCS decoder", "sim decoder", "pymavlink parser", "target"],
                 [("p99", f"{garbage['gcs'][0]:.4f}", f"{garbage['sim'][0]:.4f}", f"{garbage['pymavlink'][0]:.1f}",
                   "<= 2"),
                  ("max", f"{garbage['gcs'][1]:.4f}", f"{garbage['sim'][1]:.4f}", f"{garbage['pymavlink'][1]:.1f}",
                   ""),
                  ("32 wrongly signed frames (with a key), p99", f"{badsig['gcs']['bad_signature'][0]:.4f}",
                   f"{badsig['sim']['bad_signature'][0]:.4f}", "", "<= 2")],
                 align=["left", "right", "right", "right", "left"]))
    print(f"real-time run ({args.realtime_s:g} s, policy): frame jitter p50 {sim_rt['jitter_p50_ms']:.3f} ms, "
          f"p99 {sim_rt['jitter_p99_ms']:.3f} ms, max {sim_rt['jitter_max_ms']:.3f} ms; "
          f"missed frames {sim_rt['missed']}/{sim_rt['frames']}")
    each = ", ".join(f"{r[0]['speedup']:.0f}" for r in logged)
    base = ", ".join(f"{r[0]['speedup']:.0f}" for r in plain)
    print(f"rerun logging (--rerun-save on both processes, policy, {args.repeats} interleaved pairs): "
          f"lockstep {sim_rr['speedup']:.1f}x vs {sim_pol['speedup']:.1f}x without, best runs "
          f"(all: {each} vs {base}); ratio {ratio:.2f} (target >= 0.70; medians: "
          f"{ratio_med:.2f}); decision latency p99 "
          f"{ap_rr['latency_p99_ms']:.3f} ms; {min(rerun_frames)}/{sim_rr['frames']} frames in the "
          f"recordings")
    if args.json:
        print(json.dumps(res))
    return 0


def _hostile_only(args) -> int:
    import bench_link_hostile as hostile

    bad = hostile.bad_signature_cost(garbage_datagrams())
    with tempfile.TemporaryDirectory(prefix="bench_link_") as td:
        peers = hostile.hostile_peers(Path(td))
    rows1, rows2 = hostile.render_rows(bad, peers)
    print(render(["decoder with a key, per datagram [ms]", "GCS decoder", "sim decoder"], rows1,
                 align=["left", "right", "right"]))
    print(render(["autopilot on --gcs udpin:", "real GCS (heartbeats)", "forged source / flood"], rows2,
                 align=["left", "right", "right"]))
    if args.json:
        print(json.dumps({"bad_signature": bad, "hostile_peers": peers}))
    return 0


def _best_run(runs: list[tuple[dict, dict]]) -> tuple[dict, dict]:
    """The run with the highest lockstep speed (the least disturbed by other load)."""
    return max(runs, key=lambda r: r[0]["speedup"])


def _median_run(runs: list[tuple[dict, dict]]) -> tuple[dict, dict]:
    """The run with the median lockstep speed (the lower middle one for an even count)."""
    speeds = [r[0]["speedup"] for r in runs]
    med = statistics.median_low(speeds)
    return runs[speeds.index(med)]


def _frames_logged(sim_rrd: Path, ap_rrd: Path) -> int:
    """Frames present in both processes' recordings (read back with rerun's reader)."""
    from rlpilot import viz

    sim = viz.read_recording(sim_rrd)
    ap = viz.read_recording(ap_rrd)
    return min(len(sim[viz.SIM_THETA][0]), len(ap[viz.AP_THETA_GOAL][0]))


if __name__ == "__main__":
    sys.exit(main())
