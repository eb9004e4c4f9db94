"""
Videos of a run's policy: :func:`record_video` renders episodes from the env's ``rgb_array`` camera with the
touch reading drawn beside each frame (where the env gives one), and writes them with imageio
(``pip install -e ".[video]"``): a ``.gif`` needs nothing more, an ``.mp4`` the ``imageio-ffmpeg`` plugin.

.. code-block:: text

    sb3-toc evaluate runs/Playing-v1__toc__0 --video playing.gif --video-episodes 2
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_toc.lab.evaluation import FIRST_EPISODE_SEED, find_model, load_model, run_algo

#: The info key of the touch reading drawn beside the frames (MiniTouch's force/torque).
FORCE_KEY = "force_torque"
_BAR_COLOURS = ((230, 80, 60), (80, 180, 80), (70, 120, 230))  # x, y, z of each finger
_BACKGROUND, _AXIS_GREY, _TEXT = (24, 24, 24), (128, 128, 128), (220, 220, 220)
#: The panel's layout in pixels: the scale's column, each bar and the gaps, the header and the labels' rows.
_SCALE_WIDTH, _BAR_WIDTH, _BAR_GAP, _FINGER_GAP, _HEADER, _FOOTER = 34, 12, 4, 10, 14, 26


def _bar_left(index: int) -> int:
    """:return: the left pixel column of component ``index``'s bar (the second finger's three after a gap)"""
    return _SCALE_WIDTH + index * (_BAR_WIDTH + _BAR_GAP) + (index // 3) * _FINGER_GAP


def panel_width(components: int = 6) -> int:
    """:return: the width of :func:`touch_panel`'s picture for a reading of ``components`` values"""
    return _bar_left(components - 1) + _BAR_WIDTH + 4


def touch_panel(values: Sequence[float] | None, height: int, scale: float, unit: str = "N") -> np.ndarray:
    """
    A picture of a touch reading: one vertical bar per component (positive up, negative down from the zero line),
    coloured by axis, the left finger's x, y, z then the right finger's, with the scale (``+scale``, ``0``,
    ``-scale`` in ``unit``) on the left and each bar's axis and finger below. A reading beyond the scale is drawn
    at full height with a white cap.

    :param values: the reading (``None``: an empty panel; 6 values are labelled as MiniTouch's two fingers' x, y, z,
        another count by index)
    :param height: the panel's height in pixels (the frame's; at least 64)
    :param scale: the value drawn at full half-height (e.g. the force bound)
    :param unit: the values' unit, in the header
    :return: an ``(height, panel_width(len(values)), 3)`` ``uint8`` image (6 components when ``values`` is ``None``)
    :raises ValueError: for a height under 64 or a scale that is not positive
    """
    from PIL import Image, ImageDraw  # imageio's dependency: videos have it

    if height < 64 or not scale > 0:
        raise ValueError(f"need height >= 64 and scale > 0, got {height} and {scale}")
    readings = None if values is None else np.asarray(values, dtype=np.float64).reshape(-1)
    count = 6 if readings is None else max(len(readings), 1)
    image = Image.new("RGB", (panel_width(count), height), _BACKGROUND)
    draw = ImageDraw.Draw(image)
    top, bottom = _HEADER + 4, height - _FOOTER
    middle = (top + bottom) // 2
    half = (bottom - top) // 2
    draw.text((2, 1), f"touch ({unit})", fill=_TEXT)
    for y, value in ((middle - half, scale), (middle, 0.0), (middle + half, -scale)):
        label = f"{value:+g}" if value else "0"
        draw.line([(_SCALE_WIDTH - 4, y), (image.width - 2, y)], fill=_AXIS_GREY if value == 0 else (60, 60, 60))
        draw.text((_SCALE_WIDTH - 6 - draw.textlength(label), y - 5), label, fill=_TEXT)
    for index in range(count):
        left = _bar_left(index)
        name = "xyz"[index % 3] if count == 6 else str(index)
        draw.text((left + (_BAR_WIDTH - draw.textlength(name)) / 2, bottom + 2), name, fill=_TEXT)
        if readings is not None and index < len(readings):
            value = float(readings[index]) / scale
            extent = round(min(abs(value), 1.0) * half)
            y0, y1 = (middle - extent, middle) if value >= 0 else (middle, middle + extent)
            draw.rectangle([(left, y0), (left + _BAR_WIDTH - 1, y1)], fill=_BAR_COLOURS[index % 3])
            if abs(value) > 1.0:  # beyond the scale: a cap at the end of the bar
                cap = y0 if value > 0 else y1
                draw.rectangle([(left, cap - 1), (left + _BAR_WIDTH - 1, cap + 1)], fill=(255, 255, 255))
    if count == 6:
        for finger, name in enumerate(("left", "right")):
            centre = (_bar_left(3 * finger) + _bar_left(3 * finger + 2) + _BAR_WIDTH) / 2
            draw.text((centre - draw.textlength(name) / 2, bottom + 13), name, fill=_TEXT)
    return np.asarray(image, dtype=np.uint8)


def record_video(
    run_dir: str | Path,
    path: str | Path,
    make_env: Callable[..., gym.Env],
    episodes: int = 1,
    seed: int = FIRST_EPISODE_SEED,
    deterministic: bool = True,
    device: str = "auto",
    fps: int = 10,
    force_scale: float = 50.0,
) -> tuple[int, bool]:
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
    :param force_scale: the touch value drawn at full bar height (N): the panel's scale
    :return: the number of frames written (the first frame of each episode plus one per step), and whether the
        touch panel is drawn beside them: it is when some step's ``info`` holds :data:`FORCE_KEY`; an env without a
        touch reading gets its camera's frames alone
    :raises ValueError: for a bad argument, or an env that renders no ``rgb_array`` frame
    :raises ImportError: without imageio (``pip install -e ".[video]"``)
    """
    if episodes < 1 or fps < 1 or not force_scale > 0:
        raise ValueError(f"need episodes >= 1, fps >= 1 and force_scale > 0, got {episodes}, {fps} and {force_scale}")
    try:
        import imageio.v2 as imageio
    except ImportError as error:
        raise ImportError('videos need imageio: pip install -e ".[video]" (or pip install imageio)') from error
    model = load_model(find_model(run_dir), device, run_algo(run_dir))
    env = make_env(render_mode="rgb_array")
    images: list[np.ndarray] = []
    readings: list[Any] = []
    try:
        for episode in range(episodes):
            observation, info = env.reset(seed=seed + episode)
            images.append(_camera(env))
            readings.append(info.get(FORCE_KEY))
            done = False
            while not done:
                action, _ = model.predict(observation, deterministic=deterministic)
                observation, _, terminated, truncated, info = env.step(action)
                images.append(_camera(env))
                readings.append(info.get(FORCE_KEY))
                done = terminated or truncated
    finally:
        env.close()
    touch = any(reading is not None for reading in readings)
    frames = images
    if touch:
        frames = [
            np.concatenate([image, touch_panel(reading, image.shape[0], force_scale)], axis=1)
            for image, reading in zip(images, readings)
        ]
    imageio.mimsave(str(path), frames, **_writer_options(Path(path), fps))
    return len(frames), touch


def _camera(env: gym.Env) -> np.ndarray:
    image = env.render()
    if not isinstance(image, np.ndarray) or image.ndim != 3:
        raise ValueError(f"the env rendered {type(image).__name__} for render_mode='rgb_array', not an image")
    return np.asarray(image[..., :3], dtype=np.uint8)


def _writer_options(path: Path, fps: int) -> dict[str, Any]:
    if path.suffix.lower() == ".gif":
        return {"duration": 1000 / fps, "loop": 0}
    return {"fps": fps}
