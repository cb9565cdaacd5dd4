"""The 6-DOF model's learning layer: ``rlpilot/Attitude-v0``, roll, pitch and airspeed
tracking on JSBSim (the seed aircraft, or ``aircraft="jsbsim:NAME"``), the task part that
:class:`rlpilot.rl.env.AircraftEnv` flies. It passes check_env, and has a vectorised form:
no in-process batch (JSBSim flies one aircraft per ``FGFDMExec``), but N envs in N processes,
gymnasium's ``AsyncVectorEnv`` (:func:`rlpilot.models.sixdof.vector.make_vec_env`; its
``env_factory`` serves SB3's ``SubprocVecEnv`` too). Training presets are not here yet (part
2), so ``rlpilot train`` does not offer this model (``rlpilot.rl.train_config.trainable_models``).

## Description
One JSBSim aircraft (:class:`rlpilot.sim.sixdof.plant.SixDofPlant`) behind rlpilot's four
actuators holds a roll goal φ_goal, a pitch goal θ_goal and an airspeed goal V_goal, drawn
per episode and changed once mid-episode with ``goal_change_prob``; sideslip is held near
zero by the reward (coordination).

## Action Space
``Box(-1, 1, (4,), float32)``: (aileron, elevator, throttle, rudder), all four surfaces
flown by the policy (the reward's sideslip term asks for coordination); with
``rudder="coordinator"`` the fourth action is not flown: the rudder is the cascaded PID's turn
coordinator and yaw damper (:class:`~rlpilot.models.sixdof.pid.TurnCoordinator`, on the
kinematic β), so the policy flies roll, pitch and airspeed on aileron, elevator and throttle,
as Bøhn et al.'s policy flies the X8, which has no rudder.
Aileron, elevator and rudder: the action is the JSBSim norm (±1, the aircraft's own travel);
throttle = (a + 1)/2. rlpilot's actuators (rate limit, lag) come after.

## Observation Space
``Box(-10, 10, (21,), float32)``, only what a flight computer has over MAVLink (ATTITUDE,
VFR_HUD, GLOBAL_POSITION_INT and its own commands): e_φ/30°, e_θ/10°, e_V/5 m/s, p/(60°/s),
q/(30°/s), r/(30°/s), φ/60°, θ/20°, (V − V_mid)/10 m/s, α_k/10°, β_k/10°, the previous action
(4: aileron, elevator, throttle as 2·thr − 1, rudder), φ_goal/60°, θ_goal/20°,
(V_goal − V_mid)/10 m/s, and the three error integrals I_φ/(10°·s), I_θ/(5°·s), I_V/(10 m/s·s)
(e = goal − value; V_mid the middle of the airspeed range). α_k and β_k are kinematic: from
the velocity over the ground in body axes (still air: the aerodynamic ones), as a flight
computer computes them from GLOBAL_POSITION_INT's NED velocity and the attitude
(:func:`kinematic_alpha_beta`). The integrals (:class:`Integrals`) integrate each error
only while it is inside its band (10°, 5°, 3 m/s; conditional integration, no wind-up in
a large step), clipped to ±20°·s, ±10°·s, ±20 m/s·s; they start at 0 and integrate from the
second observation of a flight on.

## Rewards
``default``: −|e_φ|/30° − |e_θ|/10° − |e_V|/5 m/s (the ``phi``, ``theta``, ``v`` blocks, each
weight 1/3), −0.2 |β|/5° and −0.05 Σ|Δa|. (With ``rudder="coordinator"`` the fourth action, not flown, is left out of Σ|Δa|.)
``banded``: the same plus 0.3 × the share of the three
errors inside the evaluation's settling bands (1°, 0.5°, 0.5 m/s; the ``band`` block, the seed's
bonus near the goal per channel). An early end subtracts ``terminal_penalty`` (200 in the training preset ``default``).

## Starting State
Trimmed (:func:`rlpilot.sim.sixdof.trim.trim`) in a coordinated turn at V0 ~ U(V range) and
bank φ0 ~ U(±start_roll_deg), then the attitude kicked by Δθ ~ U(±start_pitch_deg) (JSBSim's
initial condition, body velocities and rates kept). ``reset(options={"phi_goal_deg": ...,
"theta_goal_deg": ..., "v_goal_m_s": ..., "v0_m_s": ..., "phi0_deg": ..., "theta0_deg": ...,
"nominal": True})`` sets an exact case (a goal given switches randomisation off).

## Randomisation (per episode, unless nominal; rlpilot/models/sixdof/episode.py)
The mass (``mass_pct``), the actuator lag (``lag_s_range``, on all four channels) and the
turbulence level, one of none/light/moderate/severe (``turbulence_levels``, JSBSim's Milspec,
seeded from the episode's generator). On the seed aircraft, whose XML rlpilot writes, also the
inertia (``inertia_pct``) and the aero coefficients in groups (``aero_groups``: lift, drag,
static pitch ±10-20 %, controls ±10 %, lateral static ±15 %, damping ±30 %); a JSBSim
aircraft's mass varies through its first point mass (c172p's pilot).

## Episode End
Terminated when |φ| > ``roll_limit_deg`` (90°) or |θ| > ``envelope_deg`` (45°): an
unrecoverable attitude; |α| > the stall limit (the seed's ``[envelope] alpha_max_deg``, 12°,
else ``alpha_limit_deg``, 16°); the airspeed outside [V_min − 12, V_max + 15] m/s, or the
altitude 300 m below the start. Truncated after ``episode_steps`` (1500 = 30 s).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rlpilot.rl.reward import Blocks, total
from rlpilot.rl.task import RAD, TaskConfig

from rlpilot.models.sixdof.aircraft import V_RANGES, Aircraft, aircraft_for, v_range_of
from rlpilot.models.sixdof.episode import AttitudePlant, draw_aero_groups
from rlpilot.models.sixdof.observation import (Integrals, actions_of, body_ground_velocity, kinematic_alpha_beta,
                                               observation, wrap)
from rlpilot.models.sixdof.training import LAYOUT
from rlpilot.sim.sixdof.fdm import SEED, TURBULENCE

N_OBS = 21
RUDDERS = ("policy", "coordinator")


@dataclass(frozen=True)
class AttObservationSpec:
    """The attitude task's one observation layout (module docstring); ``bound`` clips it."""

    bound: float = 10.0

    @property
    def size(self) -> int:
        return N_OBS

    def to_dict(self) -> dict[str, Any]:
        return {"bound": self.bound, "layout": LAYOUT}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "AttObservationSpec":
        return cls(float(d.get("bound", 10.0)))


@dataclass(frozen=True)
class Task(TaskConfig):
    """The attitude task: the shared fields (rl/task.py; ``goal_range_deg`` is the pitch goal
    range, ``envelope_deg`` the pitch limit) and the 6-DOF part (module docstring)."""

    OPTIONS = ("phi_goal_deg", "theta_goal_deg", "v_goal_m_s", "v0_m_s", "phi0_deg", "theta0_deg", "nominal")
    GOALS = ("goal", "phi_goal", "v_goal")

    observation: AttObservationSpec = field(default_factory=AttObservationSpec)
    action_mode: str = "deflection"
    goal_range_deg: tuple[float, float] = (-10.0, 10.0)
    envelope_deg: float = 45.0
    episode_steps: int = 1500
    roll_range_deg: tuple[float, float] = (-60.0, 60.0)
    roll_limit_deg: float = 90.0
    v_goal_range_m_s: tuple[float, float] | None = None
    start_roll_deg: float = 30.0
    start_pitch_deg: float = 5.0
    alpha_limit_deg: float = 16.0
    mass_pct: float = 0.0
    inertia_pct: float = 0.0
    aero_groups: bool = False
    turbulence_levels: tuple[str, ...] = ("none",)
    rudder: str = "policy"  # or "coordinator" (module docstring, "Action Space")

    def check_part(self) -> None:
        if self.rudder not in RUDDERS:
            raise ValueError(f"expected rudder in {', '.join(RUDDERS)}, got {self.rudder!r:.40}")
        lo, hi = self.roll_range_deg
        if not -self.roll_limit_deg < lo <= hi < self.roll_limit_deg:
            raise ValueError(f"expected a roll goal range inside ±{self.roll_limit_deg:g} deg, got {self.roll_range_deg}")
        bad = [t for t in self.turbulence_levels if t not in TURBULENCE]
        if bad or not self.turbulence_levels:
            raise ValueError(f"expected turbulence_levels among {', '.join(TURBULENCE)}, got {self.turbulence_levels}")
        for k in ("mass_pct", "inertia_pct"):
            if not 0 <= getattr(self, k) < 50:
                raise ValueError(f"expected {k} in [0, 50), got {getattr(self, k)!r}")
        get_reward(self.reward)

    def draw_start(self, rng: np.random.Generator, opts: dict[str, Any], v_range: tuple[float, float] = (42.0, 60.0),
                   **ctx: Any) -> tuple[dict[str, Any], bool]:
        got = {"phi_goal_deg": float(rng.uniform(*self.roll_range_deg)),
               "theta_goal_deg": float(rng.uniform(*self.goal_range_deg)),
               "v_goal_m_s": float(rng.uniform(*v_range)), "v0_m_s": float(rng.uniform(*v_range)),
               "phi0_deg": float(rng.uniform(-1, 1) * self.start_roll_deg) if self.start == "random" else 0.0,
               "theta0_deg": float(rng.uniform(-1, 1) * self.start_pitch_deg) if self.start == "random" else 0.0}
        r, e = self.roll_limit_deg, self.envelope_deg
        for key, lo, hi in (("phi_goal_deg", -r, r), ("theta_goal_deg", -e, e), ("v_goal_m_s", 1.0, 150.0),
                            ("v0_m_s", 1.0, 150.0), ("phi0_deg", -60.0, 60.0), ("theta0_deg", -e, e)):
            if key in opts:
                x = float(opts[key])
                if not lo <= x <= hi:
                    raise ValueError(f"expected {key} in [{lo:g}, {hi:g}], got {x!r}")
                got[key] = x
        nominal = bool(opts.get("nominal", False)) or any(k in opts for k in ("phi_goal_deg", "theta_goal_deg",
                                                                              "v_goal_m_s"))
        return {"goal": got["theta_goal_deg"] * RAD, "phi_goal": got["phi_goal_deg"] * RAD,
                "v_goal": got["v_goal_m_s"], "v0": got["v0_m_s"], "phi0": got["phi0_deg"] * RAD,
                "theta0": got["theta0_deg"] * RAD}, nominal

    def draw_scales(self, rng: np.random.Generator, nominal: bool, corner: bool) -> dict[str, Any]:
        mass = 1.0 if nominal or self.mass_pct == 0 else float(1.0 + rng.uniform(-1, 1) * self.mass_pct / 100)
        levels = self.turbulence_levels
        turb = "none" if nominal else str(levels[int(rng.integers(len(levels)))])
        out = {"mass_scale": mass, "turbulence": turb, "turb_seed": int(rng.integers(1, 2**31 - 1))}
        if not nominal and (self.aero_groups or self.inertia_pct):  # the seed's (episode.py)
            out["inertia_scale"] = float(1.0 + rng.uniform(-1, 1) * self.inertia_pct / 100)
            out.update(draw_aero_groups(rng, self.aero_groups))
        return out

    def draw_goals2(self, rng: np.random.Generator, part: dict[str, Any], v_range: tuple[float, float] = (42.0, 60.0),
                    **ctx: Any) -> dict[str, float]:
        return {"goal2": float(rng.uniform(*self.goal_range_deg)) * RAD,
                "phi_goal2": float(rng.uniform(*self.roll_range_deg)) * RAD,
                "v_goal2": float(rng.uniform(*v_range))}


# -- rewards -----------------------------------------------------------------------------------

@dataclass(slots=True)
class RewardInputs:
    err: float  # θ_goal − θ [rad] (what the reward engine scales)
    phi_err: float  # [rad]
    v_err: float  # [m/s]
    beta: float  # [rad]
    action: tuple
    action_prev: tuple


BLOCKS = Blocks({
    "theta": lambda x, e, s, p: -abs(e) / 10.0,
    "phi": lambda x, e, s, p: -abs(x.phi_err * s) / 30.0,
    "v": lambda x, e, s, p: -abs(x.v_err) / 5.0,
    "beta": lambda x, e, s, p: -abs(x.beta * s) / 5.0,
    "action_change": lambda x, e, s, p: -sum(abs(a - b) for a, b in zip(x.action, x.action_prev)),
    # the share of the three errors inside the evaluation's settling bands (1°, 0.5°, 0.5 m/s):
    # the seed's bonus near the goal, per channel
    "band": lambda x, e, s, p: ((abs(x.phi_err * s) < 1.0) + (abs(e) < 0.5) + (abs(x.v_err) < 0.5)) / 3.0,
}, {}, "an attitude reward block")
BLOCKS.presets["default"] = BLOCKS.parse("phi:0.3333,theta:0.3333,v:0.3333,beta:0.2,action_change:0.05")
BLOCKS.presets["banded"] = BLOCKS.parse("phi:0.3333,theta:0.3333,v:0.3333,beta:0.2,action_change:0.05,band:0.3")


def get_reward(name_or_text: str):
    return BLOCKS.get(name_or_text, "an attitude reward preset")


TASK_PRESETS: dict[str, Task] = {
    # random starts and goals, goal changes, mass ±10 %, actuator lag 0..50 ms, all four
    # turbulence levels
    # (on the seed aircraft also inertia ±10 % and its aero groups, episode.py)
    # An early end costs 200: more than the discounted cost of flying on (at γ 0.99 and about
    # −1 a step, −100), so that ending an episode is never the cheaper way out (at 50, TD3 at
    # γ 0.99 learnt to crash within 22 steps).
    "default": Task(mass_pct=10.0, inertia_pct=10.0, aero_groups=True, lag_s_range=(0.0, 0.05),
                    turbulence_levels=tuple(TURBULENCE), terminal_penalty=200.0),
    "default_nominal": Task(goal_change_prob=0.0),
}


def get_task(name: str) -> Task:
    if name not in TASK_PRESETS:
        raise ValueError(f"expected an attitude task preset in {sorted(TASK_PRESETS)}, got {name!r}")
    return TASK_PRESETS[name]


# -- the env part ------------------------------------------------------------------------------

def setup(env: Any) -> None:
    name = env.aircraft_name = env.aircraft.name
    env.v_range = env.task.v_goal_range_m_s or v_range_of(name, env.aircraft.cfg)
    env.v_mid = 0.5 * sum(env.v_range)
    env.alpha_limit = (env.aircraft.envelope.alpha_max_deg if name == SEED else env.task.alpha_limit_deg) * RAD
    env.roll_limit = env.task.roll_limit_deg * RAD
    env.episode_ctx = {"v_range": env.v_range}


def make_plant(env: Any, n: int | None, rng: np.random.Generator) -> AttitudePlant:
    if n is not None:
        raise ValueError(f"expected n=None (no batched 6-DOF env: JSBSim flies one aircraft per FGFDMExec; "
                         f"rlpilot.models.sixdof.vector.make_vec_env runs them in processes), got n={n!r}")
    return AttitudePlant(env.aircraft_name, env.aircraft.cfg)


class _Observer:
    """The env's memory for the observation: the error integrals and the previous action
    (at a flight's start: the trimmed actuator positions, as actions)."""

    def __init__(self, env: Any):
        self.env = env
        self.integrals = Integrals(env.dt)
        self.prev = [0.0, 0.0, 0.0, 0.0]
        self.coordinator = None

    def reset(self) -> None:
        self.integrals.reset()
        pos = self.env.plant.plant.positions
        self.prev = actions_of(pos)
        if self.env.task.rudder == "coordinator":
            from rlpilot.models.sixdof.pid import TurnCoordinator, gains_for

            self.coordinator = TurnCoordinator(gains_for(self.env.aircraft_name), self.env.dt, pos[3])


def make_observer(env: Any, n: int | None) -> _Observer:
    return _Observer(env)


def start(env: Any, ep: Any) -> None:
    """One reset: trimmed at V0 and bank φ0 (level flight at the range's middle where that
    does not trim), the pitch kicked by θ0, the episode's mass, lag and turbulence."""
    env.h0 = env.plant.start(ep.part, env.v_mid).altitude_m
    _read(env)


READ_KEYS = ("phi", "theta", "p", "q", "r", "alpha", "beta", "airspeed_m_s", "altitude_m", "ug", "vg", "wg")


def _read(env: Any) -> None:
    p = env.plant.plant
    env.s = {k: p.read(k) for k in READ_KEYS}


def advance(env: Any, acts: tuple) -> tuple[float, bool]:
    """One step of (aileron, elevator, throttle, rudder) actions: (reward, terminated)."""
    a, e, t, r = acts
    ob = env.observer
    prev = env.action_prev
    if ob.coordinator is not None:  # the rudder is the turn coordinator's, on what a flight computer has
        s = env.s
        r = ob.coordinator.command(s, kinematic_alpha_beta(s["ug"], s["vg"], s["wg"])[1])
        acts, prev = (a, e, t, 0.0), (prev[0], prev[1], prev[2], 0.0)  # the action not flown costs nothing
    env.plant.plant.step(a, e, 0.5 * (t + 1.0), r)
    ob.prev = [a, e, t, r]
    _read(env)
    s = env.s
    x = RewardInputs(env.goal - s["theta"], wrap(env.phi_goal - s["phi"]), env.v_goal - s["airspeed_m_s"], s["beta"],
                     acts, prev)
    reward = float(total(env.reward_plan, x))
    return reward, outside(s, env.h0, env.roll_limit, env.env_limit, env.alpha_limit, env.v_range)


def outside(s: dict[str, float], h0: float, roll_limit: float, pitch_limit: float, alpha_limit: float,
            v_range: tuple[float, float]) -> bool:
    """The episode's end (module docstring, "Episode End"): an unrecoverable attitude, a
    stall, the airspeed out of range or the altitude 300 m below the start ``h0``."""
    lo, hi = v_range
    return bool(abs(s["phi"]) > roll_limit or abs(s["theta"]) > pitch_limit or abs(s["alpha"]) > alpha_limit
                or not lo - 12.0 <= s["airspeed_m_s"] <= hi + 15.0 or s["altitude_m"] < h0 - 300.0)


def goals_changed(env: Any, mask: Any) -> None:
    pass


def observe(env: Any, nt: Any, nq: Any) -> np.ndarray:
    s = env.s
    ob = env.observer
    return observation({**s, "theta": s["theta"] + nt, "q": s["q"] + nq}, (env.phi_goal, env.goal, env.v_goal),
                       ob.prev, ob.integrals, env.v_mid, env.task.observation.bound)


def info(env: Any) -> dict[str, float]:
    s = env.s
    return {"phi_rad": s["phi"], "theta_rad": s["theta"], "airspeed_m_s": s["airspeed_m_s"], "beta_rad": s["beta"],
            "alpha_rad": s["alpha"], "h_m": s["altitude_m"], "phi_goal_rad": env.phi_goal,
            "theta_goal_rad": env.goal, "v_goal_m_s": env.v_goal}


__all__ = ["Aircraft", "aircraft_for", "AttObservationSpec", "Integrals", "kinematic_alpha_beta",
           "body_ground_velocity", "actions_of", "READ_KEYS", "LAYOUT", "BLOCKS", "RewardInputs", "TASK_PRESETS", "Task", "V_RANGES", "get_reward",
           "get_task", "v_range_of", "observation", "POLICY_OBSERVATION", "EVAL_WORKERS", "HYPERPARAMS_COMMENT",
           "LOG_FIGURES", "PRESET_HINT", "PRESET_NOTE", "PRESETS", "TRAIN_PRESETS", "TRAIN_TASK", "TUNE_FIGURES",
           "check_policy_meta", "evaluate", "make_vec_env", "meta_part", "show", "trained_line"]

POLICY_OBSERVATION = AttObservationSpec  # a policy file's observation block (rlpilot/autopilot/layouts.py)

# the training names the engines read from the learning layer (rl/train.py, rl/hyperparams.py)
from rlpilot.models.sixdof.training import (EVAL_WORKERS, HYPERPARAMS_COMMENT, LOG_FIGURES,  # noqa: E402
                                            PRESET_HINT, PRESET_NOTE, PRESETS, TRAIN_PRESETS, TRAIN_TASK,
                                            TUNE_FIGURES, check_policy_meta, evaluate, make_vec_env, meta_part,
                                            show, trained_line)
