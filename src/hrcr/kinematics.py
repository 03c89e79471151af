"""PCC kinematics for N sections: transforms, points, Jacobians, cable lengths and IK.

Convention (paper eq. 3–4, see ERRATA): the transform of section i from its base frame
to its tip is ``T_i = Rz(φ_i)·[Ry(θ_i), p_i]`` with no trailing ``Rz(−φ_i)``, so the
next section's φ is measured from the twisted x axis; q = [θ1, φ1, …, θN, φN] (rad).

Curvature coordinates (``coordinates="curvature"``, ``coords = 1`` in the compiled
functions): q = [κ1, …, κN], κ_i = θ_i(cos Φ_i, sin Φ_i) rad with Φ_i = Σ_{k≤i} φ_k, the
section transforms of the untwisted (Webster–Jones) chain, Rz(Φ_i)Ry(θ_i)Rz(−Φ_i). Both
chains give the same backbone points (ERRATA); their frames differ by a twist Rz(Φ_i)
about the tangent. :func:`to_curvature` and :func:`from_curvature` convert.

The per-section kernels (point, frame, cable) are derived symbolically in
:mod:`hrcr.dynamics.derive` into :mod:`hrcr._kernels`; this module composes them
numerically along the chain.
For every point the composition gives the world position x, its Jacobian J = ∂x/∂q and
J̇ = dJ/dt along q̇, from which the dynamics assembles M = Σ m JᵀJ and C = Σ m JᵀJ̇.

All public functions take one configuration ``(2N,)`` or a batch ``(..., 2N)``.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from ._kernels import (
    FR_DW,
    FR_R,
    FR_SIZE,
    FR_W,
    PT_DDP,
    PT_DP,
    PT_P,
    PT_SIZE,
    section_frame,
    section_frame_k,
    section_point,
    section_point_k,
)
from ._linalg import cho_solve_ws

__all__ = [
    "COORDINATES",
    "angles_jacobian",
    "backbone_points",
    "curvature_jacobian",
    "damped_pinv_solve",
    "from_curvature",
    "inverse_kinematics",
    "point_jacobians",
    "section_tips",
    "to_curvature",
]

#: coordinate systems, by name, and their code in the compiled functions
COORDINATES = {"angles": 0, "curvature": 1}
TWO_PI = 2.0 * math.pi


def coordinates_code(coordinates: str) -> int:
    """The compiled functions' code of a coordinate system name (ValueError if unknown)."""
    if coordinates not in COORDINATES:
        raise ValueError(f"coordinates = {coordinates!r} is invalid: allowed are "
                         f"{', '.join(map(repr, COORDINATES))}")
    return COORDINATES[coordinates]


# --- numba core ------------------------------------------------------------------------


@njit(cache=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def reduce_angle(x):
    """x mod 2π by fmod: exact, x itself when |x| < 2π (returned without the call),
    finite for any finite x."""
    return x if -TWO_PI < x < TWO_PI else np.fmod(x, TWO_PI)


@njit(cache=True)
def section_coords(q, k, coords):
    """The two coordinates of section k as the kernels take them: (θ, φ mod 2π) for
    angles (φ reduced exactly with fmod, so a huge φ stays finite), κ for curvature."""
    if coords == 1:
        return q[2 * k], q[2 * k + 1]
    return q[2 * k], reduce_angle(q[2 * k + 1])


@njit(cache=True)
def point_kernel(coords, a, b, s, l, out):
    """:func:`section_point` (angles) or :func:`section_point_k` (curvature)."""
    if coords == 1:
        section_point_k(a, b, s, l, out)
    else:
        section_point(a, b, s, l, out)


@njit(cache=True)
def frame_kernel(coords, a, b, out):
    """:func:`section_frame` (angles) or :func:`section_frame_k` (curvature)."""
    if coords == 1:
        section_frame_k(a, b, out)
    else:
        section_frame(a, b, out)


@njit(cache=True)
def chain(q, qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, coords=0):
    """Frames along the chain and the twists of every coordinate.

    For section k (0-based): ``Rp[k], Pp[k]`` rotation and origin of its base frame,
    ``Om[k], Vp[k]`` angular velocity and origin velocity of that frame (index N: the
    tip frame); ``u[k, :, j] = ∂P_k/∂q_kj`` (tip-origin velocity of section k per unit
    q̇_kj), ``w[k, :, j]`` the angular velocity per unit q̇_kj, ``ud, wd`` their time
    derivatives. All in frame 0. ``coords``: 0 angles (twisted frames), 1 curvature
    (untwisted frames).
    """
    N = L.shape[0]
    pt = np.empty(PT_SIZE)
    fr = np.empty(FR_SIZE)
    tmp = np.empty(3)
    tmp2 = np.empty(3)
    for a in range(3):
        Pp[0, a] = 0.0
        Om[0, a] = 0.0
        Vp[0, a] = 0.0
        for b in range(3):
            Rp[0, a, b] = 1.0 if a == b else 0.0
    for k in range(N):
        th, ph = section_coords(q, k, coords)
        thd = qd[2 * k]
        phd = qd[2 * k + 1]
        point_kernel(coords, th, ph, L[k], L[k], pt)
        frame_kernel(coords, th, ph, fr)
        Rk = Rp[k]
        # u, w and their local rates
        for j in range(2):
            for a in range(3):
                su = 0.0
                sw = 0.0
                sud = 0.0
                swd = 0.0
                for b in range(3):
                    su += Rk[a, b] * pt[PT_DP + 2 * b + j]
                    sw += Rk[a, b] * fr[FR_W + 2 * b + j]
                    sud += Rk[a, b] * (pt[PT_DDP + 4 * b + 2 * j] * thd
                                       + pt[PT_DDP + 1 + 4 * b + 2 * j] * phd)
                    swd += Rk[a, b] * (fr[FR_DW + 4 * b + 2 * j] * thd
                                       + fr[FR_DW + 1 + 4 * b + 2 * j] * phd)
                u[k, a, j] = su
                w[k, a, j] = sw
                ud[k, a, j] = sud
                wd[k, a, j] = swd
            for a in range(3):
                tmp[a] = u[k, a, j]
            _cross(Om[k], tmp, tmp2)
            for a in range(3):
                ud[k, a, j] += tmp2[a]
                tmp[a] = w[k, a, j]
            _cross(Om[k], tmp, tmp2)
            for a in range(3):
                wd[k, a, j] += tmp2[a]
        # next frame
        for a in range(3):
            rp = 0.0
            for b in range(3):
                rp += Rk[a, b] * pt[PT_P + b]
            tmp[a] = rp
        _cross(Om[k], tmp, tmp2)
        for a in range(3):
            Pp[k + 1, a] = Pp[k, a] + tmp[a]
            Vp[k + 1, a] = Vp[k, a] + tmp2[a] + u[k, a, 0] * thd + u[k, a, 1] * phd
            Om[k + 1, a] = Om[k, a] + w[k, a, 0] * thd + w[k, a, 1] * phd
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    acc += Rk[a, c] * fr[FR_R + 3 * c + b]
                Rp[k + 1, a, b] = acc


@njit(cache=True)
def point(qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, q, i, s, x, J, Jd, scratch, coords=0):
    """World position x (3), Jacobian J (3, 2N) and J̇ (3, 2N) of the point at arc
    length s of section i (0-based), given the chain of :func:`chain` (same ``coords``).

    ``scratch`` is a work array of at least PT_SIZE floats. Written without array views
    (they cost reference counting on this hot path).
    """
    n = J.shape[1]
    th, ph = section_coords(q, i, coords)
    thd = qd[2 * i]
    phd = qd[2 * i + 1]
    point_kernel(coords, th, ph, s, L[i], scratch)
    for a in range(3):
        acc = Pp[i, a]
        for b in range(3):
            acc += Rp[i, a, b] * scratch[PT_P + b]
        x[a] = acc
    ncol = 2 * (i + 1)
    for c in range(ncol, n):
        for a in range(3):
            J[a, c] = 0.0
            Jd[a, c] = 0.0
    ox = Om[i, 0]
    oy = Om[i, 1]
    oz = Om[i, 2]
    # own section columns: c_j = R dp_j, ċ_j = Ω × c_j + R Σ_l ddp_jl q̇_l
    for j in range(2):
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        d0 = 0.0
        d1 = 0.0
        d2 = 0.0
        for b in range(3):
            dpb = scratch[PT_DP + 2 * b + j]
            ddb = (scratch[PT_DDP + 4 * b + 2 * j] * thd
                   + scratch[PT_DDP + 4 * b + 2 * j + 1] * phd)
            c0 += Rp[i, 0, b] * dpb
            c1 += Rp[i, 1, b] * dpb
            c2 += Rp[i, 2, b] * dpb
            d0 += Rp[i, 0, b] * ddb
            d1 += Rp[i, 1, b] * ddb
            d2 += Rp[i, 2, b] * ddb
        col = 2 * i + j
        J[0, col] = c0
        J[1, col] = c1
        J[2, col] = c2
        Jd[0, col] = d0 + oy * c2 - oz * c1
        Jd[1, col] = d1 + oz * c0 - ox * c2
        Jd[2, col] = d2 + ox * c1 - oy * c0
    # upstream sections: rigid motion of frame k, col = u + w × (x − P_k)
    for k in range(i):
        r0 = x[0] - Pp[k + 1, 0]
        r1 = x[1] - Pp[k + 1, 1]
        r2 = x[2] - Pp[k + 1, 2]
        for j in range(2):
            col = 2 * k + j
            wx = w[k, 0, j]
            wy = w[k, 1, j]
            wz = w[k, 2, j]
            J[0, col] = u[k, 0, j] + wy * r2 - wz * r1
            J[1, col] = u[k, 1, j] + wz * r0 - wx * r2
            J[2, col] = u[k, 2, j] + wx * r1 - wy * r0
    xd0 = 0.0
    xd1 = 0.0
    xd2 = 0.0
    for c in range(ncol):
        xd0 += J[0, c] * qd[c]
        xd1 += J[1, c] * qd[c]
        xd2 += J[2, c] * qd[c]
    for k in range(i):
        r0 = x[0] - Pp[k + 1, 0]
        r1 = x[1] - Pp[k + 1, 1]
        r2 = x[2] - Pp[k + 1, 2]
        v0 = xd0 - Vp[k + 1, 0]
        v1 = xd1 - Vp[k + 1, 1]
        v2 = xd2 - Vp[k + 1, 2]
        for j in range(2):
            col = 2 * k + j
            wx = w[k, 0, j]
            wy = w[k, 1, j]
            wz = w[k, 2, j]
            ax = wd[k, 0, j]
            ay = wd[k, 1, j]
            az = wd[k, 2, j]
            Jd[0, col] = ud[k, 0, j] + ay * r2 - az * r1 + wy * v2 - wz * v1
            Jd[1, col] = ud[k, 1, j] + az * r0 - ax * r2 + wz * v0 - wx * v2
            Jd[2, col] = ud[k, 2, j] + ax * r1 - ay * r0 + wx * v1 - wy * v0


@njit(cache=True)
def chain_buffers(N):
    """Allocate the arrays filled by :func:`chain` for N sections."""
    Rp = np.empty((N + 1, 3, 3))
    Pp = np.empty((N + 1, 3))
    Om = np.empty((N + 1, 3))
    Vp = np.empty((N + 1, 3))
    u = np.empty((N, 3, 2))
    w = np.empty((N, 3, 2))
    ud = np.empty((N, 3, 2))
    wd = np.empty((N, 3, 2))
    return Rp, Pp, Om, Vp, u, w, ud, wd


@njit(cache=True)
def frame_point(L, Rp, Om, w, wd, q, qd, i, s, R, Jw, Jwd, scratch, coords=0):
    """Rotation R (3, 3), angular-velocity Jacobian Jw (3, 2N) and J̇w (3, 2N) of the
    backbone frame at arc length s of section i, given the chain of :func:`chain`.

    The frame at s is the section's kernel frame at (θ s/l, φ) for angles or κ s/l for
    curvature, so its own columns carry a factor s/l per differentiation in θ (angles)
    or in κ (curvature). ``scratch``: at least FR_SIZE floats.
    """
    n = Jw.shape[1]
    th, ph = section_coords(q, i, coords)
    sl = s / L[i]
    if coords == 1:
        section_frame_k(th * sl, ph * sl, scratch)
        f0 = sl
        f1 = sl
    else:
        section_frame(th * sl, ph, scratch)
        f0 = sl
        f1 = 1.0
    thd = qd[2 * i]
    phd = qd[2 * i + 1]
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for c in range(3):
                acc += Rp[i, a, c] * scratch[FR_R + 3 * c + b]
            R[a, b] = acc
    for c in range(2 * (i + 1), n):
        for a in range(3):
            Jw[a, c] = 0.0
            Jwd[a, c] = 0.0
    for k in range(i):
        for j in range(2):
            for a in range(3):
                Jw[a, 2 * k + j] = w[k, a, j]
                Jwd[a, 2 * k + j] = wd[k, a, j]
    ox = Om[i, 0]
    oy = Om[i, 1]
    oz = Om[i, 2]
    fac = (f0, f1)
    for j in range(2):
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        d0 = 0.0
        d1 = 0.0
        d2 = 0.0
        for b in range(3):
            wb = scratch[FR_W + 2 * b + j] * fac[j]
            db = fac[j] * (scratch[FR_DW + 4 * b + 2 * j] * f0 * thd
                           + scratch[FR_DW + 4 * b + 2 * j + 1] * f1 * phd)
            c0 += Rp[i, 0, b] * wb
            c1 += Rp[i, 1, b] * wb
            c2 += Rp[i, 2, b] * wb
            d0 += Rp[i, 0, b] * db
            d1 += Rp[i, 1, b] * db
            d2 += Rp[i, 2, b] * db
        col = 2 * i + j
        Jw[0, col] = c0
        Jw[1, col] = c1
        Jw[2, col] = c2
        Jwd[0, col] = d0 + oy * c2 - oz * c1
        Jwd[1, col] = d1 + oz * c0 - ox * c2
        Jwd[2, col] = d2 + ox * c1 - oy * c0


@njit(cache=True)
def _points_batch(Q, QD, L, sec, s, want_jac, coords):
    """Positions (B, P, 3), Jacobians (B, P, 3, n) and J̇q̇ (B, P, 3) of P points."""
    B = Q.shape[0]
    n = Q.shape[1]
    N = n // 2
    P = sec.shape[0]
    X = np.empty((B, P, 3))
    nj = B if want_jac else 0
    JJ = np.empty((nj, P, 3, n))
    JDQ = np.empty((nj, P, 3))
    J = np.empty((3, n))
    Jd = np.empty((3, n))
    x = np.empty(3)
    scratch = np.empty(PT_SIZE)
    Rp, Pp, Om, Vp, u, w, ud, wd = chain_buffers(N)
    for b in range(B):
        chain(Q[b], QD[b], L, Rp, Pp, Om, Vp, u, w, ud, wd, coords)
        for m in range(P):
            point(QD[b], L, Rp, Pp, Om, Vp, u, w, ud, wd, Q[b], sec[m], s[m], x, J, Jd, scratch,
                  coords)
            for a in range(3):
                X[b, m, a] = x[a]
            if want_jac:
                for a in range(3):
                    acc = 0.0
                    for c in range(n):
                        JJ[b, m, a, c] = J[a, c]
                        acc += Jd[a, c] * QD[b, c]
                    JDQ[b, m, a] = acc
    return X, JJ, JDQ


@njit(cache=True)
def _tips_batch(Q, L, coords):
    """Section tips (B, N, 3) of a batch: the frames composed along the chain, positions
    only — the arithmetic of :func:`chain` and :func:`point`, without velocity terms, so
    the same numbers bit for bit."""
    B = Q.shape[0]
    N = L.shape[0]
    X = np.empty((B, N, 3))
    pt = np.empty(PT_SIZE)
    fr = np.empty(FR_SIZE)
    R = np.empty((3, 3))
    Rn = np.empty((3, 3))
    for b in range(B):
        P0 = 0.0
        P1 = 0.0
        P2 = 0.0
        for a in range(3):
            for c in range(3):
                R[a, c] = 1.0 if a == c else 0.0
        for k in range(N):
            th, ph = section_coords(Q[b], k, coords)
            point_kernel(coords, th, ph, L[k], L[k], pt)
            frame_kernel(coords, th, ph, fr)
            r0 = 0.0
            r1 = 0.0
            r2 = 0.0
            for c in range(3):
                r0 += R[0, c] * pt[PT_P + c]
                r1 += R[1, c] * pt[PT_P + c]
                r2 += R[2, c] * pt[PT_P + c]
            # the tip as point() sums it, the next origin as chain() does
            X[b, k, 0] = P0 + R[0, 0] * pt[PT_P] + R[0, 1] * pt[PT_P + 1] + R[0, 2] * pt[PT_P + 2]
            X[b, k, 1] = P1 + R[1, 0] * pt[PT_P] + R[1, 1] * pt[PT_P + 1] + R[1, 2] * pt[PT_P + 2]
            X[b, k, 2] = P2 + R[2, 0] * pt[PT_P] + R[2, 1] * pt[PT_P + 1] + R[2, 2] * pt[PT_P + 2]
            P0 += r0
            P1 += r1
            P2 += r2
            for a in range(3):
                for c in range(3):
                    acc = 0.0
                    for d in range(3):
                        acc += R[a, d] * fr[FR_R + 3 * d + c]
                    Rn[a, c] = acc
            for a in range(3):
                for c in range(3):
                    R[a, c] = Rn[a, c]
    return X


@njit(cache=True)
def _frames_batch(Q, L, sec, s, coords):
    """Rotations (B, P, 3, 3) of the backbone frames at arc lengths s of sections sec."""
    B = Q.shape[0]
    n = Q.shape[1]
    N = n // 2
    P = sec.shape[0]
    out = np.empty((B, P, 3, 3))
    fr = np.empty(FR_SIZE)
    Rp, Pp, Om, Vp, u, w, ud, wd = chain_buffers(N)
    zero = np.zeros(n)
    R = np.empty((3, 3))
    Jw = np.empty((3, n))
    Jwd = np.empty((3, n))
    for b in range(B):
        chain(Q[b], zero, L, Rp, Pp, Om, Vp, u, w, ud, wd, coords)
        for m in range(P):
            frame_point(L, Rp, Om, w, wd, Q[b], zero, sec[m], s[m], R, Jw, Jwd, fr, coords)
            for a in range(3):
                for c in range(3):
                    out[b, m, a, c] = R[a, c]
    return out


# --- Python API ------------------------------------------------------------------------


#: the largest change of any coordinate in one Newton iteration of the tip IK (rad)
IK_MAX_STEP = 0.5


@njit(cache=True)
def _tip_newton(p, q, L, planar, tol, max_iter, damping, coords, buf):
    """Newton iterations on the end tip, in place on q (planar: θ columns only); returns
    the remaining tip error (m). The step is the damped least-squares one: with three or
    more active columns Jᵀ(JJᵀ + λ²I)⁻¹r (the minimum-norm step; 3×3 Cholesky); with fewer
    (one section: J is 3×2, JJᵀ singular) or where JJᵀ + λ²I is not positive definite
    to rounding (a singular configuration), (JᵀJ + μI)⁻¹Jᵀr over the active columns,
    μ = max(λ², 1e-12 × the largest diagonal of JᵀJ); a step that would move some
    coordinate by more than :data:`IK_MAX_STEP` is shortened to it. ``buf``: the arrays
    of :func:`chain_buffers`, then x, J, Jd, scratch, the 3×3 matrix and its factor, the
    k×k ones over the k active columns and a k vector."""
    Rp, Pp, Om, Vp, u, w, ud, wd, x, J, Jd, scratch, A, L3, B, Lk, g = buf
    n = q.shape[0]
    N = n // 2
    qd = np.zeros(n)
    limit = 8.0 * np.pi  # beyond it a Newton step has run away (unreachable target)
    r = np.empty(3)
    step = Jd[0]  # the step (Jd is not needed here)
    k = N if planar else n  # active columns: θ_i (planar) or all
    for _ in range(max_iter):
        chain(q, qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, coords)
        point(qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, q, N - 1, L[N - 1], x, J, Jd, scratch, coords)
        for a in range(3):
            r[a] = p[a] - x[a]
        err = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
        if err < tol:
            return err
        if planar:
            for c in range(1, n, 2):
                for a in range(3):
                    J[a, c] = 0.0
        ok = False
        if k >= 3:
            # (J Jᵀ + λ² I) y = r, then the step Jᵀy
            for a in range(3):
                for b in range(3):
                    acc = damping * damping if a == b else 0.0
                    for c in range(n):
                        acc += J[a, c] * J[b, c]
                    A[a, b] = acc
            # (a failed factorisation returns before it touches r)
            ok = cho_solve_ws(A, r, L3)
            if ok:
                for c in range(n):
                    step[c] = J[0, c] * r[0] + J[1, c] * r[1] + J[2, c] * r[2]
        if not ok:
            # (Jₐᵀ Jₐ + μ I) Δ = Jₐᵀ r over the active columns
            stride = 2 if planar else 1
            big = 0.0
            for i in range(k):
                ci = i * stride
                for j in range(k):
                    cj = j * stride
                    B[i, j] = J[0, ci] * J[0, cj] + J[1, ci] * J[1, cj] + J[2, ci] * J[2, cj]
                big = max(big, B[i, i])
                g[i] = J[0, ci] * r[0] + J[1, ci] * r[1] + J[2, ci] * r[2]
            mu = max(damping * damping, 1e-12 * big)
            for i in range(k):
                B[i, i] += mu
            if not cho_solve_ws(B, g, Lk):
                break
            for c in range(n):
                step[c] = 0.0
            for i in range(k):
                step[i * stride] = g[i]
        finite = True
        longest = 0.0
        for c in range(n):
            finite = finite and math.isfinite(step[c])
            longest = max(longest, abs(step[c]))
        if not finite:
            break
        # a trust region: no coordinate moves more than MAX_STEP rad in one iteration
        # (far from the solution a full Newton step of a redundant arm can run away)
        scale = 1.0 if longest <= IK_MAX_STEP else IK_MAX_STEP / longest
        big = 0.0
        for c in range(n):
            q[c] += step[c] * scale
            big = max(big, abs(q[c]))
        if big > limit:
            break
    chain(q, qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, coords)
    point(qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, q, N - 1, L[N - 1], x, J, Jd, scratch, coords)
    return math.sqrt((p[0] - x[0]) ** 2 + (p[1] - x[1]) ** 2 + (p[2] - x[2]) ** 2)


@njit(cache=True)
def tip_ik_path(P, q0, L, planar, tol, max_first, max_next, accept, damping, coords):
    """Tip IK along the points P (K, 3) m, each from the previous solution (the first from
    q0): the configurations (K, 2N) rad, the errors (K,) m and the index of the first
    point whose error is not below ``accept`` (K when none)."""
    K = P.shape[0]
    n = q0.shape[0]
    N = n // 2
    Rp, Pp, Om, Vp, u, w, ud, wd = chain_buffers(N)
    na = N if planar else n  # the IK's active columns
    buf = (Rp, Pp, Om, Vp, u, w, ud, wd, np.empty(3), np.empty((3, n)), np.empty((3, n)),
           np.empty(PT_SIZE), np.empty((3, 3)), np.empty((3, 3)), np.empty((na, na)),
           np.empty((na, na)), np.empty(na))
    Q = np.empty((K, n))
    E = np.empty(K)
    q = q0.copy()
    for k in range(K):
        if not np.all(np.isfinite(q)):
            E[k] = np.inf
            return Q, E, k
        E[k] = _tip_newton(P[k], q, L, planar, tol, max_first if k == 0 else max_next,
                           damping, coords, buf)
        Q[k] = q
        if not E[k] < accept:
            return Q, E, k
    return Q, E, K


def as_batch(q: np.ndarray, n: int, name: str = "q") -> tuple[np.ndarray, tuple[int, ...]]:
    """Validate a ``(..., n)`` float array; return it as ``(B, n)`` and the batch shape."""
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise ValueError(f"{name} has shape {arr.shape}: expected (..., {n})")
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name} contains a non-finite value at index "
                         f"{tuple(int(i) for i in bad)}")
    shape = arr.shape[:-1]
    flat = arr.reshape(-1, n)
    return (flat if flat.flags.c_contiguous else np.ascontiguousarray(flat)), shape


def point_jacobians(
    q: np.ndarray,
    lengths: np.ndarray,
    sections: np.ndarray,
    arc: np.ndarray,
    qd: np.ndarray | None = None,
    *,
    jacobian: bool = True,
    coordinates: str = "angles",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, Jacobians and J̇q̇ of backbone points.

    Parameters
    ----------
    q : (..., 2N) array, rad
    lengths : (N,) array, m — section lengths.
    sections : (P,) int array — section index (0-based) of each point.
    arc : (P,) array, m — arc length of each point within its section.
    qd : (..., 2N) array, rad/s, optional (zero if omitted).
    jacobian : bool — also return J and J̇q̇ (otherwise empty arrays).
    coordinates : "angles" (q = [θ1, φ1, …]) or "curvature" (q = [κ1, …], rad).

    Returns
    -------
    x : (..., P, 3) array, m
    J : (..., P, 3, 2N) array, m/rad
    Jdqd : (..., P, 3) array, m/s² — J̇q̇, the acceleration at q̈ = 0 (eq. 13).
    """
    L = np.ascontiguousarray(lengths, dtype=np.float64)
    n = 2 * L.shape[0]
    Q, shape = as_batch(q, n)
    QD = np.zeros_like(Q) if qd is None else as_batch(np.broadcast_to(qd, shape + (n,)), n, "qd")[0]
    sec = np.ascontiguousarray(sections, dtype=np.int64)
    s = np.ascontiguousarray(arc, dtype=np.float64)
    X, JJ, JDQ = _points_batch(Q, QD, L, sec, s, jacobian, coordinates_code(coordinates))
    P = sec.shape[0]
    X = X.reshape(shape + (P, 3))
    if jacobian:
        JJ = JJ.reshape(shape + (P, 3, n))
        JDQ = JDQ.reshape(shape + (P, 3))
    return X, JJ, JDQ


def section_tips(q: np.ndarray, lengths: np.ndarray, coordinates: str = "angles") -> np.ndarray:
    """Tip positions O_i of every section in frame 0, (..., N, 3) m (eq. 5–6)."""
    L = np.ascontiguousarray(lengths, dtype=np.float64)
    Q, shape = as_batch(q, 2 * L.shape[0])
    return _tips_batch(Q, L, coordinates_code(coordinates)).reshape(shape + (L.shape[0], 3))


def backbone_points(q: np.ndarray, lengths: np.ndarray, n: int = 50,
                    coordinates: str = "angles") -> np.ndarray:
    """Points along the backbone, base to tip, (..., N·n + 1, 3) m; joints appear once."""
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"n = {n!r} is invalid: allowed range is integers >= 1")
    L = np.asarray(lengths, dtype=np.float64)
    N = L.shape[0]
    sec = np.concatenate([[0], np.repeat(np.arange(N), n)])
    frac = np.tile(np.arange(1, n + 1) / n, N)
    arc = np.concatenate([[0.0], frac * L[sec[1:]]])
    x, _, _ = point_jacobians(q, L, sec, arc, jacobian=False, coordinates=coordinates)
    return x


def backbone_frames(q: np.ndarray, lengths: np.ndarray, sections: np.ndarray, arc: np.ndarray,
                    coordinates: str = "angles"):
    """Rotation matrices of the backbone frames at given points, (..., P, 3, 3): the
    paper's twisted frames for angles, the untwisted ones for curvature (they differ by
    Rz(Φ_i) about the tangent)."""
    L = np.ascontiguousarray(lengths, dtype=np.float64)
    Q, shape = as_batch(q, 2 * L.shape[0])
    out = _frames_batch(
        Q, L, np.ascontiguousarray(sections, np.int64), np.ascontiguousarray(arc, np.float64),
        coordinates_code(coordinates),
    )
    return out.reshape(shape + out.shape[1:])


def _rot_zy(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Rz(φ)·Ry(θ), (..., 3, 3)."""
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
    z = np.zeros_like(theta)
    return np.stack(
        [
            np.stack([cp * ct, -sp, cp * st], -1),
            np.stack([sp * ct, cp, sp * st], -1),
            np.stack([-st, z, ct], -1),
        ],
        -2,
    )


def inverse_kinematics(tips: np.ndarray, lengths: np.ndarray | None = None) -> np.ndarray:
    """Geometric inverse kinematics from the section tips (eq. 7–9), any N.

    Parameters
    ----------
    tips : (..., N, 3) array, m — section tip positions O_i in frame 0.
    lengths : (N,) array, m, optional — section lengths; near θ = 2π, where the tip
        returns to the section's base and its direction is lost to rounding, θ is then
        taken from the chord |O_i − O_{i−1}| = l·sin(θ/2)/(θ/2) instead.

    Returns
    -------
    q : (..., 2N) array, rad — θ_i ∈ [0, 2π), φ_i ∈ (−π, π].

    Notes
    -----
    Each tip is expressed in the previous tip frame, ``R_{i−1}ᵀ(O_i − O_{i−1})``; then
    ``φ = atan2(y, x)``, ``β = atan2(√(x²+y²), z)`` and ``θ = 2β`` (which covers the three
    cases of eq. 9). At θ = 0, φ is undefined (returned as atan2 of the residual) and only
    its sum with the next φ matters. Section lengths are not needed: a PCC tip determines
    θ and φ. Tips that no PCC section of the given geometry can reach are not detected
    here (see :meth:`ContinuumRobot.inverse_kinematics`).
    """
    O = np.asarray(tips, dtype=np.float64)
    if O.ndim < 2 or O.shape[-1] != 3:
        raise ValueError(f"tips has shape {O.shape}: expected (..., N, 3)")
    if not np.all(np.isfinite(O)):
        raise ValueError("tips contains non-finite values")
    N = O.shape[-2]
    shape = O.shape[:-2]
    R = np.broadcast_to(np.eye(3), shape + (3, 3))
    prev = np.zeros(shape + (3,))
    q = np.empty(shape + (2 * N,))
    for i in range(N):
        loc = np.einsum("...ba,...b->...a", R, O[..., i, :] - prev)
        phi = np.arctan2(loc[..., 1], loc[..., 0])
        beta = np.arctan2(np.hypot(loc[..., 0], loc[..., 1]), loc[..., 2])
        if lengths is not None:  # chord ratio r = sin β/β ≈ δ/(π − δ) for β = π − δ
            r = np.linalg.norm(loc, axis=-1) / float(lengths[i])
            beta = np.where((r < 1e-5) & (beta > 0.5 * np.pi), np.pi * (1 - r / (1 + r)), beta)
        theta = 2.0 * beta
        # β = π (θ = 2π) only when the tip lies on the base's −z axis or, within rounding,
        # at the base: that is θ just below 2π (θ = 0 puts the tip a full length away)
        theta = np.where(theta >= 2 * np.pi, np.nextafter(2 * np.pi, 0.0), theta)
        phi = np.where(phi <= -np.pi, phi + 2 * np.pi, phi)
        q[..., 2 * i] = theta
        q[..., 2 * i + 1] = phi
        R = R @ _rot_zy(theta, phi)
        prev = O[..., i, :]
    return q


def damped_pinv_solve(J: np.ndarray, v: np.ndarray, damping: float = 1e-6) -> np.ndarray:
    """Damped least-squares inverse (eq. 12): ``Jᵀ (J Jᵀ + λ² I)⁻¹ v`` by a linear solve.

    Parameters
    ----------
    J : (..., m, n) array
    v : (..., m) array
    damping : float — λ ≥ 0 (same units as J); λ = 0 gives the Moore–Penrose solution
        for full-row-rank J.

    Returns
    -------
    (..., n) array
    """
    if not (np.isfinite(damping) and damping >= 0):
        raise ValueError(f"damping = {damping!r} is invalid: allowed range is [0, inf)")
    J = np.asarray(J, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    m = J.shape[-2]
    A = J @ np.swapaxes(J, -1, -2) + damping**2 * np.eye(m)
    y = np.linalg.solve(A, v[..., None])[..., 0]
    return np.einsum("...mn,...m->...n", J, y)


# --- the two coordinate systems --------------------------------------------------------


def to_curvature(q: np.ndarray) -> np.ndarray:
    """Angles → curvature coordinates, exact: κ_i = θ_i(cos Φ_i, sin Φ_i), Φ_i = Σ_{k≤i} φ_k.

    Parameters
    ----------
    q : (..., 2N) array, rad — [θ1, φ1, …, θN, φN].

    Returns
    -------
    (..., 2N) array, rad — [κ1x, κ1y, …, κNx, κNy].
    """
    Q = np.asarray(q, dtype=np.float64)
    th = Q[..., 0::2]
    Phi = np.cumsum(np.fmod(Q[..., 1::2], TWO_PI), axis=-1)
    out = np.empty_like(Q)
    out[..., 0::2] = th * np.cos(Phi)
    out[..., 1::2] = th * np.sin(Phi)
    return out


def from_curvature(kappa: np.ndarray) -> np.ndarray:
    """Curvature → angle coordinates: θ_i = |κ_i| ≥ 0, φ_i = Φ_i − Φ_{i−1} ∈ (−π, π].

    Where θ_i = 0 the direction is undefined; this returns φ_i = 0 there (Φ_i = Φ_{i−1},
    Φ_0 = 0), so the next section's φ is measured from the same direction.

    Parameters
    ----------
    kappa : (..., 2N) array, rad.

    Returns
    -------
    (..., 2N) array, rad — [θ1, φ1, …, θN, φN].
    """
    K = np.asarray(kappa, dtype=np.float64)
    kx, ky = K[..., 0::2], K[..., 1::2]
    th = np.hypot(kx, ky)
    out = np.empty_like(K)
    prev = np.zeros(K.shape[:-1])
    for i in range(th.shape[-1]):
        Phi = np.where(th[..., i] > 0, np.arctan2(ky[..., i], kx[..., i]), prev)
        phi = np.mod(Phi - prev + np.pi, TWO_PI) - np.pi
        phi = np.where(phi <= -np.pi, phi + TWO_PI, phi)
        out[..., 2 * i] = th[..., i]
        out[..., 2 * i + 1] = phi
        prev = Phi
    return out


def curvature_jacobian(q: np.ndarray) -> np.ndarray:
    """∂κ/∂q at angles q, (..., 2N, 2N): κ̇ = J q̇, and M_angles = Jᵀ M_curvature J for the
    same physics (``rotational_ke="exact"``). Singular where some θ_i = 0."""
    Q = np.asarray(q, dtype=np.float64)
    n = Q.shape[-1]
    th = Q[..., 0::2]
    Phi = np.cumsum(np.fmod(Q[..., 1::2], TWO_PI), axis=-1)
    J = np.zeros(Q.shape + (n,))
    for i in range(n // 2):
        c, s = np.cos(Phi[..., i]), np.sin(Phi[..., i])
        J[..., 2 * i, 2 * i] = c
        J[..., 2 * i + 1, 2 * i] = s
        for k in range(i + 1):
            J[..., 2 * i, 2 * k + 1] = -th[..., i] * s
            J[..., 2 * i + 1, 2 * k + 1] = th[..., i] * c
    return J


def angles_jacobian(kappa: np.ndarray) -> np.ndarray:
    """∂q/∂κ at curvature coordinates κ, (..., 2N, 2N), the inverse of
    :func:`curvature_jacobian` at ``from_curvature(κ)``. Raises ValueError where some
    θ_i = |κ_i| = 0 (the direction φ is not differentiable there)."""
    K = np.asarray(kappa, dtype=np.float64)
    n = K.shape[-1]
    kx, ky = K[..., 0::2], K[..., 1::2]
    t2 = kx * kx + ky * ky
    if np.any(t2 == 0):
        raise ValueError("angles_jacobian: some |κ_i| = 0, where φ is not differentiable")
    th = np.sqrt(t2)
    J = np.zeros(K.shape + (n,))
    for i in range(n // 2):
        J[..., 2 * i, 2 * i] = kx[..., i] / th[..., i]
        J[..., 2 * i, 2 * i + 1] = ky[..., i] / th[..., i]
        # φ_i = Φ_i − Φ_{i−1}, ∂Φ_i/∂κ_i = (−ky, kx)/θ²
        J[..., 2 * i + 1, 2 * i] = -ky[..., i] / t2[..., i]
        J[..., 2 * i + 1, 2 * i + 1] = kx[..., i] / t2[..., i]
        if i > 0:
            J[..., 2 * i + 1, 2 * i - 2] = ky[..., i - 1] / t2[..., i - 1]
            J[..., 2 * i + 1, 2 * i - 1] = -kx[..., i - 1] / t2[..., i - 1]
    return J
