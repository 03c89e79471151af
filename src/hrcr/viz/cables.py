"""The robot with its routed cables (matplotlib, lazily imported): ``hrcr statics --plot``.

:func:`cable_paths` gives the 3D curve of every cable as its routing threads it: through
the holes (at α_k, angle β_c − Φ_k in the backbone frame R_{k−1}·Rz(φ_k)·Ry(θ_k s/l_k),
i.e. at β_c in the untwisted disk frame, ERRATA) of each section k it spans.
"""

from __future__ import annotations

import numpy as np

from .. import kinematics as kin

__all__ = ["cable_paths", "statics_figure"]


def cable_paths(robot, q: np.ndarray, routing: str = "through", n: int = 40) -> list[np.ndarray]:
    """One (P, 3) m polyline per cable (ordered like ``robot.cable_lengths``), base of its
    first section to the tip of its last, ``n`` segments per section."""
    q = np.asarray(q, dtype=np.float64)
    cab = robot.cable_arrays(routing)
    L = robot.lengths
    N = robot.n_sections
    sec = np.repeat(np.arange(N), n + 1)
    arc = np.tile(np.linspace(0.0, 1.0, n + 1), N) * L[sec]
    X, _, _ = kin.point_jacobians(q, L, sec, arc, jacobian=False)
    R = kin.backbone_frames(q, L, sec, arc)
    Phi = np.cumsum(q[1::2])
    out = []
    for c in range(cab.beta.size):
        pieces = []
        for k in range(cab.first[c], cab.sec[c] + 1):
            sl = slice(k * (n + 1), (k + 1) * (n + 1))
            a = cab.beta[c] - Phi[k]
            off = np.cos(a) * R[sl, :, 0] + np.sin(a) * R[sl, :, 1]
            pts = X[sl] + cab.alpha[k] * off
            pieces.append(pts if not pieces else pts[1:])
        out.append(np.concatenate(pieces))
    return out


def statics_figure(robot, q: np.ndarray, tensions: np.ndarray, *, routing: str = "through",
                   tip_force: np.ndarray | None = None, title: str = ""):
    """3D view of the robot at q with its cables, each coloured by its tension (N), and
    the tip force as an arrow; returns a matplotlib Figure."""
    from .figures import _plt, _set_equal_3d

    plt = _plt()
    f = np.asarray(tensions, dtype=np.float64)
    fig = plt.figure(figsize=(7, 7))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    bb = robot.backbone(q, n=40)
    ax.plot(*bb.T, color="k", lw=2.5, label="backbone")
    tips = robot.section_tips(q)
    ax.scatter(*tips.T, color="k", s=18)
    cmap = plt.get_cmap("viridis")
    fmax = max(float(f.max()), 1e-12)
    paths = cable_paths(robot, q, routing)
    for c, p in enumerate(paths):
        ax.plot(*p.T, color=cmap(f[c] / fmax), lw=1.0 + 2.0 * f[c] / fmax)
    pts = np.concatenate([bb] + paths)
    if tip_force is not None and np.linalg.norm(tip_force) > 0:
        F = np.asarray(tip_force, dtype=np.float64)
        span = float(np.ptp(pts, axis=0).max())
        v = 0.25 * span * F / np.linalg.norm(F)
        ax.quiver(*tips[-1], *v, color="C3", lw=2, label=f"tip force {np.linalg.norm(F):.3g} N")
        pts = np.concatenate([pts, (tips[-1] + v)[None]])
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0.0, fmax))
    fig.colorbar(sm, ax=ax, shrink=0.6, pad=0.12, label="cable tension [N]")
    _set_equal_3d(ax, pts)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=8)
    ax.set_title(title or f"static equilibrium ({routing} routing)")
    return fig
