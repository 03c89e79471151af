"""Compiled dispatch of the controllers' outer laws (one kernel per controller file)."""

from __future__ import annotations

from numba import njit

from .fuzzy import flc_law
from .pid import pid_law
from .smc import smc_law

__all__ = ["outer_law"]


@njit(cache=True)
def outer_law(kind, g, e, edot, qdd_d, z, a, zdot):
    """Commanded acceleration ``a`` and state rate ``zdot`` of controller ``kind``.

    kind: 0 PID (:mod:`.pid`), 1 sliding mode (:mod:`.smc`), 2 fuzzy logic (:mod:`.fuzzy`).
    Returns the law's regime, an integer that is constant on each smooth piece of the law
    (the integrator refines steps across which it changes).
    """
    if kind == 0:
        return pid_law(g, e, edot, qdd_d, z, a, zdot)
    if kind == 1:
        return smc_law(g, e, edot, qdd_d, z, a, zdot)
    if kind == 2:
        return flc_law(g, e, edot, qdd_d, z, a, zdot)
    raise ValueError("unknown controller kind")
