"""Asynchronous read-back: copies into GPU buffers now, bytes on the CPU later.

A read is queued in the GPU's command stream (a pixel-pack copy of a texture, or the
8-bit encoder's pass writing a storage buffer) and returns at once; the texture may
then be reused or rewritten, since GL runs commands in order. Mapping the buffer
later (:meth:`PendingRead.result`) waits only for the work queued before the copy,
so the next frame renders while this one is copied. Buffers are reused by size.
"""
from __future__ import annotations

import time
from collections import OrderedDict
from typing import Callable, Generic, TypeVar

import moderngl
import numpy as np

T = TypeVar("T")


class BufferPool:
    """GPU buffers by size: taken for a read, given back once it is mapped. At most
    ``keep`` idle buffers stay allocated (the least recently used go first)."""

    def __init__(self, ctx: moderngl.Context, keep: int = 16):
        self.ctx = ctx
        self.keep = keep
        self._free: OrderedDict[int, list[moderngl.Buffer]] = OrderedDict()
        self.created = 0

    def take(self, nbytes: int) -> moderngl.Buffer:
        free = self._free.get(nbytes)
        if free:
            self._free.move_to_end(nbytes)
            return free.pop()
        self.created += 1
        return self.ctx.buffer(reserve=nbytes)

    def give(self, buffer: moderngl.Buffer) -> None:
        self._free.setdefault(buffer.size, []).append(buffer)
        self._free.move_to_end(buffer.size)
        while self.idle > self.keep:
            size, buffers = next(iter(self._free.items()))
            buffers.pop(0).release()
            if not buffers:
                del self._free[size]

    @property
    def idle(self) -> int:
        return sum(len(b) for b in self._free.values())

    def release(self) -> None:
        for buffers in self._free.values():
            for buffer in buffers:
                buffer.release()
        self._free.clear()


class PendingRead(Generic[T]):
    """A read-back in flight: ``result()`` maps the buffer (waiting for the GPU if it must),
    decodes the bytes and gives the buffer back to its pool."""

    __slots__ = ("buffer", "nbytes", "decode", "pool", "seconds")

    def __init__(self, buffer: moderngl.Buffer, nbytes: int, decode: Callable[[np.ndarray], T], pool: BufferPool):
        self.buffer = buffer
        self.nbytes = nbytes
        self.decode = decode
        self.pool = pool
        self.seconds = 0.0  # how long result() took: the wait for the GPU, the copy, the decoding

    def cancel(self) -> None:
        """Give the buffer back unread."""
        self.pool.give(self.buffer)

    def result(self) -> T:
        t0 = time.perf_counter()
        raw = np.empty(self.nbytes, np.uint8)  # writable, and not zero-filled first
        try:
            self.buffer.read_into(raw, size=self.nbytes)
        finally:
            self.pool.give(self.buffer)
        value = self.decode(raw)
        self.seconds = time.perf_counter() - t0
        return value
