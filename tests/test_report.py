"""The report's figure pool (issue 11: warm ``hrcr reproduce`` draws in parallel)."""

from __future__ import annotations

import numpy as np
import pytest

from hrcr.report import FigurePool, default_workers
from hrcr.viz.pool import busy_cpus


@pytest.mark.parametrize("workers", [1, 2])
def test_figure_pool_draws_every_figure_and_reraises(tmp_path, workers):
    tips = np.random.default_rng(0).uniform(-1, 1, (200, 2, 3))
    pool = FigurePool(workers)
    try:
        paths = [pool("workspace_figure", (tips, (-9.81, 0.0, 0.0)), tmp_path / f"w{k}.png")
                 for k in range(3)]
        pool.wait()
    finally:
        pool.close()
    for p in paths:
        assert open(p, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    pool = FigurePool(workers)
    with pytest.raises(ValueError, match="builder = 'no_such_figure' is invalid"):
        pool("no_such_figure", (), tmp_path / "x.png")
        pool.wait()
    pool.close()


def test_default_workers_is_small():
    assert 1 <= default_workers() <= 4


def test_busy_cpus_sees_a_running_process_and_not_its_own_past():
    """The figure pool counts the CPUs busy now: a spinning process counts, and so
    does nothing of a load that ended (the 1-minute load average would)."""
    import subprocess
    import sys
    import time

    spin = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.3)
        during = busy_cpus()
    finally:
        spin.kill()
        spin.wait()
    time.sleep(0.05)
    after = busy_cpus()
    assert during >= 1 and after <= during - 1, (during, after)


def test_a_failed_worker_hands_its_figures_back(tmp_path):
    """If a worker process dies, the figures it had are drawn here: none is lost."""
    tips = np.random.default_rng(1).uniform(-1, 1, (100, 1, 3))
    pool = FigurePool(2)
    try:
        for p in pool.procs:
            p.kill()
        paths = [pool("workspace_figure", (tips,), tmp_path / f"w{k}.png") for k in range(3)]
        pool.wait()
    finally:
        pool.close()
    for p in paths:
        assert open(p, "rb").read(4) == b"\x89PNG"
