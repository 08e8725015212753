"""Texture formats, pooled reference-counted textures, node-owned textures, and the pool."""
from __future__ import annotations

import itertools
import time
from collections import defaultdict
from dataclasses import dataclass
from typing import Literal

import moderngl
import numpy as np

from ..errors import Code, MreError

Encoding = Literal["linear", "display", "data"]


@dataclass(frozen=True)
class Format:
    """A texture storage format."""

    name: str
    components: int
    dtype: str  # moderngl dtype: f1, f2, f4, or a depth marker
    image: str | None  # GLSL image format qualifier for compute writes
    depth: bool = False

    @property
    def bytes_per_pixel(self) -> int:
        size = {"f1": 1, "f2": 2, "f4": 4}[self.dtype]
        return size * self.components


FORMATS: dict[str, Format] = {f.name: f for f in [
    Format("rgba8", 4, "f1", "rgba8"),
    Format("r16f", 1, "f2", "r16f"),
    Format("rg16f", 2, "f2", "rg16f"),
    Format("rgba16f", 4, "f2", "rgba16f"),
    Format("r32f", 1, "f4", "r32f"),
    Format("rg32f", 2, "f4", "rg32f"),
    Format("rgba32f", 4, "f4", "rgba32f"),
    Format("depth32f", 1, "f4", None, depth=True),
]}


def get_format(name: str | Format) -> Format:
    if isinstance(name, Format):
        return name
    try:
        return FORMATS[name]
    except KeyError:
        raise ValueError(f"unknown texture format '{name}' (known: {', '.join(FORMATS)})") from None


_texture_serials = itertools.count(1)


class Texture:
    """A pooled GPU texture with a reference count.

    ``encoding`` tells writers how to turn values into display pixels:
    ``linear`` (scene-referred HDR colour), ``display`` (already display-encoded)
    or ``data`` (positions, normals, moments: previews are range-normalised).
    Rows are stored bottom-up (OpenGL); :meth:`read` returns them top row first.
    """

    __slots__ = ("_gl", "pending", "size", "format", "encoding", "meta", "refs", "_pool", "_fbo", "idle", "kept",
                 "doomed", "serial")

    def __init__(self, gl: moderngl.Texture, size: tuple[int, int], fmt: Format, pool: "TexturePool"):
        self._gl = gl
        self.pending = None  # a DeferredPass (gl/gpu.py) that has not written this texture yet
        self.size = size
        self.format = fmt
        self.encoding = "linear"
        self.meta: dict = {}
        self.refs = 1
        self._pool = pool
        self._fbo: moderngl.Framebuffer | None = None
        self.idle = 0
        self.kept = False  # free, kept for the next run of the node that released it
        self.doomed = False  # free until the node that released it ends its run, then destroyed
        self.serial = next(_texture_serials)  # never reused, unlike id() or a GL name

    @property
    def gl(self) -> moderngl.Texture:
        """The GL texture, written: a pass still deferred into it runs first."""
        if self.pending is not None:
            pending, self.pending = self.pending, None
            pending.run(self)
            pending.release()
        return self._gl

    def drop_pending(self) -> None:
        """Forget a deferred pass without running it (the texture goes back to the pool)."""
        if self.pending is not None:
            pending, self.pending = self.pending, None
            pending.release()

    @property
    def width(self) -> int:
        return self.size[0]

    @property
    def height(self) -> int:
        return self.size[1]

    @property
    def nbytes(self) -> int:
        return self.size[0] * self.size[1] * self.format.bytes_per_pixel

    def retain(self) -> "Texture":
        self.refs += 1
        return self

    def release(self) -> None:
        self._pool.release(self)

    def framebuffer(self) -> moderngl.Framebuffer:
        """A framebuffer with this texture as its only colour attachment (cached)."""
        if self._fbo is None:
            ctx = self.gl.ctx
            try:
                self._fbo = ctx.framebuffer(depth_attachment=self.gl) if self.format.depth else \
                    ctx.framebuffer(color_attachments=[self.gl])
            except moderngl.Error as exc:
                raise MreError(f"the device cannot render into a {self.size[0]}x{self.size[1]} {self.format.name} "
                               f"texture: {exc}", code=Code.DEVICE_LIMIT) from None
        return self._fbo

    def read(self, native: bool = False) -> np.ndarray:
        """Pixels, shape (height, width, components), top row first: float32, or with
        ``native`` the storage type itself (float16 for half textures, no float32 round trip)."""
        gl = self.gl  # a deferred pass into it is issued first, not counted as waiting
        start = time.perf_counter()
        raw = gl.read(alignment=1)  # waits for the GPU to finish what it was given so far
        self._pool.waited_ms += (time.perf_counter() - start) * 1e3
        return self.decode(raw, native)

    def read_into(self, buffer: moderngl.Buffer, offset: int = 0) -> None:
        """Queue a copy of the pixels into a GPU buffer (a pixel-pack buffer: the call returns at
        once, the copy runs in order with the GPU's other work); :meth:`decode` its bytes later."""
        self.gl.read_into(buffer, alignment=1, write_offset=offset)

    def decode(self, raw: "bytes | np.ndarray", native: bool = False) -> np.ndarray:
        """Pixels from the bytes of a read-back (bottom row first, as GL stores them); see :meth:`read`."""
        dtype = {"f1": np.uint8, "f2": np.float16, "f4": np.float32}[self.format.dtype]
        count = self.size[0] * self.size[1] * self.format.components
        rows = np.frombuffer(raw, dtype=dtype, count=count).reshape(self.size[1], self.size[0],
                                                                    self.format.components)[::-1]
        if native:
            return rows
        pixels = rows.astype(np.float32)  # one copy: flips and converts together
        if dtype is np.uint8:
            pixels *= 1.0 / 255.0
        return pixels

    def write(self, pixels: np.ndarray) -> None:
        """Upload pixels given top row first, shape (height, width, components)."""
        pixels = np.asarray(pixels)
        if pixels.ndim == 2:
            pixels = pixels[..., None]
        h, w, c = pixels.shape
        if (w, h) != self.size or c != self.format.components:
            raise ValueError(f"pixels of shape {pixels.shape} do not fit a {self.size} {self.format.name} texture")
        if self.format.dtype == "f1":
            data = np.clip(np.rint(pixels * 255.0), 0, 255).astype(np.uint8)
        else:
            data = pixels.astype({"f2": np.float16, "f4": np.float32}[self.format.dtype])
        self.drop_pending()  # overwritten whole: a pass deferred into it need not run
        self._gl.write(np.ascontiguousarray(data[::-1]).tobytes(), alignment=1)

    def __repr__(self) -> str:
        return f"<Texture {self.size[0]}x{self.size[1]} {self.format.name} refs={self.refs}>"


@dataclass(frozen=True)
class Limits:
    """What the device can allocate and render into: the largest texture side, and the largest
    texture in bytes (Mesa llvmpipe refuses to render into textures over 1 GiB)."""

    max_size: int
    max_bytes: int

    @classmethod
    def of(cls, ctx: moderngl.Context) -> "Limits":
        info = ctx.info
        max_size = int(min(info.get("GL_MAX_TEXTURE_SIZE", 16384), *info.get("GL_MAX_VIEWPORT_DIMS", (16384,)),
                           info.get("GL_MAX_FRAMEBUFFER_WIDTH", 16384), info.get("GL_MAX_FRAMEBUFFER_HEIGHT", 16384)))
        software = "llvmpipe" in str(info.get("GL_RENDERER", "")).lower()
        return cls(max_size, 2 ** 30 if software else 2 ** 40)

    def check(self, size: tuple[int, int], fmt: Format) -> None:
        nbytes = size[0] * size[1] * fmt.bytes_per_pixel
        if max(size) > self.max_size or nbytes > self.max_bytes:
            raise MreError(f"a {size[0]}x{size[1]} {fmt.name} texture ({nbytes / 2 ** 30:.2f} GiB) is over this "
                           f"device's limits ({self.max_size} pixels a side, {self.max_bytes / 2 ** 30:.0f} GiB a "
                           "texture): render smaller", code=Code.DEVICE_LIMIT)


MemoryPolicy = Literal["reuse", "lean"]


class TexturePool:
    """Hands out textures keyed by (size, format) and reuses released ones.

    ``allocated_bytes`` counts every texture the pool owns (in use or free);
    ``peak_bytes`` is its high-water mark. Free textures unused for
    ``keep_idle`` frames are destroyed by :meth:`end_frame`.

    Policy ``reuse`` (the default) keeps every released texture for the next request of its
    size and format, so steady frames allocate nothing; but textures of different sizes or
    formats cannot share memory in OpenGL, so what a frame released earlier sits idle while
    later passes allocate their own. The scratch textures of a node that does not re-run every
    frame (``scratch`` "node", set by the scheduler: its next run is an edit away, so keeping
    them only holds memory) are destroyed when that node's run ends (:meth:`end_node`; until
    then the node's own later requests reuse them); in ``steady`` mode (such a node in a steady
    stream of edits, the same nodes running frame after frame) its small scratch, at most
    ``small_bytes`` each, is kept for the next run until :meth:`drop_kept`. Policy ``lean`` also
    destroys a released texture when the last frame asked for its size and format no more
    after this point, trading an allocation per frame for a peak near the live set.
    """

    def __init__(self, ctx: moderngl.Context, keep_idle: int = 2, limits: "Limits | None" = None,
                 policy: MemoryPolicy = "reuse"):
        self.ctx = ctx
        self.limits = limits or Limits.of(ctx)
        self.keep_idle = keep_idle
        self.policy = policy
        self._last_frame: dict[tuple, int] = {}  # acquisitions of each key in the last frame
        self._this_frame: dict[tuple, int] = defaultdict(int)  # ... and so far in this one
        self._free: dict[tuple, list[Texture]] = defaultdict(list)
        self.live_bytes = 0
        self.allocated_bytes = 0
        self.peak_bytes = 0
        self.waited_ms = 0.0  # in synchronous read-backs of this pool's textures (waits for the GPU)
        self.created = 0
        self.reused = 0
        # What becomes of a texture released now (set by the scheduler for each node's run): "pool"
        # keeps it for any request; "node" destroys it when the node's run ends; "steady" keeps it
        # for the node's next run if it is at most small_bytes, else as "node".
        self.scratch: Literal["pool", "node", "steady"] = "pool"
        self.small_bytes = 0
        self._doomed: list[Texture] = []
        self.hold: list | None = None  # while a list, destroyed textures' GL objects go there, alive
        self._framebuffers: dict[tuple[int, ...], moderngl.Framebuffer] = {}  # by attachments' serials
        self._framebuffers_of: dict[int, list[tuple[int, ...]]] = defaultdict(list)  # texture serial -> keys

    def acquire(self, size: tuple[int, int], fmt: str | Format, encoding: Encoding = "linear") -> Texture:
        fmt = get_format(fmt)
        size = (int(size[0]), int(size[1]))
        if size[0] < 1 or size[1] < 1:
            raise ValueError(f"texture size must be at least 1x1, got {size[0]}x{size[1]}")
        key = (size, fmt.name)
        self._this_frame[key] += 1
        free = self._free.get(key)
        if free:
            tex = free.pop()
            tex.refs = 1
            tex.idle = 0
            tex.kept = tex.doomed = False
            self.reused += 1
        else:
            self.limits.check(size, fmt)
            try:
                gl = self.ctx.depth_texture(size) if fmt.depth else \
                    self.ctx.texture(size, fmt.components, dtype=fmt.dtype)
            except moderngl.Error as exc:
                raise MreError(f"cannot allocate a {size[0]}x{size[1]} {fmt.name} texture: {exc}",
                               code=Code.DEVICE_LIMIT) from None
            tex = Texture(gl, size, fmt, self)
            self.allocated_bytes += tex.nbytes
            self.peak_bytes = max(self.peak_bytes, self.allocated_bytes)
            self.created += 1
        tex.encoding = encoding
        tex.meta = {}
        self.live_bytes += tex.nbytes
        return tex

    def release(self, tex: Texture) -> None:
        if tex.refs <= 0:
            raise RuntimeError(f"{tex!r} released more often than retained")
        tex.refs -= 1
        if tex.refs == 0:
            tex.drop_pending()
            self.live_bytes -= tex.nbytes
            key = (tex.size, tex.format.name)
            if self.scratch == "steady" and self.policy == "reuse" and tex.nbytes <= self.small_bytes:
                tex.kept = True  # small scratch of a node in a steady stream: kept for its next run
            elif self.scratch != "pool":
                tex.doomed = True  # a node's scratch: its own later requests may reuse it
                self._doomed.append(tex)
            elif self.policy == "lean" and self._this_frame[key] >= self._last_frame.get(key, 0):
                self._destroy(tex)  # nothing later in the frame wants this shape: free its memory now
                return
            self._free[key].append(tex)

    def end_node(self) -> None:
        """Destroy the scratch the node that just ran released and did not take again."""
        doomed, self._doomed = self._doomed, []
        self.scratch = "pool"
        for tex in doomed:
            if tex.doomed:
                tex.doomed = False
                self._free[(tex.size, tex.format.name)].remove(tex)
                self._destroy(tex)

    def drop_kept(self) -> None:
        """Destroy the free textures kept for the next run of the nodes that released them."""
        for free in self._free.values():
            if any(tex.kept for tex in free):
                for tex in free:
                    if tex.kept:
                        self._destroy(tex)
                free[:] = [tex for tex in free if not tex.kept]

    def end_frame(self) -> None:
        """Age free textures and destroy those idle for longer than ``keep_idle`` frames."""
        self._last_frame, self._this_frame = self._this_frame, defaultdict(int)
        for key, free in self._free.items():
            keep = []
            for tex in free:
                tex.idle += 1
                if tex.idle > self.keep_idle:
                    self._destroy(tex)
                else:
                    keep.append(tex)
            free[:] = keep

    def framebuffer(self, colors: "list[Texture]", depth: "Texture | None") -> moderngl.Framebuffer | None:
        """A framebuffer over this pool's textures (colour attachments in order, then depth), made
        the first time and kept until one of them is destroyed: a pass that draws into the same
        targets frame after frame makes none (each costs a driver call and validation); None
        where an attachment is not this pool's (the caller makes its own then)."""
        attachments = [*colors, depth] if depth is not None else list(colors)
        if not attachments or any(type(t) is not Texture or t._pool is not self for t in attachments):
            return None
        key = tuple(t.serial for t in colors) + ((0, depth.serial) if depth is not None else ())
        fbo = self._framebuffers.get(key)
        if fbo is None:
            fbo = self.ctx.framebuffer(color_attachments=[t.gl for t in colors],
                                       depth_attachment=depth.gl if depth is not None else None)
            self._framebuffers[key] = fbo
            for tex in attachments:
                self._framebuffers_of[tex.serial].append(key)
        return fbo

    def _destroy(self, tex: Texture) -> None:
        self.allocated_bytes -= tex.nbytes
        for key in self._framebuffers_of.pop(tex.serial, ()):
            fbo = self._framebuffers.pop(key, None)
            if fbo is not None:
                fbo.release()
        if self.hold is not None:  # a benchmark replays the frame's GL work afterwards
            self.hold.append(tex)
            return
        if tex._fbo is not None:
            tex._fbo.release()
        tex._gl.release()

    def clear(self) -> None:
        """Destroy all free textures."""
        for free in self._free.values():
            for tex in free:
                self._destroy(tex)
            free.clear()

    def reset_peak(self) -> None:
        self.peak_bytes = self.allocated_bytes


def fit_components(pixels: np.ndarray, fmt: Format) -> np.ndarray:
    """HxWxC float32 pixels with the format's channel count (missing colour 0, missing alpha 1)."""
    pixels = np.asarray(pixels, dtype=np.float32)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if pixels.shape[2] == fmt.components:
        return pixels
    padded = np.zeros(pixels.shape[:2] + (fmt.components,), np.float32)
    padded[..., 3:] = 1.0
    n = min(fmt.components, pixels.shape[2])
    padded[..., :n] = pixels[..., :n]
    return padded


class OwnedTexture:
    """A texture a node owns outside the pool (cube maps, mip-mapped material images);
    the engine frees it with the node's other GL objects."""

    __slots__ = ("gl", "size")

    def __init__(self, gl, size: tuple[int, int]):
        self.gl = gl
        self.size = size

    def release(self) -> None:
        self.gl.release()

    def __repr__(self) -> str:
        return f"<{type(self.gl).__name__} {self.size[0]}x{self.size[1]}>"
