"""``--dump DIR``: every evaluated node's texture outputs as EXR plus a PNG preview,
and a contact sheet of all of them in evaluation order."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .gl.textures import Texture
from .imageio import atomic_path, to_8bit, write_exr

THUMB = 256


def preview(pixels: np.ndarray, encoding: str) -> np.ndarray:
    """8-bit RGB preview: colour sRGB-encoded, data (positions, normals) range-normalised."""
    rgb = pixels[..., :3] if pixels.shape[2] >= 3 else np.repeat(pixels[..., :1], 3, axis=2)
    if pixels.shape[2] == 2:
        rgb = np.concatenate([pixels, np.zeros_like(pixels[..., :1])], axis=2)
    if encoding == "data":
        finite = rgb[np.isfinite(rgb)]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        rgb = (rgb - lo) / (hi - lo) if hi > lo else np.zeros_like(rgb)
        encoding = "display"
    return to_8bit(rgb, encoding, dither=False)


class Dumper:
    """Collects node outputs as they are evaluated (``scheduler.observer``)."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.entries: list[tuple[str, np.ndarray]] = []

    def __call__(self, node_id: str, outputs: dict[str, list]) -> None:
        for pin, spread in outputs.items():
            for i, value in enumerate(spread):
                if not isinstance(value, Texture):
                    continue
                label = f"{node_id}.{pin}" + (f"[{i}]" if len(spread) > 1 else "")
                stem = f"{len(self.entries):03d}_" + label.replace("/", "__").replace("[", "_").replace("]", "")
                pixels = value.read()
                write_exr(self.folder / f"{stem}.exr", pixels, half=value.format.dtype != "f4")
                thumb = preview(pixels, value.encoding)
                _save_png(self.folder / f"{stem}.png", thumb)
                self.entries.append((label, thumb))

    def contact_sheet(self) -> Path | None:
        """One image of all previews in evaluation order, labelled ``node.pin``."""
        if not self.entries:
            return None
        from PIL import Image, ImageDraw

        cols = math.ceil(math.sqrt(len(self.entries)))
        rows = math.ceil(len(self.entries) / cols)
        label_h = 14
        sheet = Image.new("RGB", (cols * (THUMB + 8) + 8, rows * (THUMB + label_h + 8) + 8), (32, 32, 32))
        draw = ImageDraw.Draw(sheet)
        for k, (label, pixels) in enumerate(self.entries):
            image = Image.fromarray(pixels)
            image.thumbnail((THUMB, THUMB), Image.Resampling.BOX)
            x = 8 + (k % cols) * (THUMB + 8)
            y = 8 + (k // cols) * (THUMB + label_h + 8)
            sheet.paste(image, (x + (THUMB - image.width) // 2, y + (THUMB - image.height) // 2))
            draw.text((x, y + THUMB + 2), f"{k}: {label}"[:40], fill=(230, 230, 230))
        path = self.folder / "contact_sheet.png"
        with atomic_path(path) as tmp:
            sheet.save(tmp, format="PNG")
        return path


def _save_png(path: Path, pixels: np.ndarray) -> None:
    from PIL import Image

    with atomic_path(path) as tmp:
        Image.fromarray(pixels).save(tmp, format="PNG")
