"""
The run's TensorBoard logger: SB3's, made to drop the events of the steps a resumed run trains again, so that a
run's curves stay one timeline.
"""

from __future__ import annotations

import sys

from stable_baselines3.common.logger import HumanOutputFormat, KVWriter, Logger, TensorBoardOutputFormat
from torch.utils.tensorboard import SummaryWriter


class PurgingTensorBoard(TensorBoardOutputFormat):
    """
    SB3's TensorBoard output, with a writer that tells TensorBoard to drop the events logged earlier at
    ``purge_step`` and later (those of steps a resumed run trains again). Made without SB3's own writer,
    which would only be closed again (leaving an empty event file).
    """

    def __init__(self, folder: str, purge_step: int) -> None:
        self.writer = SummaryWriter(log_dir=folder, purge_step=purge_step)
        self._is_closed = False


def tensorboard_logger(folder: str, purge_step: int, verbose: int) -> Logger:
    """:return: a logger writing to TensorBoard (and stdout with ``verbose``), purging from ``purge_step`` on"""
    formats: list[KVWriter] = [PurgingTensorBoard(folder, purge_step)]
    if verbose:
        formats.append(HumanOutputFormat(sys.stdout))
    return Logger(folder, formats)
