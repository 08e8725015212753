"""Material shaders' own parameters: the uniforms an MRT shader declares become a node's pins.

An MRT shader on the shader path (it includes ``front.glsl``, the front-pass contract) that
declares uniforms of its own gets a node type of its name: ``Toon_MRT.glsl`` -> ``Toon_MRT``,
with one pin per uniform, typed from the declaration, and a ``material`` output that a Mesh's
``material`` pin takes. A comment after the declaration gives the pin its range, its kind and its
help, before a colon::

    uniform float bands = 4.0;             // 1..16: how many tones the light is cut into
    uniform vec3 rim = vec3(1.0, 0.5, 0);  // colour: the rim light's colour
    uniform sampler2D ramp;                // the ramp, dark to lit (an image file, sRGB)
    uniform sampler2D heights;             // linear: heights (read as data, not sRGB)

Types: float, int, bool, vec2-4 (``colour`` makes a vec3/vec4 a colour pin), mat2-4 and
sampler2D (an image file; white where none is given). A declaration's initialiser is the pin's
default, else GLSL's (zero; identity for matrices is not GLSL's, so it is zero too). Other
uniforms (arrays, other samplers, images, blocks) are not pins: the node's help lists them.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Iterable

import numpy as np

from .cache import file_stamp
from .errors import ShaderError
from .gl.shaders import ShaderLibrary, declared_uniforms
from .imageio import ImageError, linear_to_srgb, read_image
from .node import Node
from .pins import Input, Output
from .resources import resource_dir

if TYPE_CHECKING:
    from .context import EvalContext

OUTPUT = "material"
# the engine's own uniforms: what the contract's files declare (FillFront sets them, they are no pins)
_CONTRACT_FILES = ("front.glsl", "lights.glsl", "phong.glsl", "pbr.glsl", "vsm.glsl", "visbuffer_resolve.glsl")
_PIN_TYPES = {"float": "float", "int": "int", "uint": "int", "bool": "bool", "vec2": "vec2", "vec3": "vec3",
              "vec4": "vec4", "mat2": "mat2", "mat3": "mat3", "mat4": "mat4", "sampler2D": "path"}
_DECLARATION = re.compile(
    r"^\s*uniform\s+(?:(?:highp|mediump|lowp)\s+)?(?P<type>\w+)\s+(?P<names>[^;=]+?)\s*(?:=\s*(?P<init>[^;]+))?;"
    r"\s*(?://(?P<comment>.*))?$")
_RANGE = re.compile(r"^\s*(-?[\d.eE+-]+)\s*\.\.\s*(-?[\d.eE+-]+)\s*$")
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|\btrue\b|\bfalse\b")


@dataclass(frozen=True)
class ShaderParam:
    """One uniform of a material shader as a pin."""

    name: str
    glsl_type: str
    default: Any
    doc: str = ""
    min: float | None = None
    max: float | None = None
    colour: bool = False
    srgb: bool = True  # sampler2D: decode the file as sRGB colour (``linear:`` reads it as data)

    @property
    def is_texture(self) -> bool:
        return self.glsl_type == "sampler2D"

    @property
    def pin_type(self) -> str:
        return "color" if self.colour else _PIN_TYPES[self.glsl_type]

    def pin(self) -> Input:
        kind = (f"an image file, {'sRGB colour' if self.srgb else 'linear data'}" if self.is_texture
                else f"GLSL {self.glsl_type}")
        doc = f"{self.doc} ({kind})" if self.doc else kind
        return Input(self.pin_type, self.default, doc=doc, min=self.min, max=self.max)

    def uniform(self, value: Any) -> Any:
        """A pin value as the uniform's value."""
        if self.colour:
            return tuple(value[:3]) if self.glsl_type == "vec3" else tuple(value)
        if self.glsl_type.startswith("mat"):
            return np.asarray(value, np.float64)
        if self.glsl_type in ("int", "uint"):
            return int(value)
        if self.glsl_type == "bool":
            return bool(value)
        return value


@dataclass(frozen=True)
class ShaderParams:
    """What a material shader file declares: its pins, and the uniforms that cannot be pins."""

    params: tuple[ShaderParam, ...]
    skipped: tuple[str, ...] = ()  # "name (why)"


@dataclass(eq=False)
class MaterialShader:
    """A material node's value: the shader, its parameters' uniform values and textures."""

    shader: str
    uniforms: dict[str, Any] = field(default_factory=dict)
    textures: dict[str, Any] = field(default_factory=dict)  # uniform -> an OwnedTexture, or None (white)


def contract_uniforms(library: ShaderLibrary | None = None) -> frozenset[str]:
    """The uniforms the front-pass contract's files declare (FillFront sets these)."""
    library = library or ShaderLibrary([resource_dir("shaders")])
    return frozenset().union(*(declared_uniforms(library.load(name).text) for name in _CONTRACT_FILES))


def shader_params(lines: Iterable[str], contract: frozenset[str]) -> ShaderParams:
    """The parameters declared in a shader's lines (its includes expanded), one per declaration
    line; the contract's uniforms are not parameters."""
    params: dict[str, ShaderParam] = {}
    skipped = []
    for line in _without_block_comments(lines):
        match = _DECLARATION.match(line)
        if match is None:
            continue
        glsl_type, init, comment = match.group("type"), match.group("init"), match.group("comment") or ""
        names = [n.strip() for n in match.group("names").split(",")]
        for name in names:
            if not re.fullmatch(r"[A-Za-z_]\w*", name):  # an array or something else a pin cannot be
                skipped.append(f"{name.split('[')[0].strip()} (array)")
                continue
            if name in contract or name in params:
                continue
            if glsl_type not in _PIN_TYPES:
                skipped.append(f"{name} ({glsl_type})")
                continue
            if name == OUTPUT:
                skipped.append(f"{name} (the output's name)")
                continue
            params[name] = _param(name, glsl_type, init if len(names) == 1 else None, comment)
    return ShaderParams(tuple(params.values()), tuple(skipped))


def _without_block_comments(lines: Iterable[str]) -> Iterable[str]:
    inside = False
    for line in lines:
        out = ""
        while line:
            if inside:
                end = line.find("*/")
                if end < 0:
                    line = ""
                    continue
                line, inside = line[end + 2:], False
            else:
                start = line.find("/*")
                line_comment = line.find("//")
                if start < 0 or 0 <= line_comment < start:
                    out += line
                    line = ""
                else:
                    out, line, inside = out + line[:start] + " ", line[start + 2:], True
        yield out


def _param(name: str, glsl_type: str, init: str | None, comment: str) -> ShaderParam:
    tags, _, doc = comment.partition(":") if ":" in comment else ("", "", comment)
    words = tags.split()
    lo = hi = None
    colour, srgb = False, True
    rest = []
    for word in words:
        found = _RANGE.match(word)
        if found and glsl_type in ("float", "int", "uint", "vec2", "vec3", "vec4"):
            lo, hi = sorted((float(found.group(1)), float(found.group(2))))
        elif word.lower() in ("colour", "color") and glsl_type in ("vec3", "vec4"):
            colour = True
        elif word.lower() == "linear" and glsl_type == "sampler2D":
            srgb = False
        else:
            rest.append(word)
    if rest:  # the words before the colon were not tags: the whole comment is help
        doc = comment
    default = _default(glsl_type, init, colour)
    if glsl_type in ("int", "uint"):
        lo, hi = (None if lo is None else int(np.ceil(lo))), (None if hi is None else int(np.floor(hi)))
        if glsl_type == "uint":
            lo = max(lo or 0, 0)
    if isinstance(default, (int, float)) and not isinstance(default, bool):  # into the range, where it has ends
        default = min(max(default, -np.inf if lo is None else lo), np.inf if hi is None else hi)
    return ShaderParam(name, glsl_type, default, doc.strip(), lo, hi, colour, srgb)


def _default(glsl_type: str, init: str | None, colour: bool) -> Any:
    """The pin default from the initialiser (else zero), as the pin type takes it."""
    values_text = re.sub(r"\b[A-Za-z_]\w*\s*\(", "(", init or "")  # vec3(1, 2, 3) -> (1, 2, 3)
    numbers = [(1.0 if n == "true" else 0.0 if n == "false" else float(n)) for n in _NUMBER.findall(values_text)]
    if glsl_type == "sampler2D":
        return None
    if glsl_type in ("float", "int", "uint", "bool"):
        value = numbers[0] if numbers else 0.0
        return bool(value) if glsl_type == "bool" else int(value) if glsl_type != "float" else value
    n = int(glsl_type[-1])
    count = n * n if glsl_type.startswith("mat") else n
    if len(numbers) == 1 and glsl_type.startswith("mat"):  # mat3(1.0): the diagonal
        values = list((np.eye(n) * numbers[0]).ravel())
    elif len(numbers) == 1:
        values = numbers * count
    elif len(numbers) == count:
        values = numbers
    else:
        values = [0.0] * count
    if glsl_type.startswith("mat"):  # GLSL fills matrices column by column; pins are written row by row
        return [list(row) for row in np.asarray(values, np.float64).reshape(n, n).T]
    if colour:
        return tuple(max(v, 0.0) for v in values)
    return tuple(values)


class MaterialNode(Node):
    """Base of the node types made from material shaders (see :mod:`mre_graph.materials`)."""

    abstract = True
    category = "Material"
    shader_name: ClassVar[str] = ""
    params: ClassVar[tuple[ShaderParam, ...]] = ()
    material = Output(OUTPUT, doc="the shader with these parameters: link it into a Mesh's material")

    def evaluate(self, ctx: "EvalContext", **pins: Any) -> MaterialShader:
        value = MaterialShader(self.shader_name)
        for param in self.params:
            given = pins[param.name]
            if param.is_texture:
                value.textures[param.name] = load_texture_file(ctx, given, param.name, param.srgb) if given else None
            else:
                value.uniforms[param.name] = param.uniform(given)
        return value


def material_node_type(name: str, path: Path, found: ShaderParams, summary: str) -> type[MaterialNode]:
    """A node type for the material shader ``name`` (at ``path``) with the parameters ``found``."""
    doc = (f"{summary}\n\n" if summary else "") + (
        f"The material shader {path.name}, its own uniforms as pins: link ``material`` into a Mesh's "
        f"``material`` pin.")
    if found.skipped:
        doc += " Uniforms that are not pins (set by the shader's own code only): " + ", ".join(found.skipped) + "."
    attrs: dict[str, Any] = {"__doc__": doc, "__module__": __name__, "type_name": name, "shader_name": name,
                             "params": found.params}
    attrs.update({p.name: p.pin() for p in found.params})
    return type(re.sub(r"\W", "_", name), (MaterialNode,), attrs)


def material_node_types(shader_dirs: Iterable[Path], library: ShaderLibrary,
                        skip: Iterable[str] = ()) -> list[tuple[type[MaterialNode], Path]]:
    """The material node types of the MRT shaders in ``shader_dirs`` that declare parameters
    (first found wins, as on the shader path; names in ``skip`` are not looked at)."""
    front = (resource_dir("shaders") / "front.glsl").resolve()
    contract = contract_uniforms()
    out, seen = [], set(skip)
    for folder in shader_dirs:
        for path in sorted(Path(folder).glob("*.glsl")):
            if path.stem in seen:
                continue
            seen.add(path.stem)
            try:
                source = library.load(path)
            except ShaderError:  # a broken shader is reported when something draws with it
                continue
            if front not in [f.resolve() for f in source.files]:
                continue
            found = shader_params(source.lines, contract)
            if found.params:
                out.append((material_node_type(path.stem, path, found, _leading_comment(path)), path))
    return out


def _leading_comment(path: Path) -> str:
    """The ``//`` comment lines a shader file begins with, as one paragraph."""
    lines = []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        if not line.strip().startswith("//"):
            break
        lines.append(line.strip()[2:].strip())
    return " ".join(lines)


def load_texture_file(ctx: "EvalContext", file: str, pin: str, srgb: bool = True):
    """An image file as an 8-bit mip-mapped texture owned by the node, cached by the file's stamp:
    colour (sRGB-encoded, decoded when sampled) or, ``srgb=False``, data as the file holds it.
    HDR files are stored sRGB-encoded as colour, clipped to [0, 1]."""
    path = ctx.path(file)
    key = ("texture", str(path), file_stamp(path), srgb)
    if key[2][1] < 0:
        raise ctx.error(pin, f"texture file not found: {path}")

    def load():
        try:
            pixels, encoding = read_image(path)
        except ImageError as exc:
            raise ctx.error(pin, str(exc)) from None
        if encoding == "linear" and srgb:
            pixels = pixels.copy()
            pixels[..., :3] = linear_to_srgb(pixels[..., :3])
        rgba = np.ones(pixels.shape[:2] + (4,), np.float32)
        rgba[..., :3] = pixels[..., :3] if pixels.shape[2] >= 3 else pixels[..., :1]
        if pixels.shape[2] in (2, 4):
            rgba[..., 3] = pixels[..., -1]
        return ctx.image_texture(np.clip(np.rint(rgba * 255), 0, 255).astype(np.uint8), srgb=srgb)
    return ctx.cached(key, load)
