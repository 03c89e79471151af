"""Compile the later stages' kernels of ``hrcr reproduce`` in a second process.

On the first run after installing, ``hrcr reproduce`` spends most of its time compiling,
on one CPU: first the closed loop (about two thirds of it), then, as each stage first
needs them, the kernels of the reference paths' inverse kinematics and of the PCC
comparison with the Cosserat rod (the statics solvers and the rod's shooting). When the
cache is cold and a second CPU is free, :func:`start` runs this module
(``python -m hrcr._warm``) beside the main process: it compiles those kernels into the
same numba cache while the main process compiles the loop, and the main process loads
them when it gets there. numba writes each cache file atomically, so either process may
write one first; nothing is shared but the cache. Measured on the 2-CPU development
machine: the PCC stage of a first reproduce 26–40 s → ~1 s, the references' 8 s → <1 s;
with the kernels needed after the loop (:func:`after_loop`), a first
``reproduce --no-figures`` 89 → 76 s, the loop then the only kernel the main process
compiles.
"""

from __future__ import annotations

import subprocess
import sys


def _free_cpus() -> int:
    """The CPUs this process may use that are at least half idle (the figure pool's
    count, :func:`hrcr.viz.pool.default_workers`)."""
    from .viz.pool import default_workers

    return default_workers()


def cache_is_cold() -> bool:
    """True when a kernel this process compiles (the cable allocation's) has no usable
    entry in numba's cache (never compiled, or compiled from another version of the
    source). False if that cannot be told (numba's cache internals differ): then
    nothing is started. (Its module is loaded with the model; asking the Cosserat
    kernels instead imported SciPy's integrators, 0.3 s, before the report's first
    figure could be queued.)"""
    from .actuation import _allocate_batch

    try:
        return not _allocate_batch._cache._cache_file._load_index()
    except Exception:  # an internal of numba's: be conservative
        return False


def start() -> subprocess.Popen | None:
    """Start the compiling process if the cache is cold and a second CPU is free;
    returns it (for :func:`stop`) or None."""
    if _free_cpus() < 2 or not cache_is_cold():
        return None
    try:
        return subprocess.Popen([sys.executable, "-m", "hrcr._warm"], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None


def stop(proc: subprocess.Popen | None) -> None:
    """End the compiling process if it is still running (it only fills the cache)."""
    if proc is None:
        return
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def main() -> None:
    """The calls whose kernels the later stages need (their results are discarded), in
    the order that keeps the main process from waiting: the FLC's and SMC's laws (the
    main process compiles the loop with the PID's, then reaches these), the PCC
    comparison and the paths' references (nothing the loop shares), then the robustness
    sweeps' adaptive loop (its model kernels are in the cache by then, from the main
    process's loop), then the rest of :func:`after_loop`."""
    from .report import pcc_accuracy
    from .robot import ContinuumRobot
    from .scenario import load_scenario
    from .studies import reference_for

    laws()
    pcc_accuracy(None)
    robot = ContinuumRobot.paper()
    for name in ("circle", "sine", "helix"):
        reference_for(load_scenario(name), robot)
    adaptive_loop()
    after_loop()


def laws() -> None:
    """The built-in laws the main process compiles after the PID's (reading a lazy law
    compiles it)."""
    from .controllers import FuzzyLogic, SlidingMode

    FuzzyLogic.law  # noqa: B018
    SlidingMode.law  # noqa: B018


def adaptive_loop() -> None:
    """The robustness section's adaptive loop (its mismatch and load sweeps, last)."""
    import numpy as np

    from .controllers import PID
    from .robot import ContinuumRobot
    from .simulate import simulate
    from .trajectories import StepReference

    robot = ContinuumRobot.paper()
    q = np.full((2, robot.n_q), 0.3)
    simulate(robot, PID(robot), StepReference(q[0]), t_final=0.02, dt=0.01, q0=q[1],
             method="dopri5")


def after_loop() -> None:
    """The kernels the main process compiles after the loop, called as it calls them."""
    import numpy as np

    from .actuation import allocate, lengths_speeds_batch
    from .controllers import FuzzyLogic
    from .controllers.fuzzy_engine import flc_output
    from .robot import ContinuumRobot
    from .viz.figures import surface_grid

    robot = ContinuumRobot.paper()
    laws()
    q = np.full((2, robot.n_q), 0.3)
    allocate(robot, q, np.zeros_like(q), f_min=1.0)
    lengths_speeds_batch(q, np.zeros_like(q), robot.cable_arrays())
    # the figures' data computed in the main process: Fig. 7's surface, Fig. 14's backbones
    sets = FuzzyLogic(robot).sets
    flc_output(*surface_grid(sets, 3), sets)
    robot.backbone(q, 30)
    adaptive_loop()


if __name__ == "__main__":
    main()
