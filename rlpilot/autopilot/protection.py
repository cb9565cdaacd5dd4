"""MANUAL envelope protection: the pilot's elevator, until the aircraft is going where
it must not.

In MANUAL the stick moves the elevator directly. Protection bounds that command from
both sides, every frame, and is otherwise invisible:

    elevator = max(min(pilot, nose_up_bound), nose_down_bound)

Each bound is the more conservative of two laws, one per protected output (θ on both
models, and α on the longitudinal one) and per edge:

- **prediction** (the approach): on the nominal model, linear about the current trim,
  fly the candidate command for this frame and then the hardest recovery the elevator
  allows (toward full opposite travel at the rate limit); the candidate is admissible if
  the predicted peak stays within the edge plus ``overshoot`` (θ: the envelope + 0.3°;
  α: the stall limit − 0.3°). The bound is the most pilot-ward admissible command of a
  grid over this frame's rate-limited reach, refined linearly between its neighbours.
  It acts on where the aircraft is going (θ, q, α, the elevator's position), so a fast
  approach is caught early enough for a rate-limited elevator to stop it.
- **hold** (at the edge): a proportional-derivative law about the trim of the edge
  (the pitch LQR's θ gain, more rate damping), ``trim(edge) + Kp (y − edge) + Kd q``: with the stick
  held into the limit the aircraft rests at the edge, smoothly, rather than riding the
  prediction's boundary. It acts within 2° of its edge only (further away its rate term
  would bound a brisk manoeuvre the prediction knows to be safe).

No state, no latch: a stick command away from the limit is inside both bounds and flies
at once (behind the rate limit); protection intervenes in exactly the frames where the
pilot's command lies beyond a bound. Where the two edges' bounds cross (a state no stick
input can make safe both ways), the nose-down bound wins.

The engine is model-free: each model's flight layer (``rlpilot/models/<name>/flight.py``,
``protection``) builds its predictors, outputs and edges from these pieces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.sim.aircraft import AircraftConfig

HORIZON_S = 1.5          # long enough to stop from full authority at the rate limit
THETA_OVERSHOOT_DEG = 0.3  # what the prediction allows beyond the θ envelope
ALPHA_MARGIN_DEG = 0.3   # how far below the stall limit the prediction stops α
ALPHA_HOLD_MARGIN_DEG = 1.0  # where the hold law rests α, below the stall limit
ASSUMED_LAG_S = 0.05     # the servo lag the prediction assumes at least [s]
#: the hold law's pitch-rate gain [s]: more damping than the LQR's 0.36 s, which limit-cycled
#: against the rate limit behind a 50 ms servo lag in a sweep of the stick-held and 1 Hz
#: cases (not part of the tested claim, which is the nominal aircraft)
HOLD_KD_S = 0.6
HOLD_BAND_RAD = math.radians(2.0)  # the hold law bounds the stick within this of its edge
GRID = 25                # candidates across one frame's rate-limited reach


@dataclass(frozen=True)
class Output:
    """One protected output of the linear prediction model: ``y = y0 + c · x``."""

    name: str
    c: np.ndarray
    y0: float


class Predictor:
    """A discrete affine model ``x⁺ = A x + B δ + d`` (δ the elevator [rad], held over a
    period) and its outputs, with every response over the horizon precomputed: the peak
    of an output for K candidate command sequences costs one (K × H)·(H × H) product.

    The servo between command and surface is modelled as the simulator's is: within a
    period it moves at most ``rate_step`` per substep (``substeps`` of them), so a step at
    the rate limit acts, averaged over the period, as a fraction ``a`` of itself; then a
    first-order lag of time constant ``lag_s`` (0: none)."""

    def __init__(self, a: np.ndarray, b: np.ndarray, d: np.ndarray, outputs: list[Output], steps: int,
                 dt_s: float, lag_s: float = 0.0, substeps: int = 2, rate_rad_s: float = math.inf):
        n = a.shape[0]
        self.outputs = outputs
        phi = np.empty((steps, n, n))   # x_k+1 = Φ_k x_0 + Σ_j Γ_{k-j} δ_j + Ψ_k
        psi = np.empty((steps, n))
        gam = np.empty((steps, n))
        p, s, g = np.eye(n), np.zeros(n), b.ravel().copy()
        for k in range(steps):
            p, s = a @ p, a @ s + d
            phi[k], psi[k] = p, s
            gam[k] = g
            g = a @ g
        beta = math.exp(-dt_s / lag_s) if lag_s > 0 else 0.0
        k = np.arange(steps)
        lag = np.where(k[:, None] >= k[None, :], (1.0 - beta) * beta ** np.maximum(k[:, None] - k[None, :], 0), 0.0)
        self.free = [np.einsum("i,kij->kj", o.c, phi) for o in outputs]     # (H, n)
        self.bias = [o.y0 + psi @ o.c for o in outputs]                    # (H,)
        self.toeplitz, self.initial = [], []
        for o in outputs:
            h = gam @ o.c  # impulse response: T[k, j] = h[k - j] for j <= k
            t = np.zeros((steps, steps))
            for i in range(steps):
                t[i, : i + 1] = h[i::-1]
            self.toeplitz.append(t @ lag)
            self.initial.append(t @ (beta ** (k + 1.0)))  # the lagged surface's start, decaying
        self.steps = steps
        self.beta = beta
        self.substep_rad = rate_rad_s * dt_s / substeps
        self.substeps = substeps

    def effective(self, seqs: np.ndarray, previous: float) -> np.ndarray:
        """The period-averaged servo input of each command sequence (rate-limited substeps)."""
        before = np.empty_like(seqs)
        before[:, 0] = previous
        before[:, 1:] = seqs[:, :-1]
        diff = seqs - before
        mag = np.abs(diff)
        frac = np.ones_like(mag)
        moving = mag > 1e-12
        i = np.arange(1, self.substeps + 1, dtype=float)
        frac[moving] = np.minimum(i[None, :] * self.substep_rad, mag[moving][:, None]).mean(axis=1) / mag[moving]
        return before + frac * diff

    def peaks(self, x0: np.ndarray, seqs: np.ndarray, previous: float, surface: float,
              sign: float) -> list[np.ndarray]:
        """For each output, the extreme (``sign`` +1: largest, -1: smallest) value over the
        horizon of each row of ``seqs`` (K × H command sequences), from state ``x0`` with
        the last command ``previous`` and the (lagged) surface at ``surface``."""
        u = self.effective(seqs, previous)
        out = []
        for free, bias, t, g in zip(self.free, self.bias, self.toeplitz, self.initial):
            y = u @ t.T + (free @ x0 + bias + g * surface)[None, :]
            out.append(y.max(axis=1) if sign > 0 else y.min(axis=1))
        return out

    def surface(self, surface: float, command: float) -> float:
        """The lag's surface estimate after one period of ``command``."""
        return self.beta * surface + (1.0 - self.beta) * command


@dataclass(frozen=True)
class Edge:
    """The limits of one output for this frame: [lo, hi], and where the hold law rests it."""

    lo: float
    hi: float
    lo_rest: float
    hi_rest: float


class EnvelopeProtection:
    """Bounds a MANUAL elevator command (see the module docstring).

    ``model(m) -> (predictor, x0, trim_at, values)``: the prediction model for this frame's
    measurement, its state, ``trim_at(name, y) -> elevator`` that holds output ``name``
    at ``y``, and each output's value now; ``edges(m) -> {name: Edge}``; ``kp``, ``kd``: the hold law's gains [rad/rad,
    rad/(rad/s)]."""

    def __init__(self, limits: ElevatorLimits, model: Callable[[Any], tuple[Predictor, np.ndarray, Callable]],
                 edges: Callable[[Any], dict[str, Edge]], kp: float, kd: float):
        self.limits = limits
        self.model = model
        self.edges = edges
        self.kp, self.kd = float(kp), float(kd)
        self.active = False
        self.last_bounds = (-math.inf, math.inf)
        self.surface: float | None = None   # the lagged surface estimate (None: at the command)
        self._pred: Predictor | None = None
        self._upper_half = True

    def observe(self, command: float) -> None:
        """The command flown this frame, in any mode: keeps the servo-lag estimate current."""
        pred = self._pred
        if pred is None or pred.beta == 0.0:
            self.surface = None
            return
        self.surface = pred.surface(command if self.surface is None else self.surface, command)

    def bounds(self, m: Any, previous: float) -> tuple[float, float]:
        """(nose-down bound, nose-up bound) on this frame's elevator [rad]: the command must
        be ≥ the first (it keeps the nose from going too high) and ≤ the second."""
        pred, x0, trim_at, values = self.model(m)
        self._pred = pred
        edges = self.edges(m)
        th = edges["theta"]
        self._upper_half = values["theta"] >= 0.5 * (th.lo_rest + th.hi_rest)
        lim = self.limits
        step = lim.max_step_rad
        lo_c, hi_c = max(-lim.limit_rad, previous - step), min(lim.limit_rad, previous + step)
        cands = np.linspace(lo_c, hi_c, GRID)
        q = float(getattr(m, "q_rad_s"))
        down, up = -math.inf, math.inf
        for sign in (1.0, -1.0):  # +1: the upper edges (recover nose down), -1: the lower ones
            seqs = _recovery(cands, step, lim.limit_rad, sign, pred.steps)
            peaks = pred.peaks(x0, seqs, previous, self.surface if self.surface is not None else previous, sign)
            for out, peak in zip(pred.outputs, peaks):
                e = edges[out.name]
                edge = e.hi if sign > 0 else e.lo
                rest = e.hi_rest if sign > 0 else e.lo_rest
                y = values[out.name]
                near = (y - rest) * sign > -HOLD_BAND_RAD  # the hold law acts near its edge only
                hold = trim_at(out.name, rest) + self.kp * (y - rest) + self.kd * q if near else -sign * math.inf
                feas = _admissible(cands, peak, edge, sign)
                if sign > 0:
                    down = max(down, hold, feas)
                else:
                    up = min(up, hold, feas)
        self.last_bounds = (down, up)
        return down, up

    def limit(self, pilot: float, m: Any, previous: float) -> tuple[float, bool]:
        """The protected command (before the elevator limits) and whether protection acted."""
        down, up = self.bounds(m, previous)
        if down > up:  # no command is safe both ways: the edge the aircraft is nearer wins
            cmd = down if self._upper_half else up
        else:
            cmd = max(min(pilot, up), down)
        if not math.isfinite(cmd):
            raise ValueError(f"expected a finite protected elevator, got {cmd!r}")
        self.active = cmd != pilot
        return cmd, self.active


def _recovery(cands: np.ndarray, step: float, limit: float, toward: float, n: int) -> np.ndarray:
    """K × H elevator sequences: each candidate for the first period, then toward
    ``toward`` × full travel at the rate limit (the hardest recovery the servo allows)."""
    k = np.arange(n, dtype=float)
    return np.clip(cands[:, None] + toward * step * k[None, :], -limit, limit)


def _admissible(cands: np.ndarray, peak: np.ndarray, edge: float, sign: float) -> float:
    """The most pilot-ward admissible candidate, refined linearly: for the upper edge
    (``sign`` +1) the smallest candidate whose peak ≤ edge (peaks fall as candidates rise),
    for the lower one the largest whose trough ≥ edge. ±inf when every candidate is
    admissible (no bound); the safest candidate when none is."""
    ok = peak <= edge if sign > 0 else peak >= edge
    if ok.all():
        return -math.inf if sign > 0 else math.inf
    if not ok.any():
        return float(cands[-1] if sign > 0 else cands[0])
    if sign > 0:
        i = int(np.argmax(ok))            # first admissible (candidates ascending)
        a, b = cands[i - 1], cands[i]
        pa, pb = peak[i - 1], peak[i]
    else:
        i = len(ok) - 1 - int(np.argmax(ok[::-1]))   # last admissible
        a, b = cands[i + 1], cands[i]
        pa, pb = peak[i + 1], peak[i]
    if pa == pb:
        return float(b)
    return float(a + (b - a) * (edge - pa) / (pb - pa))


# ---------------------------------------------------------------------- for the models' protections
#: (each model's flight layer builds its own: ``rlpilot/models/<name>/flight.py`` ``protection``)
def discrete_model(a: np.ndarray, b: np.ndarray, c: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZOH of x' = A x + B u + c (c as a second, constant input)."""
    from rlpilot.autopilot.classical_design import discretise

    ad, bd = discretise(a, np.column_stack([b, c]), dt)
    return ad, bd[:, :1], bd[:, 1]


def assumed_servo(cfg: AircraftConfig) -> dict[str, float]:
    """The servo as the prediction assumes it: the aircraft's rate limit and substeps, and
    a lag of at least :data:`ASSUMED_LAG_S` (the flight computer cannot know the servo's)."""
    act = cfg.actuator
    return {"dt_s": cfg.timing.dt_s, "lag_s": max(act.lag_s, ASSUMED_LAG_S),
            "substeps": cfg.timing.physics_substeps, "rate_rad_s": act.rate_limit_rad_s}


def hold_gains(cfg: AircraftConfig | None = None) -> tuple[float, float]:
    """(Kp, Kd) of the hold law: the pitch LQR's θ gain (elevator positive nose down, so
    Kp = -K_θ) and :data:`HOLD_KD_S`."""
    from rlpilot.autopilot.classical import LQR

    return -float(LQR.design(cfg).gain[0]), HOLD_KD_S
