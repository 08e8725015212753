// The live page of `mre watch --serve`: follows the render loop over server-sent events,
// shows the picked buffer and reads its float values under the pointer.
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const view = $("view"), picker = $("buffer"), zoom = $("zoom");
  const CHANNELS = ["R", "G", "B", "A"];
  let state = null;    // the latest snapshot (see mre_graph/live/hub.py, Snapshot.to_dict)
  let current = null;  // the picked buffer's description
  let raw = null;      // {name, serial, width, height, channels, data: DataView} of the picked buffer
  let loading = null;  // "name#serial" being fetched
  let hover = null;    // {x, y}: the pixel under the pointer

  const bufferUrl = (kind, b) => `/api/buffer.${kind}?name=${encodeURIComponent(b.name)}&v=${b.serial}`;

  function connect() {
    const events = new EventSource("/events");
    events.addEventListener("state", (e) => apply(JSON.parse(e.data)));
    events.addEventListener("error", () => {
      document.body.classList.add("offline");
      $("status").textContent = "disconnected: waiting for mre watch\u2026";
    });
  }

  function apply(s) {
    if (!s) return;
    state = s;
    document.body.classList.remove("offline");
    document.body.classList.toggle("failed", s.error.length > 0);
    document.title = `${s.patch} \u2014 mre watch`;
    $("title").textContent = s.patch;
    fillPicker(s);
    showError(s.error);
    showBuffer();
    showNodes(s);
  }

  function fillPicker(s) {
    const names = s.buffers.map((b) => b.name);
    const listed = Array.from(picker.options, (o) => o.value);
    const keep = picker.value;
    if (names.join("\n") !== listed.join("\n")) {
      picker.replaceChildren(...s.buffers.map((b) => {
        const option = document.createElement("option");
        option.value = b.name;
        option.textContent = b.name === s.image ? `${b.name} (output)` : b.name;
        return option;
      }));
    }
    picker.value = names.includes(keep) ? keep : (names.includes(s.image) ? s.image : (names[0] || ""));
  }

  function showError(lines) {
    $("error").hidden = lines.length === 0;
    $("error-lines").textContent = lines.join("\n");
  }

  function showBuffer() {
    current = state ? state.buffers.find((b) => b.name === picker.value) || null : null;
    // after a failed save the last good image stays, marked stale (dimmed) under the error
    $("frame").hidden = !current;
    $("frame").classList.toggle("stale", state.error.length > 0);
    $("buffer-info").textContent = current
      ? `${current.width}\u00d7${current.height} ${current.format}, ${current.encoding}` : "";
    if (!current) return;
    const src = bufferUrl("png", current);
    if (view.getAttribute("src") !== src) view.src = src;  // only a changed buffer is fetched again
    layout();
    inspect();
  }

  function layout() {
    if (!current) return;
    const w = current.width, h = current.height;
    let scale = Number(zoom.value);
    if (zoom.value === "fit") {
      const frame = $("frame");
      const room = Math.max(64, frame.parentElement.clientWidth);
      const tall = Math.max(64, window.innerHeight - frame.getBoundingClientRect().top - 24);
      scale = Math.min(room / w, tall / h);  // the whole image, as large as the room lets it be
    }
    view.style.width = `${Math.max(1, Math.round(w * scale))}px`;
    view.style.height = `${Math.max(1, Math.round(h * scale))}px`;
  }

  function pixelAt(event) {
    const r = view.getBoundingClientRect();
    const x = Math.floor((event.clientX - r.left) * current.width / r.width);
    const y = Math.floor((event.clientY - r.top) * current.height / r.height);
    return x >= 0 && y >= 0 && x < current.width && y < current.height ? {x, y} : null;
  }

  function format(v) {
    if (!Number.isFinite(v)) return String(v);
    return Math.abs(v) >= 1e5 || (v !== 0 && Math.abs(v) < 1e-4) ? v.toExponential(4) : v.toPrecision(6);
  }

  function inspect() {
    const where = $("inspect-xy"), table = $("inspect-values");
    if (!hover || !current) {
      where.textContent = "hover the image";
      table.replaceChildren();
      delete table.dataset.values;
      return;
    }
    where.textContent = `${current.name}, pixel ${hover.x}, ${hover.y} (from the top left)`;
    if (!raw || raw.name !== current.name || raw.serial !== current.serial) {
      fetchRaw(current);
      return;
    }
    const base = (hover.y * raw.width + hover.x) * raw.channels * 4;
    const values = [];
    for (let c = 0; c < raw.channels; c++) values.push(raw.data.getFloat32(base + 4 * c, true));
    table.replaceChildren(...values.map((v, c) => {
      const row = document.createElement("tr");
      for (const text of [CHANNELS[c], format(v)]) {
        const cell = document.createElement("td");
        cell.textContent = text;
        row.append(cell);
      }
      return row;
    }));
    // Full precision for whoever reads the page (tests, scripts): float32 values as JSON numbers.
    table.dataset.values = JSON.stringify(values.map((v) => (Number.isFinite(v) ? v : String(v))));
    table.dataset.pixel = `${hover.x},${hover.y}`;
    table.dataset.buffer = raw.name;
    table.dataset.serial = String(raw.serial);
  }

  async function fetchRaw(b) {
    const key = `${b.name}#${b.serial}`;
    if (loading === key) return;
    loading = key;
    try {
      const response = await fetch(bufferUrl("f32", b), {cache: "no-store"});
      if (!response.ok) return;
      const head = (name) => Number(response.headers.get(name));
      const data = new DataView(await response.arrayBuffer());
      raw = {name: b.name, serial: head("X-MRE-Serial"), width: head("X-MRE-Width"),
             height: head("X-MRE-Height"), channels: head("X-MRE-Channels"), data};
    } catch (err) {
      return;
    } finally {
      if (loading === key) loading = null;
    }
    inspect();
  }

  function showNodes(s) {
    const ran = s.nodes.filter((n) => n.ran);
    const slowest = Math.max(1e-9, ...ran.map((n) => n.ms || 0));
    $("frame-summary").textContent = s.error.length > 0
      ? `render ${s.render} failed; showing the last good frame's nodes`
      : `${ran.length} ran, ${s.nodes.length - ran.length} cached, ${s.total_ms.toFixed(1)} ms in all`;
    $("status").textContent = s.error.length > 0
      ? `render ${s.render}: failed` : `render ${s.render}: ${s.total_ms.toFixed(1)} ms`;
    $("nodes").tBodies[0].replaceChildren(...s.nodes.map((n) => {
      const row = document.createElement("tr");
      row.className = n.ran ? "ran" : "cached";
      const ms = n.ms ?? 0;
      row.title = n.ran ? `${ms.toFixed(3)} ms (${Math.round(100 * ms / slowest)}% of the slowest)` : "cached";
      for (const text of [n.id, n.ran ? "ran" : "cached", n.ran ? ms.toFixed(2) : ""]) {
        const cell = document.createElement("td");
        cell.textContent = text;
        row.append(cell);
      }
      row.lastChild.className = "ms";
      return row;
    }));
  }

  view.addEventListener("load", () => {
    const url = new URL(view.src);
    view.dataset.name = url.searchParams.get("name");
    view.dataset.serial = url.searchParams.get("v");
  });
  view.addEventListener("mousemove", (e) => { if (current) { hover = pixelAt(e); inspect(); } });
  view.addEventListener("mouseleave", () => { hover = null; inspect(); });
  picker.addEventListener("change", () => { raw = null; showBuffer(); });
  zoom.addEventListener("change", layout);
  window.addEventListener("resize", layout);
  connect();
})();
