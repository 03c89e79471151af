"""The Cosserat-rod statics reference (hrcr.cosserat) and arcs per section (hrcr.params).

Physics with known answers: cables alone make PCC exact (the bending moment is constant
within a section); a light cantilever follows the small-deflection beam formulas; the
answer does not depend on the solver's tolerances; k arcs per section converge to the
rod.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import hrcr
from hrcr.cosserat import compare_pcc, static_shape
from hrcr.params import paper_consistent, robot_from_dict, robot_to_dict, split_section
from hrcr.statics import equilibrium


def robot_of(n: int, *, gravity=(0.0, 0.0, 0.0), arcs: int = 1, **sec) -> hrcr.ContinuumRobot:
    p = paper_consistent(n)
    secs = tuple(replace(s, **sec) for s in p.sections)
    p = replace(p, sections=secs, gravity=gravity)
    return hrcr.ContinuumRobot(p.with_arcs(arcs) if arcs > 1 else p)


# --- arcs per section ------------------------------------------------------------------------


@pytest.mark.parametrize("k", [1, 2, 5, 10])
def test_split_section_shares_length_disks_and_stiffness(k):
    sec = paper_consistent(1).sections[0]
    arcs = split_section(sec, k)
    assert len(arcs) == k
    assert sum(a.length for a in arcs) == pytest.approx(sec.length, abs=1e-15)
    starts = np.concatenate([[0.0], np.cumsum([a.length for a in arcs])[:-1]])
    disks = [s0 + x for s0, a in zip(starts, arcs, strict=True) for x in a.disk_positions]
    np.testing.assert_allclose(disks, sec.disk_positions, atol=1e-15)
    # series springs: Σ 1/k_arc = 1/k_section (EI/l_arc each)
    assert sum(1 / a.stiffness for a in arcs) == pytest.approx(1 / sec.stiffness, rel=1e-14)
    assert sum(a.mass for a in arcs) == pytest.approx(sec.mass, rel=1e-14)
    if k == sec.n_disks:  # one arc per disk interval, each ending at a disk
        assert all(a.n_disks == 1 and a.disk_positions[0] == pytest.approx(a.length)
                   for a in arcs)


def test_arcs_mapping_cables_and_file_round_trip():
    p = paper_consistent(2, arcs_per_section=5)
    assert p.n_sections == 10 and p.n_physical_sections == 2
    assert p.section_of_arc == (0,) * 5 + (1,) * 5
    assert p.arc_ends == (4, 9) and p.arcs_per_section == (5, 5)
    assert robot_from_dict(robot_to_dict(p)).sections == p.sections
    assert robot_to_dict(p)["sections"][0]["arcs"] == 5
    robot = hrcr.ContinuumRobot(p)
    assert robot.n_cables == 6 and robot.n_q == 20
    cab = robot.cable_arrays("paper")
    assert cab.sec.tolist() == [4] * 3 + [9] * 3 and cab.first.tolist() == [0] * 3 + [5] * 3
    assert robot.cable_arrays("through").first.tolist() == [0] * 6
    with pytest.raises(ValueError, match="arc_map"):
        replace(p, arc_map=(0, 1) * 5)
    # without arcs the map is not stored: replacing the sections stays valid
    one = paper_consistent(2)
    assert one.arc_map is None and replace(one, sections=one.sections[:1]).section_of_arc == (0,)
    with pytest.raises(ValueError, match="not split_section"):
        replace(p, sections=(replace(p.sections[0], cable_distance=0.03),) + p.sections[1:])


def test_arcs_keep_the_cable_only_shape_exact():
    """Cables alone bend every arc of a section by the same moment: k arcs give the
    one-arc shape, tip and cable lengths."""
    f = [3.0, 0.5, 1.0, 0.2, 2.0, 0.7]
    one = robot_of(2)
    e1 = equilibrium(one, f)
    for k in (2, 5):
        rk = robot_of(2, arcs=k)
        ek = equilibrium(rk, f)
        np.testing.assert_allclose(ek.tip, e1.tip, atol=1e-12)
        np.testing.assert_allclose(rk.physical_section_tips(ek.q), one.section_tips(e1.q),
                                   atol=1e-12)
        np.testing.assert_allclose(rk.cable_lengths(ek.q), one.cable_lengths(e1.q), atol=1e-12)


# --- Cosserat against PCC and beam theory -------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2])
@pytest.mark.parametrize("routing", ["through", "paper"])
def test_cables_alone_pcc_is_exact(n, routing):
    """No gravity: the tendons' moment is constant in each section, so the rod's shape is
    constant curvature and PCC is exact (mixed tensions, staggered holes, through routing
    where distal tendons cross proximal sections)."""
    robot = robot_of(n, hole_angle=None)
    rng = np.random.default_rng(7 + n)
    for _ in range(2):
        f = rng.uniform(0.0, 4.0, robot.n_cables)
        shape = static_shape(robot, f, routing=routing)
        eq = equilibrium(robot, f, routing=routing)
        assert np.linalg.norm(shape.tip - eq.tip) < 1e-9
        assert np.abs(shape.curvature[:, 2]).max() < 1e-9  # no twist
    # the curvature is f α / EI for one cable pulled alone
    f = np.zeros(robot.n_cables)
    f[0] = 2.0
    sec = robot.params.sections[0]
    EI = sec.backbone.bending_stiffness + sec.n_cables * sec.cable.bending_stiffness
    shape = static_shape(robot, f, routing=routing)
    kappa = np.hypot(shape.curvature[:, 0], shape.curvature[:, 1])
    np.testing.assert_allclose(kappa[shape.s < sec.length - 1e-12], 2.0 * sec.cable_distance / EI,
                               rtol=1e-12)


def test_arcs_do_not_change_the_rod():
    f = [1.0, 0.0, 2.0]
    a = static_shape(robot_of(1, gravity=(-2.0, 0.0, 0.0)), f)
    b = static_shape(robot_of(1, gravity=(-2.0, 0.0, 0.0), arcs=5), f)
    assert np.linalg.norm(a.tip - b.tip) < 1e-10


def test_tip_compliance_is_symmetric_and_above_pcc():
    """Finite differences of the rod's tip under small tip forces, at a 3D cable-only
    equilibrium where PCC is exact: the compliance is symmetric (the tendon loads are
    conservative, V = U + Σ f_c l_c − F·x) and, PCC being the rod restricted to
    constant-curvature shapes (a Ritz subspace of the same energy), C_rod − C_PCC is
    positive semi-definite."""
    from hrcr.statics import compliance

    robot = robot_of(2, hole_angle=None)
    f = [2.0, 0.3, 1.0, 0.5, 1.5, 0.2]
    eq = equilibrium(robot, f)
    h = 1e-5  # central differences: the asymmetry they leave is O(h²), 1e-6 m/N here
    C = np.empty((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        C[:, j] = (static_shape(robot, f, tip_force=e).tip
                   - static_shape(robot, f, tip_force=-e).tip) / (2 * h)
    scale = np.abs(C).max()
    np.testing.assert_allclose(C, C.T, atol=1e-6 * scale)
    gap = np.linalg.eigvalsh(0.5 * (C + C.T) - compliance(robot, eq.q, f))
    assert gap.min() > -1e-6 * scale
    assert gap.max() > 1e-3 * scale  # the rod is softer than PCC under a tip load


@pytest.mark.parametrize("load", ["uniform", "tip"])
def test_light_cantilever_matches_beam_theory(load):
    """Massless disks, small deflection (δ/l ≈ 2 %, where the geometric nonlinearity is
    ~1e-4 of δ): w l⁴/8EI under the rod's own weight, P l³/3EI under a tip force."""
    sec = paper_consistent(1).sections[0]
    EI = sec.backbone.bending_stiffness + sec.n_cables * sec.cable.bending_stiffness
    L = sec.length
    if load == "uniform":
        g = 4.0
        robot = robot_of(1, gravity=(-g, 0.0, 0.0), disk_mass=0.0)
        w = sec.backbone.line_density * g
        expect, shape = w * L**4 / (8 * EI), static_shape(robot, 0.0)
    else:
        P = 2e-3
        robot = robot_of(1, disk_mass=0.0)
        expect, shape = P * L**3 / (3 * EI), static_shape(robot, 0.0, tip_force=[-P, 0, 0])
    assert 0.01 < expect / L < 0.03
    assert -shape.tip[0] == pytest.approx(expect, rel=5e-3)
    assert shape.converged and shape.relative_residual < 1e-9


def test_tightening_the_tolerances_changes_the_tip_by_less_than_1e_9_m():
    robot = robot_of(1, gravity=(-9.81, 0.0, 0.0))
    f = [1.5, 0.2, 0.4]
    a = static_shape(robot, f, tip_force=[0.0, 0.01, 0.0])
    b = static_shape(robot, f, tip_force=[0.0, 0.01, 0.0], rtol=1e-13, tol=1e-13)
    assert a.converged and b.converged
    assert np.linalg.norm(a.tip - b.tip) < 1e-9


def test_heavy_cantilever_converges_with_arcs():
    """The paper's two-section robot (consistent backbone) under its own weight: one arc
    per section is over 10 % of the length off the rod, one arc per disk interval below
    1 %, and the error falls with every refinement."""
    c = compare_pcc(paper_consistent(2), 0.0, arcs=(1, 2, 5, 10))
    e = c.errors_percent
    assert e[0] > 10.0 and e[2] < 1.0
    assert np.all(np.diff(e) < 0)
    assert c.cosserat.converged
    # the curvature falls from the base to the free tip
    kappa = np.hypot(c.cosserat.curvature[:, 0], c.cosserat.curvature[:, 1])
    assert kappa[0] > 8.0 and kappa[-1] < 1e-6


# --- for users -------------------------------------------------------------------------------


def test_cli_validate_json(capsys, tmp_path):
    import json

    from hrcr.cli import main

    assert main(["validate", "--sections", "1", "--tensions-N", "1.0,0,0", "--table", "1,5",
                 "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["arcs_per_section"] for r in out["rows"]] == [1, 5]
    assert out["rows"][1]["error_mm"] < out["rows"][0]["error_mm"]
    assert (tmp_path / "validate.png").stat().st_size > 0
    assert main(["validate", "--sections", "1", "--tensions-N", "1,2", "--no-figures"]) == 2
    assert "--tensions-N has 2 values" in capsys.readouterr().err


def test_report_section_says_which_preset_and_shows_the_table():
    from hrcr.report import Report, _pcc_accuracy_section

    d = {"preset": "paper_consistent(2)", "length_m": 1.0, "base_curvature_rad_m": 12.4,
         "rows": [{"arcs_per_section": 1, "error_mm": 100.6, "error_percent_of_length": 10.06},
                  {"arcs_per_section": 5, "error_mm": 5.42, "error_percent_of_length": 0.54}]}
    rep = Report("t")
    _pcc_accuracy_section(rep, d)
    md = rep.markdown()
    assert "How good is PCC for this robot" in md and "paper_consistent(2)" in md
    assert "100.60" in md and "0.54" in md


def test_readme_block_on_pcc_runs(capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S)
                 if "compare_pcc" in b)
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    assert ns["cmp"].errors_percent[0] > 10 and "arcs/section" in capsys.readouterr().out


def test_equilibrium_knows_its_arcs():
    robot = hrcr.ContinuumRobot(paper_consistent(1, arcs_per_section=5))
    eq = equilibrium(robot, [1.0, 0.0, 0.0])
    assert eq.section_of_arc == (0,) * 5 and eq.to_dict()["section_of_arc"] == [0] * 5


def test_fine_arcs_equilibrium_is_stable():
    """Ten arcs per section: the distal arcs are nearly straight and their φ stiffness
    (~θ²) is small but positive; the equilibrium is still a minimum of the potential."""
    eq = equilibrium(hrcr.ContinuumRobot(paper_consistent(2, arcs_per_section=10)), 0.0)
    assert eq.hessian_eigenvalues[0] > 0 and eq.stable


# --- a plant finer than the controller's model -----------------------------------------------


def test_fine_plant_and_one_arc_model_maps():
    """The k-arc plant in the model's shape: the tips, cable lengths and virtual work of
    the cables agree, so a one-arc controller's command reaches the plant unchanged."""
    from hrcr.fidelity import (
        model_configuration,
        model_velocity,
        plant_configuration,
        plant_torque,
    )

    plant = hrcr.ContinuumRobot(paper_consistent(2, arcs_per_section=5))
    model = hrcr.ContinuumRobot(paper_consistent(2))
    rng = np.random.default_rng(3)
    qm = np.deg2rad([40.0, 30.0, 60.0, -45.0])
    qp = plant_configuration(plant, model, qm)
    np.testing.assert_allclose(plant.physical_section_tips(qp), model.section_tips(qm),
                               atol=1e-14)
    np.testing.assert_allclose(plant.cable_lengths(qp), model.cable_lengths(qm), atol=1e-14)
    np.testing.assert_allclose(model_configuration(plant, model, qp), qm, atol=1e-12)
    qdm = rng.normal(size=4)
    E = plant_configuration(plant, model, np.eye(4)).T  # the linear split map, (20, 4)
    np.testing.assert_allclose(model_velocity(plant, model, qp, E @ qdm), qdm, atol=1e-10)
    f = np.array([4.0, 1.0, 1.0, 3.0, 1.0, 2.0])
    tau_m = model.cable_torque(qm, f)
    tau_p, fa = plant_torque(plant, model, qp, qm, tau_m)
    np.testing.assert_allclose(model.cable_torque(qm, fa), tau_m, atol=1e-12)
    np.testing.assert_allclose(E.T @ tau_p, tau_m, atol=1e-12)  # same virtual work


def test_twist_is_what_arcs_cannot_follow():
    """A lateral tip force on a bent, heavy section twists the rod; PCC arcs do not
    twist, so they converge to the torsionally stiff rod, not to the default one."""
    params = paper_consistent(1)
    f, F = [2.0, 0.2, 0.2], [0.0, 0.05, 0.0]
    soft = compare_pcc(params, f, F, arcs=(1, 10))
    stiff = compare_pcc(params, f, F, arcs=(1, 10), torsion=1e3 * params.sections[0].stiffness
                        * params.sections[0].length)
    assert soft.max_twist > 100 * stiff.max_twist > 0
    assert stiff.errors[1] < 0.2 * stiff.errors[0]
    assert stiff.errors[1] < soft.errors[1]


def test_literal_paper_backbone_is_refused_with_a_reason():
    from hrcr.cosserat import CosseratError

    with pytest.raises(CosseratError, match="ill-conditioned"):
        static_shape(hrcr.ContinuumRobot.paper(1), 0.0)
