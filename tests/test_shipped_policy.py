"""The shipped policies fly, deterministically, to the quality bar (rlpilot/models/pitch/bar.py:
settling ≤ 1.5 s, overshoot ≤ 5 %, steady-state error ≤ 0.05°, …, on the nominal scenario;
settling and SSE per case off-nominal), loaded from the package as an installed autopilot
finds them."""

import pytest

from rlpilot.autopilot.policy_file import PolicyController, load_policy, shipped_policy
from rlpilot.evaluate import run_scenario, summarise
from rlpilot.models.pitch import bar as quality

DDPG = shipped_policy("ddpg.safetensors")
SEED = shipped_policy("ddpg_seed.safetensors")
#: What the README reports for the shipped ddpg.safetensors: settling misses of the off-nominal bar
#: per scenario, and its worst SSE in moderate turbulence (the LQR's is 0.40°).
OFF_NOMINAL_MISSES = {"perturbed": 0, "gusty": 0}
TURBULENT_SSE_DEG = 0.101  # measured 0.1000 (the LQR: 0.40)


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
    # every goal of the seed's list and the whole ±10° envelope is part of the scenario, from
    # level flight and between two goals (the largest step the autopilot can be asked for)
    steps = {(r["from_deg"], r["goal_deg"]) for r in s["per_goal"]}
    assert {(0.0, g) for g in (-10.0, -9.0, -8.0, -5.0, 0.0, 4.0, 5.0, 8.0, 9.0, 10.0)} <= steps
    assert {(-10.0, 10.0), (10.0, -10.0), (10.0, 0.0), (-10.0, 0.0), (9.0, 10.0)} <= steps


def test_shipped_ddpg_flies_goals_and_steps_the_scenario_does_not_list():
    """Between the listed cases: a +-10 deg policy, not a lookup of the scenario's goals."""
    from rlpilot.models.pitch.scenarios import Case, Scenario

    cases = tuple(Case(g, label=f"from {t0:g}", theta0_deg=t0)
                  for t0, g in ((0.0, 9.5), (0.0, -9.5), (-7.0, 6.0), (6.5, -9.0), (3.0, 9.75), (-2.0, -6.25)))
    s = summarise(run_scenario(PolicyController(load_policy(DDPG)), Scenario("between", "x", cases),
                               keep_traces=False))
    c = quality.check(s)
    for k in ("settling_time_s", "overshoot_pct", "sse_deg"):
        assert c[k]["ok"], (k, c[k], s["worst_case"].get(k))


@pytest.mark.parametrize("scenario", ["perturbed", "gusty"])
def test_shipped_ddpg_meets_the_off_nominal_bar(scenario):
    pol = load_policy(DDPG)
    results = run_scenario(PolicyController(pol), scenario, keep_traces=True)
    for r in results:
        assert max(abs(r.trace.theta_rad)) < 0.1745, f"left the ±10° envelope: {r.case.label}"
    assert max(r.metrics.sse_deg for r in results) <= 0.15
    missing = [(r.case.label, r.goal_deg, r.metrics.settling_time_s) for r in results
               if not (r.metrics.settling_time_s is not None and r.metrics.settling_time_s <= 1.5)]
    assert quality.off_nominal_failures(results) == len(missing) <= OFF_NOMINAL_MISSES[scenario], missing
    assert quality.describe(results, scenario)["ok"] is (not missing)


def test_shipped_ddpg_in_moderate_turbulence_stays_in_the_envelope_and_rejects_gusts():
    """No bar applies in moderate turbulence (docs/evaluation.md); what the README reports."""
    results = run_scenario(PolicyController(load_policy(DDPG)), "turbulent", keep_traces=True)
    assert all(max(abs(r.trace.theta_rad)) < 0.1745 for r in results)
    assert max(r.metrics.sse_deg for r in results) <= TURBULENT_SSE_DEG


def test_shipped_seed_policy_is_the_thesis_agent():
    pol = load_policy(SEED)
    assert pol.meta["algo"] == "ddpg" and pol.meta["preset"] == "seed"
    assert pol.meta["observation"]["layout"] == "seed" and pol.meta["action"]["mode"] == "deflection"
    assert [w.shape[0] for w, _ in pol.weights] == [300, 300, 1]
