"""Cable actuation: routing, cable lengths, the actuation map and tension allocation.

A real cable-driven robot only pulls cables, each with a tension f ≥ 0. This module maps
tensions to the generalised forces of the Euler–Lagrange model and back.

Routing
-------
Section i (1…N) has n_i cables at the hole angles β_i + j·2π/n_i (j = 0…n_i − 1, β_i from
:attr:`hrcr.params.RobotParams.hole_angles`), measured from the untwisted x axis (the
angle of eq. 18, see ERRATA). A cable ending at the tip of section i passes the holes of
the sections it spans and its length is the sum over those sections k of eq. 18's term

    l_c(q) = Σ_k  l_k − α_k θ_k cos(β_c − Φ_k),      Φ_k = Σ_{m≤k} φ_m.

``routing="through"`` (the default for actuation, the usual physical routing): the cable
of section i spans sections 1…i (distal cables run through the proximal disks).
``routing="paper"``: it spans section i only (the paper's model, eq. 18).
Cables are ordered by section, then by hole j: C = Σ n_i cables in all.

The actuation map
-----------------
By virtual work, tensions f (C,) N produce the generalised force τ = −(∂l/∂q)ᵀ f. It
factors through one 2-vector per section, the cables' moment in the untwisted base
plane,

    μ_k = α_k Σ_{c spans k} f_c (cos β_c, sin β_c)                      (N·m),

    τ_θk = μ_k·e_r(Φ_k),  τ_Φk = θ_k μ_k·e_t(Φ_k),  τ_φm = Σ_{k≥m} τ_Φk,

with e_r(Φ) = (cos Φ, sin Φ), e_t(Φ) = (−sin Φ, cos Φ) and τ_Φk the force conjugate to
Φ_k. Given τ, the μ_k follow uniquely (τ_Φk = τ_φk − τ_φ(k+1), μ_k = τ_θk e_r +
(τ_Φk/θ_k) e_t), except at θ_k = 0 where no tension makes τ_Φk: the map is singular
there. Then the pull vector of each section's own cables, ν_i = Σ_j f_ij (cos β_ij,
sin β_ij), follows from the μ's (``through``: ν_i = μ_i/α_i − μ_{i+1}/α_{i+1}; ``paper``:
ν_i = μ_i/α_i). The null space of the map is what each section's cables can do without
changing ν_i: for three cables 120° apart, equal tension increments (Σ_j u_j = 0).

Tension allocation
------------------
The least-norm tensions with f_min ≤ f ≤ f_max and τ(f) = τ therefore decouple into one
small problem per section: minimise ‖f_i‖² subject to U_i f_i = ν_i, f_i ≥ f_min, with
U_i = [cos β_ij; sin β_ij] (2 × n_i, U_iU_iᵀ = (n_i/2) I). For three cables the solution
is closed form: f = f⁰ + t·1 with f⁰_j = (2/3) ν·u_j and t = max(0, max_j (f_min,j − f⁰_j))
(‖f⁰ + t1‖² = ‖f⁰‖² + 3t² because Σ_j f⁰_j = 0). For n_i > 3 cables a semismooth Newton
solves the dual, f = max(f_min, U_iᵀλ), U_i f = ν_i, for λ ∈ R² (finite, a few steps).
When a section's solution exceeds f_max, its ν_i is scaled down by the largest factor
s ≤ 1 that fits (the bending plane is kept; the status says *saturated*); the sections
are solved from the tip down, so a proximal section makes up, where it can, for what a
distal one could not produce (``through`` routing).

Example
-------
>>> import numpy as np, hrcr
>>> from hrcr.actuation import allocate
>>> robot = hrcr.ContinuumRobot.paper_consistent(2)
>>> q = np.deg2rad([40.0, 30.0, 60.0, -45.0])
>>> tau = robot.cable_torque(q, [4.0, 1.0, 1.0, 3.0, 1.0, 2.0])
>>> a = allocate(robot, q, tau, f_min=1.0)
>>> a.status, bool(np.allclose(robot.cable_torque(q, a.tensions), tau))
('exact', True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ._jit import njit
from .kinematics import reduce_angle

__all__ = [
    "EXACT",
    "ROUTINGS",
    "SATURATED",
    "SINGULAR",
    "Allocation",
    "CableArrays",
    "allocate",
    "allocate_ws",
    "cable_jacobian_ws",
    "cable_lengths_ws",
    "cable_moments_ws",
    "cable_torque_ws",
    "make_allocate_workspace",
    "pack_cables",
    "tension_metrics",
    "torque_from_moments_ws",
    "torque_jacobian_from_moments_ws",
]

#: status flags of :func:`allocate_ws` (bits; 0 = exact)
EXACT = 0
SATURATED = 1
SINGULAR = 2
ROUTINGS = ("through", "paper")


class CableArrays(NamedTuple):
    """The cables of a robot as plain arrays, as consumed by the compiled kernels.

    Attributes (N sections, C cables ordered by section then hole)
    ----------
    length : (N,) m — section lengths l_k.
    alpha : (N,) m — cable distance α_k from the backbone in section k.
    beta : (C,) rad — hole angle of each cable (from the untwisted x axis).
    sec : (C,) int64 — section (0-based) at whose tip the cable ends.
    first : (C,) int64 — first section (0-based) the cable spans (0: ``through``,
        ``sec``: ``paper``); the cable spans sections ``first[c]…sec[c]``.
    start : (N + 1,) int64 — section i's cables are ``start[i]:start[i + 1]``.
    cos_beta, sin_beta : (C,) — cos β, sin β (precomputed for the kernels).
    coords : int — 0: q = (θ, φ) angles; 1: q = κ curvature coordinates, where the lengths
        are linear, l_c = Σ_k l_k − α_k (κx_k cos β_c + κy_k sin β_c), the generalised
        force of the tensions is the section moments themselves (τ_κk = μ_k) and the map
        is regular at straight.
    """

    length: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    sec: np.ndarray
    first: np.ndarray
    start: np.ndarray
    cos_beta: np.ndarray
    sin_beta: np.ndarray
    coords: np.int64


def pack_cables(params, routing: str = "through", coordinates: str = "angles") -> CableArrays:
    """:class:`CableArrays` of a :class:`~hrcr.params.RobotParams` for ``routing``
    (``"through"`` or ``"paper"``) in ``coordinates`` (``"angles"`` or ``"curvature"``).

    With arcs (:attr:`~hrcr.params.RobotParams.section_of_arc`), a physical section's
    cables end at its last arc's tip and span all of its arcs (``paper``) or all arcs
    from the base (``through``); arcs that end no section own no cables
    (``start[a] == start[a + 1]``), so C counts the physical sections' cables.
    """
    if coordinates not in ("angles", "curvature"):
        raise ValueError(f"coordinates = {coordinates!r} is invalid: allowed are angles, "
                         "curvature")
    if routing not in ROUTINGS:
        raise ValueError(f"routing = {routing!r} is invalid: allowed are {', '.join(ROUTINGS)}")
    beta, sec, first, start = [], [], [], [0]
    owner = params.section_of_arc
    ends = set(params.arc_ends)
    for i, (s, b) in enumerate(zip(params.sections, params.hole_angles, strict=True)):
        if i in ends:
            a0 = owner.index(owner[i])  # first arc of this physical section
            for j in range(s.n_cables):
                beta.append(b + 2 * math.pi * j / s.n_cables)
                sec.append(i)
                first.append(0 if routing == "through" else a0)
        start.append(len(beta))
    return CableArrays(
        length=np.array([s.length for s in params.sections], dtype=np.float64),
        alpha=np.array([s.cable_distance for s in params.sections], dtype=np.float64),
        beta=np.array(beta, dtype=np.float64),
        sec=np.array(sec, dtype=np.int64),
        first=np.array(first, dtype=np.int64),
        start=np.array(start, dtype=np.int64),
        cos_beta=np.cos(np.array(beta, dtype=np.float64)),
        sin_beta=np.sin(np.array(beta, dtype=np.float64)),
        coords=np.int64(1 if coordinates == "curvature" else 0),
    )


# --- compiled kernels --------------------------------------------------------------------


@njit(cache=True)
def cable_lengths_ws(q, cab, out):
    """Cable lengths l (C,) m at q (2N,) rad into ``out`` (C,)."""
    for c in range(cab.beta.shape[0]):
        acc = 0.0
        Phi = 0.0
        for k in range(cab.sec[c] + 1):
            Phi += reduce_angle(q[2 * k + 1])
            if k >= cab.first[c]:
                if cab.coords:
                    acc += cab.length[k] - cab.alpha[k] * (q[2 * k] * cab.cos_beta[c]
                                                           + q[2 * k + 1] * cab.sin_beta[c])
                else:
                    acc += cab.length[k] - cab.alpha[k] * q[2 * k] * np.cos(cab.beta[c] - Phi)
        out[c] = acc


@njit(cache=True)
def cable_jacobian_ws(q, cab, J):
    """∂l/∂q (C, 2N) m/rad at q (2N,) into ``J``; exact at θ = 0."""
    n = q.shape[0]
    for c in range(cab.beta.shape[0]):
        for r in range(n):
            J[c, r] = 0.0
        Phi = 0.0
        for k in range(cab.sec[c] + 1):
            Phi += reduce_angle(q[2 * k + 1])
            if k >= cab.first[c] and cab.coords:
                J[c, 2 * k] = -cab.alpha[k] * cab.cos_beta[c]
                J[c, 2 * k + 1] = -cab.alpha[k] * cab.sin_beta[c]
            elif k >= cab.first[c]:
                J[c, 2 * k] = -cab.alpha[k] * np.cos(cab.beta[c] - Phi)
                d = -cab.alpha[k] * q[2 * k] * np.sin(cab.beta[c] - Phi)
                for m in range(k + 1):
                    J[c, 2 * m + 1] += d
    return J


@njit(cache=True)
def cable_moments_ws(f, cab, mu):
    """Section moments μ (N, 2) N·m of tensions f (C,) N:
    μ_k = α_k Σ_{c spans k} f_c (cos β_c, sin β_c). They do not depend on q."""
    N = cab.length.shape[0]
    for k in range(N):
        mu[k, 0] = 0.0
        mu[k, 1] = 0.0
    for c in range(cab.beta.shape[0]):
        cb = cab.cos_beta[c]
        sb = cab.sin_beta[c]
        for k in range(cab.first[c], cab.sec[c] + 1):
            mu[k, 0] += cab.alpha[k] * f[c] * cb
            mu[k, 1] += cab.alpha[k] * f[c] * sb


@njit(cache=True)
def torque_from_moments_ws(q, mu, tau):
    """τ (2N,) N·m of section moments μ (N, 2) at q: τ_θk = μ_k·e_r(Φ_k),
    τ_φm = Σ_{k≥m} θ_k μ_k·e_t(Φ_k)."""
    N = mu.shape[0]
    Phi = 0.0
    for k in range(N):
        Phi += reduce_angle(q[2 * k + 1])
        c = np.cos(Phi)
        s = np.sin(Phi)
        tau[2 * k] = mu[k, 0] * c + mu[k, 1] * s
        tau[2 * k + 1] = q[2 * k] * (mu[k, 1] * c - mu[k, 0] * s)
    for k in range(N - 2, -1, -1):
        tau[2 * k + 1] += tau[2 * k + 3]


@njit(cache=True)
def torque_jacobian_from_moments_ws(q, mu, D):
    """∂τ/∂q (2N, 2N) N·m/rad of the cable torque at fixed tensions (moments μ (N, 2));
    symmetric (it is −∂²(Σ f_c l_c)/∂q²)."""
    N = mu.shape[0]
    n = 2 * N
    for r in range(n):
        for c in range(n):
            D[r, c] = 0.0
    Phi = 0.0
    for k in range(N):
        Phi += reduce_angle(q[2 * k + 1])
        c = np.cos(Phi)
        s = np.sin(Phi)
        a = mu[k, 0] * c + mu[k, 1] * s  # μ·e_r
        b = mu[k, 1] * c - mu[k, 0] * s  # μ·e_t
        th = q[2 * k]
        for m in range(k + 1):
            D[2 * k, 2 * m + 1] += b  # ∂τ_θk/∂φ_m
            D[2 * m + 1, 2 * k] += b  # ∂τ_φm/∂θ_k
            for p in range(k + 1):
                D[2 * m + 1, 2 * p + 1] -= th * a  # ∂τ_φm/∂φ_p, k ≥ max(m, p)
    return D


@njit(cache=True)
def cable_torque_ws(q, f, cab, tau, mu):
    """Generalised force τ = −(∂l/∂q)ᵀ f (2N,) N·m of tensions f (C,) N at q (2N,),
    into ``tau``; ``mu`` is (N, 2) work (left holding the section moments)."""
    cable_moments_ws(f, cab, mu)
    if cab.coords:
        for k in range(mu.shape[0]):
            tau[2 * k] = mu[k, 0]
            tau[2 * k + 1] = mu[k, 1]
    else:
        torque_from_moments_ws(q, mu, tau)


@njit(cache=True)
def make_allocate_workspace(N, C):
    """Work arrays for :func:`allocate_ws` (N sections, C cables)."""
    return np.empty((N, 2)), np.empty((N, 2)), np.empty(2 * N), np.empty((N, 2))


@njit(cache=True, inline="always")
def _psi(s, lb):
    """∫ max(lb, s) ds (the dual of the lower-bounded least-norm problem)."""
    if s <= lb:
        return lb * s
    return 0.5 * (s * s + lb * lb)


@njit(cache=True, inline="always")
def _section_lower(nu0, nu1, cb, sb, i0, n, lo, f):
    """Least-norm f[i0:i0+n] ≥ lo with Σ_j f_j (cos β_j, sin β_j) = (nu0, nu1)."""
    if n == 0:  # an arc that ends no section: it has no cables of its own
        return
    if n != 3:
        _section_lower_dual(nu0, nu1, cb, sb, i0, n, lo, f)
        return
    # three cables 120° apart: f = f⁰ + t·1, f⁰ = (2/3) Uᵀν (module notes)
    t = 0.0
    for j in range(3):
        f[i0 + j] = (2.0 / 3.0) * (nu0 * cb[i0 + j] + nu1 * sb[i0 + j])
        t = max(t, lo[i0 + j] - f[i0 + j])
    for j in range(3):
        f[i0 + j] = max(f[i0 + j] + t, lo[i0 + j])  # max: rounding of f⁰ + (lo − f⁰)


@njit(cache=True)
def _section_lower_dual(nu0, nu1, cb, sb, i0, n, lo, f):
    """:func:`_section_lower` for n ≠ 3 cables: semismooth Newton on the dual,
    f = max(lo, Uᵀλ), U f = ν, for λ ∈ R² (line search on the dual function)."""
    l0 = 2.0 * nu0 / n
    l1 = 2.0 * nu1 / n
    scale = abs(nu0) + abs(nu1)
    for j in range(n):
        scale += abs(lo[i0 + j])
    for _ in range(60):
        F0 = -nu0
        F1 = -nu1
        H00 = 0.0
        H01 = 0.0
        H11 = 0.0
        phi = -(nu0 * l0 + nu1 * l1)
        for j in range(n):
            c = cb[i0 + j]
            si = sb[i0 + j]
            s = c * l0 + si * l1
            lb = lo[i0 + j]
            v = max(lb, s)
            F0 += v * c
            F1 += v * si
            phi += _psi(s, lb)
            if s > lb:
                H00 += c * c
                H01 += c * si
                H11 += si * si
        if abs(F0) + abs(F1) <= 1e-15 * scale:
            break
        reg = 1e-12 * n
        H00 += reg
        H11 += reg
        det = H00 * H11 - H01 * H01
        d0 = -(H11 * F0 - H01 * F1) / det
        d1 = -(-H01 * F0 + H00 * F1) / det
        slope = F0 * d0 + F1 * d1
        a = 1.0
        for _ls in range(50):
            m0 = l0 + a * d0
            m1 = l1 + a * d1
            p = -(nu0 * m0 + nu1 * m1)
            for j in range(n):
                p += _psi(cb[i0 + j] * m0 + sb[i0 + j] * m1, lo[i0 + j])
            if p <= phi + 1e-4 * a * slope + 1e-16 * abs(phi):
                break
            a *= 0.5
        l0 += a * d0
        l1 += a * d1
    for j in range(n):
        s = cb[i0 + j] * l0 + sb[i0 + j] * l1
        f[i0 + j] = max(lo[i0 + j], s)


@njit(cache=True, inline="always")
def _fits(f, hi, i0, n):
    for j in range(n):
        if f[i0 + j] > hi[i0 + j] * (1.0 + 1e-14):
            return False
    return True


@njit(cache=True)
def _section_scale(nu0, nu1, cb, sb, i0, n, lo, hi, f):
    """Saturated section: the largest s ≤ 1 for which s·ν fits below f_max (bisection)."""
    a = 0.0
    b = 1.0
    for _ in range(60):
        m = 0.5 * (a + b)
        _section_lower(m * nu0, m * nu1, cb, sb, i0, n, lo, f)
        if _fits(f, hi, i0, n):
            a = m
        else:
            b = m
    _section_lower(a * nu0, a * nu1, cb, sb, i0, n, lo, f)
    for j in range(n):  # only when even ν = 0 does not fit (f_min > f_max somewhere)
        f[i0 + j] = min(f[i0 + j], hi[i0 + j])


@njit(cache=True, inline="always")
def _pull(f, cb, sb, i0, n, nu, i):
    a0 = 0.0
    a1 = 0.0
    for j in range(n):
        a0 += f[i0 + j] * cb[i0 + j]
        a1 += f[i0 + j] * sb[i0 + j]
    nu[i, 0] = a0
    nu[i, 1] = a1


@njit(cache=True, inline="always")
def _target(mu, nu, alpha, start, first, i, N):
    """ν_i = μ_i/α_i − Σ (ν produced by the distal sections whose cables span i)."""
    t0 = mu[i, 0] / alpha[i]
    t1 = mu[i, 1] / alpha[i]
    for j in range(i + 1, N):
        if start[j] < start[j + 1] and first[start[j]] <= i:
            t0 -= nu[j, 0]
            t1 -= nu[j, 1]
    return t0, t1


@njit(cache=True, inline="always")
def _top_down3(mu, nu, alpha, start, first, cb, sb, f_min, f_max, f_out):
    """The fast path of the sections from the tip down: three cables per section and
    nothing at f_max (closed form, no calls). Returns False where that does not hold."""
    N = mu.shape[0]
    for i in range(N - 1, -1, -1):
        i0 = start[i]
        if start[i + 1] - i0 != 3:
            return False
        t0, t1 = _target(mu, nu, alpha, start, first, i, N)
        # in scalars (the same operations, in the same order, as _section_lower and _pull)
        c0, c1, c2 = cb[i0], cb[i0 + 1], cb[i0 + 2]
        s0, s1, s2 = sb[i0], sb[i0 + 1], sb[i0 + 2]
        lo0, lo1, lo2 = f_min[i0], f_min[i0 + 1], f_min[i0 + 2]
        v0 = (2.0 / 3.0) * (t0 * c0 + t1 * s0)
        v1 = (2.0 / 3.0) * (t0 * c1 + t1 * s1)
        v2 = (2.0 / 3.0) * (t0 * c2 + t1 * s2)
        t = max(max(max(0.0, lo0 - v0), lo1 - v1), lo2 - v2)
        v0 = max(v0 + t, lo0)
        v1 = max(v1 + t, lo1)
        v2 = max(v2 + t, lo2)
        if (v0 > f_max[i0] * (1.0 + 1e-14) or v1 > f_max[i0 + 1] * (1.0 + 1e-14)
                or v2 > f_max[i0 + 2] * (1.0 + 1e-14)):
            return False
        f_out[i0] = v0
        f_out[i0 + 1] = v1
        f_out[i0 + 2] = v2
        nu[i, 0] = v0 * c0 + v1 * c1 + v2 * c2
        nu[i, 1] = v0 * s0 + v1 * s1 + v2 * s2
    return True


@njit(cache=True)
def _top_down(mu, nu, alpha, start, first, cb, sb, f_min, f_max, f_out):
    """Sections from the tip down, any cable count: the target ν_i (:func:`_target`), the
    section's least-norm tensions (:func:`_section_lower`) and, where they exceed f_max,
    ν_i scaled into range (:func:`_section_scale`). Returns True if any section saturated."""
    N = mu.shape[0]
    sat = False
    for i in range(N - 1, -1, -1):
        t0, t1 = _target(mu, nu, alpha, start, first, i, N)
        i0 = start[i]
        n = start[i + 1] - i0
        _section_lower(t0, t1, cb, sb, i0, n, f_min, f_out)
        if not _fits(f_out, f_max, i0, n):
            _section_scale(t0, t1, cb, sb, i0, n, f_min, f_max, f_out)
            sat = True
        _pull(f_out, cb, sb, i0, n, nu, i)
    return sat


@njit(cache=True, inline="always")
def allocate_ws(q, tau, cab, f_min, f_max, theta_tol, f_out, tau_out, work):
    """Least-norm cable tensions for a generalised force, for use inside compiled loops.

    Calling convention (all float64 unless noted; nothing is allocated)::

        status = allocate_ws(q, tau, cab, f_min, f_max, theta_tol, f_out, tau_out, work)

    Parameters
    ----------
    q : (2N,) array, rad — configuration [θ1, φ1, …].
    tau : (2N,) array, N·m — requested generalised force.
    cab : CableArrays — from :func:`pack_cables` (routing fixed there).
    f_min, f_max : (C,) arrays, N — tension bounds per cable (0 ≤ f_min ≤ f_max; f_max
        may be ``inf``).
    theta_tol : float, rad — |θ_k| ≤ theta_tol counts as straight (singular map).
    f_out : (C,) array, N — output: tensions, f_min ≤ f ≤ f_max.
    tau_out : (2N,) array, N·m — output: the generalised force f_out produces,
        −(∂l/∂q)ᵀ f_out; on the closed-form path (three cables per section, none at
        f_max) with an exact status, tau itself (the tensions make it exactly: it is
        returned without the rounding of a recomputation).
    work : tuple — from ``make_allocate_workspace(N, C)``.

    Returns
    -------
    status : int — bit flags: 0 ``EXACT``; ``SATURATED`` (1): some section needed more than
        f_max and its pull was scaled down; ``SINGULAR`` (2): some θ_k is within theta_tol
        of 0, where no tension makes the force conjugate to Φ_k: every tension then gives
        τ_φk = τ_φ(k+1) (τ_φ(N+1) = 0), and tau is first projected onto that subspace
        (least squares; the residual is the part removed). Set whenever the map is
        singular at q, even if tau lies in its range.
    """
    mu, nu, tp, cs = work
    N = cab.length.shape[0]
    status = 0
    if cab.coords:  # curvature coordinates: τ_κk is the section moment, no singularity
        for k in range(N):
            mu[k, 0] = tau[2 * k]
            mu[k, 1] = tau[2 * k + 1]
            cs[k, 0] = 1.0
            cs[k, 1] = 0.0
    else:
        status = _angle_moments(q, tau, N, theta_tol, mu, tp, cs)
    return _allocate_moments(mu, nu, cab, f_min, f_max, f_out, tau_out, cs, q, status, tau)


@njit(cache=True, inline="always")
def regular_map(q, cab, theta_tol):
    """True where the cable map is regular at q: always in curvature coordinates, in
    angles when every |θ_k| > theta_tol (no section straight, see :func:`allocate_ws`)."""
    if cab.coords:
        return True
    for k in range(cab.length.shape[0]):
        if not abs(q[2 * k]) > theta_tol:
            return False
    return True


@njit(cache=True, inline="always")
def _angle_moments(q, tau, N, theta_tol, mu, tp, cs):
    """Angles: the section moments μ (N, 2) the generalised force τ asks for (projected
    where the map is singular, see :func:`allocate_ws`) and cos, sin of Φ_k into ``cs``;
    returns the SINGULAR flag or 0."""
    status = 0
    # at a straight section k, τ_φk = τ_φ(k+1) (τ_φ(N+1) = 0) for every tension: project
    # tau onto that (least squares: the mean over each chain of equal φ torques)
    for r in range(2 * N):
        tp[r] = tau[r]
    k = 0
    while k < N:
        if abs(q[2 * k]) > theta_tol:
            k += 1
            continue
        status |= SINGULAR
        m = k
        while m < N and abs(q[2 * m]) <= theta_tol:
            m += 1
        if m == N:  # the chain ends at the tip: those φ torques are 0
            for j in range(k, N):
                tp[2 * j + 1] = 0.0
        else:
            acc = 0.0
            for j in range(k, m + 1):
                acc += tau[2 * j + 1]
            acc /= m + 1 - k
            for j in range(k, m + 1):
                tp[2 * j + 1] = acc
        k = m + 1
    # section moments μ_k from the projected τ
    Phi = 0.0
    for k in range(N):
        Phi += reduce_angle(q[2 * k + 1])
        c = np.cos(Phi)
        s = np.sin(Phi)
        cs[k, 0] = c
        cs[k, 1] = s
        tP = tp[2 * k + 1] - (tp[2 * k + 3] if k + 1 < N else 0.0)
        th = q[2 * k]
        tt = tP / th if abs(th) > theta_tol else 0.0
        mu[k, 0] = tp[2 * k] * c - tt * s
        mu[k, 1] = tp[2 * k] * s + tt * c
    return status


@njit(cache=True, inline="always")
def _allocate_moments(mu, nu, cab, f_min, f_max, f_out, tau_out, cs, q, status, tau):
    """Tensions for the section moments μ (N, 2), from the tip down, and the generalised
    force they produce (``cs``: cos, sin of Φ_k in angles; unused in curvature): the
    request ``tau`` itself where the closed-form path (three cables per section) is exact
    and the map regular."""
    N = cab.length.shape[0]
    # sections from the tip down (fast path: three cables each, none at f_max)
    alpha = cab.alpha
    start = cab.start
    first = cab.first
    cb = cab.cos_beta
    sb = cab.sin_beta
    if _top_down3(mu, nu, alpha, start, first, cb, sb, f_min, f_max, f_out):
        if status == 0:
            # exact and regular: the tensions make the request itself (their pretension is
            # in the null space), so it is returned without the rounding of a recomputation
            for r in range(tau.shape[0]):
                tau_out[r] = tau[r]
            return status
    elif _top_down(mu, nu, alpha, start, first, cb, sb, f_min, f_max, f_out):
        status |= SATURATED
    # the force produced: μ_k = α_k Σ (ν of the sections whose cables span k), then τ
    for k in range(N):
        m0 = 0.0
        m1 = 0.0
        for j in range(k, N):
            if start[j] < start[j + 1] and first[start[j]] <= k:
                m0 += nu[j, 0]
                m1 += nu[j, 1]
        m0 *= alpha[k]
        m1 *= alpha[k]
        if cab.coords:
            tau_out[2 * k] = m0
            tau_out[2 * k + 1] = m1
        else:
            tau_out[2 * k] = m0 * cs[k, 0] + m1 * cs[k, 1]
            tau_out[2 * k + 1] = q[2 * k] * (m1 * cs[k, 0] - m0 * cs[k, 1])
    if not cab.coords:
        for k in range(N - 2, -1, -1):
            tau_out[2 * k + 1] += tau_out[2 * k + 3]
    return status


# --- batched kernels behind the Python API ----------------------------------------------


@njit(cache=True)
def _lengths_batch(Q, cab):
    out = np.empty((Q.shape[0], cab.beta.shape[0]))
    for b in range(Q.shape[0]):
        cable_lengths_ws(Q[b], cab, out[b])
    return out


@njit(cache=True)
def _jacobian_batch(Q, cab):
    out = np.empty((Q.shape[0], cab.beta.shape[0], Q.shape[1]))
    for b in range(Q.shape[0]):
        cable_jacobian_ws(Q[b], cab, out[b])
    return out


@njit(cache=True)
def _lengths_speeds_batch(Q, QD, cab):
    """Cable lengths (B, C) and speeds l̇ = (∂l/∂q) q̇ (B, C) of a batch, without the
    (B, C, 2N) Jacobian: per row, each section's term α_k θ_k cos(β_c − Φ_k) from
    cos Φ_k, sin Φ_k (one pair per section) and its rate
    α_k (θ̇_k cos(β_c − Φ_k) + θ_k Φ̇_k sin(β_c − Φ_k)) (curvature: linear in κ, κ̇)."""
    B, n = Q.shape
    N = n // 2
    C = cab.beta.shape[0]
    lengths = np.empty((B, C))
    speeds = np.empty((B, C))
    cph = np.empty(N)
    sph = np.empty(N)
    dph = np.empty(N)
    for b in range(B):
        q = Q[b]
        qd = QD[b]
        if not cab.coords:
            Phi = 0.0
            Phid = 0.0
            for k in range(N):
                Phi += reduce_angle(q[2 * k + 1])
                Phid += qd[2 * k + 1]
                cph[k] = np.cos(Phi)
                sph[k] = np.sin(Phi)
                dph[k] = Phid
        for c in range(C):
            cb = cab.cos_beta[c]
            sb = cab.sin_beta[c]
            acc = 0.0
            rate = 0.0
            for k in range(cab.first[c], cab.sec[c] + 1):
                a = cab.alpha[k]
                if cab.coords:
                    acc += cab.length[k] - a * (q[2 * k] * cb + q[2 * k + 1] * sb)
                    rate -= a * (qd[2 * k] * cb + qd[2 * k + 1] * sb)
                else:
                    # cos(β − Φ), sin(β − Φ)
                    cc = cb * cph[k] + sb * sph[k]
                    ss = sb * cph[k] - cb * sph[k]
                    acc += cab.length[k] - a * q[2 * k] * cc
                    rate -= a * (qd[2 * k] * cc + q[2 * k] * dph[k] * ss)
            lengths[b, c] = acc
            speeds[b, c] = rate
    return lengths, speeds


@njit(cache=True)
def _torque_batch(Q, F, cab):
    out = np.empty_like(Q)
    mu = np.empty((cab.length.shape[0], 2))
    for b in range(Q.shape[0]):
        cable_torque_ws(Q[b], F[b], cab, out[b], mu)
    return out


@njit(cache=True)
def _allocate_batch(Q, TAU, cab, lo, hi, theta_tol):
    B = Q.shape[0]
    C = cab.beta.shape[0]
    F = np.empty((B, C))
    T = np.empty_like(Q)
    flags = np.empty(B, dtype=np.int64)
    work = make_allocate_workspace(cab.length.shape[0], C)
    mu = np.empty((cab.length.shape[0], 2))
    for b in range(B):
        flags[b] = allocate_ws(Q[b], TAU[b], cab, lo, hi, theta_tol, F[b], T[b], work)
        # the force the tensions make, from the cable map itself (allocate_ws returns the
        # request when it is exact): the API's residual measures the tensions
        cable_torque_ws(Q[b], F[b], cab, T[b], mu)
    return F, T, flags


def lengths_batch(Q: np.ndarray, cab: CableArrays) -> np.ndarray:
    """Cable lengths (B, C) m of a (B, 2N) batch."""
    return _lengths_batch(Q, cab)


def jacobian_batch(Q: np.ndarray, cab: CableArrays) -> np.ndarray:
    """∂l/∂q (B, C, 2N) m/rad of a (B, 2N) batch."""
    return _jacobian_batch(Q, cab)


def lengths_speeds_batch(Q: np.ndarray, QD: np.ndarray, cab: CableArrays
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Cable lengths (B, C) m and speeds (B, C) m/s of a (B, 2N) batch of states."""
    return _lengths_speeds_batch(Q, QD, cab)


def torque_batch(Q: np.ndarray, F: np.ndarray, cab: CableArrays) -> np.ndarray:
    """−(∂l/∂q)ᵀ f (B, 2N) N·m of a (B, 2N) batch and tensions (B, C) N."""
    return _torque_batch(Q, np.require(F, np.float64, "CW"), cab)


# --- Python API --------------------------------------------------------------------------

_STATUS = {EXACT: "exact", SATURATED: "saturated"}


def _status_name(flag: int) -> str:
    return "singular" if flag & SINGULAR else _STATUS[flag & SATURATED]


@dataclass(frozen=True)
class Allocation:
    """Result of :func:`allocate`.

    Attributes
    ----------
    tensions : (..., C) array, N — f_min ≤ f ≤ f_max.
    tau : (..., 2N) array, N·m — the generalised force the tensions produce.
    residual : (...,) array, N·m — ‖tau − requested τ‖ (0 up to rounding when exact).
    flags : (...,) int array — bit flags of :func:`allocate_ws` (1 saturated, 2 singular).
    """

    tensions: np.ndarray
    tau: np.ndarray
    residual: np.ndarray
    flags: np.ndarray

    @property
    def status(self):
        """``"exact"``, ``"saturated"`` (f_max reached; see ``tau`` and ``residual``) or
        ``"singular"`` (some θ_k = 0: no tension makes the force conjugate to its Φ_k);
        a string for one configuration, an array of strings for a batch."""
        f = np.asarray(self.flags)
        if f.ndim == 0:
            return _status_name(int(f))
        return np.vectorize(_status_name, otypes=[object])(f).astype(str)


def _bounds(f_min, f_max, C: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.broadcast_to(np.asarray(f_min, dtype=np.float64), (C,)).copy()
    hi = np.broadcast_to(np.asarray(f_max, dtype=np.float64), (C,)).copy()
    if not np.all(np.isfinite(lo)) or np.any(lo < 0):
        raise ValueError(f"f_min = {f_min!r} N is invalid: allowed range is [0, inf)")
    if np.any(np.isnan(hi)) or np.any(hi < lo):
        raise ValueError(f"f_max = {f_max!r} N is invalid: allowed range is [f_min, inf]")
    return lo, hi


def allocate(
    robot,
    q: np.ndarray,
    tau: np.ndarray,
    *,
    f_min: float | np.ndarray = 1.0,
    f_max: float | np.ndarray = np.inf,
    routing: str = "through",
    theta_tol: float = 1e-9,
) -> Allocation:
    """Least-norm cable tensions that produce a generalised force.

    Finds f with −(∂l/∂q)ᵀ f = τ, f_min ≤ f ≤ f_max and ‖f‖ least among those (exact, by
    the decomposition in the module notes; the same kernel :func:`allocate_ws` runs
    inside compiled loops).

    Parameters
    ----------
    robot : ContinuumRobot
    q : (..., 2N) array, rad
    tau : (..., 2N) array, N·m — broadcast against q.
    f_min : float or (C,) array, N — pretension (> 0 keeps the cables taut); default 1 N.
    f_max : float or (C,) array, N — tension limit (default unlimited).
    routing : ``"through"`` (default) or ``"paper"``.
    theta_tol : float, rad — |θ_k| at or below this counts as straight (singular).

    Returns
    -------
    Allocation
        ``.tensions`` (..., C) N, ``.status``, ``.residual`` (...,) N·m, ``.tau``.
    """
    from .kinematics import as_batch

    cab = robot.cable_arrays(routing)
    Q, shape = as_batch(q, robot.n_q)
    full = shape + (robot.n_q,)
    T = np.asarray(tau, dtype=np.float64)
    try:
        T = np.broadcast_to(T, full)
    except ValueError:
        raise ValueError(f"tau has shape {T.shape}: expected {full}") from None
    TAU, _ = as_batch(T, robot.n_q, "tau")
    C = cab.beta.shape[0]
    lo, hi = _bounds(f_min, f_max, C)
    if not (np.isfinite(theta_tol) and theta_tol >= 0):
        raise ValueError(f"theta_tol = {theta_tol!r} is invalid: allowed range is [0, inf)")
    # writable (not the read-only broadcast): one compiled version for every caller
    TAU = np.require(TAU, np.float64, "CW")
    F, Tout, flags = _allocate_batch(Q, TAU, cab, lo, hi, float(theta_tol))
    res = np.linalg.norm(Tout - TAU, axis=-1)
    return Allocation(
        tensions=F.reshape(shape + (C,)),
        tau=Tout.reshape(full),
        residual=res.reshape(shape) if shape else res[0],
        flags=flags.reshape(shape) if shape else flags[0],
    )


def tension_metrics(
    t: np.ndarray,
    tensions: np.ndarray,
    f_min: float | np.ndarray = 0.0,
    f_max: float | np.ndarray = np.inf,
    *,
    rtol: float = 1e-9,
) -> dict:
    """Peak and RMS tension and the time spent at a limit, for a run.

    Parameters
    ----------
    t : (T,) array, s — sample times (increasing).
    tensions : (T, C) array, N — cable tensions at those times.
    f_min, f_max : float or (C,) array, N — the bounds the allocation used.
    rtol : float — a tension within ``rtol·max(1, |limit|)`` of a limit counts as at it.

    Returns
    -------
    dict
        ``peak_N`` and ``rms_N`` (over all cables and the run), ``peak_per_cable_N`` and
        ``rms_per_cable_N`` (lists, C), ``time_at_max_s`` / ``time_at_min_s`` (time during
        which at least one cable is at f_max / f_min, left Riemann sum over the
        samples), ``fraction_at_max`` (of the run's duration).
    """
    t = np.asarray(t, dtype=np.float64)
    f = np.asarray(tensions, dtype=np.float64)
    if t.ndim != 1 or f.ndim != 2 or f.shape[0] != t.shape[0]:
        raise ValueError(f"tensions has shape {f.shape}: expected (T, C) with T = {t.shape}")
    if t.shape[0] >= 2 and np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    C = f.shape[1]
    lo, hi = _bounds(f_min, f_max, C)
    fin = np.isfinite(hi)
    edge = np.where(fin, hi - rtol * np.maximum(1.0, np.abs(np.where(fin, hi, 0.0))), np.inf)
    at_max = np.any(fin & (f >= edge), axis=1)
    at_min = np.any(f <= lo + rtol * np.maximum(1.0, np.abs(lo)), axis=1)
    dt = np.diff(t)
    dur = float(t[-1] - t[0]) if t.shape[0] >= 2 else 0.0
    t_max = float(np.sum(dt * at_max[:-1]))
    return {
        "peak_N": float(np.max(f)),
        "rms_N": float(np.sqrt(np.mean(f**2))),
        "peak_per_cable_N": np.max(f, axis=0).tolist(),
        "rms_per_cable_N": np.sqrt(np.mean(f**2, axis=0)).tolist(),
        "time_at_max_s": t_max,
        "time_at_min_s": float(np.sum(dt * at_min[:-1])),
        "fraction_at_max": t_max / dur if dur > 0 else float(at_max[0]),
    }


# --- actuation modes of the closed loop ------------------------------------------------

#: actuation modes of :func:`hrcr.simulate.simulate`
MODES = ("torque", "tension")


@dataclass(frozen=True)
class Actuation:
    """How the controller's τ reaches the plant.

    ``mode="torque"`` (the paper): the plant receives τ (after the torque limits).
    ``mode="tension"``: τ is allocated to cable tensions (:func:`allocate_ws`: least-norm,
    ``f_min`` ≤ f ≤ ``f_max``), and the plant receives the generalised force of those
    tensions, −(∂l/∂q)ᵀ f, at its true configuration — so saturation and the map's
    singularity at θ = 0 act on the plant. With a sampled sensor the tensions are held
    over the control period.

    Parameters
    ----------
    mode : {"torque", "tension"}
    f_min, f_max : float, N — tension bounds (pretension f_min > 0 keeps cables taut)
    routing : {"through", "paper"} — see :mod:`hrcr.actuation`
    theta_tol : float, rad — |θ_k| below this counts as straight (singular)
    """

    mode: str = "torque"
    f_min: float = 1.0
    f_max: float = math.inf
    routing: str = "through"
    theta_tol: float = 1e-9

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"Actuation.mode = {self.mode!r} is invalid: allowed are "
                             f"{', '.join(MODES)}")
        if self.routing not in ROUTINGS:
            raise ValueError(f"Actuation.routing = {self.routing!r} is invalid: allowed are "
                             f"{', '.join(ROUTINGS)}")
        for name in ("f_min", "f_max", "theta_tol"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and not isinstance(v, bool) and v >= 0
                    and not math.isnan(v)) or (name != "f_max" and math.isinf(v)):
                raise ValueError(f"Actuation.{name} = {v!r} is invalid: allowed range is "
                                 f"[0, {'inf]' if name == 'f_max' else 'inf)'}")
        if self.f_max < self.f_min:
            raise ValueError(f"Actuation.f_max = {self.f_max} is invalid: allowed range is "
                             f"[f_min = {self.f_min}, inf]")

    @property
    def tension(self) -> bool:
        return self.mode == "tension"

    def pack(self, robot, proj: np.ndarray | None = None) -> ActuationArrays:
        """The compiled loop's form. ``robot`` is the one whose coordinates the controller
        commands (the plant, or with ``proj`` the controller's model, whose τ reaches the
        plant as ``proj``ᵀτ: :func:`hrcr.fidelity.measurement_map`)."""
        cab = robot.cable_arrays(self.routing)
        C = cab.beta.shape[0]
        P = np.zeros((0, 0)) if proj is None else np.ascontiguousarray(proj, dtype=np.float64)
        return ActuationArrays(np.int64(1 if self.tension else 0), cab, np.full(C, self.f_min),
                               np.full(C, self.f_max), float(self.theta_tol),
                               np.int64(1 if math.isinf(self.f_max) else 0), P)

    def describe(self) -> dict:
        if not self.tension:
            return {"mode": "torque"}
        return {"mode": "tension", "f_min_N": self.f_min, "f_max_N": self.f_max,
                "routing": self.routing}


class ActuationArrays(NamedTuple):
    """An :class:`Actuation` for the compiled loop."""

    tension: np.int64  # 0: torque mode, 1: tension mode
    cab: CableArrays
    f_min: np.ndarray  # (C,) N
    f_max: np.ndarray  # (C,) N
    theta_tol: float
    #: 1 when no cable has an upper limit (f_max = inf): wherever the map is regular the
    #: allocation is then exact, its tensions make exactly the requested τ
    unlimited: np.int64
    #: (n_c, n_p) the controller's coordinates of the plant's (a plant with more arcs,
    #: :func:`hrcr.fidelity.measurement_map`); (0, 0): the same coordinates
    proj: np.ndarray
