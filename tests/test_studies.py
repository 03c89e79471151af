"""Studies and the command line on shortened scenarios (issues 3–4): runs, summaries, the
``hrcr step --json`` schema, and the files written by the step and tracking studies."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hrcr import paper_values
from hrcr.cli import main
from hrcr.robot import ContinuumRobot
from hrcr.scenario import load_scenario
from hrcr.simulate import Result
from hrcr.studies import (
    STEP_COORDS,
    format_table4,
    pid_linear_theory,
    run_scenario,
    step_summary,
    table4_rows,
    track_summary,
    workspace_samples,
    write_step_outputs,
    write_track_outputs,
)

METRIC_KEYS = {"overshoot_pct", "rise_time_s", "settling_time_2pct_s", "settling_time_5pct_s",
               "steady_state_error_deg", "peak_torque_Nm"}
TRACK_KEYS = {"rms_error_mm", "max_error_mm", "final_error_mm", "rms_error_after_1s_mm",
              "max_error_after_1s_mm"}
PNG = b"\x89PNG\r\n\x1a\n"


def assert_png(path) -> None:
    data = open(path, "rb").read()
    assert data[:8] == PNG and len(data) > 1000, path


@pytest.fixture(scope="module")
def short_step():
    """The step study shortened to 1 s, all four controllers."""
    timings: dict = {}
    seen: list[str] = []
    sc = load_scenario("step").with_duration(1.0)
    res = run_scenario(sc, progress=seen.append, timings=timings)
    return sc, res, timings, seen


@pytest.fixture(scope="module")
def short_circle():
    sc = load_scenario("circle").with_duration(1.0)
    robot = ContinuumRobot(sc.robot)
    return sc, robot, run_scenario(sc, ["pid", "smc"], robot=robot)


# --------------------------------------------------------------------------- library


def test_run_scenario_on_a_shortened_step(short_step):
    sc, res, timings, seen = short_step
    assert list(res) == seen == ["pid", "flc", "smc", "amouri_pid"]
    assert set(timings) == {"build_s", "simulate_s"} and timings["simulate_s"] > 0
    for name, r in res.items():
        assert r.t[-1] == pytest.approx(1.0) and r.t.size == 201  # the file's dt_s, 5 ms
        np.testing.assert_allclose(r.q[0], sc.step["q0"])
        np.testing.assert_allclose(r.q_ref[-1], sc.step["q_target"])
        assert r.meta["scenario"] == "step" and r.meta["integrator"]["dt_s"] == 0.005
        assert r.meta["controller"]["controller"] == name  # the registry name
    assert res["amouri_pid"].meta["controller"]["kp"] == [paper_values.AMOURI_GAINS["kp"]] * 4


def test_run_scenario_gains_override():
    sc = load_scenario("step").with_duration(0.2)
    res = run_scenario(sc, ["pid", "smc"], gains={"pid": {"kp": 25.0}, "smc": {"mu": 4.0}})
    assert res["pid"].meta["controller"]["kp"] == [25.0] * 4
    assert res["smc"].meta["controller"]["mu"] == [4.0] * 4


def test_step_summary_schema(short_step):
    _, res, _, _ = short_step
    s = step_summary(res)
    assert set(s) == set(res)
    for per in s.values():
        assert tuple(per) == STEP_COORDS
        for m in per.values():
            assert set(m) == METRIC_KEYS
    # 1 s of a PID step: risen (0.53 s by linear theory) but not settled (4.27 s)
    assert s["pid"]["theta1"]["rise_time_s"] == pytest.approx(
        pid_linear_theory()["rise_time_s"], abs=2e-3)
    assert s["pid"]["theta1"]["settling_time_2pct_s"] is None


@pytest.mark.parametrize("gains", [(16.0, 8.5, 17.0), (40.0, 3.0, 5.0), (2.0, 9.0, 0.5)])
def test_pid_step_response_by_partial_fractions_is_python_controls(gains):
    """The vectorised partial-fraction step response behind ``pid_linear_theory`` equals
    ``control.step_response`` of the same transfer function (complex and real poles)."""
    import control

    from hrcr.studies import _pid_step_response

    kp, kd, ki = gains
    T = np.linspace(0, 20, 20001)
    y = _pid_step_response(kp, kd, ki, T)
    _, ref = control.step_response(control.tf([kp, ki], [1.0, kd, kp, ki]), T)
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-10)
    assert _pid_step_response(3.0, 3.0, 1.0, T) is None  # (s + 1)³: a triple pole


def test_table4_rows_and_text():
    sc = load_scenario("step")
    res = run_scenario(sc, ["pid", "flc", "smc"])  # full 10 s (≈0.5 s each)
    s = step_summary(res)
    rows = table4_rows(s)
    assert len(rows) == 12 and {r["controller"] for r in rows} == {"pid", "flc", "smc"}
    for r in rows:
        key = "settling_time_s" if r["metric"].startswith("settling") else \
            {"overshoot [%]": "overshoot_pct", "rise time [s]": "rise_time_s"}[r["metric"]]
        assert r["paper"] == paper_values.TABLE4[r["controller"]][key]
    text = format_table4(s)
    assert "30.3 %" in text and "0.53 s rise" in text and "4.27 s (2 %) / 2.82 s (5 %)" in text
    assert "SMC settling improvement" in text
    # ours: SMC settles before PID (5 % band) as the paper's abstract claims
    st = {c: s[c]["theta1"]["settling_time_5pct_s"] for c in ("pid", "smc")}
    assert st["smc"] < st["pid"]


def test_write_step_outputs(tmp_path, short_step):
    _, res, _, _ = short_step
    written = write_step_outputs(res, tmp_path)
    assert set(written) == {"fig09_responses", "fig10", "fig11", "fig12", "fig13", "fig06",
                            "fig07", "fig08"}
    for p in written.values():
        assert_png(p)
    for name, r in res.items():
        for ext in ("npz", "csv"):
            back = Result.load(tmp_path / "data" / f"step_{name}.{ext}")
            np.testing.assert_allclose(back.q, r.q, rtol=1e-15, atol=0)
            np.testing.assert_allclose(back.tau, r.tau, rtol=1e-15, atol=0)
    summary = json.loads((tmp_path / "step_metrics.json").read_text())
    assert summary == json.loads(json.dumps(step_summary(res)))


def test_write_step_outputs_without_figures(tmp_path, short_step):
    _, res, _, _ = short_step
    assert write_step_outputs({"smc": res["smc"]}, tmp_path, figures=False) == {}
    assert not list(tmp_path.glob("*.png"))
    assert (tmp_path / "data" / "step_smc.npz").stat().st_size > 0


def test_write_track_outputs(tmp_path, short_circle):
    sc, robot, res = short_circle
    written = write_track_outputs(sc, res, tmp_path, robot)
    assert set(written) == {"path", "config", "error"}
    for p in written.values():
        assert_png(p)
    for name, r in res.items():
        back = Result.load(tmp_path / "data" / f"circle_{name}.csv")
        np.testing.assert_allclose(back.tip_ref, r.tip_ref, rtol=1e-15, atol=0)
        back = Result.load(tmp_path / "data" / f"circle_{name}.npz")
        np.testing.assert_array_equal(back.tips, r.tips)
    m = json.loads((tmp_path / "circle_metrics.json").read_text())
    assert set(m) == {"pid", "smc"} and all(set(v) == TRACK_KEYS for v in m.values())
    assert m == json.loads(json.dumps(track_summary(res)))


def test_workspace_samples_lie_within_reach():
    robot = ContinuumRobot.paper()
    tips = workspace_samples(robot, 2000)
    assert tips.shape == (2000, 2, 3)
    r = np.linalg.norm(tips, axis=-1)
    assert np.all(r[:, 0] <= 0.5 + 1e-12) and np.all(r[:, 1] <= 1.0 + 1e-12)
    np.testing.assert_array_equal(tips, workspace_samples(robot, 2000))  # seeded
    with pytest.raises(ValueError, match="n = 0"):
        workspace_samples(robot, 0)


# --------------------------------------------------------------------------- CLI


def test_cli_step_json_schema(capsys):
    assert main(["step", "--json", "--controller", "smc"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert list(doc) == ["smc"]
    assert list(doc["smc"]) == ["theta1", "phi1", "theta2", "phi2"]
    for m in doc["smc"].values():
        assert set(m) == METRIC_KEYS
        assert all(v is None or isinstance(v, float) for v in m.values())
        assert m["steady_state_error_deg"] < 0.01 and m["overshoot_pct"] == 0.0
    assert 0.9 < doc["smc"]["theta1"]["rise_time_s"] < 1.1


def _short_toml(tmp_path, name: str, t_final: float) -> str:
    from importlib import resources

    text = (resources.files("hrcr") / "scenarios" / f"{name}.toml").read_text()
    lines = [f"t_final_s = {t_final}" if ln.startswith("t_final_s") else ln
             for ln in text.splitlines()]
    p = tmp_path / f"{name}_short.toml"
    p.write_text("\n".join(lines) + "\n")
    return str(p)


def test_cli_step_writes_outputs(tmp_path, capsys):
    sc = _short_toml(tmp_path, "step", 0.5)
    out = tmp_path / "out"
    rc = main(["step", "--scenario", sc, "--controller", "pid", "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "Table 4" in text and f"wrote 2 figures and the data to {out}/" in text
    assert_png(out / "fig09_step_responses.png")
    assert_png(out / "fig10_pid_errors.png")
    assert Result.load(out / "data" / "step_pid.csv").t[-1] == pytest.approx(0.5)


def test_cli_track_json_and_files(tmp_path, capsys):
    sc = _short_toml(tmp_path, "circle", 1.0)
    assert main(["track", sc, "--controller", "smc", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert list(doc) == ["smc"] and set(doc["smc"]) == TRACK_KEYS
    assert doc["smc"]["max_error_mm"] < 1.0
    out = tmp_path / "trk"
    assert main(["track", sc, "--controller", "pid", "--out", str(out), "--no-figures"]) == 0
    assert "end-tip tracking error" in capsys.readouterr().out
    assert (out / "data" / "circle_pid.npz").exists() and not list(out.glob("*.png"))


def test_cli_errors_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nkind = "step"\nt_final = 10\ncontrollers = ["pid"]\n')
    assert main(["step", "--scenario", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hrcr: error:") and "'t_final'" in err
    far = tmp_path / "far.toml"
    far.write_text('name = "far"\nkind = "circle"\nt_final_s = 1.0\ncontrollers = ["pid"]\n'
                   "[path]\ncenter_m = [2.0, 0.0, 0.0]\ndiameter_m = 0.05\nduration_s = 1.0\n")
    assert main(["track", str(far), "--json"]) == 2
    assert "first unreachable point at t = 0 s" in capsys.readouterr().err


def test_cli_workspace(tmp_path, capsys):
    assert main(["workspace", "--samples", "300", "--out", str(tmp_path)]) == 0
    assert_png(tmp_path / "fig04_workspace.png")
    assert "section 2 tip" in capsys.readouterr().out


def test_a_scenario_run_steps_as_its_sweep(tmp_path):
    """A scenario's dt_s is fitted to its sensor rate and observer as a sweep of it
    fits it (a 150 Hz controller on the 5 ms step file: 1/300 s; its 50 Hz observer:
    1 ms), so one run and the sweep's row of the same scenario agree."""
    from dataclasses import replace

    from hrcr.controllers.dob import DisturbanceObserver
    from hrcr.sensors import Sensor
    from hrcr.sweep import _build, spec_from_text

    sc = load_scenario("step").with_duration(0.2)
    head = '[sweep]\nscenarios = ["step"]\ncontrollers = ["pid"]\nsampler = "grid"\n'
    for edit, table, dob, step in (
            (dict(sensor=Sensor(rate_hz=150.0)), "[scenario.sensor]\nrate_hz = 150.0\n",
             False, 1 / 300),
            (dict(dob=DisturbanceObserver(50.0)), "[scenario.dob]\nbandwidth_hz = 50.0\n",
             True, 1e-3)):
        res = run_scenario(replace(sc, **edit), ["pid"])
        # the sweep's row of the same scenario
        spec = spec_from_text(head + f"dob = {str(dob).lower()}\n[scenario]\n"
                              "t_final_s = 0.2\n" + table)
        dt = _build(spec, "step", "pid", dob, np.zeros(0), 0, reference=False)[-1]
        assert res["pid"].meta["integrator"]["dt_s"] == pytest.approx(step) == dt


def test_cli_reports_divergence_as_an_error(tmp_path, capsys):
    """A diverging run (here RK4 at dt = 0.5 s, beyond its stability limit for the PID's
    −6.4 1/s pole) is reported by hrcr.cli.main as "hrcr: error: …" with exit code 2."""
    sc = _short_toml(tmp_path, "step", 10.0)
    p = tmp_path / "coarse.toml"
    p.write_text(open(sc).read().replace("dt_s = 0.005", "dt_s = 0.5"))
    rc = main(["step", "--scenario", str(p), "--json", "--controller", "pid"])
    err = capsys.readouterr().err
    assert rc != 0 and "hrcr: error:" in err and "diverged at t = " in err


# --------------------------------------------------------------------------- issue 11


def test_workspace_samples_in_chunks_are_the_same_samples():
    robot = ContinuumRobot.paper(2)
    done = []
    a = workspace_samples(robot, 2500, chunk=1000, progress=done.append)
    np.testing.assert_array_equal(a, workspace_samples(robot, 2500))
    assert done == [1000, 2000, 2500]


def test_run_too_large_for_memory_is_refused_before_it_starts():
    from hrcr.studies import MAX_RUN_BYTES, check_scenario, run_memory

    sc = load_scenario("step")
    assert run_memory(4, 4, sc.t_final, 5e-3) < MAX_RUN_BYTES  # the paper's runs fit
    long = sc.with_duration(1e6)
    with pytest.raises(ValueError, match=r"t_final_s = 1e\+06 with dt_s = 0\.005 is 2e\+08 "
                                         r"steps and would need about .* GiB of memory"):
        check_scenario(long, ["pid"])
    with pytest.raises(ValueError, match="GiB of memory"):
        run_scenario(long, ["pid"])


def test_prepare_loads_the_kernels():
    from hrcr.studies import prepare

    seen = []
    prepare(ContinuumRobot.paper(2), ["pid", "smc", "pid"], progress=seen.append)
    assert seen == ["pid", "smc"]


def _figure_jobs(tmp_path, short_step, short_circle) -> list[tuple[str, tuple]]:
    jobs: list[tuple[str, tuple]] = []

    def draw(builder, args, path):
        jobs.append((builder, args))
        return str(path)

    write_step_outputs(short_step[1], tmp_path, draw=draw)
    sc, robot, res = short_circle
    write_track_outputs(sc, res, tmp_path, robot, draw=draw)
    tips = workspace_samples(robot, 500)
    jobs.append(("workspace_figure", (tips, robot.params.gravity)))
    return jobs


def test_fixed_figure_margins_keep_every_label_on_the_canvas(tmp_path, short_step,
                                                              short_circle):
    """The report's figures are laid out with fixed margins (no tight layout, which cost
    40 % of their drawing time): every text lies inside the figure and no two 2D axes'
    decorations (tick labels, axis labels, titles) overlap."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrcr.viz import figures

    jobs = _figure_jobs(tmp_path, short_step, short_circle)
    # tick labels of six and seven characters (|q| ~ 1e5 deg): the margins grow
    from dataclasses import replace

    big = {k: replace(r, q=-1e3 * r.q, q_ref=-1e3 * r.q_ref, qd=1e3 * r.qd)
           for k, r in short_step[1].items() if k in ("pid", "smc")}
    jobs += [("response_figure", (big, "large values")),
             ("error_figure", (big["pid"], "large values"))]
    # the PCC figure with a title naming a long robot path (wrapped, the margin grows)
    from hrcr.cosserat import compare_pcc
    from hrcr.params import paper_consistent

    cmp = compare_pcc(paper_consistent(1), 0.0, arcs=(1, 2))
    jobs.append(("pcc_validation_figure",
                 (cmp, (1, 2), "How good is PCC: " + "/a/long/folder/name" * 8 + "/robot.toml")))
    assert {b for b, _ in jobs} >= {"response_figure", "error_figure", "membership_figure",
                                    "control_surface", "validation_figure",
                                    "sliding_surface_figure", "tracking_figure",
                                    "tip_error_figure", "workspace_figure",
                                    "pcc_validation_figure"}
    for builder, args in jobs:
        fig = getattr(figures, builder)(*args)
        assert fig in figures._LAID_OUT, builder
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        W, H = fig.bbox.width, fig.bbox.height
        # the drawn decorations of each axes (tick labels in view, labels, title, legend)
        # and the figure's own texts (suptitle)
        boxes = [(a.name, a.get_tightbbox(r)) for a in fig.axes if a.get_visible()]
        boxes += [("text", t.get_window_extent(r)) for t in fig.texts
                  if t.get_visible() and t.get_text().strip()]
        if fig._suptitle is not None:
            boxes.append(("suptitle", fig._suptitle.get_window_extent(r)))
        for kind, b in boxes:
            assert b.x0 >= -1 and b.y0 >= -1 and b.x1 <= W + 1 and b.y1 <= H + 1, \
                (builder, kind, b, (W, H))
        flat = [a for a in fig.axes if a.get_visible() and a.name == "rectilinear"]
        boxes = [a.get_tightbbox(r) for a in flat]
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                inter = boxes[i].intersection(boxes[i], boxes[j])
                assert inter is None or inter.width < 1 or inter.height < 1, \
                    (builder, i, j, boxes[i], boxes[j])
        plt.close(fig)
