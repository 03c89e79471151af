"""The symbolic derivation (hrcr.dynamics.derive): generated code is current, and the
composed model agrees with Lagrangians derived independently with SymPy (issue 2, §4).

Sources: the paper's eq. 5–6 (positions), 14, 18–20 (kinetic energy), 22–24 (potential
energy) and 26 (Lagrange's equation), with the ERRATA choices (shared/paper/ERRATA.md).
For one section the arc-length integrals are done exactly by SymPy; for two sections the
symbolic kernels (s a symbol) are summed at 24 Gauss–Legendre nodes, which is exact to
rounding for these angles. What is cross-checked: the derived kernels and their series,
the numeric composition of sections, the Coriolis terms, the cables and the rotational and
gravity terms.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import mpmath
import numpy as np
import pytest
import sympy as sp
from sympy.physics.mechanics import LagrangesMethod, dynamicsymbols

import hrcr
from hrcr import _kernels as kernels_mod
from hrcr.dynamics import _generated as gen
from hrcr.dynamics import derive
from hrcr.params import Material, paper


@pytest.fixture(scope="module")
def generated_texts() -> dict[str, str]:
    """``derive.generate_all()`` run as ``derive.main`` runs it, with PYTHONHASHSEED=0:
    SymPy's common-subexpression order follows Python's hash seed, so only that seed
    reproduces the committed files (some seconds of SymPy, in a subprocess)."""
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    src = str(Path(derive.__file__).resolve().parents[2])
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    code = ("import sys, json; from hrcr.dynamics import derive; "
            "sys.stdout.write(json.dumps({str(p): t for p, t in derive.generate_all().items()}))")
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                         capture_output=True, text=True, encoding="utf-8")
    return json.loads(out.stdout)


def test_generated_code_is_current(generated_texts):
    """Fails when hrcr/_kernels.py or hrcr/dynamics/_generated.py is stale: regenerate
    with ``python -m hrcr.dynamics.derive``."""
    assert set(generated_texts) == {str(derive.KERNELS), str(derive.GENERATED)}
    for path, text in generated_texts.items():
        assert text == Path(path).read_text(), (
            f"{path} is stale: run `python -m hrcr.dynamics.derive`"
        )


def test_kinematics_does_not_import_dynamics():
    """The shared geometry lives below both: kinematics needs nothing from dynamics/."""
    src = Path(hrcr.kinematics.__file__).read_text()
    assert "dynamics" not in "".join(ln for ln in src.splitlines() if "import" in ln)


def test_derive_main_check_and_write(tmp_path, monkeypatch, generated_texts):
    monkeypatch.setenv("PYTHONHASHSEED", "0")  # main() would re-run itself in a subprocess
    targets = {tmp_path / Path(p).name: t for p, t in generated_texts.items()}
    monkeypatch.setattr(derive, "generate_all", lambda: targets)
    for target in targets:
        target.write_text("# stale\n")
    assert derive.main(["--check"]) == 1
    assert derive.main([]) == 0
    for target, text in targets.items():
        assert target.read_text() == text
    assert derive.main(["--check"]) == 0


def test_point_kernel_is_eq5():
    """The derived position s·[cosφ F(x), sinφ F(x), G(x)], x = sθ/l, is eq. 5:
    r·[cosφ(1 − cos θ_s), sinφ(1 − cos θ_s), sin θ_s] with r = l/θ, θ_s = sθ/l."""
    th, ph, s, l, x = sp.symbols("theta phi s l x", real=True)
    p, _, _ = derive.point_kernel()
    sub = {sp.Symbol("f0"): (1 - sp.cos(x)) / x, sp.Symbol("g0"): sp.sin(x) / x}
    r, ts = l / th, s * th / l
    eq5 = [r * sp.cos(ph) * (1 - sp.cos(ts)), r * sp.sin(ph) * (1 - sp.cos(ts)), r * sp.sin(ts)]
    for a in range(3):
        assert sp.simplify(p[a].subs(sub).subs(x, s * th / l) - eq5[a]) == 0


# --- independent SymPy models --------------------------------------------------------------


def _rz(a):
    return sp.Matrix([[sp.cos(a), -sp.sin(a), 0], [sp.sin(a), sp.cos(a), 0], [0, 0, 1]])


def _ry(a):
    return sp.Matrix([[sp.cos(a), 0, sp.sin(a)], [0, 1, 0], [-sp.sin(a), 0, sp.cos(a)]])


def _eq5(th, ph, s, l):
    """Eq. 5 with r = l/θ (closed form, θ ≠ 0)."""
    r, ts = l / th, th * s / l
    return sp.Matrix([r * sp.cos(ph) * (1 - sp.cos(ts)), r * sp.sin(ph) * (1 - sp.cos(ts)),
                      r * sp.sin(ts)])


def _rot_inertia(sec):
    """Constant rotational terms of eq. 14/20 as printed: ½∫ρI[(sθ̇/l)² + φ̇²]ds with
    ρI = ρ_P I_P + n_c ρ_S I_S, and ½ I_D Σ_k [(s_kθ̇/l)² + φ̇²]: (M_θθ, M_φφ)."""
    rho_i = sec.backbone.density * sec.backbone.second_moment + (
        sec.n_cables * sec.cable.density * sec.cable.second_moment
    )
    s = sp.Symbol("s")
    L = sp.nsimplify(sec.length)
    m_tt = rho_i * sp.integrate((s / L) ** 2, (s, 0, L)) + sec.disk_inertia * sum(
        (sp.nsimplify(sk) / L) ** 2 for sk in sec.disk_positions
    )
    m_pp = rho_i * L + sec.disk_inertia * sec.n_disks
    return float(m_tt), float(m_pp)


# θ on both sides of the kernels' series/closed-form switches, near 0, past π and 2π
_THETAS_N1 = (1e-3, 0.05, 0.3, kernels_mod.SERIES_RADIUS - 1e-9, 1.3,
              getattr(gen, "MOMENT_RADIUS", 2.0) - 1e-3, getattr(gen, "MOMENT_RADIUS", 2.0) + 1e-3,
              -2.2, 3.0, 5.5, 6.5)


def test_one_section_exact_lagrangian(rng):
    """N = 1, exact: the backbone's kinetic energy ½λ∫₀ˡ|v(s)|²ds (eq. 14 with cables
    part 1, λ = ρ_P A_P + 3ρ_S A_S) and its gravity potential −ρ_P A_P∫₀ˡ g·x ds (eq. 22) are
    integrated in closed form by SymPy from eq. 5; disks (eq. 20, 23), cables part 2
    (eq. 18–19), the printed rotational terms and eq. 24 are added; Lagrange's equations
    (eq. 26) come from sympy.physics.mechanics.LagrangesMethod and are evaluated with
    40-digit mpmath (the closed forms cancel badly near θ = 0). Tilted gravity."""
    params = replace(paper(1), gravity=(-3.0, 2.0, -9.0))
    sec = params.sections[0]
    L = sp.nsimplify(sec.length)
    a, b, c, d, s = sp.symbols("a b c d s", real=True)
    p = _eq5(a, b, s, L)
    v = p.diff(a) * c + p.diff(b) * d
    g = sp.Matrix(params.gravity)
    line = sec.backbone.line_density + sec.n_cables * sec.cable.line_density
    ke = line / 2 * sp.integrate(sp.expand(sp.simplify((v.T * v)[0])), (s, 0, L))
    pe = -sec.backbone.line_density * sp.integrate((g.T * p)[0], (s, 0, L))
    for sk in map(sp.nsimplify, sec.disk_positions):
        vk = v.subs(s, sk)
        ke += sec.disk_mass * (vk.T * vk)[0] / 2
        pe -= sec.disk_mass * (g.T * p.subs(s, sk))[0]

    th, ph = dynamicsymbols("theta phi")
    t = dynamicsymbols._t
    thd, phd = th.diff(t), ph.diff(t)
    rep = {a: th, b: ph, c: thd, d: phd}
    KE, PE = ke.subs(rep), pe.subs(rep)
    m_tt, m_pp = _rot_inertia(sec)
    KE += (m_tt * thd**2 + m_pp * phd**2) / 2
    m_s = sec.cable.line_density * sec.length
    for off in sec.cable_offsets:
        lc = sec.length - sec.cable_distance * th * sp.cos(off - ph)  # eq. 18, Σφ = φ1
        KE += m_s * lc.diff(t) ** 2 / 2
    PE += (sec.backbone.bending_stiffness + 3 * sec.cable.bending_stiffness) / (2 * L) * th**2
    lm = LagrangesMethod(KE - PE, [th, ph])
    lm.form_lagranges_equations()
    f = sp.lambdify([th, ph, thd, phd], [lm.mass_matrix, lm.forcing, PE], modules="mpmath")

    robot = hrcr.ContinuumRobot(params)
    for theta in _THETAS_N1:
        q = np.array([theta, rng.uniform(-np.pi, np.pi)])
        qd = rng.normal(size=2)
        with mpmath.workdps(40):
            M_ref, F_ref, pe_ref = f(*(mpmath.mpf(float(x)) for x in (*q, *qd)))
            M_ref = np.array(M_ref.tolist(), dtype=float)
            F_ref = np.array(F_ref.tolist(), dtype=float).ravel()
            pe_ref = float(pe_ref)
        M = robot.mass_matrix(q)
        np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-14 * np.abs(M_ref).max(),
                                   err_msg=f"theta={theta}")
        np.testing.assert_allclose(robot.coriolis(q, qd) + robot.gravity(q), -F_ref, rtol=0,
                                   atol=1e-14 * np.abs(F_ref).max(), err_msg=f"theta={theta}")
        assert robot.potential_energy(q) == pytest.approx(pe_ref, rel=1e-14)
        np.testing.assert_allclose(robot.forward_dynamics(q, qd, 0.0),
                                   np.linalg.solve(M_ref, F_ref), rtol=1e-9)


def _two_section_params():
    """Two different sections: lengths 0.5 / 0.35 m, 5 / 3 disks, different materials and
    cable distances; tilted gravity, cables in gravity."""
    s0 = paper(1).sections[0]
    bb = Material(youngs_modulus=70e9, density=2700.0, area=4.0e-4, second_moment=7.2e-13)
    s1 = replace(s0, length=0.35, n_disks=3, disk_spacing=0.1, cable_distance=0.015,
                 disk_mass=0.02, disk_inertia=1e-6, backbone=bb)
    return replace(paper(1), sections=(s0, s1), gravity=(-3.0, 2.0, -9.0),
                   cables_in_gravity=True)


def test_two_section_composition_symbolic(rng):
    """N = 2: section-2 points as the symbolic product T1(q)·[eq. 5; 1] (eq. 6) with the
    arc length s a symbol, differentiated twice with SymPy; evaluated at 24 Gauss–Legendre
    nodes (exact to rounding here) and at the disks. M = Σ m JᵀJ + cables (eq. 18–19) +
    rotational constants; ∂M/∂q from the symbolic second derivatives; the Coriolis matrix
    from the Christoffel symbols of that ∂M; G = ∂PE/∂q from the symbolic Jacobians.
    Nothing of the model's frame propagation, moments or J̇ is reused."""
    params = _two_section_params()
    robot = hrcr.ContinuumRobot(params)
    n = 4
    q = sp.symbols("q0:4", real=True)
    s = sp.Symbol("s", real=True)
    g = np.array(params.gravity)
    xi, wi = np.polynomial.legendre.leggauss(24)

    T = sp.eye(4)
    kernels, points = [], []
    cable_exprs, cable_m = [], []
    for i, sec in enumerate(params.sections):
        th, ph, L = q[2 * i], q[2 * i + 1], sec.length
        x = (T * _eq5(th, ph, s, L).col_join(sp.Matrix([1])))[:3, 0]
        J = x.jacobian(q)
        kernels.append(sp.lambdify([q, s], [x, J, [J.diff(qk) for qk in q]], cse=True))
        line = sec.backbone.line_density + sec.n_cables * sec.cable.line_density
        line_g = sec.backbone.line_density + sec.n_cables * sec.cable.line_density * (
            params.cables_in_gravity)
        pts = [(0.5 * L * (x_ + 1), 0.5 * L * w * line, 0.5 * L * w * line_g)
               for x_, w in zip(xi, wi, strict=True)]
        pts += [(sk, sec.disk_mass, sec.disk_mass) for sk in sec.disk_positions]
        points.append(pts)
        Phi = sum(q[1 : 2 * i + 2 : 2])
        for off in sec.cable_offsets:
            lc = sec.length - sec.cable_distance * th * sp.cos(off - Phi)  # eq. 18
            cable_exprs.append((sp.Matrix([lc]).jacobian(q), sp.hessian(lc, q)))
            cable_m.append(sec.cable.line_density * sec.length)
        Ti = (_rz(ph) * _ry(th)).row_join(_eq5(th, ph, L, L)).col_join(sp.Matrix([[0, 0, 0, 1]]))
        T = T * Ti
    f_cab = sp.lambdify([q], cable_exprs, cse=True)
    rot = np.array([v for sec in params.sections for v in _rot_inertia(sec)])
    stiff = np.array([sec.stiffness for sec in params.sections])

    for qv in (np.array([1.0, 0.3, 0.6, -2.0]), np.array([-2.5, -2.0, 0.2, 1.0]),
               np.array([0.4, 3.0, -1.7, 0.1]), np.array([2.9, -0.7, 2.2, 2.6])):
        qd = rng.normal(size=n)
        M = np.diag(rot).astype(float)
        dM = np.zeros((n, n, n))  # [i, j, k] = ∂_k M_ij
        G = np.zeros(n)
        pe = 0.0
        for kern, pts in zip(kernels, points, strict=True):
            for s_k, m, mg in pts:
                x, J, H = kern(qv, s_k)
                x, J = np.array(x, float).ravel(), np.array(J, float)
                H = np.array([np.array(h, float) for h in H])
                M += m * J.T @ J
                for k in range(n):
                    dM[:, :, k] += m * (H[k].T @ J + J.T @ H[k])
                G -= mg * J.T @ g
                pe -= mg * g @ x
        for (grad, hess), m in zip(f_cab(qv), cable_m, strict=True):
            grad, hess = np.array(grad, float).ravel(), np.array(hess, float)
            M += m * np.outer(grad, grad)
            for k in range(n):
                dM[:, :, k] += m * (np.outer(hess[:, k], grad) + np.outer(grad, hess[:, k]))
        G[0::2] += stiff * qv[0::2]
        pe += 0.5 * np.sum(stiff * qv[0::2] ** 2)
        Gam = 0.5 * (dM + np.transpose(dM, (0, 2, 1)) - np.transpose(dM, (2, 0, 1)))
        C = Gam @ qd
        h = C @ qd

        np.testing.assert_allclose(robot.mass_matrix(qv), M, rtol=0, atol=1e-14 * np.abs(M).max())
        np.testing.assert_allclose(robot.coriolis_matrix(qv, qd), C, rtol=0,
                                   atol=1e-13 * np.abs(C).max())
        np.testing.assert_allclose(robot.coriolis(qv, qd), h, rtol=0,
                                   atol=1e-13 * np.abs(h).max())
        np.testing.assert_allclose(robot.gravity(qv), G, rtol=0, atol=1e-13 * np.abs(G).max())
        assert robot.potential_energy(qv) == pytest.approx(pe, rel=1e-13, abs=1e-14)
        assert robot.kinetic_energy(qv, qd) == pytest.approx(0.5 * qd @ M @ qd, rel=1e-13)
        np.testing.assert_allclose(robot.forward_dynamics(qv, qd, 0.0),
                                   np.linalg.solve(M, -h - G), rtol=1e-9)
