"""Closed-loop simulation: plant + controller, integrated together, one entry point.

``simulate(robot, controller, reference, t_final=..., dt=...)`` returns a
:class:`~hrcr.result.Result`; ``simulate_batch`` runs many variants on numba's thread
count of threads, each in the same compiled loop (which releases the GIL). The plant is

    M(q)q̈ + V(q, q̇)q̇ + G(q) + Dq̇ = τ_act + Σ_k J_kᵀ(q) F_k(t) + τ_d(t)

and every evaluation of the closed loop passes through named stages:

1. **reference** — q_d, q̇_d, q̈_d at the stage's time (precomputed on the step grid);
2. **sensor** — what the controller sees (:mod:`hrcr.sensors`: ideal, or sampled with
   noise and delay);
3. **controller** — τ from the controller's compiled law, with its own model's M̂, V̂q̇, Ĝ
   (:mod:`hrcr.controllers.law`);
4. **actuation** — τ clipped to the torque limits;
5. **loads** — point forces, tip payload and disturbances (:mod:`hrcr.loads`);
6. **plant** — q̈ from the plant's model by a Cholesky solve.

The default integrator is a compiled fixed-step RK4 in which all of that runs in one
compiled loop (no Python per stage); the controller's states (PID integral, SMC boundary
layer) are integrated with the plant. ``method="dopri5"`` integrates the same loop with a
compiled adaptive Dormand–Prince 5(4) (:mod:`hrcr._dopri5`; continuous-time controllers;
what the mismatch sweeps use), ``method="adaptive"`` with SciPy's DOP853 (tolerances
``rtol``/``atol``, an evaluation and wall-time budget) as a reference solution.

Default step: each controller's ``default_dt``, 10 ms, with the kink refinement of
:func:`simulate` for the SMC's saturation and the FLC's min/max switching. On the paper's
step study every controller then agrees with an adaptive DOP853 solution at rtol = 1e-10
to better than 1e-6 rad in all joints (PID ~8e-8, SMC ~1.2e-7, FLC ~3e-7 rad;
``benchmarks/bench_simulate.py`` checks this). On the §7.2 paths PID and FLC stay below
2e-8 rad; the SMC reaches ~4e-6 rad there (~5e-7 at 5 ms), from its first 0.1 s, where
the thin initial boundary layer makes its gain μ/δ(0) = 90 1/s. The paper's scenario files
set 5 ms (``dt_s``), the step ``hrcr reproduce``'s numbers were computed with.

A run diverges — :class:`DivergenceError`, or a result with ``status = "diverged"`` in a
batch — on a non-finite state, |q̇| > ``qd_bound``, |θ| > ``q_bound`` (the bending
coordinates; φ is periodic), |τ| > ``tau_bound`` or a mass matrix that is not positive
definite; the message says when, which coordinate and why.
"""

from __future__ import annotations

import math
import numbers
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numba
import numpy as np

from ._borrow import unowned
from ._jit import compiled_only, njit
from .actuation import (
    Actuation,
    allocate_ws,
    cable_torque_ws,
    lengths_speeds_batch,
    make_allocate_workspace,
    regular_map,
)
from .controllers.base import Controller
from .controllers.dob import DOBArrays, no_dob
from .controllers.law import lazy_law
from .controllers.python import PythonController
from .dynamics.model import cho_solve_ws, cholesky_work, eval_fast_ws, make_fast_workspace
from .kinematics import chain, chain_buffers, point
from .loads import LoadArrays, describe_loads, pack_loads, profile_eval
from .result import Result
from .robot import ContinuumRobot
from .sensors import Sensor, SensorArrays
from .trajectories import Reference

__all__ = ["DivergenceError", "Result", "simulate", "simulate_batch"]

# the loop receives the control law as a first-class function (numba calls the feature
# experimental; hrcr tests it): no console warning when it compiles
warnings.filterwarnings("ignore", message="First-class function type feature is experimental")

#: |q̇| above this (rad/s) is divergence
DEFAULT_QD_BOUND = 1e3
#: |θ| above this (rad) is divergence: two full loops of a section, far beyond any PCC arc
DEFAULT_Q_BOUND = 4.0 * math.pi
#: |τ| above this (N·m) is divergence (the paper's runs stay below 1e3 N·m; a PID with
#: K_p = 1e6 1/s² on its 80° step needs ~1e7)
DEFAULT_TAU_BOUND = 1e8
#: the kink refinement of a step (substeps) and the bytes a batch may allocate, by default
DEFAULT_REFINE = 8
DEFAULT_BATCH_MEMORY = 8 * 1024**3
#: the most memory (bytes) one run may allocate for its grids and outputs
DEFAULT_MEMORY_LIMIT = 2 * 1024**3

_STATUS = {
    1: "a non-finite state",
    2: "|q̇| beyond the bound",
    3: "a mass matrix that is not positive definite",
    4: "|q| beyond the bound",
    5: "|τ| beyond the bound",
    6: "a non-finite torque",
    7: "more than max_evaluations closed-loop evaluations (stiff or diverging)",
    9: "a step below its minimum size (stiff, or a jump the error control cannot pass)",
}


class DivergenceError(RuntimeError):
    """The simulation diverged; the message says when (s), which coordinate and why."""

    def __init__(self, message: str, t: float, coordinate: str) -> None:
        super().__init__(message)
        self.t = t
        self.coordinate = coordinate


def coordinate_names(n_sections: int, coordinates: str = "angles") -> list[str]:
    """['theta1', 'phi1', …, 'thetaN', 'phiN'], or ['kx1', 'ky1', …] in curvature
    coordinates."""
    pair = ("kx", "ky") if coordinates == "curvature" else ("theta", "phi")
    return [f"{a}{i}" for i in range(1, n_sections + 1) for a in pair]


class Limits(NamedTuple):
    """Actuation limits and divergence bounds for the compiled loop."""

    tau_lo: np.ndarray  # (n,) N·m
    tau_hi: np.ndarray  # (n,) N·m
    bounded: np.ndarray  # (n,) 1 where |q| is bounded (θ), 0 where periodic (φ)
    q_bound: float  # rad
    qd_bound: float  # rad/s
    tau_bound: float  # N·m


class Work(NamedTuple):
    """Work arrays of one closed loop (allocated once per run)."""

    wsc: np.ndarray  # the controller model's work space (make_fast_workspace)
    wsp: np.ndarray  # the plant's
    Mc: np.ndarray
    hc: np.ndarray
    Gc: np.ndarray
    Mp: np.ndarray
    hp: np.ndarray
    Gp: np.ndarray
    law_work: np.ndarray
    rq: np.ndarray
    rqd: np.ndarray
    rqdd: np.ndarray
    fext: np.ndarray
    vec: np.ndarray
    dvec: np.ndarray
    x: np.ndarray
    J: np.ndarray
    Jd: np.ndarray
    scratch: np.ndarray
    chain: tuple
    f: np.ndarray  # (C,) N — the stage's (or the held) tensions
    f_save: np.ndarray  # (C,) N — the first stage's, for the saved row
    tau_app: np.ndarray  # (n,) N·m — generalised force of held tensions
    tau_save: np.ndarray  # (n,) N·m — the first stage's applied τ, for the saved row
    mu: np.ndarray  # (N, 2) section moments
    alloc: tuple  # allocation work arrays
    dob_r: np.ndarray  # (n,) N·m — the disturbance observer's estimate d̂
    dob_v: np.ndarray  # (n,) — Ṁ̂q̇
    dob_q: np.ndarray  # (n,) — a displaced configuration
    dob_M: np.ndarray  # (n, n)
    dob_h: np.ndarray  # (n,)
    dob_G: np.ndarray  # (n,)
    dob_ws: np.ndarray  # model work space of the observer
    yq: np.ndarray  # (n_c,) rad — the controller's coordinates of the plant's q (proj)
    yqd: np.ndarray  # (n_c,) rad/s — … and of q̇
    tau_p: np.ndarray  # (n,) N·m — the controller's τ on the plant's coordinates (Pᵀτ)


def _make_work(n: int, nc: int, C: int) -> Work:
    """Work arrays for a plant of n coordinates under a controller of nc (= n unless the
    plant has more arcs) and C cables. Built here in Python, not compiled: a compiled
    constructor of three dozen arrays took seconds to compile and saves microseconds."""
    N, Nc = n // 2, nc // 2
    e, z = np.empty, np.zeros
    return Work(make_fast_workspace(nc), make_fast_workspace(n), e((nc, nc)), e(nc), e(nc),
                e((n, n)), e(n), e(n), e(max(4 * nc, 8)), e(nc), e(nc), e(nc), e(n), e(3),
                e(n), e(3), z((3, n)), z((3, n)), e(21), chain_buffers(N), z(C), z(C), z(nc),
                z(nc), z((Nc, 2)), make_allocate_workspace(Nc, C), z(nc), z(nc), z(nc),
                z((nc, nc)), z(nc), z(nc), make_fast_workspace(nc), z(nc), z(nc), z(n))


@unowned(from_python=False)
def _project(P, q, qd, y, yd):
    """(y, ẏ) ← (P q, P q̇): the controller's coordinates of the plant's state."""
    for r in range(P.shape[0]):
        a = 0.0
        b = 0.0
        for c in range(P.shape[1]):
            a += P[r, c] * q[c]
            b += P[r, c] * qd[c]
        y[r] = a
        yd[r] = b


# --- compiled stages -----------------------------------------------------------------


@compiled_only(cache=True)
def _dob_estimate(DA, q, qd, z, W, tau):
    """Stage 3b, the disturbance observer (:mod:`hrcr.controllers.dob`): its estimate
    d̂ = K_o(M̂q̇ − ξ) into ``W.dob_r`` (M̂ at the measured q, in ``W.Mc``), fed forward:
    τ ← τ − d̂."""
    n = q.shape[0]
    off = DA.offset
    for r in range(n):
        p = 0.0
        for c in range(n):
            p += W.Mc[r, c] * qd[c]
        W.dob_r[r] = DA.gain[r] * (p - z[off + r])
        tau[r] -= W.dob_r[r]


@compiled_only(cache=True)
def _dob_rate(DA, Ac, q, qd, W, tau, zdot):
    """The observer's state rate ξ̇ = τ + V̂ᵀq̇ − Ĝ − D̂q̇ + d̂ (τ as applied), with
    V̂ᵀq̇ = Ṁ̂q̇ − V̂q̇ and Ṁ̂q̇ by a central difference of M̂ along q̇ (two model
    evaluations; relative error ~1e-10)."""
    n = q.shape[0]
    off = DA.offset
    vmax = 0.0
    for j in range(n):
        vmax = max(vmax, abs(qd[j]))
        W.dob_v[j] = 0.0
    if vmax > 0.0:
        eps = 1e-5 / vmax
        for sgn in (1.0, -1.0):
            for j in range(n):
                W.dob_q[j] = q[j] + sgn * eps * qd[j]
            eval_fast_ws(W.dob_q, qd, Ac, W.dob_M, W.dob_h, W.dob_G, W.dob_ws)
            for r in range(n):
                acc = 0.0
                for c in range(n):
                    acc += W.dob_M[r, c] * qd[c]
                W.dob_v[r] += sgn * acc / (2.0 * eps)
    for r in range(n):
        zdot[off + r] = (tau[r] + W.dob_v[r] - W.hc[r] - W.Gc[r] - Ac.damping[r] * qd[r]
                         + W.dob_r[r])


@unowned(from_python=False)
def _actuation(tau, lim):
    """Stage 4: clip τ to the limits in place; returns True if any element was clipped."""
    clipped = False
    hi, lo = lim.tau_hi, lim.tau_lo
    for r in range(tau.shape[0]):
        if tau[r] > hi[r]:
            tau[r] = hi[r]
            clipped = True
        elif tau[r] < lo[r]:
            tau[r] = lo[r]
            clipped = True
    return clipped


@compiled_only(cache=True, _nrt=True)  # kinematics.chain allocates; called from unowned code
def _loads(t, q, qd, Ap, LA, W, M, h, G):
    """Stage 5: the generalised external force Σ J_kᵀF_k(t) + τ_d(t) into ``W.fext``, and
    the tip payload's inertia, velocity and weight terms added to the plant's M, h, G.
    Returns the profiles' piece (for kink refinement)."""
    n = q.shape[0]
    N = n // 2
    L = Ap.length
    fext = W.fext
    for r in range(n):
        fext[r] = 0.0
    K = LA.f_sec.shape[0]
    pay = LA.payload[0]
    piece = 0
    if K == 0 and LA.d_vec.shape[0] == 0 and pay == 0.0:
        return piece
    Rp, Pp, Om, Vp, u, w, ud, wd = W.chain
    x, J, Jd, f = W.x, W.J, W.Jd, W.vec
    if K > 0 or pay > 0.0:
        chain(q, qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, Ap.coords)
    for k in range(K):
        pk = profile_eval(LA.f_kind[k], LA.f_par[k], LA.f_vec[k], LA.f_tab_t, LA.f_tab_v,
                          LA.f_lo[k], LA.f_hi[k], t, f)
        piece = piece * 7 + pk
        point(qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, q, LA.f_sec[k], LA.f_s[k], x, J, Jd,
              W.scratch, Ap.coords)
        for c in range(n):
            fext[c] += J[0, c] * f[0] + J[1, c] * f[1] + J[2, c] * f[2]
    dv = W.dvec
    for k in range(LA.d_vec.shape[0]):
        pk = profile_eval(LA.d_kind[k], LA.d_par[k], LA.d_vec[k], LA.d_tab_t, LA.d_tab_v,
                          LA.d_lo[k], LA.d_hi[k], t, dv)
        piece = piece * 7 + pk
        for c in range(n):
            fext[c] += dv[c]
    if pay > 0.0:
        point(qd, L, Rp, Pp, Om, Vp, u, w, ud, wd, q, N - 1, L[N - 1], x, J, Jd, W.scratch,
              Ap.coords)
        g = Ap.gravity
        for a in range(3):
            acc = 0.0
            for c in range(n):
                acc += Jd[a, c] * qd[c]
            f[a] = acc  # J̇q̇ of the tip
        for r in range(n):
            hr = 0.0
            gr = 0.0
            for a in range(3):
                hr += J[a, r] * f[a]
                gr += J[a, r] * g[a]
            h[r] += pay * hr
            G[r] -= pay * gr
            for c in range(n):
                acc = 0.0
                for a in range(3):
                    acc += J[a, r] * J[a, c]
                M[r, c] += pay * acc
    return piece


@njit(cache=True, inline="always")
def _reference_at(ref, ir, rq, rqd, rqdd):
    """q_d, q̇_d, q̈_d at row ``ir`` of the reference grid ``ref`` into (rq, rqd, rqdd) (the
    controller's coordinates); a constant reference is a single row, read at every step."""
    if ref[0].shape[0] == 1:
        ir = 0
    for j in range(rq.shape[0]):
        rq[j] = ref[0][ir, j]
        rqd[j] = ref[1][ir, j]
        rqdd[j] = ref[2][ir, j]


@unowned(from_python=False)
def _stage(law, g, Ac, Ap, same, LA, AA, DA, sampled, t, q, qd, z, ref, ir, lim, W, qdd, zdot,
           tau, record=True, plant=True):
    """One evaluation of the closed loop at time t: τ (into ``tau``) and q̈, ż.

    ``record``: this stage's tensions are kept (tension mode; the other RK4 stages skip
    an allocation that cannot change τ, see the actuation step below).
    ``plant``: False stops after the controller's τ (and tensions): q̈ and ż are not
    computed (the rows of :mod:`hrcr._dopri5` between its steps).

    In sampled mode ``tau`` holds the controller's last output and the controller is not
    evaluated (ż = 0). Returns (status, regime): status 0, or the reason (1 a non-finite
    state, 6 a non-finite τ, 3 a mass matrix that is not positive definite) plus 16 × the
    coordinate; regime identifies the smooth piece of the law and of the loads.
    """
    n = q.shape[0]
    nc = tau.shape[0]  # the controller's coordinates (n, or fewer for a finer plant)
    regime = 0
    clipped = False
    # the work arrays as locals (one field read each, not one per loop iteration)
    rq, rqd, rqdd = W.rq, W.rqd, W.rqdd
    Mc, hc, Gc, wsc = W.Mc, W.hc, W.Gc, W.wsc
    Dc, Dp = Ac.damping, Ap.damping
    for j in range(n):
        if not (math.isfinite(q[j]) and math.isfinite(qd[j])):
            return 1 + 16 * j, regime
    proj = AA.proj.shape[0] > 0
    y, yd = q, qd  # what the controller's coordinates are of the plant's state
    if proj:
        _project(AA.proj, q, qd, W.yq, W.yqd)
        y, yd = W.yq, W.yqd
    # 1 reference
    _reference_at(ref, ir, rq, rqd, rqdd)
    if sampled:
        for j in range(zdot.shape[0]):
            zdot[j] = 0.0
    else:
        # 2 sensor (ideal: the true state) and 3 controller
        eval_fast_ws(y, yd, Ac, Mc, hc, Gc, wsc)
        regime = law(t, g, y, yd, rq, rqd, rqdd, z, Mc, hc, Gc, Dc, W.law_work, tau, zdot)
        for j in range(nc):
            if not math.isfinite(tau[j]):
                return 6 + 16 * j, regime
        if DA.enabled:
            _dob_estimate(DA, y, yd, z, W, tau)
        # 4 actuation
        clipped = _actuation(tau, lim)
        if clipped:
            regime = regime * 31 + 7
        if AA.tension:
            # no upper limits and a regular map: the allocation is exact, the tensions'
            # generalised force is τ itself (status exact); they are computed only where
            # they are kept (the first stage of a step, the last row)
            exact = AA.unlimited and regular_map(y, AA.cab, AA.theta_tol)
            st = 0
            if record or not exact:
                status = allocate_ws(y, tau, AA.cab, AA.f_min, AA.f_max, AA.theta_tol, W.f,
                                     W.tau_app, W.alloc)
                if not exact:
                    st = status
                    tau_app = W.tau_app
                    for j in range(nc):
                        tau[j] = tau_app[j]
            regime = regime * 5 + st + 1
        if not plant:
            return 0, regime
        if DA.enabled:
            _dob_rate(DA, Ac, y, yd, W, tau, zdot)
    applied = tau
    if sampled and AA.tension:
        # held tensions act through the plant's true cable map (with proj: the model's at
        # the plant's section sums, then Pᵀ below, which is the plant's map exactly)
        cable_torque_ws(y, W.f, AA.cab, W.tau_app, W.mu)
        applied = W.tau_app
    if proj:
        tau_p, P = W.tau_p, AA.proj
        for r in range(n):
            acc = 0.0
            for c in range(nc):
                acc += P[c, r] * applied[c]
            tau_p[r] = acc
        applied = tau_p
    loaded = LA.f_sec.shape[0] > 0 or LA.d_vec.shape[0] > 0 or LA.payload[0] > 0.0
    if same and not sampled and not clipped and not loaded:
        # plant = controller model: the same M, h, G (evaluated once per stage)
        for r in range(n):
            qdd[r] = applied[r] - hc[r] - Gc[r] - Dc[r] * qd[r]
        return 0 if cho_solve_ws(Mc, qdd, cholesky_work(wsc, n)) else 3, regime
    # 6 plant terms
    Mp, hp, Gp = W.Mp, W.hp, W.Gp
    if same and not sampled:
        if loaded:
            for r in range(n):
                hp[r] = hc[r]
                Gp[r] = Gc[r]
                for c in range(n):
                    Mp[r, c] = Mc[r, c]
            Mq, hq, Gq = Mp, hp, Gp
        else:
            Mq, hq, Gq = Mc, hc, Gc
    else:
        eval_fast_ws(q, qd, Ap, Mp, hp, Gp, W.wsp)
        Mq, hq, Gq = Mp, hp, Gp
    # 5 loads
    if loaded:
        regime = regime * 1000003 + _loads(t, q, qd, Ap, LA, W, Mq, hq, Gq)
        fext = W.fext
        for r in range(n):
            qdd[r] = applied[r] + fext[r] - hq[r] - Gq[r] - Dp[r] * qd[r]
    else:
        for r in range(n):
            qdd[r] = applied[r] - hq[r] - Gq[r] - Dp[r] * qd[r]
    return 0 if cho_solve_ws(Mq, qdd, cholesky_work(W.wsp, n)) else 3, regime


# the stage as the RK4 step runs it: inlined there (once, in the loop over the four stages,
# itself inlined once in the loop over steps); a call elsewhere
_stage_inlined = compiled_only(inline="always")(_stage.py_func)  # not cached: see _jit
#: RK4: the stages' offsets (fractions of h) and weights
_RK4_C = (0.0, 0.5, 0.5, 1.0)
_RK4_W = (1.0, 2.0, 2.0, 1.0)


@njit(cache=True, inline="always")
def _rk4_step(law, g, Ac, Ap, same, LA, AA, DA, sampled, t, q, qd, z, ref, i0, di, h, lim, W, K,
              out, tau):
    """One RK4 step of size h from (q, q̇, z) at time t, reference index i0 (midpoint
    i0 + di, end i0 + 2·di); the new state goes to ``out`` = (q, q̇, z). ``tau`` receives
    the first stage's torque. Returns (status of the first failing stage or 0,
    regime_changed).

    The four stages run in one loop around one (inlined) :func:`_stage`: stage s is
    evaluated at (q + c_s h v_{s−1}, q̇ + c_s h q̈_{s−1}, z + c_s h ż_{s−1}) and its
    rates are summed with the weights 1, 2, 2, 1.
    """
    kv, kz, tq, tv, tz, tau_s, sv, sa, sz = K
    qn, qdn, zn = out
    n = q.shape[0]
    nz = z.shape[0]
    if sampled:
        for j in range(tau.shape[0]):
            tau_s[j] = tau[j]
    for j in range(n):
        tq[j] = q[j]
        tv[j] = qd[j]
        sv[j] = 0.0
        sa[j] = 0.0
    for j in range(nz):
        tz[j] = z[j]
        sz[j] = 0.0
    st = 0
    r0 = 0
    changed = False
    for s in range(4):
        c = _RK4_C[s]
        if s > 0:
            # the state of stage s from the rates of stage s − 1 (in kv, kz; tv is its q̇)
            for j in range(n):
                tq[j] = q[j] + c * h * tv[j]
                tv[j] = qd[j] + c * h * kv[j]
            for j in range(nz):
                tz[j] = z[j] + c * h * kz[j]
        ir = i0 + (0 if s == 0 else (di if s < 3 else 2 * di))
        ok, r = _stage_inlined(law, g, Ac, Ap, same, LA, AA, DA, sampled, t + c * h, tq, tv,
                               tz, ref, ir, lim, W, kv, kz, tau if s == 0 else tau_s, s == 0)
        if s == 0:
            _keep(W, tau, AA, sampled)
            r0 = r
        elif r != r0:
            changed = True
        if ok and not st:
            st = ok
        if h == 0.0:
            break  # the run's last row: τ at the final state is all that is kept
        w = _RK4_W[s]
        for j in range(n):
            sv[j] += w * tv[j]
            sa[j] += w * kv[j]
        for j in range(nz):
            sz[j] += w * kz[j]
    for j in range(n):
        qn[j] = q[j] + h / 6.0 * sv[j]
        qdn[j] = qd[j] + h / 6.0 * sa[j]
    for j in range(nz):
        zn[j] = z[j] + h / 6.0 * sz[j]
    return st, changed


@unowned(from_python=False)
def _keep(W, tau, AA, sampled):
    """Keep the first stage's tensions and applied τ for the saved row."""
    f, f_save, tau_save = W.f, W.f_save, W.tau_save
    for j in range(f.shape[0]):
        f_save[j] = f[j]
    src = W.tau_app if (sampled and AA.tension) else tau
    for j in range(tau.shape[0]):
        tau_save[j] = src[j]


@unowned
def _check(q, qd, z, tau, lim):
    """Divergence checks after a step: (status, coordinate) or (0, 0)."""
    n = q.shape[0]
    bounded, qb, qdb, tb = lim.bounded, lim.q_bound, lim.qd_bound, lim.tau_bound
    for j in range(n):
        if not (math.isfinite(q[j]) and math.isfinite(qd[j])):
            return 1, j
        if abs(qd[j]) > qdb:
            return 2, j
        if bounded[j] and abs(q[j]) > qb:
            return 4, j
    for j in range(z.shape[0]):
        if not math.isfinite(z[j]):
            return 1, n + j
    for j in range(tau.shape[0]):
        if not math.isfinite(tau[j]):
            return 6, j
        if abs(tau[j]) > tb:
            return 5, j
    return 0, 0


@unowned(from_python=False)
def _sample(law, g, Ac, SA, AA, DA, t, q, qd, z, ref, ir, lim, W, ybuf, jsample, hold, zdot, tau):
    """A controller sample (sampled mode): measure, pick the delayed measurement, τ from
    the law (held until the next sample), the states advanced by forward Euler over
    ``hold`` s. ``ybuf`` (delay + 1, 2, n_c) is the ring buffer of measurements (in the
    controller's coordinates: P q for a finer plant)."""
    n = tau.shape[0]  # the controller's coordinates
    nb = ybuf.shape[0]
    slot = jsample % nb
    y, yd = q, qd
    if AA.proj.shape[0] > 0:  # a finer plant: its section sums are measured
        _project(AA.proj, q, qd, W.yq, W.yqd)
        y, yd = W.yq, W.yqd
    for j in range(n):
        # numba's per-thread generator (the legacy API is what numba compiles)
        nq = np.random.standard_normal() if SA.sigma_q[j] > 0.0 else 0.0  # noqa: NPY002
        nd = np.random.standard_normal() if SA.sigma_qd[j] > 0.0 else 0.0  # noqa: NPY002
        ybuf[slot, 0, j] = y[j] + SA.sigma_q[j] * nq
        ybuf[slot, 1, j] = yd[j] + SA.sigma_qd[j] * nd
    use = jsample - SA.delay
    if use < 0:
        use = 0
    use = use % nb
    ym = ybuf[use, 0]
    ydm = ybuf[use, 1]
    _reference_at(ref, ir, W.rq, W.rqd, W.rqdd)
    eval_fast_ws(ym, ydm, Ac, W.Mc, W.hc, W.Gc, W.wsc)
    law(t, g, ym, ydm, W.rq, W.rqd, W.rqdd, z, W.Mc, W.hc, W.Gc, Ac.damping, W.law_work, tau,
        zdot)
    if DA.enabled:
        _dob_estimate(DA, ym, ydm, z, W, tau)
    _actuation(tau, lim)
    if AA.tension:  # the tensions are held; τ here is what they make at the measurement
        allocate_ws(ym, tau, AA.cab, AA.f_min, AA.f_max, AA.theta_tol, W.f, W.tau_app, W.alloc)
        for j in range(n):
            tau[j] = W.tau_app[j]
    if DA.enabled:
        _dob_rate(DA, Ac, ym, ydm, W, tau, zdot)
    for j in range(z.shape[0]):
        z[j] += hold * zdot[j]
    return use


@unowned(from_python=False)
def _save_row(si, q, qd, z, tau_save, f_save, ybuf, use, Q, QD, Z, TAU, QM, FT):
    """Write the saved row ``si`` (state, applied τ, tensions, measurement); returns si + 1."""
    n = q.shape[0]
    for r in range(n):
        Q[si, r] = q[r]
        QD[si, r] = qd[r]
    for r in range(tau_save.shape[0]):
        TAU[si, r] = tau_save[r]
    for r in range(z.shape[0]):
        Z[si, r] = z[r]
    for r in range(FT.shape[1] if FT.shape[0] else 0):
        FT[si, r] = f_save[r]
    if QM.shape[0]:
        nc = ybuf.shape[2]
        for r in range(nc):
            QM[si, r] = ybuf[use, 0, r]
            QM[si, nc + r] = ybuf[use, 1, r]
    return si + 1


def _loop_work(n: int, nc: int, nz: int, C: int) -> tuple:
    """The work arrays of :func:`_loop` for n plant and nc controller coordinates, nz
    controller states and C cables: (W, K, out, sub, tau_sub, zdot)."""
    e = np.empty
    return (_make_work(n, nc, C), (e(n), e(nz), e(n), e(n), e(nz), e(nc), e(n), e(n), e(nz)),
            (e(n), e(n), e(nz)), (e(n), e(n), e(nz)), e(nc), e(nz))


def _run(law, g, Ac, Ap, same, LA, SA, AA, DA, q, qd, z, tau, ref, dt, k0, nsteps, k_end,
         save_every, m, lim, Q, QD, Z, TAU, QM, FT, si0, ybuf, js0, f0, work=None):
    """Integrate from global step k0 for ``nsteps`` steps (the run ends at step k_end);
    (q, q̇, z, τ) are updated in place, rows are written to Q, QD, Z, TAU (and the
    measurements to QM) from row si0 on at every ``save_every``-th global step.

    ``ref`` is (q_d, q̇_d, q̈_d), each (2·m·k_end + 1, n): the reference every dt/(2m)
    (or (1, n): a constant reference, read at every step). A
    step whose four stages do not all lie on the same smooth piece of the control law or
    of the loads (a saturation switching, a fuzzy set boundary crossed, a load step: the
    stages' regime) is redone as m substeps, so the O(h²) error of a kink inside a step
    shrinks by m².
    Returns (status, fail_step, fail_coord, n_refined, rows_written, samples_taken).

    ``work``: the loop's work arrays (:func:`_loop_work`), for a caller that runs many
    segments; allocated here if None.

    The compiled loop (:func:`_loop`, without reference counting: :mod:`hrcr._borrow`) is
    called from here, in Python, and releases the GIL: a compiled wrapper around it would
    link, re-optimise and re-emit the whole loop's machine code a second time on the first
    run (about a tenth of the first ``hrcr reproduce``); this call costs tens of µs.
    """
    if work is None:
        work = _loop_work(q.shape[0], tau.shape[0], z.shape[0], AA.cab.beta.shape[0])
    return _loop(law, g, Ac, Ap, same, LA, SA, AA, DA, q, qd, z, tau, ref, dt, k0, nsteps,
                 k_end, save_every, m, lim, Q, QD, Z, TAU, QM, FT, si0, ybuf, js0, f0, *work)


@unowned
def _loop(law, g, Ac, Ap, same, LA, SA, AA, DA, q, qd, z, tau, ref, dt, k0, nsteps, k_end,
          save_every, m, lim, Q, QD, Z, TAU, QM, FT, si0, ybuf, js0, f0, W, K, out, sub,
          tau_sub, zdot):
    """:func:`_run`'s loop, with its work arrays (W, K, out, sub, tau_sub, zdot)."""
    for j in range(f0.shape[0]):
        W.f[j] = f0[j]  # held tensions carried over from a previous segment
    sampled = SA.sampled != 0
    period = SA.period
    if sampled and k0 == 0 and (SA.sigma_q.sum() > 0.0 or SA.sigma_qd.sum() > 0.0):
        np.random.seed(SA.seed)  # noqa: NPY002 (numba's per-thread generator)
    si = si0
    js = js0
    use = 0
    refined = 0
    qs, qds, zs = sub
    qn, qdn, zn = out
    for kk in range(nsteps + 1):
        k = k0 + kk
        t = k * dt
        i0 = 2 * m * k
        if sampled and k % period == 0 and kk < nsteps:
            use = _sample(law, g, Ac, SA, AA, DA, t, q, qd, z, ref, i0, lim, W, ybuf, js,
                          period * dt, zdot, tau)
            js += 1
        # the step; if its stages straddle a kink of the law or of the loads, it is redone
        # as m substeps (j = 0 … m − 1) from the copy (qs, q̇s, zs). One call site, so the
        # inlined step is compiled once: the run's last row (τ at the final state) is a step
        # of size 0 through it too (it stops after its first stage).
        last = kk == nsteps
        if last and k != k_end:
            break  # a segment that the next one continues: it writes this row
        j = -1
        while True:
            full = j < 0
            st, changed = _rk4_step(law, g, Ac, Ap, same, LA, AA, DA, sampled,
                                    t if full else t + j * dt / m, q if full else qs,
                                    qd if full else qds, z if full else zs, ref,
                                    i0 if full else i0 + 2 * j,
                                    (0 if last else m) if full else m // m,
                                    (0.0 if last else dt) if full else dt / m, lim, W, K, out,
                                    tau if full else tau_sub)
            if st:
                return st & 15, k, st >> 4, refined, si, js
            if full:
                if k % save_every == 0:
                    si = _save_row(si, q, qd, z, W.tau_save, W.f_save, ybuf, use, Q, QD, Z,
                                   TAU, QM, FT)
                if last:
                    break
                if not (changed and m > 1):
                    _copy3(qn, qdn, zn, q, qd, z)
                    break
                refined += 1
                _copy3(q, qd, z, qs, qds, zs)
                for r in range(tau.shape[0]):
                    tau_sub[r] = tau[r]
            else:
                _copy3(qn, qdn, zn, qs, qds, zs)
            j += 1
            if j == m:
                _copy3(qs, qds, zs, q, qd, z)
                break
        if last:
            break
        st, jc = _check(q, qd, z, W.tau_save, lim)
        if st:
            return st, k + 1, jc, refined, si, js
    for j in range(f0.shape[0]):
        f0[j] = W.f[j]
    return 0, k0 + nsteps, 0, refined, si, js


@njit(cache=True, inline="always")
def _copy3(a, b, c, a_to, b_to, c_to):
    """(a_to, b_to, c_to) ← (a, b, c), element by element."""
    for r in range(a.shape[0]):
        a_to[r] = a[r]
        b_to[r] = b[r]
    for r in range(c.shape[0]):
        c_to[r] = c[r]


def _hold(t, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau, zdot):
    """τ = g: the torque a Python controller computed, held over its sample."""
    for j in range(tau.shape[0]):
        tau[j] = g[j]
    return 0


#: :func:`_hold` as a compiled law, compiled when a Python controller first runs
_hold_law = lazy_law(_hold)


@njit(cache=True)
def _rhs(law, g, Ac, Ap, same, LA, AA, DA, t, y, n, nz, rq, rqd, rqdd, lim, W):
    """The closed loop's state rate at (t, y) and its τ, status (W: :func:`_make_work`)."""
    nc = rq.shape[0]  # the controller's coordinates (fewer than n for a finer plant)
    ref = (rq.reshape((1, nc)), rqd.reshape((1, nc)), rqdd.reshape((1, nc)))
    out = np.empty(2 * n + nz)
    qdd = np.empty(n)
    zdot = np.empty(nz)
    tau = np.empty(nc)
    # a boolean and an int64, not the literals False and 0: _stage is then compiled once,
    # for the loop and for this
    st, _ = _stage(law, g, Ac, Ap, same, LA, AA, DA, np.bool_(False), t, y[:n].copy(),
                   y[n:2 * n].copy(), y[2 * n:].copy(), ref, np.int64(0), lim, W, qdd, zdot,
                   tau)
    out[:n] = y[n:2 * n]
    out[n:2 * n] = qdd
    out[2 * n:] = zdot
    return out, tau, st


# --- entry points --------------------------------------------------------------------


def _limits(torque_limit, n: int, robot: ContinuumRobot, q_bound, qd_bound, tau_bound
            ) -> Limits:
    if torque_limit is None:
        lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    else:
        lim = np.asarray(torque_limit, dtype=np.float64)
        lim = np.full(n, float(lim)) if lim.ndim == 0 else lim
        if lim.shape != (n,) or np.any(~(lim > 0)):
            raise ValueError(
                f"torque_limit = {np.asarray(torque_limit).tolist()} is invalid: allowed is a "
                f"positive scalar or ({n},) positive values (N·m)"
            )
        lo, hi = -lim, lim
    for name, v in (("q_bound", q_bound), ("qd_bound", qd_bound), ("tau_bound", tau_bound)):
        if not (isinstance(v, int | float) and not isinstance(v, bool) and v > 0
                and not math.isnan(v)):
            raise ValueError(f"{name} = {v!r} is invalid: allowed range is (0, inf]")
    return Limits(lo, hi, _bounded_mask(robot), float(q_bound), float(qd_bound),
                  float(tau_bound))


def _bounded_mask(robot: ContinuumRobot) -> np.ndarray:
    """1 for coordinates whose magnitude is bounded (θ; all of κ), 0 for periodic φ."""
    if getattr(robot, "coordinates", "angles") == "angles":
        return np.tile(np.array([1, 0], dtype=np.int64), robot.n_sections)
    return np.ones(robot.n_q, dtype=np.int64)


def _check_time(t_final, dt, save_every, refine) -> int:
    if not (isinstance(t_final, int | float) and not isinstance(t_final, bool)
            and math.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final = {t_final!r} is invalid: allowed range is (0, inf) s")
    if not (isinstance(refine, int) and 1 <= refine <= 64):
        raise ValueError(f"refine = {refine!r} is invalid: allowed range is integers 1..64")
    if not (isinstance(dt, int | float) and not isinstance(dt, bool) and math.isfinite(dt)
            and 0 < dt <= t_final):
        raise ValueError(f"dt = {dt!r} is invalid: allowed range is (0, t_final] s")
    if not (isinstance(save_every, int) and save_every >= 1):
        raise ValueError(f"save_every = {save_every!r} is invalid: allowed range is >= 1")
    steps = t_final / dt
    if steps > 2**40:
        raise ValueError(f"t_final = {t_final:g} s at dt = {dt:g} s is {steps:.3g} steps: "
                         "allowed are at most 2**40")
    nsteps = int(round(steps))
    if abs(nsteps * dt - t_final) > 1e-9 * t_final:
        raise ValueError(f"t_final = {t_final} is not a multiple of dt = {dt}")
    return nsteps


def _fmt_bytes(b: float) -> str:
    for unit, f in (("TiB", 1024**4), ("GiB", 1024**3), ("MiB", 1024**2), ("KiB", 1024)):
        if b >= f:
            return f"{b / f:.3g} {unit}"
    return f"{b:.0f} B"


def run_memory(n: int, n_sections: int, n_states: int, nsteps: int, save_every: int,
               refine: int, runs: int = 1) -> int:
    """Bytes a run (or ``runs`` runs of a batch) allocates: the reference grid, the saved
    time series (q, q̇, τ, states, measurements) and the tips."""
    rows = nsteps // save_every + 1
    grid = (2 * refine * nsteps + 1) * 3 * n * 8
    per_run = rows * (5 * n + n_states + 3 * n_sections + 6) * 8
    return int(grid + runs * per_run)


def _check_memory(need: int, limit: float, t_final: float, dt: float) -> None:
    if not (isinstance(limit, int | float) and limit > 0):
        raise ValueError(f"memory_limit = {limit!r} is invalid: allowed range is (0, inf) bytes")
    if need > limit:
        raise ValueError(
            f"the run would need {_fmt_bytes(need)} of memory (t_final = {t_final:g} s at "
            f"dt = {dt:g} s); allowed is {_fmt_bytes(limit)} (memory_limit): shorten "
            "t_final, raise dt or save_every"
        )


def _initial_state(reference: Reference, n: int, q0, qd0, E: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(q0, q̇0) of a plant of n coordinates; default the reference at t = 0, at rest.

    With E (n, n_c), a plant finer than the controller's model (:func:`_fidelity`), the
    reference has the model's n_c coordinates and q0, q̇0 may be given in the plant's or
    in the model's (then shared over each section's arcs with equal curvature, E =
    :func:`hrcr.fidelity.split_map`).
    """
    nr = n if E is None else E.shape[1]
    r0 = reference.evaluate(np.array([0.0]))
    m = np.shape(r0[0])[-1]
    if m != nr:
        raise ValueError(f"reference has {m} coordinates: " + (
            f"the robot has {n}" if E is None else f"the controller's model has {nr}"))
    q0 = r0[0][0].copy() if q0 is None else np.asarray(q0, dtype=np.float64)
    qd0 = np.zeros(nr) if qd0 is None else np.asarray(qd0, dtype=np.float64)
    out = []
    for name, v in (("q0", q0), ("qd0", qd0)):
        if v.shape not in ((n,), (nr,)) or not np.all(np.isfinite(v)):
            raise ValueError(f"{name} = {v.tolist()} is invalid: allowed is ({n},) finite values"
                             + ("" if E is None else
                                f" (the plant's coordinates) or ({nr},) (the model's)"))
        out.append(v if v.shape == (n,) else E @ v)
    return out[0], out[1]


def _reference_grid(reference: Reference, nsteps: int, dt: float, m: int, t_final: float):
    """The reference at every half (and refined) step, three (2 m nsteps + 1, n) arrays;
    a constant reference (``reference.constant``) as one row, which the loop reads at
    every step."""
    if reference.constant:
        return tuple(np.ascontiguousarray(a, dtype=np.float64)
                     for a in reference.evaluate(np.zeros(1)))
    th = np.arange(2 * m * nsteps + 1) * (0.5 * dt / m)
    th[-1] = min(th[-1], t_final)
    return tuple(np.ascontiguousarray(a, dtype=np.float64) for a in reference.evaluate(th))


def _reference_rows(ref: tuple, m: int, save_every: int, rows: int) -> tuple:
    """The reference at the ``rows`` saved rows of a run on the grid of :func:`_reference_grid`."""
    if ref[0].shape[0] == 1:
        return tuple(np.repeat(a, rows, axis=0) for a in ref)
    sel = slice(0, 2 * m * save_every * rows, 2 * m * save_every)
    return tuple(a[sel] for a in ref)


def _divergence_message(status: int, kfail: int, jfail: int, dt: float, names, states,
                        controller_name: str, plant_names=None, t_fail: float | None = None,
                        max_evaluations: int | None = None) -> tuple[str, float, str]:
    """The message, time and coordinate of a divergence at step ``kfail`` of ``dt`` (or at
    ``t_fail`` s). τ (statuses 5, 6) is named in the controller's coordinates ``names``,
    the state in the plant's (``plant_names``, default the same), then the controller's
    states."""
    t_fail = kfail * dt if t_fail is None else t_fail
    why = _STATUS[status]
    if status == 3:
        coord, where = "mass matrix", ""
    elif status in (7, 9):
        coord, where = "all", ""
        if status == 7 and max_evaluations is not None:
            why = why.replace("max_evaluations", f"max_evaluations = {max_evaluations}")
    else:
        if status not in (5, 6) and plant_names is not None:
            names = plant_names
        coord = names[jfail] if jfail < len(names) else states[jfail - len(names)]
        where = f" in {coord}"
    return (f"simulation diverged at t = {t_fail:.6g} s: {why}{where}"
            f" (controller {controller_name})", t_fail, coord)


def simulate(
    robot: ContinuumRobot,
    controller: Controller,
    reference: Reference,
    *,
    t_final: float,
    dt: float | None = None,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
    loads: Sequence | None = None,
    sensor: Sensor | None = None,
    actuation: Actuation | None = None,
    method: str = "rk4",
    rtol: float | None = None,
    atol: float | None = None,
    torque_limit: float | np.ndarray | None = None,
    q_bound: float = DEFAULT_Q_BOUND,
    qd_bound: float = DEFAULT_QD_BOUND,
    tau_bound: float = DEFAULT_TAU_BOUND,
    save_every: int = 1,
    refine: int = 8,
    memory_limit: float = DEFAULT_MEMORY_LIMIT,
    max_evaluations: int = 2_000_000,
    time_budget_s: float = 600.0,
    on_divergence: str = "raise",
    meta: dict | None = None,
) -> Result:
    """Simulate the closed loop of ``robot`` (the plant) under ``controller``.

    Parameters
    ----------
    robot : ContinuumRobot
        The plant.
    controller : Controller
        The controller, with its own model (``controller.model``): a compiled law (built-in
        or :func:`~hrcr.controllers.law.compiled_law`) or a
        :class:`~hrcr.controllers.python.PythonController` (sampled, slower).
    reference : Reference
        Desired q_d(t), q̇_d(t), q̈_d(t) (see :mod:`hrcr.trajectories`); as many
        coordinates as the robot.
    t_final : float
        Duration, s (> 0).
    dt : float, optional
        RK4 step (the rows' spacing for the adaptive methods), s; default: the
        controller's ``default_dt`` (chosen so that the paper's step study agrees with an
        adaptive DOP853 solution at rtol 1e-10 to 1e-6 rad),
        divided to fit a disturbance observer, a plant with more arcs, a sensor rate and
        ``t_final`` (:func:`default_step`); with ``method="adaptive"``, the output
        sampling.
    q0, qd0 : (2N,) arrays, optional
        Initial state (default: the reference at t = 0 for q, zero for q̇).
    loads : list, optional
        :class:`~hrcr.loads.PointForce`, :class:`~hrcr.loads.TipPayload`,
        :class:`~hrcr.loads.Disturbance` acting on the plant.
    sensor : Sensor, optional
        What the controller sees (default ideal: the true state at every stage).
    actuation : Actuation, optional
        How τ reaches the plant (default torque, as in the paper; ``Actuation("tension")``
        allocates cable tensions, :mod:`hrcr.actuation`).
    method : {"rk4", "dopri5", "adaptive"}
        Compiled fixed-step RK4; compiled adaptive Dormand–Prince 5(4) with error control
        (:mod:`hrcr._dopri5`: ``dt`` is then the rows' spacing, ``refine`` the reference
        grid's subdivision); or SciPy's DOP853 (slow, for reference solutions). The two
        adaptive methods take ``rtol``/``atol``, an ideal sensor and compiled controllers
        only, and stop after ``max_evaluations`` closed-loop evaluations (SciPy's also
        after ``time_budget_s`` seconds).
    rtol, atol : float, optional
        The adaptive methods' tolerances (relative; absolute, in each state's unit):
        default 1e-10, 1e-12 for "adaptive", :data:`DOPRI5_RTOL`, :data:`DOPRI5_ATOL`
        for "dopri5".
    torque_limit : float or (2N,) array, optional
        Symmetric saturation of τ, N·m.
    q_bound, qd_bound, tau_bound : float
        |θ| (rad; all coordinates in curvature coordinates), |q̇| (rad/s) and the applied
        |τ| (N·m) above these count as divergence.
    save_every : int
        Keep every k-th RK4 step.
    refine : int
        Substeps (1–64) for an RK4 step across which the control law or a load changes its
        smooth piece (saturation in the SMC, set boundaries in the FLC, a load step): the
        kink's O(h²) error shrinks by refine². 1 disables.
    memory_limit : float
        Bytes the run may allocate; a longer run is refused before allocating.
    on_divergence : {"raise", "return"}
        Raise :class:`DivergenceError`, or return the result up to the divergence with
        ``status = "diverged"`` and the message in ``message``.
    meta : dict, optional
        Extra metadata stored in the result (scenario name, ...).

    Returns
    -------
    Result

    Raises
    ------
    DivergenceError
        On a non-finite state, a bound exceeded or a non-SPD mass matrix, naming the
        time and the coordinate.
    """
    n = robot.n_q
    if not isinstance(controller, Controller):
        raise TypeError(f"controller must be a Controller, got {type(controller).__name__}")
    P = _fidelity(robot, controller)
    nc = controller.n_q
    if on_divergence not in ("raise", "return"):
        raise ValueError(f"on_divergence = {on_divergence!r} is invalid: allowed are 'raise', "
                         "'return'")
    if method not in METHODS:
        raise ValueError(f"method = {method!r} is invalid: allowed are "
                         + ", ".join(repr(m) for m in METHODS))
    rtol, atol, max_evaluations = _adaptive_options(method, rtol, atol, max_evaluations)
    sensor = Sensor() if sensor is None else sensor
    if not isinstance(sensor, Sensor):
        raise TypeError(f"sensor must be a Sensor, got {type(sensor).__name__}")
    sensor = _python_rate(controller, sensor)
    dt = default_step(controller, sensor, robot, t_final=t_final) if dt is None else dt
    nsteps = _check_time(t_final, dt, save_every, refine)
    lim = _limits(torque_limit, nc, robot, q_bound, qd_bound, tau_bound)
    if P is None:
        q0, qd0 = _initial_state(reference, n, q0, qd0)
        y0, yd0 = q0, qd0
    else:
        from .fidelity import split_map

        q0, qd0 = _initial_state(reference, n, q0, qd0, split_map(robot, controller.model))
        y0, yd0 = P @ q0, P @ qd0
    LA = pack_loads(loads, robot)
    actuation = Actuation() if actuation is None else actuation
    if not isinstance(actuation, Actuation):
        raise TypeError(f"actuation must be an Actuation, got {type(actuation).__name__}")
    AA = actuation.pack(robot) if P is None else actuation.pack(controller.model, P)
    z0 = np.ascontiguousarray(controller.initial_state(), dtype=np.float64)
    same = P is None and (controller.model is robot or controller.model.params == robot.params)
    names = coordinate_names(controller.model.n_sections, robot.coordinates)
    state_names = [f"{s}_{c}" for s in controller.state_names for c in names]
    DA, z0, dob_names = _dob_setup(controller, y0, yd0, z0, names)
    state_names += dob_names
    python = not controller.compiled
    if P is not None and (python or method == "adaptive"):
        raise ValueError(
            f"a plant with {robot.n_sections} arcs under a controller of "
            f"{controller.model.n_sections} runs with a compiled controller and method = "
            "'rk4' or 'dopri5' only (SciPy's adaptive solver and Python controllers take "
            "the plant's coordinates)")
    _refuse_sampled(method, [(controller, sensor)])
    C = AA.cab.beta.shape[0]
    if method == "adaptive":
        _check_memory(run_memory(n, robot.n_sections, z0.size, nsteps, save_every, 1),
                      memory_limit, t_final, dt)
        g = np.ascontiguousarray(controller.packed(), dtype=np.float64)
        Q, QD, Z, TAU, t, status, message = _adaptive(
            robot, controller, reference, q0, qd0, z0, lim, same, LA, AA, DA, g, t_final,
            dt * save_every, rtol, atol, names, max_evaluations, time_budget_s)
        QM = FT = None
        q_ref, qd_ref, qdd_ref = reference.evaluate(t)
        if status and on_divergence == "raise":
            raise DivergenceError(message[0], message[1], message[2])
        info = {"method": method, "dt_s": dt, "rtol": rtol, "atol": atol}
        stat = ("diverged", message[0]) if status else ("ok", "")
    else:
        # the compiled loops: RK4 (or a Python controller's) or Dormand–Prince
        m = int(refine)
        SA = sensor.pack(nc, dt)
        ref, Q, QD, TAU, Z, QM, FT = _run_arrays(reference, robot, nsteps, dt, m, t_final,
                                                 save_every, nc, z0.size, C, actuation.tension,
                                                 bool(SA.sampled), memory_limit)
        q, qd, z, tau = q0.copy(), qd0.copy(), z0.copy(), np.zeros(nc)
        kfail, t_fail = 0, None
        if method == "dopri5":
            status, t_fail, jfail, rows, info = _dopri5_run(
                controller, robot, same, LA, AA, DA, q, qd, z, ref, dt, m, save_every, t_final,
                rtol, atol, max_evaluations, lim, Q, QD, Z, TAU, FT)
        else:
            if python:
                status, kfail, jfail, n_refined, rows = _run_python(
                    controller, robot, same, LA, SA, AA, q, qd, z, tau, ref, dt, nsteps,
                    save_every, m, lim, Q, QD, Z, TAU, QM, FT)
            else:
                ybuf = np.zeros((int(SA.delay) + 1, 2, nc))
                status, kfail, jfail, n_refined, rows, _ = _run(
                    controller.law, np.ascontiguousarray(controller.packed(), dtype=np.float64),
                    controller.model.arrays, robot.arrays, same, LA, SA, AA, DA, q, qd, z, tau,
                    ref, float(dt), 0, nsteps, nsteps, save_every, m, lim, Q, QD, Z, TAU, QM,
                    FT, 0, ybuf, 0, np.zeros(C))
            info = {"method": "rk4", "dt_s": dt, "refine": refine,
                    "refined_steps": int(n_refined)}
        Q, QD, Z, TAU = Q[:rows], QD[:rows], Z[:rows], TAU[:rows]
        QM = QM[:rows] if QM.shape[0] else None
        FT = FT[:rows] if FT.shape[0] else None
        stat = ("ok", "")
        if status:
            msg = _divergence_message(status, kfail, jfail, dt, names, state_names,
                                      controller.name,
                                      coordinate_names(robot.n_sections, robot.coordinates),
                                      t_fail=t_fail, max_evaluations=max_evaluations)
            if on_divergence == "raise":
                raise DivergenceError(*msg)
            stat = ("diverged", msg[0])
        t = np.arange(rows) * dt * save_every
        q_ref, qd_ref, qdd_ref = _reference_rows(ref, m, save_every, rows)
    return _result(robot, controller, reference, loads, sensor, actuation, same, torque_limit,
                   lim, t_final, info, meta, t, Q, QD, Z, TAU, QM, FT, q_ref, qd_ref, qdd_ref,
                   state_names, names, stat, P)


#: the integration methods of :func:`simulate`
METHODS = ("rk4", "dopri5", "adaptive")
#: the compiled Dormand–Prince method's default tolerances (relative; absolute, in each
#: state's unit: rad, rad/s, the controller's states)
DOPRI5_RTOL, DOPRI5_ATOL = 1e-6, 1e-8


def _run_arrays(reference, robot, nsteps, dt, m, t_final, save_every, nc, nz, C, tension,
                sampled, memory_limit):
    """A compiled run's reference grid and row arrays (Q, Q̇, τ, states, measurements,
    tensions), after checking that they fit in ``memory_limit``."""
    n = robot.n_q
    _check_memory(run_memory(n, robot.n_sections, nz, nsteps, save_every, m), memory_limit,
                  t_final, dt)
    ref = _reference_grid(reference, nsteps, dt, m, t_final)
    S = nsteps // save_every + 1
    Q, QD, TAU, Z = np.empty((S, n)), np.empty((S, n)), np.empty((S, nc)), np.empty((S, nz))
    QM = np.empty((S if sampled else 0, 2 * nc))
    FT = np.empty((S if tension else 0, C))
    return ref, Q, QD, TAU, Z, QM, FT


def _adaptive_options(method: str, rtol, atol, max_evaluations):
    """The adaptive methods' (rtol, atol, max_evaluations): the given ones, checked, or
    the method's default tolerances; (None, None, None) for RK4, which uses none."""
    if method == "rk4":
        return None, None, None
    d_rtol, d_atol = (DOPRI5_RTOL, DOPRI5_ATOL) if method == "dopri5" else (1e-10, 1e-12)
    rtol = d_rtol if rtol is None else rtol
    atol = d_atol if atol is None else atol
    for name, v in (("rtol", rtol), ("atol", atol)):
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not (0.0 < v <= 0.1):
            raise ValueError(f"{name} = {v!r} is invalid: allowed range is (0, 0.1]")
    if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, numbers.Integral) \
            or max_evaluations < 1:
        raise ValueError(f"max_evaluations = {max_evaluations!r} is invalid: allowed range "
                         "is integers >= 1")
    return float(rtol), float(atol), int(max_evaluations)


def _refuse_sampled(method: str, pairs) -> None:
    """The adaptive methods integrate continuous-time controllers only: refuse a Python
    controller or a non-ideal sensor among the (controller, sensor) ``pairs``."""
    if method != "rk4" and any(not c.compiled or not s.ideal for c, s in pairs):
        raise ValueError(f"method = {method!r} is invalid with a sampled controller (a "
                         "Python controller or a non-ideal sensor): use method = 'rk4'")


def _dopri5_run(controller, robot, same, LA, AA, DA, q, qd, z, ref, dt, m, save_every, t_final,
                rtol, atol, max_evaluations, lim, Q, QD, Z, TAU, FT):
    """One run of the compiled Dormand–Prince loop (:mod:`hrcr._dopri5`); rows every
    ``dt·save_every`` s, the reference grid every dt/(2m) s. Returns (status, t_fail,
    coordinate, rows, the integrator's record for the result's meta)."""
    from . import _dopri5

    W = _make_work(robot.n_q, controller.n_q, AA.cab.beta.shape[0])
    st, t_fail, jfail, rows, steps, rejected, evals = _dopri5.run(
        controller.law, np.ascontiguousarray(controller.packed(), dtype=np.float64),
        controller.model.arrays, robot.arrays, same, LA, AA, DA, q, qd, z, ref, 0.5 * dt / m,
        dt * save_every, t_final, rtol, atol, max_evaluations, lim, Q, QD, Z, TAU, FT, W)
    info = {"method": "dopri5", "dt_s": dt, "rtol": rtol, "atol": atol, "refine": m,
            "steps": steps, "rejected_steps": rejected, "evaluations": evals}
    return st, t_fail, jfail, rows, info


def _fidelity(robot: ContinuumRobot, controller: Controller) -> np.ndarray | None:
    """None when the controller acts on the plant's coordinates; for a plant with more arcs
    per section than the controller's model, the measurement map P
    (:func:`hrcr.fidelity.measurement_map`), after checking the pair."""
    n, nc = robot.n_q, controller.n_q
    if nc == n:
        return None
    from .fidelity import check_fidelity_pair, measurement_map

    model = controller.model
    if model.n_physical_sections != robot.n_physical_sections or nc > n:
        raise ValueError(f"controller acts on {nc} coordinates, the robot has {n}")
    try:
        check_fidelity_pair(robot, model)
    except ValueError as exc:
        raise ValueError(f"controller acts on {nc} coordinates, the robot (plant) has {n}: "
                         f"{exc}") from None
    return measurement_map(robot, model)


def _dob_setup(controller: Controller, q0: np.ndarray, qd0: np.ndarray, z0: np.ndarray,
               names: list[str]) -> tuple[DOBArrays, np.ndarray, list[str]]:
    """The controller's disturbance observer for the loop: its arrays, the states z0
    extended by the observer's ξ(0) = M̂(q0)q̇0 (so that d̂(0) = 0) and their names."""
    dob = controller.dob
    if dob is None:
        return no_dob(z0.size), z0, []
    p0 = controller.model.mass_matrix(q0) @ qd0
    z = np.ascontiguousarray(np.concatenate([z0, p0]), dtype=np.float64)
    return dob.pack(q0.shape[0], z0.size), z, [f"dob_momentum_{c}" for c in names]


def _run_python(controller, robot, same, LA, SA, AA, q, qd, z, tau, ref, dt, nsteps,
                save_every, m, lim, Q, QD, Z, TAU, QM, FT):
    """Sample a Python controller: measure, call it, hold its τ over one control period
    while the compiled loop integrates the plant (with the built-in hold law)."""
    n = q.shape[0]
    period = int(SA.period)
    rng = np.random.default_rng(int(SA.seed))
    sq, sqd = np.asarray(SA.sigma_q), np.asarray(SA.sigma_qd)
    buf: list[tuple[np.ndarray, np.ndarray]] = []
    ideal_sa = SensorArrays(np.int64(1), np.int64(period), np.int64(0), np.int64(0),
                            np.zeros(n), np.zeros(n))
    ybuf = np.zeros((1, 2, n))
    f0 = np.zeros(AA.cab.beta.shape[0])
    DA = no_dob(z.shape[0])
    work = _loop_work(n, tau.shape[0], z.shape[0], AA.cab.beta.shape[0])  # one per run
    hold = _hold_law.get()
    controller.reset()
    rows = 0
    refined = 0
    k = 0
    while k < nsteps:
        yq = q + (sq * rng.standard_normal(n) if np.any(sq) else 0.0)
        yqd = qd + (sqd * rng.standard_normal(n) if np.any(sqd) else 0.0)
        buf.append((yq, yqd))
        ym, ydm = buf[max(0, len(buf) - 1 - int(SA.delay))]
        if len(buf) > int(SA.delay) + 1:
            buf.pop(0)
        i0 = 2 * m * k if ref[0].shape[0] > 1 else 0
        r = (ref[0][i0].copy(), ref[1][i0].copy(), ref[2][i0].copy())
        cmd = controller(k * dt, ym.copy(), ydm.copy(), r)
        steps = min(period, nsteps - k)
        first = rows
        st, kf, jf, nr, rows, _ = _run(
            hold, np.ascontiguousarray(cmd, dtype=np.float64), controller.model.arrays,
            robot.arrays, same, LA, ideal_sa, AA, DA, q, qd, z, tau, ref, float(dt), k, steps,
            nsteps, save_every, m, lim, Q, QD, Z, TAU, QM, FT, rows, ybuf, 0, f0, work)
        refined += nr
        if QM.shape[0]:
            QM[first:rows, :n] = ym
            QM[first:rows, n:] = ydm
        if st:
            return st, kf, jf, refined, rows
        k += steps
    return 0, nsteps, 0, refined, rows


def _result(robot, controller, reference, loads, sensor, actuation, same, torque_limit, lim,
            t_final, info, meta, t, Q, QD, Z, TAU, QM, FT, q_ref, qd_ref, qdd_ref, state_names,
            names, stat, P=None, derived=True, tips=None) -> Result:
    """The Result of a run. With a finer plant (P, :func:`_fidelity`), q and q̇ are what
    the controller's coordinates are of the plant's state (P q), the plant's own state is
    in ``q_plant``/``qd_plant``, the tips are the plant's physical section tips, and the
    loads' generalised force is given on the model's coordinates (Eᵀτ, E the equal-
    curvature split, so that the cables' Pᵀτ reads τ).

    ``derived=False`` leaves out what is computed from the rows after the run (the loads'
    generalised force ``tau_ext``, the cable lengths and speeds): for callers that keep
    only the metrics (sweeps), where ``tau_ext`` cost more than a tenth of a run.
    ``tips``: the section tips of Q if the caller has them (a batch computes them on its
    runs' threads)."""
    if P is None:
        if tips is None:
            tips = robot.section_tips(Q) if len(Q) else np.zeros((0, robot.n_sections, 3))
        Qc, QDc = Q, QD
    else:
        tips = robot.physical_section_tips(Q) if len(Q) else np.zeros(
            (0, robot.n_physical_sections, 3))
        Qc, QDc = Q @ P.T, QD @ P.T
    desc = {
        **({"dob": controller.dob.describe()} if controller.dob is not None else {}),
        "controller": controller.describe(),
        "integrator": info,
        "same_model": bool(same),
        "torque_limit": None if torque_limit is None else lim.tau_hi.tolist(),
        "bounds": {"q_bound_rad": lim.q_bound, "qd_bound_rad_s": lim.qd_bound,
                   "tau_bound_nm": lim.tau_bound},
        "t_final_s": t_final,
    }
    if loads:
        desc["loads"] = describe_loads(loads)
    if not sensor.ideal:
        desc["sensor"] = sensor.describe()
    if actuation.tension:
        desc["actuation"] = actuation.describe()
    arcs = robot.params.section_of_arc
    if tuple(arcs) != tuple(range(robot.n_sections)):
        desc["section_of_arc"] = list(arcs)  # which arcs (model sections) form which section
    if P is not None:
        desc["plant"] = {"arcs_per_section": list(robot.params.arcs_per_section),
                         "measured": "kappa per section = sum of its arcs' kappa"}
    desc.update(meta or {})
    desc["reference"] = reference.describe()
    path = getattr(reference, "path", None)
    res = Result(
        t=t, q=Qc, qd=QDc, q_ref=q_ref, qd_ref=qd_ref, qdd_ref=qdd_ref, tau=TAU, states=Z,
        tips=tips, state_names=state_names, coordinates=names, meta=desc,
        tip_ref=None if path is None or not len(t) else path.evaluate(t)[0],
    )
    res.status, res.message = stat
    if P is not None:
        res.q_plant, res.qd_plant = Q, QD
        res.plant_coordinates = coordinate_names(robot.n_sections, robot.coordinates)
    if QM is not None:
        nc = QM.shape[1] // 2
        res.q_meas, res.qd_meas = QM[:, :nc], QM[:, nc:]
    if loads and len(t) and derived:
        res.tau_ext = external_torque(robot, loads, t, Q, QD)
        if P is not None:
            from .fidelity import split_map

            res.tau_ext = res.tau_ext @ split_map(robot, controller.model)
    if FT is not None:
        res.tensions = FT
    if FT is not None and derived:
        res.cable_lengths, res.cable_speeds = lengths_speeds_batch(
            np.ascontiguousarray(Q), np.ascontiguousarray(QD),
            robot.cable_arrays(actuation.routing))
    return res


def external_torque(robot: ContinuumRobot, loads: Sequence, t: np.ndarray, q: np.ndarray,
                    qd: np.ndarray) -> np.ndarray:
    """Σ J_kᵀF_k(t) + τ_d(t) along a run (the payload's weight excluded), (T, 2N) N·m;
    ``t`` (T,) s, ``q``, ``qd`` (T, 2N)."""
    LA = pack_loads(loads, robot)
    t = np.ascontiguousarray(t, dtype=np.float64)
    q = np.ascontiguousarray(q, dtype=np.float64)
    qd = np.ascontiguousarray(qd, dtype=np.float64)
    want = (t.shape[0] if t.ndim == 1 else -1, robot.n_q)
    for name, a in (("q", q), ("qd", qd)):
        if a.shape != want:
            raise ValueError(f"{name} has shape {a.shape}: expected {want} (one row per time "
                             "of t, (T,))")
    return _external_torque(robot.arrays, LA, t, q, qd, _make_work(robot.n_q, robot.n_q, 0))


@njit(cache=True)
def _external_torque(A, LA, t, Q, QD, W):
    T, n = Q.shape
    out = np.empty((T, n))
    LA0 = LoadArrays(LA.f_sec, LA.f_s, LA.f_vec, LA.f_kind, LA.f_par, LA.f_lo, LA.f_hi,
                     LA.f_tab_t, LA.f_tab_v, LA.d_vec, LA.d_kind, LA.d_par, LA.d_lo, LA.d_hi,
                     LA.d_tab_t, LA.d_tab_v, np.zeros(1))
    M = np.zeros((n, n))
    h = np.zeros(n)
    G = np.zeros(n)
    for k in range(T):
        _loads(t[k], Q[k], QD[k], A, LA0, W, M, h, G)
        for j in range(n):  # element-wise: a row assignment compiles numba's shape check
            out[k, j] = W.fext[j]
    return out


def _adaptive(robot, controller, reference, q0, qd0, z0, lim, same, LA, AA, DA, g, t_final,
              dt_out, rtol, atol, names, max_evaluations, time_budget_s):
    from scipy.integrate import solve_ivp

    if not (isinstance(time_budget_s, int | float) and time_budget_s > 0):
        raise ValueError(f"time_budget_s = {time_budget_s!r} is invalid: allowed range is "
                         "(0, inf) s")
    n = robot.n_q
    nz = z0.shape[0]
    Ac, Ap = controller.model.arrays, robot.arrays
    law = controller.law
    W = _make_work(n, controller.n_q, AA.cab.beta.shape[0])
    counter = {"n": 0, "t": 0.0}
    start = time.perf_counter()

    class _Stop(Exception):
        def __init__(self, status, t, coord, why):
            self.args = (status, t, coord, why)

    def f(t, y):
        counter["n"] += 1
        counter["t"] = t
        if counter["n"] > max_evaluations:
            raise _Stop(7, t, "all", f"more than max_evaluations = {max_evaluations} "
                        "right-hand sides (stiff or diverging)")
        if counter["n"] % 256 == 0 and time.perf_counter() - start > time_budget_s:
            raise _Stop(8, t, "all", f"more than time_budget_s = {time_budget_s:g} s of "
                        "integration (stiff or diverging)")
        rq, rqd, rqdd = (np.ascontiguousarray(a[0], dtype=np.float64)
                         for a in reference.evaluate(np.array([t])))
        out, _, st = _rhs(law, g, Ac, Ap, same, LA, AA, DA, t, y, n, nz, rq, rqd, rqdd, lim,
                          W)
        if st:
            code, j = st & 15, st >> 4
            where = "mass matrix" if code == 3 else names[j]
            raise _Stop(code, t, where, _STATUS[code] + ("" if code == 3 else f" in {where}"))
        bad = ~np.isfinite(out)
        if np.any(bad):
            j = int(np.argmax(bad)) % n
            raise _Stop(1, t, names[j], f"{_STATUS[1]} in {names[j]}")
        return out

    t_eval = np.linspace(0.0, t_final, int(round(t_final / dt_out)) + 1)
    stop = None
    try:
        sol = solve_ivp(f, (0.0, t_final), np.concatenate([q0, qd0, z0]), method="DOP853",
                        t_eval=t_eval, rtol=rtol, atol=atol)
        if not sol.success:
            stop = (9, float(sol.t[-1]) if len(sol.t) else counter["t"], "all",
                    f"the solver failed: {sol.message}")
    except _Stop as exc:
        stop = exc.args
        sol = None
    if stop is not None:
        t_fail, why = stop[1], stop[3]
        msg = (f"simulation diverged at t = {t_fail:.6g} s: {why} (controller "
               f"{controller.name}, method adaptive)")
    if sol is None:
        Y, t_out = np.empty((0, 2 * n + nz)), np.empty(0)
    else:
        Y, t_out = sol.y.T, sol.t
    Q, QD, Z = Y[:, :n], Y[:, n:2 * n], Y[:, 2 * n:]
    TAU = np.empty_like(Q)
    rq, rqd, rqdd = ((np.ascontiguousarray(a, dtype=np.float64) for a in reference.evaluate(t_out))
                     if len(t_out) else (Q, Q, Q))
    for k in range(len(t_out)):
        _, TAU[k], _ = _rhs(law, g, Ac, Ap, same, LA, AA, DA, t_out[k], Y[k], n, nz, rq[k], rqd[k],
                            rqdd[k], lim, W)
        st, j = _check(Q[k], QD[k], Z[k], TAU[k], lim)
        if st:
            coord = names[j] if j < n else "state"
            msg = (f"simulation diverged at t = {t_out[k]:.6g} s: {_STATUS[st]} in {coord}"
                   f" (controller {controller.name}, method adaptive)")
            return (Q[:k], QD[:k], Z[:k], TAU[:k], t_out[:k], st,
                    (msg, float(t_out[k]), coord))
    if stop is not None:
        return Q, QD, Z, TAU, t_out, stop[0], (msg, stop[1], stop[2])
    return Q, QD, Z, TAU, t_out, 0, ("", 0.0, "")


# --- batches -------------------------------------------------------------------------


def simulate_batch(
    robots: ContinuumRobot | Sequence[ContinuumRobot],
    controllers: Sequence[Controller],
    reference: Reference,
    *,
    t_final: float,
    dt: float | None = None,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
    loads: Sequence | None = None,
    sensor: Sensor | Sequence[Sensor] | None = None,
    actuation: Actuation | None = None,
    torque_limit: float | np.ndarray | None = None,
    q_bound: float = DEFAULT_Q_BOUND,
    qd_bound: float = DEFAULT_QD_BOUND,
    tau_bound: float = DEFAULT_TAU_BOUND,
    save_every: int = 1,
    refine: int = DEFAULT_REFINE,
    memory_limit: float = DEFAULT_BATCH_MEMORY,
    method: str = "rk4",
    rtol: float | None = None,
    atol: float | None = None,
    max_evaluations: int = 2_000_000,
    meta: dict | None = None,
) -> list[Result]:
    """B closed-loop runs on numba's thread count of threads (:func:`batch_threads`), each
    in the single runs' compiled loop with the GIL released.

    Each run b is ``simulate(robots[b], controllers[b], reference, q0=q0[b], loads=loads[b],
    sensor=sensor[b], ...)`` and its result is identical to that call's. A run that
    diverges does not stop the others: its result has ``status = "diverged"`` and the
    message of :class:`DivergenceError` in ``message``, with the time series up to there.

    Parameters
    ----------
    robots : ContinuumRobot or B of them — the plant(s)
    controllers : B controllers, each with its own gains and model; runs whose controllers
        share a compiled law run together (Python controllers run one by one, on the
        calling thread, after the compiled runs)
    reference : Reference — the same for every run
    q0, qd0 : (2N,) or (B, 2N) arrays, optional
    loads : one list of loads for every run, or B lists, optional
    sensor : Sensor or B sensors (e.g. with different seeds), optional
    actuation : Actuation, optional — the same for every run
    memory_limit : float — bytes the whole batch may allocate
    method, rtol, atol, max_evaluations : as :func:`simulate`'s ("rk4" or "dopri5")

    Returns
    -------
    list of B Result
    """
    jobs, finish, _ = _prepare_batch(
        robots, controllers, reference, t_final=t_final, dt=dt, q0=q0, qd0=qd0, loads=loads,
        sensor=sensor, actuation=actuation, torque_limit=torque_limit, q_bound=q_bound,
        qd_bound=qd_bound, tau_bound=tau_bound, save_every=save_every, refine=refine,
        memory_limit=memory_limit, method=method, rtol=rtol, atol=atol,
        max_evaluations=max_evaluations, meta=meta)
    run_jobs(jobs)
    return finish()


def run_jobs(jobs: Sequence[tuple[float, Callable[[], None]]]) -> None:
    """Run (cost, job) pairs on :func:`batch_threads` threads, costliest first (so that a
    long run does not start last and leave the other threads idle). The compiled runs
    release the GIL; a job's exception is raised here."""
    order = [job for _, job in sorted(jobs, key=lambda cj: -cj[0])]
    workers = min(len(order), batch_threads())
    if workers <= 1:
        for job in order:
            job()
        return
    with ThreadPoolExecutor(max_workers=workers) as pool:
        for f in [pool.submit(job) for job in order]:
            f.result()


def _prepare_batch(robots, controllers, reference, *, t_final, dt=None, q0=None, qd0=None,
                   loads=None, sensor=None, actuation=None, torque_limit=None,
                   q_bound=DEFAULT_Q_BOUND, qd_bound=DEFAULT_QD_BOUND,
                   tau_bound=DEFAULT_TAU_BOUND, save_every=1, refine=DEFAULT_REFINE,
                   memory_limit=DEFAULT_BATCH_MEMORY, method="rk4", rtol=None, atol=None,
                   max_evaluations=2_000_000, meta=None, derived=True):
    """:func:`simulate_batch` in parts: its compiled runs as (cost, job) pairs for
    :func:`run_jobs`, a function that returns the B results once they have run (it runs
    the Python controllers' runs itself, on the calling thread: their state is not for
    threads), and the bytes the batch allocates (checked against ``memory_limit`` before
    anything is allocated; so that several batches can share one pool of threads).
    ``derived``: as :func:`_result`'s."""
    controllers = list(controllers)
    B = len(controllers)
    if B == 0:
        raise ValueError("controllers is empty: allowed is a list of at least one controller")
    if method not in ("rk4", "dopri5"):
        raise ValueError(f"method = {method!r} is invalid: allowed are 'rk4', 'dopri5' (a "
                         "batch runs compiled)")
    rtol, atol, max_evaluations = _adaptive_options(method, rtol, atol, max_evaluations)
    plants = [robots] * B if isinstance(robots, ContinuumRobot) else list(robots)
    if len(plants) != B:
        raise ValueError(f"robots has {len(plants)} entries: expected 1 or {B} (one per "
                         "controller)")
    for c in controllers:
        if not isinstance(c, Controller):
            raise TypeError(f"controllers must be Controllers, got {type(c).__name__}")
    # a run whose plant has more arcs than its controller's model (hrcr.fidelity) runs on
    # its own; the others must share the plants' coordinate count
    fine = [c.n_q != p.n_q for c, p in zip(controllers, plants, strict=True)]
    n = plants[0].n_q
    if any(p.n_q != n for p in plants) and not any(fine):
        raise ValueError("robots must all have the same number of sections")
    per_loads = _per_run(loads, B, "loads", is_list=True)
    sensors = _per_run(sensor, B, "sensor", is_list=False)
    sensors = [_python_rate(c, Sensor() if s is None else s)
               for c, s in zip(controllers, sensors, strict=True)]
    _refuse_sampled(method, zip(controllers, sensors, strict=True))
    Q0 = _per_run_rows(q0, B, "q0")
    QD0 = _per_run_rows(qd0, B, "qd0")
    dts = {default_step(c, s, p, t_final=t_final) if dt is None else dt
           for c, s, p in zip(controllers, sensors, plants, strict=True)}
    if len(dts) > 1:
        raise ValueError(f"controllers have different default steps {sorted(dts)}: pass dt")
    step = dts.pop()
    nsteps = _check_time(t_final, step, save_every, refine)
    m = int(refine)
    for c, p, f in zip(controllers, plants, fine, strict=True):
        if f and c.compiled:
            _fidelity(p, c)  # raises naming why the pair cannot run
        elif c.n_q != p.n_q:
            raise ValueError(f"a controller acts on {c.n_q} coordinates, the robots have "
                             f"{p.n_q}")
    nz_max = max(c.n_states for c in controllers)
    n_max = max(p.n_q for p in plants)
    need = run_memory(n_max, n_max // 2, nz_max, nsteps, save_every, m, runs=B)
    _check_memory(need, memory_limit, t_final, step)
    results: list[Result | None] = [None] * B
    jobs: list = []
    serial: list = []  # Python controllers: run by finish(), on the calling thread
    finishers: list = []
    groups: dict[object, list[int]] = {}
    for b, c in enumerate(controllers):
        alone = not c.compiled or fine[b]
        groups.setdefault(("alone", b) if alone else (c.law, c.dob is not None, plants[b].n_q),
                          []).append(b)
    for key, idx in groups.items():
        if key[0] == "alone":  # a Python controller, or a plant finer than the model
            b = idx[0]

            def alone(b=b):
                results[b] = simulate(
                    plants[b], controllers[b], reference, t_final=t_final, dt=step, q0=Q0[b],
                    qd0=QD0[b], loads=per_loads[b], sensor=sensors[b], actuation=actuation,
                    torque_limit=torque_limit, q_bound=q_bound, qd_bound=qd_bound,
                    tau_bound=tau_bound, save_every=save_every, refine=refine,
                    method=method, rtol=rtol, atol=atol, max_evaluations=max_evaluations,
                    on_divergence="return", meta=meta)

            if controllers[b].compiled:  # a plant finer than the model: compiled, nogil
                jobs.append((float(nsteps * plants[b].n_q), alone))
            else:
                serial.append(alone)
            continue
        gjobs, gfinish = _batch_group(
            [plants[b] for b in idx], [controllers[b] for b in idx], reference, t_final,
            step, nsteps, _rows(Q0, idx, plants[idx[0]].n_q, "q0"),
            _rows(QD0, idx, plants[idx[0]].n_q, "qd0"),
            [per_loads[b] for b in idx],
            [sensors[b] for b in idx], actuation or Actuation(), torque_limit, q_bound,
            qd_bound, tau_bound, save_every, m, meta, derived, (method, rtol, atol,
                                                               max_evaluations))
        jobs.extend(gjobs)
        finishers.append((idx, gfinish))

    def finish() -> list[Result]:
        for job in serial:
            job()
        for idx, gfinish in finishers:
            for b, res in zip(idx, gfinish(), strict=True):
                results[b] = res
        return results  # type: ignore[return-value]

    return jobs, finish, need


def _python_rate(controller: Controller, sensor: Sensor) -> Sensor:
    """The sensor a run uses: a Python controller's own ``rate_hz`` where the sensor has
    none (so that single and batch runs sample it, and step, alike)."""
    if isinstance(controller, PythonController) and controller.rate_hz is not None \
            and sensor.rate_hz is None:
        from dataclasses import replace

        return replace(sensor, rate_hz=controller.rate_hz)
    return sensor


def default_step(controller: Controller, sensor: Sensor | None = None,
                 plant: ContinuumRobot | None = None, base: float | None = None,
                 t_final: float | None = None) -> float:
    """The plant step when none is given: ``base`` (s; a scenario's ``dt_s``; default the
    controller's ``default_dt``), fitted to what the run contains.

    1. With a disturbance observer of bandwidth f, divided by the smallest integer that
       brings it to 1/(20 f) or below (the observer's pole −K_o = −2πf resolved,
       K_o·dt ≤ π/10: 5 ms at the default 10 Hz).
    2. With a ``plant`` that has more arcs than the controller's model
       (:mod:`hrcr.fidelity`), whose short arcs are stiffer than anything the controller's
       step was chosen for, divided by the smallest integer that brings it under the
       plant's :func:`~hrcr.fidelity.stable_step` (the closed loop's fastest rate, at
       straight). Pass no plant to take the step as right for it.
    3. With a sensor rate, the largest step not above it that divides the control period.
    4. With ``t_final`` (s) that is not a whole number of those steps, divided by the
       smallest integer up to 64 that makes it one (a 10 ms default and t_final = 0.125 s:
       5 ms); if none does, the step is returned as it is (``simulate`` then says so).
    """
    dt = controller.default_dt if base is None else float(base)
    dob = getattr(controller, "dob", None)
    if dob is not None:
        dt = _at_most(dt, 1.0 / (20.0 * dob.bandwidth_hz))
    if plant is not None and plant.n_q != controller.n_q and controller.compiled:
        dt = _at_most(dt, _stable_step(plant, controller))
    if sensor is not None and sensor.rate_hz is not None:
        period = 1.0 / sensor.rate_hz
        dt = period / math.ceil(period / dt - 1e-9)
    if (isinstance(t_final, int | float) and not isinstance(t_final, bool)
            and math.isfinite(t_final) and t_final > 0 and not _whole(t_final / dt)):
        for k in range(2, 65):
            if _whole(t_final * k / dt):
                return dt / k
    return dt


def _at_most(dt: float, limit: float) -> float:
    """dt divided by the smallest integer that brings it to ``limit`` or below (to 1e-9
    relative)."""
    return dt / math.ceil(dt / limit - 1e-9) if dt > limit * (1.0 + 1e-9) else dt


def _whole(x: float) -> bool:
    """x is an integer ≥ 1 to within 1e-9 relative (the tolerance of :func:`_check_time`)."""
    return x >= 1.0 - 1e-9 and abs(x - round(x)) <= 1e-9 * x


_STABLE_STEPS: dict = {}


def _stable_step(plant: ContinuumRobot, controller: Controller) -> float:
    """:func:`hrcr.fidelity.stable_step` at straight, once per plant and controller."""
    from .fidelity import stable_step

    key = (plant.params, plant.coordinates, controller.model.params, controller.law,
           controller.packed().tobytes(), None if controller.dob is None else
           repr(controller.dob.describe()))
    if key not in _STABLE_STEPS:
        if len(_STABLE_STEPS) > 256:
            _STABLE_STEPS.clear()
        _STABLE_STEPS[key] = stable_step(plant, controller)
    return _STABLE_STEPS[key]


def closed_loop_jacobian(plant: ContinuumRobot, controller: Controller,
                         q: np.ndarray | None = None) -> np.ndarray:
    """∂ẋ/∂x of the compiled closed loop (x = q, q̇, the controller's states), ideal
    sensor and torque actuation, at rest at the plant configuration q (default straight)
    with the reference held at what the controller measures there; central differences
    (step 1e-6) of the loop's own right-hand side, so every compiled law, the disturbance
    observer and a plant finer than the controller's model are included as they run."""
    P = _fidelity(plant, controller)
    n, nc = plant.n_q, controller.n_q
    q = np.zeros(n) if q is None else np.asarray(q, dtype=np.float64)
    y = q if P is None else P @ q
    z0 = np.ascontiguousarray(controller.initial_state(), dtype=np.float64)
    DA, z0, _ = _dob_setup(controller, y, np.zeros(nc), z0,
                           coordinate_names(nc // 2, plant.coordinates))
    AA = Actuation().pack(plant) if P is None else Actuation().pack(controller.model, P)
    lim = _limits(None, nc, plant, DEFAULT_Q_BOUND, DEFAULT_QD_BOUND, DEFAULT_TAU_BOUND)
    g = np.ascontiguousarray(controller.packed(), dtype=np.float64)
    same = P is None and controller.model.params == plant.params
    LA = pack_loads(None, plant)
    x0 = np.concatenate([q, np.zeros(n), z0])
    zero = np.zeros(nc)
    ry = np.ascontiguousarray(y)
    W = _make_work(n, nc, AA.cab.beta.shape[0])

    def f(x):
        return _rhs(controller.law, g, controller.model.arrays, plant.arrays, same, LA, AA,
                    DA, 0.0, np.ascontiguousarray(x), n, z0.size, ry, zero, zero, lim, W)[0]

    eps = 1e-6
    J = np.empty((x0.size, x0.size))
    for j in range(x0.size):
        e = np.zeros(x0.size)
        e[j] = eps
        J[:, j] = (f(x0 + e) - f(x0 - e)) / (2 * eps)
    return J


def _per_run(value, B: int, name: str, *, is_list: bool) -> list:
    if value is None:
        return [None] * B
    if is_list:
        value = list(value)
        if value and all(isinstance(v, list | tuple) or v is None for v in value):
            if len(value) != B:
                raise ValueError(f"{name} has {len(value)} lists: expected {B} (one per run)")
            return value
        return [value] * B
    if isinstance(value, list | tuple):
        if len(value) != B:
            raise ValueError(f"{name} has {len(value)} entries: expected {B} (one per run)")
        return list(value)
    return [value] * B


def _per_run_rows(value, B: int, name: str) -> list:
    """One initial state per run (None: the default), from None, (k,) or (B, k); each
    run's simulation checks its size."""
    if value is None:
        return [None] * B
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1:
        return [arr] * B
    if arr.ndim != 2 or arr.shape[0] != B:
        raise ValueError(f"{name} has shape {arr.shape}: allowed is (2N,) or ({B}, 2N) finite "
                         "values")
    return list(arr)


def _rows(rows: list, idx: list[int], n: int, name: str) -> np.ndarray | None:
    """The (len(idx), n) initial states of a batch group (None: the defaults)."""
    if all(rows[b] is None for b in idx):
        return None
    arr = np.array([rows[b] for b in idx])
    if arr.shape != (len(idx), n) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} has shape {arr.shape[1:] if arr.ndim == 2 else arr.shape}: "
                         f"allowed is ({n},) or ({len(idx)}, {n}) finite values")
    return np.ascontiguousarray(arr)


def _batch_group(plants, controllers, reference, t_final, dt, nsteps, q0, qd0, loads, sensors,
                 actuation, torque_limit, q_bound, qd_bound, tau_bound, save_every, m, meta,
                 derived=True, integrator=("rk4", None, None, 0)):
    """Runs sharing a compiled law: their (cost, job) pairs (one :func:`_run` each, or one
    :func:`_dopri5_run`: ``integrator`` = (method, rtol, atol, max_evaluations)) and a
    function returning their results once the jobs have run (``derived``: as
    :func:`_result`'s)."""
    method, rtol, atol, max_evals = integrator
    B = len(controllers)
    n = plants[0].n_q
    robot0 = plants[0]
    lim = _limits(torque_limit, n, robot0, q_bound, qd_bound, tau_bound)
    starts = [_initial_state(reference, n, None if q0 is None else q0[b],
                             None if qd0 is None else qd0[b]) for b in range(B)]
    Q0 = np.ascontiguousarray([s[0] for s in starts])
    QD0 = np.ascontiguousarray([s[1] for s in starts])
    names = coordinate_names(robot0.n_sections)
    dobs = [_dob_setup(c, Q0[b], QD0[b], np.asarray(c.initial_state(), dtype=np.float64),
                       names) for b, c in enumerate(controllers)]
    z0s = [d[1] for d in dobs]
    nz = z0s[0].size
    Z0 = np.ascontiguousarray(np.array(z0s).reshape(B, nz))
    G = np.ascontiguousarray(np.array([c.packed() for c in controllers], dtype=np.float64))
    same = [c.model is p or c.model.params == p.params
            for c, p in zip(controllers, plants, strict=True)]
    LAs = [pack_loads(ld, p) for ld, p in zip(loads, plants, strict=True)]
    SAs = [s.pack(n, dt) for s in sensors]
    AAs = [actuation.pack(p) for p in plants]
    C = AAs[0].cab.beta.shape[0]
    ref = _reference_grid(reference, nsteps, dt, m, t_final)
    S = nsteps // save_every + 1
    sampled = any(not s.ideal for s in sensors)
    Q, QD, TAU = np.empty((B, S, n)), np.empty((B, S, n)), np.empty((B, S, n))
    Z = np.empty((B, S, nz))
    QM = np.empty((B, S if sampled else 0, 2 * n))
    FT = np.empty((B, S if actuation.tension else 0, C))
    info = np.zeros((B, 5), dtype=np.int64)
    nbuf = max(int(s.delay_samples) for s in sensors) + 1
    tips: list = [None] * B
    adaptive: list = [None] * B  # dopri5: (t_fail, the integrator's record) per run

    def one(b: int) -> None:
        if method == "dopri5":
            st, tf, jf, rows, record = _dopri5_run(
                controllers[b], plants[b], same[b], LAs[b], AAs[b], dobs[b][0], Q0[b].copy(),
                QD0[b].copy(), Z0[b].copy(), ref, dt, m, save_every, t_final, rtol, atol,
                max_evals, lim, Q[b], QD[b], Z[b], TAU[b], FT[b])
            info[b] = (st, 0, jf, 0, rows)
            adaptive[b] = (tf, record)
        else:
            _one_rk4(b)
        # the tips here, on the job's thread (their compiled loop overlaps the other
        # threads' runs; in results() they were serial: 0.6 of 9.8 s for 1000 runs)
        rows = int(info[b, 4])
        try:
            tips[b] = plants[b].section_tips(Q[b, :rows]) if rows else None
        except ValueError:
            tips[b] = None  # results() computes them again and raises as a single run does

    def _one_rk4(b: int) -> None:
        # the single runs' compiled loop (_run releases the GIL): the same numbers
        st, kf, jf, nr, rows, _ = _run(
            controllers[b].law, G[b], controllers[b].model.arrays, plants[b].arrays,
            same[b], LAs[b], SAs[b], AAs[b], dobs[b][0], Q0[b].copy(), QD0[b].copy(),
            Z0[b].copy(), np.zeros(n), ref, float(dt), 0, nsteps, nsteps, save_every, m, lim,
            Q[b], QD[b], Z[b], TAU[b], QM[b], FT[b], 0, np.zeros((nbuf, 2, n)), 0,
            np.zeros(C))
        info[b] = (st, kf, jf, nr, rows)

    def results() -> list[Result]:
        """The group's results, once its runs have run."""
        out = []
        names = coordinate_names(robot0.n_sections, robot0.coordinates)
        for b, (c, p) in enumerate(zip(controllers, plants, strict=True)):
            status, kfail, jfail, n_ref, rows = (int(x) for x in info[b])
            state_names = [f"{s}_{cn}" for s in c.state_names for cn in names] + dobs[b][2]
            stat = ("ok", "")
            tf, info_b = adaptive[b] or (None, {"method": "rk4", "dt_s": dt, "refine": m,
                                                 "refined_steps": n_ref})
            if status:
                stat = ("diverged", _divergence_message(status, kfail, jfail, dt, names,
                                                        state_names, c.name, t_fail=tf,
                                                        max_evaluations=max_evals)[0])
            t = np.arange(rows) * dt * save_every
            qm = QM[b, :rows] if sensors[b].ideal is False and QM.shape[1] else None
            ft = FT[b, :rows] if actuation.tension else None
            out.append(_result(p, c, reference, loads[b], sensors[b], actuation, same[b],
                               torque_limit, lim, t_final, info_b, meta, t, Q[b, :rows],
                               QD[b, :rows], Z[b, :rows], TAU[b, :rows], qm, ft,
                               *_reference_rows(ref, m, save_every, rows), state_names, names,
                               stat, derived=derived, tips=tips[b]))
        return out

    cost = float(nsteps * n)
    return [(cost, (lambda b=b: one(b))) for b in range(B)], results


def batch_threads() -> int:
    """numba's thread count (what :func:`simulate_batch` runs on)."""
    return numba.get_num_threads()
