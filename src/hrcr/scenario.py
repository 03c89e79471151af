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
from dataclasses import dataclass, field, replace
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
    "_n": (1.0, "N"),
    "_kg": (1.0, "kg"),
    "_hz": (1.0, "Hz"),
    # controller gains (the registry's units)
    "_1_s": (1.0, "1/s"),
    "_1_s2": (1.0, "1/s²"),
    "_1_s3": (1.0, "1/s³"),
    "_rad_s2": (1.0, "rad/s²"),
    "_1_rad": (1.0, "1/rad"),
    "_s_rad": (1.0, "s/rad"),
    "_nm_rad": (1.0, "N·m/rad"),
    "_nm_s_rad": (1.0, "N·m·s/rad"),
}

_UNIT_TEXT = {"_deg": "deg", "_rad": "rad", "_deg_s": "deg/s", "_rad_s": "rad/s", "_mm": "mm",
              "_m": "m", "_s": "s", "_m_s2": "m/s²", "_nm": "N·m", "_n": "N", "_kg": "kg",
              "_hz": "Hz", "_1_s": "1/s", "_1_s2": "1/s²", "_1_s3": "1/s³",
              "_rad_s2": "rad/s²", "_1_rad": "1/rad", "_s_rad": "s/rad", "_nm_rad": "N·m/rad",
              "_nm_s_rad": "N·m·s/rad"}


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
    "method": _TEXT,
    "rtol": Key("float", low=0.0, high=0.1, open_low=True),
    "atol": Key("float", low=0.0, high=0.1, open_low=True),
    "torque_limit": Key("N·m", "any", low=0.0, high=1e6, open_low=True),
}
_ROBOT = {"preset": _TEXT, "n_sections": Key("int", low=1, high=100), "file": _TEXT,
          "coordinates": _TEXT, "rotational_ke": _TEXT}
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
_LOAD = {"type": "text", "section": "int", "s": "m", "force": "N", "mass": "kg",
         "profile": "text", "t0": "s", "t1": "s", "frequency": "Hz", "phase": "rad",
         "file": "text"}
_DISTURBANCE = {"torque": "N·m", "profile": "text", "t0": "s", "t1": "s", "frequency": "Hz",
                "phase": "rad", "file": "text"}
_SENSOR = {"noise_q": "rad", "noise_qd": "rad/s", "rate": "Hz", "delay_samples": "int",
           "seed": "int"}
_ACTUATION = {"mode": "text", "f_min": "N", "f_max": "N", "routing": "text"}
_DOB = {"bandwidth": "Hz", "enabled": "bool"}
_PLANT = {"mass_scale": "float", "stiffness_scale": "float"}
_TABLES = ("robot", "plant", "step", "path", "controller", "disturbance", "sensor",
           "actuation", "dob")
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
        if dim in ("text", "list", "int", "float", "bool"):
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



def _parse_table(table: dict, dims: dict[str, str], where: str) -> dict[str, Any]:
    """:func:`parse_table` for a schema of dimensions only (a number or a list each, any
    finite value): the loads, sensor, actuation and gain tables, whose values the objects
    they build check against their own ranges."""
    schema = {k: Key(d) if d in ("text", "list", "int", "float", "bool") else Key(d, "any")
              for k, d in dims.items()}
    return parse_table(table, schema, where)


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


_TYPE_OK = {
    "text": lambda v: isinstance(v, str),
    "list": lambda v: isinstance(v, list),
    "int": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "float": _is_number,
    "bool": lambda v: isinstance(v, bool),
}
_TYPE_NAME = {"text": "a string", "list": "a list", "int": "an integer", "float": "a number",
              "bool": "true or false"}


def _key_hint(name: str, dim: str) -> str:
    suffix = {"rad": "deg", "rad/s": "deg_s", "N·m": "nm"}.get(dim)
    if suffix is None:
        suffix = next((k[1:] for k, (_, u) in UNITS.items() if u == dim), None)
    return f"{name}_{suffix}" if suffix else name


def _profile(tab: dict[str, Any], where: str, dim: int, base_dir: Path | None, columns):
    from .loads import profile_from_dict

    d = {"profile": tab.get("profile", "constant")}
    for key, out in (("t0", "t0_s"), ("t1", "t1_s"), ("frequency", "frequency_hz"),
                     ("phase", "phase_rad"), ("file", "file")):
        if key in tab:
            d[out] = tab[key]
    return profile_from_dict(d, where, dim, base_dir, columns)


def _parse_loads(items: Any, where: str, robot: RobotParams, base_dir: Path | None) -> list:
    from .loads import PointForce, TipPayload

    if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
        raise ValueError(f"{where}: loads must be an array of tables ([[loads]])")
    out = []
    for k, raw in enumerate(items):
        w = f"{where} [[loads]] #{k + 1}"
        tab = _parse_table(raw, _LOAD, w)
        kind = tab.get("type")
        if kind == "tip_payload":
            extra = set(tab) - {"type", "mass"}
            if extra or "mass" not in tab:
                raise ValueError(f"{w}: a tip_payload takes exactly 'mass_kg'"
                                 + (f" (not {sorted(extra)})" if extra else ""))
            try:
                out.append(TipPayload(mass=float(tab["mass"])))
            except ValueError as exc:
                raise ValueError(f"{w}: mass_kg: {exc}") from None
        elif kind == "point_force":
            for req, key in (("section", "section"), ("s", "s_m"), ("force", "force_n")):
                if req not in tab:
                    raise ValueError(f"{w}: missing field {key!r}")
            if "mass" in tab:
                raise ValueError(f"{w}: key 'mass_kg' does not apply to a point_force")
            sec = tab["section"]
            if not 1 <= sec <= robot.n_sections:
                raise ValueError(f"{w}: section = {sec} is invalid: allowed range is "
                                 f"1..{robot.n_sections} (sections count from the base)")
            length = robot.sections[sec - 1].length
            if not (isinstance(tab["s"], float) and 0 <= tab["s"] <= length):
                raise ValueError(f"{w}: s_m = {tab['s']!r} is invalid: allowed range is "
                                 f"[0, {length:g}] m")
            if np.shape(tab["force"]) != (3,):
                raise ValueError(f"{w}: force_n has {np.size(tab['force'])} values: allowed "
                                 "are 3 (world frame, N)")
            out.append(PointForce(section=sec - 1, s=tab["s"],
                                  force=tuple(np.asarray(tab["force"]).tolist()),
                                  profile=_profile(tab, w, 3, base_dir,
                                                   ("fx_N", "fy_N", "fz_N"))))
        else:
            raise ValueError(f"{w}: type = {kind!r} is invalid: allowed are point_force, "
                             "tip_payload")
    return out


def _parse_disturbance(raw: dict, where: str, n: int, base_dir: Path | None):
    from .loads import Disturbance

    w = f"{where} [disturbance]"
    tab = _parse_table(raw, _DISTURBANCE, w)
    prof = tab.get("profile", "constant")
    if prof != "table":
        if "torque" not in tab:
            raise ValueError(f"{w}: missing field 'torque_nm'")
        if np.shape(tab["torque"]) != (n,):
            raise ValueError(f"{w}: torque_nm has {np.size(tab['torque'])} values: the robot "
                             f"has {n} coordinates")
    torque = tuple(np.asarray(tab.get("torque", np.ones(n))).tolist())
    cols = [f"tau{j + 1}_Nm" for j in range(n)]
    return Disturbance(torque=torque, profile=_profile(tab, w, n, base_dir, cols))


def _parse_sensor(raw: dict, where: str, n: int):
    from .sensors import Sensor

    w = f"{where} [sensor]"
    tab = _parse_table(raw, _SENSOR, w)
    kw: dict[str, Any] = {}
    for key, out in (("noise_q", "noise_q"), ("noise_qd", "noise_qd")):
        if key in tab:
            v = tab[key]
            if np.ndim(v) == 1 and np.size(v) != n:
                raise ValueError(f"{w}: {key} has {np.size(v)} values: the robot has {n} "
                                 "coordinates")
            kw[out] = float(v) if np.ndim(v) == 0 else tuple(np.asarray(v).tolist())
    if "rate" in tab:
        kw["rate_hz"] = tab["rate"]
    for key in ("delay_samples", "seed"):
        if key in tab:
            kw[key] = tab[key]
    try:
        return Sensor(**kw)
    except ValueError as exc:
        raise ValueError(f"{w}: {exc}") from None


def _parse_actuation(raw: dict, where: str):
    from .actuation import Actuation

    w = f"{where} [actuation]"
    tab = _parse_table(raw, _ACTUATION, w)
    for key in ("f_min", "f_max"):
        if key in tab and np.ndim(tab[key]) != 0:
            raise ValueError(f"{w}: {key}_n must be one number (N)")
    try:
        return Actuation(**tab)
    except ValueError as exc:
        raise ValueError(f"{w}: {exc}") from None


def _parse_gains(raw: Any, where: str, n: int) -> dict[str, dict[str, Any]]:
    from .controllers.registry import REGISTRY, UNIT_LABELS

    if not isinstance(raw, dict) or not all(isinstance(v, dict) for v in raw.values()):
        raise ValueError(f"{where}: [controller] must hold one table per controller, e.g. "
                         "[controller.pid]")
    out: dict[str, dict[str, Any]] = {}
    for name, tab in raw.items():
        w = f"{where} [controller.{name}]"
        if name not in REGISTRY:
            raise ValueError(f"{w}: controller {name!r} is unknown: allowed are "
                             f"{', '.join(REGISTRY)}")
        spec = REGISTRY[name]
        schema = {g.name: (UNIT_LABELS[g.unit] if g.unit else "float") for g in spec.gains}
        vals = _parse_table(tab, schema, w)
        gains: dict[str, Any] = {}
        for g in spec.gains:
            if g.name not in vals:
                continue
            v = vals[g.name]
            if np.ndim(v) == 1 and (not g.per_coordinate or np.size(v) != n):
                allowed = f"one value or {n}" if g.per_coordinate else "one value"
                raise ValueError(f"{w}: {g.key} has {np.size(v)} values: allowed is {allowed}")
            bad = (np.asarray(v) <= 0) if g.positive else (np.asarray(v) < 0)
            if np.any(bad):
                rng = "(0, inf)" if g.positive else "[0, inf)"
                shown = v if np.ndim(v) == 0 else np.asarray(v).tolist()
                raise ValueError(f"{w}: {g.key} = {shown} is invalid: allowed range is {rng}")
            gains[g.name] = float(v) if np.ndim(v) == 0 else np.asarray(v, dtype=float)
        out[name] = gains
    return out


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
    loads : tuple — :mod:`hrcr.loads` objects from ``[[loads]]`` and ``[disturbance]``
    sensor : Sensor or None — from ``[sensor]``
    actuation : Actuation or None — from ``[actuation]`` (``mode = "tension"``, ``f_min_n``,
        ``f_max_n``, ``routing``)
    gains : {controller: {gain: value}} — from ``[controller.NAME]`` tables
    plant : RobotParams or None — the plant when it differs from the controllers' model
        ``robot`` (``[plant]``: ``mass_scale``, ``stiffness_scale``, see
        :func:`scale_robot`); None: the plant is ``robot``
    dob : DisturbanceObserver or None — from ``[dob]`` (``bandwidth_hz``, default
        :data:`hrcr.controllers.dob.DEFAULT_BANDWIDTH_HZ`; ``enabled = false`` turns it
        off), added to every controller
    coordinates : str — ``angles`` or ``curvature`` ([robot] coordinates; q0, q_target
        are in these coordinates); ``rotational_ke`` of [robot] goes into ``robot``
    method : str — the integrator (``rk4``, ``dopri5``, ``adaptive``: see
        :func:`hrcr.simulate.simulate`); with an adaptive one, ``dt`` is the rows' spacing
    rtol, atol : float or None — the adaptive methods' tolerances (None: their defaults)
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
    loads: tuple = ()
    sensor: Any = None
    actuation: Any = None
    gains: dict[str, dict[str, Any]] = field(default_factory=dict)
    plant: RobotParams | None = None
    dob: Any = None
    coordinates: str = "angles"
    method: str = "rk4"
    rtol: float | None = None
    atol: float | None = None

    def robot_model(self):
        """The :class:`~hrcr.robot.ContinuumRobot` of this scenario, in its coordinates."""
        from .robot import ContinuumRobot

        return ContinuumRobot(self.robot, self.coordinates)

    def plant_model(self):
        """The plant's :class:`~hrcr.robot.ContinuumRobot` (``[plant]``; by default the
        same robot as :meth:`robot_model`)."""
        from .robot import ContinuumRobot

        return ContinuumRobot(self.plant or self.robot, self.coordinates)

    def with_duration(self, t_final: float) -> Scenario:
        """A copy with another duration (for shortened studies)."""
        from dataclasses import replace

        return replace(self, t_final=float(t_final))


def scenario_from_dict(
    data: dict, source: str = "<dict>", base_dir: Path | None = None
) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document."""
    where = f"scenario {source}"
    data = dict(data)
    raw_loads = data.pop("loads", [])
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
        if t not in _TABLES:
            raise ValueError(f"{where}: unknown table [{t}]; allowed are "
                             f"{', '.join(f'[{x}]' for x in _TABLES)}, [[loads]]")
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
    if "rotational_ke" in robot_tab:
        try:
            robot = replace(robot, rotational_ke=robot_tab["rotational_ke"])
        except ValueError as err:
            raise ValueError(f"{where} [robot]: {err}") from None
    coordinates = robot_tab.get("coordinates", "angles")
    if coordinates not in ("angles", "curvature"):
        raise ValueError(f"{where} [robot]: coordinates = {coordinates!r} is invalid: allowed "
                         "are angles, curvature")
    if coordinates == "curvature" and robot.rotational_ke != "exact":
        raise ValueError(f"{where} [robot]: coordinates = 'curvature' needs rotational_ke = "
                         "'exact' (the paper's rotational terms are singular at κ = 0)")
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
    from .controllers.registry import REGISTRY

    ctrls = top["controllers"]
    if not isinstance(ctrls, list) or not ctrls or any(
            not isinstance(c, str) or c not in REGISTRY for c in ctrls):
        raise ValueError(f"{where}: controllers = {show(ctrls)} is invalid: allowed is a list "
                         f"of {', '.join(REGISTRY)}")
    loads = _parse_loads(raw_loads, where, robot, base_dir)
    if "disturbance" in tables:
        loads.append(_parse_disturbance(tables["disturbance"], where, nq, base_dir))
    sensor = _parse_sensor(tables["sensor"], where, nq) if "sensor" in tables else None
    from .simulate import METHODS

    method = str(top.get("method", "rk4"))
    if method not in METHODS:
        raise ValueError(f"{where}: method = {show(top['method'])} is invalid: allowed are "
                         + ", ".join(METHODS))
    if method != "rk4" and sensor is not None and not sensor.ideal:
        raise ValueError(f"{where}: method = {show(top['method'])} is invalid with the "
                         "[sensor] (a sampled controller steps at its rate): allowed is rk4")
    if method == "rk4" and ("rtol" in top or "atol" in top):
        key = "rtol" if "rtol" in top else "atol"
        raise ValueError(f"{where}: {key} = {show(top[key])} is set, but method rk4 has a "
                         "fixed step: allowed with method = dopri5 or adaptive")
    actuation = (_parse_actuation(tables["actuation"], where) if "actuation" in tables
                 else None)
    gains = _parse_gains(tables.get("controller", {}), where, nq)
    plant = None
    if "plant" in tables:
        pt = _parse_table(tables["plant"], _PLANT, f"{where} [plant]")
        for key, v in pt.items():
            if not v > 0:
                raise ValueError(f"{where} [plant]: {key} = {v!r} is invalid: allowed range "
                                 "is (0, inf)")
        plant = scale_robot(robot, pt.get("mass_scale", 1.0), pt.get("stiffness_scale", 1.0))
    dob = None
    if "dob" in tables:
        from .controllers.dob import DEFAULT_BANDWIDTH_HZ, DisturbanceObserver

        dt_ = _parse_table(tables["dob"], _DOB, f"{where} [dob]")
        if dt_.get("enabled", True):
            try:
                dob = DisturbanceObserver(dt_.get("bandwidth", DEFAULT_BANDWIDTH_HZ))
            except ValueError as exc:
                raise ValueError(f"{where} [dob]: {exc}") from None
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
        source=source, loads=tuple(loads), sensor=sensor, gains=gains, actuation=actuation,
        coordinates=coordinates, plant=plant, dob=dob, method=method,
        rtol=top.get("rtol"), atol=top.get("atol"),
    )


def scale_robot(params: RobotParams, mass_scale: float = 1.0, stiffness_scale: float = 1.0
                ) -> RobotParams:
    """The robot with every mass scaled by ``mass_scale`` (backbone and cable densities,
    disk masses and inertias) and every Young's modulus by ``stiffness_scale``."""
    from dataclasses import replace

    def mat(m):
        return replace(m, density=m.density * mass_scale,
                       youngs_modulus=m.youngs_modulus * stiffness_scale)

    if mass_scale == 1.0 and stiffness_scale == 1.0:
        return params
    secs = tuple(replace(s, backbone=mat(s.backbone), cable=mat(s.cable),
                         disk_mass=s.disk_mass * mass_scale,
                         disk_inertia=s.disk_inertia * mass_scale) for s in params.sections)
    return replace(params, sections=secs)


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
