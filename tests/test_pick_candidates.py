"""tools/pick_candidates.py: every bar for longitudinal policy files, the demo's schedule flown as
the demo flies and judges it; bad arguments are one-line errors."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TOOL = ROOT / "tools" / "pick_candidates.py"
SEEDS = ROOT / "docs" / "seeds"
sys.path.insert(0, str(ROOT / "tools"))


def run(*args):
    return subprocess.run([sys.executable, str(TOOL), *map(str, args)], capture_output=True, text=True)


def test_the_demo_case_is_the_demos_default_schedule():
    from pick_candidates import demo_case, demo_flight

    c = demo_case()
    assert c.segments == ((0.0, 50.0), (3.0, 50.0), (0.0, 50.0), (0.0, 45.0), (2.0, 50.0)) and c.segment_s == 12.0
    f = demo_flight("lqr")
    n = len(f.t_s)
    assert n == 5 * 600 and all(len(a) == n for a in (f.theta_rad, f.theta_goal_rad, f.airspeed_m_s,
                                                       f.airspeed_goal_m_s, f.elevator_cmd_rad))
    assert np.isclose(np.degrees(f.theta_goal_rad[700]), 3.0) and f.airspeed_goal_m_s[2000] == 45.0
    # the other one: the e2e test's, both speed changes with a pitch change
    c = demo_case("combined")
    assert c.segments == ((0.0, 50.0), (3.0, 50.0), (0.0, 45.0), (2.0, 50.0)) and c.segment_s == 10.0
    assert len(demo_flight("lqr", "combined").t_s) == 4 * 500
    assert demo_case("climb").segments == ((0.0, 50.0), (2.0, 50.0), (2.0, 54.0))


def test_the_simulated_demo_tells_the_seed_files_apart_as_the_flown_demo_did():
    # over MAVLink (docs/training.md, "Both trims estimated"): s2 670k misses the combined
    # step's airspeed bar by 0.08 m/s, s3 660k meets both bars
    from pick_candidates import judge_demo

    from rlpilot.autopilot.policy_file import LongPolicyController, load_long_policy

    s2 = judge_demo(LongPolicyController(load_long_policy(SEEDS / "ddpg_longitudinal_est_s2_670k.safetensors")))
    s3 = judge_demo(LongPolicyController(load_long_policy(SEEDS / "ddpg_longitudinal_est_s3_660k.safetensors")))
    assert s2["pitch_ok"] and not s2["speed_ok"] and 0.2 < s2["last_speed_err_m_s"] < 0.35
    assert s3["pitch_ok"] and s3["speed_ok"] and s3["last_speed_err_m_s"] < 0.2


def test_one_file_is_judged_on_every_bar(tmp_path):
    r = run(SEEDS / "ddpg_longitudinal_est_s3_660k.safetensors", "--json")
    assert r.returncode == 1, r.stderr  # no file given meets every bar
    (out,) = json.loads(r.stdout)
    assert out["timesteps"] == 660000 and out["nominal_ok"] and out["demo"]["default"]["speed_ok"]
    assert set(out["demo"]) == {"default", "combined", "climb"}
    assert out["perturbed"] == {"within": 19, "cases": 20, "exits": 0} and out["gusty"]["within"] == 4
    assert out["all"] is False


def test_bad_paths_are_one_line_errors(tmp_path):
    r = run(tmp_path / "nope.safetensors")
    assert r.returncode != 0 and "expected a policy file or a directory" in r.stderr and "nope.safetensors" in r.stderr
    r = run(tmp_path)
    assert r.returncode != 0 and "expected at least one .safetensors file" in r.stderr
    r = run(SEEDS / "ddpg_longitudinal_est_s3_660k.safetensors", "--jobs", "0")
    assert r.returncode != 0 and "expected --jobs >= 1, got 0" in r.stderr
