"""The batched longitudinal Monte-Carlo against the runner-flown one (issue 29): the batched
controllers equal the scalar ones to the bit, the batched flight's per-plant figures equal
the runner's (``montecarlo.run_runner``: each plant through ``run_scenario``, then
``plant_figures``) exactly, and the shipped policy meets its distribution bar on a fixed
1,000-plant sample (rlpilot/models/longitudinal/montecarlo.py, mc_fly.py, mc_batch.py,
mc_policy.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlpilot.autopilot.limits import ElevatorLimits, ThrottleLimits
from rlpilot.autopilot.policy_file import shipped_policy
from rlpilot.models.longitudinal import evaluation
from rlpilot.models.longitudinal import montecarlo as mc
from rlpilot.autopilot.limits import LongLimits
from rlpilot.models.longitudinal.mc_batch import FlightComputer, Measurement, limit_rows, limits_tuple
from rlpilot.models.longitudinal.mc_fly import batched
from rlpilot.models.longitudinal.mc_policy import BatchLongPolicy
from rlpilot.sim.aircraft import default_config

CFG = default_config()
POLICY = str(shipped_policy(evaluation.DEMO_POLICY))
LABELS = ["pid", "lqr", "ddpg"]


def _controllers():
    return [evaluation.resolve_controller(s, CFG) for s in ("pid", "lqr", POLICY)]


def _measurements(rng, n: int, frames: int):
    """Random-walk measurements of ``n`` aircraft around level flight, goals changing."""
    th = np.radians(2.0) + 0.0 * rng.standard_normal(n)
    q, v, al = np.zeros(n), np.full(n, 50.0), np.full(n, 0.03)
    for f in range(frames):
        th = th + 0.002 * rng.standard_normal(n)
        q = 0.8 * q + 0.01 * rng.standard_normal(n)
        v = v + 0.1 * rng.standard_normal(n)
        al = al + 0.001 * rng.standard_normal(n)
        tg = np.radians(np.where((f // 50) % 2, 4.0, -3.0) + 0.5 * (np.arange(n) % 3))
        vg = np.where((f // 70) % 2, 55.0, 45.0) + (np.arange(n) % 2)
        yield th, q, v, al, tg, vg


def test_the_batched_controllers_give_the_scalar_commands_to_the_bit():
    """PID, LQR and the shipped policy, 24 aircraft × 300 frames, each behind the flight
    computer: every classical command equal to the bit, the policy's to float32 rounding."""
    n = 24
    el, th_lim = ElevatorLimits.from_config(CFG), ThrottleLimits.from_config(CFG)
    fc = limits_tuple(el, th_lim)
    for ctl in _controllers():
        scalars = [FlightComputer(evaluation.resolve_controller(POLICY if hasattr(ctl, "policy") else ctl.name,
                                                                CFG), LongLimits(el, th_lim)) for _ in range(n)]
        for s in scalars:
            s.reset((0.02, 0.5))
        twin = batched(ctl, n)
        pe, pt = np.full(n, 0.02), np.full(n, 0.5)
        raw_e, raw_t = np.empty(n), np.empty(n)
        last = None
        for th, q, v, al, tg, vg in _measurements(np.random.default_rng(3), n, 300):
            if last is None or not np.array_equal(vg, last):
                twin.segment(tg, vg)
                last = vg
            ref = [s.step(Measurement(*(float(x[i]) for x in (th, q, tg, v, al, vg)))) for i, s in
                   enumerate(scalars)]
            twin.command(th, q, v, al, tg, vg, pe, pt, raw_e, raw_t)
            assert limit_rows(raw_e, raw_t, pe, pt, fc)
            if hasattr(ctl, "policy"):  # the network: numpy's matmul picks its kernel by alignment (float32 rounding)
                assert np.allclose(pe, [r[0] for r in ref], rtol=1e-5, atol=1e-6), ctl.name
                assert np.allclose(pt, [r[1] for r in ref], rtol=1e-5, atol=1e-6), ctl.name
            else:
                assert pe.tolist() == [r[0] for r in ref] and pt.tolist() == [r[1] for r in ref], ctl.name


def test_the_policy_network_without_sgemv_agrees_to_float32_rounding():
    ctl = evaluation.resolve_controller(POLICY, CFG)
    x = np.random.default_rng(0).uniform(-2, 2, (300, 9)).astype(np.float32)
    exact, blas = BatchLongPolicy(ctl, 300), BatchLongPolicy(ctl, 300, exact=False)
    assert exact.net is not None and blas.net is None
    ref = np.stack([ctl.policy.act(r) for r in x])
    # the scalar reference is itself one of numpy's kernels, picked by the operands' alignment
    assert np.allclose(exact.forward(x), ref, rtol=0, atol=1e-6)
    assert np.allclose(blas.forward(x), ref, rtol=0, atol=1e-5)


#: The plants flown both ways (seed 0; plants 1 and 5 are corners): calm and turbulent.
AGREE = {"calm": [0, 1], "turbulent": [4, 5]}


def _same(a, b) -> bool:
    """Equal, floats to 1e-6 relative: the policy's network is float32 through numpy's matmul,
    whose kernel (BLAS or its own loop) depends on the arrays' alignment, so one run's action
    can differ from another's in the last bits (the classical twins agree to the bit)."""
    if isinstance(a, (bool, np.bool_)) or isinstance(b, (bool, np.bool_)):
        return bool(a) == bool(b)
    return a == b or (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9)


def test_the_batched_figures_equal_the_runners_plant_by_plant():
    """8 plants batched; 4 of them (2 calm, 2 turbulent, corners 1 and 5 among them) flown
    again by the runner, 21 cases, pid, lqr and the shipped policy: every per-plant figure,
    its worst segment, every miss and the verdict the same (12 more plants: slow)."""
    ctls = _controllers()
    batch = mc.run(ctls, LABELS, 8, seed=0, cfg=CFG, workers=1)
    assert [d["corner"] for d in batch["plants"]] == [False, True, True, False, False, True, False, False]
    for column, idx in AGREE.items():
        ref = mc.run_runner(ctls, LABELS, 8, seed=0, cfg=CFG, columns=(column,), workers=1, plants=idx)
        for label in LABELS:
            want, got = ref["raw"][column][label], batch["raw"][column][label]
            assert set(want) == set(got) == set(mc.FIGURES) | {f + ":step" for f in mc.FIGURES} | {
                "misses:" + k for k in mc.FIGURE_SET.misses} | {"within_bar"}
            for key in want:
                for j, i in enumerate(idx):
                    assert _same(want[key][j], got[key][i]), (column, label, key, i, want[key][j], got[key][i])
    assert not batch["raw"]["turbulent"]["ddpg"]["within_bar"][[4, 5, 6, 7]].all()  # the sample has misses


@pytest.mark.slow
def test_more_plants_agree_with_the_runner_in_both_columns():
    """12 plants of another seed, each calm and turbulent (~40 s): every figure equal."""
    ctls = _controllers()
    batch = mc.run(ctls, LABELS, 12, seed=7, cfg=CFG, workers=1)
    ref = mc.run_runner(ctls, LABELS, 12, seed=7, cfg=CFG)
    for column in mc.COLUMNS:
        for label in LABELS:
            for key, want in ref["raw"][column][label].items():
                got = batch["raw"][column][label][key]
                assert all(_same(a, b) for a, b in zip(want, got)), (column, label, key, want, got)


def test_the_workers_and_the_chunks_change_no_figure():
    ctls = [evaluation.resolve_controller("lqr", CFG)]
    one = mc.run(ctls, ["lqr"], 5, seed=3, cfg=CFG, workers=1, columns=("turbulent",))
    two = mc.run(ctls, ["lqr"], 5, seed=3, cfg=CFG, workers=2, chunk=2, columns=("turbulent",))
    for k, v in one["raw"]["turbulent"]["lqr"].items():
        assert np.array_equal(v, two["raw"]["turbulent"]["lqr"][k]), k


#: issue 29's acceptance for the longitudinal policy: the shipped ddpg_longitudinal on a fixed
#: 1,000-plant sample (seed 29), held below what it measured on 2026-12-22 (batched, equal to
#: the runner's figures): calm 98.7 % within the bar, pitch settling p50 0.762 s and p95
#: 0.961 s, pitch SSE p95 0.0735°, airspeed SSE p95 0.212 m/s, elevator TV p50 1.60°/s;
#: turbulent 56.9 %, 0.859 s, SSE p95 0.105°, airspeed SSE p95 0.282 m/s, TV p50 4.09°/s.
#: Beside it on the same plants: the LQR 32.5 % / 0.0 % within, the PID 12.4 % / 3.4 %.
DIST_BAR = {"calm": {"share": 0.95, "settle_p50": 0.80, "settle_p95": 1.05, "sse_p95": 0.08, "v_sse_p95": 0.25,
                     "tv_p50": 1.8},
            "turbulent": {"share": 0.50, "settle_p50": 0.95, "settle_p95": math.inf, "sse_p95": 0.12,
                          "v_sse_p95": 0.32, "tv_p50": 4.5}}


@pytest.mark.slow
def test_the_shipped_longitudinal_policy_meets_the_distribution_bar_on_1000_plants():
    """1,000 plants × 21 cases × 2 columns, the policy alone (2 workers)."""
    res = mc.run([evaluation.resolve_controller(POLICY, CFG)], ["ddpg"], 1000, seed=29, cfg=CFG)
    doc = mc.summary(res, mc.Uncertainty(), 29, bootstrap=200)
    for column, bar in DIST_BAR.items():
        pol = doc["results"][column]["ddpg"]
        assert pol["within_bar"]["share"] >= bar["share"], column
        assert pol["theta_settle_s"]["p50"] <= bar["settle_p50"], column
        assert pol["theta_settle_s"]["p95"] <= bar["settle_p95"], column
        assert pol["theta_sse_deg"]["p95"] <= bar["sse_p95"], column
        assert pol["v_sse_m_s"]["p95"] <= bar["v_sse_p95"], column
        assert pol["elevator_tv_deg_s"]["p50"] <= bar["tv_p50"], column


class _Wrapped:
    """A controller object of its own (no batched twin): the LQR behind a wrapper."""

    def __init__(self):
        self.inner = evaluation.resolve_controller("lqr", CFG)
        self.name = "wrapped"

    def reset(self):
        self.inner.reset()

    def command(self, m, previous):
        return self.inner.command(m, previous)


def test_a_controller_without_a_batched_twin_flies_through_the_runner():
    got = mc.run([_Wrapped()], ["w"], 1, seed=2, cfg=CFG, columns=("calm",), workers=1)
    want = mc.run([evaluation.resolve_controller("lqr", CFG)], ["w"], 1, seed=2, cfg=CFG, columns=("calm",),
                  workers=1)
    for k, v in want["raw"]["calm"]["w"].items():
        assert np.array_equal(v, got["raw"]["calm"]["w"][k]), k


@pytest.mark.slow  # ~13 s: the nominal scenario through the runner and the sample twice
def test_training_ranks_longitudinal_candidates_on_the_fixed_sample():
    """Issue 29, item 2: a candidate that meets the bar is scored on the fixed, seeded,
    batched sample too (the same plants every evaluation)."""
    from rlpilot.autopilot.policy_file import load_policy
    from rlpilot.rl.evaluation import evaluate_policies

    pol = load_policy(POLICY)
    d = evaluation.distribution_penalty(pol, CFG)
    assert (d["plants"], d["seed"]) == (evaluation.RANK_PLANTS, evaluation.RANK_SEED) and 0.9 <= d["within_bar"] <= 1.0
    assert d == evaluation.distribution_penalty(pol, CFG)
    res = evaluate_policies({"actor": pol}, pol.meta, off_nominal=None)
    assert res["bar"]["ok"] and res["distribution"] == d
