"""What a reset of ``rlpilot/Attitude-v0`` does to the 6-DOF plant (rlpilot/models/sixdof/
learning.py): a fresh JSBSim instance with the episode's variation, the trimmed start and
its attitude kick, the actuator lag and the turbulence.

**Variation.** The seed aircraft is rlpilot's own XML (``seed_xml``), so its variation is the
aircraft file's: the mass (``[airframe] mass_kg``), the inertia (Ixx, Iyy, Izz and Ixz by one
factor, so the tensor stays positive definite) and the aero coefficients in the groups of
:data:`AERO_GROUPS` (one factor per group, as FW-JSBGym: most ±10-20 %, the damping
derivatives ±30 %). A JSBSim aircraft's file is the wheel's: its mass varies through its first
point mass (c172p's pilot: mass, inertia and centre of gravity move together); its inertia
and aero are not varied.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from rlpilot.sim.sixdof.actuators import Actuators
from rlpilot.sim.sixdof.fdm import SEED, Settings, set_turbulence
from rlpilot.sim.sixdof.plant import SixDofPlant

POINTMASS = "inertia/pointmass-weight-lbs[0]"
#: group -> (± %, (section, coefficient), ...): the seed aircraft's aero groups
AERO_GROUPS: dict[str, tuple[float, tuple[tuple[str, str], ...]]] = {
    "lift": (10.0, (("aero", "cl0"), ("aero", "cl_alpha"), ("aero", "cl_de"))),
    "drag": (20.0, (("aero", "cd0"), ("aero", "cd_alpha"), ("aero", "cd_de"))),
    "pitch_static": (10.0, (("aero", "cm0"), ("aero", "cm_alpha"))),
    "controls": (10.0, (("aero", "cm_de"), ("lateral", "cl_da"), ("lateral", "cn_da"), ("lateral", "cy_dr"),
                        ("lateral", "cl_dr"), ("lateral", "cn_dr"))),
    "damping": (30.0, (("aero", "cm_q"), ("aero", "cl_q"), ("lateral", "cl_p"), ("lateral", "cl_r"),
                       ("lateral", "cn_p"), ("lateral", "cn_r"))),
    "lateral_static": (15.0, (("lateral", "cy_beta"), ("lateral", "cl_beta"), ("lateral", "cn_beta"))),
}
INERTIA = ("ixx_kg_m2", "iyy_kg_m2", "izz_kg_m2", "ixz_kg_m2")


def draw_aero_groups(rng: np.random.Generator, on: bool) -> dict[str, float]:
    """``aero_<group>_scale`` for each group: 1 ± its % (always drawn, 1.0 where ``on`` is
    False, so the episodes' other draws do not depend on it)."""
    out = {}
    for name, (pct, _) in AERO_GROUPS.items():
        x = float(1.0 + rng.uniform(-1, 1) * pct / 100)
        out[f"aero_{name}_scale"] = x if on else 1.0
    return out


def seed_config(cfg: Any, part: dict[str, Any]) -> Any:
    """The seed aircraft file with the episode's mass, inertia and aero-group scales."""
    m, i = part.get("mass_scale", 1.0), part.get("inertia_scale", 1.0)
    groups = {g: part.get(f"aero_{g}_scale", 1.0) for g in AERO_GROUPS}
    if m == i == 1.0 and all(v == 1.0 for v in groups.values()):
        return cfg
    sections: dict[str, dict[str, float]] = {"airframe": {"mass_kg": cfg.airframe.mass_kg * m}}
    sections["airframe"].update({k: getattr(cfg.airframe, k) * i for k in INERTIA})
    for g, (_, coefs) in AERO_GROUPS.items():
        for sec, name in coefs:
            sections.setdefault(sec, {})[name] = getattr(getattr(cfg, sec), name) * groups[g]
    return cfg.replace(**sections)


class AttitudePlant:
    """The env's plant: ``configure(**scales, gust=...)`` (rl/env.py's reset), then
    :meth:`start` builds and starts the episode's aircraft; ``plant`` is the
    :class:`~rlpilot.sim.sixdof.plant.SixDofPlant` flying."""

    def __init__(self, name: str, cfg: Any):
        self.name, self.cfg, self.rng = name, cfg, None
        self.plant = SixDofPlant(name, cfg, Settings())
        fdm = self.plant.fdm
        self.has_pointmass = name != SEED and bool(fdm.get_property_manager().hasNode(POINTMASS))
        self.pointmass_lbs = fdm[POINTMASS] if self.has_pointmass else 0.0
        self.mass_lbs = fdm["inertia/mass-slugs"] * 32.174
        self.scales: dict[str, Any] = {}

    def configure(self, aero_scale: Any = None, lag_s: float = 0.0, gust: Any = None, **part: Any) -> None:
        self.scales = {"lag_s": lag_s, **part}

    def start(self, part: dict[str, Any], fallback_v: float) -> SixDofPlant:
        """A new JSBSim instance (about 10 ms; a re-trimmed one differs from a fresh one in
        the 13th digit, which check_env's determinism sees) with the episode's variation,
        trimmed at V0 and bank φ0 (level at ``fallback_v`` where that does not trim), the
        pitch kicked by θ0, then the lag and the turbulence."""
        sc = {**self.scales, **part}
        cfg = seed_config(self.cfg, sc) if self.name == SEED else self.cfg
        p = self.plant = SixDofPlant(self.name, cfg, Settings())
        fdm = p.fdm
        p.actuators = Actuators(tuple(replace(s, lag_s=max(s.lag_s, sc.get("lag_s", 0.0))) for s in p.specs),
                                p.dt / p.substeps)
        if self.has_pointmass:
            fdm[POINTMASS] = max(0.0, self.pointmass_lbs + (sc.get("mass_scale", 1.0) - 1.0) * self.mass_lbs)
        try:
            p.reset(sc["v0"], sc["phi0"], turbulence="none")
        except ValueError:
            p.reset(fallback_v, 0.0, turbulence="none")
        if sc.get("theta0"):
            kick_attitude(fdm, sc["theta0"])
        set_turbulence(fdm, sc.get("turbulence", "none"), sc.get("turb_seed", 0))
        return p


def kick_attitude(fdm: Any, dtheta: float) -> None:
    """Rotate the trimmed state's pitch attitude by ``dtheta`` (JSBSim initial condition;
    body velocities, rates, bank and position kept)."""
    g = {k: fdm[p] for k, p in (("u", "velocities/u-fps"), ("v", "velocities/v-fps"), ("w", "velocities/w-fps"),
                                 ("p", "velocities/p-rad_sec"), ("q", "velocities/q-rad_sec"),
                                 ("r", "velocities/r-rad_sec"), ("phi", "attitude/phi-rad"),
                                 ("theta", "attitude/theta-rad"), ("psi", "attitude/psi-rad"),
                                 ("h", "position/h-sl-ft"))}
    for key, value in (("ic/h-sl-ft", g["h"]), ("ic/u-fps", g["u"]), ("ic/v-fps", g["v"]), ("ic/w-fps", g["w"]),
                       ("ic/p-rad_sec", g["p"]), ("ic/q-rad_sec", g["q"]), ("ic/r-rad_sec", g["r"]),
                       ("ic/phi-rad", g["phi"]), ("ic/theta-rad", g["theta"] + dtheta), ("ic/psi-true-rad", g["psi"])):
        fdm[key] = value
    fdm.run_ic()
