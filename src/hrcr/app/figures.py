"""The figures and tables of the page, built from a run as plain Plotly dicts (no Plotly
import): the response plots, the tension plot, the metrics table, the kinematics view,
the placeholders the page opens with, and the PNG figures of the download (matplotlib)."""

from __future__ import annotations

import io
import zipfile

import numpy as np

from ..params import RobotParams, paper
from ..robot import ContinuumRobot
from ..viz import scene as S
from . import state
from .frames import KIN_N, RING_POINTS, animation_payload, downsample
from .state import Run, robot_for

__all__ = [
    "figures_zip",
    "kinematics_view",
    "metrics_table",
    "response_figure",
    "response_placeholder",
    "scene_placeholder",
    "tension_figure",
    "tension_summary",
]


def response_figure(run_: Run) -> dict:
    """Time plots of the coordinates (with references) and of the tip error (the page
    draws the animation's time cursor over them)."""
    robot, res = run_.robot, run_.result
    sl = downsample(len(res.t))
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
    with state._MPL_LOCK, zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for fname, fig in (
            ("responses.png", F.response_figure({name: res}, f"{run_.scenario.name}: {label}")),
            ("errors.png", F.error_figure(res, f"{run_.scenario.name}: {label} errors")),
        ):
            fb = io.BytesIO()
            fig.savefig(fb, format="png", dpi=110, bbox_inches="tight")
            F._plt().close(fig)
            z.writestr(fname, fb.getvalue())
        z.writestr("robot_final.png", snapshot_png(
            run_.robot, res, cables=getattr(res, "tensions", None) is not None))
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



def tension_figure(run_: Run) -> dict:
    """Tension of every cable over time (N), one line per cable in its section's colour
    (holes told apart by the dash), with the bounds f_min, f_max as grey lines; an empty
    figure with a note when the run has no tensions (torque mode)."""
    res = run_.result
    f = getattr(res, "tensions", None)
    layout = {"height": 260, "margin": {"l": 60, "r": 10, "t": 10, "b": 40},
              "xaxis": {"title": {"text": "t [s]"}},
              "yaxis": {"title": {"text": "cable tension [N]"}},
              "legend": {"orientation": "h", "y": 1.02, "yanchor": "bottom", "x": 0},
              "meta": {"run": run_.id}}
    if f is None or not len(f):
        layout["annotations"] = [{"text": "torque mode: no cable tensions", "showarrow": False,
                                  "xref": "paper", "yref": "paper", "x": 0.5, "y": 0.5}]
        return {"data": [], "layout": layout}
    sl = downsample(len(res.t))
    t = np.round(res.t[sl], 4).tolist()
    cab = run_.robot.cable_arrays((res.meta or {}).get("actuation", {}).get("routing", "through"))
    dashes = ("solid", "dash", "dot", "dashdot", "longdash", "longdashdot")
    data, hole = [], 0
    for c in range(f.shape[1]):
        i = int(cab.sec[c])
        hole = 0 if c == 0 or int(cab.sec[c - 1]) != i else hole + 1
        data.append({"type": "scatter", "mode": "lines", "x": t,
                     "name": f"cable {i + 1}.{hole + 1}", "y": np.round(f[sl, c], 4).tolist(),
                     "line": {"color": S.section_color(i), "dash": dashes[hole % len(dashes)],
                              "width": 1.5}})
    act = (res.meta or {}).get("actuation", {})
    for name in ("f_min_N", "f_max_N"):
        v = act.get(name)
        if v is not None and np.isfinite(v) and len(t):
            data.append({"type": "scatter", "mode": "lines", "x": [t[0], t[-1]], "y": [v, v],
                         "name": name.removesuffix("_N"), "showlegend": False,
                         "hoverinfo": "name+y", "line": {"color": "#999999", "width": 1,
                                                          "dash": "dot"}})
    return {"data": data, "layout": layout}


def tension_summary(run_: Run) -> str:
    """One line of tension metrics (:meth:`~hrcr.result.Result.tension_metrics`) of a
    run with tensions."""
    m = run_.result.tension_metrics()
    return (f"peak {m['peak_N']:.4g} N, rms {m['rms_N']:.4g} N; at f_max "
            f"{m['time_at_max_s']:.3g} s, at f_min {m['time_at_min_s']:.3g} s "
            "(at least one cable)")
