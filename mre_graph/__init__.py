"""MRE: a multipass deferred / post-processing render engine driven by YAML node patches.

Typical use::

    import mre_graph as mre
    session = mre.open_patch("patch.yaml", size=(640, 360))
    session.set("exposure.stops", 1.5)
    images = session.render()          # {output name: float32 HxWxC array, top row first}
    print(session.stats)               # which nodes ran, their times, texture bytes
"""
from pathlib import Path as _Path

# In a source checkout the built-in nodes/, shaders/ and patches/ sit beside this
# package (installed, they are its sub-packages); let imports find them there too.
_checkout = _Path(__file__).resolve().parent.parent
if not (_Path(__file__).parent / "nodes").is_dir() and (_checkout / "nodes" / "__init__.py").is_file():
    __path__.append(str(_checkout))  # type: ignore[name-defined]

from .errors import MreError, NodeError, PatchError, PinError, ShaderError  # noqa: E402
from .node import API_VERSION, EvalContext, Node  # noqa: E402
from .pins import Input, Output, register_type  # noqa: E402
from .gl.sample import Sample  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "API_VERSION", "EvalContext", "Input", "MreError", "Node", "NodeError", "Output", "PatchError",
    "PinError", "Sample", "ShaderError", "register_type", "open_patch", "Session",
]


def __getattr__(name: str):
    # The session pulls in GL and the scheduler; import it only when asked for.
    if name in ("open_patch", "Session"):
        from . import session
        return getattr(session, name)
    raise AttributeError(name)
