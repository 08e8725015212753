"""Every texture a frame computed, read back once and kept as an immutable buffer, and a short
text of every plain value a node output (the page's previews)."""
from __future__ import annotations

import itertools
import threading
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from ..gl.shrink import shrink_all
from ..gl.textures import Texture
from ..view import display_view, png_bytes

Shrink = Callable[[list[Texture]], "list[np.ndarray | None]"]  # the textures' preview pixels, made on the GPU

_serials = itertools.count(1)
THUMB_PIXELS = 96  # a preview's longer side


def thumbnail(pixels: np.ndarray, longest: int = THUMB_PIXELS) -> np.ndarray:
    """An image shrunk so that its longer side is at most ``longest``: the mean of each block of
    whole pixels (a box filter; uint8 in, uint8 out, rounded), or the image as it is."""
    h, w = pixels.shape[:2]
    step = -(-max(h, w) // longest)
    if step <= 1:
        return pixels
    hh, ww = h // step * step, w // step * step
    blocks = pixels[:hh, :ww].astype(np.float32, copy=False).reshape(hh // step, step, ww, -1)
    rows = blocks[:, 0].copy()
    for k in range(1, step):  # whole rows added as slices: faster than a reduction over a strided axis
        rows += blocks[:, k]
    columns = rows.reshape(hh // step, ww // step, step, -1)
    mean = columns[:, :, 0].copy()
    for k in range(1, step):
        mean += columns[:, :, k]
    mean /= step * step
    return np.rint(mean).astype(np.uint8) if pixels.dtype == np.uint8 else mean


def gpu_previews(session, textures: list[Texture]) -> list[np.ndarray | None]:
    """The buffers' previews shrunk on the session's GPU (only their few pixels are read back for
    them, after one wait for the GPU); None on software rasterisers, where the pass costs more than
    :func:`thumbnail` on the CPU (1.3 against 0.6 ms for a 640x360 buffer on llvmpipe,
    benchmarks/bench_live_edit.py)."""
    if session.gpu.software:
        return [None] * len(textures)
    scheduler = session.scheduler
    return shrink_all(session.gpu, scheduler.pool, scheduler.shaders, textures, THUMB_PIXELS, session.pass_mode)


def value_text(value) -> str | None:
    """A plain value as the page shows it beside its pin (None: not a plain value)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, np.integer, np.floating)):
        return f"{float(value):.4g}" if isinstance(value, (float, np.floating)) else str(int(value))
    if isinstance(value, str):
        return value if len(value) <= 24 else value[:23] + "\u2026"
    if isinstance(value, (tuple, list)) and 0 < len(value) <= 4 and all(
            isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in value):
        return "(" + ", ".join(f"{float(v):.3g}" for v in value) + ")"
    return None


@dataclass(eq=False)
class Buffer:
    """One texture output of one node, as float32 pixels (HxWxC, top row first, read-only)."""

    name: str  # node.pin, or node.pin[i] for a slice of a spread
    node: str
    pin: str
    pixels: np.ndarray
    encoding: str  # linear | display | data
    format: str
    thumb: np.ndarray | None = None  # the preview's pixels where the GPU shrank it (else shrunk here)
    serial: int = field(default_factory=lambda: next(_serials))  # new for every read-back
    _made: dict[str, tuple[threading.Lock, list]] = field(default_factory=dict, repr=False)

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

    def _once(self, key: str, make: Callable[[], bytes]) -> bytes:
        """``make()`` the first time ``key`` is asked for, by whichever thread asks; each key has a
        lock of its own (a thumbnail being made never holds up the view), and a thread that asks
        while it is being made waits for that one."""
        lock, made = self._made.setdefault(key, (threading.Lock(), []))  # setdefault: atomic
        with lock:
            if not made:
                made.append(make())
            return made[0]

    @property
    def view_png(self) -> bytes:
        """The display view as PNG."""
        return self._once("view", lambda: png_bytes(display_view(self.pixels, self.encoding)))

    @property
    def thumb_png(self) -> bytes:
        """The buffer shrunk to at most THUMB_PIXELS a side (a box filter over its values: linear light
        averages as light does; on the GPU where the collector could), then its display view, as
        PNG (the graph's preview)."""
        def make() -> bytes:
            small = self.thumb if self.thumb is not None else thumbnail(self.pixels)
            # stored, not compressed: zlib would take up to 0.2 ms of a thumbnail's 15 kB on noisy
            # pixels, more than sending them whole costs a page on this machine or its network
            return png_bytes(display_view(small, self.encoding), level=0)
        return self._once("thumb", make)

    @property
    def raw_bytes(self) -> bytes:
        """:meth:`raw`, made once: every client downloading this buffer shares the one copy."""
        return self._once("raw", self.raw)

    def raw(self) -> bytes:
        """The linear values: little-endian float32, rows top first, channels interleaved."""
        return np.ascontiguousarray(self.pixels, dtype="<f4").tobytes()


def buffer_name(node: str, pin: str, index: int, count: int) -> str:
    return f"{node}.{pin}" + (f"[{index}]" if count > 1 else "")


class BufferCollector:
    """A scheduler observer: keeps each texture a node outputs alive until the frame is done,
    then reads them all back (reading inside the observer would add a GPU sync to every
    node's measured time). ``shrink`` makes the buffers' previews on the GPU as they are read."""

    def __init__(self, shrink: Shrink | None = None) -> None:
        self.shrink = shrink
        self._pending: list[tuple[str, str, int, int, Texture]] = []
        self.values: dict[str, dict[str, str]] = {}  # node -> {node.pin[i]: text} of its plain values

    def __call__(self, node_id: str, outputs: dict[str, list]) -> None:
        texts = self.values.setdefault(node_id, {})
        for pin, spread in outputs.items():
            for i, value in enumerate(spread):
                if isinstance(value, Texture):
                    self._pending.append((node_id, pin, i, len(spread), value.retain()))
                elif (text := value_text(value)) is not None:
                    texts[buffer_name(node_id, pin, i, len(spread))] = text

    def take(self) -> dict[str, list[Buffer]]:
        """node id -> its buffers, read back now; the textures are handed back."""
        found: dict[str, list[Buffer]] = {}
        try:
            textures = [tex for *_, tex in self._pending]
            smalls = self.shrink(textures) if self.shrink is not None else [None] * len(textures)
            for (node, pin, i, count, tex), small in zip(self._pending, smalls):
                pixels = tex.read()
                found.setdefault(node, []).append(Buffer(buffer_name(node, pin, i, count), node, pin, pixels,
                                                         tex.encoding, tex.format.name, small))
        finally:
            self.discard()
        return found

    def take_values(self) -> dict[str, dict[str, str]]:
        values, self.values = self.values, {}
        return values

    def discard(self) -> None:
        pending, self._pending = self._pending, []
        for *_, tex in pending:
            tex.release()


class BufferStore:
    """The latest buffer of every node the outputs need: what ran replaces what it had."""

    def __init__(self) -> None:
        self._by_node: dict[str, list[Buffer]] = {}
        self._values: dict[str, dict[str, str]] = {}
        self._order: tuple[str, ...] = ()

    def update(self, collected: dict[str, list[Buffer]], ran: Iterable[str], order: Iterable[str],
               values: dict[str, dict[str, str]] | None = None) -> None:
        """Nodes that ran replace their buffers and values with what they output now (none: none);
        nodes no longer needed drop theirs."""
        self._order = tuple(order)
        needed = set(self._order)
        self._by_node = {n: b for n, b in self._by_node.items() if n in needed}
        self._values = {n: v for n, v in self._values.items() if n in needed}
        values = values or {}
        for node in set(ran) | set(collected) | set(values):
            if node in needed:
                self._by_node[node] = collected.get(node, [])
                self._values[node] = values.get(node, {})

    def merge(self, collected: dict[str, list[Buffer]], values: dict[str, dict[str, str]] | None = None) -> None:
        """New buffers of nodes that ran in a frame that then failed (nothing is dropped)."""
        self._by_node.update(collected)
        self._values.update(values or {})

    def values(self) -> dict[str, str]:
        """Every plain value output's text, by node.pin, in evaluation order."""
        return {k: v for n in self._order for k, v in self._values.get(n, {}).items()}

    def ordered(self) -> list[Buffer]:
        """All buffers in evaluation order."""
        return [b for n in self._order for b in self._by_node.get(n, ())]
