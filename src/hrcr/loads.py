"""What acts on the plant besides the actuators: point forces, a tip payload, disturbances.

The plant of :func:`hrcr.simulate.simulate` is

    M(q)q̈ + V(q, q̇)q̇ + G(q) + Dq̇ = τ_act + Σ_k J_k(q)ᵀ F_k(t) + τ_d(t),

where F_k is a world-frame force at a backbone point (section i, arc length s) with
Jacobian J_k = ∂x_k/∂q, and τ_d a disturbance in generalised coordinates. Every input is
described as data: a vector and a time profile (constant, step, ramp, sine or a table).
:func:`pack_loads` turns a list of them into :class:`LoadArrays`, which the compiled
closed loop evaluates without calling Python, so it stays compiled and cached.

A :class:`TipPayload` of mass m is a point mass at the end tip: it adds its weight
(the force m·g, through G) and its inertia m·J_tipᵀJ_tip to M, with the matching
velocity term m·J_tipᵀ(J̇_tip q̇) in V(q, q̇)q̇ — the Lagrangian of a point mass rigidly
attached to the tip, so energy stays consistent. It acts on the plant only: a
controller knows of it only if its own model includes it.

Example
-------
>>> from hrcr.loads import PointForce, Step, TipPayload
>>> loads = [PointForce(section=1, s=0.5, force=(0.0, 0.0, -2.0), profile=Step(t0=1.0)),
...          TipPayload(mass=0.1)]
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ._jit import njit

__all__ = [
    "Constant",
    "Disturbance",
    "LoadArrays",
    "PointForce",
    "Profile",
    "Ramp",
    "Sine",
    "Step",
    "Table",
    "TipPayload",
    "pack_loads",
    "profile_from_dict",
]

# profile codes of the compiled evaluator
_CONSTANT, _STEP, _RAMP, _SINE, _TABLE = 0, 1, 2, 3, 4


def _finite(owner: str, name: str, value: float, *, lo: float = -math.inf,
            lo_open: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = value > lo if lo_open else value >= lo
    if not ok:
        rng = f"({lo:g}, inf)" if lo_open else (f"[{lo:g}, inf)" if lo > -math.inf else
                                                 "finite numbers")
        raise ValueError(f"{owner}.{name} = {value!r} is invalid: allowed range is {rng}")
    return float(value)


# --- time profiles -------------------------------------------------------------------


class Profile:
    """A time profile s(t): the load is its vector times s(t) (a :class:`Table` gives the
    vector itself). Subclasses are frozen dataclasses."""

    code: int = _CONSTANT

    def params(self) -> tuple[float, float, float, float]:
        """(t0, t1, frequency, phase) for the compiled evaluator."""
        return (0.0, 0.0, 0.0, 0.0)

    def table(self, dim: int) -> tuple[np.ndarray, np.ndarray]:
        return np.empty(0), np.empty((0, dim))

    def describe(self) -> dict:
        return {"profile": type(self).__name__.lower()}


@dataclass(frozen=True)
class Constant(Profile):
    """s(t) = 1."""

    code = _CONSTANT


@dataclass(frozen=True)
class Step(Profile):
    """s(t) = 0 before ``t0`` (s), 1 from t0 on."""

    t0: float = 0.0
    code = _STEP

    def __post_init__(self) -> None:
        _finite("Step", "t0", self.t0, lo=0.0)

    def params(self):
        return (self.t0, 0.0, 0.0, 0.0)

    def describe(self) -> dict:
        return {"profile": "step", "t0_s": self.t0}


@dataclass(frozen=True)
class Ramp(Profile):
    """s(t) = 0 before ``t0``, rising linearly to 1 at ``t1`` (s), then 1."""

    t0: float = 0.0
    t1: float = 1.0
    code = _RAMP

    def __post_init__(self) -> None:
        _finite("Ramp", "t0", self.t0, lo=0.0)
        _finite("Ramp", "t1", self.t1, lo=self.t0, lo_open=True)

    def params(self):
        return (self.t0, self.t1, 0.0, 0.0)

    def describe(self) -> dict:
        return {"profile": "ramp", "t0_s": self.t0, "t1_s": self.t1}


@dataclass(frozen=True)
class Sine(Profile):
    """s(t) = sin(2π f t + phase), with ``frequency`` f in Hz and ``phase`` in rad."""

    frequency: float = 1.0
    phase: float = 0.0
    code = _SINE

    def __post_init__(self) -> None:
        _finite("Sine", "frequency", self.frequency, lo=0.0, lo_open=True)
        _finite("Sine", "phase", self.phase)

    def params(self):
        return (0.0, 0.0, self.frequency, self.phase)

    def describe(self) -> dict:
        return {"profile": "sine", "frequency_hz": self.frequency, "phase_rad": self.phase}


@dataclass(frozen=True)
class Table(Profile):
    """Piecewise-linear values over time, held constant outside the table.

    Parameters
    ----------
    t : (T,) s, strictly increasing
    values : (T, d) — the load's vector at each time (N for forces, N·m for torques);
        the load's own vector is then ignored.
    """

    t: np.ndarray = field(default_factory=lambda: np.zeros(1))
    values: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    code = _TABLE

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        v = np.asarray(self.values, dtype=np.float64)
        if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ValueError(f"Table.t = {t.tolist()} is invalid: allowed is a non-empty, "
                             "strictly increasing list of finite times (s)")
        if v.ndim != 2 or v.shape[0] != t.size or not np.all(np.isfinite(v)):
            raise ValueError(f"Table.values has shape {v.shape}: allowed is ({t.size}, d) "
                             "finite values")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "values", v)

    def table(self, dim: int) -> tuple[np.ndarray, np.ndarray]:
        if self.values.shape[1] != dim:
            raise ValueError(f"Table.values has {self.values.shape[1]} columns: this load "
                             f"takes {dim}")
        return self.t, self.values

    @classmethod
    def from_csv(cls, path: str | Path, columns: Sequence[str] = ("fx_N", "fy_N", "fz_N")
                 ) -> Table:
        """Read a table ``t_s,<columns>`` (default ``t_s,fx_N,fy_N,fz_N``) from a CSV file."""
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"load table {str(p)!r} does not exist")
        with open(p, newline="") as fh:
            rows = list(csv.reader(fh))
        want = ["t_s", *columns]
        if not rows or [c.strip() for c in rows[0]] != want:
            got = rows[0] if rows else []
            raise ValueError(f"load table {p}: header {','.join(got)!r} is invalid: "
                             f"expected {','.join(want)!r}")
        data = []
        for k, row in enumerate(rows[1:], start=2):
            if not row or all(not c.strip() for c in row):
                continue
            try:
                vals = [float(c) for c in row]
            except ValueError:
                raise ValueError(f"load table {p}, line {k}: {','.join(row)!r} is not "
                                 "numbers") from None
            if len(vals) != len(want):
                raise ValueError(f"load table {p}, line {k}: {len(vals)} values, expected "
                                 f"{len(want)}")
            data.append(vals)
        if not data:
            raise ValueError(f"load table {p} has a header but no rows")
        arr = np.asarray(data)
        try:
            return cls(t=arr[:, 0], values=arr[:, 1:])
        except ValueError as exc:
            raise ValueError(f"load table {p}: {exc}") from None

    def describe(self) -> dict:
        return {"profile": "table", "t_s": self.t.tolist(), "values": self.values.tolist()}


def profile_from_dict(d: dict, where: str, dim: int, base_dir: Path | None = None,
                      columns: Sequence[str] = ("fx_N", "fy_N", "fz_N")) -> Profile:
    """A profile from scenario keys: ``profile`` = constant | step | ramp | sine | table,
    with ``t0_s``, ``t1_s``, ``frequency_hz``, ``phase_deg`` / ``phase_rad``, ``file``."""
    kind = d.get("profile", "constant")
    allowed = {"constant": set(), "step": {"t0_s"}, "ramp": {"t0_s", "t1_s"},
               "sine": {"frequency_hz", "phase_deg", "phase_rad"}, "table": {"file"}}
    if kind not in allowed:
        raise ValueError(f"{where}: profile = {kind!r} is invalid: allowed are "
                         f"{sorted(allowed)}")
    keys = {k for k in d if k in {"t0_s", "t1_s", "frequency_hz", "phase_deg", "phase_rad",
                                  "file"}}
    extra = keys - allowed[kind]
    if extra:
        raise ValueError(f"{where}: key {sorted(extra)[0]!r} does not apply to profile "
                         f"{kind!r} (it takes {sorted(allowed[kind]) or 'no keys'})")

    def num(key: str, default: float) -> float:
        v = d.get(key, default)
        if not (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)):
            raise ValueError(f"{where}: key {key!r} = {v!r} is invalid: allowed is a finite "
                             "number")
        return float(v)

    try:
        if kind == "constant":
            return Constant()
        if kind == "step":
            return Step(t0=num("t0_s", 0.0))
        if kind == "ramp":
            return Ramp(t0=num("t0_s", 0.0), t1=num("t1_s", 1.0))
        if kind == "sine":
            phase = (math.radians(num("phase_deg", 0.0)) if "phase_deg" in d
                     else num("phase_rad", 0.0))
            return Sine(frequency=num("frequency_hz", 1.0), phase=phase)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    f = d.get("file")
    if not isinstance(f, str):
        raise ValueError(f"{where}: profile 'table' needs key 'file' (a CSV path)")
    p = Path(f)
    if base_dir is not None and not p.is_absolute():
        p = base_dir / p
    return Table.from_csv(p, columns)


# --- loads ---------------------------------------------------------------------------


@dataclass(frozen=True)
class PointForce:
    """A world-frame force at the backbone point (section, s).

    Parameters
    ----------
    section : int — 0-based section index
    s : float, m — arc length within the section, 0 ≤ s ≤ l_i
    force : (3,) N — world-frame force (scaled by the profile)
    profile : Profile — time profile (default constant)
    """

    section: int
    s: float
    force: tuple[float, float, float]
    profile: Profile = field(default_factory=Constant)

    def __post_init__(self) -> None:
        if not (isinstance(self.section, int | np.integer) and self.section >= 0):
            raise ValueError(f"PointForce.section = {self.section!r} is invalid: allowed is "
                             "a section index >= 0")
        _finite("PointForce", "s", self.s, lo=0.0)
        f = np.asarray(self.force, dtype=np.float64)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            raise ValueError(f"PointForce.force = {np.asarray(self.force).tolist()} is "
                             "invalid: allowed is 3 finite values (N)")
        object.__setattr__(self, "force", tuple(float(x) for x in f))
        if not isinstance(self.profile, Profile):
            raise TypeError("PointForce.profile must be a Profile")

    def describe(self) -> dict:
        return {"load": "point_force", "section": int(self.section), "s_m": self.s,
                "force_N": list(self.force), **self.profile.describe()}


@dataclass(frozen=True)
class TipPayload:
    """A point mass (kg) at the end tip: weight, inertia and velocity terms (module doc)."""

    mass: float

    def __post_init__(self) -> None:
        _finite("TipPayload", "mass", self.mass, lo=0.0)

    def describe(self) -> dict:
        return {"load": "tip_payload", "mass_kg": self.mass}


@dataclass(frozen=True)
class Disturbance:
    """A generalised disturbance torque τ_d(t) = torque · s(t) (N·m per coordinate)."""

    torque: tuple[float, ...]
    profile: Profile = field(default_factory=Constant)

    def __post_init__(self) -> None:
        v = np.asarray(self.torque, dtype=np.float64)
        if v.ndim != 1 or not np.all(np.isfinite(v)):
            raise ValueError(f"Disturbance.torque = {np.asarray(self.torque).tolist()} is "
                             "invalid: allowed is one finite value per coordinate (N·m)")
        object.__setattr__(self, "torque", tuple(float(x) for x in v))
        if not isinstance(self.profile, Profile):
            raise TypeError("Disturbance.profile must be a Profile")

    def describe(self) -> dict:
        return {"load": "disturbance", "torque_Nm": list(self.torque),
                **self.profile.describe()}


class LoadArrays(NamedTuple):
    """Loads as arrays for the compiled loop (K point forces, J disturbances).

    Each family has: vectors ``*_vec``, profile codes ``*_kind``, profile parameters
    ``*_par`` (t0, t1, frequency, phase), and rows ``*_lo``..``*_hi`` of the stacked
    tables ``*_tab_t`` (s), ``*_tab_v``.
    """

    f_sec: np.ndarray  # (K,) int64
    f_s: np.ndarray  # (K,) m
    f_vec: np.ndarray  # (K, 3) N
    f_kind: np.ndarray  # (K,) int64
    f_par: np.ndarray  # (K, 4)
    f_lo: np.ndarray  # (K,) int64
    f_hi: np.ndarray  # (K,) int64
    f_tab_t: np.ndarray  # (T,) s
    f_tab_v: np.ndarray  # (T, 3) N
    d_vec: np.ndarray  # (J, n) N·m
    d_kind: np.ndarray
    d_par: np.ndarray
    d_lo: np.ndarray
    d_hi: np.ndarray
    d_tab_t: np.ndarray
    d_tab_v: np.ndarray  # (T2, n)
    payload: np.ndarray  # (1,) kg

    @property
    def n_forces(self) -> int:
        return int(self.f_sec.shape[0])

    @property
    def active(self) -> bool:
        return bool(self.f_sec.shape[0] or self.d_vec.shape[0] or self.payload[0] > 0)


def _pack_family(items, dim: int, vec_of) -> tuple[np.ndarray, ...]:
    K = len(items)
    vec = np.zeros((K, dim))
    kind = np.zeros(K, dtype=np.int64)
    par = np.zeros((K, 4))
    lo = np.zeros(K, dtype=np.int64)
    hi = np.zeros(K, dtype=np.int64)
    tt, tv = [np.empty(0)], [np.empty((0, dim))]
    row = 0
    for k, it in enumerate(items):
        vec[k] = vec_of(it)
        kind[k] = it.profile.code
        par[k] = it.profile.params()
        t, v = it.profile.table(dim)
        lo[k], hi[k] = row, row + t.size
        row += t.size
        tt.append(t)
        tv.append(v)
    return vec, kind, par, lo, hi, np.concatenate(tt), np.concatenate(tv, axis=0)


def pack_loads(loads: Sequence | None, robot) -> LoadArrays:
    """Check ``loads`` (PointForce, TipPayload, Disturbance) against ``robot`` and pack
    them as :class:`LoadArrays`. Several payloads add; several disturbances add."""
    loads = list(loads or [])
    forces, dists, payload = [], [], 0.0
    n = robot.n_q
    L = robot.lengths
    for k, ld in enumerate(loads):
        if isinstance(ld, PointForce):
            if ld.section >= robot.n_sections:
                raise ValueError(f"loads[{k}]: section = {ld.section} is invalid: allowed "
                                 f"range is 0..{robot.n_sections - 1}")
            if ld.s > L[ld.section] * (1 + 1e-12):
                raise ValueError(f"loads[{k}]: s = {ld.s} m is invalid: allowed range is "
                                 f"[0, {L[ld.section]:g}] m")
            forces.append(ld)
        elif isinstance(ld, Disturbance):
            if len(ld.torque) != n:
                raise ValueError(f"loads[{k}]: disturbance has {len(ld.torque)} values: the "
                                 f"robot has {n} coordinates")
            dists.append(ld)
        elif isinstance(ld, TipPayload):
            payload += ld.mass
        else:
            raise TypeError(f"loads[{k}] is a {type(ld).__name__}: allowed are PointForce, "
                            "TipPayload, Disturbance")
    fv = _pack_family(forces, 3, lambda f: f.force)
    dv = _pack_family(dists, n, lambda d: d.torque)
    return LoadArrays(
        np.array([f.section for f in forces], dtype=np.int64),
        np.array([min(f.s, L[f.section]) for f in forces], dtype=np.float64),
        *fv, *dv, np.array([payload]),
    )


def describe_loads(loads: Sequence | None) -> list[dict]:
    """JSON-friendly description of a load list (stored in results)."""
    return [ld.describe() for ld in (loads or [])]


# --- compiled evaluation -------------------------------------------------------------


@njit(cache=True)
def profile_eval(kind, par, vec, tab_t, tab_v, lo, hi, t, out):
    """Write the load's vector at time t into ``out``; returns the profile's piece (an
    integer constant on each smooth piece, so the integrator can refine at kinks)."""
    d = out.shape[0]
    if kind == 4:
        if t <= tab_t[lo]:
            for j in range(d):
                out[j] = tab_v[lo, j]
            return 0
        if t >= tab_t[hi - 1]:
            for j in range(d):
                out[j] = tab_v[hi - 1, j]
            return hi - lo
        a = lo
        b = hi - 1
        while b - a > 1:
            c = (a + b) // 2
            if tab_t[c] <= t:
                a = c
            else:
                b = c
        w = (t - tab_t[a]) / (tab_t[b] - tab_t[a])
        for j in range(d):
            out[j] = tab_v[a, j] + w * (tab_v[b, j] - tab_v[a, j])
        return a - lo + 1
    s = 1.0
    piece = 0
    if kind == 1:
        if t < par[0]:
            s = 0.0
        else:
            piece = 1
    elif kind == 2:
        if t < par[0]:
            s = 0.0
        elif t < par[1]:
            s = (t - par[0]) / (par[1] - par[0])
            piece = 1
        else:
            piece = 2
    elif kind == 3:
        s = math.sin(2.0 * math.pi * par[2] * t + par[3])
    for j in range(d):
        out[j] = vec[j] * s
    return piece
