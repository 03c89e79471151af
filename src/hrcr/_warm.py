"""Compile the later stages' kernels of ``hrcr reproduce`` in a second process.

On the first run after installing, ``hrcr reproduce`` spends most of its time compiling,
on one CPU: first the closed loop (about two thirds of it), then, as each stage first
needs them, the kernels of the reference paths' inverse kinematics and of the PCC
comparison with the Cosserat rod (the statics solvers and the rod's shooting). When the
cache is cold and a second CPU is free, :func:`start` runs this module
(``python -m hrcr._warm``) beside the main process: it compiles those kernels into the
same numba cache while the main process compiles the loop, and the main process loads
them when it gets there. numba writes each cache file atomically, so either process may
write one first; nothing is shared but the cache, and the empty files by which this
process marks the steps it has finished (:class:`Helper`): the main process waits for
a step whose kernels this one is compiling rather than compile them at the same time.
Measured on the 2-CPU development machine: the PCC stage of a first reproduce
26–40 s → ~1 s, the references' 8 s → <1 s; with the kernels needed after the loop
(:func:`after_loop`), a first ``reproduce --no-figures`` 89 → 76 s; with the steps
ordered and marked (:func:`main`), 99 → 85 s another day, the main process's loop
(~65 s) the floor.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path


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

    cached = _is_cached(_allocate_batch)
    return cached is not None and not cached


def _is_cached(dispatcher) -> bool | None:
    """Whether ``dispatcher`` has an entry in numba's cache; None if that cannot be told
    (numba's cache internals differ)."""
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # an internal of numba's
        return None


@dataclass
class Helper:
    """The compiling process and the folder where it marks each step it has finished (an
    empty file per step: ``laws``, ``refs``, ``kernels``, ``adaptive``, ``pcc``)."""

    proc: subprocess.Popen
    marks: Path

    def wait(self, step: str, timeout: float = 300.0) -> None:
        """Block until the helper has finished ``step`` (its kernels are in the cache), has
        ended, or ``timeout`` s have passed. Waiting is cheaper than compiling the same
        kernels here at the same time: the helper has usually begun them."""
        t_end = time.monotonic() + timeout
        while (not (self.marks / step).exists() and self.proc.poll() is None
               and time.monotonic() < t_end):
            time.sleep(0.05)


def start() -> Helper | None:
    """Start the compiling process if the cache is cold and a second CPU is free;
    returns it (for :meth:`Helper.wait` and :func:`stop`) or None."""
    if _free_cpus() < 2 or not cache_is_cold():
        return None
    marks = Path(tempfile.mkdtemp(prefix="hrcr-warm-"))
    try:
        proc = subprocess.Popen([sys.executable, "-m", "hrcr._warm", str(marks)],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    except Exception:  # OSError, or anything else: no helper, and no folder left
        shutil.rmtree(marks, ignore_errors=True)
        return None
    return Helper(proc, marks)


def stop(helper: Helper | None) -> None:
    """End the compiling process if it is still running (it only fills the cache) and
    remove its marks."""
    if helper is None:
        return
    proc = helper.proc
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    shutil.rmtree(helper.marks, ignore_errors=True)


def _wait_cached(dispatcher, timeout: float) -> None:
    """Wait (at most ``timeout`` s) until ``dispatcher`` has an entry in numba's cache:
    the main process is compiling it with the loop, and compiling it here too would
    only slow this process down. Returns at once if that cannot be told."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if _is_cached(dispatcher) is not False:  # cached, or it cannot be told: go on
            return
        time.sleep(0.25)


def main(marks: Path | None = None) -> None:
    """The calls whose kernels the later stages need (their results are discarded), in
    an order that keeps the two processes busy with different kernels: first what
    shares nothing with the loop the main process compiles (the FLC's and SMC's laws,
    the paths' references, the cable allocation and figure data, the Cosserat rod of
    the PCC comparison); then, once the main
    process has cached the model's kernels (compiled with its loop), the PCC comparison
    and the robustness sweeps' adaptive loop, which call them. After each step an
    empty file of its name in ``marks`` tells the main process, which waits for
    ``pcc`` and ``adaptive`` before those stages (:meth:`Helper.wait`) rather than
    compile the same kernels at the same time."""
    from .cosserat import static_shape
    from .dynamics.model import eval_fast_ws
    from .params import paper_consistent
    from .report import pcc_accuracy
    from .robot import ContinuumRobot
    from .scenario import load_scenario
    from .studies import reference_for

    def done(step: str) -> None:
        if marks is not None:
            (marks / step).touch()

    laws()
    done("laws")
    robot = ContinuumRobot.paper()
    for name in ("circle", "sine", "helix"):
        reference_for(load_scenario(name), robot)
    done("refs")
    _cables_and_figures()
    # the PCC comparison's rod (its shooting kernels call no model kernel)
    static_shape(ContinuumRobot(paper_consistent(2)), 0.0)
    done("kernels")
    _wait_cached(eval_fast_ws, timeout=120.0)
    pcc_accuracy(None)
    done("pcc")
    adaptive_loop()
    done("adaptive")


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


def _cables_and_figures() -> None:
    """The cable study's allocation and cable speeds, the data of Figs. 7 and 14."""
    import numpy as np

    from .actuation import allocate, lengths_speeds_batch
    from .controllers import FuzzyLogic
    from .controllers.fuzzy_engine import flc_output
    from .robot import ContinuumRobot
    from .viz.figures import surface_grid

    robot = ContinuumRobot.paper()
    q = np.full((2, robot.n_q), 0.3)
    allocate(robot, q, np.zeros_like(q), f_min=1.0)
    lengths_speeds_batch(q, np.zeros_like(q), robot.cable_arrays())
    sets = FuzzyLogic(robot).sets
    flc_output(*surface_grid(sets, 3), sets)
    robot.backbone(q, 30)


def after_loop() -> None:
    """The kernels the main process compiles after the loop, called as it calls them
    (the laws, the cable and figure kernels, the robustness section's adaptive loop)."""
    laws()
    _cables_and_figures()
    adaptive_loop()


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else None)
