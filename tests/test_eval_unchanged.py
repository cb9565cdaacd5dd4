"""The figures hold still: ``rlpilot eval --scenario all --json`` for every controller of
every model prints what tools/golden_eval.py recorded (tests/data/eval_golden.json.gz).

Strings, keys, counts and lists must be equal; numbers equal to 1e-9 relative, so that a
machine whose libm rounds a last bit another way still passes, and a change of behaviour
(a figure that moves by more than rounding) fails naming the key. The runs pin the numeric
kernels (``golden_eval.PINNED``: OpenBLAS's Haswell kernels, numpy without its AVX-512 loops),
so that an AVX2 machine and an AVX-512 one print the same figures."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
import golden_eval  # noqa: E402

REF = golden_eval.load()


def differences(a, b, path="") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}.{k}: only in one" for k in sorted(set(a) ^ set(b))]
        return out + [d for k in sorted(set(a) & set(b)) for d in differences(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} items, expected {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{path}[{i}]")]
    if type(a) is float or type(b) is float:
        if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool) \
                and not isinstance(b, bool) and math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12):
            return []
        return [f"{path}: {a!r}, expected {b!r}"]
    return [] if a == b and type(a) is type(b) else [f"{path}: {a!r}, expected {b!r}"]


def test_the_comparison_sees_a_moved_figure_and_forgives_a_rounding():
    a = {"x": [1.0, {"y": 2.0, "s": "lqr"}]}
    assert differences(a, {"x": [1.0 + 1e-13, {"y": 2.0, "s": "lqr"}]}) == []
    assert differences(a, {"x": [1.0, {"y": 2.001, "s": "lqr"}]}) == [".x[1].y: 2.0, expected 2.001"]
    assert differences(a, {"x": [1.0, {"y": 2.0, "s": "pid"}]}) == [".x[1].s: 'lqr', expected 'pid'"]
    assert differences(a, {"x": [1.0]}) == [".x: 2 items, expected 1"]


def test_the_reference_covers_every_model_and_shipped_policy():
    assert sorted(REF) == sorted(golden_eval.key(m, c) for m, c in golden_eval.RUNS)
    shipped = sorted(p.name for p in (golden_eval.ROOT / golden_eval.POLICIES).glob("*.safetensors"))
    assert sorted(k.split(":")[1] for k in REF if k.endswith(".safetensors")) == shipped


@pytest.mark.parametrize("model,controller", golden_eval.RUNS, ids=[golden_eval.key(*r) for r in golden_eval.RUNS])
def test_eval_prints_the_recorded_figures(model, controller):
    got = golden_eval.run(model, controller)
    diff = differences(got, REF[golden_eval.key(model, controller)])
    assert not diff, f"{len(diff)} figures moved, first: " + "; ".join(diff[:5])
