"""Textures shrunk on the GPU for previews: the mean of each whole block of texels (a box filter,
blocks laid from the top-left corner), read back small."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .gpu import GPU
from .shaders import ShaderLibrary
from .textures import Texture, TexturePool, get_format


def shrink_step(size: tuple[int, int], longest: int) -> int:
    """The block side that brings the longer side of ``size`` to at most ``longest``."""
    return -(-max(size) // longest)


def shrink(gpu: GPU, pool: TexturePool, library: ShaderLibrary, texture: Texture, longest: int,
           mode: str = "fragment") -> np.ndarray | None:
    """``texture`` shrunk so that its longer side is at most ``longest``, as float32 HxWxC pixels
    (top row first, the texture's channels); None where it is that small already."""
    return shrink_all(gpu, pool, library, [texture], longest, mode)[0]


def shrink_all(gpu: GPU, pool: TexturePool, library: ShaderLibrary, textures: Sequence[Texture], longest: int,
               mode: str = "fragment") -> list[np.ndarray | None]:
    """Each texture shrunk as :func:`shrink` does: every pass issued first, then every small image
    read back, so that the GPU is waited for once, not once a texture."""
    program = None
    issued: list[Texture | None] = []
    try:
        for texture in textures:
            w, h = texture.size
            step = shrink_step(texture.size, longest)
            if step <= 1:
                issued.append(None)
                continue
            small = (w // step, h // step)
            if program is None:
                program = gpu.pass_program(library, "shrink.glsl", [get_format("rgba32f")], None, None, mode)
            target = pool.acquire(small, "rgba32f", "data")
            issued.append(target)
            gpu.run_pass(program, [target], {"src": texture}, {"step": step, "top": h - small[1] * step}, mode,
                         "shrink.glsl")
        return [None if target is None else np.ascontiguousarray(target.read()[..., :texture.format.components])
                for texture, target in zip(textures, issued)]
    finally:
        for target in issued:
            if target is not None:
                target.release()
