"""evaluate/batch.py: every case of a scenario flown at once gives the runner's flights."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rlpilot.autopilot.policy_file import PolicyController, load_policy, shipped_policy
from rlpilot.models.pitch.batch import batchable, run_scenario_batch, simulate_batch
from rlpilot.evaluate import run_scenario, simulate, summarise
from rlpilot.models.pitch import bar as quality
from rlpilot.models.pitch.scenarios import Case, Scenario, get_scenario
from rlpilot.sim.actuator import with_servo
from rlpilot.sim.aircraft import default_config

FIGS = ("settling_time_s", "overshoot_pct", "sse_deg", "elevator_tv_deg_s", "rise_time_s")


def _close(a, b, rel=1e-5):
    """Equal to float32 rounding (the weights' products sum in another order in a batch):
    relative 1e-5, or 1e-6 absolute for the near-zero ones (an overshoot of 0.002 %)."""
    if a is None or b is None:
        return a is b
    return math.isclose(a, b, rel_tol=rel, abs_tol=1e-6) or (math.isinf(a) and math.isinf(b))


@pytest.mark.parametrize("name", ["ddpg.safetensors"])
def test_batch_flies_every_nominal_case_as_the_runner(name):
    """Frame by frame to 1e-7 rad, every figure to rounding, the same bar decision."""
    atol = 1e-7
    pol = load_policy(shipped_policy(name))
    cfg = with_servo(default_config(), pol.meta.get("task", {}).get("servo", "real"))
    sc = get_scenario("nominal")
    ref = [simulate(PolicyController(pol), c, cfg, sc.duration_s) for c in sc.cases]
    got = simulate_batch(pol, sc.cases, cfg, sc.duration_s)
    assert len(got) == len(ref) == len(sc.cases)
    for c, r, g in zip(sc.cases, ref, got):
        assert np.allclose(g.theta_rad, r.theta_rad, rtol=0, atol=atol), c
        assert np.allclose(g.elevator_rad, r.elevator_rad, rtol=0, atol=10 * atol), c
        assert np.allclose(g.command_rad, r.command_rad, rtol=0, atol=10 * atol), c
        assert g.theta_goal_rad == r.theta_goal_rad
    a = summarise(run_scenario(PolicyController(pol), sc, cfg, keep_traces=False))
    b = summarise(run_scenario_batch(pol, sc, cfg))
    for f in FIGS:
        assert _close(a["worst"][f], b["worst"][f]), f
    assert quality.check(a)["ok"] == quality.check(b)["ok"]
    for ra, rb in zip(a["per_goal"], b["per_goal"]):
        assert all(_close(ra[f], rb[f]) for f in FIGS), (ra, rb)


def test_batch_flies_perturbed_plants_and_lags_as_the_runner():
    """Per-case aero scales and servo lags (the perturbed scenario, which has no gusts or
    noise) reach each aircraft of the batch."""
    pol = load_policy(shipped_policy("ddpg.safetensors"))
    sc = get_scenario("perturbed")
    assert all(batchable(c) for c in sc.cases)
    cases = sc.cases[:12]
    ref = [simulate(PolicyController(pol), c, default_config(), sc.duration_s) for c in cases]
    got = simulate_batch(pol, cases, default_config(), sc.duration_s)
    for c, r, g in zip(cases, ref, got):
        assert np.allclose(g.theta_rad, r.theta_rad, rtol=0, atol=1e-7), c
    # and the cases differ from each other (a batch that ignored them would fly one plant)
    assert len({round(float(g.theta_rad[60]), 6) for g in got}) > 6


def test_batch_refuses_gusts_and_noise_saying_which_case():
    pol = load_policy(shipped_policy("ddpg.safetensors"))
    sc = get_scenario("gusty")
    assert not any(batchable(c) for c in sc.cases)
    with pytest.raises(ValueError, match="expected cases without gusts or sensor noise, got gust0"):
        simulate_batch(pol, sc.cases)


def test_training_flies_a_chattering_policy_through_the_runner(monkeypatch):
    """The thesis' policy (a deflection action, bang-bang) grows a float32 rounding into
    another flight (0.05 rad apart within 6 s), so training's evaluation flies it, and any
    policy with that action, through the runner; a rate-action policy goes through the batch."""
    import rlpilot.models.pitch.batch as batch_mod
    from rlpilot.rl import train as train_mod

    seed = load_policy(shipped_policy("ddpg_seed.safetensors"))
    sc = get_scenario("nominal")
    cfg = with_servo(default_config(), seed.meta["task"].get("servo", "real"))
    far = max(float(np.abs(g.theta_rad - simulate(PolicyController(seed), c, cfg, sc.duration_s).theta_rad).max())
              for c, g in zip(sc.cases, simulate_batch(seed, sc.cases, cfg, sc.duration_s)))
    assert far > 1e-3  # why the runner flies it

    calls = []
    real = batch_mod.run_scenario_batch_many
    monkeypatch.setattr(batch_mod, "run_scenario_batch_many", lambda *a, **k: calls.append(1) or real(*a, **k))

    class Model:  # what evaluate_model reads of an SB3 model: its actor, flown as a policy file
        actor = object()

    for name, batched in (("ddpg_seed.safetensors", False), ("ddpg.safetensors", True)):
        pol = load_policy(shipped_policy(name))
        monkeypatch.setattr("rlpilot.rl.export.to_policy", lambda model, meta, which, pol=pol: pol)
        calls.clear()
        res = train_mod.evaluate_model(Model(), pol.meta, off_nominal=None)
        assert bool(calls) is batched, name
        ref = summarise(run_scenario(PolicyController(pol), "nominal", with_servo(
            default_config(), pol.meta["task"].get("servo", "real")), keep_traces=False))
        assert _close(res["summary"]["worst"]["sse_deg"], ref["worst"]["sse_deg"]), name


def test_several_weights_in_one_batch_fly_as_each_alone():
    """simulate_batch_many: each policy's flights are the ones it flies alone, bit for bit;
    policies that observe or act differently are refused."""
    from rlpilot.models.pitch.batch import run_scenario_batch_many, simulate_batch_many

    pol = load_policy(shipped_policy("ddpg.safetensors"))
    rng = np.random.default_rng(3)
    other = dataclasses.replace(pol, weights=[(w + rng.normal(0, 0.05, w.shape).astype(w.dtype), b)
                                              for w, b in pol.weights])
    sc = get_scenario("nominal")
    cases = sc.cases[:9]
    both = simulate_batch_many([pol, other], cases, None, 3.0)
    for p, flown in zip((pol, other), both):
        alone = simulate_batch(p, cases, None, 3.0)
        assert len(flown) == len(alone) == len(cases)
        for g, r in zip(flown, alone):
            assert np.array_equal(g.theta_rad, r.theta_rad) and np.array_equal(g.command_rad, r.command_rad)
    # the two policies fly differently (the rows are not shared)
    assert not np.array_equal(both[0][3].theta_rad, both[1][3].theta_rad)
    res = run_scenario_batch_many([pol, other], sc)
    assert [summarise(r)["worst"] for r in res] == [summarise(run_scenario_batch(p, sc))["worst"] for p in (pol, other)]
    deflection = dataclasses.replace(pol, meta=dict(pol.meta, action=dict(pol.meta["action"], mode="deflection")))
    with pytest.raises(ValueError, match="expected policies with one observation, action and limits"):
        simulate_batch_many([pol, deflection], cases)
    with pytest.raises(ValueError, match="at least one policy"):
        simulate_batch_many([], cases)
