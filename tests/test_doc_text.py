"""What the text says is what the code does: the envs' observation tables name every layout
the observation module has, and no other (Gymnasium's env docstring sections); the help
and the package's description name both models."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

import rlpilot
from rlpilot import cli
from rlpilot.autopilot.observation import LONG_LAYOUTS
from rlpilot.autopilot.observation import LAYOUTS
from rlpilot.models.longitudinal import learning as long_env
from rlpilot.models.longitudinal.learning import TASK_PRESETS as LONG_TASK_PRESETS
from rlpilot.models.pitch import learning as env


def documented_layouts(doc: str) -> list[str]:
    """The first cell of each row of the docstring's ``| layout | components |`` table."""
    table = doc.split("| layout | components |", 1)[1].split("\n\n", 1)[0]
    rows = [line for line in table.splitlines() if line.startswith("| ") and not line.startswith("|---")]
    return [re.match(r"\| (\w+)", row).group(1) for row in rows]


@pytest.mark.parametrize("module,layouts", [(env, LAYOUTS), (long_env, LONG_LAYOUTS)],
                         ids=["pitch", "longitudinal"])
def test_the_observation_table_lists_every_layout(module, layouts):
    assert sorted(documented_layouts(module.__doc__)) == sorted(layouts)


def test_the_longitudinal_table_names_the_layout_training_uses():
    trained = LONG_TASK_PRESETS["train"].observation.layout
    row = next(r for r in long_env.__doc__.splitlines() if r.startswith(f"| {trained} "))
    assert "train" in row.split("|")[1]


@pytest.mark.parametrize("where", ["rlpilot --help", "rlpilot.__doc__", "pyproject description"])
def test_the_descriptions_name_both_models(where):
    text = {"rlpilot --help": lambda: cli.build_parser().description,
            "rlpilot.__doc__": lambda: rlpilot.__doc__.split("\n\n", 1)[0],
            "pyproject description": lambda: tomllib.loads(
                (Path(__file__).resolve().parent.parent / "pyproject.toml").read_text())["project"]["description"],
            }[where]().lower()
    assert "pitch" in text and "longitudinal" in text, text
    assert "pitch autopilot" not in text, text
