"""The longitudinal model's evaluation scenarios (``rlpilot eval --model longitudinal``).

Every case starts in trimmed level flight (γ = 0) at ``v0_m_s`` on the plant being flown,
the flight computer's previous commands at the nominal model's trim, and flies a sequence
of segments, each with one constant goal pair (θ_goal, V_goal):

============  ==============================================================================
``pitch``     pitch steps at a constant airspeed goal: from level trim at 50 m/s (θ0 = its
              trim pitch) to each of the pitch task's goals −8 … 8°, V_goal = 50 m/s,
              10 s — 19 cases (the bar holds those inside ``holdable_pitch_range``)
``airspeed``  airspeed steps at a constant pitch goal (the start's trim pitch): 45 → 55 → 45
              m/s and the acceptance's 50 → 55 → 45 → 50 m/s, 40 s a segment — 2 cases
``nominal``   ``pitch`` and ``airspeed`` together (the LQR acceptance, the default)
``combined``  both goals at once: (+2°, 55 m/s), (−3°, 45 m/s) from 50 m/s, and back
              to level trim at 50 m/s, 40 s a segment — 2 cases
``perturbed`` four plants (:data:`PERTURBATIONS`: mass ±10 %, thrust ±15 %, moment
              coefficients ±20 %) with a 50 ms servo lag, each flying the pitch steps
              ±2, ±4° and the 50 → 55 → 45 → 50 m/s sequence — 20 cases
``gusty``     light vertical turbulence (σ_w = 0.77 m/s) and low sensor noise on θ, q
              (0.02°, 0.1°/s), the same steps as ``perturbed``, seeded per case — 5 cases
============  ==============================================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from rlpilot.evaluate.runner import pick_scenario
from rlpilot.sim.disturbance import (GUST_PRESETS, NOISE_PRESETS, GustConfig, NoiseConfig,
                                     draw_aero_scale)

#: The pitch goals of the pure-pitch task (its off-nominal scenarios' list) [deg].
NOMINAL_GOALS_DEG = (-8.0, -7.0, -5.0, -4.0, -3.0, -2.0, -1.5, -1.0, -0.5, 0.0,
                     0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 8.0)
PERTURBED_LAG_S = 0.05
PITCH_SEGMENT_S = 10.0
SPEED_SEGMENT_S = 40.0
V_PITCH_M_S = 50.0
#: The airspeed sequences: (start, goals...) [m/s]; the second is the acceptance's.
SPEED_SEQUENCES = ((45.0, 55.0, 45.0), (50.0, 55.0, 45.0, 50.0))
ACCEPTANCE_SEQUENCE = "speed 50-55-45-50"
COMBINED = (("combined up-fast", 50.0, ((2.0, 55.0), (0.0, 50.0))),
            ("combined down-slow", 50.0, ((-3.0, 45.0), (0.0, 50.0))))
OFF_NOMINAL_PITCH_DEG = (-4.0, -2.0, 2.0, 4.0)
PERTURBED_SEED = 20241
GUSTY_SEED = 7100


def _draws(k: int) -> list[tuple[tuple[float, ...], float, float]]:
    rng = np.random.default_rng(PERTURBED_SEED)
    out = []
    for _ in range(k):
        aero = tuple(round(v, 4) for v in draw_aero_scale(rng, 20.0))
        out.append((aero, round(float(rng.uniform(0.9, 1.1)), 4), round(float(rng.uniform(0.85, 1.15)), 4)))
    return out


#: (label, moment-coefficient scales (cm0, cm_α, cm_q, cm_δe), mass scale, thrust scale):
#: ``heavy-weak`` the soft moment corner of the pitch task, 10 % heavier, 15 % less thrust
#: (the slowest climb and the longest speed changes); ``light-strong`` the stiff corner,
#: 10 % lighter, 15 % more thrust; then two seeded uniform draws.
PERTURBATIONS: tuple[tuple[str, tuple[float, ...], float, float], ...] = (
    ("heavy-weak", (1.2, 0.8, 0.8, 0.8), 1.1, 0.85),
    ("light-strong", (0.8, 1.2, 0.8, 1.2), 0.9, 1.15),
    *((f"draw{i}", *d) for i, d in enumerate(_draws(2))),
)


@dataclass(frozen=True)
class Case:
    """One flight: the start airspeed, the goal pairs of its segments (θ_goal [deg] or
    None = the start's trim pitch; V_goal [m/s]) and the plant's variations."""

    label: str
    v0_m_s: float
    segments: tuple[tuple[float | None, float], ...]
    segment_s: float
    kind: str  # pitch | airspeed | combined
    aero_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    mass_scale: float = 1.0
    thrust_scale: float = 1.0
    lag_s: float | None = None
    gust: GustConfig = field(default_factory=GustConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    seed: int = 0

    @property
    def duration_s(self) -> float:
        return self.segment_s * len(self.segments)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    cases: tuple[Case, ...]


def pitch_cases(goals=NOMINAL_GOALS_DEG, **kw) -> list[Case]:
    return [Case(f"pitch {g:+g}", V_PITCH_M_S,
                     ((g, V_PITCH_M_S),), PITCH_SEGMENT_S, "pitch", **kw) for g in goals]


def speed_cases(sequences=SPEED_SEQUENCES, **kw) -> list[Case]:
    return [Case("speed " + "-".join(f"{v:g}" for v in seq), seq[0],
                     tuple((None, v) for v in seq[1:]), SPEED_SEGMENT_S, "airspeed", **kw)
            for seq in sequences]


def pitch() -> Scenario:
    return Scenario("pitch", "pitch steps from level trim at 50 m/s, V_goal 50 m/s, nominal plant",
                        tuple(pitch_cases()))


def airspeed() -> Scenario:
    return Scenario("airspeed", "airspeed steps at the start's trim pitch, nominal plant",
                        tuple(speed_cases()))


def nominal() -> Scenario:
    return Scenario("nominal", "pitch steps and airspeed steps, nominal plant (the LQR acceptance)",
                        pitch().cases + airspeed().cases)


def combined() -> Scenario:
    return Scenario("combined", "pitch and airspeed goals changed together, nominal plant",
                        tuple(Case(label, v0, segs, SPEED_SEGMENT_S, "combined")
                              for label, v0, segs in COMBINED))


def off_nominal_cases(**kw) -> list[Case]:
    return (pitch_cases(OFF_NOMINAL_PITCH_DEG, **kw)
            + speed_cases((SPEED_SEQUENCES[1],), **kw))


def perturbed(lag_s: float = PERTURBED_LAG_S) -> Scenario:
    cases = [replace(c, label=f"{c.label} ({label})")
             for label, aero, mass, thrust in PERTURBATIONS
             for c in off_nominal_cases(aero_scale=aero, mass_scale=mass, thrust_scale=thrust, lag_s=lag_s)]
    return Scenario("perturbed", f"{len(PERTURBATIONS)} plants: mass ±10 %, thrust ±15 %, "
                        f"moment coefficients ±20 %, {lag_s * 1000:.0f} ms servo lag", tuple(cases))


def gusty(gust: str = "light", noise: str = "low") -> Scenario:
    g, n = GUST_PRESETS[gust], NOISE_PRESETS[noise]
    cases = [replace(c, gust=g, noise=n, seed=GUSTY_SEED + i) for i, c in enumerate(off_nominal_cases())]
    return Scenario("gusty", f"{gust} vertical turbulence (sigma {g.sigma_m_s} m/s) and {noise} "
                        f"sensor noise ({n.theta_deg} deg, {n.q_deg_s} deg/s), seeded", tuple(cases))


SCENARIOS = {"nominal": nominal, "pitch": pitch, "airspeed": airspeed, "combined": combined,
             "perturbed": perturbed, "gusty": gusty}
#: What ``--scenario all`` flies (``nominal`` is ``pitch`` + ``airspeed``).
ALL = ("nominal", "combined", "perturbed", "gusty")


def get_scenario(name: str | Scenario) -> Scenario:
    """The scenario called ``name`` (one of :data:`SCENARIOS`), or ``name`` itself."""
    return pick_scenario(SCENARIOS, name, Scenario, "a longitudinal scenario")
