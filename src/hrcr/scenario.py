"""Scenarios (the paper's studies) as TOML data files, read strictly.

Every quantity carries its unit in its key (``t_final_s``, ``q0_deg``, ``radius_m``);
the loader converts to SI (angles to rad) and strips the suffix. Unknown keys, a
value without its unit in the key, and missing fields raise ValueError naming the
key and the file. The paper's scenarios ship in ``hrcr/scenarios/``.

Example
-------
>>> from hrcr.scenario import load_scenario
>>> sc = load_scenario("step")
>>> sc.kind, sc.t_final
('step', 10.0)
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .errors import show
from .io import read_toml
from .params import RobotParams, load_robot, paper, paper_consistent

__all__ = ["TRACKING_KINDS", "Key", "Scenario", "builtin_scenarios", "load_scenario",
           "parse_table"]

#: unit suffix → (factor to SI, SI unit)
UNITS: dict[str, tuple[float, str]] = {
    "_deg": (math.pi / 180.0, "rad"),
    "_rad": (1.0, "rad"),
    "_deg_s": (math.pi / 180.0, "rad/s"),
    "_rad_s": (1.0, "rad/s"),
    "_mm": (1e-3, "m"),
    "_m": (1.0, "m"),
    "_s": (1.0, "s"),
    "_m_s2": (1.0, "m/s²"),
    "_nm": (1.0, "N·m"),
}

_UNIT_TEXT = {"_deg": "deg", "_rad": "rad", "_deg_s": "deg/s", "_rad_s": "rad/s", "_mm": "mm",
              "_m": "m", "_s": "s", "_m_s2": "m/s²", "_nm": "N·m"}


@dataclass(frozen=True)
class Key:
    """What one key of a scenario table accepts.

    Attributes
    ----------
    dim : str — ``text``, ``list``, ``int``, ``float`` (no unit in the key), or the SI
        dimension of a quantity whose unit is in the key (``s``, ``m``, ``rad``, ``N·m``)
    shape : str — ``scalar`` (one number), ``vector`` (a list of numbers), ``3`` (three
        numbers) or ``any`` (a number or a list)
    low, high : float — allowed range in SI (each value, both ends included)
    open_low : bool — ``low`` itself is not allowed (``(0, high]``)
    """

    dim: str
    shape: str = "scalar"
    low: float = -math.inf
    high: float = math.inf
    open_low: bool = False

    def range_text(self, suffix: str | None) -> str:
        """The allowed range in the unit of ``suffix`` (the unit the user wrote)."""
        factor = UNITS[suffix][0] if suffix else 1.0
        lo, hi = self.low / factor, self.high / factor
        text = f"{'(' if self.open_low else '['}{lo:.6g}, {hi:.6g}]"
        if self.dim == "int":
            text = f"integers {int(self.low)}..{int(self.high)}"
        return text + (f" {_UNIT_TEXT[suffix]}" if suffix else "")


_ANGLE = 4 * math.pi  # |angle| ≤ 720°: any configuration, with room for a full turn
_DIST = 1e3  # m
_TEXT, _LIST = Key("text"), Key("list")

# allowed names per table: name → Key (the unit suffix is added to the name in the file)
_TOP = {
    "name": _TEXT, "title": _TEXT, "kind": _TEXT, "description": _TEXT,
    "controllers": _LIST,
    "t_final": Key("s", low=0.0, open_low=True),  # the run's memory is checked before it
    "dt": Key("s", low=0.0, high=1.0, open_low=True),
    "torque_limit": Key("N·m", "any", low=0.0, high=1e6, open_low=True),
}
_ROBOT = {"preset": _TEXT, "n_sections": Key("int", low=1, high=100), "file": _TEXT}
_STEP = {
    "q0": Key("rad", "vector", -_ANGLE, _ANGLE),
    "q_target": Key("rad", "vector", -_ANGLE, _ANGLE),
}
_POS = Key("m", low=0.0, high=_DIST, open_low=True)
_NONNEG = Key("m", low=0.0, high=_DIST)
_PATH = {
    # shared
    "duration": Key("s", low=0.0, high=1e6, open_low=True),
    "center": Key("m", "3", -_DIST, _DIST),
    # circle
    "diameter": _POS,
    # sine (eq. 39-40)
    "n_waves": Key("int", low=1, high=10_000), "length": _POS, "amplitude": _NONNEG,
    "incline": Key("rad", low=-_ANGLE, high=_ANGLE),
    # helix
    "radius_start": _NONNEG, "radius_end": _NONNEG, "height": Key("m", low=-_DIST, high=_DIST),
    "turns": Key("float", low=0.0, high=1e4, open_low=True),
    # csv
    "file": _TEXT,
    # redundancy resolution / initial condition
    "q_guess": Key("rad", "vector", -_ANGLE, _ANGLE),
}
_REQUIRED = {
    "step": {"step": {"q0", "q_target"}},
    "circle": {"path": {"duration", "center", "diameter"}},
    "sine": {"path": {"duration", "center", "n_waves", "length", "amplitude", "incline"}},
    "helix": {"path": {"duration", "center", "radius_start", "radius_end", "height", "turns"}},
    "csv": {"path": {"file"}},
}
_TOP_REQUIRED = {"name", "kind", "t_final", "controllers"}
_CONTROLLERS = ("pid", "flc", "smc", "amouri_pid")
#: kinds whose reference is a task-space path (``hrcr track``); ``step`` is ``hrcr step``
TRACKING_KINDS = ("circle", "sine", "helix", "csv")

_SHAPE_TEXT = {"scalar": "a number", "vector": "a list of numbers", "3": "a list of 3 numbers",
               "any": "a number or a list of numbers"}


def _shape_ok(value: Any, shape: str) -> bool:
    if _is_number(value):
        return shape in ("scalar", "any")
    if not (isinstance(value, list) and value and all(_is_number(v) for v in value)):
        return False
    return shape in ("vector", "any") or (shape == "3" and len(value) == 3)


def parse_table(table: dict, schema: dict[str, Key], where: str,
                written: dict[str, str] | None = None) -> dict[str, Any]:
    """Read one TOML table strictly against ``schema``; values in SI, unit suffixes removed.

    Raises ValueError naming ``where`` (file and table), the key as written, its value
    and what is allowed: unknown keys, a unit of the wrong dimension or none, a list
    where a number belongs (and the reverse), non-finite or out-of-range numbers.
    ``written``, if given, is filled with name → the key as written (``q0`` → ``q0_deg``),
    for later messages about the value.
    """
    out: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, dict):
            raise ValueError(f"{where}: unexpected table [{key}]")
        name, suffix = key, None
        for suf in sorted(UNITS, key=len, reverse=True):
            if key.endswith(suf) and key[: -len(suf)] in schema:
                name, suffix = key[: -len(suf)], suf
                break
        if name not in schema:
            raise ValueError(
                f"{where}: unknown key {key!r}; allowed keys are "
                f"{sorted(_key_hint(k, s.dim) for k, s in schema.items())}"
            )
        spec = schema[name]
        dim = spec.dim
        if dim in ("text", "list", "int", "float"):
            if suffix is not None:
                raise ValueError(f"{where}: key {key!r}: {name!r} takes no unit")
            if not _TYPE_OK[dim](value):
                raise ValueError(
                    f"{where}: key {key!r} = {show(value)} is invalid: allowed is "
                    f"{_TYPE_NAME[dim]}"
                )
            if dim in ("int", "float") and not (
                math.isfinite(value)
                and (spec.low < value if spec.open_low else spec.low <= value)
                and value <= spec.high
            ):
                raise ValueError(
                    f"{where}: key {key!r} = {show(value)} is invalid: allowed range is "
                    f"{spec.range_text(None)}"
                )
            out[name] = value
            if written is not None:
                written[name] = key
            continue
        if suffix is None:
            raise ValueError(
                f"{where}: key {key!r} has a value without its unit: write it as "
                f"{_key_hint(name, dim)!r}"
            )
        factor, unit = UNITS[suffix]
        if unit != dim:
            raise ValueError(f"{where}: key {key!r} is in {unit}, but {name!r} is in {dim}")
        if not _shape_ok(value, spec.shape):
            raise ValueError(
                f"{where}: key {key!r} = {show(value)} is invalid: allowed is "
                f"{_SHAPE_TEXT[spec.shape]} ({_UNIT_TEXT[suffix]})"
            )
        arr = np.asarray(value, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{where}: key {key!r} = {show(value)} is not finite")
        si = arr * factor
        low_ok = si > spec.low if spec.open_low else si >= spec.low
        if not np.all(low_ok & (si <= spec.high)):
            raise ValueError(
                f"{where}: key {key!r} = {show(value)} is invalid: allowed range is "
                f"{spec.range_text(suffix)}" + (" for each value" if arr.ndim else "")
            )
        out[name] = float(si) if si.ndim == 0 else si
        if written is not None:
            written[name] = key
    return out



def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


_TYPE_OK = {
    "text": lambda v: isinstance(v, str),
    "list": lambda v: isinstance(v, list),
    "int": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "float": _is_number,
}
_TYPE_NAME = {"text": "a string", "list": "a list", "int": "an integer", "float": "a number"}


def _key_hint(name: str, dim: str) -> str:
    return {
        "rad": f"{name}_deg", "s": f"{name}_s", "m": f"{name}_m", "N·m": f"{name}_nm",
    }.get(dim, name)


@dataclass(frozen=True)
class Scenario:
    """One study: robot, reference, duration and controllers (SI units).

    Attributes
    ----------
    name, title, kind : str — kind is ``step``, ``circle``, ``sine``, ``helix`` or ``csv``
    t_final : float, s
    dt : float or None, s — integrator step (None: the simulator default)
    controllers : tuple of str
    robot : RobotParams
    step : dict — ``q0``, ``q_target`` (rad) for a step
    path : dict — path parameters (SI) for a trajectory
    source : str — where the scenario was read from
    """

    name: str
    kind: str
    t_final: float
    controllers: tuple[str, ...]
    robot: RobotParams
    title: str = ""
    description: str = ""
    dt: float | None = None
    torque_limit: float | None = None
    step: dict[str, Any] = field(default_factory=dict)
    path: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    def with_duration(self, t_final: float) -> Scenario:
        """A copy with another duration (for shortened studies)."""
        from dataclasses import replace

        return replace(self, t_final=float(t_final))


def scenario_from_dict(
    data: dict, source: str = "<dict>", base_dir: Path | None = None
) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document."""
    where = f"scenario {source}"
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    flat = {k: v for k, v in data.items() if not isinstance(v, dict)}
    top = parse_table(flat, _TOP, where)
    missing = _TOP_REQUIRED - set(top)
    if missing:
        keys = sorted(_key_hint(m, _TOP[m].dim) for m in missing)
        raise ValueError(f"{where}: missing field(s) {keys}")
    kind = top["kind"]
    if kind not in _REQUIRED:
        raise ValueError(f"{where}: kind = {kind!r} is invalid: allowed are {sorted(_REQUIRED)}")
    for t in tables:
        if t not in ("robot", "step", "path"):
            raise ValueError(f"{where}: unknown table [{t}]; allowed are [robot], [step], [path]")
    robot_tab = parse_table(tables.get("robot", {}), _ROBOT, f"{where} [robot]")
    n = int(robot_tab.get("n_sections", 2))
    if "file" in robot_tab:
        p = Path(robot_tab["file"])
        if base_dir is not None and not p.is_absolute():
            p = base_dir / p
        try:
            robot = load_robot(p)
        except ValueError as exc:
            raise ValueError(f"{where} [robot] file = {show(robot_tab['file'])}: {exc}") from None
    else:
        preset = robot_tab.get("preset", "paper")
        if preset not in ("paper", "paper_consistent"):
            raise ValueError(
                f"{where} [robot]: preset = {preset!r} is invalid: allowed are paper, "
                "paper_consistent"
            )
        robot = paper(n) if preset == "paper" else paper_consistent(n)
    wk: dict[str, str] = {}  # keys as written
    parsed = {
        "step": parse_table(tables.get("step", {}), _STEP, f"{where} [step]", wk),
        "path": parse_table(tables.get("path", {}), _PATH, f"{where} [path]", wk),
    }
    for tab, req in _REQUIRED[kind].items():
        miss = req - set(parsed[tab])
        if miss:
            schema = _STEP if tab == "step" else _PATH
            keys = sorted(_key_hint(m, schema[m].dim) for m in miss)
            raise ValueError(f"{where} [{tab}]: missing field(s) {keys}")
    nq = robot.n_sections * 2
    for key in ("q0", "q_target"):
        if key in parsed["step"] and np.shape(parsed["step"][key]) != (nq,):
            raise ValueError(
                f"{where} [step]: {wk[key]} has {np.size(parsed['step'][key])} values: the "
                f"robot has {nq} coordinates (2 per section: theta, phi)"
            )
    if "q_guess" in parsed["path"] and np.shape(parsed["path"]["q_guess"]) != (nq,):
        raise ValueError(
            f"{where} [path]: {wk['q_guess']} has {np.size(parsed['path']['q_guess'])} "
            f"values: the robot has {nq} coordinates (2 per section: theta, phi)"
        )
    tl = top.get("torque_limit")
    if tl is not None and np.ndim(tl) and np.shape(tl) != (nq,):
        raise ValueError(
            f"{where}: torque_limit_nm has {np.size(tl)} values: allowed is one number or "
            f"{nq} (one per coordinate)"
        )
    if "dt" in top:
        ratio = top["t_final"] / top["dt"]
        if top["dt"] > top["t_final"] or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(
                f"{where}: t_final_s = {show(top['t_final'])} is not a multiple of dt_s = "
                f"{show(top['dt'])}: allowed are durations of whole steps"
            )
    ctrls = top["controllers"]
    if not isinstance(ctrls, list) or not ctrls or any(c not in _CONTROLLERS for c in ctrls):
        raise ValueError(f"{where}: controllers = {show(ctrls)} is invalid: allowed is a list of "
                         f"{', '.join(_CONTROLLERS)}")
    if kind == "csv":
        p = Path(parsed["path"]["file"])
        if base_dir is not None and not p.is_absolute():
            p = base_dir / p
        if not p.is_file():
            what = "is a folder" if p.is_dir() else "does not exist"
            raise ValueError(f"{where} [path]: file = {show(parsed['path']['file'])}: the "
                             f"waypoint file {p} {what}")
        parsed["path"]["file"] = str(p)
    return Scenario(
        name=str(top["name"]), kind=kind, t_final=float(top["t_final"]),
        controllers=tuple(ctrls), robot=robot, title=str(top.get("title", "")),
        description=str(top.get("description", "")), dt=top.get("dt"),
        torque_limit=top.get("torque_limit"), step=parsed["step"], path=parsed["path"],
        source=source,
    )


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with hrcr."""
    root = resources.files("hrcr") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name (``step``, ``circle``, …) or a TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.is_file():
        return scenario_from_dict(read_toml(p, "scenario file"), str(p), p.parent)
    names = builtin_scenarios()
    if str(name_or_path) not in names:
        raise ValueError(f"scenario {str(name_or_path)!r} is unknown: built-in are {names}, or "
                         "give a .toml file")
    res = resources.files("hrcr") / "scenarios" / f"{name_or_path}.toml"
    data = tomllib.loads(res.read_text())
    return scenario_from_dict(data, f"hrcr/scenarios/{name_or_path}.toml")


def check_kind(scenario: Scenario, command: str) -> None:
    """Refuse a scenario of the wrong kind for a command, naming the right one.

    ``command`` is ``step`` (a step scenario) or ``track`` (a task-space path).
    """
    builtin = scenario.source == f"hrcr/scenarios/{scenario.name}.toml"
    label = scenario.name if builtin or not scenario.source else scenario.source
    if command == "step" and scenario.kind != "step":
        raise ValueError(f"scenario {label} is a {scenario.kind} path, not a step scenario; "
                         f"use hrcr track {label}")
    if command == "track" and scenario.kind not in TRACKING_KINDS:
        raise ValueError(f"scenario {label} is not a tracking scenario (kind = "
                         f"{scenario.kind!r}); use hrcr step --scenario {label}")
