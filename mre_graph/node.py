"""The node API (version 2, :data:`API_VERSION`): a node type is a small class with typed pins and ``evaluate``.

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

from typing import TYPE_CHECKING, Any, ClassVar

from .pins import Input, Output, PinSet

if TYPE_CHECKING:
    from .checks import CheckEnv, Finding
    from .context import EvalContext
    from .declared import DeclareEnv

API_VERSION = "2.1"  # 2: nodes declare their texture outputs (declare); 2.1: EvalContext.copy_buffer


class Node:
    """Base class of every node type (built-in and plugin alike)."""

    type_name: ClassVar[str] = ""
    category: ClassVar[str] = "Misc"
    time_dependent: ClassVar[bool] = False
    # State across frames, declared so the engine can reason about it without knowing node types:
    delayed_inputs: ClassVar[tuple[str, ...]] = ()  # latched at the frame's end (``latch``), used next frame
    delay_outputs: ClassVar[dict[str, str]] = {}  # output -> the delayed input it gives back one frame late
    recurrent_input: ClassVar[str | None] = None  # fed this node's own last output (through a delay); with
    #   ``step``, the recurrence can be solved on values alone, without GL (``mre render --ray-mode exact``)
    pins: ClassVar[PinSet] = PinSet()
    source: ClassVar[str] = ""  # where the registry found it
    plugin: ClassVar[str | None] = None  # the plugin it came with (a package or folder name); None: built in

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
        for out, name in cls.delay_outputs.items():
            if out not in pins.outputs or name not in cls.delayed_inputs:
                raise TypeError(f"{cls.__name__}.delay_outputs: '{out}' must be an output and '{name}' a delayed input")
        if cls.recurrent_input is not None and cls.recurrent_input not in pins.inputs:
            raise TypeError(f"{cls.__name__}.recurrent_input names unknown input '{cls.recurrent_input}'")

    def __init__(self, node_id: str = ""):
        self.id = node_id

    def evaluate(self, ctx: "EvalContext", **inputs: Any) -> Any:
        raise NotImplementedError(f"{type(self).__name__}.evaluate")

    def declare(self, env: "DeclareEnv", **pins: Any) -> dict[str, Any]:
        """The size and format of each texture output, before ``evaluate`` runs: ``{output:
        TextureSpec}`` (a list of them for a spread output; None or absent: no texture). Called
        per slice with ``evaluate``'s pins, texture inputs read as their size, format and encoding
        (at plan time they are specs); ``env.size`` is the render size, ``env.like(tex, ...)``
        copies a spec. Every texture ``evaluate`` hands out must match its declaration
        (:mod:`mre_graph.declared`); nodes without texture outputs need not override this."""
        return {}

    def needs(self, ctx: "EvalContext", inputs: dict[str, list]) -> set[str]:
        """Which ``lazy`` inputs to evaluate this frame, given the other inputs' spreads
        (default: all). Lazy inputs not returned read None and their upstream does not run."""
        return {name for name, pin in self.pins.inputs.items() if pin.lazy}

    @classmethod
    def check(cls, values: dict[str, list], env: "CheckEnv") -> list["Finding"]:
        """Problems knowable without GL in the literal values set in the patch (``values``: pin ->
        resolved spread; linked and default pins are absent), for ``mre validate``. Pin types
        check their own values (a path pin's file exists); override this for what only the node
        knows (e.g. a shader name: ``mre_graph.checks.check_shader``). Default: none."""
        return []

    def latch(self, **delayed: list) -> None:
        """Called at the end of each frame with the spreads of ``delayed_inputs`` (FrameDelay)."""

    def step(self, fps: float, **inputs: Any) -> Any:
        """One frame of a ``recurrent_input`` node on plain values (numbers, no textures) and no GL
        context, returning what ``evaluate`` would; NotImplementedError: the node has no such path."""
        raise NotImplementedError(f"{type(self).__name__}.step")

    def release(self) -> None:
        """Free what the node keeps between frames itself. GL objects made through the context
        (textures, buffers, cube maps, cached objects) are freed by the engine."""

    @classmethod
    def doc(cls) -> str:
        import inspect
        return inspect.cleandoc(cls.__doc__ or "")

    @classmethod
    def summary(cls) -> str:
        """The first paragraph of the docstring, on one line (a reST ``::`` ends it as ``:``)."""
        text = " ".join(cls.doc().split("\n\n")[0].split())
        return text[:-1] if text.endswith("::") else text
