"""Every texture a frame computed, read back once and kept as an immutable buffer."""
from __future__ import annotations

import itertools
import threading
from dataclasses import dataclass, field
from functools import cached_property
from typing import Iterable

import numpy as np

from ..gl.textures import Texture
from ..view import display_view, png_bytes

_serials = itertools.count(1)


@dataclass(eq=False)
class Buffer:
    """One texture output of one node, as float32 pixels (HxWxC, top row first, read-only)."""

    name: str  # node.pin, or node.pin[i] for a slice of a spread
    node: str
    pin: str
    pixels: np.ndarray
    encoding: str  # linear | display | data
    format: str
    serial: int = field(default_factory=lambda: next(_serials))  # new for every read-back
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def __post_init__(self) -> None:
        self.pixels.setflags(write=False)

    @property
    def width(self) -> int:
        return int(self.pixels.shape[1])

    @property
    def height(self) -> int:
        return int(self.pixels.shape[0])

    @property
    def channels(self) -> int:
        return int(self.pixels.shape[2])

    def describe(self) -> dict:
        return {"name": self.name, "node": self.node, "pin": self.pin, "width": self.width, "height": self.height,
                "channels": self.channels, "format": self.format, "encoding": self.encoding, "serial": self.serial}

    @cached_property
    def view_png(self) -> bytes:
        """The display view as PNG (made on first request, by whichever thread asks)."""
        with self._lock:
            return png_bytes(display_view(self.pixels, self.encoding))

    @cached_property
    def raw_bytes(self) -> bytes:
        """:meth:`raw`, made once: every client downloading this buffer shares the one copy."""
        with self._lock:
            return self.raw()

    def raw(self) -> bytes:
        """The linear values: little-endian float32, rows top first, channels interleaved."""
        return np.ascontiguousarray(self.pixels, dtype="<f4").tobytes()


def buffer_name(node: str, pin: str, index: int, count: int) -> str:
    return f"{node}.{pin}" + (f"[{index}]" if count > 1 else "")


class BufferCollector:
    """A scheduler observer: keeps each texture a node outputs alive until the frame is done,
    then reads them all back (reading inside the observer would add a GPU sync to every
    node's measured time)."""

    def __init__(self) -> None:
        self._pending: list[tuple[str, str, int, int, Texture]] = []

    def __call__(self, node_id: str, outputs: dict[str, list]) -> None:
        for pin, spread in outputs.items():
            for i, value in enumerate(spread):
                if isinstance(value, Texture):
                    self._pending.append((node_id, pin, i, len(spread), value.retain()))

    def take(self) -> dict[str, list[Buffer]]:
        """node id -> its buffers, read back now; the textures are handed back."""
        found: dict[str, list[Buffer]] = {}
        try:
            for node, pin, i, count, tex in self._pending:
                found.setdefault(node, []).append(Buffer(buffer_name(node, pin, i, count), node, pin, tex.read(),
                                                         tex.encoding, tex.format.name))
        finally:
            self.discard()
        return found

    def discard(self) -> None:
        pending, self._pending = self._pending, []
        for *_, tex in pending:
            tex.release()


class BufferStore:
    """The latest buffer of every node the outputs need: what ran replaces what it had."""

    def __init__(self) -> None:
        self._by_node: dict[str, list[Buffer]] = {}
        self._order: tuple[str, ...] = ()

    def update(self, collected: dict[str, list[Buffer]], ran: Iterable[str], order: Iterable[str]) -> None:
        """Nodes that ran replace their buffers with what they output now (none: none); nodes no
        longer needed drop theirs."""
        self._order = tuple(order)
        needed = set(self._order)
        self._by_node = {n: b for n, b in self._by_node.items() if n in needed}
        for node in set(ran) | set(collected):
            if node in needed:
                self._by_node[node] = collected.get(node, [])

    def merge(self, collected: dict[str, list[Buffer]]) -> None:
        """New buffers of nodes that ran in a frame that then failed (nothing is dropped)."""
        self._by_node.update(collected)

    def ordered(self) -> list[Buffer]:
        """All buffers in evaluation order."""
        return [b for n in self._order for b in self._by_node.get(n, ())]
