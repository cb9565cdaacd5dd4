"""The quality bar as code: the nominal check and the off-nominal ranking penalty."""

import math

import numpy as np
import pytest

from rlpilot.evaluate.metrics import StepMetrics
from rlpilot.evaluate.steps import StepResult, Trace
from rlpilot.models.pitch import bar as quality
from rlpilot.models.pitch.scenarios import Case


def result(settle, sse, theta_max_deg=1.0):
    m = StepMetrics(2.0, 0.3, settle, 1.0, sse, 3.0, 0.01, 5.0, 30.0)
    t = np.arange(3) * 0.02
    th = np.radians([0.0, theta_max_deg, 1.0])
    tr = Trace(t, th, np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(2), math.radians(1.0))
    return StepResult("x", "perturbed", Case(2.0), m, tr)


def test_off_nominal_failures_count_settling_and_sse_against_the_bar():
    rs = [result(1.0, 0.01), result(1.6, 0.01), result(1.0, 0.2), result(None, 0.01),
          result(math.inf, 0.01), result(1.5, 0.15)]
    assert quality.off_nominal_failures(rs) == 4  # the last one is exactly on the bar


def test_off_nominal_penalty_is_graded_by_the_failing_fraction():
    good = [result(1.0, 0.01)] * 4
    assert quality.off_nominal_penalty(good) == 0.0
    one = [result(1.0, 0.01)] * 3 + [result(3.0, 0.01)]
    two = [result(1.0, 0.01)] * 2 + [result(3.0, 0.01)] * 2
    # the same worst case (settling capped at +1), but twice the failing cases
    assert quality.off_nominal_penalty(one) == pytest.approx(2 * 0.25 + 1.0)
    assert quality.off_nominal_penalty(two) == pytest.approx(2 * 0.5 + 1.0)
    # leaving the ±10° envelope costs 1 per case
    out = [result(1.0, 0.01)] * 3 + [result(1.0, 0.01, theta_max_deg=10.5)]
    assert quality.off_nominal_penalty(out) == pytest.approx(1.0)
    assert quality.envelope_exits(out) == 1


def test_describe_holds_gusty_and_perturbed_to_the_bar_but_only_reports_turbulent():
    rs = [result(1.0, 0.01), result(1.6, 0.01), result(1.0, 0.01, theta_max_deg=11.0)]
    for sc in ("gusty", "perturbed"):
        d = quality.describe(rs, sc)
        assert d["ok"] is False and d["failing"] == 1 and d["envelope_exits"] == 1
        assert "not met: 2 of 3 cases within, 1 left the envelope" in d["text"]
    assert quality.describe(rs[:1], "gusty")["ok"] is True
    t = quality.describe(rs, "turbulent")
    assert t["ok"] is None and t["failing"] == 1
    assert t["text"].startswith("off-nominal bar: not applied to moderate turbulence (2 of 3")
