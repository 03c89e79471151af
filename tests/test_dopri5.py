"""The compiled adaptive integrator (``simulate(method="dopri5")``, :mod:`hrcr._dopri5`):
SciPy's RK45 step for step, accuracy against DOP853, rows, references, loads, observer,
tensions, batches, divergence and errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hrcr
import hrcr.simulate as S
from hrcr.actuation import Actuation
from hrcr.controllers import PID, SlidingMode, make
from hrcr.controllers.dob import DisturbanceObserver, with_dob
from hrcr.loads import Disturbance, PointForce, Step, pack_loads
from hrcr.scenario import load_scenario, scale_robot, scenario_from_dict
from hrcr.sensors import Sensor
from hrcr.simulate import DivergenceError, simulate, simulate_batch
from hrcr.trajectories import StepReference

Q0 = np.deg2rad([0.001, 0.0, 0.001, 0.0])
QT = np.deg2rad([80.0, 90.0, 110.0, 180.0])


@pytest.fixture(scope="module")
def model():
    return hrcr.ContinuumRobot.paper()


@pytest.fixture(scope="module")
def plant():
    """The paper robot with 20 % less mass and 20 % more stiffness: a mismatched plant."""
    return hrcr.ContinuumRobot(scale_robot(hrcr.ContinuumRobot.paper().params, 0.8, 1.2))


def _rhs(plant, ctrl, ref, t0=0.0):
    """The closed loop's right-hand side f(t, y) (y = q, q̇, z) and y0's controller part,
    for SciPy (a constant reference)."""
    n = plant.n_q
    z0 = np.asarray(ctrl.initial_state(), dtype=np.float64)
    DA, z0, _ = S._dob_setup(ctrl, Q0, np.zeros(n), z0, S.coordinate_names(2))
    AA = Actuation().pack(plant)
    lim = S._limits(None, n, plant, S.DEFAULT_Q_BOUND, S.DEFAULT_QD_BOUND, S.DEFAULT_TAU_BOUND)
    g = np.ascontiguousarray(ctrl.packed(), dtype=np.float64)
    LA = pack_loads(None, plant)
    W = S._make_work(n, n, AA.cab.beta.shape[0])
    rq, rqd, rqdd = (np.ascontiguousarray(a[0]) for a in ref.evaluate(np.zeros(1)))
    same = ctrl.model.params == plant.params

    def f(t, y):
        return S._rhs(ctrl.law, g, ctrl.model.arrays, plant.arrays, same, LA, AA, DA, t,
                      np.ascontiguousarray(y), n, z0.size, rq, rqd, rqdd, lim, W)

    return f, z0


@pytest.mark.parametrize("name", ["pid", "smc"])
def test_it_is_scipys_rk45_step_for_step(model, plant, name):
    """The same pair, error norm, step controller and first step (the rows' spacing) as
    SciPy's RK45: the same accepted steps and evaluations, the same states to rounding
    (the SMC's boundary layer amplifies rounding the most)."""
    ctrl = make(name, model)
    ref = StepReference(QT)
    r = simulate(plant, ctrl, ref, t_final=3.0, dt=5e-3, q0=Q0, method="dopri5", rtol=1e-7,
                 atol=1e-9)
    f, z0 = _rhs(plant, ctrl, ref)
    sol = solve_ivp(lambda t, y: f(t, y)[0], (0.0, 3.0), np.concatenate([Q0, np.zeros(4), z0]),
                    method="RK45", rtol=1e-7, atol=1e-9, first_step=5e-3, max_step=0.1,
                    dense_output=True)
    info = r.meta["integrator"]
    assert info["steps"] == len(sol.t) - 1 and info["evaluations"] == sol.nfev
    Y = sol.sol(r.t).T
    np.testing.assert_allclose(r.q, Y[:, :4], rtol=0, atol=1e-8)
    np.testing.assert_allclose(r.qd, Y[:, 4:8], rtol=0, atol=1e-7)
    # τ of a row is the controller's at the row's state
    tau = np.array([f(t, np.concatenate([q, qd, z]))[1]
                    for t, q, qd, z in zip(r.t, r.q, r.qd, r.states, strict=True)])
    np.testing.assert_allclose(r.tau, tau, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["pid", "smc", "flc"])
def test_it_converges_to_dop853_with_its_tolerance(model, plant, name):
    """Against DOP853 at rtol 1e-11 over the mismatched step's 2 s transient: the default
    tolerance (rtol 1e-6) within 1e-4 rad, rtol 1e-9 within 2e-7 rad, each tighter
    tolerance better (measured: 1.3e-6, 1.1e-5, 6.5e-5 rad for PID, SMC, FLC at the
    default; 1.5e-9, 2.7e-8, 7.2e-8 at rtol 1e-9)."""
    ctrl = make(name, model)
    ref = StepReference(QT)
    kw = dict(t_final=2.0, dt=5e-3, q0=Q0)
    exact = simulate(plant, ctrl, ref, method="adaptive", rtol=1e-11, atol=1e-13, **kw)
    d = simulate(plant, ctrl, ref, method="dopri5", **kw)
    assert d.meta["integrator"]["rtol"] == S.DOPRI5_RTOL == 1e-6
    errs = [np.abs(d.q - exact.q).max()] + [
        np.abs(simulate(plant, ctrl, ref, method="dopri5", rtol=rt, atol=rt * 1e-2, **kw).q
               - exact.q).max() for rt in (1e-7, 1e-9)]
    assert errs[0] < 1e-4 and errs[2] < 2e-7 and errs[0] > errs[1] > errs[2]


def test_fewer_evaluations_than_rk4_and_more_accurate_on_a_mismatched_plant(model):
    """Why the mismatch sweeps use it: on a 30 % lighter plant RK4 at 5 ms (8 evaluations
    per row) is 2e-3 rad off, dopri5 at its default tolerance 1e-6 rad with ~1/5 of the
    evaluations (measured: 1447)."""
    light = hrcr.ContinuumRobot(scale_robot(model.params, 0.7, 0.7))
    ctrl = PID(model)
    ref = StepReference(QT)
    kw = dict(t_final=10.0, dt=5e-3, q0=Q0)
    exact = simulate(light, ctrl, ref, method="adaptive", rtol=1e-11, atol=1e-13, **kw)
    rk4 = simulate(light, ctrl, ref, **kw)
    d = simulate(light, ctrl, ref, method="dopri5", **kw)
    assert np.abs(rk4.q - exact.q).max() > 1e-3
    assert np.abs(d.q - exact.q).max() < 1e-5
    assert d.meta["integrator"]["evaluations"] < 0.25 * 8 * (len(d.t) - 1)


def test_reference_interpolation_is_exact_for_quintics():
    """The grid is read by quintic Hermite interpolation: exact (to rounding) for a
    polynomial of degree 5, its first and second derivatives included."""
    from hrcr._dopri5 import _reference_interp

    rng = np.random.default_rng(3)
    c = rng.normal(size=(6, 3))
    tg = np.arange(41) * 0.025
    V = np.polynomial.polynomial
    ref = tuple(np.ascontiguousarray(V.polyval(tg, np.polynomial.polynomial.polyder(c, k)).T)
                for k in range(3))
    buf = tuple(np.empty((1, 3)) for _ in range(3))
    for t in rng.uniform(0.0, 1.0, 50):
        _reference_interp(ref, 0.025, t, buf)
        for k in range(3):
            np.testing.assert_allclose(buf[k][0], V.polyval(t, V.polyder(c, k)), rtol=1e-9,
                                       atol=1e-9)


def test_a_path_is_tracked_as_rk4_tracks_it():
    """The circle of §7.2 (its reference interpolated between grid points): within 1e-6 rad
    of a 1 ms RK4 run (itself within 1e-8 of DOP853)."""
    from hrcr.studies import reference_for

    sc = load_scenario("circle").with_duration(2.0)
    robot = sc.robot_model()
    ref, q0 = reference_for(sc, robot)
    ctrl = PID(robot)
    rk4 = simulate(robot, ctrl, ref, t_final=2.0, dt=1e-3, q0=q0, save_every=5)
    d = simulate(robot, ctrl, ref, t_final=2.0, dt=5e-3, q0=q0, method="dopri5", rtol=1e-9,
                 atol=1e-11)
    np.testing.assert_allclose(d.q, rk4.q, rtol=0, atol=1e-6)
    np.testing.assert_allclose(d.q_ref, rk4.q_ref, rtol=0, atol=1e-12)


def test_a_load_step_an_observer_and_tensions(model, plant):
    """A load step at t0 inside a step (the error control shortens the steps there), a
    disturbance observer's states, and tension actuation's rows: each as a fine RK4 run."""
    ref = StepReference(QT)
    loads = [PointForce(section=1, s=0.1, force=(0.3, 0.0, -0.2), profile=Step(t0=0.4123)),
             Disturbance(torque=(0.2, 0.0, -0.1, 0.0))]
    ctrl = with_dob(SlidingMode(model), DisturbanceObserver(10.0))
    kw = dict(t_final=1.5, q0=QT * 0.9, loads=loads)
    fine = simulate(plant, ctrl, ref, dt=2.5e-4, save_every=20, **kw)
    d = simulate(plant, ctrl, ref, dt=5e-3, method="dopri5", rtol=1e-9, atol=1e-11, **kw)
    np.testing.assert_allclose(d.q, fine.q, rtol=0, atol=1e-6)
    np.testing.assert_allclose(d.states, fine.states, rtol=0, atol=1e-5)
    act = Actuation("tension", f_min=1.0)
    t = simulate(model, PID(model), ref, t_final=1.0, q0=QT * 0.9, actuation=act,
                 method="dopri5")
    assert t.tensions.shape == (len(t.t), 6) and np.all(t.tensions >= 1.0 - 1e-12)
    np.testing.assert_allclose(t.tau, model.cable_torque(t.q, t.tensions), rtol=1e-9,
                               atol=1e-9)


def test_a_batch_is_its_single_runs(model):
    plants = [hrcr.ContinuumRobot(scale_robot(model.params, m, k))
              for m, k in ((0.8, 1.1), (1.2, 0.9), (1.0, 1.0))]
    ctrls = [SlidingMode(model), SlidingMode(model, mu=9e5), SlidingMode(model)]
    kw = dict(t_final=1.0, dt=5e-3, q0=Q0, method="dopri5")
    batch = simulate_batch(plants, ctrls, StepReference(QT), **kw)
    for p, c, b in zip(plants, ctrls, batch, strict=True):
        one = simulate(p, c, StepReference(QT), **kw)
        assert b.meta["integrator"] == one.meta["integrator"]
        np.testing.assert_array_equal(b.q, one.q)
        np.testing.assert_array_equal(b.tau, one.tau)


def test_divergence_and_the_evaluation_budget_stop_the_run(model):
    with pytest.raises(DivergenceError, match=r"\|(q|τ)\| beyond the bound in theta") as ei:
        simulate(model, SlidingMode(model, mu=1e9), StepReference(QT), t_final=10.0, q0=Q0,
                 method="dopri5")
    assert 0 < ei.value.t < 10.0
    with pytest.raises(DivergenceError, match="more than max_evaluations = 50 closed-loop"):
        simulate(model, PID(model), StepReference(QT), t_final=1.0, q0=Q0, method="dopri5",
                 max_evaluations=50)
    r = simulate_batch(model, [PID(model)], StepReference(QT), t_final=1.0, q0=Q0,
                       method="dopri5", max_evaluations=50)[0]
    assert r.status == "diverged" and "max_evaluations = 50" in r.message
    assert 0 < len(r.t) < 201 and np.all(np.isfinite(r.q))


def test_sampled_controllers_and_bad_tolerances_are_refused(model):
    ref = StepReference(QT)
    with pytest.raises(ValueError, match="'dopri5' is invalid with a sampled controller"):
        simulate(model, PID(model), ref, t_final=0.1, q0=Q0, method="dopri5",
                 sensor=Sensor(rate_hz=500.0))
    with pytest.raises(ValueError, match="'dopri5' is invalid with a sampled controller"):
        simulate_batch(model, [PID(model)], ref, t_final=0.1, q0=Q0, method="dopri5",
                       sensor=Sensor(rate_hz=500.0))
    for kw, match in [(dict(rtol=0.0), r"rtol = 0.0 is invalid: allowed range is \(0, 0.1\]"),
                      (dict(atol=np.nan), "atol = nan"), (dict(rtol="1e-6"), "rtol = '1e-6'")]:
        with pytest.raises(ValueError, match=match):
            simulate(model, PID(model), ref, t_final=0.1, q0=Q0, method="dopri5", **kw)
    with pytest.raises(ValueError, match="allowed are 'rk4', 'dopri5', 'adaptive'"):
        simulate(model, PID(model), ref, t_final=0.1, q0=Q0, method="rk45")
    with pytest.raises(ValueError, match="allowed are 'rk4', 'dopri5'"):
        simulate_batch(model, [PID(model)], ref, t_final=0.1, q0=Q0, method="adaptive")


def _doc(**extra):
    d = {"name": "x", "kind": "step", "t_final_s": 1.0, "controllers": ["pid"],
         "step": {"q0_deg": [0.001, 0, 0.001, 0], "q_target_deg": [80.0, 90, 110, 180]}}
    d.update(extra)
    return d


def test_scenario_method_and_tolerances():
    from hrcr.studies import run_scenario

    sc = scenario_from_dict(_doc(method="dopri5", rtol=1e-8), "s.toml")
    assert (sc.method, sc.rtol, sc.atol) == ("dopri5", 1e-8, None)
    res = run_scenario(sc)["pid"]
    assert res.meta["integrator"]["method"] == "dopri5"
    assert res.meta["integrator"]["rtol"] == 1e-8
    for extra, match in [
        (dict(method="rk45"), r"s\.toml: method = 'rk45' is invalid: allowed are rk4, "
                              "dopri5, adaptive"),
        (dict(rtol=1e-6), r"s\.toml: rtol = 1e-06 is set, but method rk4 has a fixed step"),
        (dict(method="dopri5", atol=0.0),
         r"s\.toml: key 'atol' = 0.0 is invalid: allowed range is \(0, 0.1\]"),
        (dict(method="dopri5", sensor={"rate_hz": 500.0}),
         r"s\.toml: method = 'dopri5' is invalid with the \[sensor\]"),
    ]:
        with pytest.raises(ValueError, match=match):
            scenario_from_dict(_doc(**extra), "s.toml")


def test_the_last_step_ends_at_t_final_exactly(model):
    """t + (t_final − t) can round below t_final: the last step ends at t_final itself, so
    a run whose rows are a hair off the duration (within simulate's 1e-9) writes them all
    (this one once ended 'diverged: a step below its minimum size' one row short)."""
    r = simulate(model, PID(model), StepReference(QT), t_final=1.3, dt=0.13 * (1 + 5e-10),
                 q0=QT, method="dopri5")
    assert r.ok and len(r.t) == 11


def test_the_run_goes_on_to_t_final_past_the_last_row(model):
    """With save_every not dividing the steps the last row comes before t_final; the run
    still integrates (and checks) up to t_final, as RK4 does."""
    from hrcr.controllers import Controller
    from hrcr.controllers.law import compiled_law

    @compiled_law
    def late_nan(t, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau, zdot):
        for j in range(tau.shape[0]):
            tau[j] = np.nan if t > 0.95 else G[j]
        return 0

    class LateNaN(Controller):
        name = "late_nan"
        law = late_nan

    kw = dict(t_final=1.0, dt=0.1, save_every=3, q0=QT, on_divergence="return")
    for method in ("rk4", "dopri5"):
        r = simulate(model, LateNaN(model), StepReference(QT), method=method, **kw)
        # the last row is at 0.9 s, the torque fails from 0.95 s on
        assert r.status == "diverged" and "non-finite" in r.message, (method, r.message)
        assert r.t[-1] <= 0.9 + 1e-12


def test_tolerance_and_budget_types(model):
    ref = StepReference(QT)
    r = simulate(model, PID(model), ref, t_final=0.1, q0=QT, method="dopri5",
                 rtol=np.float32(1e-6), max_evaluations=np.int64(10_000))
    assert r.ok and r.meta["integrator"]["rtol"] == pytest.approx(1e-6)
    with pytest.raises(ValueError, match="max_evaluations = True is invalid"):
        simulate(model, PID(model), ref, t_final=0.1, q0=QT, method="dopri5",
                 max_evaluations=True)
    # RK4 has no tolerance: one given is not used (nor checked)
    assert simulate(model, PID(model), ref, t_final=0.1, q0=QT, rtol=5.0).ok


def test_sweep_specs_refuse_what_a_sweep_cannot_integrate():
    from hrcr.sweep import spec_from_text

    base = """
[sweep]
name = "x"
scenarios = ["step"]
controllers = ["pid"]
n_samples = 2

[scenario]
method = "{method}"

[parameters]
{param} = {{ low = 0.0, high = 0.1 }}
"""
    with pytest.raises(ValueError, match=r"x\.toml \[scenario\]: method = 'adaptive' is "
                                         "invalid in a sweep"):
        spec_from_text(base.format(method="adaptive", param='"plant.mass_scale"').replace(
            "low = 0.0, high = 0.1", "low = 0.9, high = 1.1"), "x.toml")
    with pytest.raises(ValueError, match=r"x\.toml \[parameters\]: 'sensor\.noise_q_deg' "
                                         "sweeps a sensor, but method = 'dopri5'"):
        spec_from_text(base.format(method="dopri5", param='"sensor.noise_q_deg"'), "x.toml")
