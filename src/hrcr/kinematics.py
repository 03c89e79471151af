"""PCC kinematics for N sections: transforms, points, Jacobians, cable lengths and IK.

Convention (paper eq. 3–4, see ERRATA): the transform of section i from its base frame
to its tip is ``T_i = Rz(φ_i)·[Ry(θ_i), p_i]`` with no trailing ``Rz(−φ_i)``, so the
next section's φ is measured from the twisted x axis; q = [θ1, φ1, …, θN, φN] (rad).

The per-section kernels (point, frame, cable) are derived symbolically in
:mod:`hrcr.dynamics.derive`; this module composes them numerically along the chain.
For every point the composition gives the world position x, its Jacobian J = ∂x/∂q and
J̇ = dJ/dt along q̇, from which the dynamics assembles M = Σ m JᵀJ and C = Σ m JᵀJ̇.

All public functions take one configuration ``(2N,)`` or a batch ``(..., 2N)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .dynamics._generated import section_frame, section_point

__all__ = [
    "backbone_points",
    "damped_pinv_solve",
    "inverse_kinematics",
    "point_jacobians",
    "section_tips",
]


# --- numba core ------------------------------------------------------------------------


@njit(cache=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def chain(q, qd, L, Rp, Pp, Om, Vp, u, w, ud, wd):
    """Frames along the chain and the twists of every coordinate.

    For section k (0-based): ``Rp[k], Pp[k]`` rotation and origin of its base frame,
    ``Om[k], Vp[k]`` angular velocity and origin velocity of that frame (index N: the
    tip frame); ``u[k, :, j] = ∂P_k/∂q_kj`` (tip-origin velocity of section k per unit
    q̇_kj), ``w[k, :, j]`` the angular velocity per unit q̇_kj, ``ud, wd`` their time
    derivatives. All in frame 0.
    """
    N = L.shape[0]
    pt = np.empty(21)
    fr = np.empty(27)
    tmp = np.empty(3)
    tmp2 = np.empty(3)
    for a in range(3):
        Pp[0, a] = 0.0
        Om[0, a] = 0.0
        Vp[0, a] = 0.0
        for b in range(3):
            Rp[0, a, b] = 1.0 if a == b else 0.0
    for k in range(N):
        th = q[2 * k]
        ph = q[2 * k + 1]
        thd = qd[2 * k]
        phd = qd[2 * k + 1]
        section_point(th, ph, L[k], L[k], pt)
        section_frame(th, ph, fr)
        Rk = Rp[k]
        # u, w and their local rates
        for j in range(2):
            for a in range(3):
                su = 0.0
                sw = 0.0
                sud = 0.0
                swd = 0.0
                for b in range(3):
                    su += Rk[a, b] * pt[3 + 2 * b + j]
                    sw += Rk[a, b] * fr[9 + 2 * b + j]
                    sud += Rk[a, b] * (pt[9 + 4 * b + 2 * j] * thd + pt[10 + 4 * b + 2 * j] * phd)
                    swd += Rk[a, b] * (fr[15 + 4 * b + 2 * j] * thd + fr[16 + 4 * b + 2 * j] * phd)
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
                rp += Rk[a, b] * pt[b]
            tmp[a] = rp
        _cross(Om[k], tmp, tmp2)
        for a in range(3):
            Pp[k + 1, a] = Pp[k, a] + tmp[a]
            Vp[k + 1, a] = Vp[k, a] + tmp2[a] + u[k, a, 0] * thd + u[k, a, 1] * phd
            Om[k + 1, a] = Om[k, a] + w[k, a, 0] * thd + w[k, a, 1] * phd
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    acc += Rk[a, c] * fr[3 * c + b]
                Rp[k + 1, a, b] = acc


@njit(cache=True)
def point(qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, q, i, s, x, J, Jd, scratch):
    """World position x (3), Jacobian J (3, 2N) and J̇ (3, 2N) of the point at arc
    length s of section i (0-based), given the chain of :func:`chain`.

    ``scratch`` is a work array of at least 21 floats. Written without array views
    (they cost reference counting on this hot path).
    """
    n = J.shape[1]
    th = q[2 * i]
    ph = q[2 * i + 1]
    thd = qd[2 * i]
    phd = qd[2 * i + 1]
    section_point(th, ph, s, L[i], scratch)
    for a in range(3):
        acc = Pp[i, a]
        for b in range(3):
            acc += Rp[i, a, b] * scratch[b]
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
            dpb = scratch[3 + 2 * b + j]
            ddb = scratch[9 + 4 * b + 2 * j] * thd + scratch[9 + 4 * b + 2 * j + 1] * phd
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
def _points_batch(Q, QD, L, sec, s, want_jac):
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
    scratch = np.empty(21)
    Rp, Pp, Om, Vp, u, w, ud, wd = chain_buffers(N)
    for b in range(B):
        chain(Q[b], QD[b], L, Rp, Pp, Om, Vp, u, w, ud, wd)
        for m in range(P):
            point(QD[b], L, Rp, Pp, Om, Vp, u, w, ud, wd, Q[b], sec[m], s[m], x, J, Jd, scratch)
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
def _frames_batch(Q, L, sec, s):
    """Rotations (B, P, 3, 3) of the backbone frames at arc lengths s of sections sec."""
    B = Q.shape[0]
    n = Q.shape[1]
    N = n // 2
    P = sec.shape[0]
    out = np.empty((B, P, 3, 3))
    fr = np.empty(27)
    Rp, Pp, Om, Vp, u, w, ud, wd = chain_buffers(N)
    zero = np.zeros(n)
    for b in range(B):
        chain(Q[b], zero, L, Rp, Pp, Om, Vp, u, w, ud, wd)
        for m in range(P):
            i = sec[m]
            section_frame(Q[b, 2 * i] * s[m] / L[i], Q[b, 2 * i + 1], fr)
            for a in range(3):
                for c in range(3):
                    acc = 0.0
                    for d in range(3):
                        acc += Rp[i, a, d] * fr[3 * d + c]
                    out[b, m, a, c] = acc
    return out


# --- Python API ------------------------------------------------------------------------


def as_batch(q: np.ndarray, n: int, name: str = "q") -> tuple[np.ndarray, tuple[int, ...]]:
    """Validate a ``(..., n)`` float array; return it as ``(B, n)`` and the batch shape."""
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise ValueError(f"{name} has shape {arr.shape}: expected (..., {n})")
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name} contains a non-finite value at index {tuple(bad)}")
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
    X, JJ, JDQ = _points_batch(Q, QD, L, sec, s, jacobian)
    P = sec.shape[0]
    X = X.reshape(shape + (P, 3))
    if jacobian:
        JJ = JJ.reshape(shape + (P, 3, n))
        JDQ = JDQ.reshape(shape + (P, 3))
    return X, JJ, JDQ


def section_tips(q: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Tip positions O_i of every section in frame 0, (..., N, 3) m (eq. 5–6)."""
    L = np.asarray(lengths, dtype=np.float64)
    N = L.shape[0]
    x, _, _ = point_jacobians(q, L, np.arange(N), L, jacobian=False)
    return x


def backbone_points(q: np.ndarray, lengths: np.ndarray, n: int = 50) -> np.ndarray:
    """Points along the backbone, base to tip, (..., N·n + 1, 3) m; joints appear once."""
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"n = {n!r} is invalid: allowed range is integers >= 1")
    L = np.asarray(lengths, dtype=np.float64)
    N = L.shape[0]
    sec = np.concatenate([[0], np.repeat(np.arange(N), n)])
    frac = np.tile(np.arange(1, n + 1) / n, N)
    arc = np.concatenate([[0.0], frac * L[sec[1:]]])
    x, _, _ = point_jacobians(q, L, sec, arc, jacobian=False)
    return x


def backbone_frames(q: np.ndarray, lengths: np.ndarray, sections: np.ndarray, arc: np.ndarray):
    """Rotation matrices of the backbone frames at given points, (..., P, 3, 3)."""
    L = np.ascontiguousarray(lengths, dtype=np.float64)
    Q, shape = as_batch(q, 2 * L.shape[0])
    out = _frames_batch(
        Q, L, np.ascontiguousarray(sections, np.int64), np.ascontiguousarray(arc, np.float64)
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
