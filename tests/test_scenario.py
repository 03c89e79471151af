"""Scenario files (issues 3–4): the built-in studies and strict reading of TOML."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrcr.params import paper, paper_consistent
from hrcr.scenario import builtin_scenarios, load_scenario

STEP = """\
name = "mystep"
kind = "step"
t_final_s = 2.0
dt_s = 0.002
controllers = ["pid", "smc"]

[robot]
preset = "paper"
n_sections = 2

[step]
q0_deg = [0.001, 0.0, 0.001, 0.0]
q_target_deg = [80.0, 90.0, 110.0, 180.0]
"""

CIRCLE = """\
name = "c"
kind = "circle"
t_final_s = 6.0
controllers = ["pid"]

[path]
center_m = [0.6, 0.0, 0.6]
diameter_mm = 50.0
duration_s = 6.0
"""


def write(tmp_path, text: str, name: str = "s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def error_of(tmp_path, text: str) -> str:
    p = write(tmp_path, text)
    with pytest.raises(ValueError) as ei:
        load_scenario(p)
    msg = str(ei.value)
    assert str(p) in msg, msg  # every message names the file
    return msg


# --------------------------------------------------------------------------- built-ins


def test_builtin_scenarios_load_in_si_units():
    assert set(builtin_scenarios()) >= {"step", "circle", "sine", "helix"}
    sc = load_scenario("step")
    # the paper's studies keep the 5 ms step their published numbers were computed with
    assert (sc.kind, sc.t_final, sc.dt) == ("step", 10.0, 0.005)
    np.testing.assert_allclose(sc.step["q0"], np.deg2rad([0.001, 0, 0.001, 0]), rtol=1e-15)
    np.testing.assert_allclose(sc.step["q_target"], np.deg2rad([80, 90, 110, 180]), rtol=1e-15)
    assert sc.controllers == ("pid", "flc", "smc", "amouri_pid")
    assert sc.robot == paper(2)
    c = load_scenario("circle")
    assert c.path["diameter"] == 0.05 and c.path["duration"] == 6.0
    np.testing.assert_allclose(c.path["q_guess"], np.deg2rad([45, 0, 45, 0]))
    s = load_scenario("sine")
    assert s.path["incline"] == pytest.approx(math.pi / 4) and s.path["n_waves"] == 2
    h = load_scenario("helix")
    assert (h.path["radius_start"], h.path["radius_end"], h.path["turns"]) == (0.0, 0.05, 3.0)
    for name in builtin_scenarios():
        assert load_scenario(name).name == name


def test_with_duration_is_a_copy():
    sc = load_scenario("circle")
    short = sc.with_duration(1.0)
    assert short.t_final == 1.0 and sc.t_final == 6.0
    assert short.path == sc.path and short.controllers == sc.controllers


def test_file_scenario_and_unit_conversion(tmp_path):
    sc = load_scenario(write(tmp_path, STEP))
    assert sc.name == "mystep" and sc.dt == 0.002 and sc.source.endswith("s.toml")
    c = load_scenario(write(tmp_path, CIRCLE.replace('"pid"]', '"pid"]\ntorque_limit_nm = 40.0'),
                            "c.toml"))
    assert c.path["diameter"] == pytest.approx(0.05)  # 50 mm
    assert c.torque_limit == 40.0
    rad = load_scenario(write(tmp_path, STEP.replace("q0_deg = [0.001, 0.0, 0.001, 0.0]",
                                                     "q0_rad = [0.1, 0.2, 0.3, 0.4]"), "r.toml"))
    np.testing.assert_array_equal(rad.step["q0"], [0.1, 0.2, 0.3, 0.4])
    pc = load_scenario(write(tmp_path, STEP.replace('preset = "paper"',
                                                    'preset = "paper_consistent"'), "pc.toml"))
    assert pc.robot == paper_consistent(2)
    three = STEP.replace("n_sections = 2", "n_sections = 3").replace(
        "[0.001, 0.0, 0.001, 0.0]", "[0, 0, 0, 0, 0, 0]").replace(
        "[80.0, 90.0, 110.0, 180.0]", "[10, 0, 10, 0, 10, 0]")
    assert load_scenario(write(tmp_path, three, "3.toml")).robot.n_sections == 3


def test_csv_scenario_resolves_its_file_next_to_the_toml(tmp_path):
    (tmp_path / "pts.csv").write_text("x_m,y_m,z_m\n0.5,0,0.6\n0.52,0,0.6\n")
    sc = load_scenario(write(tmp_path, 'name = "w"\nkind = "csv"\nt_final_s = 1.0\n'
                             'controllers = ["smc"]\n[path]\nfile = "pts.csv"\n'
                             'duration_s = 1.0\n'))
    assert sc.path["file"] == str(tmp_path / "pts.csv")


# --------------------------------------------------------------------------- malformed


def test_unknown_key_is_named(tmp_path):
    msg = error_of(tmp_path, STEP.replace("dt_s = 0.002", "dt_s = 0.002\nfoo_s = 1.0"))
    assert "unknown key 'foo_s'" in msg and "t_final_s" in msg  # lists the allowed keys
    msg = error_of(tmp_path, STEP.replace("q0_deg", "q_start_deg"))
    assert "[step]" in msg and "'q_start_deg'" in msg


def test_value_without_its_unit_is_named(tmp_path):
    msg = error_of(tmp_path, STEP.replace("t_final_s = 2.0", "t_final = 10"))
    assert "'t_final'" in msg and "without its unit" in msg and "'t_final_s'" in msg
    msg = error_of(tmp_path, CIRCLE.replace("diameter_mm", "diameter"))
    assert "'diameter'" in msg and "diameter_m" in msg


def test_wrong_unit_dimension_is_named(tmp_path):
    msg = error_of(tmp_path, STEP.replace("t_final_s = 2.0", "t_final_m = 2.0"))
    assert "'t_final_m'" in msg and "in s" in msg
    msg = error_of(tmp_path, STEP.replace("q0_deg", "q0_deg_s"))
    assert "'q0_deg_s'" in msg
    msg = error_of(tmp_path, STEP.replace('preset = "paper"', 'preset_s = "paper"'))
    assert "'preset_s'" in msg


def test_missing_fields_are_named(tmp_path):
    msg = error_of(tmp_path, STEP.replace("t_final_s = 2.0\n", ""))
    assert "missing" in msg and "t_final_s" in msg
    msg = error_of(tmp_path, STEP.replace('controllers = ["pid", "smc"]\n', ""))
    assert "missing" in msg and "controllers" in msg
    msg = error_of(tmp_path, STEP.replace("q_target_deg = [80.0, 90.0, 110.0, 180.0]\n", ""))
    assert "[step]" in msg and "q_target_deg" in msg
    msg = error_of(tmp_path, CIRCLE.replace("diameter_mm = 50.0\n", ""))
    assert "[path]" in msg and "diameter_m" in msg


def test_wrong_number_of_values_is_named(tmp_path):
    msg = error_of(tmp_path, STEP.replace("[0.001, 0.0, 0.001, 0.0]", "[0.001, 0.0, 0.001]"))
    assert "q0" in msg and "3 values" in msg and "4 coordinates" in msg
    msg = error_of(tmp_path, STEP.replace("n_sections = 2", "n_sections = 3"))
    assert "q0" in msg and "6 coordinates" in msg


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ('kind = "step"', 'kind = "spiral"', "kind = 'spiral'"),
        ('["pid", "smc"]', '["pid", "lqr"]', "controllers"),
        ('["pid", "smc"]', "[]", "controllers"),
        ("t_final_s = 2.0", "t_final_s = -1.0", "t_final"),
        ("dt_s = 0.002", "dt_s = 0.0", "dt"),
        ('preset = "paper"', 'preset = "ours"', "preset = 'ours'"),
        ("[robot]", "[robots]", "[robots]"),
        ("q0_deg = [0.001, 0.0, 0.001, 0.0]", "q0_deg = [nan, 0.0, 0.001, 0.0]", "q0_deg"),
        ("q0_deg = [0.001, 0.0, 0.001, 0.0]", "[step.extra]\nx = 1", "[extra]"),
        ("t_final_s = 2.0", 't_final_s = "ten"', "t_final_s"),
        ("t_final_s = 2.0", "t_final_s = true", "t_final_s"),
        ("q0_deg = [0.001, 0.0, 0.001, 0.0]", 'q0_deg = [0.001, "a", 0.001, 0.0]', "q0_deg"),
        ("n_sections = 2", 'n_sections = "two"', "n_sections"),
        ("n_sections = 2", "n_sections = 2.5", "n_sections"),
    ],
)
def test_invalid_values_are_named(tmp_path, old, new, needle):
    assert old in STEP
    msg = error_of(tmp_path, STEP.replace(old, new))
    assert needle in msg, msg


def test_unit_on_a_unitless_field_is_named(tmp_path):
    msg = error_of(tmp_path, CIRCLE.replace('kind = "circle"', 'kind_s = "circle"'))
    assert "'kind_s'" in msg


def test_not_toml_and_missing_files(tmp_path):
    msg = error_of(tmp_path, "name = \n")
    assert "not valid TOML" in msg
    with pytest.raises(ValueError, match="does not exist"):
        load_scenario(tmp_path / "nope.toml")
    with pytest.raises(ValueError, match="unknown: built-in are"):
        load_scenario("no_such_study")


def test_builtin_name_wins_over_a_folder_of_that_name(tmp_path, monkeypatch):
    """A folder called "circle" in the working directory (e.g. an output folder) must not
    shadow the built-in scenario."""
    (tmp_path / "circle").mkdir()
    monkeypatch.chdir(tmp_path)
    assert load_scenario("circle").kind == "circle"
