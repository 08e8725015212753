"""What an EXR stores of an image, and several outputs in one multi-layer EXR file.

Each image keeps its own type (half, or float for 32-bit textures). A depth buffer becomes one
float channel ``Z``, the distance along the view axis as compositors read it. A fourth channel
is stored by what it holds: ``A`` for opacity, ``GI`` for FillFront's GI flag (a channel of its
own, so that no reader takes it for opacity), nothing for the luma a tone mapper leaves for FXAA.

Where several outputs go to one ``.exr``, each is a pass of one view layer, with the names
Blender writes and reads (``ViewLayer.Color.R``, ``ViewLayer.Depth.Z``, ``ViewLayer.Normal.X``):
the layer is everything before the last dot, so Nuke, OpenImageIO and others read them alike.
Passes of another size than the first (a shadow map) cannot share its pixels: each is a part of
its own in the same file (a multi-part EXR, which Nuke and OpenImageIO read part by part).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ..image import Image
from ..imageio import exr_attributes, linear_depth

VIEW_LAYER = "ViewLayer"
_COLOUR = ("R", "G", "B", "A")
_VECTOR = ("X", "Y", "Z", "W")  # FillFront's position and normal buffers (meta["vector"])


@dataclass
class Layers:
    """The images of one multi-layer EXR file, by pass name, in order."""

    passes: dict[str, Image]


def pass_name(output: str, image: Image, taken: Mapping[str, object]) -> str:
    """The pass an output becomes: ``Depth`` for a depth buffer (the first), else the output's
    name with its first letter in upper case (``color`` -> ``Color``), unique in the file."""
    title = output[:1].upper() + output[1:]
    for name in (["Depth"] if image.format == "depth32f" else []) + [title]:
        if name not in taken:
            return name
    k = 2
    while f"{title}{k}" in taken:
        k += 1
    return f"{title}{k}"


def exr_channels(image: Image, prefix: str = "") -> dict[str, np.ndarray]:
    """The HxW channels an EXR stores of ``image``, named ``prefix`` + channel (see the module)."""
    if image.format == "depth32f":
        return {f"{prefix}Z": linear_depth(image.pixels, image.meta.get("projection"))[..., 0]}
    pixels = np.asarray(image.pixels)
    pixels = pixels[..., None] if pixels.ndim == 2 else pixels
    dtype = np.float32 if image.format.endswith("32f") else np.float16
    count = pixels.shape[2]
    if count == 1:
        names = ["Y"]
    else:
        names = list((_VECTOR if image.meta.get("vector") and prefix else _COLOUR)[:min(count, 4)])
        names += [f"C{i}" for i in range(4, count)]
        if count == 4 and image.alpha != "alpha":
            names[3] = "GI" if image.alpha == "gi" else ""  # the luma for FXAA is left out
    return {f"{prefix}{name}": pixels[..., i].astype(dtype) for i, name in enumerate(names) if name}


def layered_parts(layers: Layers) -> list[tuple[str, dict[str, np.ndarray]]]:
    """Every pass's channels under ``ViewLayer.PASS.``, as EXR parts: one part ``ViewLayer`` of
    the passes of the first pass's size (all of them, mostly: a single-part file, as Blender reads),
    then a part of its own for each pass of another size (a shadow map), named after the pass."""
    parts: list[tuple[str, dict[str, np.ndarray]]] = []
    size = None
    for name, image in layers.passes.items():
        channels = exr_channels(image, f"{VIEW_LAYER}.{name}.")
        shape = np.shape(next(iter(channels.values())))
        if size is None or shape == size:
            size = shape
            if not parts:
                parts.append((VIEW_LAYER, {}))
            parts[0][1].update(channels)
        else:
            parts.append((name, channels))
    return parts


def layered_attributes(layers: Layers) -> dict:
    """The header of a multi-layer file: each pass's attributes (software, chromaticities,
    frame, rate, camera), the first pass that has one giving it."""
    out: dict = {}
    for image in layers.passes.values():
        for key, value in exr_attributes(image).items():
            out.setdefault(key, value)
    return out
