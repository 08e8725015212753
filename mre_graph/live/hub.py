"""What the render loop publishes and the web server reads: immutable snapshots, handed
from the render thread to any number of listeners on the server's event loop; and the other
way, the frames the page's time controls ask for."""
from __future__ import annotations

import asyncio
import threading
from dataclasses import dataclass, field

from .buffers import Buffer


@dataclass(frozen=True)
class NodeTime:
    """One node of the last frame: whether it ran, and its time (ms) if it did."""

    id: str
    ran: bool
    ms: float | None


@dataclass(frozen=True)
class Snapshot:
    """The state of a live patch after one render (or failed render)."""

    version: int  # grows with every publication
    render: int  # the render count printed on the command line
    patch: str  # the patch's file name (no folder)
    image: str | None  # the buffer the first output shows
    buffers: tuple[Buffer, ...] = ()
    nodes: tuple[NodeTime, ...] = ()
    total_ms: float = 0.0
    error: tuple[str, ...] = ()  # the current problems, one line each (empty: none)
    source: str = ""  # the patch file's digest as this update read it (pages refetch its pins when it changes)
    values: dict = field(default_factory=dict)  # node.pin -> the text of a plain value output (previews)
    frame: int = 0  # the frame rendered
    fps: float = 30.0
    animated: bool = False  # some node the outputs need changes with time (the page's time controls)
    realtime: bool = False  # frames follow one another as fast as the loop renders them
    rate: float = 0.0  # frames rendered a second over the last second (realtime), 0 otherwise
    _index: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        self._index.update({b.name: b for b in self.buffers})

    def buffer(self, name: str) -> Buffer | None:
        """A buffer by name: a dictionary look-up, never a path."""
        return self._index.get(name)

    def to_dict(self) -> dict:
        return {"version": self.version, "render": self.render, "patch": self.patch, "image": self.image,
                "buffers": [b.describe() for b in self.buffers],
                "nodes": [{"id": n.id, "ran": n.ran, "ms": None if n.ms is None else round(n.ms, 3)}
                          for n in self.nodes],
                "total_ms": round(self.total_ms, 3), "error": list(self.error), "source": self.source,
                "values": dict(self.values), "frame": self.frame, "fps": self.fps, "animated": self.animated,
                "realtime": self.realtime, "rate": round(self.rate, 2)}


class FrameRequests:
    """What the page asks the render loop for: a frame (the latest request wins: a scrub sends
    many), realtime play (frame after frame as fast as the loop renders), and pin values held
    for the render only (a camera orbited in the view: the file is written on release); ``wake``
    rouses the loop's wait."""

    def __init__(self) -> None:
        self.wake = threading.Event()
        self._lock = threading.Lock()
        self._frame: int | None = None
        self.realtime = False
        self._held: dict[tuple[str, str], object] = {}

    def play(self, on: bool) -> None:
        self.realtime = bool(on)
        self.wake.set()

    def hold(self, node: str, pin: str, value) -> None:
        """Render with ``node.pin`` = ``value`` (not written into the patch; the latest wins)."""
        with self._lock:
            self._held[(node, pin)] = value
        self.wake.set()

    def take_held(self) -> dict[tuple[str, str], object]:
        with self._lock:
            held, self._held = self._held, {}
        return held

    def ask(self, frame: int) -> None:
        with self._lock:
            self._frame = frame
        self.wake.set()

    def look_now(self) -> None:
        """Rouse the loop without a frame: the page's own edit was written (atomically), so the loop
        looks at the files at once rather than when the watcher reports the save."""
        self.wake.set()

    def take(self) -> int | None:
        """The frame asked for since the last take (None: none), clearing the wake-up."""
        with self._lock:
            frame, self._frame = self._frame, None
            self.wake.clear()
        return frame


class Hub:
    """The latest snapshot, and a wake-up for every listener when a new one arrives."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._snapshot: Snapshot | None = None
        self._listeners: set[tuple[asyncio.AbstractEventLoop, asyncio.Queue]] = set()
        self.closed = False
        self.frames = FrameRequests()

    @property
    def snapshot(self) -> Snapshot | None:
        return self._snapshot

    def publish(self, snapshot: Snapshot) -> None:
        """Called by the render loop (any thread). With a page listening, the output's display view
        is encoded here too, as the pages learn of the render (the view is what they fetch next)."""
        with self._lock:
            self._snapshot = snapshot
            listeners = list(self._listeners)
        for loop, queue in listeners:
            _notify(loop, queue, snapshot.version)
        shown = snapshot.buffer(snapshot.image) if listeners and snapshot.image and not snapshot.realtime else None
        if shown is not None:
            shown.view_png  # encoded now, while the pages take in the news: their fetch finds it made

    def close(self) -> None:
        """Ends every listener's stream."""
        with self._lock:
            self.closed = True
            listeners = list(self._listeners)
        for loop, queue in listeners:
            _notify(loop, queue, None)

    def listen(self) -> asyncio.Queue:
        """A queue (on the running event loop) that receives each new version, None at the end."""
        queue: asyncio.Queue = asyncio.Queue(maxsize=1)
        with self._lock:
            self._listeners.add((asyncio.get_running_loop(), queue))
            if self.closed:
                queue.put_nowait(None)
        return queue

    def unlisten(self, queue: asyncio.Queue) -> None:
        with self._lock:
            self._listeners = {(lp, q) for lp, q in self._listeners if q is not queue}


def _notify(loop: asyncio.AbstractEventLoop, queue: asyncio.Queue, value) -> None:
    def put() -> None:  # only the newest matters (a slow listener skips versions); the end stays
        latest = value
        while not queue.empty():
            if queue.get_nowait() is None:
                latest = None
        queue.put_nowait(latest)
    try:
        loop.call_soon_threadsafe(put)
    except RuntimeError:  # that loop is closed
        pass
