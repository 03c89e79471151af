"""Static figures (matplotlib, Agg): the paper's Figs. 4, 6–19 redrawn from our runs.

Every function returns a matplotlib Figure; :func:`save` writes it atomically as PNG.
matplotlib is imported lazily so that ``import hrcr`` stays light.
"""

from __future__ import annotations

import io
import textwrap
import weakref
from pathlib import Path

import numpy as np

from ..controllers.registry import RegistryView
from ..io import write_atomic

__all__ = [
    "control_surface",
    "draw_figure",
    "error_figure",
    "inputs_figure",
    "membership_figure",
    "pcc_validation_figure",
    "plot_result",
    "response_figure",
    "save",
    "sliding_surface_figure",
    "surface_grid",
    "tip_error_figure",
    "tracking_backbones",
    "tracking_figure",
    "validation_figure",
    "workspace_figure",
]

#: names in __all__ that draw_figure does not run (helpers, not figure builders)
_NOT_BUILDERS = ("save", "draw_figure", "surface_grid", "tracking_backbones")

#: line colours and short labels per controller, from the registry
COLORS = RegistryView("color")
LABELS = RegistryView("short")
COORD_TEX = {"theta": r"\theta", "phi": r"\varphi"}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def coord_label(name: str) -> str:
    """'theta1' → r'$\\theta_1$'."""
    base = name.rstrip("0123456789")
    idx = name[len(base):]
    return rf"${COORD_TEX.get(base, base)}_{{{idx}}}$"


#: figures laid out by :func:`_fixed` (saved as they are, not cropped)
_LAID_OUT: weakref.WeakSet = weakref.WeakSet()


def _ytick_room(ax) -> float:
    """Inches a 2D axes needs left of it for its y tick labels and axis label, from the
    labels' text (nothing drawn): 0.45 in plus a digit's width (0.64 em of the tick
    labels' font) per character of the longest label; log axes count five."""
    import matplotlib as mpl
    from matplotlib.font_manager import FontProperties

    if ax.name != "rectilinear" or not ax.get_visible():
        return 0.0
    chars = 5
    if ax.get_yscale() == "linear":
        lo, hi = sorted(ax.get_ylim())
        tol = 1e-9 * max(abs(lo), abs(hi), 1e-300)
        ticks = [t for t in ax.get_yticks() if lo - tol <= t <= hi + tol]
        labels = ax.yaxis.get_major_formatter().format_ticks(ticks) if ticks else []
        chars = max((len(lab) for lab in labels), default=0)
    size = FontProperties(size=mpl.rcParams["ytick.labelsize"]).get_size_in_points()
    return 0.45 + chars * 0.64 * size / 72.0


def _fixed(fig, *, left: float = 0.8, right: float = 0.15, bottom: float = 0.6,
           top: float = 0.4, wspace: float = 0.85, hspace: float = 0.8):
    """Lay ``fig`` out now with fixed margins and gaps between subplots (inches); returns
    ``fig``.

    matplotlib's ``tight`` layout measures every tick label of every axes, and any layout
    engine makes ``savefig`` draw the figure twice: for these figures 40 % of their
    drawing time. The builders' texts are known (axis labels, titles), so each sets
    margins chosen to match what ``tight`` gave for the paper's study: ``left``/``bottom``
    hold the tick and axis labels, ``top`` the titles (0.7 with a suptitle). Only the
    y tick labels' width depends on the data: ``left`` and ``wspace`` grow to what the
    longest label needs (:func:`_ytick_room`: "−100000" needs 1.1 in). Call it after the
    last subplot is added and the data are plotted."""
    w, h = fig.get_size_inches()
    nrow, ncol = 1, 1
    for ax in fig.axes:
        spec = ax.get_subplotspec()
        if spec is not None:
            nrow, ncol = spec.get_gridspec().get_geometry()
            break
    for ax in fig.axes:
        spec = ax.get_subplotspec()
        if spec is None:
            continue
        need = _ytick_room(ax)
        if spec.colspan.start == 0:
            left = max(left, need)
        else:
            wspace = max(wspace, need)
    x0, x1 = left / w, 1.0 - right / w
    y0, y1 = bottom / h, 1.0 - top / h
    # subplots_adjust takes the gaps as fractions of the mean axes width / height
    ax_w = ((x1 - x0) * w - (ncol - 1) * wspace) / ncol
    ax_h = ((y1 - y0) * h - (nrow - 1) * hspace) / nrow
    fig.subplots_adjust(left=x0, right=x1, bottom=y0, top=y1,
                        wspace=wspace / max(ax_w, 1e-3), hspace=hspace / max(ax_h, 1e-3))
    _LAID_OUT.add(fig)
    return fig


def save(fig, path: str | Path, dpi: int = 110) -> Path:
    """Write a figure as PNG (atomically) and close it.

    A figure laid out by its builder (fixed margins, :func:`_fixed`) or with a layout
    engine is written as it is; others are cropped to their content
    (``bbox_inches="tight"``, a second draw).
    """
    plt = _plt()
    buf = io.BytesIO()
    bbox = None if fig in _LAID_OUT or fig.get_layout_engine() is not None else "tight"
    # zlib level 1: a third of the encoding time of the default, files ~20 % larger
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches=bbox, pil_kwargs={"compress_level": 1})
    plt.close(fig)
    write_atomic(Path(path), buf.getvalue())
    return Path(path)


def draw_figure(builder: str, args: tuple, path: str | Path) -> str:
    """``save(builder(*args), path)`` for the figure function named ``builder`` (a
    picklable job, so that a pool of processes can draw the report's figures)."""
    if builder not in __all__ or builder in _NOT_BUILDERS:
        raise ValueError(f"builder = {builder!r} is invalid: allowed are the figure "
                         "functions of hrcr.viz.figures")
    return str(save(globals()[builder](*args), path))


def plot_result(result, ax=None):
    """q(t) and q_d(t) of one result, all coordinates."""
    plt = _plt()
    fig = ax.figure if ax is not None else plt.figure(figsize=(7, 4))
    ax = ax or fig.add_subplot(111)
    for j, name in enumerate(result.coordinates):
        (line,) = ax.plot(result.t, np.rad2deg(result.q[:, j]), label=coord_label(name))
        ax.plot(result.t, np.rad2deg(result.q_ref[:, j]), "--", color=line.get_color(), lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("q [deg]")
    ax.legend(ncol=2, fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def inputs_figure(result, title: str = ""):
    """What acted on the run besides the controller, and what it saw: one panel each for
    the measured vs true q (a non-ideal sensor), the loads' generalised force Σ JᵀF + τ_d,
    and the cable tensions (tension actuation) — the panels the result has data for."""
    plt = _plt()
    panels = [p for p, ok in (("meas", result.q_meas is not None),
                              ("ext", result.tau_ext is not None),
                              ("ten", result.tensions is not None)) if ok]
    if not panels:
        raise ValueError("this result has no measured signals, loads or tensions to show")
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 2.6 * len(panels)), sharex=True,
                             squeeze=False)
    for ax, p in zip(axes[:, 0], panels, strict=True):
        if p == "meas":
            for j, name in enumerate(result.coordinates):
                (line,) = ax.plot(result.t, np.rad2deg(result.q_meas[:, j]), lw=0.6,
                                  label=f"{coord_label(name)} measured")
                ax.plot(result.t, np.rad2deg(result.q[:, j]), color=line.get_color(), lw=1.2)
            ax.set_ylabel("q [deg]")
        elif p == "ext":
            for j, name in enumerate(result.coordinates):
                ax.plot(result.t, result.tau_ext[:, j], label=coord_label(name))
            ax.set_ylabel(r"$\Sigma J^T F + \tau_d$ [N·m]")
        else:
            for c in range(result.tensions.shape[1]):
                ax.plot(result.t, result.tensions[:, c], label=f"cable {c + 1}")
            ax.set_ylabel("tension [N]")
        ax.legend(ncol=3, fontsize=7)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def response_figure(results: dict, title: str = "", order=("theta1", "theta2", "phi1", "phi2")):
    """Fig. 9 / 15 / 17 / 19: each coordinate's response for every controller."""
    plt = _plt()
    first = next(iter(results.values()))
    names = [c for c in order if c in first.coordinates] or first.coordinates
    ncol = 2
    nrow = int(np.ceil(len(names) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(10, 3.2 * nrow), squeeze=False)
    for ax, name in zip(axes.ravel(), names, strict=False):
        j = first.coordinates.index(name)
        ax.plot(first.t, np.rad2deg(first.q_ref[:, j]), "k--", lw=1.0, label="desired")
        for ctrl, res in results.items():
            ax.plot(res.t, np.rad2deg(res.q[:, j]), color=COLORS.get(ctrl), lw=1.3,
                    label=LABELS.get(ctrl, ctrl))
        ax.set_title(f"{coord_label(name)} response")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{coord_label(name)} [deg]")
        ax.grid(alpha=0.3)
        vals = np.rad2deg(np.concatenate([r.q[:, j] for r in results.values()]
                                         + [first.q_ref[:, j]]))
        if float(vals.max() - vals.min()) < 1e-6:  # constant: ±1°, not round-off noise
            mid = 0.5 * float(vals.max() + vals.min())
            ax.set_ylim(mid - 1.0, mid + 1.0)
    for ax in axes.ravel()[len(names):]:
        ax.set_visible(False)
    axes[0, 0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return _fixed(fig, left=0.9, top=0.7 if title else 0.4, wspace=0.9)


def error_figure(result, title: str = ""):
    """Figs. 10–12: error e = q_d − q and error rate ė of one controller."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.6))
    for j, name in enumerate(result.coordinates):
        a1.plot(result.t, np.rad2deg(result.e[:, j]), label=coord_label(name))
        a2.plot(result.t, np.rad2deg(result.edot[:, j]), label=coord_label(name))
    a1.set_ylabel("e = q_d − q [deg]")
    a2.set_ylabel("ė [deg/s]")
    for a in (a1, a2):
        a.set_xlabel("t [s]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8, ncol=2)
    fig.suptitle(title or f"{LABELS.get(result.meta.get('controller', {}).get('controller'), '')}"
                 " error and error rate")
    return _fixed(fig, left=0.8, top=0.5)


def sliding_surface_figure(result, lam: np.ndarray):
    """Fig. 13: SMC sliding surface s = λe_s + ė_s with the boundary layer ±δ(t)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.8))
    s = -(np.asarray(lam) * result.e + result.edot)
    n = len(result.coordinates)
    delta = result.states[:, :n]
    for j, name in enumerate(result.coordinates):
        (line,) = ax.plot(result.t, s[:, j], label=f"s for {coord_label(name)}")
        ax.fill_between(result.t, -delta[:, j], delta[:, j], color=line.get_color(), alpha=0.06)
    ax.plot(result.t, delta[:, 0], "k:", lw=0.8, label="±δ(t)")
    ax.plot(result.t, -delta[:, 0], "k:", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("s [rad/s]")
    ax.set_title("SMC sliding surface and boundary layer")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    return _fixed(fig, left=0.8)


def membership_figure(sets):
    """Fig. 6: membership functions of e, ė and the output (normalised universes)."""
    from ..controllers.fuzzy_engine import E_TERMS, EDOT_TERMS, U_TERMS, membership

    plt = _plt()
    x = np.linspace(-1, 1, 801)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.2))
    for ax, which, terms, title in (
        (axes[0], "e", E_TERMS, f"(a) error e, k_e = {sets.k_e:.4g} 1/rad"),
        (axes[1], "edot", EDOT_TERMS, f"(b) error rate ė, k_ė = {sets.k_edot:.4g} s/rad"),
        (axes[2], "u", U_TERMS, f"(c) output q̈_f, k_u = {sets.k_u:.4g} rad/s²"),
    ):
        mu = membership(x, which, sets)
        for k, term in enumerate(terms):
            ax.plot(x, mu[k], label=term)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("normalised universe")
        ax.set_ylim(-0.05, 1.1)
        ax.legend(fontsize=7, ncol=5, loc="upper center")
        ax.grid(alpha=0.3)
    return _fixed(fig, left=0.5, wspace=0.5)


def surface_grid(sets, n: int = 61) -> tuple[np.ndarray, np.ndarray]:
    """The (e, ė) grid of Fig. 7: (n, n) arrays E (rad), ED (rad/s), ±1.2 universes."""
    e = np.linspace(-1.2 / sets.k_e, 1.2 / sets.k_e, n)
    ed = np.linspace(-1.2 / sets.k_edot, 1.2 / sets.k_edot, n)
    return np.meshgrid(e, ed)


def control_surface(sets, n: int = 61, U: np.ndarray | None = None):
    """Fig. 7: FLC output q̈_f over (e, ė).

    ``U``: the output (rad/s²) on :func:`surface_grid` ``(sets, n)``, if the caller has
    it (the report computes it where the compiled FLC is loaded, so that its drawing
    processes never start numba); default computed here."""
    plt = _plt()
    E, ED = surface_grid(sets, n)
    if U is None:
        from ..controllers.fuzzy_engine import flc_output

        U = flc_output(E, ED, sets)
    elif np.shape(U) != E.shape:
        raise ValueError(f"U has shape {np.shape(U)}: expected {E.shape}")
    fig = plt.figure(figsize=(6.5, 5))
    ax = fig.add_subplot(111, projection="3d")
    ax.plot_surface(np.rad2deg(E), np.rad2deg(ED), U, cmap="viridis", linewidth=0)
    ax.set_xlabel("e [deg]")
    ax.set_ylabel("ė [deg/s]")
    ax.set_zlabel("q̈_f [rad/s²]")
    ax.set_title("FLC control surface")
    return _fixed(fig, left=0.15, bottom=0.2)


def validation_figure(result):
    """Fig. 8: θ_i and φ_i under Amouri et al.'s PID (their comparison data is lost)."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.6))
    for j, name in enumerate(result.coordinates):
        ax = a1 if name.startswith("theta") else a2
        (line,) = ax.plot(result.t, np.rad2deg(result.q[:, j]), label=coord_label(name))
        ax.plot(result.t, np.rad2deg(result.q_ref[:, j]), "--", color=line.get_color(), lw=0.8)
    a1.set_title(r"(a) $\theta_i$ response, Amouri et al. PID on our model")
    a2.set_title(r"(b) $\varphi_i$ response")
    for a in (a1, a2):
        a.set_xlabel("t [s]")
        a.set_ylabel("[deg]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    return _fixed(fig, left=0.75, wspace=0.75)


def _set_equal_3d(ax, pts: np.ndarray) -> None:
    lo, hi = pts.min(0), pts.max(0)
    c, r = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3)
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)


def _orient_3d(ax, gravity) -> None:
    """Put gravity's axis vertical, pointing down, as the animation does."""
    from .scene import gravity_axis

    up, down = gravity_axis(gravity)
    ax.view_init(elev=20, azim=-60, vertical_axis="xyz"[up])
    if down:
        get, put = (ax.get_xlim, ax.get_ylim, ax.get_zlim)[up], \
            (ax.set_xlim, ax.set_ylim, ax.set_zlim)[up]
        lo, hi = get()
        put(max(lo, hi), min(lo, hi))


def tracking_backbones(results: dict, robot) -> np.ndarray:
    """The backbones drawn in Fig. 14/16/18 (a): of the SMC run (else the first) at 4
    instants, 30 points per section; (4, 30 N + 1, 3) m."""
    res = results.get("smc", next(iter(results.values())))
    idx = np.linspace(0, len(res.t) - 1, 4).astype(int)
    return robot.backbone(res.q[idx], 30)


def tracking_figure(results: dict, robot, title: str = "",
                    backbones: np.ndarray | None = None):
    """Figs. 14/16/18: (a) the 3D path with the robot's backbone, (b) a magnified view.

    ``backbones``: :func:`tracking_backbones` ``(results, robot)`` if the caller has
    them (default computed here)."""
    plt = _plt()
    first = next(iter(results.values()))
    ref = first.tip_ref
    fig = plt.figure(figsize=(13, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot(*ref.T, "k--", lw=1.2, label="desired path")
    for ctrl, res in results.items():
        ax.plot(*res.tip.T, color=COLORS.get(ctrl), lw=1.0, label=LABELS.get(ctrl, ctrl))
    bb = tracking_backbones(results, robot) if backbones is None else np.asarray(backbones)
    if bb.ndim != 3 or bb.shape[1:] != (30 * robot.n_sections + 1, 3):
        raise ValueError(f"backbones has shape {bb.shape}: expected (K, "
                         f"{30 * robot.n_sections + 1}, 3), see tracking_backbones")
    sec_colors = plt.get_cmap("tab10")
    for k in range(bb.shape[0]):
        for i in range(robot.n_sections):
            seg = bb[k, i * 30: (i + 1) * 30 + 1]
            ax.plot(*seg.T, color=sec_colors(i + 4), lw=2.5, alpha=0.35 + 0.65 * (k == 0))
    ax.scatter([0], [0], [0], color="k", s=20)
    _set_equal_3d(ax, np.vstack([bb.reshape(-1, 3), ref, np.zeros((1, 3))]))
    _orient_3d(ax, robot.params.gravity)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("(a) full trajectory with the backbone (SMC run, 4 instants)")
    ax.legend(fontsize=8, loc="upper left")
    # (b) magnified view around the start, where the controllers differ most
    c = ref[0]
    span = max(4 * max(float(np.max(r.tip_error)) for r in results.values()), 5e-3)
    planar = float(np.max(np.abs(np.vstack([ref] + [r.tip for r in results.values()])[:, 1])))
    if planar < 1e-9:
        from .scene import gravity_axis

        up, down = gravity_axis(robot.params.gravity)
        h, v = (2, 0) if up == 0 else (0, 2)  # gravity's axis vertical, as in the animation
        ax2 = fig.add_subplot(1, 2, 2)
        ax2.plot(1e3 * ref[:, h], 1e3 * ref[:, v], "k--", lw=1.2, label="desired")
        for ctrl, r in results.items():
            ax2.plot(1e3 * r.tip[:, h], 1e3 * r.tip[:, v], color=COLORS.get(ctrl), lw=1.2,
                     label=LABELS.get(ctrl, ctrl))
        ax2.set_xlim(1e3 * (c[h] - span), 1e3 * (c[h] + span))
        vlim = (1e3 * (c[v] - span), 1e3 * (c[v] + span))
        ax2.set_ylim(vlim[::-1] if (down and up == v) else vlim)
        ax2.set_aspect("equal")
        ax2.set_xlabel(f"{'xyz'[h]} [mm]")
        ax2.set_ylabel(f"{'xyz'[v]} [mm]")
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=8)
    else:
        ax2 = fig.add_subplot(1, 2, 2, projection="3d")
        ax2.plot(*ref.T, "k--", lw=1.2)
        for ctrl, r in results.items():
            ax2.plot(*r.tip.T, color=COLORS.get(ctrl), lw=1.2)
        pts = np.vstack([ref] + [r.tip for r in results.values()])
        near = pts[np.linalg.norm(pts - c, axis=1) < span]
        _set_equal_3d(ax2, near if len(near) else pts)
        _orient_3d(ax2, robot.params.gravity)
        ax2.set_xlabel("x [m]")
        ax2.set_ylabel("y [m]")
        ax2.set_zlabel("z [m]")
    ax2.set_title("(b) magnified around the start point")
    if title:
        fig.suptitle(title)
    return _fixed(fig, left=0.15, right=0.18, bottom=0.6 if planar < 1e-9 else 0.15,
                  top=0.7 if title else 0.4, wspace=0.6 if planar < 1e-9 else 0.0)


def tip_error_figure(results: dict, title: str = ""):
    """Tip tracking error |p − p_d| (mm) over time for each controller."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for ctrl, res in results.items():
        ax.semilogy(res.t, np.maximum(1e3 * res.tip_error, 1e-6), color=COLORS.get(ctrl),
                    label=LABELS.get(ctrl, ctrl))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tip error [mm]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title or "tip tracking error")
    return _fixed(fig, left=0.8)


def workspace_figure(tips: np.ndarray, gravity=None):
    """Fig. 4: reachable positions of each section's tip, (S, N, 3) m samples; gravity's
    axis (``gravity``, m/s², default none: z) is drawn vertical, as in the animation."""
    from .scene import gravity_axis

    up, down = gravity_axis(gravity)
    plt = _plt()
    fig = plt.figure(figsize=(11, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    cm = plt.get_cmap("tab10")
    N = tips.shape[1]
    # markers of a line, not a scatter: Agg stamps one cached marker, where a scatter
    # renders each point's path (9 µs each: 0.4 s for the report's 2 × 20000). A line is
    # not depth-sorted: the outer sections are drawn first, light, so that the inner
    # ones' reach shows through
    for i in reversed(range(N)):
        ax.plot(*tips[:, i].T, ls="none", marker="o", ms=0.55, mew=1.0,
                alpha=0.2 if i == 0 else 0.15, color=cm(i), label=f"section {i + 1} tip")
    handles, labels = ax.get_legend_handles_labels()  # in section order below
    _set_equal_3d(ax, tips.reshape(-1, 3))
    _orient_3d(ax, gravity)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(handles[::-1], labels[::-1], markerscale=20, fontsize=8)
    ax.set_title("workspace (3D)")
    ax2 = fig.add_subplot(1, 2, 2)
    for i in range(N):
        rr = np.hypot(tips[:, i, 0], tips[:, i, 1])
        xy = (rr, tips[:, i, 2]) if up == 2 else (tips[:, i, 2], rr)
        ax2.plot(*xy, ls="none", marker="o", ms=0.55, mew=1.0, alpha=0.35, color=cm(i))
    labels = ("distance from the z axis [m]", "z [m]")
    ax2.set_xlabel(labels[0] if up == 2 else labels[1])
    ax2.set_ylabel(labels[1] if up == 2 else labels[0])
    if down and up == 2:
        ax2.invert_yaxis()
    ax2.set_aspect("equal")
    ax2.grid(alpha=0.3)
    ax2.set_title("section through the z axis")
    return _fixed(fig, left=0.15, bottom=0.15, wspace=0.85)


def pcc_validation_figure(comparison, arcs: tuple[int, ...] | None = None, title: str = ""):
    """The backbones of PCC with k arcs per section and of the Cosserat rod
    (:func:`hrcr.cosserat.compare_pcc`), in 3D; returns a matplotlib Figure.

    ``arcs``: which of the comparison's k to draw (default all)."""
    plt = _plt()
    ks = comparison.arcs if arcs is None else tuple(arcs)
    fig = plt.figure(figsize=(7, 7))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    cos = comparison.cosserat.points
    ax.plot(*cos.T, color="k", lw=2.5, label="Cosserat rod")
    pts = [cos]
    for j, k in enumerate(comparison.arcs):
        if k not in ks:
            continue
        bb = comparison.pcc_backbones[j]
        e = comparison.errors[j]
        ax.plot(*bb.T, lw=1.5, ls="--", color=f"C{j}",
                label=f"PCC, {k} arc{'s' if k > 1 else ''}/section (tip off by {1e3 * e:.1f} mm)")
        pts.append(bb)
    _set_equal_3d(ax, np.concatenate(pts))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=8, loc="upper left")
    # a title that names a robot file can be long: wrapped to the figure's width
    lines = textwrap.wrap(title or "How good is PCC: backbones at the static equilibrium",
                          70)
    ax.set_title("\n".join(lines))
    return _fixed(fig, left=0.15, bottom=0.15, top=0.2 + 0.2 * len(lines))
