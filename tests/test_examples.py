"""The README's code, its quick-start commands and the examples run as documented."""

from __future__ import annotations

import json
import re
import runpy
from pathlib import Path

import numpy as np

from hrcr.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_readme_python_block_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has a python example"
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), ns)
    m = ns["res"].metrics()["theta1"]
    assert m["overshoot_pct"] < 1.0 and m["steady_state_error_deg"] < 0.01
    assert (tmp_path / "smc.npz").exists()


def test_readme_quick_start_has_two_commands_and_ci_runs_the_test_command():
    text = (ROOT / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    cmds = [c for c in quick.strip().splitlines() if c.strip()]
    assert len(cmds) == 2
    assert "hrcr reproduce" in cmds[0] and "pytest" in cmds[1]
    assert cmds[1].strip() in (ROOT / ".ci" / "run").read_text()


def test_quickstart_example_runs(capsys):
    runpy.run_path(str(ROOT / "examples" / "quickstart.py"), run_name="__main__")
    assert "SMC θ1: overshoot" in capsys.readouterr().out


def test_user_path_example_tracks(capsys):
    rc = main(["track", str(ROOT / "examples" / "user_path.toml"), "--json", "--no-figures"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"pid", "smc"}
    # the waypoint path starts and ends at rest: with an exact model both track to < 1 µm
    assert all(np.isfinite(v["max_error_mm"]) and v["max_error_mm"] < 1e-3 for v in out.values())


def test_five_sections_example_runs(capsys):
    runpy.run_path(str(ROOT / "examples" / "five_sections.py"), run_name="__main__")
    out = capsys.readouterr().out
    err = float(out.split("largest joint error is ")[1].split("°")[0])
    assert err < 0.01  # SMC with the exact model settles every one of the 10 coordinates


def test_readme_engine_block_runs():
    text = (ROOT / "README.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S)
                 if "simulate_batch" in b)
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    assert ns["res"].ok and ns["res"].q_meas.shape == ns["res"].q.shape
    assert [r.status for r in ns["runs"]] == ["ok"] * 3
    assert np.all(ns["ten"].tensions >= 1.0 - 1e-12)


def test_readme_scenario_tables_parse():
    import tomllib

    from hrcr.scenario import scenario_from_dict

    text = (ROOT / "README.md").read_text()
    block = next(b for b in re.findall(r"```toml\n(.*?)```", text, flags=re.S)
                 if "[[loads]]" in b)
    doc = {"name": "x", "kind": "step", "t_final_s": 1.0, "controllers": ["smc"],
           "step": {"q0_deg": [60.0, 80, 90, 170], "q_target_deg": [80.0, 90, 110, 180]},
           **tomllib.loads(block)}
    sc = scenario_from_dict(doc)
    assert len(sc.loads) == 2 and sc.sensor.rate_hz == 1000.0
    assert sc.actuation.tension and sc.gains["smc"]["mu"] == 12.0
