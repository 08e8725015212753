"""IOBox-like constants, time sources and the FrameDelay that breaks feedback loops."""
from __future__ import annotations

import math

import numpy as np

from mre_graph import Input, Node, Output, Texture, TextureSpec


class Value(Node):
    """A number (or a spread of numbers), like vvvv's IOBox (Value)."""

    category = "Value"
    value = Input("float", 0.0, doc="the number")
    output = Output("float")

    def evaluate(self, ctx, value):
        return value


class Math(Node):
    """Arithmetic on two numbers (spreads slice by slice), like vvvv's + - * / (Value) nodes."""

    category = "Value"
    a = Input("float", 0.0)
    b = Input("float", 0.0)
    op = Input("enum", "add", choices=("add", "subtract", "multiply", "divide", "min", "max", "power", "sin", "cos"),
               doc="power uses |a|; sin and cos take a in cycles (1 = a full turn, as vvvv's Sine) and "
                   "ignore b; results that are not finite (x/0, overflow) give 0")
    output = Output("float")

    def evaluate(self, ctx, a, b, op):
        try:
            result = _OPS[op](a, b)
        except (OverflowError, ValueError, ZeroDivisionError):
            result = math.inf
        return result if math.isfinite(result) else 0.0


_OPS = {"add": lambda a, b: a + b, "subtract": lambda a, b: a - b, "multiply": lambda a, b: a * b,
        "divide": lambda a, b: a / b, "min": min, "max": max, "power": lambda a, b: math.pow(abs(a), b),
        "sin": lambda a, b: math.sin(2.0 * math.pi * a), "cos": lambda a, b: math.cos(2.0 * math.pi * a)}


class Vector(Node):
    """Joins components into vectors: x, y, z, w -> vec2, vec3, vec4."""

    category = "Value"
    x = Input("float", 0.0)
    y = Input("float", 0.0)
    z = Input("float", 0.0)
    w = Input("float", 0.0)
    xy = Output("vec2")
    xyz = Output("vec3")
    xyzw = Output("vec4")

    def evaluate(self, ctx, x, y, z, w):
        return {"xy": (x, y), "xyz": (x, y, z), "xyzw": (x, y, z, w)}


class Split(Node):
    """Splits a vector into its components, vec4 -> x, y, z, w (the opposite of Vector).

    Feeds one channel of a Pipet's colour into a float pin; colours link in as r, g, b, a."""

    category = "Value"
    input = Input("vec4", (0.0, 0.0, 0.0, 0.0), doc="the vector (a spread splits slice by slice)")
    x = Output("float", doc="first component (r)")
    y = Output("float", doc="second component (g)")
    z = Output("float", doc="third component (b)")
    w = Output("float", doc="fourth component (a)")

    def evaluate(self, ctx, input):
        x, y, z, w = input
        return {"x": x, "y": y, "z": z, "w": w}


class Color(Node):
    """A linear RGBA colour scaled by an intensity (alpha is not scaled)."""

    category = "Value"
    color = Input("color", (1.0, 1.0, 1.0, 1.0), doc="linear RGBA, or '#rrggbb' (sRGB)")
    intensity = Input("float", 1.0, min=0.0, doc="multiplies r, g and b (HDR values allowed)")
    output = Output("color")

    def evaluate(self, ctx, color, intensity):
        r, g, b, a = color
        return (r * intensity, g * intensity, b * intensity, a)


class Time(Node):
    """The frame number and time in seconds (frame / fps unless the caller gives a time)."""

    category = "Animation"
    time_dependent = True
    speed = Input("float", 1.0, doc="seconds multiplier")
    offset = Input("float", 0.0, doc="seconds added after scaling")
    frame = Output("int")
    seconds = Output("float")

    def evaluate(self, ctx, speed, offset):
        return {"frame": ctx.frame, "seconds": ctx.time * speed + offset}


class LFO(Node):
    """A low-frequency oscillator in [0, 1], like vvvv's LFO: phase = time / period + phase."""

    category = "Animation"
    time_dependent = True
    period = Input("float", 1.0, min=1e-6, doc="seconds per cycle")
    phase = Input("float", 0.0, doc="phase offset in cycles")
    shape = Input("enum", "ramp", choices=("ramp", "sine", "triangle", "square"),
                  doc="ramp 0->1; sine 0.5-0.5cos; triangle 0->1->0; square 1 then 0")
    output = Output("float")
    cycles = Output("int", doc="completed cycles")

    def evaluate(self, ctx, period, phase, shape):
        position = ctx.time / period + phase
        x = position - math.floor(position)
        if shape == "sine":
            value = 0.5 - 0.5 * math.cos(2.0 * math.pi * x)
        elif shape == "triangle":
            value = 1.0 - abs(2.0 * x - 1.0)
        elif shape == "square":
            value = 1.0 if x < 0.5 else 0.0
        else:
            value = x
        return {"output": value, "cycles": int(math.floor(position))}


class FrameDelay(Node):
    """Last frame's value of its input: the way to close a feedback loop (as in vvvv).

    On the first frame it outputs ``initial``; a delayed texture starts as a 1x1
    texture filled with ``initial``.
    """

    category = "Flow"
    delayed_inputs = ("input",)
    delay_outputs = {"output": "input"}
    input = Input("any", None, doc="read at the end of the frame, output on the next")
    initial = Input("any", 0.0, spread=True, doc="output on the first frame")
    output = Output("any", like="input", spread=True)

    def __init__(self, node_id: str = ""):
        super().__init__(node_id)
        self.previous: list | None = None

    def declare(self, env, initial):
        if self.previous is not None:
            return {"output": [TextureSpec.of(v) for v in self.previous if isinstance(v, Texture)]}
        return {"output": [TextureSpec((1, 1), "rgba16f") for _ in initial] if env.linked_on_gpu("input") else None}

    def latch(self, input):
        new = [v.retain() if isinstance(v, Texture) else v for v in input]
        self._drop()
        self.previous = new

    def evaluate(self, ctx, initial):
        if self.previous is not None:
            return [v.retain() if isinstance(v, Texture) else v for v in self.previous]
        if ctx.linked_on_gpu("input"):
            return [_filled(ctx, v) for v in initial]
        return list(initial)

    def _drop(self):
        for v in self.previous or ():
            if isinstance(v, Texture):
                v.release()
        self.previous = None

    def release(self):
        self._drop()


def _filled(ctx, value) -> Texture:
    """A 1x1 texture holding ``value`` (a number fills all four channels; vectors pad alpha with 1)."""
    v = np.asarray(value, dtype=np.float32).reshape(-1)[:4]
    rgba = np.full(4, v[0] if v.size == 1 else 0.0, np.float32)
    if v.size > 1:
        rgba[:] = (0.0, 0.0, 0.0, 1.0)
        rgba[:v.size] = v
    return ctx.upload(rgba.reshape(1, 1, 4), "rgba16f")
