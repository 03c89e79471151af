"""Shared fixtures of the hrcr test suite.

* ``n_sections`` parametrizes a test over N ∈ {1, 2, 3, 5} sections (issue 2, §6).
* ``robot`` is the Table 3 robot (``hrcr.ContinuumRobot.paper(N)``), built once per N.
* ``reference`` holds ``tests/data/reference_values.json``, a verbatim copy of
  ``shared/paper/reference-values.json`` of the hrcr project (values of an independent
  numerical implementation of the paper's model with the ERRATA choices; a user's clone
  has no ``../shared``, so the file is copied here unchanged).
* ``pcc`` is an independent numpy implementation of the paper's PCC kinematics
  (eq. 3–6 with the ERRATA convention T = Rz(φ)·[Ry(θ), p]); it shares no code with
  :mod:`hrcr.kinematics` and is what the kinematics and energy checks compare against.
* ``fd`` holds fourth-order central finite differences along a direction.
"""

from __future__ import annotations

import json
import zlib
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import hrcr
from hrcr.params import Material, RobotParams, paper

DATA = Path(__file__).parent / "data"
SECTION_COUNTS = (1, 2, 3, 5)

_ROBOTS: dict[int, hrcr.ContinuumRobot] = {}


def paper_robot(n: int) -> hrcr.ContinuumRobot:
    """The Table 3 robot with ``n`` sections (cached: building packs arrays only)."""
    if n not in _ROBOTS:
        _ROBOTS[n] = hrcr.ContinuumRobot.paper(n_sections=n)
    return _ROBOTS[n]


@pytest.fixture(params=SECTION_COUNTS, ids=lambda n: f"N{n}")
def n_sections(request) -> int:
    return request.param


@pytest.fixture
def robot(n_sections) -> hrcr.ContinuumRobot:
    return paper_robot(n_sections)


@pytest.fixture
def rng(request) -> np.random.Generator:
    """A generator seeded from the test's node id: reproducible, different per test."""
    return np.random.default_rng(zlib.crc32(request.node.nodeid.encode()))


@pytest.fixture(scope="session")
def reference() -> dict:
    """``tests/data/reference_values.json`` (copy of shared/paper/reference-values.json)."""
    return json.loads((DATA / "reference_values.json").read_text())


def random_q(
    rng: np.random.Generator, n: int, theta: tuple[float, float] = (-2.5, 2.5), batch=()
) -> np.ndarray:
    """Random configuration(s) [θ1, φ1, …]: θ uniform in ``theta``, φ uniform in (−π, π]."""
    q = np.empty((*batch, 2 * n))
    q[..., 0::2] = rng.uniform(*theta, size=(*batch, n))
    q[..., 1::2] = rng.uniform(-np.pi, np.pi, size=(*batch, n))
    return q


@pytest.fixture
def make_q():
    return random_q


def heterogeneous_params() -> RobotParams:
    """Three different sections (lengths, disks, cable count, materials), tilted gravity,
    cables in gravity, per-coordinate damping: exercises every per-section parameter."""
    p = paper(1)
    s0 = p.sections[0]
    bb = Material(youngs_modulus=70e9, density=2700.0, area=3.0e-6, second_moment=7.2e-13)
    cab = Material(youngs_modulus=200e9, density=7800.0, area=5.0e-7, second_moment=2.0e-14)
    sections = (
        replace(s0, length=0.4, n_disks=4, disk_spacing=0.1, disk_mass=0.02,
                disk_inertia=1.1e-6, cable_distance=0.015),
        replace(s0, length=0.6, n_disks=3, disk_spacing=0.15, disk_mass=0.005,
                disk_inertia=4e-7, backbone=bb, cable=cab, n_cables=4),
        replace(s0, length=0.3, n_disks=0, cable_distance=0.01, backbone=bb),
    )
    return RobotParams(
        sections=sections,
        gravity=(1.5, -2.0, -9.5),
        damping=(0.1, 0.2, 0.05, 0.0, 0.3, 0.01),
        cables_in_gravity=True,
        quadrature_nodes=20,
    )


@pytest.fixture
def hetero_params() -> RobotParams:
    return heterogeneous_params()


# --- independent PCC kinematics (numpy, eq. 3–6) -------------------------------------------


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _arc(theta: float, phi: float, s: np.ndarray, length: float) -> np.ndarray:
    """Eq. 5 in the base frame of the section: r·[cosφ(1−cos θ_s), sinφ(1−cos θ_s), sin θ_s]
    with r = l/θ, θ_s = s·θ/l, written as s·(1−cos x)/x = s·2 sin²(x/2)/x (ERRATA) and
    s·sin x/x so that θ = 0 is exact. Returns (P, 3)."""
    s = np.atleast_1d(np.asarray(s, dtype=float))
    x = s * theta / length
    safe = np.where(x == 0.0, 1.0, x)
    f = np.where(x == 0.0, 0.0, 2.0 * np.sin(0.5 * x) ** 2 / safe)
    g = np.sinc(x / np.pi)
    return np.stack([s * np.cos(phi) * f, s * np.sin(phi) * f, s * g], axis=-1)


def pcc_bases(q, lengths):
    """Base frames (R, O) of every section and the tip frame: lists of N + 1."""
    R, O = np.eye(3), np.zeros(3)
    Rs, Os = [R], [O]
    for i, L in enumerate(lengths):
        th, ph = q[2 * i], q[2 * i + 1]
        O = O + R @ _arc(th, ph, L, L)[0]
        R = R @ _rz(ph) @ _ry(th)
        Rs.append(R)
        Os.append(O)
    return Rs, Os


def pcc_points(q, lengths, sections, arcs) -> np.ndarray:
    """World positions (P, 3) of the backbone points at arc lengths ``arcs`` of sections
    ``sections`` (eq. 6: T_1 ⋯ T_{i−1} applied to eq. 5)."""
    q = np.asarray(q, dtype=float)
    Rs, Os = pcc_bases(q, lengths)
    sections = np.asarray(sections)
    arcs = np.asarray(arcs, dtype=float)
    out = np.empty((sections.size, 3))
    for i in np.unique(sections):
        m = sections == i
        loc = _arc(q[2 * i], q[2 * i + 1], arcs[m], lengths[i])
        out[m] = Os[i] + loc @ Rs[i].T
    return out


def pcc_frames(q, lengths, sections, arcs) -> np.ndarray:
    """Backbone frames R_{i−1}·Rz(φ_i)·Ry(θ_i s/l_i) at the points, (P, 3, 3)."""
    q = np.asarray(q, dtype=float)
    Rs, _ = pcc_bases(q, lengths)
    out = []
    for i, s in zip(sections, arcs, strict=True):
        th, ph = q[2 * i], q[2 * i + 1]
        out.append(Rs[i] @ _rz(ph) @ _ry(th * s / lengths[i]))
    return np.array(out)


def pcc_tips(q, lengths) -> np.ndarray:
    """Section tip positions O_i, (N, 3)."""
    _, Os = pcc_bases(np.asarray(q, dtype=float), lengths)
    return np.array(Os[1:])


@pytest.fixture(scope="session")
def pcc() -> SimpleNamespace:
    return SimpleNamespace(points=pcc_points, frames=pcc_frames, tips=pcc_tips, bases=pcc_bases)


# --- finite differences --------------------------------------------------------------------


def fd_first(f, x, v, h):
    """d/dt f(x + t·v) at t = 0, fourth-order central difference (error ~h⁴)."""
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    fp1, fm1 = np.asarray(f(x + h * v)), np.asarray(f(x - h * v))
    fp2, fm2 = np.asarray(f(x + 2 * h * v)), np.asarray(f(x - 2 * h * v))
    return (8.0 * (fp1 - fm1) - (fp2 - fm2)) / (12.0 * h)


def fd_second(f, x, v, h):
    """d²/dt² f(x + t·v) at t = 0, fourth-order central difference."""
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    f0 = np.asarray(f(x))
    fp1, fm1 = np.asarray(f(x + h * v)), np.asarray(f(x - h * v))
    fp2, fm2 = np.asarray(f(x + 2 * h * v)), np.asarray(f(x - 2 * h * v))
    return (16.0 * (fp1 + fm1) - (fp2 + fm2) - 30.0 * f0) / (12.0 * h * h)


def fd_gradient(f, x, h):
    """Jacobian ∂f/∂x by :func:`fd_first` along each axis; shape f.shape + x.shape."""
    x = np.asarray(x, dtype=float)
    cols = [fd_first(f, x, e, h) for e in np.eye(x.size)]
    return np.stack(cols, axis=-1)


@pytest.fixture(scope="session")
def fd() -> SimpleNamespace:
    return SimpleNamespace(first=fd_first, second=fd_second, gradient=fd_gradient)


def assert_close(actual, desired, rtol, atol=0.0, what=""):
    """‖actual − desired‖ ≤ rtol·‖desired‖ + atol (Frobenius norms over the whole array)."""
    actual = np.asarray(actual, dtype=float)
    desired = np.asarray(desired, dtype=float)
    assert actual.shape == desired.shape, f"{what}: shape {actual.shape} != {desired.shape}"
    err = float(np.linalg.norm(actual - desired))
    bound = rtol * float(np.linalg.norm(desired)) + atol
    assert err <= bound, f"{what}: |error| = {err:.3e} > {bound:.3e} (|ref| = " \
        f"{np.linalg.norm(desired):.3e})\nactual={actual}\ndesired={desired}"


@pytest.fixture(scope="session")
def close():
    return assert_close
