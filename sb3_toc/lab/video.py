"""
Videos of a run's policy: :func:`record_video` renders episodes from the env's ``rgb_array`` camera with the
touch reading drawn beside each frame, and writes them with imageio (``pip install -e ".[video]"``): a ``.gif``
needs nothing more, an ``.mp4`` the ``imageio-ffmpeg`` plugin.

.. code-block:: text

    sb3-toc evaluate runs/Playing-v1__toc__0 --video playing.gif --video-episodes 2
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_toc.lab.run_folder import load_file
from sb3_toc.sac.algorithm import SharedEncoderSAC

#: The info key of the touch reading drawn beside the frames (MiniTouch's force/torque).
FORCE_KEY = "force_torque"
_PANEL_WIDTH = 96
_BAR_COLOURS = ((230, 80, 60), (80, 180, 80), (70, 120, 230))  # x, y, z of each finger


def touch_panel(values: Sequence[float] | None, height: int, scale: float) -> np.ndarray:
    """
    A picture of a touch reading: one vertical bar per component (positive up, negative down from the middle),
    coloured by axis, the left finger's three then the right finger's.

    :param values: the reading (``None``: an empty panel)
    :param height: the panel's height in pixels (the frame's)
    :param scale: the value drawn at full half-height (e.g. the force bound)
    :return: an ``(height, 96, 3)`` ``uint8`` image
    """
    panel = np.full((height, _PANEL_WIDTH, 3), 24, dtype=np.uint8)
    middle = height // 2
    panel[middle, :] = 128
    if values is None:
        return panel
    readings = np.clip(np.asarray(values, dtype=np.float64).reshape(-1) / scale, -1.0, 1.0)
    width = max(_PANEL_WIDTH // max(len(readings), 1) - 4, 2)
    for index, value in enumerate(readings):
        left = 2 + index * (width + 4)
        extent = round(abs(value) * (middle - 2))
        top, bottom = (middle - extent, middle) if value >= 0 else (middle, middle + extent)
        panel[top : bottom + 1, left : left + width] = _BAR_COLOURS[index % 3]
    return panel


def record_video(
    run_dir: str | Path,
    path: str | Path,
    make_env: Callable[..., gym.Env],
    episodes: int = 1,
    seed: int = 1_000_000,
    deterministic: bool = True,
    device: str = "auto",
    fps: int = 10,
    force_scale: float = 50.0,
) -> int:
    """
    Record episodes of a run's policy (final model, else latest checkpoint) to a video file.

    :param run_dir: the run folder
    :param path: the file to write (``.gif``, or ``.mp4`` with imageio-ffmpeg)
    :param make_env: builds the env, given ``render_mode="rgb_array"``
    :param episodes: episodes to record (one after the other)
    :param seed: seed of the first episode
    :param deterministic: the policy's mean action
    :param device: where the policy runs
    :param fps: frames per second
    :param force_scale: the touch value drawn at full bar height (N)
    :return: the number of frames written (the first frame of each episode plus one per step)
    :raises ValueError: for a bad argument, or an env that renders no ``rgb_array`` frame
    :raises ImportError: without imageio (``pip install -e ".[video]"``)
    """
    from sb3_toc.lab.evaluation import find_model

    if episodes < 1 or fps < 1 or not force_scale > 0:
        raise ValueError(f"need episodes >= 1, fps >= 1 and force_scale > 0, got {episodes}, {fps} and {force_scale}")
    try:
        import imageio.v2 as imageio
    except ImportError as error:
        raise ImportError('videos need imageio: pip install -e ".[video]" (or pip install imageio)') from error
    model = load_file(
        find_model(run_dir), lambda file: SharedEncoderSAC.load(file, device=device), "the run's model is damaged"
    )
    env = make_env(render_mode="rgb_array")
    frames: list[np.ndarray] = []
    try:
        for episode in range(episodes):
            observation, info = env.reset(seed=seed + episode)
            frames.append(_frame(env, info, force_scale))
            done = False
            while not done:
                action, _ = model.predict(observation, deterministic=deterministic)
                observation, _, terminated, truncated, info = env.step(action)
                frames.append(_frame(env, info, force_scale))
                done = terminated or truncated
    finally:
        env.close()
    imageio.mimsave(str(path), frames, **_writer_options(Path(path), fps))
    return len(frames)


def _frame(env: gym.Env, info: dict[str, Any], force_scale: float) -> np.ndarray:
    image = env.render()
    if not isinstance(image, np.ndarray) or image.ndim != 3:
        raise ValueError(f"the env rendered {type(image).__name__} for render_mode='rgb_array', not an image")
    image = np.asarray(image[..., :3], dtype=np.uint8)
    return np.concatenate([image, touch_panel(info.get(FORCE_KEY), image.shape[0], force_scale)], axis=1)


def _writer_options(path: Path, fps: int) -> dict[str, Any]:
    if path.suffix.lower() == ".gif":
        return {"duration": 1000 / fps, "loop": 0}
    return {"fps": fps}
