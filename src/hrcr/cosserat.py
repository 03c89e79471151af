"""A Cosserat-rod statics reference for the PCC model.

The backbone is a static Kirchhoff rod (inextensible, unshearable: v = e3) with tendons,
after Rucker & Webster, "Statics and dynamics of continuum robots with general tendon
routing and external loading", IEEE T-RO 27(6), 2011. It carries the same physics as
the PCC model of :mod:`hrcr.dynamics` and :mod:`hrcr.statics`, without the
constant-curvature assumption:

* bending stiffness EI = E_P I_P + n E_S I_S per section (the stiffness of eq. 24 times
  the section length), torsional stiffness GJ (a parameter; default EI/(1 + ν) with
  ν = 0.3, i.e. round rods with J = 2I and G = E/(2(1 + ν)));
* gravity on the backbone's line density (and the cables' where
  ``cables_in_gravity``) and on the disks as point masses at their arc lengths;
* an optional dead force at the end tip;
* tendons, frictionless, each with one tension along its length.

Tendon routing (the choice this reference makes)
-------------------------------------------------
A tendon of hole angle β (from the untwisted x axis) at distance α_k in section k
follows the *hole curve* p(s) + R(s) r(s), r = α_k (cos β, sin β, 0) fixed in the
material frame, continuously between its first and last disk (Rucker & Webster's
distributed-load formulation), and ends at its section's tip disk. This is the routing
the PCC cable length l_c = Σ_k l_k − α_k θ_k cos(β_c − Φ_k) describes exactly. A chord
between the holes of consecutive disks ("straight tendons at their holes") would differ
from it, and from PCC, by the chord's sag (of order α κ² h², h the disk spacing); with
the hole curve, cables alone without gravity bend the rod into exact constant curvature
(the bending moment is constant within a section), which the tests check to 1e-9 m.

Equations
---------
Cut the rod and its tendons at s. The force and moment that the distal part (rod,
tendon pieces, disks) carries, about p(s) and in frame 0, are

    N(s) = n(s) + Σ_c f_c t_c(s),       M(s) = m(s) + Σ_c f_c (R r_c) × t_c(s),

n, m the rod's internal force and moment and t_c the unit tangent of tendon c. Tendon
ends and the tendon–rod contact are internal to that free body, so only external loads
change N and M:

    p' = R e3,   R' = R û,   N' = −ρA g,   M' = −p' × N,

N jumping by −m_D g at each disk. The curvature u (material frame) solves, pointwise,

    K u + Σ_c f_c r_c × t_c(u) = Rᵀ M,   t_c ∝ e3 + u × r_c,   K = diag(EI, EI, GJ)

(a 3 × 3 Newton solve, exact in one step when the rod does not twist). Boundary values:
p(0) = 0, R(0) = I, N(0) = F_tip + g·(mass), known because the loads are dead loads, and
M(0) = m0 unknown; the tip condition is M(L) = 0. The shooting solves M(L; m0) = 0 for
the three components of m0 by Newton's method (falling back on
:func:`scipy.optimize.root`, MINPACK ``hybr``, where Newton stalls), the ODE
with :func:`scipy.integrate.solve_ivp` (DOP853), piecewise between disks and section
ends; the Jacobian ∂M(L)/∂m0 comes from perturbed copies integrated on the same steps.
Gravity and the tip force are applied by continuation (at looser tolerances, then
polished at full load with the requested ones), from 0 to 1 in steps that shrink
when a solve fails or the backbone lands farther than ``max_jump`` of the length from
the one the steps before predict: the heavy two-section cantilever also has a looped equilibrium of
higher energy, which a full-load solve from the straight rod can reach.

Example
-------
>>> import hrcr
>>> from hrcr.cosserat import static_shape
>>> robot = hrcr.ContinuumRobot.paper_consistent(1)
>>> shape = static_shape(robot, [2.0, 0.5, 0.5])
>>> shape.converged, shape.points.shape[1]
(True, 3)
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._jit import njit

__all__ = ["CosseratError", "CosseratShape", "PCCComparison", "compare_pcc", "static_shape"]


#: load continuation: first and largest step of the load scale, Newton iterations per step
_DS_FIRST = 1 / 32
_DS_MAX = 1 / 8
_NEWTON_MAX = 6
#: largest load (|weight| + |F|)·L²/EI attempted (the continuation stalls near 600)
_ETA_MAX = 1000.0


class CosseratError(ValueError):
    """No Cosserat equilibrium found (shooting or continuation failed)."""


@njit(cache=True)
def _curvature(Mb, EI, GJ, R_t, f, u):
    """u (3,) rad/m solving K u + Σ f_c r_c × t_c(u) = Mb, into ``u``; R_t (T, 3)."""
    T = R_t.shape[0]
    # start: tangents along e3 (exact for an untwisted rod): r × e3 = (r_y, −r_x, 0)
    s0 = 0.0
    s1 = 0.0
    for c in range(T):
        s0 += f[c] * R_t[c, 1]
        s1 -= f[c] * R_t[c, 0]
    u[0] = (Mb[0] - s0) / EI
    u[1] = (Mb[1] - s1) / EI
    u[2] = Mb[2] / GJ
    scale = abs(Mb[0]) + abs(Mb[1]) + abs(Mb[2]) + abs(s0) + abs(s1) + 1e-300
    F = np.empty(3)
    J = np.empty((3, 3))
    for _ in range(30):
        F[0] = EI * u[0] - Mb[0]
        F[1] = EI * u[1] - Mb[1]
        F[2] = GJ * u[2] - Mb[2]
        for i in range(3):
            for j in range(3):
                J[i, j] = 0.0
        J[0, 0] = EI
        J[1, 1] = EI
        J[2, 2] = GJ
        for c in range(T):
            rx = R_t[c, 0]
            ry = R_t[c, 1]
            # a = e3 + u × r (r_z = 0)
            ax = -u[2] * ry
            ay = u[2] * rx
            az = 1.0 + u[0] * ry - u[1] * rx
            na = math.sqrt(ax * ax + ay * ay + az * az)
            tx = ax / na
            ty = ay / na
            tz = az / na
            # r × t
            F[0] += f[c] * (ry * tz)
            F[1] += f[c] * (-rx * tz)
            F[2] += f[c] * (rx * ty - ry * tx)
            # J += −f [r]× (I − t tᵀ) [r]× / |a|
            S = np.array([[0.0, 0.0, ry], [0.0, 0.0, -rx], [-ry, rx, 0.0]])
            P = np.eye(3)
            tv = np.array([tx, ty, tz])
            for i in range(3):
                for j in range(3):
                    P[i, j] -= tv[i] * tv[j]
            SPS = S @ P @ S
            for i in range(3):
                for j in range(3):
                    J[i, j] -= f[c] * SPS[i, j] / na
        if abs(F[0]) + abs(F[1]) + abs(F[2]) <= 1e-15 * scale:
            break
        d = np.linalg.solve(J, F)
        u[0] -= d[0]
        u[1] -= d[1]
        u[2] -= d[2]
    return u


@njit(cache=True)
def _rhs(y, EI, GJ, w, R_t, f, lam):
    """d/ds of n copies of the 18-state [p, R (row-major), N, M]; w (3,) N/m weight."""
    n = y.shape[0] // 18
    dy = np.empty_like(y)
    Mb = np.empty(3)
    u = np.empty(3)
    for k in range(n):
        o = 18 * k
        R = y[o + 3 : o + 12].reshape(3, 3)
        N = y[o + 12 : o + 15]
        M = y[o + 15 : o + 18]
        for i in range(3):
            Mb[i] = R[0, i] * M[0] + R[1, i] * M[1] + R[2, i] * M[2]
        _curvature(Mb, EI, GJ, R_t, f, u)
        # p' = R e3
        dy[o + 0] = R[0, 2]
        dy[o + 1] = R[1, 2]
        dy[o + 2] = R[2, 2]
        # R' = R û
        for i in range(3):
            dy[o + 3 + 3 * i + 0] = R[i, 1] * u[2] - R[i, 2] * u[1]
            dy[o + 3 + 3 * i + 1] = R[i, 2] * u[0] - R[i, 0] * u[2]
            dy[o + 3 + 3 * i + 2] = R[i, 0] * u[1] - R[i, 1] * u[0]
        # N' = −λ w
        dy[o + 12] = -lam * w[0]
        dy[o + 13] = -lam * w[1]
        dy[o + 14] = -lam * w[2]
        # M' = −p' × N
        px, py, pz = R[0, 2], R[1, 2], R[2, 2]
        dy[o + 15] = -(py * N[2] - pz * N[1])
        dy[o + 16] = -(pz * N[0] - px * N[2])
        dy[o + 17] = -(px * N[1] - py * N[0])
    return dy


@njit(cache=True)
def _strain(y, EI, GJ, R_t, f):
    """Curvature u (3,) rad/m of one 18-state."""
    R = y[3:12].reshape(3, 3)
    M = y[15:18]
    Mb = np.empty(3)
    for i in range(3):
        Mb[i] = R[0, i] * M[0] + R[1, i] * M[1] + R[2, i] * M[2]
    u = np.empty(3)
    _curvature(Mb, EI, GJ, R_t, f, u)
    return u


@dataclass(frozen=True)
class CosseratShape:
    """Result of :func:`static_shape`.

    Attributes
    ----------
    tip : (3,) array, m — the end tip p(L) in frame 0.
    points : (P, 3) array, m — backbone points from base to tip.
    s : (P,) array, m — their arc lengths.
    curvature : (P, 3) array, rad/m — u in the material frame (bending x, y; twist z);
        at a disk or section end, the value just proximal of it.
    base_moment, base_force : (3,) arrays, N·m, N — M(0), N(0) (frame 0), what the base
        carries (rod and tendons together).
    residual : float, N·m — |M(L)|, the shooting residual (moment left at the free tip).
    relative_residual : float — residual over the largest |M| along the rod (or the
        cables' moment, when that is larger).
    converged : bool — relative residual ≤ the requested ``tol``.
    continuation_steps : int — load steps taken (0: no gravity and no tip force).
    integrations : int — ODE solves (each of 1 or 4 copies).
    torsional_stiffness : (N,) array, N·m² — GJ used per model section.
    """

    tip: np.ndarray
    points: np.ndarray
    s: np.ndarray
    curvature: np.ndarray
    base_moment: np.ndarray
    base_force: np.ndarray
    residual: float
    relative_residual: float
    converged: bool
    continuation_steps: int
    integrations: int
    torsional_stiffness: np.ndarray

    def to_dict(self) -> dict:
        """Plain-JSON summary."""
        return {
            "tip_m": self.tip.tolist(),
            "residual_N_m": self.residual,
            "relative_residual": self.relative_residual,
            "converged": bool(self.converged),
            "continuation_steps": int(self.continuation_steps),
            "base_moment_N_m": self.base_moment.tolist(),
            "base_force_N": self.base_force.tolist(),
        }


class _Rod:
    """The rod of a robot as intervals between breakpoints (disks, section ends)."""

    def __init__(self, robot, f, tip_force, routing, torsion, poisson):
        A = robot.arrays
        L = np.asarray(A.length, dtype=np.float64)
        ends = np.concatenate([[0.0], np.cumsum(L)])
        self.length = float(ends[-1])
        g = np.asarray(A.gravity, dtype=np.float64)
        self.g = g
        EI = A.stiffness * L
        if torsion is None:
            GJ = EI / (1.0 + poisson)
        else:
            GJ = np.broadcast_to(np.asarray(torsion, dtype=np.float64), EI.shape).copy()
            if np.any(~np.isfinite(GJ)) or np.any(GJ <= 0):
                raise ValueError(f"torsion = {torsion!r} N·m² is invalid: allowed range is "
                                 "(0, inf)")
        self.GJ = GJ
        cab = robot.cable_arrays(routing)
        # breakpoints: section ends and disks (with the disk masses)
        pts = {float(e): 0.0 for e in ends}
        for k in range(L.size):
            for sd, md in zip(A.disk_s[k], A.disk_m[k], strict=True):
                if md > 0 or sd > 0:
                    x = float(ends[k] + sd)
                    key = min(pts, key=lambda v, x=x: abs(v - x))
                    if abs(key - x) <= 1e-12 * self.length:
                        pts[key] += float(md)
                    else:
                        pts[x] = float(md)
        bps = sorted(pts)
        self.breaks = np.array(bps)
        self.masses = np.array([pts[b] for b in bps])
        self.intervals = []
        for a, b in itertools.pairwise(bps):
            mid = 0.5 * (a + b)
            k = int(np.searchsorted(ends, mid) - 1)
            act = [c for c in range(cab.beta.shape[0]) if cab.first[c] <= k <= cab.sec[c]]
            R_t = np.array([[A.cab_alpha[k] * math.cos(cab.beta[c]),
                             A.cab_alpha[k] * math.sin(cab.beta[c])] for c in act]
                           ).reshape(-1, 2)
            fk = np.array([f[c] for c in act], dtype=np.float64)
            w = float(A.line_mg[k]) * g
            self.intervals.append((a, b, float(EI[k]), float(GJ[k]), w, R_t, fk))
        self.total_weight = g * (float(np.sum(A.line_mg * L)) + float(np.sum(self.masses)))
        self.tip_force = np.zeros(3) if tip_force is None else tip_force
        self.moment_scale = float(np.max(np.hypot(*_moments(cab, f).T))) if f.size else 0.0

    def load_moment(self, S, pts):
        """Moment about the base (N·m, frame 0) of the full loads placed on a backbone
        sampled as (S, pts) (arc lengths, points): the first continuation step's guess
        (the line weight lumped at each interval's chord midpoint)."""
        P = np.array([np.interp(self.breaks, S, pts[:, i]) for i in range(3)]).T
        m = np.cross(P[-1], self.tip_force)
        for x, md in zip(P, self.masses, strict=True):
            m += np.cross(x, md * self.g)
        for (a, b, _, _, w, _, _), xa, xb in zip(self.intervals, P[:-1], P[1:], strict=True):
            m += np.cross(0.5 * (xa + xb), w * (b - a))
        return m

    def base_force(self, lam):
        return lam * (self.tip_force + self.total_weight)

    def integrate(self, M0s, lam, rtol, atol, n_points=0):
        """Integrate copies (one per row of M0s (n, 3)); returns the final states (n, 18),
        and (s, y) samples of the first copy when n_points > 0."""
        from scipy.integrate import solve_ivp

        n = M0s.shape[0]
        y = np.zeros((n, 18))
        y[:, 3:12] = np.eye(3).ravel()
        y[:, 12:15] = self.base_force(lam)
        y[:, 15:18] = M0s
        y = y.ravel()
        S, Y = [0.0], [y[:18].copy()]
        for j, (a, b, EI, GJ, w, R_t, fk) in enumerate(self.intervals):
            if j > 0:  # the disk at a: N drops by its weight
                for c in range(n):
                    y[18 * c + 12 : 18 * c + 15] -= lam * self.masses[j] * self.g
            t_eval = np.linspace(a, b, n_points + 2)[1:] if n_points else None
            sol = solve_ivp(lambda s, z, EI=EI, GJ=GJ, w=w, R_t=R_t, fk=fk:
                            _rhs(z, EI, GJ, w, R_t, fk, lam),
                            (a, b), y, method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval)
            if sol.status != 0:
                raise CosseratError(f"the ODE solver failed on s in [{a:g}, {b:g}] m: "
                                    f"{sol.message}")
            y = sol.y[:, -1].copy()
            if n_points:
                S += list(sol.t)
                Y += [sol.y[:18, i].copy() for i in range(sol.t.size)]
        return y.reshape(n, 18), (np.array(S), np.array(Y))

    def curvatures(self, S, Y):
        out = np.zeros((S.size, 3))
        for i, (s, y) in enumerate(zip(S, Y, strict=True)):
            j = min(max(int(np.searchsorted(self.breaks, s, side="left")) - 1, 0),
                    len(self.intervals) - 1)
            _, _, EI, GJ, _, R_t, fk = self.intervals[j]
            out[i] = _strain(y, EI, GJ, R_t, fk)
        return out


def _moments(cab, f):
    N = cab.length.shape[0]
    mu = np.zeros((N, 2))
    for c in range(cab.beta.shape[0]):
        for k in range(cab.first[c], cab.sec[c] + 1):
            mu[k] += cab.alpha[k] * f[c] * np.array([cab.cos_beta[c], cab.sin_beta[c]])
    return mu


def static_shape(
    robot,
    tensions: Sequence[float] | np.ndarray | float = 0.0,
    tip_force: Sequence[float] | np.ndarray | None = None,
    *,
    routing: str = "through",
    torsion: float | Sequence[float] | None = None,
    poisson: float = 0.3,
    rtol: float = 1e-11,
    tol: float = 1e-11,
    max_jump: float = 0.25,
    n_points: int = 10,
) -> CosseratShape:
    """Static shape of the robot as a Cosserat (Kirchhoff) rod with tendons.

    Parameters
    ----------
    robot : ContinuumRobot
        Its model sections (arcs or not: the rod is the same) give lengths, EI, weights,
        disks, cables; ``robot.params.gravity`` the gravity vector.
    tensions : (C,) array or float, N
        Cable tensions f ≥ 0, ordered as :meth:`ContinuumRobot.cable_lengths`.
    tip_force : (3,) array, N, optional
        Dead force at the end tip (frame 0).
    routing : ``"through"`` (default) or ``"paper"`` — the cables' spans
        (:mod:`hrcr.actuation`).
    torsion : float or (N,) array, N·m², optional
        Torsional stiffness GJ per model section; default EI/(1 + poisson).
    poisson : float
        Poisson's ratio for the default GJ (0.3).
    rtol : float
        Relative tolerance of the ODE solver (DOP853); atol = rtol × 1e-3 (m, N, N·m).
    tol : float
        Shooting convergence: |M(L)| ≤ tol × the moment scale.
    max_jump : float
        Largest distance allowed between a continuation step's backbone and the one
        predicted (secant) from the steps before it, as a fraction of the robot's length
        (guards against jumping to another branch; the first step is compared with the
        straight rod).
    n_points : int
        Backbone samples inside each interval between disks (``points``).

    Returns
    -------
    CosseratShape

    Raises
    ------
    CosseratError (a ValueError)
        When the shooting or the continuation fails.
    """
    from scipy.optimize import root

    from .statics import _tensions  # the same validation as the PCC statics

    f = _tensions(robot, tensions)
    F = None
    if tip_force is not None:
        F = np.asarray(tip_force, dtype=np.float64)
        if F.shape != (3,) or not np.all(np.isfinite(F)):
            raise ValueError(f"tip_force = {tip_force!r} is invalid: allowed is 3 finite "
                             "values (N)")
    if not (0 < rtol < 1e-3 and 0 < tol < 1e-3):
        raise ValueError(f"rtol = {rtol!r}, tol = {tol!r}: allowed range is (0, 1e-3)")
    if not (isinstance(poisson, int | float) and -1 < poisson < 0.5):
        raise ValueError(f"poisson = {poisson!r} is invalid: allowed range is (-1, 0.5)")
    rod = _Rod(robot, f, F, routing, torsion, float(poisson))
    xtol = max(1e-13, min(1e-8, tol))
    atol = rtol * 1e-3
    count = [0]
    Ltot = rod.length

    acc = {"rtol": rtol, "tol": tol}  # loosened during the continuation

    def shoot(m0, lam):
        count[0] += 1
        y, _ = rod.integrate(np.asarray(m0, dtype=np.float64)[None], lam, acc["rtol"],
                             acc["rtol"] * 1e-3)
        return y[0, 15:18].copy()

    def scale_of(lam):
        return max(rod.moment_scale, lam * float(np.linalg.norm(rod.base_force(1.0))) * Ltot,
                   1e-12)

    def shoot_jac(m0, lam):
        """M(L) and ∂M(L)/∂m0 from four copies integrated on the same steps."""
        count[0] += 1
        h = 1e-6 * scale_of(lam)
        X = np.repeat(np.asarray(m0, dtype=np.float64)[None], 4, axis=0)
        X[1:] += h * np.eye(3)
        y, _ = rod.integrate(X, lam, acc["rtol"], acc["rtol"] * 1e-3)
        return y[0, 15:18].copy(), ((y[1:, 15:18] - y[0, 15:18]) / h).T

    def solve(m0, lam, fallback=True):
        """Newton's method on M(L; m0) = 0 with a backtracking line search; SciPy's
        MINPACK ``hybr`` where it stalls."""
        sc = scale_of(lam)
        tol_ = acc["tol"]
        x = np.asarray(m0, dtype=np.float64).copy()
        r, J = shoot_jac(x, lam)
        r_first = float(np.linalg.norm(r))
        for it in range(_NEWTON_MAX):
            rn = float(np.linalg.norm(r))
            if rn <= tol_ * sc:
                return x, True
            if it >= 4 and rn > 1e-3 * r_first:
                break  # not converging: let the continuation take a shorter step
            try:
                d = np.linalg.solve(J, r)
            except np.linalg.LinAlgError:
                break
            a = 1.0
            for _ls in range(4):
                r2, J2 = shoot_jac(x - a * d, lam)
                if np.linalg.norm(r2) < rn:
                    break
                a *= 0.5
            else:
                break
            x, r, J = x - a * d, r2, J2
        if not fallback:
            return x, False
        sol = root(shoot, x, args=(lam,), jac=lambda z, lam: shoot_jac(z, lam)[1],
                   method="hybr", options={"xtol": xtol, "maxfev": 100})
        r = shoot(sol.x, lam)
        return sol.x, bool(np.linalg.norm(r) <= tol_ * sc)

    def backbone(m0, lam, with_s=False):
        _, (S, Y) = rod.integrate(np.asarray(m0)[None], lam, acc["rtol"], acc["rtol"] * 1e-3,
                                  n_points=2)
        return (S, Y[:, :3]) if with_s else Y[:, :3]

    loaded = bool(np.any(rod.total_weight != 0) or (F is not None and np.any(F != 0)))
    m0 = np.zeros(3)
    steps = 0
    if loaded:
        acc.update(rtol=max(rtol, 1e-7), tol=max(tol, 1e-6))
        # steps halved while a solve fails or jumps; a small load (the straight rod's tip
        # turned by ≲ 0.5 rad, by the beam estimate (|weight| + |F|) L²/EI) in one step
        EI_min = min(iv[2] for iv in rod.intervals)
        eta = (float(np.linalg.norm(rod.total_weight)) + float(np.linalg.norm(rod.tip_force))
               ) * Ltot**2 / EI_min
        if eta > _ETA_MAX:
            raise CosseratError(
                f"the load is (|weight| + |F|)·L²/EI = {eta:.3g}: single shooting from the base "
                f"is ill-conditioned beyond about {_ETA_MAX:g} (the literal paper() backbone: "
                "10³ to 10⁴; the load continuation stalls near 600); use paper_consistent() "
                "or smaller loads")
        lam, ds = 0.0, (1.0 if eta <= 0.5 else _DS_FIRST)
        S0, P0 = backbone(m0, 0.0, with_s=True)
        m_lin = rod.load_moment(S0, P0)
        hist = [(0.0, m0.copy(), P0)]
        attempts = 0  # failed steps
        while lam < 1.0:
            lam_n = min(1.0, lam + ds)
            l2, x2, p2 = hist[-1]
            # first step: the loads' moment about the base of the unloaded rod, scaled
            guess, pred = (x2 + lam_n * m_lin, p2) if len(hist) == 1 else (x2, p2)
            if len(hist) >= 2:  # secant predictor, for m0 and for the backbone
                l1, x1, p1 = hist[-2]
                c = (lam_n - l2) / (l2 - l1)
                guess, pred = x2 + (x2 - x1) * c, p2 + (p2 - p1) * c
            try:
                x, ok = solve(guess, lam_n, fallback=ds < 0.01)
            except CosseratError:
                ok = False
            if ok:
                pts = backbone(x, lam_n)
                jump = float(np.max(np.linalg.norm(pts - pred, axis=1)))
                ok = jump <= max_jump * Ltot
            if ok:
                lam, m0 = lam_n, x
                hist.append((lam, x.copy(), pts))
                steps += 1
                ds = min(_DS_MAX, 2.0 * ds)
            else:
                ds *= 0.5
                attempts += 1
                if ds < 2.5e-4 or attempts > 100:
                    raise CosseratError(
                        f"no Cosserat equilibrium found: the load continuation stalled at "
                        f"scale {lam:.4g} (step {ds:.2g}). The load is (|weight| + |F|)·L²/EI "
                        f"= {eta:.3g}; single shooting from the base grows ill-conditioned "
                        "beyond about 100 (the literal paper() backbone: 10³ to 10⁴): try "
                        "smaller loads, paper_consistent(), or a larger max_jump")
        acc.update(rtol=rtol, tol=tol)  # polish at full accuracy
        m0, ok = solve(m0, 1.0)
        if not ok:
            raise CosseratError("no Cosserat equilibrium found: the shooting did not reach "
                                f"tol = {tol:g} at full load; try a larger tol or rtol")
    y, (S, Y) = rod.integrate(m0[None], 1.0, rtol, atol, n_points=n_points)
    res = float(np.linalg.norm(y[0, 15:18]))
    Mmax = float(np.max(np.linalg.norm(Y[:, 15:18], axis=1))) if loaded else 0.0
    sc = max(Mmax, rod.moment_scale, 1e-300)
    return CosseratShape(
        tip=y[0, :3].copy(),
        points=Y[:, :3].copy(),
        s=S,
        curvature=rod.curvatures(S, Y),
        base_moment=m0.copy(),
        base_force=rod.base_force(1.0),
        residual=res,
        relative_residual=res / sc,
        converged=res <= tol * max(scale_of(1.0), sc) or res == 0.0,
        continuation_steps=steps,
        integrations=count[0] + 1,
        torsional_stiffness=rod.GJ.copy(),
    )


# --- how good is PCC ---------------------------------------------------------------------


@dataclass(frozen=True)
class PCCComparison:
    """Result of :func:`compare_pcc`: PCC tips with k arcs per section against the
    Cosserat rod's.

    Attributes
    ----------
    arcs : tuple of int — the k compared (arcs per physical section).
    pcc_tips : (K, 3) array, m — PCC equilibrium tip for each k.
    cosserat_tip : (3,) array, m
    errors : (K,) array, m — |PCC tip − Cosserat tip|.
    length : float, m — total backbone length (for the % figures).
    pcc_backbones : list of (P_k, 3) arrays, m — PCC backbone of each k.
    cosserat : CosseratShape
    pcc_stable : (K,) bool array — the PCC equilibria's stability flags.
    """

    arcs: tuple[int, ...]
    pcc_tips: np.ndarray
    cosserat_tip: np.ndarray
    errors: np.ndarray
    length: float
    pcc_backbones: list
    cosserat: CosseratShape
    pcc_stable: np.ndarray

    @property
    def errors_percent(self) -> np.ndarray:
        """Tip errors in % of the backbone length, (K,)."""
        return 100.0 * self.errors / self.length

    @property
    def max_twist(self) -> float:
        """Largest |u_z| of the rod, rad/m: PCC arcs cannot twist, so under loads that
        twist the rod (out-of-plane forces on a bent robot) refining the arcs converges to
        the rod with GJ → ∞, not to this one (:func:`static_shape`'s ``torsion``)."""
        return float(np.max(np.abs(self.cosserat.curvature[:, 2])))

    def to_dict(self) -> dict:
        """Plain-JSON summary (what ``hrcr validate --json`` prints)."""
        return {
            "length_m": self.length,
            "cosserat_tip_m": self.cosserat_tip.tolist(),
            "cosserat_relative_residual": self.cosserat.relative_residual,
            "cosserat_max_twist_rad_m": self.max_twist,
            "rows": [
                {"arcs_per_section": k, "pcc_tip_m": t.tolist(), "error_mm": 1e3 * e,
                 "error_percent_of_length": ep, "pcc_stable": bool(st)}
                for k, t, e, ep, st in zip(self.arcs, self.pcc_tips, self.errors,
                                           self.errors_percent, self.pcc_stable, strict=True)
            ],
        }

    def table(self) -> str:
        """The convergence table as text (mm and % of length)."""
        lines = [f"{'arcs/section':>12} {'tip error (mm)':>15} {'% of length':>12}"]
        for k, e, ep in zip(self.arcs, self.errors, self.errors_percent, strict=True):
            lines.append(f"{k:>12d} {1e3 * e:>15.3f} {ep:>12.3f}")
        return "\n".join(lines)


def compare_pcc(
    params,
    tensions: Sequence[float] | np.ndarray | float = 0.0,
    tip_force: Sequence[float] | np.ndarray | None = None,
    *,
    arcs: Sequence[int] = (1, 2, 5, 10),
    routing: str = "through",
    **cosserat_options,
) -> PCCComparison:
    """How far the PCC statics are from the Cosserat rod, for k arcs per section.

    Parameters
    ----------
    params : RobotParams — the robot (its arcs, if any, are replaced by each k).
    tensions : (C,) array or float, N; tip_force : (3,) array, N, optional.
    arcs : sequence of int — the arcs per section to compare (default 1, 2, 5, 10).
    routing : ``"through"`` or ``"paper"``.
    **cosserat_options : passed to :func:`static_shape` (e.g. ``torsion``, GJ in N·m²).

    Returns
    -------
    PCCComparison

    Notes
    -----
    PCC arcs bend without twisting. Where the loads twist the rod (a tip force out of the
    plane of a bent robot, say), the error of k arcs does not vanish as k grows unless
    the rod is torsionally stiff: for ``paper_consistent(2)`` with tensions
    (3, ½, ½, ½, 2, ½) N and a 0.05 N lateral tip force, 10 arcs per section are 49 mm
    from the rod with the default GJ = EI/1.3 (twist up to 4 rad/m) and 1.5 mm from one
    with GJ = 100 EI. :attr:`PCCComparison.max_twist` reports the twist.

    Example
    -------
    >>> from dataclasses import replace
    >>> from hrcr.params import paper_consistent
    >>> from hrcr.cosserat import compare_pcc
    >>> p = replace(paper_consistent(1), gravity=(0.0, 0.0, 0.0))
    >>> c = compare_pcc(p, [2.0, 0.5, 0.5], arcs=(1,))
    >>> bool(c.errors[0] < 1e-9)  # cables alone: PCC is exact
    True
    """
    from .robot import ContinuumRobot
    from .statics import equilibrium

    ks = tuple(int(k) for k in arcs)
    if not ks or any(k < 1 for k in ks):
        raise ValueError(f"arcs = {arcs!r} is invalid: allowed are integers >= 1")
    base = params.with_arcs(1)
    shape = static_shape(ContinuumRobot(base), tensions, tip_force, routing=routing,
                         **cosserat_options)
    tips, bbs, stab = [], [], []
    for k in ks:
        rob = ContinuumRobot(base.with_arcs(k))
        eq = equilibrium(rob, tensions, tip_force=tip_force, routing=routing)
        tips.append(eq.tip)
        bbs.append(rob.backbone(eq.q, max(2, 40 // k)))
        stab.append(eq.stable)
    tips = np.array(tips)
    return PCCComparison(
        arcs=ks,
        pcc_tips=tips,
        cosserat_tip=shape.tip,
        errors=np.linalg.norm(tips - shape.tip, axis=1),
        length=float(sum(s.length for s in base.sections)),
        pcc_backbones=bbs,
        cosserat=shape,
        pcc_stable=np.array(stab),
    )
