"""Sliding-mode controller with a dynamic boundary layer (paper eq. 33–38).

With the paper's error e_s = q − q_d (eq. 34, used internally only; results use
e = q_d − q of eq. 28) and s = λe_s + ė_s (eq. 33), the law eq. 37 is

    τ = M̂(q̈_d − λė_s − μ·sat(s/δ)) + V̂q̇ + Ĝ,

where sat(x) = clip(x, −1, 1) and the boundary-layer width δ is integrated online,
δ̇ = μ − λδ (eq. 38), as a controller state. λ, μ are diagonal (per coordinate).
δ(0) is not given in the paper; the default here is documented in :class:`SlidingMode`.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..robot import ContinuumRobot
from .base import InverseDynamicsController, per_coordinate
from .law import inverse_dynamics_body, lazy_law

__all__ = ["SlidingMode"]

#: default δ(0) (rad/s): the equilibrium μ/λ of eq. 38 for the paper's gains would make
#: δ constant; see :class:`SlidingMode` for the choice.
DELTA0_DEFAULT = 0.1
#: the paper's gains (§7): λ = 3 1/s, μ = 9 rad/s²
PAPER_GAINS = {"lam": 3.0, "mu": 9.0}


class SlidingMode(InverseDynamicsController):
    """Sliding-mode controller with boundary layer.

    Parameters
    ----------
    model : ContinuumRobot
        Controller model.
    lam : float or (2N,) array, 1/s — λ (paper: 3), the sliding-surface slope.
    mu : float or (2N,) array, rad/s² — μ (paper: 9), the switching gain.
    delta0 : float or (2N,) array, rad/s — δ(0) > 0, the initial boundary-layer width.
        The paper does not give it. δ relaxes to μ/λ (= 3 rad/s for the paper's gains)
        with time constant 1/λ. Default 0.1 rad/s: a thin layer at the start that widens
        as the error falls. On the §7.1 step the θ1 metrics hardly depend on it (rise
        1.00–1.04 s, 5 % settling 1.46–1.51 s for δ(0) from 0.01 to 1 rad/s).
    """

    name = "smc"
    state_names = ("delta",)
    #: with kink refinement, 10 ms RK4 steps agree with DOP853 (rtol 1e-10) to ~1.2e-7 rad
    #: on §7.1; on the §7.2 paths to ~4e-6 rad (5 ms: ~5e-7), set by the first 0.1 s, where
    #: the thin initial layer makes the gain μ/δ(0) = 90 1/s (benchmarks/bench_simulate.py)
    default_dt = 1e-2

    def __init__(self, model: ContinuumRobot, lam=PAPER_GAINS["lam"], mu=PAPER_GAINS["mu"],
                 delta0=DELTA0_DEFAULT) -> None:
        super().__init__(model)
        n = self.n_q
        self.lam = per_coordinate("lam", lam, n)
        self.mu = per_coordinate("mu", mu, n)
        self.delta0 = per_coordinate("delta0", delta0, n)

    def initial_state(self) -> np.ndarray:
        return np.array(self.delta0, dtype=np.float64)

    def packed(self) -> np.ndarray:
        return np.concatenate([self.lam, self.mu])

    def sliding_surface(self, e: np.ndarray, edot: np.ndarray) -> np.ndarray:
        """s = λe_s + ė_s with e_s = −e (eq. 33–34), for errors e = q_d − q, (..., 2N)."""
        return -(self.lam * np.asarray(e) + np.asarray(edot))

    def describe(self) -> dict:
        return {
            "controller": self.name,
            "lambda": self.lam.tolist(),
            "mu": self.mu.tolist(),
            "delta0": self.delta0.tolist(),
        }


@njit(cache=True, inline="always")
def smc_law(g, e, edot, qdd_d, z, a, zdot):
    """Eq. 37 acceleration and eq. 38 boundary-layer rate; g = [λ, μ], z = δ.

    Returns the regime: which coordinates are saturated (+/−) or inside the layer.
    """
    n = e.shape[0]
    regime = 0
    for j in range(n):
        lam = g[j]
        mu = g[n + j]
        es = -e[j]
        esd = -edot[j]
        s = lam * es + esd
        d = z[j]
        if d > 0.0:
            x = s / d
            sat = 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
            piece = 2 if x > 1.0 else (0 if x < -1.0 else 1)
        else:
            sat = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
            piece = 2 if s > 0.0 else (0 if s < 0.0 else 1)
        regime = regime * 3 + piece
        a[j] = qdd_d[j] - lam * esd - mu * sat
        zdot[j] = mu - lam * d
    return regime


def smc_torque(t, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau, zdot):
    """The compiled law of :class:`SlidingMode` (:data:`hrcr.controllers.law.LAW_SIG`)."""
    return inverse_dynamics_body(smc_law, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau,
                                 zdot)


SlidingMode.accel_law = smc_law
SlidingMode.law = lazy_law(smc_torque)  # compiled when first used
