"""Euler–Lagrange dynamics M(q)q̈ + V(q,q̇)q̇ + G(q) = τ (eq. 14–27): tests that know physics.

Source of the regression values: tests/data/reference_values.json, a verbatim copy of
shared/paper/reference-values.json of the hrcr project — M, h, G (and its gravity and
elastic parts), tips, cable lengths, energies and q̈(τ = 0) of the two-section Table 3
robot at five configurations, from an independent numerical implementation of the paper's
model with the ERRATA choices (composed 4×4 transforms, complex-step Jacobians, 16-node
Gauss–Legendre, finite-difference G and h: ~1e-11 absolute noise in G and h).

Every other expected value is computed here from physics: finite differences of M and of
the potential energy, kinetic energy integrated from finite-difference point velocities of
an independent PCC implementation (tests/conftest.py), energy conservation along unforced
motion, the power balance, the ERRATA equivalences (shared/paper/ERRATA.md).
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hrcr
from hrcr import _kernels as kern
from hrcr.dynamics import _generated as gen
from hrcr.params import paper

REF_RTOL = 1e-8  # issue 2 §6: match to 1e-8 relative


# --- reference values ----------------------------------------------------------------------

def _quantities(robot_minus, robot_plus):
    r, rp = robot_minus, robot_plus
    return {
        "mass_matrix": lambda q, qd: r.mass_matrix(q),
        "coriolis": lambda q, qd: r.coriolis(q, qd),
        "gravity": lambda q, qd: r.gravity(q),
        "gravity_part": lambda q, qd: r.gravity(q) - r.elastic(q),
        "elastic_part": lambda q, qd: r.elastic(q),
        "gravity_part_if_gravity_along_plus_x0": lambda q, qd: rp.gravity(q) - rp.elastic(q),
        "section_tips": lambda q, qd: r.section_tips(q),
        "cable_lengths": lambda q, qd: r.section_cable_lengths(q),
        "kinetic_energy": lambda q, qd: r.kinetic_energy(q, qd),
        "potential_energy": lambda q, qd: r.potential_energy(q),
        "forward_dynamics_tau0": lambda q, qd: r.forward_dynamics(q, qd, np.zeros(4)),
    }


QUANTITIES = list(_quantities(None, None))
CONFIGS = ["bent_in_plane", "spatial_1", "spatial_2", "theta2_zero", "straight"]


@pytest.mark.parametrize("quantity", QUANTITIES)
@pytest.mark.parametrize("config", CONFIGS)
def test_reference_values(reference, config, quantity, close):
    """Paper robot, N = 2, against reference_values.json to 1e-8 relative (norm-wise).

    The absolute floor, 1e-10 × the largest norm of that quantity over the five configs,
    covers entries that are finite-difference noise in the reference (~1e-14, e.g. h at
    the straight configuration, where ours is exactly 0)."""
    cfg = next(c for c in reference["configs"] if c["name"] == config)
    r = hrcr.ContinuumRobot(paper())
    # "gravity along +x0" (the paper's text) is the mirror image of eq. 22 as printed
    rp = hrcr.ContinuumRobot(replace(paper(), gravity=(9.81, 0.0, 0.0)))
    q, qd = np.array(cfg["q"]), np.array(cfg["qd"])
    got = _quantities(r, rp)[quantity](q, qd)
    scale = max(np.linalg.norm(c[quantity]) for c in reference["configs"])
    close(got, cfg[quantity], rtol=REF_RTOL, atol=1e-10 * scale, what=f"{config}/{quantity}")


def test_reference_inverse_dynamics(reference):
    """τ = M q̈ + h + G with the reference q̈(τ = 0) gives τ ≈ 0."""
    r = hrcr.ContinuumRobot.paper()
    for cfg in reference["configs"]:
        tau = r.inverse_dynamics(cfg["q"], cfg["qd"], cfg["forward_dynamics_tau0"])
        assert np.linalg.norm(tau) < 1e-9 * np.linalg.norm(cfg["gravity"]), cfg["name"]


def test_reference_parameters_are_the_paper_preset(reference):
    ref = reference["params"]
    p = paper()
    assert p.sections[0].backbone.area == ref["A_P"]
    assert p.gravity[0] == -ref["g"] * ref["gpe_sign"]


# --- structure of M and C ------------------------------------------------------------------


def _configs(n, rng, make_q, k=4):
    qs = [make_q(rng, n) for _ in range(k)]
    qs.append(np.zeros(2 * n))  # θ = 0 exactly
    q = make_q(rng, n)
    q[0::2] = 0.0  # θ = 0 with arbitrary φ
    qs.append(q)
    return qs


def test_mass_matrix_symmetric_positive_definite(n_sections, robot, rng, make_q):
    for q in _configs(n_sections, rng, make_q):
        M = robot.mass_matrix(q)
        assert M.shape == (2 * n_sections, 2 * n_sections)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-15 * np.abs(M).max())
        eig = np.linalg.eigvalsh(M)
        assert eig.min() > 0, (q, eig)
        np.linalg.cholesky(M)


def test_mass_matrix_straight_lower_bound(n_sections, robot):
    """At θ = 0 the φ directions carry only the printed rotational constants of eq. 14/20
    (no point moves when a straight section spins): M_φφ = ρI·l + n_d·I_D > 0."""
    M = robot.mass_matrix(np.zeros(2 * n_sections))
    sec = paper().sections[0]
    rho_i = sec.backbone.density * sec.backbone.second_moment + 3 * (
        sec.cable.density * sec.cable.second_moment
    )
    expected = rho_i * sec.length + 5 * sec.disk_inertia
    np.testing.assert_allclose(np.diag(M)[1::2], expected, rtol=1e-12)
    np.testing.assert_allclose(M[1::2, 1::2], np.diag(np.diag(M)[1::2]), atol=1e-20)


def _mdot(robot, q, qd, fd):
    return fd.first(robot.mass_matrix, q, qd, 1e-3)


def test_mdot_minus_2c_skew(n_sections, robot, rng, make_q, fd):
    for q in _configs(n_sections, rng, make_q):
        qd = rng.normal(size=q.size)
        Md = _mdot(robot, q, qd, fd)
        C = robot.coriolis_matrix(q, qd)
        S = Md - 2 * C
        # Ṁ and C vanish at q = 0: the floor is the finite-difference rounding of Ṁ,
        # ~eps·|M|/h with h = 1e-3
        tol = 1e-9 * (np.linalg.norm(Md) + np.linalg.norm(C)) + 1e-11 * np.linalg.norm(
            robot.mass_matrix(q)) * np.abs(qd).max()
        assert np.linalg.norm(S + S.T) <= tol, (np.linalg.norm(S + S.T), tol)
        # Ṁ = C + Cᵀ for the Christoffel form
        np.testing.assert_allclose(C + C.T, Md, rtol=0, atol=tol)


def test_coriolis_is_christoffel_form(n_sections, robot, rng, make_q, fd):
    """C_ij = Σ_k ½(∂_k M_ij + ∂_j M_ik − ∂_i M_jk) q̇_k, ∂M by finite differences."""
    for q in _configs(n_sections, rng, make_q, k=2):
        qd = rng.normal(size=q.size)
        dM = fd.gradient(robot.mass_matrix, q, 1e-3)  # (n, n, n): [i, j, k] = ∂_k M_ij
        Gam = 0.5 * (dM + np.transpose(dM, (0, 2, 1)) - np.transpose(dM, (2, 0, 1)))
        C_ref = Gam @ qd
        C = robot.coriolis_matrix(q, qd)
        np.testing.assert_allclose(C, C_ref, rtol=0, atol=1e-9 * (np.linalg.norm(C_ref) + 1e-3))


def test_coriolis_vector(n_sections, robot, rng, make_q, fd):
    for q in _configs(n_sections, rng, make_q):
        qd = rng.normal(size=q.size)
        h = robot.coriolis(q, qd)
        C = robot.coriolis_matrix(q, qd)
        floor = 1e-16 * np.abs(robot.mass_matrix(q)).max() * np.abs(qd).max() ** 2
        np.testing.assert_allclose(h, C @ qd, rtol=1e-13, atol=floor)
        # Lagrange: h = Ṁq̇ − ∂(½q̇ᵀMq̇)/∂q, both by finite differences
        ke_grad = fd.gradient(lambda x, qd=qd: robot.kinetic_energy(x, qd), q, 1e-3)
        h_ref = _mdot(robot, q, qd, fd) @ qd - ke_grad
        np.testing.assert_allclose(h, h_ref, rtol=0, atol=1e-9 * (np.linalg.norm(h_ref) + 1e-3))
        # quadratic in q̇
        np.testing.assert_allclose(robot.coriolis(q, -2 * qd), 4 * h, rtol=1e-12, atol=4 * floor)


def test_gravity_is_gradient_of_potential(n_sections, robot, rng, make_q, fd):
    """G = ∂PE/∂q by 4th-order central differences, h = 1e-3 (error ~h⁴·|PE⁽⁵⁾| and
    eps·|PE|/h, both ≲1e-11 relative)."""
    for q in _configs(n_sections, rng, make_q):
        G = robot.gravity(q)
        G_fd = fd.gradient(robot.potential_energy, q, 1e-3)
        np.testing.assert_allclose(G, G_fd, rtol=0, atol=1e-9 * np.linalg.norm(G_fd) + 1e-12)


def test_gravity_torque_straight_analytic():
    """One straight section, gravity along −x (eq. 22 as printed): ∂x/∂θ = s²/(2l) at
    θ = 0, so G_θ = g·(ρ_P A_P·l²/6 + m_D Σ_k s_k²/(2l)); G_φ = 0."""
    r = hrcr.ContinuumRobot.paper(1)
    lam = 5000 * 28.26e-4
    s = np.arange(1, 6) * 0.1
    expected = 9.81 * (lam * 0.5**2 / 6 + 0.01 * np.sum(s**2) / (2 * 0.5))
    np.testing.assert_allclose(r.gravity([0.0, 0.0]), [expected, 0.0], rtol=1e-13, atol=1e-15)
    # bending toward −x (φ = π) lowers the robot: the torque changes sign
    np.testing.assert_allclose(r.gravity([0.0, np.pi]), [-expected, 0.0], rtol=1e-13,
                               atol=1e-14)


def test_elastic_part(n_sections, robot, rng, make_q):
    """Eq. 24 (second line): EPE = Σ (E_P I_P + 3 E_S I_S)/(2 l)·θ²; no gravity → G = kθ."""
    q = make_q(rng, n_sections)
    k = (65e9 * 5.15e-14 + 3 * 65e9 * 4.91e-14) / 0.5
    expected = np.zeros_like(q)
    expected[0::2] = k * q[0::2]
    np.testing.assert_allclose(robot.elastic(q), expected, rtol=1e-14)
    r0 = hrcr.ContinuumRobot(replace(robot.params, gravity=(0.0, 0.0, 0.0)))
    np.testing.assert_allclose(r0.gravity(q), expected, rtol=1e-14, atol=1e-18)
    np.testing.assert_allclose(r0.potential_energy(q), 0.5 * k * np.sum(q[0::2] ** 2),
                               rtol=1e-14)


# --- kinetic and potential energy from their definitions -----------------------------------

_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)  # not the model's 16 nodes


def independent_energies(robot, q, qd, pcc, fd):
    """KE and PE of eq. 14–25 from their definitions, without the model's mass matrix.

    KE: ½∫(ρ_P A_P + n_c ρ_S A_S)|v(s)|² ds (24-node Gauss–Legendre), ½m_D|v|² at
    s = k·h, the printed rotational terms ½∫(ρ_P I_P + n_c ρ_S I_S)[(sθ̇/l)² + φ̇²]ds and
    ½I_D Σ_k[(khθ̇/l)² + φ̇²], and cables part 2, ½ m_S Σ_j (dl_ij/dt)² with
    m_S = ρ_S A_S l_i. Point velocities and dl/dt are central finite differences along
    q(t) = q + t q̇ of the independent PCC positions (conftest) and of cable_lengths.
    PE: −∫ρA g·x ds − Σ m_D g·x_k (+ cables if ``cables_in_gravity``) + ½Σkθ².
    """
    p = robot.params
    L = robot.lengths
    g = np.array(p.gravity)
    h = 1e-3
    ke = pe = 0.0
    for i, sec in enumerate(p.sections):
        l = sec.length
        thd, phd = qd[2 * i], qd[2 * i + 1]
        s = 0.5 * l * (_GL_X + 1.0)
        w = 0.5 * l * _GL_W
        sk = np.asarray(sec.disk_positions)
        sall = np.concatenate([s, sk])
        sec_idx = [i] * sall.size
        v = fd.first(lambda x, sec_idx=sec_idx, sall=sall: pcc.points(x, L, sec_idx, sall),
                     q, qd, h)
        x = pcc.points(q, L, sec_idx, sall)
        v2 = np.sum(v**2, axis=-1)
        line = sec.backbone.line_density + sec.n_cables * sec.cable.line_density
        ke += 0.5 * line * np.sum(w * v2[: s.size]) + 0.5 * sec.disk_mass * np.sum(v2[s.size :])
        rho_i = sec.backbone.density * sec.backbone.second_moment + (
            sec.n_cables * sec.cable.density * sec.cable.second_moment
        )
        ke += 0.5 * rho_i * np.sum(w * ((s * thd / l) ** 2 + phd**2))
        ke += 0.5 * sec.disk_inertia * np.sum((sk * thd / l) ** 2 + phd**2)
        line_g = sec.backbone.line_density + (
            sec.n_cables * sec.cable.line_density if p.cables_in_gravity else 0.0
        )
        gx = x @ g
        pe -= line_g * np.sum(w * gx[: s.size]) + sec.disk_mass * np.sum(gx[s.size :])
        pe += 0.5 * sec.stiffness * q[2 * i] ** 2
    ldot = fd.first(robot.section_cable_lengths, q, qd, h)  # (N, C), NaN where a section has < C
    m_s = np.array([sec.cable.line_density * sec.length for sec in p.sections])
    ke += 0.5 * np.nansum(m_s[:, None] * ldot**2)
    return ke, pe


def test_kinetic_energy_from_point_velocities(n_sections, robot, rng, make_q, pcc, fd):
    for q in _configs(n_sections, rng, make_q, k=3):
        qd = rng.normal(size=q.size)
        ke_ref, pe_ref = independent_energies(robot, q, qd, pcc, fd)
        M = robot.mass_matrix(q)
        assert 0.5 * qd @ M @ qd == pytest.approx(ke_ref, rel=1e-10)
        assert robot.kinetic_energy(q, qd) == pytest.approx(ke_ref, rel=1e-10)
        assert robot.potential_energy(q) == pytest.approx(pe_ref, rel=1e-11, abs=1e-12)


def test_energies_heterogeneous_robot(hetero_params, rng, make_q, pcc, fd):
    """Sections with different lengths, disks (4, 3, 0), cable counts (3, 4, 3) and
    materials, tilted gravity and cables in gravity: every per-section parameter enters."""
    r = hrcr.ContinuumRobot(hetero_params)
    for q in _configs(3, rng, make_q, k=3):
        qd = rng.normal(size=q.size)
        ke_ref, pe_ref = independent_energies(r, q, qd, pcc, fd)
        assert r.kinetic_energy(q, qd) == pytest.approx(ke_ref, rel=1e-10)
        assert r.potential_energy(q) == pytest.approx(pe_ref, rel=1e-11, abs=1e-12)
        G_fd = fd.gradient(r.potential_energy, q, 1e-3)
        np.testing.assert_allclose(r.gravity(q), G_fd, atol=1e-9 * np.linalg.norm(G_fd) + 1e-12)
        M = r.mass_matrix(q)
        assert np.linalg.eigvalsh(M).min() > 0


def test_cable_kinetic_identity(n_sections, robot, rng, make_q, fd):
    """ERRATA: with three holes 120° apart, Σ_j (dl_ij/dt)² = (3/2)α²(θ̇_i² + θ_i²(Σφ̇)²)."""
    q = make_q(rng, n_sections)
    qd = rng.normal(size=q.size)
    ldot = fd.first(robot.section_cable_lengths, q, qd, 1e-3)
    Phid = np.cumsum(qd[1::2])
    expected = 1.5 * 0.02**2 * (qd[0::2] ** 2 + q[0::2] ** 2 * Phid**2)
    np.testing.assert_allclose(np.sum(ldot**2, axis=-1), expected, rtol=1e-10)


# --- equations of motion -------------------------------------------------------------------


def test_forward_dynamics_solves_the_equation_of_motion(hetero_params, rng, make_q):
    r = hrcr.ContinuumRobot(hetero_params)
    D = np.array(hetero_params.damping)
    for q in _configs(3, rng, make_q, k=3):
        qd = rng.normal(size=q.size)
        tau = rng.normal(size=q.size)
        qdd = r.forward_dynamics(q, qd, tau)
        M, h, G = r.mass_matrix(q), r.coriolis(q, qd), r.gravity(q)
        np.testing.assert_allclose(qdd, np.linalg.solve(M, tau - h - G - D * qd),
                                   rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(r.inverse_dynamics(q, qd, qdd), tau, rtol=0,
                                   atol=1e-10 * (np.linalg.norm(G) + 1))
        np.testing.assert_allclose(r.damping_torque(qd), D * qd)


def test_forward_inverse_round_trip(n_sections, robot, rng, make_q):
    for q in _configs(n_sections, rng, make_q, k=2):
        qd = rng.normal(size=q.size)
        qdd = rng.normal(size=q.size)
        tau = robot.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(robot.forward_dynamics(q, qd, tau), qdd, rtol=0,
                                   atol=1e-8 * np.linalg.cond(robot.mass_matrix(q)) * 1e-3)


def test_power_balance(hetero_params, rng, make_q, fd):
    """dE/dt = q̇ᵀ(τ − Dq̇) with q̈ = forward_dynamics(q, q̇, τ): dE/dt = ∂E/∂q·q̇ + ∂E/∂q̇·q̈
    = ∂E/∂q·q̇ (finite differences along q̇) + q̇ᵀM q̈. (q̈ reaches 1e9 rad/s² here at θ = 0:
    the light backbone has φ inertia ~1e-9 kg·m², so q̈ is never finite-differenced.)"""
    r = hrcr.ContinuumRobot(hetero_params)
    D = np.array(hetero_params.damping)
    for q in _configs(3, rng, make_q, k=3):
        qd = rng.normal(size=q.size)
        tau = rng.normal(size=q.size)
        qdd = r.forward_dynamics(q, qd, tau)
        dEdt = fd.first(lambda x, qd=qd: r.energy(x, qd), q, qd, 1e-3) + qd @ r.mass_matrix(q) @ qdd
        expected = qd @ (tau - D * qd)
        scale = abs(qd @ r.gravity(q)) + abs(qd @ tau) + 1.0
        assert abs(dEdt - expected) < 1e-9 * scale, (dEdt, expected)


def test_power_balance_along_motion(rng, make_q, fd):
    """The same along the motion E(q + tq̇ + ½t²q̈, q̇ + tq̈), all by finite differences in t,
    for the paper robot bent (θ ∈ [0.5, 2], where q̈ is moderate), with τ and damping."""
    p = replace(paper(2), damping=(0.3, 0.1, 0.2, 0.05))
    r = hrcr.ContinuumRobot(p)
    D = np.array(p.damping)
    for _ in range(4):
        q = make_q(rng, 2, theta=(0.5, 2.0))
        qd = rng.normal(size=4)
        tau = rng.normal(size=4)
        qdd = r.forward_dynamics(q, qd, tau)

        def energy(t, q=q, qd=qd, qdd=qdd):
            t = float(t[0])
            return r.energy(q + t * qd + 0.5 * t * t * qdd, qd + t * qdd)

        step = 1e-3 / (1.0 + np.abs(qd).max() + np.abs(qdd).max())
        dEdt = fd.first(energy, np.zeros(1), np.ones(1), step)
        expected = qd @ (tau - D * qd)
        scale = abs(qd @ r.gravity(q)) + abs(qd @ tau) + 1.0
        assert abs(dEdt - expected) < 1e-8 * scale, (dEdt, expected)


_T_FINAL = {1: 5.0, 2: 5.0, 3: 2.0, 5: 1.0}


@pytest.mark.slow
def test_energy_conservation(n_sections, robot, rng):
    """Unforced, undamped motion of the paper() robot starting bent (θ_i ∈ [0.5, 2] rad,
    random φ, small random q̇), DOP853 at rtol = atol = 1e-12: max|E(t) − E(0)| is below
    1e-8 × the largest kinetic energy of the run (5 s for N ≤ 2, 2 s for N = 3, 1 s for
    N = 5; issue 2 §6). Measured drift: ~4e-13 (N = 2), ~5e-12 (N = 5) relative."""
    n = 2 * n_sections
    q0 = np.empty(n)
    q0[0::2] = rng.uniform(0.5, 2.0, n_sections)
    q0[1::2] = rng.uniform(-np.pi, np.pi, n_sections)
    qd0 = rng.normal(0.0, 0.1, n)
    zero = np.zeros(n)

    def rhs(t, y):
        return np.concatenate([y[n:], robot.forward_dynamics(y[:n], y[n:], zero)])

    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, _T_FINAL[n_sections]), np.concatenate([q0, qd0]),
                    method="DOP853", rtol=1e-12, atol=1e-12)
    elapsed = time.perf_counter() - t0
    assert sol.success, sol.message
    Q, QD = sol.y[:n].T, sol.y[n:].T
    E = robot.energy(Q, QD)
    KE = robot.kinetic_energy(Q, QD)
    drift = np.max(np.abs(E - E[0]))
    assert KE.max() > 1.0  # the robot really moves (it falls under its own weight)
    assert drift < 1e-8 * KE.max(), (drift, KE.max())
    assert elapsed < 30.0


def test_damping_dissipates(rng):
    """With damping and τ = 0 the energy decreases monotonically."""
    p = replace(paper(2), damping=0.5)
    r = hrcr.ContinuumRobot(p)
    y0 = np.concatenate([[1.0, 0.3, 1.2, -0.5], rng.normal(0, 0.1, 4)])
    sol = solve_ivp(lambda t, y: np.concatenate([y[4:], r.forward_dynamics(y[:4], y[4:], 0.0)]),
                    (0.0, 1.0), y0, method="DOP853", rtol=1e-10, atol=1e-10,
                    t_eval=np.linspace(0, 1, 51))
    E = r.energy(sol.y[:4].T, sol.y[4:].T)
    assert np.all(np.diff(E) < 1e-9)
    assert E[-1] < E[0] - 1.0


# --- symmetries of the model ---------------------------------------------------------------


def test_gravity_mirror(rng, make_q):
    """ERRATA: gravity along +x0 is the mirror image (φ1 → φ1 + π) of eq. 22 as printed."""
    rm = hrcr.ContinuumRobot(paper(3))
    rp = hrcr.ContinuumRobot(replace(paper(3), gravity=(9.81, 0.0, 0.0)))
    for _ in range(3):
        q = make_q(rng, 3)
        q2 = q.copy()
        q2[1] += np.pi
        np.testing.assert_allclose(rp.gravity(q2), rm.gravity(q), rtol=1e-12, atol=1e-12)
        assert rp.potential_energy(q2) == pytest.approx(rm.potential_energy(q), rel=1e-12)
        np.testing.assert_allclose(rp.gravity(q) - rp.elastic(q),
                                   -(rm.gravity(q) - rm.elastic(q)), rtol=1e-13, atol=1e-13)


def test_erratum_equivalence_dynamics(n_sections, robot, rng, make_q):
    """(…, −θ_i, φ_i, θ_{i+1}, φ_{i+1} …) ≡ (…, θ_i, φ_i + π, θ_{i+1}, φ_{i+1} − π …)
    (ERRATA) leaves the Lagrangian invariant: with S = diag(…, −1 at θ_i, …),
    M(q') = S M(q) S, G(q') = S G(q), h(q', Sq̇) = S h(q, q̇), PE(q') = PE(q)."""
    for i in range(n_sections):
        q = make_q(rng, n_sections)
        qd = rng.normal(size=q.size)
        q2 = q.copy()
        q2[2 * i] = -q[2 * i]
        q2[2 * i + 1] += np.pi
        if i + 1 < n_sections:
            q2[2 * i + 3] -= np.pi
        S = np.ones(q.size)
        S[2 * i] = -1.0
        np.testing.assert_allclose(robot.section_tips(q2), robot.section_tips(q), atol=1e-14)
        M, M2 = robot.mass_matrix(q), robot.mass_matrix(q2)
        np.testing.assert_allclose(M2, S[:, None] * M * S[None, :], rtol=0,
                                   atol=1e-13 * np.abs(M).max())
        np.testing.assert_allclose(robot.gravity(q2), S * robot.gravity(q), rtol=0,
                                   atol=1e-12 * np.linalg.norm(robot.gravity(q)))
        np.testing.assert_allclose(robot.coriolis(q2, S * qd), S * robot.coriolis(q, qd),
                                   rtol=0, atol=1e-12 * (np.linalg.norm(robot.coriolis(q, qd))
                                                         + 1e-3))
        assert robot.potential_energy(q2) == pytest.approx(robot.potential_energy(q), rel=1e-13)
        assert robot.kinetic_energy(q2, S * qd) == pytest.approx(
            robot.kinetic_energy(q, qd), rel=1e-12)


def test_rotation_about_gravity_axis(rng, make_q):
    """Gravity along z0 (the base axis): spinning the whole robot about z0 (φ1 → φ1 + c)
    changes nothing, so ∂PE/∂φ1 = 0 and M, G do not depend on φ1."""
    r = hrcr.ContinuumRobot(replace(paper(3), gravity=(0.0, 0.0, -9.81)))
    q = make_q(rng, 3)
    qd = rng.normal(size=6)
    q2 = q.copy()
    q2[1] += 0.9
    assert abs(r.gravity(q)[1]) < 1e-12
    np.testing.assert_allclose(r.mass_matrix(q2), r.mass_matrix(q), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(r.gravity(q2), r.gravity(q), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(r.coriolis(q2, qd), r.coriolis(q, qd), rtol=1e-12, atol=1e-14)


# --- θ = 0, the series switch, batches, N = 10, bad inputs ---------------------------------


def _straight_cases(n, rng):
    out = [np.zeros(2 * n)]
    for start in (0, 2):
        q = rng.uniform(-2, 2, 2 * n)
        q[start::4] = 0.0
        out.append(q)
    return out


def test_straight_dynamics_finite(n_sections, robot, rng):
    for q in _straight_cases(n_sections, rng):
        qd = rng.normal(size=q.size)
        for val in (
            robot.mass_matrix(q),
            robot.coriolis_matrix(q, qd),
            robot.coriolis(q, qd),
            robot.gravity(q),
            robot.forward_dynamics(q, qd, np.zeros(q.size)),
            robot.inverse_dynamics(q, qd, qd),
            robot.kinetic_energy(q, qd),
            robot.potential_energy(q),
            robot.cable_lengths(q),
        ):
            assert np.all(np.isfinite(val))


def test_straight_dynamics_continuity(n_sections, robot, rng):
    """Values at θ = 1e-12, 1e-10, 1e-9 approach those at θ = 0 at least linearly in θ.

    The slopes can be large: C ∝ θ with |∂C/∂θ| up to ~100 for N = 5, and q̈ changes by
    ~1e7·θ because M is ill-conditioned at θ = 0 (φ inertia ~1e-6 kg·m²)."""
    for q in _straight_cases(n_sections, rng):
        qd = rng.normal(size=q.size)
        zero = q[0::2] == 0.0

        def at(eps, q=q, zero=zero):
            x = q.copy()
            x[0::2] = np.where(zero, eps, q[0::2])
            return x

        for f in (
            robot.mass_matrix,
            robot.gravity,
            lambda x, qd=qd: robot.coriolis(x, qd),
            lambda x, qd=qd: robot.coriolis_matrix(x, qd),
            robot.potential_energy,
            lambda x, qd=qd: robot.forward_dynamics(x, qd, 0.0),
        ):
            base = np.asarray(f(at(0.0)))
            d12, d10, d9 = (np.linalg.norm(np.asarray(f(at(e))) - base)
                            for e in (1e-12, 1e-10, 1e-9))
            scale = np.linalg.norm(base) + 1.0
            # no jump at θ = 0: the change vanishes at least linearly in θ
            assert d10 <= 0.11 * d9 + 1e-15 * scale
            assert d12 <= 0.0011 * d9 + 1e-15 * scale
            if f is robot.mass_matrix or f is robot.gravity:
                assert d9 <= 1e-8 * scale


@pytest.mark.parametrize("radius", ["SERIES_RADIUS", "MOMENT_RADIUS"])
def test_series_switch_dynamics_continuity(n_sections, robot, rng, radius):
    """The kernels switch from Taylor series to closed forms at x = s·θ/l = SERIES_RADIUS
    (every section tip crosses it at θ = 0.5) and, for the backbone's arc-length integrals,
    at θ = MOMENT_RADIUS: M, h, G, q̈ are continuous across both."""
    x0 = getattr(kern, radius) if hasattr(kern, radius) else getattr(gen, radius)
    q = rng.uniform(-2, 2, 2 * n_sections)
    qd = rng.normal(size=q.size)
    for sign in (1.0, -1.0):
        lo, hi = q.copy(), q.copy()
        lo[0::2] = sign * (x0 - 1e-12)
        hi[0::2] = sign * (x0 + 1e-12)
        for f in (robot.mass_matrix, robot.gravity, lambda x: robot.coriolis(x, qd),
                  lambda x: robot.coriolis_matrix(x, qd) @ qd,
                  lambda x: robot.forward_dynamics(x, qd, 0.0)):
            a, b = f(lo), f(hi)
            assert np.linalg.norm(a - b) <= 1e-10 * np.linalg.norm(b)


@pytest.mark.parametrize("nodes", [16, 24, 32])
def test_quadrature_nodes_used_consistently(nodes, rng, make_q):
    """One robot description, one model: h = coriolis(q, q̇) (exact arc-length integrals
    of the fast path) equals coriolis_matrix(q, q̇)·q̇ (Gauss–Legendre with
    ``quadrature_nodes`` ≥ 16 nodes, exact to machine precision for |θ| ≤ 2π)."""
    r = hrcr.ContinuumRobot(replace(paper(2), quadrature_nodes=nodes))
    for _ in range(3):
        q = make_q(rng, 2, theta=(0.5, 2.5))
        qd = rng.normal(size=4)
        h = r.coriolis(q, qd)
        np.testing.assert_allclose(r.coriolis_matrix(q, qd) @ qd, h, rtol=0,
                                   atol=1e-12 * np.abs(h).max())


def test_too_few_quadrature_nodes_rejected():
    """Fewer than 16 nodes would make the Coriolis matrix inexact (and inconsistent with
    the exact integrals of M, h, G): rejected with the field and range named."""
    with pytest.raises(ValueError, match=r"quadrature_nodes.*16\.\.64"):
        replace(paper(2), quadrature_nodes=8)


def test_batched_dynamics(n_sections, robot, rng, make_q):
    Q = make_q(rng, n_sections, batch=(2, 3))
    QD = rng.normal(size=Q.shape)
    TAU = rng.normal(size=Q.shape)
    nq = 2 * n_sections
    M = robot.mass_matrix(Q)
    C = robot.coriolis_matrix(Q, QD)
    assert M.shape == C.shape == (2, 3, nq, nq)
    assert robot.coriolis(Q, QD).shape == robot.gravity(Q).shape == (2, 3, nq)
    assert robot.kinetic_energy(Q, QD).shape == robot.potential_energy(Q).shape == (2, 3)
    A = robot.forward_dynamics(Q, QD, TAU)
    for idx in np.ndindex(2, 3):
        np.testing.assert_array_equal(M[idx], robot.mass_matrix(Q[idx]))
        np.testing.assert_array_equal(C[idx], robot.coriolis_matrix(Q[idx], QD[idx]))
        np.testing.assert_array_equal(A[idx], robot.forward_dynamics(Q[idx], QD[idx], TAU[idx]))
        np.testing.assert_array_equal(robot.gravity(Q)[idx], robot.gravity(Q[idx]))
    # broadcasting of q̇ and τ against a batch of q
    A0 = robot.forward_dynamics(Q, QD[0, 0], 0.0)
    np.testing.assert_array_equal(A0[1, 2], robot.forward_dynamics(Q[1, 2], QD[0, 0], 0.0))


def test_ten_sections_smoke(rng, make_q):
    t0 = time.perf_counter()
    r = hrcr.ContinuumRobot.paper(n_sections=10)
    assert (r.n_sections, r.n_q) == (10, 20)
    for q in (make_q(rng, 10), make_q(rng, 10, theta=(0.5, 2.0)), np.zeros(20)):
        qd = rng.normal(size=20)
        M = r.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, atol=1e-15 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0
        qdd = r.forward_dynamics(q, qd, np.zeros(20))
        assert qdd.shape == (20,) and np.all(np.isfinite(qdd))
        np.testing.assert_allclose(r.inverse_dynamics(q, qd, qdd), 0.0,
                                   atol=1e-9 * np.linalg.norm(r.gravity(q)))
    Q = make_q(rng, 10, batch=(4,))
    assert r.forward_dynamics(Q, 0 * Q, 0.0).shape == (4, 20)
    assert time.perf_counter() - t0 < 30.0


@pytest.mark.parametrize(
    "shape_fn", [lambda n: (2 * n + 1,), lambda n: (2 * n - 1,), lambda n: (), lambda n: (3, n)]
)
def test_bad_q_shape_dynamics(robot, n_sections, shape_fn):
    bad = np.zeros(shape_fn(n_sections))
    ok = np.zeros(2 * n_sections)
    calls = [
        lambda: robot.mass_matrix(bad),
        lambda: robot.gravity(bad),
        lambda: robot.potential_energy(bad),
        lambda: robot.coriolis(bad, ok),
        lambda: robot.coriolis_matrix(bad, ok),
        lambda: robot.kinetic_energy(bad, ok),
        lambda: robot.forward_dynamics(bad, ok, ok),
        lambda: robot.inverse_dynamics(bad, ok, ok),
    ]
    for call in calls:
        with pytest.raises(ValueError, match=r"q has shape .*expected"):
            call()


def test_bad_qd_tau_shape(robot, n_sections):
    q = np.zeros(2 * n_sections)
    bad = np.zeros(2 * n_sections + 1)
    for call in (
        lambda: robot.coriolis(q, bad),
        lambda: robot.coriolis_matrix(q, bad),
        lambda: robot.kinetic_energy(q, bad),
        lambda: robot.forward_dynamics(q, bad, q),
        lambda: robot.forward_dynamics(q, q, bad),
        lambda: robot.inverse_dynamics(q, q, bad),
    ):
        with pytest.raises(ValueError):
            call()
    nan = q.copy()
    nan[0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        robot.forward_dynamics(q, nan, q)
    with pytest.raises(ValueError, match="non-finite"):
        robot.mass_matrix(nan)


def test_large_batches_run_in_parallel_with_the_same_result(rng):
    """Batches of ≥ PARALLEL_MIN_BATCH configurations go through the threaded path; it
    returns exactly what the one-at-a-time path returns."""
    from hrcr.robot import PARALLEL_MIN_BATCH

    r = hrcr.ContinuumRobot.paper(3)
    Q = rng.uniform(-2.0, 2.0, size=(PARALLEL_MIN_BATCH + 7, 6))
    QD = rng.normal(size=Q.shape)
    TAU = rng.normal(size=Q.shape)
    big = r.forward_dynamics(Q, QD, TAU)
    small = np.array([r.forward_dynamics(q, qd, t) for q, qd, t in zip(Q, QD, TAU, strict=True)])
    np.testing.assert_array_equal(big, small)


@pytest.mark.parametrize("n_sections", [1, 2, 5])
def test_flattened_model_round_trip_and_fast_forward_path(n_sections, robot, rng, make_q):
    """The flattened model (one buffer + layout, what the one-configuration fast path of
    forward_dynamics passes) is the same ModelArrays, and the fast path gives the batch
    path's q̈ bit for bit; a non-finite input still names itself."""
    from hrcr.dynamics.model import flatten, model_view

    r = robot
    A = r.arrays
    B = model_view(*flatten(A))
    for name, a, b in zip(A._fields, A, B, strict=True):
        if isinstance(a, np.ndarray):
            assert b.shape == a.shape and np.array_equal(a, b), name
        else:
            assert a == b, name
    q = make_q(rng, n_sections, batch=(4,))
    qd = rng.normal(size=q.shape)
    tau = rng.normal(size=q.shape)
    batch = r.forward_dynamics(q, qd, tau)
    for k in range(4):
        one = r.forward_dynamics(q[k].copy(), qd[k].copy(), tau[k].copy())
        assert one.shape == (2 * n_sections,) and np.array_equal(one, batch[k])
    bad = q[0].copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        r.forward_dynamics(bad, qd[0].copy(), tau[0].copy())


def test_forward_dynamics_one_configuration_fast_path(rng):
    """One configuration as three (2N,) float64 arrays takes the compiled fast path (typed
    once, closed to other types): bitwise the batch path's result; other input types
    (list, float32, read-only, strided) take the general path with the same result and
    compile no version of their own; wrong sizes and non-finite values are named."""
    from hrcr.dynamics.model import forward_one, strict_forward_one

    r = hrcr.ContinuumRobot(paper())
    q, qd, tau = rng.normal(size=4), rng.normal(size=4), rng.normal(size=4)
    one = r.forward_dynamics(q, qd, tau)
    assert np.array_equal(one, r.forward_dynamics(q[None], qd[None], tau[None])[0])
    assert np.array_equal(r.forward_dynamics(q, qd, tau), one)
    ro = q.copy()
    ro.setflags(write=False)
    strided = np.repeat(q, 2)[::2]
    for args in ((list(q), qd, tau), (q, qd.astype(np.float32), tau), (ro, qd, tau),
                 (strided, qd, tau)):
        np.testing.assert_allclose(r.forward_dynamics(*args), one, rtol=1e-6)
    assert len(strict_forward_one().signatures) == 1
    assert forward_one._can_compile  # the shared dispatcher stays open
    with pytest.raises(ValueError, match=r"qd has shape \(0,\)"):
        r.forward_dynamics(q, [], tau)
    with pytest.raises(ValueError, match=r"qd has shape \(5,\)"):
        r.forward_dynamics(q, np.zeros(5), tau)
    with pytest.raises(ValueError, match=r"q has shape \(3,\)"):
        r.forward_dynamics(np.zeros(3), qd, tau)
    with pytest.raises(ValueError, match=r"tau contains a non-finite value at index \(2,\)"):
        r.forward_dynamics(q, qd, np.array([0.0, 0.0, np.inf, 0.0]))
