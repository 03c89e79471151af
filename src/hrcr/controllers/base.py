"""The common controller interface.

A controller turns the measured state and the reference into generalised torques τ. A
compiled controller provides its law as a numba ``cfunc`` of one signature
(:mod:`hrcr.controllers.law`) and its parameters as one float vector, so the closed loop
in :mod:`hrcr.simulate` runs compiled end to end; the law receives the controller
model's M̂, V̂q̇, Ĝ at the measured state. The paper's three controllers are
inverse-dynamics controllers (:class:`InverseDynamicsController`),

    τ = M̂(q)·a + V̂(q, q̇)q̇ + Ĝ(q) + D̂q̇,

where the "outer" law computes the commanded acceleration ``a`` from the error
``e = q_d − q`` (eq. 28), its rate, the reference acceleration and the controller's
internal states ``z`` (an integral, a boundary layer, ...).

A plain-Python controller (:class:`hrcr.controllers.python.PythonController`) has no
compiled law; the simulator samples it.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ..robot import ContinuumRobot

__all__ = ["Controller", "InverseDynamicsController", "per_coordinate"]


def per_coordinate(name: str, value, n: int, *, positive: bool = True) -> np.ndarray:
    """Broadcast a scalar or length-n gain to an (n,) float array, validated."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is invalid: allowed is a number or {n} "
                         "numbers") from None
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


class Controller:
    """Base class of every controller.

    Parameters
    ----------
    model : ContinuumRobot
        The controller's model of the robot (M̂, V̂, Ĝ); it may differ from the plant.
    """

    #: short name used in results, scenarios and on the command line
    name: ClassVar[str] = "controller"
    #: the compiled law (a cfunc of :data:`hrcr.controllers.law.LAW_SIG`, or a
    #: :class:`~hrcr.controllers.law.lazy_law` that gives one when read), or None
    law: ClassVar[Any] = None
    #: names of the internal states (one per coordinate each), e.g. ("integral",)
    state_names: ClassVar[tuple[str, ...]] = ()
    #: default RK4 step (s) of :func:`hrcr.simulate.simulate` for this controller
    default_dt: ClassVar[float] = 5e-3
    #: a disturbance observer (:class:`hrcr.controllers.dob.DisturbanceObserver`) run with
    #: the law by the compiled loop, or None; set it with
    #: :func:`hrcr.controllers.dob.with_dob`
    dob: Any = None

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

    @property
    def compiled(self) -> bool:
        """Whether the law runs inside the compiled loop."""
        return self.law is not None

    def initial_state(self) -> np.ndarray:
        """Internal states at t = 0, (n_states,)."""
        return np.zeros(self.n_states)

    def packed(self) -> np.ndarray:
        """Parameters of the law as one float64 vector (the law's ``g``)."""
        return np.zeros(0)

    def torque(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        q_d: np.ndarray,
        qd_d: np.ndarray,
        qdd_d: np.ndarray,
        z: np.ndarray | None = None,
        t: float = 0.0,
    ) -> np.ndarray:
        """Generalised torques τ (N·m) for one state, from the controller's model."""
        from .law import call_law

        if self.law is None:
            raise TypeError(f"{type(self).__name__} has no compiled law")
        z = self.initial_state() if z is None else np.ascontiguousarray(z, dtype=float)
        q = np.ascontiguousarray(q, dtype=float)
        qd = np.ascontiguousarray(qd, dtype=float)
        M = self.model.mass_matrix(q)
        h = self.model.coriolis(q, qd)
        G = self.model.gravity(q)
        tau, _, _ = call_law(
            self.law, float(t), np.ascontiguousarray(self.packed()), q, qd,
            *(np.ascontiguousarray(x, dtype=float) for x in (q_d, qd_d, qdd_d)), z,
            np.ascontiguousarray(M), h, G, np.ascontiguousarray(self.model.arrays.damping),
        )
        return tau

    def describe(self) -> dict:
        """Parameters as a JSON-friendly dict (for results and reports)."""
        return {"controller": self.name}


class InverseDynamicsController(Controller):
    """τ = M̂a + V̂q̇ + Ĝ + D̂q̇ with a compiled outer law a = f(e, ė, q̈_d, z).

    Subclasses set ``accel_law`` (an ``njit`` function
    ``accel_law(g, e, edot, qdd_d, z, a, zdot) -> regime``) and ``law`` (its cfunc
    wrapper, made by :func:`hrcr.controllers.law.inverse_dynamics_law`).
    """

    accel_law: ClassVar[Any] = None

    def acceleration(
        self, e: np.ndarray, edot: np.ndarray, qdd_d: np.ndarray, z: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Commanded acceleration ``a`` (rad/s²) and state rate ``ż`` for one state."""
        n = self.n_q
        a = np.empty(n)
        zdot = np.empty(self.n_states)
        type(self).accel_law(
            self.packed(),
            np.asarray(e, float),
            np.asarray(edot, float),
            np.asarray(qdd_d, float),
            np.asarray(z, float),
            a,
            zdot,
        )
        return a, zdot
