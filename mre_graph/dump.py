"""``--dump DIR``: every evaluated node's texture outputs as EXR plus a PNG preview, a
contact sheet of all of them in evaluation order, and ``steps.png``: the patch's own
outputs side by side in the order the patch lists them (for patches/mre.yaml, the seed's
step-by-step sheet: MRT buffers, SSAO + cube map, fog, DoF, glare, tone map, FXAA)."""
from __future__ import annotations

import contextlib
import math
from pathlib import Path

import numpy as np

from .gl.textures import Texture
from .files import AtomicGroup, atomic_path, writing
from .imageio import to_8bit, write_exr

THUMB = 256


def preview(pixels: np.ndarray, encoding: str) -> np.ndarray:
    """8-bit RGB preview: HDR colour exposed so that its 99th luminance percentile is white and
    sRGB-encoded, display colour as it is, data (positions, normals) range-normalised."""
    rgb = pixels[..., :3] if pixels.shape[2] >= 3 else np.repeat(pixels[..., :1], 3, axis=2)
    if pixels.shape[2] == 2:
        rgb = np.concatenate([pixels, np.zeros_like(pixels[..., :1])], axis=2)
    if encoding == "linear":
        luma = rgb @ np.array([0.2126, 0.7152, 0.0722], np.float32)
        finite = luma[np.isfinite(luma) & (luma > 0)]
        white = float(np.percentile(finite, 99)) if finite.size else 1.0
        rgb = rgb / max(white, 1e-30)
    if encoding == "data":
        finite = rgb[np.isfinite(rgb)]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        rgb = (rgb - lo) / (hi - lo) if hi > lo else np.zeros_like(rgb)
        encoding = "display"
    return to_8bit(rgb, encoding, dither=False)


class Dumper:
    """Collects node outputs as they are evaluated (``scheduler.observer``); ``steps`` names the
    patch outputs for the steps sheet (output name -> (node, pin)).

    The files are written to temporaries and renamed into place together by :meth:`contact_sheet`
    (the last step), or deleted by :meth:`discard` (a failed frame leaves no partial dump, and
    the files of an earlier dump of that name stay as they were)."""

    def __init__(self, folder: Path, steps: dict[str, tuple[str, str]] | None = None):
        self.folder = folder
        self.entries: list[tuple[str, np.ndarray]] = []
        self.steps = {target: name for name, target in (steps or {}).items()}
        self.step_images: dict[str, np.ndarray] = {}
        self.group = AtomicGroup()
        self.created: list[Path] = []  # the folders make_folder created, deepest first

    def make_folder(self) -> None:
        """Create the folder (and its missing parents), remembering which for :meth:`discard`."""
        self.created = [p for p in (self.folder, *self.folder.parents) if not p.exists()]
        with writing(self.folder):
            self.folder.mkdir(parents=True, exist_ok=True)

    def discard(self) -> None:
        """Delete what this dump wrote: its temporaries, and the folders it created if empty."""
        self.group.discard()
        for folder in self.created:
            with contextlib.suppress(OSError):
                folder.rmdir()
        self.created = []

    def __call__(self, node_id: str, outputs: dict[str, list]) -> None:
        for pin, spread in outputs.items():
            for i, value in enumerate(spread):
                if not isinstance(value, Texture):
                    continue
                label = f"{node_id}.{pin}" + (f"[{i}]" if len(spread) > 1 else "")
                stem = f"{len(self.entries):03d}_" + label.replace("/", "__").replace("[", "_").replace("]", "")
                pixels = value.read()
                target = self.folder / f"{stem}.exr"
                with writing(target):
                    write_exr(self.group.temp(target), pixels, half=value.format.dtype != "f4", atomic=False)
                thumb = preview(pixels, value.encoding)
                save_png(self.folder / f"{stem}.png", thumb, self.group)
                self.entries.append((label, thumb))
                if (node_id, pin) in self.steps and i == 0:
                    self.step_images[self.steps[(node_id, pin)]] = thumb

    def contact_sheet(self) -> Path | None:
        """``contact_sheet.png`` (everything, in evaluation order) and, for a patch of several
        texture outputs, ``steps.png`` (them, in its order); returns the first. Then every file
        of the dump is renamed into place."""
        if not self.entries:
            self.group.commit()
            return None
        order = [name for name in self.steps.values() if name in self.step_images]
        order = order[1:] + order[:1]  # the first output (the final image) ends the sheet
        if len(order) > 1:  # one output is no sequence of steps
            _save_sheet(self.folder / "steps.png", [(n, self.step_images[n]) for n in order], columns=4,
                        group=self.group)
        sheet = _save_sheet(self.folder / "contact_sheet.png",
                            [(f"{k}: {label}", thumb) for k, (label, thumb) in enumerate(self.entries)],
                            group=self.group)
        with writing(self.folder):
            self.group.commit()
        return sheet


@contextlib.contextmanager
def _target(path: Path, group: AtomicGroup | None):
    """Where a file is written: a temporary of ``group`` (renamed with the others), else a
    temporary of its own renamed into place; an OSError names ``path``."""
    if group is None:
        with atomic_path(path) as tmp:
            yield tmp
    else:
        with writing(path):
            yield group.temp(path)


def _save_sheet(path: Path, entries: list[tuple[str, np.ndarray]], columns: int | None = None,
                group: AtomicGroup | None = None) -> Path:
    """A grid of labelled previews."""
    from PIL import Image, ImageDraw

    cols = columns or math.ceil(math.sqrt(len(entries)))
    cols = min(cols, len(entries))
    rows = math.ceil(len(entries) / cols)
    label_h = 14
    sheet = Image.new("RGB", (cols * (THUMB + 8) + 8, rows * (THUMB + label_h + 8) + 8), (32, 32, 32))
    draw = ImageDraw.Draw(sheet)
    for k, (label, pixels) in enumerate(entries):
        image = Image.fromarray(pixels)
        image.thumbnail((THUMB, THUMB), Image.Resampling.BOX)
        x = 8 + (k % cols) * (THUMB + 8)
        y = 8 + (k // cols) * (THUMB + label_h + 8)
        sheet.paste(image, (x + (THUMB - image.width) // 2, y + (THUMB - image.height) // 2))
        draw.text((x, y + THUMB + 2), label[:40], fill=(230, 230, 230))
    with _target(path, group) as tmp:
        sheet.save(tmp, format="PNG")
    return path


def save_png(path: Path, pixels: np.ndarray, group: AtomicGroup | None = None) -> None:
    from PIL import Image

    with _target(path, group) as tmp:
        Image.fromarray(pixels).save(tmp, format="PNG")
