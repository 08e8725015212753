"""The GPU: one moderngl context with its texture pool, program cache and pass runner."""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping

import moderngl
import numpy as np

from ..errors import MreError
from .sample import Sample
from .passes import FULLSCREEN_VS, LOCAL_SIZE, PASS_MODES, compute_source, draw_stage_source, fragment_source
from .shaders import ShaderLibrary, ShaderSource
from .textures import Format, Texture, TexturePool, get_format

BACKENDS = ("auto", "egl", "x11", "wgl", "darwin")
SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "lavapipe", "swiftshader")
# Data-centre GPUs whose graphics pipeline runs on a few SMs (few ROPs): compute wins there.
DATACENTRE_GPUS = ("H100", "H200", "H800", "GH200", "A100", "A800", "A30", "B100", "B200", "GB200")


def choose_pass_mode(renderer: str, version_code: int) -> str:
    """Compute on data-centre NVIDIA GPUs, fragment on software rasterisers and elsewhere."""
    if version_code < 430:
        return "fragment"
    lowered = renderer.lower()
    if any(name in lowered for name in SOFTWARE_RENDERERS):
        return "fragment"
    if any(name.lower() in lowered for name in DATACENTRE_GPUS):
        return "compute"
    return "fragment"


def create_context(backend: str = "auto") -> moderngl.Context:
    if backend not in BACKENDS:
        raise MreError(f"unknown GL backend '{backend}' (choose from {', '.join(BACKENDS)})")
    kwargs = {}
    if backend == "auto":
        if sys.platform.startswith("linux"):
            kwargs["backend"] = "egl"
    else:
        kwargs["backend"] = backend
    # ask for the newest core profile first: some drivers (NVIDIA) hand out exactly the
    # version required, and 3.3 has no compute shaders
    error = None
    for version in (460, 450, 430, 330):
        try:
            return moderngl.create_standalone_context(require=version, **kwargs)
        except Exception as exc:  # the driver's own message is the useful part
            error = exc
    raise MreError(f"cannot create an OpenGL 3.3 context with backend '{backend}': {error}") from None


class GPU:
    """Owns the GL context and everything allocated on it."""

    def __init__(self, ctx: moderngl.Context | None = None, backend: str = "auto",
                 pass_mode: str = "auto", shader_path: Iterable[Path] = ()):
        if pass_mode not in PASS_MODES:
            raise MreError(f"unknown pass mode '{pass_mode}' (choose from {', '.join(PASS_MODES)})")
        self.ctx = ctx or create_context(backend)
        self.renderer = self.ctx.info.get("GL_RENDERER", "?")
        self.vendor = self.ctx.info.get("GL_VENDOR", "?")
        self.version = self.ctx.info.get("GL_VERSION", "?")
        self.version_code = self.ctx.version_code
        self.software = any(s in self.renderer.lower() for s in SOFTWARE_RENDERERS)
        auto = choose_pass_mode(self.renderer, self.version_code)
        if pass_mode == "compute" and self.version_code < 430:
            raise MreError(f"--pass-mode compute needs OpenGL 4.3, this context is {self.version}")
        self.pass_mode = auto if pass_mode == "auto" else pass_mode
        self.pool = TexturePool(self.ctx)
        self.shaders = ShaderLibrary(list(shader_path))
        self._programs: dict[tuple, tuple[tuple, moderngl.Program | moderngl.ComputeShader]] = {}
        self._samplers: dict[tuple, moderngl.Sampler] = {}
        self._empty_vao: dict[int, moderngl.VertexArray] = {}
        self.recording: set[Path] | None = None  # files read by the node being evaluated

    # -- timing ---------------------------------------------------------------------------
    @property
    def timer_kind(self) -> str:
        """'gpu-query' on real GPUs, 'wall-finish' on software rasterisers (their queries read ~0)."""
        return "wall-finish" if self.software else "gpu-query"

    def finish(self) -> None:
        self.ctx.finish()

    # -- programs -------------------------------------------------------------------------
    def load_source(self, name: str | Path, base: Path | None = None) -> ShaderSource:
        source = self.shaders.load(name, base)
        if self.recording is not None:
            self.recording.update(source.files)
        return source

    def program(self, vertex: str | Path | None = None, fragment: str | Path | None = None,
                geometry: str | Path | None = None, defines: Mapping[str, Any] | None = None,
                base: Path | None = None) -> moderngl.Program:
        """A cached draw program from shader files (one file may serve several stages: each is
        compiled with ``MRE_VERTEX``, ``MRE_FRAGMENT`` or ``MRE_GEOMETRY`` defined); recompiled
        when a file changes."""
        defines = dict(defines or {})
        stages = {"vertex": vertex, "fragment": fragment, "geometry": geometry}
        sources = {k: self.load_source(v, base) for k, v in stages.items() if v is not None}
        key = ("draw", tuple((k, tuple(s.files)) for k, s in sources.items()), tuple(sorted(defines.items())))
        stamps = tuple(s.loaded_stamps for s in sources.values())

        def build():
            stages_src = {stage: draw_stage_source(src, stage, defines) for stage, src in sources.items()}
            try:
                return self.ctx.program(**{f"{stage}_shader": a.text for stage, a in stages_src.items()})
            except moderngl.Error as exc:
                raise _stage_error(str(exc), stages_src) from None
        return self._cached(key, stamps, build)

    def _cached(self, key: tuple, stamps: tuple, build):
        hit = self._programs.get(key)
        if hit is not None and hit[0] == stamps:
            return hit[1]
        if hit is not None:
            hit[1].release()
        program = build()
        self._programs[key] = (stamps, program)
        return program

    @staticmethod
    def _compile(make, assembly, what: str):
        try:
            return make()
        except moderngl.Error as exc:
            raise assembly.error(str(exc), what) from None

    def pass_program(self, shader: str | Path, formats: list[Format], defines: Mapping[str, Any] | None,
                     base: Path | None, mode: str):
        source = self.load_source(shader, base)
        defines = dict(defines or {})
        key = ("pass", mode, tuple(source.files), tuple(f.name for f in formats), tuple(sorted(defines.items())))

        def build():
            if mode == "compute":
                text = compute_source(source, [f.image for f in formats], defines)
                return self._compile(lambda: self.ctx.compute_shader(text.text), text, "compute pass")
            text = fragment_source(source, len(formats), defines)
            return self._compile(lambda: self.ctx.program(vertex_shader=FULLSCREEN_VS, fragment_shader=text.text),
                                 text, "fragment pass")
        return self._cached(key, source.loaded_stamps, build)

    # -- textures and samplers ----------------------------------------------------------------
    def texture(self, size: tuple[int, int], fmt: str | Format = "rgba16f", encoding: str = "linear") -> Texture:
        return self.pool.acquire(size, fmt, encoding)

    def upload(self, pixels: np.ndarray, fmt: str | Format = "rgba32f", encoding: str = "linear") -> Texture:
        """A pooled texture holding ``pixels`` (top row first, HxWxC)."""
        pixels = np.asarray(pixels, dtype=np.float32)
        if pixels.ndim == 2:
            pixels = pixels[..., None]
        fmt = get_format(fmt)
        if pixels.shape[2] != fmt.components:
            padded = np.zeros(pixels.shape[:2] + (fmt.components,), np.float32)
            padded[..., 3:] = 1.0
            n = min(fmt.components, pixels.shape[2])
            padded[..., :n] = pixels[..., :n]
            pixels = padded
        tex = self.texture((pixels.shape[1], pixels.shape[0]), fmt, encoding)
        tex.write(pixels)
        return tex

    def sampler(self, filter: str = "linear", wrap: str = "clamp") -> moderngl.Sampler:
        key = (filter, wrap)
        sampler = self._samplers.get(key)
        if sampler is None:
            filters = {"linear": (moderngl.LINEAR, moderngl.LINEAR),
                       "nearest": (moderngl.NEAREST, moderngl.NEAREST),
                       "mipmap": (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)}
            if filter not in filters:
                raise ValueError(f"unknown filter '{filter}'")
            repeat = wrap == "repeat"
            sampler = self.ctx.sampler(filter=filters[filter], repeat_x=repeat, repeat_y=repeat)
            if wrap == "border":
                sampler.border_color = (0.0, 0.0, 0.0, 0.0)
            self._samplers[key] = sampler
        return sampler

    def bind_textures(self, program, inputs: Mapping[str, Texture | Sample]) -> None:
        for unit, (name, value) in enumerate(inputs.items()):
            sample = value if isinstance(value, Sample) else Sample(value)
            sample.texture.gl.use(location=unit)
            self.sampler(sample.filter, sample.wrap).use(location=unit)
            if name in program:
                program[name].value = unit

    # -- passes ---------------------------------------------------------------------------
    def run_pass(self, shader: str | Path, outputs: Texture | list[Texture],
                 inputs: Mapping[str, Texture | Sample] | None = None,
                 uniforms: Mapping[str, Any] | None = None, defines: Mapping[str, Any] | None = None,
                 base: Path | None = None, mode: str | None = None) -> None:
        """Run a full-screen pass writing every pixel of ``outputs`` (all the same size)."""
        targets = outputs if isinstance(outputs, list) else [outputs]
        size = targets[0].size
        if any(t.size != size for t in targets):
            raise ValueError("all outputs of a pass must have the same size")
        mode = mode or self.pass_mode
        program = self.pass_program(shader, [t.format for t in targets], defines, base, mode)
        inputs = inputs or {}
        self.bind_textures(program, inputs)
        set_uniforms(program, dict(uniforms or {}, mre_size=size))
        if mode == "compute":
            for i, tex in enumerate(targets):
                tex.gl.bind_to_image(i, read=False, write=True)
            program.run(math.ceil(size[0] / LOCAL_SIZE[0]), math.ceil(size[1] / LOCAL_SIZE[1]))
            self.ctx.memory_barrier()
        else:
            fbo = targets[0].framebuffer() if len(targets) == 1 else \
                self.ctx.framebuffer(color_attachments=[t.gl for t in targets])
            fbo.use()
            self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND | moderngl.CULL_FACE)
            self._vao(program).render(moderngl.TRIANGLES, vertices=3)
            if len(targets) > 1:
                fbo.release()

    def _vao(self, program) -> moderngl.VertexArray:
        vao = self._empty_vao.get(program.glo)
        if vao is None or vao.program is not program:
            vao = self.ctx.vertex_array(program, [])
            self._empty_vao[program.glo] = vao
        return vao

    def release(self) -> None:
        self.pool.clear()
        for _, program in self._programs.values():
            program.release()
        self._programs.clear()
        self.ctx.release()


def _stage_error(log: str, stages: dict) -> Exception:
    """Map a program's log to files: moderngl prints each failing stage under its name."""
    sections, current = {}, None
    for line in log.splitlines():
        name = line.strip().removesuffix("_shader")
        if name in stages:
            current = name
        elif current is not None:
            sections.setdefault(current, []).append(line)
    for stage, lines in sections.items():
        if any(line.strip() for line in lines):
            return stages[stage].error("\n".join(lines), f"{stage} shader")
    first = next(iter(stages.values()))
    return first.error(log, "program")


def set_uniforms(program, uniforms: Mapping[str, Any]) -> None:
    """Set uniforms by name; names the driver optimised away are skipped."""
    for name, value in uniforms.items():
        if name not in program:
            continue
        member = program[name]
        if isinstance(value, np.ndarray):
            if value.shape == (4, 4) or value.shape == (3, 3):
                value = value.T  # numpy is row-major, GLSL matrices column-major
            dtype = "i4" if value.dtype.kind in "iub" else "f4"
            member.write(np.ascontiguousarray(value, dtype=dtype).tobytes())
        elif isinstance(value, bool):
            member.value = int(value)
        elif isinstance(value, (list, tuple)) and value and isinstance(value[0], (list, tuple)):
            member.write(np.asarray(value, dtype="f4").tobytes())
        else:
            member.value = value
