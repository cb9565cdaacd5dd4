"""The toy's evaluation layer: the pure-pitch scenarios flown on the toy's servo, held to
the toy's own bar (a slower servo settles later: 2.0 s, and 1.5 s for the 5° step)."""

from rlpilot.models.pitch import bar as pitch_bar
from rlpilot.models.pitch import evaluation as pitch

from toy_model import slow

NAME = "toy"
BAR = pitch_bar.Bar(settle_s=2.0, settle_5deg_s=1.5, overshoot_pct=10.0, tv_factor_vs_lqr=3.0)
DEMO_BAR = BAR
monte_carlo = None  # the Monte-Carlo flies the pure-pitch servo


def flights(args, specs, ctls, cfg):
    return pitch.flights(args, specs, ctls, slow(cfg))


def report(results, summary, scenario, label, cfg):
    b = pitch_bar.describe(results, scenario, bar=BAR, summary=summary)
    b["text"] = "toy " + b["text"]
    return [pitch.step_report.format_results(results), b["text"], ""], [(("bar", scenario, label), b)]


def __getattr__(name):  # everything else is the pure-pitch model's (PEP 562)
    return getattr(pitch, name)
