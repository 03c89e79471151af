"""Fuzzy-logic controller with inverse dynamics (paper eq. 32, Table 1).

τ = M̂ q̈_f + V̂q̇ + Ĝ, where q̈_f = FLC(e, ė) per coordinate: Mamdani inference over the
rule base of Table 1 with centroid defuzzification (:mod:`.fuzzy_engine`). There is
no feed-forward of q̈_d (as in the paper). The membership functions of Fig. 6 are lost;
the default sets come from the documented tuning in :mod:`.fuzzy_tuning`.
"""

from __future__ import annotations

import numpy as np

from .._borrow import borrowed, keep_alive, matrix_view
from .._jit import njit
from ..robot import ContinuumRobot
from .base import InverseDynamicsController
from .fuzzy_engine import RULES, FuzzySets, flc_eval_ws
from .law import inverse_dynamics_body, lazy_law

__all__ = ["FuzzyLogic"]


class FuzzyLogic(InverseDynamicsController):
    """Fuzzy-logic inverse-dynamics controller.

    Parameters
    ----------
    model : ContinuumRobot
        Controller model.
    sets : FuzzySets, optional
        Membership functions and scaling gains (default :meth:`FuzzySets.paper_tuned`),
        the same for every coordinate.
    k_e, k_edot, k_u : float, optional
        Override the scaling gains of ``sets`` (1/rad, s/rad, rad/s²).
    """

    name = "flc"
    #: with kink refinement, 10 ms RK4 steps agree with DOP853 (rtol 1e-10) to ~3e-7 rad
    #: on §7.1 and ~1e-8 rad on the §7.2 paths (benchmarks/bench_simulate.py)
    default_dt = 1e-2

    def __init__(self, model: ContinuumRobot, sets: FuzzySets | None = None, *,
                 k_e: float | None = None, k_edot: float | None = None,
                 k_u: float | None = None) -> None:
        super().__init__(model)
        self.sets = FuzzySets.paper_tuned() if sets is None else sets
        if not isinstance(self.sets, FuzzySets):
            raise TypeError(f"sets must be FuzzySets, got {type(self.sets).__name__}")
        scale = {k: float(v) for k, v in (("k_e", k_e), ("k_edot", k_edot), ("k_u", k_u))
                 if v is not None}
        if scale:
            from dataclasses import replace

            self.sets = replace(self.sets, **scale)
        s = self.sets
        self._packed = np.concatenate(
            [
                [s.k_e, s.k_edot, s.k_u],
                np.ravel(s.e_mf),
                np.ravel(s.edot_mf),
                np.ravel(s.u_mf),
            ]
        )

    def packed(self) -> np.ndarray:
        return self._packed

    def describe(self) -> dict:
        s = self.sets
        return {
            "controller": self.name,
            "e_peaks": list(s.e_peaks),
            "edot_peaks": list(s.edot_peaks),
            "u_peaks": list(s.u_peaks),
            "k_e": s.k_e,
            "k_edot": s.k_edot,
            "k_u": s.k_u,
        }


@njit(cache=True)
def flc_law(g, e, edot, qdd_d, z, a, zdot):
    """a_j = FLC(e_j, ė_j) for every coordinate; g from :meth:`FuzzyLogic.packed`; the rule
    table is Table 1 (a compile-time constant). Returns the regime: every min/max choice of
    the inference (the output is smooth while it stays the same)."""
    # (5, 4) views of g without numba's reshape call (it costs more than a rule here)
    e_mf = matrix_view(g, 3, 5, 4)
    edot_mf = matrix_view(g, 23, 5, 4)
    u_mf = matrix_view(g, 43, 5, 4)
    own_f = np.empty(235)
    own_i = np.empty(26, dtype=np.int64)
    # borrowed: no atomic reference counting in the calls below
    fws = borrowed(own_f)
    iws = borrowed(own_i)
    regime = 0
    for j in range(e.shape[0]):
        a[j] = flc_eval_ws(e[j], edot[j], e_mf, edot_mf, u_mf, RULES, g[0], g[1], g[2], fws,
                           iws)
        regime = regime * 1000003 + iws[20]
    keep_alive(own_f, own_i)
    return regime


def flc_torque(t, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau, zdot):
    """The compiled law of :class:`FuzzyLogic` (:data:`hrcr.controllers.law.LAW_SIG`)."""
    return inverse_dynamics_body(flc_law, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau,
                                 zdot)


FuzzyLogic.accel_law = flc_law
FuzzyLogic.law = lazy_law(flc_torque)  # compiled when first used
