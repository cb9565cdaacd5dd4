"""Fixtures shared by the end-to-end tests: the processes they start (stopped at the end,
their logs printed when a test fails) and a ground station on an ephemeral port. And a
test that needs an extra that is not installed says so in one line (tests/needs_extra.py)."""

from __future__ import annotations

import pytest

from rlpilot.link.gcs import GroundStation

from needs_extra import needs_line
from support import ENV, Procs


def pytest_configure(config):
    if not config.pluginmanager.hasplugin("timeout"):  # pyproject.toml's timeout, the timeout marks
        config.addinivalue_line("markers", "timeout(seconds): pytest-timeout's limit (not installed: no limit)")
        config.issue_config_time_warning(pytest.PytestConfigWarning(
            "pytest-timeout is not installed, the tests run without time limits: pip install -e '.[dev]'"), stacklevel=2)


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector):
    """A module that cannot be imported for want of an extra: the error is one line naming it."""
    rep = yield
    if rep.failed:
        line = needs_line(collector.nodeid, str(rep.longrepr))
        if line:
            rep.longrepr = line
    return rep


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """A test that imports a module of an extra inside it: its failure is that one line."""
    rep = yield
    exc = call.excinfo.value if call.excinfo is not None else None
    if rep.failed and isinstance(exc, ModuleNotFoundError) and exc.name:
        line = needs_line(item.nodeid, f"No module named '{exc.name}'")
        if line:
            rep.longrepr = line
    return rep


@pytest.fixture
def procs(tmp_path):
    ps = Procs(tmp_path, ENV)
    yield ps
    ps.close()
    print(ps.logs())  # pytest shows it only when the test failed


@pytest.fixture
def gs():
    g = GroundStation("udpin:127.0.0.1:0")
    yield g
    g.close()
