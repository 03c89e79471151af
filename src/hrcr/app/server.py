"""The hrcr web app (Dash + Plotly 3D), served locally.

Two modes share one robot description (number of sections, preset, section length,
cable distance, damping):

* **Simulation** — choose a scenario (step, circle, sine, helix, …), a controller and
  its gains, and run it. The server simulates, computes the robot geometry of every
  displayed frame at once (batched kinematics); the page fetches it once as one
  binary float32 blob (``FRAMES_URL``); play / pause / scrub and the time cursor then
  run in the browser (clientside callbacks, no round trip to Python). The response
  plots, the metrics table and downloads (CSV data, PNG figures) follow each run.
  Actuation is torque (the paper) or tension: τ allocated to cable tensions within
  f_min … f_max (:class:`hrcr.actuation.Actuation`); a tension run draws the cables
  coloured by their tension in the 3D view and adds a plot of every cable's tension.
* **Kinematics** — sliders for every θ_i, φ_i move the robot live and show the cable
  lengths (eq. 18) and the tip position; each update computes only the backbone,
  disks, cables and tips of one configuration.

Invalid input (a negative length, an unreachable path, gains that make the run
diverge) is reported in the page; callbacks never let an exception out, and the
server keeps serving. Inputs are numbers and choices only: no user text is evaluated.

This module only wires the parts together; each concept has its module:

* :mod:`.inputs` — the page's fields, their defaults and their parsing (named errors);
* :mod:`.state` — cached robots, finished runs, the locks;
* :mod:`.frames` — the animation packed as one binary blob;
* :mod:`.figures` — response and tension plots, metrics table, kinematics view;
* :mod:`.layout` — the page; ``assets/hrcr.js`` (the player) and ``assets/style.css``;
* :mod:`.callbacks` — the callbacks as plain functions (tested without a browser),
  registered here by :func:`create_app`.

The names tests and the CLI import from here (``on_run``, ``get_run``, ``GAINS``, …)
are re-exported.
"""

from __future__ import annotations

import logging
import threading

from .callbacks import (
    RUN_OUTPUTS,
    _error_text,
    on_actuation,
    on_controller,
    on_download_csv,
    on_download_figures,
    on_kinematics,
    on_mode,
    on_run,
    on_tensions,
)
from .figures import (
    figures_zip,
    kinematics_view,
    metrics_table,
    response_figure,
    response_placeholder,
    scene_placeholder,
    tension_figure,
)
from .frames import ANIM_N, APP_FPS, FRAMES_URL, KIN_N, RING_POINTS, animation_payload
from .inputs import (
    ACTUATION_IDS,
    CONTROLLERS,
    GAIN_IDS,
    GAINS,
    MAX_SECTIONS,
    ROBOT_DEFAULTS,
    ROBOT_IDS,
    InputError,
    actuation_for,
    controller_gains,
    default_q,
    default_scenario,
    robot_params,
    scenario_for,
    scenario_names,
)
from .layout import ASSETS, INDEX, kinematics_sliders, layout, message
from .state import Run, find_run, get_run, robot_for, simulate_run, warm_up

__all__ = [
    "ACTUATION_IDS",
    "ANIM_N",
    "APP_FPS",
    "CONTROLLERS",
    "FRAMES_URL",
    "GAINS",
    "GAIN_IDS",
    "KIN_N",
    "MAX_SECTIONS",
    "RING_POINTS",
    "ROBOT_DEFAULTS",
    "ROBOT_IDS",
    "RUN_OUTPUTS",
    "InputError",
    "Run",
    "actuation_for",
    "animation_payload",
    "controller_gains",
    "create_app",
    "default_q",
    "default_scenario",
    "figures_zip",
    "get_run",
    "kinematics_sliders",
    "kinematics_view",
    "metrics_table",
    "on_actuation",
    "on_controller",
    "on_download_csv",
    "on_download_figures",
    "on_kinematics",
    "on_mode",
    "on_run",
    "on_tensions",
    "response_figure",
    "response_placeholder",
    "robot_for",
    "robot_params",
    "run",
    "scenario_for",
    "scenario_names",
    "scene_placeholder",
    "serve_in_thread",
    "simulate_run",
    "tension_figure",
    "warm_up",
]

log = logging.getLogger("hrcr.app")


def create_app(*, warm: bool = True):
    """The Dash app (not yet serving); ``warm`` starts :func:`warm_up` in the background."""
    import dash
    from dash import ALL, Input, Output, State

    def on_error(err):  # a last resort: report in the page, keep serving
        log.error("callback error: %s", err)
        dash.set_props("message", {"children": message(_error_text(err))})

    if warm:
        threading.Thread(target=warm_up, name="hrcr-warm-up", daemon=True).start()
    app = dash.Dash(__name__, title="hrcr", update_title=None, index_string=INDEX,
                    serve_locally=True, on_error=on_error, assets_folder=str(ASSETS))
    app.layout = layout

    @app.server.route(FRAMES_URL + "<run_id>")
    def frames(run_id):  # the packed geometry of a run, binary
        from flask import Response

        r = find_run(run_id)
        if r is None or not r.frames:
            return Response("unknown run", status=404, mimetype="text/plain")
        return Response(r.frames, mimetype="application/octet-stream",
                        headers={"Cache-Control": "no-store"})

    robot_states = [State(i, "value") for i in ROBOT_IDS]
    app.callback(
        Output("robot-3d", "figure"), Output("response-graph", "figure"),
        Output("anim-store", "data"), Output("metrics", "children"),
        Output("message", "children"), Output("run-id", "data"),
        Output("frame-slider", "max"), Output("frame-slider", "marks"),
        Input("run-btn", "n_clicks"), State("scenario", "value"), State("controller", "value"),
        *robot_states, *[State(g, "value") for g in GAIN_IDS],
        *[State(a, "value") for a in ACTUATION_IDS], State("dob", "value"),
        prevent_initial_call=True,
    )(on_run)
    app.callback(Output("tension-graph", "figure"), Output("tension-box", "style"),
                 Output("tension-summary", "children"),
                 Input("run-id", "data"), prevent_initial_call=True)(on_tensions)
    app.callback(Output("act-fields", "style"), Input("act-mode", "value"))(on_actuation)
    app.callback([Output(f"gains-{c}", "style") for c in GAINS],
                 Input("controller", "value"))(on_controller)
    app.callback(Output("sim-view", "style"), Output("kin-view", "style"),
                 Input("mode", "value"))(on_mode)
    app.callback(Output("kin-sliders", "children"), Input("robot-n", "value"),
                 prevent_initial_call=True)(kinematics_sliders)
    app.callback(
        Output("kin-graph", "figure"), Output("kin-cables", "children"),
        Output("kin-tip", "children"),
        Output("kin-message", "children"),
        Input({"type": "kin-q", "index": ALL}, "value"),
        *[Input(i, "value") for i in ROBOT_IDS],
    )(on_kinematics)
    app.callback(Output("download-csv", "data"), Output("dl-message", "children"),
                 Input("dl-csv-btn", "n_clicks"), State("run-id", "data"),
                 prevent_initial_call=True)(on_download_csv)
    app.callback(Output("download-figures", "data"),
                 Output("dl-message", "children", allow_duplicate=True),
                 Input("dl-fig-btn", "n_clicks"), State("run-id", "data"),
                 prevent_initial_call=True)(on_download_figures)
    app.clientside_callback(
        "function(a, b, c, d, e, f) { return window.hrcr.control(a, b, c, d, e, f); }",
        Output("frame-slider", "value"), Output("anim-interval", "disabled"),
        Output("play-btn", "children"), Output("anim-time", "children"),
        Input("play-btn", "n_clicks"), Input("anim-store", "data"),
        Input("anim-interval", "n_intervals"), Input("frame-slider", "value"),
        Input("anim-speed", "value"), Input("mode", "value"),
        prevent_initial_call=True,
    )
    return app


def run(host: str = "127.0.0.1", port: int = 8050, *, debug: bool = False) -> None:
    """Serve the app on ``host:port`` (default: this machine only) until interrupted."""
    if not debug:  # one log line per callback is noise for a local app
        logging.getLogger("werkzeug").setLevel(logging.WARNING)
    app = create_app()
    app.run(host=host, port=port, debug=debug)


def serve_in_thread(host: str = "127.0.0.1", port: int = 0):
    """Start the app in a background thread (tests, benchmarks).

    Returns ``(url, stop)``; ``stop()`` shuts the server down.
    """
    from werkzeug.serving import make_server

    app = create_app()
    srv = make_server(host, port, app.server, threaded=True)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    url = f"http://{host}:{srv.server_port}/"

    def stop():
        srv.shutdown()
        th.join(5)

    return url, stop
