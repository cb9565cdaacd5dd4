"""The plants of a pure-pitch Monte-Carlo: the training uncertainty, drawn plant by plant.

The distribution is the one the shipped policy trains on (the ``default`` task of
rlpilot/rl/task.py, drawn per episode by rlpilot/rl/env.py ``sample_episode``; a test
holds these constants equal to it), widened ``stress``× (``--stress K``):

- the four moment coefficients (cm0, cm_alpha, cm_q, cm_de) each scaled by an
  independent uniform factor in ``1 ± K·20 %`` (:func:`~rlpilot.sim.disturbance.draw_aero_scale`);
- with probability 0.25 a corner plant instead: every coefficient at ``1 ± K·20 %``
  (random signs, :func:`~rlpilot.sim.disturbance.draw_aero_corner`) and the longest servo lag;
- the servo's first-order lag uniform in ``[0, K·50 ms]`` (the corner's: ``K·50 ms``).

Plant ``i`` of master seed ``S`` is drawn from its own generator, ``default_rng([S, i])``,
so any one plant can be drawn (and flown) again alone: :func:`plant_scenario`. Each plant
flies the 33 steps of the ``nominal`` scenario twice: calm (column ``calm``) and in light
turbulence (σ_w 0.77 m/s) with low sensor noise (0.02°, 0.1°/s) (column ``turbulent``),
every step of one plant in the same gust and noise realisation: the runner's streams of
seed ``turbulence_seed[i]`` (its own draw from the plant's generator).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rlpilot.models.pitch.scenarios import Case, Scenario, nominal
from rlpilot.sim.disturbance import GUST_PRESETS, NOISE_PRESETS, draw_aero_corner, draw_aero_scale

#: The training uncertainty of the shipped pure-pitch policy (rl/task.py, preset ``default``).
TRAIN_AERO_PCT = 20.0
TRAIN_CORNER_PROB = 0.25
TRAIN_LAG_S = (0.0, 0.05)
#: The turbulent column: the ``gusty`` scenario's light turbulence and low sensor noise.
GUST = GUST_PRESETS["light"]
NOISE = NOISE_PRESETS["low"]
COLUMNS = ("calm", "turbulent")


@dataclass(frozen=True)
class Distribution:
    """The uncertainty the plants are drawn from: training's, ``stress`` times wider."""

    stress: float = 1.0
    aero_pct: float = TRAIN_AERO_PCT
    corner_prob: float = TRAIN_CORNER_PROB
    lag_s: tuple[float, float] = TRAIN_LAG_S

    def __post_init__(self) -> None:
        if not (self.stress > 0 and self.stress * self.aero_pct < 100.0):
            raise ValueError(f"expected a stress factor > 0 that keeps every coefficient's sign (K x "
                             f"{self.aero_pct:g} % < 100 %), got {self.stress!r}")

    @property
    def pct(self) -> float:
        """The half-width of the coefficient scale [%]."""
        return self.stress * self.aero_pct

    @property
    def lag_range_s(self) -> tuple[float, float]:
        return (self.stress * self.lag_s[0], self.stress * self.lag_s[1])

    def to_dict(self) -> dict:
        """The distribution as the JSON states it."""
        lo, hi = self.lag_range_s
        return {
            "stress": self.stress,
            "aero_scale": {"coefficients": ["cm0", "cm_alpha", "cm_q", "cm_de"],
                           "uniform_pct": self.pct, "independent": True},
            "corner": {"probability": self.corner_prob,
                       "what": f"every coefficient at 1 ± {self.pct:g} % (random signs), servo lag {hi:g} s"},
            "servo_lag_s": {"uniform": [lo, hi]},
            "training": {"aero_pct": self.aero_pct, "corner_prob": self.corner_prob,
                         "lag_s": list(self.lag_s)},
            "turbulent_column": {"gust_sigma_m_s": GUST.sigma_m_s, "gust_length_scale_m": GUST.length_scale_m,
                                 "noise_theta_deg": NOISE.theta_deg, "noise_q_deg_s": NOISE.q_deg_s},
            "seeding": "plant i of master seed S: numpy default_rng([S, i])",
        }

    def text(self) -> str:
        lo, hi = self.lag_range_s
        return (f"moment coefficients x U(1 ± {self.pct:g} %) each, {self.corner_prob:g} corners "
                f"(all at ±{self.pct:g} %, lag {hi * 1000:g} ms), servo lag U({lo * 1000:g}, {hi * 1000:g}) ms"
                f"; stress {self.stress:g}x training")


@dataclass(frozen=True)
class Plants:
    """``n`` drawn plants: their coefficient scales ``(n, 4)``, servo lags, which are
    corners, their turbulence seeds, and the master seed and indices they came from."""

    seed: int
    index: np.ndarray
    aero_scale: np.ndarray
    lag_s: np.ndarray
    corner: np.ndarray
    turbulence_seed: np.ndarray

    def __len__(self) -> int:
        return len(self.index)

    def take(self, sel) -> "Plants":
        """The plants at positions ``sel`` (a slice or indices)."""
        return Plants(self.seed, self.index[sel], self.aero_scale[sel], self.lag_s[sel],
                      self.corner[sel], self.turbulence_seed[sel])


def draw_one(dist: Distribution, seed: int, i: int) -> tuple[tuple[float, ...], float, bool, int]:
    """(aero scale, servo lag [s], corner?, turbulence seed) of plant ``i`` of ``seed``,
    drawn as the training env draws an episode's plant (rl/env.py ``sample_episode``)."""
    rng = np.random.default_rng([int(seed), int(i)])
    scale = draw_aero_scale(rng, dist.pct)
    corner = bool(dist.corner_prob > 0 and rng.uniform() < dist.corner_prob)
    if corner:
        scale = draw_aero_corner(rng, dist.pct)
    lo, hi = dist.lag_range_s
    lag = float(rng.uniform(lo, hi))
    if corner:
        lag = hi
    return scale, lag, corner, int(rng.integers(0, 2**62))


def draw_plants(n: int, seed: int = 0, dist: Distribution = Distribution(), first: int = 0) -> Plants:
    """Plants ``first … first + n - 1`` of master seed ``seed``."""
    if n < 1:
        raise ValueError(f"expected at least 1 plant, got {n}")
    draws = [draw_one(dist, seed, i) for i in range(first, first + n)]
    return Plants(int(seed), np.arange(first, first + n), np.array([d[0] for d in draws]),
                  np.array([d[1] for d in draws]), np.array([d[2] for d in draws]),
                  np.array([d[3] for d in draws], dtype=np.int64))


def steps() -> tuple[Case, ...]:
    """The steps every plant flies: the ``nominal`` scenario's 33 cases."""
    return nominal().cases


def plant_scenario(seed: int, i: int, dist: Distribution = Distribution(), column: str = "calm") -> Scenario:
    """Plant ``i`` of ``seed`` as a :class:`~rlpilot.evaluate.scenarios.Scenario` the normal
    runner flies (``rlpilot eval --monte-carlo-case I``): the nominal steps on that plant,
    in the column's conditions."""
    if column not in COLUMNS:
        raise ValueError(f"expected a column in {', '.join(COLUMNS)}, got {column!r}")
    scale, lag, corner, tseed = draw_one(dist, seed, i)
    turb = column == "turbulent"
    extra = {"gust": GUST, "noise": NOISE, "seed": tseed} if turb else {}
    cases = tuple(Case(c.goal_deg, label=c.label, theta0_deg=c.theta0_deg, q0_deg_s=c.q0_deg_s,
                       aero_scale=tuple(float(x) for x in scale), lag_s=lag, **extra) for c in steps())
    desc = (f"Monte-Carlo plant {i} of seed {seed} ({'corner, ' if corner else ''}aero x "
            f"{', '.join(f'{x:.4f}' for x in scale)}, lag {lag * 1000:.1f} ms), {column}")
    return Scenario(f"mc{i}_{column}", desc, cases)
