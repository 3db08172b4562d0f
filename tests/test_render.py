"""Offscreen render: non-blank frames of a tiny model, both GL backends, a playable MP4."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from models.errors import InputError
from sim.render import FollowTarget, FrameClock, Overlay, RenderConfig
from sim.video_writer import VideoWriter, label

REPO = Path(__file__).resolve().parents[1]

XML = """
<mujoco>
  <asset><hfield name="hf" nrow="16" ncol="16" size="10 10 1 0.1"/></asset>
  <worldbody>
    <light pos="0 0 20" dir="0 0 -1" directional="true"/>
    <geom type="hfield" hfield="hf" pos="10 10 0" rgba=".5 .45 .35 1"/>
    <body name="robot" pos="10 10 0.6">
      <freejoint/><geom type="box" size=".3 .2 .1" rgba="1 .8 0 1"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def model_data():
    mujoco = pytest.importorskip("mujoco")
    m = mujoco.MjModel.from_xml_string(XML)
    m.hfield_data[:] = np.random.default_rng(0).random(16 * 16) * 0.3
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


def small() -> RenderConfig:
    return RenderConfig(width=160, height=128, fps=10.0)


def test_frame_is_two_views_and_not_blank(model_data):
    from sim.render import OffscreenRenderer

    m, d = model_data
    route = np.array([[5.0, 5.0, 0.5], [15.0, 5.0, 0.5], [15.0, 15.0, 0.5]])
    with OffscreenRenderer(m, area=(0, 0, 20, 20, 0, 1), config=small()) as ren:
        plain = ren.overview(d)
        marked = ren.overview(
            d, Overlay(markers=[((10, 10, 2.0), (1, 0, 0, 1))], lines=[(route, (0, 1, 1, 1))])
        )
        frame = ren.frame(d, follow=FollowTarget((10, 10, 0.6), 0.5, "robot"), caption="t = 0.0 s")
    assert plain.shape == (128, 160, 3) and plain.dtype == np.uint8
    assert frame.shape == (128, 320, 3)
    for img in (plain, frame[:, :160], frame[:, 160:]):
        assert img.std() > 5.0  # not a blank image
        assert (img.reshape(-1, 3).max(axis=0) > 40).all()
    # The overlay draws something that was not there: the red beacon shows as saturated red.
    red = lambda im: int(((im[..., 0] > 180) & (im[..., 1] < 60) & (im[..., 2] < 60)).sum())  # noqa: E731
    assert red(marked) > red(plain)
    assert (marked != plain).any(axis=-1).sum() > 30  # beacon + route capsules changed the picture
    # The follow camera looks at the robot: yellow box pixels fill part of the right view.
    right = frame[:, 160:].astype(int)
    yellow = ((right[..., 0] > 150) & (right[..., 1] > 110) & (right[..., 2] < 60)).sum()
    assert yellow > 50


def test_follow_camera_stays_above_ground(model_data):
    from sim.render import OffscreenRenderer

    m, d = model_data
    high = lambda x, y: 50.0  # noqa: E731 - a wall of ground behind the target
    with OffscreenRenderer(m, area=(0, 0, 20, 20, 0, 1), config=small(), ground=high) as ren:
        ren.follow(d, FollowTarget((10, 10, 0.6), 0.0))
        assert ren._follow.elevation <= -80.0
    with OffscreenRenderer(m, area=(0, 0, 20, 20, 0, 1), config=small(), ground=lambda x, y: 0.0) as ren:
        ren.follow(d, FollowTarget((10, 10, 0.6), 0.0))
        assert ren._follow.elevation == small().follow_elevation_deg


def test_frame_clock_is_fixed_in_sim_time():
    clock = FrameClock(10.0)
    ticks = [k * 0.02 for k in range(101)]  # 2 s of 50 Hz control ticks
    due = [t for t in ticks if clock.due(t)]
    assert len(due) == 21
    assert np.allclose(np.diff(due), 0.1)


def test_config_refuses_odd_sizes():
    with pytest.raises(InputError, match="width"):
        RenderConfig(width=650)
    with pytest.raises(InputError, match="fps"):
        RenderConfig(fps=0.0)


def test_label_changes_pixels():
    img = np.full((40, 120, 3), 128, np.uint8)
    assert (label(img, "hello") != img).any()
    assert label(img, "") is img


def test_mp4_plays_back(tmp_path):
    import imageio.v2 as imageio

    path = tmp_path / "v.mp4"
    with VideoWriter(path, fps=10.0) as vid:
        for k in range(12):
            f = np.zeros((128, 320, 3), np.uint8)
            f[:, : 20 * (k + 1)] = 200
            vid.append(f)
    reader = imageio.get_reader(path)
    meta = reader.get_meta_data()
    frames = [fr for fr in reader]
    reader.close()
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert meta["fps"] == pytest.approx(10.0)
    assert len(frames) == 12 and frames[0].shape == (128, 320, 3)
    assert frames[-1].mean() > frames[0].mean()


ONE_FRAME = textwrap.dedent(
    """
    import sys
    import numpy as np, mujoco
    from sim.render import OffscreenRenderer, RenderConfig
    m = mujoco.MjModel.from_xml_string(sys.argv[1])
    d = mujoco.MjData(m); mujoco.mj_forward(m, d)
    cfg = RenderConfig(width=64, height=48)
    with OffscreenRenderer(m, area=(0, 0, 20, 20, 0, 1), config=cfg) as r:
        img = r.overview(d)
    print("std", float(img.std()))
    """
)


def _backend_available(name: str) -> str | None:
    """None when the backend's library is present, else the reason it is not."""
    import ctypes.util

    lib = {"egl": "EGL", "osmesa": "OSMesa"}[name]
    if ctypes.util.find_library(lib) is None:
        pkg = "libegl1" if name == "egl" else "libosmesa6"
        return f"lib{lib} is not installed (apt-get install {pkg})"
    return None


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_backend_renders_one_frame(backend):
    reason = _backend_available(backend)
    if reason is not None:
        pytest.skip(f"MUJOCO_GL={backend}: {reason}")
    env = {**os.environ, "MUJOCO_GL": backend, "PYTHONPATH": str(REPO)}
    if backend == "osmesa":
        env["PYOPENGL_PLATFORM"] = "osmesa"
    out = subprocess.run(
        [sys.executable, "-c", ONE_FRAME, XML], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    std = float(out.stdout.split("std")[-1])
    assert std > 5.0


def _tiny_world():
    from models.scene import RobotPlacement, SceneOptions
    from models.terrain import procedural
    from sim.world import World

    terrain = procedural(12, 12, 1.0, rng=np.random.default_rng(3), relief_m=1.5)
    blocked = np.zeros((12, 12), bool)
    blocked[2:4, 8:10] = True
    look = SceneOptions(terrain_texture=True)
    return World.build(terrain, [RobotPlacement("ugv1", "ugv", 6.0, 6.0)], options=look, blocked=blocked)


def _stream_frames(world, path, in_process: bool) -> tuple[list, int]:
    from sim.video import VideoStream

    images: list = []
    route = np.array([[2.0, 2.0, 1.0], [6.0, 6.0, 1.0], [10.0, 3.0, 1.0]])
    overlay = Overlay(markers=[((6.0, 6.0, 2.0), (1, 0, 0, 1))], lines=[(route, (0, 1, 1, 1))])
    with VideoStream(
        world,
        path,
        small(),
        on_image=lambda *im: images.append(im),
        camera_every_s=0.25,
        in_process=in_process,
    ) as video:
        for k in range(31):  # 0.6 s of 50 Hz ticks: 7 frames at 10 fps
            t = k * 0.02
            if video.due(t):
                video.submit(
                    t,
                    world.data.qpos,
                    follow=FollowTarget((6.0, 6.0, 0.5), 0.3, "ugv1"),
                    overlay=overlay,
                    caption=f"t = {t:.2f}",
                )
    return images, video.frames


def test_video_process_is_frame_exact_with_in_process(tmp_path):
    import imageio.v2 as imageio

    world = _tiny_world()
    got = {
        mode: _stream_frames(world, tmp_path / f"{mode}.mp4", mode == "inline") for mode in ("inline", "proc")
    }
    for images, n in got.values():
        assert n == 7
        assert [(round(t, 2), v) for t, v, _ in images] == [
            (t, v) for t in (0.0, 0.3, 0.6) for v in ("overview", "follow")
        ]
        assert all(jpg[:2] == b"\xff\xd8" for _, _, jpg in images)
    frames = {}
    for mode in got:
        reader = imageio.get_reader(tmp_path / f"{mode}.mp4")
        frames[mode] = np.array([f for f in reader])
        reader.close()
    assert frames["inline"].shape == frames["proc"].shape == (7, 128, 320, 3)
    # the same state renders the same picture in either process (H.264 noise aside)
    assert np.abs(frames["inline"].astype(int) - frames["proc"]).mean() < 2.0


def test_cached_overview_matches_a_full_render():
    from dataclasses import replace

    from sim.render import OffscreenRenderer

    world = _tiny_world()
    import mujoco

    mujoco.mj_forward(world.model, world.data)
    overlay = Overlay(
        markers=[((6.0, 6.0, 1.5), (1, 0, 0, 1))],
        lines=[(np.array([[2, 2, 1.0], [10, 9, 1.0]]), (0, 1, 1, 1))],
    )
    area = (0, 0, 12, 12, 0, float(world.terrain.height.max()))
    views = []
    for cache in (True, False):
        with OffscreenRenderer(
            world.model, area=area, config=replace(small(), cache_static_overview=cache)
        ) as ren:
            ren.overview(world.data, overlay)
            views.append(ren.overview(world.data, overlay).astype(int))
    cached, full = views
    differ = (np.abs(cached - full).sum(axis=-1) > 40).mean()
    assert differ < 0.01  # edge pixels of the robot may differ; the picture is the same
    red = lambda im: ((im[..., 0] > 180) & (im[..., 1] < 60) & (im[..., 2] < 60)).sum()  # noqa: E731
    assert red(cached) >= 3 and abs(red(cached) - red(full)) <= max(1, 0.2 * red(full))


def test_simplify_polyline_keeps_corners_and_drops_straight_runs():
    from sim.render import simplify_polyline

    straight = np.column_stack([np.arange(20.0), np.zeros(20), np.zeros(20)])
    assert len(simplify_polyline(straight, 0.1)) == 2
    corner = np.concatenate(
        [straight, np.column_stack([np.full(10, 19.0), np.arange(1.0, 11.0), np.zeros(10)])]
    )
    out = simplify_polyline(corner, 0.1)
    assert len(out) == 3 and np.allclose(out[1], [19, 0, 0])
    bumpy = straight.copy()
    bumpy[10, 2] = 0.5
    assert len(simplify_polyline(bumpy, 0.1)) > 2 and len(simplify_polyline(bumpy, 0.6)) == 2


FORKED_VIDEO = textwrap.dedent(
    """
    import numpy as np, imageio.v2 as imageio, sys
    sys.path.insert(0, sys.argv[1])
    from tests.test_render import _stream_frames, _tiny_world
    from sim import video
    world = _tiny_world()
    images, n = _stream_frames(world, sys.argv[2], in_process=False)
    reader = imageio.get_reader(sys.argv[2]); frames = len([f for f in reader]); reader.close()
    print("method", video.START_METHOD, "frames", n, frames, "images", len(images))
    """
)


def test_video_worker_forked_from_a_process_without_gl(tmp_path):
    """The path `mps run` takes: no GL context in the physics process, so the renderer is forked."""
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(REPO)}
    out = subprocess.run(
        [sys.executable, "-c", FORKED_VIDEO, str(REPO), str(tmp_path / "v.mp4")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "frames 7 7 images 6" in out.stdout
    assert "method fork" in out.stdout or "method spawn" in out.stdout
