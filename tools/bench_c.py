"""The whole decision step's cost (observer, actor, action scaling, limits), for every
shipped policy: the exported C (``rlpilot export --c``, compiled ``cc -O2``, timed inside
the C driver tools/c_driver.c) beside the Python flight computer with its numpy actor (what
the autopilot flies) and with the ONNX actor (onnxruntime), measured in the same run; then,
where ``arm-none-eabi-gcc`` is installed (Debian's gcc-arm-none-eabi), the C's flash and RAM
on a Cortex-M4.

    python tools/bench_c.py [--decisions N] [--repeats R] [--json]

The decisions are a flight's (the nominal scenario's, recorded once): each backend is handed
the same measurements and previous commands, one decision at a time, one thread (numpy's
BLAS and onnxruntime limited to one). Figures are the best of ``--repeats`` runs, µs per
decision; ``max |Δcmd|`` is the largest difference between the C's command and the numpy
flight computer's (float32 actor) in radians.

Cortex-M4 (``-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -O2``): the object's
``arm-none-eabi-size`` (text, data, bss), the size of ``rlpilot_state``, an upper bound of the
stack (every function's ``-fstack-usage`` frame summed), and the flash and RAM that the
policy adds to a minimal linked image (newlib-nano, ``--gc-sections``): the object plus what
it pulls in, the software double-precision routines (the M4's FPU is single precision) and
newlib's ``tanh``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
DRIVER = ROOT / "tools" / "c_driver.c"
M4 = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-O2", "-std=c99"]
FIRMWARE = """\
#include "rlpilot_policy.h"
volatile double in[6];
volatile double out[2];
rlpilot_state state;
int main(void)
{
    rlpilot_command c0;
    rlpilot_measurement m;
    rlpilot_goal g;
    c0.elevator_rad = in[0];
#if RLPILOT_N_ACTIONS == 2
    c0.throttle = in[1];
#endif
    rlpilot_reset(&state, c0);
    for (;;) {
        rlpilot_command c;
        m.theta_rad = in[0];
        m.q_rad_s = in[1];
        g.theta_rad = in[2];
#if RLPILOT_N_ACTIONS == 2
        m.airspeed_m_s = in[3];
        m.alpha_rad = in[4];
        g.airspeed_m_s = in[5];
#endif
        c = rlpilot_step(&state, &m, &g);
        out[0] = c.elevator_rad;
#if RLPILOT_N_ACTIONS == 2
        out[1] = c.throttle;
#endif
    }
}
"""
BASELINE = ("volatile double in[6];\nvolatile double out[2];\n"
            "int main(void)\n{\n    for (;;)\n        out[0] = in[0];\n}\n")


def flight_calls(policy, n: int) -> list:
    """``n`` decisions of the policy's flight computer in the nominal scenario: (measurement,
    previous), None where a flight starts."""
    from rlpilot.autopilot.policy_file import LongPolicyController, PolicyController

    long = policy.meta.get("model") == "longitudinal"
    inner = LongPolicyController(policy) if long else PolicyController(policy)
    calls: list = []

    class Rec:
        name = inner.name

        def reset(self):
            calls.append(None)
            inner.reset()

        def command(self, m, previous):
            calls.append((m, previous))
            return inner.command(m, previous)

    from rlpilot import models
    from rlpilot.evaluate.runner import simulate

    model = models.get("longitudinal" if long else "pitch")
    scenario = model.evaluation.get_scenario

    def sim(controller, case):
        return simulate(controller, case, model=model)
    rec = Rec()
    while len(calls) - calls.count(None) < n:
        for case in scenario("nominal").cases:
            rec.reset()
            sim(rec, case)
    steps = np.cumsum([c is not None for c in calls])
    return calls[:int(np.searchsorted(steps, n)) + 1]


def driver_frames(calls: list, long: bool) -> np.ndarray:
    """tools/c_driver.c's records: kind (0 reset, 1 step), measurement, goal, previous command."""
    rows = []
    for c in calls:
        if c is None:
            rows.append([0.0] * (9 if long else 5))
        elif long:
            m, (pe, pt) = c
            rows.append([1.0, m.theta_rad, m.q_rad_s, m.airspeed_m_s, m.alpha_rad, m.theta_goal_rad,
                         m.airspeed_goal_m_s, pe, pt])
        else:
            m, prev = c
            rows.append([1.0, m.theta_rad, m.q_rad_s, m.theta_goal_rad, prev])
    return np.array(rows, dtype=np.float64)


def python_us(ctrl, calls: list, repeats: int) -> tuple[float, np.ndarray]:
    best, out = float("inf"), []
    steps = len(calls) - calls.count(None)
    for _ in range(repeats):
        out = []
        t0 = time.perf_counter()
        for c in calls:
            if c is None:
                ctrl.reset()
            else:
                out.append(ctrl.command(*c))
        best = min(best, (time.perf_counter() - t0) / steps)
    return best * 1e6, np.array(out, dtype=np.float64).reshape(steps, -1)


def c_us(cc: str, src: Path, calls: list, long: bool, repeats: int, tmp: Path) -> tuple[float, np.ndarray]:
    exe, fin, fout = tmp / "driver", tmp / "frames.f64", tmp / "commands.f64"
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-I", str(src), "-o", str(exe), str(DRIVER),
                    str(src / "rlpilot_policy.c"), "-lm"], check=True, capture_output=True, text=True)
    driver_frames(calls, long).tofile(fin)
    best = float("inf")
    for _ in range(repeats):
        out = subprocess.run([str(exe), str(fin), str(fout), "20"], check=True, capture_output=True, text=True).stdout
        best = min(best, float(re.match(r"([0-9.]+) us per decision", out).group(1)))
    return best, np.fromfile(fout, dtype=np.float64).reshape(-1, 2 if long else 1)


def _size(path: Path) -> tuple[int, int, int]:
    out = subprocess.run(["arm-none-eabi-size", str(path)], check=True, capture_output=True, text=True).stdout
    text, data, bss = (int(x) for x in out.splitlines()[1].split()[:3])
    return text, data, bss


def cortex_m4(src: Path, tmp: Path) -> dict:
    """The C's flash and RAM on a Cortex-M4 (module docstring), in bytes."""
    gcc = "arm-none-eabi-gcc"
    obj = tmp / "policy.o"
    subprocess.run([gcc, *M4, "-Wall", "-Wextra", "-Werror", "-fstack-usage", "-ffunction-sections",
                    "-fdata-sections", "-c", str(src / "rlpilot_policy.c"), "-o", str(obj)], check=True, cwd=tmp)
    text, data, bss = _size(obj)
    frames = [int(line.split("\t")[1]) for line in (tmp / "policy.su").read_text().splitlines() if line.strip()]
    (tmp / "probe.c").write_text('#include "rlpilot_policy.h"\nrlpilot_state probe;\n')
    subprocess.run([gcc, *M4, "-I", str(src), "-c", str(tmp / "probe.c"), "-o", str(tmp / "probe.o")], check=True)
    state = _size(tmp / "probe.o")[2]
    link = [*M4, "-ffunction-sections", "-fdata-sections", "--specs=nano.specs", "--specs=nosys.specs",
            "-Wl,--gc-sections"]
    (tmp / "fw.c").write_text(FIRMWARE)
    (tmp / "base.c").write_text(BASELINE)
    subprocess.run([gcc, *link, "-I", str(src), "-o", str(tmp / "fw.elf"), str(tmp / "fw.c"), str(obj), "-lm"],
                   check=True, capture_output=True)
    subprocess.run([gcc, *link, "-o", str(tmp / "base.elf"), str(tmp / "base.c")], check=True, capture_output=True)
    fw, base = _size(tmp / "fw.elf"), _size(tmp / "base.elf")
    return {"object_text": text, "object_data": data, "object_bss": bss, "flash_object": text + data,
            "state_bytes": state, "stack_bound": sum(frames),
            "flash_linked": (fw[0] + fw[1]) - (base[0] + base[1]), "ram_linked": (fw[1] + fw[2]) - (base[1] + base[2])}


def _cpu() -> str:
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return "unknown"
    names = re.findall(r"model name\s*:\s*(.+)", info)
    return f"{names[0] if names else 'unknown'}, {len(names)} logical CPUs"


def _version(tool: str) -> str:
    out = subprocess.run([tool, "--version"], capture_output=True, text=True).stdout
    return out.splitlines()[0] if out else tool


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decisions", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print JSON instead of the tables")
    ap.add_argument("--out", type=Path, help="also write the JSON to this file (e.g. docs/c_export.json)")
    a = ap.parse_args(argv)
    from threadpoolctl import threadpool_limits

    from rlpilot.autopilot.c_export import write_c
    from rlpilot.autopilot.onnx_policy import load_onnx_policy, policy_meta_text, save_onnx
    from rlpilot.autopilot.policy_file import (LongPolicyController, PolicyController, load_policy, shipped_policies,
                                               shipped_policy)

    cc = shutil.which("cc")
    if cc is None:
        print("expected a C compiler `cc` on PATH, got none", file=sys.stderr)
        return 2
    m4 = shutil.which("arm-none-eabi-gcc") is not None
    load = [round(x, 2) for x in os.getloadavg()]
    rows = []
    with tempfile.TemporaryDirectory() as d, threadpool_limits(1):
        for name in shipped_policies():
            src = shipped_policy(name)
            pol = load_policy(src)
            long = pol.meta.get("model") == "longitudinal"
            make = LongPolicyController if long else PolicyController
            tmp = Path(d) / Path(name).stem
            cdir = tmp / "c"
            write_c(pol, cdir, name)
            ox = load_onnx_policy(save_onnx(pol, tmp / "actor.onnx", policy_meta_text(src)))
            calls = flight_calls(pol, a.decisions)
            t_np = t_ox = t_c = float("inf")
            for _ in range(2):  # interleaved: no backend gets the warmer machine
                t, ref = python_us(make(pol), calls, a.repeats)
                t_np = min(t_np, t)
                t_ox = min(t_ox, python_us(make(ox), calls, a.repeats)[0])
                t, got = c_us(cc, cdir, calls, long, a.repeats, tmp)
                t_c = min(t_c, t)
            row = {"policy": name, "model": pol.meta.get("model", "pitch"), "layout": pol.meta["observation"]["layout"],
                   "parameters": sum(w.size + b.size for w, b in pol.weights), "numpy_us": round(t_np, 2),
                   "onnxruntime_us": round(t_ox, 2), "c_us": round(t_c, 3),
                   "max_abs_diff_rad": float(np.abs(got[:, 0] - ref[:, 0]).max()),
                   "decisions": len(ref)}
            if m4:
                row["cortex_m4"] = cortex_m4(cdir, tmp)
            rows.append(row)
    result = {"command": "python tools/bench_c.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "cpu": _cpu(), "rows": rows, "cortex_m4_compiler": _version("arm-none-eabi-gcc") if m4 else None,
              "cc": _version(cc), "load_average_1_5_15_min": {"start": load,
                                                               "end": [round(x, 2) for x in os.getloadavg()]}}
    if a.out is not None:
        a.out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    if a.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"{'policy':30s} {'layout':12s} {'params':>7s} {'numpy µs':>9s} {'onnxruntime µs':>15s} {'C -O2 µs':>9s} "
          f"{'max |Δcmd|':>10s}")
    for r in rows:
        print(f"{r['policy']:30s} {r['layout']:12s} {r['parameters']:7d} {r['numpy_us']:9.2f} "
              f"{r['onnxruntime_us']:15.2f} {r['c_us']:9.3f} {r['max_abs_diff_rad']:10.1e}")
    print(f"(the whole decision step; best of {a.repeats} x 2 interleaved runs of {rows[0]['decisions']} decisions, "
          f"one thread; C timed in its driver over 20 passes; {result['cpu']}; load average "
          f"{load[0]} at the start, {result['load_average_1_5_15_min']['end'][0]} at the end)")
    if not m4:
        print("Cortex-M4: arm-none-eabi-gcc is absent (Debian: apt-get install gcc-arm-none-eabi): not measured")
        return 0
    print(f"\nCortex-M4 ({' '.join(M4[:4])} -O2), bytes; double precision is software-emulated there")
    print(f"{'policy':30s} {'text':>8s} {'data':>6s} {'bss':>5s} {'flash obj':>10s} {'flash linked':>13s} "
          f"{'RAM linked':>11s} {'state':>6s} {'stack ≤':>8s}")
    for r in rows:
        m = r["cortex_m4"]
        print(f"{r['policy']:30s} {m['object_text']:8d} {m['object_data']:6d} {m['object_bss']:5d} "
              f"{m['flash_object']:10d} {m['flash_linked']:13d} {m['ram_linked']:11d} {m['state_bytes']:6d} "
              f"{m['stack_bound']:8d}")
    print("(flash obj: text+data of rlpilot_policy.o; linked: what it adds to a minimal newlib-nano image, "
          "soft-double routines and tanh included; RAM: data+bss, the state struct is the caller's)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
