"""The closed-loop simulator (issue 3): saturation, divergence, integrators, Result I/O,
and the step/tracking metrics of :mod:`hrcr.metrics` on analytic responses."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from scipy.linalg import expm

from hrcr.controllers import PID, make
from hrcr.metrics import step_metrics, tracking_metrics
from hrcr.robot import ContinuumRobot
from hrcr.simulate import DivergenceError, Result, coordinate_names, simulate
from hrcr.trajectories import CirclePath, StepReference, joint_trajectory

Q0 = np.deg2rad([0.001, 0.0, 0.001, 0.0])
QD = np.deg2rad([80.0, 90.0, 110.0, 180.0])
COORDS = ["theta1", "phi1", "theta2", "phi2"]
DT = 1e-3


@pytest.fixture(scope="module")
def plant() -> ContinuumRobot:
    return ContinuumRobot.paper()


@pytest.fixture(scope="module")
def ref() -> StepReference:
    return StepReference(QD)


@pytest.fixture(scope="module")
def short_runs(plant, ref):
    """1 s of the §7.1 step, exact model, RK4 1 ms."""
    return {n: simulate(plant, make(n, plant), ref, t_final=1.0, dt=DT, q0=Q0)
            for n in ("pid", "flc", "smc")}


# --------------------------------------------------------------------------- saturation


def test_torque_limit_clips_tau(plant, ref, short_runs):
    free = short_runs["pid"]
    peak = np.max(np.abs(free.tau), axis=0)  # ≈ [97, 46, 17, 9] N·m unclipped
    assert peak[0] > 30 and peak[1] > 30
    res = simulate(plant, PID(plant), ref, t_final=1.0, dt=DT, q0=Q0, torque_limit=30.0)
    lim = np.max(np.abs(res.tau), axis=0)
    assert np.all(lim <= 30.0)
    assert lim[0] == 30.0 and lim[1] == 30.0  # saturated
    assert res.meta["torque_limit"] == [30.0] * 4
    # the saturated loop is slower: θ1 lags the unsaturated one at 0.3 s
    k = int(round(0.3 / DT))
    assert res.q[k, 0] < free.q[k, 0] - 0.05
    # and the plant really received the clipped torque (forward dynamics of the stored τ)
    qdd = plant.forward_dynamics(res.q[k], res.qd[k], res.tau[k])
    fd = (res.qd[k + 1] - res.qd[k - 1]) / (2 * DT)
    np.testing.assert_allclose(qdd, fd, atol=2e-2)


def test_per_coordinate_torque_limits_and_validation(plant, ref):
    lims = np.array([50.0, 20.0, 100.0, 5.0])
    res = simulate(plant, PID(plant), ref, t_final=0.5, dt=DT, q0=Q0, torque_limit=lims)
    assert np.all(np.max(np.abs(res.tau), axis=0) <= lims)
    assert np.max(np.abs(res.tau[:, 3])) == 5.0
    for bad in (-1.0, 0.0, [1.0, 2.0], [1.0, 2.0, np.nan, 3.0]):
        with pytest.raises(ValueError, match="torque_limit"):
            simulate(plant, PID(plant), ref, t_final=0.1, dt=DT, q0=Q0, torque_limit=bad)


# --------------------------------------------------------------------------- divergence


def test_tiny_qd_bound_raises_at_the_predicted_time_and_coordinate(plant, ref):
    """With an exact model the loop is linear, so when |q̇| = |ė| first exceeds the bound
    (and in which coordinate) follows from ë + K_d ė + K_p e + K_i ∫e = 0."""
    bound = 0.1
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-17.0, -16.0, -8.5]])
    x0 = np.stack([np.zeros(4), QD - Q0, np.zeros(4)])
    for k in range(1, 100):
        ed = (expm(A * k * DT) @ x0)[2]
        over = np.abs(ed) > bound
        if np.any(over):
            break
    t_exp, coord_exp = k * DT, COORDS[int(np.argmax(over))]
    for method in ("rk4", "adaptive"):
        with pytest.raises(DivergenceError) as ei:
            simulate(plant, PID(plant), ref, t_final=1.0, dt=DT, q0=Q0, qd_bound=bound,
                     method=method)
        err = ei.value
        assert err.coordinate == coord_exp == "phi2"
        assert err.t == pytest.approx(t_exp, abs=1e-12)
        assert f"t = {t_exp:.6g} s" in str(err) and coord_exp in str(err)


def test_huge_gains_with_a_large_step_diverge(plant, ref):
    ctrl = PID(plant, kp=1e6, kd=1e3, ki=0.0)
    with pytest.raises(DivergenceError) as ei:
        simulate(plant, ctrl, ref, t_final=1.0, dt=0.01, q0=Q0)
    err = ei.value
    assert err.coordinate in COORDS and 0 < err.t <= 1.0
    assert re.search(r"diverged at t = [0-9.e+-]+ s: .* in (theta|phi)\d", str(err))
    assert "controller pid" in str(err)
    # without the velocity bound the state blows up to inf/NaN (or M loses definiteness)
    with pytest.raises(DivergenceError, match=r"non-finite|positive definite|beyond") as ei:
        simulate(plant, ctrl, ref, t_final=10.0, dt=0.01, q0=Q0, qd_bound=np.inf)
    assert ei.value.t <= 10.0
    # the same gains are fine with a step small enough for RK4 (|λ|·dt ≈ 1e-3·1e3)
    res = simulate(plant, ctrl, ref, t_final=0.01, dt=1e-5, q0=Q0, qd_bound=np.inf)
    assert np.all(np.isfinite(res.q))


def test_simulate_validates_its_arguments(plant, ref):
    c = PID(plant)
    cases = [
        (dict(t_final=0.0), "t_final"),
        (dict(t_final=np.nan), "t_final"),
        (dict(t_final=1.0, dt=2.0), "dt"),
        (dict(t_final=1.0, dt=0.3), "not a multiple"),
        (dict(t_final=1.0, save_every=0), "save_every"),
        (dict(t_final=1.0, method="euler"), "method"),
        (dict(t_final=1.0, q0=np.zeros(3)), "q0"),
        (dict(t_final=1.0, qd0=[0, 0, np.inf, 0]), "qd0"),
    ]
    for kw, msg in cases:
        with pytest.raises(ValueError, match=msg):
            simulate(plant, c, ref, **kw)
    with pytest.raises(ValueError, match="coordinates"):
        simulate(plant, PID(ContinuumRobot.paper(3)), ref, t_final=1.0)


# --------------------------------------------------------------------------- integrators


@pytest.mark.parametrize("name", ["pid", "flc", "smc"])
def test_rk4_agrees_with_adaptive_dop853(plant, ref, short_runs, name):
    tight = simulate(plant, make(name, plant), ref, t_final=1.0, dt=0.01, q0=Q0,
                     method="adaptive", rtol=1e-10, atol=1e-12)
    rk = short_runs[name]
    np.testing.assert_allclose(tight.t, rk.t[::10], atol=1e-12)
    assert np.max(np.abs(tight.q - rk.q[::10])) < 1e-6
    assert tight.meta["integrator"] == {"method": "adaptive", "dt_s": 0.01, "rtol": 1e-10,
                                        "atol": 1e-12}


@pytest.mark.parametrize("name", ["pid", "flc", "smc"])
def test_the_default_step_meets_its_accuracy_on_the_paper_step(plant, ref, name):
    """Each controller's default step (10 ms) is chosen so that the §7.1 step agrees with
    DOP853 at rtol 1e-10 to 1e-6 rad (measured over 10 s: 8e-8, 2.5e-7, 1.2e-7 rad for
    PID, FLC, SMC; the first 3 s hold the transient, where the deviation peaks)."""
    ctrl = make(name, plant)
    assert ctrl.default_dt == 1e-2
    tight = simulate(plant, ctrl, ref, t_final=3.0, dt=0.01, q0=Q0, method="adaptive",
                     rtol=1e-10, atol=1e-12)
    rk = simulate(plant, ctrl, ref, t_final=3.0, q0=Q0)
    assert rk.meta["integrator"]["dt_s"] == 1e-2
    np.testing.assert_allclose(tight.t, rk.t, atol=1e-12)
    assert 1e-9 < np.max(np.abs(tight.q - rk.q)) < 1e-6


def test_the_default_step_fits_the_observer_the_sensor_and_the_scenario():
    from hrcr.controllers.dob import with_dob
    from hrcr.scenario import load_scenario
    from hrcr.sensors import Sensor
    from hrcr.simulate import default_step

    robot = ContinuumRobot.paper()
    pid = make("pid", robot)
    assert default_step(pid) == 1e-2
    # an observer's pole −2πf is resolved: dt ≤ 1/(20 f), the default divided by an integer
    assert default_step(with_dob(pid, 10.0)) == 5e-3
    assert default_step(with_dob(pid, 8.0)) == 5e-3
    assert default_step(with_dob(pid, 30.0)) == pytest.approx(1e-2 / 6)
    assert default_step(with_dob(pid, 2.0)) == 1e-2
    # a sensor rate: the largest divisor of its period not above the base
    assert default_step(pid, Sensor(rate_hz=1000.0)) == pytest.approx(1e-3)
    assert default_step(pid, Sensor(rate_hz=60.0)) == pytest.approx(1 / 120)
    assert default_step(pid, Sensor(rate_hz=200.0), base=5e-3) == pytest.approx(5e-3)
    assert default_step(pid, Sensor(rate_hz=1000.0), base=5e-3) == pytest.approx(1e-3)
    assert default_step(with_dob(pid, 10.0), base=2e-2) == 5e-3
    assert default_step(with_dob(pid, 10.0), base=5e-3) == 5e-3  # on the limit: kept
    # a duration that is not a whole number of default steps: the step divided to fit
    assert default_step(pid, t_final=0.125) == pytest.approx(5e-3)
    assert default_step(pid, t_final=0.002) == pytest.approx(2e-3)
    assert default_step(pid, t_final=0.3) == 1e-2
    r = simulate(robot, pid, StepReference(np.zeros(4)), t_final=0.125, q0=np.full(4, 1e-3))
    assert r.t.size == 26 and r.meta["integrator"]["dt_s"] == pytest.approx(5e-3)
    with pytest.raises(ValueError, match="bandwidth_hz"):
        with_dob(pid, 1e307)
    # the paper's scenarios keep the 5 ms step of the published numbers
    for name in ("step", "circle", "sine", "helix"):
        assert load_scenario(name).dt == 5e-3


def test_save_every_subsamples_the_same_integration(plant, ref, short_runs):
    full = short_runs["smc"]
    sub = simulate(plant, make("smc", plant), ref, t_final=1.0, dt=DT, q0=Q0, save_every=10)
    assert sub.t.shape == (101,)
    np.testing.assert_allclose(sub.t, full.t[::10], atol=1e-12)
    for k in ("q", "qd", "tau", "states", "q_ref", "tips"):
        np.testing.assert_array_equal(getattr(sub, k), getattr(full, k)[::10])


def test_default_initial_state_is_the_reference_at_rest(plant, ref):
    res = simulate(plant, PID(plant), ref, t_final=0.2, dt=DT)
    np.testing.assert_allclose(res.q, np.broadcast_to(QD, res.q.shape), atol=1e-10)


def test_result_fields_are_consistent(plant, short_runs):
    res = short_runs["pid"]
    T = res.t.size
    assert res.q.shape == res.qd.shape == res.tau.shape == res.q_ref.shape == (T, 4)
    assert res.tips.shape == (T, 2, 3)
    np.testing.assert_allclose(res.tips, plant.section_tips(res.q), atol=1e-15)
    np.testing.assert_array_equal(res.tip, res.tips[:, -1])
    np.testing.assert_array_equal(res.e, res.q_ref - res.q)
    np.testing.assert_array_equal(res.edot, res.qd_ref - res.qd)
    assert res.coordinates == COORDS == coordinate_names(2)
    assert res.meta["controller"]["controller"] == "pid"
    assert res.meta["reference"] == {"reference": "step", "target_rad": QD.tolist()}
    assert res.meta["integrator"] == {"method": "rk4", "dt_s": DT, "refine": 8,
                                      "refined_steps": res.meta["integrator"]["refined_steps"]}
    with pytest.raises(ValueError, match="tip_ref"):
        res.tip_error  # noqa: B018
    with pytest.raises(ValueError, match="tip_ref"):
        res.tracking_metrics()


# --------------------------------------------------------------------------- Result I/O


@pytest.fixture(scope="module")
def track_run(plant):
    """A short trajectory result (it carries tip_ref)."""
    path = CirclePath([0.636619772, 0.0, 0.636619772], 0.05, 0.5)
    jt = joint_trajectory(plant, path, q_guess=np.deg2rad([45, 0, 45, 0]), planar=True)
    return simulate(plant, make("smc", plant), jt, t_final=0.5, dt=DT)


def _assert_same(a: Result, b: Result, rtol: float) -> None:
    for k in Result._ARRAYS:
        x, y = getattr(a, k), getattr(b, k)
        assert x.shape == y.shape, k
        np.testing.assert_allclose(y, x, rtol=rtol, atol=0, err_msg=k)
    assert a.coordinates == b.coordinates
    assert a.state_names == b.state_names
    assert json.loads(json.dumps(a.meta)) == b.meta
    if a.tip_ref is None:
        assert b.tip_ref is None
    else:
        np.testing.assert_allclose(b.tip_ref, a.tip_ref, rtol=rtol, atol=0)


@pytest.mark.parametrize("which", ["pid", "flc", "track"])
def test_result_round_trip_npz_and_csv(tmp_path, short_runs, track_run, which):
    res = track_run if which == "track" else short_runs[which]
    p = res.save(tmp_path / "r.npz")
    _assert_same(res, Result.load(p), rtol=0.0)
    c = res.save(tmp_path / "r.csv")
    text = c.read_text().splitlines()
    assert text[0].startswith("# {") and text[1].startswith("t_s,q_theta1_rad,")
    _assert_same(res, Result.load(c), rtol=1e-15)
    if which == "flc":
        assert Result.load(c).states.shape == (res.t.size, 0)


def test_result_io_rejects_unknown_suffix(tmp_path, short_runs):
    with pytest.raises(ValueError, match=r"\.txt"):
        short_runs["pid"].save(tmp_path / "r.txt")
    with pytest.raises(ValueError, match=r"\.txt"):
        Result.load(tmp_path / "r.txt")


# --------------------------------------------------------------------------- metrics


@pytest.mark.parametrize("amp", [1.3, -0.8])
def test_step_metrics_first_order_analytic(amp):
    """y = y0 + A(1 − e^{−t/τ}): rise 10–90 % = τ ln 9, settling 2 % = τ ln 50, 5 % = τ ln 20,
    no overshoot; sampled at 0.1 ms, so each time is exact to one sample."""
    tau, y0, dt = 0.7, 0.25, 1e-4
    t = np.arange(0, 10 + dt / 2, dt)
    y = y0 + amp * (1 - np.exp(-t / tau))
    m = step_metrics(t, y, y0 + amp, tau=np.sin(t) * 3.0)
    assert m["overshoot_pct"] == 0.0
    assert m["rise_time_s"] == pytest.approx(tau * np.log(9), abs=1.01 * dt)
    assert m["settling_time_2pct_s"] == pytest.approx(tau * np.log(50), abs=1.01 * dt)
    assert m["settling_time_5pct_s"] == pytest.approx(tau * np.log(20), abs=1.01 * dt)
    assert m["steady_state_error_deg"] == pytest.approx(
        np.rad2deg(abs(amp) * np.exp(-10 / tau)), rel=1e-9)
    assert m["peak_torque_Nm"] == pytest.approx(3.0, rel=1e-6)


def test_step_metrics_second_order_overshoot():
    """Underdamped y = 1 − e^{−ζωt}(cos ω_d t + ζ/√(1−ζ²) sin ω_d t):
    overshoot 100·exp(−πζ/√(1−ζ²)) %."""
    zeta, wn = 0.3, 4.0
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.linspace(0, 20, 200001)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2)
                                      * np.sin(wd * t))
    m = step_metrics(t, y, 1.0)
    assert m["overshoot_pct"] == pytest.approx(100 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2)),
                                               rel=1e-6)
    assert m["peak_torque_Nm"] is None


def test_step_metrics_none_when_it_never_settles_or_rises():
    t = np.linspace(0, 10, 10001)
    osc = 1.0 - np.cos(2 * np.pi * t / 3)  # oscillates about 1 with amplitude 1 forever
    m = step_metrics(t, osc, 1.0)
    assert m["settling_time_2pct_s"] is None and m["settling_time_5pct_s"] is None
    assert m["rise_time_s"] is not None
    slow = 0.05 * (1 - np.exp(-t))  # never reaches 10 % of the step
    m = step_metrics(t, slow, 1.0)
    assert m["rise_time_s"] is None and m["settling_time_2pct_s"] is None
    assert m["steady_state_error_deg"] == pytest.approx(np.rad2deg(1 - slow[-1]))
    m = step_metrics(t, np.full_like(t, 0.5), 0.5)  # no step at all
    assert m["overshoot_pct"] is None and m["steady_state_error_deg"] == 0.0


def test_result_step_metrics_of_a_run_that_never_settles(plant, ref):
    """1 s of the PID step: the 2 % settling time (4.27 s) lies beyond the run."""
    res = simulate(plant, PID(plant), ref, t_final=1.0, dt=DT, q0=Q0)
    m = res.metrics()
    assert set(m) == set(COORDS)
    for c in COORDS:
        assert m[c]["settling_time_2pct_s"] is None and m[c]["settling_time_5pct_s"] is None
        assert m[c]["rise_time_s"] == pytest.approx(0.526, abs=1.5 * DT)  # pid_linear_theory


def test_tracking_metrics_on_a_known_error():
    t = np.linspace(0, 2, 2001)
    tip = np.zeros((t.size, 3))
    ref = tip + np.stack([1e-3 * t, 0 * t, 0 * t], -1)  # error = t mm
    m = tracking_metrics(t, tip, ref)
    assert m["max_error_mm"] == pytest.approx(2.0)
    assert m["final_error_mm"] == pytest.approx(2.0)
    assert m["rms_error_mm"] == pytest.approx(np.sqrt(np.mean(t**2)), rel=1e-12)
    late = t[t >= 1.0]
    assert m["rms_error_after_1s_mm"] == pytest.approx(np.sqrt(np.mean(late**2)), rel=1e-12)
    assert m["max_error_after_1s_mm"] == pytest.approx(2.0)
