"""Speed and accuracy of the closed-loop simulator on the §7.1 step study (issue 3).

Run: ``python benchmarks/bench_simulate.py`` (``--repeats`` sets the timed runs, default 3;
``--dts`` extra RK4 steps in ms, default 1 2 5; ``--no-paths`` skips the §7.2 paths). Takes
about a minute.

For each controller (pid, flc, smc) on ``load_scenario("step")`` (paper() robot, q0 =
[0.001°, 0, 0.001°, 0] → q_d = [80°, 90°, 110°, 180°], 10 s, exact model) it prints:

* the first call's wall time (numba cache load or compilation included) and its excess
  over the steady-state time;
* the median wall time of ``--repeats`` runs after that warm-up, the real-time factor
  (10 s / wall) and µs per RK4 step, at each controller's default dt (10 ms, with the
  refinement at the laws' kinks) and at the ``--dts`` steps;
* the largest joint deviation from a tight reference solution (``method="adaptive"``,
  SciPy DOP853 at rtol = 1e-10, atol = 1e-12, sampled every 10 ms) at the common times;
* the same deviation on the §7.2 paths (circle, sine, helix) at the default dt and at
  5 ms (the step the paper's scenario files set).

Targets of the issue: ≥ 300× real time for PID and SMC, ≥ 100× for FLC, at the default
settings, and agreement with the reference to 1e-6 rad. PASS/FAIL is printed; nothing is
asserted.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

_T0 = time.perf_counter()
try:
    import hrcr  # noqa: F401
except ImportError:  # running from a clone without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from hrcr.controllers import make  # noqa: E402
from hrcr.robot import ContinuumRobot  # noqa: E402
from hrcr.scenario import load_scenario  # noqa: E402
from hrcr.simulate import simulate  # noqa: E402
from hrcr.trajectories import StepReference  # noqa: E402

IMPORT_S = time.perf_counter() - _T0
CONTROLLERS = ("pid", "flc", "smc")
RT_TARGET = {"pid": 300.0, "smc": 300.0, "flc": 100.0}
ACC_TARGET = 1e-6  # rad
REF_DT = 0.01  # output sampling of the adaptive reference, s


def run(robot, name, ref, sc, **kw):
    t0 = time.perf_counter()
    res = simulate(robot, make(name, robot), ref, t_final=sc.t_final, q0=sc.step["q0"], **kw)
    return res, time.perf_counter() - t0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--dts", type=float, nargs="+", default=[1.0, 2.0, 5.0], help="RK4 dt, ms")
    ap.add_argument("--no-paths", action="store_true", help="skip the §7.2 paths")
    args = ap.parse_args(argv)

    sc = load_scenario("step")
    robot = ContinuumRobot(sc.robot)
    ref = StepReference(sc.step["q_target"])
    default_dt = {name: make(name, robot).default_dt for name in CONTROLLERS}
    dts = sorted({d * 1e-3 for d in args.dts} | set(default_dt.values()))
    print(f"step study: {sc.t_final:g} s, default dt "
          f"{', '.join(f'{k} {v * 1e3:g} ms' for k, v in default_dt.items())} (kink "
          f"refinement on), {robot.n_sections} sections, exact model; import {IMPORT_S:.2f} s")

    # first calls: the compiled loop is loaded from numba's cache (or compiled) once
    print("\nfirst call (cache load / compilation included), dt = scenario default:")
    first = {}
    for name in CONTROLLERS:
        _, first[name] = run(robot, name, ref, sc)

    # tight references
    print("reference solutions: DOP853 rtol 1e-10 atol 1e-12, output every 10 ms ...")
    tight = {}
    for name in CONTROLLERS:
        tight[name], w = run(robot, name, ref, sc, dt=REF_DT, method="adaptive", rtol=1e-10,
                             atol=1e-12)
        print(f"  {name}: {w:.2f} s")

    rows = []
    for dt in dts:
        for name in CONTROLLERS:
            walls = []
            res = None
            for _ in range(args.repeats):
                res, w = run(robot, name, ref, sc, dt=dt)
                walls.append(w)
            wall = statistics.median(walls)
            # at the common sample times of the RK4 grid and the reference's 10 ms grid
            dev = deviation(res, tight[name])
            rows.append((name, dt, wall, sc.t_final / wall, wall / (sc.t_final / dt) * 1e6, dev))

    base = {r[0]: r[2] for r in rows if r[1] == default_dt[r[0]]}
    for name in CONTROLLERS:
        extra = first[name] - base.get(name, float("nan"))
        print(f"  {name}: first call {first[name]:.3f} s (excess over steady state "
              f"{extra:+.3f} s)")

    print(f"\n{'ctrl':<5} {'dt ms':>6} {'wall s':>8} {'x real time':>12} {'us/step':>8} "
          f"{'max |q - q_ref| rad':>20}  speed / accuracy (compared at common times)")
    for name, dt, wall, rtf, us, dev in rows:
        verdicts = []
        if dt == default_dt[name]:
            verdicts.append(f"{'PASS' if rtf >= RT_TARGET[name] else 'FAIL'} "
                            f"(>= {RT_TARGET[name]:g}x)")
        else:
            verdicts.append("-")
        verdicts.append(f"{'PASS' if dev <= ACC_TARGET else 'FAIL'} (<= {ACC_TARGET:g})")
        print(f"{name:<5} {dt * 1e3:>6g} {wall:>8.3f} {rtf:>12.1f} {us:>8.1f} {dev:>20.3e}  "
              + " / ".join(verdicts))
    if not args.no_paths:
        paths(default_dt)


def deviation(res, tight) -> float:
    """max |q − q_ref| (rad) at the common sample times of two results."""
    _, i, j = np.intersect1d(np.round(res.t * 1e6).astype(np.int64),
                             np.round(tight.t * 1e6).astype(np.int64), return_indices=True)
    return float(np.max(np.abs(res.q[i] - tight.q[j])))


def paths(default_dt: dict) -> None:
    """Deviation from DOP853 on the §7.2 paths at the default step and at 5 ms."""
    from hrcr.studies import reference_for

    print(f"\n§7.2 paths: max |q - q_ref| rad against DOP853 (rtol 1e-10), default dt and "
          f"5 ms (target <= {ACC_TARGET:g})")
    for scn in ("circle", "sine", "helix"):
        sc = load_scenario(scn)
        robot = sc.robot_model()
        ref, q0 = reference_for(sc, robot)
        for name in CONTROLLERS:
            ctrl = make(name, robot)
            tight = simulate(robot, ctrl, ref, t_final=sc.t_final, q0=q0, dt=REF_DT,
                             method="adaptive", rtol=1e-10, atol=1e-12)
            out = []
            for dt in (default_dt[name], 5e-3):
                dev = deviation(simulate(robot, ctrl, ref, t_final=sc.t_final, q0=q0, dt=dt),
                                tight)
                out.append(f"{dt * 1e3:g} ms {dev:.1e} "
                           f"{'PASS' if dev <= ACC_TARGET else 'FAIL'}")
            print(f"  {scn:<7}{name:<5}" + "   ".join(out))


if __name__ == "__main__":
    main()
