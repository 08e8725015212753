// The live page of `mre watch --serve`: follows the render loop over server-sent events,
// shows the picked buffer and reads its float values under the pointer. With the run's token
// in the URL, the Pins panel edits the patch: each control writes its pin into the file in
// place (POST /api/pin), undo and redo write the values back; the graph patches it: nodes
// added, removed and renamed, links dragged from an output to an input or removed (POST /api/edit).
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
  let drawnAt = 0;     // when the graph was last drawn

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
    // a save from elsewhere (an editor) shows in the controls too; an update of a file the page
    // already holds (its own edit) fetches nothing
    if (!s.source || !source || s.source !== source.sha256) loadPins();
    if (!s.source || !graph || s.source !== graph.sha256) loadGraph();
    document.body.classList.remove("offline");
    document.body.classList.toggle("failed", s.error.length > 0);
    document.title = `${s.patch} \u2014 mre watch`;
    $("title").textContent = s.patch;
    fillPicker(s);
    showError(s.error);
    showBuffer();
    showNodes(s);
    showTime(s);
    // the previews follow the render (in realtime play a few times a second: their fetches would
    // otherwise compete with the view's), once the view's new image is in (or failed)
    if (graph && (!s.realtime || performance.now() - drawnAt > 250)) { drawnAt = performance.now(); afterView(drawGraph); }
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

  // what waits for the view's image: run once it has loaded or failed (at once when none is coming)
  let waitingForView = null;
  function afterView(then) {
    if (view.complete || !view.getAttribute("src")) { waitingForView = null; setTimeout(then); }
    else waitingForView = then;  // the newest wins: an older drawing would be redrawn anyway
  }
  function viewSettled() {
    const then = waitingForView;
    waitingForView = null;
    if (then) then();
  }
  view.addEventListener("load", () => {
    const url = new URL(view.src);
    view.dataset.name = url.searchParams.get("name");
    view.dataset.serial = url.searchParams.get("v");
    viewSettled();
  });
  view.addEventListener("error", viewSettled);
  view.addEventListener("mousemove", (e) => { if (current) { hover = pixelAt(e); inspect(); } });
  view.addEventListener("mouseleave", () => { hover = null; inspect(); });
  picker.addEventListener("change", () => { raw = null; showBuffer(); });
  zoom.addEventListener("change", layout);
  window.addEventListener("resize", layout);
  // -- pins: controls that write into the patch file -------------------------------------------
  const token = new URLSearchParams(location.search).get("token");
  const nodePicker = $("pin-node"), form = $("pins");
  let source = null;  // {sha256, nodes: [{id, type, pins: [...]}]} (GET /api/pins)
  const undone = [], done = [];

  // The patch as the editor reads it (GET /api/pins or /api/graph), or null where there is no token,
  // the request fails, or the file is unchanged since `known` (same digest).
  async function readPatch(what, known, query = "") {
    if (!token) return null;
    const response = await fetch(`/api/${what}?token=${encodeURIComponent(token)}${query}`, {cache: "no-store"});
    if (!response.ok) return null;
    const next = await response.json();
    return known && next.sha256 === known.sha256 ? null : next;
  }

  // a write of the page's (an edit, a frame, play, a held value): POST /api/WHAT with the token
  const post = (what, body) => fetch(`/api/${what}?token=${encodeURIComponent(token)}`, {
    method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify(body)});

  let pinReads = 0, graphReads = 0;  // only the newest read is shown (an older answer may come last)

  async function loadPins() {
    const mine = ++pinReads;
    const next = await readPatch("pins", source);
    if (!next || mine !== pinReads) return;
    source = next;
    $("pins-panel").hidden = false;
    const keep = nodePicker.value;
    nodePicker.replaceChildren(...source.nodes.map((n) => {
      const option = document.createElement("option");
      option.value = n.id;
      option.textContent = `${n.id} (${n.type})`;
      return option;
    }));
    const ids = source.nodes.map((n) => n.id);
    const pick = wanted && ids.includes(wanted) ? wanted : keep;
    wanted = null;
    nodePicker.value = ids.includes(pick) ? pick : (ids[0] || "");
    showPins();
  }

  const numeric = (type) => type === "float" || type === "int";
  const VECTORS = {vec2: 2, vec3: 3, vec4: 4, color: 4};

  function hexOf(rgb) {  // linear rgb -> #rrggbb (sRGB-encoded, as colour pins read it)
    const enc = (c) => (c <= 0.0031308 ? 12.92 * c : 1.055 * Math.pow(c, 1 / 2.4) - 0.055);
    return "#" + rgb.slice(0, 3).map((c) => Math.round(255 * Math.min(1, Math.max(0, enc(c))))
      .toString(16).padStart(2, "0")).join("");
  }

  function input(type, value, attrs) {
    const el = document.createElement("input");
    el.type = type;
    Object.assign(el, attrs);
    if (type === "checkbox") el.checked = Boolean(value); else el.value = String(value);
    return el;
  }

  function controlFor(node, pin) {
    const box = document.createElement("span");
    box.className = "control";
    const id = `pin-${node.id}-${pin.name}`;
    if (pin.linked) {
      box.classList.add("linked");
      box.textContent = `\u2190 ${pin.linked}`;
      return [box, id];
    }
    const send = (value) => setPin(node.id, pin.name, value);
    if (numeric(pin.type)) {
      const step = pin.type === "int" ? 1 : "any";
      const entry = input("number", pin.value ?? 0, {id, step, name: pin.name});
      if (pin.min !== null && pin.max !== null && Number.isFinite(pin.min) && Number.isFinite(pin.max)) {
        const slider = input("range", pin.value ?? pin.min, {min: pin.min, max: pin.max,
          step: pin.type === "int" ? 1 : (pin.max - pin.min) / 1000, title: pin.name});
        slider.setAttribute("aria-label", `${pin.name} slider`);
        slider.addEventListener("input", () => { entry.value = slider.value; });
        slider.addEventListener("change", () => send(Number(slider.value)));
        box.append(slider);
      }
      entry.addEventListener("change", () => send(pin.type === "int" ? parseInt(entry.value, 10) : Number(entry.value)));
      box.append(entry);
    } else if (pin.type === "bool") {
      const box2 = input("checkbox", pin.value, {id, name: pin.name});
      box2.addEventListener("change", () => send(box2.checked));
      box.append(box2);
    } else if (pin.type === "enum") {
      const select = document.createElement("select");
      select.id = id;
      select.replaceChildren(...pin.choices.map((c) => Object.assign(document.createElement("option"), {value: c, textContent: c})));
      select.value = pin.value;
      select.addEventListener("change", () => send(select.value));
      box.append(select);
    } else if (pin.type === "color") {
      const hex = typeof pin.value === "string" ? pin.value.slice(0, 7) : hexOf(pin.value || [0, 0, 0]);
      const picker = input("color", hex, {id, name: pin.name});
      picker.addEventListener("change", () => send(picker.value));
      box.append(picker);
    } else if (pin.type in VECTORS && Array.isArray(pin.value)) {
      const entries = pin.value.map((v, k) => input("number", v, {id: k === 0 ? id : `${id}-${k}`, step: "any",
                                                                  title: `${pin.name}[${k}]`, className: "component"}));
      entries.forEach((e) => e.addEventListener("change", () => send(entries.map((x) => Number(x.value)))));
      box.append(...entries);
    } else if (pin.type === "string" || pin.type === "path") {
      const text = input("text", pin.value ?? "", {id, name: pin.name});
      text.addEventListener("change", () => send(text.value));
      box.append(text);
    } else {
      return [null, id];  // scenes, cameras, textures: only links give them
    }
    return [box, id];
  }

  function showPins() {
    const node = source && source.nodes.find((n) => n.id === nodePicker.value);
    form.replaceChildren();
    if (!node) return;
    for (const pin of node.pins) {
      const [control, id] = controlFor(node, pin);
      if (!control) continue;
      const label = document.createElement("label");
      label.htmlFor = id;
      label.textContent = pin.name;
      label.title = pin.doc;
      form.append(label, control);
    }
  }

  async function setPin(node, pin, value, record = true) {
    const entry = source && (source.nodes.find((n) => n.id === node) || {pins: []}).pins.find((p) => p.name === pin);
    const old = entry ? entry.value : null;
    const response = await post("pin", {node, pin, value, base: source ? source.sha256 : undefined});
    const body = await response.json().catch(() => ({error: `HTTP ${response.status}`}));
    $("pin-message").dataset.status = String(response.status);
    if (response.ok) {
      if (record) { done.push({node, pin, old, value}); undone.length = 0; }
      $("pin-message").textContent = "";
      updateUndo();
      if (entry && source && body.sha256) {  // the one value the file now holds differently
        entry.value = value;
        entry.set = true;
        source.sha256 = body.sha256;
        if (graph) graph.sha256 = body.sha256;  // a value edit leaves the graph as it was
        if (!record && nodePicker.value === node) showPins();  // undo, redo: the controls follow the file
        return;
      }
    } else {
      $("pin-message").textContent = body.error;  // refused: the file is untouched
    }
    source = null;  // the next load shows what the file holds now
    updateUndo();
    await loadPins();
    await loadGraph();
  }

  function updateUndo() {
    $("undo").disabled = done.length === 0;
    $("redo").disabled = undone.length === 0;
  }

  async function step(from, to, key) {
    const edit = from.pop();
    if (!edit) return;
    to.push(edit);
    await setPin(edit.node, edit.pin, edit[key], false);
  }

  // -- the graph: nodes as boxes (modules dashed), links between their pins, dragged to place ---
  const SVG = "http://www.w3.org/2000/svg";
  const BOX_W = 150, ROW = 13, HEAD = 20, GAP_X = 190, GAP_Y = 24, THUMB_H = 60;
  let graph = null;  // GET /api/graph
  let places = {};   // node id -> {x, y}: the file's `at`, else the automatic layout
  let graphPath = [];  // the module nodes opened, outermost first (empty: the patch itself)
  const inModule = () => graphPath.length > 0;
  const flatId = (id) => [...graphPath, id].join("/");  // a node's id in the render (its buffers' names)

  function svg(tag, attrs, text) {
    const el = document.createElementNS(SVG, tag);
    for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, v);
    if (text !== undefined) el.textContent = text;
    return el;
  }

  const pinsHeight = (n) => HEAD + ROW * Math.max(1, n.inputs.length, n.outputs.length) + 4;
  const boxHeight = (n) => pinsHeight(n) + THUMB_H * (n.textures || []).length;
  // a texture output's buffer in the current render (a spread shows its first slice)
  const bufferOf = (n, pin) => state && state.buffers.find((b) => b.name === `${flatId(n.id)}.${pin}` || b.name === `${flatId(n.id)}.${pin}[0]`);
  const valueOf = (n, pin) => state && state.values && (state.values[`${flatId(n.id)}.${pin}`] ?? state.values[`${flatId(n.id)}.${pin}[0]`]);
  const port = (n, side, pin) => {
    const list = side === "in" ? n.inputs : n.outputs, p = places[n.id];
    return {x: p.x + (side === "in" ? 0 : BOX_W), y: p.y + HEAD + ROW * Math.max(0, list.indexOf(pin)) + ROW / 2};
  };

  async function loadGraph(force = false) {
    const query = inModule() ? `&module=${encodeURIComponent(graphPath.join("/"))}` : "";
    const mine = ++graphReads;
    const next = await readPatch("graph", force ? null : graph, query);
    if (!next || mine !== graphReads) return;
    graph = next;
    const rows = {};
    places = {};
    for (const n of graph.nodes) {  // layered by the longest chain of links, in the file's order
      const y = rows[n.layer] || 0;
      places[n.id] = n.at ? {x: n.at[0], y: n.at[1]} : {x: n.layer * GAP_X, y};
      rows[n.layer] = y + boxHeight(n) + GAP_Y;
    }
    $("graph-panel").hidden = false;
    showGraphPath(next);
    drawGraph();
  }

  // the breadcrumb above the graph: the patch, then each module opened (a click goes back there)
  function showGraphPath(g) {
    const nav = $("graph-path");
    const crumb = (label, depth) => {
      const b = document.createElement("button");
      b.type = "button";
      b.textContent = label;
      b.disabled = depth === graphPath.length;
      b.addEventListener("click", () => { graphPath = graphPath.slice(0, depth); loadGraph(true); });
      return b;
    };
    nav.replaceChildren(crumb(state ? state.patch : "patch", 0),
                        ...graphPath.map((id, k) => crumb(k === graphPath.length - 1 && g.file ? `${id} (${g.file}, read-only)` : id, k + 1)));
    nav.hidden = !inModule();
  }

  function openModule(n) {
    graphPath = [...graphPath, n.id];
    loadGraph(true);
  }

  function drawGraph() {
    const root = $("graph");
    const byId = Object.fromEntries(graph.nodes.map((n) => [n.id, n]));
    const links = graph.links.map((l) => {
      const a = port(byId[l.src], "out", l.src_pin), b = port(byId[l.dst], "in", l.dst_pin);
      const bend = Math.max(30, Math.abs(b.x - a.x) / 2);
      const key = `${l.src}.${l.src_pin}->${l.dst}.${l.dst_pin}`;
      const path = svg("path", {class: `link${key === selectedLink ? " selected" : ""}`, "data-link": key,
                                d: `M${a.x},${a.y} C${a.x + bend},${a.y} ${b.x - bend},${b.y} ${b.x},${b.y}`,
                                tabindex: inModule() ? "-1" : "0", role: "button",
                                "aria-label": `link ${l.src}.${l.src_pin} to ${l.dst}.${l.dst_pin}`});
      path.append(svg("title", {}, `${l.src}.${l.src_pin} \u2192 ${l.dst}.${l.dst_pin} (click to select, Delete removes)`));
      if (!inModule()) {
        path.addEventListener("click", () => selectLink(key));
        path.addEventListener("focus", () => selectLink(key));
      }
      return path;
    });
    const boxes = graph.nodes.map((n) => {
      const p = places[n.id], g = svg("g", {class: `node${n.module ? " module" : ""}${n.id === nodePicker.value ? " selected" : ""}`,
                                           "data-id": n.id, transform: `translate(${p.x},${p.y})`, tabindex: "0"});
      g.append(svg("title", {}, `${n.id}: ${n.type}${n.module ? " (a module: double-click or Enter opens it)" : ""}`),
               svg("rect", {width: BOX_W, height: boxHeight(n)}),
               svg("text", {x: 6, y: 14}, n.id));
      n.inputs.forEach((pin, k) => g.append(marker(n, pin, 0, HEAD + ROW * k + ROW / 2, "in"),
                                           svg("text", {class: "pin", x: 6, y: HEAD + ROW * k + ROW / 2 + 3}, pin)));
      n.outputs.forEach((pin, k) => {
        const value = valueOf(n, pin);  // a value output shows its value beside its name
        g.append(marker(n, pin, BOX_W, HEAD + ROW * k + ROW / 2, "out"),
                 svg("text", {class: value === undefined ? "pin" : "pin value", x: BOX_W - 6,
                              y: HEAD + ROW * k + ROW / 2 + 3, "text-anchor": "end"},
                     value === undefined ? pin : `${pin} = ${value}`));
      });
      (n.textures || []).forEach((pin, k) => g.append(preview(n, pin, pinsHeight(n) + THUMB_H * k)));
      g.addEventListener("pointerdown", (e) => drag(e, n));
      if (n.module) {
        g.addEventListener("dblclick", () => openModule(n));
        g.addEventListener("keydown", (e) => { if (e.key === "Enter") openModule(n); });
      }
      return g;
    });
    const focused = document.activeElement, had = root.contains(focused) && focused !== root;
    const same = had && (focused.dataset.link ? `.link[data-link="${focused.dataset.link}"]`
      : focused.dataset.id ? `.node[data-id="${focused.dataset.id}"]` : null);
    root.replaceChildren(...links, ...boxes);
    root.dataset.sha256 = graph.sha256;  // the file this drawing shows
    if (same) { const again = root.querySelector(same); if (again) again.focus({preventScroll: true}); }  // keyboard focus survives a redraw
    showSelection();
    [thumbs, drawnThumbs] = [drawnThumbs, new Map()];
    const xs = graph.nodes.map((n) => places[n.id].x + BOX_W), ys = graph.nodes.map((n) => places[n.id].y + boxHeight(n));
    const w = Math.max(200, ...xs) + 20, h = Math.max(100, ...ys) + 20;
    root.setAttribute("viewBox", `-10 -10 ${w} ${h}`);
    root.setAttribute("preserveAspectRatio", "xMinYMin meet");
    root.style.height = `${Math.round(h * Math.min(1, root.clientWidth / w))}px`;  // no empty band
    root.style.maxWidth = `${w}px`;
  }

  // a pin's mark on the box's edge: a dot, or a square for a spread (a list of values, one a slice)
  // (data-node, data-pin, data-side: an output's mark starts a link, dragged onto an input's)
  function marker(n, pin, x, y, side) {
    const attrs = {"data-node": n.id, "data-pin": pin, "data-side": side};
    let mark;
    if (!(n.spreads || []).includes(pin)) {
      mark = svg("circle", {cx: x, cy: y, r: 3.5, class: `port ${side}`, ...attrs});
    } else {
      mark = svg("rect", {class: `spread port ${side}`, x: x - 3.5, y: y - 3.5, width: 7, height: 7, ...attrs});
      mark.append(svg("title", {}, `${pin}: a spread (one value a slice)`));
    }
    if (side === "out" && !inModule() && token) mark.addEventListener("pointerdown", (e) => wire(e, n, pin));
    return mark;
  }

  // a texture output's live thumbnail (GET /api/thumb.png); a click shows the buffer in the main
  // view with the inspector (Enter or Space from the keyboard)
  // The graph is drawn anew on every render: a thumbnail whose buffer did not change keeps its
  // element (and its image), so only the buffers a render made are fetched again.
  let thumbs = new Map(), drawnThumbs = new Map();  // href -> element: kept from the last drawing, this one's

  function preview(n, pin, y) {
    const b = bufferOf(n, pin);
    if (!b) return svg("text", {class: "pin", x: 6, y: y + THUMB_H / 2}, `${pin}: not computed`);
    const href = `/api/thumb.png?name=${encodeURIComponent(b.name)}&v=${b.serial}`;
    const scale = Math.min((BOX_W - 8) / b.width, (THUMB_H - 6) / b.height);
    const w = Math.max(1, Math.round(b.width * scale)), h = Math.max(1, Math.round(b.height * scale));
    const kept = thumbs.get(href);
    if (kept) {
      kept.setAttribute("y", y + 2);
      drawnThumbs.set(href, kept);
      return kept;
    }
    const img = svg("image", {class: "thumb", "data-buffer": b.name, href,
                              x: (BOX_W - w) / 2, y: y + 2, width: w, height: h, tabindex: "0", role: "button",
                              "aria-label": `show ${b.name}`, preserveAspectRatio: "none"});
    drawnThumbs.set(href, img);
    img.append(svg("title", {}, `${b.name}: ${b.width}\u00d7${b.height} ${b.format} (click to show)`));
    const pick = () => { picker.value = b.name; raw = null; showBuffer(); };
    img.addEventListener("pointerdown", (e) => e.stopPropagation());  // not a drag of the node
    img.addEventListener("click", pick);
    img.addEventListener("keydown", (e) => { if (e.key === "Enter" || e.key === " ") { e.preventDefault(); pick(); } });
    return img;
  }

  function drag(event, n) {
    const root = $("graph"), start = places[n.id], scale = root.viewBox.baseVal.width / root.clientWidth;
    const x0 = event.clientX, y0 = event.clientY;
    let moved = false;
    const move = (e) => {
      moved = true;
      places[n.id] = {x: Math.round(start.x + (e.clientX - x0) * scale), y: Math.round(start.y + (e.clientY - y0) * scale)};
      drawGraph();
    };
    const up = async () => {
      window.removeEventListener("pointermove", move);
      window.removeEventListener("pointerup", up);
      if (!moved) {  // a click picks the node in the Pins panel
        if (!inModule() && source && source.nodes.some((s) => s.id === n.id)) { nodePicker.value = n.id; showPins(); drawGraph(); }
        return;
      }
      if (inModule()) return;  // a module's inner patch is shown read-only: its file is not written
      const p = places[n.id];
      await setPin(n.id, "at", [p.x, p.y], false);  // the layout is kept in the patch (no undo entry)
    };
    window.addEventListener("pointermove", move);
    window.addEventListener("pointerup", up);
  }

  // -- patching: add, remove and rename nodes, link and unlink pins (POST /api/edit) -----------
  // Each edit is checked by the engine before the file is written (a refusal shows its message,
  // the file untouched); the graph and the controls then follow the file.
  let types = null;          // GET /api/types: {types: [{type, category, doc, plugin, inputs, outputs}], accepts}
  let selectedLink = null;   // "src.pin->dst.pin"
  let wanted = null;         // the node to select once the file is read again (after add or rename)

  async function loadTypes() {
    if (!token || types) return;
    const response = await fetch(`/api/types?token=${encodeURIComponent(token)}`, {cache: "no-store"});
    if (!response.ok) return;
    types = await response.json();
    $("node-types").replaceChildren(...types.types.map((t) => {
      const option = document.createElement("option");
      option.value = t.type;
      option.label = `${t.category}${t.plugin ? ` [plugin ${t.plugin}]` : ""}: ${firstSentence(t.doc)}`;
      return option;
    }));
  }

  const firstSentence = (doc) => (doc || "").split(/\n\s*\n/)[0].replace(/\s+/g, " ").split(/(?<=\.)\s/)[0];
  const typeInfo = (name) => types && types.types.find((t) => t.type === name);

  // the outputs of the graph that an input of type `type` takes, as "node.pin"
  function sourcesFor(type) {
    const ok = (types && types.accepts[type]) || null;
    return graph.nodes.flatMap((n) => n.outputs.filter((pin) => {
      const given = (n.output_types || {})[pin];
      return !ok || given === undefined || ok.includes(given);
    }).map((pin) => `${n.id}.${pin}`));
  }

  function freeId(type) {
    const stem = type.replace(/^.*\//, "").replace(/\.ya?ml$/, "").replace(/[^A-Za-z0-9_-]/g, "_").toLowerCase() || "node";
    const taken = new Set(graph.nodes.map((n) => n.id));
    for (let k = 1; ; k++) if (!taken.has(`${stem}${k}`)) return `${stem}${k}`;
  }

  // the type picked: its help, an id, and a choice of source for each input that needs a link
  function showAddType() {
    const t = typeInfo($("add-type").value.trim()), links = $("add-links");
    links.replaceChildren();
    $("type-help").textContent = t ? `${t.type}: ${firstSentence(t.doc)}` : "";
    if (!t || !graph) return;
    if (!$("add-id").value || $("add-id").dataset.auto === "1") {
      $("add-id").value = freeId(t.type);
      $("add-id").dataset.auto = "1";
    }
    for (const pin of t.inputs.filter((p) => p.required)) {
      const select = document.createElement("select");
      select.dataset.pin = pin.name;
      select.id = `add-link-${pin.name}`;
      select.append(...sourcesFor(pin.type).map((ref) => Object.assign(document.createElement("option"), {value: ref, textContent: ref})));
      const label = document.createElement("label");
      label.append(`${pin.name} \u2190 `, select);
      label.title = `${pin.name} (${pin.type}) needs a link: from which output`;
      links.append(label);
    }
  }

  async function edit(body) {
    const response = await post("edit", {...body, base: graph ? graph.sha256 : undefined});
    const answer = await response.json().catch(() => ({error: `HTTP ${response.status}`}));
    const message = $("edit-message");
    message.dataset.status = String(response.status);
    message.textContent = response.ok ? "" : answer.error;  // refused: the file is untouched
    if (response.ok) {
      source = null;
      selectedLink = null;
      if (graph) graph.sha256 = answer.sha256;  // the next edit's base at once, before the file is read again
    }
    await loadPins();
    await loadGraph(true);
    return response.ok;
  }

  async function addNode() {
    const t = typeInfo($("add-type").value.trim());
    if (!t) { $("edit-message").textContent = `no node type '${$("add-type").value.trim()}' (pick one from the list)`; return; }
    const id = $("add-id").value.trim(), links = {};
    for (const select of $("add-links").querySelectorAll("select")) if (select.value) links[select.dataset.pin] = select.value;
    const bottom = Math.max(0, ...graph.nodes.map((n) => places[n.id].y + boxHeight(n)));
    wanted = id;
    if (await edit({op: "add_node", node: id, type: t.type, at: [0, bottom + GAP_Y], links})) {
      $("add-type").value = "";
      $("add-id").value = "";
      showAddType();
    }
  }

  function selectLink(key) {
    selectedLink = key;
    for (const path of $("graph").querySelectorAll(".link")) path.classList.toggle("selected", path.dataset.link === key);
    showSelection();
  }

  function showSelection() {
    const editable = Boolean(token) && !inModule() && graph;
    $("patching").hidden = !editable;
    const node = editable && graph.nodes.find((n) => n.id === nodePicker.value);
    $("selection").hidden = !editable;
    $("rename-node").disabled = $("remove-node").disabled = !node;
    if (node && document.activeElement !== $("rename-id")) $("rename-id").value = node.id;
    $("remove-link").disabled = !(editable && selectedLink);
  }

  function linkFields(key) {
    const [from, to] = key.split("->"), [src, src_pin] = from.split("."), [dst, dst_pin] = to.split(".");
    return {src, src_pin, dst, dst_pin};
  }

  // a link dragged from an output's mark onto an input's
  function wire(event, n, pin) {
    event.stopPropagation();  // not a drag of the node
    event.preventDefault();
    const root = $("graph"), start = port(n, "out", pin), scale = root.viewBox.baseVal.width / root.clientWidth;
    const box = root.getBoundingClientRect(), origin = root.viewBox.baseVal;
    const line = svg("path", {class: "wire"});
    root.append(line);
    const move = (e) => {
      const x = origin.x + (e.clientX - box.left) * scale, y = origin.y + (e.clientY - box.top) * scale;
      line.setAttribute("d", `M${start.x},${start.y} L${x},${y}`);
    };
    const up = async (e) => {
      window.removeEventListener("pointermove", move);
      window.removeEventListener("pointerup", up);
      line.remove();
      const target = document.elementFromPoint(e.clientX, e.clientY);
      if (target && target.dataset && target.dataset.side === "in") {
        await edit({op: "add_link", src: n.id, src_pin: pin, dst: target.dataset.node, dst_pin: target.dataset.pin});
      }
    };
    window.addEventListener("pointermove", move);
    window.addEventListener("pointerup", up);
  }

  $("add-type").addEventListener("input", showAddType);
  $("add-id").addEventListener("input", () => { $("add-id").dataset.auto = "0"; });
  $("patching").addEventListener("submit", (e) => { e.preventDefault(); addNode(); });
  $("rename-node").addEventListener("click", () => {
    const name = $("rename-id").value.trim();
    wanted = name;
    edit({op: "rename_node", node: nodePicker.value, name});
  });
  $("remove-node").addEventListener("click", () => edit({op: "remove_node", node: nodePicker.value}));
  $("remove-link").addEventListener("click", () => selectedLink && edit({op: "remove_link", ...linkFields(selectedLink)}));
  document.addEventListener("keydown", (e) => {
    if (e.key !== "Delete" || !token || inModule() || ["INPUT", "SELECT", "TEXTAREA"].includes(document.activeElement.tagName)) return;
    const focused = document.activeElement;
    if (focused && focused.classList && focused.classList.contains("link")) {
      edit({op: "remove_link", ...linkFields(focused.dataset.link)});
    } else if (focused && focused.classList && focused.classList.contains("node")) {
      edit({op: "remove_node", node: focused.dataset.id});
    }
  });

  // -- the camera, orbited (drag), panned (Shift+drag) and zoomed (wheel) in the view ----------
  // While the pointer moves the values are held for the render only (POST /api/hold): the file
  // is written once, on release, through the Pins panel's own path (one undo step).
  const sub = (a, b) => a.map((v, i) => v - b[i]), add = (a, b) => a.map((v, i) => v + b[i]);
  const scale3 = (a, k) => a.map((v) => v * k), len3 = (a) => Math.hypot(...a);
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const norm3 = (a) => scale3(a, 1 / (len3(a) || 1));
  const tidy = (v) => v.map((x) => Math.round(x * 1e4) / 1e4);

  // the patch's camera the view moves: a Camera node whose position and target are its own values
  function viewCamera() {
    if (!token || !source) return null;
    for (const n of source.nodes) {
      if (n.type !== "Camera") continue;
      const pin = (name) => n.pins.find((p) => p.name === name);
      const position = pin("position"), target = pin("target");
      if (position && target && !position.linked && !target.linked && !(pin("matrix") || {}).value && !(pin("file") || {}).value) {
        return {id: n.id, position: position.value.slice(), target: target.value.slice()};
      }
    }
    return null;
  }

  let held = null, holding = false, wheelTimer = null;  // the values being held, one request in flight

  function holdCamera(cam) {
    held = cam;
    if (holding) return;
    holding = true;
    const sent = held;
    Promise.all([post("hold", {node: sent.id, pin: "position", value: tidy(sent.position)}),
                 post("hold", {node: sent.id, pin: "target", value: tidy(sent.target)})])
      .finally(() => { holding = false; if (held !== sent && held) holdCamera(held); });
  }

  async function writeCamera(start, cam) {
    if (String(tidy(start.position)) !== String(tidy(cam.position))) await setPin(cam.id, "position", tidy(cam.position));
    if (String(tidy(start.target)) !== String(tidy(cam.target))) await setPin(cam.id, "target", tidy(cam.target));
  }

  function orbit(cam, dx, dy) {
    const offset = sub(cam.position, cam.target), r = len3(offset) || 1;
    const yaw = Math.atan2(offset[0], offset[2]) - dx * 0.01;
    const pitch = Math.max(-1.55, Math.min(1.55, Math.asin(Math.max(-1, Math.min(1, offset[1] / r))) + dy * 0.01));
    return {...cam, position: add(cam.target, [r * Math.cos(pitch) * Math.sin(yaw), r * Math.sin(pitch), r * Math.cos(pitch) * Math.cos(yaw)])};
  }

  function pan(cam, dx, dy) {
    const forward = norm3(sub(cam.target, cam.position)), right = norm3(cross(forward, [0, 1, 0])), up = cross(right, forward);
    const step = len3(sub(cam.position, cam.target)) * 0.002;
    const move = add(scale3(right, -dx * step), scale3(up, dy * step));
    return {...cam, position: add(cam.position, move), target: add(cam.target, move)};
  }

  view.addEventListener("pointerdown", (e) => {
    const start = viewCamera();
    if (!start || e.button !== 0) return;
    e.preventDefault();
    const x0 = e.clientX, y0 = e.clientY, panning = e.shiftKey;
    let cam = start;
    const move = (m) => {
      cam = (panning ? pan : orbit)(start, m.clientX - x0, m.clientY - y0);
      holdCamera(cam);
    };
    const up = () => {
      window.removeEventListener("pointermove", move);
      window.removeEventListener("pointerup", up);
      held = null;
      writeCamera(start, cam);
    };
    window.addEventListener("pointermove", move);
    window.addEventListener("pointerup", up);
  });

  let wheelStart = null, wheelCam = null;
  view.addEventListener("wheel", (e) => {
    const cam = wheelCam || viewCamera();
    if (!cam) return;
    e.preventDefault();
    wheelStart = wheelStart || cam;
    const offset = sub(cam.position, cam.target);
    wheelCam = {...cam, position: add(cam.target, scale3(offset, Math.exp(e.deltaY * 0.001)))};
    holdCamera(wheelCam);
    clearTimeout(wheelTimer);
    wheelTimer = setTimeout(() => {  // written once the wheel rests
      const [from, to] = [wheelStart, wheelCam];
      wheelStart = wheelCam = null;
      held = null;
      writeCamera(from, to);
    }, 400);
  }, {passive: false});

  // -- time: play, pause and scrub the frame of a patch that changes with time (POST /api/frame) --
  let playing = false, asked = null, askedAt = 0;

  async function askFrame(frame) {
    if (!token || !(frame >= 0)) return;
    asked = frame;
    askedAt = performance.now();
    const response = await post("frame", {frame});
    if (!response.ok) setPlaying(false);
  }

  function setPlaying(on) {
    playing = on && Boolean(token);
    $("play").textContent = playing ? "pause" : "play";
    $("play").setAttribute("aria-pressed", String(playing));
    if (playing && state) askFrame(state.frame + 1);
  }

  let shownTimes = [];  // when the page showed each of the last frames (the rate it keeps up with)

  function showTime(s) {
    $("time-panel").hidden = !s.animated;
    for (const id of ["play", "realtime", "frame-number", "scrub"]) $(id).disabled = !token;  // read-only without the token
    $("realtime").setAttribute("aria-pressed", String(Boolean(s.realtime)));
    $("realtime").textContent = s.realtime ? "stop realtime" : "realtime";
    $("play").disabled = !token || s.realtime;
    const now = performance.now();
    shownTimes = [...shownTimes.filter((t) => now - t <= 1000), now];
    $("rate").textContent = s.realtime ? `${s.rate.toFixed(1)} frames/s rendered, ${Math.max(0, shownTimes.length - 1)} shown` : "";
    $("rate").dataset.rate = String(s.rate || 0);
    if (!s.animated) return;
    const scrub = $("scrub"), fps = s.fps || 30;
    scrub.max = String(Math.max(Number(scrub.max), s.frame + Math.round(fps)));  // room to play on
    if (document.activeElement !== scrub) scrub.value = String(s.frame);
    if (document.activeElement !== $("frame-number")) $("frame-number").value = String(s.frame);
    $("frame-time").textContent = `t = ${(s.frame / fps).toFixed(2)} s`;
    $("time-panel").dataset.frame = String(s.frame);
    if (playing && s.frame === asked) {  // the frame asked for is shown: the next, at the patch's rate
      const wait = Math.max(0, 1000 / fps - (performance.now() - askedAt));
      setTimeout(() => { if (playing) askFrame(s.frame + 1); }, wait);
    }
  }

  $("play").addEventListener("click", () => setPlaying(!playing));
  $("realtime").addEventListener("click", () => {
    setPlaying(false);
    post("play", {on: !(state && state.realtime)});
  });
  $("scrub").addEventListener("input", () => { setPlaying(false); askFrame(Number($("scrub").value)); });
  $("frame-number").addEventListener("change", () => {
    setPlaying(false);
    askFrame(Math.max(0, Math.round(Number($("frame-number").value))));
  });

  nodePicker.addEventListener("change", () => { showPins(); if (graph) drawGraph(); });
  form.addEventListener("submit", (e) => e.preventDefault());
  $("undo").addEventListener("click", () => step(done, undone, "old"));
  $("redo").addEventListener("click", () => step(undone, done, "value"));
  document.addEventListener("keydown", (e) => {
    if (!(e.ctrlKey || e.metaKey) || e.key.toLowerCase() !== "z" || !token) return;
    e.preventDefault();
    if (e.shiftKey) step(undone, done, "value"); else step(done, undone, "old");
  });
  connect();
  loadPins();
  loadGraph();
  loadTypes();
})();
