"""Fixtures shared by the end-to-end tests: the processes they start (stopped at the end,
their logs printed when a test fails) and a ground station on an ephemeral port."""

from __future__ import annotations

import pytest

from rlpilot.link.gcs import GroundStation

from support import ENV, Procs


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
