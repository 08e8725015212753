"""The render loop of ``mre watch``: one session, one GL context, one thread.

On every change of a watched file the patch is reloaded (when the patch or one of
its modules changed) and the outputs are evaluated again: the scheduler re-runs only
the nodes whose pins, inputs or files changed. A failed reload or render prints its
problems and keeps the last good output on disk and on the page.
"""
from __future__ import annotations

import hashlib
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

from ..cache import Stamp, file_stamp
from ..edits import text_digest
from ..errors import Code, Diagnostic, MreError, sanitize
from ..files import atomic_group, is_temp, remove_stale_temps
from ..imageio import EXR_SUFFIXES
from ..output.naming import output_path, wanted_outputs
from ..output.writers import frame_files, write_files
from ..registry import Registry
from ..session import Session
from .buffers import Buffer, BufferCollector, BufferStore, gpu_previews
from .dumpdir import DumpFolder
from .hub import FrameRequests, NodeTime, Snapshot



# A file written again within its stamp's tick (mtime's granularity, a few ms on most file systems;
# more on some) and to the same size keeps its stamp: git calls such files "racy". For the files
# written this recently before an update, their content's digest is kept and compared as well
# (files up to RACY_BYTES: patches, modules, shaders; larger ones by their stamp alone).
RACY_NS = 2_000_000_000
RACY_BYTES = 4 << 20


def racy_digests(stamps: dict[Path, Stamp]) -> dict[Path, str | None]:
    """The digests of the files among ``stamps`` modified within RACY_NS of now."""
    now = time.time_ns()
    return {p: _digest(p) for p, (mtime, size) in stamps.items() if 0 <= size <= RACY_BYTES and now - mtime < RACY_NS}


def _digest(path: Path) -> str | None:
    try:
        return hashlib.blake2b(path.read_bytes(), digest_size=16).hexdigest()
    except OSError:
        return None

@dataclass
class WatchOptions:
    """What ``mre watch`` was asked for."""

    patch: Path
    outputs: list[str]  # output names to write ('all' for every one; empty: the first)
    out: Path | None  # where the first output goes (several: OUT_name.ext); None: write nothing
    dump: Path | None = None
    size: tuple[int, int] | None = None  # None: the patch's own (followed on reload)
    frame: int = 0
    backend: str = "auto"
    pass_mode: str = "auto"


class LivePatch:
    """A patch kept open: reload, re-render, write and publish on request."""

    def __init__(self, options: WatchOptions, registry: Registry,
                 publish: Callable[[Snapshot], None] | None = None,
                 echo: Callable[[str], None] | None = None, report: Callable[[str], None] | None = None,
                 frames: FrameRequests | None = None):
        self.options = options
        self.registry = registry
        self.publish = publish
        self.echo = echo or (lambda line: print(line, flush=True))
        self.report = report or (lambda line: print(line, file=sys.stderr, flush=True))
        self.session: Session | None = None
        self.frames = frames  # what the page's time controls ask for (None: no page)
        self._animated = False
        self.store = BufferStore()
        self.dump = DumpFolder(options.dump) if options.dump else None
        self.collect = publish is not None or self.dump is not None  # read back every buffer
        self.renders = 0
        self._rendered: deque[float] = deque(maxlen=240)  # when the last renders began (the realtime rate)
        self._playing = False
        self.version = 0
        self.errors: list[Diagnostic] = []
        self._reported: tuple[str, ...] = ()  # the problems the last failure printed
        self.good: Snapshot | None = None  # the last successful render's snapshot
        self._unwritten = False  # the outputs on disk are behind the last good render (a failure since)
        self.stamps: dict[Path, Stamp] = {}  # the watched files as the last update saw them
        self._racy: dict[Path, str | None] = {}  # of those, the ones written just before: their digest
        self._watched: frozenset[Path] = frozenset()
        self._sources: frozenset[Path] = frozenset()  # the patch and its modules
        self._ours = {p.resolve() for p in self._written_paths()}
        self._compute_watched()
        for folder in {p.parent for p in self._ours} | ({options.dump} if options.dump else set()):
            if folder.is_dir():
                remove_stale_temps(folder)

    # -- what to watch ----------------------------------------------------------------------------
    @property
    def failed(self) -> bool:
        return bool(self.errors)

    def watched(self) -> frozenset[Path]:
        """The patch, its module files, every file a node read or names in a pin, the shader files
        the nodes' programs came from, and the files the current problems name."""
        return self._watched

    def watched_dirs(self) -> frozenset[Path]:
        return frozenset(p.parent for p in self._watched)

    def relevant(self, path: str | Path, created: bool = False) -> bool:
        """Whether a changed path should wake the loop: a watched file; while a problem stands,
        also a file newly created in a watched folder (an image the patch names, say) that is
        still there, unless this loop wrote it (files only appended to, such as a log, and an
        editor's temporary files renamed away at once never count)."""
        path = Path(path)
        if path in self._watched:
            return True
        if not (created and self.failed) or path.parent not in self.watched_dirs():
            return False
        in_dump = self.dump is not None and path.parent == self.dump.folder
        return not in_dump and path not in self._ours and not is_temp(path) and path.is_file()

    def _compute_watched(self) -> None:
        patch = self.options.patch.resolve()
        sources = {patch}
        files: set[Path] = set()
        if self.session is not None:
            graph = self.session.graph
            for g in graph.nodes.values():
                if g.loc.file:
                    sources.add(Path(g.loc.file).resolve())
                for pin, decl in g.cls.pins.inputs.items():
                    if pin not in g.sources and pin in g.values:
                        files.update(Path(f) for f in decl.watched_files(g.values[pin]))
            for st in self.session.scheduler.states.values():
                files.update(Path(f) for f in st.files)
        for d in self.errors:
            if d.location is not None and d.location.file:
                files.add(Path(d.location.file))
        self._sources = frozenset(sources)
        self._watched = frozenset({p.resolve() for p in files} | sources) - self._ours

    def _recorded_stamps(self) -> dict[Path, Stamp]:
        found: dict[Path, Stamp] = {}
        if self.session is not None:
            for st in self.session.scheduler.states.values():
                found.update({Path(p).resolve(): s for p, s in st.files.items()})
        return found

    def changed(self) -> list[Path]:
        """Watched files whose stamp differs from what the last update saw, or whose content does
        where the stamp cannot tell (:func:`racy_digests`)."""
        now = time.time_ns()
        found = []
        for p in self._watched:
            stamp = file_stamp(p)
            if stamp != self.stamps.get(p):
                found.append(p)
            elif p in self._racy:
                if _digest(p) != self._racy[p]:
                    found.append(p)
                elif now - stamp[0] >= RACY_NS:  # past the stamp's tick: a later write changes the stamp
                    del self._racy[p]
        return found

    # -- updating -------------------------------------------------------------------------------
    def on_frame(self) -> None:
        """Render what the page asked for: the frame (the latest), when it is another than the
        current; in realtime play the next frame, at once again after it (the outputs are written
        when play stops, not every frame); with pin values held for the render (an orbit)."""
        if self.frames is None:
            return
        frame, held, live = self.frames.take(), self.frames.take_held(), self.frames.realtime
        if live and frame is None:
            frame = self.options.frame + 1
        moved = frame is not None and frame != self.options.frame
        if moved:
            self.options.frame = frame
        stopped = self._playing and not live
        self._playing = live
        changed = self._hold(held)  # applied whether or not the frame moved (an orbit during play)
        if moved or changed or stopped:
            self.update(reload=self.failed, write=not live)
        if live:
            self.frames.wake.set()  # the next frame as soon as this one is out

    def _hold(self, held: dict) -> bool:
        """Set the held pin values for the render (not in the file); whether one changed."""
        if self.session is None:
            return False
        changed = False
        for (node, pin), value in held.items():
            try:
                changed = self.session.set(f"{node}.{pin}", value) or changed
            except MreError as exc:  # a page's bad value: said once, the render goes on without it
                self.report(f"mre: error: {exc}")
        return changed

    def on_change(self, woken: bool = True) -> None:
        """Check the watched files (``woken``: a relevant change was reported; else a periodic
        check) and update when one changed, or, while a problem stands, when a file appeared."""
        changed = self.changed()
        if changed:
            self.update(reload=self.failed or any(p in self._sources for p in changed))
        elif woken and self.failed:
            self.update(reload=True)

    def update(self, reload: bool = True, write: bool = True) -> bool:
        """Reload (if asked) and render; print one line; returns whether it succeeded. The line
        comes once the watched files' stamps are taken: a save after it is always seen.
        ``write``: write the outputs (realtime play leaves them to the frame it stops on)."""
        self.renders += 1
        self._rendered.append(time.monotonic())
        before = {p: file_stamp(p) for p in self._watched}  # before anything is read
        racy = racy_digests(before)
        collector = BufferCollector(lambda textures: gpu_previews(self.session, textures))
        try:
            done = self._attempt(reload, collector)
        finally:
            collector.discard()
            self._compute_watched()
            recorded = self._recorded_stamps()
            self.stamps = {p: before.get(p) or recorded.get(p) or file_stamp(p) for p in self._watched}
            self._racy = {p: d for p, d in racy.items() if p in self.stamps}
        if done is None:
            self._report_failure()
            return False
        wanted, plan, stats, elapsed, images = done
        nodes = tuple(NodeTime(n, n in stats.ran, stats.times_ms.get(n)) for n in plan.order)
        first = self.good is None
        self.good = self._snapshot(self.session.graph.outputs[wanted[0]], nodes, elapsed, ())
        if self.publish:
            self.publish(self.good)  # the page first: writing the files takes longer than the render
        if not write:
            self._unwritten = self._unwritten or bool(stats.ran)
            return True  # realtime: one line a frame would flood the terminal
        if (stats.ran or first or self._unwritten) and not self._write_files(wanted, images):
            return False
        ran = ", ".join(stats.ran) if stats.ran else None
        self.echo(f"render {self.renders}: " + (f"ran {ran}" if ran else "nothing to re-run") + f" ({elapsed:.1f} ms)")
        return True

    def _attempt(self, reload: bool, collector: BufferCollector) -> tuple | None:
        """Reload, render, fill the buffer store and the dump folder: (wanted outputs, plan, stats, ms,
        images) or None with ``errors`` set. The output files are written by :meth:`update`, after
        the page has the render."""
        start = time.perf_counter()
        try:
            self._load(reload)
            wanted = self._wanted()
            self.session.scheduler.observer = collector if self.collect else None
            try:
                images = self.session.images(wanted, self.options.frame)
            finally:
                self.session.scheduler.observer = None
            elapsed = (time.perf_counter() - start) * 1e3
            stats = self.session.stats
            plan = self.session.scheduler.plan(tuple(wanted))
            self._animated = bool(plan.volatile)
            self.store.update(collector.take(), stats.ran, plan.order, collector.take_values())
            if self.dump and stats.ran:
                self.dump.write(self.store.ordered())
        except MreError as exc:
            self._keep_what_ran(collector)
            self.errors = list(exc.diagnostics)
            return None
        except OSError as exc:  # the disk refused the dump folder's files
            self._keep_what_ran(collector)
            self.errors = [_write_failed(exc)]
            return None
        self._unwritten = self._unwritten or bool(self.errors)  # a render after a failure writes again
        self.errors = []
        self._reported = ()
        return wanted, plan, stats, elapsed, images

    def _load(self, reload: bool) -> None:
        opts = self.options
        if self.session is None:
            self.session = Session.open(opts.patch, size=opts.size, registry=self.registry, backend=opts.backend,
                                        pass_mode=opts.pass_mode)
        elif reload:
            self.session.reload(opts.patch)
            if opts.size is None:
                self.session.size = tuple(self.session.graph.spec.settings.size)

    def _wanted(self) -> list[str]:
        out = self.options.out
        exr = out is not None and out.suffix.lower() in EXR_SUFFIXES
        return wanted_outputs(self.session, self.options.outputs, scene_linear=exr, clipped=out is not None and not exr)

    def _keep_what_ran(self, collector: BufferCollector) -> None:
        """Nodes that ran before a failure keep their new outputs in the cache: so must the store
        (they will not run again once the failure is fixed)."""
        try:
            self.store.merge(collector.take(), collector.take_values())
        except Exception:  # a read-back failing too: the next good render brings them
            collector.discard()

    def _report_failure(self) -> None:
        """Each problem on a line, then the render's line; the same problems as the failure just
        before (a save seen half-written, then whole) are not repeated."""
        lines = tuple(str(d) for d in self.errors)
        same = lines == self._reported
        self._reported = lines
        if not same:
            for line in lines:
                self.report(f"mre: error: {line}")
        count = f"{'the same ' if same else ''}{len(lines)} problem{'s' if len(lines) != 1 else ''}"
        kept = "kept the last good output" if self.good is not None else "nothing rendered yet"
        self.echo(f"render {self.renders}: failed ({count}); {kept}")
        if self.publish:
            base = self.good
            self.publish(self._snapshot(base.image if base else None, base.nodes if base else (),
                                        base.total_ms if base else 0.0, lines, buffers=base.buffers if base else ()))

    def _snapshot(self, image, nodes, total_ms: float, error: tuple[str, ...],
                  buffers: Iterable[Buffer] | None = None) -> Snapshot:
        self.version += 1
        if isinstance(image, tuple):
            image = f"{image[0]}.{image[1]}"
        buffers = tuple(self.store.ordered() if buffers is None else buffers)
        if image is not None and not any(b.name == image for b in buffers):
            image = next((b.name for b in buffers if b.name.startswith(image + "[")), image)
        fps = float(self.session.graph.spec.settings.fps) if self.session is not None else 30.0
        return Snapshot(self.version, self.renders, sanitize(self.options.patch.name, 200), image, buffers,
                        tuple(nodes), total_ms, error, self._source_digest(), self.store.values(),
                        self.options.frame, fps, self._animated, self._playing, self._rate())

    def _rate(self) -> float:
        """Renders a second over the last second, while realtime play is on."""
        if not self._playing or not self._rendered:
            return 0.0
        now = self._rendered[-1]
        recent = [t for t in self._rendered if now - t <= 1.0]
        return (len(recent) - 1) / (now - recent[0]) if now > recent[0] else 0.0

    def _source_digest(self) -> str:
        """The patch file's digest now (as the editor's), "" where it cannot be read."""
        try:
            return text_digest(self.options.patch.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError):
            return ""

    # -- outputs ---------------------------------------------------------------------------------
    def _written_paths(self) -> list[Path]:
        out = self.options.out
        if out is None:
            return []
        return list(dict.fromkeys([output_path(out, n, True) for n in self.options.outputs if n != "all"] + [out]))

    def _write_files(self, wanted: list[str], images: dict[str, list]) -> bool:
        """Write the render's outputs; False (the problem reported) where the disk refuses them."""
        try:
            self._write(wanted, images)
        except OSError as exc:
            self.errors = [_write_failed(exc)]
            self._unwritten = True
            self._report_failure()
            return False
        self._unwritten = False
        return True

    def _write(self, wanted: list[str], images: dict[str, list]) -> None:
        out = self.options.out
        if out is None:
            return
        several = len(wanted) > 1
        targets = {name: output_path(out, name, several) for name in wanted}
        self._ours |= {p.resolve() for p in targets.values()}
        with atomic_group() as group:  # the outputs of one render appear together
            write_files(frame_files({name: images[name] for name in wanted}, targets), group)

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None


def _write_failed(exc: OSError) -> Diagnostic:
    where = f"{exc.filename}: " if exc.filename else ""
    return Diagnostic(where + (exc.strerror or str(exc)), code=Code.WRITE_FAILED)
