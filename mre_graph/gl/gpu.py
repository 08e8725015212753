"""The GPU: one moderngl context with its program and sampler caches, passes and draws.

Nodes never call this directly: :class:`mre_graph.context.EvalContext` is their one
door, and it records what each node acquired and read. The GPU holds no per-node or
per-session state.
"""
from __future__ import annotations

import ctypes
import functools
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence

import moderngl
import numpy as np

from ..errors import Code, Diagnostic, MreError, ShaderError
from .context import create_context, is_datacentre, is_software
from .entry import function
from .passes import (FULLSCREEN_VS, LOCAL_SIZE, compute_source, compute_stage_source, draw_stage_source, encode_source,
                     fragment_source)
from .sample import Sample
from .shaders import ShaderLibrary
from .targets import RenderTarget
from .textures import Format, OwnedTexture, Texture

Cull = Literal["back", "front", "none"]
ImageAccess = Literal["read", "write", "read_write"]
_IMAGE_ACCESS = {"read": (True, False), "write": (False, True), "read_write": (True, True)}
_FILTERS = {"linear": (moderngl.LINEAR, moderngl.LINEAR), "nearest": (moderngl.NEAREST, moderngl.NEAREST),
            "mipmap": (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR),
            # (minification, magnification) where a glTF sampler magnifies with the nearest texel only
            "linear-magnify-nearest": (moderngl.LINEAR, moderngl.NEAREST),
            "mipmap-magnify-nearest": (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.NEAREST)}
_serials = itertools.count(1)
SRGB8_ALPHA8 = 0x8C43
HALF_MAX = 65504.0
GL_CLIP_DISTANCE0 = 0x3000
GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_MIRRORED_REPEAT = 0x2802, 0x2803, 0x8370


@dataclass(eq=False)
class Program:
    """A compiled program, the shader files it came from and the uniform names its source
    declares (active or not). ``serial`` is unique for the process: caches key on it."""

    gl: Any  # moderngl.Program or moderngl.ComputeShader
    files: tuple[Path, ...]
    declared: frozenset[str]
    serial: int
    members: dict[str, Any] = field(init=False, repr=False)  # active uniform name -> moderngl member
    written: dict[str, Any] = field(init=False, repr=False)  # uniform name -> the value last sent

    def __post_init__(self) -> None:
        # looked up once: moderngl answers `name in program` by walking all its members
        self.members = {name: self.gl[name] for name in self.gl}
        self.written = {}

    def __contains__(self, name: str) -> bool:
        """Whether the driver kept the uniform (it drops unused ones)."""
        return name in self.members

    def release(self) -> None:
        self.gl.release()


@dataclass(frozen=True)
class DeviceInfo:
    """What the device can do, for nodes that pick an algorithm by it (``ctx.device``).

    ``has_int64_atomics``: 64-bit integer atomics on buffers (``GL_NV_shader_atomic_int64``,
    with the ``uint64_t`` type of ``GL_ARB_gpu_shader_int64``); Mesa llvmpipe has the type but
    not the atomics. ``datacentre``: an NVIDIA data-centre GPU (H100, A100, ...), whose graphics
    pipeline runs on a few SMs and ROPs, so compute work beats rasterisation there."""

    renderer: str
    version_code: int
    extensions: frozenset[str]
    software: bool
    datacentre: bool
    max_work_groups: tuple[int, int, int]

    @property
    def has_compute(self) -> bool:
        return self.version_code >= 430

    @property
    def has_int64(self) -> bool:
        return "GL_ARB_gpu_shader_int64" in self.extensions

    @property
    def has_int64_atomics(self) -> bool:
        return self.has_int64 and "GL_NV_shader_atomic_int64" in self.extensions


@dataclass(frozen=True)
class Indirect:
    """Work-group counts read by the GPU from a buffer (three uints at ``offset``, a multiple
    of 4), for ``compute(..., groups=Indirect(buffer, offset))``: counts that earlier passes
    computed never travel back to the CPU."""

    buffer: Any  # moderngl.Buffer
    offset: int = 0


class GPU:
    """Owns the GL context and what is shared by every session on it (programs, samplers)."""

    def __init__(self, ctx: moderngl.Context | None = None, backend: str = "auto"):
        self.ctx = ctx or create_context(backend)
        self.thread: int | None = None  # the thread whose context this is (None: a host application's)
        self.renderer = self.ctx.info.get("GL_RENDERER", "?")
        self.vendor = self.ctx.info.get("GL_VENDOR", "?")
        self.version = self.ctx.info.get("GL_VERSION", "?")
        self.version_code = self.ctx.version_code
        self.software = is_software(self.renderer)
        self._programs: dict[tuple, tuple[tuple, Program]] = {}
        self._failed: dict[tuple, tuple[tuple, ShaderError]] = {}
        self._samplers: dict[tuple, moderngl.Sampler] = {}
        self._fullscreen: dict[int, moderngl.VertexArray] = {}
        self._device: DeviceInfo | None = None

    @property
    def extensions(self) -> frozenset[str]:
        """The GL extensions the context reports."""
        return self.device.extensions

    @property
    def has_int64_atomics(self) -> bool:
        return self.device.has_int64_atomics

    @property
    def device(self) -> DeviceInfo:
        """What the device can do (extensions, compute, 64-bit atomics), queried once."""
        if self._device is None:
            info = self.ctx.info
            groups = tuple(int(v) for v in info.get("GL_MAX_COMPUTE_WORK_GROUP_COUNT", (65535,) * 3))
            self._device = DeviceInfo(self.renderer, self.version_code, frozenset(self.ctx.extensions),
                                      self.software, is_datacentre(self.renderer), groups)  # type: ignore[arg-type]
        return self._device

    # -- timing ---------------------------------------------------------------------------
    @property
    def timer_kind(self) -> str:
        """'gpu-query' on real GPUs, 'wall-finish' on software rasterisers (their queries read ~0)."""
        return "wall-finish" if self.software else "gpu-query"

    def finish(self) -> None:
        self.ctx.finish()

    # -- programs -------------------------------------------------------------------------
    def program(self, library: ShaderLibrary, vertex: str | Path | None = None, fragment: str | Path | None = None,
                geometry: str | Path | None = None, defines: Mapping[str, Any] | None = None,
                base: Path | None = None) -> Program:
        """A cached draw program from shader files found on ``library``'s path (one file may serve
        several stages: each is compiled with ``MRE_VERTEX``, ``MRE_FRAGMENT`` or ``MRE_GEOMETRY``
        defined); recompiled when a file changes. Programs are cached by the files they came from,
        so sessions with different shader paths share what they have in common."""
        defines = dict(defines or {})
        stages = {"vertex": vertex, "fragment": fragment, "geometry": geometry}
        sources = {k: library.load(v, base) for k, v in stages.items() if v is not None}
        key = ("draw", tuple((k, tuple(s.files)) for k, s in sources.items()), tuple(sorted(defines.items())))
        stamps = tuple(s.loaded_stamps for s in sources.values())

        def build() -> Program:
            assembled = {stage: draw_stage_source(src, stage, defines) for stage, src in sources.items()}
            try:
                gl = self.ctx.program(**{f"{stage}_shader": a.text for stage, a in assembled.items()})
            except moderngl.Error as exc:
                raise _stage_error(str(exc), assembled) from None
            declared = frozenset().union(*(a.declared_uniforms() for a in assembled.values()))
            return Program(gl, _files(sources.values()), declared, next(_serials))
        return self._cached(key, stamps, build)

    def pass_program(self, library: ShaderLibrary, shader: str | Path, formats: Sequence[Format],
                     defines: Mapping[str, Any] | None, base: Path | None, mode: str) -> Program:
        """A full-screen pass (see :mod:`.passes`) compiled as a compute or a fragment shader."""
        source = library.load(shader, base)
        defines = dict(defines or {})
        key = ("pass", mode, tuple(source.files), tuple(f.name for f in formats), tuple(sorted(defines.items())))

        def build() -> Program:
            if mode == "compute":
                text = compute_source(source, [f.image for f in formats], defines)
                make = lambda: self.ctx.compute_shader(text.text)  # noqa: E731
            else:
                text = fragment_source(source, len(formats), defines)
                make = lambda: self.ctx.program(vertex_shader=FULLSCREEN_VS, fragment_shader=text.text)  # noqa: E731
            try:
                gl = make()
            except moderngl.Error as exc:
                raise text.error(str(exc), f"{mode} pass") from None
            return Program(gl, _files([source]), text.declared_uniforms(), next(_serials))
        return self._cached(key, source.loaded_stamps, build)

    def encode_program(self, library: ShaderLibrary, shader: str | Path, defines: Mapping[str, Any] | None,
                       base: Path | None, channels: int) -> Program:
        """A one-output full-screen pass folded into the 8-bit encode (:func:`.passes.encode_source`)."""
        from ..resources import resource_dir

        source = library.load(shader, base)
        encode = ShaderLibrary([resource_dir("shaders")]).load("encode_8bit.glsl")
        defines = dict(defines or {})
        key = ("encode", channels, tuple(source.files), tuple(sorted(defines.items())))

        def build() -> Program:
            text = encode_source(source, encode, channels, defines)
            try:
                gl = self.ctx.compute_shader(text.text)
            except moderngl.Error as exc:
                raise text.error(str(exc), "pass folded into the 8-bit encode") from None
            return Program(gl, _files([source, encode]), text.declared_uniforms(), next(_serials))
        return self._cached(key, source.loaded_stamps + encode.loaded_stamps, build)

    def compute_program(self, library: ShaderLibrary, shader: str | Path, defines: Mapping[str, Any] | None = None,
                        base: Path | None = None) -> Program:
        """A cached general compute program from one shader file found on ``library``'s path (see
        :func:`.passes.compute_stage_source`); recompiled when a file changes."""
        if self.version_code < 430:
            raise MreError(f"compute shaders need OpenGL 4.3; this context is {self.version}", code=Code.DEVICE_LIMIT)
        source = library.load(shader, base)
        defines = dict(defines or {})
        key = ("compute", tuple(source.files), tuple(sorted(defines.items())))

        def build() -> Program:
            text = compute_stage_source(source, defines)
            try:
                gl = self.ctx.compute_shader(text.text)
            except moderngl.Error as exc:
                raise text.error(str(exc), "compute shader") from None
            return Program(gl, _files([source]), text.declared_uniforms(), next(_serials))
        return self._cached(key, source.loaded_stamps, build)

    def _cached(self, key: tuple, stamps: tuple, build) -> Program:
        """The program for ``key``, built once per version of its files. A build that fails is
        remembered too: a node that falls back on a compile error (FillFront's ``raster: auto``)
        must not pay a failing compile every frame; editing the file tries again."""
        failed = self._failed.get(key)
        if failed is not None and failed[0] == stamps:
            raise failed[1]
        hit = self._programs.get(key)
        if hit is not None and hit[0] == stamps:
            return hit[1]
        if hit is not None:
            hit[1].release()
            del self._programs[key]
        try:
            program = build()
        except ShaderError as exc:
            self._failed[key] = (stamps, exc)
            raise
        self._failed.pop(key, None)
        self._programs[key] = (stamps, program)
        return program

    # -- samplers and binding ---------------------------------------------------------------
    def sampler(self, filter: str = "linear", wrap: str | tuple[str, str] = "clamp") -> moderngl.Sampler:
        """A sampler object, made once per (filter, wrap); ``wrap`` is one mode or one per axis (s, t)."""
        key = (filter, wrap)
        sampler = self._samplers.get(key)
        if sampler is None:
            if filter not in _FILTERS:
                raise ValueError(f"unknown filter '{filter}'")
            wrap_s, wrap_t = (wrap, wrap) if isinstance(wrap, str) else wrap
            sampler = self.ctx.sampler(filter=_FILTERS[filter], repeat_x=wrap_s == "repeat",
                                       repeat_y=wrap_t == "repeat")
            if "border" in (wrap_s, wrap_t):
                sampler.border_color = (0.0, 0.0, 0.0, 0.0)
            for axis, mode in ((GL_TEXTURE_WRAP_S, wrap_s), (GL_TEXTURE_WRAP_T, wrap_t)):
                if mode == "mirror":  # moderngl's samplers repeat or clamp: mirroring is set through GL
                    self._sampler_parameter(sampler._glo, axis, GL_MIRRORED_REPEAT)
            self._samplers[key] = sampler
        return sampler

    @functools.cached_property
    def _sampler_parameter(self):
        return function("glSamplerParameteri", None, ctypes.c_uint, ctypes.c_uint, ctypes.c_int)

    def bind(self, program: Program, textures: Mapping[str, Any]) -> None:
        """Bind textures (Texture, OwnedTexture or Sample) to units and point samplers at them."""
        for unit, (name, value) in enumerate(textures.items()):
            sample = value if isinstance(value, Sample) else Sample(value)
            sample.texture.gl.use(location=unit)
            self.sampler(sample.filter, sample.wrap).use(location=unit)
            member = program.members.get(name)
            if member is not None:
                member.value = unit

    # -- passes and draws --------------------------------------------------------------------
    def run_pass(self, program: Program, targets: Sequence[Texture], textures: Mapping[str, Any],
                 uniforms: Mapping[str, Any], mode: str, shader: str | Path = "") -> None:
        """Run a full-screen pass writing every pixel of ``targets`` (all the same size).

        Every uniform and texture name must be declared by the pass's source: a name it does
        not declare is a misspelling, and would otherwise vanish without a trace."""
        size = targets[0].size
        if any(t.size != size for t in targets):
            raise ValueError("all outputs of a pass must have the same size")
        check_declared(program, textures, uniforms, shader)
        self.bind(program, textures)
        set_uniforms(program, uniforms)
        set_uniforms(program, {"mre_size": size})
        if mode == "compute":
            for i, tex in enumerate(targets):
                tex.gl.bind_to_image(i, read=False, write=True)
            program.gl.run(math.ceil(size[0] / LOCAL_SIZE[0]), math.ceil(size[1] / LOCAL_SIZE[1]))
            self.ctx.memory_barrier()
            return
        target = RenderTarget(self.ctx, list(targets)) if len(targets) > 1 else None
        fbo = target.fbo if target else targets[0].framebuffer()
        fbo.use()
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND | moderngl.CULL_FACE)
        self._fullscreen_vao(program.gl).render(moderngl.TRIANGLES, vertices=3)
        if target is not None:
            target.release()

    def compute(self, program: Program, groups: "Sequence[int] | Indirect", buffers: Mapping[int, Any],
                images: Mapping[int, tuple[Any, ImageAccess]], textures: Mapping[str, Any],
                uniforms: Mapping[str, Any], shader: str | Path = "", barrier: bool = True) -> None:
        """Dispatch a compute program: ``groups`` work groups (x[, y[, z]]) or an :class:`Indirect`
        count; storage buffers bound at their ``binding`` points (a buffer, or (buffer, offset,
        size)), images at theirs with an access of ``read``, ``write`` or ``read_write``, sampled
        textures by uniform name. Every uniform and texture name must be declared by the source.
        ``barrier`` (default) makes what it wrote visible to every later GL command."""
        declared = program.declared
        if not (declared.issuperset(uniforms) and declared.issuperset(textures)):
            undeclared = [n for n in (*textures, *uniforms) if n not in declared]
            raise MreError(Diagnostic(
                f"{Path(shader).name or 'compute shader'} declares no uniform "
                f"{', '.join(repr(n) for n in undeclared)}", code=Code.UNDECLARED_UNIFORM))
        if not isinstance(groups, Indirect):
            counts = (tuple(int(g) for g in groups) + (1, 1))[:3]
            limit = self.device.max_work_groups
            if any(g < 0 for g in counts) or any(g > m for g, m in zip(counts, limit)):
                raise MreError(f"{Path(shader).name or 'compute shader'}: {counts} work groups are over this "
                               f"device's limits {limit}", code=Code.DEVICE_LIMIT)
            if 0 in counts:
                return
        for binding, value in buffers.items():
            buffer, offset, size = value if isinstance(value, tuple) else (value, 0, -1)
            buffer.bind_to_storage_buffer(binding, offset=offset, size=size)
        for binding, (texture, access) in images.items():
            if access not in _IMAGE_ACCESS:
                raise ValueError(f"image access must be one of {', '.join(_IMAGE_ACCESS)}, got {access!r}")
            read, write = _IMAGE_ACCESS[access]
            texture.gl.bind_to_image(binding, read=read, write=write)
        self.bind(program, textures)
        set_uniforms(program, uniforms)
        if isinstance(groups, Indirect):
            program.gl.run_indirect(groups.buffer, groups.offset)
        else:
            program.gl.run(*counts)
        if barrier:
            self.ctx.memory_barrier()

    def _fullscreen_vao(self, program) -> moderngl.VertexArray:
        vao = self._fullscreen.get(program.glo)
        if vao is None or vao.program is not program:
            vao = self.ctx.vertex_array(program, [])
            self._fullscreen[program.glo] = vao
        return vao

    def draw(self, target: RenderTarget, program: Program, vao: moderngl.VertexArray,
             uniforms: Mapping[str, Any], textures: Mapping[str, Any], instances: int = 1,
             cull: Cull = "back", depth_test: bool = True) -> None:
        """One (instanced) indexed draw into a render target; unknown uniforms are skipped
        (material shaders share one uniform set and use what they need)."""
        self._draw_state(target, program, uniforms, textures, cull, depth_test)
        vao.render(moderngl.TRIANGLES, instances=instances)
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)

    def draw_indirect(self, target: RenderTarget, program: Program, vao: moderngl.VertexArray,
                      uniforms: Mapping[str, Any], textures: Mapping[str, Any], commands: moderngl.Buffer,
                      first: int, count: int, cull: Cull = "back", depth_test: bool = True,
                      clip_planes: int = 0) -> None:
        """``count`` indexed draws in one call (glMultiDrawElementsIndirect), read from ``commands``
        from the ``first``-th on: five uints each (index count, instance count, first index, base
        vertex, base instance). ``clip_planes`` user clip distances are enabled for the call."""
        if count <= 0:
            return
        self._draw_state(target, program, uniforms, textures, cull, depth_test)
        for k in range(clip_planes):
            self.ctx.enable_direct(GL_CLIP_DISTANCE0 + k)
        vao.render_indirect(commands, moderngl.TRIANGLES, count=count, first=first)
        for k in range(clip_planes):
            self.ctx.disable_direct(GL_CLIP_DISTANCE0 + k)
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)

    def _draw_state(self, target: RenderTarget, program: Program, uniforms: Mapping[str, Any],
                    textures: Mapping[str, Any], cull: Cull, depth_test: bool) -> None:
        target.fbo.use()
        self.bind(program, textures)
        set_uniforms(program, uniforms)
        if depth_test:
            self.ctx.enable(moderngl.DEPTH_TEST)
            self.ctx.depth_func = "<"
        else:
            self.ctx.disable(moderngl.DEPTH_TEST)
        if cull == "none":
            self.ctx.disable(moderngl.CULL_FACE)
        else:
            self.ctx.enable(moderngl.CULL_FACE)
            self.ctx.cull_face = cull

    @property
    def has_multi_draw(self) -> bool:
        """Indirect multi-draws with a base instance (OpenGL 4.3): what batched drawing needs."""
        return self.version_code >= 430

    # -- objects nodes own -------------------------------------------------------------------
    def buffer(self, data: bytes | np.ndarray) -> moderngl.Buffer:
        return self.ctx.buffer(data if isinstance(data, bytes) else np.ascontiguousarray(data).tobytes())

    def concat_buffers(self, parts: Sequence[moderngl.Buffer]) -> moderngl.Buffer:
        """One buffer holding ``parts`` back to back, copied on the GPU."""
        out = self.ctx.buffer(reserve=max(1, sum(p.size for p in parts)))
        offset = 0
        for part in parts:
            self.ctx.copy_buffer(out, part, part.size, 0, offset)
            offset += part.size
        return out

    def storage_buffer(self, size: int) -> moderngl.Buffer:
        """A zero-filled GPU buffer of ``size`` bytes for compute shaders to read and write."""
        if size < 1:
            raise ValueError(f"a storage buffer needs at least 1 byte, got {size}")
        buffer = self.ctx.buffer(reserve=int(size))
        buffer.clear()
        return buffer

    def vertex_array(self, program: Program, content: list, index_buffer: moderngl.Buffer | None = None,
                     index_element_size: int = 4) -> moderngl.VertexArray:
        return self.ctx.vertex_array(program.gl, content, index_buffer=index_buffer,
                                     index_element_size=index_element_size, skip_errors=True)

    def cube_texture(self, faces: np.ndarray, mipmaps: bool = True) -> OwnedTexture:
        """An RGBA16F cube map from (6, n, n, 4) float faces (+X, -X, +Y, -Y, +Z, -Z); values are
        clamped to the half-float range (65504) and NaN stored as 0."""
        n = faces.shape[1]
        half = np.nan_to_num(np.clip(faces, -HALF_MAX, HALF_MAX), nan=0.0).astype(np.float16)
        gl = self.ctx.texture_cube((n, n), 4, half.tobytes(), dtype="f2")
        if mipmaps:
            gl.build_mipmaps()
        return OwnedTexture(gl, (n, n))

    def cube_texture_from(self, atlas: Texture, mipmaps: bool = True) -> OwnedTexture:
        """An RGBA16F cube map from an n x 6n RGBA16F atlas of its faces (face f in rows f*n..),
        copied on the GPU (through a pixel buffer: no read-back)."""
        n = atlas.size[0]
        face_bytes = n * n * atlas.format.bytes_per_pixel
        gl = self.ctx.texture_cube((n, n), 4, None, dtype="f2")
        whole, face = self.ctx.buffer(reserve=6 * face_bytes), self.ctx.buffer(reserve=face_bytes)
        try:
            atlas.gl.read_into(whole, alignment=1)
            for f in range(6):
                self.ctx.copy_buffer(face, whole, size=face_bytes, read_offset=f * face_bytes)
                gl.write(f, face, alignment=1)
        finally:
            whole.release()
            face.release()
        if mipmaps:
            gl.build_mipmaps()
        return OwnedTexture(gl, (n, n))

    def image_texture(self, rgba8: np.ndarray, srgb: bool = True, mipmaps: bool = True) -> OwnedTexture:
        """A mip-mapped 8-bit RGBA texture (sRGB-decoded on sampling) from uint8 pixels, top row first."""
        h, w = rgba8.shape[:2]
        data = np.ascontiguousarray(rgba8[::-1]).tobytes()
        gl = self.ctx.texture((w, h), 4, data, internal_format=SRGB8_ALPHA8 if srgb else None)
        if mipmaps:
            gl.build_mipmaps()
        return OwnedTexture(gl, (w, h))

    def render_target(self, colors: Sequence[Texture], depth: Texture | None = None) -> RenderTarget:
        return RenderTarget(self.ctx, list(colors), depth)

    def release(self) -> None:
        """Free the programs, samplers and the context itself."""
        for _, program in self._programs.values():
            program.release()
        for sampler in self._samplers.values():
            sampler.release()
        for vao in self._fullscreen.values():
            vao.release()
        self._programs.clear()
        self._failed.clear()
        self._samplers.clear()
        self._fullscreen.clear()
        self.ctx.release()


def _files(sources) -> tuple[Path, ...]:
    return tuple(dict.fromkeys(f for s in sources for f in s.files))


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


def check_declared(program: Program, textures: Mapping[str, Any], uniforms: Mapping[str, Any],
                   shader: str | Path = "") -> None:
    """Every texture and uniform name must be declared by the pass's source: a name it does not
    declare is a misspelling, and would otherwise vanish without a trace."""
    declared = program.declared
    if not (declared.issuperset(uniforms) and declared.issuperset(textures)):
        undeclared = [n for n in (*textures, *uniforms) if n not in declared]
        raise MreError(Diagnostic(
            f"{Path(shader).name or 'pass'} declares no uniform {', '.join(repr(n) for n in undeclared)} "
            f"(declared: {', '.join(sorted(n for n in program.declared if not n.startswith('mre_'))) or 'none'})",
            code=Code.UNDECLARED_UNIFORM))


@dataclass(eq=False)
class DeferredPass:
    """A node's last full-screen pass, recorded instead of run (:meth:`EvalContext.run_pass` with
    ``last=True``, where only an 8-bit encode reads the output): the encoder runs it itself,
    pixel by pixel (:meth:`encode`); any other use of the target texture runs it first
    (:attr:`Texture.gl`). Holds the pooled textures it samples until it has run or is dropped."""

    gpu: "GPU"
    program: Program
    library: ShaderLibrary
    shader: str | Path
    base: Path | None
    defines: dict
    textures: dict
    uniforms: dict
    mode: str
    held: list = field(default_factory=list)

    def __post_init__(self) -> None:
        for value in self.textures.values():
            texture = value.texture if isinstance(value, Sample) else value
            if isinstance(texture, Texture):
                self.held.append(texture.retain())

    def run(self, target: Texture) -> None:
        """The pass as recorded, into its target."""
        self.gpu.run_pass(self.program, [target], self.textures, self.uniforms, self.mode, self.shader)

    def encode(self, size: tuple[int, int], channels: int, uniforms: Mapping[str, Any],
               groups: tuple[int, int]) -> None:
        """Dispatch the pass folded into the 8-bit encode (its storage buffer bound by the caller)."""
        program = self.gpu.encode_program(self.library, self.shader, self.defines, self.base, channels)
        self.gpu.bind(program, self.textures)
        set_uniforms(program, self.uniforms)
        set_uniforms(program, {"mre_size": size, **uniforms})
        program.gl.run(*groups)

    def release(self) -> None:
        held, self.held = self.held, []
        for texture in held:
            texture.release()


def set_uniforms(program: Program, uniforms: Mapping[str, Any]) -> None:
    """Set uniforms by name; names the driver optimised away are skipped, and so is a value
    equal to the one last sent (a GL program keeps its uniforms: most of a frame's uniforms
    are the same every frame, and each write is a Python-to-driver call)."""
    members, written = program.members, program.written
    for name, value in uniforms.items():
        member = members.get(name)
        if member is None:
            continue
        kind = type(value)
        if kind is float or kind is int or (kind is tuple and value and type(value[0]) in _NUMBERS):
            # most of a frame's uniforms: sent as they are (bools, lists and nested ones below)
            if written.get(name, _UNSENT) != value:
                member.value = value
                written[name] = value
            continue
        if isinstance(value, np.ndarray):
            if value.shape == (4, 4) or value.shape == (3, 3):
                value = value.T  # numpy is row-major, GLSL matrices column-major
            dtype = "i4" if value.dtype.kind in "iub" else "f4"
            sent = np.ascontiguousarray(value, dtype=dtype).tobytes()
        elif isinstance(value, (list, tuple)) and value and isinstance(value[0], (list, tuple)):
            sent = np.asarray(value, dtype="f4").tobytes()
        else:
            sent = int(value) if isinstance(value, bool) else tuple(value) if isinstance(value, list) else value
        if written.get(name, _UNSENT) == sent:
            continue
        if isinstance(sent, bytes):
            member.write(sent)
        else:
            member.value = sent
        written[name] = sent


_UNSENT = object()
_NUMBERS = (float, int)
