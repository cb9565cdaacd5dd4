"""Every model's evaluation layer gives the evaluation engines the same names (the list in
rlpilot/models/pitch/evaluation.py's docstring), and the engines fly any model through them:
one rollout, one ``rlpilot eval``, one ranking loop, one demo."""

from __future__ import annotations

import re

import pytest

from rlpilot import models
from rlpilot.evaluate import runner

DOC = models.get(models.DEFAULT).evaluation.__doc__
#: the layer's names, as its docstring lists them (:func:`x` and :data:`X`), per engine
#: (the docstring's bullets: the rollout, rlpilot eval, training's ranking, rlpilot demo)
PARTS = [sorted(set(re.findall(r":(?:func|data):`(\w+)`", part))) for part in DOC.split("\n- ")[1:5]]
NAMES = sorted({n for part in PARTS for n in part})
ROLLOUT_AND_EVAL = sorted(set(PARTS[0]) | set(PARTS[1]))


def test_the_docstring_lists_the_interface():
    assert {"start", "results", "SCENARIOS", "ALL", "report", "rank", "DEMO_STEPS"} <= set(NAMES)
    assert {"start", "results", "SCENARIOS", "report"} <= set(ROLLOUT_AND_EVAL) and "rank" in PARTS[2]
    assert "DEMO_STEPS" in PARTS[3]


@pytest.mark.parametrize("name", models.names("evaluation"))
def test_every_model_layer_provides_every_name(name):
    """The rollout's and eval's names for every model; training's ranking for the models
    training offers; the demo's for the models the demo flies (a flight layer and demo steps:
    all three)."""
    from rlpilot.demo import demo_models
    from rlpilot.rl.train_config import trainable_models

    assert set(demo_models()) == set(models.names("flight")) == {"pitch", "longitudinal", "6dof"}

    ev = models.get(name).evaluation
    need = list(ROLLOUT_AND_EVAL) + (PARTS[2] if name in trainable_models() else []) \
        + (PARTS[3] if name in demo_models() else [])
    missing = [n for n in need if not hasattr(ev, n)]
    assert not missing, f"{name}: {missing}"
    assert set(ev.ALL) <= set(ev.SCENARIOS) and ev.CONTROLLERS
    assert all(n in ev.SCENARIOS for n in ("nominal", "perturbed", "gusty"))


@pytest.mark.parametrize("name", models.names("evaluation"))
def test_one_rollout_flies_every_model(name):
    ev = models.get(name).evaluation
    sc = ev.get_scenario("nominal")
    short = type(sc)(sc.name, "two cases", sc.cases[:2], *([sc.duration_s] if hasattr(sc, "duration_s") else []))
    res = runner.run_scenario("lqr", short, model=name)
    assert len(res) == 2 and all(r.trace is not None and r.controller for r in res)
    again = runner.run_scenario("lqr", short, keep_traces=False, model=name)
    assert [r.to_dict() for r in again] == [r.to_dict() for r in res]  # deterministic, no traces kept
    assert ev.summarise(res)["cases"] == 2


def test_a_scenario_of_another_model_is_one_line():
    with pytest.raises(ValueError, match="expected a longitudinal scenario in .* got 'turbulent'"):
        runner.get_scenario("turbulent", "longitudinal")
    with pytest.raises(ValueError, match="expected a scenario in .* got 'airspeed'"):
        runner.get_scenario("airspeed")
