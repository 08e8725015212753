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

# The public node API: what node code (built-in and plugins) imports, with mre_graph.render.
from .cache import file_stamp  # noqa: E402  (once the sub-packages resolve)
from .checks import Finding, check_shader, unknown_shader_message  # noqa: E402
from .context import EvalContext  # noqa: E402
from .declared import DeclareEnv, TextureSpec  # noqa: E402
from .errors import Code, MreError, NodeError, PatchError, PinError, ShaderError  # noqa: E402
from .gl.gpu import Indirect  # noqa: E402
from .gl.sample import Sample  # noqa: E402
from .gl.textures import Texture  # noqa: E402
from .node import API_VERSION, Node  # noqa: E402
from .pins import Input, Output, PathType, PinType, PinValueError, register_type  # noqa: E402
from .version import __version__  # noqa: E402

__all__ = [
    "API_VERSION", "Code", "DeclareEnv", "EvalContext", "Finding", "Indirect", "Input", "MreError", "Node", "NodeError", "Output",
    "PatchError", "PathType", "PinError", "PinType", "PinValueError", "Sample", "ShaderError", "Texture", "TextureSpec",
    "__version__", "check_shader", "file_stamp", "register_type", "unknown_shader_message", "open_patch", "Session",
]


def __getattr__(name: str):
    # The session pulls in GL and the scheduler; import it only when asked for.
    if name in ("open_patch", "Session"):
        from . import session
        return getattr(session, name)
    raise AttributeError(name)
