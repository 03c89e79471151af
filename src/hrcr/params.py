"""Robot description: frozen, validated parameter dataclasses, presets and TOML I/O.

All values are SI (m, kg, s, Pa, rad). Files use the same quantities with the unit in
each key (``length_m``, ``youngs_modulus_pa``, ...), so a value can never be read in the
wrong unit.

Example
-------
>>> from hrcr.params import paper
>>> p = paper()
>>> p.n_sections, p.sections[0].length
(2, 0.5)
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .io import write_atomic

__all__ = [
    "Material",
    "RobotParams",
    "Section",
    "load_robot",
    "paper",
    "paper_consistent",
    "save_robot",
]


def _check_positive(owner: str, name: str, value: float, *, allow_zero: bool = False) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value >= 0 if allow_zero else value > 0)
    if not ok:
        rng = "[0, inf)" if allow_zero else "(0, inf)"
        raise ValueError(f"{owner}.{name} = {value!r} is invalid: allowed range is {rng}")


@dataclass(frozen=True)
class Material:
    """A slender elastic rod (primary backbone or one cable / secondary backbone).

    Attributes
    ----------
    youngs_modulus : float
        Young's modulus E, Pa.
    density : float
        Mass density ρ, kg/m³.
    area : float
        Cross-section area A, m².
    second_moment : float
        Second moment of area I, m⁴.
    """

    youngs_modulus: float
    density: float
    area: float
    second_moment: float

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_positive("Material", f.name, getattr(self, f.name))

    @property
    def line_density(self) -> float:
        """Mass per unit length ρA, kg/m."""
        return self.density * self.area

    @property
    def bending_stiffness(self) -> float:
        """Flexural rigidity EI, N·m²."""
        return self.youngs_modulus * self.second_moment


@dataclass(frozen=True)
class Section:
    """One constant-curvature section: backbone, cables and disks.

    Attributes
    ----------
    length : float
        Backbone arc length l, m.
    n_disks : int
        Number of disks, at arc lengths s = k·disk_spacing, k = 1…n_disks (the paper's
        5 disks put the last one at the tip).
    disk_spacing : float
        Distance h between disks along the backbone, m; n_disks·h ≤ length.
    cable_distance : float
        Distance α of each cable from the backbone, m.
    backbone : Material
        Primary backbone material and cross-section.
    cable : Material
        Material and cross-section of each cable (secondary backbone).
    disk_mass : float
        Mass of one disk m_D, kg.
    disk_inertia : float
        Mass moment of inertia of one disk I_D, kg·m².
    n_cables : int
        Number of cables, evenly spaced (the paper: 3 at 0°, 120°, −120°).
    hole_angle : float or None
        Hole angle β of the section's first cable in the disks, rad, measured from the
        untwisted x axis (the angle of eq. 18); cable j sits at β + j·2π/n_cables.
        ``None`` (default): β_i = (i−1)·(2π/3)/N for section i of N, so that the holes
        of different sections do not coincide (see :attr:`RobotParams.hole_angles`).
    """

    length: float
    n_disks: int
    disk_spacing: float
    cable_distance: float
    backbone: Material
    cable: Material
    disk_mass: float
    disk_inertia: float
    n_cables: int = 3
    hole_angle: float | None = None

    def __post_init__(self) -> None:
        _check_positive("Section", "length", self.length)
        b = self.hole_angle
        if b is not None and not (
            isinstance(b, int | float) and not isinstance(b, bool) and math.isfinite(b)
        ):
            raise ValueError(
                f"Section.hole_angle = {b!r} is invalid: allowed is a finite angle (rad) or None"
            )
        _check_positive("Section", "disk_spacing", self.disk_spacing)
        _check_positive("Section", "cable_distance", self.cable_distance)
        _check_positive("Section", "disk_mass", self.disk_mass, allow_zero=True)
        _check_positive("Section", "disk_inertia", self.disk_inertia, allow_zero=True)
        if not isinstance(self.n_disks, int) or isinstance(self.n_disks, bool) or self.n_disks < 0:
            raise ValueError(
                f"Section.n_disks = {self.n_disks!r} is invalid: allowed range is integers >= 0"
            )
        if (
            not isinstance(self.n_cables, int)
            or isinstance(self.n_cables, bool)
            or self.n_cables < 3
        ):
            raise ValueError(
                f"Section.n_cables = {self.n_cables!r} is invalid: allowed range is integers >= 3"
            )
        last = self.n_disks * self.disk_spacing
        if last > self.length * (1 + 1e-12):
            raise ValueError(
                f"Section.n_disks = {self.n_disks} with disk_spacing = {self.disk_spacing} puts "
                f"the last disk at s = {last:g} m, beyond the section end: allowed range is "
                f"n_disks * disk_spacing <= length = {self.length:g} m"
            )
        for name in ("backbone", "cable"):
            if not isinstance(getattr(self, name), Material):
                raise ValueError(f"Section.{name} must be a Material, got {getattr(self, name)!r}")

    @property
    def disk_positions(self) -> tuple[float, ...]:
        """Arc lengths of the disks, m."""
        return tuple(k * self.disk_spacing for k in range(1, self.n_disks + 1))

    @property
    def cable_offsets(self) -> tuple[float, ...]:
        """Angular positions of the cables around the backbone, rad (0, 2π/3, −2π/3 for 3)."""
        offs = []
        for j in range(self.n_cables):
            a = 2 * math.pi * j / self.n_cables
            offs.append(a - 2 * math.pi if a > math.pi else a)
        return tuple(offs)

    @property
    def stiffness(self) -> float:
        """Bending stiffness of eq. 24, (E_P I_P + n_c E_S I_S)/l, N·m/rad."""
        return (
            self.backbone.bending_stiffness + self.n_cables * self.cable.bending_stiffness
        ) / self.length

    @property
    def mass(self) -> float:
        """Total mass of backbone, cables and disks, kg."""
        return (
            self.backbone.line_density + self.n_cables * self.cable.line_density
        ) * self.length + self.n_disks * self.disk_mass


@dataclass(frozen=True)
class RobotParams:
    """A multi-section continuum robot.

    Attributes
    ----------
    sections : tuple of Section
        Sections from base to tip; any number N ≥ 1, and they may differ.
    gravity : tuple of 3 floats
        Gravitational acceleration vector in frame 0, m/s². The potential energy is
        PE = −Σ m·(g·x). The paper's eq. 22 (PE = +m·g·x0) corresponds to
        g = (−9.81, 0, 0); see ERRATA.
    damping : float or tuple of floats
        Viscous damping on q̇, N·m·s/rad: one value for all 2N coordinates or one per
        coordinate. Default 0, as in the paper.
    cables_in_gravity : bool
        Include the cables' weight in gravity (the paper leaves it out, eq. 22–23).
    quadrature_nodes : int
        Gauss–Legendre nodes per section for the arc-length integrals of the per-point
        evaluation used by the Coriolis matrix, and by every term of the curvature and
        exact-rotational-energy models (16–64; n nodes are exact to machine precision for
        |θ| ≤ 2π·n/16). M, V q̇ and G of the paper model use the exact (closed-form)
        integrals.
    rotational_ke : "paper" or "exact"
        Rotational kinetic energy. "paper": eq. 14/20's terms as printed,
        ½ρI[(sθ̇/l)² + φ̇²] and ½I_D[(khθ̇/l)² + φ̇²] (the reproduction default; not the
        true angular velocity, see ERRATA, and singular in curvature coordinates).
        "exact": ½ωᵀIω of every cross-section and disk with ω from RᵀṘ of the
        torsion-free frames (see :func:`hrcr.dynamics.model.pack` for the tensors).
    """

    sections: tuple[Section, ...]
    gravity: tuple[float, float, float] = (-9.81, 0.0, 0.0)
    damping: float | tuple[float, ...] = 0.0
    cables_in_gravity: bool = False
    quadrature_nodes: int = 16
    rotational_ke: str = "paper"

    def __post_init__(self) -> None:
        secs = tuple(self.sections)
        object.__setattr__(self, "sections", secs)
        if len(secs) < 1:
            raise ValueError("RobotParams.sections = () is invalid: allowed range is N >= 1")
        for i, s in enumerate(secs):
            if not isinstance(s, Section):
                raise ValueError(f"RobotParams.sections[{i}] must be a Section, got {s!r}")
        try:
            g = tuple(float(v) for v in self.gravity)
        except (TypeError, ValueError):
            g = ()
        if len(g) != 3 or not all(math.isfinite(v) for v in g):
            raise ValueError(
                f"RobotParams.gravity = {self.gravity!r} is invalid: allowed is 3 finite values"
                " (m/s²)"
            )
        object.__setattr__(self, "gravity", g)
        if not isinstance(self.cables_in_gravity, bool):
            raise ValueError(
                f"RobotParams.cables_in_gravity = {self.cables_in_gravity!r} is invalid: "
                "allowed are true, false"
            )
        d = self.damping
        if isinstance(d, np.ndarray):
            d = tuple(d.tolist()) if d.ndim else float(d)
        if isinstance(d, Sequence) and not isinstance(d, str):
            try:
                d = tuple(float(v) for v in d)
            except (TypeError, ValueError):
                raise ValueError(
                    f"RobotParams.damping = {self.damping!r} is invalid: allowed is a number or "
                    f"2N = {2 * len(secs)} numbers >= 0 (N·m·s/rad)"
                ) from None
            if len(d) != 2 * len(secs):
                raise ValueError(
                    f"RobotParams.damping has {len(d)} values: allowed is 1 or 2N = {2 * len(secs)}"
                )
            for v in d:
                _check_positive("RobotParams", "damping", v, allow_zero=True)
        else:
            _check_positive("RobotParams", "damping", d, allow_zero=True)
            d = float(d)
        object.__setattr__(self, "damping", d)
        q = self.quadrature_nodes
        if not isinstance(q, int) or isinstance(q, bool) or not 16 <= q <= 64:
            raise ValueError(
                f"RobotParams.quadrature_nodes = {q!r} is invalid: allowed range is 16..64"
            )
        if self.rotational_ke not in ("paper", "exact"):
            raise ValueError(
                f"RobotParams.rotational_ke = {self.rotational_ke!r} is invalid: allowed are "
                "'paper', 'exact'"
            )

    @property
    def n_sections(self) -> int:
        """Number of sections N."""
        return len(self.sections)

    @property
    def hole_angles(self) -> tuple[float, ...]:
        """Hole angle β_i of each section's first cable, rad (N values).

        ``Section.hole_angle`` where set, else the default β_i = (i−1)·(2π/3)/N (section
        i = 1…N), which keeps the holes of different sections apart when the distal
        cables run through the proximal disks. Cable j of section i is at
        β_i + j·2π/n_i (see :mod:`hrcr.actuation`).
        """
        N = self.n_sections
        return tuple(
            float(s.hole_angle) if s.hole_angle is not None else i * (2 * math.pi / 3) / N
            for i, s in enumerate(self.sections)
        )

    @property
    def damping_vector(self) -> tuple[float, ...]:
        """Damping per coordinate (2N values), N·m·s/rad."""
        if isinstance(self.damping, tuple):
            return self.damping
        return (self.damping,) * (2 * self.n_sections)

    def with_sections(self, n_sections: int) -> RobotParams:
        """The same robot with ``n_sections`` copies of its first section."""
        if not isinstance(n_sections, int) or n_sections < 1:
            raise ValueError(f"n_sections = {n_sections!r} is invalid: allowed range is >= 1")
        damping = self.damping if not isinstance(self.damping, tuple) else self.damping[0]
        return replace(self, sections=(self.sections[0],) * n_sections, damping=damping)


# --- presets -----------------------------------------------------------------------------

_PAPER_BACKBONE = Material(
    youngs_modulus=65e9, density=5000.0, area=28.26e-4, second_moment=5.15e-14
)
_PAPER_CABLE = Material(youngs_modulus=65e9, density=5000.0, area=7.85e-7, second_moment=4.91e-14)


def _paper_section(backbone: Material) -> Section:
    # eq. 18 puts every section's cables at 0°, ±120°: the preset keeps that (hole_angle 0)
    return Section(
        length=0.5,
        n_disks=5,
        disk_spacing=0.1,
        cable_distance=0.02,
        backbone=backbone,
        cable=_PAPER_CABLE,
        disk_mass=0.01,
        disk_inertia=3.48e-7,
        n_cables=3,
        hole_angle=0.0,
    )


def paper(n_sections: int = 2) -> RobotParams:
    """Table 3 of the paper, exactly, with the ERRATA choices.

    * E_S (cable modulus) is not given: E_S = E_P = 65 GPa.
    * Gravity as eq. 22 is printed, PE = +m·g·x0, i.e. ``gravity = (−9.81, 0, 0)`` m/s²
      (the text says "along +x0"; the formula is the potential of gravity along −x0).
    * A_P = 28.26e-4 m² as printed (a 60 mm rod; it contradicts I_P, see
      :func:`paper_consistent`); the backbone then weighs 7.07 kg per section.
    * Cables are left out of gravity; 5 disks per section at s = 0.1…0.5 m.
    * Rotational kinetic terms of eq. 14/20 as printed; no damping.
    * Every section's cables at 0°, 120°, −120° as eq. 18 prints (``hole_angle = 0``);
      a robot file that leaves ``hole_angle_rad`` out gets staggered holes instead.

    Parameters
    ----------
    n_sections : int
        Number of identical Table 3 sections (the paper has 2).
    """
    if not isinstance(n_sections, int) or n_sections < 1:
        raise ValueError(f"n_sections = {n_sections!r} is invalid: allowed range is >= 1")
    return RobotParams(sections=(_paper_section(_PAPER_BACKBONE),) * n_sections)


def paper_consistent(n_sections: int = 2) -> RobotParams:
    """:func:`paper` with the backbone area made consistent with I_P.

    A_P = 8.04e-7 m² (a 1.01 mm rod, the diameter implied by I_P = 5.15e-14 m⁴).
    """
    bb = replace(_PAPER_BACKBONE, area=8.04e-7)
    if not isinstance(n_sections, int) or n_sections < 1:
        raise ValueError(f"n_sections = {n_sections!r} is invalid: allowed range is >= 1")
    return RobotParams(sections=(_paper_section(bb),) * n_sections)


# --- TOML I/O ----------------------------------------------------------------------------

_MATERIAL_KEYS = {
    "youngs_modulus": "youngs_modulus_pa",
    "density": "density_kg_m3",
    "area": "area_m2",
    "second_moment": "second_moment_m4",
}
_SECTION_KEYS = {
    "length": "length_m",
    "n_disks": "n_disks",
    "disk_spacing": "disk_spacing_m",
    "cable_distance": "cable_distance_m",
    "disk_mass": "disk_mass_kg",
    "disk_inertia": "disk_inertia_kg_m2",
    "n_cables": "n_cables",
    "hole_angle": "hole_angle_rad",
}
_ROBOT_KEYS = {
    "gravity": "gravity_m_s2",
    "damping": "damping_n_m_s_per_rad",
    "cables_in_gravity": "cables_in_gravity",
    "quadrature_nodes": "quadrature_nodes",
    "rotational_ke": "rotational_ke",
}


def _material_to_dict(m: Material) -> dict[str, Any]:
    return {key: getattr(m, name) for name, key in _MATERIAL_KEYS.items()}


def robot_to_dict(p: RobotParams) -> dict[str, Any]:
    """Plain-dict form of the parameters, with units in the keys (the TOML layout)."""
    out: dict[str, Any] = {}
    for name, key in _ROBOT_KEYS.items():
        v = getattr(p, name)
        out[key] = list(v) if isinstance(v, tuple) else v
    out["sections"] = []
    for s in p.sections:
        d = {key: getattr(s, name) for name, key in _SECTION_KEYS.items()
             if getattr(s, name) is not None}
        d["backbone"] = _material_to_dict(s.backbone)
        d["cable"] = _material_to_dict(s.cable)
        out["sections"].append(d)
    return out


def _take(d: Mapping[str, Any], keys: Mapping[str, str], where: str, extra: set[str]) -> dict:
    if not isinstance(d, Mapping):
        raise ValueError(f"{where} = {d!r} is invalid: allowed is a table of keys")
    unknown = set(d) - set(keys.values()) - extra
    if unknown:
        raise ValueError(
            f"{where}: unknown key(s) {sorted(unknown)}; allowed keys are "
            f"{sorted(set(keys.values()) | extra)}"
        )
    return {name: d[key] for name, key in keys.items() if key in d}


def robot_from_dict(d: Mapping[str, Any]) -> RobotParams:
    """Inverse of :func:`robot_to_dict`; unknown or missing keys raise ValueError."""
    top = _take(d, _ROBOT_KEYS, "robot", {"sections"})
    if "gravity" in top:
        if not isinstance(top["gravity"], list):
            raise ValueError(
                f"robot: gravity_m_s2 = {top['gravity']!r} is invalid: allowed is 3 numbers"
            )
        top["gravity"] = tuple(top["gravity"])
    if isinstance(top.get("damping"), list):
        top["damping"] = tuple(top["damping"])
    raw = d.get("sections")
    if not isinstance(raw, list) or not raw:
        raise ValueError("robot.sections is missing: allowed is a list of >= 1 [[sections]] tables")
    sections = []
    for i, sd in enumerate(raw):
        where = f"robot.sections[{i}]"
        kw = _take(sd, _SECTION_KEYS, where, {"backbone", "cable"})
        for part in ("backbone", "cable"):
            if part not in sd:
                raise ValueError(f"{where}.{part} is missing")
            mk = _take(sd[part], _MATERIAL_KEYS, f"{where}.{part}", set())
            missing = set(_MATERIAL_KEYS) - set(mk)
            if missing:
                raise ValueError(
                    f"{where}.{part}: missing key(s) {sorted(_MATERIAL_KEYS[m] for m in missing)}"
                )
            kw[part] = Material(**mk)
        missing = {n for n in _SECTION_KEYS if n not in ("n_cables", "hole_angle")} - set(kw)
        if missing:
            raise ValueError(f"{where}: missing key(s) {sorted(_SECTION_KEYS[m] for m in missing)}")
        sections.append(Section(**kw))
    return RobotParams(sections=tuple(sections), **top)


def load_robot(path: str | os.PathLike[str]) -> RobotParams:
    """Read robot parameters from a TOML file (layout of :func:`robot_to_dict`)."""
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    return robot_from_dict(data)


def save_robot(params: RobotParams, path: str | os.PathLike[str]) -> None:
    """Write robot parameters to a TOML file, atomically (write then rename)."""
    import tomli_w

    write_atomic(Path(path), tomli_w.dumps(robot_to_dict(params)).encode())
