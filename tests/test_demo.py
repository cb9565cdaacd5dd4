"""``rlpilot demo`` end to end (short schedule), and its pure helpers."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from rlpilot import demo

RL = [sys.executable, "-c", "import sys; from rlpilot.cli import main; sys.exit(main())"]


def test_demo_flies_steps_prints_the_table_and_writes_the_png(tmp_path):
    out = subprocess.run(RL + ["demo", "--controller", "lqr", "--steps", "0,3,-2", "--hold-s", "2.5",
                               "--speedup", "8", "--out", str(tmp_path), "--check"],
                         capture_output=True, text=True, timeout=120, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    assert out.returncode == 0, out.stdout + out.stderr
    text = out.stdout
    assert "set-pitch 3 deg -> ok" in text and "set-pitch -2 deg -> ok" in text
    rows = [line for line in text.splitlines() if "->" in line and ("ok" in line or "MISSED" in line)
            and "set-pitch" not in line]
    assert len(rows) == 2 and all(r.rstrip().endswith("ok") for r in rows), text
    assert "quality bar:" in text and ": met" in text
    png = tmp_path / "demo.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # both processes were stopped and wrote their traces on the way out
    assert "sitl: done:" in (tmp_path / "sitl.log").read_text()
    assert "autopilot: done:" in (tmp_path / "autopilot.log").read_text()


def test_without_the_shipped_policy_the_demo_says_it_flies_lqr(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(demo, "default_policy_path", lambda: tmp_path / "ddpg.safetensors")
    import argparse

    args = argparse.Namespace(controller=None, policy=None)
    fly, what = demo._what_flies(args)
    assert fly == ["--controller", "lqr"] and "lqr" in what
    assert "does not exist yet" in capsys.readouterr().out


def test_merge_and_step_table_on_a_synthetic_flight():
    t = np.arange(300) * 0.02
    goal = np.where(t < 2.0, 0.0, math.radians(3.0))
    theta = np.where(t < 2.0, 0.0, math.radians(3.0) * (1 - np.exp(-(t - 2.0) / 0.2)))
    sim = {"t_s": t, "theta_rad": theta, "q_rad_s": np.gradient(theta, t), "elevator_rad": np.zeros_like(t),
           "elevator_cmd_rad": np.zeros_like(t)}
    ap = {"t_s": t[::-1].copy(), "theta_goal_rad": goal[::-1].copy()}  # any order
    f = demo.merge_traces(sim, ap)
    np.testing.assert_array_equal(f.theta_goal_rad, goal)
    (row,) = demo.step_table(f)
    a, b, t0, m = row
    assert (a, b, t0) == (0.0, pytest.approx(3.0), pytest.approx(2.0))
    assert m.overshoot_pct == pytest.approx(0.0) and m.settling_time_s == pytest.approx(0.2 * math.log(30), abs=0.02)  # band 0.1°
    with pytest.raises(ValueError, match="missing"):
        demo.merge_traces(sim, {"t_s": t[:-5], "theta_goal_rad": goal[:-5]})
