"""The shipped longitudinal policy (``ddpg_longitudinal.safetensors``, package data) flies the
longitudinal policy bar on the nominal scenario (rlpilot/models/longitudinal/bar.py, check),
off-nominal what the README reports for it, and the demo's schedules within the demo's
bars, deterministically."""

import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import pytest

from rlpilot.autopilot.policy_file import LongPolicyController, load_long_policy
from rlpilot.autopilot.policy_file import LONG_POLICY_NAME, shipped_long_policy, shipped_policy
from rlpilot.models.longitudinal.bar import beyond_holdable, check, envelope_exits, off_nominal_failures
from support import run_long

ROOT = Path(__file__).resolve().parent.parent
POLICY = shipped_policy(LONG_POLICY_NAME)


def _ctl():
    return LongPolicyController(load_long_policy(POLICY))


#: The step of the shipped checkpoint, and the cases outside the off-nominal bar that the
#: README reports for it (per scenario; the LQR misses 12 of 20 and 5 of 5).
SHIPPED_STEP = 410_000
OFF_NOMINAL_MISSES = {"perturbed": [], "gusty": []}


def test_the_shipped_longitudinal_policy_is_a_default_preset_ddpg_trained_by_the_cli():
    from rlpilot.rl.task_options import task_of

    pol = load_long_policy(POLICY)
    assert shipped_long_policy() == POLICY
    assert pol.meta["model"] == "longitudinal" and pol.meta["algo"] == "ddpg" and pol.meta["preset"] == "default"
    assert pol.meta["command"].startswith("rlpilot train --model longitudinal --algo ddpg --seed 5 ")
    assert pol.meta["observation"]["layout"] == "long_est" and pol.meta["observation"]["dist_tau_s"] == 0.08
    assert pol.meta["timesteps"] == SHIPPED_STEP and pol.meta["bar_met_at"]["timesteps"] == 380_000
    # trained on exactly today's default task (the preset `rlpilot train --model longitudinal` uses)
    task = json.loads(json.dumps(dataclasses.asdict(task_of("longitudinal", "train", {}))))
    assert pol.meta["task"] == task
    assert pol.meta["task_hash"] == hashlib.sha256(json.dumps(task, sort_keys=True).encode()).hexdigest()[:16]


def test_the_shipped_longitudinal_policy_meets_the_nominal_bar():
    c = check(run_long(_ctl(), "nominal", keep_traces=False))
    assert c["ok"], c["text"]


def test_the_shipped_longitudinal_policy_off_nominal_is_what_the_readme_reports_and_beats_the_lqr():
    """The cases outside the off-nominal bar are exactly those the README names (the airspeed
    SSE of the one pitch step beyond its plant's holdable pitch reported, not barred), none
    leaves the envelope, and the LQR misses more."""
    for scenario, misses in OFF_NOMINAL_MISSES.items():
        res = run_long(_ctl(), scenario, keep_traces=True)
        assert envelope_exits(res) == 0, scenario
        assert [r.case.label for r in res if off_nominal_failures([r]) == 1] == misses, scenario
        assert [c for c, _ in beyond_holdable(res)] == (["pitch +4 (heavy-weak)"] if scenario == "perturbed" else [])
        lqr = run_long("lqr", scenario, keep_traces=False)
        assert off_nominal_failures(lqr) == {"perturbed": 12, "gusty": 5}[scenario]


def test_the_shipped_longitudinal_policy_flies_the_demo_schedules_within_the_demos_bars():
    """The default demo schedule and the e2e test's (tools/pick_candidates.py, simulated as the demo
    flies it, judged by the demo's own tables); over MAVLink: tests/test_longitudinal_link_e2e.py."""
    sys.path.insert(0, str(ROOT / "tools"))
    from pick_candidates import DEMO_SCHEDULES, judge_demo

    for name in DEMO_SCHEDULES:
        d = judge_demo(_ctl(), name)
        assert d["pitch_ok"] and d["speed_ok"], (name, d)


#: The other training runs that met the nominal bar (docs/seeds/, docs/training.md "Runs"):
#: file -> (seed, the reward the run ended on, the step of the checkpoint)
SEEDS = {"ddpg_longitudinal_v5_s2_395k.safetensors": (2, "train", 395_000),  # shipped until long_est
         "ddpg_longitudinal_v5_s0_645k.safetensors": (0, "train", 645_000),
         "ddpg_longitudinal_v5_s3_380k.safetensors": (3, "train", 380_000),
         "ddpg_longitudinal_v7_s0_645k.safetensors": (0, "train_v7", 645_000),
         # the estimated-trim observation (long_rel) from scratch, seed 2: a fourth file at the bar
         "ddpg_longitudinal_rel_s2_700k.safetensors": (2, "train", 700_000),
         # both trims estimated (long_est): seed 2 from scratch, and seed 3's long_rel run
         # resumed on long_est from 445k (docs/training.md, "long_est trained")
         "ddpg_longitudinal_est_s2_670k.safetensors": (2, "train", 670_000),
         "ddpg_longitudinal_est_s3_660k.safetensors": (3, "train", 660_000),
         # long_est as the preset: seed 1 from scratch (its first at the bar), and seed 2's
         # run resumed past 765k (every off-nominal case; misses one demo schedule's pitch SSE)
         "ddpg_longitudinal_est_s1_375k.safetensors": (1, "train", 375_000),
         "ddpg_longitudinal_est_s2_815k.safetensors": (2, "train", 815_000),
         # seed 0's 945k (shipped until seed 5's 410k), and seeds 4 and 5 at their first
         # checkpoint at the bar (450k, 380k)
         "ddpg_longitudinal_est_s0_945k.safetensors": (0, "train", 945_000),
         "ddpg_longitudinal_est_s4_450k.safetensors": (4, "train", 450_000),
         "ddpg_longitudinal_est_s5_380k.safetensors": (5, "train", 380_000)}


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_the_kept_seed_checkpoints_meet_the_nominal_bar_too(name):
    """The three-seed claims (v5: seeds 2, 0 and 3; long_est: seeds 0, 1, 2, 4 and 5 — the
    shipped file is seed 5's): each kept file is a checkpoint of its run that met the bar, trained with the
    CLI, and meets the nominal bar through the evaluation's code."""
    pol = load_long_policy(ROOT / "docs" / "seeds" / name)
    seed, reward, step = SEEDS[name]
    assert pol.meta["train"]["seed"] == seed and pol.meta["task"]["reward"] == reward
    assert pol.meta["timesteps"] == step and pol.meta["command"].startswith("rlpilot train --model longitudinal")
    c = check(run_long(LongPolicyController(pol), "nominal", keep_traces=False))
    assert c["ok"], c["text"]


def test_the_estimated_trim_file_meets_the_off_nominal_bar_on_every_case():
    """docs/seeds/ddpg_longitudinal_est_s2_700k.safetensors: the long_rel seed-2 network (its weights,
    learned by RL on long_rel) fed long_est (the thrust observer beside the moment one, the
    latter's τ 0.08 s): the nominal bar, and the off-nominal bar on every perturbed and
    gusty case (the airspeed SSE of the one pitch step beyond its plant's holdable pitch
    reported, not barred), where the LQR misses 12 and 5."""
    rel = load_long_policy(ROOT / "docs" / "seeds" / "ddpg_longitudinal_rel_s2_700k.safetensors")
    pol = load_long_policy(ROOT / "docs" / "seeds" / "ddpg_longitudinal_est_s2_700k.safetensors")
    assert pol.meta["relayout"] == {"from_sha256": rel.sha256, "from_layout": "long_rel"}
    assert pol.meta["observation"]["layout"] == "long_est" and pol.meta["observation"]["dist_tau_s"] == 0.08
    c = check(run_long(LongPolicyController(pol), "nominal", keep_traces=False))
    assert c["ok"], c["text"]
    res = {s: run_long(LongPolicyController(pol), s, keep_traces=True) for s in ("perturbed", "gusty")}
    for scenario, r in res.items():
        assert envelope_exits(r) == 0 and off_nominal_failures(r) == 0, scenario
    assert [c for c, _ in beyond_holdable(res["perturbed"])] == ["pitch +4 (heavy-weak)"]
    assert beyond_holdable(res["gusty"]) == []
