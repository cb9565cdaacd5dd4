"""The model registry (rlpilot/models/__init__.py): models by name, by the simulator
link's id and by Gymnasium id; one-line errors for what is not there."""

from __future__ import annotations

import pytest

from rlpilot import models


def test_the_registry_names_the_models_the_default_first():
    assert models.names() == ("pitch", "longitudinal", "6dof")
    assert models.DEFAULT == "pitch"
    assert [m.name for m in models.all_models()] == ["pitch", "longitudinal", "6dof"]


def test_the_models_by_layer():
    assert models.names("physics") == models.names("learning") == ("pitch", "longitudinal", "6dof")
    assert models.names("evaluation") == ("pitch", "longitudinal", "6dof")
    assert models.names("flight") == ("pitch", "longitudinal", "6dof")
    assert models.get(models.DEFAULT).layers == models.LAYERS
    assert [m.name for m in models.all_models("flight")] == ["pitch", "longitudinal", "6dof"]
    with pytest.raises(ValueError, match="the model 'x' has no flight layer"):
        models.Model("x", 99, "", "x-v0", (), (), (), "x", layers=("physics",)).flight
    with pytest.raises(ValueError, match="expected a model layer"):
        models.names("os")
    with pytest.raises(ValueError, match="expected layers among"):
        models.Model("x", 99, "", "x-v0", (), (), (), "x", layers=("physics", "gui"))


def test_the_engines_offer_the_models_with_their_layer():
    import argparse

    from rlpilot.autopilot import service
    from rlpilot.evaluate import cli as eval_cli
    from rlpilot.rl import train
    from rlpilot.rl.train_config import trainable_models

    def choices(mod):
        p = argparse.ArgumentParser()
        mod.configure_parser(p)
        return next(a.choices for a in p._actions if "--model" in a.option_strings)

    from rlpilot import demo

    assert list(choices(eval_cli)) == ["pitch", "longitudinal", "6dof"]
    assert list(choices(service)) == ["pitch", "longitudinal", "6dof"]
    assert list(choices(demo)) == ["pitch", "longitudinal", "6dof"]
    assert list(choices(train)) == list(trainable_models()) == ["pitch", "longitudinal", "6dof"]


def test_a_model_by_name_id_and_env_id():
    pitch, longi = models.get("pitch"), models.get("longitudinal")
    assert models.get(pitch) is pitch
    assert (pitch.n_commands, longi.n_commands) == (1, 2)
    assert [c.servo for c in longi.commands] == [2, 3]
    assert models.by_id(1) is pitch and models.by_id(2) is longi and models.by_id(99) is None
    assert models.by_env_id("rlpilot/Longitudinal-v0") is longi and models.by_env_id("CartPole-v1") is None
    assert len({m.model_id for m in models.all_models()}) == len(models.names())


@pytest.mark.parametrize("bad", ["7dof", "", None, 3, "x" * 500])
def test_an_unknown_model_is_one_line_naming_the_models(bad):
    with pytest.raises(ValueError) as e:
        models.get(bad)
    msg = str(e.value)
    assert "\n" not in msg and len(msg) < 120
    assert "expected a model, one of pitch, longitudinal, 6dof" in msg


def test_an_unknown_layer_is_refused():
    with pytest.raises(ValueError, match="expected a model layer"):
        models.get("pitch").layer("os")
