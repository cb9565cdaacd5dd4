"""Many longitudinal plants × the ``nominal`` cases × several controllers in one batched
flight, and each plant's figures: the Monte-Carlo's twin of flying a plant's scenario
through the runner (rlpilot/evaluate/runner.py ``run_scenario``) and taking
``montecarlo.plant_figures`` of it.

:func:`fly_plants` groups the cases by their length (the pitch steps: 500 frames; each
airspeed sequence its own) and flies each group as one batched
:class:`~rlpilot.sim.longitudinal.LongPlant` of ``controllers × plants × cases`` aircraft,
every controller as its batched twin (:mod:`rlpilot.models.longitudinal.mc_batch`) behind
the flight computer's limits, from the runner's start (the true plant trimmed in level
flight at the case's airspeed, the previous commands at the nominal trim table's). Gusts
and sensor noise are the runner's draws: every case of a plant takes the streams of the
plant's turbulence seed (``SeedSequence(seed).spawn(2)``: the gust's, the noise's), so a
row flies the runner's flight of its case. Each segment's figures are taken as
:func:`~rlpilot.models.longitudinal.segments.segment_metrics` takes them (the same
arithmetic, over the rows at once) when the segment ends; nothing else is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from rlpilot.autopilot.limits import ElevatorLimits, ThrottleLimits
from rlpilot.autopilot.trim_table import trim_table
from rlpilot.evaluate.metrics import BAND_FRACTION, BAND_MIN_DEG, DEG, ZERO_STEP_RAD
from rlpilot.evaluate.montecarlo import turbulence_draws
from rlpilot.models.longitudinal.mc_batch import (BatchLongLQR, BatchLongPID, LongLQR, LongPID, air_data, gust_rows,
                                                 limit_rows, limits_tuple)
from rlpilot.models.longitudinal.mc_policy import BatchLongPolicy, LongPolicyController
from rlpilot.models.longitudinal.segments import PITCH_STEP_MIN_DEG, SPEED_STEP_MIN_M_S, SSE_WINDOW_S
from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.disturbance import GustConfig, NoiseConfig
from rlpilot.sim.longitudinal import LongPlant
from rlpilot.sim.actuator import ServoParams, ThrottleParams
from rlpilot.sim.longitudinal.kernel import CONSTS, STATE, consts, step
from rlpilot.sim.longitudinal.trim import holdable_pitch_range

#: A segment's figures (:func:`segment_figures`), and what a plant's are made of.
SEGMENT_FIGURES = ("kind_pitch", "kind_both", "theta_settle_s", "theta_overshoot_pct", "theta_sse_deg",
                   "v_sse_m_s", "v_dev_max_m_s", "elevator_tv_deg_s", "throttle_tv_per_s", "max_abs_theta")


@dataclass
class Plants:
    """The plants of one batch: moment-coefficient scales ``(p, 4)``, mass, thrust, servo
    lag and turbulence seed ``(p,)``."""

    aero_scale: np.ndarray
    mass_scale: np.ndarray
    thrust_scale: np.ndarray
    lag_s: np.ndarray
    turbulence_seed: np.ndarray

    @classmethod
    def of(cls, draws: Sequence[dict[str, Any]]) -> "Plants":
        """From ``montecarlo.draw_one`` dicts."""
        return cls(np.array([d["aero_scale"] for d in draws], dtype=float),
                   np.array([d["mass_scale"] for d in draws], dtype=float),
                   np.array([d["thrust_scale"] for d in draws], dtype=float),
                   np.array([d["lag_s"] for d in draws], dtype=float),
                   np.array([d["turbulence_seed"] for d in draws], dtype=np.int64))

    def __len__(self) -> int:
        return len(self.lag_s)


@dataclass
class Streams:
    """Per plant the runner's gust normals ``(frames, p)`` and noise normals ``(frames, 2, p)``."""

    gust: GustConfig
    noise: NoiseConfig
    gust_normals: np.ndarray
    noise_normals: np.ndarray


def streams(seeds: Sequence[int], frames: int, gust: GustConfig, noise: NoiseConfig) -> Streams:
    """What :func:`rlpilot.evaluate.runner.simulate` draws for a case of seed ``s`` in
    ``frames`` frames: the gust stream (its initial state, then one normal per frame) and
    the noise stream (θ's, then q's, per frame)."""
    g, z = turbulence_draws(seeds, frames, gust, noise)
    return Streams(gust, noise, g, z)


def segment_figures(t: np.ndarray, theta: np.ndarray, v: np.ndarray, elev: np.ndarray, thr: np.ndarray,
                    theta_goal: np.ndarray, v_goal: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`~rlpilot.models.longitudinal.segments.segment_metrics`' figures of every row
    (``theta`` etc. ``(rows, samples)`` at the segment's times ``t``): the kind, pitch
    settling (inf: never), overshoot (nan: none), SSE, airspeed SSE, airspeed deviation
    (nan: the airspeed steps), both travels, and the largest |θ| [rad]."""
    rows = np.arange(theta.shape[0])
    last = theta.shape[1] - 1
    th0 = theta[:, 0]
    th_step = (theta_goal - th0) * DEG
    v_step = v_goal - v[:, 0]
    th_steps = np.abs(th_step) >= PITCH_STEP_MIN_DEG
    v_steps = np.abs(v_step) >= SPEED_STEP_MIN_M_S
    step = theta_goal - th0
    band = np.maximum(math.radians(BAND_MIN_DEG), BAND_FRACTION * np.abs(step))
    err = np.abs(theta - theta_goal[:, None])
    outside = err > band[:, None]
    i = last - np.argmax(outside[:, ::-1], axis=1)
    inner = np.minimum(i, last - 1)
    e0, e1 = err[rows, inner], err[rows, inner + 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(e0 != e1, (e0 - band) / (e0 - e1), 1.0)
    settle = t[inner] + frac * (t[inner + 1] - t[inner]) - t[0]
    settle = np.where(~outside.any(axis=1), 0.0, np.where(i == last, np.inf, settle))
    past = ((theta - theta_goal[:, None]) * np.copysign(1.0, step)[:, None]).max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        over = np.where(0.0 > past, 0.0, past) / np.abs(step) * 100.0
    over = np.where(th_steps & (np.abs(step) >= ZERO_STEP_RAD), over, np.nan)
    sel = t >= t[-1] - SSE_WINDOW_S + 1e-9
    j0 = int(np.argmax(sel))
    duration = float(t[-1] - t[0])
    # the sums one row at a time, over contiguous 1-D arrays: numpy's pairwise sums as the runner's
    mean = (lambda x, g: np.array([np.mean(np.abs(r[j0:] - gi)) for r, gi in zip(x, g)]))
    travel = (lambda x: np.array([np.sum(np.abs(np.diff(r))) for r in x]))
    return {
        "kind_pitch": th_steps & ~v_steps, "kind_both": th_steps & v_steps,
        "theta_settle_s": settle, "theta_overshoot_pct": over,
        "theta_sse_deg": mean(theta, theta_goal) * DEG, "v_sse_m_s": mean(v, v_goal),
        "v_dev_max_m_s": np.where(v_steps, np.nan, np.abs(v - v_goal[:, None]).max(axis=1)),
        "elevator_tv_deg_s": travel(elev) * DEG / duration, "throttle_tv_per_s": travel(thr) / duration,
        "max_abs_theta": np.abs(theta).max(axis=1),
    }


def fly_group(controllers: Sequence[Any], plants: Plants, cases: Sequence[Any], cfg: AircraftConfig,
              turbulence: Streams | None) -> list[list[dict[str, np.ndarray]]]:
    """Fly ``cases`` (all of one length and one segment length) on every plant with every
    controller. Returns per segment index, per controller, :func:`segment_figures` of its
    ``(plants × cases)`` rows (plant-major)."""
    p, c, k = len(plants), len(cases), len(controllers)
    r = p * c
    n = r * k
    rep = (lambda a: np.tile(np.repeat(a, c, axis=0), (k,) + (1,) * (np.ndim(a) - 1)))
    plant = LongPlant(cfg, n=n, aero_scale=rep(plants.aero_scale), mass_scale=rep(plants.mass_scale),
                      thrust_scale=rep(plants.thrust_scale), lag_s=rep(plants.lag_s))
    v0 = np.tile(np.array([cs.v0_m_s for cs in cases], dtype=float), p * k)
    plant.reset(v0, 0.0)
    hold = np.array(plant.theta, dtype=float)
    tt = trim_table(cfg)
    start = [tt.at(float(a), float(b)) for a, b in zip(v0, hold)]
    pe = np.array([float(x[0]) for x in start])
    pt = np.array([float(x[1]) for x in start])
    per = int(round(cases[0].segment_s / plant.dt))
    segs = len(cases[0].segments)
    frames = per * segs
    goals = []  # per segment: (theta goal [rad], airspeed goal) of every row
    for j in range(segs):
        tg = np.tile(np.array([math.nan if cs.segments[j][0] is None else math.radians(cs.segments[j][0])
                               for cs in cases]), p * k)
        vg = np.tile(np.array([float(cs.segments[j][1]) for cs in cases]), p * k)
        goals.append((np.where(np.isnan(tg), hold, tg), vg))
    ctls = [batched(ct, r) for ct in controllers]
    blocks = [slice(i * r, (i + 1) * r) for i in range(k)]
    fc = limits_tuple(ElevatorLimits.from_config(cfg), ThrottleLimits.from_config(cfg))
    t_s = np.arange(frames + 1) * plant.dt
    buf = np.empty((4, n, per + 1))
    raw_e, raw_t = np.empty(n), np.empty(n)
    src = np.tile(np.arange(p).repeat(c), k)
    gusty = noisy = False
    if turbulence is not None:
        g, z = turbulence.gust, turbulence.noise
        gusty, noisy = g.enabled, z.enabled
        vref = cfg.flight_condition.airspeed_m_s
        a = math.exp(-vref * plant.dt / g.length_scale_m)
        b = g.sigma_m_s * math.sqrt(1.0 - a * a)
        nt, nq = math.radians(z.theta_deg), math.radians(z.q_deg_s)
        w = turbulence.gust_normals[0] * g.sigma_m_s
    # the plant's own step (LongPlant.step's kernel call) on the state held here
    st = np.ascontiguousarray(np.stack([np.asarray(getattr(plant, x), dtype=float) for x in STATE]))
    kc = consts(plant.params, plant.servo, plant.throttle_params, n)
    # the lag gains as one aircraft's plant has them (math.expm1; the batch's np.expm1 may differ by an ulp)
    lags = rep(plants.lag_s)
    kc[CONSTS.index("servo_gain")] = [ServoParams.from_actuator(cfg.actuator, plant.h_step, float(x)).lag_gain
                                      for x in lags]
    kc[CONSTS.index("thr_gain")] = ThrottleParams.from_config(cfg.throttle, plant.h_step).lag_gain
    cmd = np.zeros((5, n))
    cmd[4] = 1.0  # no gust: (alpha, sin, cos) = (0, 0, 1)
    h, sub = plant.h_step, plant.substeps
    v, al = np.empty(n), np.empty(n)
    out: list[list[dict[str, np.ndarray]]] = []
    for f in range(frames + 1):
        seg, col = divmod(f, per)
        q, th = st[2], st[3]
        air_data(st, v, al)
        sample = (th, v, st[6], st[7])
        if f and col == 0:  # the previous segment ends with this sample
            for x, y in zip(buf, sample):
                x[:, per] = y
            tseg = t_s[f - per:f + 1] - t_s[f - per]
            tg, vg = goals[seg - 1]
            out.append([segment_figures(tseg, buf[0, blk], buf[1, blk], buf[2, blk], buf[3, blk], tg[blk],
                                        vg[blk]) for blk in blocks])
        if f == frames:
            break
        for x, y in zip(buf, sample):
            x[:, col] = y
        tg, vg = goals[seg]
        if col == 0:
            for ct, blk in zip(ctls, blocks):
                ct.segment(tg[blk], vg[blk])
        if noisy:
            zf = turbulence.noise_normals[f]
            th, q = th + nt * zf[0][src], q + nq * zf[1][src]
        for ct, blk in zip(ctls, blocks):
            ct.command(th[blk], q[blk], v[blk], al[blk], tg[blk], vg[blk], pe[blk], pt[blk], raw_e[blk], raw_t[blk])
        if not limit_rows(raw_e, raw_t, pe, pt, fc):
            bad = [ct.name for ct, blk in zip(ctls, blocks)
                   if not (np.isfinite(raw_e[blk]).all() and np.isfinite(raw_t[blk]).all())]
            raise ValueError(f"{', '.join(bad)} returned a non-finite command at frame {f}")
        cmd[0], cmd[1] = pe, pt
        if gusty:
            gust_rows(w, vref, src, cmd)
            if f + 1 < frames:
                w = a * w + b * turbulence.gust_normals[f + 1]
        step(st, kc, cmd, h, sub)
    return out


def can_batch(controller: Any) -> bool:
    """Has ``controller`` a batched twin (a LongPID, a LongLQR, a ``long_est`` policy's)?"""
    if isinstance(controller, (LongLQR, LongPID)):
        return True
    return isinstance(controller, LongPolicyController) and controller.observer.spec.layout == "long_est"


def batched(controller: Any, n: int) -> Any:
    """The batched twin of a scalar longitudinal controller (a LongPID, a LongLQR, a policy's)."""
    if isinstance(controller, LongLQR):
        return BatchLongLQR(controller, n)
    if isinstance(controller, LongPID):
        return BatchLongPID(controller, n)
    if isinstance(controller, LongPolicyController):
        return BatchLongPolicy(controller, n)
    raise TypeError(f"expected a LongPID, a LongLQR or a LongPolicyController to batch, got "
                    f"{type(controller).__name__}")


def holdable_deg(cfg: AircraftConfig, plants: Plants, v: float) -> tuple[np.ndarray, np.ndarray]:
    """Each plant's holdable pitch range at ``v`` [deg] (``bar.beyond_segment``'s)."""
    lo, hi = np.empty(len(plants)), np.empty(len(plants))
    for i in range(len(plants)):
        a, b = holdable_pitch_range(cfg, v, tuple(float(x) for x in plants.aero_scale[i]),
                                    float(plants.mass_scale[i]), float(plants.thrust_scale[i]))
        lo[i], hi[i] = math.degrees(a), math.degrees(b)
    return lo, hi


def fly_plants(controllers: Sequence[Any], plants: Plants, cases: Sequence[Any], cfg: AircraftConfig,
               turbulence: Streams | None = None) -> list[dict[str, np.ndarray]]:
    """Every plant's segments with every controller: per controller, each of
    :data:`SEGMENT_FIGURES` as a ``(plants, segments)`` array (the segments in the cases'
    order), and ``beyond`` (a pitch step beyond the plant's holdable pitch) and ``case``
    (which case each segment is of)."""
    offsets = np.cumsum([0] + [len(cs.segments) for cs in cases])
    total = int(offsets[-1])
    k, p = len(controllers), len(plants)
    res = [{f: np.empty((p, total), dtype=bool if f.startswith("kind") else float) for f in SEGMENT_FIGURES}
           for _ in range(k)]
    groups: dict[tuple, list[int]] = {}
    for i, cs in enumerate(cases):
        groups.setdefault((len(cs.segments), cs.segment_s), []).append(i)
    for idx in groups.values():
        flown = fly_group(controllers, plants, [cases[i] for i in idx], cfg, turbulence)
        for j, per_ctl in enumerate(flown):
            cols = offsets[idx] + j
            for kk, figs in enumerate(per_ctl):
                for f, vals in figs.items():
                    res[kk][f][:, cols] = vals.reshape(p, len(idx))
    goal = np.full(total, np.nan)
    speed = np.full(total, np.nan)
    for i, cs in enumerate(cases):
        for j, (g, v) in enumerate(cs.segments):
            goal[offsets[i] + j] = math.nan if g is None else g
            speed[offsets[i] + j] = v
    beyond = np.zeros((p, total), dtype=bool)
    for v in np.unique(speed[~np.isnan(goal)]):
        lo, hi = holdable_deg(cfg, plants, float(v))
        on = ~np.isnan(goal) & (speed == v)
        beyond[:, on] = ~((lo[:, None] <= goal[on]) & (goal[on] <= hi[:, None]))
    case = np.repeat(np.arange(len(cases)), np.diff(offsets))
    for r in res:
        r["beyond"] = beyond & r["kind_pitch"]
        r["case"] = case
    return res


def per_plant(seg: dict[str, np.ndarray], bar: Any) -> dict[str, np.ndarray]:
    """``montecarlo.plant_figures`` of every plant at once from :func:`fly_plants`' segments
    of one controller: each figure its worst segment's (``figure:step`` which), the bar's
    misses and ``within_bar``."""
    pitch = seg["kind_pitch"] | seg["kind_both"]
    held = ~seg["beyond"]
    ninf = -np.inf
    dev = seg["v_dev_max_m_s"]
    vals = {"theta_settle_s": np.where(pitch, seg["theta_settle_s"], ninf),
            "theta_overshoot_pct": np.where(pitch, seg["theta_overshoot_pct"], ninf),
            "theta_sse_deg": seg["theta_sse_deg"],
            "v_sse_m_s": np.where(held, seg["v_sse_m_s"], ninf),
            "v_dev_max_m_s": np.where(pitch & held & ~np.isnan(dev), dev, ninf),
            "elevator_tv_deg_s": seg["elevator_tv_deg_s"], "throttle_tv_per_s": seg["throttle_tv_per_s"]}
    rows = np.arange(len(pitch))
    out: dict[str, np.ndarray] = {}
    for f, v in vals.items():
        j = np.argmax(v, axis=1)
        x = v[rows, j]
        out[f], out[f + ":step"] = (x if f == "theta_settle_s" else np.where(0.0 > x, 0.0, x)), j
    envelope = np.zeros(len(pitch), dtype=bool)
    for c in np.unique(seg["case"]):
        envelope |= seg["max_abs_theta"][:, seg["case"] == c].max(axis=1) >= math.radians(bar.envelope_deg)
    miss = {"settling": (vals["theta_settle_s"] > bar.off_settle_s).any(axis=1),
            "sse": (~(seg["theta_sse_deg"] <= bar.off_sse_deg)).any(axis=1),
            "v_sse": (held & ~(seg["v_sse_m_s"] <= bar.off_v_sse_m_s)).any(axis=1),
            "envelope": envelope}
    out.update({"misses:" + k: v for k, v in miss.items()})
    out["within_bar"] = ~(miss["settling"] | miss["sse"] | miss["v_sse"] | miss["envelope"])
    return out
