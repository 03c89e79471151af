"""Quick start: the paper robot, its model, and one closed-loop step response.

Run: python examples/quickstart.py
"""

import numpy as np

import hrcr
from hrcr.controllers import SlidingMode
from hrcr.simulate import simulate
from hrcr.trajectories import StepReference

robot = hrcr.ContinuumRobot.paper()  # Table 3; paper(n_sections=5) for five sections
q = np.deg2rad([80, 90, 110, 180])  # [θ1, φ1, θ2, φ2]
print("section tips [m]:\n", robot.section_tips(q))
print("cable lengths [m]:\n", robot.section_cable_lengths(q))
print("M(q) [kg·m²]:\n", robot.mass_matrix(q))
print("G(q) [N·m]:", robot.gravity(q))

res = simulate(robot, SlidingMode(robot), StepReference(q), t_final=10.0,
               q0=np.deg2rad([0.001, 0, 0.001, 0]))
m = res.metrics()["theta1"]
print(f"SMC θ1: overshoot {m['overshoot_pct']:.2f} %, rise {m['rise_time_s']:.3f} s, "
      f"settling (5 %) {m['settling_time_5pct_s']:.3f} s")
