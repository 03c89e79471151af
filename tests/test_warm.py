"""The second process that compiles the later stages' kernels on a first reproduce."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from hrcr import _warm


def test_not_started_on_one_cpu_or_a_warm_cache(monkeypatch):
    monkeypatch.setattr(_warm, "cache_is_cold", lambda: True)
    monkeypatch.setattr(_warm, "_free_cpus", lambda: 1)
    assert _warm.start() is None
    monkeypatch.setattr(_warm, "_free_cpus", lambda: 2)
    monkeypatch.setattr(_warm, "cache_is_cold", lambda: False)
    assert _warm.start() is None


def test_stop_ends_a_running_process():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    _warm.stop(proc)
    assert proc.returncode is not None
    _warm.stop(proc)  # already ended: nothing to do
    _warm.stop(None)


def test_it_fills_the_cache_that_the_main_process_reads():
    """Run as the CLI runs it (same cache as this process): afterwards its kernels are
    in the cache, so a reproduce started now would start no helper."""
    src = str(Path(_warm.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = subprocess.run([sys.executable, "-m", "hrcr._warm"], env=env, capture_output=True,
                         text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    assert not _warm.cache_is_cold()
    # the kernels the main process needs after the loop are now loaded, not compiled
    check = ("from numba.core import event\n"
             "seen = []\n"
             "class L(event.Listener):\n"
             "    def on_start(self, ev): seen.append(str(ev.data.get('dispatcher')))\n"
             "    def on_end(self, ev): pass\n"
             "event.register('numba:compile', L())\n"
             "from hrcr._warm import after_loop\n"
             "after_loop()\n"
             "print(seen)\n")
    out = subprocess.run([sys.executable, "-c", check], env=env, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]", out.stdout[-2000:]
