"""Parameter sweeps: a spec file → samples → runs through the batch engine → Parquet.

A sweep spec (TOML) names one or more scenarios, the controllers, a sampler and the
parameters to vary; every combination of (scenario, controller, DOB variant, sample,
seed) is one run and one row of the output table::

    [sweep]
    name = "mass_mismatch"
    scenarios = ["step", "circle"]      # built-in names or TOML files (relative to the spec)
    controllers = ["pid", "flc", "smc"]
    sampler = "lhs"                     # grid | random | lhs
    n_samples = 64                      # random and lhs
    seed = 0                            # of the sampler
    seeds = [0]                         # sensor-noise seeds: each sample runs once per seed
    dob = [false, true]                 # runs without and with the disturbance observer
    coordinates = ["angles"]            # and/or "curvature" (the robot's and controllers')
    chunk_size = 64                     # runs per task

    [scenario]                          # merged into every scenario file
    sensor = { rate_hz = 1000.0 }

    [parameters]
    "plant.mass_scale" = { low = 0.7, high = 1.3 }
    "plant.sections.*.disk_mass_kg" = { values = [0.01, 0.02] }
    "controller.smc.lam_1_s" = { low = 2.0, high = 4.0 }
    "sensor.delay_samples" = { low = 1, high = 5, integer = true }

Parameter keys are dotted paths with the unit in the last part, as in the files they edit:

- ``plant.<path>`` — the plant's robot, in the layout of :func:`hrcr.params.robot_to_dict`
  (``plant.sections.0.disk_mass_kg``, ``plant.sections.*.backbone.youngs_modulus_pa``;
  ``*`` means every section), and two factors: ``plant.mass_scale`` (every density, disk
  mass and disk inertia) and ``plant.stiffness_scale`` (every Young's modulus), applied
  after the explicit keys;
- ``model.<path>`` — the same for the controllers' model (by default both are the
  scenario's robot, so a ``plant.*`` key alone makes the model wrong by that much);
- ``scenario.<path>`` — any key of the scenario file (``scenario.t_final_s``,
  ``scenario.step.q_target_deg.0``, ``scenario.sensor.noise_q_deg``); a number written
  into a list sets every element. ``controller.*``, ``sensor.*``, ``disturbance.*``,
  ``dob.*``, ``step.*`` and ``path.*`` are short for ``scenario.controller.*`` etc.;
- ``load.tip_payload_kg`` — a tip payload on the plant that no controller knows of.

Each run's step: :func:`hrcr.simulate.default_step` from the scenario's ``dt_s`` (or the
controller's default), divided to fit the run's disturbance observer, sensor rate and
finer plant, so a sweep of those keys needs no step of its own; a ``dt_s`` the spec sets
itself (in its ``[scenario]`` table or as a parameter) is taken as right for the plant.

Runs sharing a reference are batched (:func:`hrcr.simulate.simulate_batch`); from each
run only its metrics are kept (:mod:`hrcr.metrics`), the time series are dropped. The
table is written to Parquet with the spec and provenance in the file's metadata; each
finished chunk is written at once beside it (``OUT.parts/``), so a rerun skips finished
rows. Backends: ``threads`` (one process, numba's threads: the default), ``processes``
(a local process pool) and ``dask`` (:mod:`dask.distributed`: an existing scheduler or
a ``LocalCluster``). Every backend gives the same table.

Example
-------
>>> from hrcr.sweep import spec_from_text
>>> spec = spec_from_text('''
... [sweep]
... scenarios = ["step"]
... controllers = ["smc"]
... sampler = "grid"
... [parameters]
... "plant.mass_scale" = { values = [0.9, 1.1] }
... ''')
>>> len(spec.runs())
2
"""

from __future__ import annotations

import copy
import datetime as _dt
import hashlib
import itertools
import json
import math
import os
import platform
import tomllib
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .errors import show

__all__ = [
    "Parameter",
    "SweepSpec",
    "builtin_sweeps",
    "latin_hypercube",
    "load_spec",
    "read_table",
    "run_sweep",
    "spec_from_text",
    "summarize",
]

#: step metrics per coordinate (:func:`hrcr.metrics.step_metrics`)
STEP_METRICS = ("overshoot_pct", "rise_time_s", "settling_time_2pct_s", "settling_time_5pct_s",
                "steady_state_error_deg", "peak_torque_Nm")
#: tracking metrics (:func:`hrcr.metrics.tracking_metrics`)
TRACK_METRICS = ("rms_error_mm", "max_error_mm", "final_error_mm", "rms_error_after_1s_mm",
                 "max_error_after_1s_mm")
#: the run's aggregate columns: the worst coordinate's 5 % settling time (null if one never
#: settles), overshoot and final error, and the peak |τ| over all coordinates
AGGREGATES = ("settling_time_s", "overshoot_pct", "steady_state_error_deg", "peak_torque_Nm")
_SAMPLERS = ("grid", "random", "lhs")
_ALIASES = ("controller", "sensor", "disturbance", "dob", "step", "path", "robot")
_SWEEP_KEYS = {"name", "scenarios", "controllers", "sampler", "n_samples", "seed", "seeds",
               "dob", "chunk_size", "save_every", "fail_rms_mm", "description", "coordinates"}
_COORDINATES = ("angles", "curvature")


def _where(source: str) -> str:
    return f"sweep {source}"


@dataclass(frozen=True)
class Parameter:
    """One swept parameter.

    Attributes
    ----------
    key : str — dotted key (module doc), the unit in its last part
    low, high : float or None — the range of ``random`` and ``lhs`` (and ``grid`` with ``n``)
    values : tuple of float — explicit values (``grid``; ``random``/``lhs`` pick among them)
    n : int — grid points in [low, high] when no values are given
    log : bool — sample log-uniformly in [low, high] (both > 0)
    integer : bool — round to integers (e.g. ``sensor.delay_samples``)
    """

    key: str
    low: float | None = None
    high: float | None = None
    values: tuple[float, ...] = ()
    n: int = 3
    log: bool = False
    integer: bool = False

    def grid(self) -> np.ndarray:
        if self.values:
            return np.asarray(self.values, dtype=np.float64)
        if self.log:
            v = np.geomspace(self.low, self.high, self.n)
        else:
            v = np.linspace(self.low, self.high, self.n)
        return np.round(v) if self.integer else v

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Map uniform samples u ∈ [0, 1) to values of this parameter."""
        if self.values:
            vals = np.asarray(self.values, dtype=np.float64)
            return vals[np.minimum((u * len(vals)).astype(int), len(vals) - 1)]
        if self.integer:
            lo, hi = math.ceil(self.low), math.floor(self.high)
            return np.minimum(lo + np.floor(u * (hi - lo + 1)), hi)
        if self.log:
            return np.exp(np.log(self.low) + u * (np.log(self.high) - np.log(self.low)))
        return self.low + u * (self.high - self.low)


def _parse_parameter(key: str, raw: Any, where: str) -> Parameter:
    w = f"{where} [parameters] {key!r}"
    head = key.split(".")[0]
    if head not in ("plant", "model", "scenario", "load", *_ALIASES) or "." not in key:
        raise ValueError(f"{w}: key is invalid: allowed are dotted keys starting with plant., "
                         "model., scenario., load., controller., sensor., disturbance., "
                         "dob., step. or path.")
    if head == "load" and key != "load.tip_payload_kg":
        raise ValueError(f"{w}: key is invalid: the load key is 'load.tip_payload_kg'")
    if not isinstance(raw, dict):
        raise ValueError(f"{w} = {raw!r} is invalid: allowed is a table such as "
                         "{ low = 0.7, high = 1.3 } or { values = [1, 2] }")
    extra = set(raw) - {"low", "high", "values", "n", "log", "integer"}
    if extra:
        raise ValueError(f"{w}: unknown key(s) {sorted(extra)}; allowed are low, high, "
                         "values, n, log, integer")

    def num(v):
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)

    values = raw.get("values", [])
    if not isinstance(values, list) or not all(num(v) for v in values):
        raise ValueError(f"{w}: values = {values!r} is invalid: allowed is a list of numbers")
    low, high = raw.get("low"), raw.get("high")
    if not values:
        if not (num(low) and num(high) and low <= high):
            raise ValueError(f"{w}: low = {low!r}, high = {high!r} are invalid: allowed are "
                             "two numbers with low <= high (or values = [...])")
    n = raw.get("n", 3)
    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
        raise ValueError(f"{w}: n = {n!r} is invalid: allowed range is integers >= 1")
    log, integer = raw.get("log", False), raw.get("integer", False)
    if not isinstance(log, bool) or not isinstance(integer, bool):
        raise ValueError(f"{w}: log and integer take true or false")
    if log and not values and not low > 0:
        raise ValueError(f"{w}: log = true needs low > 0")
    return Parameter(key, None if low is None else float(low),
                     None if high is None else float(high), tuple(float(v) for v in values),
                     n, log, integer)


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep spec (see the module doc for the file format).

    Attributes
    ----------
    name : str
    scenarios : tuple of (name, TOML document, base folder or None)
    controllers : tuple of str
    sampler : {"grid", "random", "lhs"}
    n_samples : int — samples of ``random`` and ``lhs`` (grid: the product of the grids)
    seed : int — the sampler's seed
    seeds : tuple of int — sensor seeds; every sample runs once per seed
    dob : tuple of bool — without and/or with the disturbance observer
    coordinates : tuple of str — ``angles`` (θ, φ) and/or ``curvature`` (κ): the robot's
        and the controllers' coordinates (:class:`~hrcr.robot.ContinuumRobot`); in
        curvature coordinates the robot uses the exact rotational energy (required there)
        and a step's q0 and target are the same configurations, converted
    parameters : tuple of Parameter
    chunk_size : int — runs per task
    save_every : int — RK4 steps per saved row of each run (metrics resolution)
    fail_rms_mm : float — a tracking run fails above this RMS error after 1 s
    text : str — the spec as written (stored in the table's metadata)
    source : str
    """

    name: str
    scenarios: tuple[tuple[str, dict, str | None], ...]
    controllers: tuple[str, ...]
    sampler: str = "random"
    n_samples: int = 16
    seed: int = 0
    seeds: tuple[int, ...] = (0,)
    dob: tuple[bool, ...] = (False,)
    coordinates: tuple[str, ...] = ("angles",)
    parameters: tuple[Parameter, ...] = ()
    chunk_size: int = 64
    save_every: int = 1
    fail_rms_mm: float = 5.0
    description: str = ""
    text: str = ""
    source: str = "<text>"
    #: the spec itself sets the step (``dt_s`` in its ``[scenario]`` table or its
    #: parameters): taken as right for the plant (no finer-plant rule)
    fixed_step: bool = False
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def digest(self) -> str:
        """SHA-256 of what determines the table (not the chunk size)."""
        doc = {"scenarios": [[n, d] for n, d, _ in self.scenarios],
               "controllers": self.controllers, "sampler": self.sampler,
               "n_samples": self.n_samples, "seed": self.seed, "seeds": self.seeds,
               "dob": self.dob, "coordinates": self.coordinates,
               "parameters": [p.__dict__ for p in self.parameters],
               "save_every": self.save_every, "fail_rms_mm": self.fail_rms_mm}
        if self.fixed_step:
            doc["fixed_step"] = True
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()

    def samples(self) -> np.ndarray:
        """(S, P) parameter values, one row per sample."""
        P = len(self.parameters)
        if P == 0:
            return np.zeros((1, 0))
        if self.sampler == "grid":
            grids = [p.grid() for p in self.parameters]
            return np.array(list(itertools.product(*grids)), dtype=np.float64).reshape(-1, P)
        if self.sampler == "random":
            u = np.random.default_rng(self.seed).random((self.n_samples, P))
        else:
            u = latin_hypercube(self.n_samples, P, self.seed)
        return np.column_stack([p.from_unit(u[:, j]) for j, p in enumerate(self.parameters)])

    @property
    def fine_plant(self) -> bool:
        """True if the spec varies the plant's arcs per section (``plant.…arcs``): a plant
        finer than the controllers' model, which runs in curvature coordinates only."""
        return any(p.key.startswith("plant.") and p.key.split(".")[-1] == "arcs"
                   for p in self.parameters)

    def runs(self) -> list[tuple[int, str, str, bool, int, int, str]]:
        """Every run as (run_id, scenario, controller, dob, sample, seed, coordinates), in
        table order."""
        S = self.samples().shape[0]
        out = []
        for co in self.coordinates:
            for sc, _, _ in self.scenarios:
                for c in self.controllers:
                    for d in self.dob:
                        for s in range(S):
                            for seed in self.seeds:
                                out.append((len(out), sc, c, d, s, seed, co))
        return out


def latin_hypercube(n: int, d: int, seed: int) -> np.ndarray:
    """(n, d) Latin-hypercube samples in [0, 1): the values of SciPy's
    ``qmc.LatinHypercube(d, seed=seed).random(n)`` (scrambled, strength 1, no
    optimisation; the tests hold the two equal). Written out because importing
    ``scipy.stats`` for it took 0.34 s, a twentieth of a warm ``hrcr reproduce``: each
    column is a random permutation of the n strata, jittered uniformly inside them."""
    rng = np.random.default_rng(seed)
    jitter = rng.uniform(size=(n, d))
    perms = np.tile(np.arange(1, n + 1), (d, 1))
    for i in range(d):
        rng.shuffle(perms[i, :])
    return (perms.T - jitter) / n


def _doc_for(name_or_path: str, base: Path | None) -> tuple[str, dict, str | None]:
    from .scenario import builtin_scenarios

    p = Path(name_or_path)
    if p.suffix == ".toml":
        if base is not None and not p.is_absolute():
            p = base / p
        if not p.is_file():
            raise ValueError(f"scenario file {str(p)!r} does not exist")
        with open(p, "rb") as fh:
            return p.stem, tomllib.load(fh), str(p.parent)
    if name_or_path not in builtin_scenarios():
        raise ValueError(f"scenario {name_or_path!r} is unknown: built-in are "
                         f"{builtin_scenarios()}")
    text = (resources.files("hrcr") / "scenarios" / f"{name_or_path}.toml").read_text()
    return name_or_path, tomllib.loads(text), None


def spec_from_text(text: str, source: str = "<text>", base_dir: Path | None = None
                   ) -> SweepSpec:
    """Parse a sweep spec from TOML text; ValueError naming the key otherwise."""
    where = _where(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{where}: not valid TOML: {exc}") from None
    extra = set(data) - {"sweep", "parameters", "scenario"}
    if extra:
        raise ValueError(f"{where}: unknown table(s) {sorted(extra)}; allowed are [sweep], "
                         "[parameters], [scenario]")
    overlay = data.get("scenario", {})
    if not isinstance(overlay, dict):
        raise ValueError(f"{where}: [scenario] must be a table (keys merged into every "
                         "scenario file)")
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise ValueError(f"{where}: missing table [sweep]")
    bad = set(sw) - _SWEEP_KEYS
    if bad:
        raise ValueError(f"{where} [sweep]: unknown key(s) {sorted(bad)}; allowed are "
                         f"{sorted(_SWEEP_KEYS)}")
    from .controllers.registry import REGISTRY

    scen = sw.get("scenarios", ["step"])
    if isinstance(scen, str):
        scen = [scen]
    if not (isinstance(scen, list) and scen and all(isinstance(s, str) for s in scen)):
        raise ValueError(f"{where} [sweep]: scenarios = {scen!r} is invalid: allowed is a list "
                         "of scenario names or TOML files")
    ctrls = sw.get("controllers", ["pid", "flc", "smc"])
    if not (isinstance(ctrls, list) and ctrls and all(c in REGISTRY for c in ctrls)):
        raise ValueError(f"{where} [sweep]: controllers = {ctrls!r} is invalid: allowed are "
                         f"{', '.join(REGISTRY)}")
    sampler = sw.get("sampler", "random")
    if sampler not in _SAMPLERS:
        raise ValueError(f"{where} [sweep]: sampler = {sampler!r} is invalid: allowed are "
                         f"{', '.join(_SAMPLERS)}")

    def integer(key, default, lo):
        v = sw.get(key, default)
        if not (isinstance(v, int) and not isinstance(v, bool) and v >= lo):
            raise ValueError(f"{where} [sweep]: {key} = {v!r} is invalid: allowed range is "
                             f"integers >= {lo}")
        return v

    seeds = sw.get("seeds", [0])
    if not (isinstance(seeds, list) and seeds and all(
            isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**32 for s in seeds)):
        raise ValueError(f"{where} [sweep]: seeds = {seeds!r} is invalid: allowed is a list of "
                         "integers in 0..2**32-1")
    dob = sw.get("dob", [False])
    if isinstance(dob, bool):
        dob = [dob]
    if not (isinstance(dob, list) and dob and all(isinstance(d, bool) for d in dob)):
        raise ValueError(f"{where} [sweep]: dob = {dob!r} is invalid: allowed is true, false "
                         "or a list of them")
    coords = sw.get("coordinates", ["angles"])
    if isinstance(coords, str):
        coords = [coords]
    if not (isinstance(coords, list) and coords and all(c in _COORDINATES for c in coords)):
        raise ValueError(f"{where} [sweep]: coordinates = {coords!r} is invalid: allowed are "
                         "angles, curvature (or a list of them)")
    fail = sw.get("fail_rms_mm", 5.0)
    if not (isinstance(fail, int | float) and not isinstance(fail, bool) and fail > 0):
        raise ValueError(f"{where} [sweep]: fail_rms_mm = {fail!r} is invalid: allowed range "
                         "is (0, inf) mm")
    raw_params = data.get("parameters", {})
    if not isinstance(raw_params, dict):
        raise ValueError(f"{where}: [parameters] must be a table")
    params = tuple(_parse_parameter(k, v, where) for k, v in _flatten_params(raw_params))
    spec = SweepSpec(
        name=str(sw.get("name", Path(source).stem)),
        scenarios=tuple((n, _merge(d, overlay), b)
                        for n, d, b in (_doc_for(s, base_dir) for s in scen)),
        controllers=tuple(ctrls), sampler=sampler,
        n_samples=integer("n_samples", 16, 1), seed=integer("seed", 0, 0),
        seeds=tuple(seeds), dob=tuple(dob), coordinates=tuple(coords), parameters=params,
        chunk_size=integer("chunk_size", 64, 1), save_every=integer("save_every", 1, 1),
        fail_rms_mm=float(fail), description=str(sw.get("description", "")), text=text,
        source=source, fixed_step="dt_s" in overlay or any(
            p.key == "scenario.dt_s" for p in params),
    )
    # a sweep runs compiled: RK4, or dopri5 with continuous-time controllers throughout
    swept = [p.key for p in params if p.key.split(".")[0] == "sensor"
             or p.key.startswith("scenario.sensor.")]
    for name, doc, _ in spec.scenarios:
        method = doc.get("method", "rk4")
        if method not in ("rk4", "dopri5"):
            raise ValueError(f"{where} [scenario]: method = {show(method)} is invalid in a "
                             f"sweep (scenario {name}): allowed are rk4, dopri5")
        if method != "rk4" and swept:
            raise ValueError(f"{where} [parameters]: {show(swept[0])} sweeps a sensor, but "
                             f"method = {show(method)} (scenario {name}) runs continuous-time "
                             "controllers only: allowed with method = rk4")
    # every key must apply: build the first run of each scenario with the first sample
    vals = spec.samples()[0] if spec.samples().size else np.zeros(0)
    for sc, co in itertools.product([s for s, _, _ in spec.scenarios], spec.coordinates):
        try:
            _build(spec, sc, spec.controllers[0], spec.dob[-1], vals, spec.seeds[0], co,
                   reference=False)
        except (ValueError, KeyError, IndexError, TypeError) as exc:
            raise ValueError(f"{where}: {exc}") from None
    return spec


def _merge(doc: dict, overlay: dict) -> dict:
    """``doc`` with the tables and keys of ``overlay`` merged in (overlay wins)."""
    out = copy.deepcopy(doc)
    for k, v in overlay.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _flatten_params(raw: dict, prefix: str = ""):
    """TOML reads ``plant.mass_scale = {...}`` (unquoted) as nested tables: undo that."""
    for k, v in raw.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not (set(v) & {"low", "high", "values"}):
            yield from _flatten_params(v, key + ".")
        else:
            yield key, v


def load_spec(path: str | Path) -> SweepSpec:
    """Read a sweep spec: a TOML file, or the name of a built-in one (:func:`builtin_sweeps`)."""
    p = Path(path)
    if p.suffix != ".toml" and not p.is_file():
        names = builtin_sweeps()
        if str(path) not in names:
            raise ValueError(f"sweep spec {str(path)!r} is unknown: built-in are {names}")
        text = (resources.files("hrcr") / "sweeps" / f"{path}.toml").read_text()
        return spec_from_text(text, f"hrcr/sweeps/{path}.toml")
    if not p.is_file():
        raise ValueError(f"sweep spec {str(p)!r} does not exist")
    return spec_from_text(p.read_text(), str(p), p.parent)


def builtin_sweeps() -> list[str]:
    """Names of the sweep specs shipped with hrcr (the uncertainty scenarios)."""
    root = resources.files("hrcr") / "sweeps"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


# --- building one run -----------------------------------------------------------------


def _set_path(doc: Any, parts: list[str], value: float, key: str) -> None:
    """Set ``doc[parts]`` to value; '*' applies to every element; a number written into a
    list sets every element."""
    head, rest = parts[0], parts[1:]
    if head == "*":
        if not isinstance(doc, list):
            raise ValueError(f"parameter {key!r}: '*' applies to a list")
        for item in doc:
            _set_path(item, rest, value, key) if rest else None
        if not rest:
            for i in range(len(doc)):
                doc[i] = value
        return
    if isinstance(doc, list):
        try:
            i = int(head)
            doc[i]
        except (ValueError, IndexError):
            raise ValueError(f"parameter {key!r}: {head!r} is not an index of a list of "
                             f"{len(doc)}") from None
        if rest:
            _set_path(doc[i], rest, value, key)
        else:
            doc[i] = value
        return
    if not isinstance(doc, dict):
        raise ValueError(f"parameter {key!r}: {head!r} does not name a table")
    if rest:
        if head not in doc:
            doc[head] = {}
        _set_path(doc[head], rest, value, key)
        return
    if isinstance(doc.get(head), list):
        doc[head] = [value] * len(doc[head])
    else:
        doc[head] = value


def _robot_with(base, edits: list[tuple[list[str], float, str]]):
    from .params import robot_from_dict, robot_to_dict
    from .scenario import scale_robot

    if not edits:
        return base
    d = robot_to_dict(base)
    scale = {"mass_scale": 1.0, "stiffness_scale": 1.0}
    explicit = False
    for parts, v, key in edits:
        if len(parts) == 1 and parts[0] in scale:
            if not v > 0:
                raise ValueError(f"parameter {key!r} = {v!r} is invalid: allowed range is "
                                 "(0, inf)")
            scale[parts[0]] = v
        else:
            explicit = True
            _set_path(d, parts, int(v) if parts[-1] in ("n_disks", "n_cables", "arcs") else v,
                      key)
    try:
        robot = robot_from_dict(d) if explicit else base
    except ValueError as exc:
        raise ValueError(f"parameters {[k for _, _, k in edits]}: {exc}") from None
    return scale_robot(robot, scale["mass_scale"], scale["stiffness_scale"])


def _num(v: float):
    return int(v) if float(v).is_integer() and abs(v) < 2**53 else float(v)


def _to_curvature(doc: dict) -> None:
    """Switch a scenario document to curvature coordinates: the robot's coordinates and
    rotational energy, and a step's q0 and target converted (same configurations)."""
    from .kinematics import to_curvature

    robot = doc.setdefault("robot", {})
    robot["coordinates"] = "curvature"
    robot["rotational_ke"] = "exact"
    step = doc.get("step", {})
    for key in ("q0", "q_target"):
        for suf, f in (("_deg", math.pi / 180.0), ("_rad", 1.0)):
            if key + suf in step:
                q = np.asarray(step.pop(key + suf), dtype=np.float64) * f
                step[key + "_rad"] = to_curvature(q).tolist()
    pg = doc.get("path", {})
    for suf, f in (("_deg", math.pi / 180.0), ("_rad", 1.0)):
        if "q_guess" + suf in pg:
            q = np.asarray(pg.pop("q_guess" + suf), dtype=np.float64) * f
            pg["q_guess_rad"] = to_curvature(q).tolist()


def _build(spec: SweepSpec, scenario: str, controller: str, dob: bool, values: np.ndarray,
           seed: int, coordinates: str = "angles", reference: bool = True):
    """(plant, controller, group key, reference, q0, loads, sensor, scenario) of one run
    (the reference None unless ``reference``: a tracking scenario's is an IK solve along
    its path, which checking a spec's keys does not need)."""
    from .controllers import make
    from .loads import TipPayload
    from .robot import ContinuumRobot
    from .scenario import scenario_from_dict
    from .studies import scenario_step

    name, doc0, base = next(s for s in spec.scenarios if s[0] == scenario)
    sc_edits, plant_edits, model_edits = [], [], []
    payload = 0.0
    for p, v in zip(spec.parameters, values, strict=True):
        parts = p.key.split(".")
        head = parts[0]
        if head == "plant":
            plant_edits.append((parts[1:], float(v), p.key))
        elif head == "model":
            model_edits.append((parts[1:], float(v), p.key))
        elif head == "load":
            payload = float(v)
            if payload < 0:
                raise ValueError(f"parameter {p.key!r} = {payload} is invalid: allowed range "
                                 "is [0, inf) kg")
        else:
            path = parts[1:] if head == "scenario" else parts
            sc_edits.append((path, _num(v), p.key))
    ck = json.dumps([name, dob, coordinates, [(k, v) for k, v, _ in sc_edits]])
    cache = spec._cache
    sc = cache.get(("scenario", ck))
    if sc is None:
        doc = copy.deepcopy(doc0)
        for parts, v, key in sc_edits:
            _set_path(doc, parts, v, key)
        # the run's DOB variant: the scenario's [dob] (or the default one), or none
        if dob:
            doc.setdefault("dob", {})["enabled"] = True
        else:
            doc.pop("dob", None)
        if coordinates == "curvature":
            _to_curvature(doc)
        sc = scenario_from_dict(doc, f"{name} (swept)", None if base is None else Path(base))
        if len(cache) > 4096:
            cache.clear()
        cache[("scenario", ck)] = sc
    rk = ("robots", ck, json.dumps([(k, v) for k, v, _ in plant_edits + model_edits]))
    robots = cache.get(rk)
    if robots is None:
        plant = ContinuumRobot(_robot_with(sc.plant or sc.robot, plant_edits), sc.coordinates)
        model = ContinuumRobot(_robot_with(sc.robot, model_edits), sc.coordinates)
        robots = cache[rk] = (plant, model)
    plant, model = robots
    if plant.n_q != model.n_q:
        from .fidelity import check_fidelity_pair

        try:
            check_fidelity_pair(plant, model)
        except ValueError as exc:
            keys = [k for _, _, k in plant_edits + model_edits]
            raise ValueError(f"parameters {keys} ({coordinates} coordinates): {exc}") from None
    ctrl = make(controller, model, **sc.gains.get(controller, {}))
    if sc.dob is not None:
        from .controllers.dob import with_dob

        ctrl = with_dob(ctrl, sc.dob)
    sensor = sc.sensor
    if sensor is not None:
        sensor = replace(sensor, seed=int(seed))
    loads = list(sc.loads) + ([TipPayload(mass=payload)] if payload > 0 else [])
    # the step a run of this scenario takes (its sensor's rate is the seeded one's); a
    # step the spec sets is right for its plant as it is
    dt = scenario_step(sc, ctrl, None if spec.fixed_step else plant)
    gk = json.dumps([name, coordinates, sc.kind, sc.t_final, dt, sc.method, sc.rtol, sc.atol,
                     sc.torque_limit,
                     {k: np.asarray(v).tolist() for k, v in sc.step.items()},
                     {k: np.asarray(v).tolist() for k, v in sc.path.items()},
                     [s.length for s in model.params.sections], controller])
    ref = cache.get(("ref", gk))
    if ref is None and reference:
        from .studies import reference_for

        ref = cache[("ref", gk)] = reference_for(sc, model)
    return plant, ctrl, gk, ref, loads, sensor, sc, dt


# --- running chunks -----------------------------------------------------------------------


def _columns(spec: SweepSpec) -> list[tuple[str, str]]:
    """(name, type) of every column, in order; types: int, str, bool, float."""
    cols = [("run_id", "int"), ("scenario", "str"), ("kind", "str"), ("controller", "str"),
            ("dob", "bool"), ("coordinates", "str"), ("sample", "int"), ("seed", "int")]
    cols += [(p.key, "float") for p in spec.parameters]
    cols += [("status", "str"), ("message", "str"), ("failed", "bool")]
    cols += [(a, "float") for a in AGGREGATES]
    names = []
    for _, doc, _ in spec.scenarios:
        n = int(doc.get("robot", {}).get("n_sections", 2))
        for i in range(1, n + 1):
            for a in ("theta", "phi"):
                if f"{a}{i}" not in names:
                    names.append(f"{a}{i}")
    cols += [(f"{c}.{m}", "float") for c in names for m in STEP_METRICS]
    cols += [(m, "float") for m in TRACK_METRICS]
    return cols


def _row(spec: SweepSpec, run, values, res, sc) -> dict:
    from .metrics import result_step_metrics

    run_id, scen, ctrl, dob, sample, seed, coords = run
    row: dict[str, Any] = {"run_id": run_id, "scenario": scen, "kind": sc.kind,
                           "controller": ctrl, "dob": dob, "coordinates": coords,
                           "sample": sample, "seed": seed}
    for p, v in zip(spec.parameters, values, strict=True):
        row[p.key] = float(v)
    row["status"], row["message"] = res.status, res.message
    failed = not res.ok
    if res.ok and len(res.t) > 1:
        row["peak_torque_Nm"] = float(np.max(np.abs(res.tau)))
        if sc.kind == "step":
            per = result_step_metrics(res)
            for c, m in per.items():
                for k in STEP_METRICS:
                    row[f"{c}.{k}"] = m[k]
            settle = [m["settling_time_5pct_s"] for m in per.values()]
            row["settling_time_s"] = None if None in settle else max(settle)
            over = [m["overshoot_pct"] for m in per.values() if m["overshoot_pct"] is not None]
            row["overshoot_pct"] = max(over) if over else None
            row["steady_state_error_deg"] = max(m["steady_state_error_deg"]
                                                for m in per.values())
            failed = row["settling_time_s"] is None
        else:
            row.update(res.tracking_metrics())
            failed = not row["rms_error_after_1s_mm"] <= spec.fail_rms_mm
    row["failed"] = bool(failed)
    return row


def run_chunk(spec: SweepSpec, run_ids: Sequence[int], threads: int | None = None) -> dict:
    """Run the given runs of ``spec``; returns the columns {name: list} of their rows.

    Runs that share a reference, step and controller form one
    :func:`~hrcr.simulate.simulate_batch` batch; the batches' runs share one pool of
    threads (costliest first); only the metrics are kept.
    ``threads`` sets numba's thread count for this call (None: leave it).
    """
    import numba

    from .simulate import DEFAULT_BATCH_MEMORY, _prepare_batch, run_jobs

    if threads is not None:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    runs = spec.runs()
    samples = spec.samples()
    groups: dict[str, list] = {}
    for rid in run_ids:
        run = runs[rid]
        _, scen, ctrl, dob, s, seed, coords = run
        built = _build(spec, scen, ctrl, dob, samples[s], seed, coords)
        groups.setdefault(built[2], []).append((run, built))
    # every group's runs in one pool of threads (costliest first), then the rows; the
    # groups' arrays exist together, so they share one memory budget
    jobs, finishers = [], []
    budget = DEFAULT_BATCH_MEMORY
    for items in groups.values():
        b0 = items[0][1]
        sc, ref, dt = b0[6], b0[3], b0[7]
        ref_, q0 = ref
        gjobs, finish, need = _prepare_batch(
            [b[0] for _, b in items], [b[1] for _, b in items], ref_, t_final=sc.t_final,
            dt=dt, q0=q0, loads=[b[4] for _, b in items], sensor=[b[5] for _, b in items],
            torque_limit=sc.torque_limit, save_every=spec.save_every, memory_limit=budget,
            method=sc.method, rtol=sc.rtol, atol=sc.atol,
            derived=False)  # only the metrics are kept
        budget -= need
        jobs.extend(gjobs)
        finishers.append((items, finish))
    run_jobs(jobs)
    rows = []
    for items, finish in finishers:
        for (run, b), res in zip(items, finish(), strict=True):
            rows.append(_row(spec, run, samples[run[4]], res, b[6]))
    rows.sort(key=lambda r: r["run_id"])
    return {name: [r.get(name) for r in rows] for name, _ in _columns(spec)}


def _schema(spec: SweepSpec):
    import pyarrow as pa

    types = {"int": pa.int64(), "str": pa.string(), "bool": pa.bool_(), "float": pa.float64()}
    return pa.schema([(n, types[t]) for n, t in _columns(spec)])


def _to_table(spec: SweepSpec, cols: dict, meta: dict):
    import pyarrow as pa

    schema = _schema(spec).with_metadata({k.encode(): v.encode() for k, v in meta.items()})
    return pa.Table.from_pydict(cols, schema=schema)


def _metadata(spec: SweepSpec) -> dict[str, str]:
    import numba

    from . import __version__

    prov = {"hrcr_version": __version__, "python": platform.python_version(),
            "numpy": np.__version__, "numba": numba.__version__,
            "platform": platform.platform(), "date": _dt.datetime.now(_dt.UTC).isoformat(
                timespec="seconds")}
    return {"hrcr.sweep.spec": spec.text, "hrcr.sweep.source": spec.source,
            "hrcr.sweep.digest": spec.digest, "hrcr.sweep.provenance": json.dumps(prov)}


def read_table(path: str | Path):
    """Read a sweep's Parquet file: (pyarrow Table, metadata dict with ``spec`` text,
    ``digest`` and ``provenance``)."""
    import pyarrow.parquet as pq

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"sweep table {str(p)!r} does not exist")
    try:
        t = pq.read_table(p)
    except Exception as exc:  # pyarrow raises its own error types
        raise ValueError(f"sweep table {p}: not a Parquet file ({exc})") from None
    md = {k.decode(): v.decode() for k, v in (t.schema.metadata or {}).items()}
    if "hrcr.sweep.digest" not in md:
        raise ValueError(f"sweep table {p}: no hrcr sweep metadata (not written by hrcr sweep)")
    return t, {"spec": md.get("hrcr.sweep.spec", ""), "digest": md["hrcr.sweep.digest"],
               "source": md.get("hrcr.sweep.source", ""),
               "provenance": json.loads(md.get("hrcr.sweep.provenance", "{}"))}


class StaleTableWarning(UserWarning):
    """Tables another sweep spec wrote were moved aside (``run_sweep(replace_stale=True)``)."""


def _done(spec: SweepSpec, out: Path, parts: Path, overwrite: bool,
          replace_stale: bool = False) -> tuple[list, set]:
    """Existing tables (final file and chunk files) and their run ids. With
    ``replace_stale``, if any of them was written by another spec, all of them are moved
    aside (renamed ``….stale-<their digest>``, nothing deleted) instead of refused."""
    import pyarrow.parquet as pq

    tables, done, digests = [], set(), []
    files = ([out] if out.is_file() else []) + sorted(parts.glob("chunk-*.parquet"))
    if overwrite:
        for f in files:
            f.unlink()
        return [], set()
    for f in files:
        t = pq.read_table(f)
        digests.append((t.schema.metadata or {}).get(b"hrcr.sweep.digest", b"").decode())
        tables.append(t)
    stale = [f for f, d in zip(files, digests, strict=True) if d != spec.digest]
    if stale:
        if not replace_stale:
            raise ValueError(f"{stale[0]} was written by another sweep spec (or none): pass "
                             "--overwrite to replace it, or another output file")
        # beside ``out`` (the parts folder is removed when the sweep ends)
        moved = [_move_aside(g, d, out.parent / (g.name if g == out else
                                                 f"{parts.name}-{g.name}"))
                 for g, d in zip(files, digests, strict=True)]
        warnings.warn(f"{out}: written by another sweep spec (or hrcr version); moved "
                      f"aside to {moved[0]}" + (f" and {len(moved) - 1} more"
                                                if len(moved) > 1 else ""),
                      StaleTableWarning, stacklevel=3)
        return [], set()
    for t in tables:
        done.update(t.column("run_id").to_pylist())
    return tables, done


def _move_aside(f: Path, digest: str, to: Path) -> Path:
    """Rename ``f`` to a free ``<to>.stale-<digest[:12]>[-k]``; the new path."""
    base = to.with_name(f"{to.name}.stale-{(digest or 'none')[:12]}")
    g, k = base, 1
    while g.exists():
        g = base.with_name(f"{base.name}-{k}")
        k += 1
    f.rename(g)
    return g


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    backend: str = "threads",
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_size: int | None = None,
    overwrite: bool = False,
    replace_stale: bool = False,
    progress: Callable[[int, int], None] | None = None,
):
    """Run a sweep and write its table to ``out`` (Parquet); returns the table.

    Parameters
    ----------
    spec : SweepSpec
    out : path of the ``.parquet`` file; finished chunks go to ``out.parts/`` until the
        end, so an interrupted sweep resumes where it stopped (rows already in ``out`` or
        its parts are skipped)
    backend : {"threads", "processes", "dask"}
        ``threads``: chunks two at a time in this process (one's Python work overlaps the
        other's compiled runs), each over numba's threads;
        ``processes``: a pool of ``workers`` processes (one numba thread each);
        ``dask``: tasks on a Dask cluster — ``scheduler`` (``tcp://HOST:PORT``) or, when
        None, a ``LocalCluster`` of ``workers`` processes (one thread each)
    chunk_size : runs per task (default the spec's)
    overwrite : remove what ``out`` and its parts hold and run every row again
    replace_stale : resume the rows this spec wrote, but where ``out`` or its parts hold a
        table another spec (or hrcr version) wrote, move them all aside (renamed
        ``….stale-<digest>``, a :class:`StaleTableWarning`) and run every row, instead of
        refusing them
    progress : called as ``progress(done, total)`` after each chunk

    Returns
    -------
    pyarrow.Table — every row, ordered by ``run_id``
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .io import write_atomic

    if backend not in ("threads", "processes", "dask"):
        raise ValueError(f"backend = {backend!r} is invalid: allowed are threads, processes, "
                         "dask")
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers = {workers!r} is invalid: allowed range is integers >= 1")
    out = Path(out)
    if out.suffix != ".parquet":
        raise ValueError(f"output {str(out)!r} is invalid: allowed is a .parquet file")
    out.parent.mkdir(parents=True, exist_ok=True)
    parts = out.with_name(out.name + ".parts")
    parts.mkdir(exist_ok=True)
    tables, done = _done(spec, out, parts, overwrite, replace_stale)
    total = len(spec.runs())
    todo = [r for r in range(total) if r not in done]
    size = int(chunk_size or spec.chunk_size)
    if size < 1:
        raise ValueError(f"chunk_size = {size!r} is invalid: allowed range is integers >= 1")
    chunks = [todo[i:i + size] for i in range(0, len(todo), size)]
    meta = _metadata(spec)
    count = len(done)
    if progress:
        progress(count, total)

    def finished(ids, cols):
        nonlocal count
        t = _to_table(spec, cols, meta)
        buf = pa.BufferOutputStream()
        pq.write_table(t, buf)
        write_atomic(parts / f"chunk-{ids[0]:09d}.parquet", buf.getvalue().to_pybytes())
        tables.append(t)
        count += len(ids)
        if progress:
            progress(count, total)

    if chunks:
        if backend == "threads":
            _run_threads(spec, chunks, finished)
        else:
            bare = replace(spec, _cache={})  # what workers receive: no cached robots
            if backend == "processes":
                _run_processes(bare, chunks, workers or os.cpu_count() or 1, finished)
            else:
                _run_dask(bare, chunks, workers, scheduler, finished)
    table = _ordered(tables) if tables else _to_table(spec, {n: [] for n, _ in _columns(spec)},
                                                       {})
    table = table.replace_schema_metadata({k.encode(): v.encode() for k, v in meta.items()})
    buf = pa.BufferOutputStream()
    pq.write_table(table, buf)
    write_atomic(out, buf.getvalue().to_pybytes())
    for f in parts.glob("chunk-*.parquet"):
        f.unlink()
    parts.rmdir()
    return table


def _ordered(tables):
    """The chunks' tables as one, ordered by ``run_id``: each chunk holds consecutive
    runs in order, so sorting the chunks is enough (``Table.sort_by`` imports
    pyarrow.compute, 0.35 s); any other case is sorted row by row."""
    import pyarrow as pa

    tables = sorted((t.replace_schema_metadata(None) for t in tables if t.num_rows),
                    key=lambda t: t.column("run_id")[0].as_py()) or \
        [t.replace_schema_metadata(None) for t in tables[:1]]
    table = pa.concat_tables(tables)
    ids = table.column("run_id").to_numpy()
    if ids.size > 1 and not np.all(np.diff(ids) > 0):
        table = table.sort_by("run_id")
    return table


def _run_threads(spec, chunks, finished):
    """The chunks in this process, two at a time: one chunk's Python work (building its
    runs, computing its rows) overlaps the other's compiled runs, which release the GIL.
    Each chunk's runs use numba's threads, as many as the caller's setting (numba's count
    is per thread)."""
    from concurrent.futures import ThreadPoolExecutor

    import numba

    _run_pool(ThreadPoolExecutor(max_workers=2), spec, chunks, numba.get_num_threads(),
              finished)


def _run_processes(spec, chunks, workers, finished):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    _run_pool(ProcessPoolExecutor(max_workers=workers, mp_context=ctx), spec, chunks, 1,
              finished)


def _run_pool(ex, spec, chunks, threads, finished):
    """The chunks on the executor ``ex`` (``threads`` numba threads each). A chunk's rows
    are written as soon as it finishes; the first error cancels the chunks not yet started
    and is raised once the running ones end."""
    from concurrent.futures import as_completed

    try:
        futs = {ex.submit(run_chunk, spec, ids, threads): ids for ids in chunks}
        for f in as_completed(futs):
            finished(futs[f], f.result())
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _run_dask(spec, chunks, workers, scheduler, finished):
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ValueError("the Dask backend needs dask.distributed: pip install "
                         "'hrcr[dist]'") from None
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as exc:
            raise ValueError(f"--scheduler {scheduler!r}: cannot connect ({exc})") from None
    # one thread per task: Dask runs as many tasks at once as a worker has threads, so a
    # task that spread over numba's threads (all the machine's cores) would oversubscribe
    threads = 1
    try:
        fspec = client.scatter(spec, broadcast=True)
        futs = [client.submit(run_chunk, fspec, ids, threads, pure=False) for ids in chunks]
        ids_of = {f.key: ids for f, ids in zip(futs, chunks, strict=True)}
        for f in as_completed(futs):
            finished(ids_of[f.key], f.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# --- summaries --------------------------------------------------------------------------


def run_label(controller: str, dob: bool, coordinates: str = "angles") -> str:
    """``smc``, ``smc+dob``, ``smc@curvature``, ``smc+dob@curvature``."""
    return controller + ("+dob" if dob else "") + ("" if coordinates == "angles"
                                                   else f"@{coordinates}")


def _labels(cols: dict) -> list[str]:
    co = cols.get("coordinates") or ["angles"] * len(cols["run_id"])
    return [run_label(c, d, k) for c, d, k in zip(cols["controller"], cols["dob"], co,
                                                   strict=True)]


def summarize(table) -> dict[str, dict[str, dict]]:
    """Per scenario and controller (and DOB): runs, failure rate and the distributions
    (median, 5th/95th percentiles) of settling time, overshoot, RMS tracking error and
    peak torque, over the runs that did not fail.

    Returns
    -------
    {scenario: {label: {"runs", "failure_rate", metric: {"median", "p5", "p95"}}}} where
    label is :func:`run_label` (the controller, ``+dob`` with the disturbance observer,
    ``@curvature`` in curvature coordinates).
    """
    cols = table.to_pydict()
    out: dict[str, dict[str, dict]] = {}
    n = len(cols["run_id"])
    labels = _labels(cols)
    keys = sorted({(cols["scenario"][i], labels[i]) for i in range(n)},
                  key=lambda k: (k[0], "@" in k[1], "+dob" in k[1], k[1]))
    for scen, label in keys:
        idx = [i for i in range(n) if cols["scenario"][i] == scen and labels[i] == label]
        entry: dict[str, Any] = {"runs": len(idx),
                                 "failure_rate": float(np.mean([cols["failed"][i]
                                                                for i in idx]))}
        for m in ("settling_time_s", "overshoot_pct", "rms_error_mm", "peak_torque_Nm"):
            v = np.array([cols[m][i] for i in idx if cols[m][i] is not None
                          and not cols["failed"][i]], dtype=float)
            entry[m] = ({"median": float(np.median(v)), "p5": float(np.percentile(v, 5)),
                         "p95": float(np.percentile(v, 95)), "n": int(v.size)} if v.size
                        else None)
        out.setdefault(scen, {})[label] = entry
    return out


def format_summary(summary: dict) -> str:
    """Plain-text tables of :func:`summarize`."""
    lines = []
    heads = (("settling_time_s", "settling s"), ("overshoot_pct", "overshoot %"),
             ("rms_error_mm", "RMS err mm"), ("peak_torque_Nm", "peak |τ| N·m"))
    for scen, per in summary.items():
        lines.append(f"scenario {scen}: median [p5, p95] over runs that did not fail")
        lines.append(f"{'controller':<20}{'runs':>6}{'failed':>8}"
                     + "".join(f"{h:>26}" for _, h in heads))
        for label, e in per.items():
            cells = []
            for m, _ in heads:
                d = e[m]
                cells.append(f"{'—':>26}" if d is None else
                             f"{d['median']:>10.4g} [{d['p5']:.3g}, {d['p95']:.3g}]".rjust(26))
            lines.append(f"{label:<20}{e['runs']:>6}{100 * e['failure_rate']:>7.1f}%"
                         + "".join(cells))
        lines.append("")
    return "\n".join(lines).rstrip()


def plot_summary(table, path: str | Path) -> Path:
    """Box plots per controller of settling time, overshoot, RMS tracking error and peak
    torque, and the failure rate; written to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .viz.figures import save

    cols = table.to_pydict()
    n = len(cols["run_id"])
    lab = _labels(cols)
    labels = sorted(set(lab), key=lambda k: ("@" in k, "+dob" in k, k))
    metrics = (("settling_time_s", "settling time 5 % [s]"), ("overshoot_pct", "overshoot [%]"),
               ("rms_error_mm", "RMS tracking error [mm]"), ("peak_torque_Nm", "peak |τ| [N·m]"))
    fig, axes = plt.subplots(1, 5, figsize=(20, 4.2))
    for ax, (m, title) in zip(axes, metrics, strict=False):
        data = []
        for label in labels:
            data.append([cols[m][i] for i in range(n)
                         if lab[i] == label and cols[m][i] is not None
                         and not cols["failed"][i]])
        ax.boxplot([d if d else [np.nan] for d in data], tick_labels=labels)
        ax.set_title(title)
        ax.tick_params(axis="x", rotation=30)
    rate = [100 * np.mean([cols["failed"][i] for i in range(n) if lab[i] == label])
            for label in labels]
    axes[-1].bar(labels, rate, color="tab:red")
    axes[-1].set_title("failure rate [%]")
    axes[-1].tick_params(axis="x", rotation=30)
    fig.tight_layout()
    return save(fig, path)
