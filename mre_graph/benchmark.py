"""The shared benchmark harness: warm-up, repeats, median/min/max, machine info, tables.

Every benchmark (``mre bench`` and the scripts in ``benchmarks/``) takes its
figures through :func:`measure` and writes them with :func:`write_report`, so
all numbers are taken and reported the same way.
"""
from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from .gl.timing import gpu_timer


def machine_info(gpu: Any = None) -> dict[str, Any]:
    """Where the figures were taken: CPU, cores, Python, GL renderer."""
    info: dict[str, Any] = {
        "command": _command(),
        "commit": source_commit(),
        "platform": f"{platform.system()} {platform.machine()}",
        "python": platform.python_version(),
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    if gpu is not None:
        from .gl.context import choose_pass_mode
        info.update({"gl_renderer": gpu.renderer, "gl_version": gpu.version, "gl_vendor": gpu.vendor,
                     "pass_mode_auto": choose_pass_mode(gpu.renderer, gpu.version_code), "timing": gpu.timer_kind})
    return info


# What the benchmarks measure, as git pathspecs from the repository's root (benchmarks/report.py
# marks a result stale when one of the files it measures changed after its commit).
MEASURED_PATHS = ("mre_graph", "nodes", "shaders", "patches", "benchmarks", "pyproject.toml",
                  ":(exclude)benchmarks/results", ":(exclude)benchmarks/BENCHMARKS.md")


def source_commit(root: Path | None = None) -> str:
    """The commit the figures were taken at: ``MRE_COMMIT`` (set where the tree travels
    without its git folder), else the checkout's HEAD, with ``+dirty`` for local changes to
    what a benchmark measures (:data:`MEASURED_PATHS`: the engine, the built-in nodes, shaders
    and patches, the benchmark scripts; not the outputs a run rewrites as it goes, nor the
    docs and tests)."""
    if os.environ.get("MRE_COMMIT"):
        return os.environ["MRE_COMMIT"]
    import subprocess
    here = root or Path(__file__).resolve().parent.parent
    try:
        # the checkout around the package (an installed copy inside the checkout's virtual
        # environment too): its whole tree, not the package's folder, says whether it is dirty
        root = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=here, capture_output=True, text=True,
                              timeout=10).stdout.strip() or here
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", *MEASURED_PATHS],
                               cwd=root, capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (head + ("+dirty" if dirty else "")) if head else "unknown"


def _command() -> str:
    """The command that made the figures, as typed from the repository's root."""
    args = [_relative(a) for a in sys.argv]
    if args and args[0].endswith(".py"):
        return " ".join(["python", *args])
    return " ".join(["mre" if args and Path(args[0]).name in ("mre", "__main__.py") else args[0], *args[1:]])


def _relative(arg: str) -> str:
    """A path under the working folder, relative to it (other arguments as they are)."""
    try:
        path = Path(arg)
        if path.is_absolute() and path.is_relative_to(Path.cwd()):
            return os.path.relpath(path)
    except (OSError, ValueError):
        pass
    return arg


# Peak DRAM bandwidth of known GPUs (vendors' datasheets), GB/s; matched in the GL renderer string
# in this order (the first match wins: "H100 PCIe" before "H100").
PEAK_BANDWIDTH_GBPS = (("h200", 4800.0), ("h100 pcie", 2000.0), ("h100 nvl", 3900.0), ("h100", 3350.0),
                       ("a100-sxm4-80gb", 2039.0), ("a100 80gb", 1935.0), ("a100", 1555.0), ("l40s", 864.0),
                       ("l40", 864.0), ("l4", 300.0))


def peak_bandwidth(renderer: str) -> float | None:
    """The device's peak DRAM bandwidth in bytes per millisecond, where its datasheet is known."""
    name = renderer.lower()
    for key, gbps in PEAK_BANDWIDTH_GBPS:
        if key in name:
            return gbps * 1e6
    return None


def machine_tag(info: dict[str, Any]) -> str:
    """A short file-name tag for the machine: 'llvmpipe', 'nvidia-h100', ..."""
    renderer = str(info.get("gl_renderer", "")).lower()
    if "llvmpipe" in renderer:
        return "cpu-llvmpipe"
    for name in ("h200", "h100", "a100", "l40", "rtx"):
        if name in renderer:
            return f"gpu-{name}"
    return "".join(c if c.isalnum() else "-" for c in renderer.split("/")[0]).strip("-")[:24] or "unknown"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


@dataclass
class Samples:
    """Repeated timings in milliseconds."""

    values: list[float] = field(default_factory=list)

    @property
    def median(self) -> float:
        return statistics.median(self.values) if self.values else float("nan")

    @property
    def min(self) -> float:
        return min(self.values) if self.values else float("nan")

    @property
    def max(self) -> float:
        return max(self.values) if self.values else float("nan")

    @property
    def spread(self) -> float:
        """(max - min) / median: how far apart the repeats fell (0: all alike)."""
        return (self.max - self.min) / self.median if self.values and self.median else float("nan")

    def summary(self) -> dict[str, float]:
        return {"median_ms": self.median, "min_ms": self.min, "max_ms": self.max, "spread": self.spread,
                "n": len(self.values)}


def measure(fn: Callable[[], Any], repeats: int = 10, warmup: int = 2,
            sync: Callable[[], Any] | None = None, timer: Callable[[], float] | None = None) -> Samples:
    """Time ``fn`` by wall clock (after ``sync``, e.g. ``ctx.finish``) or by ``timer`` (returns ms).

    ``timer`` is for GPU timer queries: it is called after each run and returns the time it measured.
    """
    samples = Samples()
    for i in range(warmup + repeats):
        if sync:
            sync()
        t0 = time.perf_counter()
        fn()
        if sync:
            sync()
        elapsed = timer() if timer else (time.perf_counter() - t0) * 1e3
        if i >= warmup:
            samples.values.append(elapsed)
    return samples


def measure_gpu(gpu: Any, fn: Callable[[], Any], repeats: int = 10, warmup: int = 2) -> Samples:
    """GPU time of ``fn`` as the scheduler times nodes (:func:`.gl.timing.gpu_timer`: a timer
    query on GPUs, wall clock between two ``glFinish`` on software rasterisers)."""
    samples = Samples()
    for i in range(warmup + repeats):
        with gpu_timer(gpu) as timing:
            fn()
        if i >= warmup:
            samples.values.append(timing.ms)
    return samples


def pareto(points: Sequence[tuple[float, float]]) -> list[bool]:
    """Which (time, error) points are on the front: no other point is at least as fast and at
    least as accurate (and different). Pass medians, of enough repeats that the times of
    neighbouring settings are told apart (the scripts say how many)."""
    return [not any(t2 <= t and e2 <= e and (t2, e2) != (t, e) for t2, e2 in points) for t, e in points]


@dataclass
class Table:
    """A result table: named columns, rows of values; printed as Markdown."""

    title: str
    columns: Sequence[str]
    rows: list[list[Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def add(self, *row: Any) -> None:
        if len(row) != len(self.columns):
            raise ValueError(f"row has {len(row)} values, table '{self.title}' has {len(self.columns)} columns")
        self.rows.append(list(row))

    def markdown(self) -> str:
        lines = [f"### {self.title}", "", "| " + " | ".join(self.columns) + " |",
                 "|" + "|".join("---" for _ in self.columns) + "|"]
        lines += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in self.rows]
        lines += [""] + [f"- {n}" for n in self.notes]
        return "\n".join(lines).rstrip() + "\n"

    def rows_as_dicts(self) -> list[dict[str, Any]]:
        return [dict(zip(self.columns, r)) for r in self.rows]

    def to_dict(self) -> dict[str, Any]:
        return {"title": self.title, "columns": list(self.columns), "rows": self.rows_as_dicts(), "notes": self.notes}


def _cell(v: Any) -> str:
    if isinstance(v, float):
        if v != v:
            return "-"
        return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.3e}"
    return str(v)


def write_report(name: str, tables: Sequence[Table], info: dict[str, Any], out_dir: str | Path,
                 quiet: bool = False) -> tuple[Path, Path]:
    """Write ``name.md`` and ``name.json`` into ``out_dir`` and print the Markdown."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    machine = ", ".join(f"{k}: {info[k]}" for k in ("cpu", "cores", "gl_renderer", "date", "commit") if k in info)
    command = f"Command: `{info['command']}`\n\n" if "command" in info else ""
    text = f"## {name}\n\nMachine: {machine}\n\n{command}" + "\n".join(t.markdown() for t in tables)
    md, js = out_dir / f"{name}.md", out_dir / f"{name}.json"
    md.write_text(text)
    js.write_text(json.dumps({"name": name, "machine": info, "tables": [t.to_dict() for t in tables]},
                             indent=2, default=str))
    if not quiet:
        print(text)
    return md, js


def plot_tradeoff(series: dict[str, list[tuple[float, float, str]]], path: str | Path, xlabel: str, ylabel: str,
                  title: str, front: list[tuple[float, float]] | None = None) -> Path | None:
    """A speed/error scatter (log time axis), one marker per series, optional Pareto line.

    Needs matplotlib; without it nothing is written and None is returned.
    """
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot")
        return None
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (label, points), marker in zip(series.items(), "o^xsd"):
        if not points:
            continue
        ax.scatter([p[0] for p in points], [p[1] for p in points], marker=marker, label=label, alpha=0.75)
        for x, y, note in points:
            if note:
                ax.annotate(note, (x, y), fontsize=6)
    if front:
        ax.plot(*zip(*sorted(front)), "k--", linewidth=1, label="Pareto front")
    ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"wrote {path}")
    return Path(path)
