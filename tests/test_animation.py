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


@pytest.mark.parametrize("n_sections", [1, 2, 3])
def test_drawn_cables_are_the_through_routed_cables(rng, n_sections):
    """Each drawn cable of section i runs from the base to section i's tip through the
    holes: at α_k from the backbone in every section k it spans, and its polyline length
    is the cable length of ``robot.cable_lengths`` (through routing)."""
    robot = ContinuumRobot.paper(n_sections)
    q = rng.uniform(-2.0, 2.0, (3, 2 * n_sections))
    q[:, 0::2] = np.abs(q[:, 0::2])
    n = 400
    g = S.robot_geometry(robot, q, n=n, ring_points=8)
    lengths = robot.cable_lengths(q)  # (F, C), through routing
    c = 0
    for i, sec in enumerate(robot.params.sections):
        P = (i + 1) * n + 1
        for j in range(sec.n_cables):
            pts = g.cables[i][:, j * (P + 1): j * (P + 1) + P]
            d = np.linalg.norm(pts - g.backbone[:, :P], axis=-1)
            alpha = np.repeat([s.cable_distance for s in robot.params.sections[: i + 1]], n)
            np.testing.assert_allclose(d[:, 1:], np.broadcast_to(alpha, d[:, 1:].shape),
                                       rtol=1e-12)
            seg = np.linalg.norm(np.diff(pts, axis=1), axis=-1).sum(-1)
            np.testing.assert_allclose(seg, lengths[:, c], rtol=1e-5)
            c += 1
    assert c == lengths.shape[1]


def test_tension_layer_colours_each_cable_by_its_tension():
    robot = ContinuumRobot.paper(2)
    q = np.deg2rad([[40, 0, 60, 45], [10, 20, 30, 40]])
    g = S.robot_geometry(robot, q, n=6, ring_points=8)
    f = np.array([[1.0, 2, 3, 4, 5, 6], [7.0, 8, 9, 10, 11, 12]])
    L = S.plotly_layers(g, robot.tip(q), f)
    assert L.cables.shape[:2] == L.cables_c.shape
    assert L.tension_range == (1.0, 12.0)
    # the joined cables: section 1 (3 cables of 7 points), a gap, section 2 (3 of 13)
    assert L.cables_c.shape == (2, (3 * 8 - 1) + 1 + (3 * 14 - 1))
    np.testing.assert_array_equal(L.cables_c[:, 0], f[:, 0])
    np.testing.assert_array_equal(L.cables_c[:, 8], f[:, 1])
    np.testing.assert_array_equal(L.cables_c[:, 24], f[:, 3])
    np.testing.assert_array_equal(L.cables_c[:, -1], f[:, 5])
    # rings only in the thin layer; the cable trace follows the four moving ones
    assert L.thin.shape[1] < S.plotly_layers(g).thin.shape[1]
    tr = S.moving_traces(L, 1)
    assert len(tr) == S.CABLES + 1 and tr[S.CABLES]["name"] == "cables (tension)"
    line = tr[S.CABLES]["line"]
    assert (line["cmin"], line["cmax"]) == (1.0, 12.0)
    assert min(line["color"]) >= 1.0 and max(line["color"]) <= 12.0
    with pytest.raises(ValueError, match="cables"):
        S.cable_tension_values(g, f[:, :5])
    assert S.tension_range(np.full((3, 2), 5.0)) == (4.5, 5.5)


def test_animation_draws_cables_coloured_by_tension(tmp_path):
    from dataclasses import replace

    from PIL import Image

    from hrcr.actuation import Actuation
    from hrcr.viz.animation import AnimationFigure

    sc = load_scenario("step").with_duration(0.5)
    sc = replace(sc, actuation=Actuation("tension", f_min=1.0))
    res = run_scenario(sc, ["pid"])["pid"]
    robot = ContinuumRobot.paper(2)
    assert res.tensions is not None
    times = np.array([0.1, 0.5])
    anim = AnimationFigure(robot, res, times, size=(6, 3.2), dpi=30, cables=True)
    assert len(anim._cables) == robot.n_cables
    anim.update(0)
    c0 = [line.get_color() for line, _, _ in anim._cables]
    anim.update(1)
    c1 = [line.get_color() for line, _, _ in anim._cables]
    assert c0 != c1  # the colours follow the tensions
    line, pts, _f = anim._cables[0]
    np.testing.assert_allclose(np.asarray(line.get_data_3d()).T, pts[1])
    assert not anim._lines[2].get_visible()  # the plain cable lines are hidden
    out = render_animation(robot, res, tmp_path / "t.gif", fps=4, dpi=30, size=(6, 3.2),
                           progress=False, cables=True)
    with Image.open(out) as im:
        assert im.n_frames == 2
    # a torque-mode run: the cables in their sections' colours
    torque = run_scenario(load_scenario("step").with_duration(0.2), ["pid"])["pid"]
    anim = AnimationFigure(robot, torque, times[:1], size=(6, 3.2), dpi=30, cables=True)
    anim.update(0)
    assert anim._cables[0][0].get_color() == S.section_color(0)


def test_cli_animate_with_cables(step_run, tmp_path):
    from hrcr.cli import main

    _, res = step_run
    npz = res.save(tmp_path / "r.npz")
    out = tmp_path / "c.gif"
    assert main(["animate", "--result", str(npz), "--out", str(out), "--fps", "2", "--dpi",
                 "30", "--quiet", "--cables"]) == 0
    assert out.exists()
