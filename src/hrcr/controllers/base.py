"""The common controller interface.

Every controller of the paper is an inverse-dynamics controller,

    τ = M̂(q)·a + V̂(q, q̇)q̇ + Ĝ(q) + D̂q̇,

where the hatted terms come from the controller's own model (which may differ from
the plant) and the "outer" law computes the commanded acceleration ``a`` from the
error ``e = q_d − q`` (eq. 28), its rate, the reference acceleration and the
controller's internal states ``z`` (an integral, a boundary layer, ...). A subclass
provides that outer law as a compiled kernel (see :mod:`hrcr.controllers._laws`) and
its parameters as one float vector, so the closed loop in :mod:`hrcr.simulate` runs
compiled end to end.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from ..robot import ContinuumRobot

__all__ = ["Controller", "per_coordinate"]


def per_coordinate(name: str, value, n: int, *, positive: bool = True) -> np.ndarray:
    """Broadcast a scalar or length-n gain to an (n,) float array, validated."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} has shape {arr.shape}: allowed is a scalar or ({n},)")
    bad = ~np.isfinite(arr) | ((arr <= 0) if positive else (arr < 0))
    if np.any(bad):
        rng = "(0, inf)" if positive else "[0, inf)"
        raise ValueError(f"{name} = {arr.tolist()} is invalid: allowed range is {rng}")
    arr.setflags(write=False)
    return arr


class Controller(ABC):
    """Base class: an inverse-dynamics controller with a compiled outer law.

    Parameters
    ----------
    model : ContinuumRobot
        The controller's model of the robot (M̂, V̂, Ĝ); it may differ from the plant.
    """

    #: integer code of the outer law in :func:`hrcr.controllers._laws.outer_law`
    kind: ClassVar[int]
    #: short name used in results and on the command line
    name: ClassVar[str]
    #: names of the internal states (one per coordinate each), e.g. ("integral",)
    state_names: ClassVar[tuple[str, ...]] = ()
    #: default RK4 step (s) of :func:`hrcr.simulate.simulate` for this controller
    default_dt: ClassVar[float] = 5e-3

    def __init__(self, model: ContinuumRobot) -> None:
        if not isinstance(model, ContinuumRobot):
            raise TypeError(f"model must be a ContinuumRobot, got {type(model).__name__}")
        self.model = model

    @property
    def n_q(self) -> int:
        """Number of coordinates the controller acts on."""
        return self.model.n_q

    @property
    def n_states(self) -> int:
        """Number of internal states."""
        return len(self.state_names) * self.n_q

    def initial_state(self) -> np.ndarray:
        """Internal states at t = 0, (n_states,)."""
        return np.zeros(self.n_states)

    @abstractmethod
    def packed(self) -> np.ndarray:
        """Parameters of the outer law as one float64 vector (the kernel's ``g``)."""

    def acceleration(
        self, e: np.ndarray, edot: np.ndarray, qdd_d: np.ndarray, z: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Commanded acceleration ``a`` (rad/s²) and state rate ``ż`` for one state."""
        from ._laws import outer_law

        n = self.n_q
        a = np.empty(n)
        zdot = np.empty(self.n_states)
        outer_law(
            self.kind,
            self.packed(),
            np.asarray(e, float),
            np.asarray(edot, float),
            np.asarray(qdd_d, float),
            np.asarray(z, float),
            a,
            zdot,
        )
        return a, zdot

    def torque(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        q_d: np.ndarray,
        qd_d: np.ndarray,
        qdd_d: np.ndarray,
        z: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joint torques τ (N·m) for one state, from the controller's model."""
        z = self.initial_state() if z is None else z
        e = np.asarray(q_d, float) - q
        edot = np.asarray(qd_d, float) - qd
        a, _ = self.acceleration(e, edot, qdd_d, z)
        return self.model.inverse_dynamics(q, qd, a)

    def describe(self) -> dict:
        """Parameters as a JSON-friendly dict (for results and reports)."""
        return {"controller": self.name}
