"""A controller in plain Python, for prototyping: computed torque with LQR gains from SciPy.

The outer loop is an LQR on the error dynamics ë = −a (a double integrator per
coordinate): SciPy's `solve_continuous_are` gives the gains, and the inner loop inverts
the model, τ = M̂(q)(q̈_d + K x) + V̂q̇ + Ĝ. hrcr samples the callable once per control
period and holds its τ (a digital controller); it costs a Python call per sample, so it
is slower than a compiled law (see the README), and needs no numba at all.

Run: python examples/python_controller.py
"""

import numpy as np
from scipy.linalg import solve_continuous_are

import hrcr
from hrcr.controllers import PythonController
from hrcr.simulate import simulate
from hrcr.trajectories import StepReference

robot = hrcr.ContinuumRobot.paper()
# double integrator ẍ = u, cost ∫ xᵀQx + uᵀRu: K = R⁻¹BᵀP
A = np.array([[0.0, 1.0], [0.0, 0.0]])
B = np.array([[0.0], [1.0]])
P = solve_continuous_are(A, B, np.diag([100.0, 1.0]), np.array([[1.0]]))
kp, kd = (B.T @ P).ravel()  # u = kp e + kd ė


def lqr_computed_torque(t, q, qd, reference, state):
    q_d, qd_d, qdd_d = reference
    a = qdd_d + kp * (q_d - q) + kd * (qd_d - qd)
    state["calls"] = state.get("calls", 0) + 1
    return robot.inverse_dynamics(q, qd, a)


ctrl = PythonController(robot, lqr_computed_torque, name="lqr_python", rate_hz=200.0)

if __name__ == "__main__":
    target = np.deg2rad([80.0, 90.0, 110.0, 180.0])
    res = simulate(robot, ctrl, StepReference(target), t_final=5.0,
                   q0=np.deg2rad([0.001, 0, 0.001, 0]))
    m = res.metrics()["theta1"]
    print(f"LQR gains kp = {kp:.3f} 1/s², kd = {kd:.3f} 1/s; {ctrl.state['calls']} calls; "
          f"θ1 settles (2 %) in {m['settling_time_2pct_s']:.3f} s, final error "
          f"{np.rad2deg(np.abs(res.e[-1])).max():.2e}°")
