"""One table of controllers: name, class, label, gains with units and defaults, law.

The CLI, scenarios (``controllers = [...]``, ``[controller.NAME]`` gain tables), the app,
figures and reports all read :data:`REGISTRY`; a gain's default lives only here. Add your
own controller with :func:`register` (no edit of hrcr needed)::

    from hrcr.controllers import Gain, register
    register("pd_gravity", PDGravity, "PD + gravity compensation",
             gains=(Gain("kp", "1_s2", 30.0, "K_p [N·m/rad]"), ...))
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ..robot import ContinuumRobot
from .base import Controller
from .fuzzy import FuzzyLogic
from .fuzzy_engine import FuzzySets
from .pid import AMOURI_GAINS, PID
from .pid import PAPER_GAINS as PID_GAINS
from .smc import DELTA0_DEFAULT, SlidingMode
from .smc import PAPER_GAINS as SMC_GAINS

__all__ = [
    "REGISTRY", "ControllerSpec", "Gain", "RegistryView", "controller_names", "make",
    "register", "spec",
]

#: unit suffixes that a gain key may carry in a scenario file, and how they read
UNIT_LABELS = {
    "1_s": "1/s", "1_s2": "1/s²", "1_s3": "1/s³", "rad_s": "rad/s", "rad_s2": "rad/s²",
    "1_rad": "1/rad", "s_rad": "s/rad", "nm_rad": "N·m/rad", "nm_s_rad": "N·m·s/rad",
    "hz": "Hz", "": "",
}


@dataclass(frozen=True)
class Gain:
    """One gain of a controller.

    Attributes
    ----------
    name : str — the constructor's keyword
    unit : str — the key suffix in scenario files (``kp_1_s2``), see :data:`UNIT_LABELS`
    default : float — the default value (a scalar, the same for every coordinate)
    label : str — for the app and reports
    per_coordinate : bool — whether a list of one value per coordinate is allowed
    positive : bool — whether 0 is excluded
    """

    name: str
    unit: str
    default: float
    label: str = ""
    per_coordinate: bool = True
    positive: bool = False

    @property
    def key(self) -> str:
        """The key as written in a scenario file."""
        return f"{self.name}_{self.unit}" if self.unit else self.name


@dataclass(frozen=True)
class ControllerSpec:
    """A registry entry: ``factory(model, **gains)`` builds the controller."""

    name: str
    factory: Callable[..., Controller]
    label: str
    gains: tuple[Gain, ...] = ()
    color: str = "tab:gray"
    fixed: dict[str, Any] = field(default_factory=dict)
    short: str = ""

    def defaults(self) -> dict[str, float]:
        return {g.name: g.default for g in self.gains}

    def make(self, model: ContinuumRobot, **gains) -> Controller:
        unknown = set(gains) - {g.name for g in self.gains}
        if unknown:
            raise ValueError(f"controller {self.name!r}: unknown gain(s) {sorted(unknown)}; "
                             f"allowed are {[g.name for g in self.gains]}")
        ctrl = self.factory(model, **{**self.fixed, **self.defaults(), **gains})
        ctrl.name = self.name
        return ctrl


REGISTRY: dict[str, ControllerSpec] = {}


def register(name: str, factory: Callable[..., Controller], label: str, *,
             gains: tuple[Gain, ...] = (), color: str = "tab:gray",
             fixed: dict[str, Any] | None = None, short: str = "",
             replace: bool = False) -> ControllerSpec:
    """Add a controller to the registry; returns its entry.

    ``factory(model, **gains)`` must return a :class:`Controller` (a compiled one runs at
    full speed, a :class:`~hrcr.controllers.python.PythonController` is sampled).
    """
    if not (isinstance(name, str) and name.isidentifier()):
        raise ValueError(f"controller name {name!r} is invalid: allowed is an identifier")
    if name in REGISTRY and not replace:
        raise ValueError(f"controller {name!r} is registered already (replace=True to "
                         "overwrite)")
    entry = ControllerSpec(name, factory, label, tuple(gains), color, dict(fixed or {}),
                           short or name.upper())
    REGISTRY[name] = entry
    return entry


def spec(name: str) -> ControllerSpec:
    """The registry entry of ``name``; ValueError naming the allowed names."""
    if name not in REGISTRY:
        raise ValueError(f"controller = {name!r} is invalid: allowed are "
                         f"{', '.join(REGISTRY)}")
    return REGISTRY[name]


def make(name: str, model: ContinuumRobot, **gains) -> Controller:
    """Controller by registry name, with gains overriding the defaults."""
    return spec(name).make(model, **gains)


def controller_names(*, paper_only: bool = False) -> list[str]:
    """Registered names (``paper_only``: the study's pid, flc, smc, amouri_pid)."""
    names = list(REGISTRY)
    return [n for n in names if n in _PAPER] if paper_only else names


_PAPER = ("pid", "flc", "smc", "amouri_pid")


class RegistryView:
    """A read-only mapping name → one attribute of the registry's entries (``color``,
    ``short``, ``label``), always current (controllers registered later included)."""

    def __init__(self, attr: str) -> None:
        self.attr = attr

    def __getitem__(self, name: str):
        return getattr(spec(name), self.attr)

    def get(self, name, default=None):
        return getattr(REGISTRY[name], self.attr) if name in REGISTRY else default

    def __contains__(self, name) -> bool:
        return name in REGISTRY

register("pid", PID, "PID (inverse dynamics)", color="tab:blue", gains=(
    Gain("kp", "1_s2", PID_GAINS["kp"], "K_p [1/s²]"),
    Gain("kd", "1_s", PID_GAINS["kd"], "K_d [1/s]"),
    Gain("ki", "1_s3", PID_GAINS["ki"], "K_i [1/s³]"),
))
_FLC = FuzzySets.paper_tuned()
register("flc", FuzzyLogic, "FLC (fuzzy logic)", color="tab:green", gains=(
    Gain("k_e", "1_rad", _FLC.k_e, "k_e [1/rad]", per_coordinate=False, positive=True),
    Gain("k_edot", "s_rad", _FLC.k_edot, "k_ė [s/rad]", per_coordinate=False, positive=True),
    Gain("k_u", "rad_s2", _FLC.k_u, "k_u [rad/s²]", per_coordinate=False, positive=True),
))
register("smc", SlidingMode, "SMC (sliding mode)", color="tab:red", gains=(
    Gain("lam", "1_s", SMC_GAINS["lam"], "λ [1/s]", positive=True),
    Gain("mu", "rad_s2", SMC_GAINS["mu"], "μ [rad/s²]", positive=True),
    Gain("delta0", "rad_s", DELTA0_DEFAULT, "δ(0) [rad/s]", positive=True),
))
# Amouri et al.'s PID (Table 2), used in §6 for the model validation, run as the
# inverse-dynamics PID
register("amouri_pid", PID, "PID of Amouri et al.", color="tab:purple",
         short="Amouri et al. PID", gains=(
    Gain("kp", "1_s2", AMOURI_GAINS["kp"], "K_p [1/s²]"),
    Gain("kd", "1_s", AMOURI_GAINS["kd"], "K_d [1/s]"),
    Gain("ki", "1_s3", AMOURI_GAINS["ki"], "K_i [1/s³]"),
))
