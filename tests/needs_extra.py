"""Which extra of pyproject.toml a test needs when one of its imports is missing, as the
one line that a collection error or a failure shows (tests/conftest.py): a test module that
needs ``rlpilot[tune]`` in a ``pip install -e .`` environment fails, naming the extra,
instead of a traceback ending in ``No module named 'optuna'`` (and is never skipped)."""

from __future__ import annotations

import re

#: the top-level modules the tests import from an extra (tests/test_packaging.py holds it
#: against pyproject.toml)
EXTRA_OF = {"optuna": "tune", "sqlalchemy": "tune", "alembic": "tune", "psycopg2": "tune",
            "mavsdk": "gcs", "MAVProxy": "gcs", "jsbsim": "jsbsim", "onnx": "onnx", "onnxruntime": "onnx",
            "mkdocs": "docs", "pytest_timeout": "dev"}

_MISSING = re.compile(r"No module named '([^']+)'")


def extra_of(module: str) -> str | None:
    """The extra that installs ``module`` (a dotted name), None for any other module."""
    return EXTRA_OF.get(module.split(".")[0])


def needs_line(nodeid: str, text: str) -> str | None:
    """``NODEID needs rlpilot[EXTRA]: pip install -e '.[EXTRA]'`` where ``text`` (an error's
    report) names a missing module of an extra; None otherwise."""
    for name in _MISSING.findall(text):
        extra = extra_of(name)
        if extra:
            return f"{nodeid} needs rlpilot[{extra}]: pip install -e '.[{extra}]'"
    return None
