"""``mre watch --dump DIR``: the folder holds every buffer the outputs need, as ``NAME.exr``
(the values) and ``NAME.png`` (the preview ``mre render --dump`` makes), rewritten when its
node re-runs, plus ``contact_sheet.png``. Buffers that are gone lose their files."""
from __future__ import annotations

import contextlib
import os
from pathlib import Path

from ..dump import Dumper, save_png, preview
from ..imageio import write_exr
from .buffers import Buffer


def file_stem(name: str) -> str:
    """A buffer name as a file name (module paths and spread indices flattened)."""
    return name.replace("/", "__").replace("[", "_").replace("]", "")


class DumpFolder:
    def __init__(self, folder: Path):
        self.folder = folder.resolve()
        self._written: dict[str, tuple[int, object]] = {}  # name -> (serial, preview)

    def write(self, buffers: list[Buffer]) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        current = {b.name for b in buffers}
        for name in [n for n in self._written if n not in current]:
            for suffix in (".exr", ".png"):
                with contextlib.suppress(OSError):
                    os.unlink(self.folder / f"{file_stem(name)}{suffix}")
            del self._written[name]
        for b in buffers:
            seen = self._written.get(b.name)
            if seen is not None and seen[0] == b.serial:
                continue
            stem = file_stem(b.name)
            write_exr(self.folder / f"{stem}.exr", b.pixels, half=not b.format.endswith("32f"))
            thumb = preview(b.pixels, b.encoding)
            save_png(self.folder / f"{stem}.png", thumb)
            self._written[b.name] = (b.serial, thumb)
        sheet = Dumper(self.folder)
        sheet.entries = [(b.name, self._written[b.name][1]) for b in buffers]
        sheet.contact_sheet()
