"""rlpilot eval --monte-carlo (issue 29): batched PID/LQR equal to the scalar ones, the batch's
figures equal to the runner's on drawn plants, the statistics, the seed, the stress, the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from rlpilot.autopilot.classical import LQR, PID
from rlpilot.autopilot.classical_batch import BatchLQR, BatchPID, batch_controller
from rlpilot.autopilot.controllers import Measurement
from rlpilot.autopilot.policy_file import shipped_policy
from rlpilot.models.pitch import mc_report, montecarlo
from rlpilot.models.pitch.mc_fly import figures, fly, rows_for, turbulence_streams
from rlpilot.models.pitch.mc_plants import (GUST, NOISE, Distribution, draw_one, draw_plants, plant_scenario,
                                        steps)
from rlpilot.evaluate.metrics import step_metrics
from rlpilot.evaluate.runner import resolve_controller, run_scenario, simulate
from rlpilot.sim.aircraft import default_config

CFG = default_config()


def _scalar_pair(kind: str):
    if kind == "pid":
        return PID.tuned(CFG)
    if kind == "pid_seed":
        return PID.seed(CFG)
    if kind == "pid_back":
        return PID.tuned(CFG, anti_windup="back_calculation")
    if kind == "pid_none":
        return PID.seed(CFG, anti_windup="none")
    return LQR.design(CFG)


@pytest.mark.parametrize("kind", ["pid", "pid_seed", "pid_back", "pid_none", "lqr"])
def test_batched_classical_equals_the_scalar_controller(kind):
    """Random measurements (errors inside and outside the integration band, commands into
    the limits) for 40 aircraft over 200 frames: every command and integrator to 1e-12
    (the compiled loop)."""
    rng = np.random.default_rng(5)
    n, frames = 40, 200
    scalars = [_scalar_pair(kind) for _ in range(n)]
    batch = batch_controller(_scalar_pair(kind), n)
    assert isinstance(batch, BatchLQR if kind == "lqr" else BatchPID)
    goal = np.radians(rng.uniform(-10, 10, n))
    theta = goal + np.radians(rng.uniform(-3, 3, n))
    prev = np.radians(rng.uniform(-15, 15, n))
    for _ in range(frames):
        theta = theta + np.radians(rng.normal(0, 0.4, n))
        q = np.radians(rng.normal(0, 5, n))
        got = batch.command(theta, q, goal, prev)
        ref = np.array([s.command(Measurement(float(theta[i]), float(q[i]), float(goal[i])), float(prev[i]))
                        for i, s in enumerate(scalars)])
        assert np.allclose(got, ref, rtol=0, atol=1e-12)
        assert np.allclose(batch.integral, [s.integral for s in scalars], rtol=0, atol=1e-12)
        prev = np.asarray(batch.design.limits.apply(ref + np.radians(rng.normal(0, 3, n)), prev))
    assert np.any(batch.integral != 0.0)
    batch.reset()
    assert not batch.integral.any()


def test_batch_controller_refuses_a_policy():
    with pytest.raises(TypeError):
        batch_controller(object(), 3)


def _worst(results):
    st = [math.inf if r.metrics.settling_time_s is None else r.metrics.settling_time_s for r in results]
    ov = [r.metrics.overshoot_pct for r in results if r.metrics.overshoot_pct is not None]
    return {"settling_time_s": max(st), "overshoot_pct": max(ov), "sse_deg": max(r.metrics.sse_deg for r in results),
            "elevator_tv_deg_s": max(r.metrics.elevator_tv_deg_s for r in results)}


def _close(a, b, rel):
    return (math.isinf(a) and math.isinf(b)) or math.isclose(a, b, rel_tol=rel, abs_tol=1e-6)


@pytest.fixture(scope="module")
def flown():
    specs = ["pid", "lqr", str(shipped_policy())]
    ctls = [resolve_controller(s, CFG) for s in specs]
    return ctls, montecarlo.run(ctls, ["pid", "lqr", "ddpg"], 3, seed=11)


def test_monte_carlo_figures_are_the_runners_on_drawn_plants(flown):
    """Each drawn plant flown again through the runner, case by case, calm and turbulent:
    the classical controllers' figures to 1e-9, the policy's to float32 rounding."""
    ctls, res = flown
    for column in ("calm", "turbulent"):
        for i in range(3):
            sc = plant_scenario(11, i, Distribution(), column)
            for ctl, label in zip(ctls, ["pid", "lqr", "ddpg"]):
                ref = _worst(run_scenario(ctl, sc, CFG, keep_traces=False))
                rel = 1e-5 if label == "ddpg" else 1e-9
                for f, v in ref.items():
                    assert _close(float(res["raw"][column][label][f][i]), v, rel), (column, i, label, f)


def test_row_figures_are_step_metrics_on_one_trace():
    """The vectorised figures of every step of one plant equal step_metrics on the runner's trace."""
    plants = draw_plants(1, 3)
    cases = steps()
    rows = rows_for(plants.aero_scale, plants.lag_s, cases)
    turb = turbulence_streams(plants.turbulence_seed, 300, GUST, NOISE)
    lqr = resolve_controller("lqr", CFG)
    theta, elev = fly([lqr], rows, CFG, 6.0, turb)
    t = np.arange(301) * CFG.timing.dt_s
    got = figures(t, theta, elev, rows.goal, rows.theta0)
    sc = plant_scenario(3, 0, column="turbulent")
    for j in (0, 12, 23, 30):
        lqr.reset()
        tr = simulate(lqr, sc.cases[j], CFG, 6.0)
        assert np.allclose(tr.theta_rad, theta[:, j], rtol=0, atol=1e-12)
        m = step_metrics(tr.t_s, tr.theta_rad, tr.theta_goal_rad, tr.elevator_rad, math.radians(sc.cases[j].theta0_deg))
        assert got["sse_deg"][j] == pytest.approx(m.sse_deg, rel=1e-12)
        assert got["elevator_tv_deg_s"][j] == pytest.approx(m.elevator_tv_deg_s, rel=1e-12)
        st = math.inf if m.settling_time_s is None else m.settling_time_s
        assert got["settling_time_s"][j] == pytest.approx(st, rel=1e-12)
        if m.overshoot_pct is None:
            assert math.isnan(got["overshoot_pct"][j])
        else:
            assert got["overshoot_pct"][j] == pytest.approx(m.overshoot_pct, rel=1e-12, abs=1e-12)


def test_the_summary_has_its_structure_and_numpys_percentiles(flown):
    _, res = flown
    doc = montecarlo.summary(res, Distribution(), 11, bootstrap=200)
    json.dumps(montecarlo_jsonable(doc), allow_nan=False)
    assert doc["plants"] == 3 and doc["seed"] == 11 and len(doc["steps"]) == 33
    assert set(doc["results"]) == {"calm", "turbulent"}
    for column, by_label in doc["results"].items():
        assert list(by_label) == ["pid", "lqr", "ddpg"]
        for label, st in by_label.items():
            raw = res["raw"][column][label]
            for f in montecarlo.FIGURES:
                row = st[f]
                for p in montecarlo.PERCENTILES:
                    assert row[f"p{p:g}"] == float(np.percentile(raw[f], p, method="inverted_cdf"))
                    lo, hi = row[f"p{p:g}_ci"]
                    assert min(raw[f]) <= lo <= hi <= max(raw[f])
                assert row["worst"] == float(np.max(raw[f]))
                assert row["worst_case"]["plant"] == int(np.argmax(raw[f]))
                assert "--monte-carlo-case" in row["worst_case"]["fly_again"]
            b = st["within_bar"]
            assert b["share"] == float(np.mean(raw["within_bar"])) and b["of"] == 3
            assert 0.0 <= b["ci"][0] <= b["share"] <= b["ci"][1] <= 1.0


def montecarlo_jsonable(doc):
    from rlpilot.evaluate.runner import jsonable

    return jsonable(doc)


def test_bootstrap_interval_covers_the_percentile_on_a_known_sample():
    rng = np.random.default_rng(0)
    n = 2000
    raw = {f: rng.exponential(1.0, n) for f in montecarlo.FIGURES}
    raw.update({f + ":step": np.zeros(n, dtype=int) for f in montecarlo.FIGURES})
    raw["within_bar"] = rng.uniform(size=n) < 0.7
    for k in ("settling", "sse", "envelope"):
        raw["misses:" + k] = np.zeros(n, dtype=bool)
    st = montecarlo.statistics(raw, montecarlo._bootstrap_ranks(n, rng, 500), rng)
    lo, hi = st["sse_deg"]["p95_ci"]
    assert lo < -math.log(0.05) < hi and hi - lo < 0.5  # the exponential's p95: 3.0
    assert st["within_bar"]["ci"][0] < 0.7 < st["within_bar"]["ci"][1]


def test_the_seed_reproduces_the_draws_and_one_plant_alone():
    a, b, c = draw_plants(50, 4), draw_plants(50, 4), draw_plants(50, 5)
    assert np.array_equal(a.aero_scale, b.aero_scale) and np.array_equal(a.turbulence_seed, b.turbulence_seed)
    assert not np.array_equal(a.aero_scale, c.aero_scale)
    one = draw_one(Distribution(), 4, 17)
    assert tuple(a.aero_scale[17]) == one[0] and a.lag_s[17] == one[1] and a.corner[17] == one[2]
    assert np.array_equal(draw_plants(5, 4, first=17).aero_scale, a.aero_scale[17:22])


def test_the_draws_follow_training_and_stress_widens_them():
    from rlpilot import models

    task = models.get("pitch").learning.get_task("default")
    d = Distribution()
    assert (d.aero_pct, d.corner_prob, d.lag_s) == (task.aero_pct, task.aero_corner_prob, task.lag_s_range)
    base, wide = draw_plants(2000, 1), draw_plants(2000, 1, Distribution(stress=2.0))
    dev, wdev = np.abs(base.aero_scale - 1).max(), np.abs(wide.aero_scale - 1).max()
    assert dev == pytest.approx(0.2) and wdev == pytest.approx(0.4)
    assert base.lag_s.max() == pytest.approx(0.05) and wide.lag_s.max() == pytest.approx(0.1)
    assert 0.2 < base.corner.mean() < 0.3
    assert np.array_equal(base.corner, wide.corner)  # the same uniforms, scaled
    assert Distribution(stress=2.0).to_dict()["aero_scale"]["uniform_pct"] == 40.0
    with pytest.raises(ValueError):
        Distribution(stress=5.0)


def test_inside_envelope_allows_the_band_at_the_edge():
    got = montecarlo.inside_envelope(np.array([9.99, 10.0, 10.15, 10.25, 10.35]), np.array([8, -10, 10, 10, 20.0]))
    assert list(got) == [True, True, True, False, True]


def test_cli_writes_json_and_png_for_a_small_n(tmp_path, capsys):
    from rlpilot.cli import main

    rc = main(["eval", "--monte-carlo", "4", "--seed", "3", "--compare", "pid", "lqr", str(shipped_policy()),
               "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "share within the bar" in out and "p95" in out
    doc = json.loads((tmp_path / "montecarlo_pitch.json").read_text())
    assert doc["plants"] == 4 and doc["seed"] == 3 and doc["controllers"] == ["pid", "lqr", "ddpg"]
    assert doc["distribution"]["aero_scale"]["uniform_pct"] == 20.0
    png = tmp_path / "montecarlo_pitch.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    worst = doc["results"]["calm"]["lqr"]["settling_time_s"]["worst_case"]
    rc = main(["eval", "--monte-carlo-case", str(worst["plant"]), "--seed", "3", "--compare", "lqr"])
    assert rc == 0
    assert f"Monte-Carlo plant {worst['plant']} of seed 3" in capsys.readouterr().out


def test_cli_refuses_a_bad_stress(capsys):
    from rlpilot.cli import main

    assert main(["eval", "--monte-carlo", "2", "--stress", "6", "--controller", "lqr", "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "stress" in err and err.count("\n") == 1


def test_plot_cdfs_draws_every_controller(tmp_path, flown):
    _, res = flown
    path = mc_report.plot_cdfs(res["raw"], tmp_path / "x.png")
    assert path.stat().st_size > 1000
    heads, rows = mc_report.table_rows(montecarlo.summary(res, Distribution(), 11, bootstrap=50), "calm")
    assert len(rows) == 3 * len(montecarlo.FIGURES) and len(heads) == len(rows[0])


def test_the_compiled_step_is_the_plants_own_to_the_bit():
    """CompiledStep (numba where installed) against Plant.step on perturbed plants with
    lags, saturating commands and gusts."""
    from rlpilot.sim.pitch_kernel import CompiledStep
    from rlpilot.sim.plant import Plant

    rng = np.random.default_rng(1)
    n = 64
    plants = draw_plants(n, 9, Distribution(stress=2.0))
    a, b = Plant(CFG, n=n), Plant(CFG, n=n)
    for p in (a, b):
        p.reset_some(np.arange(n), np.radians(rng.uniform(-10, 10, n)) * 0 + 0.1, np.zeros(n),
                     aero_scale=plants.aero_scale, lag_s=plants.lag_s)
    step = CompiledStep(b)
    for _ in range(100):
        cmd, gust = np.radians(rng.uniform(-20, 20, n)), rng.normal(0, 0.01, n)
        a.alpha_gust = gust
        a.step(cmd)
        step(cmd, gust)
        assert np.array_equal(a.theta, b.theta) and np.array_equal(a.q, b.q) and np.array_equal(a.elevator, b.elevator)
    assert a.steps == b.steps == 100


def test_workers_do_not_change_the_figures():
    ctls = [resolve_controller("lqr", CFG), resolve_controller(str(shipped_policy()), CFG)]
    one = montecarlo.run(ctls, ["lqr", "ddpg"], 4, seed=2, chunk=2, workers=1)
    two = montecarlo.run(ctls, ["lqr", "ddpg"], 4, seed=2, chunk=2, workers=2)
    for column, by_label in one["raw"].items():
        for label, raw in by_label.items():
            for key, v in raw.items():
                assert np.array_equal(v, two["raw"][column][label][key]), (column, label, key)


def test_the_markdown_tables_render_from_the_json(tmp_path, flown):
    import subprocess
    import sys

    from rlpilot.evaluate.runner import jsonable

    _, res = flown
    path = tmp_path / "m.json"
    path.write_text(json.dumps(jsonable(montecarlo.summary(res, Distribution(), 11, bootstrap=50))))
    out = subprocess.run([sys.executable, "tools/render_montecarlo.py", str(path)], check=True, capture_output=True,
                         text=True, cwd=Path(__file__).resolve().parent.parent).stdout
    assert out.count("| ddpg | settling [s] |") == 2 and "share within the bar" in out


#: issue 29's acceptance: the shipped pure-pitch policy on a fixed 1,000-plant sample (seed 29),
#: held below what it measured on 2026-12-22 (calm: 49.8 % within the bar, p50 settling
#: 0.984 s, p95 SSE 0.090°, p50 TV 5.31°/s; turbulent: 45.5 %, p50 settling 1.00 s), the
#: LQR and the PID beside it (0.0 % within in both columns: they leave the envelope on the
#: 20° steps and limit-cycle on the stiff corners).
DIST_BAR = {"calm": {"share": 0.45, "settling_p50": 1.05, "sse_p95": 0.12, "tv_p50": 6.0},
            "turbulent": {"share": 0.40, "settling_p50": 1.10, "sse_p95": 0.12, "tv_p50": 9.5}}


@pytest.mark.slow
def test_the_shipped_policy_meets_the_distribution_bar_on_1000_plants(capsys):
    """6 s (load ~1) to 57 s (load ~5) on the 2-core machine (2 workers): 1,000 plants × 33 steps × 3
    controllers × 2 columns. The policy within its bar, and better than the LQR and the PID
    at p50 on every figure in both columns."""
    specs = ["pid", "lqr", str(shipped_policy())]
    res = montecarlo.run([resolve_controller(s, CFG) for s in specs], ["pid", "lqr", "ddpg"], 1000, seed=29)
    doc = montecarlo.summary(res, Distribution(), 29)
    with capsys.disabled():
        print("\n" + mc_report.format_text(doc))
    for column, bar in DIST_BAR.items():
        st = doc["results"][column]
        pol = st["ddpg"]
        assert pol["within_bar"]["share"] >= bar["share"], column
        assert pol["settling_time_s"]["p50"] <= bar["settling_p50"], column
        assert pol["sse_deg"]["p95"] <= bar["sse_p95"], column
        assert pol["elevator_tv_deg_s"]["p50"] <= bar["tv_p50"], column
        for base in ("pid", "lqr"):
            assert st[base]["within_bar"]["share"] <= pol["within_bar"]["share"], (column, base)
            for f in montecarlo.FIGURES:
                assert pol[f]["p50"] < st[base][f]["p50"], (column, base, f)


def test_identical_corner_plants_fly_once_and_map_back():
    """Calm, the corner plants (16 sign patterns at one lag) fly once each; every plant gets
    its own figures back (the runner's), corner or not."""
    plants = draw_plants(24, 0)
    assert plants.corner.sum() >= 3
    lqr = resolve_controller("lqr", CFG)
    res = montecarlo.run([lqr], ["lqr"], 24, seed=0, columns=("calm",), workers=1)
    picks = list(np.flatnonzero(plants.corner)[:3]) + list(np.flatnonzero(~plants.corner)[:2])
    for i in picks:
        ref = _worst(run_scenario(lqr, plant_scenario(0, int(i)), CFG, keep_traces=False))
        for f, v in ref.items():
            assert _close(float(res["raw"]["calm"]["lqr"][f][i]), v, 1e-9), (i, f)


@pytest.mark.slow
def test_the_bench_prints_the_monte_carlo_beside_its_peer():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "tools/bench_montecarlo.py", "--n", "2", "--json"], check=True,
                         capture_output=True, text=True, cwd=Path(__file__).resolve().parent.parent).stdout
    r = json.loads(out.strip().splitlines()[-1])
    assert r["n"] == 2 and r["montecarlo_pitch_s"] > 0 and r["peer_eval_all_s"] > 0
    assert "not built" in out


def test_the_compiled_observer_is_the_observers_to_the_bit():
    """RelObserver (numba) against the batched Observer over 300 frames of random flight,
    the first frame (a fresh estimate) included, and after a reset."""
    from rlpilot.autopilot.observation import Observer
    from rlpilot.autopilot.policy_file import load_policy
    from rlpilot.models.pitch.mc_observe import rel_observer

    pol = load_policy(shipped_policy())
    n = 50
    fast = rel_observer(pol.obs_spec, pol.limits.dt_s, n)
    assert fast is not None  # numba is a dependency: the compiled observer is the one flown
    ref = Observer(pol.obs_spec, pol.limits.dt_s, n=n)
    rng = np.random.default_rng(3)
    out = np.empty((n, 6), np.float32)
    for rep in range(2):
        ref.reset()
        fast.reset()
        theta, q = np.radians(rng.uniform(-10, 10, n)), np.zeros(n)
        goal, cmd = np.radians(rng.uniform(-10, 10, n)), np.radians(rng.uniform(-5, 5, n))
        for _ in range(300):
            fast.observe_into(out, theta, q, goal, cmd)
            assert np.array_equal(out[:, :5], ref.observe(theta, q, goal, cmd))
            q = q + np.radians(rng.normal(0, 3, n))
            theta = theta + q * 0.02
            cmd = cmd + np.radians(rng.normal(0, 0.5, n))


def test_training_ranks_candidates_on_the_fixed_monte_carlo_sample(monkeypatch):
    """Issue 29, item 2: a candidate that meets the nominal bar is scored on training's fixed
    Monte-Carlo sample too; of two equal candidates, the one the distribution rewards wins."""
    from rlpilot.autopilot.policy_file import load_policy
    from rlpilot.models.pitch import evaluation as ev
    from rlpilot.rl.evaluation import evaluate_policies

    pol = load_policy(shipped_policy())
    res = evaluate_policies({"actor": pol}, pol.meta, off_nominal=None)
    d = res["distribution"]
    assert (d["plants"], d["seed"]) == (ev.RANK_PLANTS, ev.RANK_SEED) and 0.0 < d["within_bar"] < 1.0
    again = ev.distribution_penalty(pol, default_config())
    assert again == d  # fixed and seeded: the same plants every evaluation
    assert d["penalty"] >= 10.0 * (1.0 - d["within_bar"])
    monkeypatch.setattr(ev, "distribution_penalty", None)
    plain = evaluate_policies({"actor": pol}, pol.meta, off_nominal=None)
    assert "distribution" not in plain
    assert res["score"] == pytest.approx(plain["score"] + 0.02 * min(d["penalty"], 20.0))
    # two copies of one actor: the one with the better distribution is kept
    monkeypatch.setattr(ev, "distribution_penalty",
                        lambda p, cfg: {"penalty": 0.0 if p is pols["actor_target"] else 9.0})
    pols = {"actor": pol, "actor_target": load_policy(shipped_policy())}
    assert evaluate_policies(pols, pol.meta, off_nominal=None)["weights"] == "actor_target"
