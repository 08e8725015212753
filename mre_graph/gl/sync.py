"""GL fences waited on without Python's GIL.

moderngl holds the GIL inside its calls, so a read-back that waits for the GPU in
``Buffer.read()`` would also stop the writer threads (PNG and EXR encoders release the
GIL while they compress, but need it between chunks). A fence placed after a frame's
copies and waited on through ctypes, which releases the GIL during the call, moves that
wait out of the GIL: the later ``read()`` finds the copies done and only maps them.

The entry points come from the current EGL (or GLX) context's loader; without one,
:func:`fences` returns None and reads simply wait inside ``read()``.
"""
from __future__ import annotations

import ctypes
from functools import lru_cache

from .entry import function, loader

SYNC_GPU_COMMANDS_COMPLETE = 0x9117
SYNC_FLUSH_COMMANDS_BIT = 0x00000001
WAIT_FAILED = 0x911D
TIMEOUT_NS = 60 * 10 ** 9  # one minute: a GPU that takes longer has hung


class Fences:
    """glFenceSync / glClientWaitSync / glDeleteSync of the current context."""

    def __init__(self):
        self._fence = function("glFenceSync", ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint)
        self._wait = function("glClientWaitSync", ctypes.c_uint, ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint64)
        self._delete = function("glDeleteSync", None, ctypes.c_void_p)

    def fence(self) -> int | None:
        """A fence after every command queued so far (None if the driver refused one)."""
        return self._fence(SYNC_GPU_COMMANDS_COMPLETE, 0) or None

    def wait(self, fence: int | None) -> None:
        """Wait (without the GIL) until the GPU passed the fence, then delete it."""
        if fence is None:
            return
        try:
            self._wait(fence, SYNC_FLUSH_COMMANDS_BIT, TIMEOUT_NS)
        finally:
            self._delete(fence)

    def delete(self, fence: int | None) -> None:
        if fence is not None:
            self._delete(fence)


@lru_cache(maxsize=None)
def _fences_for(_context_id: int) -> Fences | None:
    if loader() is None:
        return None
    try:
        return Fences()
    except OSError:
        return None


def fences(ctx) -> Fences | None:
    """The fence functions for a moderngl context (current on this thread), or None."""
    return _fences_for(id(ctx))
