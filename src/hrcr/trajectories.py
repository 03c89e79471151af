"""References for the controllers, in configuration space (q_d, q̇_d, q̈_d).

:class:`Reference` is the interface the simulator uses: ``evaluate(t)`` returns the
desired configuration, velocity and acceleration at the times ``t``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

__all__ = ["Reference", "StepReference"]


class Reference(ABC):
    """A configuration-space reference q_d(t) with its exact derivatives."""

    #: number of coordinates
    n_q: int

    @abstractmethod
    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d, q̇_d, q̈_d at times t (s): three (T, 2N) arrays (rad, rad/s, rad/s²)."""

    def describe(self) -> dict:
        """JSON-friendly description."""
        return {"reference": type(self).__name__}


class StepReference(Reference):
    """A constant target q_d (a step at t = 0), with zero velocity and acceleration.

    Parameters
    ----------
    target : (2N,) array, rad
    """

    def __init__(self, target: np.ndarray) -> None:
        tgt = np.asarray(target, dtype=np.float64)
        if tgt.ndim != 1 or tgt.shape[0] % 2 or not np.all(np.isfinite(tgt)):
            raise ValueError(
                f"target = {np.asarray(target).tolist()} is invalid: allowed is (2N,) finite rad"
            )
        self.target = tgt
        self.n_q = tgt.shape[0]

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T = np.asarray(t, dtype=np.float64).reshape(-1).shape[0]
        q = np.broadcast_to(self.target, (T, self.n_q)).copy()
        z = np.zeros((T, self.n_q))
        return q, z, z.copy()

    def describe(self) -> dict:
        return {"reference": "step", "target_rad": self.target.tolist()}
