"""Observation layouts and their specs, stored in policy files: what a policy sees.

Read by the training envs and the autopilot alike; the observers that build the
observations are :mod:`rlpilot.autopilot.observation` (which re-exports these names). The
tracking error is ``e = theta_goal - theta`` (positive: the nose must come up). Layouts
of a model with the elevator alone (:class:`ObservationSpec`; angles in degrees where the
seed used degrees):

==============  ================================================================
``seed``        (q [deg/s], e [deg], theta [deg]) — the thesis' final state (§5.4)
``seed_goal``   (q [deg/s], e [deg], theta_goal [deg]) — its first state (§5)
``seed_qdot``   (q [deg/s], e [deg], q_dot [deg/s^2]) — its second state (§5.2)
``default``     (e/2°, q/(20°/s), I/I_max, previous command/limit, theta_goal/10°)
``default_dist`` ``default`` plus d/1°: a low-passed estimate of the pitching-moment
                disturbance, in degrees of equivalent elevator (see below)
``default_rel``  ``default`` with the previous command replaced by its distance from the
                estimated trim of the aircraft being flown, (δe + d - δe_trim(θ))/15°,
                δe_trim the nominal model's: 0 in steady flight on any plant
==============  ================================================================

Layouts of a model with a throttle (:class:`LongObservationSpec`; :func:`spec_class`),
e_V = V_goal − V, "trim" = the nominal model's trim at the goal pair (V_goal, θ_goal),
:mod:`rlpilot.autopilot.trim_table`:

================  ===============================================================
``long_default``  (e/2°, q/(20°/s), I/I_max, e_V/(2 m/s), I_V/I_V_max,
                  (δe_prev − δe_trim)/15°, (throttle_prev − throttle_trim)/0.5,
                  θ_goal/10°, (V_goal − 51 m/s)/9 m/s) — 9 components, clipped to ±5
``long_rel``      ``long_default`` with the elevator term measured from the *estimated*
                  trim of the aircraft being flown, (δe_prev + d − δe_trim(α))/15°: a
                  pitching-moment disturbance observer (:mod:`rlpilot.autopilot.disturbance`),
                  0 in steady flight on any plant; needs α
``long_est``      ``long_rel`` with the throttle term measured from the estimated trim
                  too, (throttle_prev + d_T − throttle_trim)/0.5: an axial-force (thrust)
                  disturbance observer (:class:`~rlpilot.autopilot.disturbance.ThrustObserver`)
                  beside the moment one: the engine's (and drag's) trim error taken
                  out (a mass change leaves a little, see the module); needs α
``long_raw``      (q [deg/s], e [deg], θ [deg], e_V [m/s], V [m/s], δe_prev [deg],
                  throttle_prev) — unscaled, for ablations
================  ===============================================================

The layout names are stored in policy files as they are (``long_*`` included): they are
data, read back by name.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from rlpilot.sim.dynamics import PlantParams

LAYOUTS = {
    "seed": ("q_deg_s", "err_deg", "theta_deg"),
    "seed_goal": ("q_deg_s", "err_deg", "theta_goal_deg"),
    "seed_qdot": ("q_deg_s", "err_deg", "q_dot_deg_s2"),
    "default": ("err_scaled", "q_scaled", "integral_scaled", "cmd_prev_scaled", "goal_scaled"),
    "default_dist": ("err_scaled", "q_scaled", "integral_scaled", "cmd_prev_scaled", "goal_scaled",
                     "dist_scaled"),
    "default_rel": ("err_scaled", "q_scaled", "integral_scaled", "trim_rel_scaled", "goal_scaled"),
}
#: Layouts that carry the disturbance estimate (and so a nominal model).
MODEL_LAYOUTS = ("default_dist", "default_rel")


def nominal_model() -> tuple[float, float, float, float, float]:
    """(k [1/s^2], cm0, cm_alpha, cm_q_eff, cm_de) of the shipped aircraft."""
    p = PlantParams.from_config()
    return (float(p.k_per_s2), float(p.cm0), float(p.cm_alpha), float(p.cm_q_eff), float(p.cm_de))


@dataclass(frozen=True)
class KeyedSpec:
    """What the specs of every layout family have first (the layout and the pitch error's
    scales, in this order: a file's meta keeps it), read back from a policy file's meta
    with unknown keys refused."""

    layout: str = "default"
    err_scale_deg: float = 2.0
    q_scale_deg_s: float = 20.0
    goal_scale_deg: float = 10.0
    cmd_scale_deg: float = 15.0
    int_max_deg_s: float = 3.0
    int_band_deg: float = 1.0

    @classmethod
    def from_dict(cls, d: dict[str, Any]):
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"observation spec: unknown key {unknown[0]!r}; expected {sorted(known)}")
        return cls(**d)


def flies_airspeed(model) -> bool:
    """Whether ``model`` (an :class:`rlpilot.models.Model`) commands a throttle, and so flies
    an airspeed goal: its policies see the pitch-and-airspeed layouts and carry a throttle block."""
    return any(c.name == "throttle" for c in model.commands)


def own_policy_files(model) -> bool:
    """Whether ``model``'s learning layer describes and checks its own policy files
    (``POLICY_OBSERVATION``, ``check_policy_meta``: the 6-DOF model's) rather than the
    engine's pitch and pitch-and-airspeed layouts, which cover the elevator and the throttle
    only: a model with any other command channel."""
    return any(c.name not in ("elevator", "throttle") for c in model.commands)


def flies_long(model) -> bool:
    """Whether ``model``'s policies are the engine's pitch-and-airspeed ones (elevator and
    throttle: the longitudinal model's)."""
    return flies_airspeed(model) and not own_policy_files(model)


def spec_class(model) -> type:
    """The observation spec class of ``model``'s policies (a model with its own policy files:
    its learning layer's ``POLICY_OBSERVATION``)."""
    if own_policy_files(model):
        return model.learning.POLICY_OBSERVATION
    return LongObservationSpec if flies_airspeed(model) else ObservationSpec


@dataclass(frozen=True)
class ObservationSpec(KeyedSpec):
    """An observation layout and its scaling (stored in the policy file)."""

    clip: float = 5.0
    dist_scale_deg: float = 1.0
    dist_tau_s: float = 0.1
    dist_lag_s: float = 0.0
    model: tuple[float, float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ValueError(f"expected observation layout in {sorted(LAYOUTS)}, got {self.layout!r}")
        if self.layout in MODEL_LAYOUTS:
            model = nominal_model() if self.model is None else tuple(float(v) for v in self.model)
            if len(model) != 5 or not all(math.isfinite(v) for v in model) or model[0] <= 0 \
                    or model[4] == 0:
                raise ValueError("expected model = (k > 0, cm0, cm_alpha, cm_q_eff, cm_de != 0), "
                                 f"got {self.model!r}")
            object.__setattr__(self, "model", model)
        if not (self.dist_tau_s >= 0 and self.dist_lag_s >= 0 and self.dist_scale_deg > 0):
            raise ValueError(f"expected dist_tau_s >= 0, dist_lag_s >= 0 and dist_scale_deg > 0, "
                             f"got {self.dist_tau_s!r}, {self.dist_lag_s!r}, {self.dist_scale_deg!r}")

    @property
    def names(self) -> tuple[str, ...]:
        return LAYOUTS[self.layout]

    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def bound(self) -> float:
        """Observation space bound (every component lies in ±bound)."""
        return self.clip if self.layout.startswith("default") else 1000.0

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        if self.layout not in MODEL_LAYOUTS:  # the layouts without an estimator keep the
            for k in ("dist_scale_deg", "dist_tau_s", "dist_lag_s", "model"):  # keys they always had
                d.pop(k)
        else:
            d["model"] = list(self.model)
        return d


LONG_LAYOUTS = {
    "long_default": ("err_scaled", "q_scaled", "integral_scaled", "v_err_scaled", "v_integral_scaled",
                     "elevator_rel_scaled", "throttle_rel_scaled", "goal_scaled", "v_goal_scaled"),
    "long_rel": ("err_scaled", "q_scaled", "integral_scaled", "v_err_scaled", "v_integral_scaled",
                 "elevator_trim_rel_scaled", "throttle_rel_scaled", "goal_scaled", "v_goal_scaled"),
    "long_est": ("err_scaled", "q_scaled", "integral_scaled", "v_err_scaled", "v_integral_scaled",
                 "elevator_trim_rel_scaled", "throttle_trim_rel_scaled", "goal_scaled", "v_goal_scaled"),
    "long_raw": ("q_deg_s", "err_deg", "theta_deg", "v_err_m_s", "airspeed_m_s", "elevator_deg",
                 "throttle"),
}

#: The layouts with the estimators (the moment observer; ``long_est`` also the thrust one).
ESTIMATED = ("long_rel", "long_est")


@dataclass(frozen=True)
class LongObservationSpec(KeyedSpec):
    """A longitudinal observation layout and its scaling (module docstring)."""

    layout: str = "long_default"  # (the fields of KeyedSpec come first, this default aside)
    v_err_scale_m_s: float = 2.0
    v_int_max_m_s_s: float = 5.0
    v_int_band_m_s: float = 2.0
    throttle_scale: float = 0.5
    v_goal_mid_m_s: float = 51.0
    v_goal_scale_m_s: float = 9.0
    clip: float = 5.0
    dist_tau_s: float = 0.2
    model: tuple[float, float, float, float, float] | None = None
    thrust_tau_s: float = 0.5
    axial_model: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.layout not in LONG_LAYOUTS:
            raise ValueError(f"expected a longitudinal observation layout in {sorted(LONG_LAYOUTS)}, "
                             f"got {self.layout!r}")
        bad = [(k, v) for k, v in asdict(self).items() if k not in ("layout", "v_goal_mid_m_s", "model", "axial_model")
               and not (isinstance(v, (int, float)) and v > 0 and math.isfinite(v))]
        if bad:
            raise ValueError(f"expected observation {bad[0][0]} > 0 (finite), got {bad[0][1]!r}")
        if self.layout == "long_est":
            from rlpilot.autopilot.disturbance import long_axial_model

            m = long_axial_model() if self.axial_model is None else self.axial_model
            ok = isinstance(m, (list, tuple)) and len(m) == 15 and all(
                isinstance(v, (int, float)) and math.isfinite(v) for v in m)
            if not ok or not (m[0] > 0 and m[1] > 0 and m[11] > 0 and m[13] > 0 and m[14] >= 0):
                raise ValueError("expected observation axial_model = 15 finite numbers (rho_s/2 > 0, "
                                 f"mass > 0, ..., power > 0, ..., rate > 0, lag >= 0), got {self.axial_model!r:.80}")
            object.__setattr__(self, "axial_model", tuple(float(v) for v in m))
        if self.layout in ESTIMATED:
            from rlpilot.autopilot.disturbance import long_nominal_model

            m = long_nominal_model() if self.model is None else self.model
            ok = isinstance(m, (list, tuple)) and len(m) == 5 and all(
                isinstance(v, (int, float)) and math.isfinite(v) for v in m)
            if not ok or m[0] <= 0 or m[4] == 0:
                raise ValueError("expected observation model = (pitch_coef > 0, cm0, cm_alpha, cm_q_c, "
                                 f"cm_de != 0), got {self.model!r:.80}")
            object.__setattr__(self, "model", tuple(float(v) for v in m))

    names = property(lambda self: LONG_LAYOUTS[self.layout])
    size = property(lambda self: len(LONG_LAYOUTS[self.layout]))
    bound = property(lambda self: self.clip if self.layout != "long_raw" else 1000.0)

    def to_dict(self) -> dict[str, Any]:
        """The layout's keys only: each layout keeps the keys it always had (``long_default``
        none of the estimators', ``long_rel`` the moment observer's)."""
        d = asdict(self)
        if self.layout not in ESTIMATED:
            d.pop("dist_tau_s"), d.pop("model")
        else:
            d["model"] = list(self.model)
        if self.layout != "long_est":
            d.pop("thrust_tau_s"), d.pop("axial_model")
        else:
            d["axial_model"] = list(self.axial_model)
        return d
