"""The robustness study and the sweep/robustness commands."""

from __future__ import annotations

import json
import math

import pytest

from hrcr.cli import main
from hrcr.robustness import (
    claims,
    failure_sentence,
    format_robustness,
    robustness_study,
    robustness_tables,
)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return robustness_study(tmp_path_factory.mktemp("rob"), uncertainties=["payload"],
                            n_samples=2, scenarios=("step",), coordinates=("angles",))


def test_tables_and_claims(study):
    tables = robustness_tables(study)
    per = tables["payload"]
    assert set(per) == {"pid", "flc", "smc", "pid+dob", "flc+dob", "smc+dob"}
    # with the DOB, an unknown payload leaves no steady-state error: every run settles
    for lab in ("pid+dob", "flc+dob", "smc+dob"):
        assert per[lab]["failure_rate"] == 0.0
        assert math.isfinite(per[lab]["settling_p95_s"])
    # without it, the SMC (no integral action) keeps an error the size of the payload's
    # weight and fails at least as often as with it
    assert per["smc"]["failure_rate"] >= per["smc+dob"]["failure_rate"]
    assert math.isnan(per["smc"]["failure_rate_curvature"])  # not run here
    text = claims(tables)
    assert len(text) == 2 and all("vs PID" in t and "vs FLC" in t for t in text)
    assert "payload" in format_robustness(tables)


def test_rerun_resumes(study, tmp_path):
    out = tmp_path / "again"
    a = robustness_study(out, uncertainties=["payload"], n_samples=2, scenarios=("step",),
                         coordinates=("angles",))
    b = robustness_study(out, uncertainties=["payload"], n_samples=2, scenarios=("step",),
                         coordinates=("angles",))
    assert a["tables"] == b["tables"] == study["tables"]


SPEC = """
[sweep]
scenarios = ["step"]
controllers = ["smc"]
sampler = "grid"
dob = [false, true]
[scenario]
t_final_s = 0.5
[parameters]
"plant.mass_scale" = { values = [0.9, 1.1] }
"""


def test_sweep_command_and_summary(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    out = tmp_path / "s.parquet"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 0
    assert "4 runs" in capsys.readouterr().out
    assert main(["sweep", "--summary", str(out), "--json", "--no-plot"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["step"]["smc"]["runs"] == 2 and s["step"]["smc+dob"]["runs"] == 2
    assert main(["sweep", "--summary", str(out), "--plot", str(tmp_path / "b.png")]) == 0
    assert (tmp_path / "b.png").stat().st_size > 1000


@pytest.mark.parametrize("argv, message", [
    (["sweep"], "needs a SPEC"),
    (["sweep", "nosuch"], "unknown"),
    (["sweep", "mass", "--scheduler", "tcp://127.0.0.1:1", "--dask-local", "2"], "exclusive"),
    (["sweep", "--summary", "missing.parquet"], "does not exist"),
    (["robustness", "--samples", "0"], "n_samples"),
])
def test_command_errors(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("hrcr: error:") and message in err


def test_the_fidelity_gap_runs_in_curvature_coordinates_only(tmp_path):
    """The ``fidelity`` uncertainty (a plant with 2 arcs per section under the one-arc
    controllers) runs where the pair can: curvature coordinates; without them it is
    skipped, not failed."""
    study = robustness_study(tmp_path / "a", uncertainties=["fidelity"], scenarios=("step",),
                             coordinates=("angles", "curvature"), t_scale=0.03)
    rows = study["tables"]["fidelity"]
    assert len(rows) == 6  # 3 controllers, with and without the DOB, one sample
    assert {r["coordinates"] for r in rows} == {"curvature"}
    assert {r["plant.sections.*.arcs"] for r in rows} == {2.0}
    assert all(r["status"] == "ok" for r in rows), [r["message"] for r in rows]
    skipped = robustness_study(tmp_path / "b", uncertainties=["fidelity"], scenarios=("step",),
                               coordinates=("angles",), t_scale=0.03)
    assert "fidelity" not in skipped["tables"]


def test_failure_sentence_names_where_each_controller_fails():
    def per(**rates):
        return {k.replace("_dob", "+dob"): {"failure_rate": v} for k, v in rates.items()}

    tables = {"mass": per(pid=0.0, flc=1.0, smc=0.5, pid_dob=0.0, flc_dob=0.0, smc_dob=0.0),
              "payload": per(pid=0.0, flc=1.0, smc=0.0, pid_dob=0.0, flc_dob=0.0,
                             smc_dob=0.0)}
    s = failure_sentence(tables)
    assert s.startswith("Without a DOB, most runs fail for the FLC under mass, payload; the "
                        "SMC under mass; the PID in none. With the DOB, no controller fails "
                        "in most runs of any uncertainty.")
