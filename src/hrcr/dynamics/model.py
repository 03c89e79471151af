"""The evaluated Euler–Lagrange model M(q)q̈ + V(q,q̇)q̇ + G(q) = τ (eq. 14–27), any N.

Every kinetic energy term of the paper is a sum of squared velocities of "mass points"
whose position depends on q:

* backbone and cables part 1 (eq. 14, "½ → 3/2, P → S"): line density
  ρ_P A_P + n_c ρ_S A_S at Gauss–Legendre nodes of each section;
* disks (eq. 20): point masses m_D at s = k·h;
* cables part 2 (eq. 19): each cable length l_ij(q) of eq. 18 with mass m_S = ρ_S A_S l_i;
* the rotational terms of eq. 14 and 20 as printed, a constant diagonal
  (``rotational_ke="paper"``), or the exact rotational kinetic energy of every
  cross-section and disk (``rotational_ke="exact"``, see :func:`_rotation_exact`).

Coordinates: the paper's angles q = [θ1, φ1, …] or curvature coordinates
q = [κ1, …] (``ModelArrays.coords``; :mod:`hrcr.kinematics`). :func:`eval_fast_ws`
serves every robot, so the compiled closed loop runs any of them unchanged: angles with
the paper's terms from exact moments, curvature coordinates from exact translational
moments and rotational sums at the quadrature nodes, angles with the exact rotational
energy through the curvature coordinates κ(q) and the chain rule.

For a mass point with position x(q) the Lagrangian gives M = m JᵀJ and the Christoffel
Coriolis matrix C = m JᵀJ̇ (so Ṁ − 2C = m(J̇ᵀJ − JᵀJ̇) is skew), with J = ∂x/∂q and J̇
from the derived kernels composed in :mod:`hrcr.kinematics`. Gravity (eq. 22–23) is
G = −Σ m_g Jᵀg and elasticity (eq. 24) adds k_i θ_i. Nothing here is typed from the
paper's velocity equations (15–17, which contain typos).

Two evaluators of the same model:

* :func:`eval_fast_ws` — M, h = V q̇, G and the potential energy per section, from
  moments with exact arc-length integrals (angles) or sums at the quadrature nodes
  (curvature), assembled once per section (used by the simulator and by the robot's
  ``mass_matrix``, ``coriolis``, ``gravity``, ``forward_dynamics``);
* :func:`eval_model_ws` — point by point at Gauss–Legendre nodes (``quadrature_nodes``),
  which also yields the full Coriolis matrix C (``coriolis_matrix``). The tests check
  the two against each other to machine precision.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from numba import prange, types

from .._borrow import borrowed, matrix_view, unowned
from .._jit import compiled_only, njit
from .._kernels import (
    CB_GRAD,
    CB_HESS,
    CB_SIZE,
    FR_DW,
    FR_R,
    FR_SIZE,
    FR_W,
    PT_DDP,
    PT_DP,
    PT_P,
    PT_SIZE,
    cable_length,
    cross_section_frame,
    fg_all,
    fgh_w,
)
from .._linalg import cho_solve_ws
from ..kinematics import (
    chain,
    chain_buffers,
    coordinates_code,
    frame_kernel,
    frame_point,
    point,
    point_kernel,
    reduce_angle,
)
from ..params import RobotParams
from ._generated import (
    BI_FIRST,
    BI_SECOND,
    BI_SIZE,
    K_FIRST,
    K_MASS,
    K_SECOND,
    K_SIZE,
    MO_B,
    MO_D,
    MO_DB,
    MO_DD,
    MO_GD,
    MO_GP,
    MO_GPG,
    MO_P,
    MO_PP,
    MO_PXB,
    MO_PXD,
    MO_SIZE,
    backbone_integrals,
    backbone_integrals_k,
    section_moments,
    section_moments_k,
)

__all__ = ["ModelArrays", "pack"]

#: layout of the exact rotational sums of :func:`_rotation_sums` (base-frame components):
#: Σ I (upper triangle), Σ I u_j (j, axis), Σ u_j·I u_k (00, 01, 11), Σ τ, Σ u_j·τ
RS_I = 0
RS_IU = 6
RS_UIU = 12
RS_T = 15
RS_UT = 18
RS_SIZE = 20
#: axial / diametral moment of inertia of a disk and of a cross-section (thin disk,
#: solid round section: polar moment 2I)
AXIAL_RATIO = 2.0
#: the exact rotational sums' Gauss–Legendre levels (:func:`_rotation_sums`): (nodes n,
#: largest |κ_i| (rad) at which n nodes integrate a section's cross-sections to rounding).
#: Measured against 64 nodes on a backbone whose rotational inertia dominates (random
#: bending directions, |κ_i| within 10 % below each figure): the relative error of the
#: rotational M and h stays ≤ 2.3e-14 up to 0.75, 1.25, 2.0, 2.5, 3.5 and 5.0 rad with 7,
#: 8, 9, 10, 12 and 14 nodes, and grows by an order of magnitude or more per step beyond
#: (6 nodes: 7e-13 at 0.5 rad); the limits are a little below those figures. Beyond the
#: last, ``quadrature_nodes`` (≥ 16, exact to 2π and beyond) are used, as in
#: :func:`eval_model_ws`.
ROTATION_LEVELS = ((7, 0.7), (8, 1.2), (9, 1.9), (10, 2.4), (12, 3.4), (14, 4.8))


class ModelArrays(NamedTuple):
    """Numeric description of a robot, as consumed by the compiled kernels.

    Attributes (N sections, P mass points per section, C cables per section)
    ----------
    length : (N,) m
    pts_s : (N, P) m — arc length of each mass point (quadrature nodes, then disks).
    pts_m : (N, P) kg — inertial mass of each point (quadrature weight × line density).
    pts_mg : (N, P) kg — gravitational mass of each point.
    rot_diag : (2N,) kg·m² — constant rotational terms of eq. 14/20.
    cab_alpha : (N,) m — cable distance α.
    cab_off : (N, C) rad — cable angular offsets.
    cab_m : (N, C) kg — mass of each cable (0 for padding).
    stiffness : (N,) N·m/rad — eq. 24.
    damping : (2N,) N·m·s/rad
    gravity : (3,) m/s²
    line_m, line_mg : (N,) kg/m — inertial and gravitational line density of the backbone
        with its cables (integrated exactly by the fast evaluator)
    disk_s, disk_m : (N, D) m, kg — disk positions and masses (0 for padding)
    coords : int — 0: q = [θ1, φ1, …] (angles), 1: q = [κ1, …] (curvature), rad.
    rot_exact : int — 1: exact rotational kinetic energy (``pts_ib``, ``pts_ia``; the fast
        evaluator sums the backbone's at the levels ``rot_s``, ``rot_w``, ``rot_lv``),
        0: the paper's constant terms (``rot_diag``).
    pts_ib, pts_ia : (N, P) kg·m² — diametral and axial moments of inertia of each mass
        point's cross-section slice or disk (0 unless ``rot_exact``).
    rot_s, rot_w : (V, n_max) — the Gauss–Legendre levels of the fast evaluator's exact
        rotational sums (:data:`ROTATION_LEVELS`, then ``quadrature_nodes``): nodes σ = s/l
        in (0, 1) and weights (sum 1) of level v in its first ``rot_lv[v, 0]`` columns.
    rot_lv : (V, 2) — each level's node count and the largest |κ_i| (rad) it is used for
        (the last: ∞, ``quadrature_nodes``, the point-wise nodes of ``pts_*``).
    """

    length: np.ndarray
    pts_s: np.ndarray
    pts_m: np.ndarray
    pts_mg: np.ndarray
    rot_diag: np.ndarray
    cab_alpha: np.ndarray
    cab_off: np.ndarray
    cab_m: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    gravity: np.ndarray
    line_m: np.ndarray
    line_mg: np.ndarray
    disk_s: np.ndarray
    disk_m: np.ndarray
    # defaults: the paper model (angles, printed rotational terms), so that arrays built
    # without these fields keep their meaning; pts_ib/pts_ia and rot_* are read only if
    # rot_exact
    coords: int = 0
    rot_exact: int = 0
    pts_ib: np.ndarray = np.zeros((1, 1))
    pts_ia: np.ndarray = np.zeros((1, 1))
    rot_s: np.ndarray = np.zeros((1, 1))
    rot_w: np.ndarray = np.zeros((1, 1))
    rot_lv: np.ndarray = np.zeros((1, 2))


def flatten(A: ModelArrays) -> tuple[np.ndarray, np.ndarray]:
    """``A`` as one float64 buffer and an int64 layout ``(F, 4)`` — per field: offset,
    ndim (−1 for an integer field, whose value is the offset), rows, columns — which
    :func:`model_view` turns back into ``A`` inside compiled code without copying.

    Two arrays instead of twenty-two: what a call from Python has to type and unbox
    (``robot.forward_dynamics`` on one configuration is dominated by that otherwise).
    """
    parts = []
    lay = np.zeros((len(A), 4), dtype=np.int64)
    off = 0
    for k, v in enumerate(A):
        if isinstance(v, np.ndarray):
            a = np.ascontiguousarray(v, dtype=np.float64)
            lay[k] = (off, a.ndim, a.shape[0], a.shape[1] if a.ndim == 2 else 1)
            parts.append(a.ravel())
            off += a.size
        else:
            lay[k] = (int(v), -1, 0, 0)
    return np.concatenate(parts), lay


@njit(cache=True, inline='always')
def _v1(buf, lay, k):
    return buf[lay[k, 0]:lay[k, 0] + lay[k, 2]]


@njit(cache=True, inline='always')
def _v2(buf, lay, k):
    return matrix_view(buf, lay[k, 0], lay[k, 2], lay[k, 3])


@njit(cache=True)
def model_view(buf, lay):
    """The :class:`ModelArrays` that :func:`flatten` packed into (buf, lay): views of
    ``buf``, which must outlive them."""
    return ModelArrays(_v1(buf, lay, 0), _v2(buf, lay, 1), _v2(buf, lay, 2), _v2(buf, lay, 3),
                       _v1(buf, lay, 4), _v1(buf, lay, 5), _v2(buf, lay, 6), _v2(buf, lay, 7),
                       _v1(buf, lay, 8), _v1(buf, lay, 9), _v1(buf, lay, 10), _v1(buf, lay, 11),
                       _v1(buf, lay, 12), _v2(buf, lay, 13), _v2(buf, lay, 14), lay[15, 0],
                       lay[16, 0], _v2(buf, lay, 17), _v2(buf, lay, 18), _v2(buf, lay, 19),
                       _v2(buf, lay, 20), _v2(buf, lay, 21))


@njit(cache=True)
def forward_one(q, qd, tau, buf, lay):
    """q̈ (n,) at one configuration from a flattened model (:func:`flatten`), for
    ``robot.forward_dynamics`` called from Python; all NaN if an input is not finite or
    not of the model's n (the caller then reports which), ValueError if M is not
    positive definite."""
    n = 2 * lay[0, 2]  # the sections: rows of the model's first field, ``length``
    qdd = np.empty(n)
    if q.shape[0] != n or qd.shape[0] != n or tau.shape[0] != n:
        qdd[:] = np.nan
        return qdd
    for j in range(n):
        if not (np.isfinite(q[j]) and np.isfinite(qd[j]) and np.isfinite(tau[j])):
            qdd[:] = np.nan
            return qdd
    A = model_view(buf, lay)
    # one allocation for M, h, G and the evaluator's work space
    work = np.empty(n * n + 2 * n + _fast_layout(n)[-1])
    M = matrix_view(work, 0, n, n)
    h = work[n * n:n * n + n]
    G = work[n * n + n:n * n + 2 * n]
    if not forward_dynamics_ws(q, qd, tau, borrowed(A), M, h, G, qdd, work[n * n + 2 * n:]):
        raise ValueError("mass matrix is not positive definite")
    return qdd


@functools.cache
def strict_forward_one():
    """:func:`forward_one` as a dispatcher of its own typed for exactly (three (n,)
    C-contiguous writable float64 arrays, the flattened model) and closed to other types,
    which then raise TypeError instead of compiling a version of their own:
    ``robot.forward_dynamics`` calls it first and falls back to its general path on
    TypeError, so that one configuration costs no Python-level type checks. Made on the
    first call (loaded from numba's cache: the same function and signature as
    :func:`forward_one`'s)."""
    v = types.float64[::1]
    return njit([(v, v, v, v, types.int64[:, ::1])], cache=True)(forward_one.py_func)


@functools.lru_cache(maxsize=16)
def _gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """numpy's Gauss–Legendre nodes and weights on [−1, 1], computed once per n (read-only;
    a sweep builds a model per run)."""
    xi, wi = np.polynomial.legendre.leggauss(n)
    xi.flags.writeable = False
    wi.flags.writeable = False
    return xi, wi


def pack(params: RobotParams, coordinates: str = "angles") -> ModelArrays:
    """Turn :class:`~hrcr.params.RobotParams` into :class:`ModelArrays`.

    ``coordinates``: "angles" or "curvature". The paper's rotational terms
    (``params.rotational_ke == "paper"``) are constants on the diagonal in the angles
    θ, φ; in curvature coordinates they would be singular at κ = 0, so that combination
    raises ValueError.

    The exact rotational energy (``rotational_ke="exact"``) is ½ ωᵀ I ω of every
    cross-section (line density ρI = ρ_P I_P + n_c ρ_S I_S about a diameter, twice that
    about the tangent: a solid round section, the cables lying on the backbone as in
    eq. 14's "½ → 3/2") and of every disk, with Table 3's single I_D taken as the disk's
    diametral moment (as in eq. 20's bending term) and 2·I_D about its axis (a thin
    disk), with ω from RᵀṘ of the untwisted (torsion-free) frames.
    """
    code = coordinates_code(coordinates)
    exact = getattr(params, "rotational_ke", "paper") == "exact"
    if code == 1 and not exact:
        raise ValueError(
            'coordinates="curvature" needs rotational_ke="exact": the paper\'s rotational '
            "terms ½I(φ̇²) are singular at κ = 0 (set RobotParams.rotational_ke)"
        )
    N = params.n_sections
    nq = params.quadrature_nodes
    xi, wi = _gauss_legendre(nq)
    nd = max(s.n_disks for s in params.sections)
    nc = max(s.n_cables for s in params.sections)
    P = nq + nd
    pts_s = np.zeros((N, P))
    pts_m = np.zeros((N, P))
    pts_mg = np.zeros((N, P))
    rot = np.zeros(2 * N)
    cab_off = np.zeros((N, nc))
    cab_m = np.zeros((N, nc))
    line_m = np.zeros(N)
    line_mg = np.zeros(N)
    disk_s = np.zeros((N, max(nd, 1)))
    disk_m = np.zeros((N, max(nd, 1)))
    pts_ib = np.zeros((N, P))
    pts_ia = np.zeros((N, P))
    levels = [(n, lim) for n, lim in ROTATION_LEVELS if n < nq] + [(nq, np.inf)]
    rot_s = np.zeros((len(levels), nq))
    rot_w = np.zeros((len(levels), nq))
    rot_lv = np.array(levels, dtype=np.float64)
    for v, (n, _) in enumerate(levels):
        x, wv = _gauss_legendre(n)
        rot_s[v, :n] = 0.5 * (x + 1.0)
        rot_w[v, :n] = 0.5 * wv
    for i, sec in enumerate(params.sections):
        L = sec.length
        line = sec.backbone.line_density + sec.n_cables * sec.cable.line_density
        line_g = sec.backbone.line_density + (
            sec.n_cables * sec.cable.line_density if params.cables_in_gravity else 0.0
        )
        line_m[i] = line
        line_mg[i] = line_g
        disk_s[i, : sec.n_disks] = sec.disk_positions
        disk_m[i, : sec.n_disks] = sec.disk_mass
        pts_s[i, :nq] = 0.5 * L * (xi + 1.0)
        pts_m[i, :nq] = 0.5 * L * wi * line
        pts_mg[i, :nq] = 0.5 * L * wi * line_g
        disks = np.asarray(sec.disk_positions)
        pts_s[i, nq : nq + sec.n_disks] = disks
        pts_m[i, nq : nq + sec.n_disks] = sec.disk_mass
        pts_mg[i, nq : nq + sec.n_disks] = sec.disk_mass
        # ½∫ρI[(sθ̇/l)² + φ̇²]ds (backbone + n_c cables) and ½ I_D[(s_kθ̇/l)² + φ̇²]
        rho_i = sec.backbone.density * sec.backbone.second_moment + (
            sec.n_cables * sec.cable.density * sec.cable.second_moment
        )
        if exact:
            pts_ib[i, :nq] = 0.5 * L * wi * rho_i
            pts_ib[i, nq : nq + sec.n_disks] = sec.disk_inertia
            pts_ia[i] = AXIAL_RATIO * pts_ib[i]
        else:
            rot[2 * i] = rho_i * L / 3.0 + sec.disk_inertia * float(np.sum((disks / L) ** 2))
            rot[2 * i + 1] = rho_i * L + sec.disk_inertia * sec.n_disks
        cab_off[i, : sec.n_cables] = sec.cable_offsets
        cab_m[i, : sec.n_cables] = sec.cable.line_density * L
    return ModelArrays(
        length=np.array([s.length for s in params.sections]),
        pts_s=pts_s,
        pts_m=pts_m,
        pts_mg=pts_mg,
        rot_diag=rot,
        cab_alpha=np.array([s.cable_distance for s in params.sections]),
        cab_off=cab_off,
        cab_m=cab_m,
        stiffness=np.array([s.stiffness for s in params.sections]),
        damping=np.array(params.damping_vector, dtype=np.float64),
        gravity=np.array(params.gravity, dtype=np.float64),
        line_m=line_m,
        line_mg=line_mg,
        disk_s=disk_s,
        disk_m=disk_m,
        coords=code,
        rot_exact=int(exact),
        pts_ib=pts_ib,
        pts_ia=pts_ia,
        rot_s=rot_s,
        rot_w=rot_w,
        rot_lv=rot_lv,
    )


@compiled_only(cache=True)
def _accumulate(mass, J, Jd, qd, M, h, C, want_C, rows, ncols):
    """M += m JᵀJ, h += m Jᵀ(J̇q̇), C += m JᵀJ̇ over the first ``ncols`` columns."""
    for a in range(rows):
        acc = 0.0
        for c in range(ncols):
            acc += Jd[a, c] * qd[c]
        for r in range(ncols):
            jr = mass * J[a, r]
            if jr == 0.0:
                continue
            h[r] += jr * acc
            for c in range(r, ncols):
                M[r, c] += jr * J[a, c]
            if want_C:
                for c in range(ncols):
                    C[r, c] += jr * Jd[a, c]


@njit(cache=True)
def make_workspace(n):
    """Work arrays for :func:`eval_model_ws` (n = 2N coordinates)."""
    N = n // 2
    Rp, Pp, Om, Vp, u, w, ud, wd = chain_buffers(N)
    return (
        Rp, Pp, Om, Vp, u, w, ud, wd,
        np.zeros((3, n)), np.zeros((3, n)), np.empty(3), np.empty(max(PT_SIZE, FR_SIZE)),
        np.zeros((3, n)), np.zeros((3, n)), np.empty(CB_SIZE), np.empty((n, n)),
        np.empty((3, 3)),
    )


@compiled_only(cache=True)
def _rotation_exact(q, qd, i, ib, ia, R, Jw, Jwd, M, h, C, want_C, coords):
    """Exact rotational kinetic energy ½ ωᵀ I_w ω of one cross-section slice or disk of
    section i, I_w = ib·𝟙 + (ia − ib) t tᵀ (t the tangent, R's third column).

    ``Jw``, ``Jwd`` (3, n) are the angular-velocity Jacobian of the frame at the point and
    its rate (:func:`hrcr.kinematics.frame_point`). In angles that frame is the paper's
    twisted one, ω_twisted = ω + t Φ̇_i, so the columns of φ_1…φ_i lose t (and J̇ loses
    ṫ = ω_twisted × t): ω is the untwisted, torsion-free angular velocity in both
    coordinate systems. Adds M += Jᵀ I_w J, h = C q̇ and, if ``want_C``, the Christoffel
    form C += Jᵀ I_w J̇ + Jᵀ [ω×] I_w J (whose Ṁ − 2C is skew).
    """
    ncols = 2 * (i + 1)
    t0 = R[0, 2]
    t1 = R[1, 2]
    t2 = R[2, 2]
    if coords == 0:
        w0 = 0.0
        w1 = 0.0
        w2 = 0.0
        for c in range(ncols):
            w0 += Jw[0, c] * qd[c]
            w1 += Jw[1, c] * qd[c]
            w2 += Jw[2, c] * qd[c]
        td0 = w1 * t2 - w2 * t1
        td1 = w2 * t0 - w0 * t2
        td2 = w0 * t1 - w1 * t0
        for k in range(i + 1):
            c = 2 * k + 1
            Jw[0, c] -= t0
            Jw[1, c] -= t1
            Jw[2, c] -= t2
            Jwd[0, c] -= td0
            Jwd[1, c] -= td1
            Jwd[2, c] -= td2
    # isotropic part ib·𝟙: M += ib JᵀJ, h += ib Jᵀ J̇ q̇, C += ib Jᵀ J̇
    _accumulate(ib, Jw, Jwd, qd, M, h, C, want_C, 3, ncols)
    dI = ia - ib
    if dI == 0.0:
        return
    # axial part dI t tᵀ with rows a = tᵀJ, c = tᵀJ̇, b = (ω×t)ᵀJ
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    for c in range(ncols):
        w0 += Jw[0, c] * qd[c]
        w1 += Jw[1, c] * qd[c]
        w2 += Jw[2, c] * qd[c]
    x0 = w1 * t2 - w2 * t1
    x1 = w2 * t0 - w0 * t2
    x2 = w0 * t1 - w1 * t0
    tw = t0 * w0 + t1 * w1 + t2 * w2
    cq = 0.0
    for c in range(ncols):
        cq += (t0 * Jwd[0, c] + t1 * Jwd[1, c] + t2 * Jwd[2, c]) * qd[c]
    for r in range(ncols):
        ar = t0 * Jw[0, r] + t1 * Jw[1, r] + t2 * Jw[2, r]
        br = x0 * Jw[0, r] + x1 * Jw[1, r] + x2 * Jw[2, r]
        h[r] += dI * (ar * cq + tw * br)
        for c in range(r, ncols):
            M[r, c] += dI * ar * (t0 * Jw[0, c] + t1 * Jw[1, c] + t2 * Jw[2, c])
        if want_C:
            for c in range(ncols):
                ac = t0 * Jw[0, c] + t1 * Jw[1, c] + t2 * Jw[2, c]
                cc = t0 * Jwd[0, c] + t1 * Jwd[1, c] + t2 * Jwd[2, c]
                C[r, c] += dI * (ar * cc + br * ac)


@njit(cache=True)
def eval_model_ws(q, qd, A, M, h, G, C, want_C, ws):
    """Fill M (n, n), h = C(q, q̇)q̇ (n,), G = ∂PE/∂q (n,) and, if ``want_C``, the
    Christoffel Coriolis matrix C (n, n), point by point; returns the potential energy
    (J). ``A`` is a :class:`ModelArrays`, ``ws`` from :func:`make_workspace`."""
    n = q.shape[0]
    N = n // 2
    L = A.length
    for r in range(n):
        h[r] = 0.0
        G[r] = 0.0
        for c in range(n):
            M[r, c] = 0.0
            if want_C:
                C[r, c] = 0.0
    Rp, Pp, Om, Vp, u, w, ud, wd, J, Jd, x, scratch, Jw, Jwd, out, _, R = ws
    co = A.coords
    chain(q, qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, co)
    g = A.gravity
    pe = 0.0
    P = A.pts_s.shape[1]
    exact = A.rot_exact != 0
    for i in range(N):
        ncols = 2 * (i + 1)
        for m in range(P):
            mi = A.pts_m[i, m]
            mg = A.pts_mg[i, m]
            if exact and (A.pts_ib[i, m] != 0.0 or A.pts_ia[i, m] != 0.0):
                frame_point(L, Rp, Om, w, wd, q, qd, i, A.pts_s[i, m], R, Jw, Jwd, scratch, co)
                _rotation_exact(q, qd, i, A.pts_ib[i, m], A.pts_ia[i, m], R, Jw, Jwd, M, h, C,
                                want_C, co)
            if mi == 0.0 and mg == 0.0:
                continue
            point(qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, q, i, A.pts_s[i, m], x, J, Jd, scratch, co)
            _accumulate(mi, J, Jd, qd, M, h, C, want_C, 3, ncols)
            if mg != 0.0:
                pe -= mg * (g[0] * x[0] + g[1] * x[1] + g[2] * x[2])
                for c in range(ncols):
                    G[c] -= mg * (J[0, c] * g[0] + J[1, c] * g[1] + J[2, c] * g[2])
    return pe + _cables_rotation_elastic(q, qd, A, M, h, G, C, want_C, out)


@compiled_only(cache=True)
def _cables_rotation_elastic(q, qd, A, M, h, G, C, want_C, out):
    """Cables part 2 (eq. 19), the constant rotational terms, elasticity (eq. 24); makes M
    symmetric from its upper triangle. Returns the elastic potential energy.

    Each cable length l_ij(θ_i, Φ_i), Φ_i = Σ_{k≤i} φ_k, is a mass coordinate with
    Jacobian row J (∂l/∂θ_i at θ_i, ∂l/∂Φ at every φ_k, k ≤ i): M += m JᵀJ,
    h += m Jᵀ(J̇q̇), C += m JᵀJ̇. Written with scalars (no array temporaries). In
    curvature coordinates l_ij = l_i − α_i(κx cos β_j + κy sin β_j) is linear: J is
    constant and only M changes; elasticity is k_i κ_i (PE ½k_i|κ_i|²).
    """
    n = q.shape[0]
    N = n // 2
    L = A.length
    if A.coords == 1:
        return _cables_elastic_curvature(q, A, M, G)
    Phi = 0.0
    Phid = 0.0
    for i in range(N):
        th = q[2 * i]
        thd = qd[2 * i]
        Phi += reduce_angle(q[2 * i + 1])
        Phid += qd[2 * i + 1]
        t = 2 * i
        for c in range(A.cab_m.shape[1]):
            mc = A.cab_m[i, c]
            if mc == 0.0:
                continue
            cable_length(th, Phi, L[i], A.cab_alpha[i], A.cab_off[i, c], out)
            jt = out[CB_GRAD]
            jp = out[CB_GRAD + 1]
            jtd = out[CB_HESS] * thd + out[CB_HESS + 1] * Phid
            jpd = out[CB_HESS + 2] * thd + out[CB_HESS + 3] * Phid
            bias = jtd * thd + jpd * Phid  # J̇ q̇ (Φ̇ = Σ φ̇_k)
            # rows/cols: θ_i (index t) and φ_k = 2k+1 for k ≤ i (all with value jp)
            M[t, t] += mc * jt * jt
            h[t] += mc * jt * bias
            for k in range(i + 1):
                r = 2 * k + 1
                h[r] += mc * jp * bias
                if r < t:
                    M[r, t] += mc * jp * jt
                else:
                    M[t, r] += mc * jt * jp
                for k2 in range(k, i + 1):
                    M[r, 2 * k2 + 1] += mc * jp * jp
            if want_C:
                for k in range(i + 1):
                    r = 2 * k + 1
                    C[t, r] += mc * jt * jpd
                    C[r, t] += mc * jp * jtd
                    for k2 in range(i + 1):
                        C[r, 2 * k2 + 1] += mc * jp * jpd
                C[t, t] += mc * jt * jtd
    # constant rotational terms, elasticity, symmetry
    for r in range(n):
        M[r, r] += A.rot_diag[r]
        for c in range(r):
            M[r, c] = M[c, r]
    pe = 0.0
    for i in range(N):
        G[2 * i] += A.stiffness[i] * q[2 * i]
        pe += 0.5 * A.stiffness[i] * q[2 * i] ** 2
    return pe


@compiled_only(cache=True)
def _cables_elastic_curvature(q, A, M, G):
    """Curvature coordinates: cables (constant Jacobian rows −α(cos β, sin β)), the
    elastic term k κ, symmetry of M. Returns the elastic potential energy."""
    n = q.shape[0]
    N = n // 2
    pe = 0.0
    for i in range(N):
        t = 2 * i
        for c in range(A.cab_m.shape[1]):
            mc = A.cab_m[i, c]
            if mc == 0.0:
                continue
            jx = -A.cab_alpha[i] * np.cos(A.cab_off[i, c])
            jy = -A.cab_alpha[i] * np.sin(A.cab_off[i, c])
            M[t, t] += mc * jx * jx
            M[t, t + 1] += mc * jx * jy
            M[t + 1, t + 1] += mc * jy * jy
        kx = q[t]
        ky = q[t + 1]
        k = A.stiffness[i]
        G[t] += k * kx
        G[t + 1] += k * ky
        pe += 0.5 * k * (kx * kx + ky * ky)
    for r in range(n):
        for c in range(r):
            M[r, c] = M[c, r]
    return pe


@njit(cache=True, inline='always')
def _fast_layout(n):
    """Offsets (float64 units) of the arrays of the fast work space, and its size."""
    o_jv = 0
    o_jw = o_jv + 3 * n
    o_al = o_jw + 3 * n
    o_wl = o_al + 3 * n
    o_r = o_wl + 3 * n
    o_rn = o_r + 9
    o_pt = o_rn + 9
    o_fr = o_pt + PT_SIZE
    o_mo = o_fr + FR_SIZE
    o_cb = o_mo + MO_SIZE
    o_chol = o_cb + CB_SIZE
    o_k = o_chol + n * n
    o_kg = o_k + K_SIZE
    o_i = o_kg + K_FIRST + 6
    o_rs = o_i + BI_SIZE
    o_cv = o_rs + RS_SIZE
    size = o_cv + 2 * n * n + 4 * n
    return (o_jv, o_jw, o_al, o_wl, o_r, o_rn, o_pt, o_fr, o_mo, o_cb, o_chol, o_k, o_kg, o_i,
            o_rs, o_cv, size)


@njit(cache=True)
def make_fast_workspace(n):
    """The work space of :func:`eval_fast_ws` for n coordinates: one float64 array, which
    :func:`_fast_views` cuts into the evaluator's arrays (and :func:`cholesky_work` into
    the (n, n) factor of :func:`cho_solve_ws`). One array, because every array the
    closed loop hands to a compiled call is passed by value."""
    return np.zeros(_fast_layout(n)[-1])


@njit(cache=True, inline='always')
def cholesky_work(ws, n):
    """The (n, n) Cholesky work array inside a :func:`make_fast_workspace` work space."""
    return matrix_view(ws, _fast_layout(n)[10], n, n)


@njit(cache=True, inline='always')
def _fast_views(ws, n):
    (o_jv, o_jw, o_al, o_wl, o_r, o_rn, o_pt, o_fr, o_mo, o_cb, o_chol, o_k, o_kg, o_i,
     o_rs, o_cv, size) = _fast_layout(n)
    return (matrix_view(ws, o_jv, 3, n), matrix_view(ws, o_jw, 3, n),
            matrix_view(ws, o_al, 3, n), matrix_view(ws, o_wl, 3, n),
            matrix_view(ws, o_r, 3, 3), matrix_view(ws, o_rn, 3, 3), ws[o_pt:o_fr],
            ws[o_fr:o_mo], ws[o_mo:o_cb], ws[o_cb:o_chol], matrix_view(ws, o_chol, n, n),
            ws[o_k:o_kg], ws[o_kg:o_i], ws[o_i:o_rs], ws[o_rs:o_cv], ws[o_cv:size])


@njit(cache=True, inline='always')
def _conversion_views(cv, n):
    """The conversion arrays of :func:`eval_fast_ws` for angles with the exact energy:
    J = ∂κ/∂q (n, n), a (n, n) product, κ, κ̇, J̇q̇ and a vector (n,) each."""
    nn = n * n
    return (matrix_view(cv, 0, n, n), matrix_view(cv, nn, n, n), cv[2 * nn:2 * nn + n],
            cv[2 * nn + n:2 * nn + 2 * n], cv[2 * nn + 2 * n:2 * nn + 3 * n],
            cv[2 * nn + 3 * n:2 * nn + 4 * n])


@unowned(from_python=False)
def _to_curvature_ws(q, qd, J, k, kd, b):
    """Angles q, q̇ → curvature κ = θ(cos Φ, sin Φ), κ̇ = J q̇ and J = ∂κ/∂q, J̇q̇ (Φ_i =
    Σ_{k≤i} φ_k; the compiled form of :func:`hrcr.kinematics.to_curvature` and
    :func:`~hrcr.kinematics.curvature_jacobian`)."""
    n = q.shape[0]
    for r in range(n):
        for c in range(n):
            J[r, c] = 0.0
    Phi = 0.0
    Phid = 0.0
    for i in range(n // 2):
        th = q[2 * i]
        thd = qd[2 * i]
        Phi += reduce_angle(q[2 * i + 1])
        Phid += qd[2 * i + 1]
        c = np.cos(Phi)
        s = np.sin(Phi)
        k[2 * i] = th * c
        k[2 * i + 1] = th * s
        kd[2 * i] = thd * c - th * s * Phid
        kd[2 * i + 1] = thd * s + th * c * Phid
        b[2 * i] = -2.0 * thd * Phid * s - th * Phid * Phid * c
        b[2 * i + 1] = 2.0 * thd * Phid * c - th * Phid * Phid * s
        J[2 * i, 2 * i] = c
        J[2 * i + 1, 2 * i] = s
        for m in range(i + 1):
            J[2 * i, 2 * m + 1] = -th * s
            J[2 * i + 1, 2 * m + 1] = th * c


@njit(cache=True, inline='always')
def _transposed_product(J, v, out):
    """out = Jᵀ v (out must not be v)."""
    n = v.shape[0]
    for c in range(n):
        acc = 0.0
        for r in range(n):
            acc += J[r, c] * v[r]
        out[c] = acc


@unowned(from_python=False)
def _to_angles_ws(M, h, G, J, b, T, v):
    """The same Lagrangian's terms in angles from those in curvature coordinates, in
    place: M ← JᵀMJ, h ← Jᵀ(h + M J̇q̇), G ← JᵀG (κ = κ(q), J = ∂κ/∂q)."""
    n = h.shape[0]
    for r in range(n):
        acc = h[r]
        for c in range(n):
            acc += M[r, c] * b[c]
        v[r] = acc
    _transposed_product(J, v, h)
    for r in range(n):
        v[r] = G[r]
    _transposed_product(J, v, G)
    for r in range(n):
        for c in range(n):
            acc = 0.0
            for m in range(n):
                acc += M[r, m] * J[m, c]
            T[r, c] = acc
    for r in range(n):
        for c in range(r, n):
            acc = 0.0
            for m in range(n):
                acc += J[m, r] * T[m, c]
            M[r, c] = acc
            M[c, r] = acc


@njit(cache=True, inline='always')
def _angle_moments(th, ph, li, i, A, K, Kg, I, pt):
    """Angles: the moments K, Kg of section i's mass points (exact backbone integrals,
    disk sums) for ``section_moments``; returns (cos φ, sin φ) of the bending plane."""
    ND = A.disk_s.shape[1]
    backbone_integrals(th, I)
    _backbone_moments(A, i, li, I, K, Kg)
    for d in range(ND):
        md = A.disk_m[i, d]
        if md == 0.0:
            continue
        sd = A.disk_s[i, d]
        F0, F1, F2, G0, G1, G2 = fg_all(sd * th / li)
        pt[0] = sd * F0
        pt[1] = sd * G0
        pt[2] = sd * sd / li * F1
        pt[3] = sd * sd / li * G1
        pt[4] = sd * sd * sd / (li * li) * F2
        pt[5] = sd * sd * sd / (li * li) * G2
        _add_point_moments(md, pt, K, Kg)
    return np.cos(ph), np.sin(ph)


@njit(cache=True, inline='always')
def _backbone_moments(A, i, li, I, K, Kg):
    """K, Kg of section i's backbone (line densities × l^(k+1) × the dimensionless
    integrals I of its basis)."""
    mu = A.line_m[i]
    mug = A.line_mg[i]
    K[K_MASS] = mu * li
    Kg[K_MASS] = mug * li
    for k in range(6):
        K[K_FIRST + k] = mu * li * li * I[BI_FIRST + k]
        Kg[K_FIRST + k] = mug * li * li * I[BI_FIRST + k]
    for k in range(21):
        K[K_SECOND + k] = mu * li * li * li * I[BI_SECOND + k]


@njit(cache=True, inline='always')
def _add_point_moments(md, pt, K, Kg):
    """Adds a point mass md with basis values pt[0:6] to the moments K, Kg."""
    K[K_MASS] += md
    Kg[K_MASS] += md
    k = K_SECOND
    for u in range(6):
        K[K_FIRST + u] += md * pt[u]
        Kg[K_FIRST + u] += md * pt[u]
        for v in range(u, 6):
            K[k] += md * pt[u] * pt[v]
            k += 1


@njit(cache=True, inline='always')
def _curvature_moments(kx, ky, li, i, A, K, Kg, I, pt):
    """Curvature coordinates: the moments K, Kg of section i's mass points in the basis
    f_i = l·σ^a·H(σ²|κ|²) of ``section_moments_k`` (exact backbone integrals, disk sums),
    as :func:`_angle_moments` in angles."""
    ND = A.disk_s.shape[1]
    w = kx * kx + ky * ky
    backbone_integrals_k(np.sqrt(w), I)
    _backbone_moments(A, i, li, I, K, Kg)
    for d in range(ND):
        md = A.disk_m[i, d]
        if md == 0.0:
            continue
        sg = A.disk_s[i, d] / li
        s2 = sg * sg
        F0, F1, F2, G0, G1, G2, _, _ = fgh_w(s2 * w)
        pt[0] = li * s2 * F0
        pt[1] = li * sg * G0
        pt[2] = li * s2 * s2 * F1
        pt[3] = li * s2 * sg * G1
        pt[4] = li * s2 * s2 * s2 * F2
        pt[5] = li * s2 * s2 * sg * G2
        _add_point_moments(md, pt, K, Kg)


@unowned(from_python=False)
def _rotation_sums(kx, ky, kxd, kyd, li, i, A, al0, al1, al2, w0, w1, w2, rs):
    """Curvature coordinates with the exact rotational energy: the rotational sums
    (layout RS_*) of section i's cross-sections and disks, in the section's untwisted
    base frame. The cross-sections are summed at the Gauss–Legendre nodes of the first
    level of ``A.rot_lv`` (:data:`ROTATION_LEVELS`) whose |κ| limit is not below |κ_i|:
    7 nodes near straight, ``quadrature_nodes`` (as :func:`eval_model_ws`) beyond 4.8 rad.

    For a slice or disk with inertia I = ib·𝟙 + (ia − ib) t tᵀ, own angular-velocity
    Jacobian u_j, ω = ω_base + u κ̇ and bias angular acceleration
    β = α + ω_base × uκ̇ + Σ ∂u κ̇κ̇: Σ I, Σ I u_j, Σ u_j·I u_k, τ = Iβ + ω×Iω and
    Σ u_j·τ (all base-frame components). The frame quantities of a point at σ = s/l
    are those of ``section_frame_kh`` at σκ (its tangent, ω_j and ∂ω_j/∂κ_k κ̇κ̇), as
    the generated ``cross_section_frame`` returns them (scalars, no work array).
    """
    w = kx * kx + ky * ky
    for k in range(RS_SIZE):
        rs[k] = 0.0
    lv = A.rot_lv
    th = np.sqrt(w)
    v = 0
    while v < lv.shape[0] - 1 and th > lv[v, 1]:
        v += 1
    nn = int(lv[v, 0])
    # the point-wise evaluator's points: its nq nodes (weights summing to 1: their sum is
    # the backbone's ∫ρI ds), then the disks
    nq = int(lv[lv.shape[0] - 1, 0])
    ib_line = 0.0
    ia_line = 0.0
    for m in range(nq):
        ib_line += A.pts_ib[i, m]
        ia_line += A.pts_ia[i, m]
    for m in range(nn + A.pts_s.shape[1] - nq):
        if m < nn:
            wm = A.rot_w[v, m]
            ib = ib_line * wm
            dI = (ia_line - ib_line) * wm
            sg = A.rot_s[v, m]
        else:
            c = nq + m - nn
            ib = A.pts_ib[i, c]
            dI = A.pts_ia[i, c] - ib
            sg = A.pts_s[i, c] / li
        if ib == 0.0 and dI == 0.0:
            continue
        s2 = sg * sg
        F0, F1, _, G0, _, _, H0, H1 = fgh_w(s2 * w)
        (t0, t1, t2, j00, j01, j10, j11, j20, j21, q0, q1, q2) = cross_section_frame(
            kx * sg, ky * sg, kxd, kyd, F0, F1, G0, H0, H1)
        u00 = sg * j00
        u01 = sg * j01
        u10 = sg * j10
        u11 = sg * j11
        u20 = sg * j20
        u21 = sg * j21
        o0 = u00 * kxd + u01 * kyd
        o1 = u10 * kxd + u11 * kyd
        o2 = u20 * kxd + u21 * kyd
        W0 = w0 + o0
        W1 = w1 + o1
        W2 = w2 + o2
        be0 = al0 + w1 * o2 - w2 * o1 + s2 * q0
        be1 = al1 + w2 * o0 - w0 * o2 + s2 * q1
        be2 = al2 + w0 * o1 - w1 * o0 + s2 * q2
        # I v = ib v + dI t (t·v)
        tb = dI * (t0 * be0 + t1 * be1 + t2 * be2)
        tw = dI * (t0 * W0 + t1 * W1 + t2 * W2)
        iw0 = ib * W0 + tw * t0
        iw1 = ib * W1 + tw * t1
        iw2 = ib * W2 + tw * t2
        ta0 = ib * be0 + tb * t0 + W1 * iw2 - W2 * iw1
        ta1 = ib * be1 + tb * t1 + W2 * iw0 - W0 * iw2
        ta2 = ib * be2 + tb * t2 + W0 * iw1 - W1 * iw0
        d0 = dI * t0
        d1 = dI * t1
        rs[RS_I + 0] += ib + d0 * t0
        rs[RS_I + 1] += d0 * t1
        rs[RS_I + 2] += d0 * t2
        rs[RS_I + 3] += ib + d1 * t1
        rs[RS_I + 4] += d1 * t2
        rs[RS_I + 5] += ib + dI * t2 * t2
        tu0 = dI * (t0 * u00 + t1 * u10 + t2 * u20)
        tu1 = dI * (t0 * u01 + t1 * u11 + t2 * u21)
        i00 = ib * u00 + tu0 * t0
        i10 = ib * u10 + tu0 * t1
        i20 = ib * u20 + tu0 * t2
        i01 = ib * u01 + tu1 * t0
        i11 = ib * u11 + tu1 * t1
        i21 = ib * u21 + tu1 * t2
        rs[RS_IU + 0] += i00
        rs[RS_IU + 1] += i10
        rs[RS_IU + 2] += i20
        rs[RS_IU + 3] += i01
        rs[RS_IU + 4] += i11
        rs[RS_IU + 5] += i21
        rs[RS_UIU + 0] += u00 * i00 + u10 * i10 + u20 * i20
        rs[RS_UIU + 1] += u00 * i01 + u10 * i11 + u20 * i21
        rs[RS_UIU + 2] += u01 * i01 + u11 * i11 + u21 * i21
        rs[RS_T + 0] += ta0
        rs[RS_T + 1] += ta1
        rs[RS_T + 2] += ta2
        rs[RS_UT + 0] += u00 * ta0 + u10 * ta1 + u20 * ta2
        rs[RS_UT + 1] += u01 * ta0 + u11 * ta1 + u21 * ta2


@njit(cache=True, inline='always')
def _add_rotation(rs, Wl, nu, M, h):
    """Adds a section's exact rotational sums ``rs`` (:func:`_local_sums`) to M (upper
    triangle) and h: upstream columns c through the base frame's angular-velocity
    Jacobian Wl (base-frame components), the section's own two through Σ I u_j."""
    o0 = nu
    o1 = nu + 1
    for c in range(nu):
        x0 = Wl[0, c]
        x1 = Wl[1, c]
        x2 = Wl[2, c]
        M[c, o0] += x0 * rs[RS_IU] + x1 * rs[RS_IU + 1] + x2 * rs[RS_IU + 2]
        M[c, o1] += x0 * rs[RS_IU + 3] + x1 * rs[RS_IU + 4] + x2 * rs[RS_IU + 5]
        h[c] += x0 * rs[RS_T] + x1 * rs[RS_T + 1] + x2 * rs[RS_T + 2]
        ix0 = rs[RS_I] * x0 + rs[RS_I + 1] * x1 + rs[RS_I + 2] * x2
        ix1 = rs[RS_I + 1] * x0 + rs[RS_I + 3] * x1 + rs[RS_I + 4] * x2
        ix2 = rs[RS_I + 2] * x0 + rs[RS_I + 4] * x1 + rs[RS_I + 5] * x2
        for d in range(c, nu):
            M[c, d] += Wl[0, d] * ix0 + Wl[1, d] * ix1 + Wl[2, d] * ix2
    M[o0, o0] += rs[RS_UIU]
    M[o0, o1] += rs[RS_UIU + 1]
    M[o1, o1] += rs[RS_UIU + 2]
    h[o0] += rs[RS_UT]
    h[o1] += rs[RS_UT + 1]


@unowned
def eval_fast_ws(q, qd, A, M, h, G, ws):
    """M, h = V(q, q̇)q̇ and G from section moments; returns the potential energy (J).

    The same model as :func:`eval_model_ws` (and tested against it), organised for
    speed. Each section's mass points enter only through their moments K (mass, Σ m f_i,
    Σ m f_i f_j of the six shape functions of :func:`hrcr.dynamics.derive.moment_kernel`):
    the backbone's are exact integrals (derived closed forms and series), the disks'
    are point sums. The derived kernel ``section_moments`` turns them, with the motion
    of the section's base frame (propagated along the chain: Jacobians of its origin
    velocity and angular velocity, bias accelerations), into the section's
    contributions to M, h and G, in the section's bending-plane frame.

    In curvature coordinates the same assembly runs in the section's (untwisted) base
    frame: moments of the basis f_i = l·σ^a·H(σ²|κ|²) (:func:`_curvature_moments`: exact
    backbone integrals and disk sums, as in angles) through the derived
    ``section_moments_k``, and the exact rotational energy added per section from sums
    over its cross-sections (at 7 to 16 Gauss–Legendre nodes by |κ_i|) and its disks
    (:func:`_rotation_sums`).
    Angles with the exact rotational energy are the same Lagrangian in the curvature
    coordinates κ(q): evaluated there and transformed back (M = JᵀM_κJ,
    h = Jᵀ(h_κ + M_κJ̇q̇), G = JᵀG_κ, J = ∂κ/∂q), so that callers need not know.
    """
    Jv, Jw, Al, Wl, R, Rn, pt, fr, mo, out, Cdummy, K, Kg, I, rs, cv = _fast_views(
        ws, q.shape[0])
    n = q.shape[0]
    # angles with the exact rotational energy: the same Lagrangian in curvature
    # coordinates κ(q), transformed back at the end
    via = A.rot_exact != 0 and A.coords != 1
    Jc, Tc, kq, kqd, kb, kv = _conversion_views(cv, n)
    if via:
        _to_curvature_ws(q, qd, Jc, kq, kqd, kb)
    else:
        for r in range(n):
            kq[r] = q[r]
            kqd[r] = qd[r]
    qe = kq  # the coordinates evaluated (one array type, whatever the caller passes)
    qde = kqd
    curv = A.coords == 1 or via
    code = 1 if curv else 0
    N = n // 2
    L = A.length
    for r in range(n):
        h[r] = 0.0
        G[r] = 0.0
        for c in range(n):
            M[r, c] = 0.0
    for a in range(3):
        for c in range(n):
            Jv[a, c] = 0.0
            Jw[a, c] = 0.0
        for b in range(3):
            R[a, b] = 1.0 if a == b else 0.0
    P0 = 0.0
    P1 = 0.0
    P2 = 0.0
    Om0 = 0.0
    Om1 = 0.0
    Om2 = 0.0
    aP0 = 0.0
    aP1 = 0.0
    aP2 = 0.0
    aW0 = 0.0
    aW1 = 0.0
    aW2 = 0.0
    g = A.gravity
    pe = 0.0
    for i in range(N):
        th = qe[2 * i]
        ph = qe[2 * i + 1] if curv else reduce_angle(qe[2 * i + 1])
        thd = qde[2 * i]
        phd = qde[2 * i + 1]
        nu = 2 * i
        li = L[i]
        if curv:
            cp = 1.0  # curvature: the sums are taken in the base frame itself
            sp_ = 0.0
        else:
            cp, sp_ = _angle_moments(th, ph, li, i, A, K, Kg, I, pt)
        # --- the base frame in bending-plane coordinates: R_B = R·Rz(φ) (curvature: R) --
        for a in range(3):
            Rn[a, 0] = R[a, 0] * cp + R[a, 1] * sp_
            Rn[a, 1] = -R[a, 0] * sp_ + R[a, 1] * cp
            Rn[a, 2] = R[a, 2]
        w0 = Rn[0, 0] * Om0 + Rn[1, 0] * Om1 + Rn[2, 0] * Om2
        w1 = Rn[0, 1] * Om0 + Rn[1, 1] * Om1 + Rn[2, 1] * Om2
        w2 = Rn[0, 2] * Om0 + Rn[1, 2] * Om1 + Rn[2, 2] * Om2
        la0 = Rn[0, 0] * aP0 + Rn[1, 0] * aP1 + Rn[2, 0] * aP2
        la1 = Rn[0, 1] * aP0 + Rn[1, 1] * aP1 + Rn[2, 1] * aP2
        la2 = Rn[0, 2] * aP0 + Rn[1, 2] * aP1 + Rn[2, 2] * aP2
        al0 = Rn[0, 0] * aW0 + Rn[1, 0] * aW1 + Rn[2, 0] * aW2
        al1 = Rn[0, 1] * aW0 + Rn[1, 1] * aW1 + Rn[2, 1] * aW2
        al2 = Rn[0, 2] * aW0 + Rn[1, 2] * aW1 + Rn[2, 2] * aW2
        gl0 = Rn[0, 0] * g[0] + Rn[1, 0] * g[1] + Rn[2, 0] * g[2]
        gl1 = Rn[0, 1] * g[0] + Rn[1, 1] * g[1] + Rn[2, 1] * g[2]
        gl2 = Rn[0, 2] * g[0] + Rn[1, 2] * g[1] + Rn[2, 2] * g[2]
        for c in range(nu):
            for a in range(3):
                Al[a, c] = Rn[0, a] * Jv[0, c] + Rn[1, a] * Jv[1, c] + Rn[2, a] * Jv[2, c]
                Wl[a, c] = Rn[0, a] * Jw[0, c] + Rn[1, a] * Jw[1, c] + Rn[2, a] * Jw[2, c]
        if curv:
            _curvature_moments(th, ph, li, i, A, K, Kg, I, pt)
            section_moments_k(K, Kg, th, ph, thd, phd, la0, la1, la2, al0, al1, al2, w0, w1,
                              w2, gl0, gl1, gl2, mo)
            if A.rot_exact != 0:
                _rotation_sums(th, ph, thd, phd, li, i, A, al0, al1, al2, w0, w1, w2, rs)
        else:
            section_moments(K, Kg, thd, phd, la0, la1, la2, al0, al1, al2, w0, w1, w2,
                            gl0, gl1, gl2, mo)
        m0 = K[K_MASS]
        S0 = mo[MO_P]
        S1 = mo[MO_P + 1]
        S2 = mo[MO_P + 2]
        # Σppᵀ, upper triangle: xx, xy, xz, yy, yz, zz
        pxx = mo[MO_PP]
        pxy = mo[MO_PP + 1]
        pxz = mo[MO_PP + 2]
        pyy = mo[MO_PP + 3]
        pyz = mo[MO_PP + 4]
        pzz = mo[MO_PP + 5]
        tr = pxx + pyy + pzz
        # I_O = tr(Σppᵀ) I − Σppᵀ
        I00 = tr - pxx
        I01 = -pxy
        I02 = -pxz
        I11 = tr - pyy
        I12 = -pyz
        I22 = tr - pzz
        o0 = nu
        o1 = nu + 1
        M[o0, o0] += mo[MO_DD]
        M[o0, o1] += mo[MO_DD + 1]
        M[o1, o1] += mo[MO_DD + 2]
        h[o0] += mo[MO_DB]
        h[o1] += mo[MO_DB + 1]
        G[o0] -= mo[MO_GD]
        G[o1] -= mo[MO_GD + 1]
        pe -= Kg[K_MASS] * (g[0] * P0 + g[1] * P1 + g[2] * P2) + mo[MO_GPG]
        sg0 = mo[MO_GP + 1] * gl2 - mo[MO_GP + 2] * gl1
        sg1 = mo[MO_GP + 2] * gl0 - mo[MO_GP] * gl2
        sg2 = mo[MO_GP] * gl1 - mo[MO_GP + 1] * gl0
        for c in range(nu):
            a0 = Al[0, c]
            a1 = Al[1, c]
            a2 = Al[2, c]
            x0 = Wl[0, c]
            x1 = Wl[1, c]
            x2 = Wl[2, c]
            # upstream-own: A_c·T_j + W_c·U_j
            M[c, o0] += a0 * mo[MO_D] + a1 * mo[MO_D + 1] + a2 * mo[MO_D + 2] + (
                x0 * mo[MO_PXD] + x1 * mo[MO_PXD + 1] + x2 * mo[MO_PXD + 2])
            M[c, o1] += a0 * mo[MO_D + 3] + a1 * mo[MO_D + 4] + a2 * mo[MO_D + 5] + (
                x0 * mo[MO_PXD + 3] + x1 * mo[MO_PXD + 4] + x2 * mo[MO_PXD + 5])
            # h_c = A_c·Σb + W_c·Σp×b ; G_c = −(A_c·g Σm_g + W_c·(Σm_g p × g))
            h[c] += a0 * mo[MO_B] + a1 * mo[MO_B + 1] + a2 * mo[MO_B + 2] + (
                x0 * mo[MO_PXB] + x1 * mo[MO_PXB + 1] + x2 * mo[MO_PXB + 2])
            G[c] -= Kg[K_MASS] * (a0 * gl0 + a1 * gl1 + a2 * gl2) + (
                x0 * sg0 + x1 * sg1 + x2 * sg2)
            sw0 = S1 * x2 - S2 * x1
            sw1 = S2 * x0 - S0 * x2
            sw2 = S0 * x1 - S1 * x0
            iw0 = I00 * x0 + I01 * x1 + I02 * x2
            iw1 = I01 * x0 + I11 * x1 + I12 * x2
            iw2 = I02 * x0 + I12 * x1 + I22 * x2
            for d in range(c, nu):
                b0 = Al[0, d]
                b1 = Al[1, d]
                b2 = Al[2, d]
                y0 = Wl[0, d]
                y1 = Wl[1, d]
                y2 = Wl[2, d]
                # m0 A_c·A_d − A_d·(S1×W_c) − A_c·(S1×W_d) + W_dᵀ I_O W_c
                sd0 = S1 * y2 - S2 * y1
                sd1 = S2 * y0 - S0 * y2
                sd2 = S0 * y1 - S1 * y0
                M[c, d] += (m0 * (a0 * b0 + a1 * b1 + a2 * b2)
                            - (b0 * sw0 + b1 * sw1 + b2 * sw2)
                            - (a0 * sd0 + a1 * sd1 + a2 * sd2)
                            + (y0 * iw0 + y1 * iw1 + y2 * iw2))
        if curv and A.rot_exact != 0:
            _add_rotation(rs, Wl, nu, M, h)
        # --- propagate the frame to the section tip ---------------------------------
        point_kernel(code, th, ph, L[i], L[i], pt)
        frame_kernel(code, th, ph, fr)
        px = pt[PT_P]
        py = pt[PT_P + 1]
        pz = pt[PT_P + 2]
        r0 = R[0, 0] * px + R[0, 1] * py + R[0, 2] * pz
        r1 = R[1, 0] * px + R[1, 1] * py + R[1, 2] * pz
        r2 = R[2, 0] * px + R[2, 1] * py + R[2, 2] * pz
        for c in range(nu):
            x0 = Jw[0, c]
            x1 = Jw[1, c]
            x2 = Jw[2, c]
            Jv[0, c] += x1 * r2 - x2 * r1
            Jv[1, c] += x2 * r0 - x0 * r2
            Jv[2, c] += x0 * r1 - x1 * r0
        # ∂p/∂q_j at PT_DP + 2·axis + j, ∂²p at PT_DDP + 4·axis + 2j + k (same for ω)
        for j in range(2):
            for a in range(3):
                Jv[a, nu + j] = (R[a, 0] * pt[PT_DP + j] + R[a, 1] * pt[PT_DP + 2 + j]
                                 + R[a, 2] * pt[PT_DP + 4 + j])
                Jw[a, nu + j] = (R[a, 0] * fr[FR_W + j] + R[a, 1] * fr[FR_W + 2 + j]
                                 + R[a, 2] * fr[FR_W + 4 + j])
        # world own-velocity of the tip, local angular velocity, second-order terms
        lv0 = pt[PT_DP] * thd + pt[PT_DP + 1] * phd
        lv1 = pt[PT_DP + 2] * thd + pt[PT_DP + 3] * phd
        lv2 = pt[PT_DP + 4] * thd + pt[PT_DP + 5] * phd
        E0 = _quad(pt, PT_DDP, thd, phd)
        E1 = _quad(pt, PT_DDP + 4, thd, phd)
        E2 = _quad(pt, PT_DDP + 8, thd, phd)
        lw0 = fr[FR_W] * thd + fr[FR_W + 1] * phd
        lw1 = fr[FR_W + 2] * thd + fr[FR_W + 3] * phd
        lw2 = fr[FR_W + 4] * thd + fr[FR_W + 5] * phd
        F0 = _quad(fr, FR_DW, thd, phd)
        F1 = _quad(fr, FR_DW + 4, thd, phd)
        F2 = _quad(fr, FR_DW + 8, thd, phd)
        vv0 = R[0, 0] * lv0 + R[0, 1] * lv1 + R[0, 2] * lv2
        vv1 = R[1, 0] * lv0 + R[1, 1] * lv1 + R[1, 2] * lv2
        vv2 = R[2, 0] * lv0 + R[2, 1] * lv1 + R[2, 2] * lv2
        ee0 = R[0, 0] * E0 + R[0, 1] * E1 + R[0, 2] * E2
        ee1 = R[1, 0] * E0 + R[1, 1] * E1 + R[1, 2] * E2
        ee2 = R[2, 0] * E0 + R[2, 1] * E1 + R[2, 2] * E2
        ww0 = R[0, 0] * lw0 + R[0, 1] * lw1 + R[0, 2] * lw2
        ww1 = R[1, 0] * lw0 + R[1, 1] * lw1 + R[1, 2] * lw2
        ww2 = R[2, 0] * lw0 + R[2, 1] * lw1 + R[2, 2] * lw2
        ff0 = R[0, 0] * F0 + R[0, 1] * F1 + R[0, 2] * F2
        ff1 = R[1, 0] * F0 + R[1, 1] * F1 + R[1, 2] * F2
        ff2 = R[2, 0] * F0 + R[2, 1] * F1 + R[2, 2] * F2
        # aP += α×r + Ω×(Ω×r) + 2Ω×v + e ;  αW += Ω×ω_own + f
        cr0 = Om1 * r2 - Om2 * r1
        cr1 = Om2 * r0 - Om0 * r2
        cr2 = Om0 * r1 - Om1 * r0
        n0 = aP0 + aW1 * r2 - aW2 * r1 + Om1 * cr2 - Om2 * cr1 + 2.0 * (Om1 * vv2 - Om2 * vv1) + ee0
        n1 = aP1 + aW2 * r0 - aW0 * r2 + Om2 * cr0 - Om0 * cr2 + 2.0 * (Om2 * vv0 - Om0 * vv2) + ee1
        n2 = aP2 + aW0 * r1 - aW1 * r0 + Om0 * cr1 - Om1 * cr0 + 2.0 * (Om0 * vv1 - Om1 * vv0) + ee2
        aP0, aP1, aP2 = n0, n1, n2
        k0 = aW0 + Om1 * ww2 - Om2 * ww1 + ff0
        k1 = aW1 + Om2 * ww0 - Om0 * ww2 + ff1
        k2 = aW2 + Om0 * ww1 - Om1 * ww0 + ff2
        aW0, aW1, aW2 = k0, k1, k2
        Om0 += ww0
        Om1 += ww1
        Om2 += ww2
        P0 += r0
        P1 += r1
        P2 += r2
        for a in range(3):
            for b in range(3):
                Rn[a, b] = (R[a, 0] * fr[FR_R + b] + R[a, 1] * fr[FR_R + 3 + b]
                            + R[a, 2] * fr[FR_R + 6 + b])
        for a in range(3):
            for b in range(3):
                R[a, b] = Rn[a, b]
    if not curv:
        return pe + _cables_rotation_elastic(qe, qde, A, M, h, G, Cdummy, np.bool_(False),
                                             out)
    pe += _cables_elastic_curvature(qe, A, M, G)
    if via:
        _to_angles_ws(M, h, G, Jc, kb, Tc, kv)
    return pe


@njit(cache=True, inline='always')
def _quad(a, o, u, v):
    """Σ_jk a[o + 2j + k] q̇_j q̇_k for (q̇_0, q̇_1) = (u, v): a 2×2 block as a quadratic form."""
    return (a[o] * u + a[o + 1] * v) * u + (a[o + 2] * u + a[o + 3] * v) * v


@unowned
def forward_dynamics_ws(q, qd, tau, A, M, h, G, qdd, ws):
    """q̈ = M⁻¹(τ − h − G − D q̇) by a Cholesky solve. Returns False if M is not SPD.

    ``ws`` from :func:`make_fast_workspace`.
    """
    eval_fast_ws(q, qd, A, M, h, G, ws)
    for r in range(q.shape[0]):
        qdd[r] = tau[r] - h[r] - G[r] - A.damping[r] * qd[r]
    return cho_solve_ws(M, qdd, cholesky_work(ws, q.shape[0]))


def batch_terms(Q, QD, A, want_C: bool) -> tuple:
    """M (B, n, n), h (B, n), G (B, n), C (B, n, n) (empty (0, n, n) unless ``want_C``),
    PE (B,) of the (B, n) configurations Q, rates QD. Two compiled kernels, so that a
    caller who needs no C never compiles the point-wise evaluator (about 10 s on a cold
    cache)."""
    return (_batch_terms_c if want_C else _batch_terms_fast)(Q, QD, A)


@njit(cache=True)
def _batch_terms_fast(Q, QD, A):
    """:func:`batch_terms` without C: :func:`eval_fast_ws` per configuration."""
    A = borrowed(A)  # held by the caller; no reference counting per configuration
    B, n = Q.shape
    Ms = np.empty((B, n, n))
    hs = np.empty((B, n))
    Gs = np.empty((B, n))
    pe = np.empty(B)
    wf = make_fast_workspace(n)
    for b in range(B):
        pe[b] = eval_fast_ws(Q[b], QD[b], A, Ms[b], hs[b], Gs[b], wf)
    return Ms, hs, Gs, np.empty((0, n, n)), pe


@njit(cache=True)
def _batch_terms_c(Q, QD, A):
    """:func:`batch_terms` with C: :func:`eval_model_ws` per configuration."""
    A = borrowed(A)
    B, n = Q.shape
    Ms = np.empty((B, n, n))
    hs = np.empty((B, n))
    Gs = np.empty((B, n))
    Cs = np.empty((B, n, n))
    pe = np.empty(B)
    ws = make_workspace(n)
    for b in range(B):
        pe[b] = eval_model_ws(Q[b], QD[b], A, Ms[b], hs[b], Gs[b], Cs[b], np.bool_(True), ws)
    return Ms, hs, Gs, Cs, pe


@njit(cache=True)
def batch_forward(Q, QD, TAU, A):
    """q̈ for a batch (B, n); raises on a non-SPD mass matrix."""
    out = np.empty(Q.shape)
    if _forward_range(Q, QD, TAU, A, out, 0, Q.shape[0]) >= 0:
        raise ValueError("mass matrix is not positive definite")
    return out


@njit(cache=True)
def _forward_range(Q, QD, TAU, A, out, lo, hi):
    """q̈ of configurations lo … hi − 1 into ``out``; the first whose M is not SPD, or −1."""
    n = Q.shape[1]
    M = np.empty((n, n))
    h = np.empty(n)
    G = np.empty(n)
    ws = make_fast_workspace(n)
    return _forward_rows(Q, QD, TAU, A, out, lo, hi, M, h, G, ws)


@unowned
def _forward_rows(Q, QD, TAU, A, out, lo, hi, M, h, G, ws):
    """The loop of :func:`_forward_range` (no reference counting per configuration)."""
    bad = -1
    for b in range(lo, hi):
        if not forward_dynamics_ws(Q[b], QD[b], TAU[b], A, M, h, G, out[b], ws) and bad < 0:
            bad = b
    return bad


@njit(cache=True, parallel=True)
def batch_forward_parallel(Q, QD, TAU, A, n_chunks):
    """:func:`batch_forward` over ``n_chunks`` threads (one work space per chunk).

    Returns (q̈ (B, n), index of the first configuration whose M is not SPD, or −1).
    """
    B, n = Q.shape
    out = np.empty((B, n))
    bad = np.full(n_chunks, -1, dtype=np.int64)
    size = (B + n_chunks - 1) // n_chunks
    for c in prange(n_chunks):
        bad[c] = _forward_range(Q, QD, TAU, A, out, c * size, min(B, (c + 1) * size))
    first = -1
    for c in range(n_chunks):
        if bad[c] >= 0 and (first < 0 or bad[c] < first):
            first = bad[c]
    return out, first
