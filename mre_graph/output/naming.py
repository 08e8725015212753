"""Where outputs go: one file an output, frame numbers in names, which outputs a render writes."""
from __future__ import annotations

import re
from pathlib import Path

from ..errors import Code, MreError
from ..imageio import EXR_SUFFIXES


def frame_path(out: Path, frame: int, sequence: bool, digits: int = 0) -> Path:
    """Where a frame goes: ``#`` runs in the name are the frame number, else ``_####``. The number
    is padded to the run's length (4 for ``_####``), or to ``digits`` where that is more: a
    sequence's :func:`frame_digits`, the digits of its largest frame number, so that all its
    names have one width and sort in frame order (``f_09998.png`` .. ``f_10001.png``)."""
    name = out.name
    if "#" in name:
        return out.with_name(re.sub(r"#+", lambda m: f"{frame:0{max(len(m.group(0)), digits)}d}", name, count=1))
    if sequence:
        return out.with_name(f"{out.stem}_{frame:0{max(4, digits)}d}{out.suffix}")
    return out


def output_path(base: Path, name: str, several: bool) -> Path:
    """The file of output ``name``: ``base`` itself, or ``BASE_NAME.ext`` where several are written,
    except into an EXR, which holds them all (a pass each: :func:`~mre_graph.output.writers.frame_files`)."""
    if not several or base.suffix.lower() in EXR_SUFFIXES:
        return base
    return base.with_name(f"{base.stem}_{name}{base.suffix}")


def sequence_pattern(path: Path, digits: int) -> str:
    """The name of a sequence's frames with ``#`` for the number, as a summary shows it
    (``out_####.png``; ``f_#####.png`` for frames past 9999)."""
    name = path.name
    if "#" in name:
        return re.sub(r"#+", lambda m: "#" * max(len(m.group(0)), digits), name, count=1)
    width = max(4, digits)
    return frame_path(Path(name), 0, True, digits).name.replace("0" * width, "#" * width)


def frame_digits(frames: range) -> int:
    """The digits of the range's largest frame number: frame numbers in file and folder names are
    padded to it (or to 4, ``f_0007.png``, where that is more), so that every name of a sequence
    has one width and they sort in frame order (``--frames 9998:10001``: ``f_09998.png`` ..
    ``f_10001.png``)."""
    return max(len(str(abs(f))) for f in (frames[0], frames[-1])) if len(frames) else 1


def wanted_outputs(session, requested: list[str], scene_linear: bool = False, clipped: bool = False,
                   notes: list[str] | None = None) -> list[str]:
    """The outputs to write, checked before anything is written: the first output by default (with
    ``scene_linear``, for an EXR, the first that is not display-referred, where there is one),
    ``all`` for every output that gives images (value outputs, such as the default patch's
    ``luminance``, have no file to go to), or those named, each of which must give images.
    ``clipped``: the files hold values in [0, 1] (PNG, video), so outputs of unbounded data
    (positions) are refused where named and left out of ``all`` (a line in ``notes`` says so)."""
    names = session.outputs

    def pin(name: str):
        node, output = session.graph.outputs[name]
        return session.graph.nodes[node].cls.pins.outputs[output]

    def gives_images(name: str) -> bool:
        return session.graph.output_type(*session.graph.outputs[name]).name in ("texture", "any")

    if not requested and scene_linear:
        linear = [name for name in names if gives_images(name) and not pin(name).display]
        if linear:
            return linear[:1]
    if "all" in requested:
        wanted = [name for name in names if gives_images(name)]
        if not wanted:
            raise MreError(f"--output all: no output of this patch gives images (outputs: {', '.join(names)})",
                           code=Code.NOT_A_TEXTURE)
        if clipped:
            left_out = [name for name in wanted if pin(name).unbounded]
            wanted = [name for name in wanted if name not in left_out]
            if left_out and notes is not None:
                notes.append(f"--output all left out {', '.join(left_out)}: unbounded data (positions) would be "
                             f"clipped in these files; write them to an EXR (-o NAME.exr)")
        return wanted
    wanted = requested or names[:1]
    for name in wanted:
        if name not in names:
            raise MreError(f"the patch has no output '{name}' (outputs: {', '.join(names)})", code=Code.UNKNOWN_OUTPUT)
        if not gives_images(name):
            kind = session.graph.output_type(*session.graph.outputs[name]).name
            raise MreError(f"output '{name}' gives a {kind}, not an image: name texture outputs with --output "
                           f"(nothing was written)", code=Code.NOT_A_TEXTURE)
        if clipped and pin(name).unbounded:
            node, output = session.graph.outputs[name]
            raise MreError(f"output '{name}' ({node}.{output}) holds unbounded data (view-space positions) that a "
                           f"PNG or video would clip to 0..1: write it to an EXR (-o NAME.exr) (nothing was written)",
                           code=Code.UNBOUNDED_OUTPUT)
    return wanted
