"""The animation of a run packed for the page: the 3D figure at frame 0, a small JSON
payload, and the geometry of every frame as one binary float32 blob (served at
:data:`FRAMES_URL` and fetched once by ``assets/hrcr.js``)."""

from __future__ import annotations

import math

import numpy as np

from ..viz import scene as S

__all__ = ["ANIM_N", "APP_FPS", "FRAMES_URL", "RING_POINTS", "animation_payload"]

#: where the page fetches the packed frames of a run
FRAMES_URL = "/_hrcr/frames/"
#: displayed frames per simulated second
APP_FPS = 25
#: backbone points per section in the animation / in the kinematics view
ANIM_N = 12
KIN_N = 16
RING_POINTS = 16


def downsample(n: int, limit: int = 1500) -> slice:
    """A stride that keeps at most about ``limit`` of ``n`` samples."""
    return slice(0, None, max(1, math.ceil(n / limit)))


def animation_payload(run_, fps: float = APP_FPS) -> tuple[dict, dict]:
    """The 3D figure at frame 0 and the packed geometry of every frame.

    Returns ``(figure, payload)``. The payload (small, JSON) holds the frame times, the
    figure indices of the moving traces with fixed point counts, and the URL of the
    geometry, which is stored in ``run_.frames`` as little-endian float32: the points of
    each moving trace for every frame (trace → coordinate → frame → point; ``n_data``
    values), then the tip of every frame (coordinate → frame) for the travelled path,
    then, for a run with cable tensions, the colour value (tension, N) of every cable
    point (frame → point; ``payload["colors"]``). The page fetches it once, as binary.
    """
    robot, res = run_.robot, run_.result
    T = float(res.t[-1])
    F = max(2, int(round(T * fps)) + 1)
    times = S.frame_times(T, F)
    geom = S.robot_geometry(robot, S.interpolate_result(res, times), n=ANIM_N,
                            ring_points=RING_POINTS)
    desired_full = S.desired_tip_path(robot, res)
    targets = robot.tip(S.interpolate_result(res, times, "q_ref"))
    f = getattr(res, "tensions", None)
    tensions = None
    if f is not None and len(f):
        tensions = S.interpolate_result(res, times, "tensions")
        layers = S.plotly_layers(geom, targets, tensions, S.tension_range(f))
    else:
        layers = S.plotly_layers(geom, targets)
    static = S.static_traces(robot, base_radius=geom.base_radius,
                             desired=desired_full[downsample(len(desired_full), 800)])
    base = len(static)
    fixed = [(base + S.MOVING.index("robot"), layers.robot),
             (base + S.MOVING.index("thin"), layers.thin),
             (base + S.MOVING.index("markers"), layers.markers)]
    if tensions is not None:
        fixed.append((base + S.CABLES, layers.cables))
    blocks, sizes, offsets, idx, off = [], [], [], [], 0
    for trace, arr in fixed:
        blocks.append(np.transpose(arr, (2, 0, 1)).reshape(-1))
        sizes.append(arr.shape[1])
        offsets.append(off)
        idx.append(trace)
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
        "colors": None,
    }
    blocks.append(layers.travelled.T.reshape(-1))
    if tensions is not None:  # the cables' colour values, frame → point, after the tips
        payload["colors"] = {"trace": base + S.CABLES, "size": int(layers.cables_c.shape[1]),
                             "offset": int(off + 3 * F)}
        blocks.append(layers.cables_c.reshape(-1))
    run_.frames = np.concatenate(blocks).astype("<f4").tobytes()
    return figure, payload
