"""GIF recording: frames to an animated GIF, and one rendered episode to a GIF.

>>> import numpy as np, tempfile, pathlib
>>> frames = np.zeros((3, 8, 8, 3), np.uint8)
>>> frames[1, :, :, 0] = 255  # a red frame between two black ones
>>> path = save_gif(frames, pathlib.Path(tempfile.mkdtemp()) / "blink.gif", fps=5)
>>> path.suffix
'.gif'
"""

from __future__ import annotations

import os
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["record_episode", "save_gif"]

_IMAGEIO_INSTALL = 'pip install "imageio>=2.31" pillow'


def save_gif(
    frames: Sequence[NDArray[np.uint8]] | NDArray[np.uint8],
    path: str | os.PathLike[str],
    fps: int = 10,
) -> pathlib.Path:
    """Write frames to an animated GIF that loops forever.

    GIF stores frame delays in 1/100 s, so ``fps`` is rounded to that resolution. The
    Pillow writer merges consecutive identical frames into one longer frame, so a
    static scene can read back with fewer frames than were written.

    Args:
        frames: RGB frames, a list of (H, W, 3) uint8 arrays or one (T, H, W, 3) array.
        path: Output file; a ``.gif`` suffix is expected but not enforced.
        fps: Playback rate [1/s].

    Returns:
        The path written.

    Raises:
        ValueError: No frames, frames of different or wrong shapes, or fps <= 0.
        ImportError: imageio (with Pillow) is not installed.
    """
    if not fps > 0:
        raise ValueError(f"fps must be > 0 [1/s], got {fps!r}")
    stack = [np.asarray(f) for f in frames]
    if not stack:
        raise ValueError("frames must hold at least one (H, W, 3) frame, got none")
    first = stack[0].shape
    if len(first) != 3 or first[2] != 3:
        raise ValueError(f"frames must be (H, W, 3) RGB arrays, got shape {first}")
    for i, f in enumerate(stack):
        if f.shape != first:
            raise ValueError(f"frames[{i}] has shape {f.shape}, expected {first} like frames[0]")
    video = np.stack(stack).astype(np.uint8, copy=False)
    out = pathlib.Path(path)
    duration_ms = 1000.0 / fps
    try:
        import imageio.v3 as iio
    except ImportError:
        try:
            import imageio
        except ImportError as exc:
            raise ImportError(
                f"save_gif needs imageio; install it with: {_IMAGEIO_INSTALL}"
            ) from exc
        imageio.mimsave(out, list(video), format="GIF", duration=duration_ms / 1000.0, loop=0)
        return out
    iio.imwrite(out, video, extension=".gif", duration=duration_ms, loop=0)
    return out


def record_episode(
    env: Any,
    policy: Any = None,
    path: str | os.PathLike[str] = "episode.gif",
    *,
    seed: int | None = None,
    max_steps: int | None = None,
    every: int = 1,
    fps: int = 10,
) -> pathlib.Path:
    """Run one episode of a ParallelEnv made with ``render_mode="rgb_array"``; save a GIF.

    Args:
        env: A :class:`formation_env.FormationEnv` (or any PettingZoo ParallelEnv
            rendering RGB frames).
        policy: ``obs dict -> action dict`` (e.g. an expert policy; its ``reset()`` is
            called after the env's), or None for random actions.
        path: Output GIF.
        seed: Reset seed.
        max_steps: Stop after this many steps (default: the episode's end).
        every: Keep every k-th frame.
        fps: Playback rate [1/s].

    Returns:
        The path written.

    Raises:
        ValueError: ``env.render_mode`` is not ``"rgb_array"`` or ``every`` < 1.
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError(
            f"record_episode needs an env made with render_mode='rgb_array', "
            f"got {getattr(env, 'render_mode', None)!r}"
        )
    if not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be an int >= 1, got {every!r}")
    obs, _ = env.reset(seed=seed)
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset()
    frames = [env.render()]
    step = 0
    while env.agents and (max_steps is None or step < max_steps):
        if policy is None:
            actions = {a: env.action_space(a).sample() for a in env.agents}
        else:
            actions = policy(obs)
        obs, *_ = env.step(actions)
        step += 1
        if step % every == 0 or not env.agents:
            frames.append(env.render())
    return save_gif(frames, path, fps=fps)
