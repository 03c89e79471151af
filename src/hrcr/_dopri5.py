"""The compiled adaptive integrator of :func:`hrcr.simulate.simulate` (``method="dopri5"``).

Dormand–Prince 5(4) with error control, the pair and step-size controller of SciPy's
``RK45`` (Dormand & Prince 1980; Shampine's quartic dense output, 1986), run in compiled
code over the closed loop's stage (:func:`hrcr.simulate._stage`): the same plant,
controller, sensor, loads and actuation as the RK4 loop, one compiled call per run.

- **Step control** (as SciPy's): the local error estimate h·Σ E_s k_s, scaled per state
  by ``atol + rtol·max(|y|, |y_new|)``, in the RMS norm; a step is accepted when that
  norm is < 1, and the next step is the last one times min(10, 0.9·norm^(−1/5)) (after a
  rejection in the same step: at most 1), a rejected one times max(0.2, 0.9·norm^(−1/5)).
  A stage whose state is not finite, whose τ is not finite or whose mass matrix is not
  positive definite rejects the step (×0.2): too large a step is not a divergence. The
  first step is the output spacing, steps are at most 20 output spacings.
- **Kinks** (the SMC's boundary layer, the FLC's set boundaries, a load step) need no
  special care: the error control shortens the steps across them.
- **Rows** are written every ``dt_out`` seconds from the dense output (q, q̇ and the
  controller's states, fourth order); τ (and the cable tensions) of a row are the
  controller's at that row's state, as in the RK4 loop's rows.
- **References** that vary in time are read from their grid (every ``rdt`` s) by quintic
  Hermite interpolation of (q_d, q̇_d, q̈_d) at the grid points: q_d, q̇_d, q̈_d are that
  polynomial and its derivatives (errors O(rdt⁶), O(rdt⁵), O(rdt⁴)).
- A step size under 10 ulp of t, or more than ``max_evaluations`` stages, ends the run
  with a status (9, 7), as a divergence does; so do the RK4 loop's divergence checks
  after every accepted step.

Continuous-time controllers only (an ideal sensor): a sampled controller steps at its
rate, which the fixed-step RK4 loop does exactly.
"""

from __future__ import annotations

import math

import numpy as np

from ._borrow import unowned
from ._jit import njit
from .simulate import _check, _copy3, _keep, _reference_at, _save_row, _stage_inlined

#: the Dormand–Prince tableau (SciPy's RK45): nodes, coefficients, 5th-order weights,
#: error weights (5th − 4th order, over 7 stages with the FSAL one) and dense output
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
])
_E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
_P = np.array([
    [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933,
     87487479700 / 32700410799],
    [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408,
     701980252875 / 199316789632],
    [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
])
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
#: the longest step, in output spacings
MAX_STEP_ROWS = 20.0
#: statuses of this loop beyond the RK4 loop's (hrcr.simulate._STATUS)
TOO_MANY, TOO_SMALL = 7, 9


def work(n: int, nc: int, nz: int) -> tuple:
    """The loop's work arrays for n plant and nc controller coordinates, nz controller
    states: (stage rates KQ, KV, KZ (7, ·); stage state tq, tv, tz; new state qn, qdn,
    zn; row state; the stages' and the rows' τ; ż scratch; one-row reference buffers;
    :func:`hrcr.simulate._save_row`'s measurement arrays, empty here)."""
    e = np.empty
    return ((e((7, n)), e((7, n)), e((7, nz))), (e(n), e(n), e(nz)), (e(n), e(n), e(nz)),
            (e(n), e(n), e(nz)), e(nc), e(nc), e(nz), (e((1, nc)), e((1, nc)), e((1, nc))),
            (e((0, 2 * nc)), np.zeros((1, 2, nc))))


@unowned
def _reference_interp(ref, rdt, t, buf):
    """(q_d, q̇_d, q̈_d) at time t into the one-row ``buf`` from the grid ``ref`` (rows
    every ``rdt`` s): the quintic Hermite polynomial through (q_d, q̇_d, q̈_d) at the
    two grid points around t, and its derivatives."""
    rows = ref[0].shape[0]
    x = t / rdt
    i = int(math.floor(x))
    if i > rows - 2:
        i = rows - 2
    if i < 0:
        i = 0
    u = x - i
    if u > 1.0:
        u = 1.0
    if u < 0.0:
        u = 0.0
    u2 = u * u
    u3 = u2 * u
    u4 = u3 * u
    u5 = u4 * u
    # the quintic Hermite basis (values, derivative and second derivative in u)
    h0 = 1.0 - 10.0 * u3 + 15.0 * u4 - 6.0 * u5
    h1 = u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5
    h2 = 0.5 * u2 - 1.5 * u3 + 1.5 * u4 - 0.5 * u5
    h5 = 10.0 * u3 - 15.0 * u4 + 6.0 * u5
    h4 = -4.0 * u3 + 7.0 * u4 - 3.0 * u5
    h3 = 0.5 * u3 - u4 + 0.5 * u5
    d0 = -30.0 * u2 + 60.0 * u3 - 30.0 * u4
    d1 = 1.0 - 18.0 * u2 + 32.0 * u3 - 15.0 * u4
    d2 = u - 4.5 * u2 + 6.0 * u3 - 2.5 * u4
    d4 = -12.0 * u2 + 28.0 * u3 - 15.0 * u4
    d3 = 1.5 * u2 - 4.0 * u3 + 2.5 * u4
    s0 = -60.0 * u + 180.0 * u2 - 120.0 * u3
    s1 = -36.0 * u + 96.0 * u2 - 60.0 * u3
    s2 = 1.0 - 9.0 * u + 18.0 * u2 - 10.0 * u3
    s4 = -24.0 * u + 84.0 * u2 - 60.0 * u3
    s3 = 3.0 * u - 12.0 * u2 + 10.0 * u3
    Q, QD, QDD = ref
    bq, bqd, bqdd = buf
    r2 = rdt * rdt
    for j in range(bq.shape[1]):
        a0, a1 = Q[i, j], Q[i + 1, j]
        v0, v1 = QD[i, j] * rdt, QD[i + 1, j] * rdt
        c0, c1 = QDD[i, j] * r2, QDD[i + 1, j] * r2
        bq[0, j] = h0 * a0 + h1 * v0 + h2 * c0 + h5 * a1 + h4 * v1 + h3 * c1
        bqd[0, j] = (d0 * a0 + d1 * v0 + d2 * c0 - d0 * a1 + d4 * v1 + d3 * c1) / rdt
        bqdd[0, j] = (s0 * a0 + s1 * v0 + s2 * c0 - s0 * a1 + s4 * v1 + s3 * c1) / r2


#: what the loop's one evaluation of the closed loop is for
_ROW0, _FIRST, _STAGE, _ROW = 0, 1, 2, 3


@unowned
def _loop(law, g, Ac, Ap, same, LA, AA, DA, q, qd, z, ref, rdt, dt_out, t_final, rtol, atol,
          max_evals, lim, Q, QD, Z, TAU, FT, W, KS, tst, new, rowst, tau, tau_row, zdot, buf,
          meas):
    """Integrate (q, q̇, z) from 0 to ``t_final``; rows every ``dt_out`` into Q, QD, Z,
    TAU (and FT). Returns (status, t_fail, coordinate, rows, accepted, rejected,
    evaluations).

    Every evaluation of the closed loop (row 0, the first stage, each step's stages 1–6,
    the rows between steps) goes through one inlined :func:`hrcr.simulate._stage`, as in
    the RK4 loop: ``phase`` says what it is for, and what follows it.
    """
    KQ, KV, KZ = KS
    tq, tv, tz = tst
    qn, qdn, zn = new
    rq, rqd, rz = rowst
    QM, ybuf = meas
    n = q.shape[0]
    nrows = Q.shape[0]
    constant = ref[0].shape[0] == 1
    if constant:
        _reference_at(ref, 0, buf[0][0], buf[1][0], buf[2][0])
    t = 0.0
    t_new = 0.0
    h = dt_out
    hmax = MAX_STEP_ROWS * dt_out
    hmin = 0.0
    factor = 1.0
    rej = False
    evals = 0
    accepted = 0
    rejected = 0
    si = 0
    s = 0
    phase = _ROW0
    while True:
        # --- what to evaluate: (te, state, outputs, plant) -------------------------------
        xq, xv, xz = q, qd, z
        kv, kz, tout = tv, zdot, tau_row
        te = t
        full = True
        if phase == _ROW0:
            full = False
        elif phase == _FIRST:
            kv, kz, tout = KV[0], KZ[0], tau
        elif phase == _STAGE:
            _combine(q, KQ, s, h, tq)
            _combine(qd, KV, s, h, tv)
            _combine(z, KZ, s, h, tz)
            for j in range(n):
                KQ[s, j] = tv[j]
            xq, xv, xz = tq, tv, tz
            kv, kz, tout = KV[s], KZ[s], tau
            te = t + _C[s] * h
        else:  # a row between t and t_new, from the dense output
            te = si * dt_out
            x = min((te - t) / h, 1.0)
            _dense(q, KQ, x, h, rq)
            _dense(qd, KV, x, h, rqd)
            _dense(z, KZ, x, h, rz)
            xq, xv, xz = rq, rqd, rz
            full = False
        # --- the evaluation ------------------------------------------------------------
        if not constant:
            _reference_interp(ref, rdt, te, buf)
        st, _ = _stage_inlined(law, g, Ac, Ap, same, LA, AA, DA, False, te, xq, xv, xz, buf,
                               0, lim, W, kv, kz, tout, True, full)
        if full:
            evals += 1
        # --- what follows --------------------------------------------------------------
        end_step = False
        begin = False
        if phase == _ROW0 or phase == _ROW:
            if st:
                return st & 15, te, st >> 4, si, accepted, rejected, evals
            _keep(W, tout, AA, False)
            si = _save_row(si, xq, xv, xz, W.tau_save, W.f_save, ybuf, 0, Q, QD, Z, TAU, QM,
                           FT)
            if phase == _ROW0:
                phase = _FIRST
                continue
            if _row_due(si, nrows, dt_out, t_new, t_final):
                continue  # the next row of this step
            end_step = True
        elif phase == _FIRST:
            if st:
                return st & 15, 0.0, st >> 4, si, accepted, rejected, evals
            for j in range(n):
                KQ[0, j] = qd[j]
            begin = True
        else:  # a stage of the step from t to t_new
            if not st and s < 6:
                s += 1
                continue
            err = np.inf
            if not st:
                _copy3(tq, tv, tz, qn, qdn, zn)
                err = _error_norm(q, qd, z, qn, qdn, zn, KQ, KV, KZ, h, rtol, atol)
            if err < 1.0:
                factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err ** -0.2)
                if rej:
                    factor = min(1.0, factor)
                accepted += 1
                if _row_due(si, nrows, dt_out, t_new, t_final):
                    phase = _ROW  # the rows in (t, t_new], then the step's end
                    continue
                end_step = True
            else:
                # rejected: a shorter step from the same state
                h *= max(MIN_FACTOR, SAFETY * err ** -0.2) if math.isfinite(err) else MIN_FACTOR
                rej = True
                rejected += 1
                if evals > max_evals:
                    return TOO_MANY, t, 0, si, accepted, rejected, evals
                if h < hmin:
                    code = (st & 15) if st else TOO_SMALL
                    return code, t, st >> 4, si, accepted, rejected, evals
                t_new = _step_end(t, h, t_final)
                h = t_new - t
                s = 1
                continue
        if end_step:
            # the new state; the FSAL stage's rates are the next step's first
            _copy3(qn, qdn, zn, q, qd, z)
            _copy3(KQ[6], KV[6], KZ[6], KQ[0], KV[0], KZ[0])
            t = t_new
            st, jc = _check(q, qd, z, tau, lim)  # τ at the new state: the FSAL stage's
            if st:
                return st, t, jc, si, accepted, rejected, evals
            if t >= t_final:  # (rows end before t_final when save_every does not divide it)
                return 0, t, 0, si, accepted, rejected, evals
            h *= factor
            begin = True
        if begin:
            # a step from (t, q, q̇, z), its first stage's rates in KQ[0], KV[0], KZ[0]
            if evals > max_evals:
                return TOO_MANY, t, 0, si, accepted, rejected, evals
            h = min(h, hmax, t_final - t)
            hmin = 10.0 * (np.nextafter(t, np.inf) - t)
            if h < hmin:
                return TOO_SMALL, t, 0, si, accepted, rejected, evals
            rej = False
            factor = 1.0
            t_new = _step_end(t, h, t_final)
            h = t_new - t
            s = 1
            phase = _STAGE
    return 0, t, 0, si, accepted, rejected, evals


@njit(cache=True, inline="always")
def _combine(y, K, s, h, out):
    """out ← y + h·Σ_{k<s} a_sk K_k: the state of stage s."""
    for j in range(y.shape[0]):
        acc = 0.0
        for k in range(s):
            acc += _A[s, k] * K[k, j]
        out[j] = y[j] + h * acc


@njit(cache=True, inline="always")
def _dense(y, K, x, h, out):
    """out ← y + h·Σ_p (Σ_k K_k P_kp) x^(p+1): the dense output at the step's fraction x."""
    for j in range(y.shape[0]):
        d = 0.0
        xp = 1.0
        for p in range(4):
            xp *= x
            c = 0.0
            for k in range(7):
                c += K[k, j] * _P[k, p]
            d += c * xp
        out[j] = y[j] + h * d


@njit(cache=True, inline="always")
def _step_end(t, h, t_final):
    """The end of a step of h from t: t_final itself when the step reaches it or would
    leave less than 10 ulp of it (t + (t_final − t) can round below t_final)."""
    if t + h >= t_final - 10.0 * (np.nextafter(t_final, np.inf) - t_final):
        return t_final
    return t + h


@njit(cache=True, inline="always")
def _row_due(si, nrows, dt_out, t_new, t_final):
    """Row ``si`` (at si·dt_out) lies in the step ending at t_new (all rows do in the last)."""
    return si < nrows and (t_new >= t_final or si * dt_out <= t_new + 1e-9 * dt_out)


@njit(cache=True, inline="always")
def _error_norm(q, qd, z, qn, qdn, zn, KQ, KV, KZ, h, rtol, atol):
    """The RMS norm of the step's error estimate h·Σ E_s k_s, scaled per state by
    atol + rtol·max(|y|, |y_new|)."""
    n = q.shape[0]
    nz = z.shape[0]
    acc = 0.0
    for j in range(n):
        eq = 0.0
        ev = 0.0
        for k in range(7):
            eq += _E[k] * KQ[k, j]
            ev += _E[k] * KV[k, j]
        r = h * eq / (atol + rtol * max(abs(q[j]), abs(qn[j])))
        acc += r * r
        r = h * ev / (atol + rtol * max(abs(qd[j]), abs(qdn[j])))
        acc += r * r
    for j in range(nz):
        ez = 0.0
        for k in range(7):
            ez += _E[k] * KZ[k, j]
        r = h * ez / (atol + rtol * max(abs(z[j]), abs(zn[j])))
        acc += r * r
    return math.sqrt(acc / (2 * n + nz))


def run(law, g, Ac, Ap, same, LA, AA, DA, q, qd, z, ref, rdt, dt_out, t_final, rtol, atol,
        max_evals, lim, Q, QD, Z, TAU, FT, W):
    """:func:`_loop` with its work arrays (allocated here); called from Python, it
    releases the GIL. Returns (status, t_fail, coordinate, rows, accepted, rejected,
    evaluations)."""
    return _loop(law, g, Ac, Ap, same, LA, AA, DA, q, qd, z, ref, float(rdt), float(dt_out),
                 float(t_final), float(rtol), float(atol), int(max_evals), lim, Q, QD, Z,
                 TAU, FT, W, *work(q.shape[0], TAU.shape[1], z.shape[0]))
