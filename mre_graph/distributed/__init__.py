"""Sequences beyond one GPU: a frame range rendered by Ray workers, identical to a serial run.

    from mre_graph.distributed import render_sequence
    report = render_sequence("patches/mre_orbit.yaml", range(0, 240), "frames/out_####.png", workers=4)

Needs the optional extra ``ray`` (``pip install '.[ray]'``). See docs/ray.md:
the modes (``exact``, ``preroll``), devices, failures.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

from ..errors import Code, MreError
from ..graph import build_graph
from ..patch import load_patch_file
from ..registry import build_registry
from .driver import MODES, Cluster, Progress, SequenceReport, render_frames
from .feedback import contraction, preroll_bound
from .worker import Fault, Job

DEFAULT_PREROLL = 30

__all__ = ["render_sequence", "render_frames", "sequence_targets", "Cluster", "SequenceReport", "Job", "Fault",
           "MODES", "DEFAULT_PREROLL", "contraction", "preroll_bound"]


def render_sequence(patch: str | Path, frames: range, out: str | Path, *, outputs: Sequence[str] | None = None,
                    size: tuple[int, int] | None = None, sets: Iterable[str] = (), plugins: Iterable[str | Path] = (),
                    backend: str = "auto", pass_mode: str = "auto", mode: str = "exact",
                    preroll: int = DEFAULT_PREROLL, cluster: Cluster = Cluster(), resume: bool = False,
                    progress: Progress | None = None, fault: Fault | None = None,
                    png_level: int | None = None, encode: str = "gpu") -> SequenceReport:
    """Render ``frames`` of a patch file on Ray and write them as ``mre render --frames`` names
    them from ``out`` (``out_####.png``, or ``#`` runs in the name; ``OUT_name`` per output
    when several are written). ``sets`` are ``NODE.PIN=VALUE`` assignments (``--set``).

    ``mode='exact'`` gives the files a serial run writes, bit for bit; ``'preroll'`` warms each
    chunk up over ``preroll`` frames. A Ray already initialised in this process is used as it
    is; otherwise ``cluster.address`` is joined (None: a local instance, started and stopped).
    ``png_level`` (None: 1 for a sequence, 6 for one frame) and ``encode`` (``gpu`` or ``cpu``)
    are ``mre render``'s ``--png-level`` and ``--encode``."""
    registry = build_registry(plugins)
    graph = build_graph(load_patch_file(patch), registry)
    wanted = tuple(outputs or list(graph.outputs)[:1])
    for name in wanted:
        if name not in graph.outputs:
            raise MreError(f"the patch has no output '{name}' (outputs: {', '.join(graph.outputs)})",
                           code=Code.UNKNOWN_OUTPUT)
        kind = graph.output_type(*graph.outputs[name]).name
        if kind not in ("texture", "any"):
            raise MreError(f"output '{name}' gives a {kind}, not an image (nothing was written)", code=Code.NOT_A_TEXTURE)
    from ..plan import make_plan
    job = Job(str(patch), wanted, size, tuple(sets), tuple(str(p) for p in plugins), backend, pass_mode,
              preroll=preroll, fault=fault, png_level=(1 if len(frames) > 1 else 6) if png_level is None else png_level,
              gpu_encode=encode == "gpu")
    return render_frames(job, graph, make_plan(graph, wanted), frames, sequence_targets(Path(out), wanted,
                         len(frames) > 1), mode, cluster, resume, progress)


def sequence_targets(out: Path, outputs: Sequence[str], sequence: bool):
    """Each frame's file per output, named as ``mre render`` names them."""
    from ..output.naming import frame_path, output_path

    def targets(frame: int) -> dict[str, Path]:
        return {name: frame_path(output_path(out, name, len(outputs) > 1), frame, sequence) for name in outputs}
    return targets

