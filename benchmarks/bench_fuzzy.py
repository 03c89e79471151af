"""Time one FLC evaluation: numba exact-centroid kernel vs scikit-fuzzy.

Run as ``python benchmarks/bench_fuzzy.py`` (with ``src`` on the path or hrcr
installed).  Both controllers use ``FuzzySets.paper_tuned()``; scikit-fuzzy gets
the same trapezoids on universes of 2001 points (step 1e-3 normalised), the
discretisation under which tests/test_fuzzy.py checks agreement.  Takes ~10 s.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from numba import njit

from hrcr.controllers.fuzzy_engine import (
    FuzzySets,
    flc_eval,
    flc_eval_many,
    skfuzzy_reference,
)


def main() -> None:
    """Run the benchmark and print the figures."""
    sets = FuzzySets.paper_tuned()
    args = sets.kernel_args()
    rng = np.random.default_rng(0)
    n = 200_000
    es = rng.uniform(-1.2, 1.2, n) / sets.k_e
    vs = rng.uniform(-1.2, 1.2, n) / sets.k_edot

    # Compilation of a fresh, uncached copy of the kernel (same code).
    fresh = njit(cache=False)(flc_eval.py_func)
    t0 = time.perf_counter()
    fresh(0.1, 0.2, *args)
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    flc_eval(0.1, 0.2, *args)  # cache load (or compile) of the library kernel
    t_first = time.perf_counter() - t0
    flc_eval_many(es[:10], vs[:10], *args)

    # Per call from Python (includes numba dispatch of 9 arguments).
    best_py = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for i in range(n):
            flc_eval(es[i], vs[i], *args)
        best_py = min(best_py, (time.perf_counter() - t0) / n)
    # Per evaluation inside compiled code (as in the closed-loop integrators).
    best_nb = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        flc_eval_many(es, vs, *args)
        best_nb = min(best_nb, (time.perf_counter() - t0) / n)

    # scikit-fuzzy, same process, same sets.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = skfuzzy_reference(sets)
        m = 100
        sim.input["e"] = es[0]
        sim.input["edot"] = vs[0]
        sim.compute()  # warm-up
        t0 = time.perf_counter()
        worst = 0.0
        for i in range(m):
            sim.input["e"] = es[i]
            sim.input["edot"] = vs[i]
            sim.compute()
            worst = max(worst, abs(sim.output["u"] - flc_eval(es[i], vs[i], *args)))
        t_sk = (time.perf_counter() - t0) / m

    print(f"numba compile (uncached copy)      : {t_compile:8.3f} s")
    print(f"numba first call (cache load)      : {t_first * 1e3:8.3f} ms")
    print(f"flc_eval, called from Python        : {best_py * 1e6:8.3f} us/call")
    print(f"flc_eval, inside compiled loop      : {best_nb * 1e6:8.3f} us/call")
    print(f"skfuzzy ControlSystemSimulation     : {t_sk * 1e6:8.1f} us/call (2001-pt universes)")
    print(f"speed ratio (Python-called kernel)  : {t_sk / best_py:8.0f} x")
    print(f"speed ratio (compiled loop)         : {t_sk / best_nb:8.0f} x")
    print(f"max |numba - skfuzzy| over {m} calls : {worst:.2e} rad/s^2")


if __name__ == "__main__":
    main()
