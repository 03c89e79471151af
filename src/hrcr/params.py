"""Robot description: frozen, validated parameter dataclasses, presets and TOML I/O.

All values are SI (m, kg, s, Pa, rad). Files use the same quantities with the unit in
each key (``length_m``, ``youngs_modulus_pa``, ...), so a value can never be read in the
wrong unit. Every physical parameter has an allowed range (:data:`RANGES`); a value outside
it raises ValueError naming the field (or, from a file, the file, section and key).

Example
-------
>>> from hrcr.params import paper
>>> p = paper()
>>> p.n_sections, p.sections[0].length
(2, 0.5)
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FieldError, show
from .io import read_toml, write_atomic

__all__ = [
    "RANGES",
    "Material",
    "RobotParams",
    "Section",
    "load_robot",
    "paper",
    "paper_consistent",
    "save_robot",
    "split_section",
]


#: Allowed range of each physical parameter: field → (low, high, unit). Both ends are
#: included. The ranges are wide (from a 0.1 mm micro-robot to a 100 m boom) but finite,
#: so that every quantity derived from them (masses, stiffness, M(q), G(q)) stays finite.
RANGES: dict[str, tuple[float, float, str]] = {
    # Material
    "youngs_modulus": (1e3, 1e13, "Pa"),
    "density": (1.0, 1e5, "kg/m³"),
    "area": (1e-14, 1.0, "m²"),
    "second_moment": (1e-28, 1.0, "m⁴"),
    # Section
    "length": (1e-4, 100.0, "m"),
    "disk_spacing": (1e-6, 100.0, "m"),
    "cable_distance": (1e-6, 10.0, "m"),
    "disk_mass": (0.0, 1e4, "kg"),
    "disk_inertia": (0.0, 1e4, "kg·m²"),
    "n_disks": (0, 10_000, ""),
    "n_cables": (3, 1000, ""),
    # RobotParams
    "gravity": (-1e3, 1e3, "m/s²"),
    "damping": (0.0, 1e6, "N·m·s/rad"),
    "quadrature_nodes": (16, 64, ""),
}


def _esc(text: str) -> str:
    return text.replace("{", "{{").replace("}", "}}")


def allowed_range(name: str) -> str:
    """The allowed range of parameter ``name`` as text, e.g. ``[0.0001, 100] m``."""
    lo, hi, unit = RANGES[name]
    if isinstance(lo, int) and isinstance(hi, int):
        return f"integers {lo}..{hi}"
    return f"[{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")


def _check_range(owner: str, name: str, value: Any) -> None:
    lo, hi, _ = RANGES[name]
    integer = isinstance(lo, int) and isinstance(hi, int)
    if integer:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
    ok = ok and math.isfinite(value) and lo <= value <= hi
    if not ok:
        raise FieldError(
            owner,
            f"{{{name}}} = {_esc(show(value))} is invalid: allowed range is "
            f"{_esc(allowed_range(name))}",
            (name,),
        )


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
            _check_range("Material", f.name, getattr(self, f.name))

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
    disk_offset : float
        Shift of the disks along the backbone, m: disk k sits at s = disk_offset +
        k·disk_spacing (default 0, the paper's s = k·h). Allowed range
        (−disk_spacing, length − n_disks·disk_spacing]; the arcs of a split section
        (:func:`split_section`) use it where a disk does not end an arc.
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
    disk_offset: float = 0.0

    def __post_init__(self) -> None:
        for name in ("length", "disk_spacing", "cable_distance", "disk_mass", "disk_inertia",
                     "n_disks", "n_cables"):
            _check_range("Section", name, getattr(self, name))
        o = self.disk_offset
        if not (isinstance(o, int | float) and not isinstance(o, bool) and math.isfinite(o)):
            raise ValueError(
                f"Section.disk_offset = {o!r} is invalid: allowed is a finite length (m)"
            )
        b = self.hole_angle
        if b is not None and not (
            isinstance(b, int | float) and not isinstance(b, bool) and math.isfinite(b)
            and abs(b) <= 100.0
        ):
            raise FieldError(
                "Section",
                f"{{hole_angle}} = {_esc(show(b))} is invalid: allowed is an angle in "
                "[-100, 100] rad, or none for the default",
                ("hole_angle",),
            )
        if self.disk_offset <= -self.disk_spacing:
            raise ValueError(
                f"Section.disk_offset = {self.disk_offset!r} is invalid: allowed range is "
                f"(-disk_spacing, length - n_disks * disk_spacing] = ({-self.disk_spacing:g}, "
                f"{self.length - self.n_disks * self.disk_spacing:g}] m"
            )
        last = self.disk_offset + self.n_disks * self.disk_spacing
        if last > self.length * (1 + 1e-12):
            raise FieldError(
                "Section",
                f"{{n_disks}} = {self.n_disks} with {{disk_spacing}} = {self.disk_spacing:g} m "
                f"puts the last disk at s = {last:g} m, beyond the section end: allowed is "
                f"{{n_disks}} * {{disk_spacing}} <= {{length}} = {self.length:g} m",
                ("n_disks", "disk_spacing", "length"),
            )
        for name in ("backbone", "cable"):
            if not isinstance(getattr(self, name), Material):
                raise ValueError(
                    f"Section.{name} must be a Material, got {show(getattr(self, name))}"
                )

    @property
    def disk_positions(self) -> tuple[float, ...]:
        """Arc lengths of the disks, m."""
        o = self.disk_offset
        return tuple(o + k * self.disk_spacing for k in range(1, self.n_disks + 1))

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
    arc_map : tuple of int or None
        Arcs per section: ``sections`` are the constant-curvature pieces of the model
        ("arcs"), and ``arc_map[a]`` is the physical section (0-based) that arc a
        belongs to (read it as :attr:`section_of_arc`): non-decreasing, from 0, in steps
        of 0 or 1. ``None`` (default): every section is one arc, ``(0, 1, …, N−1)``
        (stored as None, so that ``replace(params, sections=…)`` of a robot without arcs
        stays valid). The arcs of one physical section must be :func:`split_section` of
        it (checked); its cables end at its last arc's tip (:mod:`hrcr.actuation`).
        Build with :meth:`with_arcs` or
        ``paper(arcs_per_section=k)``.

    Notes
    -----
    With arcs, ``n_sections`` and the coordinates q (2·n_sections) are those of the
    arcs; ``n_physical_sections``, ``physical_sections`` and ``arc_ends`` describe the
    robot as built.
    """

    sections: tuple[Section, ...]
    gravity: tuple[float, float, float] = (-9.81, 0.0, 0.0)
    damping: float | tuple[float, ...] = 0.0
    cables_in_gravity: bool = False
    quadrature_nodes: int = 16
    rotational_ke: str = "paper"
    arc_map: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        secs = tuple(self.sections)
        object.__setattr__(self, "sections", secs)
        if len(secs) < 1:
            raise ValueError("RobotParams.sections = () is invalid: allowed range is N >= 1")
        for i, s in enumerate(secs):
            if not isinstance(s, Section):
                raise ValueError(f"RobotParams.sections[{i}] must be a Section, got {show(s)}")
        g = self.gravity
        if isinstance(g, np.ndarray):
            g = g.tolist()
        ok = isinstance(g, Sequence) and not isinstance(g, str) and len(g) == 3
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in g)
        if not ok or not all(math.isfinite(v) and abs(v) <= 1e3 for v in g):
            raise FieldError(
                "RobotParams",
                f"{{gravity}} = {_esc(show(self.gravity))} is invalid: allowed is 3 numbers, "
                f"each in {_esc(allowed_range('gravity'))}",
                ("gravity",),
            )
        object.__setattr__(self, "gravity", tuple(float(v) for v in g))
        if not isinstance(self.cables_in_gravity, bool):
            raise FieldError(
                "RobotParams",
                f"{{cables_in_gravity}} = {_esc(show(self.cables_in_gravity))} is invalid: "
                "allowed are true, false",
                ("cables_in_gravity",),
            )
        d = self.damping
        if isinstance(d, np.ndarray):
            d = tuple(d.tolist()) if d.ndim else d.item()
        if isinstance(d, Sequence) and not isinstance(d, str):
            d = tuple(d)
            if len(d) != 2 * len(secs):
                raise FieldError(
                    "RobotParams",
                    f"{{damping}} has {len(d)} values: allowed is 1 or 2N = {2 * len(secs)} "
                    f"numbers, each in {_esc(allowed_range('damping'))}",
                    ("damping",),
                )
            for v in d:
                _check_range("RobotParams", "damping", v)
            d = tuple(float(v) for v in d)
        else:
            _check_range("RobotParams", "damping", d)
            d = float(d)
        object.__setattr__(self, "damping", d)
        _check_range("RobotParams", "quadrature_nodes", self.quadrature_nodes)
        if self.rotational_ke not in ("paper", "exact"):
            raise FieldError(
                "RobotParams",
                f"{{rotational_ke}} = {_esc(show(self.rotational_ke))} is invalid: allowed "
                "are 'paper', 'exact'",
                ("rotational_ke",),
            )
        self._check_arcs()

    def _check_arcs(self) -> None:
        secs = self.sections
        m = self.arc_map
        if m is None:
            m = tuple(range(len(secs)))
        try:
            m = tuple(int(v) for v in m) if all(
                isinstance(v, int | np.integer) and not isinstance(v, bool) for v in m) else None
        except TypeError:
            m = None
        ok = m is not None and len(m) == len(secs) and m[0] == 0 and all(
            b - a in (0, 1) for a, b in itertools.pairwise(m))
        if not ok:
            raise ValueError(
                f"RobotParams.arc_map = {self.arc_map!r} is invalid: allowed is "
                f"{len(secs)} integers, non-decreasing from 0 in steps of 0 or 1 (or None)")
        object.__setattr__(self, "arc_map", None if m == tuple(range(len(secs))) else m)
        object.__setattr__(self, "_owner", m)
        for p, (a0, a1) in enumerate(self._groups()):
            group = secs[a0:a1]
            if len(group) == 1:
                continue
            ref = split_section(_merge(group), len(group))
            if not all(_same_section(x, y) for x, y in zip(group, ref, strict=True)):
                raise ValueError(
                    f"RobotParams.sections[{a0}:{a1}] (the arcs of physical section {p}) are "
                    f"not split_section(section, {len(group)}) of one section: allowed are "
                    "arcs with the same materials, cables and disks, split at the disks")

    @property
    def section_of_arc(self) -> tuple[int, ...]:
        """Physical section (0-based) of each of the N model sections (arcs)."""
        return self._owner

    def _groups(self) -> list[tuple[int, int]]:
        m = self.section_of_arc
        out, a0 = [], 0
        for a in range(1, len(m) + 1):
            if a == len(m) or m[a] != m[a0]:
                out.append((a0, a))
                a0 = a
        return out

    @property
    def n_sections(self) -> int:
        """Number of model sections (arcs) N; q has 2N coordinates."""
        return len(self.sections)

    @property
    def n_physical_sections(self) -> int:
        """Number of physical sections (== n_sections with one arc each)."""
        return self.section_of_arc[-1] + 1

    @property
    def arcs_per_section(self) -> tuple[int, ...]:
        """Number of arcs of each physical section."""
        return tuple(a1 - a0 for a0, a1 in self._groups())

    @property
    def arc_ends(self) -> tuple[int, ...]:
        """Index of the last arc of each physical section (its tip is the section's tip)."""
        return tuple(a1 - 1 for _, a1 in self._groups())

    @property
    def physical_sections(self) -> tuple[Section, ...]:
        """The physical sections (each section's arcs merged back)."""
        return tuple(self.sections[a0] if a1 - a0 == 1 else _merge(self.sections[a0:a1])
                     for a0, a1 in self._groups())

    def with_arcs(self, arcs_per_section: int | Sequence[int]) -> RobotParams:
        """The same robot with each physical section split into k constant-curvature arcs
        (:func:`split_section`); one int for all sections or one per section.

        Damping given per coordinate is repeated over each section's arcs.
        """
        phys = self.physical_sections
        ks = _arc_counts(arcs_per_section, len(phys))
        secs, owner = [], []
        for p, (sec, k) in enumerate(zip(phys, ks, strict=True)):
            arcs = split_section(sec, k)
            secs += arcs
            owner += [p] * len(arcs)
        d = self.damping
        if isinstance(d, tuple):
            pairs = [d[2 * a0:2 * a0 + 2] for a0, _ in self._groups()]
            d = tuple(v for p, k in enumerate(ks) for _ in range(k) for v in pairs[p])
        return replace(self, sections=tuple(secs), arc_map=tuple(owner), damping=d)

    @property
    def hole_angles(self) -> tuple[float, ...]:
        """Hole angle β_i of each section's first cable, rad (N values).

        ``Section.hole_angle`` where set, else the default β_i = (i−1)·(2π/3)/N (section
        i = 1…N), which keeps the holes of different sections apart when the distal
        cables run through the proximal disks. Cable j of section i is at
        β_i + j·2π/n_i (see :mod:`hrcr.actuation`).
        """
        N = self.n_physical_sections
        return tuple(
            float(s.hole_angle) if s.hole_angle is not None else p * (2 * math.pi / 3) / N
            for p, s in zip(self.section_of_arc, self.sections, strict=True)
        )

    @property
    def damping_vector(self) -> tuple[float, ...]:
        """Damping per coordinate (2N values), N·m·s/rad."""
        if isinstance(self.damping, tuple):
            return self.damping
        return (self.damping,) * (2 * self.n_sections)

    def with_sections(self, n_sections: int) -> RobotParams:
        """The same robot with ``n_sections`` copies of its first physical section (and
        its arcs)."""
        if not isinstance(n_sections, int) or n_sections < 1:
            raise ValueError(f"n_sections = {show(n_sections)} is invalid: allowed range is >= 1")
        damping = self.damping if not isinstance(self.damping, tuple) else self.damping[0]
        k = self.arcs_per_section[0]
        out = replace(self, sections=(self.physical_sections[0],) * n_sections, damping=damping,
                      arc_map=None)
        return out.with_arcs(k) if k > 1 else out


def _arc_counts(arcs, n: int) -> tuple[int, ...]:
    ks = (arcs,) * n if isinstance(arcs, int | np.integer) and not isinstance(arcs, bool) \
        else tuple(arcs)
    if len(ks) != n or not all(isinstance(k, int | np.integer) and not isinstance(k, bool)
                               and k >= 1 for k in ks):
        raise ValueError(f"arcs_per_section = {arcs!r} is invalid: allowed is an integer >= 1 "
                         f"or {n} of them (one per section)")
    return tuple(int(k) for k in ks)


def split_section(section: Section, k: int) -> tuple[Section, ...]:
    """A section as k constant-curvature arcs of the model.

    The arcs split the section at disk positions where k divides the disk count (k =
    n_disks: one arc per disk interval, each ending at a disk), else into k equal
    lengths, each arc holding the disks that lie in it (a disk on a boundary belongs to
    the proximal arc). Each arc keeps the section's materials, cable distance, cables
    and hole angle, so its stiffness (E_P I_P + n E_S I_S)/l_arc and mass are its share.

    Parameters
    ----------
    section : Section
    k : int — number of arcs, ≥ 1.

    Returns
    -------
    tuple of k Section

    Example
    -------
    >>> from hrcr.params import paper, split_section
    >>> [round(a.length, 3) for a in split_section(paper().sections[0], 5)]
    [0.1, 0.1, 0.1, 0.1, 0.1]
    """
    if not isinstance(k, int | np.integer) or isinstance(k, bool) or k < 1:
        raise ValueError(f"k = {k!r} is invalid: allowed range is integers >= 1")
    k = int(k)
    if k == 1:
        return (section,)
    n, h, L = section.n_disks, section.disk_spacing, section.length
    x = section.disk_positions
    if n > 0 and n % k == 0:
        b = [0.0] + [x[j * (n // k) - 1] for j in range(1, k)] + [L]
    else:
        b = [j * L / k for j in range(k)] + [L]
    tol = 1e-12 * L
    arcs, m = [], 0
    for j in range(k):
        a, e = b[j], b[j + 1]
        m0 = m
        while m < n and (x[m] <= e + tol or j == k - 1):
            m += 1
        nd = m - m0
        off = (x[m0] - a - h) if nd else 0.0
        arcs.append(replace(section, length=e - a, n_disks=nd, disk_offset=off))
    return tuple(arcs)


def _merge(group: Sequence[Section]) -> Section:
    """The section whose :func:`split_section` gives ``group`` (inverse of the split)."""
    first = group[0]
    return replace(first, length=math.fsum(s.length for s in group),
                   n_disks=sum(s.n_disks for s in group),
                   disk_offset=_merged_offset(group))


def _merged_offset(group: Sequence[Section]) -> float:
    start = 0.0
    for s in group:
        if s.n_disks:
            return start + s.disk_offset
        start += s.length
    return 0.0


def _same_section(a: Section, b: Section) -> bool:
    for f in fields(Section):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, float) and isinstance(y, float):
            if not math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12):
                return False
        elif x != y:
            return False
    return True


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


def paper(n_sections: int = 2, arcs_per_section: int = 1) -> RobotParams:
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
    arcs_per_section : int
        Constant-curvature arcs per section (default 1, the paper's PCC model); see
        :meth:`RobotParams.with_arcs`. k = 5 is one arc per disk interval.
    """
    if not isinstance(n_sections, int) or n_sections < 1:
        raise ValueError(f"n_sections = {show(n_sections)} is invalid: allowed range is >= 1")
    p = RobotParams(sections=(_paper_section(_PAPER_BACKBONE),) * n_sections)
    return p.with_arcs(arcs_per_section) if arcs_per_section != 1 else p


def paper_consistent(n_sections: int = 2, arcs_per_section: int = 1) -> RobotParams:
    """:func:`paper` with the backbone area made consistent with I_P.

    A_P = 8.04e-7 m² (a 1.01 mm rod, the diameter implied by I_P = 5.15e-14 m⁴).
    ``arcs_per_section`` as in :func:`paper`.
    """
    bb = replace(_PAPER_BACKBONE, area=8.04e-7)
    if not isinstance(n_sections, int) or n_sections < 1:
        raise ValueError(f"n_sections = {show(n_sections)} is invalid: allowed range is >= 1")
    p = RobotParams(sections=(_paper_section(bb),) * n_sections)
    return p.with_arcs(arcs_per_section) if arcs_per_section != 1 else p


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
    "disk_offset": "disk_offset_m",
}
#: section keys written only when they differ from these defaults
_SECTION_DEFAULTS = {"disk_offset": 0.0}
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
    for s, k in zip(p.physical_sections, p.arcs_per_section, strict=True):
        d = {key: getattr(s, name) for name, key in _SECTION_KEYS.items()
             if getattr(s, name) is not None
             and not (name in _SECTION_DEFAULTS and getattr(s, name) == _SECTION_DEFAULTS[name])}
        if k != 1:
            d["arcs"] = k
        d["backbone"] = _material_to_dict(s.backbone)
        d["cable"] = _material_to_dict(s.cable)
        out["sections"].append(d)
    return out


def _take(d: Any, keys: Mapping[str, str], where: str, extra: set[str]) -> dict:
    if not isinstance(d, Mapping):
        raise ValueError(f"{where} = {show(d)} is invalid: allowed is a table of keys")
    unknown = set(d) - set(keys.values()) - extra
    if unknown:
        raise ValueError(
            f"{where}: unknown key(s) {sorted(unknown)}; allowed keys are "
            f"{sorted(set(keys.values()) | extra)}"
        )
    return {name: d[key] for name, key in keys.items() if key in d}


def _build(cls, kw: dict, keys: Mapping[str, str], where: str):
    """``cls(**kw)`` with a :class:`FieldError` re-worded with the file's key names."""
    try:
        return cls(**kw)
    except FieldError as exc:
        raise ValueError(f"{where}: {exc.render(keys)}") from None


def robot_from_dict(d: Mapping[str, Any], source: str | None = None) -> RobotParams:
    """Inverse of :func:`robot_to_dict`; unknown or missing keys raise ValueError.

    Messages name ``source`` (the file), the section number (1-based, in file order),
    backbone or cable, and the key as written in the file (``density_kg_m3``).
    """
    root = f"robot file {source}" if source else "robot"
    top = _take(d, _ROBOT_KEYS, root, {"sections"})
    for name in ("gravity", "damping"):
        if isinstance(top.get(name), list):
            top[name] = tuple(top[name])
    raw = d.get("sections")
    if not isinstance(raw, list) or not raw:
        raise ValueError(
            f"{root}: [[sections]] is missing: allowed is a list of >= 1 [[sections]] tables"
            + (f" (got sections = {show(raw)})" if raw is not None else "")
        )
    sections, owner = [], []
    for i, sd in enumerate(raw):
        where = f"{root}: [[sections]] {i + 1}"
        kw = _take(sd, _SECTION_KEYS, where, {"backbone", "cable", "arcs"})
        k = sd.get("arcs", 1)
        if not isinstance(k, int) or isinstance(k, bool) or not 1 <= k <= 1000:
            raise ValueError(f"{where}: arcs = {show(k)} is invalid: allowed range is "
                             "integers 1..1000")
        for part in ("backbone", "cable"):
            if part not in sd:
                raise ValueError(f"{where}: [sections.{part}] is missing")
            pw = f"{where}, {part}"
            mk = _take(sd[part], _MATERIAL_KEYS, pw, set())
            missing = set(_MATERIAL_KEYS) - set(mk)
            if missing:
                raise ValueError(
                    f"{pw}: missing key(s) {sorted(_MATERIAL_KEYS[m] for m in missing)}"
                )
            kw[part] = _build(Material, mk, _MATERIAL_KEYS, pw)
        optional = ("n_cables", "hole_angle", "disk_offset")
        missing = {n for n in _SECTION_KEYS if n not in optional} - set(kw)
        if missing:
            raise ValueError(f"{where}: missing key(s) {sorted(_SECTION_KEYS[m] for m in missing)}")
        arcs = split_section(_build(Section, kw, _SECTION_KEYS, where), k)
        sections += arcs
        owner += [i] * len(arcs)
    return _build(lambda **kw: RobotParams(sections=tuple(sections), arc_map=tuple(owner), **kw),
                  top, _ROBOT_KEYS, root)


def load_robot(path: str | os.PathLike[str]) -> RobotParams:
    """Read robot parameters from a TOML file (layout of :func:`robot_to_dict`).

    Raises ValueError naming the file when it is missing, a folder, unreadable or not
    valid TOML, and the section, part and key for an invalid value.
    """
    return robot_from_dict(read_toml(path, "robot file"), str(path))


def save_robot(params: RobotParams, path: str | os.PathLike[str]) -> None:
    """Write robot parameters to a TOML file, atomically (write then rename)."""
    import tomli_w

    write_atomic(Path(path), tomli_w.dumps(robot_to_dict(params)).encode())
