"""The open engine's speed figures (issue 8 §4), each beside its target and a baseline
measured in this process.

Run: ``python benchmarks/bench_engine.py`` (about a minute; ``--runs`` sets the batch
size, default 1000; ``--cold`` adds a first ``hrcr reproduce`` with an empty numba cache in
a subprocess, a few minutes more). Nothing is asserted; PASS/FAIL is printed.

1. One 10 s step of §7.1 per controller at default settings: real-time factor (target
   ≥ 1000× for PID and SMC, ≥ 300× for FLC, at a deviation from DOP853 at rtol 1e-10 of at
   most 1e-6 rad, printed beside it), and its ratio to the model-evaluation floor
   (4 RK4 stages × steps × one ``eval_fast_ws``, timed here) — the loop's own overhead.
   The floor evaluates the model at the run's own states (near θ = 0 the exact moments
   use their series, which cost more than at the 80° target).
2. A batch of ``--runs`` step runs with random gains (±30 %) on numba's threads (target
   1000 runs ≤ 8 s on 2 threads): runs/s and the speed-up over single ``simulate`` calls
   (200 of them timed, scaled).
2b. Tension actuation: the same step with ``Actuation("tension")`` against torque mode
   (the allocation's share of a closed-loop run; target ≤ 10 %), without an upper tension
   limit (the default) and with one that is never reached.
3. A Python controller (the same PID written in Python, sampled every step) against the
   compiled PID: its cost per sample.
4. ``robot.forward_dynamics``: one call from Python (target ≤ 5 µs) and batched per
   configuration (target ≤ 1 µs on 2 threads).
5. With ``--cold``: the first ``hrcr reproduce --no-figures`` with an empty numba cache
   (target ≤ 30 s for the whole first reproduce).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

try:
    import hrcr
except ImportError:  # running from a clone without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    import hrcr

from _bench import best, eval_loop

from hrcr.controllers import PID, PythonController, make
from hrcr.scenario import load_scenario
from hrcr.sensors import Sensor
from hrcr.simulate import simulate, simulate_batch
from hrcr.trajectories import StepReference

RT_TARGET = {"pid": 1000.0, "smc": 1000.0, "flc": 300.0}


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--cold", action="store_true")
    args = ap.parse_args(argv)
    sc = load_scenario("step")
    robot = hrcr.ContinuumRobot(sc.robot)
    ref = StepReference(sc.step["q_target"])
    q0 = sc.step["q0"]
    T = sc.t_final
    print(f"hrcr on {os.cpu_count()} CPUs, numba threads {numba.get_num_threads()}; "
          f"load average {os.getloadavg()[0]:.2f}")

    # 1. single runs
    q = sc.step["q_target"]
    print("\n1. one 10 s step, default settings (best / median of 15)")
    print(f"{'ctrl':<5}{'wall ms':>9}{'x real time':>13}{'target':>9}{'floor ms':>10}"
          f"{'loop/floor':>12}{'dt ms':>7}{'vs DOP853 rad':>15}")
    for name in ("pid", "smc", "flc"):
        ctrl = make(name, robot)
        res = simulate(robot, ctrl, ref, t_final=T, q0=q0)
        # the floor: one model evaluation per RK4 stage at the run's own states (4 per
        # step, 32 more per refined step), nothing else
        reps = 4 + round(32 * res.meta["integrator"]["refined_steps"] / len(res.t))
        Qs, QDs = np.ascontiguousarray(res.q), np.ascontiguousarray(res.qd)
        eval_loop(Qs[:2], QDs[:2], robot.arrays, 1)
        floor, _ = best(lambda Qs=Qs, QDs=QDs, reps=reps: eval_loop(Qs, QDs, robot.arrays, reps))
        w, wmed = best(lambda ctrl=ctrl: simulate(robot, ctrl, ref, t_final=T, q0=q0),
                       repeat=15)
        # the target's accuracy: the default step against DOP853 at rtol 1e-10, at the
        # common sample times (every 10 ms)
        tight = simulate(robot, ctrl, ref, t_final=T, q0=q0, dt=0.01, method="adaptive",
                         rtol=1e-10, atol=1e-12)
        _, i, j = np.intersect1d(np.round(res.t * 1e6).astype(np.int64),
                                 np.round(tight.t * 1e6).astype(np.int64), return_indices=True)
        dev = float(np.max(np.abs(res.q[i] - tight.q[j])))
        dt = res.meta["integrator"]["dt_s"]
        ok = T / w >= RT_TARGET[name] and dev <= 1e-6
        print(f"{name:<5}{w * 1e3:9.2f}{T / w:13.0f}{RT_TARGET[name]:9.0f}{floor * 1e3:10.2f}"
              f"{w / floor:12.2f}{dt * 1e3:7g}{dev:15.1e}  {verdict(ok)} (median "
              f"{T / wmed:.0f}x; target also <= 1e-6 rad)")

    # 2. batch
    rng = np.random.default_rng(0)
    B = args.runs
    ctrls = [PID(robot, kp=16 * a, kd=8.5 * b, ki=17 * c)
             for a, b, c in rng.uniform(0.7, 1.3, (B, 3))]
    simulate_batch(robot, ctrls[:4], ref, t_final=T, q0=q0)  # compile / load
    t = time.perf_counter()
    out = simulate_batch(robot, ctrls, ref, t_final=T, q0=q0)
    wb = time.perf_counter() - t
    ok = sum(r.ok for r in out)
    k = min(200, B)
    t = time.perf_counter()
    for c in ctrls[:k]:
        simulate(robot, c, ref, t_final=T, q0=q0)
    ws = (time.perf_counter() - t) * B / k
    scaled = wb * 1000 / B
    print(f"\n2. batch of {B} PID step runs, random gains ±30 %, {numba.get_num_threads()} "
          f"threads: {wb:.2f} s ({B / wb:.0f} runs/s, {ok} ok); {B} single calls (from "
          f"{k} timed) {ws:.2f} s: speed-up {ws / wb:.2f}x; scaled to 1000 runs "
          f"{scaled:.2f} s vs target 8 s: {verdict(scaled <= 8.0)}")

    # 2b. tension actuation: the allocation inside the loop
    from hrcr.actuation import Actuation

    for label, act in (("no upper limit (f_max = inf: exact wherever the map is regular, "
                        "tensions computed once per step)", Actuation("tension", f_min=1.0)),
                       ("an upper limit never reached (f_max = 1e5 N: allocation at every "
                        "RK4 stage)", Actuation("tension", f_min=1.0, f_max=1e5))):
        print(f"\n2b. tension mode with {label}")
        for name in ("pid", "smc"):
            ctrl = make(name, robot)
            simulate(robot, ctrl, ref, t_final=T, q0=q0, actuation=act)
            # interleaved pairs, so that both see the same machine (its speed drifts by
            # ±10 % over seconds here): the share is the median of the 40 paired ratios
            pairs = []
            for _ in range(40):
                wt = best(lambda ctrl=ctrl, act=act: simulate(
                    robot, ctrl, ref, t_final=T, q0=q0, actuation=act), repeat=1)[0]
                w0 = best(lambda ctrl=ctrl: simulate(robot, ctrl, ref, t_final=T, q0=q0),
                          repeat=1)[0]
                pairs.append((wt, w0))
            share = float(np.median([a / b - 1 for a, b in pairs]))
            wt, w0 = min(p[0] for p in pairs), min(p[1] for p in pairs)
            print(f"    {name}: {wt * 1e3:.1f} ms vs torque mode {w0 * 1e3:.1f} ms (best of 40 "
                  f"each): allocation costs {100 * share:.1f} % of the run (median of 40 "
                  f"interleaved pairs; target <= 10 %: {verdict(share <= 0.10)})")

    # 3. Python controller
    dt = 5e-3

    def pid(t, q, qd, r, state):
        q_d, qd_d, qdd_d = r
        z = state.get("z", np.zeros(4))
        state["z"] = z + dt * (q_d - q)
        return robot.inverse_dynamics(q, qd, qdd_d + 16 * (q_d - q) + 8.5 * (qd_d - qd)
                                      + 17 * z)

    sen = Sensor(rate_hz=1 / dt)
    py = PythonController(robot, pid)
    wp, _ = best(lambda: simulate(robot, py, ref, t_final=T, q0=q0, sensor=sen), repeat=3)
    wc, _ = best(lambda: simulate(robot, PID(robot), ref, t_final=T, q0=q0, sensor=sen))
    print(f"\n3. the PID as a Python controller, sampled every 5 ms: {wp:.3f} s per 10 s run "
          f"({T / wp:.0f}x real time), {wp / (T / dt) * 1e6:.1f} µs per sample; the compiled "
          f"law sampled alike {wc * 1e3:.1f} ms: ratio {wp / wc:.0f}x")

    # 4. forward dynamics
    z4 = np.zeros(4)
    robot.forward_dynamics(q, z4, z4)
    n = 5000
    one, _ = best(lambda: [robot.forward_dynamics(q, z4, z4) for _ in range(n)], repeat=15)
    one /= n
    kern, _ = best(lambda: eval_loop(q[None], z4[None], robot.arrays, n), repeat=15)
    kern /= n
    Qb = rng.uniform(-2, 2, (20000, 4))
    Zb = np.zeros_like(Qb)
    robot.forward_dynamics(Qb, Zb, Zb)
    batch, _ = best(lambda: robot.forward_dynamics(Qb, Zb, Zb))
    batch /= Qb.shape[0]
    print(f"\n4. forward_dynamics: one call {one * 1e6:.2f} µs (target 5: "
          f"{verdict(one <= 5e-6)}; model kernel alone {kern * 1e6:.2f} µs, ratio "
          f"{one / kern:.2f}); batched {batch * 1e6:.2f} µs per configuration (target 1: "
          f"{verdict(batch <= 1e-6)}; ratio to the kernel {batch / kern:.2f})")

    # 5. cold reproduce
    if args.cold:
        with tempfile.TemporaryDirectory() as tmp:
            env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "cache")}
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "hrcr.cli", "reproduce", "--out",
                            str(Path(tmp) / "out"), "--no-figures"], env=env, check=True,
                           stdout=subprocess.DEVNULL)
            cold = time.perf_counter() - t
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "hrcr.cli", "reproduce", "--out",
                            str(Path(tmp) / "out2"), "--no-figures"], env=env, check=True,
                           stdout=subprocess.DEVNULL)
            warm = time.perf_counter() - t
        print(f"\n5. first hrcr reproduce --no-figures, empty numba cache: {cold:.1f} s "
              f"(target 30 s: {verdict(cold <= 30)}); warm {warm:.1f} s; compiling "
              f"{cold - warm:.1f} s")


if __name__ == "__main__":
    main()
