"""Screenshot a recording in a headless Rerun viewer (for the README / docs).

    python tools/viz_screenshot.py demo.rrd docs/viz.png [--size 1600x1000]
    python tools/viz_screenshot.py demo_6dof.rrd docs/img/rerun_6dof.png --time-s 31 --check-3d

``--time-s T`` pauses the time cursor at T simulated seconds (the 3-D view shows the
aircraft, its ghost and the path flown up to T); ``--check-3d`` first checks that the
recording holds the 3-D entities (the body, the ghost and the path: exit 1 naming what is
missing), so a screenshot of an empty view is never taken.

Needs a Vulkan adapter: a GPU, or Mesa's software rasterizer (Debian/Ubuntu:
``apt-get install mesa-vulkan-drivers``). The viewer runs with ``--headless`` (no window, no
X server) on a free port and is killed, with its process group, at the end.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rlpilot import viz  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd")
    ap.add_argument("png")
    ap.add_argument("--size", default="1600x1000", help="window size in points, WxH")
    ap.add_argument("--settle-s", type=float, default=5.0, help="wait before the shot")
    ap.add_argument("--time-s", type=float, default=None, metavar="T",
                    help="pause the time cursor at T simulated seconds (default: where playback is)")
    ap.add_argument("--check-3d", action="store_true",
                    help="exit 1 unless the recording holds the 6-DOF 3-D entities")
    args = ap.parse_args(argv)
    if args.check_3d:
        missing = missing_3d(args.rrd)
        if missing:
            print(f"error: {args.rrd} has no {', '.join(missing)} (no 6-DOF 3-D view to show)", file=sys.stderr)
            return 1

    from rerun.experimental import ViewerClient

    from rlpilot.viz.viewer import port_open

    exe = viz.rerun_executable()
    if exe is None:
        print("error: the rerun viewer executable was not found", file=sys.stderr)
        return 1
    port = _free_port()
    log = tempfile.TemporaryFile()
    proc = subprocess.Popen(
        [exe, "--headless", "--port", str(port), "--hide-welcome-screen", "--window-size",
         args.size], env=dict(os.environ, RERUN_APP_ONLY="true"), stdin=subprocess.DEVNULL,
        stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        t0 = time.monotonic()
        while not port_open(port) and proc.poll() is None and time.monotonic() - t0 < 30:
            time.sleep(0.1)
        time.sleep(2.0)
        if proc.poll() is not None:
            log.seek(0)
            tail = [ln for ln in log.read().decode(errors="replace").splitlines() if ln.strip()]
            print(f"error: the headless viewer exited ({proc.returncode}): "
                  f"{' | '.join(tail[-3:])}", file=sys.stderr)
            return 1
        client = ViewerClient(f"rerun+http://127.0.0.1:{port}/proxy")
        client.open(str(Path(args.rrd).resolve()))
        if args.time_s is not None:
            time.sleep(1.0)
            client.set_time(viz.TIMELINE, duration=float(args.time_s), play_state="paused")
        time.sleep(args.settle_s)
        client.save_screenshot(str(Path(args.png).resolve()))
        print(f"wrote {args.png}")
        return 0
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=10)


def missing_3d(rrd: str) -> list[str]:
    """The 3-D entities (body pose and shape, ghost pose and shape, path) ``rrd`` lacks."""
    from rlpilot.viz import attitude3d as a3
    from rlpilot.viz.reader import read_entity

    want = [(a3.AIRCRAFT, "Transform3D:translation"), (a3.BODY, "Transform3D:quaternion"),
            (a3.BODY, "Boxes3D:half_sizes"), (a3.GHOST, "Transform3D:quaternion"),
            (a3.GHOST, "Boxes3D:half_sizes"), (a3.PATH, "LineStrips3D:strips")]
    return [f"{e} {c}" for e, c in want if c not in read_entity(rrd, e)]


if __name__ == "__main__":
    raise SystemExit(main())
