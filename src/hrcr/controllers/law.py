"""The compiled control-law interface: one signature, so any law runs in the compiled loop.

A control law is a numba ``cfunc`` with the signature :data:`LAW_SIG`:

    regime = law(t, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau, zdot)

========  =============  ===============================================================
t         s              time
g         (P,)           the controller's parameters (``Controller.packed()``)
q, qd     (n,)           measured configuration (rad) and rate (rad/s)
q_d ...   (n,)           reference q_d, q̇_d, q̈_d
z         (S,)           the controller's internal states
M, h, G   (n,n),(n,),(n,) the controller model's M̂(q), V̂(q, q̇)q̇, Ĝ(q) at the measured state
D         (n,)           the model's viscous damping (N·m·s/rad)
work      (≥ 4n,)        scratch space
tau       (n,) out       generalised torques, N·m
zdot      (S,) out       rates of the internal states
regime    int            constant on each smooth piece of the law (the integrator refines
                         steps across which it changes); return 0 for a smooth law
========  =============  ===============================================================

Because the loop receives the law as a typed function pointer (numba's first-class
functions), the loop is compiled and cached once for every law, built-in or yours;
write yours with :func:`compiled_law` (see ``examples/pd_gravity_controller.py``).
"""

from __future__ import annotations

import threading

import numpy as np
from numba import cfunc, types

from .._jit import njit

__all__ = ["LAW_SIG", "LAW_TYPE", "call_law", "compiled_law", "inverse_dynamics_torque", "lazy_law"]

_V = types.float64[::1]
#: the signature every compiled law has
LAW_SIG = types.int64(types.float64, _V, _V, _V, _V, _V, _V, _V, types.float64[:, ::1], _V, _V,
                      _V, _V, _V, _V)
#: the numba type of a law as the compiled loop receives it
LAW_TYPE = types.FunctionType(LAW_SIG)


def compiled_law(fn):
    """Compile ``fn`` as a control law (``numba.cfunc(LAW_SIG, cache=True)``)."""
    return cfunc(LAW_SIG, cache=True)(fn)


class lazy_law:
    """A class attribute holding ``compiled_law(fn)``, compiled (or loaded from numba's
    cache) when it is first read instead of at import.

    A ``cfunc`` is compiled when it is made, and the first one a process makes also sets
    up numba's compiler (about 0.5 s); the built-in controllers' laws made at import cost
    every ``import hrcr`` (the CLI, the figure-drawing processes) about 0.8 s. Reading the
    attribute from the class or an instance gives the same cfunc object every time (the
    batch engine groups runs by it); the first read is thread-safe.
    """

    def __init__(self, fn) -> None:
        self.fn = fn
        self.__doc__ = fn.__doc__
        self._law = None
        self._lock = threading.Lock()

    def get(self):
        """The compiled law (compiled on the first call)."""
        if self._law is None:
            with self._lock:
                if self._law is None:
                    self._law = compiled_law(self.fn)
        return self._law

    def __get__(self, obj, owner=None):
        return self.get()


@njit(cache=True, inline="always")
def inverse_dynamics_torque(M, h, G, D, qd, a, tau):
    """τ = M̂a + V̂q̇ + Ĝ + D̂q̇ (the inverse-dynamics structure of the paper's controllers)."""
    n = qd.shape[0]
    for r in range(n):
        acc = h[r] + G[r] + D[r] * qd[r]
        for c in range(n):
            acc += M[r, c] * a[c]
        tau[r] = acc


@njit(cache=True)
def call_law(law, t, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D):
    """Evaluate ``law`` once from Python: returns (τ, ż, regime)."""
    n = q.shape[0]
    tau = np.empty(n)
    zdot = np.empty(z.shape[0])
    work = np.empty(max(4 * n, 8))
    regime = law(t, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau, zdot)
    return tau, zdot, regime


@njit(cache=True, inline="always")
def inverse_dynamics_body(accel, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau, zdot):
    """The body of an inverse-dynamics law: e = q_d − q, ė = q̇_d − q̇, a from the outer
    law ``accel(g, e, ė, q̈_d, z, a, ż)``, then τ = M̂a + V̂q̇ + Ĝ + D̂q̇. Returns the outer
    law's regime."""
    n = q.shape[0]
    e = work[:n]
    ed = work[n:2 * n]
    a = work[2 * n:3 * n]
    for j in range(n):
        e[j] = q_d[j] - q[j]
        ed[j] = qd_d[j] - qd[j]
    regime = accel(g, e, ed, qdd_d, z, a, zdot)
    inverse_dynamics_torque(M, h, G, D, qd, a, tau)
    return regime
