"""Ctrl-C and SIGTERM, held back while the main thread holds a writer's lock.

The command line turns both signals into exceptions raised in the main thread (what is
finished is kept). Such an exception can land anywhere, also between a lock's acquire and the
``with`` block that gives it back: the lock then stays held and the writer threads, which need
it to finish, wait forever. The writers' locks are :class:`ShieldedCondition`: while the main
thread holds one, :func:`interrupt` keeps the exception back and raises it as the lock is
given back.
"""
from __future__ import annotations

import threading

_depth = 0  # shielded sections the main thread is in
_pending: BaseException | None = None  # what came meanwhile (the first)


def interrupt(exc: BaseException) -> None:
    """Raise ``exc`` (from a signal handler) now, or where the main thread's shielded section ends."""
    global _pending
    if _depth > 0:
        _pending = _pending or exc
        return
    raise exc


def _enter() -> None:
    global _depth
    if threading.current_thread() is threading.main_thread():
        _depth += 1


def _leave() -> None:
    global _depth, _pending
    if threading.current_thread() is not threading.main_thread():
        return
    _depth -= 1
    if _depth == 0 and _pending is not None:
        exc, _pending = _pending, None
        raise exc


class ShieldedCondition(threading.Condition):
    """A condition variable whose lock the main thread takes and gives back with interrupts held
    back (see the module's docstring); a wait inside keeps them back too (writers wait with a
    timeout, so an interrupt comes within one)."""

    def __enter__(self):
        _enter()
        try:
            return super().__enter__()
        except BaseException:
            _leave()
            raise

    def __exit__(self, *exc_info):
        try:
            return super().__exit__(*exc_info)
        finally:
            _leave()
