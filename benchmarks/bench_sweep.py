"""Sweep speed (issue 10 §5): the local backend, Dask, scaling and per-task overhead.

Run: ``python benchmarks/bench_sweep.py`` (``--runs`` sets the sweep size, default
10000: the 10 s step of §7.1 under the SMC with a random plant mismatch, mass and
stiffness each uniform in ±30 %, integrated as the built-in mismatch sweeps are, by the
adaptive ``dopri5`` at its default tolerance). Prints, each beside its target:

1. the local backend (numba's threads in one process): runs/s (target: 10,000 runs in
   ≤ 60 s on 2 cores), and the baseline: the first ``--baseline-runs`` runs with 5 ms
   RK4, in the same process;
2. the same sweep through Dask on a 2-worker ``LocalCluster`` (one thread each): its
   overhead over the local backend (target ≤ 20 %), with and without the cluster's start;
3. the Dask backend on 1 and on 2 workers (measured scaling) and the per-task overhead
   (tasks of one 10 ms run each).

Both backends write the same table (checked here as well). Nothing is asserted.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

try:
    import hrcr  # noqa: F401
except ImportError:  # running from a clone without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from hrcr.sweep import run_sweep, spec_from_text

SPEC = """
[sweep]
name = "bench"
scenarios = ["step"]
controllers = ["smc"]
sampler = "random"
n_samples = {n}
seed = 0
chunk_size = {chunk}

[scenario]
method = "{method}"
{extra}
[parameters]
"plant.mass_scale" = {{ low = 0.7, high = 1.3 }}
"plant.stiffness_scale" = {{ low = 0.7, high = 1.3 }}
"""


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def dask_round(workers: int, spec, warm, tasks: int, tmp: Path):
    """The sweep on a fresh LocalCluster of ``workers`` processes, and the overhead probe:
    (sweep s, cluster start s, table, probe on Dask s, probe locally s)."""
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None)
    client = Client(cluster)
    start = time.perf_counter() - t0
    addr = cluster.scheduler_address  # run_sweep reuses it, as a user's cluster would be
    try:
        run_sweep(warm, tmp / f"warm{workers}.parquet", backend="dask", scheduler=addr)
        t, tab = timed(lambda: run_sweep(spec, tmp / f"dask{workers}.parquet", backend="dask",
                                         scheduler=addr))
        short = "t_final_s = 0.01"
        probe = spec_from_text(SPEC.format(n=tasks, chunk=1, extra=short, method="dopri5"))
        run_sweep(spec_from_text(SPEC.format(n=2, chunk=1, extra=short, method="dopri5")),
                  tmp / f"pw{workers}.parquet", backend="dask", scheduler=addr)
        tp, _ = timed(lambda: run_sweep(probe, tmp / f"probe{workers}.parquet",
                                        backend="dask", scheduler=addr))
        tl, _ = timed(lambda: run_sweep(probe, tmp / f"probel{workers}.parquet"))
    finally:
        client.close()
        cluster.close()
    return t, start, tab, tp, tl


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10000)
    ap.add_argument("--chunk-size", type=int, default=250)
    ap.add_argument("--tasks", type=int, default=200, help="tasks of the overhead probe")
    ap.add_argument("--baseline-runs", type=int, default=1000,
                    help="runs of the RK4 baseline")
    args = ap.parse_args(argv)
    import numba

    N = args.runs
    spec = spec_from_text(SPEC.format(n=N, chunk=args.chunk_size, extra="", method="dopri5"))
    warm = spec_from_text(SPEC.format(n=4, chunk=2, extra="", method="dopri5"))
    tmp = Path(tempfile.mkdtemp(prefix="hrcr-bench-sweep-"))
    print(f"{os.cpu_count()} CPUs, numba threads {numba.get_num_threads()}; {N} runs of the "
          f"10 s step (SMC, random mass and stiffness ±30 %), chunks of {args.chunk_size}")
    run_sweep(warm, tmp / "warm.parquet")  # compile / load the cache
    t_local, table = timed(lambda: run_sweep(spec, tmp / "local.parquet"))
    ok = sum(s == "ok" for s in table.column("status").to_pylist())
    target = 60.0 * N / 10000
    print(f"1. local (threads): {t_local:.2f} s, {N / t_local:.1f} runs/s ({ok} ok); target "
          f"{N} runs in <= {target:.1f} s: {'PASS' if t_local <= target else 'FAIL'}")
    # the baseline, in this process: the first runs again with 5 ms RK4 (the sweeps'
    # integrator before they took dopri5)
    nb = min(N, args.baseline_runs)
    rk4 = spec_from_text(SPEC.format(n=nb, chunk=args.chunk_size, extra="", method="rk4"))
    run_sweep(spec_from_text(SPEC.format(n=4, chunk=2, extra="", method="rk4")),
              tmp / "warm4.parquet")
    t_rk4, _ = timed(lambda: run_sweep(rk4, tmp / "rk4.parquet"))
    print(f"   baseline: the first {nb} runs with RK4 at 5 ms: {nb / t_rk4:.1f} runs/s; "
          f"dopri5 {(N / t_local) / (nb / t_rk4):.2f}x faster")

    results = {w: dask_round(w, spec, warm, args.tasks, tmp) for w in (1, 2)}
    t2, start2, tab2 = results[2][:3]
    over = t2 / t_local - 1.0
    over_start = (t2 + start2) / t_local - 1.0
    same = tab2.equals(table)
    print(f"2. Dask LocalCluster, 2 workers: {t2:.2f} s ({N / t2:.1f} runs/s), overhead "
          f"{100 * over:+.1f} % over local ({100 * over_start:+.1f} % with the cluster's "
          f"{start2:.1f} s start); target <= 20 %: {'PASS' if over <= 0.2 else 'FAIL'}; "
          f"same table as local: {same}")
    t1 = results[1][0]
    print(f"3. Dask scaling: 1 worker {t1:.2f} s ({N / t1:.1f} runs/s), 2 workers {t2:.2f} s "
          f"({N / t2:.1f} runs/s): speed-up {t1 / t2:.2f}x on 2 workers")
    for w in (1, 2):
        tp, tl = results[w][3], results[w][4]
        print(f"   per-task overhead ({w} worker{'s' if w > 1 else ''}): {args.tasks} tasks of "
              f"one 10 ms run: {1e3 * tp / args.tasks:.1f} ms per task on Dask vs "
              f"{1e3 * tl / args.tasks:.1f} ms per chunk locally, i.e. "
              f"{1e3 * (tp * w - tl) / args.tasks:.1f} ms of worker time per task")


if __name__ == "__main__":
    main()
