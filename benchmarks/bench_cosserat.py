"""Cost of the Cosserat reference and of arcs per section (issue 13).

Run: ``python benchmarks/bench_cosserat.py`` (~15 s with a warm numba cache).

Prints, for the Table 3 robot with a consistent backbone (``paper_consistent(2)``), a
horizontal cantilever under its own weight with slack cables:

1. ms per :func:`hrcr.cosserat.static_shape` (shooting with load continuation) beside
   ms per :func:`hrcr.statics.equilibrium` of the PCC model with k = 1, 2, 5, 10 arcs
   per section (the baseline, same process, same loads), their ratio and each tip's
   distance from the rod's;
2. the cost of a plant step with k = 5 arcs relative to k = 1: µs per compiled
   ``forward_dynamics_ws`` (one RK4 stage of the plant) and ms per closed-loop
   ``simulate`` step (the PID with the plant's own model, 1 s of the step scenario),
   each as a ratio k = 5 / k = 1.
"""

from __future__ import annotations

import statistics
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

from hrcr.controllers import PID
from hrcr.cosserat import static_shape
from hrcr.dynamics.model import forward_dynamics_ws, make_fast_workspace
from hrcr.simulate import simulate
from hrcr.statics import equilibrium
from hrcr.trajectories import StepReference


def best(fn, repeat=5):
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out), statistics.median(out)


@njit(cache=True)
def _fd_loop(q, qd, tau, A, k):
    n = q.shape[0]
    M = np.empty((n, n))
    h = np.empty(n)
    G = np.empty(n)
    qdd = np.empty(n)
    ws = make_fast_workspace(n)
    acc = 0.0
    for _ in range(k):
        forward_dynamics_ws(q, qd, tau, A, M, h, G, qdd, ws)
        acc += qdd[0]
    return acc


def main() -> None:
    params = hrcr.params.paper_consistent(2)
    one = hrcr.ContinuumRobot(params)
    f = np.zeros(one.n_cables)

    print("1. one static solve, paper_consistent(2) cantilever under its own weight "
          "(best / median of 3)")
    shape = static_shape(one, f)  # compile / load
    wc, wcm = best(lambda: static_shape(one, f), repeat=3)
    print(f"   Cosserat static_shape: {wc * 1e3:8.1f} ms (median {wcm * 1e3:.1f}), "
          f"{shape.continuation_steps} load steps, relative residual "
          f"{shape.relative_residual:.1e}")
    print(f"   {'arcs':>4} {'PCC equilibrium ms':>19} {'Cosserat / PCC':>15} "
          f"{'tip error mm':>13}")
    for k in (1, 2, 5, 10):
        rob = hrcr.ContinuumRobot(params.with_arcs(k))
        eq = equilibrium(rob, f)
        wp, _ = best(lambda rob=rob: equilibrium(rob, f), repeat=3)
        err = 1e3 * float(np.linalg.norm(eq.tip - shape.tip))
        print(f"   {k:>4} {wp * 1e3:19.2f} {wc / wp:15.0f} {err:13.2f}")

    print("\n2. plant step cost, k = 5 arcs per section against k = 1")
    sc_q = np.deg2rad([40.0, 30.0, 60.0, -45.0])
    rows = {}
    n, T = 20000, 1.0
    for k in (1, 5):
        rob = hrcr.ContinuumRobot(params.with_arcs(k))
        # the same shape: each arc bent by θ_i/k, the section's φ_i on its first arc only
        q = np.zeros(rob.n_q)
        for i in range(2):
            q[2 * k * i:2 * k * (i + 1):2] = sc_q[2 * i] / k
            q[2 * k * i + 1] = sc_q[2 * i + 1]
        qd = np.full(rob.n_q, 0.1)
        tau = np.zeros(rob.n_q)
        _fd_loop(q, qd, tau, rob.arrays, 10)
        w, _ = best(lambda rob=rob, q=q, qd=qd, tau=tau: _fd_loop(q, qd, tau, rob.arrays, n))
        ref = StepReference(q)
        ctrl = PID(rob)
        simulate(rob, ctrl, ref, t_final=0.1, q0=np.zeros(rob.n_q))
        ws, _ = best(lambda rob=rob, ctrl=ctrl, ref=ref: simulate(
            rob, ctrl, ref, t_final=T, q0=np.zeros(rob.n_q)), repeat=3)
        steps = int(round(T / ctrl.default_dt))
        rows[k] = (w / n * 1e6, ws / steps * 1e3)
        print(f"   k = {k}: {rob.n_q:>2} coordinates, forward dynamics {rows[k][0]:8.2f} µs, "
              f"closed-loop step {rows[k][1]:8.4f} ms")
    print(f"   ratio k = 5 / k = 1: forward dynamics {rows[5][0] / rows[1][0]:.1f}x, "
          f"closed-loop step {rows[5][1] / rows[1][1]:.1f}x")


if __name__ == "__main__":
    main()
