"""The shipped policies fly, deterministically, to the quality bar of issue 3."""

from pathlib import Path

import pytest

from rlpilot.autopilot.policy_file import PolicyController, load_policy
from rlpilot.evaluate.runner import run_scenario, summarise
from rlpilot.rl import quality

ROOT = Path(__file__).resolve().parent.parent
DDPG = ROOT / "policies" / "ddpg.pt"
SEED = ROOT / "policies" / "ddpg_seed.pt"


def test_shipped_ddpg_is_a_default_preset_ddpg_policy():
    pol = load_policy(DDPG)
    assert pol.meta["algo"] == "ddpg" and pol.meta["preset"] == "default"
    assert pol.meta["command"].startswith("rlpilot train")


def test_shipped_ddpg_meets_the_nominal_quality_bar():
    pol = load_policy(DDPG)
    s = summarise(run_scenario(PolicyController(pol), "nominal", keep_traces=False))
    c = quality.check(s)
    failing = {k: v for k, v in c.items() if isinstance(v, dict) and not v["ok"]}
    assert c["ok"], f"nominal bar not met: {failing}"
    # every goal of the seed's list, and +-8 deg, is part of the scenario
    goals = {r["goal_deg"] for r in s["per_goal"]}
    assert {-8.0, -5.0, 0.0, 4.0, 5.0, 8.0} <= goals


@pytest.mark.parametrize("scenario", ["perturbed", "gusty"])
def test_shipped_ddpg_stays_in_the_envelope_off_nominal(scenario):
    pol = load_policy(DDPG)
    results = run_scenario(PolicyController(pol), scenario, keep_traces=True)
    for r in results:
        assert max(abs(r.trace.theta_rad)) < 0.1745, f"left the ±10° envelope: {r.case.label}"
    if scenario == "perturbed":  # the robustness the README reports: SSE everywhere, 71 of 76
        assert max(r.metrics.sse_deg for r in results) <= 0.15
        missing = [(r.case.label, r.goal_deg) for r in results
                   if not (r.metrics.settling_time_s is not None and r.metrics.settling_time_s <= 1.5)]
        assert quality.off_nominal_failures(results) == len(missing) <= 5, missing
        assert {label for label, _ in missing} <= {"soft"}


def test_shipped_seed_policy_is_the_thesis_agent():
    pol = load_policy(SEED)
    assert pol.meta["algo"] == "ddpg" and pol.meta["preset"] == "seed"
    assert pol.meta["observation"]["layout"] == "seed" and pol.meta["action"]["mode"] == "deflection"
    assert [w.shape[0] for w, _ in pol.weights] == [300, 300, 1]
