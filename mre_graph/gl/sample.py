"""How a pass samples a texture: the texture plus its sampler state."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from .textures import Texture

Filter = Literal["linear", "nearest", "mipmap", "linear-magnify-nearest", "mipmap-magnify-nearest"]
Wrap = Literal["clamp", "repeat", "mirror", "border"]


@dataclass(frozen=True)
class Sample:
    """A texture bound with an explicit sampler state (``inputs={"src": Sample(tex, "nearest")}``)."""

    texture: "Texture"
    filter: Filter = "linear"
    wrap: Wrap | tuple[Wrap, Wrap] = "clamp"  # one mode, or (s, t): across and up the texture
