"""Task-space paths and their configuration-space references (issue 4, paper §7.2).

Checks: every path's analytic velocity and acceleration against finite differences of its
position; the IK round trip tip(q_d(t)) = p_d(t) between grid points; the differential
consistency J(q_d) q̇_d = ṗ_d and J q̈_d + J̇ q̇_d = p̈_d; tracking with an exact model.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from hrcr import paper_values
from hrcr.controllers import make
from hrcr.robot import ContinuumRobot
from hrcr.scenario import load_scenario
from hrcr.simulate import simulate
from hrcr.trajectories import (
    CirclePath,
    ConicalHelixPath,
    JointTrajectory,
    SinePath,
    StepReference,
    WaypointPath,
    joint_trajectory,
    path_from_scenario,
    solve_position_ik,
    task_reference,
)

PATHS = ("circle", "sine", "helix")
PLANAR = {"circle": True, "sine": True, "helix": False}


@pytest.fixture(scope="module")
def robot() -> ContinuumRobot:
    return ContinuumRobot.paper()


@pytest.fixture(scope="module")
def refs(robot) -> dict[str, JointTrajectory]:
    """The built-in scenarios' references (IK at 200 Hz, ~0.3–1 s each)."""
    return {name: task_reference(load_scenario(name), robot) for name in PATHS}


@pytest.fixture(scope="module")
def tracks(robot, refs):
    """Full-length tracking runs (scenario dt 1 ms) for pid, smc and flc, exact model."""
    out = {}
    for name in PATHS:
        sc = load_scenario(name)
        out[name] = {c: simulate(robot, make(c, robot), refs[name], t_final=sc.t_final,
                                 dt=sc.dt) for c in ("pid", "smc", "flc")}
    return out


def d1(f, t, h):
    """Fourth-order central first derivative of f at times t."""
    return (8 * (f(t + h) - f(t - h)) - (f(t + 2 * h) - f(t - 2 * h))) / (12 * h)


def d2(f, t, h):
    return (16 * (f(t + h) + f(t - h)) - (f(t + 2 * h) + f(t - 2 * h)) - 30 * f(t)) / (12 * h * h)


def _waypoints(tmp_path, with_time=True) -> WaypointPath:
    P = np.array([[0.55, 0.0, 0.62], [0.58, 0.01, 0.64], [0.60, 0.03, 0.61],
                  [0.57, 0.02, 0.58], [0.54, -0.01, 0.60]])
    f = tmp_path / "wp.csv"
    if with_time:
        f.write_text("t_s,x_m,y_m,z_m\n" + "\n".join(
            f"{t},{x},{y},{z}" for t, (x, y, z) in zip([0, 0.7, 1.5, 2.1, 3.0], P,
                                                       strict=True)) + "\n")
        return WaypointPath.from_csv(f)
    f.write_text("x_m,y_m,z_m\n" + "\n".join(f"{x},{y},{z}" for x, y, z in P) + "\n")
    return WaypointPath.from_csv(f, duration=2.0)


def all_paths(tmp_path):
    return {
        "circle": CirclePath([0.6, 0.0, 0.6], 0.05, 6.0, start_angle=0.3),
        "sine": SinePath([0.6, 0.0, 0.6], 0.1, 0.01, 2, np.deg2rad(45), 10.0),
        "helix": ConicalHelixPath([0.45, 0.0, 0.65], 0.02, 0.05, 0.1, 3.0, 12.0),
        "waypoints": _waypoints(tmp_path),
    }


# --------------------------------------------------------------------------- task paths


@pytest.mark.parametrize("name", ["circle", "sine", "helix", "waypoints"])
def test_path_derivatives_match_finite_differences(tmp_path, name):
    path = all_paths(tmp_path)[name]
    h, h2 = 1e-4, 1e-3
    t = np.linspace(3 * h2, path.duration - 3 * h2, 257)
    if name == "waypoints":  # stay off the knots, where the jerk jumps
        t = t[np.min(np.abs(t[:, None] - path.times[None]), axis=1) > 3 * h2]
    p, v, a = path.evaluate(t)
    assert p.shape == v.shape == a.shape == (t.size, 3)
    pos = lambda s: path.evaluate(s)[0]  # noqa: E731
    vel = lambda s: path.evaluate(s)[1]  # noqa: E731
    vs, as_ = np.max(np.abs(v)), np.max(np.abs(a))
    assert np.max(np.abs(d1(pos, t, h) - v)) < 1e-8 * max(vs, 1e-3)
    assert np.max(np.abs(d1(vel, t, h) - a)) < 1e-7 * max(as_, 1e-3)
    assert np.max(np.abs(d2(pos, t, h2) - a)) < 1e-5 * max(as_, 1e-3)


def test_path_geometry(tmp_path):
    P = all_paths(tmp_path)
    t = np.linspace(0, 6, 601)
    p = P["circle"].evaluate(t)[0]
    np.testing.assert_allclose(np.linalg.norm(p - [0.6, 0, 0.6], axis=1), 0.025, rtol=1e-14)
    assert np.all(p[:, 1] == 0.0)
    np.testing.assert_allclose(p[0], p[-1], atol=1e-15)  # one revolution
    # sine (eq. 39–40): in axes rotated by the incline, Y = A sin(2π n X / L)
    t = np.linspace(0, 10, 1001)
    p = P["sine"].evaluate(t)[0] - [0.6, 0, 0.6]
    b = np.deg2rad(45)
    X = np.cos(b) * p[:, 0] + np.sin(b) * p[:, 2]
    Y = -np.sin(b) * p[:, 0] + np.cos(b) * p[:, 2]
    np.testing.assert_allclose(X, -0.05 + 0.1 * t / 10, atol=1e-15)
    np.testing.assert_allclose(Y, 0.01 * np.sin(2 * np.pi * 2 * X / 0.1), atol=1e-15)
    # helix: radius from the vertical axis grows linearly, height rises linearly
    t = np.linspace(0, 12, 1201)
    p = P["helix"].evaluate(t)[0] - [0.45, 0, 0.65]
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), 0.02 + 0.03 * t / 12, rtol=1e-13)
    np.testing.assert_allclose(p[:, 2], 0.1 * t / 12, atol=1e-15)


def test_path_validation():
    with pytest.raises(ValueError, match="diameter"):
        CirclePath([0, 0, 0], -0.05, 6.0)
    with pytest.raises(ValueError, match="center"):
        CirclePath([0, 0], 0.05, 6.0)
    with pytest.raises(ValueError, match="n_waves"):
        SinePath([0, 0, 0], 0.1, 0.01, 0, 0.0, 10.0)
    with pytest.raises(ValueError, match="duration"):
        ConicalHelixPath([0, 0, 0], 0.02, 0.05, 0.1, 3.0, 0.0)


# --------------------------------------------------------------------------- waypoints


def test_waypoint_path_from_csv_starts_and_ends_at_rest_with_continuous_acceleration(tmp_path):
    path = _waypoints(tmp_path)
    assert path.duration == 3.0
    p, v, a = path.evaluate(path.times)
    np.testing.assert_allclose(p, path.points, atol=1e-15)  # through every waypoint
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-15)  # at rest at both ends
    eps = 1e-7
    inner = path.times[1:-1]
    a_lo = path.evaluate(inner - eps)[2]
    a_hi = path.evaluate(inner + eps)[2]
    assert np.max(np.abs(a_hi - a_lo)) < 1e-5 * np.max(np.abs(a))  # C² at the knots
    v_lo, v_hi = path.evaluate(inner - eps)[1], path.evaluate(inner + eps)[1]
    assert np.max(np.abs(v_hi - v_lo)) < 3 * eps * np.max(np.abs(a))
    # beyond its duration the path holds its last point at rest
    pe, ve, _ = path.evaluate(np.array([3.5]))
    np.testing.assert_allclose(pe[0], path.points[-1], atol=1e-15)
    np.testing.assert_allclose(ve[0], 0.0, atol=1e-15)


def test_waypoint_times_from_chord_length(tmp_path):
    path = _waypoints(tmp_path, with_time=False)
    d = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(path.points, axis=0), axis=1))])
    np.testing.assert_allclose(path.times, 2.0 * d / d[-1], rtol=1e-15)
    v = path.evaluate(np.array([0.0, 2.0]))[1]
    np.testing.assert_allclose(v, 0.0, atol=1e-15)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("x,y,z\n0,0,1\n0,0,0.9\n", "header"),
        ("x_m,y_m\n0,0\n1,1\n", "header"),
        ("x_m,y_m,z_m,w_m\n0,0,1,0\n0,0,0.9,0\n", "header"),
        ("x_m,y_m,z_m\n0,0,1\n0,zero,0.9\n",
         "line 3: \\['0', 'zero', '0.9'\\] is invalid: allowed are numbers"),
        ("x_m,y_m,z_m\n0,0,1\n0,0\n", "line 3: 2 values, the header has 3"),
        ("x_m,y_m,z_m\n0,0,nan\n0,0,1\n", "line 2.*not finite"),
        ("x_m,y_m,z_m\n", "0 waypoint row"),
        ("x_m,y_m,z_m\n0,0,1\n", "1 waypoint row"),
        ("x_m,x_m,z_m\n0,0,1\n0,0,1\n", "each once"),
        ("x_m,y_m,z_m\n0,0,1\n0,0,0.9\n", "duration"),
        ("t_s,x_m,y_m,z_m\n0,0,0,1\n0,0,0,0.9\n", "t_s"),
        ("t_s,x_m,y_m,z_m\n0.5,0,0,1\n1,0,0,0.9\n", "t_s"),
        ("", "empty"),
    ],
)
def test_waypoint_csv_errors(tmp_path, text, needle):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(ValueError, match=needle) as ei:
        WaypointPath.from_csv(f)
    assert str(ei.value).startswith(f"waypoint file {f}")  # names the file


def test_waypoint_csv_missing_or_a_folder(tmp_path):
    with pytest.raises(ValueError, match=r"waypoint file .*nope\.csv does not exist"):
        WaypointPath.from_csv(tmp_path / "nope.csv")
    with pytest.raises(ValueError, match=r"is a folder"):
        WaypointPath.from_csv(tmp_path)


def test_waypoint_degenerate_points():
    with pytest.raises(ValueError, match="zero length"):
        WaypointPath(np.ones((3, 3)), duration=1.0)
    with pytest.raises(ValueError, match="points"):
        WaypointPath(np.ones((1, 3)), duration=1.0)


def test_csv_scenario_reference(tmp_path, robot):
    _waypoints(tmp_path)
    toml = tmp_path / "wp.toml"
    toml.write_text('name = "wp"\nkind = "csv"\nt_final_s = 3.0\ncontrollers = ["smc"]\n'
                    '[path]\nfile = "wp.csv"\nq_guess_deg = [50.0, 0.0, 40.0, 0.0]\n')
    sc = load_scenario(toml)
    assert isinstance(path_from_scenario(sc), WaypointPath)
    ref = task_reference(sc, robot)
    t = np.linspace(0, 3, 777)
    q, _, _ = ref.evaluate(t)
    assert np.max(np.linalg.norm(robot.tip(q) - ref.path.evaluate(t)[0], axis=1)) < 1e-9


# --------------------------------------------------------------------------- IK


@pytest.mark.parametrize("name", PATHS)
def test_ik_round_trip_between_grid_points(robot, refs, name):
    ref = refs[name]
    T = ref.path.duration
    assert ref.ik_residual_m < 1e-9
    t = np.sort(np.random.default_rng(4).uniform(0, T, 4000))
    t = np.concatenate([t, 0.5 * (ref.t_grid[1:] + ref.t_grid[:-1])[::7], [0.0, T]])
    q, _, _ = ref.evaluate(t)
    err = np.linalg.norm(robot.tip(q) - ref.path.evaluate(t)[0], axis=1)
    assert np.max(err) < 1e-9, np.max(err)
    if PLANAR[name]:
        assert np.all(q[:, 1::2] == 0.0)  # φ1 = φ2 = 0 for the planar paths
    else:
        assert np.max(np.abs(q[:, 1::2])) > 1e-3  # the helix leaves the plane


@pytest.mark.parametrize("name", PATHS)
def test_reference_derivatives_are_consistent(robot, refs, name):
    """q̇_d, q̈_d are the spline's derivatives (vs finite differences of q_d) and map to the
    path's velocity and acceleration: J q̇_d = ṗ_d, J q̈_d + J̇ q̇_d = p̈_d."""
    ref = refs[name]
    T = ref.path.duration
    h = 1e-4
    t = np.random.default_rng(5).uniform(3 * h, T - 3 * h, 500)
    q, qd, qdd = ref.evaluate(t)
    qf = lambda s: ref.evaluate(s)[0]  # noqa: E731
    qdf = lambda s: ref.evaluate(s)[1]  # noqa: E731
    assert np.max(np.abs(d1(qf, t, h) - qd)) < 1e-8 * np.max(np.abs(qd))
    assert np.max(np.abs(d1(qdf, t, h) - qdd)) < 1e-7 * np.max(np.abs(qdd))
    _, v, a = ref.path.evaluate(t)
    J = robot.tip_jacobian(q)
    assert np.max(np.abs(np.einsum("tij,tj->ti", J, qd) - v)) < 1e-7 * np.max(np.abs(v))
    acc = np.einsum("tij,tj->ti", J, qdd) + robot.tip_jacobian_dot_qd(q, qd)
    assert np.max(np.abs(acc - a)) < 1e-6 * np.max(np.abs(a))


@pytest.mark.parametrize("name", PATHS)
def test_reference_is_continuous(refs, name):
    ref = refs[name]
    dt = 1e-4
    t = np.arange(0, ref.path.duration + dt / 2, dt)
    q, qd, _ = ref.evaluate(t)
    jump = np.max(np.abs(np.diff(q, axis=0)), axis=0)
    assert np.all(jump <= np.max(np.abs(qd), axis=0) * dt * 1.001 + 1e-14), jump
    np.testing.assert_allclose(ref.evaluate(ref.t_grid)[0], ref.q_grid, atol=1e-12)


@pytest.mark.parametrize("name", ["circle", "sine"])
def test_planar_scenarios_are_centred_on_the_tip_at_q_guess(robot, name):
    """circle.toml / sine.toml: the path is centred on the tip at q_guess."""
    sc = load_scenario(name)
    np.testing.assert_allclose(robot.tip(sc.path["q_guess"]), sc.path["center"], atol=1e-8)


def test_reference_describes_itself(refs):
    d = refs["circle"].describe()
    assert d["reference"] == "task_space" and d["path"] == "circle"
    assert "planar" in d["ik"] and d["ik_residual_m"] < 1e-9
    assert StepReference(np.zeros(4)).describe()["reference"] == "step"
    with pytest.raises(ValueError, match="target"):
        StepReference(np.zeros(3))


def _first_unreachable(msg: str) -> tuple[float, np.ndarray]:
    m = re.search(r"first unreachable point at t = ([0-9.e+-]+) s, p = \[([^\]]+)\] m", msg)
    assert m, msg
    return float(m.group(1)), np.array([float(x) for x in m.group(2).split(",")])


@pytest.mark.parametrize("planar", [False, True])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_position_ik_converges_for_any_section_count(n, planar):
    """Reachable tips from a perturbed guess: Newton converges to 1e-9 m for one section
    too, where J is 3×2 and JJᵀ is singular (the step then solves JᵀJ), planar or not,
    and the configuration found has that tip."""
    from hrcr.params import paper_consistent

    robot = ContinuumRobot(paper_consistent(n))
    rng = np.random.default_rng(10 + n)
    for _ in range(40):
        qt = np.zeros(2 * n)
        qt[0::2] = rng.uniform(0.2, 2.0, n)
        qt[1::2] = 0.0 if planar else rng.uniform(-np.pi, np.pi, n)
        guess = qt + rng.normal(0, 0.2, qt.shape)
        if planar:
            guess[1::2] = 0.0
        q, err = solve_position_ik(robot, robot.tip(qt), guess, planar=planar)
        assert err < 1e-9
        np.testing.assert_allclose(robot.tip(q), robot.tip(qt), rtol=0, atol=1e-9)
        if planar:
            assert np.all(q[1::2] == 0.0)


def test_joint_trajectory_checks_its_guess(robot):
    sc = load_scenario("circle")
    with pytest.raises(ValueError, match="q_guess"):
        joint_trajectory(robot, path_from_scenario(sc), q_guess=[np.nan, 0.0, 0.5, 0.0])


def test_unreachable_circle_is_reported_at_its_first_point(robot):
    path = CirclePath([2.0, 0.0, 0.0], 0.05, 6.0)
    with pytest.raises(ValueError, match="outside the workspace") as ei:
        joint_trajectory(robot, path, planar=True)
    t, p = _first_unreachable(str(ei.value))
    assert t == 0.0
    np.testing.assert_allclose(p, [2.025, 0.0, 0.0], atol=1e-6)


def test_helix_partly_beyond_reach_names_the_first_unreachable_time(robot):
    """A helix rising 0.5 m from z = 0.65 m leaves the 1 m reach sphere part-way."""
    path = ConicalHelixPath([0.45, 0.0, 0.65], 0.02, 0.05, 0.5, 3.0, 12.0)
    fine = np.linspace(0, 12, 1_200_001)
    far = np.linalg.norm(path.evaluate(fine)[0], axis=1) > robot.lengths.sum()
    assert np.any(far) and not far[0]
    t_exit = fine[np.argmax(far)]
    with pytest.raises(ValueError, match="outside the workspace") as ei:
        joint_trajectory(robot, path, q_guess=np.deg2rad([50, 0, 40, 0]))
    t, p = _first_unreachable(str(ei.value))
    assert t_exit - 1e-5 <= t <= t_exit + 1.0 / 200 + 1e-4, (t, t_exit)  # 200 Hz IK grid
    np.testing.assert_allclose(p, path.evaluate(np.array([t]))[0][0], atol=2e-4)
    assert np.linalg.norm(p) > robot.lengths.sum() - 1e-6


# --------------------------------------------------------------------------- tracking


@pytest.mark.parametrize("name", PATHS)
def test_pid_tracking_error_is_the_linear_transient(tracks, refs, name):
    """The robot starts at rest on the path while q̇_d(0) ≠ 0; with an exact model the joint
    error then obeys ë + K_d ė + K_p e + K_i ∫e = 0 with e(0) = 0, ė(0) = q̇_d(0)."""
    from scipy.linalg import expm

    res = tracks[name]["pid"]
    ed0 = refs[name].evaluate(np.array([0.0]))[1][0]
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-17.0, -16.0, -8.5]])
    X0 = np.stack([np.zeros(4), np.zeros(4), ed0])
    ks = np.arange(0, res.t.size, 50)
    e_lin = np.array([(expm(A * res.t[k]) @ X0)[1] for k in ks])
    assert np.max(np.abs(res.e[ks] - e_lin)) < 1e-9


@pytest.mark.parametrize("name", PATHS)
def test_exact_model_tracking_sub_millimetre_after_1s(tracks, name):
    m = {c: tracks[name][c].tracking_metrics() for c in ("pid", "smc", "flc")}
    # SMC: sub-millimetre everywhere after the first second
    assert m["smc"]["max_error_after_1s_mm"] < 1.0
    # PID: sub-millimetre after 1 s on every path; the maximum after 1 s is the second hump
    # of its linear transient (30 % overshoot loop, see the test above), from the robot
    # starting at rest on a moving path: 0.93 mm (circle), 0.57 mm (sine), 0.32 mm (helix,
    # which starts at its apex, slowly) with the scenarios' data
    assert m["pid"]["rms_error_after_1s_mm"] < 1.0
    assert m["pid"]["max_error_after_1s_mm"] < 1.0
    # both settle on the path: the transient has died out by the end
    assert m["pid"]["final_error_mm"] < 0.01 and m["smc"]["final_error_mm"] < 0.01
    # FLC has no feed-forward of q̈_d: it lags (reported, only required finite)
    assert all(np.isfinite(v) for v in m["flc"].values())
    if name == "sine":  # §7.2: SMC tracks the sinusoid with an error below 0.4 mm
        assert m["smc"]["max_error_mm"] < paper_values.SINE_SMC_MAX_ERROR_MM


def test_tracking_is_exact_when_starting_at_the_path_velocity(robot, refs):
    """With q̇(0) = q̇_d(0) and an exact model PID's error stays at integration round-off."""
    ref = refs["helix"]
    qd0 = ref.evaluate(np.array([0.0]))[1][0]
    res = simulate(robot, make("pid", robot), ref, t_final=3.0, dt=1e-3, qd0=qd0)
    assert res.tracking_metrics()["max_error_mm"] < 1e-6


def test_run_longer_than_the_path_does_not_silently_extrapolate(robot, refs):
    """JointTrajectory splines q_d only over [0, path.duration]: a run longer than the
    path must not track an extrapolated reference that drifts off the path (it would be
    5 mm off at t = 8 s for the 6 s circle) — it is refused (ValueError) or stays on the
    path."""
    ref = refs["circle"]
    try:
        res = simulate(robot, make("smc", robot), ref, t_final=8.0, dt=2e-3)
    except ValueError:
        return
    off = np.linalg.norm(robot.tip(res.q_ref) - res.tip_ref, axis=1)
    assert np.max(off) < 1e-9, f"q_d is {1e3 * np.max(off):.3g} mm off the path after 6 s"
