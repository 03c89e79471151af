"""Robot geometry for 3D scenes, shared by the web app (Plotly) and the video export.

:func:`robot_geometry` computes, for a batch of configurations at once, everything a
renderer draws: the backbone of each section, the disks as rings (from
:meth:`~hrcr.ContinuumRobot.disk_poses`) and the cables. A cable of section i runs
parallel to the backbone at the distance α_i = ``sections[i].cable_distance`` from the
base to the tip of section i, at its hole angle ψ_j = β_i + ``sections[i].cable_offsets[j]``
(β_i from ``params.hole_angles``) measured from the untwisted x axis, i.e. at the angle
ψ_j − Σ_{k≤s} φ_k in the frame R_{s−1}·Rz(φ_s)·Ry(θ_s·u/l_s) of the backbone point it
passes (section s, arc length u; this is the angle of eq. 18's cable lengths). Rings and
cable polylines of one section are joined into one array with NaN rows between the
pieces, so a renderer draws each with one line object.

:func:`plotly_traces` turns one frame of that geometry into Plotly trace dicts (no
Plotly import is needed); :func:`scene_layout` gives a fixed, equal-aspect 3D scene
whose up direction is opposite to gravity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import kinematics as kin

__all__ = [
    "CABLES",
    "MOVING",
    "SECTION_COLORS",
    "TENSION_COLORSCALE",
    "PlotlyLayers",
    "RobotGeometry",
    "cable_tension_values",
    "cable_trace",
    "colorscale",
    "coordinate_panels",
    "desired_tip_path",
    "frame_arrays",
    "frame_times",
    "interpolate_result",
    "legend_annotations",
    "moving_traces",
    "plotly_layers",
    "plotly_traces",
    "robot_geometry",
    "scene_bounds",
    "scene_layout",
    "section_color",
    "tension_range",
    "tip_error_mm",
    "up_axis",
]

#: one colour per section (cycled for N > 8)
SECTION_COLORS = (
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2",
)
DESIRED_COLOR = "#555555"
TRAVELLED_COLOR = "#000000"


def section_color(i: int) -> str:
    """Colour of section i (0-based)."""
    return SECTION_COLORS[i % len(SECTION_COLORS)]


def _lighter(hex_color: str, f: float = 0.45) -> str:
    """The colour mixed with white by a fraction f (for cables)."""
    h = hex_color.lstrip("#")
    rgb = [int(h[k:k + 2], 16) for k in (0, 2, 4)]
    return "#" + "".join(f"{round(c + (255 - c) * f):02x}" for c in rgb)


@dataclass
class RobotGeometry:
    """Geometry of F frames of one robot (all positions in frame 0, m).

    Attributes
    ----------
    backbone : (F, N·n + 1, 3) — backbone points, base to tip
    section_points : list of N slices into the backbone points (each section with its
        start point, so consecutive sections share their joint)
    rings : list of N arrays (F, K_i, 3) — the disks of section i as rings, NaN-separated
    cables : list of N arrays (F, K_i, 3) — the cables of section i, NaN-separated
    tips : (F, N, 3) — section tips
    base_radius : float — radius of the base plate ring, m
    """

    backbone: np.ndarray
    section_points: list[slice]
    rings: list[np.ndarray]
    cables: list[np.ndarray]
    tips: np.ndarray
    base_radius: float

    @property
    def n_frames(self) -> int:
        return self.backbone.shape[0]

    @property
    def n_sections(self) -> int:
        return len(self.section_points)

    def section_backbone(self, i: int) -> np.ndarray:
        """Backbone points of section i, (F, n + 1, 3)."""
        return self.backbone[:, self.section_points[i]]


def _nan_join(pieces: np.ndarray) -> np.ndarray:
    """(F, M, P, 3) pieces → (F, M·(P + 1) − 1, 3) with NaN rows between them."""
    F, M, P, _ = pieces.shape
    out = np.full((F, M, P + 1, 3), np.nan)
    out[:, :, :P] = pieces
    return out.reshape(F, M * (P + 1), 3)[:, :-1]


def robot_geometry(robot, q: np.ndarray, *, n: int = 16, ring_points: int = 24,
                   disk_radius: float | None = None) -> RobotGeometry:
    """Backbone, disk rings and cables of ``robot`` at configurations ``q`` (F, 2N).

    Parameters
    ----------
    robot : ContinuumRobot
    q : (2N,) or (F, 2N) array, rad
    n : int — backbone points per section
    ring_points : int — segments per disk ring
    disk_radius : float, optional — ring radius, m (default 1.6 α of the section)
    """
    Q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    if Q.ndim != 2 or Q.shape[1] != robot.n_q:
        raise ValueError(f"q has shape {np.shape(q)}: expected (F, {robot.n_q})")
    N = robot.n_sections
    L = robot.lengths
    sec = np.concatenate([[0], np.repeat(np.arange(N), n)])
    arc = np.concatenate([[0.0], np.tile(np.arange(1, n + 1) / n, N) * L[sec[1:]]])
    X, _, _ = kin.point_jacobians(Q, L, sec, arc, jacobian=False)  # (F, P, 3)
    R = kin.backbone_frames(Q, L, sec, arc)  # (F, P, 3, 3)
    e1, e2 = R[..., :, 0], R[..., :, 1]
    Phi = np.cumsum(Q[:, 1::2], axis=1)[:, sec]  # (F, P) Σ_{k≤s} φ_k at each point
    slices = [slice(i * n, (i + 1) * n + 1) for i in range(N)]

    cables = []
    for i, s in enumerate(robot.params.sections):
        stop = (i + 1) * n + 1
        beta = robot.params.hole_angles[i]  # hole angle of the section's first cable
        psi = (beta + np.asarray(s.cable_offsets))[None, :, None]  # (1, C, 1)
        a = psi - Phi[:, None, :stop]  # (F, C, P)
        pts = X[:, None, :stop] + s.cable_distance * (
            np.cos(a)[..., None] * e1[:, None, :stop] + np.sin(a)[..., None] * e2[:, None, :stop]
        )
        cables.append(_nan_join(pts))

    centres, frames = robot.disk_poses(Q)  # (F, D, 3), (F, D, 3, 3)
    beta = np.linspace(0.0, 2 * np.pi, ring_points + 1)
    cb, sb = np.cos(beta), np.sin(beta)
    rings, start = [], 0
    for s in robot.params.sections:
        D = s.n_disks
        r = 1.6 * s.cable_distance if disk_radius is None else disk_radius
        if D == 0:
            rings.append(np.full((Q.shape[0], 1, 3), np.nan))
            continue
        c = centres[:, start:start + D, None, :]
        fr = frames[:, start:start + D]
        pts = c + r * (cb[None, None, :, None] * fr[:, :, None, :, 0]
                       + sb[None, None, :, None] * fr[:, :, None, :, 1])
        rings.append(_nan_join(pts))
        start += D
    base_r = 1.6 * robot.params.sections[0].cable_distance if disk_radius is None else disk_radius
    tips = X[:, [(i + 1) * n for i in range(N)]]
    return RobotGeometry(backbone=X, section_points=slices, rings=rings, cables=cables,
                         tips=tips, base_radius=base_r)


# --- results sampled for display -------------------------------------------------------------


def frame_times(t_final: float, n_frames: int) -> np.ndarray:
    """``n_frames`` display times from 0 to ``t_final`` (both included)."""
    if n_frames < 1:
        raise ValueError(f"n_frames = {n_frames} is invalid: allowed range is >= 1")
    return np.linspace(0.0, float(t_final), n_frames) if n_frames > 1 else np.zeros(1)


def interpolate_result(result, times: np.ndarray, attr: str = "q") -> np.ndarray:
    """Linear interpolation of ``result.<attr>`` (T, K) at ``times`` → (len(times), K)."""
    arr = getattr(result, attr)
    return np.stack([np.interp(times, result.t, arr[:, j]) for j in range(arr.shape[1])], -1)


def desired_tip_path(robot, result) -> np.ndarray:
    """The desired end-tip positions, (T, 3) m: the task-space path p_d(t) of a trajectory
    run (``result.tip_ref``, as in the CLI and the report), else tip(q_d(t))."""
    if getattr(result, "tip_ref", None) is not None:
        return result.tip_ref
    return robot.tip(result.q_ref)


def tip_error_mm(robot, result) -> np.ndarray:
    """|tip − desired tip| over time (:func:`desired_tip_path`), (T,) mm."""
    return 1e3 * np.linalg.norm(result.tips[:, -1] - desired_tip_path(robot, result), axis=-1)


def coordinate_panels(coordinates: list[str]) -> list[list[int]]:
    """Which coordinates share a time plot: one each up to 4, else all θ and all φ."""
    if len(coordinates) <= 4:
        return [[j] for j in range(len(coordinates))]
    return [list(range(0, len(coordinates), 2)), list(range(1, len(coordinates), 2))]


def up_axis(robot) -> int:
    """Index (0, 1, 2) of the world axis along which gravity acts (z when there is none);
    the views put this axis vertical."""
    return gravity_axis(robot.params.gravity)[0]


def gravity_axis(gravity) -> tuple[int, bool]:
    """``(axis, down)`` for a gravity vector: the axis every view draws vertical (z when
    there is no gravity) and whether that axis points down (gravity along +axis). The
    animation, the app and the report's figures all use it."""
    g = np.zeros(3) if gravity is None else np.asarray(gravity, dtype=np.float64)
    if not np.any(g):
        return 2, False
    up = int(np.argmax(np.abs(g)))
    return up, bool(g[up] > 0)


def scene_bounds(*arrays: np.ndarray, margin: float = 0.08) -> tuple[np.ndarray, float]:
    """Centre (3,) and half-width of a cube holding all finite points of the arrays."""
    pts = np.concatenate([np.asarray(a, dtype=np.float64).reshape(-1, 3) for a in arrays])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.size == 0:
        return np.zeros(3), 1.0
    lo, hi = pts.min(0), pts.max(0)
    centre = 0.5 * (lo + hi)
    half = 0.5 * float(np.max(hi - lo)) * (1 + margin) + 1e-3
    return centre, half


# --- Plotly ----------------------------------------------------------------------------------


def frame_arrays(geom: RobotGeometry, k: int) -> list[np.ndarray]:
    """Per section: backbone, rings and cables of frame k, each (K, 3) (matplotlib)."""
    out = []
    for i in range(geom.n_sections):
        out += [geom.section_backbone(i)[k], geom.rings[i][k], geom.cables[i][k]]
    return out


def _join(parts: list[np.ndarray]) -> np.ndarray:
    """(F, P_i, 3) parts → (F, ΣP_i + gaps, 3), NaN rows between the parts."""
    F = parts[0].shape[0]
    gap = np.full((F, 1, 3), np.nan)
    seq = []
    for m, p in enumerate(parts):
        if m:
            seq.append(gap)
        seq.append(p)
    return np.concatenate(seq, axis=1)


def _join_values(sizes: list[int], values: list[float]) -> np.ndarray:
    out = []
    for m, (n, v) in enumerate(zip(sizes, values, strict=True)):
        out += ([v] if m else []) + [v] * n
    return np.asarray(out, dtype=np.float64)


@dataclass
class PlotlyLayers:
    """The moving part of the Plotly scene, few traces for fast updates.

    ``robot`` (F, P, 3): all backbones (thick line); ``thin`` (F, P, 3): all disk rings and
    cables; ``markers`` (F, 2, 3): the tip and the desired tip; ``travelled`` (F, 3): the
    tip of every frame. ``robot_c``, ``thin_c``: per-vertex colour values for
    :func:`colorscale` (section i: i; its cables: N + i).

    With tensions (:func:`plotly_layers`), the cables are a layer of their own:
    ``cables`` (F, P, 3), coloured per frame by ``cables_c`` (F, P) N, the tension of the
    cable each vertex belongs to, on the scale ``tension_range`` (N); ``thin`` then holds
    the rings only.
    """

    robot: np.ndarray
    thin: np.ndarray
    markers: np.ndarray
    travelled: np.ndarray
    robot_c: np.ndarray
    thin_c: np.ndarray
    n_sections: int
    cables: np.ndarray | None = None
    cables_c: np.ndarray | None = None
    tension_range: tuple[float, float] | None = None


def plotly_layers(geom: RobotGeometry, targets: np.ndarray | None = None,
                  tensions: np.ndarray | None = None,
                  f_range: tuple[float, float] | None = None) -> PlotlyLayers:
    """Merge the geometry into the few moving traces of the Plotly scene.

    ``tensions`` (F, C) N, optional — the tension of each cable (ordered as
    ``robot.cable_lengths``: by section, then hole) at each frame: the cables become a
    layer coloured by tension (:func:`cable_tension_values`) on ``f_range`` (N; default
    :func:`tension_range` of the tensions).
    """
    N = geom.n_sections
    bb = [geom.section_backbone(i) for i in range(N)]
    thin = []
    vals = []
    for i in range(N):
        thin += [geom.rings[i]] if tensions is not None else [geom.rings[i], geom.cables[i]]
        vals += [i] if tensions is not None else [i, N + i]
    F = geom.n_frames
    tgt = np.full((F, 1, 3), np.nan) if targets is None else np.asarray(targets)[:, None, :]
    extra = {}
    if tensions is not None:
        f = np.asarray(tensions, dtype=np.float64)
        extra = {"cables": _join(geom.cables), "cables_c": cable_tension_values(geom, f),
                 "tension_range": f_range or tension_range(f)}
    return PlotlyLayers(
        robot=_join(bb), thin=_join(thin),
        markers=np.concatenate([geom.tips[:, -1:], tgt], axis=1),
        travelled=geom.tips[:, -1],
        robot_c=_join_values([b.shape[1] for b in bb], list(range(N))),
        thin_c=_join_values([t.shape[1] for t in thin], vals),
        n_sections=N, **extra,
    )


def cable_tension_values(geom: RobotGeometry, tensions: np.ndarray) -> np.ndarray:
    """Per-vertex colour values of the joined cables (``_join(geom.cables)``), (F, P) N:
    each vertex (and the gap after it) carries the tension of its cable at that frame.

    tensions : (F, C) N — cables ordered by section, then hole (as ``geom.cables``)."""
    f = np.asarray(tensions, dtype=np.float64)
    F = geom.n_frames
    if f.ndim != 2 or f.shape[0] != F:
        raise ValueError(f"tensions has shape {f.shape}: expected ({F}, C)")
    cols, c = [], 0
    for i, cab in enumerate(geom.cables):
        P = geom.section_points[i].stop  # points of each cable of section i (base to tip i)
        n_c = (cab.shape[1] + 1) // (P + 1)
        if c + n_c > f.shape[1]:
            raise ValueError(f"tensions has {f.shape[1]} cables: the geometry has more")
        if i:
            cols.append(f[:, c:c + 1])  # the gap between the sections
        per = np.repeat(f[:, c:c + n_c], P + 1, axis=1)[:, :-1]
        cols.append(per)
        c += n_c
    if c != f.shape[1]:
        raise ValueError(f"tensions has {f.shape[1]} cables: the geometry has {c}")
    return np.concatenate(cols, axis=1)


def tension_range(tensions: np.ndarray) -> tuple[float, float]:
    """(lowest, highest) finite tension, N, widened to at least 1 N (the colour scale)."""
    f = np.asarray(tensions, dtype=np.float64)
    f = f[np.isfinite(f)]
    if f.size == 0:
        return 0.0, 1.0
    lo, hi = float(f.min()), float(f.max())
    if hi - lo < 1.0:
        mid = 0.5 * (lo + hi)
        lo, hi = max(0.0, mid - 0.5), max(0.0, mid - 0.5) + 1.0
    return lo, hi


def colorscale(n_sections: int) -> tuple[list, float]:
    """A stepwise colour scale: value i → section i's colour, N + i → its cable colour.

    Returns (colorscale, cmax) for ``cmin = 0``."""
    cols = [section_color(i) for i in range(n_sections)]
    cols += [_lighter(c) for c in cols]
    cmax = float(len(cols) - 1)
    scale = []
    for v, c in enumerate(cols):
        lo, hi = max(v - 0.5, 0) / cmax, min(v + 0.5, cmax) / cmax
        scale += [[lo, c], [hi, c]]
    return scale, cmax


def _xyz(a: np.ndarray) -> dict:
    """x, y, z lists with None for NaN (JSON-safe, rounded to 0.01 mm)."""
    a = np.round(np.asarray(a, dtype=np.float64), 5)
    out = {}
    for k, name in enumerate("xyz"):
        out[name] = [None if not np.isfinite(v) else float(v) for v in a[:, k]]
    return out


def static_traces(robot, axis_length: float | None = None, base_radius: float = 0.03,
                  desired: np.ndarray | None = None) -> list[dict]:
    """Traces that do not move: the base frame with the base plate (one trace) and the
    desired tip path."""
    ell = 0.25 * float(np.sum(robot.lengths))
    ell = ell if axis_length is None else axis_length
    beta = np.linspace(0, 2 * np.pi, 33)
    parts, vals = [], []
    for k in range(3):
        p = np.zeros((1, 2, 3))
        p[0, 1, k] = ell
        parts.append(p)
        vals.append(k)
    parts.append(np.stack([base_radius * np.cos(beta), base_radius * np.sin(beta),
                           0 * beta], -1)[None])
    vals.append(3)
    pts = _join(parts)[0]
    c = _join_values([q.shape[1] for q in parts], vals)
    scale = [[0, "#e41a1c"], [0.17, "#e41a1c"], [0.17, "#4daf4a"], [0.5, "#4daf4a"],
             [0.5, "#377eb8"], [0.83, "#377eb8"], [0.83, "#333333"], [1, "#333333"]]
    traces = [{"type": "scatter3d", "mode": "lines", "name": "base frame x0 y0 z0", **_xyz(pts),
               "line": {"color": c.tolist(), "colorscale": scale, "cmin": 0, "cmax": 3,
                        "width": 5},
               "hoverinfo": "skip", "showlegend": False}]
    if desired is not None:
        traces.append({"type": "scatter3d", "mode": "lines", "name": "desired tip path",
                       **_xyz(desired), "line": {"color": DESIRED_COLOR, "width": 3,
                                                 "dash": "dash"}, "hoverinfo": "skip"})
    return traces


def moving_traces(layers: PlotlyLayers, k: int = 0) -> list[dict]:
    """The moving traces at frame k: robot (backbones), thin (rings, cables), travelled
    tip path, tip markers — in this order (see :data:`MOVING`); with tensions, then the
    cables coloured by tension (:func:`cable_trace`, at index :data:`CABLES`)."""
    scale, cmax = colorscale(layers.n_sections)
    line = {"colorscale": scale, "cmin": 0, "cmax": cmax}
    return [
        {"type": "scatter3d", "mode": "lines", "name": "backbone", **_xyz(layers.robot[k]),
         "line": {**line, "color": layers.robot_c.tolist(), "width": 12},
         "hoverinfo": "skip", "showlegend": False},
        {"type": "scatter3d", "mode": "lines",
         "name": "disks and cables" if layers.cables is None else "disks",
         **_xyz(layers.thin[k]), "line": {**line, "color": layers.thin_c.tolist(), "width": 3},
         "hoverinfo": "skip", "showlegend": False},
        {"type": "scatter3d", "mode": "lines", "name": "travelled tip path",
         **_xyz(layers.travelled[: k + 1]), "line": {"color": TRAVELLED_COLOR, "width": 4},
         "hoverinfo": "skip"},
        {"type": "scatter3d", "mode": "markers", "name": "tip / desired tip",
         **_xyz(layers.markers[k]), "hoverinfo": "x+y+z", "showlegend": False,
         "marker": {"size": [4, 5], "color": ["#000000", DESIRED_COLOR],
                    "symbol": ["circle", "x"]}},
    ] + ([] if layers.cables is None else [cable_trace(layers, k)])


#: the colour scale of cable tensions
TENSION_COLORSCALE = "Viridis"


def cable_trace(layers: PlotlyLayers, k: int = 0) -> dict:
    """The cables at frame k coloured by tension (a colour bar in N), after
    :data:`MOVING`'s traces when the layers have tensions."""
    lo, hi = layers.tension_range
    return {"type": "scatter3d", "mode": "lines", "name": "cables (tension)",
            **_xyz(layers.cables[k]),
            "line": {"color": np.round(layers.cables_c[k], 3).tolist(),
                     "colorscale": TENSION_COLORSCALE, "cmin": lo, "cmax": hi, "width": 4,
                     "showscale": True,
                     "colorbar": {"title": {"text": "tension [N]"}, "len": 0.5, "x": 0.98,
                                  "thickness": 12}},
            "hoverinfo": "skip", "showlegend": False}


#: names of the moving traces, in order (``cables`` only with tensions)
MOVING = ("robot", "thin", "travelled", "markers")
CABLES = len(MOVING)  # index of the cable trace among the moving ones


def plotly_traces(robot, geom: RobotGeometry, k: int = 0, desired: np.ndarray | None = None,
                  targets: np.ndarray | None = None) -> list[dict]:
    """All traces of the scene at frame k: static ones first, then the moving ones."""
    return static_traces(robot, base_radius=geom.base_radius, desired=desired) + \
        moving_traces(plotly_layers(geom, targets), k)


def legend_annotations(n_sections: int) -> list[dict]:
    """Coloured labels "━ section i" at the top right (the merged traces have no legend)."""
    return [{"text": f"<b>━━</b> section {i + 1}", "font": {"color": section_color(i),
                                                           "size": 12},
             "xref": "paper", "yref": "paper", "x": 1.0, "y": 1.0 - 0.05 * i,
             "xanchor": "right", "yanchor": "top", "showarrow": False}
            for i in range(n_sections)]


def scene_layout(robot, centre: np.ndarray, half: float, *, uirevision: str = "robot",
                 zoom: float = 1.0) -> dict:
    """A fixed cube scene around ``centre`` with the camera up opposite to gravity, and
    a colour legend of the sections."""
    up = up_axis(robot)
    g = np.asarray(robot.params.gravity, dtype=np.float64)
    sign = -1.0 if g[up] > 0 else 1.0  # "up" is opposite to gravity
    upv = {"x": 0.0, "y": 0.0, "z": 0.0}
    upv["xyz"[up]] = sign
    eye = {"x": 1.5 * zoom, "y": 1.5 * zoom, "z": 1.5 * zoom}
    eye["xyz"[up]] = 0.6 * zoom * sign
    axes = {}
    for k, name in enumerate("xyz"):
        axes[f"{name}axis"] = {"range": [float(centre[k] - half), float(centre[k] + half)],
                               "title": {"text": f"{name}0 [m]"}, "autorange": False}
    return {
        "scene": {**axes, "aspectmode": "cube", "camera": {"up": upv, "eye": eye}},
        "uirevision": uirevision,
        "margin": {"l": 0, "r": 0, "t": 10, "b": 0},
        "legend": {"x": 0.0, "y": 1.0, "bgcolor": "rgba(255,255,255,0.6)"},
        "showlegend": True,
        "annotations": legend_annotations(robot.n_sections),
    }
