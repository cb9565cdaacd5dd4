"""The 6-DOF attitude env vectorised in processes: N workers, each one
:class:`rlpilot.rl.env.AircraftEnv` (``model="6dof"``) with its own JSBSim ``FGFDMExec``.

JSBSim flies one aircraft per ``FGFDMExec``, so this model has no in-process batched env
(learning.py's ``make_plant`` refuses ``n``); :func:`make_vec_env` gives gymnasium's own
:class:`gymnasium.vector.AsyncVectorEnv` instead::

    from contextlib import closing
    from rlpilot.models.sixdof.vector import make_vec_env
    with closing(make_vec_env(4, aircraft="jsbsim:c172p", seed=0)) as envs:
        obs, info = envs.reset()                 # obs: (4, 19) float32
        obs, r, term, trunc, info = envs.step(envs.action_space.sample())

gymnasium's vector envs are no context managers: ``closing`` (or ``try``/``finally``) closes
the workers.

The workers start with the ``spawn`` context: each is a fresh interpreter that imports only
what the factory needs and inherits nothing of the parent's: no torch thread pool or CUDA
state (forking a process that has started OpenMP threads can deadlock the child, and CUDA
cannot be initialised again in a forked child), no JSBSim ``FGFDMExec``, no open files.
``forkserver`` is as safe on Linux but absent on Windows and, unless modules are preloaded
into its one global server, no faster; ``fork`` is unsafe once the parent has threads. The
price is the start: each worker imports numpy, gymnasium, jsbsim and rlpilot before it builds
its aircraft (about a second on a 2-core machine, the imports most of it), once per vector
env. Spawned workers import the parent's ``__main__``: a script that makes a vector env needs
the usual ``if __name__ == "__main__":`` guard. AsyncVectorEnv builds one env in the parent too
(``env_fns[0]()``, for the spaces) and closes it, so a bad aircraft, task or override raises
there, in the parent, as the scalar env's one-line ValueError.

Seeding: with ``seed``, worker ``i`` resets its env once with ``seed + i`` as it is built
(stable-baselines3's ``make_vec_env`` convention), so a later ``envs.reset()`` without a seed
is reproducible; ``envs.reset(seed=s)`` seeds worker ``i`` with ``s + i`` (gymnasium). The
batched action space is seeded with ``seed`` too. Episodes end and restart inside the
workers (gymnasium's next-step autoreset).

Speed (``python tools/bench_sim.py --model 6dof``): each vector step costs the parent 0.15 ms
of CPU with one worker, 0.2 with two, 0.35 with four (pipes, pickling, merging the info
dicts), measured on a 2-core machine, where the aggregate stayed near 3,500 steps/s for
n = 1, 2 and 4, a quarter of one in-process env (77 µs a step): it pays where cores are free.

stable-baselines3: :func:`env_factory` returns the picklable callable both use, so
``stable_baselines3.common.vec_env.SubprocVecEnv([env_factory(aircraft, task, seed=s + i)
for i in range(n)], start_method="spawn")`` is the same set of workers as an SB3 ``VecEnv``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium

CONTEXT = "spawn"  # module docstring: why not fork or forkserver


@dataclass(frozen=True)
class EnvFactory:
    """Builds one ``AircraftEnv(model="6dof", aircraft=..., task=..., **overrides)`` (reset
    once with ``seed`` when that is given); plain data, so it pickles into a worker."""

    aircraft: str = "seed"
    task: Any = "default"
    seed: int | None = None
    overrides: dict[str, Any] = field(default_factory=dict)

    def __call__(self) -> gymnasium.Env:
        from rlpilot.rl.env import AircraftEnv

        env = AircraftEnv(model="6dof", aircraft=self.aircraft, task=self.task, **self.overrides)
        if self.seed is not None:
            env.reset(seed=self.seed)
            env.action_space.seed(self.seed)
        return env


def env_factory(aircraft: str = "seed", task: Any = "default", *, seed: int | None = None,
                **overrides: Any) -> EnvFactory:
    """The picklable env builder of one worker (:class:`EnvFactory`), for gymnasium's
    ``AsyncVectorEnv`` and SB3's ``SubprocVecEnv`` alike; ``overrides`` are task fields."""
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ValueError(f"expected seed None or an int >= 0, got {seed!r}")
    return EnvFactory(aircraft, task, seed, dict(overrides))


def make_vec_env(n: int, aircraft: str = "seed", task: Any = "default", seed: int | None = None,
                 **overrides: Any) -> gymnasium.vector.AsyncVectorEnv:
    """``n`` attitude envs in ``n`` spawned processes (module docstring); close it when done
    (``envs.close()``, in a ``finally`` or through ``contextlib.closing``)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"expected n >= 1 workers, got {n!r}")
    fns = [env_factory(aircraft, task, seed=None if seed is None else seed + i, **overrides) for i in range(n)]
    envs = gymnasium.vector.AsyncVectorEnv(fns, context=CONTEXT)
    if seed is not None:
        envs.action_space.seed(seed)
    return envs


__all__ = ["CONTEXT", "EnvFactory", "env_factory", "make_vec_env"]
