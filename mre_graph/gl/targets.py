"""Render targets: colour textures (MRT) and an optional depth texture, drawn into together."""
from __future__ import annotations

from typing import Sequence

import moderngl

from ..errors import Code, MreError

from .textures import Texture


class RenderTarget:
    """A framebuffer over textures. The textures stay the caller's. Over pooled textures the
    framebuffer is the pool's, made once for those attachments and kept until one of them is
    destroyed; over others it is this target's own, released with :meth:`release` (the
    evaluation context does it after the node ran)."""

    def __init__(self, ctx: moderngl.Context, colors: Sequence[Texture], depth: Texture | None = None):
        self.colors = list(colors)
        self.depth = depth
        first = (self.colors or [depth])[0]
        try:
            pool = getattr(first, "_pool", None)
            shared = pool.framebuffer(self.colors, depth) if pool is not None else None
            self.fbo = shared if shared is not None else ctx.framebuffer(
                color_attachments=[t.gl for t in self.colors], depth_attachment=depth.gl if depth is not None else None)
        except moderngl.Error as exc:
            raise MreError(f"the device cannot render into {first.size[0]}x{first.size[1]} "
                           f"{first.format.name} textures: {exc}", code=Code.DEVICE_LIMIT) from None
        self.owned = shared is None
        if not self.owned:  # a kept framebuffer: the last user's viewport undone
            self.fbo.viewport = (0, 0, *first.size)

    @property
    def viewport(self) -> tuple[int, int, int, int]:
        """(x, y, width, height, from the bottom left): the rectangle later draws map clip space
        onto (a tile of an atlas); clipping to the view volume keeps them inside it (GL's rule).
        No scissor: its enable outlives the framebuffer in moderngl and would cut later clears."""
        return tuple(self.fbo.viewport)

    @viewport.setter
    def viewport(self, rect: tuple[int, int, int, int]) -> None:
        self.fbo.viewport = tuple(int(v) for v in rect)

    @property
    def size(self) -> tuple[int, int]:
        return (self.colors[0] if self.colors else self.depth).size

    def clear(self, color: Sequence[float] = (0.0, 0.0, 0.0, 0.0), depth: float = 1.0,
              only: Texture | None = None) -> None:
        """Clear every attachment (colour and depth), or only the colour texture ``only``."""
        if only is not None:
            only.framebuffer().clear(*color)
        else:
            self.fbo.clear(*color, depth=depth)

    def release(self) -> None:
        if self.owned:
            self.fbo.release()
