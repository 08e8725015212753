"""Sequence throughput: frames written per second against the render-only rate.

    python benchmarks/bench_throughput.py [--size 1920x1080] [--frames 12] [--cases ...] [--out DIR]

Three sequences at 1920x1080, each rendered to files by the machinery of `mre render
--frames` (mre_graph.output.sequence: the read-back pipeline and the writer threads):

- `pattern`: an animated Pattern patch (noise re-exposed by an LFO each frame; its nodes
  take ~0.5 ms), so output is all there is: PNG and half EXR;
- `orbit`: patches/mre_orbit.yaml (the whole engine, the camera orbiting): PNG and half EXR;
- `gbuffer`: the same orbit's G-buffer (FillFront colour RGBA16F, position RGBA32F,
  normal RGBA16F) as a set of three EXR files a frame, the training-data case.

Pattern and orbit are also written as one MP4 (`-o NAME.mp4`: H.264, libx264 at its default
crf, encoded on its own thread beside the rendering), and its rate set against the default
PNG sequence's in a table of its own (the goal: >= 90 % of the PNG rate for the orbit), with
the encoder alone on the same rendered frames (no rendering) as its limit.

For each, in the same run and the same session (each row run --repeats times, interleaved with
the other rows, the fastest run kept: on a shared machine other work only slows a run down):

- **render only**: the frames evaluated and finished (glFinish), nothing read back;
- **today**: the loop `mre render` ran before the pipeline, reproduced here: a synchronous
  float32 read-back, NumPy sRGB + dither + quantisation (the old random-generator dither),
  PNG at zlib level 6 (or EXR through float32), written before the next frame renders;
- **CPU path, in the loop**: `--encode cpu --writers 0 --png-level 6` (the same work through
  the new code: the reference encoder, one frame at a time);
- **pipelined**: the defaults (`--encode gpu`, read-backs in flight, one writer thread per
  core, PNG level 1 for sequences); also at level 6 to separate the compression level;
- **encoder limit**: one frame's encoded pixels written again and again by the writer
  threads alone (no rendering): the most the encoders can do on this machine's cores.

Per row: frames/s (the fastest run, and the median), ms a frame, the split (render =
evaluation and queuing the read-backs, CPU wall time; read-back = waiting for and mapping
the buffers; encode = writer thread time per frame, which runs in parallel with the rest),
and the ratios to the render-only rate, to today and to the encoder limit.
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from fractions import Fraction
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent

from mre_graph.benchmark import Table, machine_info, machine_tag, write_report  # noqa: E402
from mre_graph.errors import MreError  # noqa: E402
from mre_graph.output.sequence import SequenceRender, WriteOptions  # noqa: E402
from mre_graph.files import atomic_group  # noqa: E402
from mre_graph.frames import FramePipeline  # noqa: E402
from mre_graph.imageio import linear_to_srgb, write_exr  # noqa: E402
from mre_graph.resources import resource_dir  # noqa: E402
from mre_graph.image import Image  # noqa: E402
from mre_graph.session import Session  # noqa: E402
from mre_graph.video.codecs import VideoSpec, choose  # noqa: E402
from mre_graph.video.writer import VideoWriter  # noqa: E402
from mre_graph.output.writers import FrameWriter, default_workers  # noqa: E402

PATTERN = """\
mre: 1
settings: {{size: [{w}, {h}], fps: 30}}
nodes:
  lfo: {{type: LFO, period: 2}}
  p: {{type: Pattern, kind: noise}}
  e: {{type: Exposure}}
links: [lfo.output -> e.stops, p.output -> e.input]
outputs: {{image: e.output}}
"""


def gbuffer_patch() -> str:
    """patches/mre_orbit.yaml with the engine's G-buffer as its outputs."""
    text = (resource_dir("patches") / "mre_orbit.yaml").read_text()
    head = text[:text.index("outputs:")]
    return head + "outputs:\n  color: engine.color\n  position: engine.position\n  normal: engine.normal\n"


# -- today's loop, as `mre render` ran it before the pipeline --------------------------------------
def legacy_to_8bit(pixels: np.ndarray, encoding: str, seed: int = 0) -> np.ndarray:
    """The old CPU quantiser (sRGB, TPDF dither from NumPy's generator, seed 0)."""
    pixels = np.nan_to_num(np.asarray(pixels, dtype=np.float64), nan=0.0, posinf=1.0, neginf=0.0)
    out = np.clip(pixels, 0.0, 1.0)
    if encoding == "linear":
        colour = min(out.shape[2], 3)
        out[..., :colour] = linear_to_srgb(out[..., :colour])
    scaled = out * 255.0
    rng = np.random.default_rng(seed)
    scaled = scaled + (rng.random(scaled.shape) - rng.random(scaled.shape))
    return np.clip(np.rint(scaled), 0, 255).astype(np.uint8)


def legacy_write(path: Path, image: Image) -> None:
    from PIL import Image as PILImage

    pixels = image.pixels
    if image.alpha != "alpha" and pixels.shape[2] == 4:
        pixels = pixels[..., :3]
    if path.suffix == ".exr":
        write_exr(path, pixels, half=image.format not in ("rgba32f", "rg32f", "r32f"), atomic=False)
        return
    if pixels.shape[2] == 2:
        pixels = np.concatenate([pixels, np.zeros_like(pixels[..., :1])], axis=2)
    if pixels.shape[2] == 4 and np.all(pixels[..., 3] >= 1.0):
        pixels = pixels[..., :3]
    data = legacy_to_8bit(pixels, image.encoding)
    mode = {1: "L", 3: "RGB", 4: "RGBA"}[data.shape[2]]
    PILImage.fromarray(data[..., 0] if mode == "L" else data, mode).save(path, format="PNG")


def today(session: Session, outputs: list[str], frames: range, folder: Path, suffix: str) -> dict:
    t0 = time.perf_counter()
    for frame in frames:
        images = session.images(outputs, frame)
        with atomic_group() as group:
            for name in outputs:
                legacy_write(group.temp(folder / f"{name}_{frame:04d}{suffix}"), images[name][0])
    return {"seconds": time.perf_counter() - t0}


# -- the cases -------------------------------------------------------------------------------------
def render_only(session: Session, outputs: list[str], frames: range) -> dict:
    t0 = time.perf_counter()
    for frame in frames:
        session.scheduler.evaluate(tuple(outputs), frame)
        session.scheduler.finish_frame()
        session.gpu.finish()
    return {"seconds": time.perf_counter() - t0}


def pipelined(session: Session, outputs: list[str], frames: range, folder: Path, suffix: str,
              options: WriteOptions) -> dict:
    def targets(f: int) -> dict[str, Path]:  # a video: every frame into one file
        return {n: folder / (f"{n}{suffix}" if options.video else f"{n}_{f:04d}{suffix}") for n in outputs}
    render = SequenceRender(session, outputs, frames, targets, options)
    render.run()
    n = max(render.encoded, 1)
    return {"seconds": render.elapsed, "render_ms": render.totals["render_ms"] / n,
            "readback_ms": render.totals["readback_ms"] / n, "encode_ms": render.totals["encode_ms"] / n,
            "bytes": sum(p.stat().st_size for p in folder.iterdir())}


def video_limit(session: Session, outputs: list[str], frames: range, folder: Path, suffix: str,
                spec: VideoSpec) -> dict:
    """The video encoder alone (its thread and the encoder's own), on the range's rendered frames
    held in memory: the most it can do on this machine's cores."""
    with FramePipeline(session, outputs, read="8bit") as pipeline:
        results = list(pipeline.run(frames))
    t0 = time.perf_counter()
    with VideoWriter(spec) as writer:
        for result in results:
            writer.submit(result.frame, {folder / f"limit_{n}{suffix}": result.images[n][0] for n in outputs})
    return {"seconds": time.perf_counter() - t0}


def encoder_limit(session: Session, outputs: list[str], frame: int, folder: Path, suffix: str, read: str,
                  png_level: int, count: int) -> dict:
    """The writer threads alone, writing one frame's encoded pixels ``count`` times."""
    with FramePipeline(session, outputs, read=read) as pipeline:
        result = (pipeline.submit(frame) + pipeline.drain())[0]
    files = {name: result.images[name][0] for name in outputs}
    t0 = time.perf_counter()
    with FrameWriter(png_level=png_level) as writer:
        for i in range(count):
            writer.submit(i, {folder / f"limit_{name}_{i:04d}{suffix}": files[name] for name in outputs})
    return {"seconds": time.perf_counter() - t0}


CASES = {
    "pattern": (lambda w, h: (PATTERN.format(w=w, h=h), None), ["image"], [".png", ".exr", ".mp4"]),
    "orbit": (lambda w, h: ((resource_dir("patches") / "mre_orbit.yaml").read_text(), (w, h)), ["image"],
              [".png", ".exr", ".mp4"]),
    "gbuffer": (lambda w, h: (gbuffer_patch(), (w, h)), ["color", "position", "normal"], [".exr"]),
}


try:
    MP4 = VideoSpec(choose(".mp4", None), Fraction(30))
    MP4_LABEL = f"pipelined, {MP4.describe()} on the encoder thread (default)"
except MreError:  # PyAV is an optional extra: without it the video rows are left out
    MP4, MP4_LABEL = None, ""
    print("bench_throughput: PyAV is not installed: no MP4 rows", file=sys.stderr)


def rows_for(suffix: str, workers: int) -> list[tuple[str, WriteOptions | None]]:
    """The paths timed for one output type (None: today's loop)."""
    read = "8bit" if suffix in (".png", ".mp4") else "native"
    if suffix == ".mp4":
        return [(MP4_LABEL, WriteOptions(read, None, video=MP4))]
    if suffix == ".png":
        return [("today (sync, NumPy, level 6)", None),
                ("CPU path in the loop (--encode cpu --writers 0 --png-level 6)",
                 WriteOptions(read, workers=0, png_level=6, gpu_encode=False)),
                (f"pipelined, GPU encode, level 6, {workers} writers", WriteOptions(read, None, 6)),
                (f"pipelined, GPU encode, level 1, {workers} writers (default)", WriteOptions(read, None, 1))]
    return [("today (sync, float32)", None), ("in the loop (--writers 0)", WriteOptions(read, workers=0)),
            (f"pipelined, {workers} writers (default)", WriteOptions(read, None))]


def measurements(session: Session, outputs: list[str], suffixes: list[str], workers: int) -> dict:
    """Every row's measurement: ``key -> run(frames, folder) -> result``."""
    runs = {("-", "render only"): lambda frames, folder: render_only(session, outputs, frames)}
    for suffix in suffixes:
        for label, options in rows_for(suffix, workers):
            if options is None:
                runs[(suffix, label)] = lambda frames, folder, s=suffix: today(session, outputs, frames, folder, s)
                continue
            runs[(suffix, label)] = lambda frames, folder, s=suffix, o=options: pipelined(
                session, outputs, frames, folder, s, o)
            if options.video:  # the encoder alone, on the rendered frames
                runs[(suffix, "limit", None)] = lambda frames, folder, s=suffix, o=options: video_limit(
                    session, outputs, frames, folder, s, o.video)
            elif options.workers is None:  # the writers alone, on one frame's pixels
                runs[(suffix, "limit", options.png_level)] = lambda frames, folder, s=suffix, o=options: \
                    encoder_limit(session, outputs, frames[0], folder, s, o.read, o.png_level, len(frames))
    return runs


def run_case(name: str, size: tuple[int, int], count: int, repeats: int, table: Table, levels: Table,
             video: Table, scratch: Path) -> None:
    make, outputs, suffixes = CASES[name]
    suffixes = [s for s in suffixes if s != ".mp4" or MP4 is not None]
    text, session_size = make(*size)
    session = Session.from_text(text, base_dir=resource_dir("patches"), size=session_size)
    workers = default_workers()
    first_frames = iter(range(2, 10 ** 6, count))  # every run renders frames of its own
    try:
        for f in range(2):  # warm-up: compile, first-frame caches (shadow map, sky)
            session.render(outputs, frame=f)
        rows = measurements(session, outputs, suffixes, workers)
        fps: dict[tuple, list[float]] = {key: [] for key in rows}
        best: dict[tuple, dict] = {}
        for i in range(repeats):  # interleaved, so that a busy moment of the machine hits every row
            for key, run in rows.items():
                first = next(first_frames)
                folder = scratch / f"{name}-{first}"
                folder.mkdir()
                result = run(range(first, first + count), folder)
                shutil.rmtree(folder)
                fps[key].append(count / result["seconds"])
                if key not in best or result["seconds"] < best[key]["seconds"]:
                    best[key] = result
                print(name, *key, f"{fps[key][-1]:.3g} frames/s", file=sys.stderr, flush=True)
        base = max(fps[("-", "render only")])
        table.add(name, "-", "render only", round(base, 3), round(statistics.median(fps[("-", "render only")]), 3),
                  round(1e3 / base, 1), "-", "-", "-", 1.0, "-", "-")
        for suffix in suffixes:
            today_fps = None
            for label, options in rows_for(suffix, workers):
                rate = max(fps[(suffix, label)])
                today_fps = today_fps or (rate if options is None else None)
                result = best[(suffix, label)]
                limit_key = (suffix, "limit", None if options.video else options.png_level) \
                    if options and options.workers is None else None
                table.add(name, suffix, label, round(rate, 3), round(statistics.median(fps[(suffix, label)]), 3),
                          round(1e3 / rate, 1),
                          *(round(result[k], 1) if k in result else "-" for k in ("render_ms", "readback_ms",
                                                                                  "encode_ms")),
                          round(base / rate, 2), round(rate / today_fps, 2) if today_fps else "-",
                          round(rate / max(fps[limit_key]), 2) if limit_key else "-")
            for key in [k for k in rows if k[0] == suffix and k[1] == "limit"]:
                rate = max(fps[key])
                what = {".png": f"{workers} writers alone, level {key[2]}", ".mp4": "the video encoder alone"}
                table.add(name, suffix, f"encoder limit: {what.get(suffix, f'{workers} writers alone')}",
                          round(rate, 3), round(statistics.median(fps[key]), 3), round(1e3 / rate, 1),
                          "-", "-", "-", "-", "-", "-")
        if ".mp4" in suffixes and ".png" in suffixes:
            video_against_png(name, fps, best, count, workers, video)
        if ".png" in suffixes:
            png_levels(session, outputs[0], levels, name)
    finally:
        session.close()


def video_against_png(name: str, fps: dict, best: dict, count: int, workers: int, table: Table) -> None:
    """The MP4 row against the default PNG sequence of the same run: rate and size."""
    png_label = rows_for(".png", workers)[-1][0]
    png, mp4 = max(fps[(".png", png_label)]), max(fps[(".mp4", MP4_LABEL)])
    render = max(fps[("-", "render only")])
    for what, key, rate in (("PNG sequence (default)", (".png", png_label), png), (MP4.describe(),
                                                                                   (".mp4", MP4_LABEL), mp4)):
        size = best[key].get("bytes")
        table.add(name, what, round(rate, 3), round(statistics.median(fps[key]), 3), round(rate / png, 3),
                  round(rate / render, 3), round(size / count / 2 ** 20, 3) if size else "-")


def png_levels(session: Session, output: str, table: Table, name: str) -> None:
    """One frame's PNG at each zlib level, by Pillow (a filter chosen per row) and by
    mre_graph.png (the Sub filter on every row): encode time (one thread) and size."""
    import io

    from PIL import Image as PILImage

    from mre_graph.png import write_png_stream

    pixels = np.ascontiguousarray(dict(session.frames([1], [output], read="8bit"))[1][output])
    encoders = {"Pillow": lambda buffer, level: PILImage.fromarray(pixels).save(buffer, format="PNG",
                                                                                 compress_level=level),
                "mre_graph.png": lambda buffer, level: write_png_stream(buffer, pixels, level)}
    for level in (0, 1, 3, 6, 9):
        row = [name, level]
        for encode in encoders.values():
            times, size = [], 0
            for _ in range(3):
                buffer = io.BytesIO()
                t0 = time.perf_counter()
                encode(buffer, level)
                times.append(time.perf_counter() - t0)
                size = buffer.tell()
            row += [round(1e3 * min(times), 1), round(size / 2 ** 20, 3)]
        table.add(*row)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--frames", type=int, default=12, help="frames a row for the pattern (default 12)")
    ap.add_argument("--scene-frames", type=int, help="frames a row for orbit and gbuffer (default: --frames; "
                                                      "3 on a software renderer)")
    ap.add_argument("--repeats", type=int, default=3, help="runs of each row, interleaved; the fastest is kept")
    ap.add_argument("--scene-repeats", type=int, help="runs for orbit and gbuffer (default: --repeats; 2 on a "
                                                       "software renderer)")
    ap.add_argument("--cases", default="pattern,orbit,gbuffer")
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    session = Session.from_text(PATTERN.format(w=8, h=8))
    info = machine_info(session.gpu)
    software = session.gpu.software
    session.close()
    info["writer_threads"] = default_workers()
    scene_frames = args.scene_frames or (3 if software else args.frames)
    scene_repeats = args.scene_repeats or (2 if software else args.repeats)
    info["load_average_at_start"] = os.getloadavg()
    table = Table(f"Sequence throughput at {w}x{h}: pattern {args.frames} frames a row, best of {args.repeats}; "
                  f"orbit and gbuffer {scene_frames} frames a row, best of {scene_repeats}",
                  ["patch", "output", "path", "frames/s", "median frames/s", "ms/frame", "render ms", "read-back ms",
                   "encode ms (a writer)", "x render-only time", "x today's rate", "of encoder limit"])
    table.notes += [
        "render ms: evaluation + queuing read-backs (CPU wall time); read-back ms: waiting for and mapping "
        "the buffers; encode ms: one writer thread's time for a frame (the threads run in parallel)",
        "x render-only time: ms/frame over the render-only row's (1.0 = output costs nothing); "
        "x today's rate: frames/s over the 'today' row's",
        "of encoder limit: frames/s over the rate of the writer threads alone writing the same frame "
        "(1.0 = the sequence runs at the encoders' limit for these cores)",
        "today reproduces the loop before the pipeline: synchronous float32 read-back, NumPy encoding with "
        "the old random-generator dither, PNG level 6, one frame written before the next renders"]
    levels = Table(f"PNG compression level: one {w}x{h} frame, one thread, best of 3",
                   ["patch", "level", "Pillow ms", "Pillow MiB", "mre_graph.png ms", "mre_graph.png MiB"])
    video = Table(f"Video against PNG frames at {w}x{h}: the same run's rows (goal: MP4 >= 0.9 of the PNG rate "
                  "for orbit)", ["patch", "output", "frames/s", "median frames/s", "of the PNG rate",
                                 "of the render-only rate", "MiB a frame"])
    video.notes += ["frames/s: the fastest run, as in the first table; MiB a frame: the files' size over the "
                    "frames (for the MP4, the whole video's)"]
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.cases.split(","):
            scene = name != "pattern"
            run_case(name, (w, h), scene_frames if scene else args.frames, scene_repeats if scene else args.repeats,
                     table, levels, video, Path(tmp))
            # after every case, so that a run stopped at its time limit keeps the cases it finished
            info["load_average_at_end"] = os.getloadavg()
            info["cases_done"] = sorted({row[0] for row in table.rows})
            write_report(f"throughput-{machine_tag(info)}", [table, levels, video], info, args.out)


if __name__ == "__main__":
    main()
