"""Timing one node's GPU work: timer queries on real GPUs, wall clock after glFinish on
software rasterisers (whose queries read ~0)."""
from __future__ import annotations

import contextlib
import time
from typing import Iterator


class Timing:
    ms: float = 0.0      # GPU time (software rasterisers: wall clock to glFinish)
    cpu_ms: float = 0.0  # wall clock of the issuing code alone, before any wait for the GPU


@contextlib.contextmanager
def gpu_timer(gpu) -> Iterator[Timing]:
    """``with gpu_timer(gpu) as t: ...`` then ``t.ms`` (GPU) and ``t.cpu_ms`` (issuing)."""
    timing = Timing()
    if gpu.timer_kind == "gpu-query":
        query = gpu.ctx.query(time=True)
        with query:
            t0 = time.perf_counter()
            yield timing
            timing.cpu_ms = (time.perf_counter() - t0) * 1e3
        timing.ms = query.elapsed / 1e6
        return
    gpu.finish()
    t0 = time.perf_counter()
    yield timing
    timing.cpu_ms = (time.perf_counter() - t0) * 1e3
    gpu.finish()
    timing.ms = (time.perf_counter() - t0) * 1e3
