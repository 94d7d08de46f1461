"""Tests of the pygame renderer (formation_env.render) and the GIF writer
(formation_env.gif), headless with the SDL dummy driver."""

from __future__ import annotations

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pathlib
import subprocess
import sys

import numpy as np
import pytest

from formation_env import render
from formation_env.gif import record_episode, save_gif
from formation_env.render import Frame, Palette, Renderer

PAL = Palette()
RENDER_PY = pathlib.Path(render.__file__)


def _count(frame: np.ndarray, colour: tuple[int, int, int]) -> int:
    return int(np.all(frame == np.array(colour, dtype=np.uint8), axis=-1).sum())


def _centroid(frame: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    rows, cols = np.nonzero(np.all(frame == np.array(colour, dtype=np.uint8), axis=-1))
    return np.array([cols.mean(), rows.mean()])


def _scene(offset: tuple[float, float] = (0.0, 0.0)) -> dict[str, np.ndarray]:
    ox, oy = offset
    poses = np.array([[ox, oy, 0.3], [ox - 1.0, oy + 1.0, 0.3], [ox - 1.0, oy - 1.0, -0.2]])
    return {
        "poses": poses,
        "leader_mask": np.array([True, False, False]),
        "circles": np.array([[ox + 2.0, oy + 2.0, 0.5]]),
        "segments": np.array([[ox + 3.0, oy - 3.0, ox + 3.0, oy + 3.0]]),
    }


def _sonar(poses: np.ndarray, reach: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    angles = poses[:, 2:3] + np.linspace(-np.pi, np.pi, 16, endpoint=False)
    origins = np.repeat(poses[:, None, :2], 16, axis=1)
    hits = origins + reach * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    mask = np.zeros((poses.shape[0], 16), dtype=bool)
    mask[:, ::2] = True
    return origins, hits, mask


def test_frame_shape_dtype_and_content() -> None:
    scene = _scene()
    origins, hits, mask = _sonar(scene["poses"])
    with Renderer((-5.0, 5.0, -4.0, 4.0), size=320) as renderer:
        frame = renderer.draw(
            Frame(
                **scene,
                sonar_origins=origins,
                sonar_hits=hits,
                hit_mask=mask,
                slots=scene["poses"][1:, :2] + 0.2,
                trails=[np.array([[0.0, 0.0], [-1.0, -0.5]])] * 3,
                goal=np.array([4.0, 0.0]),
                text="t = 0.0 s",
            )
        )
    assert frame is not None
    assert frame.dtype == np.uint8
    assert frame.shape == (256, 320, 3)  # aspect of the 10 m x 8 m map
    assert frame.std() > 5.0  # neither black nor uniform
    assert _count(frame, PAL.leader) > 30
    assert _count(frame, PAL.follower) > 60
    assert _count(frame, PAL.obstacle) > 30
    assert _count(frame, PAL.sonar_hit) > 0
    # The wall x = 3 m, y in [-3, 3] m is drawn where the view maps it.
    col, row = renderer.world_to_pixel([3.0, 0.0]).round().astype(int)
    assert _count(frame[:, col - 2 : col + 3], PAL.wall) > 50
    assert np.all(frame[row, col] == PAL.wall)


def test_y_axis_points_up() -> None:
    renderer = Renderer((0.0, 10.0, 0.0, 10.0), size=200)
    frame = renderer.draw(
        Frame(
            poses=[[1.0, 9.0, 0.0], [9.0, 1.0, 0.0]],
            leader_mask=[True, False],
            circles=None,
            segments=None,
        )
    )
    assert frame is not None
    leader_col, leader_row = _centroid(frame, PAL.leader)
    follower_col, follower_row = _centroid(frame, PAL.follower)
    assert leader_col < 50 and leader_row < 50  # world top-left -> screen top-left
    assert follower_col > 150 and follower_row > 150
    renderer.close()


def test_unbounded_view_follows_robots_far_from_origin() -> None:
    renderer = Renderer(None, size=256, smoothing=0.3)
    scene = _scene(offset=(1000.0, -500.0))
    frame = renderer.draw(Frame(**scene))
    assert frame is not None and frame.shape == (256, 256, 3)
    assert _count(frame, PAL.leader) > 20
    assert _count(frame, PAL.follower) > 40
    # Drive the robots 8 m east: they stay visible while the smoothed view catches up.
    for k in range(1, 31):
        moved = _scene(offset=(1000.0 + min(k, 8) * 1.0, -500.0))
        frame = renderer.draw(Frame(**moved))
        assert frame is not None
        assert _count(frame, PAL.leader) > 10
        assert _count(frame, PAL.follower) > 20
    centre = _centroid(frame, PAL.follower)
    np.testing.assert_allclose(centre, (128.0, 128.0), atol=25.0)
    # A teleport (env reset) snaps the view instead of sweeping across the map.
    frame = renderer.draw(Frame(**_scene(offset=(-3000.0, 4000.0))))
    assert frame is not None
    assert _count(frame, PAL.leader) > 10
    renderer.close()


def test_unbounded_without_follow_keeps_first_view() -> None:
    renderer = Renderer(None, size=128, follow=False)
    renderer.draw(Frame(**_scene()))
    before = renderer.world_to_pixel([0.0, 0.0])
    renderer.draw(Frame(**_scene(offset=(0.5, 0.0))))
    np.testing.assert_allclose(renderer.world_to_pixel([0.0, 0.0]), before)
    renderer.reset_view()
    renderer.draw(Frame(**_scene(offset=(50.0, 0.0))))
    np.testing.assert_allclose(renderer.world_to_pixel([50.0, 0.0]), (64.0, 64.0), atol=20.0)


def test_human_mode_headless_and_close_idempotent() -> None:
    renderer = Renderer((-3.0, 3.0, -3.0, 3.0), mode="human", size=96, fps=1000)
    assert renderer.draw(Frame(**_scene())) is None
    renderer.close()
    renderer.close()
    assert renderer.draw(Frame(**_scene())) is None  # a closed renderer reopens on demand
    renderer.close()


def test_close_without_draw_is_idempotent(monkeypatch: pytest.MonkeyPatch) -> None:
    renderer = Renderer((-3.0, 3.0, -3.0, 3.0), size=64)
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "pygame", None)  # nothing was opened: close needs no pygame
        renderer.close()
        renderer.close()
    frame = renderer.draw(Frame(**_scene()))  # and the renderer still works, as a fresh one
    with Renderer((-3.0, 3.0, -3.0, 3.0), size=64) as fresh:
        expected = fresh.draw(Frame(**_scene()))
    renderer.close()
    assert frame is not None and frame.shape == (64, 64, 3)
    assert _count(frame, PAL.leader) > 0
    np.testing.assert_array_equal(frame, expected)


def test_save_gif_roundtrip(tmp_path: pathlib.Path) -> None:
    import imageio.v3 as iio

    renderer = Renderer((-4.0, 4.0, -4.0, 4.0), size=96)
    frames = []
    for k in range(5):
        frame = renderer.draw(
            Frame(
                poses=[[-2.0 + k, 0.0, 0.0], [-3.0 + k, 1.0, 0.0]],
                leader_mask=[True, False],
                circles=None,
                segments=[[-4.0, -3.0, 4.0, -3.0]],
            )
        )
        assert frame is not None
        frames.append(frame)
    renderer.close()
    path = save_gif(frames, tmp_path / "episode.gif", fps=10)
    assert path == tmp_path / "episode.gif" and path.stat().st_size > 0
    video = iio.imread(path, index=None)
    assert video.shape[0] == 5
    assert video.shape[1:3] == (96, 96)
    save_gif(np.stack(frames), tmp_path / "stacked.gif")
    assert iio.imread(tmp_path / "stacked.gif", index=None).shape[0] == 5


def test_save_gif_rejects_bad_frames(tmp_path: pathlib.Path) -> None:
    with pytest.raises(ValueError, match="at least one"):
        save_gif([], tmp_path / "empty.gif")
    with pytest.raises(ValueError, match=r"frames\[1\] has shape"):
        save_gif([np.zeros((8, 8, 3), np.uint8), np.zeros((8, 9, 3), np.uint8)], tmp_path / "x.gif")
    with pytest.raises(ValueError, match="fps must be > 0"):
        save_gif([np.zeros((8, 8, 3), np.uint8)], tmp_path / "x.gif", fps=0)


def test_bad_inputs_name_the_parameter() -> None:
    with pytest.raises(ValueError, match="mode must be one of"):
        Renderer(None, mode="ansi")
    with pytest.raises(ValueError, match="bounds must be"):
        Renderer((1.0, 0.0, 0.0, 1.0))
    renderer = Renderer((-1.0, 1.0, -1.0, 1.0), size=64)
    with pytest.raises(TypeError, match="frame must be a Frame, got dict"):
        renderer.draw({"poses": [[0.0, 0.0, 0.0]], "leader_mask": [True]})
    with pytest.raises(ValueError, match=r"poses must have shape \(M, 3\)"):
        renderer.draw(Frame(poses=[[0.0, 0.0]], leader_mask=[True], circles=None, segments=None))
    with pytest.raises(ValueError, match="leader_mask must have shape"):
        renderer.draw(
            Frame(poses=[[0.0, 0.0, 0.0]], leader_mask=[True, False], circles=None, segments=None)
        )
    with pytest.raises(ValueError, match="sonar_hits must have the shape"):
        renderer.draw(
            Frame(
                poses=[[0.0, 0.0, 0.0]],
                leader_mask=[True],
                circles=None,
                segments=None,
                sonar_origins=np.zeros((1, 16, 2)),
                sonar_hits=np.zeros((1, 8, 2)),
            )
        )


def test_missing_pygame_names_install_command(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pygame", None)  # makes `import pygame` fail
    renderer = Renderer((-1.0, 1.0, -1.0, 1.0), size=64)
    with pytest.raises(ImportError, match="pip install"):
        renderer.draw(
            Frame(poses=[[0.0, 0.0, 0.0]], leader_mask=[True], circles=None, segments=None)
        )


def test_import_does_not_load_pygame() -> None:
    probe = (
        "import importlib.util, sys\n"
        f"spec = importlib.util.spec_from_file_location('render_probe', {str(RENDER_PY)!r})\n"
        "module = importlib.util.module_from_spec(spec)\n"
        "sys.modules['render_probe'] = module\n"
        "spec.loader.exec_module(module)\n"
        "assert 'pygame' not in sys.modules, 'pygame imported at module load'\n"
    )
    subprocess.run([sys.executable, "-c", probe], check=True, timeout=60)


def test_record_episode_writes_a_gif_of_the_env(tmp_path):
    import imageio.v3 as iio

    import formation_env

    env = formation_env.parallel_env(
        scenario="office", formation="wedge", n_followers=2, max_cycles=12, render_mode="rgb_array"
    )
    path = record_episode(env, None, tmp_path / "ep.gif", seed=0, every=3)
    frames = iio.imread(path, index=None)
    assert frames.shape[0] >= 3 and frames.shape[-1] in (3, 4)
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        record_episode(formation_env.parallel_env(), None, tmp_path / "x.gif")
