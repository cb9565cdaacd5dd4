"""Evaluation scenarios: which steps to fly, on which plant, for how long.

Every case starts from level flight in trim (theta = 0, q = 0, the servo at the trim
elevator of the plant being flown) and commands one constant ``theta_goal`` for
``duration_s`` (6 s).

========== =============================================================================
``nominal``  the whole envelope the autopilot flies (±10°), nominal plant, no
             disturbances — 33 cases: from level flight, the seed's goal list (−8 … 4°),
             +5°, +8° and ±9°, ±10°; and steps between two goals away from level
             (:data:`ENVELOPE_STEPS_DEG`: −10° → +10° and back, ±10° → 0°, ±5° → ∓5°,
             ±9° → ±10°, ±8° → ±10°), each started trimmed at its first goal.
``gusty``    the off-nominal goal list (the seed's, +5° and +8°) in light vertical turbulence (σ_w = 0.77 m/s, Dryden-like,
             ``GUST_PRESETS["light"]``) and low sensor noise (0.02°, 0.1°/s); every
             case has its own fixed seed — 19 cases.
``turbulent`` the same, in moderate turbulence (σ_w = 1.5 m/s, ``GUST_PRESETS
             ["moderate"]``): disturbance rejection, measured but held to no
             step-response bar (docs/evaluation.md says why) — 19 cases.
``perturbed`` the same goals on four plants with the moment coefficients scaled
             (``soft``, ``stiff`` corners and two seeded ±20 % draws, see
             :data:`PERTURBATIONS`) and a 50 ms first-order servo lag — 76 cases.
========== =============================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rlpilot.evaluate.runner import pick_scenario
from rlpilot.sim.disturbance import (GUST_PRESETS, NOISE_PRESETS, GustConfig, NoiseConfig,
                                     draw_aero_scale)

#: The seed thesis' evaluation goals (figures 5.21-5.36) [deg] ...
SEED_GOALS_DEG = (-8.0, -7.0, -5.0, -4.0, -3.0, -2.0, -1.5, -1.0, -0.5, 0.0,
                  0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0)
#: ... plus the +5° and +8° steps: the goals of the off-nominal scenarios (gusty,
#: perturbed, turbulent), from level flight.
NOMINAL_GOALS_DEG = SEED_GOALS_DEG + (5.0, 8.0)
#: The nominal scenario's goals from level flight: the above and the edges of the ±10°
#: pitch envelope the autopilot accepts.
ENVELOPE_GOALS_DEG = tuple(sorted(NOMINAL_GOALS_DEG + (-10.0, -9.0, 9.0, 10.0)))
#: (from, to) steps between two goals away from level flight [deg]: the largest step the
#: autopilot can be asked for (−10° → +10°), back to level from each edge, symmetric
#: mid-size steps, and small steps at the edges.
ENVELOPE_STEPS_DEG = ((-10.0, 10.0), (10.0, -10.0), (10.0, 0.0), (-10.0, 0.0), (5.0, -5.0), (-5.0, 5.0),
                      (9.0, 10.0), (-9.0, -10.0), (8.0, 10.0), (-8.0, -10.0))

DURATION_S = 6.0
PERTURBED_SEED = 20240
PERTURBED_LAG_S = 0.05
GUSTY_SEED = 7000


def _seeded_draws(k: int) -> list[tuple[float, float, float, float]]:
    rng = np.random.default_rng(PERTURBED_SEED)
    return [tuple(round(v, 4) for v in draw_aero_scale(rng, 20.0)) for _ in range(k)]


#: (label, scale of (cm0, cm_alpha, cm_q, cm_de)). ``soft``: less stiff, less damped,
#: 20 % less elevator power (sluggish); ``stiff``: stiffer, less damped, 20 % more
#: elevator power (the most oscillatory loop); then two seeded uniform ±20 % draws.
PERTURBATIONS: tuple[tuple[str, tuple[float, float, float, float]], ...] = (
    ("soft", (1.2, 0.8, 0.8, 0.8)),
    ("stiff", (0.8, 1.2, 0.8, 1.2)),
    *((f"draw{i}", s) for i, s in enumerate(_seeded_draws(2))),
)


@dataclass(frozen=True)
class Case:
    """One flight: a goal, a start state and the plant's variations (SI inside)."""

    goal_deg: float
    label: str = "nominal"
    theta0_deg: float = 0.0
    q0_deg_s: float = 0.0
    aero_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    lag_s: float | None = None  # None: the aircraft file's servo lag
    gust: GustConfig = field(default_factory=GustConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    seed: int = 0

    @property
    def goal_rad(self) -> float:
        return math.radians(self.goal_deg)


@dataclass(frozen=True)
class Scenario:
    """A named set of cases flown for ``duration_s`` each."""

    name: str
    description: str
    cases: tuple[Case, ...]
    duration_s: float = DURATION_S

    @property
    def goals_deg(self) -> tuple[float, ...]:
        return tuple(sorted({c.goal_deg for c in self.cases}))


def nominal(goals_deg=ENVELOPE_GOALS_DEG, steps_deg=ENVELOPE_STEPS_DEG) -> Scenario:
    return Scenario("nominal", "steps across the ±10 deg envelope from trimmed flight (level, and "
                    "between two goals), nominal plant, no disturbances",
                    tuple(Case(g) for g in goals_deg)
                    + tuple(Case(g, label=f"from {t0:g}", theta0_deg=t0) for t0, g in steps_deg))


def gusty(goals_deg=NOMINAL_GOALS_DEG, gust: str = "light", noise: str = "low") -> Scenario:
    g, n = GUST_PRESETS[gust], NOISE_PRESETS[noise]
    return Scenario(
        "gusty",
        f"steps with {gust} vertical gusts (sigma {g.sigma_m_s} m/s) and {noise} sensor noise "
        f"({n.theta_deg} deg, {n.q_deg_s} deg/s), seeded",
        tuple(Case(goal, label=f"gust{i}", gust=g, noise=n, seed=GUSTY_SEED + i)
              for i, goal in enumerate(goals_deg)))


def turbulent(goals_deg=NOMINAL_GOALS_DEG) -> Scenario:
    g = gusty(goals_deg, gust="moderate")
    return Scenario("turbulent", g.description, g.cases)


def perturbed(goals_deg=NOMINAL_GOALS_DEG, lag_s: float = PERTURBED_LAG_S) -> Scenario:
    return Scenario(
        "perturbed",
        f"steps on {len(PERTURBATIONS)} plants with moment coefficients scaled up to ±20 % "
        f"and a {lag_s * 1000:.0f} ms servo lag",
        tuple(Case(goal, label=label, aero_scale=scale, lag_s=lag_s)
              for label, scale in PERTURBATIONS for goal in goals_deg))


SCENARIOS = {"nominal": nominal, "gusty": gusty, "perturbed": perturbed, "turbulent": turbulent}


def get_scenario(name: str | Scenario) -> Scenario:
    """The scenario called ``name`` (one of :data:`SCENARIOS`), or ``name`` itself."""
    return pick_scenario(SCENARIOS, name, Scenario)
