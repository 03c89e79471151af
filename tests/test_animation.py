"""Animation export and the shared scene geometry (issue 5, §1 and §3)."""

from __future__ import annotations

import numpy as np
import pytest

from hrcr import ContinuumRobot
from hrcr.scenario import load_scenario
from hrcr.studies import run_scenario
from hrcr.viz import scene as S
from hrcr.viz.animation import n_frames_for, render_animation, robot_for_result

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def step_run():
    """A 1 s step with SMC on the paper robot."""
    res = run_scenario(load_scenario("step").with_duration(1.0), ["smc"])["smc"]
    return ContinuumRobot.paper(2), res


def test_frame_count_rule():
    assert n_frames_for(12.0, 30) == 360
    assert n_frames_for(12.0, 30, speed=2.0) == 180
    assert n_frames_for(1.0, 10) == 10
    for bad in (0, -1, float("nan")):
        with pytest.raises(ValueError, match="fps"):
            n_frames_for(1.0, bad)
    with pytest.raises(ValueError, match="speed"):
        n_frames_for(1.0, 10, speed=0)


def test_mp4_has_duration_times_fps_frames(step_run, tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    robot, res = step_run
    out = render_animation(robot, res, tmp_path / "step.mp4", fps=10, dpi=40,
                           size=(8, 4.2), progress=False)
    nframes, secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert nframes == 10
    assert secs == pytest.approx(1.0, abs=0.11)
    assert not list(tmp_path.glob(".*part*"))  # written atomically


def test_gif_with_speed_factor(step_run, tmp_path):
    from PIL import Image

    robot, res = step_run
    out = render_animation(robot, res, tmp_path / "step.gif", fps=8, speed=2.0, dpi=30,
                           size=(8, 4.2), progress=False)
    with Image.open(out) as im:
        assert im.n_frames == 4  # 1 s at 2x is 0.5 s, times 8 fps
        assert im.info["duration"] == pytest.approx(125, abs=10)  # GIF: centiseconds


def test_bad_output_and_robot(step_run, tmp_path):
    robot, res = step_run
    with pytest.raises(ValueError, match="suffix"):
        render_animation(robot, res, tmp_path / "x.avi", progress=False)
    with pytest.raises(ValueError, match="sections"):
        render_animation(ContinuumRobot.paper(3), res, tmp_path / "x.gif", progress=False)


def test_robot_of_a_saved_result(step_run, tmp_path):
    from hrcr.simulate import Result

    robot, res = step_run
    loaded = Result.load(res.save(tmp_path / "r.npz"))
    assert robot_for_result(loaded).params == robot.params
    loaded.tips = loaded.tips * 1.01
    with pytest.raises(ValueError, match="--robot"):
        robot_for_result(loaded)


def test_cli_animate_from_result(step_run, tmp_path):
    from PIL import Image

    from hrcr.cli import main

    _, res = step_run
    npz = res.save(tmp_path / "r.npz")
    out = tmp_path / "r.gif"
    rc = main(["animate", "--result", str(npz), "--out", str(out), "--fps", "5", "--dpi", "30",
               "--quiet"])
    assert rc == 0
    with Image.open(out) as im:
        assert im.n_frames == 5


def test_cables_follow_eq18_and_rings_sit_on_the_disks(rng):
    robot = ContinuumRobot.paper(3)
    q = rng.uniform(-2.0, 2.0, (2, 6))
    n = 300
    g = S.robot_geometry(robot, q, n=n, ring_points=24)
    lengths = robot.section_cable_lengths(q)  # (F, N, C)
    for i, sec in enumerate(robot.params.sections):
        P = (i + 1) * n + 1
        C = sec.n_cables
        cab = g.cables[i]
        assert cab.shape == (2, C * (P + 1) - 1, 3)
        for j in range(C):
            pts = cab[:, j * (P + 1): j * (P + 1) + P]
            # every cable point is α from the backbone point it follows
            np.testing.assert_allclose(np.linalg.norm(pts - g.backbone[:, :P], axis=-1),
                                       sec.cable_distance, rtol=1e-12)
            seg = np.linalg.norm(np.diff(pts[:, i * n:], axis=1), axis=-1).sum(-1)
            np.testing.assert_allclose(seg, lengths[:, i, j], rtol=2e-6)
    centres, frames = robot.disk_poses(q)
    ring = g.rings[0][:, : 25]  # the first disk of section 1
    r = ring - centres[:, :1]
    np.testing.assert_allclose(np.linalg.norm(r, axis=-1), 1.6 * 0.02, rtol=1e-12)
    np.testing.assert_allclose(np.einsum("fpk,fk->fp", r, frames[:, 0, :, 2]), 0, atol=1e-12)
    np.testing.assert_allclose(g.tips, robot.section_tips(q), atol=1e-12)


def test_plotly_layers_match_the_geometry():
    robot = ContinuumRobot.paper(2)
    q = np.deg2rad([[40, 0, 60, 45], [10, 20, 30, 40]])
    g = S.robot_geometry(robot, q, n=8, ring_points=8)
    L = S.plotly_layers(g, robot.tip(q))
    assert L.robot.shape == (2, 2 * 9 + 1, 3) and L.robot_c.shape == (19,)
    assert np.isnan(L.robot[:, 9]).all()
    np.testing.assert_allclose(L.markers[:, 0], robot.tip(q))
    traces = S.plotly_traces(robot, g, 1, desired=robot.tip(q))
    assert [t["name"] for t in traces][-4:] == ["backbone", "disks and cables",
                                               "travelled tip path", "tip / desired tip"]
    assert traces[-4]["x"][9] is None  # the gap between the sections
