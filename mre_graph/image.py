"""What a render gives back for a texture output: its pixels and how to encode them."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Image:
    """A texture output read back: pixels plus how to encode them for display.

    ``pixels`` are float32 HxWxC, top row first (float16 for half textures read back
    natively, for EXR writers), or, when ``quantised``, the uint8 pixels of a PNG: already
    display-encoded (sRGB, dithered), alpha dropped where it held luma or was opaque."""

    pixels: np.ndarray
    encoding: str  # linear | display | data
    format: str
    alpha: str = "alpha"  # what a fourth channel holds: "alpha" (opacity) or "luma" (for FXAA)
    quantised: bool = False
    # what the texture said of itself (FillFront's camera, a depth's projection), the frame and its rate
    meta: dict = field(default_factory=dict)

    def view(self) -> np.ndarray:
        """uint8 HxWx3 pixels for looking at (:func:`mre_graph.view.display_view`: colour as a PNG
        of it shows it, data remapped to its range, NaN magenta)."""
        from .view import display_view

        if self.quantised:
            rgb = self.pixels if self.pixels.ndim == 3 else self.pixels[..., None]
            return np.ascontiguousarray(np.repeat(rgb, 3, axis=2) if rgb.shape[2] == 1 else rgb[..., :3])
        return display_view(self.pixels if self.pixels.ndim == 3 else self.pixels[..., None], self.encoding)

    def _repr_png_(self) -> bytes:
        """Jupyter shows an image inline."""
        from .view import png_bytes

        return png_bytes(self.view())
