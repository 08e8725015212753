"""GL entry points moderngl does not wrap, from the current context's loader (EGL, else GLX)."""
from __future__ import annotations

import ctypes
import ctypes.util


def loader():
    """eglGetProcAddress while an EGL context is current, else glXGetProcAddressARB."""
    for library, current, get in (("EGL", "eglGetCurrentContext", "eglGetProcAddress"),
                                  ("GL", "glXGetCurrentContext", "glXGetProcAddressARB")):
        name = ctypes.util.find_library(library)
        if not name:
            continue
        try:
            lib = ctypes.CDLL(name)
            is_current = getattr(lib, current)
            is_current.restype = ctypes.c_void_p
            if not is_current():
                continue
            get_proc = getattr(lib, get)
        except (OSError, AttributeError):
            continue
        get_proc.restype = ctypes.c_void_p
        get_proc.argtypes = [ctypes.c_char_p]
        return get_proc
    return None


def function(name: str, restype, *argtypes):
    """The GL function ``name`` of the current context as a ctypes function (OSError without it)."""
    get_proc = loader()
    address = get_proc(name.encode()) if get_proc is not None else None
    if not address:
        raise OSError(f"no GL entry point {name}")
    return ctypes.CFUNCTYPE(restype, *argtypes)(address)
