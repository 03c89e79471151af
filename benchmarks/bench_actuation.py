"""Cost of tension allocation and of one static equilibrium (issue 9).

Run: ``python benchmarks/bench_actuation.py`` (~10 s with a warm numba cache).

Prints, for the Table 3 geometry with a consistent backbone (``paper_consistent``,
N = 1, 2, 3, 5):

* µs per call of the compiled allocation kernel ``allocate_ws`` (a loop of calls inside
  one numba function, as the closed loop would run it), against one model evaluation
  ``eval_fast_ws`` (M, h, G) and one ``forward_dynamics_ws`` (the model plus the Cholesky
  solve) in the same process: the ratio is what the allocation adds per model evaluation.
  An RK4 step evaluates the model four times; with one allocation per step (a controller
  held over the step) the allocation's share of a closed-loop run is
  t_alloc / (t_alloc + 4 t_fd), with one per stage t_alloc / (t_alloc + t_fd). The issue
  asks for ≤ 10 % of a closed-loop run. The loop allocates once per step without upper
  tension limits (exact wherever the map is regular), at every stage with limits;
  ``bench_engine.py`` 2b measures both in whole runs.
* the same allocation by ``scipy.optimize.lsq_linear`` (bounded least squares with a
  small Tikhonov term for the least-norm solution) as the baseline, and the ratio;
* ms per ``hrcr.statics.equilibrium`` (Python API, from the default start, gravity and a
  tip force) against ``scipy.optimize.root`` (``hybr``) on the same residual, with hrcr's
  exact Jacobian, from the same start; the issue asks for ≤ 2 ms. ``root`` looks for any
  zero of the residual and can land on another (possibly unstable) equilibrium; hrcr's
  default descends the total potential to a stable one: both are printed.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

try:
    import hrcr
except ImportError:  # running from a clone without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    import hrcr

from _bench import best, eval_loop, fd_loop
from scipy.optimize import lsq_linear, root

from hrcr._borrow import borrowed
from hrcr.actuation import allocate_ws, make_allocate_workspace
from hrcr.statics import default_start, equilibrium, static_hessian


@njit(cache=True)
def _alloc_loop(Q, TAU, cab, lo, hi, F, T):
    cab = borrowed(cab)  # as the closed loop passes it (and as eval_loop passes the model)
    work = make_allocate_workspace(cab.length.shape[0], cab.beta.shape[0])
    s = 0
    for k in range(Q.shape[0]):
        s |= allocate_ws(Q[k], TAU[k], cab, lo, hi, 1e-9, F[k], T[k], work)
    return s


def bench_allocation(n: int, rng, K: int = 20000) -> None:
    robot = hrcr.ContinuumRobot.paper_consistent(n)
    cab = robot.cable_arrays()
    C = robot.n_cables
    Q = np.empty((K, 2 * n))
    Q[:, 0::2] = rng.uniform(0.2, 2.5, (K, n))
    Q[:, 1::2] = rng.uniform(-np.pi, np.pi, (K, n))
    QD = rng.normal(size=Q.shape)
    TAU = robot.cable_torque(Q, rng.uniform(0.0, 10.0, (K, C)))
    lo, hi = np.full(C, 1.0), np.full(C, np.inf)
    F = np.empty((K, C))
    T = np.empty_like(Q)
    _alloc_loop(Q[:2], TAU[:2], cab, lo, hi, F[:2], T[:2])
    eval_loop(Q[:2], QD[:2], robot.arrays)
    fd_loop(Q[:2], QD[:2], TAU[:2], robot.arrays)
    t_a = best(lambda: _alloc_loop(Q, TAU, cab, lo, hi, F, T))[0] / K
    t_e = best(lambda: eval_loop(Q, QD, robot.arrays))[0] / K
    t_f = best(lambda: fd_loop(Q, QD, TAU, robot.arrays))[0] / K
    # baseline: lsq_linear on a few configurations
    m = 50
    t0 = time.perf_counter()
    for k in range(m):
        A = -robot.cable_jacobian(Q[k]).T
        eps = 1e-7 * np.linalg.norm(A)
        lsq_linear(np.vstack([A, eps * np.eye(C)]), np.concatenate([TAU[k], np.zeros(C)]),
                   bounds=(lo, hi), method="bvls", tol=1e-12)
    t_l = (time.perf_counter() - t0) / m
    # the force the tensions make, from the cable map (the kernel returns the request when
    # it is exact)
    err = np.max(np.abs(robot.cable_torque(Q, F) - TAU)) / np.max(np.abs(TAU))
    print(f"N = {n}: allocate_ws {t_a * 1e6:7.3f} µs/call | eval_fast_ws {t_e * 1e6:7.3f} µs "
          f"(ratio {t_a / t_e:5.3f}) | forward_dynamics_ws {t_f * 1e6:7.3f} µs (ratio "
          f"{t_a / t_f:5.3f}) | share of a closed-loop RK4 run: {t_a / (t_a + 4 * t_f):6.2%} "
          f"(one per step), {t_a / (t_a + t_f):6.2%} (one per stage) | lsq_linear "
          f"{t_l * 1e6:8.1f} µs (hrcr {t_l / t_a:7.0f}x faster) | max rel. τ error {err:.1e}")


def bench_equilibrium(n: int, rng, repeat: int = 50) -> None:
    robot = hrcr.ContinuumRobot.paper_consistent(n)
    C = robot.n_cables
    f = rng.uniform(0.5, 4.0, C)
    F = np.array([0.0, 0.02, 0.0])
    eq = equilibrium(robot, f, tip_force=F)  # compile / warm
    t0 = time.perf_counter()
    for _ in range(repeat):
        eq = equilibrium(robot, f, tip_force=F)
    t_h = (time.perf_counter() - t0) / repeat

    def fun(q):
        H, r = static_hessian(robot, q, f, tip_force=F)
        return r, H

    q0 = default_start(robot, f, tip_force=F)
    t0 = time.perf_counter()
    for _ in range(max(1, repeat // 5)):
        sol = root(fun, q0, jac=True, method="hybr", tol=1e-13)
    t_r = (time.perf_counter() - t0) / max(1, repeat // 5)
    same = np.allclose(robot.tip(sol.x), eq.tip, atol=1e-8)
    root_stable = bool(np.linalg.eigvalsh(fun(sol.x)[1])[0] > 0)
    rel = np.linalg.norm(fun(sol.x)[0]) / np.linalg.norm(robot.elastic(eq.q))
    print(f"N = {n}: equilibrium {t_h * 1e3:6.3f} ms ({eq.iterations} iterations, relative "
          f"residual {eq.relative_residual:.1e}, {'stable' if eq.stable else 'unstable'}) | "
          f"scipy root (hybr, exact Jacobian) {t_r * 1e3:6.3f} ms, {sol.nfev} evaluations, "
          f"success {sol.success}, residual/‖kθ‖ {rel:.1e}, same tip {same}, "
          f"{'stable' if root_stable else 'unstable'} | ratio "
          f"{t_r / t_h:4.1f}")


def main() -> None:
    rng = np.random.default_rng(9)
    print("tension allocation (compiled kernel, per call)")
    for n in (1, 2, 3, 5):
        bench_allocation(n, rng)
    print("\nstatic equilibrium (Python API), paper_consistent with gravity and a tip force")
    for n in (1, 2, 3, 5):
        bench_equilibrium(n, rng)


if __name__ == "__main__":
    main()
