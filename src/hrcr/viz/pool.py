"""The drawing processes of :func:`hrcr.report.reproduce` (a light module: the ``hrcr``
command starts them before it imports the model, so that their start-up overlaps its own).
"""

from __future__ import annotations

import math
from pathlib import Path

__all__ = ["FigurePool", "default_workers"]


class FigurePool:
    """Draws figures in ``workers`` processes: this one and ``workers − 1`` others (all
    here when ``workers`` <= 1).

    Each other worker is a fresh interpreter (``python -m hrcr.viz._worker``): it re-runs
    no caller's ``__main__`` and shares no threads with this process's compiled kernels.
    They start at once, import matplotlib while the simulations run and draw the figures
    as they are queued; :meth:`wait` then draws what is left here too, returns once every
    figure is written and re-raises a worker's error. Use as ``draw`` of
    :func:`hrcr.studies.write_step_outputs`.
    """

    def __init__(self, workers: int) -> None:
        import queue
        import threading

        self.jobs: queue.Queue = queue.Queue()
        self.errors: list[BaseException] = []
        self.threads: list[threading.Thread] = []
        self.procs: list = []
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

    def wait(self) -> None:
        """Draw the figures still queued here too, wait for the workers' last ones (and
        draw any a failed worker handed back); re-raise the first error.

        This process draws only while more are queued than the workers finish in the
        time its first figure takes (importing matplotlib and its fonts here, 0.7 s:
        about four figures per worker)."""
        import sys

        started = "matplotlib.pyplot" in sys.modules
        self._drain(keep=0 if started or not self.threads else 4 * len(self.threads))
        self.close()
        self._drain()
        if self.errors:
            raise self.errors[0]

    def close(self) -> None:
        """Stop the workers (each finishes the figure it is drawing)."""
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


def default_workers() -> int:
    """Processes for the report's figures (this one included): the CPUs this process may
    use that are at least half idle (by the 1-minute load average), 1 to 4.
    On a busy machine extra processes only add their start-up, so the figures are then
    drawn here (1). (On the 2-CPU development machine, whose load average idles near 0.9,
    two processes take 13 s for a warm reproduce and one 18 s.)"""
    import os

    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    try:
        idle = n - os.getloadavg()[0]
    except (AttributeError, OSError):
        idle = n
    return max(1, min(4, n, math.ceil(idle + 0.5)))
