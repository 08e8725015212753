"""Luminance (the log-average of an HDR image, reduced on the GPU) and Adaptation (eye adaptation)."""
from __future__ import annotations

import math

import numpy as np

from mre_graph import Input, Node, Output, PinError, TextureSpec

LUMA_WEIGHTS = (0.2126, 0.7152, 0.0722)  # linear Rec. 709 / sRGB primaries: the Y row of RGB -> XYZ
BLOCK = 8  # each reduction pass merges BLOCK x BLOCK texels


def reduction_sizes(size: tuple[int, int], block: int = BLOCK) -> list[tuple[int, int]]:
    """The level sizes of the reduction chain from ``size`` down to 1x1 (at least one level)."""
    w, h = size
    sizes = []
    while True:
        w, h = -(-w // block), -(-h // block)
        sizes.append((w, h))
        if (w, h) == (1, 1):
            return sizes


def block_statistics(blocks: np.ndarray, epsilon: float) -> tuple[float, float, float, float]:
    """Merge level texels (mean log, count, min, max) on the CPU, as the reduction passes do."""
    blocks = blocks.reshape(-1, 4).astype(np.float64)
    blocks = blocks[blocks[:, 1] > 0]
    count = float(blocks[:, 1].sum())
    if count == 0.0:
        return math.log(epsilon), 0.0, 0.0, 0.0
    mean = float((blocks[:, 0] * blocks[:, 1]).sum() / count)
    return mean, count, float(blocks[:, 2].min()), float(blocks[:, 3].max())


def percentile_mean(blocks: np.ndarray, low: float, high: float, epsilon: float) -> float:
    """Mean log luminance of the blocks between the ``low`` and ``high`` quantiles (0..1) of
    block log-averages, each block weighted by its pixel count (the part of a block straddling
    a cut counts by the fraction inside)."""
    blocks = blocks.reshape(-1, 4).astype(np.float64)
    blocks = blocks[blocks[:, 1] > 0]
    if blocks.size == 0:
        return math.log(epsilon)
    order = np.argsort(blocks[:, 0], kind="stable")
    logs, counts = blocks[order, 0], blocks[order, 1]
    total = counts.sum()
    start = np.concatenate(([0.0], np.cumsum(counts)[:-1])) / total
    end = start + counts / total
    inside = np.clip(np.minimum(end, high) - np.maximum(start, low), 0.0, None)
    if inside.sum() <= 0.0:  # low == high: the block at that quantile
        index = min(np.searchsorted(end, low, side="right"), len(logs) - 1)
        return float(logs[index])
    return float((logs * inside).sum() / inside.sum())


class Luminance(Node):
    """The log-average (geometric mean) luminance of an HDR image as a 1x1 texture, reduced on the GPU.

    Luminance is L = 0.2126 R + 0.7152 G + 0.0722 B (linear Rec. 709 / sRGB primaries); the
    average is exp(mean(log(max(L, 0) + epsilon))) over the pixels whose L is finite (NaN
    and infinite pixels are skipped; an image without a finite pixel averages to epsilon,
    as black does). Each pass of the chain merges 8x8 blocks carrying (mean log, pixel
    count, min, max), so partial blocks at odd sizes weigh exactly what they hold: exact
    for every size. Nothing is read back: the output stays on the GPU.

    ``percentile`` (Unity's auto-exposure filtering): the average of the 8x8-block log
    averages between the ``low`` and ``high`` quantiles, weighted by pixel count; the
    blocks are read back and sorted on the CPU, so this mode stalls the GPU pipeline.
    """

    category = "Analysis"
    input = Input("texture", doc="linear HDR image")
    epsilon = Input("float", 1e-4, min=1e-12, max=1.0, doc="added to L before the log (the average of black)")
    mode = Input("enum", "log_average", choices=("log_average", "percentile"),
                 doc="log_average: all finite pixels, on the GPU; percentile: between the cuts (reads back)")
    low = Input("float", 0.5, min=0.0, max=1.0, doc="percentile: lower cut, a fraction of the pixels")
    high = Input("float", 0.95, min=0.0, max=1.0, doc="percentile: upper cut, a fraction of the pixels")
    output = Output("texture", doc="1x1 RGBA32F: r = g = b = the average luminance, a = 1")
    stats = Output("texture", doc="1x1 RGBA32F: mean of log(L + epsilon), finite pixel count, min L, max L "
                                  "(over all finite pixels, whatever the mode)")

    def declare(self, env, **pins):
        return {"output": TextureSpec((1, 1), "rgba32f"), "stats": TextureSpec((1, 1), "rgba32f", "data")}

    def evaluate(self, ctx, input, epsilon, mode, low, high):
        if low > high:
            raise ctx.error("low", f"low ({low}) must not exceed high ({high})")
        if mode == "percentile":
            return self._percentile(ctx, input, epsilon, low, high)
        level, sizes = input, reduction_sizes(input.size)
        for i, size in enumerate(sizes):
            final = i == len(sizes) - 1
            stats = ctx.wants("stats") and final
            outputs = [ctx.texture(size, "rgba32f", "linear" if final else "data")]
            if stats:
                outputs.append(ctx.texture(size, "rgba32f", "data"))
            try:
                ctx.run_pass("luminance_reduce.glsl", outputs, inputs={"src": level}, uniforms={"epsilon": epsilon},
                             defines={"BLOCK": BLOCK, "FROM_IMAGE": i == 0, "FINAL": final, "STATS": stats})
            finally:
                if level is not input:
                    level.release()
            level = outputs[0]
        result = {"output": outputs[0]}
        if len(outputs) == 2:
            result["stats"] = outputs[1]
        return result

    def _percentile(self, ctx, input, epsilon, low, high):
        blocks_tex = ctx.texture(reduction_sizes(input.size)[0], "rgba32f", "data")
        try:
            ctx.run_pass("luminance_reduce.glsl", blocks_tex, inputs={"src": input}, uniforms={"epsilon": epsilon},
                         defines={"BLOCK": BLOCK, "FROM_IMAGE": True, "FINAL": False, "STATS": False})
            blocks = blocks_tex.read()
        finally:
            blocks_tex.release()
        average = math.exp(percentile_mean(blocks, low, high, epsilon))
        result = {"output": ctx.upload(np.array([[[average, average, average, 1.0]]]), "rgba32f")}
        if ctx.wants("stats"):
            stats = np.array(block_statistics(blocks, epsilon)).reshape(1, 1, 4)
            result["stats"] = ctx.upload(stats, "rgba32f", "data")
        return result


def adaptation_rate(speed: float, dt: float) -> float:
    """The fraction of the way to the target covered in dt seconds: 1 - exp(-dt * speed)."""
    return -math.expm1(-speed * dt)


def adapt(target: float, previous: float, rate_up: float, rate_down: float, lo: float, hi: float) -> float:
    """One adaptation step in float64, exactly as adaptation.glsl does it on a 1x1 texture."""
    first = not (math.isfinite(previous) and previous >= 0.0)
    if not math.isfinite(target):
        target = lo if first else previous
    target = min(max(target, lo), hi)
    if first:
        return target
    previous = min(max(previous, lo), hi)
    return previous + (target - previous) * (rate_up if target > previous else rate_down)


class Adaptation(Node):
    """Eye adaptation: last frame's luminance moves towards this frame's, independent of the frame rate.

    L = P + (T - P) * (1 - exp(-dt * speed)), with ``speed_up`` when the target T is
    brighter than last frame's P and ``speed_down`` when darker; dt = 1 / the patch's fps
    unless ``dt`` says otherwise; T and L are kept within [minimum, maximum]. The state
    is carried by a FrameDelay: link this node's output into a FrameDelay with
    ``initial: -1`` and its output back into ``previous``; a negative (or non-finite)
    previous value marks the first frame, where L = T. A non-finite target holds the
    previous value.

    The output follows the target's type: a float target (Luminance -> Pipet -> Split,
    the seed's read-back path) gives a float; a 1x1 texture target (Luminance's output,
    value in .r) gives a 1x1 RGBA32F texture (r = g = b = L, a = 1) from one tiny pass,
    and nothing is read back.
    """

    category = "Analysis"
    recurrent_input = "previous"
    target = Input("any", 0.18, doc="this frame's average luminance: a float, or a 1x1 texture (value in .r)")
    previous = Input("any", -1.0, doc="last frame's output (a FrameDelay of this node's output, initial -1); "
                                      "negative: no previous frame")
    speed_up = Input("float", 3.0, min=0.0, max=1000.0, doc="adaptation speed in 1/s when the target is brighter")
    speed_down = Input("float", 1.0, min=0.0, max=1000.0, doc="adaptation speed in 1/s when the target is darker")
    minimum = Input("float", 1e-3, min=0.0, max=1e9, doc="lowest adapted luminance")
    maximum = Input("float", 1e4, min=0.0, max=1e9, doc="highest adapted luminance")
    dt = Input("float", -1.0, min=-1.0, max=3600.0, doc="seconds per frame (negative: 1 / the patch's fps)")
    output = Output("any", like="target", doc="adapted luminance: a float, or a 1x1 RGBA32F texture")

    def declare(self, env, **pins):
        return {"output": TextureSpec((1, 1), "rgba32f") if env.linked_on_gpu("target") else None}

    def evaluate(self, ctx, target, previous, speed_up, speed_down, minimum, maximum, dt):
        if not ctx.linked_on_gpu("target"):
            return self.step(ctx.fps, target, previous, speed_up, speed_down, minimum, maximum, dt)
        rate_up, rate_down = self._rates(ctx.fps, speed_up, speed_down, minimum, maximum, dt)
        return self._texture(ctx, target, previous, rate_up, rate_down, minimum, maximum)

    def step(self, fps, target, previous, speed_up, speed_down, minimum, maximum, dt):
        """The value path: one frame on numbers, in float64, with no GL context."""
        rate_up, rate_down = self._rates(fps, speed_up, speed_down, minimum, maximum, dt)
        if not _is_number(target):
            raise PinError("target", f"expected a number or a 1x1 texture, got {target!r}")
        if not _is_number(previous):
            raise PinError("previous", "a float target needs a float previous value (a FrameDelay of the output)")
        return adapt(float(target), float(previous), rate_up, rate_down, minimum, maximum)

    @staticmethod
    def _rates(fps, speed_up, speed_down, minimum, maximum, dt):
        if minimum > maximum:
            raise PinError("minimum", f"minimum ({minimum}) must not exceed maximum ({maximum})")
        dt = 1.0 / fps if dt < 0.0 else dt
        return adaptation_rate(speed_up, dt), adaptation_rate(speed_down, dt)

    def _texture(self, ctx, target, previous, rate_up, rate_down, minimum, maximum):
        is_texture = ctx.linked_on_gpu("previous")
        if not is_texture and not _is_number(previous):
            raise ctx.error("previous", f"expected a number or a 1x1 texture, got {previous!r}")
        out = ctx.texture((1, 1), "rgba32f")
        ctx.run_pass("adaptation.glsl", out,
                     inputs={"target": target, "previous": previous if is_texture else target},
                     uniforms={"hasPrevious": int(is_texture), "previousValue": -1.0 if is_texture else float(previous),
                               "rateUp": rate_up, "rateDown": rate_down, "minimum": minimum, "maximum": maximum})
        return out


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
