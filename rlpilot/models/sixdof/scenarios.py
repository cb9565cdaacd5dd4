"""The 6-DOF model's evaluation scenarios (``rlpilot eval --model 6dof``).

A step case starts trimmed (level, or in a coordinated turn at its start bank) at the middle
of the aircraft's airspeed range (the learning layer's ``v_range_of``; the seed: 50 m/s) and
holds one goal triple (φ_goal, θ_goal, V_goal) for :data:`STEP_S`; a pitch goal is relative to
the start's trimmed pitch θ0, an airspeed goal to its V0 (the level trim pitch at the new
airspeed is held with it, as a pilot flies a speed change in level flight).

============  ==============================================================================
``nominal``   the steps on the nominal aircraft, no turbulence: roll 0 → ±30°, ±45° → ∓45°,
              pitch θ0 ± 5°, airspeed V0 ± 5 m/s, and all three at once (0 → 30°, θ0 + 3°,
              V0 + 5 m/s and 0 → −30°, θ0 − 3°, V0 − 5 m/s) — 10 cases
``perturbed`` four plants drawn from the training task's variation (mass and inertia ±10 %, the
              seed's aero groups, :data:`PERTURBED_LAG_S` actuator lag), each flying roll
              +45 → −45° and the first all-at-once step — 8 cases
``gusty``     the same two steps in JSBSim's light and moderate turbulence (MIL-F-8785C, W20
              25 and 50 ft/s), seeded per case — 4 cases
``bohn``      Bøhn et al.'s protocol (rlpilot/models/sixdof/bohn.py) on :data:`BOHN_EPISODES`
              episodes per turbulence level, none/light/moderate/severe; the 100-episode sets
              are ``python tools/bohn_eval.py``
============  ==============================================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rlpilot.evaluate.runner import pick_scenario
from rlpilot.sim.disturbance import NoiseConfig

STEP_S = 10.0
PERTURBED_LAG_S = 0.05
PERTURBED_SEED = 60601
GUSTY_SEED = 60700
BOHN_EPISODES = 10
LEVELS = ("none", "light", "moderate", "severe")


@dataclass(frozen=True)
class Case:
    """One flight: a step (``kind`` roll/pitch/airspeed/all) from a trimmed start at bank
    ``phi0_deg`` to (φ_goal, θ0 + dθ, V0 + dV), or one Bøhn episode (``kind`` bohn: the
    episode ``seed`` of the protocol's set at ``turbulence``)."""

    label: str
    kind: str
    phi0_deg: float = 0.0
    phi_goal_deg: float = 0.0
    dtheta_deg: float = 0.0
    dv_m_s: float = 0.0
    turbulence: str = "none"
    scales: dict = field(default_factory=dict)  # the plant's variation (episode.py's keys)
    seed: int = 0
    noise: NoiseConfig = field(default_factory=NoiseConfig)

    def to_dict(self) -> dict:
        out = {"label": self.label, "kind": self.kind, "turbulence": self.turbulence, "seed": self.seed}
        if self.kind != "bohn":
            out.update(phi0_deg=self.phi0_deg, phi_goal_deg=self.phi_goal_deg, dtheta_deg=self.dtheta_deg,
                       dv_m_s=self.dv_m_s)
        if self.scales:
            out["scales"] = dict(self.scales)
        return out


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    cases: tuple[Case, ...]
    duration_s: float = STEP_S


STEPS = (("roll 0 -> +30", "roll", 0.0, 30.0, 0.0, 0.0), ("roll 0 -> -30", "roll", 0.0, -30.0, 0.0, 0.0),
         ("roll +45 -> -45", "roll", 45.0, -45.0, 0.0, 0.0), ("roll -45 -> +45", "roll", -45.0, 45.0, 0.0, 0.0),
         ("pitch +5", "pitch", 0.0, 0.0, 5.0, 0.0), ("pitch -5", "pitch", 0.0, 0.0, -5.0, 0.0),
         ("airspeed +5", "airspeed", 0.0, 0.0, 0.0, 5.0), ("airspeed -5", "airspeed", 0.0, 0.0, 0.0, -5.0),
         ("all +30/+3/+5", "all", 0.0, 30.0, 3.0, 5.0), ("all -30/-3/-5", "all", 0.0, -30.0, -3.0, -5.0))
OFF_NOMINAL = (2, 8)  # roll +45 -> -45 and the first all-at-once step


def _step(i: int, label: str = "", **kw) -> Case:
    name, kind, phi0, phig, dth, dv = STEPS[i]
    return Case(f"{name}{label}", kind, phi0, phig, dth, dv, **kw)


def nominal() -> Scenario:
    return Scenario("nominal", "roll, pitch, airspeed and all-at-once steps, nominal aircraft",
                    tuple(_step(i) for i in range(len(STEPS))))


def _plants(k: int) -> list[dict]:
    from rlpilot.models.sixdof.episode import draw_aero_groups

    rng = np.random.default_rng(PERTURBED_SEED)
    out = []
    for _ in range(k):
        d = {"mass_scale": round(float(1 + rng.uniform(-0.1, 0.1)), 4),
             "inertia_scale": round(float(1 + rng.uniform(-0.1, 0.1)), 4), "lag_s": PERTURBED_LAG_S}
        d.update({key: round(v, 4) for key, v in draw_aero_groups(rng, True).items()})
        out.append(d)
    return out


def perturbed() -> Scenario:
    cases = [_step(i, f" (plant {j + 1})", scales=sc, seed=PERTURBED_SEED + j)
             for j, sc in enumerate(_plants(4)) for i in OFF_NOMINAL]
    return Scenario("perturbed", "two steps on four plants of the training variation, 50 ms lag", tuple(cases))


def gusty() -> Scenario:
    cases = [_step(i, f" ({lvl})", turbulence=lvl, seed=GUSTY_SEED + 10 * j + i)
             for j, lvl in enumerate(("light", "moderate")) for i in OFF_NOMINAL]
    return Scenario("gusty", "two steps in JSBSim's light and moderate turbulence", tuple(cases))


def bohn_scenario(episodes: int = BOHN_EPISODES) -> Scenario:
    cases = [Case(f"bohn {lvl} #{k}", "bohn", turbulence=lvl, seed=k) for lvl in LEVELS for k in range(episodes)]
    return Scenario("bohn", f"Bøhn et al.'s protocol, {episodes} episodes per turbulence level", tuple(cases),
                    duration_s=15.0)


SCENARIOS = {"nominal": nominal, "perturbed": perturbed, "gusty": gusty, "bohn": bohn_scenario}
ALL = tuple(SCENARIOS)


def get_scenario(name) -> Scenario:
    return pick_scenario(SCENARIOS, name, Scenario, "a 6dof scenario")
