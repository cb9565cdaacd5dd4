"""``rlpilot eval --model longitudinal --monte-carlo N``: the draws, the figures against the
runner's, the CLI (rlpilot/models/longitudinal/montecarlo.py, rlpilot/evaluate/montecarlo.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rlpilot.autopilot.policy_file import shipped_policy
from rlpilot.evaluate.quality import envelope_exits
from rlpilot.evaluate.runner import run_scenario
from rlpilot.models.longitudinal import bar, evaluation
from rlpilot.models.longitudinal import montecarlo as mc
from rlpilot.models.longitudinal.segments import segments_of
from rlpilot.sim.aircraft import default_config

CFG = default_config()
POLICY = shipped_policy(evaluation.DEMO_POLICY)


def test_the_draws_follow_the_training_task_and_stress_widens_them():
    t = mc.Uncertainty().task
    from rlpilot.models.longitudinal.learning import get_task

    train = get_task("train")
    assert (t.aero_pct, t.aero_corner_prob, t.lag_s_range, t.mass_pct, t.thrust_pct) == (
        train.aero_pct, train.aero_corner_prob, train.lag_s_range, train.mass_pct, train.thrust_pct) == (
        20.0, 0.25, (0.0, 0.05), 10.0, 15.0)
    for k in (1.0, 2.0):
        draws = [mc.draw_one(mc.Uncertainty(k), 1, i) for i in range(1500)]
        aero = np.array([d["aero_scale"] for d in draws])
        assert np.abs(aero - 1).max() == pytest.approx(0.2 * k)
        assert max(abs(d["mass_scale"] - 1) for d in draws) == pytest.approx(0.1 * k, abs=0.002 * k)
        assert max(abs(d["thrust_scale"] - 1) for d in draws) == pytest.approx(0.15 * k, abs=0.003 * k)
        assert max(d["lag_s"] for d in draws) == pytest.approx(0.05 * k)
        assert 0.2 < np.mean([d["corner"] for d in draws]) < 0.3
    assert mc.draw_one(mc.Uncertainty(), 4, 7) == mc.draw_one(mc.Uncertainty(), 4, 7)
    with pytest.raises(ValueError):
        mc.Uncertainty(5.0)
    sc = mc.plant_scenario(4, 7, column="turbulent")
    assert len(sc.cases) == 21 and all(c.gust.sigma_m_s == mc.GUST.sigma_m_s for c in sc.cases)
    assert len(mc.segment_labels()) == sum(len(c.segments) for c in sc.cases)


@pytest.fixture(scope="module")
def flown():
    specs = ["pid", "lqr", str(POLICY)]
    ctls = [evaluation.resolve_controller(s, CFG) for s in specs]
    return ctls, mc.run(ctls, ["pid", "lqr", "ddpg"], 2, seed=5, cfg=CFG)


def test_the_figures_equal_the_runners_for_sampled_plants(flown):
    """Each sampled plant flown again by the runner, its figures taken another way: the
    bar's own count of failing cases, its travel, the worst segment."""
    ctls, res = flown
    for column, i in (("calm", 0), ("turbulent", 1)):
        sc = mc.plant_scenario(5, i, column=column)
        for label, ctl in zip(["pid", "lqr", "ddpg"], ctls):
            rs = run_scenario(ctl, sc, CFG, keep_traces=True, model="longitudinal")
            got = {k: v[i] for k, v in res["raw"][column][label].items()}
            segs = [s for r in rs for s in r.segments]
            elev, thr = bar.travel(rs)
            # the classical controllers to the bit; the policy to float32 rounding: numpy's matmul
            # picks its kernel by the memory alignment of the operands, which differs between
            # processes (one frame of settling at most)
            same = (lambda a, b: a == b) if label != "ddpg" else \
                (lambda a, b: a == pytest.approx(b, rel=1e-5, abs=1e-9))
            assert same(got["elevator_tv_deg_s"], elev) and same(got["throttle_tv_per_s"], thr)
            assert same(got["theta_sse_deg"], max(s.theta_sse_deg for s in segs))
            settle = [math.inf if s.theta_settle_s is None else s.theta_settle_s
                      for kind in ("pitch", "both") for _, _, s in segments_of(rs, kind)]
            assert got["theta_settle_s"] == max(settle) if label != "ddpg" else \
                got["theta_settle_s"] == pytest.approx(max(settle), abs=0.021)
            assert segs[got["theta_sse_deg:step"]].theta_sse_deg == got["theta_sse_deg"]
            within = bar.off_nominal_failures(rs, cfg=CFG) == 0 and envelope_exits(rs) == 0
            assert bool(got["within_bar"]) == within, (column, i, label)


def test_the_summary_names_the_worst_plants(flown):
    _, res = flown
    doc = mc.summary(res, mc.Uncertainty(), 5, bootstrap=50)
    assert doc["model"] == "longitudinal" and doc["plants"] == 2
    for column, by in doc["results"].items():
        for label, st in by.items():
            raw = res["raw"][column][label]
            for f in mc.FIGURES:
                assert st[f]["worst"] == raw[f].max()
                assert st[f]["worst_case"]["plant"] == int(np.argmax(raw[f]))
                assert st[f]["worst_case"]["step"] == mc.segment_labels()[st[f]["worst_step"]]
            assert st["within_bar"]["plants"] == int(raw["within_bar"].sum())
    assert "--model longitudinal --monte-carlo-case" in doc["results"]["calm"]["lqr"]["theta_sse_deg"]["worst_case"][
        "fly_again"]
    md = evaluation.monte_carlo_markdown(json.loads(json.dumps(doc, default=float)))
    assert "calm: share within the bar" in md and "throttle TV [1/s]" in md


def test_cli_writes_json_and_png_and_flies_a_plant_again(tmp_path, capsys):
    from rlpilot.cli import main

    rc = main(["eval", "--model", "longitudinal", "--monte-carlo", "1", "--seed", "3", "--compare", "lqr",
               str(POLICY), "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "Monte-Carlo, longitudinal: 1 plants" in out and "share within the bar" in out
    doc = json.loads((tmp_path / "montecarlo_longitudinal.json").read_text())
    assert doc["controllers"] == ["lqr", "ddpg_longitudinal"] and doc["distribution"]["mass_scale"]["uniform_pct"] == 10
    assert (tmp_path / "montecarlo_longitudinal.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["eval", "--model", "longitudinal", "--monte-carlo-case", "0", "--seed", "3", "--compare",
                 "lqr"]) == 0
    assert "Monte-Carlo plant 0 of seed 3" in capsys.readouterr().out
    assert main(["eval", "--model", "longitudinal", "--monte-carlo", "2", "--stress", "6", "--controller",
                 "lqr"]) == 2
    assert "stress" in capsys.readouterr().err


@pytest.mark.slow
def test_a_small_sample_is_the_same_on_one_worker_and_two():
    ctls = [evaluation.resolve_controller("lqr", CFG)]
    one = mc.run(ctls, ["lqr"], 3, seed=2, cfg=CFG, workers=1)
    two = mc.run(ctls, ["lqr"], 3, seed=2, cfg=CFG, workers=2)
    for column in mc.COLUMNS:
        for k, v in one["raw"][column]["lqr"].items():
            assert np.array_equal(v, two["raw"][column]["lqr"][k]), k
