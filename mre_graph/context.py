"""EvalContext: a node's one door to the GPU, files and errors while it evaluates.

Everything a node acquires comes from the context, which records it:

- pooled textures (``texture``, ``upload``): outputs or released by the node;
  the engine hands back whatever a failing node still holds;
- objects the node owns (``buffer``, ``cube_texture``, ``image_texture``,
  ``vertex_array``): kept until the node runs again or is dropped;
- cached objects (``cached(key, make)``): kept across evaluations while each
  evaluation uses the key (meshes uploaded once, VAOs, material textures);
- render targets (``render_target``): released when the evaluation ends;
- storage buffers (``storage_buffer``) for compute shaders, owned like ``buffer``;
- compute dispatches (``compute``): storage buffers, images, textures and uniforms bound
  by the context, the program compiled once by the GPU;
- programs and samplers: shared by the session's GPU, compiled once;
- notes (``note``): facts about how the node ran (the algorithm it picked), in the stats;
  ``warn``: what the user should hear of (printed once by ``mre render``);
- files (``path``, shader sources): the node re-runs when one changes.

The scheduler reads the :class:`NodeRecord` of the context it created; nothing
is swapped onto the GPU object around the call.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Hashable, Iterator, Mapping, Sequence

import numpy as np

from .errors import PinError
from .pins import holds_gpu_value
from .gl.gpu import DeferredPass, check_declared
from .gl.textures import fit_components, get_format

if TYPE_CHECKING:
    import moderngl

    from .gl.gpu import GPU, Cull, DeviceInfo, ImageAccess, Indirect, Program
    from .gl.shaders import ShaderLibrary
    from .gl.sample import Sample
    from .gl.targets import RenderTarget
    from .gl.textures import Format, OwnedTexture, Texture, TexturePool


def _release_all(objects) -> None:
    for obj in reversed(objects):
        obj.release()


@dataclass
class _Entry:
    value: Any
    owned: list
    inner: frozenset = frozenset()  # keys cached while making this value: kept alive with it


class NodeResources:
    """GL objects one node owns across frames (the engine frees them; the node need not)."""

    def __init__(self) -> None:
        self.held: list = []  # made by the last evaluation
        self.cache: dict[Hashable, _Entry] = {}

    def replace_held(self, held: list) -> None:
        _release_all(self.held)
        self.held = held

    def prune(self, used: set) -> None:
        """Free cache entries the last evaluation did not use."""
        for key in [k for k in self.cache if k not in used]:
            _release_all(self.cache.pop(key).owned)

    def release(self) -> None:
        self.replace_held([])
        self.prune(set())


class NodeRecord:
    """What one evaluation of a node acquired and read."""

    __slots__ = ("acquired", "held", "transient", "used", "files", "notes")

    def __init__(self) -> None:
        self.notes: dict[str, Any] = {}  # how the node ran (FrameStats.notes)
        self.acquired: list = []  # pooled textures
        self.held: list = []  # objects owned until the next evaluation
        self.transient: list = []  # released when the evaluation ends
        self.used: set = set()  # cache keys used
        self.files: set[Path] = set()  # files read (watched)


class EvalContext:
    """What a node may use while it evaluates: GPU resources, frame and time, paths, errors."""

    __slots__ = ("gpu", "pool", "shaders", "node_id", "base_dir", "frame", "time", "fps", "size", "wanted",
                 "shader_base", "linked_types", "pass_mode", "resources", "record", "_owner", "_nesting",
                 "_compute_programs", "fold_last_pass")

    def __init__(self, gpu: "GPU", pool: "TexturePool", shaders: "ShaderLibrary", node_id: str, base_dir: Path,
                 frame: int, time: float, fps: float, size: tuple[int, int], wanted: frozenset[str],
                 shader_base: Path | None, linked_types: Mapping[str, str], pass_mode: str,
                 resources: NodeResources, record: NodeRecord):
        self.gpu = gpu
        self.pool = pool
        self.shaders = shaders
        self.node_id = node_id
        self.base_dir = base_dir
        self.frame = frame
        self.time = time
        self.fps = fps
        self.size = size
        self.wanted = wanted
        self.shader_base = shader_base
        self.linked_types = linked_types
        self.pass_mode = pass_mode
        self.resources = resources
        self.record = record
        self.fold_last_pass = False  # set by the scheduler where only an 8-bit encode reads the outputs
        self._owner = record.held
        self._nesting: list[set] = []  # the keys each cached() being made asks for
        self._compute_programs: dict[tuple, "Program"] = {}  # this evaluation's: files checked once

    @classmethod
    def standalone(cls, gpu: "GPU", pass_mode: str, size: tuple[int, int] = (1, 1),
                   base_dir: Path | None = None, shader_path: Sequence[Path] = ()) -> "EvalContext":
        """A context outside any patch (tests, tools, benchmarks), with its own texture pool and the
        built-in shaders (plus ``shader_path``); ``close()`` frees what it made."""
        from .gl.shaders import ShaderLibrary
        from .gl.textures import TexturePool
        from .resources import resource_dir
        library = ShaderLibrary([resource_dir("shaders"), *shader_path])
        return cls(gpu, TexturePool(gpu.ctx), library, "standalone", base_dir or Path.cwd(), 0, 0.0, 30.0, size,
                   frozenset(), None, {}, pass_mode, NodeResources(), NodeRecord())

    def close(self) -> None:
        """Free what a standalone context made (a node's context is cleaned up by the engine)."""
        _release_all(self.record.transient)
        _release_all(self.record.held)
        self.record.transient.clear()
        self.record.held.clear()
        self.resources.release()
        self.pool.clear()

    # -- about this evaluation ------------------------------------------------------------
    @property
    def gl(self) -> "moderngl.Context":
        """Escape hatch for plugins: the raw moderngl context. What is made through it is
        neither recorded nor freed by the engine; no built-in node uses it."""
        return self.gpu.ctx

    @property
    def device(self) -> "DeviceInfo":
        """What the device can do: ``extensions``, ``has_compute``, ``has_int64_atomics``,
        ``datacentre`` (pick an algorithm by it; the GL context itself stays out of reach)."""
        return self.gpu.device

    def note(self, key: str, value: Any) -> None:
        """Record a fact about how this evaluation ran (e.g. ``note("raster", "compute")``): it
        appears under the node's id in the frame's stats (``--stats``, ``session.stats.notes``)."""
        self.record.notes[key] = value

    def warn(self, message: str) -> None:
        """Tell the user something about this evaluation that is not an error (a file's features
        the engine ignores): kept in the stats under ``warnings`` and printed once by ``mre render``."""
        warnings = self.record.notes.setdefault("warnings", [])
        if message not in warnings:
            warnings.append(message)

    def linked_type(self, pin: str) -> str | None:
        """The type name of the output linked into ``pin`` (None when the pin holds a value)."""
        return self.linked_types.get(pin)

    def linked_on_gpu(self, pin: str) -> bool:
        """Whether ``pin`` receives a GPU resource (a texture linked into an ``any`` pin) rather
        than a value: the pin type decides (:func:`mre_graph.pins.holds_gpu_value`)."""
        return holds_gpu_value(self.linked_types.get(pin))

    def wants(self, output: str) -> bool:
        """Whether an output pin is consumed this frame (skip work for the others)."""
        return output in self.wanted

    def error(self, pin: str | None, message: str, code: str = "bad-input") -> PinError:
        """An error about one of this node's pins: ``raise ctx.error('path', 'not found')``."""
        return PinError(pin, message, code)

    def path(self, value: str | Path) -> Path:
        """Resolve a file path relative to the patch and watch it for changes."""
        path = Path(value)
        if not path.is_absolute():
            path = self.base_dir / path
        path = path.resolve()
        self.record.files.add(path)
        return path

    # -- pooled textures --------------------------------------------------------------------
    def texture(self, size: tuple[int, int] | None = None, fmt: "str | Format" = "rgba16f",
                encoding: str = "linear") -> "Texture":
        """A pooled texture (the render size by default); hand it out as an output or release it."""
        tex = self.pool.acquire(size or self.size, fmt, encoding)
        self.record.acquired.append(tex)
        return tex

    def upload(self, pixels: np.ndarray, fmt: "str | Format" = "rgba32f", encoding: str = "linear") -> "Texture":
        """A pooled texture holding ``pixels`` (HxW or HxWxC, top row first): float as they are,
        unsigned integers normalised (uint8 / 255, uint16 / 65535); missing channels padded (colour
        0, alpha 1); more channels than the format has are an error, not cut off."""
        fmt = get_format(fmt)
        pixels = np.asarray(pixels)
        if pixels.dtype.kind == "u":
            pixels = pixels.astype(np.float32) / float(np.iinfo(pixels.dtype).max)
        elif pixels.dtype.kind not in "fbi":
            raise ValueError(f"upload: pixels of dtype {pixels.dtype} (give float or unsigned integer pixels)")
        channels = 1 if pixels.ndim == 2 else pixels.shape[-1]
        if pixels.ndim not in (2, 3) or channels > fmt.components:
            raise ValueError(f"upload: pixels of shape {pixels.shape} into {fmt.name} ({fmt.components} channel(s)): "
                             "give HxW or HxWxC with C at most the format's channels")
        pixels = fit_components(pixels, fmt)
        tex = self.texture((pixels.shape[1], pixels.shape[0]), fmt, encoding)
        tex.write(pixels)
        return tex

    # -- objects the node owns ----------------------------------------------------------------
    def _own(self, obj):
        self._owner.append(obj)
        return obj

    def buffer(self, data: bytes | np.ndarray) -> "moderngl.Buffer":
        """A GPU buffer holding ``data`` (owned by the node)."""
        return self._own(self.gpu.buffer(data))

    def concat_buffers(self, parts: Sequence["moderngl.Buffer"]) -> "moderngl.Buffer":
        """One GPU buffer holding ``parts`` back to back, copied on the GPU (owned by the node)."""
        return self._own(self.gpu.concat_buffers(parts))

    def copy_buffer(self, dst: "moderngl.Buffer", src: "moderngl.Buffer", size: int = -1, read_offset: int = 0,
                    write_offset: int = 0) -> None:
        """Copy ``size`` bytes (all of ``src``: -1) of one GPU buffer into another, on the GPU."""
        self.gpu.ctx.copy_buffer(dst, src, size, read_offset, write_offset)

    def storage_buffer(self, size: int) -> "moderngl.Buffer":
        """A zero-filled GPU buffer of ``size`` bytes for ``compute`` to read and write (owned by
        the node; wrap in ``cached`` to keep it across evaluations)."""
        return self._own(self.gpu.storage_buffer(size))

    def cube_texture(self, faces: np.ndarray, mipmaps: bool = True) -> "OwnedTexture":
        """An RGBA16F cube map from (6, n, n, 4) faces +X, -X, +Y, -Y, +Z, -Z (owned by the node)."""
        return self._own(self.gpu.cube_texture(faces, mipmaps))

    def cube_texture_from(self, atlas: "Texture", mipmaps: bool = True) -> "OwnedTexture":
        """A cube map from an n x 6n RGBA16F atlas of its faces, copied on the GPU (owned by the node)."""
        return self._own(self.gpu.cube_texture_from(atlas, mipmaps))

    def keep(self, texture: "Texture") -> "Texture":
        """Keep a pooled texture as part of a value the node outputs (a cube map's harmonics, say):
        it goes back to the pool when the node runs again or is dropped."""
        if texture in self.record.acquired:
            self.record.acquired.remove(texture)
        return self._own(texture)

    def image_texture(self, rgba8: np.ndarray, srgb: bool = True, mipmaps: bool = True) -> "OwnedTexture":
        """A mip-mapped 8-bit texture from uint8 RGBA pixels, top row first (owned by the node)."""
        return self._own(self.gpu.image_texture(rgba8, srgb, mipmaps))

    def vertex_array(self, program: "Program", content: list, index_buffer=None) -> "moderngl.VertexArray":
        """A vertex array binding buffers to a program's attributes (owned by the node)."""
        return self._own(self.gpu.vertex_array(program, content, index_buffer))

    def cached(self, key: Hashable, make):
        """``make()``'s value, kept across evaluations while each one asks for ``key``; the GL
        objects made inside ``make`` (through this context) belong to the entry. Entries may nest:
        the keys ``make`` itself asked for stay alive as long as this one."""
        entry = self.resources.cache.get(key)
        if entry is None:
            owned: list = []
            inner: set = set()
            self._nesting.append(inner)
            try:
                with self._owning(owned):
                    value = make()
            finally:
                self._nesting.pop()
            entry = self.resources.cache[key] = _Entry(value, owned, frozenset(inner))
        used = {key, *entry.inner}
        self.record.used |= used
        if self._nesting:
            self._nesting[-1] |= used
        return entry.value

    @contextlib.contextmanager
    def _owning(self, owner: list) -> Iterator[None]:
        previous, self._owner = self._owner, owner
        try:
            yield
        except BaseException:
            _release_all(owner)
            raise
        finally:
            self._owner = previous

    # -- programs, passes and draws --------------------------------------------------------
    def has_shader(self, name: str | Path) -> bool:
        return self.shaders.exists(name)

    @property
    def shader_path(self) -> list[Path]:
        return list(self.shaders.search_path)

    def program(self, vertex: str | Path | None = None, fragment: str | Path | None = None,
                defines: Mapping[str, Any] | None = None, geometry: str | Path | None = None) -> "Program":
        """A compiled draw program from shader files (cached by the GPU; its files are watched)."""
        program = self.gpu.program(self.shaders, vertex=vertex, fragment=fragment, geometry=geometry,
                                   defines=defines, base=self.shader_base)
        self.record.files.update(program.files)
        return program

    def run_pass(self, shader: str | Path, outputs: "Texture | Sequence[Texture]",
                 inputs: "Mapping[str, Texture | OwnedTexture | Sample] | None" = None,
                 uniforms: Mapping[str, Any] | None = None, defines: Mapping[str, Any] | None = None,
                 last: bool = False) -> None:
        """Run a full-screen pass (see :mod:`mre_graph.gl.passes`) into ``outputs``. Every uniform
        and input name must be declared by the shader.

        ``last``: this pass writes the node's output and nothing after it reads it (FXAA's one
        pass, ToneMap's). Where the frame only encodes that output to 8 bits (a PNG or video
        sequence), the pass is then folded into the encode: recorded on the texture and run by
        the encoder pixel by pixel, one pass and one full-size texture write less. Any other use
        of the texture runs the pass first, so the result is the same either way."""
        targets = list(outputs) if isinstance(outputs, (list, tuple)) else [outputs]
        program = self.gpu.pass_program(self.shaders, shader, [t.format for t in targets], defines,
                                        self.shader_base, self.pass_mode)
        self.record.files.update(program.files)
        inputs, uniforms = dict(inputs or {}), dict(uniforms or {})
        if last and self.fold_last_pass and len(targets) == 1 and not targets[0].format.depth:
            check_declared(program, inputs, uniforms, shader)
            targets[0].pending = DeferredPass(self.gpu, program, self.shaders, shader, self.shader_base,
                                              dict(defines or {}), inputs, uniforms, self.pass_mode)
            self.note("encode", "pass folded into the 8-bit encode")
            return
        self.gpu.run_pass(program, targets, inputs, uniforms, self.pass_mode, shader)

    def compute(self, shader: str | Path, groups: "Sequence[int] | Indirect",
                buffers: "Mapping[int, moderngl.Buffer | tuple[moderngl.Buffer, int, int]] | None" = None,
                images: "Mapping[int, tuple[Texture | OwnedTexture, ImageAccess]] | None" = None,
                inputs: "Mapping[str, Texture | OwnedTexture | Sample] | None" = None,
                uniforms: Mapping[str, Any] | None = None, defines: Mapping[str, Any] | None = None,
                barrier: bool = True) -> None:
        """Dispatch a compute shader file: ``groups`` work groups (x[, y[, z]]), or an
        ``Indirect(buffer, offset)`` whose three uints an earlier dispatch wrote. The file is
        compiled as ``#version 430`` (or its own, if higher) with ``MRE_COMPUTE`` and ``defines``
        and declares its own ``local_size``, buffer blocks (``layout(std430, binding = N)``)
        and images (``layout(FORMAT, binding = N)``). ``buffers`` and ``images`` map those
        binding points to storage buffers and to (texture, ``read`` | ``write`` |
        ``read_write``); ``inputs`` are sampled textures by uniform name. Every uniform and
        input name must be declared by the source. ``barrier`` (default) makes what it wrote
        visible to every later command (passes, draws, read-backs, indirect counts)."""
        program = self.compute_program(shader, defines)
        self.gpu.compute(program, groups, buffers or {}, images or {}, inputs or {}, uniforms or {}, shader,
                         barrier)

    def compute_program(self, shader: str | Path, defines: Mapping[str, Any] | None = None) -> "Program":
        """The compiled compute program ``compute`` would run (to ask which uniforms it declares:
        ``name in program.declared``); compile errors are raised here."""
        key = (str(shader), tuple(sorted((defines or {}).items())))
        program = self._compute_programs.get(key)
        if program is None:  # once per evaluation: a node dispatching one program often stats its files once
            program = self._compute_programs[key] = self.gpu.compute_program(self.shaders, shader, defines,
                                                                                   self.shader_base)
            self.record.files.update(program.files)
        return program

    def render_target(self, colors: "Sequence[Texture]", depth: "Texture | None" = None) -> "RenderTarget":
        """A framebuffer over textures (MRT colours plus depth), released when the evaluation ends
        (its ``viewport`` confines draws to a rectangle)."""
        target = self.gpu.render_target(colors, depth)
        self.record.transient.append(target)
        return target

    def draw(self, target: "RenderTarget", program: "Program", vao: "moderngl.VertexArray",
             uniforms: Mapping[str, Any], textures: Mapping[str, Any] | None = None, instances: int = 1,
             cull: "Cull" = "back", depth_test: bool = True) -> None:
        """One (instanced) draw into a render target with depth test and face culling."""
        self.gpu.draw(target, program, vao, uniforms, textures or {}, instances, cull, depth_test)

    def draw_indirect(self, target: "RenderTarget", program: "Program", vao: "moderngl.VertexArray",
                      uniforms: Mapping[str, Any], textures: Mapping[str, Any] | None, commands: "moderngl.Buffer",
                      first: int, count: int, cull: "Cull" = "back", clip_planes: int = 0) -> None:
        """``count`` draws of ``commands`` (five uints each, from the ``first``-th) in one call."""
        self.gpu.draw_indirect(target, program, vao, uniforms, textures or {}, commands, first, count, cull,
                               clip_planes=clip_planes)
