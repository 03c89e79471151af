"""Beyond the paper: a five-section robot, with different sections, under sliding-mode control.

Run: python examples/five_sections.py
"""

from dataclasses import replace

import numpy as np

import hrcr
from hrcr.controllers import SlidingMode
from hrcr.params import paper_consistent
from hrcr.simulate import simulate
from hrcr.trajectories import StepReference

base = paper_consistent(5)  # Table 3 sections with the consistent backbone area
# make the sections taper: shorter and lighter towards the tip, 4 disks each
sections = tuple(
    replace(s, length=0.5 - 0.05 * i, n_disks=4, disk_spacing=(0.5 - 0.05 * i) / 4,
            disk_mass=0.01 * (1 - 0.1 * i))
    for i, s in enumerate(base.sections)
)
robot = hrcr.ContinuumRobot(replace(base, sections=sections, damping=0.001))
print(robot, "lengths", robot.lengths)

target = np.tile(np.deg2rad([40.0, 30.0]), 5)
res = simulate(robot, SlidingMode(robot), StepReference(target), t_final=4.0,
               q0=np.full(10, 1e-3))
err = np.rad2deg(np.abs(res.e[-1])).max()
print(f"after 4 s the largest joint error is {err:.2e}°; tip at {res.tip[-1].round(4)} m")
