"""What the run folders' checksums cost: SHA-256 of a replay-buffer-sized file against reading it and CRC-32.

    python benchmarks/checksum_cost.py [--megabytes 700] [--repeats 3]

Writes a file of random bytes the size of the ``cpu`` preset's full replay buffer (0.7 GB: 100k frames of
84 x 84) in the temp folder, then times, ``--repeats`` times each and interleaved: reading it, its SHA-256
(:func:`sb3_toc.lab.run_folder.file_sha256`, what every checkpoint write and every resume pays per file) and
CRC-32 (``zlib``, the cheaper check the issue asked to compare). Prints the median seconds and GiB/s, and the
SHA-256 time as a multiple of the read.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
import zlib
from pathlib import Path

import numpy as np

from sb3_toc.lab.run_folder import file_sha256

CHUNK = 1 << 22


def read(path: Path) -> None:
    with path.open("rb") as file:
        while file.read(CHUNK):
            pass


def crc32(path: Path) -> int:
    value = 0
    with path.open("rb") as file:
        for chunk in iter(lambda: file.read(CHUNK), b""):
            value = zlib.crc32(chunk, value)
    return value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--megabytes", type=int, default=700)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "buffer.bin"
        with path.open("wb") as file:
            for _ in range(args.megabytes // 100):
                file.write(rng.integers(0, 256, 100 * 2**20, dtype=np.uint8).tobytes())
            file.write(rng.integers(0, 256, (args.megabytes % 100) * 2**20, dtype=np.uint8).tobytes())
        size = path.stat().st_size
        times: dict[str, list[float]] = {"read": [], "SHA-256": [], "CRC-32": []}
        for _ in range(args.repeats):
            for name, function in (("read", read), ("SHA-256", file_sha256), ("CRC-32", crc32)):
                start = time.perf_counter()
                function(path)
                times[name].append(time.perf_counter() - start)
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}")
    print(f"file: {size / 2**30:.2f} GiB; median of {args.repeats} interleaved repeats (page cache warm)\n")
    print("| pass | seconds | GiB/s | / read |")
    print("| --- | ---: | ---: | ---: |")
    base = float(np.median(times["read"]))
    for name, values in times.items():
        seconds = float(np.median(values))
        print(f"| {name} | {seconds:.3f} | {size / 2**30 / seconds:.2f} | {seconds / base:.1f} |")


if __name__ == "__main__":
    main()
