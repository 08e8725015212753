"""The patch editor's speed: from a control change in the live page to the new image shown in it.

    python benchmarks/bench_live_edit.py [--size 640x360] [--repeats 15] [--previews-only]

Runs `mre watch patches/mre.yaml --serve` on a copy of the default patch at the given size, opens
its page in headless Chromium (the OS package, driven by Playwright) with the editing token, and
moves the tone-map knob (the `exposure` Value node's entry in the Pins panel) back and forth.
Each sample is timed inside the page, from the control's change event to the `load` of the image
the new render produced (write into the patch file, reload, the dirty subgraph re-run, encode,
push, fetch and decode included). Goal: <= 150 ms at 640x360 on the 2-core CPU machine, within one
60 Hz frame (16.7 ms) on a GPU machine.

A second table prices the graph's previews in the same process as the render: after each knob
change (and once with every node dirty), the time to make the thumbnails of the buffers that
changed (shrunk on the GPU as the live loop does, then encoded), against the frame's own time (its
render and read-back). Goal: thumbnails <= 10 % of the frame.
"""
from __future__ import annotations

import argparse
import os
import queue
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, write_report
from mre_graph.resources import resource_dir

HERE = Path(__file__).parent
CHROMIUM = Path(os.environ.get("MRE_CHROMIUM", "/usr/bin/chromium"))
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run", "--mute-audio"]
# One change, timed in the page: the control's value set and its change event sent, then the
# image's load whose serial differs from the one shown before.
TIME_ONE_CHANGE = """async ([slider, value]) => {
  const view = document.getElementById('view');
  const before = view.dataset.serial;
  const shown = new Promise((resolve) => {
    const check = () => { if (view.dataset.serial !== before && view.complete) resolve(performance.now());
                          else requestAnimationFrame(check); };
    requestAnimationFrame(check);
  });
  const t0 = performance.now();
  slider.value = String(value);
  slider.dispatchEvent(new Event('input'));
  slider.dispatchEvent(new Event('change'));
  return (await shown) - t0;
}"""


def serve(folder: Path, size: str, renders: list[float]) -> tuple[subprocess.Popen, str]:
    """`mre watch --serve` on the patch in ``folder``; returns the process and its page's URL. The
    render times it prints afterwards (``render N: ran ... (X ms)``) are appended to ``renders``."""
    mre = Path(sys.executable).parent / "mre"
    command = [str(mre)] if mre.exists() else [sys.executable, "-m", "mre_graph.cli"]
    proc = subprocess.Popen(command + ["watch", "mre.yaml", "--serve", "127.0.0.1:0", "--size", size, "-o", "out.png"],
                            cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout], daemon=True).start()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=1)
        except queue.Empty:
            continue
        found = re.search(r"^mre: serving (http://127\.0\.0\.1:\d+/\S*?):? ", line)
        if found:
            threading.Thread(target=_render_times, args=(lines, renders), daemon=True).start()
            return proc, found.group(1)
    proc.kill()
    raise SystemExit("mre watch --serve printed no URL within 120 s")


def _render_times(lines: queue.Queue, renders: list[float]) -> None:
    while True:
        found = re.search(r"render \d+: ran .*\(([\d.]+) ms\)", lines.get())
        if found:
            renders.append(float(found.group(1)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", default="640x360")
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--previews-only", action="store_true",
                    help="only the previews' table (no browser: for machines without Chromium)")
    args = ap.parse_args()
    from mre_graph.session import get_gpu
    info = machine_info(get_gpu())
    if args.previews_only:
        write_report(f"live-edit-{machine_tag(info)}", [thumbnail_cost(args.size, args.repeats)], info, args.out)
        return
    from playwright.sync_api import sync_playwright
    if not CHROMIUM.exists():
        raise SystemExit(f"no Chromium at {CHROMIUM}: apt-get install chromium (or set MRE_CHROMIUM)")
    samples, renders = Samples(), []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        shutil.copy(resource_dir("patches") / "mre.yaml", folder / "mre.yaml")
        proc, url = serve(folder, args.size, renders)
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=FLAGS)
                page = browser.new_page(viewport={"width": 1400, "height": 900})
                page.set_default_timeout(120_000)
                page.goto(url)
                page.wait_for_function("() => { const v = document.getElementById('view'); "
                                       "return v.complete && v.naturalWidth > 0 && v.dataset.serial; }")
                page.wait_for_function("() => !document.getElementById('pins-panel').hidden")
                page.select_option("#pin-node", "exposure")
                # a Value node's pin has no range: its control is a typed entry, not a slider
                slider = page.locator("#pin-exposure-value").element_handle()
                for i in range(args.repeats + 2):  # two warm-up changes
                    ms = page.evaluate(TIME_ONE_CHANGE, [slider, 0.5 if i % 2 == 0 else -0.5])
                    if i >= 2:
                        samples.values.append(ms)
                        time.sleep(0.3)  # the render's line printed before the next change
                browser.close()
        finally:
            proc.kill()
            proc.wait()
    table = Table(f"Live page: a control change to the new image shown, {args.size}, median of {args.repeats}",
                  ["size", "control", "median ms", "min ms", "max ms", "of which the render ms", "goal"])
    rendered = Samples(renders[-args.repeats:])
    table.add(args.size, "tone-map knob (exposure.value)", samples.median, samples.min, samples.max,
              rendered.median, "<= 150 ms (CPU), <= 16.7 ms (GPU)")
    table.notes.append("timed in the page: the control's change event to the load of the new image (the patch "
                       "file written in place, reloaded, the tone map and FXAA re-run, encoded, pushed, fetched)")
    table.notes.append("of which the render: the median of the server's own report of each update (reload, "
                       "the dirty nodes, the output file written), the rest is the file watch, the push and the "
                       "page's fetch and decode")
    table.notes.append("headless Chromium on the same machine as the server; the page also fetches the graph's "
                       "thumbnails of the buffers that changed")
    write_report(f"live-edit-{machine_tag(info)}", [table, thumbnail_cost(args.size, args.repeats)], info, args.out)


def thumbnail_cost(size: str, repeats: int) -> Table:
    """The previews' price: thumbnails of the buffers a frame changed against that frame's render
    and read-back, in one process (as the live loop makes them)."""
    from mre_graph.live.buffers import BufferCollector, gpu_previews
    from mre_graph.session import Session
    w, h = (int(v) for v in size.lower().split("x"))
    table = Table(f"Graph previews: thumbnails against the frame, {size}, median of {repeats}",
                  ["frame", "buffers", "frame ms (render + read-back)", "thumbnails ms", "share", "goal"])
    with Session.open(resource_dir("patches") / "mre.yaml", size=(w, h)) as session:
        shrinking = [0.0]  # the GPU's part of the previews, inside the collector's read-back

        def timed_previews(textures):  # as the live loop shrinks the buffers
            start = time.perf_counter()
            try:
                return gpu_previews(session, textures)
            finally:
                shrinking[0] += (time.perf_counter() - start) * 1e3

        collector = BufferCollector(timed_previews)
        session.scheduler.observer = collector

        def frame() -> tuple[float, float, int]:
            shrinking[0] = 0.0
            t0 = time.perf_counter()
            session.images(["image"])
            buffers = [b for found in collector.take().values() for b in found]
            collector.take_values()
            t1 = time.perf_counter()
            for b in buffers:
                b.thumb_png
            gpu_part = shrinking[0]
            return (t1 - t0) * 1e3 - gpu_part, (time.perf_counter() - t1) * 1e3 + gpu_part, len(buffers)

        for label, change in (("every node dirty", lambda i: session.invalidate()),
                              ("tone-map knob", lambda i: session.set("exposure.value", 0.25 * (i % 2)))):
            frames, thumbs = Samples(), Samples()
            for i in range(repeats + 1):
                change(i)
                f, t, count = frame()
                if i:
                    frames.values.append(f)
                    thumbs.values.append(t)
            table.add(label, count, frames.median, thumbs.median, thumbs.median / frames.median, "<= 0.1")
    table.notes.append("a thumbnail: the buffer shrunk to at most 96 pixels a side by a box filter (on a GPU as it "
                       "is read back for the page, a pass and a read-back of the small image; on a software "
                       "rasteriser by the CPU from the read-back, which costs less there), then its display "
                       "view, PNG-encoded, once per new buffer when a page asks, on the server's thread (timed here "
                       "one after the other, after the frame); the GPU part is taken out of the frame's time")
    return table


if __name__ == "__main__":
    main()
