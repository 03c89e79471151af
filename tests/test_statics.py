"""Statics under cable tensions and loads (hrcr.statics): physics with known answers."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hrcr
from hrcr.statics import (
    EquilibriumError,
    compliance,
    default_start,
    equilibrium,
    static_hessian,
    tensions_for,
)


def robot_of(n: int, gravity=(-9.81, 0.0, 0.0), damping=0.0) -> hrcr.ContinuumRobot:
    """paper_consistent(n) (a light 1 mm backbone) with staggered holes."""
    p = hrcr.params.paper_consistent(n)
    secs = tuple(replace(s, hole_angle=None) for s in p.sections)
    return hrcr.ContinuumRobot(replace(p, sections=secs, gravity=gravity, damping=damping))


def ei_total(sec) -> float:
    return sec.backbone.bending_stiffness + sec.n_cables * sec.cable.bending_stiffness


# --- the exact derivative --------------------------------------------------------------------


def test_hessian_is_the_derivative_of_the_residual(n_sections, rng, make_q):
    robot = robot_of(n_sections, gravity=(-3.0, 2.0, -9.0))
    f = rng.uniform(0, 5, robot.n_cables)
    loads = [(n_sections - 1, 0.3, rng.normal(size=3)), (0, 0.5, rng.normal(size=3))]
    h = 1e-5
    for q in (make_q(rng, n_sections), make_q(rng, n_sections, theta=(5.5, 6.2))):
        H, r = static_hessian(robot, q, f, loads=loads)
        fd = np.empty_like(H)
        for j in range(q.size):
            e = np.zeros(q.size)
            e[j] = h
            fd[:, j] = (static_hessian(robot, q + e, f, loads=loads)[1]
                        - static_hessian(robot, q - e, f, loads=loads)[1]) / (2 * h)
        np.testing.assert_allclose(H, fd, rtol=0, atol=1e-7 * np.abs(H).max())
        np.testing.assert_allclose(H, H.T, atol=1e-15 * np.abs(H).max())
        # the residual: G − τ_c − Σ JᵀF
        _, J, _ = hrcr.kinematics.point_jacobians(q, robot.lengths, [n_sections - 1, 0],
                                                   [0.3, 0.5])
        ref = (robot.gravity(q) - robot.cable_torque(q, f)
               - J[0].T @ loads[0][2] - J[1].T @ loads[1][2])
        np.testing.assert_allclose(r, ref, rtol=0, atol=1e-13 * np.abs(ref).max())


def test_hessian_heterogeneous(hetero_params, rng, make_q):
    robot = hrcr.ContinuumRobot(hetero_params)
    q = make_q(rng, 3)
    f = rng.uniform(0, 5, robot.n_cables)
    H, _ = static_hessian(robot, q, f, tip_force=[0.3, -0.2, 0.5])
    h = 1e-5
    fd = np.stack([(static_hessian(robot, q + h * e, f, tip_force=[0.3, -0.2, 0.5])[1]
                    - static_hessian(robot, q - h * e, f, tip_force=[0.3, -0.2, 0.5])[1])
                   / (2 * h) for e in np.eye(6)], axis=1)
    np.testing.assert_allclose(H, fd, rtol=0, atol=1e-7 * np.abs(H).max())


# --- known answers ---------------------------------------------------------------------------


@pytest.mark.parametrize("j", [0, 1, 2])
def test_one_cable_bends_a_section_to_moment_balance(j):
    """No gravity, one cable pulled with f: constant curvature with k θ = f α, i.e.
    θ = f α l / EI_total (EI_total = E_P I_P + 3 E_S I_S, the stiffness of eq. 24), bent
    toward the cable's hole (Φ = β_j)."""
    robot = robot_of(1, gravity=(0.0, 0.0, 0.0))
    sec = robot.params.sections[0]
    f = np.zeros(3)
    f[j] = 0.4
    eq = equilibrium(robot, f)
    theta = 0.4 * sec.cable_distance * sec.length / ei_total(sec)
    assert eq.q[0] == pytest.approx(theta, rel=1e-12)
    beta = robot.cable_arrays().beta[j]
    assert np.cos(eq.q[1] - beta) == pytest.approx(1.0, abs=1e-12)
    assert eq.stable and eq.relative_residual < 1e-12


def test_distal_cable_bends_both_sections_through_routing():
    """A cable of section 2 runs through section 1's disks: with ``through`` routing it
    bends both sections, each to θ_k = f α_k l_k / EI_k, in the plane of its hole; with
    the paper's routing only section 2 bends."""
    robot = robot_of(2, gravity=(0.0, 0.0, 0.0))
    f = np.zeros(6)
    f[4] = 0.3  # section 2, hole j = 1
    beta = robot.cable_arrays().beta[4]
    s1, s2 = robot.params.sections
    eq = equilibrium(robot, f)
    assert eq.q[0] == pytest.approx(0.3 * s1.cable_distance * s1.length / ei_total(s1), rel=1e-12)
    assert eq.q[2] == pytest.approx(0.3 * s2.cable_distance * s2.length / ei_total(s2), rel=1e-12)
    assert np.cos(eq.q[1] - beta) == pytest.approx(1.0, abs=1e-12)  # Φ1 = β
    assert np.cos(eq.q[3]) == pytest.approx(1.0, abs=1e-12)  # Φ2 = Φ1
    paper = equilibrium(robot, f, routing="paper")
    assert abs(paper.q[0]) < 1e-12
    assert paper.q[2] == pytest.approx(eq.q[2], rel=1e-12)


def test_paper_robot_sags_under_its_own_weight():
    """ERRATA: with Table 3 as printed and no input the robot sags to θ1 ≈ 126°, θ2 ≈ 72°."""
    eq = equilibrium(hrcr.ContinuumRobot.paper(2), np.zeros(6))
    assert abs(np.degrees(eq.q[0])) == pytest.approx(126.2, abs=0.1)
    assert abs(np.degrees(eq.q[2])) == pytest.approx(71.8, abs=0.1)
    assert eq.stable and eq.relative_residual < 1e-10


def test_random_tensions_reach_equilibrium(n_sections, rng):
    robot = robot_of(n_sections)
    for _ in range(3):
        f = rng.uniform(0.5, 6.0, robot.n_cables)
        eq = equilibrium(robot, f)
        assert eq.relative_residual <= 1e-10
        assert eq.residual <= 1e-10 * np.linalg.norm(robot.elastic(eq.q))
        np.testing.assert_allclose(eq.tip, robot.tip(eq.q))
        assert eq.iterations >= 1


def test_equilibrium_matches_damped_dynamics():
    """Under tensions, gravity and a tip force, the damped motion (robot.forward_dynamics
    with τ = τ_c + J_tipᵀF, solve_ivp) comes to rest at the computed equilibrium."""
    robot = robot_of(2, damping=0.05)
    f = np.array([3.0, 0.5, 0.5, 0.5, 2.0, 0.5])
    F = np.array([0.05, 0.1, -0.05])
    eq = equilibrium(robot, f, tip_force=F)
    assert eq.stable

    def rhs(t, y):
        q, qd = y[:4], y[4:]
        tau = robot.cable_torque(q, f) + robot.tip_jacobian(q).T @ F
        return np.concatenate([qd, robot.forward_dynamics(q, qd, tau)])

    y0 = np.concatenate([default_start(robot, f, tip_force=F), np.zeros(4)])
    sol = solve_ivp(rhs, (0.0, 120.0), y0, rtol=1e-10, atol=1e-12, method="LSODA")
    q_end = sol.y[:4, -1]
    assert np.linalg.norm(sol.y[4:, -1]) < 1e-6
    np.testing.assert_allclose(robot.tip(q_end), eq.tip, rtol=0, atol=1e-7)
    np.testing.assert_allclose(robot.section_tips(q_end), robot.section_tips(eq.q), atol=1e-7)


def test_lateral_load_on_a_straight_start_is_not_a_fake_equilibrium():
    """Equal tensions make no moment; with a lateral tip force the robot must bend (in
    (θ, φ), θ = 0 with Φ ⊥ load zeroes the residual without being an equilibrium)."""
    robot = robot_of(2, gravity=(0.0, 0.0, 0.0))
    F = np.array([0.0, 0.02, 0.0])
    eq = equilibrium(robot, np.ones(6), tip_force=F, q0=np.array([0.0, 0.0, 0.0, 0.0]))
    assert eq.stable and eq.relative_residual < 1e-10
    assert eq.tip[1] > 0.05  # bent toward the force


def test_buckling_is_reported_unstable():
    """Straight and upright under a compressive tip load: an equilibrium, stable below the
    critical load and unstable above it (the Hessian of the total potential)."""
    robot = robot_of(1, gravity=(0.0, 0.0, 0.0))
    k = robot.arrays.stiffness[0]
    L = robot.lengths[0]
    # δ²V along θ at straight: k − F·l/3 (tip height l·sinθ/θ ≈ l(1 − θ²/6))
    Fc = 3 * k / L
    for F, stable in ((0.5 * Fc, True), (2.0 * Fc, False)):
        eq = equilibrium(robot, np.zeros(3), tip_force=[0, 0, -F], q0=np.zeros(2),
                         method="newton")
        assert eq.q[0] == 0.0 and eq.stable is stable
        w = eq.hessian_eigenvalues  # k − F l/3 along θ, 0 along φ (a coordinate artefact)
        np.testing.assert_allclose(sorted([w[0], w[1]], key=abs), [0.0, k - F * L / 3],
                                   rtol=1e-9, atol=1e-15)


def test_compliance_matches_equilibrium_differences():
    robot = robot_of(2)
    f = np.array([3.0, 0.5, 0.5, 0.5, 2.0, 0.5])
    eq = equilibrium(robot, f)
    Cm = compliance(robot, eq.q, f)
    np.testing.assert_allclose(Cm, Cm.T)
    assert np.all(np.linalg.eigvalsh(Cm) > -1e-12)
    dF = 1e-4
    for a in range(3):
        F = np.zeros(3)
        F[a] = dF
        p = equilibrium(robot, f, tip_force=F, q0=eq.q).tip
        m = equilibrium(robot, f, tip_force=-F, q0=eq.q).tip
        np.testing.assert_allclose((p - m) / (2 * dF), Cm[:, a], rtol=0,
                                   atol=1e-6 * np.abs(Cm).max())


def test_tensions_for_holds_the_configuration(rng, make_q):
    robot = robot_of(2)
    q = np.array([0.9, 0.4, 0.7, -1.0])
    F = [0.0, 0.02, 0.0]
    a = tensions_for(robot, q, tip_force=F, f_min=0.5)
    assert a.status == "exact" and np.all(a.tensions >= 0.5)
    _, r = static_hessian(robot, q, a.tensions, tip_force=F)
    assert np.linalg.norm(r) <= 1e-12 * np.linalg.norm(robot.gravity(q))
    eq = equilibrium(robot, a.tensions, tip_force=F, q0=q + 0.01, method="newton")
    np.testing.assert_allclose(eq.q, q, atol=1e-9)
    # from the section tips, through the IK
    b = tensions_for(robot, tips=robot.section_tips(q), tip_force=F, f_min=0.5)
    np.testing.assert_allclose(b.tensions, a.tensions, rtol=1e-9)
    with pytest.raises(ValueError, match="exactly one of q"):
        tensions_for(robot, q, tips=robot.section_tips(q))


def test_bad_input_and_no_convergence():
    robot = robot_of(2)
    with pytest.raises(ValueError, match=r"tensions = .* is invalid: allowed range is \[0, inf\)"):
        equilibrium(robot, [-1.0, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"tensions has shape \(3,\): expected \(6,\)"):
        equilibrium(robot, [1.0, 0, 0])
    with pytest.raises(ValueError, match=r"loads\[0\]: section = 2 is invalid"):
        equilibrium(robot, 1.0, loads=[(2, 0.1, (0, 0, 1))])
    with pytest.raises(ValueError, match=r"loads\[0\]: s = 0.7 m is invalid"):
        equilibrium(robot, 1.0, loads=[(0, 0.7, (0, 0, 1))])
    with pytest.raises(EquilibriumError, match="no equilibrium found"):
        equilibrium(robot, 1.0, max_iter=0)


# --- the command and the figure --------------------------------------------------------------


def test_cli_statics_json_matches_the_library(capsys):
    import json

    from hrcr.cli import main

    args = ["statics", "--preset", "paper_consistent", "--tensions-N", "3,0.5,0.5,0.5,2,0.5",
            "--tip-load-N", "0,0.05,0", "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    robot = hrcr.ContinuumRobot.paper_consistent(2)
    eq = equilibrium(robot, [3, 0.5, 0.5, 0.5, 2, 0.5], tip_force=[0, 0.05, 0])
    assert out == json.loads(json.dumps(eq.to_dict()))
    assert out["stable"] is True and out["relative_residual"] < 1e-10


def test_cli_statics_text_and_plot(tmp_path, capsys):
    from hrcr.cli import main

    png = tmp_path / "st.png"
    assert main(["statics", "--sections", "1", "--preset", "paper_consistent",
                 "--tensions-N", "2", "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "section 1: theta =" in text and "stable" in text and f"wrote {png}" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv, msg", [
    (["--tensions-N", "1,2"], "--tensions-N has 2 values: allowed is 1 or C = 6"),
    (["--tensions-N", "a"], "--tensions-N = 'a' is invalid"),
    (["--tensions-N", "1", "--tip-load-N", "1,2"], "--tip-load-N = '1,2' is invalid: allowed "
                                                    "is 3 comma-separated numbers"),
    (["--tensions-N", "-1"], "tensions = .* N is invalid"),
])
def test_cli_statics_bad_input(argv, msg, capsys):
    import re

    from hrcr.cli import main

    assert main(["statics", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hrcr: error:") and re.search(msg, err)


def test_cable_paths_have_the_cable_lengths(rng, make_q):
    """The drawn cables are the routed cables: polyline length ≈ cable_lengths."""
    from hrcr.viz.cables import cable_paths

    robot = robot_of(3)
    q = make_q(rng, 3)
    for routing in ("through", "paper"):
        paths = cable_paths(robot, q, routing, n=400)
        got = [np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in paths]
        np.testing.assert_allclose(got, robot.cable_lengths(q, routing), rtol=0, atol=2e-6)


def test_readme_cables_block_runs():
    """The README's cables-and-statics example runs as printed."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S)
                 if "hrcr.statics" in b)
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    assert ns["a"].status == "exact" and ns["eq"].stable
    np.testing.assert_allclose(ns["a"].tau, ns["tau"], atol=1e-12)


def test_tensions_for_one_section_from_its_tip():
    robot = robot_of(1)
    q = np.array([0.8, 0.5])
    a = tensions_for(robot, tips=robot.tip(q), f_min=0.2)
    np.testing.assert_allclose(a.tensions, tensions_for(robot, q, f_min=0.2).tensions,
                               rtol=1e-9)
