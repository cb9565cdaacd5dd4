"""The domination table of a Monte-Carlo run (``rlpilot eval --monte-carlo N --compare ...
--out docs/montecarlo``; tools/render_docs.py renders it into docs/montecarlo.md): the policy
against each classical controller, per figure, at p50, p95 and the worst plant, calm and in
turbulence.

A cell is ``win`` where the policy's figure is lower (every figure here is better lower),
``tie`` where both are at or below the figure's floor (issue 29: an SSE under 0.005°, an
overshoot under 0.5 %) or equal, and ``loses by X`` (the policy's figure less the baseline's)
otherwise; a settling time that never settles is ``never`` (worse than any time).
"""

from __future__ import annotations

import math

#: the figures below which two controllers tie (key -> floor)
FLOORS = {"sse_deg": 0.005, "theta_sse_deg": 0.005, "overshoot_pct": 0.5, "theta_overshoot_pct": 0.5}
LABELS = {"settling_time_s": "settling (s)", "overshoot_pct": "overshoot (%)", "sse_deg": "SSE (°)",
          "elevator_tv_deg_s": "elevator TV (°/s)", "theta_settle_s": "pitch settling (s)",
          "theta_overshoot_pct": "pitch overshoot (%)", "theta_sse_deg": "pitch SSE (°)",
          "v_sse_m_s": "airspeed SSE (m/s)", "v_dev_max_m_s": "airspeed held in pitch steps (m/s)",
          "throttle_tv_per_s": "throttle TV (1/s)"}
POINTS = ("p50", "p95", "worst")
CLASSICAL = ("pid", "pid_seed", "lqr")


def _v(x) -> float:
    return math.inf if x is None else float(x)


def verdict(key: str, mine, theirs) -> str:
    a, b = _v(mine), _v(theirs)
    floor = FLOORS.get(key, 0.0)
    if (a <= floor and b <= floor) or a == b:
        return "tie"
    if a < b:
        return "win"
    return "loses (never)" if math.isinf(a) else f"loses by {a - b:.3g}"


def table(doc: dict) -> list[str]:
    """One row per (column, baseline, figure): the verdict at p50, p95 and worst."""
    out = [f"| {doc['model']}, {doc['plants']:,} plants: policy against | figure | " + " | ".join(POINTS) + " |",
           "|---" * (2 + len(POINTS)) + "|"]
    summary: dict[str, int] = {"win": 0, "tie": 0, "loses": 0}
    for column, res in doc["results"].items():
        names = list(res)
        policies = [n for n in names if n not in CLASSICAL]
        for pol in policies:
            for base in [n for n in names if n in CLASSICAL]:
                for key, stats in res[pol].items():
                    if key == "within_bar":
                        continue
                    cells = [verdict(key, stats[p], res[base][key][p]) for p in POINTS]
                    for c in cells:
                        summary[c.split()[0]] += 1
                    out.append(f"| `{pol}` vs `{base}`, {column} | {LABELS.get(key, key)} | " + " | ".join(cells) + " |")
    out += ["", f"{summary['win']} wins, {summary['tie']} ties, {summary['loses']} losses."]
    return out
