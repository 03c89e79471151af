"""Robot description: Table 3 preset, validation errors and TOML I/O (issue 2, §2).

Source of the Table 3 values: the paper's Table 3 (shared/paper/continuum-manipulator-
paper.txt) with the ERRATA choices (E_S = E_P, gravity as eq. 22 is printed), and the
``params`` block of tests/data/reference_values.json (copy of shared/paper/
reference-values.json).
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import replace

import numpy as np
import pytest
import tomli_w

import hrcr
from hrcr.params import (
    Material,
    RobotParams,
    Section,
    allowed_range,
    load_robot,
    paper,
    paper_consistent,
    save_robot,
)

# --- presets -------------------------------------------------------------------------------


def test_paper_matches_table3_and_reference_params(reference):
    ref = reference["params"]
    p = paper()
    assert p.n_sections == 2
    for sec, L in zip(p.sections, (ref["L1"], ref["L2"]), strict=True):
        assert sec.length == L == 0.5
        assert sec.cable_distance == ref["alpha"] == 0.02
        assert sec.backbone.youngs_modulus == ref["E_P"] == 65e9
        assert sec.cable.youngs_modulus == ref["E_S"] == 65e9  # ERRATA: E_S = E_P
        assert sec.backbone.density == ref["rho_P"] == 5000.0
        assert sec.cable.density == ref["rho_S"] == 5000.0
        assert sec.backbone.area == ref["A_P"] == 28.26e-4  # as printed (see ERRATA)
        assert sec.backbone.second_moment == ref["I_P"] == 5.15e-14
        assert sec.cable.area == ref["A_S"] == 7.85e-7
        assert sec.cable.second_moment == ref["I_S"] == 4.91e-14
        assert sec.disk_inertia == ref["I_D"] == 3.48e-7
        assert sec.disk_spacing == ref["h"] == 0.1
        assert sec.disk_mass == ref["m_D"] == 0.01
        assert sec.n_disks == ref["n_disks"] == 5
        assert sec.n_cables == len(ref["cable_offsets_deg"]) == 3
        np.testing.assert_allclose(np.degrees(sec.cable_offsets), ref["cable_offsets_deg"])
        # ERRATA: 5 disks at s = k·h, k = 1..5, the last one at the tip.
        np.testing.assert_allclose(sec.disk_positions, [0.1, 0.2, 0.3, 0.4, 0.5])
    # eq. 22 as printed: PE = +m·g·x0  <=>  g = (−9.81, 0, 0) with PE = −m·(g·x)
    assert p.gravity == (-ref["g"] * ref["gpe_sign"], 0.0, 0.0)
    assert p.cables_in_gravity is ref["sb_in_gravity"] is False
    assert p.damping == 0.0


def test_paper_derived_quantities():
    sec = paper().sections[0]
    # eq. 24, second line: k = (E_P I_P + 3 E_S I_S)/l
    k = (65e9 * 5.15e-14 + 3 * 65e9 * 4.91e-14) / 0.5
    assert sec.stiffness == pytest.approx(k, rel=1e-15)
    assert k == pytest.approx(0.025844, rel=1e-12)
    # ERRATA: the backbone weighs 7.07 kg per section
    assert sec.backbone.line_density * sec.length == pytest.approx(7.065, rel=1e-12)
    assert sec.mass == pytest.approx(7.065 + 3 * 5000 * 7.85e-7 * 0.5 + 5 * 0.01, rel=1e-12)
    assert hrcr.ContinuumRobot.paper().mass == pytest.approx(2 * sec.mass, rel=1e-15)


def test_paper_consistent_backbone():
    p = paper_consistent(3)
    assert p.n_sections == 3
    bb = p.sections[0].backbone
    assert bb.area == 8.04e-7
    # a 1.01 mm rod: A = πd²/4 and I = πd⁴/64 give the same diameter (to 3 digits)
    d_from_A = math.sqrt(4 * bb.area / math.pi)
    d_from_I = (64 * bb.second_moment / math.pi) ** 0.25
    assert d_from_A == pytest.approx(d_from_I, rel=2e-3)
    assert replace(p.sections[0], backbone=paper().sections[0].backbone) == paper().sections[0]


@pytest.mark.parametrize("n", [1, 2, 3, 5, 10])
def test_paper_n_sections(n):
    p = paper(n)
    assert p.n_sections == n
    assert all(s == paper().sections[0] for s in p.sections)
    r = hrcr.ContinuumRobot.paper(n_sections=n)
    assert (r.n_sections, r.n_q) == (n, 2 * n)
    assert r.params == p
    assert paper().with_sections(n) == p


def test_damping_vector():
    p = replace(paper(2), damping=0.5)
    assert p.damping_vector == (0.5,) * 4
    p = replace(paper(2), damping=(0.1, 0.2, 0.3, 0.4))
    assert p.damping_vector == (0.1, 0.2, 0.3, 0.4)


# --- validation ----------------------------------------------------------------------------

_SEC = paper().sections[0]
_MAT = _SEC.backbone


def _rng(name: str) -> str:
    return re.escape(allowed_range(name))


def _msg(field: str, value, rng_text: str) -> str:
    """Regex: the message names the field, the value and the allowed range."""
    return re.escape(field) + r".*" + re.escape(repr(value)) + r".*allowed.*" + rng_text


@pytest.mark.parametrize("value", [0.0, -0.5, math.nan, math.inf, -math.inf])
def test_section_length_invalid(value):
    with pytest.raises(ValueError, match=_msg("Section.length", value, _rng("length"))):
        replace(_SEC, length=value)


@pytest.mark.parametrize("field", ["disk_spacing", "cable_distance"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan])
def test_section_positive_fields(field, value):
    with pytest.raises(ValueError, match=_msg(f"Section.{field}", value, _rng(field))):
        replace(_SEC, **{field: value})


@pytest.mark.parametrize("field", ["disk_mass", "disk_inertia"])
@pytest.mark.parametrize("value", [-1e-3, math.nan])
def test_section_nonnegative_fields(field, value):
    with pytest.raises(ValueError, match=_msg(f"Section.{field}", value, _rng(field))):
        replace(_SEC, **{field: value})
    assert getattr(replace(_SEC, **{field: 0.0}), field) == 0.0  # zero is allowed


@pytest.mark.parametrize("value", [-1, 2.5, 5.0, True, "5", None])
def test_section_n_disks_invalid(value):
    with pytest.raises(ValueError, match=_msg("Section.n_disks", value, _rng("n_disks"))):
        replace(_SEC, n_disks=value)


@pytest.mark.parametrize("value", [2, 0, 3.0, False])
def test_section_n_cables_invalid(value):
    with pytest.raises(ValueError, match=_msg("Section.n_cables", value, _rng("n_cables"))):
        replace(_SEC, n_cables=value)


def test_section_zero_disks_allowed():
    s = replace(_SEC, n_disks=0)
    assert s.disk_positions == ()
    assert s.mass == pytest.approx(_SEC.mass - 5 * 0.01)


@pytest.mark.parametrize(
    ("n_disks", "spacing", "length"), [(6, 0.1, 0.5), (5, 0.11, 0.5), (1, 0.6, 0.5)]
)
def test_disks_beyond_section_end(n_disks, spacing, length):
    with pytest.raises(ValueError, match=r"Section\.n_disks.*beyond the section end.*allowed"):
        replace(_SEC, n_disks=n_disks, disk_spacing=spacing, length=length)


def test_disk_at_the_tip_allowed():
    s = replace(_SEC, n_disks=4, disk_spacing=0.125, length=0.5)
    assert s.disk_positions[-1] == pytest.approx(0.5)


@pytest.mark.parametrize("field", ["youngs_modulus", "density", "area", "second_moment"])
@pytest.mark.parametrize("value", [0.0, -2.0, math.nan])
def test_material_invalid(field, value):
    with pytest.raises(ValueError, match=_msg(f"Material.{field}", value, _rng(field))):
        replace(_MAT, **{field: value})


def test_robot_params_invalid():
    with pytest.raises(ValueError, match=r"RobotParams\.sections.*allowed range is N >= 1"):
        RobotParams(sections=())
    with pytest.raises(ValueError, match=r"RobotParams\.sections\[1\]"):
        RobotParams(sections=(_SEC, "not a section"))
    with pytest.raises(ValueError, match=r"RobotParams\.gravity.*allowed"):
        RobotParams(sections=(_SEC,), gravity=(0.0, -9.81))
    with pytest.raises(ValueError, match=r"RobotParams\.gravity.*allowed"):
        RobotParams(sections=(_SEC,), gravity=(0.0, math.nan, 0.0))
    with pytest.raises(ValueError, match=_msg("RobotParams.damping", -0.1, _rng("damping"))):
        RobotParams(sections=(_SEC,), damping=-0.1)
    with pytest.raises(ValueError, match=r"RobotParams\.damping has 3 values.*allowed is 1 or 2N"):
        RobotParams(sections=(_SEC,), damping=(0.1, 0.2, 0.3))
    for nodes in (1, 8, 65, 16.0, True):
        pattern = _msg("RobotParams.quadrature_nodes", nodes, _rng("quadrature_nodes"))
        with pytest.raises(ValueError, match=pattern):
            RobotParams(sections=(_SEC,), quadrature_nodes=nodes)
    with pytest.raises(ValueError, match=r"Section\.backbone must be a Material"):
        replace(_SEC, backbone=1.0)


@pytest.mark.parametrize("n", [0, -1, 1.5])
def test_n_sections_invalid(n):
    with pytest.raises(ValueError, match=r"n_sections.*allowed range is >= 1"):
        paper(n)
    with pytest.raises(ValueError, match=r"n_sections.*allowed range is >= 1"):
        paper().with_sections(n)


def test_params_are_frozen():
    p = paper()
    with pytest.raises(AttributeError):
        p.gravity = (0.0, 0.0, -9.81)
    with pytest.raises(AttributeError):
        p.sections[0].length = 1.0


def test_robot_requires_params():
    with pytest.raises(TypeError, match="RobotParams"):
        hrcr.ContinuumRobot({"sections": []})


# --- TOML I/O ------------------------------------------------------------------------------


def _roundtrip_cases(hetero: RobotParams):
    return [
        paper(),
        paper_consistent(3),
        replace(paper(2), gravity=(0.0, 0.0, -9.81), damping=0.25, quadrature_nodes=24),
        hetero,
    ]


def test_toml_round_trip(tmp_path, hetero_params):
    for k, p in enumerate(_roundtrip_cases(hetero_params)):
        path = tmp_path / f"robot{k}.toml"
        save_robot(p, path)
        back = load_robot(path)
        assert back == p
        assert type(back.damping) is type(p.damping)
        # same parameters, same model
        q = np.linspace(-1.0, 1.3, 2 * p.n_sections)
        np.testing.assert_array_equal(
            hrcr.ContinuumRobot(back).mass_matrix(q), hrcr.ContinuumRobot(p).mass_matrix(q)
        )
    assert not list(tmp_path.glob(".*.tmp")), "atomic write left a temporary file"


def test_toml_layout_has_units_in_keys(tmp_path):
    path = tmp_path / "robot.toml"
    save_robot(paper(), path)
    data = tomllib.loads(path.read_text())
    assert data["gravity_m_s2"] == [-9.81, 0.0, 0.0]
    sec = data["sections"][0]
    assert sec["length_m"] == 0.5 and sec["disk_mass_kg"] == 0.01
    assert sec["backbone"]["youngs_modulus_pa"] == 65e9


def _edit_and_load(tmp_path, edit):
    path = tmp_path / "robot.toml"
    save_robot(paper(), path)
    data = tomllib.loads(path.read_text())
    edit(data)
    path.write_text(tomli_w.dumps(data))
    return load_robot(path)


@pytest.mark.parametrize(
    ("where", "key"),
    [
        ("top", "gravity_mps2"),
        ("section", "lenght_m"),
        ("section", "length"),
        ("backbone", "youngs_modulus"),
        ("cable", "poisson_ratio"),
    ],
)
def test_toml_unknown_key(tmp_path, where, key):
    def edit(d):
        target = {
            "top": d,
            "section": d["sections"][1],
            "backbone": d["sections"][0]["backbone"],
            "cable": d["sections"][0]["cable"],
        }[where]
        target[key] = 1.0

    with pytest.raises(ValueError, match=rf"unknown key\(s\) \['{key}'\].*allowed keys"):
        _edit_and_load(tmp_path, edit)


@pytest.mark.parametrize(
    ("part", "key"),
    [
        (None, "length_m"),
        (None, "n_disks"),
        (None, "disk_spacing_m"),
        (None, "cable_distance_m"),
        (None, "disk_mass_kg"),
        (None, "disk_inertia_kg_m2"),
        ("backbone", "area_m2"),
        ("cable", "youngs_modulus_pa"),
    ],
)
def test_toml_missing_key(tmp_path, part, key):
    def edit(d):
        sec = d["sections"][0]
        del (sec if part is None else sec[part])[key]

    pattern = rf"robot\.toml: \[\[sections\]\] 1.*missing key\(s\) \['{key}'\]"
    with pytest.raises(ValueError, match=pattern):
        _edit_and_load(tmp_path, edit)


def test_toml_missing_tables(tmp_path):
    pattern = r"robot\.toml: \[\[sections\]\] 1: \[sections\.cable\] is missing"
    with pytest.raises(ValueError, match=pattern):
        _edit_and_load(tmp_path, lambda d: d["sections"][0].pop("cable"))
    with pytest.raises(ValueError, match=r"robot\.toml: \[\[sections\]\] is missing"):
        _edit_and_load(tmp_path, lambda d: d.pop("sections"))
    with pytest.raises(ValueError, match=r"robot\.toml: \[\[sections\]\] is missing"):
        _edit_and_load(tmp_path, lambda d: d.update(sections=[]))


def test_toml_optional_keys_default(tmp_path):
    def edit(d):
        for k in ("gravity_m_s2", "damping_n_m_s_per_rad", "cables_in_gravity",
                  "quadrature_nodes"):
            del d[k]
        del d["sections"][0]["n_cables"]

    assert _edit_and_load(tmp_path, edit) == paper()


@pytest.mark.parametrize(
    ("key", "value", "pattern"),
    [
        ("length_m", -0.5,
         r"\[\[sections\]\] 1: length_m = -0\.5.*allowed range is \[0\.0001, 100\] m"),
        ("n_disks", 2.5,
         r"\[\[sections\]\] 1: n_disks = 2\.5.*allowed range is integers 0\.\.10000"),
        ("n_disks", 7, r"n_disks = 7 with disk_spacing_m = 0\.1 m.*beyond the section end.*"
         r"n_disks \* disk_spacing_m <= length_m"),
    ],
)
def test_toml_invalid_value(tmp_path, key, value, pattern):
    def edit(d):
        d["sections"][0][key] = value

    with pytest.raises(ValueError, match=pattern):
        _edit_and_load(tmp_path, edit)


def test_toml_damping_list(tmp_path):
    def edit(d):
        d["damping_n_m_s_per_rad"] = [0.1, 0.2, 0.3, 0.4]

    assert _edit_and_load(tmp_path, edit).damping == (0.1, 0.2, 0.3, 0.4)


def test_toml_material_validation_through_file(tmp_path):
    def edit(d):
        d["sections"][1]["cable"]["density_kg_m3"] = 0.0

    pattern = (r"robot\.toml: \[\[sections\]\] 2, cable: density_kg_m3 = 0\.0 is invalid: "
               r"allowed range is \[1, 100000\] kg/m³")
    with pytest.raises(ValueError, match=pattern):
        _edit_and_load(tmp_path, edit)


def test_section_and_material_types():
    assert isinstance(_SEC, Section) and isinstance(_MAT, Material)
