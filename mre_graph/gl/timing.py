"""Timing one node's GPU work: timer queries on real GPUs, wall clock after glFinish on
software rasterisers (whose queries read ~0)."""
from __future__ import annotations

import contextlib
import time
from typing import Iterator


class Timing:
    ms: float = 0.0


@contextlib.contextmanager
def gpu_timer(gpu) -> Iterator[Timing]:
    """``with gpu_timer(gpu) as t: ...`` then ``t.ms``."""
    timing = Timing()
    if gpu.timer_kind == "gpu-query":
        query = gpu.ctx.query(time=True)
        with query:
            yield timing
        timing.ms = query.elapsed / 1e6
        return
    gpu.finish()
    t0 = time.perf_counter()
    yield timing
    gpu.finish()
    timing.ms = (time.perf_counter() - t0) * 1e3
