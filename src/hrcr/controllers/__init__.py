"""Controllers: one file each under one small interface (:class:`.base.Controller`), one
registry (:mod:`.registry`) that every part of hrcr reads."""

from .base import Controller, InverseDynamicsController, per_coordinate
from .fuzzy import FuzzyLogic
from .fuzzy_engine import FuzzySets
from .law import LAW_SIG, compiled_law, inverse_dynamics_torque
from .pid import PID, amouri_pid
from .python import PythonController
from .registry import REGISTRY, ControllerSpec, Gain, controller_names, make, register, spec
from .smc import SlidingMode

__all__ = [
    "LAW_SIG",
    "PID",
    "REGISTRY",
    "Controller",
    "ControllerSpec",
    "FuzzyLogic",
    "FuzzySets",
    "Gain",
    "InverseDynamicsController",
    "PythonController",
    "SlidingMode",
    "amouri_pid",
    "compiled_law",
    "controller_names",
    "inverse_dynamics_torque",
    "make",
    "per_coordinate",
    "register",
    "spec",
]
