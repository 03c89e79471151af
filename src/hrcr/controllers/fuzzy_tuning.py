"""Re-runnable tuning of the fuzzy controller's sets and gains (Table 4, FLC row).

Why a scalar ODE suffices
-------------------------
With inverse-dynamics compensation (eq. 32) and the controller's model equal to
the plant, every coordinate obeys ``qdd = qdd_f = FLC(e, edot)``.  For a step
reference (``q_d`` constant) ``e = q_d - q`` therefore obeys::

    e'' = -FLC(e, e'),   e(0) = q_d - q(0),   e'(0) = 0,

independently of the robot's parameters.

Procedure (:func:`tune`)
------------------------
1. Parametrise symmetric sets (so that FLC(0, 0) = 0 exactly and FLC is odd):
   per variable the peaks are ``(-b, -a, 0, a, b)`` with ``a`` in [0.05, 0.9]
   and ``b = a + f (1 - a)``, ``f`` in [0.05, 1] (``b < 1`` makes the end set a
   shoulder); plus ``log k_e``, ``log k_edot``, ``log k_u`` with
   ``k_u <= k_u_max`` (50 rad/s^2 by default, comparable to the paper's PID
   gains, to keep the loop non-stiff).  Nine parameters in all.
2. Objective on the theta1 step (q: 0.001 deg -> 80 deg, 5 s simulated with a
   fixed-step RK4 at dt = 1 ms compiled with numba, ~40 000 exact-centroid FLC
   evaluations per run): ``(t_r - 1.02)^2 + (t_s2 - 1.56)^2 + (OS/0.1 %)^2``,
   where rise (10-90 %) and 2 % settling times are linearly interpolated
   between samples so the objective is continuous.
3. ``scipy.optimize.differential_evolution`` (seed 0, deterministic), then a
   Nelder-Mead polish.
4. Round peaks to a 1e-3 grid and gains to 4 significant digits; re-evaluate
   the metrics with ``control.step_info`` (2 % and 5 % bands) over 10 s and the
   final errors of the study's four steps.

Achieved (``FuzzySets.paper_tuned()``; RK4 dt = 1 ms and ``control.step_info``;
identical to 1 ms with ``solve_ivp`` DOP853, rtol 1e-10, and with RK4 at 2-10 ms)
------------------------------------------------------------------------------
theta1, 0.001 -> 80 deg: overshoot 0 %, rise 1.020 s (10-90 %), settling 1.558 s
in the 2 % band (1.358 s in the 5 % band).  Table 4: 0 %, 1.02 s, 1.56 s, so the
paper's settling time is matched under the 2 % band.  Errors ``q_d - q`` at 10 s:
theta1 1.1e-6 deg, phi1 (0 -> 90 deg) 1.4e-6 deg, theta2 (0.001 -> 110 deg)
2.2e-6 deg, phi2 (0 -> 180 deg) 1.2e-5 deg.  Tuned sets: e peaks +-0.804, +-0.964;
edot peaks +-0.529, +-0.995; output peaks +-0.682, +-0.939; k_e = 1.6 1/rad,
k_edot = 0.8571 s/rad, k_u = 14.47 rad/s^2.  Near the origin the controller is
qdd_f ~ 8.795 e + 7.161 edot (closed-loop poles -1.57 and -5.59 1/s).
``tune()`` takes about 55 s on one core (5631 simulated responses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import differential_evolution, minimize

from hrcr.controllers.fuzzy_engine import FuzzySets, flc_eval

from .._jit import njit

__all__ = [
    "STUDY_STEPS_DEG",
    "TARGET",
    "TuningResult",
    "sets_from_params",
    "simulate_step",
    "simulate_step_ivp",
    "step_metrics",
    "tune",
]

#: The step study of the paper (section 6): name -> (q(0), q_d) [deg].
STUDY_STEPS_DEG: dict[str, tuple[float, float]] = {
    "theta1": (0.001, 80.0),
    "phi1": (0.0, 90.0),
    "theta2": (0.001, 110.0),
    "phi2": (0.0, 180.0),
}

#: Table 4, FLC row: overshoot [%], rise time 10-90 % [s], settling time [s].
TARGET: dict[str, float] = {"overshoot": 0.0, "rise_time": 1.02, "settling_time": 1.56}


@njit(cache=True)
def _rk4_error_response(
    e0: float,
    edot0: float,
    dt: float,
    n: int,
    e_mf: np.ndarray,
    edot_mf: np.ndarray,
    u_mf: np.ndarray,
    rules: np.ndarray,
    k_e: float,
    k_edot: float,
    k_u: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-step RK4 of ``e'' = -FLC(e, e')``; returns ``e`` and ``e'`` at ``n + 1`` samples."""
    es = np.empty(n + 1)
    vs = np.empty(n + 1)
    e = e0
    v = edot0
    es[0] = e
    vs[0] = v
    for i in range(n):
        a1 = -flc_eval(e, v, e_mf, edot_mf, u_mf, rules, k_e, k_edot, k_u)
        e2 = e + 0.5 * dt * v
        v2 = v + 0.5 * dt * a1
        a2 = -flc_eval(e2, v2, e_mf, edot_mf, u_mf, rules, k_e, k_edot, k_u)
        e3 = e + 0.5 * dt * v2
        v3 = v + 0.5 * dt * a2
        a3 = -flc_eval(e3, v3, e_mf, edot_mf, u_mf, rules, k_e, k_edot, k_u)
        e4 = e + dt * v3
        v4 = v + dt * a3
        a4 = -flc_eval(e4, v4, e_mf, edot_mf, u_mf, rules, k_e, k_edot, k_u)
        e += dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v += dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        es[i + 1] = e
        vs[i + 1] = v
    return es, vs


def simulate_step(
    sets: FuzzySets, q0: float, qd: float, t_end: float = 10.0, dt: float = 1e-3
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-loop step response ``qdd = FLC(q_d - q, -qdot)`` by fixed-step RK4.

    Parameters
    ----------
    sets : FuzzySets
        Controller sets and gains.
    q0 : float
        Initial coordinate [rad] (at rest).
    qd : float
        Constant reference [rad].
    t_end : float, default 10.0
        Duration [s].
    dt : float, default 1e-3
        Step [s].

    Returns
    -------
    t, q, qdot : numpy.ndarray
        Times [s], coordinate [rad] and rate [rad/s] at ``round(t_end/dt) + 1`` samples.
    """
    n = round(t_end / dt)
    e, edot = _rk4_error_response(qd - q0, 0.0, dt, n, *sets.kernel_args())
    return np.arange(n + 1) * dt, qd - e, -edot


def simulate_step_ivp(
    sets: FuzzySets,
    q0: float,
    qd: float,
    t_end: float = 10.0,
    dt_out: float = 1e-3,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    max_step: float = 1e-3,
) -> tuple[np.ndarray, np.ndarray]:
    """Same as :func:`simulate_step` with ``scipy.integrate.solve_ivp`` (DOP853), for checks.

    Parameters
    ----------
    sets : FuzzySets
        Controller sets and gains.
    q0, qd : float
        Initial coordinate and reference [rad].
    t_end : float
        Duration [s].
    dt_out : float
        Output sample interval [s].
    rtol, atol : float
        Tolerances of the integrator.
    max_step : float
        Largest step [s] (the FLC is only piecewise smooth).

    Returns
    -------
    t, q : numpy.ndarray
        Sample times [s] and coordinate [rad].
    """
    args = sets.kernel_args()

    def rhs(_t: float, y: np.ndarray) -> list[float]:
        return [y[1], -flc_eval(y[0], y[1], *args)]

    t = np.arange(round(t_end / dt_out) + 1) * dt_out
    sol = solve_ivp(
        rhs, (0.0, t[-1]), [qd - q0, 0.0], method="DOP853", t_eval=t,
        rtol=rtol, atol=atol, max_step=max_step,
    )  # fmt: skip
    return sol.t, qd - sol.y[0]


def step_metrics(t: np.ndarray, q: np.ndarray, qd: float) -> dict[str, float]:
    """Step-response figures via ``control.step_info``.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s].
    q : numpy.ndarray
        Coordinate [rad].
    qd : float
        Reference (``yfinal``) [rad].

    Returns
    -------
    dict
        ``overshoot`` [%], ``rise_time`` (10-90 %) [s], ``settling_time_2``
        and ``settling_time_5`` (2 % / 5 % bands) [s], ``final_error`` ``qd - q[-1]``
        [rad].
    """
    out: dict[str, float] = {}
    for thr, key in ((0.02, "settling_time_2"), (0.05, "settling_time_5")):
        info = control.step_info(
            q, t, yfinal=qd, SettlingTimeThreshold=thr, RiseTimeLimits=(0.1, 0.9)
        )
        out[key] = float(info["SettlingTime"])
        out["overshoot"] = float(info["Overshoot"])
        out["rise_time"] = float(info["RiseTime"])
    out["final_error"] = float(qd - q[-1])
    return out


def _interp_metrics(t: np.ndarray, q: np.ndarray, qd: float) -> tuple[float, float, float]:
    """Overshoot [%], rise 10-90 % [s], 2 % settling [s] with interpolated crossings."""
    r = q / qd
    big = 10.0 * t[-1]
    overshoot = max(0.0, float(r.max()) - 1.0) * 100.0

    def crossing(level: float) -> float:
        if r.max() < level:
            return big
        i = int(np.argmax(r >= level))
        if i == 0:
            return float(t[0])
        return float(t[i - 1] + (level - r[i - 1]) / (r[i] - r[i - 1]) * (t[i] - t[i - 1]))

    rise = crossing(0.9) - crossing(0.1)
    dev = np.abs(r - 1.0)
    outside = np.nonzero(dev >= 0.02)[0]
    if outside.size == 0:
        settle = float(t[0])
    elif outside[-1] >= len(t) - 1:
        settle = big
    else:
        i = int(outside[-1])
        settle = float(t[i] + (dev[i] - 0.02) / (dev[i] - dev[i + 1]) * (t[i + 1] - t[i]))
    return overshoot, rise, settle


def sets_from_params(x: np.ndarray) -> FuzzySets:
    """Map the 9 tuning parameters to symmetric :class:`FuzzySets`.

    Parameters
    ----------
    x : array_like, shape (9,)
        ``[log k_e, log k_edot, log k_u, a_e, f_e, a_edot, f_edot, a_u, f_u]``; per
        variable the peaks are ``(-b, -a, 0, a, b)`` with ``b = a + f (1 - a)``.

    Returns
    -------
    FuzzySets
    """
    x = np.asarray(x, dtype=np.float64)
    peaks = []
    for i in range(3):
        a = float(x[3 + 2 * i])
        b = a + float(x[4 + 2 * i]) * (1.0 - a)
        peaks.append((-b, -a, 0.0, a, b))
    return FuzzySets(*peaks, *(float(v) for v in np.exp(x[:3])))


_BOUNDS_BASE = [(math.log(0.2), math.log(5.0)), (math.log(0.1), math.log(5.0))]
_BOUNDS_PEAKS = [(0.05, 0.9), (0.05, 1.0)] * 3


def _objective(x: np.ndarray, q0: float, qd: float, t_end: float) -> float:
    sets = sets_from_params(x)
    t, q, _ = simulate_step(sets, q0, qd, t_end=t_end)
    overshoot, rise, settle = _interp_metrics(t, q, qd)
    return (
        (rise - TARGET["rise_time"]) ** 2
        + (settle - TARGET["settling_time"]) ** 2
        + (overshoot / 0.1) ** 2
    )


def _round_sets(sets: FuzzySets) -> FuzzySets:
    def sig4(v: float) -> float:
        return float(f"{v:.4g}")

    return FuzzySets(
        tuple(round(p, 3) + 0.0 for p in sets.e_peaks),
        tuple(round(p, 3) + 0.0 for p in sets.edot_peaks),
        tuple(round(p, 3) + 0.0 for p in sets.u_peaks),
        sig4(sets.k_e),
        sig4(sets.k_edot),
        sig4(sets.k_u),
    )


@dataclass(frozen=True)
class TuningResult:
    """Outcome of :func:`tune`.

    Attributes
    ----------
    sets : FuzzySets
        Tuned (and, if requested, rounded) sets and gains.
    metrics : dict
        :func:`step_metrics` of the theta1 step over 10 s.
    final_errors_deg : dict
        ``q_d - q(10 s)`` [deg] for each step of :data:`STUDY_STEPS_DEG`.
    objective : float
        Objective at the optimum before rounding.
    n_evaluations : int
        Number of simulated responses.
    """

    sets: FuzzySets
    metrics: dict[str, float]
    final_errors_deg: dict[str, float] = field(default_factory=dict)
    objective: float = math.nan
    n_evaluations: int = 0


def evaluate(sets: FuzzySets, t_end: float = 10.0) -> tuple[dict[str, float], dict[str, float]]:
    """Theta1 step metrics and final errors of the four study steps.

    Parameters
    ----------
    sets : FuzzySets
        Controller sets and gains.
    t_end : float, default 10.0
        Duration of each simulated step [s].

    Returns
    -------
    metrics : dict
        :func:`step_metrics` of the theta1 step.
    final_errors_deg : dict
        ``q_d - q(t_end)`` [deg] per study step.
    """
    finals: dict[str, float] = {}
    metrics: dict[str, float] = {}
    for name, (q0_deg, qd_deg) in STUDY_STEPS_DEG.items():
        q0, qd = math.radians(q0_deg), math.radians(qd_deg)
        t, q, _ = simulate_step(sets, q0, qd, t_end=t_end)
        finals[name] = math.degrees(qd - q[-1])
        if name == "theta1":
            metrics = step_metrics(t, q, qd)
    return metrics, finals


def tune(
    seed: int = 0,
    k_u_max: float = 50.0,
    popsize: int = 10,
    maxiter: int = 50,
    t_end: float = 5.0,
    round_result: bool = True,
    workers: int = 1,
) -> TuningResult:
    """Tune the sets and gains to Table 4's FLC row (see the module docstring).

    Parameters
    ----------
    seed : int, default 0
        Seed of differential evolution (the procedure is deterministic).
    k_u_max : float, default 50.0
        Upper bound of the output gain [rad/s^2].
    popsize, maxiter : int
        Differential-evolution population factor and generations.
    t_end : float, default 5.0
        Simulated duration per objective evaluation [s].
    round_result : bool, default True
        Round peaks to 1e-3 and gains to 4 significant digits.
    workers : int, default 1
        Passed to ``differential_evolution`` (results do not depend on it).

    Returns
    -------
    TuningResult
    """
    q0, qd = (math.radians(v) for v in STUDY_STEPS_DEG["theta1"])
    bounds = [*_BOUNDS_BASE, (0.0, math.log(k_u_max)), *_BOUNDS_PEAKS]
    de = differential_evolution(
        _objective,
        bounds,
        args=(q0, qd, t_end),
        seed=seed,
        popsize=popsize,
        maxiter=maxiter,
        tol=1e-12,
        polish=False,
        workers=workers,
        updating="deferred",
    )
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])

    def bounded(x: np.ndarray) -> float:
        if np.any(x < lo) or np.any(x > hi):
            return 1e6
        return _objective(x, q0, qd, t_end)

    nm = minimize(
        bounded,
        de.x,
        method="Nelder-Mead",
        options={"xatol": 1e-9, "fatol": 1e-16, "maxfev": 1500, "adaptive": True},
    )
    best_x, best_f = (nm.x, nm.fun) if nm.fun < de.fun else (de.x, de.fun)
    sets = sets_from_params(best_x)
    if round_result:
        sets = _round_sets(sets)
    metrics, finals = evaluate(sets)
    return TuningResult(
        sets=sets,
        metrics=metrics,
        final_errors_deg=finals,
        objective=float(best_f),
        n_evaluations=int(de.nfev + nm.nfev),
    )


if __name__ == "__main__":
    import time

    t0 = time.perf_counter()
    res = tune()
    print(f"tuned in {time.perf_counter() - t0:.1f} s, {res.n_evaluations} evaluations")
    print(res.sets)
    print("theta1 metrics:", res.metrics)
    print("final errors [deg]:", res.final_errors_deg)
