"""Controllers: one file each under one small interface (:class:`.base.Controller`)."""

from .base import Controller
from .fuzzy import FuzzyLogic
from .fuzzy_engine import FuzzySets
from .pid import PID, amouri_pid
from .smc import SlidingMode

__all__ = ["PID", "Controller", "FuzzyLogic", "FuzzySets", "SlidingMode", "amouri_pid", "make"]


def make(name: str, model, **kwargs) -> Controller:
    """Controller by name: ``pid``, ``flc``, ``smc`` or ``amouri_pid``."""
    if name == "pid":
        return PID(model, **kwargs)
    if name == "flc":
        return FuzzyLogic(model, **kwargs)
    if name == "smc":
        return SlidingMode(model, **kwargs)
    if name == "amouri_pid":
        return amouri_pid(model)
    raise ValueError(f"controller = {name!r} is invalid: allowed are pid, flc, smc, amouri_pid")
