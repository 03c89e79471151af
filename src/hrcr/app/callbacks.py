"""The page's callbacks as plain functions (testable without a browser): each turns the
fields of the page into library calls and the results into figures, tables and a
message. Invalid input and failed runs become a message in the page; no exception gets
out, and the server keeps serving."""

from __future__ import annotations

import logging
import time

import numpy as np

from .figures import (
    figures_zip,
    kinematics_view,
    metrics_table,
    response_figure,
    tension_figure,
    tension_summary,
)
from .frames import animation_payload
from .inputs import (
    ACTUATION_DEFAULTS,
    ACTUATION_IDS,
    CONTROLLERS,
    GAIN_IDS,
    GAINS,
    ROBOT_IDS,
    InputError,
    actuation_for,
    number,
    robot_params,
)
from .layout import html_table, kinematics_sliders, message
from .state import find_run, get_run, simulate_run

__all__ = [
    "RUN_OUTPUTS",
    "kinematics_sliders",
    "on_actuation",
    "on_controller",
    "on_download_csv",
    "on_download_figures",
    "on_kinematics",
    "on_mode",
    "on_run",
    "on_tensions",
]

log = logging.getLogger("hrcr.app")


def _no_update():
    from dash import no_update

    return no_update



def _error_text(exc: Exception) -> str:
    from ..simulate import DivergenceError

    if isinstance(exc, DivergenceError):
        return f"The run diverged: {exc}. Try smaller gains or another controller."
    if isinstance(exc, InputError):
        return str(exc)
    if isinstance(exc, ValueError | TypeError):
        return f"Invalid input: {exc}"
    return f"Unexpected error ({type(exc).__name__}): {exc}"


RUN_OUTPUTS = 8


def on_run(n_clicks, scenario, controller, *values):
    """Run callback. ``values``: the robot fields (:data:`ROBOT_IDS`), the gain fields
    (:data:`GAIN_IDS`), then the actuation fields (:data:`ACTUATION_IDS`; default torque
    mode when left out), then the DOB checkbox (optional). Returns (3D figure, response
    figure, animation payload,
    metrics, message, run id, frame slider max, frame slider marks)."""
    nu = _no_update()
    if not n_clicks:
        return (nu,) * RUN_OUTPUTS
    nr, ng = len(ROBOT_IDS), len(GAIN_IDS)
    robot_vals = values[:nr]
    gain_vals = values[nr:nr + ng]
    na = len(ACTUATION_IDS)
    act_vals = values[nr + ng:nr + ng + na] or [ACTUATION_DEFAULTS[k] for k in ACTUATION_IDS]
    dob = bool(values[nr + ng + na]) if len(values) > nr + ng + na else False
    try:
        params = robot_params(*robot_vals)
        prefix = f"gain-{controller}-"
        gains = {gid[len(prefix):]: v for gid, v in zip(GAIN_IDS, gain_vals, strict=True)
                 if gid.startswith(prefix)}
        actuation = actuation_for(*act_vals)
        t0 = time.perf_counter()
        run_ = simulate_run(scenario, controller, gains, params, actuation, dob=dob)
        fig3d, payload = animation_payload(run_)
        resp = response_figure(run_)
        header, rows, caption = metrics_table(run_)
        t_all = time.perf_counter() - t0
    except Exception as exc:  # every failure becomes a message in the page
        if not isinstance(exc, ValueError | TypeError):
            log.exception("run failed")
        return nu, nu, nu, nu, message(_error_text(exc)), nu, nu, nu
    F = payload["n_frames"]
    step = max(1, int(round(F / 6)))
    marks = {k: f"{payload['times'][k]:.3g} s" for k in range(0, F, step)}
    mode = "" if actuation is None else ", tension actuation"
    msg = message(f"{run_.scenario.name} with {dict(CONTROLLERS)[controller]}{mode}: "
                   f"{run_.result.t[-1]:g} s simulated in {run_.simulate_s:.2f} s "
                   f"(page data ready in {t_all:.2f} s).", "ok")
    return (fig3d, resp, payload, html_table(header, rows, "metrics-table", caption), msg,
            run_.id, F - 1, marks)


def on_kinematics(q_deg, *robot_vals):
    """Kinematics callback: slider values (deg) and the robot fields → (3D figure,
    cable-length table, tip text, message)."""
    nu = _no_update()
    try:
        params = robot_params(*robot_vals)
        n = params.n_sections
        if q_deg is None or len(q_deg) != 2 * n:
            return nu, nu, nu, nu  # the sliders for the new N are on their way
        q = np.deg2rad([number("slider", v) for v in q_deg])
        fig, cab, tip = kinematics_view(params, q)
    except Exception as exc:
        if not isinstance(exc, ValueError | TypeError):
            log.exception("kinematics failed")
        return nu, nu, nu, message(_error_text(exc))
    C = cab.shape[1]
    table = html_table(["section"] + [f"cable {j + 1} [mm]" for j in range(C)],
                        [[str(i + 1)] + [f"{1e3 * v:.2f}" for v in cab[i]] for i in range(n)],
                        "kin-cable-table", "cable lengths (eq. 18)")
    tip_text = "tip position: x = {:.1f} mm, y = {:.1f} mm, z = {:.1f} mm".format(*(1e3 * tip))
    return fig, table, tip_text, ""



def on_download_csv(n_clicks, run_id):
    from dash import dcc

    if not n_clicks:
        return _no_update(), _no_update()
    try:
        r = get_run(run_id)
        return dcc.send_string(r.result.to_csv(),
                               f"hrcr_{r.scenario.name}_{r.controller}.csv"), _no_update()
    except Exception as exc:
        return _no_update(), message(_error_text(exc))


def on_download_figures(n_clicks, run_id):
    from dash import dcc

    if not n_clicks:
        return _no_update(), _no_update()
    try:
        r = get_run(run_id)
        return dcc.send_bytes(figures_zip(r),
                              f"hrcr_{r.scenario.name}_{r.controller}_figures.zip"), _no_update()
    except Exception as exc:
        log.exception("figures failed")
        return _no_update(), message(_error_text(exc))


def on_controller(controller):
    """Show the gain fields of the chosen controller only."""
    return [{"display": "block" if c == controller else "none"} for c in GAINS]


def on_mode(mode):
    show, hide = {"display": "block"}, {"display": "none"}
    return (show, hide) if mode == "sim" else (hide, show)



def on_actuation(mode):
    """Show the tension bounds in tension mode only."""
    return {"display": "block" if mode == "tension" else "none"}


def on_tensions(run_id):
    """The tension plot of the run ``run_id``, the style of its box and a line of tension
    metrics: shown for a run with cable tensions, hidden otherwise."""
    nu = _no_update()
    r = find_run(run_id)
    if r is None or getattr(r.result, "tensions", None) is None:
        return nu, {"display": "none"}, ""
    try:
        return tension_figure(r), {"display": "block"}, tension_summary(r)
    except Exception:  # the plot is an extra: the rest of the page stands
        log.exception("tension plot failed")
        return nu, {"display": "none"}, ""
