"""
Replay buffers whose pickle holds the filled slots only.

SB3's ``model.save_replay_buffer`` pickles the whole buffer, so a 1M-slot buffer of MiniTouch state observations
is a 185 MB file after 800 steps. A buffer with :class:`CompactPickleMixin` pickles the first rows of its per-slot
arrays (:attr:`~CompactPickleMixin.SLOT_ARRAYS`), those that hold transitions (:meth:`~CompactPickleMixin.filled_rows`),
at their own dtype, and when unpickled allocates the full capacity again (zeros, as ``__init__`` does) with these rows
copied back. ``model.save_replay_buffer`` / ``model.load_replay_buffer`` keep their meaning: the loaded buffer has the
saved ``pos``, ``full`` and ``size()``, samples what the saved one samples for the same ``np.random`` state and
takes further ``add``\\ s. A pickle of the whole arrays (what :class:`~sb3_toc.FrameOnceDictReplayBuffer` wrote
before) still loads.

.. code-block:: python

    from stable_baselines3 import SAC
    from sb3_toc.replay.compact import CompactReplayBuffer

    model = SAC("MlpPolicy", "Pendulum-v1", replay_buffer_class=CompactReplayBuffer)
    model.learn(1_000)
    model.save_replay_buffer("buffer.pkl")  # 1,000 transitions, not the 1M slots
    model.load_replay_buffer("buffer.pkl")
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer

try:
    import psutil
except ImportError:  # psutil is optional, as in SB3: without it the memory check is skipped
    psutil = None

#: The key of a compact pickle's state that holds the number of rows kept (absent from a pickle of the whole arrays).
FILLED_ROWS_KEY = "_filled_rows"


def warn_if_short_of_memory(nbytes: int) -> None:
    """
    Warn, as SB3's buffers do when they allocate, if the machine has less memory available than a buffer needs.

    :param nbytes: the bytes of the buffer's arrays
    """
    if psutil is None:
        return
    available = psutil.virtual_memory().available
    if nbytes > available:
        warnings.warn(
            "This system does not have apparently enough memory to store the complete "
            f"replay buffer {nbytes / 1e9:.2f}GB > {available / 1e9:.2f}GB",
            stacklevel=3,
        )


class CompactPickleMixin:
    """
    Pickle a replay buffer with the filled rows of its per-slot arrays only (put it before the SB3 buffer class).

    The pickled state is the buffer's ``__dict__`` where each array named in :attr:`SLOT_ARRAYS` (an array of shape
    ``(buffer_size, n_envs, ...)``, a dict of them, or ``None``) is cut to its first :meth:`filled_rows` rows, plus
    ``_filled_rows``, that number. Unpickling gives every such array its ``buffer_size`` rows again.
    """

    #: The attributes holding an array (or a dict of arrays) with a row per buffer position.
    SLOT_ARRAYS: ClassVar[tuple[str, ...]] = (
        "observations",
        "next_observations",
        "actions",
        "rewards",
        "dones",
        "timeouts",
    )

    buffer_size: int
    pos: int
    full: bool
    optimize_memory_usage: bool

    def filled_rows(self) -> int:
        """
        :return: how many leading rows hold stored data: every row once ``full``, else ``pos``, plus one with
            ``optimize_memory_usage`` (row ``pos`` holds the newest transition's next observation)
        """
        if self.full:
            return self.buffer_size
        return self.pos + 1 if self.optimize_memory_usage else self.pos

    def __getstate__(self) -> dict[str, Any]:
        """:return: the buffer's attributes, its per-slot arrays cut to their filled rows"""
        rows = self.filled_rows()
        state = self.__dict__.copy()
        for name in self.SLOT_ARRAYS:
            if name in state:
                state[name] = _map_arrays(state[name], lambda array: array[:rows])
        state[FILLED_ROWS_KEY] = rows
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """
        :param state: what :meth:`__getstate__` returned, or the ``__dict__`` of a buffer pickled whole
        :raises ValueError: if a per-slot array does not have the rows the state records
        """
        state = dict(state)
        rows = state.pop(FILLED_ROWS_KEY, None)
        self.__dict__.update(state)
        if rows is None:  # the whole arrays, as pickled before this format
            return

        def restore(array: np.ndarray) -> np.ndarray:
            if len(array) != rows or rows > self.buffer_size:
                raise ValueError(
                    f"a compact replay buffer pickle records {rows} filled rows of a buffer_size of "
                    f"{self.buffer_size}, but holds an array of {len(array)} rows: the file is damaged"
                )
            whole = np.zeros((self.buffer_size, *array.shape[1:]), dtype=array.dtype)
            whole[:rows] = array
            return whole

        nbytes = 0
        for name in self.SLOT_ARRAYS:
            if name in state:
                value = _map_arrays(state[name], restore)
                setattr(self, name, value)
                nbytes += sum(array.nbytes for array in _arrays(value))
        warn_if_short_of_memory(nbytes)


def _arrays(value: np.ndarray | dict[str, np.ndarray] | None) -> list[np.ndarray]:
    """:return: the arrays of a per-slot attribute: an array, a dict of them, or ``None`` (none)"""
    if value is None:
        return []
    return list(value.values()) if isinstance(value, dict) else [value]


def _map_arrays(
    value: np.ndarray | dict[str, np.ndarray] | None, function: Callable[[np.ndarray], np.ndarray]
) -> np.ndarray | dict[str, np.ndarray] | None:
    """:return: ``function`` applied to an array, to each array of a dict, or ``None`` for ``None``"""
    if value is None:
        return None
    if isinstance(value, dict):
        return {key: function(array) for key, array in value.items()}
    return function(value)


class CompactReplayBuffer(CompactPickleMixin, ReplayBuffer):
    """
    SB3's :class:`~stable_baselines3.common.buffers.ReplayBuffer`, pickled with its filled slots only
    (:class:`CompactPickleMixin`); ``optimize_memory_usage`` included.
    """
