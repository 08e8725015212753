"""Waking the render loop: the folders of the watched files, watched with watchfiles (inotify,
FSEvents, ReadDirectoryChangesW through Rust's notify), plus a periodic look at their stamps.
Without watchfiles (the default install: it comes with the ``serve`` extra) the stamps alone
are polled (:class:`StampPoller`). A frame the page's time controls ask for wakes the loop too
(``live.frames.wake``): the watch ends its wait within one step, the frame renders, the watch
is armed again; so does a page's own edit, once written (``look_now``), so that the loop
renders it without waiting for the watcher to report the save."""
from __future__ import annotations

import os
import threading
import time
from pathlib import Path

from ..cache import Stamp, file_stamp
from .loop import LivePatch

POLL_S = 0.2  # how often the poller looks at the stamps
SETTLE_LIMIT_S = 1.6  # a file that keeps changing wakes the loop at least this often (as watchfiles)


def watch_loop(live: LivePatch, stop: threading.Event, step_ms: int = 5, check_ms: int = 500) -> None:
    """Update on every relevant change until ``stop`` is set: with watchfiles when it is
    installed (:func:`_notify_loop`), else by polling the watched files' stamps. ``step_ms``:
    how often watchfiles looks at its stop event, which a page's edit sets (the wake-up's
    latency, 2.5 ms on average at 5 ms)."""
    try:
        import watchfiles
    except ImportError:  # absent (the default install), or installed but broken
        watchfiles = None
    if watchfiles is None:
        StampPoller(live).run(stop)
    else:
        _notify_loop(live, stop, step_ms, check_ms)


class _Either:
    """Set when either event is: what watchfiles polls to end its wait (a stop, or a frame asked for)."""

    def __init__(self, *events) -> None:
        self.events = [e for e in events if e is not None]

    def is_set(self) -> bool:
        return any(e.is_set() for e in self.events)


def _notify_loop(live: LivePatch, stop: threading.Event, step_ms: int, check_ms: int) -> None:
    """The watched folders follow the patch (a new module or image folder); every ``check_ms``
    the stamps of the watched files are compared too, which catches what changed while the
    watch was being (re-)armed."""
    import watchfiles

    default = watchfiles.DefaultFilter()
    wake = live.frames.wake if live.frames is not None else None

    def keep(change, path: str) -> bool:
        return default(change, path) and live.relevant(path, created=change == watchfiles.Change.added)

    while not stop.is_set():
        dirs = sorted(d for d in live.watched_dirs() if d.is_dir())
        if not dirs:
            stop.wait(check_ms / 1e3)
            live.on_change(woken=False)
            continue
        for changes in watchfiles.watch(*dirs, watch_filter=keep, stop_event=_Either(stop, wake), step=step_ms,
                                        rust_timeout=check_ms, yield_on_timeout=True, recursive=False,
                                        raise_interrupt=False):
            if stop.is_set():
                return
            live.on_change(woken=bool(changes))
            if sorted(d for d in live.watched_dirs() if d.is_dir()) != dirs:
                break  # re-arm on the new folders
        if stop.is_set():
            return
        if wake is not None and wake.is_set():  # the watch ended for a frame: render it, then re-arm
            live.on_frame()
            live.on_change(woken=False)  # and whatever changed while the watch was down


class StampPoller:
    """Wakes ``live`` when the watched files' stamps (mtime_ns, size) differ from what its last
    update saw, or, while a problem stands, when a relevant file appears in a watched folder.
    A change wakes the loop once it has held still for one look (a save in two steps renders
    once), or after :data:`SETTLE_LIMIT_S` for a file that keeps changing."""

    def __init__(self, live: LivePatch, interval_s: float = POLL_S):
        self.live = live
        self.interval_s = interval_s
        self._listed: dict[Path, frozenset[str]] = self._listing()

    def run(self, stop: threading.Event) -> None:
        """Look every ``interval_s`` until ``stop`` is set (a frame asked for renders at once)."""
        pending: dict[Path, Stamp] | None = None
        since = 0.0
        wake = self.live.frames.wake if self.live.frames is not None else stop
        while not stop.is_set():
            if wake.wait(self.interval_s) and wake is not stop:
                self.live.on_frame()
                self.live.on_change(woken=False)  # a page's own edit, written whole: no need to let it settle
                continue
            if stop.is_set():
                return
            seen = self.look()
            if not seen:
                pending = None
                continue
            now = time.monotonic()
            if pending is None or (seen != pending and now - since < SETTLE_LIMIT_S):
                since = now if pending is None else since
                pending = seen
                continue
            pending = None
            self.live.on_change(woken=True)
            self._listed = self._listing()

    def look(self) -> dict[Path, Stamp]:
        """The stamps of what changed since the last update (empty: nothing did)."""
        seen = {p: file_stamp(p) for p in self.live.changed()}
        if self.live.failed:
            for folder, names in self._listing().items():
                for name in names - self._listed.get(folder, frozenset()):
                    path = folder / name
                    if self.live.relevant(path, created=True):
                        seen[path] = file_stamp(path)
        return seen

    def _listing(self) -> dict[Path, frozenset[str]]:
        """The names in each watched folder (only while a problem stands: new files matter then)."""
        if not self.live.failed:
            return {}
        found = {}
        for folder in self.live.watched_dirs():
            try:
                found[folder] = frozenset(os.listdir(folder))
            except OSError:
                found[folder] = frozenset()
        return found
