"""A disturbance observer (DOB) as an add-on to any compiled controller.

The generalised-momentum observer (De Luca & Mattone 2003) estimates the lumped
disturbance d — everything the controller's model M̂, V̂, Ĝ, D̂ misses, model error and
external torques together — from the measured q, q̇ and the applied τ, without q̈.
With the model's momentum p̂ = M̂(q)q̇ and Ṁ̂ = V̂ + V̂ᵀ, the model says

    dp̂/dt = τ + d + V̂ᵀ(q, q̇)q̇ − Ĝ(q) − D̂q̇,

so the observer integrates ξ̇ = τ + V̂ᵀq̇ − Ĝ − D̂q̇ + d̂ from ξ(0) = p̂(0) and sets

    d̂ = K_o (p̂ − ξ),   hence   dd̂/dt = K_o (d − d̂):

every coordinate's estimate follows d through a first-order low-pass of bandwidth
K_o = 2π·``bandwidth_hz``, exactly when the model's terms are exact, whatever M̂(q).
The estimate is fed forward, τ ← τ_c − d̂, after the controller and before the torque
limits; the observer sees the applied (clipped) τ. Its n states ξ are integrated with
the controller's own states (they appear as ``dob_momentum_*`` in a result).

The observer is data, not code: :class:`DisturbanceObserver` holds the gain, and the
compiled loop of :mod:`hrcr.simulate` runs it from :meth:`DisturbanceObserver.pack`
for any law, so the loop stays compiled and cached.

Example
-------
>>> from hrcr.controllers import make
>>> from hrcr.controllers.dob import DisturbanceObserver, with_dob
>>> from hrcr.robot import ContinuumRobot
>>> smc = with_dob(make("smc", ContinuumRobot.paper()), DisturbanceObserver(10.0))
>>> smc.dob.bandwidth_hz
10.0
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["DEFAULT_BANDWIDTH_HZ", "DOBArrays", "DisturbanceObserver", "with_dob"]

#: default observer bandwidth, Hz: the estimate's time constant is 1/(2π·10) ≈ 16 ms, 3×
#: the 5 ms RK4 step it gets by default (:func:`hrcr.simulate.default_step`: 1/(20 f)) and
#: far faster than the paper's closed loops (λ = 3 1/s); see :class:`DisturbanceObserver`
#: for the trade-off
DEFAULT_BANDWIDTH_HZ = 10.0
#: the largest bandwidth accepted, Hz (its default step, 1/(20 f), is then 50 ns)
MAX_BANDWIDTH_HZ = 1e6


@dataclass(frozen=True)
class DisturbanceObserver:
    """Options of the generalised-momentum disturbance observer.

    Parameters
    ----------
    bandwidth_hz : float, Hz
        Observer bandwidth f; the gain is K_o = 2πf (1/s) on every coordinate and the
        estimate converges as e^(−K_o t). Default :data:`DEFAULT_BANDWIDTH_HZ` (10 Hz).
        Higher rejects faster-changing disturbances and passes more measurement noise
        (d̂ contains K_o·M̂·noise_q̇); with the explicit RK4 step h the observer itself is
        stable for K_o·h < 2.8; the default step keeps K_o·h ≤ π/10 (h ≤ 1/(20 f),
        :func:`hrcr.simulate.default_step`), so that its pole is resolved, not only
        stable.
    """

    bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ

    def __post_init__(self) -> None:
        f = self.bandwidth_hz
        if not (isinstance(f, int | float) and not isinstance(f, bool) and math.isfinite(f)
                and 0 < f <= MAX_BANDWIDTH_HZ):
            raise ValueError(f"dob.bandwidth_hz = {f!r} is invalid: allowed range is "
                             f"(0, {MAX_BANDWIDTH_HZ:g}] Hz")
        object.__setattr__(self, "bandwidth_hz", float(f))

    @property
    def gain(self) -> float:
        """K_o = 2π·bandwidth_hz, 1/s."""
        return 2.0 * math.pi * self.bandwidth_hz

    def pack(self, n: int, n_law_states: int) -> DOBArrays:
        """The observer for the compiled loop (n coordinates, after the law's states)."""
        return DOBArrays(np.int64(1), np.int64(n_law_states), np.full(n, self.gain))

    def describe(self) -> dict:
        return {"observer": "generalised momentum", "bandwidth_hz": self.bandwidth_hz,
                "gain_1_s": self.gain}


class DOBArrays(NamedTuple):
    """A disturbance observer for the compiled loop."""

    enabled: np.int64  # 0: no observer
    offset: np.int64  # index of the observer's first state in z (the law's state count)
    gain: np.ndarray  # (n,) K_o, 1/s


def no_dob(n_law_states: int = 0) -> DOBArrays:
    """The disabled observer (what the loop receives for a controller without one)."""
    return DOBArrays(np.int64(0), np.int64(n_law_states), np.zeros(0))


def with_dob(controller, dob: DisturbanceObserver | dict | float | None):
    """A copy of ``controller`` with the disturbance observer ``dob`` (a
    :class:`DisturbanceObserver`, a dict of its options, a bandwidth in Hz, or None for
    none); the controller itself is not changed."""
    if dob is not None and not isinstance(dob, DisturbanceObserver):
        if isinstance(dob, dict):
            extra = set(dob) - {"bandwidth_hz"}
            if extra:
                raise ValueError(f"dob: unknown option(s) {sorted(extra)}; allowed is "
                                 "bandwidth_hz")
            dob = DisturbanceObserver(**dob)
        else:
            dob = DisturbanceObserver(dob)
    if dob is not None and not controller.compiled:
        raise ValueError(f"dob is invalid for {type(controller).__name__}: the observer "
                         "runs in the compiled loop (compiled controllers only)")
    out = copy.copy(controller)
    out.dob = dob
    return out
