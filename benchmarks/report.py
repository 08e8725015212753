"""Write benchmarks/BENCHMARKS.md from the results the benchmark scripts wrote (results/*.json).

    python benchmarks/report.py [--results benchmarks/results] [--out benchmarks/BENCHMARKS.md]

Nothing in the report is typed by hand: every table is a script's output, headed by the
machine, GL renderer, date and command that made it; the goals are checked against the
figures and each one says met, or missed by how much (with the measured breakdown that
explains it). Run by benchmarks/run_all.sh after the scripts.
"""
from __future__ import annotations

import argparse
import ast
import json
import re
import subprocess
from pathlib import Path

HERE = Path(__file__).parent
ROOT = HERE.parent
ENGINE = ["mre_graph", "nodes", "shaders", "patches"]  # what every benchmark measures, besides its script

SECTIONS = [  # (title, result-name prefixes, what the section answers)
    ("1. Whole pipeline", ["pipeline", "issue"], "patches/mre.yaml at three sizes, per node and in total, with every "
                                                 "node dirty and with only the camera moving; where a camera-only "
                                                 "frame's CPU issue time goes."),
    ("2. Distance from the limit, per pass", ["overhead", "passes"], "Each node's GL work replayed alone, against "
                                                                      "the bytes it must move over the copy bandwidth "
                                                                      "measured in the same run; draws against a "
                                                                      "trivial program; each command of a frame "
                                                                      "timed alone (benchmarks/bench_passes.py)."),
    ("3. Framework overhead", ["overhead"], "The engine's frame against the same frame replayed with plain "
                                            "moderngl (benchmarks/replay.py)."),
    ("4. Dirty re-evaluation", ["pipeline"], "Frame time after changing nothing, the camera, a fog pin, a tone-map "
                                             "pin, against a full frame."),
    ("5. Memory", ["pipeline"], "Peak pooled texture bytes against the minimal live set."),
    ("6. Speed against error, every quality knob", ["vsm", "ssao", "dof", "glare", "luminance", "fxaa"],
     "Time and error against each pass's reference or ground truth, Pareto fronts with the defaults marked, on a "
     "tuning and a held-out scene."),
    ("7. Peers", ["peers", "fill-front"], "The same scene and size in pyrender and Panda3D, in the same run."),
    ("8. Variance", ["pipeline"], "FillFront's time over many runs: first use against the steady state."),
    ("9. Scene scale", ["scale"], "Cost against distinct objects (with and without sun and point shadows, beside a "
                                  "plain per-object moderngl loop), instances and triangles (benchmarks/bench_scale.py)."),
    ("10. More", ["fog", "tonemap", "encode-fold", "scheduler", "startup", "validate", "pass-mode", "throughput", "ray",
                 "visbuffer", "mre-bench", "live-edit"], "The other benchmarks."),
]
TABLE_FILTER = {  # which tables of a result belong to a section (by title words); None: all
    "1. Whole pipeline": ("Whole pipeline", "Per node", "camera-only frames", "cProfile"),
    "2. Distance from the limit, per pass": ("replayed alone", "Draws", "GPU time per command"),
    "3. Framework overhead": ("Framework overhead",),
    "4. Dirty re-evaluation": ("Re-evaluation",),
    "5. Memory": ("Memory",),
    "8. Variance": ("spread",),
}


def load(results: Path) -> list[dict]:
    found = []
    for path in sorted(results.glob("*.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(data, dict) and "tables" in data and "machine" in data:
            data["file"] = path.name
            data["stale"] = staleness(data)
            found.append(data)
    return found


# The engine's front ends: what runs around a render (the CLI, the live page, Ray, writing files,
# video), not inside it. Only the benchmarks that run them measure them.
FRONT_ENDS = ["mre_graph/cli", "mre_graph/live", "mre_graph/distributed", "mre_graph/output", "mre_graph/video",
              "mre_graph/help.py", "mre_graph/dot.py", "mre_graph/schema.py", "mre_graph/view.py"]
_COMMAND_LINE = ["mre_graph/cli", "mre_graph/output", "mre_graph/view.py"]  # what `mre render` runs
RUNS_FRONT_ENDS = {  # the benchmarks that run front ends, and which (the others cannot change their figures)
    "bench_throughput.py": [*_COMMAND_LINE, "mre_graph/video"],
    "bench_scale.py": _COMMAND_LINE,
    "bench_startup.py": _COMMAND_LINE,
    "bench_validate.py": _COMMAND_LINE,
    "bench_ray.py": [*_COMMAND_LINE, "mre_graph/distributed"],
    "bench_live_edit.py": [*_COMMAND_LINE, "mre_graph/live"],
}


# What the benchmark scripts share (imported or read by several): every result measures them.
HELPERS = ["benchmarks/replay.py", "benchmarks/plain_moderngl.py", "benchmarks/peers_*.py", "benchmarks/gpu_shaders.py",
           "benchmarks/shaders"]


def measured_files(result: dict) -> list[str]:
    """The files a result measures, as git pathspecs: its script (from the recorded command),
    the helpers the scripts share (:data:`HELPERS`) and the engine, without the front ends the
    script does not run (:data:`RUNS_FRONT_ENDS`)."""
    command = str(result["machine"].get("command", ""))
    script = next((w for w in command.split() if w.endswith(".py")), None)
    runs = RUNS_FRONT_ENDS.get(Path(script).name, []) if script else []
    spared = [f":(exclude){f}" for f in FRONT_ENDS if f not in runs]
    return [*([script] if script else []), *HELPERS, *ENGINE, "pyproject.toml", *spared]


def code_of(source: str) -> str | None:
    """A Python source's code without its comments and docstrings (its syntax tree, dumped), or
    None where it does not parse: two sources with the same code run the same."""
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return None
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and body \
                and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree)


def glsl_code_of(source: str) -> str:
    """A GLSL source without its comments, blank lines and indentation: its lines stay apart (the
    preprocessor reads lines), so joining or splitting a directive's line is new code."""
    source = re.sub(r"/\*.*?\*/", " ", source, flags=re.S)
    lines = (re.sub(r"//.*", "", line).strip() for line in source.splitlines())
    return "\n".join(line for line in lines if line)


def _only_words_changed(commit: str, path: str) -> bool:
    """Whether a Python or GLSL file differs from its version at ``commit`` in comments (and
    docstrings) only (such a change cannot move a figure)."""
    reader = {".py": code_of, ".glsl": glsl_code_of}.get(Path(path).suffix)
    if reader is None or not (ROOT / path).is_file():
        return False
    old = subprocess.run(["git", "show", f"{commit}:{path}"], cwd=ROOT, capture_output=True, text=True, timeout=30)
    if old.returncode != 0:
        return False
    before, after = reader(old.stdout), reader((ROOT / path).read_text())
    return before is not None and before == after


def staleness(result: dict) -> str | None:
    """Why a result no longer describes the code (None: it does): no commit recorded, a commit
    this checkout does not know, or a change since that commit to a file it measures (local
    uncommitted changes included; a change to a Python file's comments and docstrings alone, or
    to a shader's comments alone, does not count)."""
    commit = str(result["machine"].get("commit", "")).removesuffix("+dirty")
    if not commit or commit == "unknown":
        return "no commit recorded"
    if str(result["machine"].get("commit", "")).endswith("+dirty"):
        return f"taken with uncommitted changes on {commit}"
    try:
        known = subprocess.run(["git", "cat-file", "-e", f"{commit}^{{commit}}"], cwd=ROOT, capture_output=True,
                               timeout=10).returncode == 0
        if not known:
            return f"commit {commit} is not in this checkout"
        changed = subprocess.run(["git", "diff", "--name-only", commit, "--", *measured_files(result)], cwd=ROOT,
                                 capture_output=True, text=True, timeout=30).stdout.split()
        changed = [path for path in changed if not _only_words_changed(commit, path)]
    except (OSError, subprocess.SubprocessError):
        return None  # no git here: staleness cannot be told
    if changed:
        shown = ", ".join(changed[:4]) + (f" and {len(changed) - 4} more" if len(changed) > 4 else "")
        return f"changed since {commit}: {shown}"
    return None


def cell(v) -> str:
    if isinstance(v, float):
        if v != v:
            return "-"
        return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.3e}"
    return str(v).replace("|", "\\|")


def front_separation(table: dict) -> str | None:
    """For a speed-against-error table whose rows carry each point's time range (``Pareto``,
    ``ms (median)``, ``ms (min)``, ``ms (max)``): how many steps along its Pareto front, from one
    point to the next slower one, its repeats separate (the two points' min-max ranges apart).
    None for other tables."""
    cols = table.get("columns", [])
    if not {"Pareto", "ms (median)", "ms (min)", "ms (max)"} <= set(cols):
        return None
    front = sorted((r for r in table["rows"] if r.get("Pareto") == "*"), key=lambda r: r["ms (median)"])
    if len(front) < 2:
        return None
    apart = sum(a["ms (max)"] < b["ms (min)"] for a, b in zip(front, front[1:]))
    repeats = re.search(r"median of (\d+)", table["title"])
    ranges = f"{repeats.group(1)} repeats" if repeats else "the repeats"
    steps = len(front) - 1
    rest = "" if apart == steps else "; the order in time of the rest is within the timing noise"
    return (f"front: {len(front)} points; the time ranges (min to max, {ranges}) separate {apart} of its {steps} "
            f"steps from one point to the next slower{rest}")


def table_md(table: dict) -> str:
    cols = table["columns"]
    lines = [f"#### {table['title']}", "", "| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(cell(row.get(c)) for c in cols) + " |" for row in table["rows"]]
    separation = front_separation(table)
    lines += [""] + [f"- {n}" for n in [*table.get("notes", []), *([separation] if separation else [])]]
    return "\n".join(lines).rstrip() + "\n"


def heading(result: dict) -> str:
    m = result["machine"]
    parts = [f"**{m.get('gl_renderer', m.get('cpu', '?'))}**", f"{m.get('cpu', '?')}, {m.get('cores', '?')} cores",
             m.get("date", "?")]
    if "pass_mode" in m:
        parts.append(f"passes as {m['pass_mode']}")
    if m.get("commit"):
        parts.append(f"commit {m['commit']}")
    command = f" — `{m['command']}`" if "command" in m else ""
    stale = f"\n\n**Stale** ({result['stale']}): not counted in the goals; rerun it.\n" if result.get("stale") else ""
    return f"*{' · '.join(parts)}*{command} ({result['file']})\n{stale}"


def section(title: str, prefixes: list[str], results: list[dict]) -> str:
    out = []
    words = TABLE_FILTER.get(title)
    for result in results:
        if not any(result["name"] == p or result["name"].startswith(p + "-") for p in prefixes):
            continue
        tables = [t for t in result["tables"] if words is None or any(w in t["title"] for w in words)]
        if not tables:
            continue
        out.append(heading(result))
        out += [table_md(t) for t in tables]
        plot = (HERE / "results" / result["file"]).with_suffix(".png")
        if plot.is_file():
            out.append(f"![{result['name']}](results/{plot.name})\n")
    return "\n".join(out) if out else "_No results yet: run benchmarks/run_all.sh._\n"


def in_frame_against_alone(results: list[dict]) -> str:
    """Per node, on each GPU: its time in the frame (one timer query around the node,
    bench_pipeline.py) against its commands each timed alone (bench_passes.py), at 1080p with
    every node dirty. Where the first is well above the second, the GPU waited for the node's
    commands: its issuing, not its GPU work, sets its time in the frame."""
    out = []
    for machine in dict.fromkeys(machine_name(r["machine"]) for r in results if is_gpu(r["machine"])):
        in_frame = {row["node"]: row for m, row in rows(results, "pipeline", "Per node at 1920x1080", stale=True)
                    if machine_name(m) == machine}
        alone: dict[str, float] = {}
        for m, row in rows(results, "passes", "every node dirty", stale=True):
            if machine_name(m) == machine and row["size"] == "1920x1080":
                alone[row["node"]] = alone.get(row["node"], 0.0) + row["ms / frame (sum of medians)"]
        nodes = sorted((n for n in alone if n in in_frame), key=lambda n: -in_frame[n]["median ms"])
        if not nodes:
            continue
        used = [r for r in results if machine_name(r["machine"]) == machine and r["name"].split("-")[0] in
                ("pipeline", "passes")]
        commits = sorted({str(r["machine"].get("commit", "?"))[:7] for r in used})
        stale = " (stale: the engine changed since; not counted anywhere)" if any(r.get("stale") for r in used) else ""
        out += [f"#### {machine}: each node in the frame against its commands alone (1920x1080, every node dirty; "
                f"commit {', '.join(commits)}){stale}", "",
                "| node | in the frame ms | its commands, each alone, ms | frame / alone | CPU issue ms |",
                "|---|---|---|---|---|"]
        for n in nodes:
            row = in_frame[n]
            out.append(f"| {n} | {cell(row['median ms'])} | {cell(alone[n])} | {cell(row['median ms'] / alone[n])} | "
                       f"{cell(row.get('CPU issue ms', float('nan')))} |")
        out += ["", "- a node whose time in the frame is well above its commands' own kept the GPU waiting for its "
                    "commands: its issuing, not its GPU work, sets that time", ""]
    return "\n".join(out)


def rows(results: list[dict], name_prefix: str, title_word: str, stale: bool = False) -> list[tuple[dict, dict]]:
    """(machine, row) of every row of matching tables (of stale results too where ``stale``); a
    row without a size column gets the size its table's title names, as ``"size"``."""
    out = []
    for r in results:
        if r["name"].startswith(name_prefix) and (stale or not r.get("stale")):
            for t in r["tables"]:
                if title_word in t["title"]:
                    size = re.search(r"\b(\d+x\d+)\b", t["title"])
                    out += [(r["machine"], {"size": size.group(1) if size else "?", **row}) for row in t["rows"]]
    return out


def is_gpu(m: dict) -> bool:
    return "llvmpipe" not in str(m.get("gl_renderer", ""))


def machine_name(m: dict) -> str:
    renderer = str(m.get("gl_renderer", "?"))
    return "llvmpipe (CPU)" if "llvmpipe" in renderer else renderer.split("/")[0]


def goals(results: list[dict]) -> str:
    """Every goal of the report checked against the figures: met, or missed by how much."""
    lines = ["| goal | machine | measured | verdict |", "|---|---|---|---|"]

    def verdict(value: float, limit: float, higher_is_better: bool = False) -> str:
        ok = value >= limit if higher_is_better else value <= limit
        return "met" if ok else f"missed by {abs(value / limit - 1) * 100:.0f} %"
    for m, row in rows(results, "overhead", "Framework overhead"):
        gpu = is_gpu(m)
        limit = 1.05 if gpu else 1.10
        why = verdict(row["engine / plain"], limit)
        cpu, plain_cpu = row.get("engine CPU ms"), row.get("plain CPU ms")
        if why != "met" and gpu and cpu and plain_cpu and cpu > 1.5 * plain_cpu and cpu > 0.8 * row["engine ms"]:
            why += (f": the engine takes {cpu:.3g} ms of CPU to issue the frame against the replay's "
                    f"{plain_cpu:.3g} ms, so issuing, not the GPU, bounds it")
        lines.append(f"| framework overhead at {row['size']} <= {limit:.2f}x plain moderngl | {machine_name(m)} | "
                     f"{row['engine / plain']:.3f}x | {why} |")
    for m, row in rows(results, "pipeline", "GPU time"):
        if not is_gpu(m):
            continue
        limit = {"1920x1080": 2.0, "3840x2160": 6.0}.get(row["size"])
        if row["frame"] == "all dirty" and limit and isinstance(row["GPU"], float):
            lines.append(f"| patches/mre.yaml, every node dirty, GPU time < {limit:g} ms at {row['size']} | "
                         f"{machine_name(m)} | {row['GPU']:.3g} ms (CPU issue {row['CPU issue']:.3g} ms) | "
                         f"{verdict(row['GPU'], limit)} |")
        if row["frame"] == "camera only" and row["size"] == "1920x1080":
            issuing = row.get("issuing (less the waits)", row["CPU issue"])  # results before the waits were counted
            waits = (f", of which {row['of it waiting in read-backs']:.3g} ms waiting for the GPU in read-backs"
                     if "of it waiting in read-backs" in row else "")
            lines.append(f"| a camera-only frame of patches/mre.yaml issued in < 2 ms of CPU (1080p) | "
                         f"{machine_name(m)} | {issuing:.3g} ms issuing (wall {row['CPU issue']:.3g} ms{waits}; "
                         f"process CPU {row['process CPU']:.3g} ms) | {verdict(issuing, 2.0)} |")
    for r in results:  # the GPU's own work: each command of the frame timed alone, summed
        if not r["name"].startswith("passes") or r.get("stale") or not is_gpu(r["machine"]):
            continue
        for t in r["tables"]:
            size = re.search(r"\b(\d+x\d+)\b", t["title"])
            total = sum(row["ms / frame (sum of medians)"] for row in t["rows"])
            if size and size.group(1) == "1920x1080" and t["rows"]:
                frame = "every node dirty" if "every node dirty" in t["title"] else "camera only"
                lines.append(f"| patches/mre.yaml at 1080p ({frame}): its GPU commands, each timed alone, sum to "
                             f"< 2 ms | {machine_name(r['machine'])} | {total:.3g} ms | {verdict(total, 2.0)}: the "
                             f"GPU's own work; the frame's GPU time above also holds the gaps while it waits "
                             f"for commands |")
    for m, row in rows(results, "pipeline", "Memory"):
        if row.get("policy") in ("reuse", "lean"):
            frames = f", {row['frames']} frames" if row.get("frames") else ""
            lines.append(f"| peak pooled <= 1.25x minimal live set ({row['size']}, {row['policy']}{frames}) | {machine_name(m)} | "
                         f"{row['ratio']:.3f}x | {verdict(row['ratio'], 1.25)} |")
    in_frame = {(machine_name(m), row["size"], row["type"]): row["median ms"]
                for m, row in rows(results, "pipeline", "Per node") if is_gpu(m)}
    for m, row in rows(results, "overhead", "replayed alone"):
        if not is_gpu(m):
            continue
        limit = {"Fog": 3.0, "DoF": 3.0, "Glare": 3.0, "ToneMap": 2.0}.get(row["type"])
        model = row.get("model", "ok")
        if limit and row["x floor"] == row["x floor"]:
            judged = verdict(row["x floor"], limit) if model == "ok" else f"not counted: the floor's model is {model}"
            lines.append(f"| {row['type']} within {limit:g}x of its floor ({row['size']}) | {machine_name(m)} | "
                         f"{row['x floor']:.2f}x ({row['ms (median)']:.3g} ms) | {judged} |")
        absolute = {"DoF": 0.5, "Glare": 0.3, "FXAA": 0.1}.get(row["type"])
        if absolute and row["size"] == "1920x1080":
            frame_ms = in_frame.get((machine_name(m), row["size"], row["type"]))
            if frame_ms is None:
                lines.append(f"| {row['type']} <= {absolute} ms at 1080p | {machine_name(m)} | no in-frame figure "
                             f"(replayed alone: {row['ms (median)']:.3g} ms) | not judged |")
            else:
                lines.append(f"| {row['type']} <= {absolute} ms at 1080p, in the frame | {machine_name(m)} | "
                             f"{frame_ms:.3g} ms in the frame (replayed alone: {row['ms (median)']:.3g} ms) | "
                             f"{verdict(frame_ms, absolute)} |")
    shading = {(machine_name(m), row["size"]): row["own / trivial"]
               for m, row in rows(results, "overhead", "Draws") if row["node"] == "front"}
    for m, row in rows(results, "fill-front", "Front pass"):
        if not row["renderer"].startswith("FillFront (MRT"):
            continue
        if "x same-shader floor" in row:  # the floor draws FillFront's own program: the overhead goal applies
            limit = 1.05 if is_gpu(m) else 1.10
            lines.append(f"| FillFront within {limit:g}x of its own shader drawn by plain moderngl ({row['size']}, "
                         f"99k triangles) | {machine_name(m)} | {row['x same-shader floor']:.2f}x | "
                         f"{verdict(row['x same-shader floor'], limit)} |")
            continue
        ratio, own = row["x plain MRT"], shading.get((machine_name(m), row["size"]))
        why = (f"the same draws with FillFront's own program take {own:.2f}x a trivial program's time "
               f"(section 2): shading work the floor's one-line Lambert shader does not do"
               if own is not None and ratio > 1.25 else "-")
        lines.append(f"| FillFront against a plain moderngl MRT draw ({row['size']}, 99k triangles; the "
                     f"framework's own share is section 3) | {machine_name(m)} | {ratio:.2f}x | "
                     f"{why} |")
    fronts: dict = {}
    for m, row in rows(results, "fill-front", "Front pass"):
        fronts.setdefault((machine_name(m), row["size"], is_gpu(m)), {})[row["renderer"].split(" (")[0]] = row
    for (machine, size, gpu), got in fronts.items():
        ours = next((r for name, r in got.items() if name.startswith("FillFront + colour + depth read-back")), None)
        theirs = got.get("pyrender colour")
        if ours and theirs and size == "1920x1080":
            speedup = theirs["median ms"] / ours["median ms"]
            lines.append(f"| colour + depth with read-back >= 2x faster than pyrender (1080p, 99k triangles) | "
                         f"{machine} | {speedup:.2f}x ({ours['median ms']:.3g} against {theirs['median ms']:.3g} ms) | "
                         f"{verdict(speedup, 2.0, higher_is_better=True) if gpu else 'no goal on CPU'} |")
    for m, row in rows(results, "visbuffer", "FillFront raster"):
        gpu = "llvmpipe" not in str(m.get("gl_renderer", ""))
        if row["renderer"].startswith("FillFront raster: compute") and row["size"] == "1920x1080" \
                and row["scene"] in ("demo", "100k"):
            speedup = 1 / row["x hardware"]
            what = f"compute FillFront >= 3x faster than hardware ({row['scene']}, 1080p, {row['renderer'][27:-1]})"
            lines.append(f"| {what} | {machine_name(m)} | {speedup:.2f}x | "
                         f"{verdict(speedup, 3.0, higher_is_better=True) if gpu else 'no goal on CPU (auto keeps hardware)'} |")
    for m, row in rows(results, "throughput", "Video against PNG"):
        if row["patch"] == "orbit" and row["size"] == "1920x1080" and row["output"].startswith("H.264"):
            lines.append(f"| 1080p patches/mre_orbit.yaml to MP4 >= 0.9x the PNG-sequence rate | {machine_name(m)} | "
                         f"{row['of the PNG rate']:.3g}x ({row['frames/s']:.3g} frames/s) | "
                         f"{verdict(row['of the PNG rate'], 0.9, higher_is_better=True)} |")
    for m, row in rows(results, "visbuffer", "whole frame"):
        if row["raster"] == "compute" and "llvmpipe" not in str(m.get("gl_renderer", "")):
            lines.append(f"| patches/mre.yaml frame < 2 ms at {row['size']} (compute raster) | {machine_name(m)} | "
                         f"{row['frame ms (sum of nodes)']:.3g} ms | {verdict(row['frame ms (sum of nodes)'], 2.0)} |")
    for m, row in rows(results, "live-edit", "Live page"):
        limit = 16.7 if is_gpu(m) else 150.0
        lines.append(f"| live page: a tone-map control to the new image <= {limit:g} ms ({row['size']}) | "
                     f"{machine_name(m)} | {row['median ms']:.3g} ms | {verdict(row['median ms'], limit)} |")
    for m, row in rows(results, "live-edit", "Graph previews"):
        lines.append(f"| live page: thumbnails <= 0.1 of the frame ({row['frame']}) | {machine_name(m)} | "
                     f"{row['share']:.3g} ({row['thumbnails ms']:.3g} of {row['frame ms (render + read-back)']:.3g} ms) | "
                     f"{verdict(row['share'], 0.1)} |")
    lines += scale_goals(results, verdict)
    return "\n".join(lines) + "\n"


def scale_goals(results: list[dict], verdict) -> list[str]:
    """The scene-scale goals (benchmarks/bench_scale.py)."""
    lines = []
    for m, row in rows(results, "scale", "Camera-only frames"):
        if row["shadow"] != "none":
            continue
        if row["objects"] == 4000 and not is_gpu(m):
            lines.append(f"| camera-only frame of 4000 distinct objects <= 1.0x the plain per-object loop | "
                         f"{machine_name(m)} | {row['wall / plain']:.3g}x ({row['wall ms']:.3g} ms) | "
                         f"{verdict(row['wall / plain'], 1.0)} |")
        if row["objects"] == 10000 and is_gpu(m):
            lines.append(f"| 10,000 objects issued in < 2 ms of CPU per pass | {machine_name(m)} | "
                         f"{row['CPU issue ms']:.3g} ms | {verdict(row['CPU issue ms'], 2.0)} |")
    for m, row in rows(results, "scale", "Point light moves"):
        if row["objects"] == 1000 and not is_gpu(m):
            lines.append(f"| a point-light move with 1000 objects < 5x one front pass | {machine_name(m)} | "
                         f"{row['ratio']:.3g}x | {verdict(row['ratio'], 5.0)} |")
    for m, row in rows(results, "scale", "K instances"):
        if row["instances"] == 10000 and not is_gpu(m):
            lines.append(f"| 10,000 instances rebuilt in < 5 ms | {machine_name(m)} | "
                         f"{row['rebuild ms (Mesh node)']:.3g} ms | {verdict(row['rebuild ms (Mesh node)'], 5.0)} |")
    for m, row in rows(results, "scale", "One mesh file"):
        if is_gpu(m) or not 1_200_000 <= row["triangles"] <= 1_400_000:
            continue
        gb = row["peak GiB"] * 2 ** 30 / 1e9
        lines.append(f"| a 1.3M-triangle GLB rendered once in <= 5 s | {machine_name(m)} | "
                     f"{row['first render s']:.3g} s | {verdict(row['first render s'], 5.0)} |")
        lines.append(f"| ... with <= 1.2 GB peak memory | {machine_name(m)} | {gb:.3g} GB | {verdict(gb, 1.2)} |")
        if "cached load s" in row:
            lines.append(f"| ... loaded again from the mesh cache in < 0.5 s | {machine_name(m)} | "
                         f"{row['cached load s']:.3g} s | {verdict(row['cached load s'], 0.5)} |")
    return lines


def build(results_dir: Path) -> str:
    results = load(results_dir)
    machines = {}
    for r in results:
        m = r["machine"]
        machines.setdefault(machine_name(m), m)
    out = ["# MRE benchmarks", "",
           "Generated by `benchmarks/run_all.sh` (this file by `benchmarks/report.py` from `benchmarks/results/`): "
           "do not edit by hand; rerun. Every table names the machine, GL renderer, date and command that made it. "
           "On Mesa llvmpipe (CPU) times are wall clock after `glFinish`; on GPUs, timer queries.", "",
           "## Machines", "", "| machine | CPU | cores | GL renderer | platform |", "|---|---|---|---|---|"]
    out += [f"| {name} | {m.get('cpu', '?')} | {m.get('cores', '?')} | {m.get('gl_renderer', '?')} | "
            f"{m.get('platform', '?')} |" for name, m in machines.items()]
    out += ["", "## Goals", "", goals(results)]
    for title, prefixes, what in SECTIONS:
        out += [f"## {title}", "", what, "", section(title, prefixes, results)]
        if title.startswith("2. "):
            out.append(in_frame_against_alone(results))
    return "\n".join(out).rstrip() + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default=str(HERE / "results"))
    ap.add_argument("--out", default=str(HERE / "BENCHMARKS.md"))
    args = ap.parse_args()
    Path(args.out).write_text(build(Path(args.results)))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
