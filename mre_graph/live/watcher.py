"""Waking the render loop: the folders of the watched files, watched with watchfiles (inotify,
FSEvents, ReadDirectoryChangesW through Rust's notify), plus a periodic look at their stamps."""
from __future__ import annotations

import threading

from .loop import LivePatch


def watch_loop(live: LivePatch, stop: threading.Event, step_ms: int = 50, check_ms: int = 500) -> None:
    """Update on every relevant change until ``stop`` is set. The watched folders follow the
    patch (a new module or image folder); every ``check_ms`` the stamps of the watched files
    are compared too, which catches what changed while the watch was being (re-)armed."""
    import watchfiles

    default = watchfiles.DefaultFilter()

    def keep(change, path: str) -> bool:
        return default(change, path) and live.relevant(path, created=change == watchfiles.Change.added)

    while not stop.is_set():
        dirs = sorted(d for d in live.watched_dirs() if d.is_dir())
        if not dirs:
            stop.wait(check_ms / 1e3)
            live.on_change(woken=False)
            continue
        for changes in watchfiles.watch(*dirs, watch_filter=keep, stop_event=stop, step=step_ms,
                                        rust_timeout=check_ms, yield_on_timeout=True, recursive=False,
                                        raise_interrupt=False):
            if stop.is_set():
                return
            live.on_change(woken=bool(changes))
            if sorted(d for d in live.watched_dirs() if d.is_dir()) != dirs:
                break  # re-arm on the new folders
        else:
            return
