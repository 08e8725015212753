"""Creating the OpenGL context and deciding, once per session, how full-screen passes run."""
from __future__ import annotations

import contextlib
import ctypes
import functools
import sys
from typing import Iterator, Literal

import moderngl

from ..errors import Code, MreError

BACKENDS = ("auto", "egl", "x11", "wgl", "darwin")
PASS_MODES = ("auto", "compute", "fragment")
PassMode = Literal["compute", "fragment"]
Raster = Literal["hardware", "compute"]
SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "lavapipe", "swiftshader")
# Data-centre GPUs whose graphics pipeline runs on a few SMs (few ROPs): compute wins there.
DATACENTRE_GPUS = ("H100", "H200", "H800", "GH200", "A100", "A800", "A30", "B100", "B200", "GB200")
TEXTURE_CUBE_MAP_SEAMLESS = 0x884F


def create_context(backend: str = "auto", device: int | None = None) -> moderngl.Context:
    """A standalone context (headless EGL on Linux by default), the newest core profile first:
    some drivers (NVIDIA) hand out exactly the version required, and 3.3 has no compute shaders.
    Cube maps filter seamlessly across faces for the context's whole life.

    ``device`` picks the EGL device by its index in ``eglQueryDevicesEXT``'s list (NVIDIA lists
    its GPUs in PCI order; Mesa's software device comes after them where both are installed);
    None is the driver's default (the first device)."""
    if backend not in BACKENDS:
        raise MreError(f"unknown GL backend '{backend}' (choose from {', '.join(BACKENDS)})")
    kwargs: dict = {}
    if backend == "auto":
        if sys.platform.startswith("linux"):
            kwargs["backend"] = "egl"
    else:
        kwargs["backend"] = backend
    if device is not None:
        if kwargs.get("backend") != "egl":
            raise MreError(f"a GL device index needs the EGL backend (backend '{backend}')", code=Code.BAD_ARGUMENT)
        kwargs["device_index"] = device
    error = None
    for version in (460, 450, 430, 330):
        try:
            with keep_current_egl():  # a host application's current context stays current
                ctx = moderngl.create_standalone_context(require=version, **kwargs)
                ctx.enable_direct(TEXTURE_CUBE_MAP_SEAMLESS)
        except Exception as exc:  # the driver's own message is the useful part
            error = exc
            continue
        return ctx
    on = f" on EGL device {device}" if device is not None else ""
    raise MreError(f"cannot create an OpenGL 3.3 context with backend '{backend}'{on}: {error}") from None


EGL_DRAW, EGL_READ = 0x3059, 0x305A


@functools.cache
def _egl():
    """libEGL with the current-context calls typed, or None where it is not there."""
    try:
        egl = ctypes.CDLL("libEGL.so.1")
        for name in ("eglGetCurrentDisplay", "eglGetCurrentContext", "eglGetCurrentSurface"):
            getattr(egl, name).restype = ctypes.c_void_p
        egl.eglGetCurrentSurface.argtypes = [ctypes.c_int]
        egl.eglMakeCurrent.argtypes = [ctypes.c_void_p] * 4
        return egl
    except (OSError, AttributeError):
        return None


def _egl_current() -> tuple | None:
    """(display, draw, read, context) current on this thread; None without libEGL or when none is."""
    egl = _egl()
    if egl is None or not egl.eglGetCurrentContext():
        return None
    return (egl.eglGetCurrentDisplay(), egl.eglGetCurrentSurface(EGL_DRAW), egl.eglGetCurrentSurface(EGL_READ),
            egl.eglGetCurrentContext())


@contextlib.contextmanager
def keep_current_egl() -> Iterator[None]:
    """Whatever EGL context is current on this thread when the block starts is current again
    when it ends (creating a context makes the new one current); where none was, the block's
    last one stays current."""
    saved = _egl_current()
    try:
        yield
    finally:
        if saved is not None:
            _egl().eglMakeCurrent(*saved)


@contextlib.contextmanager
def made_current(ctx: moderngl.Context) -> Iterator[None]:
    """``ctx`` current for the block; afterwards what was current before it (a host
    application's context), or ``ctx`` itself where nothing was (so that scripts that use the
    context directly keep working). moderngl's own ``with ctx`` releases the context on exit
    instead of restoring the previous one."""
    with keep_current_egl():
        ctx.__enter__()
        yield


def is_software(renderer: str) -> bool:
    return any(name in renderer.lower() for name in SOFTWARE_RENDERERS)


def is_datacentre(renderer: str) -> bool:
    """An NVIDIA data-centre GPU (few SMs and ROPs run the graphics pipeline)."""
    return not is_software(renderer) and any(name.lower() in renderer.lower() for name in DATACENTRE_GPUS)


def choose_pass_mode(renderer: str, version_code: int) -> PassMode:
    """What ``auto`` means on a device: compute on data-centre NVIDIA GPUs, fragment on
    software rasterisers and elsewhere (measured: benchmarks/bench_pass_mode.py)."""
    if version_code < 430 or is_software(renderer):
        return "fragment"
    return "compute" if is_datacentre(renderer) else "fragment"


# GPUs (renderer substrings) on which benchmarks/bench_visbuffer.py measured FillFront's compute
# raster faster than the hardware draws at 1080p on the demo scene and the 100k and 1M meshes.
# ``raster: auto`` picks the compute raster there only: no rule picks a path never measured on
# the device it runs on. H100 (driver 580, commit 3cec7f9, 64-bit atomics, which auto visibility
# picks there): 0.90x, 0.76x and 0.21x the hardware draws' GPU time (the two-pass path: 1.08x on
# the demo scene). H200 (driver 580, commit b8a6e2d, 64-bit atomics): 0.71x, 0.60x and 0.24x
# (two-pass: 0.95x, 0.66x, 0.26x); with many objects the draws win there too (8 boxes 0.85x,
# 32 boxes 1.28x, 128 boxes 3.3x), which COMPUTE_MAX_OBJECTS covers.
COMPUTE_RASTER_MEASURED_FASTER: tuple[str, ...] = ("H100", "H200")


def choose_raster(renderer: str, version_code: int) -> Raster:
    """What FillFront's ``raster: auto`` means on a device: the compute rasteriser (a visibility
    buffer) where it was measured faster than the hardware draws (``COMPUTE_RASTER_MEASURED_FASTER``),
    the hardware rasteriser everywhere else."""
    measured = any(name.lower() in renderer.lower() for name in COMPUTE_RASTER_MEASURED_FASTER)
    return "compute" if version_code >= 430 and not is_software(renderer) and measured else "hardware"


def resolve_pass_mode(requested: str, renderer: str, version_code: int, version: str = "") -> PassMode:
    """The pass mode a session runs with: ``auto`` resolved for the device, a forced mode checked."""
    if requested not in PASS_MODES:
        raise MreError(f"unknown pass mode '{requested}' (choose from {', '.join(PASS_MODES)})")
    if requested == "compute" and version_code < 430:
        raise MreError(f"pass mode 'compute' needs OpenGL 4.3; this context is {version or version_code}")
    return choose_pass_mode(renderer, version_code) if requested == "auto" else requested  # type: ignore[return-value]
