"""Many plants × many steps × several controllers in one batched flight, and their figures.

:func:`fly` generalises :func:`rlpilot.evaluate.batch.simulate_batch_many`: one batched
:class:`~rlpilot.sim.plant.Plant` of ``len(controllers) × rows`` aircraft, each controller
on its own block of rows: a policy behind its batched observer (:class:`PolicyRows`),
the PID and the LQR as their vectorised twins (:mod:`rlpilot.autopilot.classical_batch`),
all behind the flight computer's limits, with the runner's initial conditions (servo at
the true plant's trim, previous command at the nominal model's). It also flies gusts and
sensor noise: each row takes the streams the runner draws for its case's seed
(:func:`turbulence_streams`), so a row flies the runner's flight of that case
(tests/test_montecarlo.py compares them). :func:`figures` computes
:func:`~rlpilot.evaluate.metrics.step_metrics`' settling, overshoot, SSE and elevator
travel for every row at once, the same arithmetic; nothing is kept but the figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from rlpilot.autopilot.classical_batch import batch_controller
from rlpilot.autopilot.controllers import ControllerFault
from rlpilot.autopilot.observation import Observer
from rlpilot.models.pitch.mc_observe import rel_observer
from rlpilot.evaluate.metrics import BAND_FRACTION, BAND_MIN_DEG, DEG, SSE_WINDOW_S, ZERO_STEP_RAD
from rlpilot.evaluate.montecarlo import turbulence_draws
from rlpilot.models.pitch.batch import limits_for
from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.disturbance import GustConfig, NoiseConfig
from rlpilot.sim.dynamics import nominal_trim
from rlpilot.sim.pitch_kernel import CompiledStep
from rlpilot.sim.plant import Plant

#: The figures :func:`figures` gives per row (``max_abs_theta_deg``: for the envelope).
ROW_FIGURES = ("settling_time_s", "overshoot_pct", "sse_deg", "elevator_tv_deg_s", "max_abs_theta_deg")


class PolicyRows:
    """A policy flying ``n`` aircraft: its observer batched, its network's forward pass
    (:meth:`Policy.act`'s layers) as float32 matrix products with the bias folded in (each
    layer's input carries a constant 1), block by block of :data:`BLOCK` rows (to stay in
    cache); the action scaled and limited as
    :class:`~rlpilot.autopilot.policy_file.PolicyController` does. The products sum in
    another order than ``act``'s: the actions agree to float32 rounding. ``compiled``:
    the ``default_rel`` observer as a numba loop (:mod:`rlpilot.models.pitch.mc_observe`)
    where numba is there, else the batched :class:`Observer`."""

    BLOCK = 1024

    def __init__(self, policy: Any, n: int, compiled: bool = True):
        self.policy = policy
        self.n = n
        self.observer = Observer(policy.obs_spec, policy.limits.dt_s, n=n)
        self.action, self.limits = policy.action_spec, policy.limits
        self.layers = []
        last = len(policy.weights) - 1
        for i, ((w, b), act) in enumerate(zip(policy.weights, policy.activations)):
            out, inp = w.shape
            keep = i < last  # a hidden layer passes the constant 1 on to the next
            aug = np.zeros((inp + 1, out + keep), np.float32)
            aug[:inp, :out] = w.T
            aug[inp, :out] = b
            if keep:
                aug[inp, out] = 1.0
            self.layers.append((aug, act, out))
        m = min(n, self.BLOCK)
        self.bufs = [np.empty((m, a.shape[0]), np.float32) for a, _, _ in self.layers] + \
            [np.empty((m, self.layers[-1][0].shape[1]), np.float32)]
        self.bufs[0][:, -1] = 1.0
        self.output = policy.output
        self.fast = rel_observer(policy.obs_spec, policy.limits.dt_s, n) if compiled else None
        if self.fast is not None:
            self.x_full = np.empty((n, policy.obs_spec.size + 1), np.float32)
            self.x_full[:, -1] = 1.0
        self.reset()

    def reset(self) -> None:
        """Start every aircraft's observer afresh."""
        self.observer.reset()
        if self.fast is not None:
            self.fast.reset()

    def _layers(self, x: np.ndarray, out: np.ndarray) -> None:
        """The network on one block ``x`` (its last column the constant 1) into ``out``."""
        m = len(x)
        for (aug, act, k), y in zip(self.layers, self.bufs[1:]):
            y = y[:m]
            np.matmul(x, aug, out=y)
            if act == "relu":
                np.maximum(y, 0.0, out=y)  # the constant 1 stays 1
            elif act == "tanh":
                y[:, :k] = np.tanh(y[:, :k])
            x = y
        out[:] = np.tanh(x[:, 0]) if self.output == "tanh" else np.clip(x[:, 0], -1.0, 1.0)

    def forward(self, obs: np.ndarray) -> np.ndarray:
        """Actions in [-1, 1], float64, for ``obs`` (n, d)."""
        out = np.empty(len(obs))
        d = obs.shape[1]
        for s in range(0, len(obs), self.BLOCK):
            m = min(self.BLOCK, len(obs) - s)
            x = self.bufs[0][:m]
            x[:, :d] = obs[s:s + m]
            self._layers(x, out[s:s + m])
        return out

    def command(self, theta: np.ndarray, q: np.ndarray, goal: np.ndarray, previous: np.ndarray) -> np.ndarray:
        if self.fast is not None:  # the compiled observer writes the network's input itself
            self.fast.observe_into(self.x_full, theta, q, goal, previous)
            a = np.empty(self.n)
            for s in range(0, self.n, self.BLOCK):
                self._layers(self.x_full[s:s + self.BLOCK], a[s:s + self.BLOCK])
        else:
            a = self.forward(self.observer.observe(theta, q, goal, previous))
        if not np.isfinite(a).all():
            raise ControllerFault("policy returned a non-finite command")
        return self.action.to_command(a, previous, self.limits)


def batched(controller: Any, n: int) -> Any:
    """The batched twin of a scalar controller (a PolicyController, a PID, an LQR)."""
    policy = getattr(controller, "policy", None)
    if policy is not None and hasattr(policy, "weights"):
        return PolicyRows(policy, n)
    return batch_controller(controller, n)


@dataclass
class Rows:
    """The flights of one batch (per controller): goal, start pitch and rate [rad], the
    plant's aero scale ``(r, 4)`` and servo lag [s], and ``source``: which of the
    turbulence streams (a plant) each row takes."""

    goal: np.ndarray
    theta0: np.ndarray
    q0: np.ndarray
    aero_scale: np.ndarray
    lag_s: np.ndarray
    source: np.ndarray

    def __len__(self) -> int:
        return len(self.goal)


def rows_for(aero_scale: np.ndarray, lag_s: np.ndarray, cases: Sequence[Any]) -> Rows:
    """Every case of ``cases`` on every plant (plant-major: row ``p * len(cases) + s``)."""
    p, s = len(lag_s), len(cases)
    goal = np.array([c.goal_rad for c in cases])
    theta0 = np.radians([c.theta0_deg for c in cases])
    q0 = np.radians([c.q0_deg_s for c in cases])
    return Rows(np.tile(goal, p), np.tile(theta0, p), np.tile(q0, p), np.repeat(aero_scale, s, axis=0),
                np.repeat(lag_s, s), np.repeat(np.arange(p), s))


@dataclass
class Turbulence:
    """Per-source gust normals ``(frames, m)`` and sensor-noise normals ``(frames, 2, m)``:
    the runner's draws, from the gust and noise streams of each source's seed."""

    gust: GustConfig
    noise: NoiseConfig
    gust_normals: np.ndarray
    noise_normals: np.ndarray


def turbulence_streams(seeds: Sequence[int], frames: int, gust: GustConfig, noise: NoiseConfig) -> Turbulence:
    """What :func:`rlpilot.evaluate.runner.simulate` draws for a case of seed ``s`` in
    ``frames`` frames: ``SeedSequence(s).spawn(2)``: the gust stream (the initial state,
    then one normal per frame) and the noise stream (theta's, then q's, per frame)."""
    g, z = turbulence_draws(seeds, frames, gust, noise)
    return Turbulence(gust, noise, g, z)


def fly(controllers: Sequence[Any], rows: Rows, cfg: AircraftConfig, duration_s: float = 6.0,
        turbulence: Turbulence | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Fly ``rows`` with each controller (scalar ones; their batched twins fly). Returns
    the true pitch and the servo position [rad], ``(frames + 1, len(controllers) × len(rows))``,
    controller-major (controller ``k``'s rows are ``k·r … (k+1)·r − 1``)."""
    r, k = len(rows), len(controllers)
    n = r * k
    plant = Plant(cfg, n=n)
    tile = (lambda a: np.tile(a, k))
    plant.reset_some(np.arange(n), tile(rows.theta0), tile(rows.q0),
                     aero_scale=np.tile(rows.aero_scale, (k, 1)), lag_s=tile(rows.lag_s))
    step = CompiledStep(plant)
    ctls = [batched(c, r) for c in controllers]
    fc_limits = limits_for(cfg)
    prev = np.asarray(nominal_trim(cfg)(tile(rows.theta0)), dtype=float)
    goal = tile(rows.goal)
    frames = int(round(duration_s / plant.dt))
    theta = np.empty((frames + 1, n))
    elev = np.empty((frames + 1, n))
    blocks = [slice(i * r, (i + 1) * r) for i in range(k)]
    raw = np.empty(n)
    src = tile(rows.source)
    if turbulence is not None:
        gcfg, ncfg = turbulence.gust, turbulence.noise
        gusty, noisy = gcfg.enabled, ncfg.enabled
        a = math.exp(-cfg.flight_condition.airspeed_m_s * plant.dt / gcfg.length_scale_m)
        b = gcfg.sigma_m_s * math.sqrt(1.0 - a * a)
        v = cfg.flight_condition.airspeed_m_s
        nt, nq = math.radians(ncfg.theta_deg), math.radians(ncfg.q_deg_s)
        w = turbulence.gust_normals[0] * gcfg.sigma_m_s if gusty else None
    else:
        gusty = noisy = False
    for f in range(frames):
        th, qq = plant.theta, plant.q
        theta[f], elev[f] = th, plant.elevator
        if noisy:
            z = turbulence.noise_normals[f]
            th, qq = th + nt * z[0][src], qq + nq * z[1][src]
        for c, blk in zip(ctls, blocks):
            raw[blk] = c.command(th[blk], qq[blk], goal[blk], prev[blk])
        if not np.isfinite(raw).all():
            raise ControllerFault(f"a controller returned a non-finite command at frame {f}")
        prev = fc_limits.apply(raw, prev)
        step(prev, (w / v)[src] if gusty else None)
        if gusty and f + 1 < frames:
            w = a * w + b * turbulence.gust_normals[f + 1]
    theta[frames], elev[frames] = plant.theta, plant.elevator
    return theta, elev


def figures(t: np.ndarray, theta: np.ndarray, elev: np.ndarray, goal: np.ndarray, theta0: np.ndarray
            ) -> dict[str, np.ndarray]:
    """Per row (a column of ``theta``/``elev``, sampled at ``t``): settling time [s] (inf:
    never settled), overshoot [%] (nan: a zero step), SSE [deg], elevator travel [deg/s]
    and the largest |theta| [deg], as :func:`~rlpilot.evaluate.metrics.step_metrics` has them."""
    step = goal - theta0
    zero = np.abs(step) < ZERO_STEP_RAD
    band = np.maximum(math.radians(BAND_MIN_DEG), BAND_FRACTION * np.abs(step))
    err = np.abs(theta - goal)
    outside = err > band
    last = len(t) - 1
    any_out = outside.any(axis=0)
    i = last - np.argmax(outside[::-1], axis=0)
    cols = np.arange(theta.shape[1])
    inner = np.minimum(i, last - 1)
    e0, e1 = err[inner, cols], err[inner + 1, cols]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(e0 != e1, (e0 - band) / (e0 - e1), 1.0)
    settle = t[inner] + frac * (t[inner + 1] - t[inner]) - t[0]
    settle = np.where(~any_out, 0.0, np.where(i == last, np.inf, settle))
    sign = np.where(step >= 0, 1.0, -1.0)
    past = ((theta - goal) * sign).max(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        over = np.where(zero, np.nan, np.maximum(0.0, past) / np.abs(step) * 100.0)
    sel = t >= t[-1] - SSE_WINDOW_S + 1e-9
    sse = np.mean(err[sel], axis=0) * DEG
    duration = float(t[-1] - t[0])
    tv = np.sum(np.abs(np.diff(elev, axis=0)), axis=0) * DEG / duration
    return {"settling_time_s": settle, "overshoot_pct": over, "sse_deg": sse, "elevator_tv_deg_s": tv,
            "max_abs_theta_deg": np.abs(theta).max(axis=0) * DEG}
