"""tools/bench_observer.py runs and reports every layout beside its peer (not a timing test:
figures are the benchmark's business)."""

import json
import subprocess
import sys
from pathlib import Path

TOOL = Path(__file__).resolve().parent.parent / "tools" / "bench_observer.py"


def test_it_reports_each_layout_and_the_actor():
    r = subprocess.run([sys.executable, str(TOOL), "--frames", "200", "--repeats", "1", "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(out) == {"long_default", "long_rel", "long_est", "actor"} and all(v > 0 for v in out.values())
    assert "observe, long_default (peer)" in r.stdout
    bad = subprocess.run([sys.executable, str(TOOL), "--frames", "3"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "expected --frames >= 10" in bad.stderr
