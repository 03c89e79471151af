"""PCC kinematics (eq. 1–13): forward kinematics, backbone, cable lengths, inverse
kinematics, Jacobians and J̇q̇, the straight configuration θ = 0 (issue 2, §3, §6).

Sources of expected values: closed-form circle geometry (hand poses); an independent numpy
implementation of eq. 3–6 in tests/conftest.py (``pcc``); eq. 18 and the geometric length
of an offset curve for the cables; finite differences for the Jacobians; mpmath
high-precision evaluation for sin x/x, (1−cos x)/x and their derivatives; the ERRATA
(shared/paper/ERRATA.md) for the convention and the IK equivalences.
"""

from __future__ import annotations

import mpmath
import numpy as np
import pytest

import hrcr
from hrcr import _kernels as gen
from hrcr import kinematics as kin

TWO_PI = 2.0 * np.pi


def wrap(a):
    """Angle(s) to (−π, π]."""
    a = np.mod(np.asarray(a, dtype=float) + np.pi, TWO_PI) - np.pi
    return np.where(a == -np.pi, np.pi, a)


def angle_diff(a, b):
    """|a − b| modulo 2π, in [0, π]."""
    return np.abs(wrap(np.asarray(a) - np.asarray(b)))


# --- forward kinematics --------------------------------------------------------------------


def test_hand_poses_one_section():
    r = hrcr.ContinuumRobot.paper(1)
    L = 0.5
    R = 2 * L / np.pi  # radius of a quarter circle of length L
    cases = {
        (0.0, 0.0): [0, 0, L],
        (0.0, 1.234): [0, 0, L],
        (np.pi / 2, 0.0): [R, 0, R],
        (np.pi / 2, np.pi / 2): [0, R, R],
        (np.pi / 2, np.pi): [-R, 0, R],
        (np.pi / 2, -np.pi / 2): [0, -R, R],
        (np.pi, 0.0): [2 * L / np.pi, 0, 0],  # half circle: diameter 2r = 2L/π
        (TWO_PI, 0.7): [0, 0, 0],  # full circle closes on the base
        (-np.pi / 2, 0.0): [-R, 0, R],
    }
    for (th, ph), expected in cases.items():
        np.testing.assert_allclose(r.section_tips([th, ph])[0], expected, atol=1e-15)


def test_straight_robot(n_sections, robot):
    L = 0.5
    q = np.zeros(2 * n_sections)
    q[1::2] = np.linspace(-3, 3, n_sections)  # φ is irrelevant when straight
    tips = robot.section_tips(q)
    expected = np.zeros((n_sections, 3))
    expected[:, 2] = L * np.arange(1, n_sections + 1)
    np.testing.assert_allclose(tips, expected, atol=1e-15)
    pts = robot.backbone(q, n=10)
    np.testing.assert_allclose(pts[:, :2], 0.0, atol=1e-15)
    np.testing.assert_allclose(pts[:, 2], np.linspace(0, L * n_sections, 10 * n_sections + 1))


def test_two_sections_twisted_frame():
    """ERRATA: φ2 is measured from the x axis of frame 1, which is twisted by φ1."""
    r = hrcr.ContinuumRobot.paper(2)
    L, th = 0.5, np.pi / 2
    R = L / th
    # Section 1 bends a quarter circle toward +y (φ1 = π/2). Its tip frame is
    # R1 = Rz(π/2)·Ry(π/2), whose x axis is (0, 0, −1) and z axis (0, 1, 0): with φ2 = 0
    # section 2 bends toward −z0 (in the untwisted Webster–Jones frame it would bend
    # toward +x0).
    tips = r.section_tips([th, np.pi / 2, th, 0.0])
    O1 = np.array([0, R, R])
    np.testing.assert_allclose(tips[0], O1, atol=1e-15)
    R1 = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]]) @ np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    np.testing.assert_allclose(R1[:, 0], [0, 0, -1])
    np.testing.assert_allclose(tips[1], O1 + R1 @ [R, 0, R], atol=1e-15)
    np.testing.assert_allclose(tips[1], [0.0, 2 * R, 0.0], atol=1e-15)


def test_tips_match_reference(reference):
    """Section tips of the five reference configurations (reference_values.json)."""
    r = hrcr.ContinuumRobot.paper(2)
    for cfg in reference["configs"]:
        np.testing.assert_allclose(
            r.section_tips(cfg["q"]), cfg["section_tips"], rtol=0, atol=1e-14, err_msg=cfg["name"]
        )


def test_tips_and_backbone_vs_independent_pcc(n_sections, robot, rng, make_q, pcc):
    L = robot.lengths
    for _ in range(5):
        q = make_q(rng, n_sections, theta=(-2 * np.pi, 2 * np.pi))
        np.testing.assert_allclose(robot.section_tips(q), pcc.tips(q, L), rtol=0, atol=4e-15)
        n = 7
        pts = robot.backbone(q, n=n)
        assert pts.shape == (n_sections * n + 1, 3)
        sec = np.concatenate([[0], np.repeat(np.arange(n_sections), n)])
        arc = np.concatenate([[0.0], np.tile(np.arange(1, n + 1) / n, n_sections) * L[0]])
        np.testing.assert_allclose(pts, pcc.points(q, L, sec, arc), rtol=0, atol=4e-15)
        np.testing.assert_array_equal(pts[0], 0.0)
        np.testing.assert_allclose(pts[n::n], robot.section_tips(q), rtol=0, atol=1e-15)


def test_backbone_is_a_circular_arc(n_sections, robot, rng, make_q):
    """Consecutive backbone points of a constant-curvature section of curvature κ = θ/l
    are Δs apart along the arc: chord = 2 sin(κΔs/2)/κ."""
    q = make_q(rng, n_sections, theta=(0.1, 3.0))
    n = 20
    pts = robot.backbone(q, n=n)
    chords = np.linalg.norm(np.diff(pts, axis=0), axis=1).reshape(n_sections, n)
    L = robot.lengths
    kappa = q[0::2] / L
    ds = L / n
    expected = 2 * np.sin(kappa * ds / 2) / kappa
    np.testing.assert_allclose(chords, np.repeat(expected[:, None], n, axis=1), rtol=1e-13)


def test_disk_poses(rng, make_q, pcc):
    r = hrcr.ContinuumRobot.paper(2)
    q = make_q(rng, 2)
    x, R = r.disk_poses(q)
    sec = np.repeat([0, 1], 5)
    arc = np.tile([0.1, 0.2, 0.3, 0.4, 0.5], 2)
    np.testing.assert_allclose(x, pcc.points(q, r.lengths, sec, arc), atol=4e-15)
    np.testing.assert_allclose(R, pcc.frames(q, r.lengths, sec, arc), atol=4e-15)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-14)
    np.testing.assert_allclose(x[[4, 9]], r.section_tips(q), atol=1e-15)  # 5th disk at tip


def test_batched_kinematics(n_sections, robot, rng, make_q):
    Q = make_q(rng, n_sections, batch=(2, 3))
    QD = rng.normal(size=Q.shape)
    nq = 2 * n_sections
    assert robot.section_tips(Q).shape == (2, 3, n_sections, 3)
    assert robot.backbone(Q, n=4).shape == (2, 3, 4 * n_sections + 1, 3)
    assert robot.section_cable_lengths(Q).shape == (2, 3, n_sections, 3)
    assert robot.jacobian(Q).shape == (2, 3, 3 * n_sections, nq)
    assert robot.tip_jacobian(Q).shape == (2, 3, 3, nq)
    assert robot.jacobian_dot_qd(Q, QD).shape == (2, 3, 3 * n_sections)
    assert robot.tip_jacobian_dot_qd(Q, QD).shape == (2, 3, 3)
    assert robot.inverse_kinematics(robot.section_tips(Q)).shape == (2, 3, nq)
    for idx in np.ndindex(2, 3):
        np.testing.assert_array_equal(robot.section_tips(Q)[idx], robot.section_tips(Q[idx]))
        np.testing.assert_array_equal(robot.jacobian(Q)[idx], robot.jacobian(Q[idx]))
        np.testing.assert_array_equal(
            robot.jacobian_dot_qd(Q, QD)[idx], robot.jacobian_dot_qd(Q[idx], QD[idx])
        )


# --- cable lengths (eq. 18) ----------------------------------------------------------------


def test_cable_lengths_eq18(n_sections, robot, rng, make_q):
    alpha = 0.02
    offsets = np.radians([0.0, 120.0, -120.0])
    for _ in range(3):
        q = make_q(rng, n_sections)
        Phi = np.cumsum(q[1::2])
        expected = 0.5 - alpha * q[0::2, None] * np.cos(offsets[None, :] - Phi[:, None])
        np.testing.assert_allclose(robot.section_cable_lengths(q), expected, rtol=0, atol=4e-16)
        # three cables 120° apart: their mean length is the backbone length
        np.testing.assert_allclose(robot.section_cable_lengths(q).sum(axis=-1), 1.5, rtol=1e-15)


def test_cable_lengths_match_reference(reference):
    r = hrcr.ContinuumRobot.paper(2)
    for cfg in reference["configs"]:
        np.testing.assert_allclose(r.section_cable_lengths(cfg["q"]), cfg["cable_lengths"],
                                   rtol=1e-14, atol=0, err_msg=cfg["name"])


def test_cable_lengths_are_geometric_offset_curves(rng, make_q, pcc):
    """Eq. 18 with Σφ is the true length of a cable threaded through holes fixed (at
    α, offset_j) in the untwisted material frame of the disks. The material frame at s is
    the backbone frame R_{i−1}Rz(φ_i)Ry(θ_i s/l) times Rz(−Φ_i), Φ_i = Σ_{k≤i} φ_k (the
    frame i−1 of the convention is twisted by Φ_{i−1}). The curve's length comes from
    polylines of 200 and 400 segments with Richardson extrapolation (error ~1e-13 m)."""
    r = hrcr.ContinuumRobot.paper(3)
    L = r.lengths
    alpha = 0.02
    q = make_q(rng, 3, theta=(-2.5, 2.5))

    def length(i, off, n):
        s = np.linspace(0.0, L[i], n + 1)
        X = pcc.points(q, L, [i] * (n + 1), s)
        F = pcc.frames(q, L, [i] * (n + 1), s)
        Phi = q[1 : 2 * i + 2 : 2].sum()
        c, sn = np.cos(-Phi), np.sin(-Phi)
        mat = F @ np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1]])
        hole = X + alpha * mat @ np.array([np.cos(off), np.sin(off), 0.0])
        return np.linalg.norm(np.diff(hole, axis=0), axis=1).sum()

    got = r.section_cable_lengths(q)
    for i in range(3):
        for j, off in enumerate(np.radians([0.0, 120.0, -120.0])):
            a, b = length(i, off, 200), length(i, off, 400)
            np.testing.assert_allclose(got[i, j], (4 * b - a) / 3, rtol=0, atol=1e-11)


# --- inverse kinematics (eq. 7–9) ----------------------------------------------------------


def test_ik_round_trip(n_sections, robot, rng, make_q):
    """θ ∈ [0.05, π], φ ∈ (−π, π]: IK returns the same angles (θ in (0, π] has a unique
    representative with θ ∈ [0, 2π), φ ∈ (−π, π]), positions to 1e-12 m."""
    Q = make_q(rng, n_sections, theta=(0.05, np.pi), batch=(200,))
    Q[0, 0::2] = np.pi  # the boundary of the interval
    Q[1, 0::2] = 0.05
    tips = robot.section_tips(Q)
    q_ik = robot.inverse_kinematics(tips)
    assert np.all(q_ik[..., 0::2] >= 0) and np.all(q_ik[..., 0::2] < TWO_PI)
    assert np.all(q_ik[..., 1::2] > -np.pi) and np.all(q_ik[..., 1::2] <= np.pi)
    assert np.max(np.abs(robot.section_tips(q_ik) - tips)) < 1e-12
    assert np.max(np.abs(q_ik[..., 0::2] - Q[..., 0::2])) < 1e-9
    assert np.max(angle_diff(q_ik[..., 1::2], Q[..., 1::2])) < 1e-9


def test_ik_third_case_of_eq9(n_sections, robot, rng, make_q):
    """θ ∈ (π, 2π): the tip is below the base plane (O_z < 0), eq. 9's third case."""
    Q = make_q(rng, n_sections, theta=(np.pi + 0.05, TWO_PI - 0.05), batch=(50,))
    q_ik = robot.inverse_kinematics(robot.section_tips(Q))
    assert np.max(np.abs(q_ik[..., 0::2] - Q[..., 0::2])) < 1e-9
    assert np.max(angle_diff(q_ik[..., 1::2], Q[..., 1::2])) < 1e-9


def _erratum_equivalent(q):
    """Map q with negative θ to the ERRATA-equivalent one with θ ≥ 0:
    (…, −θ_i, φ_i, θ_{i+1}, φ_{i+1}, …) ≡ (…, θ_i, φ_i + π, θ_{i+1}, φ_{i+1} − π, …)."""
    q = np.array(q, dtype=float)
    N = q.size // 2
    for i in range(N):
        if q[2 * i] < 0:
            q[2 * i] = -q[2 * i]
            q[2 * i + 1] += np.pi
            if i + 1 < N:
                q[2 * i + 3] -= np.pi
    return q


def test_ik_negative_theta_equivalence(n_sections, robot, rng, make_q):
    for _ in range(40):
        q = make_q(rng, n_sections, theta=(0.05, np.pi))
        signs = rng.choice([-1.0, 1.0], size=n_sections)
        q[0::2] *= signs
        tips = robot.section_tips(q)
        expected = _erratum_equivalent(q)
        # the equivalence holds for positions (ERRATA) ...
        np.testing.assert_allclose(robot.section_tips(expected), tips, atol=1e-14)
        # ... and IK returns the equivalent representative
        q_ik = robot.inverse_kinematics(tips)
        assert np.max(np.abs(q_ik[0::2] - expected[0::2])) < 1e-9
        assert np.max(angle_diff(q_ik[1::2], expected[1::2])) < 1e-9


def test_ik_erratum_example_two_sections():
    r = hrcr.ContinuumRobot.paper(2)
    t1, p1, t2, p2 = 0.7, 0.4, 1.1, -0.9
    for q, eq in [
        ([-t1, p1, t2, p2], [t1, p1 + np.pi, t2, p2 - np.pi]),
        ([t1, p1, -t2, p2], [t1, p1, t2, p2 + np.pi]),
    ]:
        np.testing.assert_allclose(r.section_tips(q), r.section_tips(eq), atol=1e-15)
        got = r.inverse_kinematics(r.section_tips(q))
        np.testing.assert_allclose(got[0::2], np.array(eq)[0::2], atol=1e-9)
        assert np.max(angle_diff(got[1::2], np.array(eq)[1::2])) < 1e-9


def test_ik_straight(n_sections, robot):
    """θ = 0: φ is undefined, only the positions matter (ERRATA)."""
    q = np.zeros(2 * n_sections)
    q_ik = robot.inverse_kinematics(robot.section_tips(q))
    assert np.all(np.isfinite(q_ik))
    np.testing.assert_allclose(q_ik[0::2], 0.0, atol=1e-12)
    np.testing.assert_allclose(robot.section_tips(q_ik), robot.section_tips(q), atol=1e-15)


def test_ik_unreachable_raises(n_sections, robot, rng, make_q):
    tips = robot.section_tips(make_q(rng, n_sections))
    far = tips.copy()
    far[-1] = far[-2] + [0.0, 0.0, 2.0] if n_sections > 1 else [0.0, 0.0, 2.0]
    with pytest.raises(ValueError, match=r"not reachable.*length 0\.5 m"):
        robot.inverse_kinematics(far)
    with pytest.raises(ValueError, match=r"not reachable"):
        robot.inverse_kinematics(np.full((n_sections, 3), 2.0 / np.sqrt(3)))
    # a point inside the ball but off every arc of length 0.5 m (too close to the base)
    near = tips.copy()
    near[0] = [0.0, 0.0, 0.1]
    with pytest.raises(ValueError, match=r"tips\[\d+\] = .*not reachable"):
        robot.inverse_kinematics(near)


def test_ik_bad_shapes(robot, n_sections):
    with pytest.raises(ValueError, match="expected"):
        robot.inverse_kinematics(np.zeros((n_sections + 1, 3)))
    with pytest.raises(ValueError, match="expected"):
        robot.inverse_kinematics(np.zeros((n_sections, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        kin.inverse_kinematics(np.full((n_sections, 3), np.nan))


# --- Jacobians and J̇q̇ (eq. 11, 13) ---------------------------------------------------------


def test_jacobians_vs_finite_differences(n_sections, robot, rng, make_q, fd):
    for theta in ((-2.5, 2.5), (0.0, 0.0)):
        q = make_q(rng, n_sections, theta=theta)
        J = robot.jacobian(q)
        assert J.shape == (3 * n_sections, 2 * n_sections)
        J_fd = fd.gradient(lambda x: robot.section_tips(x).reshape(-1), q, 1e-3)
        np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-11)
        Jt = robot.tip_jacobian(q)
        assert Jt.shape == (3, 2 * n_sections)
        np.testing.assert_array_equal(Jt, J[-3:])
        # block structure: section i's tip does not depend on later sections
        for i in range(n_sections):
            np.testing.assert_array_equal(J[3 * i : 3 * i + 3, 2 * i + 2 :], 0.0)


def test_jacobian_straight_analytic(n_sections, robot):
    """At θ = 0 the tip of a straight chain moves like a lever: ∂O_k/∂θ_i = (l/2)·(bending
    direction) + (distance along the chain)·…; for one section ∂O/∂θ = (l/2)(cosφ, sinφ, 0)
    and ∂O/∂φ = 0."""
    r = hrcr.ContinuumRobot.paper(1)
    for ph in (0.0, 0.8, -2.0):
        J = r.jacobian([0.0, ph])
        np.testing.assert_allclose(J[:, 0], [0.25 * np.cos(ph), 0.25 * np.sin(ph), 0.0],
                                   atol=1e-16)
        np.testing.assert_allclose(J[:, 1], 0.0, atol=1e-16)
    # all sections straight, φ = 0: ∂O_N/∂θ_i along x with lever l/2 + (N − 1 − i)·l
    q = np.zeros(2 * n_sections)
    Jt = robot.tip_jacobian(q)
    lever = 0.25 + 0.5 * (n_sections - 1 - np.arange(n_sections))
    np.testing.assert_allclose(Jt[0, 0::2], lever, atol=1e-15)
    np.testing.assert_allclose(Jt[1:, 0::2], 0.0, atol=1e-15)
    np.testing.assert_allclose(Jt[:, 1::2], 0.0, atol=1e-15)


def test_jacobian_dot_qd_vs_finite_differences(n_sections, robot, rng, make_q, fd):
    for theta in ((-2.5, 2.5), (0.0, 0.0)):
        q = make_q(rng, n_sections, theta=theta)
        qd = rng.normal(size=q.size)
        a = robot.jacobian_dot_qd(q, qd)
        # J̇q̇ = d/dt [J(q + t q̇)] q̇
        a_fd = fd.first(lambda x, qd=qd: robot.jacobian(x) @ qd, q, qd, 1e-3)
        scale = np.linalg.norm(a_fd) + 1.0
        np.testing.assert_allclose(a, a_fd, rtol=0, atol=1e-9 * scale)
        # second order: d²/dt² O(q + t q̇) = J̇q̇ (q̈ = 0 along the line), eq. 13
        a_fd2 = fd.second(lambda x: robot.section_tips(x).reshape(-1), q, qd, 1e-3)
        np.testing.assert_allclose(a, a_fd2, rtol=0, atol=1e-8 * scale)
        at = robot.tip_jacobian_dot_qd(q, qd)
        np.testing.assert_allclose(at, a[-3:], rtol=0, atol=1e-15 * scale)


def test_jacobian_dot_is_linear_in_qd_squared(n_sections, robot, rng, make_q):
    """J̇q̇ is a quadratic form in q̇: scaling q̇ by c scales it by c²."""
    q = make_q(rng, n_sections)
    qd = rng.normal(size=q.size)
    np.testing.assert_allclose(robot.jacobian_dot_qd(q, 3.0 * qd),
                               9.0 * robot.jacobian_dot_qd(q, qd), rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(robot.jacobian_dot_qd(q, 0 * qd), 0.0)


def test_damped_pinv_solve(rng):
    r = hrcr.ContinuumRobot.paper(3)
    q = rng.uniform(0.3, 2.0, 6)
    J = r.tip_jacobian(q)
    v = rng.normal(size=3)
    x0 = kin.damped_pinv_solve(J, v, damping=0.0)
    np.testing.assert_allclose(x0, np.linalg.pinv(J) @ v, rtol=1e-10)
    np.testing.assert_allclose(J @ x0, v, rtol=1e-10)
    lam = 0.05
    x = kin.damped_pinv_solve(J, v, damping=lam)
    np.testing.assert_allclose(x, np.linalg.solve(J.T @ J + lam**2 * np.eye(6), J.T @ v),
                               rtol=1e-10)
    Jb = r.jacobian(np.stack([q, q + 0.1]))
    vb = rng.normal(size=(2, 9))
    xb = kin.damped_pinv_solve(Jb, vb, damping=lam)
    assert xb.shape == (2, 6)
    np.testing.assert_allclose(xb[1], kin.damped_pinv_solve(Jb[1], vb[1], damping=lam))
    for bad in (-1.0, np.nan):
        with pytest.raises(ValueError, match=r"damping.*allowed range is \[0, inf\)"):
            kin.damped_pinv_solve(J, v, damping=bad)


# --- θ = 0 and the series/closed-form switch -----------------------------------------------


def _mixed_straight(n, rng):
    """q = 0 and configurations where some sections are exactly straight."""
    out = [np.zeros(2 * n)]
    q = rng.uniform(-2, 2, 2 * n)
    q[0::4] = 0.0
    out.append(q)
    q = rng.uniform(-2, 2, 2 * n)
    q[2::4] = 0.0
    q[0] = 0.0
    out.append(q)
    return out


def test_straight_kinematics_finite(n_sections, robot, rng):
    for q in _mixed_straight(n_sections, rng):
        qd = rng.normal(size=q.size)
        for val in (
            robot.section_tips(q),
            robot.backbone(q, n=5),
            robot.jacobian(q),
            robot.tip_jacobian(q),
            robot.jacobian_dot_qd(q, qd),
            robot.tip_jacobian_dot_qd(q, qd),
            robot.cable_lengths(q),
            robot.disk_poses(q)[0],
            robot.disk_poses(q)[1],
        ):
            assert np.all(np.isfinite(val))


def test_straight_continuity(n_sections, robot, rng):
    """Values at θ = 1e-9 agree with θ = 0 (all differences are O(θ))."""
    for q in _mixed_straight(n_sections, rng):
        qd = rng.normal(size=q.size)
        q_eps = q.copy()
        q_eps[0::2] = np.where(q[0::2] == 0.0, 1e-9, q[0::2])
        for f in (
            robot.section_tips,
            robot.jacobian,
            lambda x, qd=qd: robot.jacobian_dot_qd(x, qd),
            robot.cable_lengths,
        ):
            a, b = f(q_eps), f(q)
            assert np.linalg.norm(a - b) <= 1e-8 * (np.linalg.norm(b) + 1.0)


def test_series_switch_continuity(n_sections, robot, rng):
    """Across x = s·θ/l = SERIES_RADIUS (the tip of every section at θ = 0.5) the
    kinematics is continuous: no jump beyond the O(δ) change of a δ = 1e-12 step."""
    x0 = gen.SERIES_RADIUS
    q = rng.uniform(-2, 2, 2 * n_sections)
    qd = rng.normal(size=q.size)
    for sign in (1.0, -1.0):
        lo, hi = q.copy(), q.copy()
        lo[0::2] = sign * (x0 - 1e-12)
        hi[0::2] = sign * (x0 + 1e-12)
        for f in (robot.section_tips, robot.jacobian, lambda x: robot.jacobian_dot_qd(x, qd)):
            a, b = f(lo), f(hi)
            assert np.linalg.norm(a - b) <= 1e-10 * (np.linalg.norm(b) + 1.0)


def _mp_reference(name: str, x: float) -> float:
    """f_k = d^k/dx^k (1−cos x)/x, g_k = d^k/dx^k sin x/x, evaluated with mpmath at 60
    digits (numerical differentiation at high precision, independent of any closed form)."""
    base = {"f": lambda t: (1 - mpmath.cos(t)) / t, "g": lambda t: mpmath.sin(t) / t}[name[0]]
    order = int(name[1])
    if x == 0.0:
        return {"f0": 0.0, "f1": 0.5, "f2": 0.0, "g0": 1.0, "g1": 0.0, "g2": -1 / 3}[name]
    with mpmath.workdps(60):
        return float(mpmath.diff(base, mpmath.mpf(x), order))


_X_GRID = np.concatenate(
    [
        [0.0, 1e-300, 1e-12, 1e-9, 1e-6, 1e-3],
        np.linspace(0.01, 3.1, 40),
        gen.SERIES_RADIUS + np.array([-1e-6, -1e-9, -1e-12, 0.0, 1e-12, 1e-9, 1e-6]),
    ]
)
_X_GRID = np.concatenate([_X_GRID, -_X_GRID[1:]])


@pytest.mark.parametrize("name", ["f0", "f1", "f2", "g0", "g1", "g2"])
def test_series_and_closed_forms_vs_mpmath(name):
    """f0..g2 of the generated kernels against 60-digit mpmath on |x| ≤ 3.1.

    Inside the series disk (|x| < SERIES_RADIUS) the Taylor polynomials are accurate to
    1e-16 relative. Above it, the closed forms of the second derivatives
    (x²cos x − 2x sin x − 2cos x + 2)/x³ and (2 sin x − 2x cos x − x² sin x)/x³ lose about
    two digits to cancellation right at the switch (measured 2.1e-14 relative for f2 at
    x = 0.5 + 1e-12, i.e. 2.5e-15 absolute); the bound is absolute, 4e-15, since the
    values are O(0.1–1) and some cross zero on the grid."""
    fn = getattr(gen, name)
    for x in _X_GRID:
        ref = _mp_reference(name, float(x))
        got = fn(float(x))
        assert np.isfinite(got)
        if abs(x) < gen.SERIES_RADIUS:
            assert abs(got - ref) <= 2e-16 * abs(ref) + 1e-17, (name, x, got, ref)
        else:
            assert abs(got - ref) <= 4e-15, (name, x, got, ref)


@pytest.mark.parametrize("name", ["f0", "f1", "f2", "g0", "g1", "g2"])
def test_series_switch_is_continuous(name):
    fn = getattr(gen, name)
    x0 = gen.SERIES_RADIUS
    for s in (1.0, -1.0):
        below, at, above = fn(s * (x0 - 1e-15)), fn(s * x0), fn(s * (x0 + 1e-15))
        assert abs(below - at) < 5e-15 and abs(above - at) < 5e-15


# --- bad inputs ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "shape_fn", [lambda n: (2 * n + 1,), lambda n: (2 * n - 1,), lambda n: (), lambda n: (2 * n, 1)]
)
def test_bad_q_shape(robot, n_sections, shape_fn):
    q = np.zeros(shape_fn(n_sections))
    for f in (robot.section_tips, robot.jacobian, robot.tip_jacobian, robot.cable_lengths,
              robot.backbone):
        with pytest.raises(ValueError, match=r"q has shape .*expected \(\.\.\., "):
            f(q)


def test_non_finite_q(robot, n_sections):
    q = np.zeros(2 * n_sections)
    q[-1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        robot.section_tips(q)
    q[-1] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        robot.jacobian(q)


def test_backbone_bad_n(robot, n_sections):
    for n in (0, -3, 2.5):
        with pytest.raises(ValueError, match=r"n = .*allowed range is integers >= 1"):
            robot.backbone(np.zeros(2 * n_sections), n=n)


def test_points_at_arc_length_match_the_backbone_and_tips():
    """robot.points(q, i, s) at s = l_i is the section tip; at s = k·l/n the backbone."""
    r = hrcr.ContinuumRobot.paper(3)
    q = np.array([0.7, 0.3, 1.1, -0.4, 0.2, 2.0])
    tips = r.points(q, [0, 1, 2], r.lengths)
    np.testing.assert_allclose(tips, r.section_tips(q), atol=1e-15)
    bb = r.backbone(q, 10)
    np.testing.assert_allclose(r.points(q, 1, 0.5 * 3 / 10), bb[10 + 3][None], atol=1e-15)
    with pytest.raises(ValueError, match="section"):
        r.points(q, 3, 0.1)
    with pytest.raises(ValueError, match="allowed range is \\[0, l_i\\]"):
        r.points(q, 0, 0.6)
