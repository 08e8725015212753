"""8-bit display encoding on the GPU: a texture becomes the bytes of a PNG's pixels in a buffer.

The compute pass ``shaders/encode_8bit.glsl`` applies the rules of the CPU reference
(:func:`mre_graph.imageio.to_8bit` and :func:`~mre_graph.imageio.png_channels`): NaN -> 0,
+inf -> 1, sRGB encoding of linear colour, the frame's dither (unbiased up to both ends); alpha
kept, dropped where it holds luma, and dropped after the read-back when every pixel is opaque
(the pass flags a translucent pixel). Only 1 byte a channel crosses the bus, rows already top
first, so the CPU does no per-pixel work before the PNG encoder.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import moderngl
import numpy as np

from ..errors import ShaderError
from ..imageio import frame_seed, png_channels
from ..resources import resource_dir
from .shaders import Assembly, ShaderLibrary
from .textures import Texture

SHADER = "encode_8bit.glsl"
LOCAL_SIZE = (8, 8)


@dataclass(frozen=True)
class Layout:
    """Where an encoded image lies in its buffer: rows of ``row_words`` words (the pixels'
    bytes, then padding), then the translucency flag word."""

    width: int
    height: int
    channels: int  # 1, 3 or 4: what the PNG stores (before an opaque alpha is dropped)

    @property
    def row_words(self) -> int:
        return math.ceil(self.width * self.channels / 4)

    @property
    def buffer_bytes(self) -> int:
        return (self.height * self.row_words + 1) * 4

    def pixels(self, raw: "bytes | np.ndarray") -> np.ndarray:
        """The uint8 pixels (HxWxC, top row first; a view of ``raw``) from a read-back of the
        buffer; an alpha channel the pass found opaque everywhere is dropped."""
        stride = self.row_words * 4
        rows = np.frombuffer(raw, np.uint8, count=self.height * stride).reshape(self.height, stride)
        data = rows[:, :self.width * self.channels].reshape(self.height, self.width, self.channels)
        if self.channels == 4:
            flag = int(np.frombuffer(raw, np.uint32, count=1, offset=self.height * stride)[0])
            if not flag & 1:
                return data[..., :3]
        return data


def supported(ctx: moderngl.Context, texture: Texture) -> bool:
    """Whether the GPU encodes this texture: compute shaders (GL 4.3) and a colour format."""
    return ctx.version_code >= 430 and not texture.format.depth


def remap_uniform(value_range) -> tuple[float, float]:
    """(lo, 1 / (hi - lo)) of a value range; (0, 1) leaves values as they are."""
    if value_range is None:
        return 0.0, 1.0
    lo, hi = (float(v) for v in value_range)
    return lo, 1.0 / (hi - lo)


class DisplayEncoder:
    """The compiled passes (one per PNG channel count), for one GL context."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self._programs: dict[int, moderngl.ComputeShader] = {}
        self.failure: str | None = None  # why the pass does not compile on this driver
        self.fold_failure: str | None = None  # why a folded pass did not

    def ready(self, layout: Layout) -> bool:
        """Whether the pass for this layout compiles here. If it does not (a driver the pass was
        never run on), that is said once, as a warning, and the CPU encodes instead."""
        if self.failure is not None:
            return False
        try:
            self._compiled(layout.channels)
        except ShaderError as exc:
            self.failure = str(exc)
            warnings.warn(f"the GPU 8-bit encoder does not compile on this driver ({exc}); PNG pixels are "
                          "encoded on the CPU", RuntimeWarning, stacklevel=2)
            return False
        return True

    def layout(self, texture: Texture, keep_alpha: bool) -> Layout:
        w, h = texture.size
        return Layout(w, h, png_channels(texture.format.components, keep_alpha))

    def encode(self, texture: Texture, buffer: moderngl.Buffer, layout: Layout, linear: bool, dither: bool,
               frame: int, value_range=None) -> None:
        """Queue the pass writing ``texture`` into ``buffer`` (at least ``layout.buffer_bytes``);
        ``value_range`` (lo, hi) of the colour channels maps to 0..1 (a normal's (-1, 1)). A pass
        still deferred into the texture (``texture.pending``) runs inside the encode instead."""
        flag_offset = layout.buffer_bytes - 4
        buffer.write(b"\0\0\0\0", offset=flag_offset)
        values = {"mre_enc_size": texture.size, "mre_enc_src_channels": texture.format.components,
                  "mre_enc_row_words": layout.row_words, "mre_enc_linear": linear, "mre_enc_dither": dither,
                  "mre_enc_frame_seed": frame_seed(frame), "mre_enc_remap": remap_uniform(value_range)}
        groups = (math.ceil(layout.row_words / LOCAL_SIZE[0]), math.ceil(layout.height / LOCAL_SIZE[1]))
        buffer.bind_to_storage_buffer(0)
        if texture.pending is not None and self._folded(texture, layout, values, groups):
            self.ctx.memory_barrier(moderngl.BUFFER_UPDATE_BARRIER_BIT | moderngl.SHADER_STORAGE_BARRIER_BIT)
            return
        program = self._compiled(layout.channels)
        self.ctx.clear_samplers(0, 1)  # a mip-mapping sampler left on unit 0 would make the texture incomplete
        texture.gl.use(location=0)
        for name, value in dict(values, mre_enc_src=0).items():
            if name in program:
                program[name].value = int(value) if isinstance(value, bool) else value
        program.run(*groups)
        self.ctx.memory_barrier(moderngl.BUFFER_UPDATE_BARRIER_BIT | moderngl.SHADER_STORAGE_BARRIER_BIT)

    def _folded(self, texture: Texture, layout: Layout, values: dict, groups: tuple[int, int]) -> bool:
        """Run the pass deferred into ``texture`` inside the encode; False (the pass then runs
        on its own first) where that program does not compile here."""
        try:
            texture.pending.encode(texture.size, layout.channels, values, groups)
        except ShaderError as exc:
            if self.fold_failure is None:
                self.fold_failure = str(exc)
                warnings.warn(f"a pass folded into the 8-bit encode does not compile on this driver ({exc}); it "
                              "runs on its own", RuntimeWarning, stacklevel=3)
            return False
        return True

    def _compiled(self, channels: int) -> moderngl.ComputeShader:
        program = self._programs.get(channels)
        if program is None:
            source = ShaderLibrary([resource_dir("shaders")]).load(SHADER)
            assembly = Assembly().generated(f"#version 430\n#define OUT_CHANNELS {channels}")
            assembly.source(source)
            try:
                program = self._programs[channels] = self.ctx.compute_shader(assembly.text)
            except moderngl.Error as exc:
                raise assembly.error(str(exc), "compute pass") from None
        return program

    def release(self) -> None:
        for program in self._programs.values():
            program.release()
        self._programs.clear()
