"""Full-screen passes written once as a GLSL function of the output pixel.

A pass file defines, for one output::

    vec4 mre_pixel(ivec2 pixel);

or, for N outputs, ``void mre_pixel(ivec2 pixel, out vec4 o0, ..., out vec4 oN-1)``.
The engine wraps it as a fragment shader (GL 3.3, a full-screen triangle) or a
compute shader (GL 4.3, one invocation per pixel, ``imageStore``). Inside the
pass, ``mre_size`` is the output size and ``mre_uv(pixel)`` the pixel centre in
[0, 1]; sample with ``texelFetch`` or ``textureLod`` (compute has no implicit LOD).
"""
from __future__ import annotations

from .shaders import Assembly, ShaderSource

LOCAL_SIZE = (8, 8)

_PRELUDE = """\
uniform ivec2 mre_size;
vec2 mre_uv(ivec2 pixel) { return (vec2(pixel) + 0.5) / vec2(mre_size); }
"""

FULLSCREEN_VS = """\
#version 330
void main() {
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
"""


def _defines(defines: dict[str, object]) -> str:
    return "".join(f"#define {k} {_define_value(v)}\n" for k, v in sorted(defines.items()))


def _define_value(value: object) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _call(n_outputs: int, prefix: str) -> str:
    if n_outputs == 1:
        return f"{prefix}0 = mre_pixel(p);"
    args = ", ".join(f"{prefix}{i}" for i in range(n_outputs))
    return f"mre_pixel(p, {args});"


def fragment_source(body: ShaderSource, n_outputs: int, defines: dict[str, object]) -> Assembly:
    out = Assembly().generated(f"#version 330\n#define MRE_FRAGMENT 1\n{_defines(defines)}{_PRELUDE}")
    out.source(body)
    outs = "".join(f"layout(location = {i}) out vec4 mre_out{i};\n" for i in range(n_outputs))
    return out.generated(f"{outs}void main() {{\n    ivec2 p = ivec2(gl_FragCoord.xy);\n"
                         f"    {_call(n_outputs, 'mre_out')}\n}}\n")


def compute_source(body: ShaderSource, image_formats: list[str], defines: dict[str, object]) -> Assembly:
    n = len(image_formats)
    out = Assembly().generated(f"#version 430\n#define MRE_COMPUTE 1\n{_defines(defines)}{_PRELUDE}")
    out.source(body)
    images = "".join(f"layout({fmt}, binding = {i}) uniform writeonly image2D mre_img{i};\n"
                     for i, fmt in enumerate(image_formats))
    locals_ = "".join(f"    vec4 mre_out{i};\n" for i in range(n))
    stores = "".join(f"    imageStore(mre_img{i}, p, mre_out{i});\n" for i in range(n))
    return out.generated(
        f"layout(local_size_x = {LOCAL_SIZE[0]}, local_size_y = {LOCAL_SIZE[1]}) in;\n"
        f"{images}void main() {{\n    ivec2 p = ivec2(gl_GlobalInvocationID.xy);\n"
        f"    if (p.x >= mre_size.x || p.y >= mre_size.y) return;\n{locals_}"
        f"    {_call(n, 'mre_out')}\n{stores}}}\n")


def encode_source(body: ShaderSource, encode: ShaderSource, channels: int, defines: dict[str, object]) -> Assembly:
    """A pass folded into the 8-bit encode (``shaders/encode_8bit.glsl`` with ``MRE_ENCODE_PASS``):
    the pass's ``mre_pixel`` (one output) is compiled in before the encoder, which calls it for
    each pixel it encodes instead of reading a texture."""
    out = Assembly().generated(f"#version 430\n#define MRE_COMPUTE 1\n{_defines(defines)}{_PRELUDE}")
    out.source(body)
    out.generated(f"#define MRE_ENCODE_PASS 1\n#define OUT_CHANNELS {channels}")
    out.source(encode)
    return out


def compute_stage_source(body: ShaderSource, defines: dict[str, object]) -> Assembly:
    """A general compute program (:meth:`GPU.compute_program`): #version (the file's, at least
    430), ``MRE_COMPUTE`` and the defines, then the file, which declares its own
    ``layout(local_size_x = ...) in;``, buffers, images and ``main``. ``#extension`` lines may
    open the file: only preprocessor lines come before it."""
    probe = Assembly()
    version = max(430, probe.source(body))
    out = Assembly().generated(f"#version {version}\n#define MRE_COMPUTE 1\n{_defines(defines)}")
    out.source(body)
    return out


def draw_stage_source(body: ShaderSource, stage: str, defines: dict[str, object]) -> Assembly:
    """One stage of a draw program: #version (the file's, at least 330), defines, the file."""
    probe = Assembly()
    version = max(330, probe.source(body))
    out = Assembly().generated(f"#version {version}\n#define MRE_{stage.upper()} 1\n{_defines(defines)}")
    out.source(body)
    return out
