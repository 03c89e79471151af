"""The page's fields: their ids and defaults, and their parsing into library values.

Every value typed in the page goes through :func:`number` (or a choice checked against
its allowed list); an invalid one raises :class:`InputError` with a message that names
the field, its value and the allowed range, which the page shows. Nothing typed in the
page is evaluated as code.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..controllers.registry import REGISTRY
from ..params import RobotParams, paper, paper_consistent

__all__ = [
    "ACTUATION_DEFAULTS",
    "ACTUATION_IDS",
    "ACTUATION_MODES",
    "CONTROLLERS",
    "GAINS",
    "GAIN_IDS",
    "MAX_SECTIONS",
    "ROBOT_DEFAULTS",
    "ROBOT_IDS",
    "InputError",
    "actuation_for",
    "controller_gains",
    "default_q",
    "default_scenario",
    "number",
    "robot_params",
    "scenario_for",
    "scenario_names",
    "section_count",
]

MAX_SECTIONS = 8
TRAJECTORY_KINDS = ("step", "circle", "sine", "helix")
#: (name, label) of the controllers offered, from the registry (the paper's first)
CONTROLLERS = tuple((n, REGISTRY[n].label) for n in
                    ("smc", "pid", "flc", *[m for m in REGISTRY if m not in ("smc", "pid", "flc")]))
#: gain inputs per controller: (id, label, default), from the registry
GAINS = {n: tuple((g.name, g.label, g.default) for g in REGISTRY[n].gains) for n, _ in CONTROLLERS}
GAIN_IDS = [f"gain-{c}-{g}" for c, gs in GAINS.items() for g, _, _ in gs]
ROBOT_IDS = ["robot-n", "robot-preset", "robot-length", "robot-alpha", "robot-damping"]
ROBOT_DEFAULTS = {"robot-n": 2, "robot-preset": "paper", "robot-length": 0.5,
                  "robot-alpha": 0.02, "robot-damping": 0.0}
#: the actuation fields: mode (torque / tension), f_min [N], f_max [N] (empty: no bound)
ACTUATION_IDS = ["act-mode", "act-fmin", "act-fmax"]
ACTUATION_MODES = ("torque", "tension")
ACTUATION_DEFAULTS = {"act-mode": "torque", "act-fmin": 1.0, "act-fmax": None}


class InputError(ValueError):
    """A value typed in the page is missing or out of range."""


def number(label: str, value, *, lo: float | None = None, lo_open: bool = False,
           integer: bool = False) -> float:
    """``value`` as a finite float (int with ``integer``) ≥ ``lo`` (> ``lo`` with
    ``lo_open``); else :class:`InputError` naming ``label``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{label}: enter a number (got {value!r})") from None
    if not math.isfinite(v):
        raise InputError(f"{label} = {value!r} is invalid: enter a finite number")
    if integer and v != int(v):
        raise InputError(f"{label} = {value!r} is invalid: enter a whole number")
    if lo is not None and (v <= lo if lo_open else v < lo):
        rng = f"({lo:g}, inf)" if lo_open else f"[{lo:g}, inf)"
        raise InputError(f"{label} = {v:g} is invalid: allowed range is {rng}")
    return int(v) if integer else v


def section_count(value) -> int:
    """The number of sections field, 1…:data:`MAX_SECTIONS`."""
    n = number("number of sections", value, lo=1, integer=True)
    if n > MAX_SECTIONS:
        raise InputError(f"number of sections = {n} is invalid: allowed range is 1..{MAX_SECTIONS}")
    return n


def robot_params(n_sections=2, preset="paper", length=0.5, cable_distance=0.02,
                 damping=0.0) -> RobotParams:
    """The paper robot with the page's edits: N sections, each of the given length
    (disk spacing scaled with it), cable distance α and damping."""
    n = section_count(n_sections)
    if preset not in ("paper", "paper_consistent"):
        raise InputError(f"preset = {preset!r} is invalid: allowed are paper, paper_consistent")
    L = number("section length [m]", length, lo=0, lo_open=True)
    a = number("cable distance α [m]", cable_distance, lo=0, lo_open=True)
    d = number("damping [N·m·s/rad]", damping, lo=0)
    base = paper(n) if preset == "paper" else paper_consistent(n)
    s0 = base.sections[0]
    sec = replace(s0, length=L, disk_spacing=s0.disk_spacing * L / s0.length, cable_distance=a)
    return replace(base, sections=(sec,) * n, damping=d)


def actuation_for(mode="torque", f_min=1.0, f_max=None):
    """The :class:`~hrcr.actuation.Actuation` of the page's fields, or None for torque
    mode (the scenario's own). ``f_max`` empty (None or "") means no upper bound."""
    from ..actuation import Actuation

    if mode not in ACTUATION_MODES:
        raise InputError(f"actuation = {mode!r} is invalid: allowed are "
                         f"{', '.join(ACTUATION_MODES)}")
    if mode == "torque":
        return None
    lo = number("f_min [N]", f_min, lo=0)
    hi = math.inf if f_max is None or f_max == "" else number("f_max [N]", f_max, lo=0,
                                                                 lo_open=True)
    if hi < lo:
        raise InputError(f"f_max [N] = {hi:g} is invalid: allowed range is [f_min = {lo:g}, inf)")
    return Actuation("tension", f_min=lo, f_max=hi)


def scenario_names() -> list[str]:
    """Built-in scenarios, the paper's four first (those that exist)."""
    from ..scenario import builtin_scenarios

    names = builtin_scenarios()
    return [k for k in TRAJECTORY_KINDS if k in names] + [k for k in names
                                                          if k not in TRAJECTORY_KINDS]


def default_scenario() -> str:
    names = scenario_names()
    for k in ("circle", "helix", "step"):
        if k in names:
            return k
    return names[0]


def scenario_for(name: str, params: RobotParams, actuation=None):
    """The built-in scenario ``name`` on the robot ``params`` (with ``actuation`` when
    given). A step with another number of sections repeats its per-section targets; a
    path drops an initial guess made for another number of sections."""
    from ..scenario import load_scenario

    if name not in scenario_names():
        raise InputError(f"scenario = {name!r} is invalid: allowed are {scenario_names()}")
    sc = load_scenario(name)
    n = params.n_sections
    if sc.kind == "step" and sc.robot.n_sections != n:
        step = {k: np.resize(np.asarray(v).reshape(-1, 2), (n, 2)).reshape(-1)
                for k, v in sc.step.items()}
        sc = replace(sc, step=step)
    if sc.kind != "step" and sc.robot.n_sections != n and "q_guess" in sc.path:
        sc = replace(sc, path={k: v for k, v in sc.path.items() if k != "q_guess"})
    sc = replace(sc, robot=params)
    return sc if actuation is None else replace(sc, actuation=actuation)


def controller_gains(controller: str, values: dict) -> dict:
    """Constructor arguments of ``controller`` from the page's gain fields."""
    if controller not in GAINS:
        raise InputError(f"controller = {controller!r} is invalid: allowed are {list(GAINS)}")
    label = dict(CONTROLLERS)[controller]
    return {key: number(f"{label}: {lab}", values.get(key), lo=0)
            for key, lab, _ in GAINS[controller]}


def default_q(n: int) -> list[float]:
    """Slider start values (deg): θ_i = 40°, φ_1 = 0°, later sections turned by 45°."""
    return [v for i in range(n) for v in (40.0, 45.0 if i else 0.0)]
