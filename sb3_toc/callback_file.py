"""
The file :meth:`CuriosityCallback.save <sb3_toc.CuriosityCallback.save>` writes and
:meth:`~sb3_toc.CuriosityCallback.load` reads: one ``torch.save`` dict (the module's weights and normalisers, the
optimizer, the reward ledger, the update counters and, for two value heads, the intrinsic critic), written
atomically and read with ``weights_only=True``; a garbled or cut file is one error naming it.
"""

from __future__ import annotations

import contextlib
import os
from typing import Any

import torch as th

#: The version of the file's layout this code writes and reads.
CHECKPOINT_FORMAT_VERSION = 1


def write_checkpoint(checkpoint: dict[str, Any], path: str) -> None:
    """
    Write ``checkpoint`` (with its format version) into ``<path>.partial``, then rename it to ``path``: a failed write
    leaves what was at ``path``.

    :raises OSError: naming the file, if it cannot be written (a full disk, a missing folder)
    """
    partial = f"{path}.partial"
    try:
        th.save({"format_version": CHECKPOINT_FORMAT_VERSION, **checkpoint}, partial)
        os.replace(partial, path)
    except (OSError, RuntimeError) as error:  # torch reports a full disk as a RuntimeError of its zip writer
        with contextlib.suppress(OSError):
            os.remove(partial)
        reason = (str(error).strip().splitlines() or [type(error).__name__])[-1][:200]
        raise OSError(f"{path} could not be written ({reason}): free some disk space or save elsewhere") from error


def read_checkpoint(path: str, device: th.device) -> dict[str, Any]:
    """
    :param path: a file :func:`write_checkpoint` wrote
    :param device: where its tensors go
    :return: its dict
    :raises FileNotFoundError: if there is no such file
    :raises ValueError: if it is not a curiosity checkpoint (garbled, cut short) or is of another format version,
        naming the file
    """
    try:
        checkpoint = th.load(path, map_location=device, weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as error:  # a garbled or cut file: torch's zip reader, pickle, or a decode error
        reason = (str(error).strip().splitlines() or [""])[0][:200]
        raise ValueError(
            f"{path} is not a curiosity checkpoint ({type(error).__name__}: {reason}): give the file "
            f"CuriosityCallback.save wrote"
        ) from error
    if not isinstance(checkpoint, dict):
        raise ValueError(f"{path} holds a {type(checkpoint).__name__}, not a curiosity checkpoint")
    if checkpoint.get("format_version") != CHECKPOINT_FORMAT_VERSION:
        raise ValueError(
            f"{path} has curiosity checkpoint format {checkpoint.get('format_version')!r}, "
            f"this version reads {CHECKPOINT_FORMAT_VERSION}"
        )
    return checkpoint
