"""Disturbances: vertical gusts, sensor noise, aero-coefficient randomisation.

All are off by default and drawn from a ``numpy.random.Generator`` passed in (never a
global one), so a seed fixes every draw.

Gusts: a Dryden-like vertical gust ``w_g`` as a first-order Gauss-Markov process with the
Dryden vertical length scale, exactly discretised at the control period::

    w[k+1] = a*w[k] + sigma*sqrt(1 - a^2)*n[k],   a = exp(-V*dt/L_w),  n ~ N(0, 1)

It enters the dynamics as an angle-of-attack disturbance ``alpha_gust = w_g / V``.
(The full Dryden w-spectrum is second order; the first-order form keeps its variance and
break frequency V/L_w and is the usual simulator simplification.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

Number = Any

RAD = math.pi / 180.0


@dataclass(frozen=True)
class GustConfig:
    """Vertical gust process. ``sigma_m_s`` = 0 switches gusts off."""

    sigma_m_s: float = 0.0
    length_scale_m: float = 100.0

    @property
    def enabled(self) -> bool:
        """True if any aircraft has gusts (``sigma_m_s`` may be a per-aircraft array)."""
        return bool(np.any(np.asarray(self.sigma_m_s) > 0))


@dataclass(frozen=True)
class NoiseConfig:
    """White Gaussian sensor noise on the measured pitch and pitch rate (1-sigma)."""

    theta_deg: float = 0.0
    q_deg_s: float = 0.0

    @property
    def enabled(self) -> bool:
        """True if any aircraft is noisy (the fields may be per-aircraft arrays)."""
        t, q = self.theta_deg, self.q_deg_s
        if type(t) is float and type(q) is float:
            return t > 0 or q > 0
        return bool(np.any(np.asarray(t) > 0) or np.any(np.asarray(q) > 0))


#: Intensities of the low-altitude turbulence model of MIL-F-8785C / MIL-HDBK-1797
#: (sigma_w = 0.1 * W20 with the wind at 20 ft of 15, 30 and 45 kt for light, moderate and
#: severe: 0.77, 1.54 and 2.31 m/s; moderate is kept at the 1.5 m/s every figure since
#: issue 2 was measured with, severe at the 3.0 m/s of a medium-altitude encounter).
GUST_PRESETS = {
    "off": GustConfig(0.0),
    "light": GustConfig(0.77),
    "moderate": GustConfig(1.5),
    "severe": GustConfig(3.0),
}

NOISE_PRESETS = {
    "off": NoiseConfig(0.0, 0.0),
    "low": NoiseConfig(0.02, 0.1),
    "high": NoiseConfig(0.1, 0.5),
}


class GustProcess:
    """Vertical gust state for one aircraft (shape ``()``) or a batch (shape ``(n,)``).

    For a batch, ``cfg.sigma_m_s`` may be a per-aircraft array and :meth:`reset` redraws
    the gusts of some aircraft with new intensities (the batched env's episode resets).
    """

    def __init__(self, cfg: GustConfig, airspeed_m_s: float, dt_s: float,
                 rng: np.random.Generator, n: int | None = None):
        self.cfg = cfg
        self.airspeed = airspeed_m_s
        self.a = math.exp(-airspeed_m_s * dt_s / cfg.length_scale_m)
        self.rng = rng
        self.n = n
        self._set_sigma(cfg.sigma_m_s)
        self.w = self._draw() * cfg.sigma_m_s if self.enabled else (0.0 if n is None else np.zeros(n))

    def _set_sigma(self, sigma_m_s: Number) -> None:
        self.sigma = sigma_m_s
        self.b = sigma_m_s * math.sqrt(1.0 - self.a * self.a)
        self.enabled = bool(np.any(np.asarray(sigma_m_s) > 0))

    def _draw(self) -> Number:
        if self.n is None:
            return float(self.rng.standard_normal())
        return self.rng.standard_normal(self.n)

    def reset(self, idx: np.ndarray, sigma_m_s: Any) -> None:
        """Batch only: aircraft ``idx`` start a new gust history with intensities
        ``sigma_m_s`` (one per index), drawn from the stationary distribution; the others
        go on. Always draws ``len(idx)`` normals (so the stream does not depend on which
        aircraft have gusts)."""
        if self.n is None:
            raise ValueError("expected a batched gust process (n aircraft) for reset(idx, ...)")
        idx = np.asarray(idx)
        sigma = np.broadcast_to(np.asarray(self.sigma, dtype=float), (self.n,)).copy()
        sigma[idx] = sigma_m_s
        self._set_sigma(sigma)
        if not isinstance(self.w, np.ndarray):
            self.w = np.zeros(self.n)
        self.w[idx] = sigma[idx] * self.rng.standard_normal(len(idx))

    def alpha(self) -> Number:
        """Current gust angle of attack [rad]."""
        return self.w / self.airspeed

    def advance(self) -> Number:
        """Step the process one control period; returns the new gust alpha [rad]."""
        if self.enabled:
            self.w = self.a * self.w + self.b * self._draw()
        return self.w / self.airspeed


def sensor_noise(cfg: NoiseConfig, rng: np.random.Generator, n: int | None = None
                 ) -> tuple[Number, Number]:
    """(theta noise [rad], q noise [rad/s]) for one measurement of one aircraft (``n`` None)
    or a batch of ``n``.

    One aircraft: no draw when the noise is off, else two normals (theta, then q). A batch
    (``cfg`` fields may be per-aircraft arrays) always draws ``n`` normals for theta, then
    ``n`` for q, whatever the intensities, so the stream does not depend on them.
    """
    if n is None:
        if not cfg.enabled:
            return 0.0, 0.0
        a, b = rng.standard_normal(2)
        return math.radians(cfg.theta_deg) * float(a), math.radians(cfg.q_deg_s) * float(b)
    theta_rad = np.asarray(cfg.theta_deg, dtype=float) * RAD
    q_rad_s = np.asarray(cfg.q_deg_s, dtype=float) * RAD
    return theta_rad * rng.standard_normal(n), q_rad_s * rng.standard_normal(n)


def draw_aero_scale(rng: np.random.Generator, percent: float, n: int | None = None) -> Number:
    """Per-coefficient multipliers for (cm0, cm_alpha, cm_q, cm_de), uniform in 1 ± percent/100.

    Returns a tuple of 4 floats, or an (n, 4) array for a batch.
    """
    p = percent / 100.0
    if n is None:
        return tuple(float(x) for x in 1.0 + rng.uniform(-p, p, 4))
    return 1.0 + rng.uniform(-p, p, (n, 4))


def draw_aero_corner(rng: np.random.Generator, percent: float) -> tuple[float, float, float, float]:
    """A corner of the randomisation box: every coefficient at 1 ± percent/100 (random signs)."""
    p = percent / 100.0
    return tuple(float(x) for x in 1.0 + p * rng.choice((-1.0, 1.0), 4))
