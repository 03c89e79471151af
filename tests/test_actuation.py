"""Cable routing, lengths, the actuation map and tension allocation (hrcr.actuation)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numba import njit
from scipy.optimize import lsq_linear

import hrcr
from hrcr.actuation import (
    SATURATED,
    SINGULAR,
    allocate,
    allocate_ws,
    cable_torque_ws,
    lengths_speeds_batch,
    make_allocate_workspace,
    tension_metrics,
)
from hrcr.params import RobotParams, load_robot, save_robot

ROUTINGS = ("through", "paper")


def consistent(n: int) -> hrcr.ContinuumRobot:
    """paper_consistent(n) with the default (staggered) hole angles."""
    p = hrcr.params.paper_consistent(n)
    return hrcr.ContinuumRobot(replace(p, sections=tuple(replace(s, hole_angle=None)
                                                          for s in p.sections)))


def _configs(rng, n, make_q):
    """Random configurations plus straight sections and θ near 2π."""
    qs = [make_q(rng, n) for _ in range(3)]
    q = make_q(rng, n)
    q[0::2] = 0.0
    qs.append(q)
    q = make_q(rng, n)
    q[0::2] = 2 * np.pi - 1e-3
    qs.append(q)
    q = make_q(rng, n)
    q[2 * (n // 2)] = 0.0  # one straight section among bent ones
    qs.append(q)
    return qs


# --- routing ---------------------------------------------------------------------------------


def test_default_hole_angles_are_staggered():
    p = hrcr.params.paper_consistent(3)
    p = replace(p, sections=tuple(replace(s, hole_angle=None) for s in p.sections))
    np.testing.assert_allclose(np.degrees(p.hole_angles), [0.0, 40.0, 80.0])
    # every hole of every section at a distinct angle
    robot = hrcr.ContinuumRobot(p)
    beta = np.mod(robot.cable_arrays().beta, 2 * np.pi)
    assert len(np.unique(np.round(beta, 9))) == robot.n_cables == 9
    # the paper preset keeps eq. 18's 0°, ±120° in every section
    assert hrcr.params.paper(3).hole_angles == (0.0, 0.0, 0.0)


def test_hole_angle_in_robot_file(tmp_path):
    p = hrcr.params.paper(2)
    p = replace(p, sections=(replace(p.sections[0], hole_angle=0.3), replace(p.sections[1],
                                                                          hole_angle=None)))
    save_robot(p, tmp_path / "r.toml")
    assert "hole_angle_rad = 0.3" in (tmp_path / "r.toml").read_text()
    back = load_robot(tmp_path / "r.toml")
    assert back == p
    np.testing.assert_allclose(back.hole_angles, [0.3, np.pi / 3])


@pytest.mark.parametrize("bad", [float("nan"), "0", True])
def test_hole_angle_invalid(bad):
    with pytest.raises(ValueError, match=r"Section.hole_angle = .* is invalid"):
        replace(hrcr.params.paper(1).sections[0], hole_angle=bad)


def test_routing_invalid():
    with pytest.raises(ValueError, match=r"routing = 'over' is invalid: allowed are through, "
                                         "paper"):
        hrcr.ContinuumRobot.paper(2).cable_lengths(np.zeros(4), routing="over")


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_cable_lengths_sum_section_terms(n, rng, make_q):
    """through = Σ over sections 1…i of eq. 18's term at the cable's hole angle; paper =
    the section's own term (= section_cable_lengths for the paper preset)."""
    robot = consistent(n)
    beta = robot.cable_arrays().beta
    sec = robot.cable_arrays().sec
    for q in _configs(rng, n, make_q):
        Phi = np.cumsum(q[1::2])
        term = 0.5 - 0.02 * q[0::2][None, :] * np.cos(beta[:, None] - Phi[None, :])  # (C, N)
        mask = np.arange(n)[None, :] <= sec[:, None]
        np.testing.assert_allclose(robot.cable_lengths(q), (term * mask).sum(1), atol=1e-15)
        np.testing.assert_allclose(robot.cable_lengths(q, "paper"),
                                   term[np.arange(beta.size), sec], atol=1e-15)
    paper = hrcr.ContinuumRobot.paper(n)
    q = make_q(rng, n)
    np.testing.assert_allclose(paper.cable_lengths(q, "paper"),
                               paper.section_cable_lengths(q).reshape(-1), rtol=0, atol=2e-16)


def test_through_cable_is_a_geometric_curve(rng, make_q, pcc):
    """A through-routed cable is the curve through its holes (α, β in the untwisted
    material frame of every disk it passes, ERRATA): its polyline length (Richardson
    extrapolated) equals cable_lengths."""
    robot = consistent(3)
    L = robot.lengths
    q = make_q(rng, 3)
    cab = robot.cable_arrays()

    def length(c, n):
        total = 0.0
        for i in range(cab.sec[c] + 1):
            s = np.linspace(0.0, L[i], n + 1)
            X = pcc.points(q, L, [i] * (n + 1), s)
            F = pcc.frames(q, L, [i] * (n + 1), s)
            Phi = q[1 : 2 * i + 2 : 2].sum()
            a = cab.beta[c] - Phi
            hole = X + 0.02 * F @ np.array([np.cos(a), np.sin(a), 0.0])
            total += np.linalg.norm(np.diff(hole, axis=0), axis=1).sum()
        return total

    got = robot.cable_lengths(q)
    for c in (0, 4, 8):
        a, b = length(c, 200), length(c, 400)
        np.testing.assert_allclose(got[c], (4 * b - a) / 3, rtol=0, atol=1e-11)


@pytest.mark.parametrize("routing", ROUTINGS)
def test_cable_torque_is_virtual_work(n_sections, routing, rng, make_q):
    """τ = −∂(Σ f_c l_c)/∂q (fourth-order central differences), also at θ = 0 and near 2π;
    cable_jacobian is ∂l/∂q."""
    robot = consistent(n_sections)
    C = robot.n_cables
    h = 1e-3
    for q in _configs(rng, n_sections, make_q):
        f = rng.uniform(0.0, 10.0, C)

        def energy(x, f=f):
            return robot.cable_lengths(x, routing) @ f

        fd = np.empty(q.size)
        Jfd = np.empty((C, q.size))
        for j in range(q.size):
            e = np.zeros(q.size)
            e[j] = h
            fd[j] = (-energy(q + 2 * e) + 8 * energy(q + e) - 8 * energy(q - e)
                     + energy(q - 2 * e)) / (12 * h)
            Jfd[:, j] = (robot.cable_lengths(q + e, routing)
                         - robot.cable_lengths(q - e, routing)) / (2 * h)
        tau = robot.cable_torque(q, f, routing)
        # rounding of the differences: ~ε·E/h
        np.testing.assert_allclose(tau, -fd, rtol=0, atol=1e-11 + 20 * 2.2e-16 * energy(q) / h)
        np.testing.assert_allclose(robot.cable_jacobian(q, routing), Jfd, rtol=0, atol=1e-7)
        np.testing.assert_allclose(tau, -robot.cable_jacobian(q, routing).T @ f, atol=1e-15)


def test_cable_map_batched_and_heterogeneous(hetero_params, rng, make_q):
    robot = hrcr.ContinuumRobot(hetero_params)
    assert robot.n_cables == 10
    Q = make_q(rng, 3, batch=(2, 4))
    F = rng.uniform(0, 5, (2, 4, 10))
    assert robot.cable_lengths(Q).shape == (2, 4, 10)
    assert robot.cable_jacobian(Q).shape == (2, 4, 10, 6)
    tau = robot.cable_torque(Q, F)
    assert tau.shape == (2, 4, 6)
    J = robot.cable_jacobian(Q)
    np.testing.assert_allclose(tau, -np.einsum("...cn,...c->...n", J, F), atol=1e-15)
    with pytest.raises(ValueError, match=r"f has shape \(3,\): expected \(\.\.\., 10\)"):
        robot.cable_torque(Q[0, 0], np.ones(3))


@pytest.mark.parametrize("coordinates", ["angles", "curvature"])
@pytest.mark.parametrize("routing", ROUTINGS)
def test_lengths_and_speeds_of_saved_rows(coordinates, routing, rng, make_q):
    """The fused kernel behind a result's ``cable_lengths``/``cable_speeds`` equals the
    lengths and the Jacobian times q̇ (and a central difference of the lengths along q̇)."""
    p = replace(hrcr.params.paper_consistent(3), rotational_ke="exact")
    robot = hrcr.ContinuumRobot(p, coordinates=coordinates)
    Q = np.array(_configs(rng, 3, make_q))
    QD = rng.normal(0, 2, Q.shape)
    L, V = lengths_speeds_batch(Q, QD, robot.cable_arrays(routing))
    np.testing.assert_allclose(L, robot.cable_lengths(Q, routing), rtol=0, atol=1e-15)
    J = robot.cable_jacobian(Q, routing)
    np.testing.assert_allclose(V, np.einsum("bcn,bn->bc", J, QD), rtol=0, atol=1e-14)
    h = 1e-6
    fd = (robot.cable_lengths(Q + h * QD, routing) - robot.cable_lengths(Q - h * QD, routing))
    np.testing.assert_allclose(V, fd / (2 * h), rtol=0, atol=1e-8)


def test_equal_increments_in_a_section_are_the_null_space(n_sections, rng, make_q):
    """Adding the same tension to all cables of one section changes no torque."""
    robot = consistent(n_sections)
    q = make_q(rng, n_sections)
    f = rng.uniform(0, 3, robot.n_cables)
    for i in range(n_sections):
        g = f.copy()
        g[3 * i : 3 * i + 3] += 7.0
        np.testing.assert_allclose(robot.cable_torque(q, g), robot.cable_torque(q, f),
                                   atol=1e-14)


# --- allocation ------------------------------------------------------------------------------


def _least_norm_lsq(A, tau, lo, hi):
    """Least-norm bounded solution by lsq_linear on [A; εI] f ≈ [τ; 0] (ε → 0: the
    least-norm exact solution; the error is O(ε²))."""
    eps = 1e-7 * np.linalg.norm(A)
    M = np.vstack([A, eps * np.eye(A.shape[1])])
    b = np.concatenate([tau, np.zeros(A.shape[1])])
    return lsq_linear(M, b, bounds=(lo, hi), method="bvls", tol=1e-15).x


@pytest.mark.parametrize("routing", ROUTINGS)
def test_allocation_exact_and_least_norm(n_sections, routing, rng, make_q):
    robot = consistent(n_sections)
    C = robot.n_cables
    for _ in range(4):
        q = make_q(rng, n_sections, theta=(0.2, 2.5)) * rng.choice([-1, 1])
        f_true = rng.uniform(0.0, 20.0, C)
        tau = robot.cable_torque(q, f_true, routing)
        a = allocate(robot, q, tau, f_min=0.5, routing=routing)
        assert a.status == "exact"
        assert a.residual <= 1e-9 * np.linalg.norm(tau)
        np.testing.assert_allclose(robot.cable_torque(q, a.tensions, routing), tau,
                                   rtol=0, atol=1e-9 * np.linalg.norm(tau))
        assert np.all(a.tensions >= 0.5)
        assert np.linalg.norm(a.tensions) <= np.linalg.norm(np.maximum(f_true, 0.5)) + 1e-12 \
            or np.any(f_true < 0.5)
        A = -robot.cable_jacobian(q, routing).T
        ref = _least_norm_lsq(A, tau, np.full(C, 0.5), np.full(C, np.inf))
        np.testing.assert_allclose(a.tensions, ref, rtol=0, atol=1e-6 * np.abs(ref).max())


def test_allocation_four_cables(hetero_params, rng, make_q):
    """A section with four cables (two-dimensional null space): the dual Newton agrees with
    lsq_linear's least-norm solution, also with active lower bounds."""
    robot = hrcr.ContinuumRobot(hetero_params)
    C = robot.n_cables
    for f_min in (0.0, 2.0, 8.0):
        for _ in range(3):
            q = make_q(rng, 3, theta=(0.3, 2.0))
            tau = robot.cable_torque(q, rng.uniform(0, 15, C))
            a = allocate(robot, q, tau, f_min=f_min)
            assert a.status == "exact"
            assert a.residual <= 1e-9 * np.linalg.norm(tau)
            ref = _least_norm_lsq(-robot.cable_jacobian(q).T, tau, np.full(C, f_min),
                                  np.full(C, np.inf))
            np.testing.assert_allclose(a.tensions, ref, rtol=0, atol=1e-6 * ref.max())


def test_allocation_saturated(rng, make_q):
    robot = consistent(2)
    q = np.array([0.8, 0.4, 1.1, -0.5])
    tau = robot.cable_torque(q, [30.0, 1.0, 1.0, 1.0, 25.0, 1.0])
    a = allocate(robot, q, tau, f_min=1.0, f_max=10.0)
    assert a.status == "saturated" and a.flags & SATURATED
    assert np.all(a.tensions <= 10.0 + 1e-12) and np.all(a.tensions >= 1.0)
    assert a.tensions.max() == pytest.approx(10.0)
    np.testing.assert_allclose(a.tau, robot.cable_torque(q, a.tensions), atol=1e-15)
    assert a.residual == pytest.approx(np.linalg.norm(a.tau - tau))
    assert a.residual > 1e-3 * np.linalg.norm(tau)
    # within the limit: exact
    assert allocate(robot, q, tau, f_min=1.0, f_max=40.0).status == "exact"


def test_allocation_singular_at_straight():
    """At θ_2 = 0 no tension makes a torque on φ_2 alone: reported singular; the rest of τ
    is still produced."""
    robot = consistent(2)
    q = np.array([0.7, 0.2, 0.0, 0.3])
    tau = np.array([0.05, 0.01, 0.03, 0.0])
    a = allocate(robot, q, tau)
    assert a.status == "singular" and a.flags & SINGULAR
    assert a.residual <= 1e-12
    tau2 = tau.copy()
    tau2[3] = 0.02
    b = allocate(robot, q, tau2)
    assert b.status == "singular"
    assert b.residual == pytest.approx(0.02, rel=1e-9)  # the φ2 torque no tension makes
    np.testing.assert_allclose(b.tau[:3], tau2[:3], atol=1e-12)


def test_allocation_batched_and_errors(rng, make_q):
    robot = consistent(3)
    Q = make_q(rng, 3, batch=(5,), theta=(0.2, 2.0))
    F = rng.uniform(1, 9, (5, 9))
    a = allocate(robot, Q, robot.cable_torque(Q, F), f_min=1.0)
    assert a.tensions.shape == (5, 9) and a.residual.shape == (5,)
    assert list(a.status) == ["exact"] * 5
    with pytest.raises(ValueError, match=r"f_min = -1.0 N is invalid"):
        allocate(robot, Q, np.zeros(6), f_min=-1.0)
    with pytest.raises(ValueError, match=r"f_max = 0.5 N is invalid"):
        allocate(robot, Q, np.zeros(6), f_min=1.0, f_max=0.5)
    with pytest.raises(ValueError, match=r"tau has shape \(4,\)"):
        allocate(robot, Q, np.zeros(4))


@njit(cache=True)
def _loop(Q, TAU, cab, lo, hi, F, T):
    """What a compiled closed loop does: one allocation per step, no allocation inside."""
    work = make_allocate_workspace(cab.length.shape[0], cab.beta.shape[0])
    mu = np.empty((cab.length.shape[0], 2))
    tau = np.empty(Q.shape[1])
    flags = 0
    for k in range(Q.shape[0]):
        flags |= allocate_ws(Q[k], TAU[k], cab, lo, hi, 1e-9, F[k], T[k], work)
        cable_torque_ws(Q[k], F[k], cab, tau, mu)
    return flags


def test_kernel_inside_a_compiled_loop(rng, make_q):
    robot = consistent(2)
    cab = robot.cable_arrays()
    Q = make_q(rng, 2, batch=(20,), theta=(0.2, 2.0))
    TAU = robot.cable_torque(Q, rng.uniform(0, 9, (20, 6)))
    F = np.empty((20, 6))
    T = np.empty((20, 4))
    lo, hi = np.full(6, 1.0), np.full(6, np.inf)
    assert _loop(Q, TAU, cab, lo, hi, F, T) == 0
    np.testing.assert_array_equal(F, allocate(robot, Q, TAU, f_min=1.0).tensions)


def test_tension_metrics():
    t = np.linspace(0.0, 2.0, 201)
    f = np.stack([np.full_like(t, 1.0), np.where(t < 1.0, 10.0, 5.0)], axis=1)
    m = tension_metrics(t, f, f_min=1.0, f_max=10.0)
    assert m["peak_N"] == 10.0
    assert m["peak_per_cable_N"] == [1.0, 10.0]
    assert m["rms_per_cable_N"][0] == pytest.approx(1.0)
    assert m["time_at_max_s"] == pytest.approx(1.0)
    assert m["fraction_at_max"] == pytest.approx(0.5)
    assert m["time_at_min_s"] == pytest.approx(2.0)
    assert m["rms_N"] == pytest.approx(math.sqrt(np.mean(f**2)))
    with pytest.raises(ValueError, match="tensions has shape"):
        tension_metrics(t, f[:, 0])


def test_paper_preset_unchanged():
    """The paper's own robot and model do not move: eq. 18 lengths, zero hole angles."""
    p = hrcr.params.paper()
    assert isinstance(p, RobotParams) and all(s.hole_angle == 0.0 for s in p.sections)


def test_paper_preset_allocation_through_coincident_holes(rng, make_q):
    """The paper presets keep every section's holes at 0°, ±120° (eq. 18): through routing
    then threads distal cables at the same angles, and the map is still regular."""
    robot = hrcr.ContinuumRobot.paper(2)
    q = make_q(rng, 2, theta=(0.3, 2.0))
    tau = robot.cable_torque(q, [5.0, 1.0, 2.0, 3.0, 1.0, 4.0])
    a = allocate(robot, q, tau, f_min=1.0)
    assert a.status == "exact" and a.residual <= 1e-12 * np.linalg.norm(tau)


@pytest.mark.parametrize("routing", ROUTINGS)
def test_allocation_always_within_bounds(n_sections, routing, rng, make_q):
    """Whatever τ (reachable or not, straight sections included): f_min ≤ f ≤ f_max, the
    reported τ is the one the tensions make, and the status matches the residual."""
    robot = consistent(n_sections)
    C = robot.n_cables
    for _ in range(20):
        q = make_q(rng, n_sections)
        q[0::2] *= rng.random(n_sections) < 0.8  # some straight sections
        tau = rng.normal(scale=0.3, size=2 * n_sections)
        lo = rng.uniform(0.0, 2.0, C)
        hi = lo + rng.uniform(0.5, 20.0, C)
        a = allocate(robot, q, tau, f_min=lo, f_max=hi, routing=routing)
        assert np.all(a.tensions >= lo) and np.all(a.tensions <= hi * (1 + 1e-14))
        np.testing.assert_allclose(a.tau, robot.cable_torque(q, a.tensions, routing),
                                   rtol=0, atol=1e-13)
        if a.status == "exact":
            assert a.residual <= 1e-9 * np.linalg.norm(tau)
        assert (a.status == "singular") == bool(np.any(q[0::2] == 0.0))


def test_cable_torque_jacobian_closed_form(n_sections, rng, make_q):
    """∂τ_c/∂q at fixed tensions (closed form, used by the statics Hessian) against central
    differences of cable_torque; symmetric, as −∂²(Σ f l)/∂q² must be."""
    from hrcr.actuation import cable_moments_ws, torque_jacobian_from_moments_ws

    robot = consistent(n_sections)
    cab = robot.cable_arrays()
    f = rng.uniform(0, 5, robot.n_cables)
    mu = np.empty((n_sections, 2))
    cable_moments_ws(f, cab, mu)
    for q in _configs(rng, n_sections, make_q):
        D = torque_jacobian_from_moments_ws(q, mu, np.empty((2 * n_sections,) * 2))
        h = 1e-6
        fd = np.stack([(robot.cable_torque(q + h * e, f) - robot.cable_torque(q - h * e, f))
                       / (2 * h) for e in np.eye(2 * n_sections)], axis=1)
        np.testing.assert_allclose(D, fd, rtol=0, atol=1e-8 * (1 + np.abs(D).max()))
        np.testing.assert_array_equal(D, D.T)
