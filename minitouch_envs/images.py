"""Write what the agent sees to disk: a dependency-free PNG writer and a frame grid."""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """
    Save a ``uint8`` image as PNG.

    :param path: output file; parent folders are created.
    :param image: ``(H, W)`` grayscale, ``(1, H, W)`` channel-first grayscale or ``(H, W, 3)`` RGB.
    :return: the path written.
    """
    array = np.asarray(image)
    if array.ndim == 3 and array.shape[0] == 1:
        array = array[0]
    if array.dtype != np.uint8 or not (array.ndim == 2 or (array.ndim == 3 and array.shape[2] == 3)):
        raise ValueError(f"expected a uint8 (H, W), (1, H, W) or (H, W, 3) image, got {array.dtype} {array.shape}")
    height, width = array.shape[:2]
    colour_type = 0 if array.ndim == 2 else 2
    rows = array.reshape(height, -1)
    raw = b"".join(b"\x00" + row.tobytes() for row in rows)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", width, height, 8, colour_type, 0, 0, 0)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    body = chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + body)
    return path


def frame_grid(frames: Sequence[np.ndarray], columns: int = 8, scale: int = 2) -> np.ndarray:
    """
    Tile grayscale frames into one image.

    :param frames: ``(1, H, W)`` or ``(H, W)`` ``uint8`` frames of one size.
    :param columns: frames per row.
    :param scale: integer upscaling of each frame (nearest neighbour).
    :return: ``(rows * H * scale, columns * W * scale)`` ``uint8`` image; empty cells are black.
    """
    if len(frames) == 0:
        raise ValueError("frame_grid needs at least one frame")
    tiles = [np.asarray(f).reshape(np.asarray(f).shape[-2:]) for f in frames]
    height, width = tiles[0].shape
    rows = -(-len(tiles) // columns)
    grid = np.zeros((rows * height, columns * width), dtype=np.uint8)
    for index, tile in enumerate(tiles):
        row, column = divmod(index, columns)
        grid[row * height : (row + 1) * height, column * width : (column + 1) * width] = tile
    return np.kron(grid, np.ones((scale, scale), dtype=np.uint8))
