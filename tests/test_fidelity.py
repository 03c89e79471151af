"""A plant finer than the controller's model in the closed loop (issue 13 §1: a k-arc plant
under the paper's one-arc controllers), :mod:`hrcr.fidelity` and :func:`hrcr.simulate`."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hrcr
from hrcr.actuation import Actuation
from hrcr.controllers import make
from hrcr.controllers.law import call_law
from hrcr.fidelity import closed_loop_rates, measurement_map, split_map, stable_step
from hrcr.kinematics import to_curvature
from hrcr.result import Result
from hrcr.sensors import Sensor
from hrcr.simulate import default_step, simulate, simulate_batch
from hrcr.trajectories import StepReference

TARGET = to_curvature(np.deg2rad([40.0, 30.0, 60.0, -45.0]))
Q0 = to_curvature(np.deg2rad([10.0, 0.0, 10.0, 0.0]))


def _robot(k: int, n: int = 2) -> hrcr.ContinuumRobot:
    p = hrcr.params.paper_consistent(n, arcs_per_section=k)
    return hrcr.ContinuumRobot(replace(p, rotational_ke="exact"), coordinates="curvature")


@pytest.mark.parametrize(("k", "n"), [(2, 2), (5, 2), (2, 3)])
def test_the_cables_measure_the_section_sums_exactly(k, n):
    """The measurement map's reason: every cable length of the k-arc plant is the model's
    at P q, for any q (not only equal curvature), and so its Jacobian and the tensions'
    generalised force are the model's through P."""
    plant, model = _robot(k, n), _robot(1, n)
    P, E = measurement_map(plant, model), split_map(plant, model)
    np.testing.assert_array_equal(P @ E, np.eye(model.n_q))
    rng = np.random.default_rng(k * 10 + n)
    q = rng.normal(scale=0.4, size=(8, plant.n_q))
    f = rng.uniform(0.5, 5.0, size=plant.n_cables)
    np.testing.assert_allclose(plant.cable_lengths(q), model.cable_lengths(q @ P.T),
                               rtol=0, atol=1e-13)
    np.testing.assert_allclose(plant.cable_jacobian(q), model.cable_jacobian(q @ P.T) @ P,
                               rtol=0, atol=1e-13)
    for x in q:
        np.testing.assert_allclose(plant.cable_torque(x, f), P.T @ model.cable_torque(P @ x, f),
                                   rtol=0, atol=1e-12)
    # an equal-curvature plant has the model's shape: the same section tips
    y = q[0, :model.n_q]
    np.testing.assert_allclose(plant.physical_section_tips(E @ y), model.section_tips(y),
                               atol=1e-12)


def test_the_compiled_loop_matches_an_independent_integration():
    """The compiled loop with a 2-arc plant against SciPy DOP853 (rtol 1e-11) of the same
    equations written out here: y = Pq, τ from the law on the model at y, q̈ from the plant
    under Pᵀτ, the PID's integral state."""
    plant, model = _robot(2), _robot(1)
    P, E = measurement_map(plant, model), split_map(plant, model)
    c = make("pid", model)
    g = np.ascontiguousarray(c.packed())
    D = np.ascontiguousarray(model.arrays.damping)
    n = plant.n_q
    zero = np.zeros(model.n_q)

    def rhs(t, x):
        q, qd, z = x[:n], x[n:2 * n], x[2 * n:]
        y, yd = P @ q, P @ qd
        tau, zdot, _ = call_law(c.law, t, g, y, yd, TARGET, zero, zero, z.copy(),
                                np.ascontiguousarray(model.mass_matrix(y)), model.coriolis(y, yd),
                                model.gravity(y), D)
        return np.concatenate([qd, plant.forward_dynamics(q, qd, P.T @ tau), zdot])

    T = 0.4
    res = simulate(plant, c, StepReference(TARGET), t_final=T, q0=Q0)
    x0 = np.concatenate([E @ Q0, np.zeros(n), c.initial_state()])
    sol = solve_ivp(rhs, (0, T), x0, method="DOP853", rtol=1e-11, atol=1e-12)
    assert sol.success
    # RK4 at the default 0.83 ms step: ~1e-6 rad from DOP853 after 0.4 s (measured)
    np.testing.assert_allclose(res.q_plant[-1], sol.y[:n, -1], atol=5e-6)
    np.testing.assert_allclose(res.qd_plant[-1], sol.y[n:2 * n, -1], atol=1e-4)
    np.testing.assert_allclose(res.q[-1], P @ sol.y[:n, -1], atol=5e-6)
    # the result: the controller's coordinates, the plant's state and physical tips
    assert res.q.shape[1] == model.n_q and res.q_plant.shape[1] == n
    assert res.coordinates == ["kx1", "ky1", "kx2", "ky2"] and len(res.plant_coordinates) == n
    np.testing.assert_allclose(res.tips[-1], plant.physical_section_tips(res.q_plant[-1]))
    assert res.meta["plant"]["arcs_per_section"] == [2, 2]


def test_the_default_step_follows_the_closed_loop():
    """The fine plant's light distal arcs make the loop stiffer than the model's: the
    default step is divided until max|λ|·dt ≤ 0.7, and halving it changes little."""
    plant, model = _robot(2), _robot(1)
    c = make("pid", model)
    lam = np.max(np.abs(closed_loop_rates(plant, c)))
    # matched: the model's own loop is far slower (the gains on the model's inertia)
    assert lam > 20 * np.max(np.abs(closed_loop_rates(_robot(1), make("pid", _robot(1)))))
    dt = default_step(c, None, plant)
    assert dt <= stable_step(plant, c) < c.default_dt
    assert c.default_dt / dt == pytest.approx(round(c.default_dt / dt), abs=1e-9)
    # a scenario's step is fitted the same way (a 5 ms dt_s with a 2-arc [plant])
    assert default_step(c, None, plant, base=5e-3) < stable_step(plant, c)
    a = simulate(plant, c, StepReference(TARGET), t_final=0.5, q0=Q0)
    b = simulate(plant, c, StepReference(TARGET), t_final=0.5, q0=Q0, dt=dt / 2)
    np.testing.assert_allclose(a.q_plant[-1], b.q_plant[-1], atol=1e-6)


def test_tension_mode_on_a_fine_plant_applies_the_plants_cable_map():
    plant, model = _robot(2), _robot(1)
    P = measurement_map(plant, model)
    res = simulate(plant, make("pid", model), StepReference(TARGET), t_final=0.2, q0=Q0,
                   actuation=Actuation("tension", f_min=1.0))
    assert res.tensions.shape == (len(res.t), plant.n_cables)
    assert np.all(res.tensions >= 1.0 - 1e-12)
    for k in (0, len(res.t) // 2, len(res.t) - 1):
        f = res.tensions[k]
        np.testing.assert_allclose(res.tau[k], model.cable_torque(res.q[k], f), atol=1e-12)
        np.testing.assert_allclose(P.T @ res.tau[k], plant.cable_torque(res.q_plant[k], f),
                                   atol=1e-12)
    # the cable lengths recorded are the plant's own
    np.testing.assert_allclose(res.cable_lengths[-1], plant.cable_lengths(res.q_plant[-1]))


def test_a_sampled_sensor_measures_the_section_sums(tmp_path):
    plant, model = _robot(2), _robot(1)
    res = simulate(plant, make("pid", model), StepReference(TARGET), t_final=0.1, q0=Q0,
                   sensor=Sensor(rate_hz=2000.0))
    P = measurement_map(plant, model)
    assert res.q_meas.shape == (len(res.t), model.n_q)
    # a noise-free sampled sensor holds the last sample: at sample instants it is P q (the
    # final row is not a sample instant: no sample is taken after the last step)
    period = round(1 / 2000.0 / res.meta["integrator"]["dt_s"])
    np.testing.assert_allclose(res.q_meas[:-1:period], res.q_plant[:-1:period] @ P.T,
                               atol=1e-12)
    for suffix in (".npz", ".csv"):
        back = Result.load(res.save(tmp_path / f"r{suffix}"))
        np.testing.assert_array_equal(back.q_plant, res.q_plant)
        assert back.plant_coordinates == res.plant_coordinates


def test_a_batch_runs_fine_plants_as_single_runs_do():
    model = _robot(1)
    plants = [_robot(2), _robot(1), _robot(2)]
    ctrls = [make("pid", model), make("pid", model), make("smc", model)]
    ref = StepReference(TARGET)
    out = simulate_batch(plants, ctrls, ref, t_final=0.1, dt=2.5e-4, q0=Q0)
    for p, c, r in zip(plants, ctrls, out, strict=True):
        np.testing.assert_array_equal(r.q, simulate(p, c, ref, t_final=0.1, dt=2.5e-4, q0=Q0).q)
    assert out[0].q_plant is not None and out[1].q_plant is None


def test_pairs_that_cannot_run_are_refused():
    model = _robot(1)
    ref = StepReference(TARGET)
    angles = hrcr.ContinuumRobot.paper_consistent(2, arcs_per_section=2)
    with pytest.raises(ValueError, match="curvature coordinates only"):
        simulate(angles, make("pid", hrcr.ContinuumRobot.paper_consistent(2)),
                 StepReference(np.deg2rad([40.0, 30.0, 60.0, -45.0])), t_final=0.1)
    with pytest.raises(ValueError, match="the robot has 4"):
        simulate(model, make("pid", _robot(2)), StepReference(np.zeros(8)), t_final=0.1)
    with pytest.raises(ValueError, match="method = 'rk4' or 'dopri5' only"):
        simulate(_robot(2), make("pid", model), ref, t_final=0.1, method="adaptive")
    with pytest.raises(ValueError, match=r"q0 = .* allowed is \(8,\)"):
        simulate(_robot(2), make("pid", model), ref, t_final=0.1, q0=np.zeros(6))
    with pytest.raises(ValueError, match="the robot has 12"):
        simulate(_robot(2, 3), make("pid", model), ref, t_final=0.1)
