"""A one-line progress bar on stderr."""
from __future__ import annotations

import sys
import time


class Progress:
    """A one-line progress bar on stderr: frames written, and their rate."""

    def __init__(self, total: int):
        self.total = total
        self.start = time.perf_counter()

    def step(self, done: int) -> None:
        width = 30
        filled = int(width * done / self.total)
        rate = done / max(time.perf_counter() - self.start, 1e-9)
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} frames {rate:.1f} fps")
        sys.stderr.flush()

    def done(self) -> None:
        sys.stderr.write("\n")
