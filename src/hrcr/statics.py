"""Statics of a cable-driven robot: equilibrium under tensions and loads, inverse statics,
stability and compliance.

At rest the Euler–Lagrange model reduces to

    r(q) = G(q) − τ_c(q, f) − Σ_k J_k(q)ᵀ F_k = 0,

G = ∂PE/∂q (gravity and elasticity), τ_c = −(∂l/∂q)ᵀ f the cables' generalised force
(:mod:`hrcr.actuation`) and F_k point forces (N, frame 0, fixed direction) at backbone
points x_k(q). r is the gradient of the total potential V = PE + Σ_c f_c l_c − Σ_k F_k·x_k
(constant tensions, dead loads), so its Jacobian H = ∂r/∂q is the Hessian of V: the
equilibrium is stable when H is positive definite.

H is exact, not a finite difference. Column j of the gravity and load parts comes from
the derivative of the point Jacobians along the unit vector e_j, ∂J/∂q_j = J̇(q̇ = e_j),
which the kinematics composes already (:func:`hrcr.kinematics.point`):
∂G_grav/∂q_j = −Σ_p m_p (∂J_p/∂q_j)ᵀ g over the mass points of the model (Gauss–Legendre
nodes of the backbone, exact to machine precision, and the disks), ∂(J_kᵀF_k)/∂q_j =
(∂J_k/∂q_j)ᵀ F_k; elasticity adds k_i on the θ_i diagonal and the cables the closed form
of :func:`hrcr.actuation.torque_jacobian_from_moments_ws`.

:func:`equilibrium` minimises V by a modified Newton method with the exact Hessian and a
backtracking line search (:func:`minimize_ws`; it returns a stable equilibrium and
escapes the saddles that (θ, φ) creates at θ = 0), or solves r = 0 by Newton's method
with a line search on ½‖r‖² (:func:`newton_ws`, ``method="newton"``: the nearest
equilibrium, stable or not). It starts from the small-deflection estimate
(:func:`default_start`, exact without gravity and loads) and, where the direct solve
fails, continues in gravity and loads from 0 to 1.

Coordinates: in (θ, φ) a straight section (θ_k = 0) has no bending direction, so r can
vanish there without the lateral force being balanced (∂V/∂Φ_k = θ_k·(…)); such points
are detected (the force is evaluated along two directions) and the solve restarts from
the section bent along the unbalanced force. At a true straight equilibrium, the φ
directions that move nothing give zero eigenvalues of H; ``stable`` ignores those.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .actuation import (
    Allocation,
    allocate,
    cable_moments_ws,
    torque_from_moments_ws,
    torque_jacobian_from_moments_ws,
)
from .kinematics import as_batch, chain, chain_buffers, point

__all__ = ["Equilibrium", "EquilibriumError", "compliance", "equilibrium", "tensions_for"]


def _angles_only(robot) -> None:
    """The statics kernels work in the paper's angles (θ, φ)."""
    if getattr(robot, "coordinates", "angles") != "angles":
        raise ValueError(
            "hrcr.statics works in angle coordinates: pass ContinuumRobot(robot.params) and "
            "convert the result with robot.to_curvature(q)")


class EquilibriumError(ValueError):
    """Newton's method (with continuation) found no equilibrium."""


# --- compiled kernels --------------------------------------------------------------------


@njit(cache=True)
def make_statics_workspace(n):
    """Work arrays for :func:`statics_residual_ws` and :func:`newton_ws` (n = 2N)."""
    N = n // 2
    Rp, Pp, Om, Vp, u, w, ud, wd = chain_buffers(N)
    return (Rp, Pp, Om, Vp, u, w, ud, wd, np.zeros((3, n)), np.zeros((3, n)), np.empty(3),
            np.empty(21), np.zeros(n), np.empty((n, n)), np.empty(n), np.empty(n),
            np.empty(n), np.empty((n, n)), np.empty(n), np.empty(n), np.empty(n))


@njit(cache=True)
def statics_residual_ws(q, mu, A, gscale, lsec, ls, lF, r, H, want_H, ws):
    """Static residual r (2N,) N·m and, if ``want_H``, its exact Jacobian H (2N, 2N).

    r = G(q) − τ_c − Σ_k J_kᵀF_k with gravity and loads scaled by ``gscale``; ``mu``
    (N, 2) N·m are the cable moments of the tensions (:func:`cable_moments_ws`), ``A`` the
    :class:`~hrcr.dynamics.model.ModelArrays`, loads ``lsec`` (P,) int section, ``ls``
    (P,) m arc length, ``lF`` (P, 3) N. Returns (scale, V): the scale of the terms
    (N·m), the sum of the norms of gravity, elastic, cable and load parts, for relative
    tolerances; and the total potential V (J) up to a constant: gravity −Σ m g·x,
    elasticity ½Σ k θ², cables Σ f_c l_c = const − Σ_k θ_k μ_k·e_r(Φ_k), loads −Σ F·x.
    """
    n = q.shape[0]
    N = n // 2
    Rp, Pp, Om, Vp, u, w, ud, wd, J, Jd, x, scratch, e, D, tc, gpart, lpart = ws[:17]
    g = A.gravity
    L = A.length
    for c in range(n):
        r[c] = 0.0
        gpart[c] = 0.0
        lpart[c] = 0.0
        e[c] = 0.0
        if want_H:
            for d in range(n):
                H[c, d] = 0.0
    P = A.pts_s.shape[1]
    V = 0.0
    ndir = n if want_H else 1
    for j in range(ndir):
        if want_H:
            e[j] = 1.0
        chain(q, e, L, Rp, Pp, Om, Vp, u, w, ud, wd, A.coords)
        for i in range(N):
            ncols = 2 * (i + 1)
            if j >= ncols and j > 0:  # section i's points do not depend on q_j
                continue
            for m in range(P):
                mg = A.pts_mg[i, m] * gscale
                if mg == 0.0:
                    continue
                point(e, L, Rp, Pp, Om, Vp, u, w, ud, wd, q, i, A.pts_s[i, m], x, J, Jd, scratch,
                      A.coords)
                if j == 0:
                    V -= mg * (g[0] * x[0] + g[1] * x[1] + g[2] * x[2])
                for c in range(ncols):
                    if j == 0:
                        gpart[c] -= mg * (J[0, c] * g[0] + J[1, c] * g[1] + J[2, c] * g[2])
                    if want_H:
                        H[c, j] -= mg * (Jd[0, c] * g[0] + Jd[1, c] * g[1] + Jd[2, c] * g[2])
        for p in range(lsec.shape[0]):
            i = lsec[p]
            if j >= 2 * (i + 1) and j > 0:
                continue
            point(e, L, Rp, Pp, Om, Vp, u, w, ud, wd, q, i, ls[p], x, J, Jd, scratch, A.coords)
            F0 = lF[p, 0] * gscale
            F1 = lF[p, 1] * gscale
            F2 = lF[p, 2] * gscale
            if j == 0:
                V -= F0 * x[0] + F1 * x[1] + F2 * x[2]
            for c in range(2 * (i + 1)):
                if j == 0:
                    lpart[c] += J[0, c] * F0 + J[1, c] * F1 + J[2, c] * F2
                if want_H:
                    H[c, j] -= Jd[0, c] * F0 + Jd[1, c] * F1 + Jd[2, c] * F2
        if want_H:
            e[j] = 0.0
    torque_from_moments_ws(q, mu, tc)
    Phi = 0.0
    for k in range(N):
        Phi += q[2 * k + 1]
        th = q[2 * k]
        V += 0.5 * A.stiffness[k] * th * th - th * (mu[k, 0] * np.cos(Phi)
                                                     + mu[k, 1] * np.sin(Phi))
    sg = 0.0
    se = 0.0
    scab = 0.0
    sl = 0.0
    for c in range(n):
        el = A.stiffness[c // 2] * q[c] if c % 2 == 0 else 0.0
        r[c] = gpart[c] + el - tc[c] - lpart[c]
        sg += gpart[c] ** 2
        se += el * el
        scab += tc[c] ** 2
        sl += lpart[c] ** 2
    if want_H:
        torque_jacobian_from_moments_ws(q, mu, D)
        for c in range(n):
            if c % 2 == 0:
                H[c, c] += A.stiffness[c // 2]
            for d in range(n):
                H[c, d] -= D[c, d]
        # symmetrise (H is a Hessian; removes rounding asymmetry)
        for c in range(n):
            for d in range(c):
                v = 0.5 * (H[c, d] + H[d, c])
                H[c, d] = v
                H[d, c] = v
    return np.sqrt(sg) + np.sqrt(se) + np.sqrt(scab) + np.sqrt(sl), V


@njit(cache=True)
def _solve_lu(H, b, W, x):
    """x = H⁻¹ b by Gaussian elimination with partial pivoting (W: (n, n) work).
    Returns False when a pivot is below 1e-14·max|H|."""
    n = H.shape[0]
    big = 0.0
    for i in range(n):
        x[i] = b[i]
        for j in range(n):
            W[i, j] = H[i, j]
            big = max(big, abs(H[i, j]))
    if big == 0.0:
        return False
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(W[i, k]) > abs(W[p, k]):
                p = i
        if abs(W[p, k]) <= 1e-14 * big:
            return False
        if p != k:
            for j in range(n):
                W[k, j], W[p, j] = W[p, j], W[k, j]
            x[k], x[p] = x[p], x[k]
        for i in range(k + 1, n):
            m = W[i, k] / W[k, k]
            for j in range(k, n):
                W[i, j] -= m * W[k, j]
            x[i] -= m * x[k]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, n):
            s -= W[i, j] * x[j]
        x[i] = s / W[i, i]
    return True


@njit(cache=True)
def newton_ws(q, mu, A, gscale, lsec, ls, lF, tol, max_iter, r, H, ws):
    """Newton's method for r(q) = 0 from q (2N,), in place. Returns (iterations,
    converged, ‖r‖, scale); see :func:`statics_residual_ws` for the arguments. Converged:
    ‖r‖ ≤ tol·scale. Steps are capped at 0.5 rad (max norm); backtracking on ½‖r‖²."""
    n = q.shape[0]
    W = ws[17]
    d = ws[18]
    qt = ws[19]
    rt = ws[20]
    scale = 0.0
    rn = 0.0
    for it in range(max_iter + 1):
        scale, _ = statics_residual_ws(q, mu, A, gscale, lsec, ls, lF, r, H, np.bool_(True), ws)
        rn = 0.0
        for c in range(n):
            rn += r[c] * r[c]
        rn = np.sqrt(rn)
        if rn <= tol * scale or rn == 0.0:
            return it, True, rn, scale
        if it == max_iter:
            break
        for c in range(n):
            rt[c] = -r[c]
        if not _solve_lu(H, rt, W, d):
            # Levenberg–Marquardt fallback where H is singular
            lam = 1e-8
            for c in range(n):
                lam = max(lam, 1e-8 * abs(H[c, c]))
            ok = False
            while not ok and lam < 1e12:
                for a in range(n):
                    H[a, a] += lam
                ok = _solve_lu(H, rt, W, d)
                for a in range(n):
                    H[a, a] -= lam
                lam *= 100.0
            if not ok:
                return it, False, rn, scale
        dmax = 0.0
        for c in range(n):
            dmax = max(dmax, abs(d[c]))
        cap = 1.0 if dmax <= 0.5 else 0.5 / dmax
        a = cap
        accepted = False
        for _ls in range(40):
            for c in range(n):
                qt[c] = q[c] + a * d[c]
            statics_residual_ws(qt, mu, A, gscale, lsec, ls, lF, rt, H, np.bool_(False), ws)
            rtn = 0.0
            for c in range(n):
                rtn += rt[c] * rt[c]
            if rtn <= (1.0 - 1e-4 * a) * rn * rn:
                accepted = True
                break
            a *= 0.5
        if not accepted:
            return it, False, rn, scale
        for c in range(n):
            q[c] = qt[c]
    return max_iter, False, rn, scale


@njit(cache=True)
def minimize_ws(q, mu, A, gscale, lsec, ls, lF, tol, max_iter, r, H, ws):
    """Modified Newton descent on the total potential V from q (2N,), in place: finds a
    stable equilibrium (a local minimum of V). Same arguments and return as
    :func:`newton_ws`.

    Each step solves (H + σI) d = −r with the exact Hessian H, σ = 0 where H is positive
    definite (then it is Newton's step, and convergence is quadratic), else σ shifts the
    spectrum positive; at a saddle (r ≈ 0, H indefinite) the step follows the direction of
    most negative curvature. Steps are capped at 1 rad; the line search asks for
    V(q + a d) ≤ V + 10⁻⁴ a (r·d + ½ a min(0, dᵀHd)), or, once V stops changing within
    rounding, for a smaller ‖r‖. Converged: ‖r‖ ≤ tol·scale and H positive semi-definite
    (up to 10⁻⁹ of its largest eigenvalue).
    """
    n = q.shape[0]
    W = ws[17]
    d = ws[18]
    qt = ws[19]
    rt = ws[20]
    scale = 0.0
    rn = 0.0
    for it in range(max_iter + 1):
        scale, V = statics_residual_ws(q, mu, A, gscale, lsec, ls, lF, r, H, np.bool_(True), ws)
        rn = 0.0
        for c in range(n):
            rn += r[c] * r[c]
        rn = np.sqrt(rn)
        w, U = np.linalg.eigh(H)
        hmax = max(abs(w[0]), abs(w[n - 1]), 1e-300)
        psd = w[0] >= -1e-9 * hmax
        if (rn <= tol * scale or rn == 0.0) and psd:
            return it, True, rn, scale
        if it == max_iter:
            break
        delta = 1e-10 * hmax
        sigma = 0.0 if w[0] > delta else -w[0] + max(delta, 1e-6 * hmax)
        for k in range(n):
            acc = 0.0
            for c in range(n):
                acc += U[c, k] * r[c]
            rt[k] = acc  # Uᵀr
        slope = 0.0
        for c in range(n):
            acc = 0.0
            for k in range(n):
                acc -= U[c, k] * rt[k] / (w[k] + sigma)
            d[c] = acc
            slope += r[c] * acc
        if not psd and rn <= 1e-6 * scale:
            # (near) saddle: the direction of most negative curvature, downhill
            sgn = 1.0
            if rt[0] > 0.0:
                sgn = -1.0
            for c in range(n):
                d[c] = 0.1 * sgn * U[c, 0]
            slope = 0.0
            for c in range(n):
                slope += r[c] * d[c]
        dmax = 0.0
        for c in range(n):
            dmax = max(dmax, abs(d[c]))
        if dmax == 0.0:
            return it, False, rn, scale
        cap = 1.0 if dmax <= 1.0 else 1.0 / dmax
        for c in range(n):
            d[c] *= cap
        slope *= cap
        curv = 0.0
        for c in range(n):
            acc = 0.0
            for k in range(n):
                acc += H[c, k] * d[k]
            curv += d[c] * acc
        curv = min(0.0, curv)
        a = 1.0
        accepted = False
        for _ls in range(50):
            for c in range(n):
                qt[c] = q[c] + a * d[c]
            _, Vt = statics_residual_ws(qt, mu, A, gscale, lsec, ls, lF, rt, W, np.bool_(False), ws)
            if Vt <= V + 1e-4 * a * (slope + 0.5 * a * curv):
                accepted = True
                break
            if abs(Vt - V) <= 1e-13 * (abs(V) + scale):
                rtn = 0.0
                for c in range(n):
                    rtn += rt[c] * rt[c]
                if rtn < rn * rn:
                    accepted = True
                    break
            a *= 0.5
        if not accepted:
            return it, False, rn, scale
        for c in range(n):
            q[c] = qt[c]
    return max_iter, False, rn, scale


# --- Python API --------------------------------------------------------------------------


def _loads_arrays(robot, loads, tip_force) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point forces as arrays: section (P,) int, arc length (P,) m, force (P, 3) N."""
    sec, arc, force = [], [], []
    items = list(loads or ())
    N = robot.n_sections
    if tip_force is not None:
        items.append((N - 1, float(robot.lengths[-1]), tip_force))
    for k, item in enumerate(items):
        try:
            i, s, F = item
        except (TypeError, ValueError):
            raise ValueError(
                f"loads[{k}] = {item!r} is invalid: allowed is (section, s_m, (fx, fy, fz) N)"
            ) from None
        if isinstance(i, bool) or not isinstance(i, int | np.integer) or not 0 <= i < N:
            raise ValueError(f"loads[{k}]: section = {i!r} is invalid: allowed range is "
                             f"0..{N - 1}")
        L = float(robot.lengths[i])
        s = float(s)
        if not (math.isfinite(s) and 0.0 <= s <= L * (1 + 1e-12)):
            raise ValueError(f"loads[{k}]: s = {s!r} m is invalid: allowed range is [0, {L:g}]")
        F = np.asarray(F, dtype=np.float64)
        if F.shape != (3,) or not np.all(np.isfinite(F)):
            raise ValueError(f"loads[{k}]: force = {F.tolist()!r} is invalid: allowed is 3 "
                             "finite numbers (N)")
        sec.append(int(i))
        arc.append(min(s, L))
        force.append(F)
    return (np.array(sec, dtype=np.int64), np.array(arc, dtype=np.float64),
            np.array(force, dtype=np.float64).reshape(-1, 3))


def _tensions(robot, tensions) -> np.ndarray:
    f = np.asarray(tensions, dtype=np.float64)
    C = robot.n_cables
    if f.ndim == 0:
        f = np.full(C, float(f))
    if f.shape != (C,):
        raise ValueError(f"tensions has shape {f.shape}: expected ({C},) (one per cable, "
                         "ordered by section then hole)")
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ValueError(f"tensions = {f.tolist()} N is invalid: allowed range is [0, inf) "
                         "(a cable can only pull)")
    return f


def _moments(robot, f, routing) -> np.ndarray:
    mu = np.empty((robot.n_sections, 2))
    cable_moments_ws(f, robot.cable_arrays(routing), mu)
    return mu


def _resid(robot, q, mu, gscale, L3):
    r, _, sc = _residual_and_hessian(robot, q, mu, gscale, L3, want_H=False)
    return r, sc


def default_start(robot, tensions, *, tip_force=None, loads=(), routing: str = "through",
                  gscale: float = 1.0) -> np.ndarray:
    """The documented Newton start: the small-deflection estimate, each section bent by
    the moment it carries at the straight configuration.

    That moment is m_k = μ_k + b_k: the cables' μ_k (:mod:`hrcr.actuation`, independent
    of q) plus b_k = −∂(PE_gravity − Σ F·x)/∂κ_k at κ = 0 for the bending vector
    κ_k = θ_k(cos Φ_k, sin Φ_k) (two residual evaluations at θ = 0). Then Φ_k along m_k
    and θ_k = |m_k|/k_k (k_k = (E_P I_P + n E_S I_S)/l_k, eq. 24), capped at π/2. Without
    gravity and loads this is the exact equilibrium (each section balances its cables'
    moment alone: θ = f α l / EI_total for one cable).
    """
    _angles_only(robot)
    f = _tensions(robot, tensions)
    L3 = _loads_arrays(robot, loads, tip_force)
    mu = _moments(robot, f, routing)
    N = robot.n_sections
    zero = np.zeros((N, 2))
    q = np.zeros(robot.n_q)
    bx = -_resid(robot, q, zero, gscale, L3)[0][0::2]
    q[1] = 0.5 * math.pi
    by = -_resid(robot, q, zero, gscale, L3)[0][0::2]
    m = mu + np.stack([bx, by], axis=1)
    k = robot.arrays.stiffness
    q = np.zeros(robot.n_q)
    Phi_prev = 0.0
    for i in range(N):
        mag = math.hypot(*m[i])
        if mag <= 1e-14 * (np.abs(m).sum() + 1e-300):
            q[2 * i] = 0.0
            q[2 * i + 1] = 0.0
            continue
        Phi = math.atan2(m[i, 1], m[i, 0])
        q[2 * i] = min(mag / k[i], 0.5 * math.pi)
        q[2 * i + 1] = (Phi - Phi_prev + math.pi) % (2 * math.pi) - math.pi
        Phi_prev += q[2 * i + 1]
    return q


def _spurious(robot, q, mu, L3, tol):
    """At θ_k = 0, (θ, φ) hides the lateral component of the force: r = 0 there does not
    make an equilibrium. Returns (k, lateral force 2-vector in the untwisted base plane)
    of the first section whose straight state is not balanced, or None."""
    N = robot.n_sections
    _, sc = _resid(robot, q, mu, 1.0, L3)
    for k in range(N):
        if abs(q[2 * k]) > 1e-7:
            continue
        q2 = q.copy()
        q2[2 * k] = 0.0
        q2[2 * k + 1] += 0.5 * math.pi
        if k + 1 < N:
            q2[2 * k + 3] -= 0.5 * math.pi
        r2, _ = _resid(robot, q2, mu, 1.0, L3)
        q1 = q2.copy()
        q1[2 * k + 1] -= 0.5 * math.pi
        r1, _ = _resid(robot, q1, mu, 1.0, L3)
        if math.hypot(r1[2 * k], r2[2 * k]) > 10 * tol * max(sc, 1e-300):
            Phi = float(np.sum(q[1 : 2 * k + 2 : 2]))
            er = np.array([math.cos(Phi), math.sin(Phi)])
            et = np.array([-math.sin(Phi), math.cos(Phi)])
            return k, -(r1[2 * k] * er + r2[2 * k] * et)
    return None


@dataclass(frozen=True)
class Equilibrium:
    """Result of :func:`equilibrium`.

    Attributes
    ----------
    q : (2N,) array, rad — the equilibrium q*.
    tip : (3,) array, m — the end tip at q*.
    residual : float, N·m — ‖G(q*) − τ_c(q*, f) − Σ J_kᵀF_k‖ (G from the model's exact
        integrals, independently of the solver's quadrature).
    relative_residual : float — residual over the sum of the norms of its terms.
    stable : bool — the Hessian of the total potential is positive definite (positive
        semi-definite with zero modes only in directions that do not move the robot, at
        θ_k = 0 where φ is a coordinate artefact).
    hessian_eigenvalues : (2N,) array, N·m/rad — ascending.
    iterations : int — Newton iterations (all continuation steps together).
    tensions : (C,) array, N.
    section_of_arc : tuple of int — physical section of each model section (arc), from
        :attr:`hrcr.params.RobotParams.section_of_arc` (``(0, 1, …)`` without arcs).
    """

    q: np.ndarray
    tip: np.ndarray
    residual: float
    relative_residual: float
    stable: bool
    hessian_eigenvalues: np.ndarray
    iterations: int
    tensions: np.ndarray
    section_of_arc: tuple[int, ...] = ()

    def to_dict(self) -> dict:
        """Plain-JSON summary (angles also in degrees): what ``hrcr statics`` prints."""
        return {
            "q_rad": self.q.tolist(),
            "q_deg": np.degrees(self.q).tolist(),
            "tip_m": self.tip.tolist(),
            "residual_N_m": self.residual,
            "relative_residual": self.relative_residual,
            "stable": bool(self.stable),
            "hessian_eigenvalues_N_m_per_rad": self.hessian_eigenvalues.tolist(),
            "iterations": int(self.iterations),
            "tensions_N": self.tensions.tolist(),
            "section_of_arc": list(self.section_of_arc),
        }


_LOCAL = threading.local()


def _workspace(n: int):
    """Work arrays of :func:`make_statics_workspace`, one set per thread and size."""
    cache = _LOCAL.__dict__.setdefault("ws", {})
    if n not in cache:
        cache[n] = make_statics_workspace(n)
    return cache[n]


def _residual_and_hessian(robot, q, mu, gscale, L3, want_H=True):
    n = robot.n_q
    r = np.empty(n)
    H = np.empty((n, n))
    ws = _workspace(n)
    scale, _ = statics_residual_ws(np.ascontiguousarray(q, dtype=np.float64), mu, robot.arrays,
                                gscale, *L3, r, H, want_H, ws)
    return r, H, scale


def _stable(robot, q, H, eig=None) -> bool:
    """H positive definite, allowing zero modes that do not move any backbone point."""
    w, V = np.linalg.eigh(H) if eig is None else eig
    top = max(1.0, float(np.max(np.abs(w))))
    tol = 1e-9 * top
    # H is exact, so its eigenvalues are good to ~1e-16·top: a small positive one (the φ
    # stiffness of a nearly straight arc, ~θ²) is positive, not a zero mode
    if w[0] > 1e-12 * top:
        return True
    if w[0] < -tol:
        return False
    # zero modes: harmless only if no point moves along them
    N = robot.n_sections
    J = robot.jacobian(q).reshape(3 * N, robot.n_q)
    Z = V[:, np.abs(w) <= tol]
    return bool(np.linalg.norm(J @ Z) <= 1e-9 * max(1.0, np.linalg.norm(J)))


def _solve(robot, q, mu, L3, tol, max_iter, f, start, default, method):
    """Newton from q; continuation in gravity and loads (0 → 1) where it fails."""
    kernel = minimize_ws if method == "minimize" else newton_ws
    n = robot.n_q
    r = np.empty(n)
    H = np.empty((n, n))
    ws = _workspace(n)
    A = robot.arrays
    q_try = q.copy()
    it, ok, rn, sc = kernel(q_try, mu, A, 1.0, *L3, tol, max_iter, r, H, ws)
    total = it
    if ok:
        return q_try, total
    q = default_start(robot, f, gscale=0.0, **start) if default else q
    s, ds = 0.0, 0.125
    while s < 1.0:
        s_next = min(1.0, s + ds)
        q_try = q.copy()
        it, ok, rn, sc = kernel(q_try, mu, A, s_next, *L3, tol, max_iter, r, H, ws)
        total += it
        if ok:
            q, s = q_try, s_next
            ds = min(0.5, 2 * ds)
        else:
            ds *= 0.5
            if ds < 1e-4:
                est = float(np.max(np.hypot(mu[:, 0], mu[:, 1]) / robot.arrays.stiffness))
                raise EquilibriumError(
                    f"no equilibrium found: Newton's method stalled at gravity/load scale "
                    f"{s_next:.4g} (residual {rn:.3g} N·m, tolerance {tol * sc:.3g} N·m, "
                    f"{max_iter} iterations per solve); the tensions alone bend a section by "
                    f"up to {est:.3g} rad (|μ_k|/k_k); try another start q0 or a larger "
                    "max_iter"
                )
    return q, total


def equilibrium(
    robot,
    tensions: Sequence[float] | np.ndarray,
    *,
    tip_force: Sequence[float] | np.ndarray | None = None,
    loads: Sequence = (),
    q0: np.ndarray | None = None,
    routing: str = "through",
    method: str = "minimize",
    tol: float = 1e-13,
    max_iter: int = 100,
) -> Equilibrium:
    """Static equilibrium q* of the robot under cable tensions, gravity and point loads.

    Solves G(q) − τ_c(q, f) − Σ_k J_kᵀF_k = 0 by Newton's method with an exact Jacobian
    and a line search (module notes), continuing in gravity and loads from 0 to 1 when
    the direct solve fails.

    Parameters
    ----------
    robot : ContinuumRobot
    tensions : (C,) array or float, N — cable tensions f ≥ 0 (ordered by section, then
        hole; a number: the same for every cable).
    tip_force : (3,) array, N, optional — a force at the end tip (frame 0).
    loads : sequence of (section, s, (fx, fy, fz)) — point forces (N, frame 0) at arc
        length s (m) of section (0-based).
    q0 : (2N,) array, rad, optional — start; default :func:`default_start` (the
        small-deflection estimate, exact without gravity and loads).
    routing : ``"through"`` (default) or ``"paper"``.
    method : ``"minimize"`` (default): modified Newton descent on the total potential
        (:func:`minimize_ws`), which finds a stable equilibrium; ``"newton"``: Newton's
        method on r = 0 (:func:`newton_ws`), the nearest equilibrium, stable or not.
    tol : float — convergence when ‖r‖ ≤ tol × the sum of the norms of its terms.
    max_iter : int — Newton iterations per solve.

    Returns
    -------
    Equilibrium

    Raises
    ------
    EquilibriumError (a ValueError)
        When no equilibrium is found (the message gives the residual reached).

    Example
    -------
    >>> import hrcr
    >>> from hrcr.statics import equilibrium
    >>> robot = hrcr.ContinuumRobot.paper_consistent(1)
    >>> eq = equilibrium(robot, [2.0, 0.5, 0.5])
    >>> eq.relative_residual < 1e-10, eq.stable
    (True, True)
    """
    _angles_only(robot)
    if method not in ("minimize", "newton"):
        raise ValueError(f"method = {method!r} is invalid: allowed are minimize, newton")
    f = _tensions(robot, tensions)
    L3 = _loads_arrays(robot, loads, tip_force)
    mu = _moments(robot, f, routing)
    start = dict(tip_force=tip_force, loads=loads, routing=routing)
    if q0 is None:
        q = default_start(robot, f, **start)
    else:
        q, _ = as_batch(q0, robot.n_q, "q0")
        q = q[0].copy()
    total = 0
    for _attempt in range(4):
        q, its = _solve(robot, q, mu, L3, tol, max_iter, f, start, q0 is None, method)
        total += its
        bad = _spurious(robot, q, mu, L3, tol) if np.any(np.abs(q[0::2]) <= 1e-7) else None
        if bad is None:
            break
        k, force = bad  # restart with section k bent along its unbalanced moment
        Phi_prev = float(np.sum(q[1 : 2 * k : 2]))
        q[2 * k] = 0.05
        q[2 * k + 1] = math.atan2(force[1], force[0]) - Phi_prev
    else:
        raise EquilibriumError("no equilibrium found: Newton's method keeps returning to a "
                               "straight section whose lateral load is not balanced; try q0")
    _, Hq, _ = _residual_and_hessian(robot, q, mu, 1.0, L3)
    # the residual, independently: G of the exact-integral model
    G = robot.gravity(q)
    el = robot.elastic(q)
    tc = robot.cable_torque(q, f, routing)
    res = G - tc
    parts = [G - el, el, tc]
    if L3[0].size:
        from .kinematics import point_jacobians

        _, Jl, _ = point_jacobians(q, robot.lengths, L3[0], L3[1])
        tl = np.einsum("pan,pa->n", Jl, L3[2])
        res = res - tl
        parts.append(tl)
    resn = float(np.linalg.norm(res))
    scale = sum(float(np.linalg.norm(p)) for p in parts)
    w = np.linalg.eigh(Hq)
    return Equilibrium(
        q=q,
        tip=robot.tip(q),
        residual=resn,
        relative_residual=resn / scale if scale > 0 else resn,
        stable=_stable(robot, q, Hq, w),
        hessian_eigenvalues=w[0],
        iterations=total,
        tensions=f,
        section_of_arc=tuple(robot.params.section_of_arc),
    )


def static_hessian(robot, q, tensions, *, tip_force=None, loads=(), routing="through"):
    """The exact Jacobian H = ∂r/∂q (2N, 2N) N·m/rad of the static residual (the Hessian
    of the total potential) and the residual r (2N,) N·m, at q."""
    _angles_only(robot)
    f = _tensions(robot, tensions)
    L3 = _loads_arrays(robot, loads, tip_force)
    q = as_batch(q, robot.n_q)[0][0]
    r, H, _ = _residual_and_hessian(robot, q, _moments(robot, f, routing), 1.0, L3)
    return H, r


def tensions_for(
    robot,
    q: np.ndarray | None = None,
    *,
    tips: np.ndarray | None = None,
    tip_force: Sequence[float] | np.ndarray | None = None,
    loads: Sequence = (),
    f_min: float | np.ndarray = 1.0,
    f_max: float | np.ndarray = np.inf,
    routing: str = "through",
) -> Allocation:
    """Inverse statics: the least-norm tensions f ≥ f_min that hold a configuration.

    τ_c = G(q) − Σ J_kᵀF_k is allocated by :func:`hrcr.actuation.allocate`.

    Parameters
    ----------
    robot : ContinuumRobot
    q : (..., 2N) array, rad — the configuration; or
    tips : (..., N, 3) array, m — the section tips instead (through the IK,
        :meth:`ContinuumRobot.inverse_kinematics`); for one section also the tip (..., 3).
    tip_force, loads : as in :func:`equilibrium` (loads only for one configuration).
    f_min, f_max : float or (C,) array, N.
    routing : ``"through"`` (default) or ``"paper"``.

    Returns
    -------
    Allocation
        status ``exact`` when the configuration can be held within the bounds.
    """
    _angles_only(robot)
    if (q is None) == (tips is None):
        raise ValueError("give exactly one of q (rad) and tips (m)")
    if q is None:
        tips = np.asarray(tips, dtype=np.float64)
        if robot.n_sections == 1 and tips.shape[-1:] == (3,) and (tips.ndim == 1
                                                                 or tips.shape[-2] != 1):
            tips = tips[..., None, :]  # one section: its tip is the end tip
        q = robot.inverse_kinematics(tips)
    q = np.asarray(q, dtype=np.float64)
    tau = robot.gravity(q)
    L3 = _loads_arrays(robot, loads, tip_force)
    if L3[0].size:
        if q.ndim != 1:
            raise ValueError("loads and tip_force need one configuration q of shape (2N,)")
        from .kinematics import point_jacobians

        _, Jl, _ = point_jacobians(q, robot.lengths, L3[0], L3[1])
        tau = tau - np.einsum("pan,pa->n", Jl, L3[2])
    return allocate(robot, q, tau, f_min=f_min, f_max=f_max, routing=routing)


def compliance(
    robot,
    q: np.ndarray,
    tensions: Sequence[float] | np.ndarray,
    *,
    tip_force: Sequence[float] | np.ndarray | None = None,
    loads: Sequence = (),
    routing: str = "through",
) -> np.ndarray:
    """Tip compliance at an equilibrium, (3, 3) m/N: δx_tip = C δF_tip.

    Linearising r(q) = J_tipᵀ δF gives δq = H⁻¹J_tipᵀ δF and C = J_tip H⁻¹ J_tipᵀ, with H
    the exact Hessian of the total potential at q (tensions fixed; ``tip_force`` and
    ``loads`` those already acting). Symmetric, positive definite at a stable
    equilibrium; where H is singular (θ_k = 0), the pseudo-inverse.
    """
    _angles_only(robot)
    H, _ = static_hessian(robot, q, tensions, tip_force=tip_force, loads=loads, routing=routing)
    Jt = robot.tip_jacobian(np.asarray(q, dtype=np.float64))
    try:
        X = np.linalg.solve(H, Jt.T)
    except np.linalg.LinAlgError:
        X = np.linalg.pinv(H) @ Jt.T
    Cm = Jt @ X
    return 0.5 * (Cm + Cm.T)
