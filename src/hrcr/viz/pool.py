"""The drawing processes of :func:`hrcr.report.reproduce` (a light module: the ``hrcr``
command starts them before it imports the model, so that their start-up overlaps its own).
"""

from __future__ import annotations

import math
from pathlib import Path

__all__ = ["FigurePool", "busy_cpus", "default_workers"]


class FigurePool:
    """Draws figures in ``workers`` processes: this one and ``workers − 1`` others (all
    here when ``workers`` <= 1).

    Each other worker is a fresh interpreter (``python -m hrcr.viz._worker``): it re-runs
    no caller's ``__main__`` and shares no threads with this process's compiled kernels.
    They start at once, import matplotlib while the simulations run and draw the figures
    as they are queued; :meth:`wait` draws some of what is left here too (see there),
    returns once every figure is written and re-raises a worker's error. Use as ``draw`` of
    :func:`hrcr.studies.write_step_outputs`.
    """

    def __init__(self, workers: int) -> None:
        import queue
        import threading

        self.jobs: queue.Queue = queue.Queue()
        self.errors: list[BaseException] = []
        self.threads: list[threading.Thread] = []
        self.procs: list = []
        self._warming = None
        for _ in range(max(0, workers - 1)):
            try:
                proc = self._start()
            except OSError:
                break  # draw here instead
            self.procs.append(proc)
            t = threading.Thread(target=self._serve, args=(proc,), daemon=True)
            t.start()
            self.threads.append(t)

    @staticmethod
    def _start():
        import os
        import subprocess
        import sys

        src = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ)
        env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH")
                                   else "")
        return subprocess.Popen([sys.executable, "-m", "hrcr.viz._worker"],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)

    def _serve(self, proc) -> None:
        """Feed one worker; if it fails, put its job back for :meth:`wait` to draw here
        (matplotlib's pyplot is not for threads, so this thread never draws)."""
        from ._worker import read_message, write_message

        job = None
        try:
            if read_message(proc.stdout) is None:
                return  # the process did not start: its share is drawn here
            while True:
                job = self.jobs.get()
                if job is None:
                    return
                write_message(proc.stdin, job)
                answer = read_message(proc.stdout)
                if answer is None:
                    break  # the process ended: draw this one here
                job = None
                if answer[0] == "error":
                    self.errors.append(answer[1])
        except Exception:  # a broken pipe, a cut message: the job is drawn here
            pass
        if job is not None:
            self.jobs.put(job)

    def __call__(self, builder: str, args: tuple, path: Path) -> str:
        from .figures import draw_figure

        if not self.threads:
            return draw_figure(builder, args, path)
        self.jobs.put((builder, args, str(path)))
        return str(path)

    def _drain(self, keep: int = 0) -> None:
        """Draw queued figures here until at most ``keep`` are left."""
        import queue

        from .figures import draw_figure

        while self.jobs.qsize() > keep:
            try:
                job = self.jobs.get_nowait()
            except queue.Empty:
                return
            if job is None:
                continue
            try:
                draw_figure(*job)
            except Exception as exc:
                self.errors.append(exc)

    def warm_here(self) -> None:
        """Start importing matplotlib and loading its fonts in this process, in a thread
        (call it where this process's own work runs in compiled code that releases the
        GIL): :meth:`wait` can then draw here at once. Without it, this process's first
        figure costs 0.7 s, about four of a worker's."""
        import threading

        if self.threads and self._warming is None:
            self._warming = threading.Thread(target=_warm_matplotlib, daemon=True)
            self._warming.start()

    def wait(self) -> None:
        """Draw the figures still queued here too, wait for the workers' last ones (and
        draw any a failed worker handed back); re-raise the first error.

        This process draws only while more are queued than the workers finish in the
        time its first figure takes: at once after :meth:`warm_here`, else while more
        than four per worker are queued."""
        import sys

        if self._warming is not None:
            self._warming.join()
        started = "matplotlib.pyplot" in sys.modules
        self._drain(keep=0 if started or not self.threads else 4 * len(self.threads))
        self.close()
        self._drain()
        if self.errors:
            raise self.errors[0]

    def abort(self) -> None:
        """Stop the workers at once, drawing nothing more (the command failed); a worker
        still importing matplotlib is not waited for."""
        for p in self.procs:
            if p.poll() is None:
                p.kill()
        self.close()

    def close(self) -> None:
        """Stop the workers (each finishes the figures queued before it)."""
        for _ in self.threads:
            self.jobs.put(None)
        for t in self.threads:
            t.join()
        for p in self.procs:
            if p.stdin:
                p.stdin.close()
            p.wait()
            if p.stdout:
                p.stdout.close()
        self.threads, self.procs = [], []


def _warm_matplotlib() -> None:
    """Import pyplot and draw a small figure with text and math (fonts, mathtext)."""
    import io

    from .figures import _plt

    plt = _plt()
    fig, ax = plt.subplots(figsize=(2, 1))
    ax.plot([0.0, 1.0], [0.0, 1.0], label=r"$\theta_1$")
    ax.set_title("t [s]")
    ax.legend()
    fig.savefig(io.BytesIO(), format="png", dpi=20)
    plt.close(fig)


def busy_cpus() -> float:
    """CPUs that other work keeps busy now: the threads ready to run beyond this one
    (``/proc/loadavg``'s fourth field, the least of three reads 2 ms apart: an instant
    view), else the 1-minute load average (which still counts the load of a run that
    just ended: two ``hrcr reproduce`` in a row then drew the second's figures in one
    process, 6 s → 8.5 s)."""
    import os
    import time

    try:
        seen = []
        for k in range(3):
            if k:
                time.sleep(0.002)
            with open("/proc/loadavg") as fh:
                seen.append(int(fh.read().split()[3].split("/")[0]) - 1)
        return float(max(0, min(seen)))
    except (OSError, ValueError, IndexError):
        try:
            return float(os.getloadavg()[0])
        except (AttributeError, OSError):
            return 0.0


def default_workers() -> int:
    """Processes for the report's figures (this one included): one more than the CPUs
    this process may use that are idle now (:func:`busy_cpus`), 1 to 4 and at most the
    CPUs.
    On a busy machine extra processes only add their start-up, so the figures are then
    drawn here (1). (On the 2-CPU development machine a warm reproduce takes 6 s with
    two processes and 8.5 s with one.)"""
    import os

    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    return max(1, min(4, n, math.ceil(n - busy_cpus() + 0.5)))
