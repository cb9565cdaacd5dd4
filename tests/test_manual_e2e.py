"""MANUAL over MAVLink, both models: a ground station holds full stick (RC channel 2 at
1100 µs, nose up; then 1900 µs, nose down) while the real sitl flies; the simulator's
own trace shows θ within the envelope + 0.5° and α below the stall, and the stick's
command flying again once it points away from the limit."""

from __future__ import annotations

import time

import numpy as np
import pytest

from rlpilot.link.trace import read_trace
from rlpilot.sim.aircraft import default_config
from tests.support import finish, sitl, start_autopilot, statustext, wait_for

LONG = ("--model", "longitudinal")


def _hold(gs, pwm: int, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        gs.send(gs.enc.rc_channels_override([0, pwm]))
        gs.poll(0.05)


@pytest.mark.parametrize("model", ["pitch", pytest.param("longitudinal", marks=pytest.mark.slow)])  # 17 s each
def test_full_stick_in_manual_over_mavlink_stays_in_the_envelope(procs, gs, tmp_path, model):
    extra = LONG if model == "longitudinal" else ()
    ap, port = start_autopilot(procs, gs, "--controller", "lqr", "--trace", str(tmp_path / "ap.npz"), *extra)
    s = sitl(procs, "sitl", port, "--speedup", "2", "--duration", "30", *extra, tmp=tmp_path)
    wait_for(gs, lambda m: type(m).__name__ == "Attitude" and m.time_boot_ms >= 500, 20, "sim time 0.5 s")
    gs.send(gs.enc.set_mode(0))
    statustext(gs, "mode MANUAL")
    _hold(gs, 1100, 5.0)     # full nose up: 10 s of sim time at 2x
    _hold(gs, 1900, 5.0)     # full nose down
    _hold(gs, 1550, 2.0)     # a little nose down (+1.9°): flown as it is, away from the limit
    assert finish(s, 60) == 0
    assert procs.stop(ap) == 0
    tr, at = read_trace(tmp_path / "sitl.npz"), read_trace(tmp_path / "ap.npz")
    theta = np.degrees(tr["theta_rad"])
    assert theta.max() <= 10.5 and theta.min() >= -10.5, (theta.min(), theta.max())
    assert theta.max() > 9.5 and theta.min() < -9.5          # the stick did take it to both edges
    if model == "longitudinal":
        assert np.abs(np.degrees(tr["alpha_rad"])).max() < default_config().envelope.alpha_max_deg
    manual = at["mode"] == 0
    cmd = np.degrees(at["elevator_cmd_rad"])[manual]
    assert np.any(np.abs(cmd - 50 / 400 * 15) < 0.02)        # 1550 µs flown as the pilot's elevator
