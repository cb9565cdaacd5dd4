"""The 6-DOF policy bar and training's ranking, set from the classical baselines of part 1
(``rlpilot eval --model 6dof --compare pid lqr``, nominal steps on the seed aircraft: the LQR
settles roll in 4.36 s worst case, the PID pitch in 1.36 s and airspeed in 6.22 s).

:class:`Bar`: on the ``nominal`` steps, nothing leaves the envelope, every roll, pitch and
airspeed step settles (the all-at-once steps' airspeed, out of the seed's engine's reach at a
climbing 30° turn for both baselines, is not held to it), and the worst settling is within
the bar's times; the all-at-once steps' roll and pitch settle too. :func:`score` is the sum of
the relative excesses (0 when met), an unsettled figure counting as 20 s plus 0.1 s per
settling band of its worst steady error (``sse``, capped at 100 bands: of two candidates
that settle nothing, the closer one ranks first), plus a small tie-breaker on the settling
times; off the nominal plant (``perturbed``, ``gusty``) a case fails when it ends or a roll or
pitch step does not settle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

UNSETTLED_S = 20.0
#: the settling bands of the held figures' channels (figures.py: deg, deg, m/s)
BANDS = {"roll": 1.0, "pitch": 0.5, "airspeed": 0.5}


@dataclass(frozen=True)
class Bar:
    roll_settle_s: float = 4.5
    pitch_settle_s: float = 1.5
    airspeed_settle_s: float = 7.0


#: (step kind, figure, the bar's field): what the bar holds
HELD = (("roll", "roll settle s", "roll_settle_s"), ("pitch", "pitch settle s", "pitch_settle_s"),
        ("airspeed", "airspeed settle s", "airspeed_settle_s"), ("all", "roll settle s", "roll_settle_s"),
        ("all", "pitch settle s", "pitch_settle_s"))


def check(summary: dict[str, Any], bar: Bar = Bar()) -> dict[str, Any]:
    """Each held figure's worst value against its limit, the envelope, and ``ok``."""
    out: dict[str, Any] = {}
    ok = summary.get("ended", 0) == 0
    for kind, fig, field_ in HELD:
        worst = summary.get(kind, {}).get("worst", {}) if kind in summary else {}
        v = worst.get(fig, None)
        lim = getattr(bar, field_)
        met = v is not None and v <= lim
        channel = fig.split()[0]
        sse = worst.get(f"{channel} sse")
        out[f"{kind}: {fig}"] = {"value": v, "limit": lim, "ok": met,
                                 "sse_bands": None if sse is None else float(sse) / BANDS[channel]}
        ok &= met
    out["ended"] = {"value": summary.get("ended", 0), "limit": 0, "ok": summary.get("ended", 0) == 0}
    out["ok"] = bool(ok)
    return out


def score(c: dict[str, Any]) -> float:
    total, tie = 0.0, 0.0
    for k, v in c.items():
        if not isinstance(v, dict) or k == "ended":
            continue
        val = v["value"]
        if val is None:
            bands = v.get("sse_bands")
            val = UNSETTLED_S + 0.1 * (100.0 if bands is None else min(float(bands), 100.0))
        total += max(0.0, val / v["limit"] - 1.0)
        tie += 0.001 * val / v["limit"]
    return total + tie + float(c["ended"]["value"])


def off_nominal_failures(results: Any) -> int:
    """Cases that end or whose roll or pitch step does not settle."""
    return sum(bool(r.figures.get("ended")) or any(r.figures.get(f, 0.0) is None
                                                     for f in ("roll settle s", "pitch settle s"))
               for r in results)


def off_nominal_penalty(results: Any) -> float:
    """5 × the share of failing cases, plus 1 per case that leaves the envelope."""
    n = max(len(results), 1)
    return 5.0 * off_nominal_failures(results) / n + sum(bool(r.figures.get("ended")) for r in results)


def worst_flat(summary: dict[str, Any]) -> dict[str, Any]:
    """The worst of each figure over the step kinds (training's log line; a settling time
    None where any kind's is), and the ended count."""
    out: dict[str, Any] = {"ended": summary.get("ended", 0)}
    for group in summary.values():
        if not (isinstance(group, dict) and "worst" in group):
            continue
        for k, v in group["worst"].items():
            if k.endswith("settle s") and (v is None or (k in out and out[k] is None)):
                out[k] = None
            elif v is not None:
                out[k] = max(out.get(k, v), v)
    return out
