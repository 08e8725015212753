"""The node API (version 1): a node type is a small class with typed pins and ``evaluate``.

    class Exposure(Node):
        '''Scale an HDR image by 2**stops.'''
        category = "Filter"
        input = Input("texture", doc="HDR image")
        stops = Input("float", 0.0, min=-32, max=32, doc="exposure change in stops")
        output = Output("texture")

        def evaluate(self, ctx, input, stops):
            out = ctx.texture(input.size, input.format)
            ctx.run_pass("exposure.glsl", out, inputs={"src": input}, uniforms={"stops": stops})
            return out

``evaluate`` is called once per slice of the input spreads with one value per pin
(whole lists for pins declared ``spread=True``) and returns a dict of outputs, or
the value of the only output. It must be deterministic in its inputs, pins and
``ctx.frame``; nodes whose result depends on time set ``time_dependent = True``.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Mapping

from .errors import PinError
from .pins import Input, Output, PinSet

if TYPE_CHECKING:
    from .gl.gpu import GPU, Sample
    from .gl.textures import Format, Texture

API_VERSION = "1.0"


class Node:
    """Base class of every node type (built-in and plugin alike)."""

    type_name: ClassVar[str] = ""
    category: ClassVar[str] = "Misc"
    time_dependent: ClassVar[bool] = False
    delayed_inputs: ClassVar[tuple[str, ...]] = ()  # read on the next frame (FrameDelay)
    pins: ClassVar[PinSet] = PinSet()
    source: ClassVar[str] = ""  # where the registry found it

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "type_name" not in cls.__dict__ or not cls.__dict__["type_name"]:
            cls.type_name = cls.__name__
        pins = PinSet(dict(cls.pins.inputs), dict(cls.pins.outputs))
        for name, value in list(cls.__dict__.items()):
            if isinstance(value, Input):
                value.name = name
                pins.inputs[name] = value
            elif isinstance(value, Output):
                value.name = name
                pins.outputs[name] = value
        cls.pins = pins
        for name in cls.delayed_inputs:
            if name not in pins.inputs:
                raise TypeError(f"{cls.__name__}.delayed_inputs names unknown input '{name}'")

    def __init__(self, node_id: str = ""):
        self.id = node_id

    def evaluate(self, ctx: "EvalContext", **inputs: Any) -> Any:
        raise NotImplementedError(f"{type(self).__name__}.evaluate")

    def needs(self, ctx: "EvalContext", inputs: dict[str, list]) -> set[str]:
        """Which ``lazy`` inputs to evaluate this frame, given the other inputs' spreads
        (default: all). Lazy inputs not returned read None and their upstream does not run."""
        return {name for name, pin in self.pins.inputs.items() if pin.lazy}

    def latch(self, **delayed: list) -> None:
        """Called at the end of each frame with the spreads of ``delayed_inputs`` (FrameDelay)."""

    def release(self) -> None:
        """Free GL objects the node keeps between frames (pooled outputs are freed by the engine)."""

    @classmethod
    def doc(cls) -> str:
        import inspect
        return inspect.cleandoc(cls.__doc__ or "")

    @classmethod
    def summary(cls) -> str:
        """The first paragraph of the docstring, on one line."""
        return " ".join(cls.doc().split("\n\n")[0].split())


class EvalContext:
    """What a node may use while it evaluates: the GPU, frame/time, paths and errors."""

    def __init__(self, gpu: "GPU", node_id: str, base_dir: Path, frame: int, time: float, fps: float,
                 size: tuple[int, int], wanted: frozenset[str], files: set[Path], shader_base: Path | None = None,
                 linked_types: Mapping[str, str] | None = None, pass_mode: str | None = None):
        self.gpu = gpu
        self.node_id = node_id
        self.base_dir = base_dir
        self.frame = frame
        self.time = time
        self.fps = fps
        self.size = size
        self.wanted = wanted
        self.files = files
        self.shader_base = shader_base
        self.linked_types = linked_types or {}
        self.pass_mode = pass_mode or gpu.pass_mode

    @property
    def gl(self):
        """The moderngl context (for draws the pass helper does not cover)."""
        return self.gpu.ctx

    def linked_type(self, pin: str) -> str | None:
        """The type name of the output linked into ``pin`` (None when the pin holds a value)."""
        return self.linked_types.get(pin)

    def wants(self, output: str) -> bool:
        """Whether an output pin is consumed this frame (skip work for the others)."""
        return output in self.wanted

    def texture(self, size: tuple[int, int] | None = None, fmt: "str | Format" = "rgba16f",
                encoding: str = "linear") -> "Texture":
        """A pooled texture (the render size by default); hand it out as an output."""
        return self.gpu.texture(size or self.size, fmt, encoding)

    def upload(self, pixels, fmt: "str | Format" = "rgba32f", encoding: str = "linear") -> "Texture":
        """A pooled texture holding ``pixels`` (float HxWxC, top row first)."""
        return self.gpu.upload(pixels, fmt, encoding)

    def run_pass(self, shader: str | Path, outputs: "Texture | list[Texture]",
                 inputs: "Mapping[str, Texture | Sample] | None" = None,
                 uniforms: Mapping[str, Any] | None = None, defines: Mapping[str, Any] | None = None) -> None:
        """Run a full-screen pass (see :mod:`mre_graph.gl.passes`) into ``outputs``."""
        self.gpu.run_pass(shader, outputs, inputs, uniforms, defines, base=self.shader_base, mode=self.pass_mode)

    def path(self, value: str | Path) -> Path:
        """Resolve a file path relative to the patch and watch it for changes."""
        path = Path(value)
        if not path.is_absolute():
            path = self.base_dir / path
        path = path.resolve()
        self.files.add(path)
        return path

    def error(self, pin: str | None, message: str) -> PinError:
        """An error about one of this node's pins: ``raise ctx.error('path', 'not found')``."""
        return PinError(pin, message)
