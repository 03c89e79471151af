"""Controllers on the step study of §7.1 (issue 3): PID, SMC and FLC with inverse dynamics.

q0 = [0.001°, 0, 0.001°, 0] → q_d = [80°, 90°, 110°, 180°], 10 s, the paper() robot,
RK4 at the scenario's 1 ms. With the controller's model equal to the plant, inverse
dynamics makes every coordinate an independent scalar loop (ERRATA, "Control and
results"), so each controller is checked against that loop solved independently:

* PID: ë + K_d ė + K_p e + K_i ∫e = 0, solved exactly with a matrix exponential and
  cross-checked with python-control's step response of (K_p s + K_i)/(s³ + K_d s² + K_p s + K_i);
* SMC: ë_s = −λ ė_s − μ sat(s/δ), δ̇ = μ − λδ (eq. 37–38), with SciPy's DOP853, plus the
  analytic reaching phase s(t) = s0 − μ t sign(s0) and δ(t) = μ/λ + (δ0 − μ/λ)e^{−λt};
* FLC: ë = −FLC(e, ė) with DOP853 and :func:`hrcr.controllers.fuzzy_engine.flc_output`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import brentq

from hrcr.controllers import PID, FuzzyLogic, FuzzySets, SlidingMode, amouri_pid, make
from hrcr.controllers.fuzzy_engine import flc_output
from hrcr.params import paper
from hrcr.robot import ContinuumRobot
from hrcr.simulate import simulate
from hrcr.studies import pid_linear_theory
from hrcr.trajectories import StepReference

Q0 = np.deg2rad([0.001, 0.0, 0.001, 0.0])
QD = np.deg2rad([80.0, 90.0, 110.0, 180.0])
COORDS = ("theta1", "phi1", "theta2", "phi2")
DT = 1e-3  # the step scenario's dt_s
T_FINAL = 10.0


@pytest.fixture(scope="module")
def plant() -> ContinuumRobot:
    return ContinuumRobot.paper()


@pytest.fixture(scope="module")
def step_ref() -> StepReference:
    return StepReference(QD)


@pytest.fixture(scope="module")
def step_runs(plant, step_ref):
    """The full 10 s step study for pid, flc and smc, exact model (≈0.5 s each)."""
    return {
        name: simulate(plant, make(name, plant), step_ref, t_final=T_FINAL, dt=DT, q0=Q0)
        for name in ("pid", "flc", "smc")
    }


def pid_error_exact(t, e0, ed0=None, kp=16.0, kd=8.5, ki=17.0):
    """Exact solution of ë + K_d ė + K_p e + K_i ∫e = 0 for (T,) times and (n,) e(0), ė(0),
    ∫e(0) = 0: state x = [∫e, e, ė], x(t) = exp(A t) x(0). Returns e, ė, ∫e as (T, n)."""
    e0 = np.atleast_1d(np.asarray(e0, float))
    ed0 = np.zeros_like(e0) if ed0 is None else np.atleast_1d(np.asarray(ed0, float))
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-ki, -kp, -kd]])
    X0 = np.stack([np.zeros_like(e0), e0, ed0])  # (3, n)
    t = np.asarray(t, float)
    dt = t[1] - t[0]
    if np.allclose(np.diff(t), dt, rtol=0, atol=1e-12) and t[0] == 0.0:
        # uniform grid: x_{k+1} = exp(A dt) x_k (round-off ~1e-16 per step)
        Phi = expm(A * dt)
        X = np.empty((t.size, 3, e0.size))
        X[0] = X0
        for k in range(1, t.size):
            X[k] = Phi @ X[k - 1]
    else:
        X = np.array([expm(A * tk) @ X0 for tk in t])  # (T, 3, n)
    return X[:, 1], X[:, 2], X[:, 0]


# --------------------------------------------------------------------------- PID


def test_pid_exact_model_matches_linear_error_dynamics(step_runs):
    res = step_runs["pid"]
    e, ed, ie = pid_error_exact(res.t, QD - Q0)
    # RK4 at 1 ms is far inside the ~1e-7 rad asked for (measured 7e-12 rad)
    assert np.max(np.abs(res.e - e)) < 1e-9
    assert np.max(np.abs(res.edot - ed)) < 1e-8
    # the controller state is ∫e dt
    assert np.max(np.abs(res.states - ie)) < 1e-9
    assert res.state_names == [f"integral_{c}" for c in COORDS]


def test_pid_linear_solution_cross_checked_with_python_control(step_runs):
    """The same loop as a transfer function: q − q0 = G(s)·(q_d − q0) (zero-state step)."""
    import control

    res = step_runs["pid"]
    G = control.tf([16.0, 17.0], [1.0, 8.5, 16.0, 17.0])
    t = res.t[::10]  # a step is held exactly by the zero-order hold at any sampling
    _, y = control.step_response(G, t)
    q_lin = Q0 + np.outer(y, QD - Q0)
    assert np.max(np.abs(res.q[::10] - q_lin)) < 1e-7


def test_pid_metrics_match_linear_theory_and_errata(step_runs):
    lt = pid_linear_theory()
    # ERRATA ("Control and results"): 30.3 % overshoot, 0.53 s rise (10–90 %),
    # 4.27 s settling (2 %), 2.82 s (5 %) for 16 / 8.5 / 17
    assert lt["overshoot_pct"] == pytest.approx(30.3, abs=0.05)
    assert lt["rise_time_s"] == pytest.approx(0.53, abs=0.005)
    assert lt["settling_time_2pct_s"] == pytest.approx(4.27, abs=0.005)
    assert lt["settling_time_5pct_s"] == pytest.approx(2.82, abs=0.005)
    m = step_runs["pid"].metrics()
    for c in COORDS:  # the loop is the same in every coordinate (sampling: 1 ms)
        assert m[c]["overshoot_pct"] == pytest.approx(lt["overshoot_pct"], abs=0.01)
        for k in ("rise_time_s", "settling_time_2pct_s", "settling_time_5pct_s"):
            assert m[c][k] == pytest.approx(lt[k], abs=1.5 * DT), (c, k)


def test_pid_general_plant_path_matches_linear_theory(plant, step_ref):
    """A model that differs from the plant by 1e-12 in the disk mass takes the general
    (plant evaluated separately) branch of the closed loop; it must still be linear."""
    p = paper()
    model = ContinuumRobot(replace(p, sections=tuple(
        replace(s, disk_mass=s.disk_mass * (1 + 1e-12)) for s in p.sections)))
    res = simulate(plant, PID(model), step_ref, t_final=2.0, dt=DT, q0=Q0)
    assert res.meta["same_model"] is False
    e, _, _ = pid_error_exact(res.t, QD - Q0)
    assert np.max(np.abs(res.e - e)) < 1e-7


def test_pid_custom_gains_follow_their_own_linear_loop(plant, step_ref):
    kp, kd, ki = np.array([25.0, 9.0, 4.0, 16.0]), 10.0, np.array([0.0, 5.0, 1.0, 17.0])
    res = simulate(plant, PID(plant, kp=kp, kd=kd, ki=ki), step_ref, t_final=1.5, dt=DT, q0=Q0)
    for j in range(4):
        e, _, _ = pid_error_exact(res.t, (QD - Q0)[j], kp=kp[j], kd=kd, ki=ki[j])
        assert np.max(np.abs(res.e[:, j] - e[:, 0])) < 1e-7


# --------------------------------------------------------------------------- SMC


def _smc_scalar(lam, mu, delta0, es0, t):
    """ë_s = −λ ė_s − μ sat(s/δ), δ̇ = μ − λδ, s = λ e_s + ė_s (eq. 33, 37–38)."""

    def f(_, y):
        es, esd, d = y
        s = lam * es + esd
        return [esd, -lam * esd - mu * np.clip(s / d, -1.0, 1.0), mu - lam * d]

    sol = solve_ivp(f, (0, t[-1]), [es0, 0.0, delta0], t_eval=t, method="DOP853",
                    rtol=1e-12, atol=1e-13, max_step=0.01)
    assert sol.success
    return sol.y


def test_smc_exact_model_matches_scalar_sliding_loop(step_runs):
    res = step_runs["smc"]
    t = res.t[::10]
    for j in range(4):
        es, _, d = _smc_scalar(3.0, 9.0, 0.1, (Q0 - QD)[j], t)
        assert np.max(np.abs(res.q[::10, j] - QD[j] - es)) < 1e-6, COORDS[j]
        assert np.max(np.abs(res.states[::10, j] - d)) < 1e-9


def test_smc_reaches_the_surface_and_stays_in_the_boundary_layer(step_runs):
    res = step_runs["smc"]
    ctrl = SlidingMode(ContinuumRobot.paper())
    lam, mu, d0 = 3.0, 9.0, 0.1
    s = ctrl.sliding_surface(res.e, res.edot)
    # s = λ e_s + ė_s with e_s = q − q_d
    assert np.allclose(s, lam * (res.q - res.q_ref) + (res.qd - res.qd_ref), atol=1e-14)
    delta = res.states
    # δ(t) = μ/λ + (δ0 − μ/λ) e^{−λ t} (eq. 38 integrated)
    assert np.max(np.abs(delta - (mu / lam + (d0 - mu / lam) * np.exp(-lam * res.t))[:, None])) \
        < 1e-10
    for j in range(4):
        s0 = lam * (Q0 - QD)[j]
        # reaching: ṡ = −μ sign(s) outside the layer; it meets |s| = δ(t) at t_r
        t_r = brentq(lambda t, s0=s0: abs(s0) - mu * t - (mu / lam + (d0 - mu / lam)
                                                           * np.exp(-lam * t)), 0.0, abs(s0) / mu)
        inside = np.abs(s[:, j]) <= delta[:, j]
        k_r = int(np.argmax(inside))
        assert inside[k_r] and abs(res.t[k_r] - t_r) <= DT, (COORDS[j], res.t[k_r], t_r)
        before = res.t < t_r - DT
        assert np.max(np.abs(s[before, j] - (s0 - mu * res.t[before] * np.sign(s0)))) < 1e-9
        # never leaves the boundary layer after reaching it, and slides to s → 0
        assert np.all(inside[k_r:]), COORDS[j]
        assert abs(s[-1, j]) < 1e-8


# --------------------------------------------------------------------------- FLC


def test_flc_exact_model_matches_scalar_fuzzy_loop(step_runs):
    """With an exact model q̈ = FLC(e, ė) (no feed-forward); for a step ë = −FLC(e, ė)."""
    res = step_runs["flc"]
    t = res.t[::20]
    sets = FuzzySets.paper_tuned()

    def f(_, y):
        e, ed = y
        return [ed, -float(flc_output(e, ed, sets))]

    for j in range(4):
        sol = solve_ivp(f, (0, T_FINAL), [(QD - Q0)[j], 0.0], t_eval=t, method="DOP853",
                        rtol=1e-11, atol=1e-12, max_step=0.01)
        assert np.max(np.abs(res.e[::20, j] - sol.y[0])) < 1e-6, COORDS[j]


def test_flc_theta1_metrics_match_documented_tuning(step_runs):
    """FuzzySets.paper_tuned() documents (hrcr/controllers/fuzzy_engine.py) 0 % overshoot,
    1.020 s rise, 1.558 s settling (2 %), 1.358 s (5 %) on this θ1 step."""
    m = step_runs["flc"].metrics()["theta1"]
    assert m["overshoot_pct"] == pytest.approx(0.0, abs=1e-9)
    assert m["rise_time_s"] == pytest.approx(1.020, abs=1.5 * DT)
    assert m["settling_time_2pct_s"] == pytest.approx(1.558, abs=1.5 * DT)
    assert m["settling_time_5pct_s"] == pytest.approx(1.358, abs=1.5 * DT)


# --------------------------------------------------------------------------- all three


@pytest.mark.parametrize("name", ["pid", "flc", "smc"])
def test_steady_state_error_below_0p01_deg(step_runs, name):
    res = step_runs[name]
    ss = np.rad2deg(np.abs(res.e[-1]))
    assert np.all(ss < 0.01), ss
    assert res.t[-1] == pytest.approx(T_FINAL)
    m = res.metrics()
    assert all(m[c]["steady_state_error_deg"] < 0.01 for c in COORDS)


@pytest.mark.parametrize("name", ["pid", "flc", "smc"])
def test_recorded_torque_is_the_controller_law(step_runs, plant, name):
    """τ in the result = Controller.torque() (Python path: model.inverse_dynamics of the
    outer law), and with an exact model the plant's acceleration is the commanded one."""
    res = step_runs[name]
    ctrl = make(name, plant)
    for k in (0, 137, 1000, 4321, 10000):
        z = res.states[k]
        tau = ctrl.torque(res.q[k], res.qd[k], res.q_ref[k], res.qd_ref[k], res.qdd_ref[k], z)
        np.testing.assert_allclose(res.tau[k], tau, rtol=1e-9, atol=1e-9)
        a, _ = ctrl.acceleration(res.e[k], res.edot[k], res.qdd_ref[k], z)
        qdd = plant.forward_dynamics(res.q[k], res.qd[k], res.tau[k])
        np.testing.assert_allclose(qdd, a, rtol=1e-8, atol=1e-8)
        if name == "flc":
            np.testing.assert_allclose(a, flc_output(res.e[k], res.edot[k]), rtol=1e-12,
                                       atol=1e-12)


# --------------------------------------------------------------------------- model ≠ plant


@pytest.fixture(scope="module")
def heavy_disk_model() -> ContinuumRobot:
    """The controller's model with 1.5× the disk mass of the plant."""
    p = paper()
    return ContinuumRobot(replace(p, sections=tuple(
        replace(s, disk_mass=1.5 * s.disk_mass) for s in p.sections)))


@pytest.mark.parametrize("name", ["pid", "flc", "smc"])
def test_model_mismatch_runs_and_differs(plant, step_ref, step_runs, heavy_disk_model, name):
    res = simulate(plant, make(name, heavy_disk_model), step_ref, t_final=T_FINAL, dt=DT, q0=Q0)
    assert res.meta["same_model"] is False
    assert step_runs[name].meta["same_model"] is True
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.tau))
    dev = np.max(np.abs(res.q - step_runs[name].q))
    assert dev > 1e-3, dev
    if name == "pid":  # the integral removes the model error at steady state
        assert np.all(np.rad2deg(np.abs(res.e[-1])) < 0.05)


def test_paper_consistent_model_on_paper_plant_runs_and_differs(plant, step_ref, step_runs):
    """The self-consistent preset (99 % lighter backbone) as the controller's model of the
    paper() plant: the robustness case of the studies; runs 2 s and differs grossly."""
    model = ContinuumRobot.paper_consistent()
    for name in ("pid", "smc"):
        res = simulate(plant, make(name, model), step_ref, t_final=2.0, dt=DT, q0=Q0)
        assert res.meta["same_model"] is False
        assert np.all(np.isfinite(res.q))
        assert np.max(np.abs(res.q - step_runs[name].q[: res.t.size])) > 0.1


def test_equal_but_distinct_model_counts_as_same(plant, step_ref):
    res = simulate(plant, PID(ContinuumRobot(paper())), step_ref, t_final=0.1, dt=DT, q0=Q0)
    assert res.meta["same_model"] is True


# --------------------------------------------------------------------------- interface


def test_controller_validation():
    r = ContinuumRobot.paper()
    with pytest.raises(ValueError, match="kp"):
        PID(r, kp=-1.0)
    with pytest.raises(ValueError, match="kd has shape"):
        PID(r, kd=[1.0, 2.0])
    with pytest.raises(ValueError, match="lam"):
        SlidingMode(r, lam=0.0)
    with pytest.raises(ValueError, match="delta0"):
        SlidingMode(r, delta0=np.nan)
    with pytest.raises(TypeError):
        FuzzyLogic(r, sets="tuned")
    with pytest.raises(TypeError):
        PID(paper())
    with pytest.raises(ValueError, match="controller = 'lqr'"):
        make("lqr", r)


def test_controller_descriptions_and_amouri_gains():
    r = ContinuumRobot.paper()
    a = amouri_pid(r)  # Table 2 of the paper (Amouri et al.)
    assert a.describe() == {"controller": "amouri_pid", "kp": [2.8] * 4, "kd": [0.38] * 4,
                            "ki": [0.004] * 4}
    s = SlidingMode(r).describe()
    assert s["lambda"] == [3.0] * 4 and s["mu"] == [9.0] * 4 and s["delta0"] == [0.1] * 4
    f = FuzzyLogic(r).describe()
    assert FuzzySets(**{k: f[k] for k in ("e_peaks", "edot_peaks", "u_peaks", "k_e", "k_edot",
                                          "k_u")}) == FuzzySets.paper_tuned()
    assert make("amouri_pid", r).describe() == a.describe()
    assert SlidingMode(r).n_states == 4 and FuzzyLogic(r).n_states == 0
    np.testing.assert_array_equal(SlidingMode(r, delta0=0.3).initial_state(), [0.3] * 4)


def test_builtin_laws_compile_when_first_used_not_at_import():
    """``import hrcr`` makes no cfunc (each costs numba's set-up; the CLI and the figure
    processes import hrcr); reading a law gives one object, from the class and instances."""
    import subprocess
    import sys

    code = ("import hrcr; from hrcr.controllers import PID, SlidingMode, FuzzyLogic; "
            "from hrcr.simulate import _hold_law; "
            "print([C.__dict__['law']._law is None for C in (PID, SlidingMode, FuzzyLogic)]"
            " + [_hold_law._law is None])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[True, True, True, True]"
    ctrl = PID(ContinuumRobot(paper()))
    assert ctrl.law is PID.law is PID.__dict__["law"].get()
    assert PID.law is not SlidingMode.law
