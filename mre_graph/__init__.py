"""MRE: a multipass deferred / post-processing render engine driven by YAML node patches.

Typical use::

    import mre_graph as mre
    session = mre.open_patch("patch.yaml", size=(640, 360))
    session.set("exposure.stops", 1.5)
    images = session.render()          # {output name: float32 HxWxC array, top row first}
    print(session.stats)               # which nodes ran, their times, texture bytes
"""
from . import checkout as _checkout

_checkout.install()

from .context import EvalContext  # noqa: E402  (once the sub-packages resolve)
from .errors import MreError, NodeError, PatchError, PinError, ShaderError
from .gl.gpu import Indirect
from .gl.sample import Sample
from .node import API_VERSION, Node
from .pins import Input, Output, register_type

__version__ = "0.1.0"

__all__ = [
    "API_VERSION", "EvalContext", "Indirect", "Input", "MreError", "Node", "NodeError", "Output", "PatchError",
    "PinError", "Sample", "ShaderError", "register_type", "open_patch", "Session",
]


def __getattr__(name: str):
    # The session pulls in GL and the scheduler; import it only when asked for.
    if name in ("open_patch", "Session"):
        from . import session
        return getattr(session, name)
    raise AttributeError(name)
