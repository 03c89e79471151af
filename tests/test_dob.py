"""The disturbance observer: convergence at its bandwidth, steady-state error removed,
nothing changed without a disturbance."""

from __future__ import annotations

import numpy as np
import pytest

from hrcr.controllers import make
from hrcr.controllers.dob import DEFAULT_BANDWIDTH_HZ, DisturbanceObserver, with_dob
from hrcr.loads import Disturbance
from hrcr.robot import ContinuumRobot
from hrcr.scenario import scenario_from_dict
from hrcr.simulate import simulate, simulate_batch
from hrcr.trajectories import StepReference

Q0 = np.deg2rad([0.001, 0.0, 0.001, 0.0])
REF = StepReference(np.deg2rad([80.0, 90.0, 110.0, 180.0]))
#: on the bending coordinates (near straight, a torque on φ meets an inertia ~θ²)
TAU_D = np.array([0.5, 0.0, 0.2, 0.0])


@pytest.fixture(scope="module")
def robot():
    return ContinuumRobot.paper()


def estimate(robot, res, gain):
    """d̂ = K_o(M̂q̇ − ξ) along a run."""
    xi = res.states[:, -robot.n_q:]
    p = np.einsum("tij,tj->ti", robot.mass_matrix(res.q), res.qd)
    return gain * (p - xi)


@pytest.mark.parametrize("f_hz", [2.0, 8.0])
def test_estimate_converges_at_the_bandwidth(robot, f_hz):
    dob = DisturbanceObserver(f_hz)
    res = simulate(robot, with_dob(make("smc", robot), dob), REF, t_final=2.0, q0=Q0,
                   loads=[Disturbance(tuple(TAU_D))])
    d = estimate(robot, res, dob.gain)
    # model = plant: dd̂/dt = K_o(d − d̂) exactly, so d̂ = d(1 − e^(−K_o t))
    expect = TAU_D * (1.0 - np.exp(-dob.gain * res.t))[:, None]
    assert np.max(np.abs(d - expect)) < 1e-3 * np.max(np.abs(TAU_D))
    # measured rate: the error's log-slope over the first 2 time constants is −K_o
    k = (res.t > 0.1 / dob.gain) & (res.t < 2.0 / dob.gain)
    err = np.abs(d[k, 0] - TAU_D[0])
    rate = -np.polyfit(res.t[k], np.log(err), 1)[0]
    assert rate == pytest.approx(dob.gain, rel=0.02)


@pytest.mark.parametrize("name", ["smc", "flc"])
def test_dob_removes_the_steady_state_error(robot, name):
    loads = [Disturbance(tuple(TAU_D))]
    plain = simulate(robot, make(name, robot), REF, t_final=10.0, q0=Q0, loads=loads)
    dob = simulate(robot, with_dob(make(name, robot), DEFAULT_BANDWIDTH_HZ), REF,
                   t_final=10.0, q0=Q0, loads=loads)
    e_plain = np.rad2deg(np.abs(plain.q_ref[-1] - plain.q[-1]))
    e_dob = np.rad2deg(np.abs(dob.q_ref[-1] - dob.q[-1]))
    assert e_plain[0] > 1.0 and e_plain[2] > 1.0  # a constant torque leaves them off
    assert np.all(e_dob < 1e-3)


def test_under_mass_mismatch_the_estimate_is_the_model_error(robot):
    from hrcr.scenario import scale_robot

    plant = ContinuumRobot(scale_robot(robot.params, mass_scale=1.2))
    res = simulate(plant, with_dob(make("smc", robot), 10.0), REF, t_final=10.0, q0=Q0)
    # at rest on the target the lumped disturbance is the gravity the model misses
    d = estimate(robot, res, 2 * np.pi * 10.0)[-1]
    q = res.q[-1]
    missing = robot.gravity(q) - plant.gravity(q)
    np.testing.assert_allclose(d, missing, atol=1e-3 * np.abs(missing).max())
    assert np.all(np.rad2deg(np.abs(res.q_ref[-1] - q)) < 1e-3)


@pytest.mark.parametrize("name", ["pid", "smc", "flc"])
def test_without_disturbance_the_dob_changes_nothing(robot, name):
    from hrcr.metrics import result_step_metrics

    # one step for both (the observer's default step, 5 ms at 10 Hz; the plain
    # controllers' default is 10 ms)
    a = simulate(robot, make(name, robot), REF, t_final=10.0, dt=5e-3, q0=Q0)
    b = simulate(robot, with_dob(make(name, robot), 10.0), REF, t_final=10.0, q0=Q0)
    assert b.meta["integrator"]["dt_s"] == 5e-3
    # the estimate stays at the level of the integration error (RK4 of ξ against p̂ of
    # the integrated state) …
    d = estimate(robot, b, 2 * np.pi * 10.0)
    assert np.max(np.abs(d)) < 1e-4 * np.max(np.abs(a.tau))
    # … so θ is unchanged; φ, whose inertia near straight is ~θ², moves by < 1e-3 rad in
    # less than 1e-3 rad, and every step metric agrees (times to one 5 ms row)
    np.testing.assert_allclose(b.q[:, 0::2], a.q[:, 0::2], atol=2e-6)
    np.testing.assert_allclose(b.q[:, 1::2], a.q[:, 1::2], atol=1e-3)
    ma, mb = result_step_metrics(a), result_step_metrics(b)
    for c in ma:
        for k, v in ma[c].items():
            assert mb[c][k] == pytest.approx(v, rel=1e-3, abs=5.1e-3), (c, k)
    assert b.state_names[-4:] == ["dob_momentum_theta1", "dob_momentum_phi1",
                                  "dob_momentum_theta2", "dob_momentum_phi2"]
    assert b.meta["dob"]["bandwidth_hz"] == 10.0


def test_batch_equals_single_runs_with_and_without_dob(robot):
    loads = [Disturbance(tuple(TAU_D))]
    ctrls = [make("smc", robot), with_dob(make("smc", robot), 5.0), make("pid", robot),
             with_dob(make("pid", robot), 5.0)]
    batch = simulate_batch(robot, ctrls, REF, t_final=1.0, q0=Q0, loads=loads)
    for c, r in zip(ctrls, batch, strict=True):
        s = simulate(robot, c, REF, t_final=1.0, q0=Q0, loads=loads)
        np.testing.assert_array_equal(r.q, s.q)
        np.testing.assert_array_equal(r.states, s.states)


def test_scenario_dob_table_and_errors(robot):
    doc = {"name": "x", "kind": "step", "t_final_s": 1.0, "controllers": ["smc"],
           "step": {"q0_deg": [0.001, 0, 0.001, 0], "q_target_deg": [80, 90, 110, 180]},
           "dob": {"bandwidth_hz": 4.0}}
    assert scenario_from_dict(doc).dob == DisturbanceObserver(4.0)
    assert scenario_from_dict({**doc, "dob": {}}).dob.bandwidth_hz == DEFAULT_BANDWIDTH_HZ
    assert scenario_from_dict({**doc, "dob": {"enabled": False}}).dob is None
    with pytest.raises(ValueError, match="bandwidth_hz"):
        scenario_from_dict({**doc, "dob": {"bandwidth_hz": -1.0}})
    with pytest.raises(ValueError, match="bandwidth_hz"):
        DisturbanceObserver(0.0)


def test_app_dob_checkbox_runs_with_the_observer():
    pytest.importorskip("dash")
    from hrcr.app import state as A
    from hrcr.app.inputs import GAINS
    from hrcr.params import paper

    gains = {g: d for g, _, d in GAINS["smc"]}
    run_ = A.simulate_run("step", "smc", gains, paper(), dob=True)
    assert run_.result.meta["dob"]["bandwidth_hz"] == 10.0
    assert A.simulate_run("step", "smc", gains, paper()).result.meta.get("dob") is None
