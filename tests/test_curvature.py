"""Curvature coordinates and the exact rotational kinetic energy (issue 12).

What is checked, and against what:

* the curvature kernels (hrcr._kernels.section_point_k / section_frame_k) against the
  angle kernels through the ERRATA identity "twisted chain = untwisted chain with absolute
  directions Φ_i, times Rz(Φ)", and their derivatives against finite differences;
* the exact backbone moments of the curvature model (generated closed forms and series)
  against 45-digit mpmath quadrature, on both sides of the series radius;
* the conversions (exact round trips away from θ = 0, Jacobians against differences);
* "the same physics": with ``rotational_ke="exact"`` the angle model is the curvature
  model seen through κ(q): M_a = Jᵀ M_κ J, G_a = Jᵀ G_κ, h_a = Jᵀ(M_κ J̇q̇ + h_κ), equal
  energies, N ∈ {1, 2, 3, 5};
* Lagrangian structure in κ: M SPD at κ = 0 with no artificial term, Ṁ − 2C skew,
  h = Ṁq̇ − ∂T/∂q and G = ∂V/∂q by finite differences (these hold the hand-written
  rotational Coriolis terms to the energy they come from);
* the exact rotational energy against an independent one, ½Σ ωᵀIω with ω from finite
  differences of the backbone frames, and its physical limits (planar motion: the paper's
  bending terms; a straight robot turning φ: no energy);
* the passive swing of the issue: no divergence, energy drift ≤ 1e-8 of the largest
  kinetic energy at 1 ms RK4, a tip path within φ-offset × length of the planar swing.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import mpmath
import numpy as np
import pytest

import hrcr
from hrcr import _kernels as kern
from hrcr import kinematics as kin
from hrcr.params import paper, paper_consistent

_ROBOTS: dict = {}


def exact_robot(n: int, coordinates: str, consistent: bool = False) -> hrcr.ContinuumRobot:
    key = (n, coordinates, consistent)
    if key not in _ROBOTS:
        p = (paper_consistent if consistent else paper)(n)
        _ROBOTS[key] = hrcr.ContinuumRobot(replace(p, rotational_ke="exact"), coordinates)
    return _ROBOTS[key]


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _vee_skew(W):
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def _random_kappa(rng, n, scale=1.5):
    return rng.uniform(-scale, scale, 2 * n)


# --- kernels ---------------------------------------------------------------------------


@pytest.mark.parametrize("theta", [0.0, 1e-9, 1e-4, 0.3, 1.9999, 2.0001, 3.0, 6.0])
def test_kernels_match_the_untwisted_angle_chain(theta, rng):
    """p_κ(s) = p_angles(θ, Φ, s) and R_κ = R_angles(θ, Φ)·Rz(−Φ) (ERRATA), on both sides
    of the series switch w = 4 (θ = 2); at θ = 0 the limit (straight, R = I)."""
    Phi = rng.uniform(-np.pi, np.pi)
    kx, ky = theta * np.cos(Phi), theta * np.sin(Phi)
    L = 0.5
    for s in (0.1, 0.37, 0.5):
        a, b = np.empty(kern.PT_SIZE), np.empty(kern.PT_SIZE)
        kern.section_point_k(kx, ky, s, L, a)
        kern.section_point(theta, Phi, s, L, b)
        np.testing.assert_allclose(a[kern.PT_P:kern.PT_DP], b[kern.PT_P:kern.PT_DP],
                                   rtol=0, atol=1e-15)
    fa, fb = np.empty(kern.FR_SIZE), np.empty(kern.FR_SIZE)
    kern.section_frame_k(kx, ky, fa)
    kern.section_frame(theta, Phi, fb)
    Ra = fa[kern.FR_R:kern.FR_W].reshape(3, 3)
    Rb = fb[kern.FR_R:kern.FR_W].reshape(3, 3) @ _rz(-Phi)
    np.testing.assert_allclose(Ra, Rb, rtol=0, atol=1e-15)


@pytest.mark.parametrize("theta", [0.0, 0.2, 1.99, 2.01, 4.0])
def test_kernel_derivatives_are_finite_differences(theta, rng, fd):
    """∂p, ∂²p, ω_j = vee(∂_jR Rᵀ) and ∂ω against 4th-order central differences
    (h = 1e-4: truncation ~h⁴ ≈ 1e-16, rounding ~eps/h ≈ 1e-12)."""
    Phi = rng.uniform(-np.pi, np.pi)
    k0 = np.array([theta * np.cos(Phi), theta * np.sin(Phi)])
    L, s = 0.5, 0.41

    def pt(k):
        out = np.empty(kern.PT_SIZE)
        kern.section_point_k(k[0], k[1], s, L, out)
        return out

    def fr(k):
        out = np.empty(kern.FR_SIZE)
        kern.section_frame_k(k[0], k[1], out)
        return out

    out = pt(k0)
    dp = fd.gradient(lambda k: pt(k)[kern.PT_P:kern.PT_DP], k0, 1e-4)
    np.testing.assert_allclose(out[kern.PT_DP:kern.PT_DDP].reshape(3, 2), dp, atol=1e-11)
    ddp = fd.gradient(lambda k: pt(k)[kern.PT_DP:kern.PT_DDP], k0, 1e-4)
    np.testing.assert_allclose(out[kern.PT_DDP:].reshape(3, 2, 2), ddp.reshape(3, 2, 2),
                               atol=1e-10)
    f0 = fr(k0)
    R = f0[kern.FR_R:kern.FR_W].reshape(3, 3)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    dR = fd.gradient(lambda k: fr(k)[kern.FR_R:kern.FR_W], k0, 1e-4).reshape(3, 3, 2)
    om = np.stack([_vee_skew(dR[..., j] @ R.T) for j in range(2)], axis=-1)
    np.testing.assert_allclose(f0[kern.FR_W:kern.FR_DW].reshape(3, 2), om, atol=1e-11)
    dom = fd.gradient(lambda k: fr(k)[kern.FR_W:kern.FR_DW], k0, 1e-4)
    np.testing.assert_allclose(f0[kern.FR_DW:].reshape(3, 2, 2), dom.reshape(3, 2, 2),
                               atol=1e-10)


# --- conversions -----------------------------------------------------------------------


def _fw_dx(x):
    """F̃ = (1 − cos x)/x² and its first two x-derivatives."""
    s, c = mpmath.sin(x), mpmath.cos(x)
    return ((1 - c) / x**2, s / x**2 - 2 * (1 - c) / x**3,
            c / x**2 - 4 * s / x**3 + 6 * (1 - c) / x**4)


def _gw_dx(x):
    """G = sin x / x and its first two x-derivatives."""
    s, c = mpmath.sin(x), mpmath.cos(x)
    return s / x, c / x - s / x**2, -s / x - 2 * c / x**2 + 2 * s / x**3


_W_BASE = {"FW": _fw_dx, "GW": _gw_dx}
#: the curvature basis f_i / l = σ^a H(σ²θ²), H a w-helper (d/dw derivatives of F̃, G)
_K_BASIS = (("FW", 0, 2), ("GW", 0, 1), ("FW", 1, 4), ("GW", 1, 3), ("FW", 2, 6),
            ("GW", 2, 5))


def _k_basis(i, sigma, theta):
    """σ^a H(w) at w = x², x = σθ, with d/dw = (1/2x) d/dx."""
    name, order, a = _K_BASIS[i]
    x = sigma * theta
    d = _W_BASE[name](x)
    val = (d[0], d[1] / (2 * x), (d[2] - d[1] / x) / (4 * x * x))[order]
    return sigma**a * val


@pytest.mark.parametrize("theta", [1e-3, 1.3, 2.9999, 3.0001, 6.0, 31.0])
def test_curvature_backbone_integrals_vs_mpmath(theta):
    """The 27 backbone moments of the curvature model (``backbone_integrals_k``: series
    below |κ| = MOMENT_RADIUS_K = 3, derived closed forms above) against 50-digit
    quadrature (45 digits) of the basis defined here from F̃ = (1 − cos x)/x², G = sin x/x and their
    w-derivatives: within 1e-14 of ∫|integrand| (the closed forms cancel near the radius,
    the series are truncated there)."""
    from hrcr.dynamics._generated import MOMENT_RADIUS_K, backbone_integrals_k

    assert MOMENT_RADIUS_K == 3.0
    out = np.empty(27)
    backbone_integrals_k(theta, out)
    # 6 × 48-node Gauss–Legendre on [0, 1] (exact to rounding for these entire
    # integrands up to |κ| ~ 40), the basis evaluated with 45 digits (its closed forms
    # cancel near σ = 0)
    xg, wg = np.polynomial.legendre.leggauss(48)
    edges = np.linspace(0.0, 1.0, 7)
    pieces = list(itertools.pairwise(edges))
    nodes = np.concatenate([0.5 * (b - a) * (xg + 1) + a for a, b in pieces])
    weights = np.concatenate([0.5 * (b - a) * wg for a, b in pieces])
    with mpmath.workdps(45):
        th = mpmath.mpf(theta)
        phi = np.array([[float(_k_basis(i, mpmath.mpf(float(x)), th)) for x in nodes]
                        for i in range(6)])
    items = [(i,) for i in range(6)] + [(i, j) for i in range(6) for j in range(i, 6)]
    for k, it in enumerate(items):
        f = np.prod(phi[list(it)], axis=0)
        ref = weights @ f
        err = abs(out[k] - ref) / (weights @ np.abs(f))
        assert err <= 1e-14, (k, it, out[k], ref, err)


@pytest.mark.parametrize("lo, hi, tol", [(1e-12, 3.9999, 1e-15), (4.0, 9.0, 5e-15)])
def test_w_helpers_vs_mpmath(lo, hi, tol):
    """fgh_w, the helpers of every curvature kernel (F̃ = (1 − cos x)/x², G = sin x/x,
    H̃ = (x − sin x)/x³ and their w-derivatives, w = x²): its 16-term Taylor series (by
    Estrin's scheme, below W_SERIES_RADIUS = 4) and its closed forms above, against
    40-digit values and derivatives. Measured: ≤ 3.2e-16 relative on the series,
    ≤ 3e-15 on the closed forms (F̃″ cancels at x = 2)."""
    from hrcr._kernels import W_SERIES_RADIUS, fgh_w

    assert W_SERIES_RADIUS == 4.0
    with mpmath.workdps(40):
        base = (lambda w: (1 - mpmath.cos(mpmath.sqrt(w))) / w,
                lambda w: mpmath.sin(mpmath.sqrt(w)) / mpmath.sqrt(w),
                lambda w: (mpmath.sqrt(w) - mpmath.sin(mpmath.sqrt(w))) / mpmath.sqrt(w) ** 3)
        for w in np.geomspace(lo, hi, 40):
            wm = mpmath.mpf(float(w))
            ref = [mpmath.diff(base[f], wm, d) for f, d in
                   ((0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2), (2, 0), (2, 1))]
            got = fgh_w(float(w))
            for g, r in zip(got, ref, strict=True):
                assert abs(g - float(r)) <= tol * abs(float(r)), (w, g, float(r))


def test_conversions_round_trip(n_sections, rng, make_q):
    q = make_q(rng, n_sections, theta=(0.01, 3.0), batch=(20,))
    k = kin.to_curvature(q)
    np.testing.assert_allclose(kin.from_curvature(k), q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kin.to_curvature(kin.from_curvature(k)), k, rtol=0, atol=1e-12)
    # the same points, and the stated choice at θ = 0: φ_i = 0, direction kept
    robot_a = hrcr.ContinuumRobot.paper(n_sections)
    robot_k = exact_robot(n_sections, "curvature")
    np.testing.assert_allclose(robot_k.backbone(k, 7), robot_a.backbone(q, 7), atol=1e-15)
    k0 = k[0].copy()
    k0[0:2] = 0.0
    q0 = kin.from_curvature(k0)
    assert q0[0] == 0.0 and q0[1] == 0.0
    np.testing.assert_allclose(kin.to_curvature(q0), k0, atol=1e-15)


def test_conversion_jacobians(n_sections, rng, make_q, fd):
    q = make_q(rng, n_sections, theta=(0.05, 3.0))
    J = kin.curvature_jacobian(q)
    np.testing.assert_allclose(J, fd.gradient(kin.to_curvature, q, 1e-4), atol=1e-11)
    Jinv = kin.angles_jacobian(kin.to_curvature(q))
    np.testing.assert_allclose(Jinv @ J, np.eye(q.size), atol=1e-11)
    with pytest.raises(ValueError, match="not differentiable"):
        kin.angles_jacobian(np.zeros(2 * n_sections))


# --- the same physics in both coordinate systems --------------------------------------


def _kappa_ddot_at_zero_qdd(q, qd):
    """κ̈ at q̈ = 0: 2θ̇Φ̇(−sin Φ, cos Φ) − θΦ̇²(cos Φ, sin Φ) per section (exact)."""
    th, thd = q[0::2], qd[0::2]
    Phi, Phid = np.cumsum(q[1::2]), np.cumsum(qd[1::2])
    out = np.empty_like(q)
    out[0::2] = -2 * thd * Phid * np.sin(Phi) - th * Phid**2 * np.cos(Phi)
    out[1::2] = 2 * thd * Phid * np.cos(Phi) - th * Phid**2 * np.sin(Phi)
    return out


def test_same_physics_in_both_coordinates(n_sections, rng, make_q):
    """M_a = JᵀM_κJ, G_a = JᵀG_κ, h_a = Jᵀ(M_κJ̇q̇ + h_κ), equal energies (exact KE), at
    configurations away from straight; rounding-level agreement (≤ 1e-12 relative)."""
    ra = exact_robot(n_sections, "angles")
    rk = exact_robot(n_sections, "curvature")
    for _ in range(3):
        q = make_q(rng, n_sections, theta=(0.05, 2.5))
        qd = rng.normal(size=q.size)
        k = kin.to_curvature(q)
        J = kin.curvature_jacobian(q)
        kd = J @ qd
        Mk = rk.mass_matrix(k)
        scale = np.abs(ra.mass_matrix(q)).max()
        np.testing.assert_allclose(ra.mass_matrix(q), J.T @ Mk @ J, rtol=0, atol=1e-13 * scale)
        gs = np.abs(ra.gravity(q)).max() + 1e-12
        np.testing.assert_allclose(ra.gravity(q), J.T @ rk.gravity(k), rtol=0, atol=1e-12 * gs)
        h_ref = J.T @ (Mk @ _kappa_ddot_at_zero_qdd(q, qd) + rk.coriolis(k, kd))
        hs = np.abs(h_ref).max() + scale * 1e-3
        np.testing.assert_allclose(ra.coriolis(q, qd), h_ref, rtol=0, atol=1e-12 * hs)
        assert ra.kinetic_energy(q, qd) == pytest.approx(rk.kinetic_energy(k, kd), rel=1e-13)
        assert ra.potential_energy(q) == pytest.approx(rk.potential_energy(k), rel=1e-13,
                                                       abs=1e-13)
        np.testing.assert_allclose(ra.cable_lengths(q), rk.cable_lengths(k), atol=1e-15)
        np.testing.assert_allclose(ra.jacobian(q), rk.jacobian(k) @ J, atol=1e-13)


def test_curvature_needs_the_exact_rotational_energy():
    with pytest.raises(ValueError, match="rotational_ke"):
        hrcr.ContinuumRobot(paper(2), coordinates="curvature")
    with pytest.raises(ValueError, match="coordinates"):
        hrcr.ContinuumRobot(paper(2), coordinates="polar")
    with pytest.raises(ValueError, match="rotational_ke"):
        replace(paper(2), rotational_ke="approximate")


# --- Lagrangian structure in curvature coordinates ------------------------------------


def _configs_k(n, rng):
    return [np.zeros(2 * n), _random_kappa(rng, n, 1e-3), _random_kappa(rng, n)]


def test_mass_matrix_spd_at_straight(n_sections):
    """M(κ = 0) is symmetric positive definite with no artificial rotational term: the
    smallest eigenvalue is the physical bending inertia (≥ the disks' and backbone's
    translational share), the same in both bending directions."""
    rk = exact_robot(n_sections, "curvature")
    M = rk.mass_matrix(np.zeros(rk.n_q))
    np.testing.assert_array_equal(M, M.T)
    ev = np.linalg.eigvalsh(M)
    assert ev.min() > 1e-6 * ev.max() > 0
    # isotropic at straight: x and y bending of each section see the same inertia
    np.testing.assert_allclose(M[0::2, 0::2], M[1::2, 1::2], rtol=1e-14, atol=0)
    # the robot with the paper's terms has no such thing in angles: at θ = 0 its φ rows
    # come only from those terms (ERRATA)
    ra = exact_robot(n_sections, "angles")
    assert np.linalg.eigvalsh(ra.mass_matrix(np.zeros(ra.n_q))).min() < 1e-12 * ev.max()


def _mdot(robot, q, qd, fd):
    return fd.first(robot.mass_matrix, q, qd, 1e-3)


@pytest.mark.parametrize("coordinates", ["curvature", "angles"])
def test_lagrangian_structure_exact(n_sections, coordinates, rng, fd):
    """Ṁ − 2C skew, Ṁ = C + Cᵀ, h = Cq̇ = Ṁq̇ − ∂T/∂q and G = ∂V/∂q (finite differences,
    h = 1e-3, 4th order: error ~1e-12·|M⁽⁵⁾|), including κ = 0 and near it."""
    robot = exact_robot(n_sections, coordinates)
    configs = _configs_k(n_sections, rng) if coordinates == "curvature" else [
        kin.from_curvature(k) + np.where(np.arange(k.size) % 2 == 0, 0.1, 0.0)
        for k in _configs_k(n_sections, rng)[1:]
    ]
    for q in configs:
        qd = rng.normal(size=q.size)
        Md = _mdot(robot, q, qd, fd)
        C = robot.coriolis_matrix(q, qd)
        Mn = np.linalg.norm(robot.mass_matrix(q))
        tol = 1e-9 * (np.linalg.norm(Md) + np.linalg.norm(C)) + 1e-11 * Mn * np.abs(qd).max()
        S = Md - 2 * C
        assert np.linalg.norm(S + S.T) <= tol
        np.testing.assert_allclose(C + C.T, Md, rtol=0, atol=tol)
        h = robot.coriolis(q, qd)
        np.testing.assert_allclose(h, C @ qd, rtol=1e-12, atol=1e-15 * Mn)
        ke_grad = fd.gradient(lambda x, qd=qd: robot.kinetic_energy(x, qd), q, 1e-3)
        h_ref = Md @ qd - ke_grad
        np.testing.assert_allclose(h, h_ref, rtol=0, atol=1e-9 * (np.linalg.norm(h_ref) + Mn))
        G_ref = fd.gradient(robot.potential_energy, q, 1e-3)
        np.testing.assert_allclose(robot.gravity(q), G_ref, rtol=0,
                                   atol=1e-9 * (np.linalg.norm(G_ref) + 1.0))


# --- the exact rotational energy -------------------------------------------------------


def _rotational_ke_from_frames(robot_k, k, kd, params):
    """½Σ ωᵀIω over the Gauss–Legendre slices and the disks, ω = vee(ṘRᵀ) by central
    differences of the untwisted frames (independent of the model's Jacobians)."""
    nq = params.quadrature_nodes
    xi, wi = np.polynomial.legendre.leggauss(nq)
    sec, arc, ib = [], [], []
    for i, s in enumerate(params.sections):
        rho_i = s.backbone.density * s.backbone.second_moment + (
            s.n_cables * s.cable.density * s.cable.second_moment)
        sec += [i] * nq
        arc += list(0.5 * s.length * (xi + 1))
        ib += list(0.5 * s.length * wi * rho_i)
        sec += [i] * s.n_disks
        arc += list(s.disk_positions)
        ib += [s.disk_inertia] * s.n_disks
    sec, arc, ib = np.array(sec), np.array(arc), np.array(ib)
    L = robot_k.lengths

    def frames(x):
        return kin.backbone_frames(x, L, sec, arc, "curvature")

    h = 1e-6
    R = frames(k)
    Rd = (frames(k + h * kd) - frames(k - h * kd)) / (2 * h)
    ke = 0.0
    for m in range(sec.size):
        w = _vee_skew(Rd[m] @ R[m].T)
        t = R[m][:, 2]
        ke += 0.5 * ib[m] * (w @ w + (t @ w) ** 2)  # I = ib(𝟙 + t tᵀ): axial = 2·ib
    return ke


def test_exact_rotational_energy_from_frames(n_sections, rng):
    """KE(exact) − KE(no rotational term) = ½Σ ωᵀIω from differentiated frames
    (central differences, h = 1e-6: relative error ~1e-9 of the rotational part)."""
    rk = exact_robot(n_sections, "curvature")
    ra = hrcr.ContinuumRobot.paper(n_sections)  # the paper's terms: known diagonal
    for _ in range(2):
        q = np.empty(2 * n_sections)
        q[0::2] = rng.uniform(0.05, 2.0, n_sections)
        q[1::2] = rng.uniform(-np.pi, np.pi, n_sections)
        qd = rng.normal(size=q.size)
        k = kin.to_curvature(q)
        kd = kin.curvature_jacobian(q) @ qd
        ke_trans = ra.kinetic_energy(q, qd) - 0.5 * np.sum(ra.arrays.rot_diag * qd**2)
        ke_rot = rk.kinetic_energy(k, kd) - ke_trans
        ref = _rotational_ke_from_frames(rk, k, kd, rk.params)
        assert ke_rot == pytest.approx(ref, rel=1e-7)


def test_exact_rotational_energy_limits():
    """Planar bending of one section: the exact energy is the paper's bending term
    ½ρI∫(sθ̇/l)² + ½I_D Σ(s_kθ̇/l)² (so M_θθ agrees). A straight robot turning its bending
    direction φ moves nothing: exact energy 0, where the paper's term is ½(ρIl + nI_D)φ̇²."""
    ra = hrcr.ContinuumRobot.paper(1)
    re = exact_robot(1, "angles")
    q = np.array([0.7, 0.4])
    assert re.mass_matrix(q)[0, 0] == pytest.approx(ra.mass_matrix(q)[0, 0], rel=1e-13)
    qd = np.array([0.0, 3.0])
    assert re.kinetic_energy(np.zeros(2), qd) == 0.0
    assert ra.kinetic_energy(np.zeros(2), qd) == pytest.approx(
        0.5 * ra.arrays.rot_diag[1] * 9.0, rel=1e-14)


# --- ranges and periodicity (issue 11 items) ------------------------------------------


def test_phi_is_reduced_mod_2pi():
    """φ = 1e308 gives finite M, h, G and cable lengths, equal to those of fmod(φ, 2π)."""
    robot = hrcr.ContinuumRobot.paper(2)
    big = np.array([0.3, 1e308, 0.4, -1e308])
    red = big.copy()
    red[1::2] = np.fmod(big[1::2], 2 * np.pi)
    qd = np.array([0.1, 0.2, -0.3, 0.4])
    for f in (robot.mass_matrix, robot.gravity, robot.cable_lengths, robot.section_tips):
        a = f(big)
        assert np.all(np.isfinite(a))
        np.testing.assert_array_equal(a, f(red))
    np.testing.assert_array_equal(robot.coriolis(big, qd), robot.coriolis(red, qd))
    np.testing.assert_array_equal(robot.coriolis_matrix(big, qd), robot.coriolis_matrix(red, qd))


def test_quadrature_takes_more_nodes_for_large_theta(rng):
    """Past |θ| = 2π the 16-node quadrature would lose accuracy: coriolis_matrix takes
    more nodes (C q̇ still equals the exact-integral h to rounding); past 8π it refuses."""
    robot = hrcr.ContinuumRobot.paper(2)
    q = np.array([9.0, 0.3, -11.0, 1.0])
    qd = rng.normal(size=4)
    C = robot.coriolis_matrix(q, qd)
    h = robot.coriolis(q, qd)
    np.testing.assert_allclose(C @ qd, h, rtol=1e-12, atol=1e-14 * np.abs(h).max())
    with pytest.raises(ValueError, match="8π"):
        robot.coriolis_matrix(np.array([26.0, 0.0, 0.0, 0.0]), qd)


# --- the passive swing of the issue -----------------------------------------------------


def _rk4_passive(robot, q0, qd0, t_final, dt):
    """Classical RK4 of q̈ = forward_dynamics(q, q̇, 0) (a test integrator, not the
    package's); returns (q, q̇) at every step."""
    n = q0.size
    zero = np.zeros(n)

    def f(z):
        return np.concatenate([z[n:], robot.forward_dynamics(z[:n], z[n:], zero)])

    z = np.concatenate([q0, qd0])
    out = [z]
    for _ in range(int(round(t_final / dt))):
        k1 = f(z)
        k2 = f(z + 0.5 * dt * k1)
        k3 = f(z + 0.5 * dt * k2)
        k4 = f(z + dt * k3)
        z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(z)
    Z = np.array(out)
    return Z[:, :n], Z[:, n:]


@pytest.mark.parametrize("consistent,t_final", [(True, 2.0), (False, 1.0)],
                         ids=["consistent-2s", "paper-1s"])
def test_passive_swing_through_straight(consistent, t_final):
    """Released from q0 = [0.3, 0.01, 0.3, −0.01] rad (the issue's out-of-plane swing),
    1 ms RK4, no damping: no divergence, energy drift ≤ 1e-8 of the largest kinetic
    energy, continuous tip path within (φ offset 0.01 rad) × (length 1 m) of the planar
    swing. The literal Table 3 robot (7 kg backbones, gravity 500× its stiffness) falls
    and curls past 8π after ~1.2 s, where no PCC quadrature is meant to go: it runs 1 s;
    the consistent preset runs the issue's 2 s."""
    robot = exact_robot(2, "curvature", consistent)
    dt = 1e-3
    tips = {}
    for off in (0.01, 0.0):
        q0 = kin.to_curvature(np.array([0.3, off, 0.3, -off]))
        Q, QD = _rk4_passive(robot, q0, np.zeros(4), t_final, dt)
        assert np.all(np.isfinite(Q)) and np.all(np.isfinite(QD))
        E = robot.energy(Q, QD)
        ke = robot.kinetic_energy(Q, QD)
        assert np.abs(E - E[0]).max() <= 1e-8 * ke.max()
        tips[off] = robot.tip(Q)
        # passes close to straight (planar: through it) without whipping κ̇
        assert np.hypot(Q[:, 0], Q[:, 1]).min() < 0.01
        step = np.linalg.norm(np.diff(tips[off], axis=0), axis=1)
        v_max = np.sqrt(2 * ke.max() / robot.mass) * 10  # generous: tip speed bound
        assert step.max() <= v_max * dt
    assert np.linalg.norm(tips[0.01] - tips[0.0], axis=1).max() <= 0.01 * 1.0


def test_passive_motion_from_straight_through_the_axis():
    """From exactly straight with a velocity through the axis (κ̇ ≠ 0 at κ = 0): no
    divergence, energy drift ≤ 1e-8 of the largest kinetic energy (1 ms RK4, 2 s)."""
    robot = exact_robot(2, "curvature", True)
    Q, QD = _rk4_passive(robot, np.zeros(4), np.array([2.0, 1.0, -1.0, 0.5]), 2.0, 1e-3)
    E = robot.energy(Q, QD)
    assert np.abs(E - E[0]).max() <= 1e-8 * robot.kinetic_energy(Q, QD).max()


# --- simulation and scenarios in curvature coordinates --------------------------------


def test_closed_loop_pid_on_kappa_is_the_linear_loop():
    """simulate (the compiled loop, unchanged) runs a curvature robot: with the same model
    in controller and plant, inverse-dynamics PID makes the loop linear per coordinate,
    ë + K_d ė + K_p e + K_i∫e = 0, so the κ error of a bending-vector step through straight
    equals the angle error of the paper robot for the same initial error (both integrate
    the same linear ODE with RK4 at 1 ms; they differ by rounding of the plant, ≤ 1e-9)."""
    from hrcr.controllers import make
    from hrcr.simulate import simulate
    from hrcr.trajectories import StepReference

    rk = exact_robot(2, "curvature", True)
    ra = hrcr.ContinuumRobot.paper_consistent(2)
    k0 = np.array([0.3, -0.2, 0.0, 0.4])
    k_target = np.array([-0.2, 0.1, 0.5, -0.3])  # section 1 passes through straight
    q0 = np.array([0.6, 0.2, 0.5, 0.1])
    runs = {}
    for name, robot, x0 in (("k", rk, k0), ("a", ra, q0)):
        target = x0 + (k_target - k0)
        res = simulate(robot, make("pid", robot), StepReference(target), t_final=1.0,
                       dt=1e-3, q0=x0)
        runs[name] = res.q_ref - res.q
    np.testing.assert_allclose(runs["k"], runs["a"], rtol=0, atol=1e-9)


def test_scenario_coordinates_and_rotational_ke():
    from hrcr.scenario import scenario_from_dict

    doc = {"name": "s", "kind": "step", "t_final_s": 0.1, "controllers": ["pid"],
           "robot": {"preset": "paper_consistent", "coordinates": "curvature",
                     "rotational_ke": "exact"},
           "step": {"q0_rad": [0.0, 0.0, 0.1, 0.0], "q_target_rad": [0.1, 0.1, 0.0, 0.0]}}
    sc = scenario_from_dict(doc)
    assert sc.coordinates == "curvature" and sc.robot.rotational_ke == "exact"
    robot = sc.robot_model()
    assert robot.coordinates == "curvature"
    doc["robot"]["rotational_ke"] = "paper"
    with pytest.raises(ValueError, match="rotational_ke"):
        scenario_from_dict(doc)
    doc["robot"]["coordinates"] = "spherical"
    with pytest.raises(ValueError, match="coordinates"):
        scenario_from_dict(doc)


def test_readme_curvature_example():
    """The README's curvature example (its second Python block) runs as written."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    ns: dict = {}
    exec(compile(blocks[1], "README.md", "exec"), ns)
    np.testing.assert_allclose(ns["robot_k"].section_tips(ns["k"]),
                               hrcr.ContinuumRobot.paper().section_tips(ns["q"]), atol=1e-15)


def test_evaluators_agree_for_every_model():
    """eval_fast_ws (the simulator's entry point) against the point-wise model for every
    term: curvature coordinates (exact backbone moments against 16 Gauss nodes, the
    rotational sums at the same nodes: equal to rounding, 1e-13 relative, for |κ_i| ≤ 1)
    and angles with the exact energy (evaluated in κ(q), transformed by the chain rule:
    the same, at θ = 0 too, where the angles' M is singular); the paper model's exact
    moments are checked in test_fast_and_quadrature_evaluators_agree_term_by_term.
    Batches large enough for the threaded path give the per-configuration q̈."""
    from hrcr.dynamics.model import (
        eval_fast_ws,
        eval_model_ws,
        make_fast_workspace,
        make_workspace,
    )

    rng = np.random.default_rng(5)
    for robot in (exact_robot(3, "curvature"), exact_robot(3, "angles")):
        n = robot.n_q
        A = robot.arrays
        for q in (np.zeros(n), rng.uniform(-1, 1, n)):
            qd = rng.normal(size=n)
            M1, M2 = np.empty((n, n)), np.empty((n, n))
            h1, h2, G1, G2 = (np.empty(n) for _ in range(4))
            pe1 = eval_fast_ws(q, qd, A, M1, h1, G1, make_fast_workspace(n))
            pe2 = eval_model_ws(q, qd, A, M2, h2, G2, np.empty((n, n)), True, make_workspace(n))
            # scales: h ~ M q̇² (at θ = 0 the angles' h is rounding noise around 0)
            hs = np.abs(h2).max() + np.abs(M2).max() * np.abs(qd).max() ** 2
            for a, b, sc in ((M1, M2, np.abs(M2).max()), (h1, h2, hs),
                             (G1, G2, np.abs(G2).max()), (pe1, pe2, abs(pe2))):
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * sc)
        Q = rng.uniform(-1, 1, (300, n))
        QD = rng.normal(size=Q.shape)
        batch = robot.forward_dynamics(Q, QD, 0.0)
        one = np.array([robot.forward_dynamics(Q[b], QD[b], 0.0) for b in (0, 150, 299)])
        np.testing.assert_allclose(batch[[0, 150, 299]], one, rtol=1e-14, atol=0)


def test_rotational_levels_integrate_to_rounding():
    """The fast evaluator sums a section's cross-sections at 7, 8, … 14 Gauss–Legendre
    nodes, chosen by |κ_i| (ROTATION_LEVELS); the point-wise model at all 16. With the
    backbone's rotational inertia scaled up 1e9 (so that it dominates), the two
    rotational parts of M and h (each evaluator's terms less its terms without the
    rotational energy; the disks' inertia scaled alike) agree to 2e-13 relative just
    below and just above each level's limit (where the next level takes over) and at
    5.5 rad (16 nodes)."""
    from hrcr.dynamics.model import ROTATION_LEVELS, batch_terms

    robot = exact_robot(2, "curvature")
    big = 1e9
    A = robot.arrays
    # the backbone's nodes and the disks (point sums at the same places in both)
    A = A._replace(pts_ib=A.pts_ib * big, pts_ia=A.pts_ia * big)
    # the levels as packed: numpy's nodes and weights mapped to [0, 1], then all 16
    levels = [*ROTATION_LEVELS, (16, np.inf)]
    np.testing.assert_array_equal(A.rot_lv, np.array(levels, dtype=float))
    for v, (n, _) in enumerate(levels):
        x, w = np.polynomial.legendre.leggauss(n)
        np.testing.assert_allclose(A.rot_s[v, :n], 0.5 * (x + 1.0), rtol=0, atol=1e-16)
        np.testing.assert_allclose(A.rot_w[v, :n], 0.5 * w, rtol=0, atol=1e-16)
    A0 = A._replace(rot_exact=0)
    rng = np.random.default_rng(12)
    mags = [f * lim for _, lim in ROTATION_LEVELS for f in (0.97, 1.03)] + [5.5]
    for mag in mags:
        B = 64
        ang = rng.uniform(0.0, 2.0 * np.pi, (B, 2))
        Q = np.empty((B, 4))
        Q[:, 0::2] = mag * np.cos(ang)
        Q[:, 1::2] = mag * np.sin(ang)
        QD = rng.normal(size=Q.shape) * 3.0
        parts = []
        for want_c in (False, True):
            M, h, _, _, _ = batch_terms(Q, QD, A, want_c)
            M0, h0, _, _, _ = batch_terms(Q, QD, A0, want_c)
            parts.append((M - M0, h - h0))
        (Mf, hf), (Mp, hp) = parts
        for b in range(B):
            sc = np.abs(Mp[b]).max()
            np.testing.assert_allclose(Mf[b], Mp[b], rtol=0, atol=2e-13 * sc, err_msg=mag)
            np.testing.assert_allclose(hf[b], hp[b], rtol=0,
                                       atol=2e-13 * np.abs(hp[b]).max(), err_msg=mag)


def test_fast_and_quadrature_evaluators_agree_term_by_term(n_sections, rng, make_q):
    """The paper model's two evaluators — exact arc-length moments (eval_fast_ws: M, h, G,
    PE for the simulator) and Gauss–Legendre points (eval_model_ws, which also gives C) —
    agree for every term to rounding (16 nodes are exact for |θ| ≤ 2π)."""
    from hrcr.dynamics.model import batch_terms

    robot = hrcr.ContinuumRobot.paper(n_sections)
    Q = make_q(rng, n_sections, batch=(20,))
    QD = rng.normal(size=Q.shape)
    fast = batch_terms(Q, QD, robot.arrays, False)
    quad = batch_terms(Q, QD, robot.arrays, True)
    for k, name in ((0, "M"), (1, "h"), (2, "G"), (4, "PE")):
        scale = np.abs(fast[k]).max()
        np.testing.assert_allclose(quad[k], fast[k], rtol=0, atol=1e-13 * scale, err_msg=name)
    np.testing.assert_allclose(np.einsum("bij,bj->bi", quad[3], QD), fast[1], rtol=0,
                               atol=1e-13 * np.abs(fast[1]).max())


def test_christoffel_matrix_transforms_with_the_coordinates(n_sections, rng, make_q, fd):
    """C_a = Jᵀ C_κ J + Jᵀ M_κ J̇ for the Christoffel forms of the same Lagrangian (exact
    KE), J = ∂κ/∂q; J̇ by 4th-order differences (h = 1e-3, error ~1e-12)."""
    ra = exact_robot(n_sections, "angles")
    rk = exact_robot(n_sections, "curvature")
    q = make_q(rng, n_sections, theta=(0.1, 2.5))
    qd = rng.normal(size=q.size)
    J = kin.curvature_jacobian(q)
    Jd = fd.first(kin.curvature_jacobian, q, qd, 1e-3)
    k, kd = kin.to_curvature(q), J @ qd
    ref = J.T @ rk.coriolis_matrix(k, kd) @ J + J.T @ rk.mass_matrix(k) @ Jd
    Ca = ra.coriolis_matrix(q, qd)
    np.testing.assert_allclose(Ca, ref, rtol=0, atol=1e-9 * np.abs(ref).max())


def test_cable_map_is_regular_at_straight_in_curvature_coordinates():
    """l = l_i − α(κx cos β + κy sin β) is linear in κ: its Jacobian is constant, the
    allocation at κ = 0 is exact (in angles it is 'singular'), and τ = −Jᵀf there."""
    from dataclasses import replace

    from hrcr.actuation import allocate

    p = replace(hrcr.params.paper_consistent(2), rotational_ke="exact")
    rk = hrcr.ContinuumRobot(p, coordinates="curvature")
    ra = hrcr.ContinuumRobot(p)
    rng = np.random.default_rng(5)
    J0 = rk.cable_jacobian(np.zeros(4))
    np.testing.assert_array_equal(J0, rk.cable_jacobian(rng.normal(0, 0.5, 4)))
    tau = rng.normal(0, 0.05, 4)
    a = allocate(rk, np.zeros(4), tau, f_min=1.0)
    assert a.status == "exact" and np.all(a.tensions >= 1.0 - 1e-12)
    np.testing.assert_allclose(rk.cable_torque(np.zeros(4), a.tensions), tau, atol=1e-12)
    np.testing.assert_allclose(-J0.T @ a.tensions, tau, atol=1e-12)
    assert allocate(ra, np.zeros(4), tau, f_min=1.0).status == "singular"
    # the same cables in both coordinates: lengths agree through the conversion
    q = np.array([0.4, 0.3, 0.7, -0.9])
    np.testing.assert_allclose(rk.cable_lengths(ra.to_curvature(q)), ra.cable_lengths(q),
                               atol=1e-14)
