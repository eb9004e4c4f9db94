"""Silence what PyBullet's C code prints (its build banner on stderr, ``argv[0]=`` on stdout at each connect)."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def quiet_output() -> Iterator[None]:
    """
    Send file descriptors 1 and 2 to ``os.devnull`` inside the block, C-level writes included (the C library's
    buffers are flushed before the descriptors are restored); exceptions still propagate and print as usual after
    the block. Where there are no descriptors to redirect (an embedded interpreter, a notebook's streams), the
    block runs unchanged.
    """
    try:
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        saved = [os.dup(1), os.dup(2)]
    except (AttributeError, OSError, ValueError):
        yield
        return
    libc = ctypes.CDLL(None)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            os.dup2(devnull.fileno(), 2)
        yield
    finally:
        libc.fflush(None)
        for descriptor, copy in zip((1, 2), saved):
            os.dup2(copy, descriptor)
            os.close(copy)
