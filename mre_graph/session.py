"""The Python API: open a patch, set pins, render outputs to NumPy, read the stats."""
from __future__ import annotations

import contextlib
import math
import numbers
import threading
import warnings
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Iterator, Sequence

from .errors import Code, Diagnostic, MreError
from .gl.context import create_context, made_current, resolve_pass_mode
from .gl.gpu import GPU
from .gl.shaders import ShaderLibrary
from .gl.textures import Texture
from .graph import Graph, build_graph
from .image import Image
from .patch import MAX_SIZE, load_patch_file, load_patch_text
from .registry import Registry, build_registry
from .scheduler import FrameStats, Scheduler
from .yamlsrc import parse_value

if TYPE_CHECKING:
    import moderngl

_GPUS: dict[tuple[str, int | None, int], GPU] = {}
_HOSTED: dict[int, GPU] = {}  # the GPUs of host applications' contexts, by id(context)


def get_gpu(backend: str = "auto", device: int | None = None) -> GPU:
    """This thread's GPU for a backend and EGL device index (one GL context, shared by all the
    sessions the thread opens on it); ``device=None`` is the driver's default device. A GL
    context is current on one thread at a time, so each thread that opens sessions gets a context
    of its own, and a session renders on the thread that opened it."""
    key = (backend, device, threading.get_ident())
    gpu = _GPUS.get(key)
    if gpu is None:
        gpu = _GPUS[key] = GPU(create_context(backend, device))
        gpu.thread = key[2]
    return gpu


def gpu_for_context(context) -> GPU:
    """The GPU over a host application's own moderngl context (``open_patch(..., context=ctx)``):
    MRE renders into it, making it current for each call and restoring what was current after."""
    gpu = _HOSTED.get(id(context))
    if gpu is None or gpu.ctx is not context:
        gpu = _HOSTED[id(context)] = GPU(context)
    return gpu


class Session:
    """A loaded patch bound to a GPU, evaluated frame by frame with caching."""

    def __init__(self, graph: Graph, registry: Registry, gpu: GPU | None = None,
                 size: tuple[int, int] | None = None, pass_mode: str = "auto", profile: bool = False,
                 memory: str = "reuse"):
        self.registry = registry
        self.gpu = gpu or get_gpu()
        self.closed = False
        self.pass_mode = resolve_pass_mode(pass_mode, self.gpu.renderer, self.gpu.version_code, self.gpu.version)
        shaders = ShaderLibrary(registry.shader_dirs)  # this session's: plugin folders do not leak into others
        if memory not in ("reuse", "lean"):
            raise MreError(f"unknown memory policy '{memory}' (choose from reuse, lean)", code=Code.BAD_ARGUMENT)
        with self._current():
            self.scheduler = Scheduler(graph, self.gpu, self.pass_mode, _checked_size(size), profile=profile,
                                       shaders=shaders, memory=memory)
        # a session dropped without close() frees its textures when it is collected (a notebook
        # that opens a patch again in the same cell does not grow by a session each time)
        name = graph.spec.file.name if graph.spec.file else "a patch text"
        self._finalizer = weakref.finalize(self, _close_dropped, self.scheduler, self.gpu, name)
        self._finalizer.atexit = False  # at exit the context may be gone before it

    @contextlib.contextmanager
    def _current(self):
        """The session's GL context current for the block, and what was current before after it
        (a host application's own context keeps working); on its own thread only."""
        if self.closed:
            raise MreError("this session is closed: open the patch again to render", code=Code.CLOSED)
        owner = getattr(self.gpu, "thread", None)
        if owner is not None and owner != threading.get_ident():
            raise MreError("this session renders on the thread that opened it: open the patch in this thread "
                           "(each thread gets a GL context of its own)", code=Code.WRONG_THREAD)
        with made_current(self.gpu.ctx):
            yield

    @classmethod
    def open(cls, path: str | Path, size: tuple[int, int] | None = None, plugins: Iterable[str | Path] = (),
             backend: str = "auto", pass_mode: str = "auto", profile: bool = False,
             registry: Registry | None = None, memory: str = "reuse", device: int | None = None,
             context=None) -> "Session":
        """Load, validate and prepare a patch file (raises PatchError listing every problem).
        ``memory``: the texture pool's policy, ``reuse`` (no allocation in steady frames) or
        ``lean`` (peak memory near the live set, an allocation per frame). ``device`` is an EGL
        device index (None: the default device). ``context``: a host application's moderngl
        context to render into (OpenGL 3.3 or newer; 4.3 for compute passes) instead of a
        context of MRE's own."""
        registry = registry or build_registry(plugins)
        graph = build_graph(load_patch_file(path), registry)
        return cls(graph, registry, _gpu(backend, device, context), size, pass_mode, profile, memory)

    @classmethod
    def from_text(cls, text: str, base_dir: str | Path = ".", size: tuple[int, int] | None = None,
                  plugins: Iterable[str | Path] = (), **kwargs) -> "Session":
        """A session from patch text (paths resolve against ``base_dir``)."""
        registry = kwargs.pop("registry", None) or build_registry(plugins)
        graph = build_graph(load_patch_text(text, None, Path(base_dir).resolve()), registry)
        gpu = _gpu(kwargs.pop("backend", "auto"), kwargs.pop("device", None), kwargs.pop("context", None))
        return cls(graph, registry, gpu, size, **kwargs)

    # -- patch ---------------------------------------------------------------------------------
    @property
    def graph(self) -> Graph:
        return self.scheduler.graph

    @property
    def outputs(self) -> list[str]:
        return list(self.graph.outputs)

    @property
    def size(self) -> tuple[int, int]:
        return self.scheduler.size

    @size.setter
    def size(self, size: tuple[int, int]) -> None:
        with self._current():
            self.scheduler.set_size(_checked_size(size))

    @property
    def stats(self) -> FrameStats | None:
        """What the last evaluation ran, how long each node took and the texture bytes."""
        return self.scheduler.stats

    def value(self, target: str) -> list:
        """The spread a node's output held after the last evaluation (``'node.pin'``), for
        inspection and tests; None when the node has not run or the output was not wanted."""
        node, pin = _split_target(target)
        st = self.scheduler.states.get(node)
        if st is None:
            raise MreError(f"no node '{node}' in the patch", code=Code.UNKNOWN_NODE)
        return None if st.outputs is None else st.outputs.get(pin)

    def set(self, target: str, value: Any) -> bool:
        """Set ``'node.pin'`` to a value (validated like a patch value). Returns whether it changed."""
        node, pin = _split_target(target)
        return self.scheduler.set_pin(node, pin, value)

    def set_from_text(self, assignment: str) -> None:
        """Apply a ``node.pin=value`` assignment, the value written in YAML (as ``--set`` does)."""
        if "=" not in assignment:
            raise MreError(f"--set '{assignment}': write NODE.PIN=VALUE", code=Code.BAD_ARGUMENT)
        target, text = assignment.split("=", 1)
        try:
            value = parse_value(text) if text.strip() else ""
        except MreError as exc:
            d = exc.diagnostics[0]
            raise MreError(Diagnostic(f"--set '{assignment}': the value is not valid: {d.message}",
                                      code=d.code)) from None
        try:
            node, pin = _split_target(target.strip())
            self.scheduler.set_pin(node, pin, value, where=f"--set {assignment}")
        except MreError as exc:
            d = exc.diagnostics[0]
            message = str(d) if str(d).startswith("--set") else f"--set {assignment}: {d}"
            raise MreError(Diagnostic(message, code=d.code)) from None

    def set_delayed(self, node_id: str, spread: list | None) -> None:
        """Set what a FrameDelay outputs on the next frame: ``spread`` (a list, one entry a slice),
        as if its input had held it at the end of the last frame; ``None`` forgets the state, so
        the next frame outputs ``initial`` as a first frame does. Sequences rendered in pieces
        (``mre render --ray``) inject each frame's state this way."""
        self.scheduler.set_delayed(node_id, spread)

    def reload(self, path: str | Path | None = None) -> None:
        """Re-read the patch file; nodes whose type, values and links did not change keep their caches."""
        path = path or self.graph.spec.file
        if path is None:
            raise MreError("this session was not opened from a file")
        graph = build_graph(load_patch_file(path), self.registry)
        with self._current():
            self.scheduler.reload(graph)

    # -- evaluation ------------------------------------------------------------------------------
    def _requested(self, outputs: str | Sequence[str] | None) -> tuple[str, ...]:
        if outputs is None:
            return tuple(self.outputs)
        return (outputs,) if isinstance(outputs, str) else tuple(outputs)

    def images(self, outputs: str | Sequence[str] | None = None, frame: int = 0,
               seconds: float | None = None, pinned: dict | None = None) -> dict[str, list]:
        """Evaluate a frame; texture outputs come back as :class:`Image`, other values as they are.

        Each output is a spread (list), one entry per slice. ``pinned``: nodes' outputs to use
        as they are on this frame (see :meth:`Scheduler.evaluate`).
        """
        frame, seconds = _checked_time(frame, seconds)
        with self._current():
            spreads = self.scheduler.evaluate(self._requested(outputs), frame, seconds, pinned)
            try:
                fps = self.graph.spec.settings.fps
                return {name: [Image(v.read(), v.encoding, v.format.name, v.meta.get("alpha", "alpha"),
                                     meta=dict(v.meta, frame=frame, fps=fps))
                               if isinstance(v, Texture) else v
                               for v in spread] for name, spread in spreads.items()}
            finally:
                self.scheduler.finish_frame()

    def image(self, output: str | None = None, frame: int = 0, index: int = 0) -> Image:
        """One texture output of a frame as an :class:`Image` (slice ``index`` of its spread;
        default: the patch's first texture output), which Jupyter shows inline."""
        return self._texture_slice(output, index, Image, lambda name: self.images(name, frame)[name])

    def texture(self, output: str | None = None, frame: int = 0, index: int = 0,
                seconds: float | None = None) -> "moderngl.Texture":
        """One texture output of a frame left on the GPU, as the moderngl texture MRE rendered it
        into (slice ``index``; default: the first texture output): no read-back, for an application
        to sample or blit. It lives in the context the session renders in (``context=`` hands in
        the application's own) and stays MRE's: valid until the session renders again or closes,
        and not to be released or written by the application."""
        frame, seconds = _checked_time(frame, seconds)

        def evaluated(name: str) -> list:
            try:
                return self.scheduler.evaluate((name,), frame, seconds)[name]
            finally:
                self.scheduler.finish_frame()
        with self._current():
            return self._texture_slice(output, index, Texture, evaluated).gl

    def _texture_slice(self, output: str | None, index: int, kind: type, spread_of: Callable[[str], list]) -> Any:
        """Slice ``index`` of ``output``'s spread (``spread_of(name)``), or of the first output whose
        spread holds ``kind`` (a texture output, read back or not)."""
        for name in [output] if output is not None else self.outputs:
            spread = spread_of(name)
            if spread and isinstance(spread[0], kind):
                if not 0 <= index < len(spread):
                    raise MreError(f"output '{name}' has {len(spread)} slice(s), asked for slice {index}",
                                   code=Code.BAD_ARGUMENT)
                return spread[index]
            if output is not None:
                raise MreError(f"output '{name}' is not a texture", code=Code.BAD_ARGUMENT)
        raise MreError("this patch has no texture output", code=Code.BAD_ARGUMENT)

    def _repr_png_(self) -> bytes:
        """Jupyter shows a session as its first texture output at frame 0 (the evaluation is
        cached: showing it again re-runs nothing)."""
        return self.image()._repr_png_()

    def render(self, outputs: str | Sequence[str] | None = None, frame: int = 0,
               seconds: float | None = None) -> Any:
        """Evaluate a frame. Textures become float32 HxWxC arrays (top row first); a one-slice
        spread gives its value, a longer one a list.

        Returns ``{name: value}`` for a list of names (default: all outputs), or the value
        itself when ``outputs`` is one name.
        """
        return self._values(self.images(outputs, frame, seconds), outputs)

    def frames(self, frames: Iterable[int], outputs: str | Sequence[str] | None = None, read: str = "float",
               depth: int = 2) -> Iterator[tuple[int, Any]]:
        """Evaluate a range of frames, yielding ``(frame, value)`` in order as each frame's pixels
        arrive; ``value`` is what :meth:`render` returns for the frame. The read-backs run
        asynchronously: up to ``depth - 1`` frames' copies are in flight while the next frame
        renders. ``read``: ``float`` (float32, as :meth:`render`), ``native`` (the storage type:
        float16 for half textures) or ``8bit`` (uint8 pixels as a PNG stores them, display-encoded
        on the GPU with the frame's dither). A frame that fails raises after the frames before it
        were yielded."""
        from .frames import FramePipeline

        # the context stays current while the generator runs (between its frames too)
        with self._current(), FramePipeline(self, self._requested(outputs), read=read, depth=depth,
                                            cpu_quantise=True) as pipeline:
            for result in pipeline.run(frames):
                yield result.frame, self._values(result.images, outputs)

    def _values(self, images: dict[str, list], outputs: str | Sequence[str] | None) -> Any:
        result = {}
        for name, spread in images.items():
            values = [v.pixels if isinstance(v, Image) else v for v in spread]
            result[name] = values[0] if len(values) == 1 else values
        return result[outputs] if isinstance(outputs, str) else result

    def invalidate(self, nodes: str | list[str] | None = None) -> None:
        """Make nodes (default: every node) re-run on the next frame."""
        self.scheduler.invalidate(nodes)

    def close(self) -> None:
        """Free the session's GPU resources; rendering afterwards is an error (closing twice is not)."""
        if self.closed:
            return
        with self._current():
            self.scheduler.close()
        self.closed = True
        self._finalizer.detach()

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _checked_size(size) -> tuple[int, int] | None:
    """A render size as the API takes it: None (the patch's) or two whole numbers in 1..16384."""
    if size is None:
        return None
    try:
        w, h = size
        ok = all(isinstance(v, numbers.Integral) and not isinstance(v, bool) and 1 <= v <= MAX_SIZE for v in (w, h))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise MreError(f"size must be (width, height), two whole numbers of pixels in 1..{MAX_SIZE}; got {size!r}",
                       code=Code.BAD_ARGUMENT)
    return int(w), int(h)


def _checked_time(frame, seconds) -> tuple[int, float | None]:
    if not isinstance(frame, numbers.Integral) or isinstance(frame, bool):
        raise MreError(f"frame must be a whole number, got {frame!r} ({type(frame).__name__}); a time between "
                       "frames is seconds=...", code=Code.BAD_ARGUMENT)
    if seconds is not None and (not isinstance(seconds, numbers.Real) or not math.isfinite(seconds)):
        raise MreError(f"seconds must be a finite number, got {seconds!r}", code=Code.BAD_ARGUMENT)
    return int(frame), (None if seconds is None else float(seconds))


def _close_dropped(scheduler: Scheduler, gpu: GPU, name: str) -> None:
    """What a collected session that was never closed holds, freed where its context can be made
    current (on its own thread; elsewhere it is left, as freeing would need another thread's
    context), with a ``ResourceWarning`` as Python's own files give."""
    warnings.warn(f"the session of {name} was not closed (use `with` or close())", ResourceWarning, stacklevel=1)
    if getattr(gpu, "thread", None) not in (None, threading.get_ident()):
        return
    with made_current(gpu.ctx):
        scheduler.close()


def _gpu(backend: str, device: int | None, context) -> GPU:
    if context is None:
        return get_gpu(backend, device)
    if device is not None or backend != "auto":
        raise MreError("give either a context or a backend/device, not both", code=Code.BAD_ARGUMENT)
    return gpu_for_context(context)


def _split_target(target: str) -> tuple[str, str]:
    node, dot, pin = target.rpartition(".")
    if not dot or not node or not pin:
        raise MreError(Diagnostic(f"'{target}': name a pin as NODE.PIN"))
    return node, pin


def open_patch(path: str | Path, **kwargs) -> Session:
    """Open a patch file: ``open_patch("patch.yaml", size=(640, 360), plugins=["my_nodes"])``."""
    return Session.open(path, **kwargs)
