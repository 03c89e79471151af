"""Your own compiled controller: PD + gravity compensation, registered by one call.

τ = K_p e + K_d ė + Ĝ(q) — no model inversion, so it needs no M̂ or V̂ (they are handed to
every law anyway). The law is a numba cfunc of hrcr's one law signature, so it runs
inside the compiled loop at full speed, and one `register` call makes it available to
scenarios (`controllers = ["pd_gravity"]`, `[controller.pd_gravity]` gains), the CLI and
the app.

Run: python examples/pd_gravity_controller.py
"""

import numpy as np

import hrcr
from hrcr.controllers import Controller, Gain, compiled_law, per_coordinate, register
from hrcr.simulate import simulate
from hrcr.trajectories import StepReference


@compiled_law
def pd_gravity_law(t, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau, zdot):
    n = q.shape[0]
    for j in range(n):  # g = [K_p (n), K_d (n)], N·m/rad and N·m·s/rad
        tau[j] = g[j] * (q_d[j] - q[j]) + g[n + j] * (qd_d[j] - qd[j]) + G[j]
    return 0  # a smooth law: one regime


class PDGravity(Controller):
    """τ = K_p e + K_d ė + Ĝ(q)."""

    name = "pd_gravity"
    law = pd_gravity_law

    def __init__(self, model, kp=2.0, kd=1.0):
        super().__init__(model)
        self.kp = per_coordinate("kp", kp, self.n_q)
        self.kd = per_coordinate("kd", kd, self.n_q)

    def packed(self):
        return np.concatenate([self.kp, self.kd])

    def describe(self):
        return {"controller": self.name, "kp": self.kp.tolist(), "kd": self.kd.tolist()}


if "pd_gravity" not in hrcr.controllers.REGISTRY:
    register("pd_gravity", PDGravity, "PD + gravity compensation", gains=(
        Gain("kp", "nm_rad", 2.0, "K_p [N·m/rad]"),
        Gain("kd", "nm_s_rad", 1.0, "K_d [N·m·s/rad]"),
    ))

if __name__ == "__main__":
    robot = hrcr.ContinuumRobot.paper()
    target = np.deg2rad([80.0, 90.0, 110.0, 180.0])
    # per-coordinate gains, scaled to the diagonal of M (≈ 2, 0.6, 0.09, 0.01 kg·m²)
    ctrl = hrcr.controllers.make("pd_gravity", robot, kp=[200.0, 60.0, 9.0, 1.0],
                                 kd=[60.0, 18.0, 2.7, 0.3])
    # start bent: near θ = 0 the rows of M for φ are tiny (only the paper's rotational
    # terms) and the Coriolis torques a PD leaves uncompensated whip φ — the singularity of
    # the angle coordinates (curvature coordinates remove it)
    res = simulate(robot, ctrl, StepReference(target), t_final=10.0,
                   q0=np.deg2rad([40.0, 90.0, 60.0, 180.0]))
    err = np.rad2deg(np.abs(res.e[-1])).max()
    print(f"PD + gravity compensation: final joint error {err:.2e}°")
