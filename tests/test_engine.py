"""The open engine: loads, disturbances, sensors, the controller registry, user
controllers, batches and the divergence checks (issue 8)."""

from __future__ import annotations

import math
import runpy
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import hrcr
from hrcr.controllers import (
    PID,
    REGISTRY,
    Controller,
    PythonController,
    SlidingMode,
    compiled_law,
    make,
)
from hrcr.loads import Constant, Disturbance, PointForce, Ramp, Sine, Step, Table, TipPayload
from hrcr.scenario import load_scenario, scenario_from_dict
from hrcr.sensors import Sensor
from hrcr.simulate import DivergenceError, simulate, simulate_batch
from hrcr.trajectories import StepReference

ROOT = Path(__file__).resolve().parents[1]
Q0 = np.deg2rad([0.001, 0.0, 0.001, 0.0])
QT = np.deg2rad([80.0, 90.0, 110.0, 180.0])
#: a bent start: a delayed controller near θ = 0 meets the angle coordinates' singularity
Q1 = np.deg2rad([60.0, 80.0, 90.0, 170.0])


@compiled_law
def zero_law(t, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau, zdot):
    for j in range(tau.shape[0]):
        tau[j] = 0.0
    return 0


class Passive(Controller):
    """τ = 0: the uncontrolled robot."""

    name = "passive"
    law = zero_law


@pytest.fixture(scope="module")
def soft():
    """paper_consistent without gravity, with damping on θ: settles in seconds, elastic only.

    Every test below moves in one bending plane (φ stays put by symmetry), started bent:
    near θ = 0 the φ rows of M are tiny and damping there would make the loop stiff."""
    p = replace(hrcr.params.paper_consistent(), gravity=(0.0, 0.0, 0.0),
                damping=(0.05, 0.0, 0.05, 0.0))
    return hrcr.ContinuumRobot(p)


def _settle(robot, loads, t_final=40.0, q0=None):
    q0 = np.array([0.3, 0.0, 0.3, 0.0]) if q0 is None else q0
    res = simulate(robot, Passive(robot), StepReference(np.zeros(4)), t_final=t_final, q0=q0,
                   loads=loads)
    assert np.abs(res.qd[-1]).max() < 1e-6, "the damped robot has settled"
    return res


# --- loads -----------------------------------------------------------------------------


def test_constant_tip_force_settles_where_gravity_and_elastic_balance_it(soft):
    """Statics: at rest M q̈ = 0 ⇒ G(q*) = J_tip(q*)ᵀ F (virtual work)."""
    F = np.array([0.03, 0.0, 0.0])
    L = soft.lengths
    res = _settle(soft, [PointForce(section=1, s=float(L[1]), force=tuple(F))])
    q = res.q[-1]
    lhs = soft.gravity(q)
    rhs = soft.tip_jacobian(q).T @ F
    assert np.abs(q[0]) > 0.1  # a real deflection, not the start
    np.testing.assert_allclose(lhs, rhs, atol=1e-6 * np.abs(rhs).max())
    np.testing.assert_allclose(res.tau_ext[-1], rhs, rtol=1e-12, atol=1e-15)
    assert res.meta["loads"][0]["load"] == "point_force"


def test_force_at_mid_section_uses_that_points_jacobian(soft):
    F = np.array([0.0, 0.02, 0.0])
    res = _settle(soft, [PointForce(section=0, s=0.3, force=tuple(F))],
                  q0=np.array([0.3, np.pi / 2, 0.3, 0.0]))
    q = res.q[-1]
    _, J, _ = hrcr.kinematics.point_jacobians(q, soft.lengths, np.array([0]), np.array([0.3]))
    np.testing.assert_allclose(soft.gravity(q), J[0].T @ F, atol=1e-6 * np.abs(F).max())
    # a point on section 1 does not load section 2's coordinates: it relaxes straight
    assert abs(q[2]) < 1e-6


def test_tip_payload_equals_its_weight_at_rest_and_adds_its_inertia():
    """A payload m settles where a point force m·g does (static equivalence); its mass
    enters M as m J_tipᵀ J_tip (the kinetic energy of the point)."""
    p = replace(hrcr.params.paper_consistent(), damping=(0.05, 0.0, 0.05, 0.0))
    robot = hrcr.ContinuumRobot(p)
    g = np.asarray(p.gravity)
    m = 0.02
    L = robot.lengths
    r_pay = _settle(robot, [TipPayload(mass=m)], t_final=60.0)
    r_force = _settle(robot, [PointForce(section=1, s=float(L[1]), force=tuple(m * g))],
                      t_final=60.0)
    r_none = _settle(robot, [], t_final=60.0)
    np.testing.assert_allclose(r_pay.q[-1], r_force.q[-1], atol=1e-6)
    assert np.abs(r_pay.q[-1] - r_none.q[-1]).max() > 1e-2  # the payload moves it
    q = r_pay.q[-1]
    np.testing.assert_allclose(robot.gravity(q), m * robot.tip_jacobian(q).T @ g,
                               atol=1e-6 * m * 9.81)


def test_payload_inertia_shows_in_the_free_response():
    """Released from rest without gravity, q̈(0) = (M + m JᵀJ)⁻¹(−G) for the payload plant."""
    p = replace(hrcr.params.paper_consistent(), gravity=(0.0, 0.0, 0.0))
    robot = hrcr.ContinuumRobot(p)
    q0 = np.array([0.4, 0.3, 0.5, -0.2])
    m = 0.05
    dt = 1e-5
    res = simulate(robot, Passive(robot), StepReference(np.zeros(4)), t_final=4 * dt, dt=dt,
                   q0=q0, loads=[TipPayload(mass=m)], refine=1)
    J = robot.tip_jacobian(q0)
    qdd = np.linalg.solve(robot.mass_matrix(q0) + m * J.T @ J, -robot.gravity(q0))
    # q(t) = q0 + ½ q̈ t² + O(t³)
    est = 2 * (res.q[1] - q0) / dt**2
    np.testing.assert_allclose(est, qdd, rtol=1e-3)
    without = np.linalg.solve(robot.mass_matrix(q0), -robot.gravity(q0))
    assert np.abs(without - qdd).max() > 1e-2 * np.abs(qdd).max()


def test_disturbance_energy_balance_for_a_constant_torque(soft):
    """A constant τ_d on the passive robot settles where G(q*) = τ_d."""
    tau_d = np.array([0.004, 0.0, -0.003, 0.0])
    res = _settle(soft, [Disturbance(torque=tuple(tau_d))])
    np.testing.assert_allclose(soft.gravity(res.q[-1]), tau_d, atol=1e-8)


def test_pid_integral_rejects_a_constant_disturbance_as_linear_theory_says():
    """With an exact model, ë + K_d ė + K_p e + K_i z = −M⁻¹τ_d: e → 0 and K_i z → −M⁻¹τ_d."""
    robot = hrcr.ContinuumRobot.paper()
    tau_d = np.array([2.0, 0.5, -1.0, 0.2])
    res = simulate(robot, PID(robot), StepReference(QT), t_final=30.0, q0=QT,
                   loads=[Disturbance(torque=tuple(tau_d))])
    assert np.abs(res.e[-1]).max() < 1e-7
    want = -np.linalg.solve(robot.mass_matrix(QT), tau_d)
    np.testing.assert_allclose(17.0 * res.states[-1], want, rtol=1e-6, atol=1e-9)


def test_profiles_evaluate_as_their_definitions(soft):
    t = np.linspace(0.0, 3.0, 301)
    cases = [
        (Constant(), np.ones_like(t)),
        (Step(t0=1.0), (t >= 1.0).astype(float)),
        (Ramp(t0=0.5, t1=2.0), np.clip((t - 0.5) / 1.5, 0.0, 1.0)),
        (Sine(frequency=2.0, phase=0.3), np.sin(2 * np.pi * 2.0 * t + 0.3)),
    ]
    q = np.zeros((t.size, 4))
    for prof, s in cases:
        d = Disturbance(torque=(1.0, -2.0, 0.5, 0.0), profile=prof)
        got = hrcr.simulate.external_torque(soft, [d], t, q, q)
        np.testing.assert_allclose(got, s[:, None] * np.array([1.0, -2.0, 0.5, 0.0]),
                                   atol=1e-15)
    tab = Table(t=np.array([0.0, 1.0, 2.5]), values=np.array([[0, 0, 0, 0], [1, 2, 3, 4],
                                                              [-1, 0, 0, 1.0]]))
    got = hrcr.simulate.external_torque(soft, [Disturbance((0.0,) * 4, tab)], t, q, q)
    want = np.stack([np.interp(t, tab.t, tab.values[:, j]) for j in range(4)], axis=1)
    np.testing.assert_allclose(got, want, atol=1e-14)
    # states of another width or length are refused (the compiled loop reads row by row)
    for bad in (np.zeros((t.size, 6)), np.zeros((t.size - 1, 4))):
        with pytest.raises(ValueError, match=r"q has shape"):
            hrcr.simulate.external_torque(soft, [d], t, bad, q)


def test_load_table_csv_and_its_errors(tmp_path):
    p = tmp_path / "f.csv"
    p.write_text("t_s,fx_N,fy_N,fz_N\n0,0,0,0\n1,1,2,3\n")
    tab = Table.from_csv(p)
    np.testing.assert_array_equal(tab.values[1], [1, 2, 3])
    p.write_text("t_s,fx_N,fy_N,fz_N\n")
    with pytest.raises(ValueError, match="no rows"):
        Table.from_csv(p)
    p.write_text("t,fx,fy,fz\n0,0,0,0\n")
    with pytest.raises(ValueError, match="header"):
        Table.from_csv(p)
    with pytest.raises(ValueError, match="does not exist"):
        Table.from_csv(tmp_path / "nope.csv")
    p.write_text("t_s,fx_N,fy_N,fz_N\n1,0,0,0\n0,1,1,1\n")
    with pytest.raises(ValueError, match="strictly increasing"):
        Table.from_csv(p)


def test_loads_are_checked_against_the_robot(soft):
    ref = StepReference(np.zeros(4))
    for loads, match in [
        ([PointForce(section=2, s=0.1, force=(1, 0, 0))], "section"),
        ([PointForce(section=0, s=0.9, force=(1, 0, 0))], "s = 0.9"),
        ([Disturbance(torque=(1.0, 2.0))], "disturbance has 2 values"),
        (["gravity"], "allowed are PointForce"),
    ]:
        with pytest.raises((ValueError, TypeError), match=match):
            simulate(soft, Passive(soft), ref, t_final=0.01, loads=loads)
    with pytest.raises(ValueError, match=r"TipPayload\.mass"):
        TipPayload(mass=-1.0)
    with pytest.raises(ValueError, match=r"PointForce\.force"):
        PointForce(section=0, s=0.1, force=(1.0, np.nan, 0.0))


def test_a_load_step_inside_an_rk4_step_is_refined(soft):
    """The load's piece is part of the regime: a step at t0 in mid-step is refined, and the
    result converges to the fine-step solution much faster than without refinement."""
    ld = [PointForce(section=1, s=0.5, force=(0.05, 0, 0), profile=Step(t0=0.0123))]
    ref = StepReference(np.zeros(4))
    q0 = np.array([1e-3, 0.0, 1e-3, 0.0])
    fine = simulate(soft, Passive(soft), ref, t_final=0.1, dt=1e-5, q0=q0, loads=ld, refine=1)
    errs = {}
    for m in (1, 8):
        r = simulate(soft, Passive(soft), ref, t_final=0.1, dt=5e-3, q0=q0, loads=ld, refine=m)
        errs[m] = np.abs(r.q[-1] - fine.q[-1]).max()
        if m == 8:
            assert r.meta["integrator"]["refined_steps"] >= 1
    assert errs[8] < errs[1] / 10  # the kink part shrinks by 64, the smooth part stays


# --- sensors ---------------------------------------------------------------------------


def test_noise_has_the_set_deviation_and_is_seeded():
    robot = hrcr.ContinuumRobot.paper()
    sig = np.array([1e-3, 2e-3, 5e-4, 1e-3])
    sen = Sensor(noise_q=tuple(sig), noise_qd=0.01, rate_hz=1000.0, seed=7)
    kw = dict(t_final=2.0, dt=1e-3, q0=QT, sensor=sen)
    a = simulate(robot, PID(robot), StepReference(QT), **kw)
    b = simulate(robot, PID(robot), StepReference(QT), **kw)
    c = simulate(robot, PID(robot), StepReference(QT), **{**kw, "sensor": replace(sen, seed=8)})
    np.testing.assert_array_equal(a.q_meas, b.q_meas)
    assert not np.array_equal(a.q_meas, c.q_meas)
    dev = a.q_meas - a.q
    # 2001 samples: the sample std is within ±6 % of σ with overwhelming probability
    np.testing.assert_allclose(dev.std(axis=0), sig, rtol=0.06)
    np.testing.assert_allclose((a.qd_meas - a.qd).std(axis=0), 0.01, rtol=0.06)
    assert np.abs(dev.mean(axis=0)).max() < 4 * sig.max() / np.sqrt(dev.shape[0])
    assert a.meta["sensor"]["seed"] == 7


def test_sample_and_hold_and_delay():
    robot = hrcr.ContinuumRobot.paper()
    dt, period, delay = 1e-3, 5, 3
    sen = Sensor(rate_hz=1.0 / (period * dt), delay_samples=delay)
    r = simulate(robot, PID(robot), StepReference(QT), t_final=0.5, dt=dt, q0=Q1, sensor=sen)
    # τ is held over each control period
    blocks = r.tau[: (len(r.t) - 1) // period * period].reshape(-1, period, 4)
    np.testing.assert_array_equal(blocks, np.repeat(blocks[:, :1], period, axis=1))
    # the controller sees the state of `delay` samples before (the first before that); the
    # final row (t_final) takes no new sample
    k = np.arange(len(r.t) - 1)
    src = np.maximum(k // period - delay, 0) * period
    np.testing.assert_array_equal(r.q_meas[:-1], r.q[src])
    with pytest.raises(ValueError, match="whole number of plant steps"):
        simulate(robot, PID(robot), StepReference(QT), t_final=0.1, dt=dt, q0=Q0,
                 sensor=Sensor(rate_hz=300.0))


def test_a_fast_ideal_sampled_controller_converges_to_the_continuous_one():
    robot = hrcr.ContinuumRobot.paper()
    cont = simulate(robot, PID(robot), StepReference(QT), t_final=2.0, dt=1e-3, q0=Q0)
    errs = []
    for dt in (2e-3, 1e-3, 5e-4):
        s = simulate(robot, PID(robot), StepReference(QT), t_final=2.0, dt=dt, q0=Q0,
                     sensor=Sensor(rate_hz=1.0 / dt))
        errs.append(np.abs(s.q[-1] - cont.q[-1]).max())
    # zero-order hold + Euler states: first order in the sample period
    assert errs[2] < errs[1] < errs[0] and errs[0] / errs[2] > 3


@pytest.mark.parametrize("bad", [dict(noise_q=-1.0), dict(noise_qd=np.nan), dict(rate_hz=0.0),
                                 dict(delay_samples=-1), dict(seed=1.5), dict(noise_q="x")])
def test_sensor_validation_names_the_field(bad):
    with pytest.raises(ValueError, match=f"Sensor.{next(iter(bad))}"):
        Sensor(**bad)


# --- controllers: registry and user controllers --------------------------------------


def test_registry_holds_the_paper_controllers_with_their_defaults():
    r = hrcr.ContinuumRobot.paper()
    assert {"pid", "flc", "smc", "amouri_pid"} <= set(REGISTRY)
    pid = make("pid", r)
    assert pid.kp.tolist() == [16.0] * 4 and pid.ki.tolist() == [17.0] * 4
    assert make("smc", r, mu=5.0).mu.tolist() == [5.0] * 4
    assert make("flc", r, k_u=10.0).sets.k_u == 10.0
    with pytest.raises(ValueError, match="unknown gain"):
        make("pid", r, kq=1.0)
    with pytest.raises(ValueError, match="allowed are pid"):
        make("lqr", r)


def test_compiled_user_controller_example_registers_and_runs(capsys):
    runpy.run_path(str(ROOT / "examples" / "pd_gravity_controller.py"), run_name="__main__")
    err = float(capsys.readouterr().out.split("final joint error ")[1].split("°")[0])
    assert err < 1e-6  # PD + exact gravity compensation converges to the set point
    assert "pd_gravity" in REGISTRY
    sc = scenario_from_dict({
        "name": "pdg", "kind": "step", "t_final_s": 0.1, "controllers": ["pd_gravity"],
        "step": {"q0_deg": [40.0, 90.0, 60.0, 180.0], "q_target_deg": [80.0, 90, 110, 180]},
        "controller": {"pd_gravity": {"kp_nm_rad": [200.0, 60.0, 9.0, 1.0],
                                      "kd_nm_s_rad": 3.0}}})
    from hrcr.studies import run_scenario

    res = run_scenario(sc)["pd_gravity"]
    assert res.meta["controller"]["kp"] == [200.0, 60.0, 9.0, 1.0]
    assert res.meta["controller"]["kd"] == [3.0] * 4


def test_python_controller_example_runs(capsys):
    runpy.run_path(str(ROOT / "examples" / "python_controller.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "1000 calls" in out  # 200 Hz for 5 s
    assert float(out.split("final error ")[1].split("°")[0]) < 0.05


def test_python_pid_equals_the_compiled_pid_sampled_at_the_same_rate():
    """Both are zero-order-hold controllers with forward-Euler integral states: the same
    sequence of τ up to round-off."""
    robot = hrcr.ContinuumRobot.paper()
    dt = 5e-3

    def pid(t, q, qd, ref, state):
        q_d, qd_d, qdd_d = ref
        z = state.get("z", np.zeros(4))
        a = qdd_d + 16.0 * (q_d - q) + 8.5 * (qd_d - qd) + 17.0 * z
        state["z"] = z + dt * (q_d - q)
        return robot.inverse_dynamics(q, qd, a)

    kw = dict(t_final=3.0, dt=dt, q0=Q0, sensor=Sensor(rate_hz=1.0 / dt))
    py = simulate(robot, PythonController(robot, pid), StepReference(QT), **kw)
    cc = simulate(robot, PID(robot), StepReference(QT), **kw)
    np.testing.assert_allclose(py.q, cc.q, atol=1e-10)
    np.testing.assert_allclose(py.tau, cc.tau, rtol=1e-9, atol=1e-9)


def test_a_python_controllers_own_rate_steps_a_batch_as_a_single_run():
    """PythonController(rate_hz=150): a single run samples it at 150 Hz on a step that
    divides the period (1/300 s from the 5 ms default); a batch of it took the 5 ms
    default as it is, which does not divide the period, and refused to run."""
    robot = hrcr.ContinuumRobot.paper()

    def hold(t, q, qd, ref, state):
        return robot.inverse_dynamics(q, qd, ref[2] + 16.0 * (ref[0] - q) - 8.5 * qd)

    py = PythonController(robot, hold, rate_hz=150.0)
    one = simulate(robot, py, StepReference(QT), t_final=0.2, q0=Q0)
    assert one.meta["integrator"]["dt_s"] == pytest.approx(1 / 300)
    (both,) = simulate_batch(robot, [py], StepReference(QT), t_final=0.2, q0=Q0)
    np.testing.assert_array_equal(both.q, one.q)


def test_python_controller_shape_error_is_named():
    robot = hrcr.ContinuumRobot.paper()
    bad = PythonController(robot, lambda t, q, qd, r, s: np.zeros(3), name="bad")
    with pytest.raises(ValueError, match="controller 'bad' returned τ of shape"):
        simulate(robot, bad, StepReference(QT), t_final=0.1, q0=Q0)


# --- batches -------------------------------------------------------------------------


def test_batch_equals_single_runs():
    rng = np.random.default_rng(3)
    robot = hrcr.ContinuumRobot.paper()
    plants = [hrcr.ContinuumRobot(replace(robot.params, damping=float(d)))
              for d in rng.uniform(0.0, 0.5, 6)]
    ctrls = [PID(robot, kp=16 * f, kd=8.5 * f, ki=17 * f) for f in rng.uniform(0.7, 1.3, 3)]
    ctrls += [SlidingMode(robot, lam=3 * f, mu=9 * f) for f in rng.uniform(0.7, 1.3, 3)]
    q0 = np.tile(Q1, (6, 1)) + rng.uniform(0, 1e-3, (6, 4))
    loads = [[Disturbance(torque=tuple(rng.normal(0, 0.05, 4)), profile=Sine(frequency=1.0))]
             for _ in range(6)]
    sensors = [Sensor(noise_q=1e-4, rate_hz=200.0, seed=s) for s in range(6)]
    ref = StepReference(QT)
    batch = simulate_batch(plants, ctrls, ref, t_final=2.0, q0=q0, loads=loads, sensor=sensors)
    for b in range(6):
        single = simulate(plants[b], ctrls[b], ref, t_final=2.0, q0=q0[b], loads=loads[b],
                          sensor=sensors[b], on_divergence="return")
        for name in ("t", "q", "qd", "tau", "states", "tips", "q_meas", "qd_meas", "tau_ext"):
            np.testing.assert_array_equal(getattr(batch[b], name), getattr(single, name),
                                          err_msg=f"run {b}: {name}")
        assert batch[b].status == single.status == "ok"


def test_a_batch_for_metrics_only_skips_the_derived_series():
    """Sweeps keep only metrics: their batches (``derived=False``) skip the loads'
    generalised force and the cable speeds computed after a run, and change nothing else."""
    from hrcr.simulate import _prepare_batch, run_jobs

    robot = hrcr.ContinuumRobot.paper()
    ctrls = [PID(robot), SlidingMode(robot)]
    loads = [[Disturbance(torque=(0.1, 0.0, -0.1, 0.0))], [TipPayload(mass=0.05)]]
    kw = dict(t_final=0.5, q0=Q1, loads=loads)
    full = simulate_batch(robot, ctrls, StepReference(QT), **kw)
    jobs, finish, _ = _prepare_batch(robot, ctrls, StepReference(QT), derived=False, **kw)
    run_jobs(jobs)
    for a, b in zip(full, finish(), strict=True):
        assert a.tau_ext is not None and b.tau_ext is None
        for name in ("t", "q", "qd", "tau", "states", "tips"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # tension actuation: the tensions are kept, the cable lengths and speeds are not
    from hrcr.actuation import Actuation

    act = Actuation("tension", f_min=1.0)
    full = simulate_batch(robot, ctrls[:1], StepReference(QT), t_final=0.2, q0=Q1,
                          actuation=act)[0]
    jobs, finish, _ = _prepare_batch(robot, ctrls[:1], StepReference(QT), t_final=0.2, q0=Q1,
                                     actuation=act, derived=False)
    run_jobs(jobs)
    light = finish()[0]
    assert full.cable_speeds is not None and light.cable_speeds is None
    assert light.cable_lengths is None
    np.testing.assert_array_equal(full.tensions, light.tensions)
    np.testing.assert_array_equal(full.q, light.q)


def test_batch_runs_on_threads_identically_and_reports_divergence_per_run():
    robot = hrcr.ContinuumRobot.paper()
    ctrls = [SlidingMode(robot) for _ in range(300)]
    ctrls[7] = SlidingMode(robot, mu=1e9)
    ref = StepReference(QT)
    out = simulate_batch(robot, ctrls, ref, t_final=1.0, q0=Q0)
    bad = [b for b, r in enumerate(out) if not r.ok]
    assert bad == [7]
    assert "diverged at t =" in out[7].message and "beyond the bound" in out[7].message
    with pytest.raises(DivergenceError) as ei:
        simulate(robot, ctrls[7], ref, t_final=1.0, q0=Q0)
    assert str(ei.value) == out[7].message
    np.testing.assert_array_equal(out[7].q, simulate(robot, ctrls[7], ref, t_final=1.0, q0=Q0,
                                                     on_divergence="return").q)
    for r in out[:7] + out[8:]:
        np.testing.assert_array_equal(r.q, out[0].q)


def test_batch_argument_errors():
    robot = hrcr.ContinuumRobot.paper()
    ref = StepReference(QT)
    with pytest.raises(ValueError, match="robots has 2 entries"):
        simulate_batch([robot, robot], [PID(robot)] * 3, ref, t_final=0.1)
    with pytest.raises(ValueError, match="q0 has shape"):
        simulate_batch(robot, [PID(robot)] * 3, ref, t_final=0.1, q0=np.zeros((2, 4)))
    with pytest.raises(ValueError, match="controllers is empty"):
        simulate_batch(robot, [], ref, t_final=0.1)


# --- divergence and input checks -------------------------------------------------------


def test_runaway_smc_is_stopped_by_the_q_or_tau_bound():
    """SMC with μ = 1e9 once 'succeeded' with 4500 % overshoot and 2.4e9 N·m."""
    robot = hrcr.ContinuumRobot.paper()
    with pytest.raises(DivergenceError, match=r"\|(q|τ)\| beyond the bound in theta"):
        simulate(robot, SlidingMode(robot, mu=1e9), StepReference(QT), t_final=10.0, q0=Q0)


@pytest.mark.parametrize("kw,match", [
    (dict(tau_bound=50.0), r"\|τ\| beyond the bound in theta1"),
    (dict(q_bound=0.5), r"\|q\| beyond the bound in theta"),
    (dict(qd_bound=0.5), r"\|q̇\| beyond the bound"),
])
def test_each_bound_stops_the_run_with_its_reason(kw, match):
    robot = hrcr.ContinuumRobot.paper()
    with pytest.raises(DivergenceError, match=match) as ei:
        simulate(robot, PID(robot), StepReference(QT), t_final=10.0, q0=Q0, **kw)
    assert 0 < ei.value.t < 10.0


def test_phi_is_not_bounded_in_angle_coordinates():
    robot = hrcr.ContinuumRobot.paper()
    target = np.array([1.0, 20.0, 1.0, -20.0])  # φ winds several turns: legal
    res = simulate(robot, PID(robot), StepReference(target), t_final=10.0, q0=np.zeros(4) + 0.5)
    assert res.ok and abs(res.q[-1, 1] - 20.0) < 1e-3


def test_nonfinite_and_non_spd_are_reported():
    robot = hrcr.ContinuumRobot.paper()

    @compiled_law
    def nan_law(t, g, q, qd, q_d, qd_d, qdd_d, z, M, h, G, D, work, tau, zdot):
        for j in range(tau.shape[0]):
            tau[j] = math.nan if t > 0.05 else 0.0
        return 0

    class NaN(Controller):
        name = "nan"
        law = nan_law

    with pytest.raises(DivergenceError, match="non-finite"):
        simulate(robot, NaN(robot), StepReference(QT), t_final=1.0, q0=QT)


def test_reference_size_and_bad_arguments_are_errors():
    robot = hrcr.ContinuumRobot.paper()
    c = PID(robot)
    with pytest.raises(ValueError, match="reference has 6 coordinates: the robot has 4"):
        simulate(robot, c, StepReference(np.zeros(6)), t_final=0.1, q0=Q0)
    for kw, match in [(dict(qd_bound=np.nan), "qd_bound"), (dict(q_bound=-1.0), "q_bound"),
                      (dict(tau_bound=0.0), "tau_bound"), (dict(torque_limit=-1.0),
                                                           "torque_limit"),
                      (dict(on_divergence="ignore"), "on_divergence"),
                      (dict(method="adaptive", sensor=Sensor(rate_hz=200.0)), "adaptive")]:
        with pytest.raises(ValueError, match=match):
            simulate(robot, c, StepReference(QT), t_final=0.1, q0=Q0, **kw)


def test_a_run_that_would_not_fit_is_refused_before_allocating():
    robot = hrcr.ContinuumRobot.paper()
    with pytest.raises(ValueError, match=r"would need .* TiB of memory \(t_final = 1e\+07 s"):
        simulate(robot, PID(robot), StepReference(QT), t_final=1e7, q0=Q0)
    with pytest.raises(ValueError, match="would need"):
        simulate(robot, PID(robot), StepReference(QT), t_final=10.0, dt=1e-6, q0=Q0)


def test_adaptive_has_an_evaluation_budget():
    robot = hrcr.ContinuumRobot.paper()
    with pytest.raises(DivergenceError, match="max_evaluations = 50"):
        simulate(robot, SlidingMode(robot), StepReference(QT), t_final=1.0, q0=Q0,
                 method="adaptive", max_evaluations=50)
    r = simulate(robot, SlidingMode(robot), StepReference(QT), t_final=1.0, q0=Q0,
                 method="adaptive", max_evaluations=50, on_divergence="return")
    assert (r.status == "diverged" and "budget" not in r.message) or "max_evaluations" in r.message


# --- scenarios -------------------------------------------------------------------------


def _doc(**extra):
    d = {"name": "x", "kind": "step", "t_final_s": 1.0, "controllers": ["pid"],
         "step": {"q0_deg": [0.001, 0, 0.001, 0], "q_target_deg": [80.0, 90, 110, 180]}}
    d.update(extra)
    return d


def test_scenario_loads_sensor_and_gains_tables(tmp_path):
    (tmp_path / "f.csv").write_text("t_s,fx_N,fy_N,fz_N\n0,0,0,0\n1,0,0,-1\n")
    sc = scenario_from_dict(_doc(
        loads=[{"type": "point_force", "section": 2, "s_m": 0.5, "force_n": [0, 0, -1.0],
                "profile": "step", "t0_s": 0.5},
               {"type": "point_force", "section": 1, "s_m": 0.25, "force_n": [1, 0, 0],
                "profile": "table", "file": "f.csv"},
               {"type": "tip_payload", "mass_kg": 0.1}],
        disturbance={"torque_nm": [0.1, 0, 0, 0], "profile": "sine", "frequency_hz": 2.0,
                     "phase_deg": 90.0},
        sensor={"noise_q_deg": 0.01, "rate_hz": 500.0, "delay_samples": 2, "seed": 3},
        controller={"pid": {"kp_1_s2": 20.0, "ki_1_s3": [1.0, 2.0, 3.0, 4.0]}},
    ), "t.toml", tmp_path)
    f0, f1, pay, dist = sc.loads
    assert f0.section == 1 and f0.profile == Step(t0=0.5)
    assert isinstance(f1.profile, Table) and pay.mass == 0.1
    assert dist.profile == Sine(frequency=2.0, phase=math.pi / 2)
    assert sc.sensor == Sensor(noise_q=math.radians(0.01), rate_hz=500.0, delay_samples=2,
                               seed=3)
    assert sc.gains["pid"]["kp"] == 20.0
    from hrcr.studies import run_scenario

    res = run_scenario(sc.with_duration(0.1))["pid"]
    assert res.meta["controller"]["kp"] == [20.0] * 4
    assert res.meta["controller"]["ki"] == [1.0, 2.0, 3.0, 4.0]
    assert len(res.meta["loads"]) == 4 and res.q_meas is not None


@pytest.mark.parametrize("extra,match", [
    (dict(loads=[{"type": "rocket"}]), "type = 'rocket'"),
    (dict(loads=[{"type": "point_force", "section": 3, "s_m": 0.1, "force_n": [0, 0, 1]}]),
     "section = 3 is invalid: allowed range is 1..2"),
    (dict(loads=[{"type": "point_force", "section": 1, "s_m": 0.1, "force": [0, 0, 1]}]),
     "key 'force' has a value without its unit"),
    (dict(loads=[{"type": "point_force", "section": 1, "s_m": 0.1, "force_n": [0, 1]}]),
     "force_n has 2 values"),
    (dict(loads=[{"type": "tip_payload", "mass_kg": -0.1}]), "mass_kg"),
    (dict(disturbance={"torque_nm": [1.0, 2.0]}), "torque_nm has 2 values"),
    (dict(disturbance={"torque_nm": [1.0] * 4, "profile": "sine", "t1_s": 2.0}),
     "'t1_s' does not apply"),
    (dict(sensor={"rate_hz": -5.0}), "rate_hz"),
    (dict(sensor={"delay_ms": 2.0}), "unknown key 'delay_ms'"),
    (dict(controller={"pid": {"kp": 3.0}}), "kp"),
    (dict(controller={"pid": {"kp_1_s2": -3.0}}), r"kp_1_s2 = -3.0 is invalid"),
    (dict(controller={"lqr": {"k": 1.0}}), "controller 'lqr' is unknown"),
    (dict(controllers=["pid", "lqr"]), "controllers"),
])
def test_scenario_table_errors_name_the_key(extra, match):
    with pytest.raises(ValueError, match=match):
        scenario_from_dict(_doc(**extra), "t.toml")


def test_builtin_scenarios_still_have_no_inputs():
    for name in ("step", "circle", "sine", "helix"):
        sc = load_scenario(name)
        assert sc.loads == () and sc.sensor is None and sc.gains == {}


# --- tension actuation -----------------------------------------------------------------


def test_tension_mode_tracks_like_torque_mode_with_real_tensions():
    """Away from straight the map is onto, so with f_max = ∞ the allocation is exact and the
    closed loop is the torque-mode one; the plant receives −(∂l/∂q)ᵀ f at every row."""
    from hrcr.actuation import Actuation

    robot = hrcr.ContinuumRobot.paper()
    ref = StepReference(QT)
    tq = simulate(robot, SlidingMode(robot), ref, t_final=3.0, q0=Q1)
    act = Actuation("tension", f_min=1.0)
    tt = simulate(robot, SlidingMode(robot), ref, t_final=3.0, q0=Q1, actuation=act)
    np.testing.assert_allclose(tt.q, tq.q, atol=1e-9)
    assert tt.tensions.shape == (len(tt.t), 6) and np.all(tt.tensions >= 1.0 - 1e-12)
    np.testing.assert_allclose(tt.tau, robot.cable_torque(tt.q, tt.tensions), rtol=1e-9,
                               atol=1e-9)
    np.testing.assert_allclose(tt.cable_lengths, robot.cable_lengths(tt.q), rtol=1e-14)
    # cable speeds = d/dt of the lengths (central differences of the 5 ms samples)
    dl = np.gradient(tt.cable_lengths, tt.t, axis=0)
    np.testing.assert_allclose(tt.cable_speeds[5:-5], dl[5:-5], atol=1e-3)
    m = tt.tension_metrics()
    assert m["peak_N"] == pytest.approx(tt.tensions.max()) and m["time_at_max_s"] == 0.0
    assert tt.meta["actuation"] == {"mode": "tension", "f_min_N": 1.0, "f_max_N": math.inf,
                                    "routing": "through"}


def test_unlimited_tensions_make_the_torque_mode_run():
    """With f_max = ∞ and a regular map the allocation is exact, so the plant gets τ itself
    (the loop then allocates only for the rows it keeps): the run is the torque-mode run
    bit for bit, its tensions are ``allocate``'s at the saved rows, the per-stage
    allocation (a finite f_max never reached) gives the same motion to rounding, and from
    straight, where the angle map is singular, the projected τ acts instead."""
    from hrcr.actuation import Actuation, allocate

    robot = hrcr.ContinuumRobot.paper()
    ref = StepReference(QT)
    tq = simulate(robot, PID(robot), ref, t_final=2.0, q0=Q1)
    tt = simulate(robot, PID(robot), ref, t_final=2.0, q0=Q1,
                  actuation=Actuation("tension", f_min=1.0))
    np.testing.assert_array_equal(tt.q, tq.q)
    np.testing.assert_array_equal(tt.tau, tq.tau)
    al = allocate(robot, tt.q, tt.tau, f_min=1.0)
    np.testing.assert_allclose(tt.tensions, al.tensions, rtol=1e-12, atol=1e-9)
    assert set(al.status.ravel()) == {"exact"}
    tf = simulate(robot, PID(robot), ref, t_final=2.0, q0=Q1,
                  actuation=Actuation("tension", f_min=1.0, f_max=1e9))
    assert tf.tension_metrics()["time_at_max_s"] == 0.0
    np.testing.assert_allclose(tf.q, tt.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tf.tensions, tt.tensions, rtol=1e-9, atol=1e-6)
    # from straight (θ = 0, singular in angles) the φ torques are projected, not applied
    q_straight = np.zeros(4)
    ts = simulate(robot, PID(robot), ref, t_final=0.05, q0=q_straight,
                  actuation=Actuation("tension", f_min=1.0))
    tqs = simulate(robot, PID(robot), ref, t_final=0.05, q0=q_straight)
    al0 = allocate(robot, ts.q[0], tqs.tau[0], f_min=1.0)
    assert al0.status == "singular"
    np.testing.assert_allclose(ts.tau[0], al0.tau, rtol=1e-12, atol=1e-12)  # what it got
    assert np.abs(al0.tau - tqs.tau[0]).max() > 1e-6  # not the request


def test_tension_limits_saturate_and_the_plant_feels_it():
    from hrcr.actuation import Actuation

    robot = hrcr.ContinuumRobot.paper()
    ref = StepReference(QT)
    act = Actuation("tension", f_min=1.0, f_max=200.0)
    r = simulate(robot, PID(robot), ref, t_final=3.0, q0=Q1, actuation=act,
                 on_divergence="return")
    assert np.all(r.tensions <= 200.0 + 1e-9) and np.all(r.tensions >= 1.0 - 1e-12)
    assert r.tension_metrics()["time_at_max_s"] > 0.0
    free = simulate(robot, PID(robot), ref, t_final=3.0, q0=Q1)
    assert np.abs(r.q[-1] - free.q[-1]).max() > 1e-3  # saturation changes the motion
    # sampled controller: tensions held over each control period
    rs = simulate(robot, PID(robot), ref, t_final=0.5, dt=5e-3, q0=Q1, actuation=act,
                  sensor=Sensor(rate_hz=100.0), on_divergence="return")
    blocks = rs.tensions[:100].reshape(-1, 2, 6)
    np.testing.assert_array_equal(blocks[:, 0], blocks[:, 1])


def test_tension_batch_equals_singles_and_scenario_table():
    from hrcr.actuation import Actuation

    robot = hrcr.ContinuumRobot.paper()
    ref = StepReference(QT)
    act = Actuation("tension", f_min=2.0)
    ctrls = [PID(robot, kp=k) for k in (12.0, 16.0, 20.0)]
    out = simulate_batch(robot, ctrls, ref, t_final=1.0, q0=Q1, actuation=act)
    for c, r in zip(ctrls, out, strict=True):
        s = simulate(robot, c, ref, t_final=1.0, q0=Q1, actuation=act)
        np.testing.assert_array_equal(r.tensions, s.tensions)
        np.testing.assert_array_equal(r.q, s.q)
    sc = scenario_from_dict(_doc(actuation={"mode": "tension", "f_min_n": 2.0,
                                            "f_max_n": 1e4}))
    assert sc.actuation == Actuation("tension", f_min=2.0, f_max=1e4)
    for bad, match in [({"mode": "pneumatic"}, "mode"), ({"f_min_n": -1.0}, "f_min"),
                       ({"f_min_n": 5.0, "f_max_n": 1.0}, "f_max"),
                       ({"f_min": 5.0}, "without its unit")]:
        with pytest.raises(ValueError, match=match):
            scenario_from_dict(_doc(actuation=bad))


def test_inputs_figure_shows_what_the_result_has(tmp_path):
    from hrcr.actuation import Actuation
    from hrcr.viz.figures import inputs_figure, save

    robot = hrcr.ContinuumRobot.paper()
    r = simulate(robot, PID(robot), StepReference(QT), t_final=0.5, q0=Q1,
                 loads=[Disturbance(torque=(0.1, 0, 0, 0))], sensor=Sensor(noise_q=1e-3, seed=2),
                 actuation=Actuation("tension"))
    fig = inputs_figure(r, "all three")
    assert len(fig.axes) == 3
    assert save(fig, tmp_path / "in.png").stat().st_size > 1000
    plain = simulate(robot, PID(robot), StepReference(QT), t_final=0.1, q0=Q1)
    with pytest.raises(ValueError, match="no measured signals"):
        inputs_figure(plain)


def test_payload_conserves_the_energy_of_robot_plus_point_mass():
    """No damping, no input: E = ½q̇ᵀMq̇ + PE + ½m|J_tip q̇|² − m gᵀx_tip is conserved only if
    the payload's inertia, velocity (m Jᵀ J̇q̇) and weight terms are all right."""
    p = hrcr.params.paper_consistent()
    robot = hrcr.ContinuumRobot(p)
    m = 0.03
    g = np.asarray(p.gravity)
    q0 = np.array([0.6, 0.4, 0.8, -0.5])
    qd0 = np.array([0.5, 1.0, -0.5, 0.8])
    drift = []
    for dt in (1e-3, 5e-4):
        res = simulate(robot, Passive(robot), StepReference(np.zeros(4)), t_final=1.0, dt=dt,
                       q0=q0, qd0=qd0, loads=[TipPayload(mass=m)])
        Jq = np.einsum("tij,tj->ti", robot.tip_jacobian(res.q), res.qd)
        E = (robot.energy(res.q, res.qd) + 0.5 * m * np.sum(Jq**2, axis=1)
             - m * robot.tip(res.q) @ g)
        ke = robot.kinetic_energy(res.q, res.qd) + 0.5 * m * np.sum(Jq**2, axis=1)
        drift.append(np.abs(E - E[0]).max() / ke.max())
    # RK4's truncation error: small, and falling with h⁴ (a wrong term would not converge)
    assert drift[1] < 1e-7 and drift[1] < drift[0] / 8
    # dropping the velocity term breaks it: the same run with the payload as a plain
    # force m·g (no inertia) has another energy
    res2 = simulate(robot, Passive(robot), StepReference(np.zeros(4)), t_final=1.0, dt=5e-4,
                    q0=q0, qd0=qd0,
                    loads=[PointForce(section=1, s=float(robot.lengths[1]), force=tuple(m * g))])
    assert np.abs(res2.q[-1] - res.q[-1]).max() > 1e-3


def test_a_result_knows_which_arcs_form_which_section():
    plant = hrcr.ContinuumRobot.paper_consistent(2, arcs_per_section=5)
    ref = StepReference(np.full(plant.n_q, 0.05))
    r = simulate(plant, PID(plant), ref, t_final=0.01, dt=1e-3, q0=np.full(plant.n_q, 0.05))
    assert r.meta["section_of_arc"] == [0] * 5 + [1] * 5
    one = simulate(hrcr.ContinuumRobot.paper(), PID(hrcr.ContinuumRobot.paper()),
                   StepReference(QT), t_final=0.01, q0=QT)
    assert "section_of_arc" not in one.meta
