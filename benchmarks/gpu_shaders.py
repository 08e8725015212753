"""Compile every compute program of the built-in nodes on this device and print each failure's
whole compiler/linker log (the GPU check's first step: a driver that refuses a stage shows why).

    python benchmarks/gpu_shaders.py

Exit 1 when any program fails to compile."""
from __future__ import annotations

import sys

from mre_graph.errors import MreError
from mre_graph.resources import resource_dir
from mre_graph.render import visbuffer
from mre_graph.session import get_gpu
from mre_graph.gl.shaders import ShaderLibrary

MATERIALS = ("Constant_MRT", "PhongDirectional_MRT", "PhongPoint_MRT",
             "Constant_MRT_VSM", "PhongDirectional_MRT_VSM", "PhongPoint_MRT_VSM")


def programs(has_int64: bool):
    """(label, shader, defines) for every compute program the compute raster can build."""
    modes = ["two_pass", "count", "emulated64"] + (["atomic64"] if has_int64 else [])
    for mode in modes:
        for shader in visbuffer.RASTER_STAGES:
            defines = visbuffer.mode_defines(mode) if shader in visbuffer.MODE_STAGES else {}
            yield f"{shader} [{mode}]", shader, defines
    for name in MATERIALS:
        for fmt in ("rgba32f", "rgba16f"):
            yield (f"{name} resolve [{fmt}]", f"{name}.glsl",
                   {"MRE_RESOLVE": 1, "MRE_FRAGMENT": 1, "MRE_POSITION_FORMAT": fmt,
                    "MRE_LOC_COLOR": 0, "MRE_LOC_POSITION": 1, "MRE_LOC_NORMAL": 2})


def main() -> int:
    gpu = get_gpu()
    print(f"GL: {gpu.renderer} | {gpu.version}")
    library = ShaderLibrary([resource_dir("shaders")])
    has_int64 = gpu.device.has_int64_atomics
    failures = 0
    for label, shader, defines in programs(has_int64):
        try:
            gpu.compute_program(library, shader, defines)
            print(f"ok    {label}")
        except MreError as exc:
            failures += 1
            print(f"FAIL  {label}\n{exc}\n")
    print(f"{failures} of the compute programs failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
