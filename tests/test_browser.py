"""The live page of ``mre watch --serve`` in a real browser: headless Chromium (the OS package)
driven by Playwright. The image appears and follows edits of the patch without a page reload,
the buffer picker shows any buffer, the pixel inspector reads the same float values as
``Session.render``, and a broken save shows the error above the last good image, dimmed."""
from __future__ import annotations

import contextlib
import os
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mre_graph.view import display_view
from mre_graph.session import Session
from watching import WatchProcess, edit

CHROMIUM = Path(os.environ.get("MRE_CHROMIUM", "/usr/bin/chromium"))
if not CHROMIUM.exists():
    pytest.skip(f"no Chromium at {CHROMIUM}: apt-get install chromium (or set MRE_CHROMIUM)",
                allow_module_level=True)
for _module in ("watchfiles", "starlette", "uvicorn"):
    pytest.importorskip(_module, reason="mre watch --serve needs the serve extra: pip install '.[serve]'")
sync_api = pytest.importorskip("playwright.sync_api", reason="the browser test needs playwright: pip install '.[test]'")

FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run", "--disable-quic", "--disable-default-apps", "--mute-audio"]
W, H = 40, 23
PATCH = f"""
mre: 1
settings: {{size: [{W}, {H}]}}
nodes:
  checker: {{type: Pattern, kind: checker, cells: 5, color_a: [0.05, 0.1, 0.2], color_b: [0.9, 0.5, 0.25]}}
  ramp: {{type: Pattern, kind: gradient}}
  bright: {{type: Exposure, stops: 0.5}}
  mix: {{type: Blend, mode: mix, amount: 0.3}}
links:
  - checker.output -> bright.input
  - bright.output -> mix.a
  - ramp.output -> mix.b
outputs:
  image: mix.output
"""
# Pixels of the image as the page reads them back from its <img> (through a canvas).
READ_IMAGE = """() => {
  const img = document.getElementById('view');
  const canvas = document.createElement('canvas');
  canvas.width = img.naturalWidth; canvas.height = img.naturalHeight;
  const g = canvas.getContext('2d');
  g.drawImage(img, 0, 0);
  return Array.from(g.getImageData(0, 0, canvas.width, canvas.height).data);
}"""
SHOWN = """([name, serial]) => {
  const img = document.getElementById('view');
  return !document.getElementById('frame').hidden && img.complete && img.naturalWidth > 0
    && img.dataset.name === name && (serial === null || img.dataset.serial !== serial);
}"""


@pytest.fixture
def serve(tmp_path):
    """``serve(TEXT)``: `mre watch --serve` on TEXT as tmp_path/patch.yaml, its first render done;
    returns (process, page URL). The processes are killed when the test ends."""
    with contextlib.ExitStack() as running:
        def start(text: str):
            (tmp_path / "patch.yaml").write_text(textwrap.dedent(text).lstrip())
            process = WatchProcess(["patch.yaml", "--serve", "127.0.0.1:0", "-o", "out.png"], tmp_path)
            running.callback(process.kill)
            url = process.until(r"^mre: serving (http://127\.0\.0\.1:\d+/\S*?):? ").group(1)
            assert not process.render().failed
            return process, url
        yield start


@pytest.fixture
def live(serve, tmp_path):
    process, url = serve(PATCH)
    return process, url, tmp_path


@pytest.fixture(scope="module")
def browser():
    """One headless Chromium for the module (its start is most of a page's cost)."""
    with sync_api.sync_playwright() as p, \
            p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=FLAGS) as running:
        yield running


@pytest.fixture
def page(browser):
    """A fresh page in a context of its own (no storage shared with other tests), closed after."""
    with contextlib.closing(browser.new_context(viewport={"width": 1200, "height": 800})) as context:
        tab = context.new_page()
        tab.set_default_timeout(60_000)
        yield tab


def render(folder: Path, target: str) -> np.ndarray:
    """``target`` (node.pin) of the patch as it is on disk, rendered by a session of its own."""
    text = (folder / "patch.yaml").read_text().replace("image: mix.output", f"image: {target}")
    with Session.from_text(text, base_dir=folder) as s:
        return s.render("image")


def shown(page) -> np.ndarray:
    return np.array(page.evaluate(READ_IMAGE), np.uint8).reshape(H, W, 4)[..., :3]


def hover(page, x: int, y: int, buffer: str) -> list[float]:
    """Move the pointer over pixel (x, y) and return the inspector's values."""
    box = page.locator("#view").bounding_box()
    page.mouse.move(box["x"] + (x + 0.5) * box["width"] / W, box["y"] + (y + 0.5) * box["height"] / H)
    table = page.locator("#inspect-values")
    page.wait_for_function("""([pixel, buffer]) => {
        const t = document.getElementById('inspect-values');
        return t.dataset.pixel === pixel && t.dataset.buffer === buffer && t.dataset.values !== undefined;
    }""", arg=[f"{x},{y}", buffer])
    assert table.locator("tr").count() == 4
    return [float(v) for v in __import__("json").loads(table.get_attribute("data-values"))]


def test_live_page_follows_edits_and_inspects_pixels(live, page, gpu):
    process, url, folder = live
    requests: list[str] = []
    page.on("request", lambda request: requests.append(request.url))
    page.goto(url)
    page.wait_for_function(SHOWN, arg=["mix.output", None])
    assert page.locator("#title").inner_text() == "patch.yaml"
    options = page.locator("#buffer option").all_inner_texts()
    assert options == ["checker.output", "bright.output", "ramp.output", "mix.output (output)"]
    image = render(folder, "mix.output")
    np.testing.assert_array_equal(shown(page), display_view(image, "linear"))
    assert page.locator("#nodes tbody tr.ran").count() == 4
    # fit (the default zoom) shows the whole image as large as the room allows: it fills the
    # frame's width or the window's height, whichever binds first
    fit = page.evaluate("""() => {
        const img = document.getElementById('view'), frame = document.getElementById('frame');
        const room = frame.parentElement.clientWidth;
        const tall = window.innerHeight - frame.getBoundingClientRect().top - 24;
        return [img.getBoundingClientRect().width, img.getBoundingClientRect().height, room, tall];
    }""")
    width, height, room, tall = fit
    assert abs(width / W - height / H) < 0.05 and (abs(width - room) <= 1.5 or abs(height - tall) <= 1.5), fit

    # An edit re-renders; the page follows without reloading (the marker survives).
    page.evaluate("() => { window.__marker = 42; }")
    serial = page.locator("#view").get_attribute("data-serial")
    edit(folder / "patch.yaml", "amount: 0.3", "amount: 0.7")
    r = process.render()
    assert sorted(r.ran) == ["mix"], r
    page.wait_for_function(SHOWN, arg=["mix.output", serial])
    assert page.evaluate("() => window.__marker") == 42
    image = render(folder, "mix.output")
    np.testing.assert_array_equal(shown(page), display_view(image, "linear"))
    page.wait_for_function("() => document.querySelectorAll('#nodes tbody tr.ran').length === 1")
    assert page.locator("#nodes tbody tr.ran td").first.inner_text() == "mix"

    # The inspector shows the linear float values of the buffer under the pointer.
    for x, y in ((W - 3, 4), (0, H - 1), (17, 11)):
        np.testing.assert_allclose(hover(page, x, y, "mix.output"), image[y, x], rtol=1e-6, atol=1e-7)
    page.select_option("#buffer", "bright.output")
    page.wait_for_function(SHOWN, arg=["bright.output", None])
    bright = render(folder, "bright.output")
    np.testing.assert_array_equal(shown(page), display_view(bright, "linear"))
    values = hover(page, 17, 11, "bright.output")
    np.testing.assert_allclose(values, bright[11, 17], rtol=1e-6, atol=1e-7)
    assert not np.allclose(values, image[11, 17])

    # A broken save: the error shows above the last good image, which stays (dimmed, still
    # inspectable); the fix brings the new image back at full strength.
    before = shown(page)
    edit(folder / "patch.yaml", "stops: 0.5", "stops: [")
    assert process.render().failed
    page.wait_for_function("() => !document.getElementById('error').hidden")
    assert page.locator("#frame").is_visible() and "stale" in page.locator("#frame").get_attribute("class")
    np.testing.assert_array_equal(shown(page), before)
    np.testing.assert_allclose(hover(page, 17, 11, "bright.output"), bright[11, 17], rtol=1e-6, atol=1e-7)
    assert "patch.yaml:" in page.locator("#error-lines").inner_text()
    edit(folder / "patch.yaml", "stops: [", "stops: -1")
    r = process.render()
    assert sorted(r.ran) == ["bright", "mix"], r
    page.wait_for_function("() => document.getElementById('error').hidden")
    page.wait_for_function(SHOWN, arg=["bright.output", None])
    assert "stale" not in (page.locator("#frame").get_attribute("class") or "")
    np.testing.assert_array_equal(shown(page), display_view(render(folder, "bright.output"), "linear"))
    assert page.evaluate("() => window.__marker") == 42
    base = url.split("?")[0]
    assert requests and all(u.startswith(base) for u in requests), requests  # nothing from elsewhere
    rc, rest = process.stop()
    assert rc == 0 and rest[-1] == "mre: stopped", rest


def test_pin_controls_write_the_patch_file_in_place(live, page, gpu):
    """With the URL's token the Pins panel edits the patch: a slider released writes that one value
    into the file (nothing else changes) and the image follows; undo writes the old value back,
    redo the new one; a value out of range is refused in the page with the engine's message and
    the file is untouched. Without the token the page shows no controls and cannot write."""
    process, url, folder = live
    assert "?token=" in url
    original = (folder / "patch.yaml").read_text()
    page.goto(url)
    page.wait_for_function(SHOWN, arg=["mix.output", None])
    page.wait_for_function("() => !document.getElementById('pins-panel').hidden")
    page.select_option("#pin-node", "mix")
    assert page.locator("#pins label").all_inner_texts()[:2] == ["a", "b"] or "amount" in \
        page.locator("#pins label").all_inner_texts()
    assert "\u2190 bright.output" in page.locator("#pins").inner_text()  # a linked pin: shown, not editable
    serial = page.locator("#view").get_attribute("data-serial")
    slider = page.get_by_label("amount slider")
    slider.evaluate("(el) => { el.value = '0.8'; el.dispatchEvent(new Event('input')); "
                    "el.dispatchEvent(new Event('change')); }")
    r = process.render()
    assert sorted(r.ran) == ["mix"], r
    assert (folder / "patch.yaml").read_text() == original.replace("amount: 0.3", "amount: 0.8")
    page.wait_for_function(SHOWN, arg=["mix.output", serial])
    np.testing.assert_array_equal(shown(page), display_view(render(folder, "mix.output"), "linear"))
    assert page.locator("#pin-amount-entry, #pin-mix-amount").first.input_value() == "0.8"

    page.click("#undo")
    process.render()
    assert (folder / "patch.yaml").read_text() == original
    page.wait_for_function("() => !document.getElementById('redo').disabled")
    page.keyboard.press("Control+Shift+Z")
    process.render()
    assert (folder / "patch.yaml").read_text() == original.replace("amount: 0.3", "amount: 0.8")

    entry = page.locator("#pin-mix-amount")
    entry.fill("7")  # amount is 0..1
    entry.dispatch_event("change")
    page.wait_for_function("() => document.getElementById('pin-message').dataset.status === '400'")
    assert "amount" in page.locator("#pin-message").inner_text()
    assert (folder / "patch.yaml").read_text() == original.replace("amount: 0.3", "amount: 0.8")

    plain = url.split("?")[0]
    page.goto(plain)
    page.wait_for_function(SHOWN, arg=["mix.output", None])
    assert page.locator("#pins-panel").is_hidden()
    status = page.evaluate("""async () => (await fetch('/api/pin', {method: 'POST', body: JSON.stringify(
        {node: 'mix', pin: 'amount', value: 0.1}), headers: {'Content-Type': 'application/json'}})).status""")
    assert status == 403 and (folder / "patch.yaml").read_text() == original.replace("amount: 0.3", "amount: 0.8")


def _node_box(page, node: str) -> dict:
    """A graph box's place on the page. The graph is drawn anew after each render (the box
    replaced by an equal one), and a box caught between the two has none for a moment: ask again."""
    import time

    box, deadline = None, time.monotonic() + 30
    while box is None and time.monotonic() < deadline:
        box = page.locator(f'#graph g.node[data-id="{node}"]').bounding_box()
        if box is None:
            time.sleep(0.05)
    assert box is not None, f"the graph shows no box for {node}"
    return box


def test_the_graph_is_drawn_and_a_dragged_node_keeps_its_place_in_the_patch(live, page, gpu):
    """The Graph panel draws a box per node (its name as text) and a path per link, laid out by
    the links; dragging a box writes `at: [x, y]` into that node's entry (nothing else changes),
    the engine ignores it (the patch validates and renders), and the box stays where it was put."""
    import re
    import subprocess
    import sys
    import time

    process, url, folder = live
    original = (folder / "patch.yaml").read_text()
    page.goto(url)
    page.wait_for_function("() => !document.getElementById('graph-panel').hidden")
    ids = page.locator("#graph g.node").evaluate_all("(gs) => gs.map((g) => g.dataset.id)")
    assert ids == ["checker", "ramp", "bright", "mix"]
    assert page.locator("#graph g.node text").first.text_content() == "checker"
    links = page.locator("#graph path.link").evaluate_all("(ps) => ps.map((p) => p.dataset.link)")
    assert links == ["checker.output->bright.input", "bright.output->mix.a", "ramp.output->mix.b"]
    x = lambda node: _node_box(page, node)["x"]  # noqa: E731
    assert x("checker") < x("bright") < x("mix")  # layered by the links

    page.locator('#graph g.node[data-id="ramp"]').scroll_into_view_if_needed()  # below the fold with previews
    box = _node_box(page, "ramp")
    page.mouse.move(box["x"] + 20, box["y"] + 8)
    page.mouse.down()
    page.mouse.move(box["x"] + 80, box["y"] + 60, steps=5)
    page.mouse.up()
    deadline = time.monotonic() + 30
    while "at: [" not in (folder / "patch.yaml").read_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    text = (folder / "patch.yaml").read_text()
    match = re.search(r"ramp: \{type: Pattern, kind: gradient, at: \[(-?\d+), (-?\d+)\]\}", text)
    assert match, text
    assert re.sub(r", at: \[-?\d+, -?\d+\]", "", text) == original  # that entry alone
    process.render()
    res = subprocess.run([sys.executable, "-m", "mre_graph.cli", "validate", "patch.yaml"], cwd=folder,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    page.reload()
    page.wait_for_function("() => !document.getElementById('graph-panel').hidden")
    moved = page.locator('#graph g.node[data-id="ramp"]').get_attribute("transform")
    assert moved == f"translate({match.group(1)},{match.group(2)})"


def test_two_pages_stay_in_step_and_an_outside_save_reaches_both(live, page, gpu):
    """An edit from one page shows in the other's controls once it renders; a save from an editor
    outside reaches both pages' controls too."""
    process, url, folder = live
    with contextlib.closing(page.context.browser.new_context()) as elsewhere:  # another window: focus of its own
        other = elsewhere.new_page()
        other.set_default_timeout(60_000)
        _two_pages_in_step(page, other, process, url, folder)


def _two_pages_in_step(page, other, process, url, folder):
    for tab in (page, other):
        tab.goto(url)
        tab.wait_for_function("() => !document.getElementById('pins-panel').hidden")
        tab.select_option("#pin-node", "bright")
    entry = page.locator("#pin-bright-stops")
    entry.fill("1.75")
    entry.dispatch_event("change")
    process.render()
    other.wait_for_function("() => document.getElementById('pin-bright-stops').value === '1.75'")
    assert "stops: 1.75" in (folder / "patch.yaml").read_text()
    edit(folder / "patch.yaml", "stops: 1.75", "stops: -0.5")
    process.render()
    for tab in (page, other):
        tab.wait_for_function("() => document.getElementById('pin-bright-stops').value === '-0.5'")


PREVIEW_PATCH = """
mre: 1
settings: {size: [60, 30]}
nodes:
  gain: {type: Value, value: 0.5}
  checker: {type: Pattern, kind: checker, cells: 4}
  bright: {type: Exposure}
  cube: {type: Mesh}
links:
  - checker.output -> bright.input
  - gain.output -> bright.stops
outputs:
  image: bright.output
"""


def test_the_graph_previews_each_texture_and_value_and_a_click_shows_it(serve, tmp_path, page, gpu):
    """Each texture output of the graph shows a live thumbnail (a PNG of at most 96 pixels a side,
    the buffer's display view shrunk), each value output its value; clicking a thumbnail shows that
    buffer in the main view; an edit of the file brings the new value and a new thumbnail; spread
    pins are marked as such."""
    process, url = serve(PREVIEW_PATCH)
    page.goto(url)
    page.wait_for_function("() => document.querySelectorAll('#graph image.thumb').length === 2")
    thumbs = page.locator("#graph image.thumb").evaluate_all("(xs) => xs.map((x) => x.dataset.buffer)")
    assert thumbs == ["checker.output", "bright.output"]
    size = page.evaluate("""async () => {
        const href = document.querySelector('#graph image.thumb[data-buffer="checker.output"]').getAttribute('href');
        const res = await fetch(href);
        const bitmap = await createImageBitmap(await res.blob());
        return [res.status, res.headers.get('content-type'), bitmap.width, bitmap.height];
    }""")
    assert size == [200, "image/png", 60, 30]  # small buffers are not shrunk
    value = page.locator('#graph g.node[data-id="gain"] text.value')
    assert value.text_content() == "output = 0.5"
    spreads = page.locator('#graph g.node[data-id="cube"] rect.spread').evaluate_all(
        "(rs) => rs.map((r) => r.dataset.pin)")
    assert spreads == ["translate", "rotate", "scale", "matrix"]  # a Mesh's spread pins, marked
    assert page.locator('#graph g.node[data-id="gain"] rect.spread').count() == 0
    page.locator('#graph image.thumb[data-buffer="checker.output"]').click()
    page.wait_for_function(SHOWN, arg=["checker.output", None])
    assert page.locator("#buffer").input_value() == "checker.output"
    before = page.locator('#graph image.thumb[data-buffer="bright.output"]').get_attribute("href")
    page.evaluate("""() => { document.querySelector('#graph image.thumb[data-buffer="checker.output"]')
                                 .dataset.kept = 'yes'; }""")
    edit(tmp_path / "patch.yaml", "value: 0.5", "value: -1.25")
    process.render()
    page.wait_for_function("""() => {
        const t = document.querySelector('#graph g.node[data-id="gain"] text.value');
        return t && t.textContent === 'output = -1.25';
    }""")
    after = page.locator('#graph image.thumb[data-buffer="bright.output"]').get_attribute("href")
    assert after != before  # a new render's buffer, fetched anew
    # the checker did not re-run: its thumbnail is the same element, its image not fetched again
    assert page.locator('#graph image.thumb[data-buffer="checker.output"]').get_attribute("data-kept") == "yes"



TIME_PATCH = """
mre: 1
settings: {size: [32, 16], fps: 10}
nodes:
  lfo: {type: LFO, period: 10}
  checker: {type: Pattern, kind: checker, cells: 4}
  bright: {type: Exposure}
links:
  - checker.output -> bright.input
  - lfo.output -> bright.stops
outputs:
  image: bright.output
"""


def test_the_time_controls_scrub_play_and_pause_a_time_based_patch(serve, page, gpu):
    """A patch that changes with time shows the Time panel: setting the frame renders that frame
    (the LFO's preview reads frame / fps / period), play advances frame after frame at most at the
    patch's rate, pause stops it; a patch that does not change with time shows no panel."""
    process, url = serve(TIME_PATCH)
    page.goto(url)
    page.wait_for_function("() => !document.getElementById('time-panel').hidden")
    frame = page.locator("#frame-number")
    frame.fill("25")
    frame.dispatch_event("change")
    page.wait_for_function("() => document.getElementById('time-panel').dataset.frame === '25'")
    assert page.locator("#frame-time").text_content() == "t = 2.50 s"
    page.wait_for_function("""() => {
        const t = document.querySelector('#graph g.node[data-id="lfo"] text.value');
        return t && t.textContent === 'output = 0.25';
    }""")  # 2.5 s of a 10 s ramp
    page.locator("#play").click()
    page.wait_for_function("() => Number(document.getElementById('time-panel').dataset.frame) >= 28")
    page.locator("#play").click()  # pause
    assert page.locator("#play").text_content() == "play"
    stopped = int(page.locator("#time-panel").get_attribute("data-frame"))
    page.wait_for_timeout(600)  # six frames' time at 10 fps: nothing more is asked for
    assert int(page.locator("#time-panel").get_attribute("data-frame")) <= stopped + 1


def test_a_patch_without_time_shows_no_time_panel(live, page, gpu):
    _, url, _ = live
    page.goto(url)
    page.wait_for_function(SHOWN, arg=["mix.output", None])
    assert page.locator("#time-panel").is_hidden()


MODULE_PATCH = """
mre: 1
settings: {size: [32, 16]}
nodes:
  checker: {type: Pattern, kind: checker, cells: 4}
  tm: {type: ToneMapping}
links:
  - checker.output -> tm.input
outputs:
  image: tm.output
"""


def test_a_module_box_opens_into_its_inner_patch_read_only(serve, tmp_path, page, gpu):
    """Double-clicking a module's box shows its inner patch, with the previews of its inner nodes
    (named as the render names them, module/inner.pin) and a path back; dragging there writes
    nothing."""
    process, url = serve(MODULE_PATCH)
    page.goto(url)
    page.wait_for_function("() => document.querySelector('#graph g.node.module[data-id=\"tm\"]') !== null")
    assert page.locator("#graph-path").is_hidden()
    page.locator('#graph g.node[data-id="tm"] rect').first.dblclick()
    page.wait_for_function("() => document.querySelector('#graph g.node[data-id=\"tone\"]') !== null")
    ids = page.locator("#graph g.node").evaluate_all("(gs) => gs.map((g) => g.dataset.id)")
    assert ids == ["average", "pipet", "split", "adapt", "last", "tone"]
    crumbs = page.locator("#graph-path button").all_inner_texts()
    assert crumbs == ["patch.yaml", "tm (ToneMapping.yaml, read-only)"]
    page.wait_for_function("() => document.querySelector('#graph image.thumb[data-buffer=\"tm/tone.output\"]')")
    before = (tmp_path / "patch.yaml").read_text()
    box = page.locator('#graph g.node[data-id="tone"]').bounding_box()
    page.mouse.move(box["x"] + 20, box["y"] + 8)
    page.mouse.down()
    page.mouse.move(box["x"] + 70, box["y"] + 40, steps=4)
    page.mouse.up()
    page.locator("#graph-path button", has_text="patch.yaml").click()
    page.wait_for_function("() => document.querySelector('#graph g.node[data-id=\"checker\"]') !== null")
    assert page.locator("#graph-path").is_hidden()
    assert (tmp_path / "patch.yaml").read_text() == before  # the inner patch is shown, never written


def test_patching_writes_each_edit_alone_and_the_engine_checks_it(live, page, gpu, mre_here):
    """From the page: a node added from the list of types (a Blur, its input linked on the way),
    links dragged from an output onto an input (one replacing the link that drove that input),
    a node renamed, a link and a node removed. Each edit writes exactly its own change into the
    file, which `mre validate` accepts, and the graph follows; an edit the engine refuses (a
    link a required input needs, removed) shows the engine's message and leaves the file as it was."""
    import difflib
    import hashlib
    import time

    process, url, folder = live
    path = folder / "patch.yaml"

    def changed(before: str, timeout: float = 30) -> tuple[list[str], list[str]]:
        """(lines removed, lines added) once the file differs from ``before`` and the page's graph
        shows it; the file validates."""
        deadline = time.monotonic() + timeout
        while path.read_text() == before and time.monotonic() < deadline:
            time.sleep(0.05)
        after = path.read_text()
        assert after != before, f"the edit was not written: {page.text_content('#edit-message')!r}"
        page.wait_for_function("(sha) => document.getElementById('graph').dataset.sha256 === sha",
                               arg=hashlib.sha256(after.encode()).hexdigest())
        res = mre_here("validate", "patch.yaml", cwd=folder)
        assert res.returncode == 0, res.stderr
        diff = list(difflib.ndiff(before.splitlines(), after.splitlines()))
        return [d[2:] for d in diff if d.startswith("- ")], [d[2:] for d in diff if d.startswith("+ ")]

    def drag(src: str, src_pin: str, dst: str, dst_pin: str) -> None:
        ends = [f'#graph [data-node="{node}"][data-side="{side}"][data-pin="{pin}"]'
                for node, side, pin in ((src, "out", src_pin), (dst, "in", dst_pin))]
        for end in ends:
            page.wait_for_selector(end)
        (ax, ay), (bx, by) = page.evaluate("""(ends) => ends.map((s) => {  // both at once: the graph redraws
            const r = document.querySelector(s).getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]; })""",
                                           ends)
        page.mouse.move(ax, ay)
        page.mouse.down()
        page.mouse.move(bx, by, steps=8)
        page.mouse.up()

    page.set_viewport_size({"width": 1200, "height": 1800})  # both ends of a drag in view
    page.goto(url)
    page.wait_for_function("() => !document.getElementById('patching').hidden"
                           " && document.getElementById('node-types').options.length > 20")
    listed = page.locator("#node-types option").evaluate_all("(os) => os.map((o) => [o.value, o.label])")
    assert {"Blur", "Fog", "Value", "ToneMapping"} <= {v for v, _ in listed}  # node types and modules
    assert all(label for _, label in listed)  # each with its category and help

    # add: a Blur needs its input linked, so the form asks from where (texture outputs only)
    text = path.read_text()
    page.fill("#add-type", "Blur")
    page.wait_for_selector("#add-link-input")
    assert page.input_value("#add-id") == "blur1"
    assert "Blur:" in page.text_content("#type-help")
    choices = page.locator("#add-link-input option").evaluate_all("(os) => os.map((o) => o.value)")
    assert set(choices) == {"checker.output", "ramp.output", "bright.output", "mix.output"}
    page.select_option("#add-link-input", "bright.output")
    page.press("#add-id", "Enter")  # the form from the keyboard (a click can go to the type list's popup)
    removed, added = changed(text)
    assert removed == [] and len(added) == 2 and added[1] == "  - bright.output -> blur1.input", added
    assert added[0].startswith("  blur1: {type: Blur, at: [0.0, "), added
    page.wait_for_selector('#graph path.link[data-link="bright.output->blur1.input"]', state="attached")
    assert page.input_value("#pin-node") == "blur1"  # the new node is the one selected

    # link by dragging: into mix.b, which ramp drove: that link is replaced in its place
    text = path.read_text()
    drag("blur1", "output", "mix", "b")
    assert changed(text) == (["  - ramp.output -> mix.b"], ["  - blur1.output -> mix.b"])
    page.wait_for_selector('#graph path.link[data-link="blur1.output->mix.b"]', state="attached")

    # a Value (no input needs a link), dragged onto a float pin that also holds a value
    text = path.read_text()
    page.fill("#add-type", "Value")
    page.press("#add-id", "Enter")  # the form from the keyboard (a click can go to the type list's popup)
    removed, added = changed(text)
    assert removed == [] and len(added) == 1 and added[0].startswith("  value1: {type: Value, at: ["), added
    page.wait_for_selector('#graph g.node[data-id="value1"]')
    page.wait_for_function("() => document.getElementById('add-type').value === ''")  # the form is reset
    text = path.read_text()
    drag("value1", "output", "bright", "stops")
    assert changed(text) == ([], ["  - value1.output -> bright.stops"])

    # rename: the key and every link that names the node, nothing else
    text = path.read_text()
    page.select_option("#pin-node", "bright")
    page.fill("#rename-id", "lift")
    page.click("#rename-node")
    changed(text)
    assert path.read_text() == text.replace("bright", "lift")
    page.wait_for_selector('#graph g.node[data-id="lift"]')

    # remove a link: selected by a click, removed by the button
    text = path.read_text()
    page.click('#graph path.link[data-link="value1.output->lift.stops"]')
    page.click("#remove-link")
    assert changed(text) == (["  - value1.output -> lift.stops"], [])

    # refused: mix.a needs its link (Delete on the focused link); the engine's message, the file kept
    text = path.read_text()
    # a flat path: no box to click. Focused from inside the wait, which looks again until the focus
    # holds: a redraw between finding the path and focusing it (a render's previews arriving)
    # would leave a detached element focused otherwise
    page.wait_for_function("""(key) => {
        const p = document.querySelector(`#graph path.link[data-link="${key}"]`);
        if (p && document.activeElement !== p) p.focus();
        return (document.activeElement.dataset || {}).link === key; }""", arg="lift.output->mix.a")
    page.keyboard.press("Delete")
    page.wait_for_function("() => document.getElementById('edit-message').dataset.status !== '200'")
    status = page.get_attribute("#edit-message", "data-status")
    assert status == "400", (status, page.text_content("#edit-message"))
    assert "required input has no value and no link" in page.text_content("#edit-message")
    assert path.read_text() == text

    # remove a node: its line goes (it has no links left)
    page.select_option("#pin-node", "value1")
    page.click("#remove-node")
    removed, added = changed(text)
    assert added == [] and len(removed) == 1 and removed[0].startswith("  value1: {type: Value"), removed
    page.wait_for_function("() => !document.querySelector('#graph g.node[data-id=\"value1\"]')")


ORBIT_PATCH = """
mre: 1
settings: {size: [48, 32], fps: 30}
nodes:
  t: {type: Time}
  cam: {type: Camera, position: [3, 2, 4], target: [0, 0.5, 0], fov: 50}   # the view's camera
  scene: {type: Scene, objects: [{primitive: box, size: [1, 1, 2]}, {primitive: plane, size: [6, 0, 6]}]}
  front: {type: FillFront, shader: Constant_MRT}
  e: {type: Exposure}
links: [t.seconds -> e.stops, scene.scene -> front.scene, cam.camera -> front.camera, front.color -> e.input]
outputs: {image: e.output}
"""


def test_realtime_plays_on_its_own_and_a_drag_in_the_view_orbits_the_camera(serve, tmp_path, page, gpu):
    """Realtime: frames follow one another without the page asking for each, the rate shown;
    stopped, the frame stays. Dragging in the view orbits the camera: the image changes while
    the pointer moves and the file does not; on release the camera's position (that value
    alone) is written into the patch."""
    import re
    import time

    process, url = serve(ORBIT_PATCH)
    folder = tmp_path
    page.goto(url)
    page.wait_for_function("() => !document.getElementById('time-panel').hidden && !document.getElementById('realtime').disabled")
    page.click("#realtime")
    page.wait_for_function("() => Number(document.getElementById('time-panel').dataset.frame) >= 3"
                           " && Number(document.getElementById('rate').dataset.rate) > 0")
    assert "frames/s rendered" in page.text_content("#rate")
    page.click("#realtime")
    page.wait_for_function("() => document.getElementById('realtime').getAttribute('aria-pressed') === 'false'")
    stopped = int(page.get_attribute("#time-panel", "data-frame"))
    time.sleep(0.5)
    assert int(page.get_attribute("#time-panel", "data-frame")) == stopped  # it stays where it stopped

    text = (folder / "patch.yaml").read_text()
    page.wait_for_function(SHOWN, arg=["e.output", None])
    serial = page.get_attribute("#view", "data-serial")
    box = page.locator("#view").bounding_box()
    page.mouse.move(box["x"] + box["width"] * 0.3, box["y"] + box["height"] * 0.5)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * 0.7, box["y"] + box["height"] * 0.4, steps=6)
    page.wait_for_function(SHOWN, arg=["e.output", serial])  # a new image while the pointer is held
    assert (folder / "patch.yaml").read_text() == text  # nothing written during the drag
    page.mouse.up()
    deadline = time.monotonic() + 30
    while (folder / "patch.yaml").read_text() == text and time.monotonic() < deadline:
        time.sleep(0.05)
    after = (folder / "patch.yaml").read_text()
    match = re.search(r"cam: \{type: Camera, position: \[(-?[\d.]+), (-?[\d.]+), (-?[\d.]+)\], target: \[0, 0.5, 0\]", after)
    assert match, after
    moved = np.array([float(v) for v in match.groups()])
    assert np.linalg.norm(moved - [0, 0.5, 0]) == pytest.approx(np.linalg.norm(np.array([3, 2, 4]) - [0, 0.5, 0]), rel=1e-3)
    assert not np.allclose(moved, [3, 2, 4])  # orbited around the target at the same distance
    assert re.sub(r"position: \[[^\]]*\]", "position: [3, 2, 4]", after, count=1) == text  # that value alone
