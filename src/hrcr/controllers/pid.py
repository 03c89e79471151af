"""Inverse-dynamics PID (paper eq. 29–31) and Amouri et al.'s gains (Table 2).

a = q̈_d + K_p e + K_d ė + K_i ∫e dt, τ = M̂ a + V̂q̇ + Ĝ. With M̂, V̂, Ĝ equal to the plant,
the error obeys ë + K_d ė + K_p e + K_i ∫e = 0 exactly (see ERRATA).
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..robot import ContinuumRobot
from .base import InverseDynamicsController, per_coordinate
from .law import inverse_dynamics_body, lazy_law

__all__ = ["AMOURI_GAINS", "PAPER_GAINS", "PID", "amouri_pid"]

#: the paper's gains (§7): K_p = 16 1/s², K_d = 8.5 1/s, K_i = 17 1/s³
PAPER_GAINS = {"kp": 16.0, "kd": 8.5, "ki": 17.0}
#: Amouri et al.'s gains (Table 2: k_p = 2.8, k_i = 0.004, k_d = 0.38)
AMOURI_GAINS = {"kp": 2.8, "kd": 0.38, "ki": 0.004}


class PID(InverseDynamicsController):
    """Inverse-dynamics PID controller.

    Parameters
    ----------
    model : ContinuumRobot
        Controller model.
    kp : float or (2N,) array, 1/s² — proportional gain (paper: 16).
    kd : float or (2N,) array, 1/s — derivative gain (paper: 8.5).
    ki : float or (2N,) array, 1/s³ — integral gain (paper: 17); 0 disables.
    """

    name = "pid"
    state_names = ("integral",)
    #: smooth law: 10 ms RK4 steps agree with DOP853 (rtol 1e-10) to ~8e-8 rad on §7.1 and
    #: ~3e-9 rad on the §7.2 paths (benchmarks/bench_simulate.py)
    default_dt = 1e-2

    def __init__(self, model: ContinuumRobot, kp=PAPER_GAINS["kp"], kd=PAPER_GAINS["kd"],
                 ki=PAPER_GAINS["ki"]) -> None:
        super().__init__(model)
        n = self.n_q
        self.kp = per_coordinate("kp", kp, n, positive=False)
        self.kd = per_coordinate("kd", kd, n, positive=False)
        self.ki = per_coordinate("ki", ki, n, positive=False)

    def packed(self) -> np.ndarray:
        return np.concatenate([self.kp, self.kd, self.ki])

    def describe(self) -> dict:
        return {
            "controller": self.name,
            "kp": self.kp.tolist(),
            "kd": self.kd.tolist(),
            "ki": self.ki.tolist(),
        }


def amouri_pid(model: ContinuumRobot) -> PID:
    """The PID of Amouri et al. (Table 2: k_p = 2.8, k_i = 0.004, k_d = 0.38), used in
    section 6 for the model validation, run as the inverse-dynamics PID above."""
    ctrl = PID(model, **AMOURI_GAINS)
    ctrl.name = "amouri_pid"
    return ctrl


@njit(cache=True, inline="always")
def pid_law(g, e, edot, qdd_d, z, a, zdot):
    """a = q̈_d + K_p e + K_d ė + K_i z, ż = e; g = [K_p, K_d, K_i]. Smooth: regime 0."""
    n = e.shape[0]
    for j in range(n):
        a[j] = qdd_d[j] + g[j] * e[j] + g[n + j] * edot[j] + g[2 * n + j] * z[j]
        zdot[j] = e[j]
    return 0


def pid_torque(t, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau, zdot):
    """The compiled law of :class:`PID` (:data:`hrcr.controllers.law.LAW_SIG`)."""
    return inverse_dynamics_body(pid_law, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau,
                                 zdot)


PID.accel_law = pid_law
PID.law = lazy_law(pid_torque)  # compiled when first used
