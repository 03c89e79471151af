"""Closed-loop simulation: plant + controller, integrated together, one entry point.

``simulate(robot, controller, reference, t_final=..., dt=...)`` returns a
:class:`Result`. The default integrator is a compiled fixed-step RK4 in which the
plant, the controller's model and its outer law run in one compiled loop (no Python
per stage); the controller's states (PID integral, SMC boundary layer) are integrated
with the plant. ``method="adaptive"`` uses SciPy's DOP853 (tolerances ``rtol``/``atol``)
as a reference solution.

Default step: each controller's ``default_dt``, 5 ms, with the kink refinement of
:func:`simulate` for the SMC's saturation and the FLC's min/max switching. On the paper's step study
every controller then agrees with an adaptive DOP853 solution at rtol = 1e-10 to better
than 1e-6 rad in all joints (``benchmarks/bench_simulate.py`` checks this).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .controllers._laws import outer_law
from .controllers.base import Controller
from .dynamics.model import cho_solve_ws, eval_fast_ws, make_fast_workspace
from .result import Result
from .robot import ContinuumRobot
from .trajectories import Reference

__all__ = ["DivergenceError", "Result", "simulate"]

DEFAULT_QD_BOUND = 1e3  # rad/s

_STATUS = {
    1: "a non-finite state",
    2: "|q̇| beyond the bound",
    3: "a mass matrix that is not positive definite",
}


class DivergenceError(RuntimeError):
    """The simulation diverged; the message says when (s), which coordinate and why."""

    def __init__(self, message: str, t: float, coordinate: str) -> None:
        super().__init__(message)
        self.t = t
        self.coordinate = coordinate


def coordinate_names(n_sections: int) -> list[str]:
    """['theta1', 'phi1', …, 'thetaN', 'phiN']."""
    return [f"{a}{i}" for i in range(1, n_sections + 1) for a in ("theta", "phi")]


# --- compiled closed loop ------------------------------------------------------------


@njit(cache=True)
def _stage(kind, g, Ac, Ap, same, q, qd, z, ref, ir, tau_lo, tau_hi, W, qdd, zdot, tau):
    """One evaluation of the closed loop: τ from the controller, q̈ from the plant.

    The reference is ``ref[ir]`` = (q_d, q̇_d, q̈_d). Returns (ok, regime): ok is False
    when a mass matrix is not positive definite; regime identifies the controller's
    smooth piece (see :func:`hrcr.controllers._laws.outer_law`).
    """
    wsc, wsp, Mc, hc, Gc, Mp, hp, Gp, e, ed, a, rqdd = W
    n = q.shape[0]
    eval_fast_ws(q, qd, Ac, Mc, hc, Gc, wsc)
    for j in range(n):
        e[j] = ref[ir, 0, j] - q[j]
        ed[j] = ref[ir, 1, j] - qd[j]
        rqdd[j] = ref[ir, 2, j]
    regime = outer_law(kind, g, e, ed, rqdd, z, a, zdot)
    clipped = False
    for r in range(n):
        acc = hc[r] + Gc[r] + Ac.damping[r] * qd[r]
        for c in range(n):
            acc += Mc[r, c] * a[c]
        if acc > tau_hi[r]:
            acc = tau_hi[r]
            clipped = True
        elif acc < tau_lo[r]:
            acc = tau_lo[r]
            clipped = True
        tau[r] = acc
    if clipped:
        regime = regime * 31 + 7
    if same and not clipped:
        # plant = controller model: the same M, h, G (evaluated once per stage)
        for r in range(n):
            qdd[r] = tau[r] - hc[r] - Gc[r] - Ac.damping[r] * qd[r]
        return cho_solve_ws(Mc, qdd, wsc[12]), regime
    if same:
        Mq, hq, Gq = Mc, hc, Gc
    else:
        eval_fast_ws(q, qd, Ap, Mp, hp, Gp, wsp)
        Mq, hq, Gq = Mp, hp, Gp
    for r in range(n):
        qdd[r] = tau[r] - hq[r] - Gq[r] - Ap.damping[r] * qd[r]
    return cho_solve_ws(Mq, qdd, wsp[12]), regime


@njit(cache=True)
def _rk4_step(kind, g, Ac, Ap, same, q, qd, z, ref, i0, di, h, tau_lo, tau_hi, W, K, out, tau):
    """One RK4 step of size h from (q, q̇, z) at reference index i0 (midpoint i0 + di, end
    i0 + 2·di); the new state goes to ``out`` = (q, q̇, z). Returns (ok, regime_changed)."""
    k1v, k2v, k3v, k4v, k1z, k2z, k3z, k4z, tq, tv, tz, tau_dummy = K
    qn, qdn, zn = out
    n = q.shape[0]
    nz = z.shape[0]
    ok1, r1 = _stage(kind, g, Ac, Ap, same, q, qd, z, ref, i0, tau_lo, tau_hi, W, k1v, k1z, tau)
    h2 = 0.5 * h
    for j in range(n):
        tq[j] = q[j] + h2 * qd[j]
        tv[j] = qd[j] + h2 * k1v[j]
    for j in range(nz):
        tz[j] = z[j] + h2 * k1z[j]
    ok2, r2 = _stage(kind, g, Ac, Ap, same, tq, tv, tz, ref, i0 + di, tau_lo, tau_hi, W, k2v,
                     k2z, tau_dummy)
    for j in range(n):
        k2q = tv[j]
        tq[j] = q[j] + h2 * k2q
        tv[j] = qd[j] + h2 * k2v[j]
        qn[j] = qd[j] + 2.0 * k2q  # running sum of the q̇ stages
    for j in range(nz):
        tz[j] = z[j] + h2 * k2z[j]
    ok3, r3 = _stage(kind, g, Ac, Ap, same, tq, tv, tz, ref, i0 + di, tau_lo, tau_hi, W, k3v,
                     k3z, tau_dummy)
    for j in range(n):
        k3q = tv[j]
        tq[j] = q[j] + h * k3q
        tv[j] = qd[j] + h * k3v[j]
        qn[j] += 2.0 * k3q
    for j in range(nz):
        tz[j] = z[j] + h * k3z[j]
    ok4, r4 = _stage(kind, g, Ac, Ap, same, tq, tv, tz, ref, i0 + 2 * di, tau_lo, tau_hi, W,
                     k4v, k4z, tau_dummy)
    for j in range(n):
        qn[j] = q[j] + h / 6.0 * (qn[j] + tv[j])
        qdn[j] = qd[j] + h / 6.0 * (k1v[j] + 2.0 * k2v[j] + 2.0 * k3v[j] + k4v[j])
    for j in range(nz):
        zn[j] = z[j] + h / 6.0 * (k1z[j] + 2.0 * k2z[j] + 2.0 * k3z[j] + k4z[j])
    return ok1 and ok2 and ok3 and ok4, not (r1 == r2 and r2 == r3 and r3 == r4)


@njit(cache=True)
def _rk4_loop(kind, g, Ac, Ap, same, q0, qd0, z0, ref, dt, nsteps, save_every,
              tau_lo, tau_hi, qd_bound, m):
    """Fixed-step RK4 of (q, q̇, z) with refinement at the controller's kinks.

    ``ref`` is (2·m·nsteps + 1, 3, n): the reference every dt/(2m). A step whose four
    stages do not all lie on the same smooth piece of the control law (a saturation
    switching, a fuzzy set boundary crossed: see ``outer_law``'s regime) is redone as m
    substeps, so the O(h²) error of a kink inside a step shrinks by m². Returns
    (Q, QD, Z, TAU, status, fail_step, fail_coord, n_refined).
    """
    n = q0.shape[0]
    nz = z0.shape[0]
    W = (make_fast_workspace(n), make_fast_workspace(n), np.empty((n, n)), np.empty(n), np.empty(n),
         np.empty((n, n)), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n),
         np.empty(n))
    K = (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(nz), np.empty(nz),
         np.empty(nz), np.empty(nz), np.empty(n), np.empty(n), np.empty(nz), np.empty(n))
    S = nsteps // save_every + 1
    Q = np.empty((S, n))
    QD = np.empty((S, n))
    Z = np.empty((S, nz))
    TAU = np.empty((S, n))
    q = q0.copy()
    qd = qd0.copy()
    z = z0.copy()
    out = (np.empty(n), np.empty(n), np.empty(nz))
    sub = (np.empty(n), np.empty(n), np.empty(nz))
    tau = np.empty(n)
    tau_sub = np.empty(n)
    si = 0
    refined = 0
    for k in range(nsteps + 1):
        i0 = 2 * m * k
        if k == nsteps:
            ok, _ = _stage(kind, g, Ac, Ap, same, q, qd, z, ref, i0, tau_lo, tau_hi, W,
                           K[0], K[4], tau)
            if not ok:
                return Q[:si], QD[:si], Z[:si], TAU[:si], 3, k, 0, refined
            if k % save_every == 0:
                Q[si] = q
                QD[si] = qd
                Z[si] = z
                TAU[si] = tau
                si += 1
            break
        ok, changed = _rk4_step(kind, g, Ac, Ap, same, q, qd, z, ref, i0, m, dt, tau_lo,
                                tau_hi, W, K, out, tau)
        if not ok:
            return Q[:si], QD[:si], Z[:si], TAU[:si], 3, k, 0, refined
        if k % save_every == 0:
            Q[si] = q
            QD[si] = qd
            Z[si] = z
            TAU[si] = tau
            si += 1
        if changed and m > 1:
            refined += 1
            qs, qds, zs = sub
            qs[:] = q
            qds[:] = qd
            zs[:] = z
            for j in range(m):
                ok, _ = _rk4_step(kind, g, Ac, Ap, same, qs, qds, zs, ref, i0 + 2 * j, 1,
                                  dt / m, tau_lo, tau_hi, W, K, out, tau_sub)
                if not ok:
                    return Q[:si], QD[:si], Z[:si], TAU[:si], 3, k, 0, refined
                qs[:] = out[0]
                qds[:] = out[1]
                zs[:] = out[2]
            q[:] = qs
            qd[:] = qds
            z[:] = zs
        else:
            q[:] = out[0]
            qd[:] = out[1]
            z[:] = out[2]
        for j in range(n):
            if not (math.isfinite(q[j]) and math.isfinite(qd[j])):
                return Q[:si], QD[:si], Z[:si], TAU[:si], 1, k + 1, j, refined
            if abs(qd[j]) > qd_bound:
                return Q[:si], QD[:si], Z[:si], TAU[:si], 2, k + 1, j, refined
        for j in range(nz):
            if not math.isfinite(z[j]):
                return Q[:si], QD[:si], Z[:si], TAU[:si], 1, k + 1, n + j, refined
    return Q[:si], QD[:si], Z[:si], TAU[:si], 0, nsteps, 0, refined


@njit(cache=True)
def _rhs(kind, g, Ac, Ap, same, y, n, nz, rq, rqd, rqdd, tau_lo, tau_hi):
    W = (make_fast_workspace(n), make_fast_workspace(n), np.empty((n, n)), np.empty(n), np.empty(n),
         np.empty((n, n)), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n),
         np.empty(n))
    ref = np.empty((1, 3, n))
    ref[0, 0] = rq
    ref[0, 1] = rqd
    ref[0, 2] = rqdd
    out = np.empty(2 * n + nz)
    qdd = np.empty(n)
    zdot = np.empty(nz)
    tau = np.empty(n)
    ok, _ = _stage(kind, g, Ac, Ap, same, y[:n].copy(), y[n:2 * n].copy(), y[2 * n:].copy(),
                   ref, 0, tau_lo, tau_hi, W, qdd, zdot, tau)
    out[:n] = y[n:2 * n]
    out[n:2 * n] = qdd
    out[2 * n:] = zdot
    return out, tau, ok


# --- entry point ---------------------------------------------------------------------


def _limits(torque_limit, n: int) -> tuple[np.ndarray, np.ndarray]:
    if torque_limit is None:
        return np.full(n, -np.inf), np.full(n, np.inf)
    lim = np.asarray(torque_limit, dtype=np.float64)
    lim = np.full(n, float(lim)) if lim.ndim == 0 else lim
    if lim.shape != (n,) or np.any(~(lim > 0)):
        raise ValueError(
            f"torque_limit = {np.asarray(torque_limit).tolist()} is invalid: allowed is a "
            f"positive scalar or ({n},) positive values (N·m)"
        )
    return -lim, lim


def simulate(
    robot: ContinuumRobot,
    controller: Controller,
    reference: Reference,
    *,
    t_final: float,
    dt: float | None = None,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
    method: str = "rk4",
    rtol: float = 1e-10,
    atol: float = 1e-12,
    torque_limit: float | np.ndarray | None = None,
    qd_bound: float = DEFAULT_QD_BOUND,
    save_every: int = 1,
    refine: int = 8,
    meta: dict | None = None,
) -> Result:
    """Simulate the closed loop of ``robot`` (the plant) under ``controller``.

    Parameters
    ----------
    robot : ContinuumRobot
        The plant.
    controller : Controller
        The controller, with its own model (``controller.model``).
    reference : Reference
        Desired q_d(t), q̇_d(t), q̈_d(t) (see :mod:`hrcr.trajectories`).
    t_final : float
        Duration, s (> 0).
    dt : float, optional
        RK4 step, s; default: the controller's ``default_dt`` (chosen so that the paper's
        step study agrees with an adaptive DOP853 solution at rtol 1e-10 to 1e-6 rad);
        with ``method="adaptive"``, the output sampling.
    q0, qd0 : (2N,) arrays, optional
        Initial state (default: the reference at t = 0 for q, zero for q̇).
    method : {"rk4", "adaptive"}
        Compiled fixed-step RK4, or SciPy DOP853 with ``rtol``/``atol``.
    torque_limit : float or (2N,) array, optional
        Symmetric saturation of τ, N·m.
    qd_bound : float
        |q̇| above this (rad/s) counts as divergence.
    save_every : int
        Keep every k-th RK4 step.
    refine : int
        Substeps (1–64) for an RK4 step across which the control law changes its smooth
        piece (saturation in the SMC, set boundaries in the FLC): the kink's O(h²)
        error shrinks by refine². 1 disables.
    meta : dict, optional
        Extra metadata stored in the result (scenario name, ...).

    Returns
    -------
    Result

    Raises
    ------
    DivergenceError
        On a non-finite state, |q̇| > ``qd_bound`` or a non-SPD mass matrix, naming the
        time and the coordinate.
    """
    n = robot.n_q
    if controller.n_q != n:
        raise ValueError(f"controller acts on {controller.n_q} coordinates, the robot has {n}")
    if not (isinstance(t_final, int | float) and math.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final = {t_final!r} is invalid: allowed range is (0, inf) s")
    if dt is None:
        dt = controller.default_dt
    if not (isinstance(refine, int) and 1 <= refine <= 64):
        raise ValueError(f"refine = {refine!r} is invalid: allowed range is integers 1..64")
    if not (isinstance(dt, int | float) and math.isfinite(dt) and 0 < dt <= t_final):
        raise ValueError(f"dt = {dt!r} is invalid: allowed range is (0, t_final] s")
    if not (isinstance(save_every, int) and save_every >= 1):
        raise ValueError(f"save_every = {save_every!r} is invalid: allowed range is >= 1")
    if method not in ("rk4", "adaptive"):
        raise ValueError(f"method = {method!r} is invalid: allowed are 'rk4', 'adaptive'")
    nsteps = int(round(t_final / dt))
    if abs(nsteps * dt - t_final) > 1e-9 * t_final:
        raise ValueError(f"t_final = {t_final} is not a multiple of dt = {dt}")
    r0 = reference.evaluate(np.array([0.0]))
    q0 = r0[0][0].copy() if q0 is None else np.asarray(q0, dtype=np.float64)
    qd0 = np.zeros(n) if qd0 is None else np.asarray(qd0, dtype=np.float64)
    for name, v in (("q0", q0), ("qd0", qd0)):
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise ValueError(f"{name} = {v.tolist()} is invalid: allowed is ({n},) finite values")
    z0 = controller.initial_state()
    lo, hi = _limits(torque_limit, n)
    same = controller.model is robot or controller.model.params == robot.params
    g = controller.packed()
    names = coordinate_names(robot.n_sections)

    if method == "rk4":
        m = int(refine)
        th = np.arange(2 * m * nsteps + 1) * (0.5 * dt / m)
        th[-1] = min(th[-1], t_final)
        rq, rqd, rqdd = reference.evaluate(th)
        ref = np.ascontiguousarray(np.stack([rq, rqd, rqdd], axis=1))
        Q, QD, Z, TAU, status, kfail, jfail, n_refined = _rk4_loop(
            controller.kind, g, controller.model.arrays, robot.arrays, same, q0, qd0, z0, ref,
            float(dt), nsteps, save_every, lo, hi, float(qd_bound), m,
        )
        if status:
            t_fail = kfail * dt
            states = [f"{s}_{c}" for s in controller.state_names for c in names]
            if status == 3:
                coord = "mass matrix"
                where = ""
            else:
                coord = names[jfail] if jfail < n else states[jfail - n]
                where = f" in {coord}"
            raise DivergenceError(
                f"simulation diverged at t = {t_fail:.6g} s: {_STATUS[status]}{where}"
                f" (controller {controller.name})",
                t_fail,
                coord,
            )
        t = np.arange(Q.shape[0]) * dt * save_every
        sel = slice(0, None, 2 * m * save_every)
        q_ref, qd_ref, qdd_ref = rq[sel], rqd[sel], rqdd[sel]
    else:
        Q, QD, Z, TAU, t = _adaptive(robot, controller, reference, q0, qd0, z0, lo, hi, same,
                                     t_final, dt * save_every, rtol, atol, qd_bound, names)
        q_ref, qd_ref, qdd_ref = reference.evaluate(t)
    tips = robot.section_tips(Q)
    info = {
        "controller": controller.describe(),
        "integrator": {"method": method, "dt_s": dt, "rtol": rtol, "atol": atol}
        if method == "adaptive"
        else {"method": "rk4", "dt_s": dt, "refine": refine, "refined_steps": int(n_refined)},
        "same_model": bool(same),
        "torque_limit": None if torque_limit is None else hi.tolist(),
        "t_final_s": t_final,
    }
    info.update(meta or {})
    info["reference"] = reference.describe()
    state_names = [f"{s}_{c}" for s in controller.state_names for c in names]
    path = getattr(reference, "path", None)
    return Result(
        t=t, q=Q, qd=QD, q_ref=q_ref, qd_ref=qd_ref, qdd_ref=qdd_ref, tau=TAU, states=Z,
        tips=tips, state_names=state_names, coordinates=names, meta=info,
        tip_ref=None if path is None else path.evaluate(t)[0],
    )


def _adaptive(robot, controller, reference, q0, qd0, z0, lo, hi, same, t_final, dt_out, rtol,
              atol, qd_bound, names):
    from scipy.integrate import solve_ivp

    n = robot.n_q
    nz = z0.shape[0]
    g = controller.packed()
    Ac, Ap = controller.model.arrays, robot.arrays

    def f(t, y):
        rq, rqd, rqdd = (a[0] for a in reference.evaluate(np.array([t])))
        out, _, ok = _rhs(controller.kind, g, Ac, Ap, same, y, n, nz, rq, rqd, rqdd, lo, hi)
        if not ok:
            raise DivergenceError(f"simulation diverged at t = {t:.6g} s: "
                                  f"{_STATUS[3]}", t, "mass matrix")
        bad = ~np.isfinite(out)
        if np.any(bad):
            j = int(np.argmax(bad)) % n
            raise DivergenceError(f"simulation diverged at t = {t:.6g} s: "
                                  f"{_STATUS[1]} in {names[j]}", t, names[j])
        return out

    t_eval = np.linspace(0.0, t_final, int(round(t_final / dt_out)) + 1)
    sol = solve_ivp(f, (0.0, t_final), np.concatenate([q0, qd0, z0]), method="DOP853",
                    t_eval=t_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise DivergenceError(f"adaptive integration failed: {sol.message}", sol.t[-1], "all")
    Y = sol.y.T
    Q, QD, Z = Y[:, :n], Y[:, n:2 * n], Y[:, 2 * n:]
    bad = np.abs(QD) > qd_bound
    if np.any(bad):
        k, j = np.argwhere(bad)[0]
        raise DivergenceError(
            f"simulation diverged at t = {sol.t[k]:.6g} s: |q̇| beyond the bound in {names[j]}",
            sol.t[k], names[j])
    TAU = np.empty_like(Q)
    rq, rqd, rqdd = reference.evaluate(sol.t)
    for k in range(len(sol.t)):
        _, TAU[k], _ = _rhs(controller.kind, g, Ac, Ap, same, Y[k], n, nz, rq[k], rqd[k],
                            rqdd[k], lo, hi)
    return Q, QD, Z, TAU, sol.t
