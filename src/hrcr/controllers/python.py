"""Controllers written in plain Python, for prototyping.

:class:`PythonController` wraps any callable ``fn(t, q, qd, reference, state) -> τ``:
``reference`` is ``(q_d, q̇_d, q̈_d)``, ``state`` a dict that persists between calls (keep
an integral, a filter, a SciPy solver's warm start in it). The simulator samples it like
a digital controller: it is called once per control period (``rate_hz``, default every
plant step) and its τ is held until the next sample, while the compiled plant integrates
the step. Each call crosses from compiled code to Python, so a run costs roughly
10–30 µs per sample plus the time of ``fn`` — at 5 ms steps that is about 100× slower
than a compiled law of the same controller (``benchmarks/bench_simulate.py`` measures
it). For full speed write the law with :func:`hrcr.controllers.law.compiled_law`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..robot import ContinuumRobot
from .base import Controller

__all__ = ["PythonController"]


class PythonController(Controller):
    """A controller given as a Python callable.

    Parameters
    ----------
    model : ContinuumRobot
        The controller's model (the callable may use it: ``model.gravity(q)``, ...).
    fn : callable
        ``fn(t, q, qd, reference, state) -> τ`` with t in s, q (2N,) rad, qd (2N,) rad/s,
        ``reference = (q_d, qd_d, qdd_d)`` and ``state`` a dict kept between calls; returns
        (2N,) N·m.
    name : str
        Name in results.
    rate_hz : float, optional
        Control rate; default one sample per plant step.
    """

    law = None
    default_dt = 5e-3

    def __init__(self, model: ContinuumRobot, fn: Callable[..., Any], *,
                 name: str = "python", rate_hz: float | None = None) -> None:
        super().__init__(model)
        if not callable(fn):
            raise TypeError(f"fn must be callable, got {type(fn).__name__}")
        self.fn = fn
        self.name = str(name)
        if rate_hz is not None and not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz = {rate_hz!r} is invalid: allowed range is (0, inf) Hz")
        self.rate_hz = rate_hz
        self.state: dict = {}

    def reset(self) -> None:
        """Clear the state dict (the simulator does this before each run)."""
        self.state = {}

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, reference) -> np.ndarray:
        tau = np.asarray(self.fn(t, q, qd, reference, self.state), dtype=np.float64)
        if tau.shape != (self.n_q,):
            raise ValueError(f"controller {self.name!r} returned τ of shape {tau.shape}: "
                             f"expected ({self.n_q},)")
        return tau

    def torque(self, q, qd, q_d, qd_d, qdd_d, z=None, t: float = 0.0) -> np.ndarray:
        return self(t, np.asarray(q, float), np.asarray(qd, float), (q_d, qd_d, qdd_d))

    def describe(self) -> dict:
        return {"controller": self.name, "python": getattr(self.fn, "__qualname__", "fn"),
                "rate_hz": self.rate_hz}
