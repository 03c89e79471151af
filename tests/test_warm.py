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


def test_stop_ends_a_running_process(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    marks = tmp_path / "marks"
    marks.mkdir()
    helper = _warm.Helper(proc, marks)
    _warm.stop(helper)
    assert proc.returncode is not None
    assert not marks.exists()
    _warm.stop(helper)  # already ended: nothing to do
    _warm.stop(None)


def test_wait_returns_at_the_mark_at_the_end_or_at_the_timeout(tmp_path):
    """Helper.wait blocks only while the helper runs and has not marked the step."""
    import time

    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    helper = _warm.Helper(proc, tmp_path)
    try:
        t0 = time.monotonic()
        helper.wait("pcc", timeout=0.3)  # neither marked nor ended: the timeout
        assert 0.3 <= time.monotonic() - t0 < 5
        (tmp_path / "pcc").touch()
        t0 = time.monotonic()
        helper.wait("pcc", timeout=60)  # marked
        assert time.monotonic() - t0 < 5
    finally:
        _warm.stop(helper)
    t0 = time.monotonic()
    helper.wait("adaptive", timeout=60)  # ended
    assert time.monotonic() - t0 < 5


def test_it_fills_the_cache_that_the_main_process_reads(tmp_path):
    """Run as the CLI runs it (same cache as this process): afterwards its kernels are
    in the cache, so a reproduce started now would start no helper."""
    src = str(Path(_warm.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")}
    marks = tmp_path
    out = subprocess.run([sys.executable, "-m", "hrcr._warm", str(marks)], env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    assert not _warm.cache_is_cold()
    # every step marked, for the main process's Helper.wait
    assert sorted(p.name for p in marks.iterdir()) == ["adaptive", "kernels", "laws", "pcc",
                                                       "refs"]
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
