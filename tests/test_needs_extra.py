"""Without an extra (a ``pip install -e .`` environment), the test modules and the verb that
need it fail with one line naming the extra: here the extra's modules are hidden from a
child interpreter (a meta-path finder that refuses them, as a missing package does)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from needs_extra import EXTRA_OF, needs_line

ROOT = Path(__file__).resolve().parent.parent
HIDER = '''
import os, sys

HIDDEN = set(os.environ["HIDE_MODULES"].split(","))


class Hide:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in HIDDEN:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


sys.meta_path.insert(0, Hide())
'''


def run_hidden(tmp_path: Path, hidden: str, *argv: str, tests_on_path: bool = False) -> subprocess.CompletedProcess:
    (tmp_path / "hide_modules.py").write_text(HIDER)
    path = [str(tmp_path), *([str(ROOT / "tests")] if tests_on_path else [])]
    env = dict(os.environ, HIDE_MODULES=hidden, PYTHONPATH=os.pathsep.join(path))
    return subprocess.run([sys.executable, *argv], capture_output=True, text=True, cwd=ROOT, env=env, timeout=240)


def test_a_test_module_that_needs_the_tune_extra_fails_collection_naming_it(tmp_path):
    r = run_hidden(tmp_path, "optuna", "-m", "pytest", "-p", "hide_modules", "--collect-only", "-q",
                   "-p", "no:cacheprovider", "tests/test_tune.py")
    assert r.returncode != 0, r.stdout  # an error, not a skip
    out = r.stdout + r.stderr
    assert "tests/test_tune.py needs rlpilot[tune]: pip install -e '.[tune]'" in out, out
    assert "Traceback" not in out and "No module named" not in out, out
    assert "skipped" not in out, out


def test_a_test_that_imports_an_extra_inside_fails_naming_it(tmp_path):
    """As tests/test_gcs_e2e.py's MAVSDK tests do (tests/conftest.py loaded as a plugin)."""
    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "test_gcs_like.py").write_text("def test_it():\n    import mavsdk  # noqa: F401\n")
    r = run_hidden(tmp_path, "mavsdk", "-m", "pytest", "-p", "hide_modules", "-p", "conftest", "-q",
                   "-p", "no:cacheprovider", "-c", os.devnull, "--rootdir", str(tmp_path / "t"),
                   str(tmp_path / "t" / "test_gcs_like.py"), tests_on_path=True)
    assert r.returncode == 1, r.stdout
    assert "test_gcs_like.py::test_it needs rlpilot[gcs]: pip install -e '.[gcs]'" in r.stdout, r.stdout
    assert "1 failed" in r.stdout and "No module named" not in r.stdout, r.stdout


def test_rlpilot_tune_without_the_extra_says_which_to_install(tmp_path):
    r = run_hidden(tmp_path, "optuna", "-c", "import hide_modules, sys; from rlpilot.cli import main; "
                   "sys.exit(main(sys.argv[1:]))", "tune", "--study", "s", "--trials", "1",
                   "--storage", f"sqlite:///{tmp_path}/t.db")
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [
        "rlpilot tune: error: rlpilot tune needs rlpilot[tune] (optuna is not installed): "
        "pip install 'rlpilot[tune]' (in a checkout: pip install -e '.[tune]')"], r.stderr
    assert not (tmp_path / "t.db").exists()


@pytest.mark.parametrize("text, line", [
    ("E   ModuleNotFoundError: No module named 'optuna'", "tests/t.py needs rlpilot[tune]: pip install -e '.[tune]'"),
    ("No module named 'sqlalchemy.engine'", "tests/t.py needs rlpilot[tune]: pip install -e '.[tune]'"),
    ("No module named 'jsbsim'", "tests/t.py needs rlpilot[jsbsim]: pip install -e '.[jsbsim]'"),
    ("No module named 'numpy'", None),  # a core dependency: pytest's own report
    ("SyntaxError: invalid syntax", None),
])
def test_the_line_names_the_extra_of_the_missing_module(text, line):
    assert needs_line("tests/t.py", text) == line
    import tomllib
    from pathlib import Path

    declared = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    assert set(EXTRA_OF.values()) <= set(declared)   # every extra named is one pyproject declares
