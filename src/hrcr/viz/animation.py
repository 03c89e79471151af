"""3D animation of a run, exported as MP4 or GIF (matplotlib, frame by frame).

Each frame shows the whole robot — each section's backbone as a thick line in its own
colour, the disks as rings, the cables (with ``cables=True`` each cable on its own,
coloured by its tension when the run has tensions), the base frame, the desired tip path and the
path travelled so far — beside time plots of the coordinates (θ_i, φ_i with their
references, dashed) and of the tip error, with a cursor at the frame's time.

The geometry of all frames is computed at once (:func:`hrcr.viz.scene.robot_geometry`);
frames are drawn on an Agg canvas and streamed to the writer: MP4 (H.264) through
imageio-ffmpeg (which ships its own ffmpeg), GIF through Pillow (palette frames;
best for short, small clips). matplotlib and imageio-ffmpeg are imported lazily.

Example
-------
>>> from hrcr.viz.animation import render_animation          # doctest: +SKIP
>>> render_animation(robot, result, "step_smc.mp4", fps=30)   # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import scene as S

__all__ = ["AnimationFigure", "n_frames_for", "render_animation", "robot_for_result",
           "snapshot_png"]

VIDEO_SUFFIXES = (".mp4", ".gif")


def n_frames_for(t_final: float, fps: float, speed: float = 1.0) -> int:
    """Frames of a clip of a run of ``t_final`` s played at ``speed`` × real time:
    round(duration × fps) with duration = t_final / speed (at least 1)."""
    for name, v in (("fps", fps), ("speed", speed)):
        if not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
            raise ValueError(f"{name} = {v!r} is invalid: allowed range is (0, inf)")
    return max(1, int(round(float(t_final) / float(speed) * float(fps))))


def _coord_tex(name: str) -> str:
    base = name.rstrip("0123456789")
    return rf"${{\{base}}}_{{{name[len(base):]}}}$" if base in ("theta", "phi") else name


class AnimationFigure:
    """A matplotlib figure of the robot and its time plots, updated frame by frame.

    Parameters
    ----------
    robot : ContinuumRobot — the robot of the run
    result : Result — the run
    times : (F,) s — display times of the frames
    size : (width, height) in inches
    dpi : int
    n : int — backbone points per section
    title : str, optional
    cables : bool — draw each cable as its own line (routed through the holes from the
        base to its section's tip; only over its own section for ``paper`` routing),
        coloured by tension with a colour bar when the result has tensions, else in its
        section's colour. Without it the cables are thin light lines.
    """

    def __init__(self, robot, result, times: np.ndarray, *, size=(12.0, 6.4), dpi: int = 100,
                 n: int = 16, title: str | None = None, cables: bool = False) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        if result.tips.shape[1] != robot.n_sections or result.q.shape[1] != robot.n_q:
            raise ValueError(
                f"the result has {result.tips.shape[1]} sections, the robot "
                f"{robot.n_sections}: pass the robot the run was made with"
            )
        self.robot, self.result = robot, result
        self.times = np.asarray(times, dtype=np.float64)
        Qf = S.interpolate_result(result, self.times)
        self.geom = S.robot_geometry(robot, Qf, n=n)
        self.desired = S.desired_tip_path(robot, result)
        err = S.tip_error_mm(robot, result)
        # the travelled path at full time resolution, cut at each frame's time
        self._tip_full = result.tips[:, -1]
        self._cut = np.searchsorted(result.t, self.times, side="right")

        fig = Figure(figsize=size, dpi=dpi)
        FigureCanvasAgg(fig)
        self.fig = fig
        panels = S.coordinate_panels(result.coordinates)
        nrow = len(panels) + 1
        gs = fig.add_gridspec(nrow, 2, width_ratios=(1.15, 1.0), left=0.02, right=0.97,
                              top=0.93, bottom=0.08, wspace=0.12, hspace=0.15)
        ax3 = fig.add_subplot(gs[:, 0], projection="3d")
        self.ax3 = ax3
        centre, half = S.scene_bounds(self.geom.backbone, self.desired, self.geom.rings[0],
                                      result.tips, np.zeros(3))
        up = S.up_axis(robot)
        down = float(robot.params.gravity[up]) > 0  # gravity along +axis: draw it pointing down
        for k, setlim in enumerate((ax3.set_xlim, ax3.set_ylim, ax3.set_zlim)):
            lo, hi = centre[k] - half, centre[k] + half
            setlim((hi, lo) if (k == up and down) else (lo, hi))
        ax3.set_box_aspect((1, 1, 1))
        ax3.view_init(elev=20, azim=-60, vertical_axis="xyz"[up])
        ax3.set_xlabel("x0 [m]")
        ax3.set_ylabel("y0 [m]")
        ax3.set_zlabel("z0 [m]")
        ax3.tick_params(labelsize=7)

        ell = 0.25 * float(np.sum(robot.lengths))
        for k, col in enumerate(("#e41a1c", "#4daf4a", "#377eb8")):
            p = np.zeros((2, 3))
            p[1, k] = ell
            ax3.plot(*p.T, color=col, lw=2)
        beta = np.linspace(0, 2 * np.pi, 33)
        r0 = self.geom.base_radius
        ax3.plot(r0 * np.cos(beta), r0 * np.sin(beta), 0 * beta, color="#333333", lw=2)
        ax3.plot(*self.desired.T, color=S.DESIRED_COLOR, lw=1.0, ls="--", label="desired tip")
        self._lines = []
        for i in range(robot.n_sections):
            c = S.section_color(i)
            bb, = ax3.plot([], [], [], color=c, lw=5, solid_capstyle="round",
                           label=f"section {i + 1}")
            rg, = ax3.plot([], [], [], color=c, lw=1.3)
            cb, = ax3.plot([], [], [], color=S._lighter(c), lw=0.8, visible=not cables)
            self._lines += [bb, rg, cb]
        self.cables = bool(cables)
        self._cables = self._cable_lines(ax3, fig, n) if cables else []
        self._trav, = ax3.plot([], [], [], color=S.TRAVELLED_COLOR, lw=1.2, label="travelled")
        self._tip, = ax3.plot([], [], [], "o", color="k", ms=3)
        self._target, = ax3.plot([], [], [], "x", color=S.DESIRED_COLOR, ms=6)
        self._targets = robot.tip(S.interpolate_result(result, self.times, "q_ref"))
        ax3.legend(loc="upper left", fontsize=7, frameon=False)

        self._cursors = []
        tax = []
        for r, idx in enumerate(panels):
            ax = fig.add_subplot(gs[r, 1], sharex=tax[0] if tax else None)
            for j in idx:
                name = result.coordinates[j]
                col = S.section_color(j // 2)
                ax.plot(result.t, np.rad2deg(result.q[:, j]), lw=1.2, color=col,
                        label=_coord_tex(name))
                ax.plot(result.t, np.rad2deg(result.q_ref[:, j]), "--", lw=0.8, color=col)
            ax.set_ylabel("deg" if len(idx) > 1 else f"{_coord_tex(result.coordinates[idx[0]])}"
                          " [deg]", fontsize=8)
            if len(idx) > 1:
                ax.legend(fontsize=7, ncol=len(idx), loc="best", frameon=False)
            vals = np.rad2deg(np.concatenate([result.q[:, idx], result.q_ref[:, idx]]))
            lo, hi = float(vals.min()), float(vals.max())
            if hi - lo < 1e-6:  # a constant coordinate: show ±1° around it, not round-off
                ax.set_ylim(0.5 * (lo + hi) - 1.0, 0.5 * (lo + hi) + 1.0)
            tax.append(ax)
        ax = fig.add_subplot(gs[nrow - 1, 1], sharex=tax[0] if tax else None)
        ax.plot(result.t, err, color="k", lw=1.0)
        ax.set_ylabel("tip error [mm]", fontsize=8)
        ax.set_xlabel("t [s]")
        tax.append(ax)
        for ax in tax:
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            self._cursors.append(ax.axvline(0.0, color="#888888", lw=1.0))
        for ax in tax[:-1]:
            ax.tick_params(labelbottom=False)
        tax[0].set_xlim(float(result.t[0]), float(result.t[-1]))
        head = title or _default_title(result)
        self._title = fig.suptitle(head, fontsize=10)
        self._head = head

    def _cable_lines(self, ax3, fig, n: int) -> list:
        """One line per cable, (line, points (F, P, 3), tension (F,) or None)."""
        from matplotlib import colormaps
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize

        res, g = self.result, self.geom
        meta = res.meta or {}
        paper_routing = (meta.get("actuation") or {}).get("routing") == "paper"
        f = getattr(res, "tensions", None)
        f = None if f is None or not len(f) else S.interpolate_result(res, self.times, "tensions")
        self._cmap = colormaps["viridis"]
        self._norm = None
        if f is not None:
            self._norm = Normalize(*S.tension_range(res.tensions))
            sm = ScalarMappable(norm=self._norm, cmap=self._cmap)
            fig.colorbar(sm, ax=ax3, shrink=0.5, pad=0.02, label="cable tension [N]")
        out, c = [], 0
        for i, sec in enumerate(self.robot.params.sections):
            P = g.section_points[i].stop
            for j in range(sec.n_cables):
                pts = g.cables[i][:, j * (P + 1): j * (P + 1) + P]
                if paper_routing:
                    pts = pts[:, i * n:]
                line, = ax3.plot([], [], [], lw=1.6, color=S.section_color(i))
                out.append((line, pts, None if f is None else f[:, c]))
                c += 1
        return out

    @property
    def n_frames(self) -> int:
        return len(self.times)

    def update(self, k: int) -> None:
        """Move every artist to frame k."""
        g = self.geom
        arrays = S.frame_arrays(g, k)
        for m, (line, pts) in enumerate(zip(self._lines, arrays, strict=True)):
            if not (self.cables and m % 3 == 2):  # each section: backbone, rings, cables
                line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        for line, pts, f in self._cables:
            p = pts[k]
            line.set_data_3d(p[:, 0], p[:, 1], p[:, 2])
            if f is not None:
                line.set_color(self._cmap(self._norm(f[k])))
        tr = self._tip_full[: max(1, self._cut[k])]
        self._trav.set_data_3d(tr[:, 0], tr[:, 1], tr[:, 2])
        tip = g.tips[k, -1]
        self._tip.set_data_3d([tip[0]], [tip[1]], [tip[2]])
        tg = self._targets[k]
        self._target.set_data_3d([tg[0]], [tg[1]], [tg[2]])
        t = float(self.times[k])
        for c in self._cursors:
            c.set_xdata([t, t])
        self._title.set_text(f"{self._head}   t = {t:5.2f} s")

    def render(self, k: int) -> np.ndarray:
        """The RGB image (H, W, 3) uint8 of frame k (even width and height)."""
        self.update(k)
        self.fig.canvas.draw()
        img = np.asarray(self.fig.canvas.buffer_rgba())[..., :3]
        h, w = img.shape[0] // 2 * 2, img.shape[1] // 2 * 2
        return np.ascontiguousarray(img[:h, :w])


def _default_title(result) -> str:
    meta = result.meta or {}
    ctrl = (meta.get("controller") or {}).get("controller", "")
    sc = meta.get("scenario", "")
    parts = [p for p in (sc, ctrl.upper() if ctrl else "") if p]
    return "hrcr: " + " / ".join(parts) if parts else "hrcr"


def _bar(total: int, enabled: bool):
    import sys

    from tqdm import tqdm

    return tqdm(total=total, desc="animation", unit="frame", disable=not enabled,
                file=sys.stderr, leave=False)


def render_animation(
    robot,
    result,
    out: str | os.PathLike[str],
    *,
    fps: float = 30.0,
    speed: float = 1.0,
    dpi: int = 100,
    size: tuple[float, float] = (12.0, 6.4),
    n: int = 16,
    progress: bool = True,
    title: str | None = None,
    on_frame: Callable[[int, int], None] | None = None,
    cables: bool = False,
) -> Path:
    """Write the animation of ``result`` to ``out`` (``.mp4`` or ``.gif``).

    Parameters
    ----------
    robot : ContinuumRobot — the robot of the run
    result : Result
    out : path — ``.mp4`` (H.264 via imageio-ffmpeg) or ``.gif``
    fps : float — frames per second of the clip (default 30)
    speed : float — playback speed factor (2: twice real time)
    dpi, size : resolution: the frame is ``size × dpi`` pixels (rounded down to even)
    n : int — backbone points per section
    progress : bool — show a progress bar (tqdm, stderr)
    title : str, optional — figure title
    on_frame : callable(k, total), optional — called after each frame
    cables : bool — draw every cable, coloured by tension when the result has tensions
        (see :class:`AnimationFigure`)

    Returns
    -------
    Path of the written file; it has :func:`n_frames_for` (duration × fps) frames.
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"output {str(out)!r}: suffix {out.suffix!r} is invalid: allowed are "
                         f"{', '.join(VIDEO_SUFFIXES)}")
    T = float(result.t[-1] - result.t[0])
    total = n_frames_for(T, fps, speed)
    times = float(result.t[0]) + S.frame_times(T, total)
    anim = AnimationFigure(robot, result, times, size=size, dpi=dpi, n=n, title=title,
                           cables=cables)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.{os.getpid()}.part{suffix}")
    bar = _bar(total, progress)
    try:
        if suffix == ".mp4":
            _write_mp4(anim, tmp, fps, bar, on_frame)
        else:
            _write_gif(anim, tmp, fps, bar, on_frame)
        os.replace(tmp, out)
    finally:
        bar.close()
        if tmp.exists():
            tmp.unlink()
    return out


def _write_mp4(anim: AnimationFigure, path: Path, fps: float, bar, on_frame) -> None:
    import imageio_ffmpeg

    first = anim.render(0)
    h, w = first.shape[:2]
    gen = imageio_ffmpeg.write_frames(
        str(path), (w, h), fps=float(fps), codec="libx264", pix_fmt_out="yuv420p",
        macro_block_size=1, quality=7, ffmpeg_log_level="error",
    )
    gen.send(None)
    try:
        for k in range(anim.n_frames):
            img = first if k == 0 else anim.render(k)
            gen.send(img.tobytes())
            bar.update(1)
            if on_frame:
                on_frame(k, anim.n_frames)
    finally:
        gen.close()


def _write_gif(anim: AnimationFigure, path: Path, fps: float, bar, on_frame) -> None:
    """GIF through Pillow: frames are quantised to 256 colours as they are drawn (Pillow
    keeps the palette images, 1 byte per pixel, until it writes the file)."""
    from PIL import Image

    def frames():
        for k in range(anim.n_frames):
            img = Image.fromarray(anim.render(k)).quantize(256, Image.Quantize.FASTOCTREE)
            bar.update(1)
            if on_frame:
                on_frame(k, anim.n_frames)
            yield img

    # GIF delays are whole centiseconds: spread the rounding so the clip keeps its fps
    edges = np.round(np.arange(anim.n_frames + 1) * 100.0 / float(fps)) * 10.0
    durations = [max(int(d), 10) for d in np.diff(edges)]
    it = frames()
    first = next(it)
    first.save(path, format="GIF", save_all=True, append_images=it,
               duration=durations if len(durations) > 1 else durations[0], loop=0,
               optimize=False, disposal=1)


def robot_for_result(result, tol: float = 1e-6):
    """The robot a saved result was made with: its scenario's robot (from the metadata)
    or the paper robot with its number of sections, checked against the stored tips.

    Raises ValueError when neither reproduces the tips (pass the robot file instead).
    """
    from ..robot import ContinuumRobot

    N = result.tips.shape[1]
    candidates = []
    meta = result.meta or {}
    for key in ("scenario_source", "scenario"):
        src = meta.get(key)
        if not src:
            continue
        try:
            from ..scenario import load_scenario

            name = src
            if isinstance(src, str) and src.startswith("hrcr/scenarios/"):
                name = src[len("hrcr/scenarios/"):].removesuffix(".toml")
            candidates.append(ContinuumRobot(load_scenario(name).robot))
        except (ValueError, OSError):
            pass
    candidates += [ContinuumRobot.paper(N)]
    k = np.linspace(0, len(result.t) - 1, min(len(result.t), 50)).astype(int)
    for rob in candidates:
        if rob.n_sections == N and rob.n_q == result.q.shape[1]:
            err = float(np.max(np.abs(rob.section_tips(result.q[k]) - result.tips[k])))
            if err <= tol:
                return rob
    raise ValueError(
        "the robot of this result is not known (its section tips do not match the scenario's "
        f"robot nor the paper robot with {N} sections): pass it with --robot FILE.toml"
    )


def snapshot_png(robot, result, t: float | None = None, *, dpi: int = 110,
                 size: tuple[float, float] = (12.0, 6.4), cables: bool = False) -> bytes:
    """PNG bytes of the animation frame at time ``t`` (default: the end of the run)."""
    import io

    t = float(result.t[-1]) if t is None else float(t)
    anim = AnimationFigure(robot, result, np.array([t]), size=size, dpi=dpi, cables=cables)
    anim.update(0)
    buf = io.BytesIO()
    anim.fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
