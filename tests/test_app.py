"""The web app's callbacks, called directly (no browser): results, and invalid input
turned into a message in the page instead of an exception (issue 5, §2)."""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest

pytest.importorskip("dash")
pytest.importorskip("plotly")

from dash import no_update

from hrcr.app import server as A
from hrcr.robot import ContinuumRobot
from hrcr.scenario import builtin_scenarios

ROBOT = [2, "paper", 0.5, 0.02, 0.0]  # robot-n, preset, length, alpha, damping


def gains(controller: str, **over) -> list:
    """The gain fields in GAIN_IDS order (defaults, with overrides for ``controller``)."""
    out = []
    for c, gs in A.GAINS.items():
        for g, _, d in gs:
            out.append(over.get(g, d) if c == controller else d)
    return out


def text_of(component) -> str:
    """All text in a Dash component tree."""
    if component is None or component is no_update:
        return ""
    if isinstance(component, str | int | float):
        return str(component)
    if isinstance(component, list | tuple):
        return " ".join(text_of(c) for c in component)
    return text_of(getattr(component, "children", None))


def run(scenario="step", controller="smc", robot=ROBOT, **gain_over):
    return A.on_run(1, scenario, controller, *robot, *gains(controller, **gain_over))


def assert_message_only(out, *words):
    fig, resp, payload, metrics, msg, run_id, fmax, marks = out
    for v in (fig, resp, payload, metrics, run_id, fmax, marks):
        assert v is no_update
    text = text_of(msg)
    assert msg.role == "alert"
    for w in words:
        assert w in text, text
    return text


def test_step_run_fills_the_page():
    fig, resp, payload, metrics, msg, run_id, fmax, _marks = run("step", "smc")
    assert "simulated" in text_of(msg)
    assert payload["run"] == run_id == fig["layout"]["meta"]["run"] == resp["layout"]["meta"]["run"]
    F = payload["n_frames"]
    assert fmax == F - 1 and len(payload["times"]) == F
    assert payload["times"][0] == 0.0 and payload["times"][-1] == pytest.approx(10.0)
    blob = np.frombuffer(A.get_run(run_id).frames, dtype="<f4")
    n = payload["n_data"]
    assert n == sum(3 * F * P for P in payload["sizes"]) and blob.size == n + 3 * F
    tips = blob[n:].reshape(3, F)
    res = A.get_run(run_id).result
    np.testing.assert_allclose(tips[:, -1], res.tips[-1, -1], atol=1e-6)
    # the moving traces in the figure are those the payload updates
    for i, P in zip(payload["traces"], payload["sizes"], strict=True):
        assert len(fig["data"][i]["x"]) == P
    assert fig["data"][payload["travelled"]]["name"] == "travelled tip path"
    assert "overshoot" in text_of(metrics) and "θ1" in text_of(metrics)
    json.dumps(payload)  # JSON-safe (NaN only in the binary frames)
    json.dumps(fig)
    # the page fetches the frames once, as binary
    client = A.create_app(warm=False).server.test_client()
    r = client.get(payload["url"])
    assert r.status_code == 200 and r.data == A.get_run(run_id).frames
    assert client.get(A.FRAMES_URL + "nope").status_code == 404


@pytest.mark.skipif("circle" not in builtin_scenarios(), reason="no circle scenario yet")
def test_circle_run_reports_tracking_metrics():
    *_, metrics, msg, _run_id, _, _ = run("circle", "pid")
    assert "rms error" in text_of(metrics), text_of(msg)


def test_negative_length_is_a_message():
    assert_message_only(run(robot=[2, "paper", -0.5, 0.02, 0.0]), "section length", "-0.5",
                        "invalid")


@pytest.mark.parametrize("robot, words", [
    ([0, "paper", 0.5, 0.02, 0.0], ("number of sections", "invalid")),
    ([2.5, "paper", 0.5, 0.02, 0.0], ("whole number",)),
    ([None, "paper", 0.5, 0.02, 0.0], ("enter a number",)),
    ([2, "paper", 0.5, "abc", 0.0], ("cable distance", "enter a number")),
    ([2, "paper", 0.5, 0.02, -1.0], ("damping", "invalid")),
    ([2, "steel", 0.5, 0.02, 0.0], ("preset",)),
])
def test_invalid_robot_fields_are_messages(robot, words):
    assert_message_only(run(robot=robot), *words)


def test_invalid_gains_are_messages():
    assert_message_only(run(controller="pid", kp=-1.0), "K_p", "invalid")
    assert_message_only(run(controller="smc", mu=None), "μ", "enter a number")
    assert_message_only(run(controller="flc", k_u=0.0), "k_u")


def test_diverging_gains_are_a_message():
    text = assert_message_only(run("step", "pid", kp=1e7, kd=0.0), "diverged")
    assert "t = " in text


@pytest.mark.skipif("circle" not in builtin_scenarios(), reason="no circle scenario yet")
def test_unreachable_path_is_a_message():
    text = assert_message_only(run("circle", "smc", robot=[2, "paper", 0.05, 0.02, 0.0]),
                               "unreachable")
    assert "t = " in text


def test_unknown_scenario_and_controller_are_messages():
    assert_message_only(A.on_run(1, "nope", "smc", *ROBOT, *gains("smc")), "scenario")
    assert_message_only(A.on_run(1, "step", "lqr", *ROBOT, *gains("smc")), "controller")


def test_no_click_changes_nothing():
    assert all(v is no_update for v in A.on_run(0, "step", "smc", *ROBOT, *gains("smc")))


def test_step_with_other_section_counts():
    *_, msg, run_id, _, _ = run("step", "pid", robot=[3, "paper", 0.4, 0.02, 0.0])
    res = A.get_run(run_id).result
    assert res.q.shape[1] == 6, text_of(msg)
    assert res.q_ref[-1].tolist() == pytest.approx(np.deg2rad([80, 90, 110, 180, 80, 90]))


def test_kinematics_shows_tip_and_cables():
    q = [30.0, 10.0, 60.0, -40.0]
    fig, table, tip_text, msg = A.on_kinematics(q, *ROBOT)
    assert msg == ""
    robot = ContinuumRobot.paper(2)
    tip = 1e3 * robot.tip(np.deg2rad(q))
    assert tip_text == "tip position: x = {:.1f} mm, y = {:.1f} mm, z = {:.1f} mm".format(*tip)
    cab = 1e3 * robot.section_cable_lengths(np.deg2rad(q))
    assert f"{cab[1, 2]:.2f}" in text_of(table)
    names = [t["name"] for t in fig["data"]]
    assert "backbone" in names and "disks and cables" in names
    json.dumps(fig)


def test_kinematics_invalid_and_pending_inputs():
    out = A.on_kinematics([30.0, 0.0, 30.0, 0.0], 2, "paper", -1.0, 0.02, 0.0)
    assert out[:3] == (no_update,) * 3
    assert "section length" in text_of(out[3])
    # sliders of the previous N still on the page: wait for the new ones
    assert A.on_kinematics([30.0, 0.0], *ROBOT) == (no_update,) * 4
    out = A.on_kinematics([30.0, None, 0, 0], *ROBOT)
    assert "slider" in text_of(out[3])


def test_kinematics_sliders_follow_n():
    sliders = A.kinematics_sliders(3)
    assert len(sliders) == 6
    assert A.kinematics_sliders("x") is no_update
    assert A.kinematics_sliders(99) is no_update
    _fig, _, tip_text, _ = A.on_kinematics(A.default_q(5), 5, "paper", 0.3, 0.01, 0.0)
    assert "tip position" in tip_text


def test_downloads():
    data, msg = A.on_download_csv(1, "missing")
    assert data is no_update and "press Run" in text_of(msg)
    *_, run_id, _, _ = run("step", "smc")
    data, msg = A.on_download_csv(1, run_id)
    assert msg is no_update
    assert data["filename"] == "hrcr_step_smc.csv"
    assert data["content"].splitlines()[1].startswith("t_s,")


def test_figures_zip():
    import io
    import zipfile

    *_, run_id, _, _ = A.on_run(1, "step", "pid", *ROBOT, *gains("pid"))
    data, msg = A.on_download_figures(1, run_id)
    assert msg is no_update and data["filename"].endswith(".zip")
    z = zipfile.ZipFile(io.BytesIO(base64.b64decode(data["content"])))
    names = z.namelist()
    assert {"responses.png", "errors.png", "robot_final.png"} <= set(names)
    assert all(z.read(n)[:8] == b"\x89PNG\r\n\x1a\n" for n in names)


def test_app_builds_and_lists_the_scenarios():
    app = A.create_app()
    layout = app.layout()
    text = str(layout)
    for name in builtin_scenarios():
        assert repr(name) in text
    assert A.default_scenario() in builtin_scenarios()
    outputs = " ".join(app.callback_map)
    for prop in ("robot-3d.figure", "kin-graph.figure", "frame-slider.value",
                 "download-csv.data", "tension-graph.figure", "act-fields.style"):
        assert prop in outputs


def test_server_keeps_serving_after_bad_input():
    """A request with invalid input gets a message back, and the next request is served."""
    app = A.create_app()
    client = app.server.test_client()
    assert client.get("/").status_code == 200
    body = {
        "output": next(k for k in app.callback_map if "kin-graph.figure" in k),
        "outputs": [{"id": "kin-graph", "property": "figure"},
                    {"id": "kin-cables", "property": "children"},
                    {"id": "kin-tip", "property": "children"},
                    {"id": "kin-message", "property": "children"}],
        "inputs": [[{"id": {"index": j, "type": "kin-q"}, "property": "value", "value": 10.0}
                    for j in range(4)]]
        + [{"id": i, "property": "value", "value": v} for i, v in
           zip(A.ROBOT_IDS, [2, "paper", -3.0, 0.02, 0.0], strict=True)],
        "changedPropIds": ["robot-length.value"],
        "state": [],
    }
    r = client.post("/_dash-update-component", json=body)
    assert r.status_code == 200, r.data[:500]
    assert "section length" in r.get_data(as_text=True)
    body["inputs"][3]["value"] = 0.5
    r = client.post("/_dash-update-component", json=body)
    assert r.status_code == 200 and "tip position" in r.get_data(as_text=True)


# --- actuation (cable tensions) --------------------------------------------------------------


def test_actuation_fields_parse_with_named_errors():
    import math

    from hrcr.actuation import Actuation
    from hrcr.app.inputs import InputError, actuation_for

    assert actuation_for("torque", "junk", "junk") is None  # bounds unused in torque mode
    assert actuation_for("tension", 2.0, 50.0) == Actuation("tension", f_min=2.0, f_max=50.0)
    assert actuation_for("tension", 0, None).f_max == math.inf
    assert actuation_for("tension", 1.0, "").f_max == math.inf
    for args, words in [(("air", 1.0, None), ("actuation", "allowed are torque, tension")),
                        (("tension", -1.0, None), ("f_min", "-1", "invalid")),
                        (("tension", None, None), ("f_min", "enter a number")),
                        (("tension", 5.0, 2.0), ("f_max", "f_min = 5")),
                        (("tension", 1.0, 0.0), ("f_max", "invalid")),
                        (("tension", 1.0, float("inf")), ("f_max", "finite"))]:
        with pytest.raises(InputError) as e:
            actuation_for(*args)
        for w in words:
            assert w in str(e.value), str(e.value)


def test_invalid_actuation_is_a_message():
    assert_message_only(A.on_run(1, "step", "pid", *ROBOT, *gains("pid"), "tension", -2.0, None),
                        "f_min", "invalid")


@pytest.fixture(scope="module")
def tension_run():
    out = A.on_run(1, "step", "pid", *ROBOT, *gains("pid"), "tension", 1.0, None)
    return out, A.get_run(out[5])


def test_tension_run_colours_the_cables_and_plots_the_tensions(tension_run):
    from hrcr.viz import scene as S

    (fig, _resp, payload, _m, msg, run_id, _fmax, _marks), r = tension_run
    assert "tension actuation" in text_of(msg)
    res = r.result
    C = r.robot.n_cables
    assert res.tensions.shape == (len(res.t), C) and np.all(res.tensions >= 1.0 - 1e-9)
    F, col = payload["n_frames"], payload["colors"]
    cab = fig["data"][col["trace"]]
    assert cab["name"] == "cables (tension)" and col["trace"] in payload["traces"]
    assert len(cab["x"]) == col["size"] == len(cab["line"]["color"])
    # the colour scale spans the run's tensions; every value is within it
    lo, hi = cab["line"]["cmin"], cab["line"]["cmax"]
    assert (lo, hi) == pytest.approx(S.tension_range(res.tensions))
    blob = np.frombuffer(r.frames, dtype="<f4")
    assert blob.size == col["offset"] + F * col["size"]
    vals = blob[col["offset"]:].reshape(F, col["size"]).astype(float)
    assert vals.min() >= lo * (1 - 1e-6) and vals.max() <= hi * (1 + 1e-6)
    # the cable points carry the tension of their cable at the frame's time
    times = np.asarray(payload["times"])
    f = S.interpolate_result(res, times, "tensions")
    first = [0]  # the first point of each cable in the joined trace
    n = 12  # ANIM_N
    for i, s in enumerate(r.robot.params.sections):
        P = (i + 1) * n + 1
        start = first[-1]
        first += [start + (j + 1) * (P + 1) for j in range(s.n_cables)]
    for c in range(C):
        np.testing.assert_allclose(vals[:, first[c]], f[:, c], rtol=1e-5)
    # the tension plot: one line per cable, shown for this run
    tf, style, summary = A.on_tensions(run_id)
    assert "peak" in summary and f"{res.tensions.max():.4g} N" in summary
    assert style == {"display": "block"}
    lines = [d for d in tf["data"] if d["name"].startswith("cable ")]
    assert len(lines) == C and lines[0]["name"] == "cable 1.1" and lines[-1]["name"] == "cable 2.3"
    assert max(max(d["y"]) for d in lines) == pytest.approx(res.tensions.max(), rel=1e-4)
    json.dumps(tf)
    json.dumps(payload)


def test_torque_run_hides_the_tension_plot():
    *_, run_id, _, _ = run("step", "pid")
    assert A.get_run(run_id).result.tensions is None
    assert A.on_tensions(run_id)[1:] == ({"display": "none"}, "")
    assert A.on_tensions("nope")[1] == {"display": "none"}
    assert A.on_actuation("tension") == {"display": "block"}
    assert A.on_actuation("torque") == {"display": "none"}


def test_page_serves_the_player_and_style_as_assets():
    """The JavaScript and CSS are files in app/assets, served by Dash and shipped as package
    data (a non-editable install has them)."""
    import shutil
    import subprocess
    import tomllib
    from pathlib import Path

    from hrcr.app.layout import ASSETS

    client = A.create_app(warm=False).server.test_client()
    html = client.get("/").get_data(as_text=True)
    for name in ("hrcr.js", "style.css"):
        assert (ASSETS / name).is_file() and f"assets/{name}" in html
        r = client.get(f"/assets/{name}")
        assert r.status_code == 200 and r.data == (ASSETS / name).read_bytes()
    assert b"window.hrcr" in client.get("/assets/hrcr.js").data
    pyproject = Path(__file__).resolve().parents[1] / "pyproject.toml"
    if pyproject.is_file():
        data = tomllib.loads(pyproject.read_text())["tool"]["setuptools"]["package-data"]
        assert {"app/assets/*.js", "app/assets/*.css"} <= set(data["hrcr"])
    node = shutil.which("node")
    if node:  # the player parses as JavaScript
        subprocess.run([node, "--check", str(ASSETS / "hrcr.js")], check=True)


def test_warm_up_runs_every_step_without_an_error(caplog):
    """The warm-up logs an exception and goes on if a step fails: none may (its planar IK
    once started off the target's plane and failed at every start of the app)."""
    import logging

    from hrcr.app.state import warm_up

    with caplog.at_level(logging.INFO, logger="hrcr.app"):
        warm_up()
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR], caplog.text
    assert "warm-up done" in caplog.text
