"""The hrcr web app (Dash + Plotly 3D), served locally.

Two modes share one robot description (number of sections, preset, section length,
cable distance, damping):

* **Simulation** — choose a scenario (step, circle, sine, helix, …), a controller and
  its gains, and run it. The server simulates, computes the robot geometry of every
  displayed frame at once (batched kinematics); the page fetches it once as one
  binary float32 blob (``FRAMES_URL``); play / pause / scrub and the time cursor then
  run in the browser (clientside callbacks, no round trip to Python). The response
  plots, the metrics table and downloads (CSV data, PNG figures) follow each run.
* **Kinematics** — sliders for every θ_i, φ_i move the robot live and show the cable
  lengths (eq. 18) and the tip position; each update computes only the backbone,
  disks, cables and tips of one configuration.

Invalid input (a negative length, an unreachable path, gains that make the run
diverge) is reported in the page; callbacks never let an exception out, and the
server keeps serving. Inputs are numbers and choices only: no user text is evaluated.

The callbacks are plain module functions (:func:`on_run`, :func:`on_kinematics`, …)
registered by :func:`create_app`, so they can be tested without a browser.
"""

from __future__ import annotations

import io
import logging
import math
import threading
import time
import uuid
import zipfile
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from ..controllers.registry import REGISTRY
from ..params import RobotParams, paper, paper_consistent
from ..robot import ContinuumRobot
from ..viz import scene as S

__all__ = [
    "create_app",
    "kinematics_view",
    "on_kinematics",
    "on_run",
    "robot_params",
    "run",
    "simulate_run",
]

log = logging.getLogger("hrcr.app")

#: where the page fetches the packed frames of a run
FRAMES_URL = "/_hrcr/frames/"
#: displayed frames per simulated second
APP_FPS = 25
#: backbone points per section in the animation / in the kinematics view
ANIM_N = 12
KIN_N = 16
RING_POINTS = 16
MAX_SECTIONS = 8
TRAJECTORY_KINDS = ("step", "circle", "sine", "helix")
#: (name, label) of the controllers offered, from the registry (the paper's first)
CONTROLLERS = tuple((n, REGISTRY[n].label) for n in
                    ("smc", "pid", "flc", *[m for m in REGISTRY if m not in ("smc", "pid", "flc")]))
#: gain inputs per controller: (id, label, default), from the registry
GAINS = {n: tuple((g.name, g.label, g.default) for g in REGISTRY[n].gains) for n, _ in CONTROLLERS}
GAIN_IDS = [f"gain-{c}-{g}" for c, gs in GAINS.items() for g, _, _ in gs]
ROBOT_IDS = ["robot-n", "robot-preset", "robot-length", "robot-alpha", "robot-damping"]
ROBOT_DEFAULTS = {"robot-n": 2, "robot-preset": "paper", "robot-length": 0.5,
                  "robot-alpha": 0.02, "robot-damping": 0.0}


class InputError(ValueError):
    """A value typed in the page is missing or out of range."""


# --- robot, scenario, run --------------------------------------------------------------------


def _number(label: str, value, *, lo: float | None = None, lo_open: bool = False,
            integer: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{label}: enter a number (got {value!r})") from None
    if not math.isfinite(v):
        raise InputError(f"{label} = {value!r} is invalid: enter a finite number")
    if integer and v != int(v):
        raise InputError(f"{label} = {value!r} is invalid: enter a whole number")
    if lo is not None and (v <= lo if lo_open else v < lo):
        rng = f"({lo:g}, inf)" if lo_open else f"[{lo:g}, inf)"
        raise InputError(f"{label} = {v:g} is invalid: allowed range is {rng}")
    return int(v) if integer else v


def robot_params(n_sections=2, preset="paper", length=0.5, cable_distance=0.02,
                 damping=0.0) -> RobotParams:
    """The paper robot with the page's edits: N sections, each of the given length
    (disk spacing scaled with it), cable distance α and damping."""
    n = _number("number of sections", n_sections, lo=1, integer=True)
    if n > MAX_SECTIONS:
        raise InputError(f"number of sections = {n} is invalid: allowed range is 1..{MAX_SECTIONS}")
    if preset not in ("paper", "paper_consistent"):
        raise InputError(f"preset = {preset!r} is invalid: allowed are paper, paper_consistent")
    L = _number("section length [m]", length, lo=0, lo_open=True)
    a = _number("cable distance α [m]", cable_distance, lo=0, lo_open=True)
    d = _number("damping [N·m·s/rad]", damping, lo=0)
    base = paper(n) if preset == "paper" else paper_consistent(n)
    s0 = base.sections[0]
    sec = replace(s0, length=L, disk_spacing=s0.disk_spacing * L / s0.length, cable_distance=a)
    return replace(base, sections=(sec,) * n, damping=d)


_ROBOTS: OrderedDict[RobotParams, ContinuumRobot] = OrderedDict()
_LOCK = threading.Lock()
_MPL_LOCK = threading.Lock()  # pyplot is not thread-safe; separate from the run lock


def robot_for(params: RobotParams) -> ContinuumRobot:
    """A (cached) robot for the parameters."""
    with _LOCK:
        rob = _ROBOTS.get(params)
        if rob is None:
            rob = ContinuumRobot(params)
            _ROBOTS[params] = rob
            while len(_ROBOTS) > 16:
                _ROBOTS.popitem(last=False)
        return rob


def scenario_names() -> list[str]:
    """Built-in scenarios, the paper's four first (those that exist)."""
    from ..scenario import builtin_scenarios

    names = builtin_scenarios()
    return [k for k in TRAJECTORY_KINDS if k in names] + [k for k in names
                                                          if k not in TRAJECTORY_KINDS]


def default_scenario() -> str:
    names = scenario_names()
    for k in ("circle", "helix", "step"):
        if k in names:
            return k
    return names[0]


def scenario_for(name: str, params: RobotParams):
    """The built-in scenario ``name`` on the robot ``params``. A step with another number
    of sections repeats its per-section targets; a path drops an initial guess made for
    another number of sections."""
    from ..scenario import load_scenario

    if name not in scenario_names():
        raise InputError(f"scenario = {name!r} is invalid: allowed are {scenario_names()}")
    sc = load_scenario(name)
    n = params.n_sections
    if sc.kind == "step" and sc.robot.n_sections != n:
        step = {k: np.resize(np.asarray(v).reshape(-1, 2), (n, 2)).reshape(-1)
                for k, v in sc.step.items()}
        sc = replace(sc, step=step)
    if sc.kind != "step" and sc.robot.n_sections != n and "q_guess" in sc.path:
        sc = replace(sc, path={k: v for k, v in sc.path.items() if k != "q_guess"})
    return replace(sc, robot=params)


def controller_gains(controller: str, values: dict) -> dict:
    """Constructor arguments of ``controller`` from the page's gain fields."""
    if controller not in GAINS:
        raise InputError(f"controller = {controller!r} is invalid: allowed are {list(GAINS)}")
    label = dict(CONTROLLERS)[controller]
    return {key: _number(f"{label}: {lab}", values.get(key), lo=0)
            for key, lab, _ in GAINS[controller]}


@dataclass
class Run:
    """One finished run of the app."""

    id: str
    scenario: object
    controller: str
    robot: ContinuumRobot
    result: object
    simulate_s: float
    frames: bytes = b""  # the packed animation geometry, served at FRAMES_URL + id


_RUNS: OrderedDict[str, Run] = OrderedDict()


def simulate_run(scenario: str, controller: str, gains: dict, params: RobotParams,
                 dob: bool = False) -> Run:
    """Simulate ``scenario`` with ``controller`` on the robot (with the disturbance
    observer at its default bandwidth when ``dob``); keep it for downloads."""
    from dataclasses import replace

    from ..studies import run_scenario

    sc = scenario_for(scenario, params)
    if dob:
        from ..controllers.dob import DisturbanceObserver

        sc = replace(sc, dob=sc.dob or DisturbanceObserver())
    robot = robot_for(params)
    kw = controller_gains(controller, gains)
    t0 = time.perf_counter()
    res = run_scenario(sc, [controller], robot=robot, gains={controller: kw})[controller]
    dt = time.perf_counter() - t0
    run_ = Run(uuid.uuid4().hex[:12], sc, controller, robot, res, dt)
    with _LOCK:
        _RUNS[run_.id] = run_
        while len(_RUNS) > 8:
            _RUNS.popitem(last=False)
    return run_


def get_run(run_id) -> Run:
    with _LOCK:
        r = _RUNS.get(run_id) if run_id else None
    if r is None:
        raise InputError("no run to download: press Run first")
    return r


# --- what the page shows ---------------------------------------------------------------------


def _downsample(n: int, limit: int = 1500) -> slice:
    return slice(0, None, max(1, math.ceil(n / limit)))


def animation_payload(run_: Run, fps: float = APP_FPS) -> tuple[dict, dict]:
    """The 3D figure at frame 0 and the packed geometry of every frame.

    Returns ``(figure, payload)``. The payload (small, JSON) holds the frame times, the
    figure indices of the moving traces with fixed point counts, and the URL of the
    geometry, which is stored in ``run_.frames`` as little-endian float32: the points of
    each moving trace for every frame (trace → coordinate → frame → point; ``n_data``
    values), then the tip of every frame (coordinate → frame) for the travelled path.
    The page fetches it once, as binary.
    """
    robot, res = run_.robot, run_.result
    T = float(res.t[-1])
    F = max(2, int(round(T * fps)) + 1)
    times = S.frame_times(T, F)
    geom = S.robot_geometry(robot, S.interpolate_result(res, times), n=ANIM_N,
                            ring_points=RING_POINTS)
    desired_full = S.desired_tip_path(robot, res)
    targets = robot.tip(S.interpolate_result(res, times, "q_ref"))
    layers = S.plotly_layers(geom, targets)
    static = S.static_traces(robot, base_radius=geom.base_radius,
                             desired=desired_full[_downsample(len(desired_full), 800)])
    base = len(static)
    fixed = [("robot", layers.robot), ("thin", layers.thin), ("markers", layers.markers)]
    blocks, sizes, offsets, idx, off = [], [], [], [], 0
    for name, arr in fixed:
        blocks.append(np.transpose(arr, (2, 0, 1)).reshape(-1))
        sizes.append(arr.shape[1])
        offsets.append(off)
        idx.append(base + S.MOVING.index(name))
        off += arr.size
    centre, half = S.scene_bounds(geom.backbone, desired_full, geom.rings[0], res.tips)
    layout = S.scene_layout(robot, centre, half)
    layout.update(meta={"run": run_.id}, height=520)
    figure = {"data": static + S.moving_traces(layers, 0), "layout": layout}
    payload = {
        "run": run_.id,
        "n_frames": F,
        "dt": T / (F - 1),
        "t_final": T,
        "times": np.round(times, 4).tolist(),
        "traces": idx,
        "sizes": sizes,
        "offsets": offsets,
        "travelled": base + S.MOVING.index("travelled"),
        "n_data": int(off),
        "url": FRAMES_URL + run_.id,
    }
    run_.frames = np.concatenate(blocks + [layers.travelled.T.reshape(-1)]).astype("<f4").tobytes()
    return figure, payload


def response_figure(run_: Run) -> dict:
    """Time plots of the coordinates (with references) and of the tip error (the page
    draws the animation's time cursor over them)."""
    robot, res = run_.robot, run_.result
    sl = _downsample(len(res.t))
    t = np.round(res.t[sl], 4).tolist()
    panels = S.coordinate_panels(res.coordinates)
    rows = len(panels) + 1
    gap = 0.03
    h = (1.0 - gap * (rows - 1)) / rows
    data, layout = [], {}
    for r in range(rows):
        top = 1.0 - r * (h + gap)
        ax = "" if r == 0 else str(r + 1)
        layout[f"yaxis{ax}"] = {"domain": [top - h, top], "anchor": f"x{ax}",
                                "title": {"text": "", "font": {"size": 11}}}
        layout[f"xaxis{ax}"] = {"anchor": f"y{ax}", "showticklabels": r == rows - 1}
        if r:
            layout[f"xaxis{ax}"]["matches"] = "x"
    for r, idx in enumerate(panels):
        ax = "" if r == 0 else str(r + 1)
        for j in idx:
            name = res.coordinates[j]
            col = S.section_color(j // 2)
            sym = name.replace("theta", "θ").replace("phi", "φ")
            data.append({"type": "scatter", "mode": "lines", "x": t, "name": sym,
                         "y": np.round(np.rad2deg(res.q[sl, j]), 4).tolist(),
                         "xaxis": f"x{ax}", "yaxis": f"y{ax}", "line": {"color": col}})
            data.append({"type": "scatter", "mode": "lines", "x": t, "name": f"{sym} ref",
                         "y": np.round(np.rad2deg(res.q_ref[sl, j]), 4).tolist(),
                         "xaxis": f"x{ax}", "yaxis": f"y{ax}", "showlegend": False,
                         "line": {"color": col, "dash": "dash", "width": 1}})
        names = [res.coordinates[j] for j in idx]
        label = names[0] if len(names) == 1 else ("θ_i" if names[0].startswith("theta")
                                                  else "φ_i")
        label = label.replace("theta", "θ").replace("phi", "φ")
        layout[f"yaxis{ax}"]["title"]["text"] = f"{label} [deg]"
    ax = str(rows) if rows > 1 else ""
    err = S.tip_error_mm(robot, res)[sl]
    data.append({"type": "scatter", "mode": "lines", "x": t, "y": np.round(err, 4).tolist(),
                 "name": "tip error", "xaxis": f"x{ax}", "yaxis": f"y{ax}",
                 "line": {"color": "#000000", "width": 1.5}})
    layout[f"yaxis{ax}"]["title"]["text"] = "tip error [mm]"
    layout[f"xaxis{ax}"]["title"] = {"text": "t [s]"}
    layout.update(
        height=120 * rows + 80, margin={"l": 60, "r": 10, "t": 10, "b": 40},
        legend={"orientation": "h", "y": 1.02, "yanchor": "bottom", "x": 0},
        meta={"run": run_.id},
    )
    return {"data": data, "layout": layout}


def _static_result(robot: ContinuumRobot, q: np.ndarray, t_final: float = 1.0):
    """A 'run' that holds the robot still at q (for the page's first view)."""
    from types import SimpleNamespace

    from ..simulate import coordinate_names

    t = np.array([0.0, t_final])
    Q = np.repeat(np.asarray(q, dtype=np.float64)[None], 2, axis=0)
    return SimpleNamespace(t=t, q=Q, q_ref=Q, tips=robot.section_tips(Q),
                           coordinates=coordinate_names(robot.n_sections))


def scene_placeholder(n_sections: int = 2) -> dict:
    """The 3D view the page opens with: the paper robot at rest, drawn with the same
    traces as a run (so that the first run only updates them)."""
    from types import SimpleNamespace

    robot = robot_for(paper(n_sections))
    q = np.tile(np.deg2rad([30.0, 0.0]), n_sections)
    fig, _ = animation_payload(SimpleNamespace(id="none", robot=robot,
                                               result=_static_result(robot, q)), fps=1)
    return fig


def response_placeholder(n_sections: int = 2) -> dict:
    """The response plots without data (the page opens with them, so that the first run
    only fills them in)."""
    from types import SimpleNamespace

    from ..simulate import coordinate_names

    robot = robot_for(paper(n_sections))
    z = np.zeros((0, robot.n_q))
    res = SimpleNamespace(t=np.zeros(0), q=z, q_ref=z, tips=np.zeros((0, n_sections, 3)),
                          coordinates=coordinate_names(n_sections))
    fig = response_figure(SimpleNamespace(id="none", robot=robot, result=res))
    for tr in fig["data"]:
        tr["showlegend"] = False
    return fig


def _fmt(v, digits=3) -> str:
    return "—" if v is None else f"{v:.{digits}g}"


def metrics_table(run_: Run) -> tuple[list[str], list[list[str]], str]:
    """(header, rows, caption) of the metrics of a run."""
    from ..metrics import tracking_metrics

    res, robot, sc = run_.result, run_.robot, run_.scenario
    if sc.kind == "step":
        m = res.metrics()
        header = ["coordinate", "overshoot [%]", "rise time [s]", "settling 2 % [s]",
                  "settling 5 % [s]", "steady-state error [deg]", "peak |τ| [N·m]"]
        rows = [[c.replace("theta", "θ").replace("phi", "φ"), _fmt(v["overshoot_pct"]),
                 _fmt(v["rise_time_s"]), _fmt(v["settling_time_2pct_s"]),
                 _fmt(v["settling_time_5pct_s"]), _fmt(v["steady_state_error_deg"]),
                 _fmt(v["peak_torque_Nm"])] for c, v in m.items()]
        return header, rows, "step metrics per coordinate"
    tm = tracking_metrics(res.t, res.tip, S.desired_tip_path(robot, res))
    header = ["metric", "value"]
    rows = [[k.replace("_mm", " [mm]").replace("_", " "), _fmt(v, 4)] for k, v in tm.items()]
    rows += [[f"peak |τ| {c.replace('theta', 'θ').replace('phi', 'φ')} [N·m]",
              _fmt(float(np.max(np.abs(res.tau[:, j]))))] for j, c in enumerate(res.coordinates)]
    return header, rows, "tip tracking error (task space) and peak torques"


def figures_zip(run_: Run) -> bytes:
    """PNG figures of a run (responses, errors, the robot at the end) in a zip."""
    from ..viz import figures as F
    from ..viz.animation import snapshot_png

    res, name = run_.result, run_.controller
    label = F.LABELS.get(name, name)
    buf = io.BytesIO()
    with _MPL_LOCK, zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for fname, fig in (
            ("responses.png", F.response_figure({name: res}, f"{run_.scenario.name}: {label}")),
            ("errors.png", F.error_figure(res, f"{run_.scenario.name}: {label} errors")),
        ):
            fb = io.BytesIO()
            fig.savefig(fb, format="png", dpi=110, bbox_inches="tight")
            F._plt().close(fig)
            z.writestr(fname, fb.getvalue())
        z.writestr("robot_final.png", snapshot_png(run_.robot, res))
    return buf.getvalue()


def kinematics_view(params: RobotParams, q: np.ndarray) -> tuple[dict, np.ndarray, np.ndarray]:
    """The 3D figure of the robot at q, its cable lengths (N, C) m and its tip (3,) m."""
    robot = robot_for(params)
    q = np.asarray(q, dtype=np.float64)
    geom = S.robot_geometry(robot, q[None], n=KIN_N, ring_points=RING_POINTS)
    reach = float(np.sum(robot.lengths))
    layout = S.scene_layout(robot, np.zeros(3), 1.02 * reach, uirevision="kin", zoom=0.8)
    layout["height"] = 560
    traces = [t for t in S.plotly_traces(robot, geom, 0) if t["name"] != "travelled tip path"]
    fig = {"data": traces, "layout": layout}
    return fig, robot.section_cable_lengths(q), geom.tips[0, -1]


def default_q(n: int) -> list[float]:
    """Slider start values (deg): θ_i = 40°, φ_1 = 0°, later sections turned by 45°."""
    return [v for i in range(n) for v in (40.0, 45.0 if i else 0.0)]


# --- callbacks (plain functions) ------------------------------------------------------------


def _no_update():
    from dash import no_update

    return no_update


def _message(text: str, kind: str = "error"):
    from dash import html

    colours = {"error": ("#fdecea", "#a11"), "ok": ("#edf7ed", "#1e4620")}
    bg, fg = colours[kind]
    return html.Div(text, className=f"hrcr-{kind}", role="alert" if kind == "error" else None,
                    style={"background": bg, "color": fg, "padding": "6px 10px",
                           "borderRadius": "4px", "whiteSpace": "pre-wrap"})


def _html_table(header, rows, table_id, caption=None):
    from dash import html

    th = {"textAlign": "left", "padding": "2px 10px", "borderBottom": "1px solid #999"}
    td = {"padding": "2px 10px", "borderBottom": "1px solid #eee"}
    children = [html.Caption(caption, style={"textAlign": "left", "color": "#555"})] \
        if caption else []
    children += [html.Thead(html.Tr([html.Th(h, style=th) for h in header])),
                 html.Tbody([html.Tr([html.Td(c, style=td) for c in r]) for r in rows])]
    return html.Table(children, id=table_id, style={"borderCollapse": "collapse",
                                                    "fontSize": "13px"})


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
    """Run callback. ``values``: the robot fields (:data:`ROBOT_IDS`), then the gain
    fields (:data:`GAIN_IDS`), then the DOB checkbox (optional). Returns (3D figure,
    response figure, animation payload,
    metrics, message, run id, frame slider max, frame slider marks)."""
    nu = _no_update()
    if not n_clicks:
        return (nu,) * RUN_OUTPUTS
    robot_vals = values[: len(ROBOT_IDS)]
    end = len(ROBOT_IDS) + len(GAIN_IDS)
    gain_vals = values[len(ROBOT_IDS):end]
    dob = bool(values[end]) if len(values) > end else False  # the DOB checkbox
    try:
        params = robot_params(*robot_vals)
        prefix = f"gain-{controller}-"
        gains = {gid[len(prefix):]: v for gid, v in zip(GAIN_IDS, gain_vals, strict=True)
                 if gid.startswith(prefix)}
        t0 = time.perf_counter()
        run_ = simulate_run(scenario, controller, gains, params, dob=dob)
        fig3d, payload = animation_payload(run_)
        resp = response_figure(run_)
        header, rows, caption = metrics_table(run_)
        t_all = time.perf_counter() - t0
    except Exception as exc:  # every failure becomes a message in the page
        if not isinstance(exc, ValueError | TypeError):
            log.exception("run failed")
        return nu, nu, nu, nu, _message(_error_text(exc)), nu, nu, nu
    F = payload["n_frames"]
    step = max(1, int(round(F / 6)))
    marks = {k: f"{payload['times'][k]:.3g} s" for k in range(0, F, step)}
    msg = _message(f"{run_.scenario.name} with {dict(CONTROLLERS)[controller]}: "
                   f"{run_.result.t[-1]:g} s simulated in {run_.simulate_s:.2f} s "
                   f"(page data ready in {t_all:.2f} s).", "ok")
    return (fig3d, resp, payload, _html_table(header, rows, "metrics-table", caption), msg,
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
        q = np.deg2rad([_number("slider", v) for v in q_deg])
        fig, cab, tip = kinematics_view(params, q)
    except Exception as exc:
        if not isinstance(exc, ValueError | TypeError):
            log.exception("kinematics failed")
        return nu, nu, nu, _message(_error_text(exc))
    C = cab.shape[1]
    table = _html_table(["section"] + [f"cable {j + 1} [mm]" for j in range(C)],
                        [[str(i + 1)] + [f"{1e3 * v:.2f}" for v in cab[i]] for i in range(n)],
                        "kin-cable-table", "cable lengths (eq. 18)")
    tip_text = "tip position: x = {:.1f} mm, y = {:.1f} mm, z = {:.1f} mm".format(*(1e3 * tip))
    return fig, table, tip_text, ""


def kinematics_sliders(n_sections):
    """Slider blocks for θ_i, φ_i of N sections (pattern-matching ids ``kin-q``)."""
    from dash import dcc, html

    try:
        n = _number("number of sections", n_sections, lo=1, integer=True)
        if n > MAX_SECTIONS:
            raise InputError(f"number of sections = {n} is invalid: allowed range is "
                             f"1..{MAX_SECTIONS}")
    except InputError:
        return _no_update()
    q0 = default_q(n)
    out = []
    for i in range(n):
        for a, (sym, lo, hi) in enumerate((("θ", 0, 180), ("φ", -180, 180))):
            j = 2 * i + a
            out.append(html.Div([
                html.Label(f"{sym}{i + 1} [deg]", style={"fontSize": "13px",
                                                          "color": S.section_color(i)}),
                dcc.Slider(id={"type": "kin-q", "index": j}, min=lo, max=hi, step=1,
                           value=q0[j], updatemode="drag", marks=None,
                           tooltip={"placement": "bottom", "always_visible": False}),
            ], className="kin-slider", style={"marginBottom": "4px"}))
    return out


def on_download_csv(n_clicks, run_id):
    from dash import dcc

    if not n_clicks:
        return _no_update(), _no_update()
    try:
        r = get_run(run_id)
        return dcc.send_string(r.result.to_csv(),
                               f"hrcr_{r.scenario.name}_{r.controller}.csv"), _no_update()
    except Exception as exc:
        return _no_update(), _message(_error_text(exc))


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
        return _no_update(), _message(_error_text(exc))


def on_controller(controller):
    """Show the gain fields of the chosen controller only."""
    return [{"display": "block" if c == controller else "none"} for c in GAINS]


def on_mode(mode):
    show, hide = {"display": "block"}, {"display": "none"}
    return (show, hide) if mode == "sim" else (hide, show)


# --- page -----------------------------------------------------------------------------------

_JS = r"""
window.hrcr = (function () {
  const S = {payload: null, run: null, frame: -1, anchorT: 0, anchorF: 0, speed: 1,
             playing: false, ready: false, lastSet: -1, drawn: 0, firstPlayAt: null,
             loadedAt: null};
  function gd(id) {
    const el = document.getElementById(id);
    if (!el) return null;
    return el.classList.contains('js-plotly-plot') ? el : el.querySelector('.js-plotly-plot');
  }
  function label(k) {
    const p = S.payload;
    if (!p) return '';
    return 't = ' + p.times[k].toFixed(2) + ' s / ' + p.t_final.toFixed(2) + ' s';
  }
  function load(p) {
    S.payload = p; S.run = p ? p.run : null; S.frame = -1; S.ready = false;
    S.drawn = 0; S.firstPlayAt = null; S.loadedAt = null; S.buf = null; S.tips = null;
    S.playing = !!p; anchor(0);
    if (!p) return;
    fetch(p.url).then(function (r) {
      if (!r.ok) throw new Error('frames: HTTP ' + r.status);
      return r.arrayBuffer();
    }).then(function (b) {
      if (S.run !== p.run) return;
      S.buf = new Float32Array(b, 0, p.n_data);
      S.tips = new Float32Array(b, 4 * p.n_data, 3 * p.n_frames);
      S.loadedAt = performance.now();
      if (draw(0)) { S.ready = true; anchor(0); }  // else the next tick draws it
    }).catch(function (e) { console.error(e); });
  }
  function anchor(k) { S.anchorF = k; S.anchorT = performance.now(); }
  // the time cursor over the response plots: a plain div moved in pixels (a Plotly
  // relayout per frame would redraw the plots)
  function cursor(t) {
    const r = gd('response-graph'), c = document.getElementById('response-cursor');
    const p = S.payload;
    if (!c) return;
    if (!r || !r._fullLayout || !r._fullLayout.xaxis || !r.layout.meta ||
        !p || r.layout.meta.run !== p.run) { c.style.display = 'none'; return; }
    const fl = r._fullLayout, xa = fl.xaxis;
    c.style.left = (xa._offset + xa.l2p(t)) + 'px';
    c.style.top = fl._size.t + 'px';
    c.style.height = fl._size.h + 'px';
    c.style.display = 'block';
  }
  function draw(k) {
    const p = S.payload;
    if (!p || !S.buf || !window.Plotly) return false;
    const g = gd('robot-3d');
    if (!g || !g.layout || !g.layout.meta || g.layout.meta.run !== p.run) return false;
    if (g.offsetParent === null) return true;  // hidden (kinematics mode): draw later
    const F = p.n_frames;
    k = Math.max(0, Math.min(F - 1, k | 0));
    if (k === S.frame) return true;
    const xs = [], ys = [], zs = [];
    for (let t = 0; t < p.sizes.length; t++) {
      const P = p.sizes[t], o = p.offsets[t];
      xs.push(S.buf.subarray(o + k * P, o + (k + 1) * P));
      ys.push(S.buf.subarray(o + (F + k) * P, o + (F + k + 1) * P));
      zs.push(S.buf.subarray(o + (2 * F + k) * P, o + (2 * F + k + 1) * P));
    }
    xs.push(S.tips.subarray(0, k + 1));
    ys.push(S.tips.subarray(F, F + k + 1));
    zs.push(S.tips.subarray(2 * F, 2 * F + k + 1));
    window.Plotly.restyle(g, {x: xs, y: ys, z: zs}, p.traces.concat([p.travelled]));
    cursor(p.times[k]);
    S.frame = k; S.drawn++;
    if (S.firstPlayAt === null && k > 0 && S.playing) S.firstPlayAt = performance.now();
    return true;
  }
  // one clientside controller for play / pause / scrub / speed / new runs
  function control(nClicks, payload, nTicks, sliderValue, speed, mode) {
    const nu = window.dash_clientside.no_update;
    const ctx = window.dash_clientside.callback_context;
    const trig = (ctx.triggered || []).map(function (t) { return t.prop_id; }).join(' ');
    if (speed) S.speed = +speed;
    if ((payload ? payload.run : null) !== S.run) {
      load(payload);
      if (!payload) return [0, true, 'Play', ''];
      draw(0);
      S.lastSet = 0;
      return [0, false, 'Pause', label(0)];
    }
    const p = S.payload;
    if (!p) return [nu, true, 'Play', nu];
    const F = p.n_frames;
    if (trig.indexOf('mode') >= 0 || mode !== 'sim') {  // kinematics mode: pause
      S.playing = false;
      return [nu, true, 'Play', nu];
    }
    if (trig.indexOf('play-btn') >= 0) {
      S.playing = !S.playing;
      if (S.playing) { anchor(S.frame >= F - 1 ? 0 : Math.max(S.frame, 0)); }
      return [nu, !S.playing, S.playing ? 'Pause' : 'Play', nu];
    }
    if (trig.indexOf('anim-speed') >= 0) { anchor(Math.max(S.frame, 0)); return [nu, nu, nu, nu]; }
    if (trig.indexOf('frame-slider') >= 0 && trig.indexOf('anim-interval') < 0) {
      if (sliderValue === S.lastSet || sliderValue === null || sliderValue === undefined)
        return [nu, nu, nu, nu];
      draw(sliderValue); anchor(sliderValue); S.lastSet = sliderValue;
      return [nu, nu, nu, label(Math.max(0, Math.min(F - 1, sliderValue)))];
    }
    // a tick of the playback clock
    if (!S.playing) return [nu, true, 'Play', nu];
    if (!S.ready) {
      if (draw(0) || S.frame === 0) { S.ready = true; anchor(0); }
      return [nu, nu, nu, nu];
    }
    let k = S.anchorF + Math.floor((performance.now() - S.anchorT) / 1000 * S.speed / p.dt);
    let done = false;
    if (k >= F - 1) { k = F - 1; done = true; S.playing = false; }
    draw(k);
    S.lastSet = k;
    return [k, done, done ? 'Play' : 'Pause', label(k)];
  }
  return {control: control, draw: draw, state: function () {
    return {run: S.run, frame: S.frame, playing: S.playing, drawn: S.drawn,
            n_frames: S.payload ? S.payload.n_frames : 0, firstPlayAt: S.firstPlayAt,
            loadedAt: S.loadedAt};
  }};
})();
"""

_INDEX = """<!DOCTYPE html>
<html>
  <head>
    {%metas%}
    <title>{%title%}</title>
    {%favicon%}
    {%css%}
    <script>""" + _JS + """</script>
    <style>
      body { font-family: system-ui, sans-serif; margin: 0; background: #fafafa; }
      .card { background: #fff; border: 1px solid #ddd; border-radius: 6px; padding: 10px;
               margin-bottom: 10px; }
      .card h3 { margin: 0 0 8px 0; font-size: 15px; }
      .field { display: flex; justify-content: space-between; align-items: center;
                margin: 3px 0; font-size: 13px; }
      .field label { white-space: nowrap; margin-right: 8px; }
      button { padding: 5px 12px; margin-right: 6px; cursor: pointer; }
    </style>
  </head>
  <body>
    {%app_entry%}
    <footer>{%config%}{%scripts%}{%renderer%}</footer>
  </body>
</html>
"""


def _field(label, component):
    from dash import html

    return html.Div([html.Label(label), component], className="field")


def _num(id_, value, **kw):
    from dash import dcc

    return dcc.Input(id=id_, type="number", value=value, debounce=True,
                     style={"width": "150px"}, **kw)


def _layout():
    from dash import dcc, html

    names = scenario_names()
    ctrl = "smc"
    robot_card = html.Div([
        html.H3("Robot"),
        _field("sections N", _num("robot-n", ROBOT_DEFAULTS["robot-n"], step=1)),
        _field("preset", dcc.Dropdown(
            id="robot-preset", value="paper", clearable=False, style={"width": "170px"},
            options=[{"label": "paper (Table 3)", "value": "paper"},
                     {"label": "paper, consistent A_P", "value": "paper_consistent"}])),
        _field("section length [m]", _num("robot-length", ROBOT_DEFAULTS["robot-length"],
                                          step="any")),
        _field("cable distance α [m]", _num("robot-alpha", ROBOT_DEFAULTS["robot-alpha"],
                                            step="any")),
        _field("damping [N·m·s/rad]", _num("robot-damping", ROBOT_DEFAULTS["robot-damping"],
                                           step="any")),
    ], className="card")
    gain_groups = []
    for c, gs in GAINS.items():
        fields = [_field(lab, _num(f"gain-{c}-{g}", d, step="any")) for g, lab, d in gs]
        if not fields:
            fields = [html.Div("Table 2 gains (fixed)", style={"fontSize": "13px"})]
        gain_groups.append(html.Div(fields, id=f"gains-{c}",
                                    style={"display": "block" if c == ctrl else "none"}))
    sim_card = html.Div([
        html.H3("Simulation"),
        _field("scenario", dcc.Dropdown(id="scenario", options=names, value=default_scenario(),
                                        clearable=False, style={"width": "170px"})),
        _field("controller", dcc.Dropdown(
            id="controller", value=ctrl, clearable=False, style={"width": "170px"},
            options=[{"label": lab, "value": v} for v, lab in CONTROLLERS])),
        *gain_groups,
        _field("disturbance observer", dcc.Checklist(
            id="dob", value=[], options=[{"label": " DOB (10 Hz)", "value": "on"}])),
        html.Div([html.Button("Run", id="run-btn", n_clicks=0,
                              style={"fontWeight": "bold", "marginTop": "8px"})]),
    ], className="card", id="sim-card")
    sidebar = html.Div([
        dcc.RadioItems(id="mode", value="sim", inline=True,
                       options=[{"label": " Simulation ", "value": "sim"},
                                {"label": " Kinematics ", "value": "kin"}],
                       style={"marginBottom": "8px", "fontWeight": "bold"}),
        robot_card, sim_card,
    ], style={"width": "360px", "flex": "0 0 360px", "padding": "10px"})

    fig0 = scene_placeholder()
    sim_view = html.Div([
        dcc.Loading(html.Div(id="message"), type="dot"),
        dcc.Graph(id="robot-3d", figure=fig0, config={"displaylogo": False},
                  style={"height": "520px"}),
        html.Div([
            html.Button("Play", id="play-btn", n_clicks=0),
            html.Span("speed ", style={"fontSize": "13px"}),
            dcc.Dropdown(id="anim-speed", value=1, clearable=False,
                         options=[{"label": f"{v:g}×", "value": v}
                                  for v in (0.25, 0.5, 1, 2, 4)],
                         style={"width": "80px", "display": "inline-block",
                                "verticalAlign": "middle"}),
            html.Span("", id="anim-time", style={"marginLeft": "12px", "fontSize": "13px",
                                                  "fontFamily": "monospace"}),
        ], style={"display": "flex", "alignItems": "center", "gap": "6px"}),
        dcc.Slider(id="frame-slider", min=0, max=1, step=1, value=0, marks=None,
                   updatemode="drag", allow_direct_input=False),
        dcc.Interval(id="anim-interval", interval=40, disabled=True),
        dcc.Store(id="anim-store"),
        dcc.Store(id="run-id"),
        html.Div([
            html.Button("Download data (CSV)", id="dl-csv-btn", n_clicks=0),
            html.Button("Download figures (PNG, zip)", id="dl-fig-btn", n_clicks=0),
            dcc.Download(id="download-csv"), dcc.Download(id="download-figures"),
        ], style={"margin": "8px 0"}),
        html.Div(id="dl-message"),
        html.Div(id="metrics", className="card"),
        html.Div([
            dcc.Graph(id="response-graph", config={"displaylogo": False},
                      figure=response_placeholder()),
            html.Div(id="response-cursor", style={
                "position": "absolute", "display": "none", "width": "0px",
                "borderLeft": "1px solid #888", "pointerEvents": "none", "top": "0px",
                "left": "0px", "height": "0px"}),
        ], style={"position": "relative"}),
    ], id="sim-view")
    kin_view = html.Div([
        html.Div([
            html.Div(id="kin-sliders", children=kinematics_sliders(2),
                     style={"width": "300px", "flex": "0 0 300px"}),
            html.Div([
                html.Div(id="kin-message"),
                html.Div("", id="kin-tip", style={"fontFamily": "monospace",
                                                  "fontSize": "14px", "margin": "4px 0"}),
                html.Div(id="kin-cables"),
                dcc.Graph(id="kin-graph", config={"displaylogo": False},
                          style={"height": "560px"}),
            ], style={"flex": "1 1 auto"}),
        ], style={"display": "flex", "gap": "12px"}),
    ], id="kin-view", style={"display": "none"})
    return html.Div([
        html.Div([html.H2("hrcr — multi-section continuum robot", style={"margin": "0"}),
                  html.Span("PCC kinematics, Euler–Lagrange dynamics, PID / FLC / SMC control",
                            style={"color": "#666", "fontSize": "13px"})],
                 style={"padding": "10px 14px", "borderBottom": "1px solid #ddd",
                        "background": "#fff"}),
        html.Div([sidebar, html.Div([sim_view, kin_view],
                                    style={"flex": "1 1 auto", "padding": "10px",
                                           "minWidth": "0"})],
                 style={"display": "flex"}),
    ])


def warm_up() -> None:
    """Load the compiled kernels and the imports of a first run (a 20 ms step with each
    controller, the metrics and trajectory modules), so that the first Run is fast."""
    t0 = time.perf_counter()
    try:
        import control  # noqa: F401  (step metrics)
        import scipy.interpolate  # noqa: F401  (task-space references)

        from ..scenario import load_scenario
        from ..studies import run_scenario

        res = run_scenario(load_scenario("step").with_duration(0.1), ["pid", "flc", "smc"])
        res["smc"].metrics()
    except Exception:  # a failed warm-up only costs time later
        log.exception("warm-up failed")
    log.info("warm-up done in %.2f s", time.perf_counter() - t0)


def create_app(*, warm: bool = True):
    """The Dash app (not yet serving); ``warm`` starts :func:`warm_up` in the background."""
    import dash
    from dash import ALL, Input, Output, State

    def on_error(err):  # a last resort: report in the page, keep serving
        log.error("callback error: %s", err)
        dash.set_props("message", {"children": _message(_error_text(err))})

    if warm:
        threading.Thread(target=warm_up, name="hrcr-warm-up", daemon=True).start()
    app = dash.Dash(__name__, title="hrcr", update_title=None, index_string=_INDEX,
                    serve_locally=True, on_error=on_error, assets_folder="__no_assets__")
    app.layout = _layout

    @app.server.route(FRAMES_URL + "<run_id>")
    def frames(run_id):  # the packed geometry of a run, binary
        from flask import Response

        with _LOCK:
            r = _RUNS.get(run_id)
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
        *robot_states, *[State(g, "value") for g in GAIN_IDS], State("dob", "value"),
        prevent_initial_call=True,
    )(on_run)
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
