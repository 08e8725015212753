"""Splitting a frame range into chunks, and sharing a cluster's CPUs and GPUs among workers."""
from __future__ import annotations

import math
from dataclasses import dataclass


def split(frames: range, size: int) -> list[range]:
    """Consecutive chunks of ``size`` frames (the last may be shorter)."""
    if size < 1:
        raise ValueError("a chunk holds at least one frame")
    return [frames[i:i + size] for i in range(0, len(frames), size)]


HELD = 16  # exact mode: most frames a chunk, each holding its frame's inputs to the tone mapping


def default_chunk(count: int, workers: int, preroll: bool) -> int:
    """Chunk size when none is given: with a preroll, one chunk a worker (each chunk pays K
    warm-up frames); otherwise four a worker, so that a slow worker holds back little, and at
    most ``HELD`` frames (a worker holds up to two chunks' frames between the two phases)."""
    if preroll:
        return max(1, math.ceil(count / max(workers, 1)))
    return max(1, min(HELD, math.ceil(count / (max(workers, 1) * 4))))


@dataclass(frozen=True)
class Share:
    """What one worker asks Ray for."""

    workers: int
    num_cpus: float
    num_gpus: float

    @property
    def threads(self) -> int:
        """Rasteriser threads for a CPU worker (llvmpipe's LP_NUM_THREADS)."""
        return max(1, int(self.num_cpus))


def share(cpus: float, gpus: float, workers: int | None) -> Share:
    """One worker a GPU by default (a CPU worker a core where there is no GPU). With more workers
    than GPUs, each GPU takes ceil(workers / gpus) of them, so that all can be placed at once."""
    if gpus >= 1:
        n = workers or int(gpus)
        per_gpu = math.ceil(n / int(gpus))
        return Share(n, 1.0 if cpus >= n else _fraction(cpus / n), _fraction(1.0 / per_gpu))
    n = workers or max(1, int(cpus))
    return Share(n, float(int(cpus // n)) if cpus >= n else _fraction(cpus / n), 0.0)


def _fraction(x: float) -> float:
    return math.floor(x * 1e4) / 1e4
