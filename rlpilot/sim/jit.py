"""Functions compiled by numba once per process (and cached on disk): the one place the
batched kernels of the Monte-Carlo (the pitch step, its observer, the classical
controllers) are compiled, with the longitudinal kernel's settings (no fastmath: the same
IEEE operations as the Python they were written in)."""

from __future__ import annotations

from typing import Callable

_COMPILED: dict[Callable, Callable] = {}


def compiled(fn: Callable) -> Callable:
    """``fn`` compiled by numba (``njit``, cached, no fastmath), compiled once per process."""
    if fn not in _COMPILED:
        import numba

        _COMPILED[fn] = numba.njit(cache=True, fastmath=False, error_model="numpy")(fn)
    return _COMPILED[fn]
