"""hrcr — hyper-redundant continuum robots: model, simulate, control and animate.

The robot model of "Modeling and Trajectory Tracking Control for a Multi-Section
Continuum Manipulator" (PCC kinematics, Euler–Lagrange dynamics) for any number of
sections; see :class:`ContinuumRobot`.
"""

from .params import Material, RobotParams, Section
from .robot import ContinuumRobot

__version__ = "0.1.0"

__all__ = ["ContinuumRobot", "Material", "RobotParams", "Section", "__version__"]
