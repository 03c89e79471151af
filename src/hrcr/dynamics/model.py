"""The evaluated Euler–Lagrange model M(q)q̈ + V(q,q̇)q̇ + G(q) = τ (eq. 14–27), any N.

Every kinetic energy term of the paper is a sum of squared velocities of "mass points"
whose position depends on q:

* backbone and cables part 1 (eq. 14, "½ → 3/2, P → S"): line density
  ρ_P A_P + n_c ρ_S A_S at Gauss–Legendre nodes of each section;
* disks (eq. 20): point masses m_D at s = k·h;
* cables part 2 (eq. 19): each cable length l_ij(q) of eq. 18 with mass m_S = ρ_S A_S l_i;
* the rotational terms of eq. 14 and 20 as printed, a constant diagonal.

For a mass point with position x(q) the Lagrangian gives M = m JᵀJ and the Christoffel
Coriolis matrix C = m JᵀJ̇ (so Ṁ − 2C = m(J̇ᵀJ − JᵀJ̇) is skew), with J = ∂x/∂q and J̇
from the derived kernels composed in :mod:`hrcr.kinematics`. Gravity (eq. 22–23) is
G = −Σ m_g Jᵀg and elasticity (eq. 24) adds k_i θ_i. Nothing here is typed from the
paper's velocity equations (15–17, which contain typos).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from ..kinematics import chain, chain_buffers, point
from ..params import RobotParams
from ._generated import cable_length

__all__ = ["ModelArrays", "pack"]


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


def pack(params: RobotParams) -> ModelArrays:
    """Turn :class:`~hrcr.params.RobotParams` into :class:`ModelArrays`."""
    N = params.n_sections
    nq = params.quadrature_nodes
    xi, wi = np.polynomial.legendre.leggauss(nq)
    nd = max(s.n_disks for s in params.sections)
    nc = max(s.n_cables for s in params.sections)
    P = nq + nd
    pts_s = np.zeros((N, P))
    pts_m = np.zeros((N, P))
    pts_mg = np.zeros((N, P))
    rot = np.zeros(2 * N)
    cab_off = np.zeros((N, nc))
    cab_m = np.zeros((N, nc))
    for i, sec in enumerate(params.sections):
        L = sec.length
        line = sec.backbone.line_density + sec.n_cables * sec.cable.line_density
        line_g = sec.backbone.line_density + (
            sec.n_cables * sec.cable.line_density if params.cables_in_gravity else 0.0
        )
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
    )


@njit(cache=True)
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
        np.zeros((3, n)), np.zeros((3, n)), np.empty(3), np.empty(21),
        np.zeros((1, n)), np.zeros((1, n)), np.empty(7), np.empty((n, n)),
    )


@njit(cache=True)
def eval_model(q, qd, A, M, h, G, C, want_C):
    """Fill M (n, n), h = C(q, q̇)q̇ (n,), G = ∂PE/∂q (n,) and, if ``want_C``, C (n, n).

    Returns the gravitational + elastic potential energy (J).
    ``A`` is a :class:`ModelArrays`.
    """
    return eval_model_ws(q, qd, A, M, h, G, C, want_C, make_workspace(q.shape[0]))


@njit(cache=True)
def eval_model_ws(q, qd, A, M, h, G, C, want_C, ws):
    """:func:`eval_model` with preallocated work arrays ``ws`` (:func:`make_workspace`)."""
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
    Rp, Pp, Om, Vp, u, w, ud, wd, J, Jd, x, scratch, Jc, Jcd, out, _ = ws
    chain(q, qd, L, Rp, Pp, Om, Vp, u, w, ud, wd)
    g = A.gravity
    pe = 0.0
    P = A.pts_s.shape[1]
    for i in range(N):
        ncols = 2 * (i + 1)
        for m in range(P):
            mi = A.pts_m[i, m]
            mg = A.pts_mg[i, m]
            if mi == 0.0 and mg == 0.0:
                continue
            point(qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, q, i, A.pts_s[i, m], x, J, Jd, scratch)
            _accumulate(mi, J, Jd, qd, M, h, C, want_C, 3, ncols)
            if mg != 0.0:
                pe -= mg * (g[0] * x[0] + g[1] * x[1] + g[2] * x[2])
                for c in range(ncols):
                    G[c] -= mg * (J[0, c] * g[0] + J[1, c] * g[1] + J[2, c] * g[2])
    # cables, part 2 (eq. 19): lengths l_ij(θ_i, Φ_i), Φ_i = Σ_{k≤i} φ_k
    Phi = 0.0
    Phid = 0.0
    for i in range(N):
        th = q[2 * i]
        thd = qd[2 * i]
        Phi += q[2 * i + 1]
        Phid += qd[2 * i + 1]
        ncols = 2 * (i + 1)
        for c in range(A.cab_m.shape[1]):
            mc = A.cab_m[i, c]
            if mc == 0.0:
                continue
            cable_length(th, Phi, L[i], A.cab_alpha[i], A.cab_off[i, c], out)
            for k in range(ncols):
                Jc[0, k] = 0.0
                Jcd[0, k] = 0.0
            Jc[0, 2 * i] = out[1]
            Jcd[0, 2 * i] = out[3] * thd + out[4] * Phid
            for k in range(i + 1):
                Jc[0, 2 * k + 1] = out[2]
                Jcd[0, 2 * k + 1] = out[5] * thd + out[6] * Phid
            _accumulate(mc, Jc, Jcd, qd, M, h, C, want_C, 1, ncols)
    # constant rotational terms, elasticity, symmetry
    for r in range(n):
        M[r, r] += A.rot_diag[r]
        for c in range(r):
            M[r, c] = M[c, r]
    for i in range(N):
        G[2 * i] += A.stiffness[i] * q[2 * i]
        pe += 0.5 * A.stiffness[i] * q[2 * i] ** 2
    return pe


@njit(cache=True)
def cho_solve_inplace(M, b):
    """Solve M x = b for symmetric positive definite M (Cholesky); b is overwritten by x.

    Returns False when M is not positive definite (b is then left unspecified).
    """
    return cho_solve_ws(M, b, np.empty(M.shape))


@njit(cache=True)
def cho_solve_ws(M, b, Lc):
    """:func:`cho_solve_inplace` with a preallocated (n, n) factor array ``Lc``."""
    n = M.shape[0]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= Lc[j, k] * Lc[j, k]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        Lc[j, j] = d
        for i in range(j + 1, n):
            t = M[i, j]
            for k in range(j):
                t -= Lc[i, k] * Lc[j, k]
            Lc[i, j] = t / d
    for i in range(n):
        t = b[i]
        for k in range(i):
            t -= Lc[i, k] * b[k]
        b[i] = t / Lc[i, i]
    for i in range(n - 1, -1, -1):
        t = b[i]
        for k in range(i + 1, n):
            t -= Lc[k, i] * b[k]
        b[i] = t / Lc[i, i]
    return True


@njit(cache=True)
def forward_dynamics_ws(q, qd, tau, A, M, h, G, qdd, ws):
    """q̈ = M⁻¹(τ − h − G − D q̇) by a Cholesky solve. Returns False if M is not SPD."""
    eval_model_ws(q, qd, A, M, h, G, ws[15], False, ws)
    for r in range(q.shape[0]):
        qdd[r] = tau[r] - h[r] - G[r] - A.damping[r] * qd[r]
    return cho_solve_ws(M, qdd, ws[15])


@njit(cache=True)
def batch_terms(Q, QD, A, want_C):
    """M (B, n, n), h (B, n), G (B, n), C (B, n, n) or empty, PE (B,)."""
    B, n = Q.shape
    Ms = np.empty((B, n, n))
    hs = np.empty((B, n))
    Gs = np.empty((B, n))
    Cs = np.empty((B if want_C else 0, n, n))
    Cw = np.empty((n, n))
    pe = np.empty(B)
    ws = make_workspace(n)
    for b in range(B):
        if want_C:
            pe[b] = eval_model_ws(Q[b], QD[b], A, Ms[b], hs[b], Gs[b], Cs[b], True, ws)
        else:
            pe[b] = eval_model_ws(Q[b], QD[b], A, Ms[b], hs[b], Gs[b], Cw, False, ws)
    return Ms, hs, Gs, Cs, pe


@njit(cache=True)
def batch_forward(Q, QD, TAU, A):
    """q̈ for a batch (B, n); raises on a non-SPD mass matrix."""
    B, n = Q.shape
    out = np.empty((B, n))
    M = np.empty((n, n))
    h = np.empty(n)
    G = np.empty(n)
    ws = make_workspace(n)
    for b in range(B):
        ok = forward_dynamics_ws(Q[b], QD[b], TAU[b], A, M, h, G, out[b], ws)
        if not ok:
            raise ValueError("mass matrix is not positive definite")
    return out
