"""hrcr — hyper-redundant continuum robots: model, simulate, control and animate.

The robot model of "Modeling and Trajectory Tracking Control for a Multi-Section
Continuum Manipulator" (PCC kinematics, Euler–Lagrange dynamics) for any number of
sections; see :class:`ContinuumRobot`.

The names below and the submodules (``hrcr.params``, ``hrcr.kinematics``, …) are
imported when first used, so that ``import hrcr`` (and the ``hrcr`` command's start:
``--help``, ``--version``, the processes it starts) does not load numba and the model.
"""

import importlib as _importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

__all__ = ["ContinuumRobot", "Material", "RobotParams", "Section", "__version__"]

#: the package's names and the modules that define them
_NAMES = {"ContinuumRobot": "robot", "Material": "params", "RobotParams": "params",
          "Section": "params"}

if TYPE_CHECKING:  # pragma: no cover
    from .params import Material, RobotParams, Section
    from .robot import ContinuumRobot
del TYPE_CHECKING


def __getattr__(name: str):
    if name in _NAMES:
        value = getattr(_importlib.import_module(f".{_NAMES[name]}", __name__), name)
        globals()[name] = value
        return value
    if not name.startswith("__"):
        try:
            return _importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise  # the submodule exists but needs something missing
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({n for n in globals() if not n.startswith("_")} | set(__all__)
                  | {"__version__"})
