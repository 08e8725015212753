"""Pin types and pin declarations.

A pin type owns everything that depends on it: how a literal from a patch is
validated (with pydantic) and resolved (paths against the patch's folder), which
files it makes a node watch, whether a list literal is one value or a spread,
what JSON Schema describes it, and which other types may be linked into it.
Adding a pin type touches this file (or one ``register_type`` call) only.
Link-only types (textures, scenes, cameras, ...) carry GPU or scene objects and
cannot be written as literals.
"""
from __future__ import annotations

from .errors import Code
import math
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Iterable

import numpy as np
from pydantic import Field, StrictBool, StrictInt, StrictStr, TypeAdapter, ValidationError

if TYPE_CHECKING:
    from .checks import CheckEnv, Finding

_FINITE = Field(strict=True, allow_inf_nan=False)
FLOAT_MAX = 3.4028234663852886e38  # float pins stay finite in float32 (what shaders see)
INT_MIN, INT_MAX = -2 ** 31, 2 ** 31 - 1  # int pins fit a GLSL int
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


class PinValueError(ValueError):
    """A literal value is invalid; ``path`` locates the bad part inside it (list index, key)."""

    def __init__(self, message: str, path: tuple = ()):
        super().__init__(message)
        self.path = tuple(path)


class PinType:
    """Base of all pin types; one instance per type name, registered in TYPES."""

    name: str = "?"
    literal: bool = True  # may hold a literal value in a patch
    on_gpu: bool = False  # values are GPU resources (textures), not numbers the CPU holds

    def adapter(self, pin: "Input") -> TypeAdapter | None:
        return None

    def validate(self, value: Any, pin: "Input") -> Any:
        """Return the validated Python value or raise ValueError with what was expected."""
        adapter = pin.adapter
        if adapter is None:
            raise ValueError(f"{self.name} pins take links only, not literal values")
        try:
            return self.convert(adapter.validator.validate_python(value), pin)  # the core validator: no wrapper
        except ValidationError as exc:
            err = exc.errors()[0]
            why = "" if err["type"] in _RANGE_ERRORS else f" ({err['msg'].lower()})"
            raise ValueError(f"expected {self.describe(pin)}, got {_short(value)}{why}") from None

    def convert(self, value: Any, pin: "Input") -> Any:
        return value

    def is_single(self, value: list) -> bool:
        """Whether a list literal is one value of this type (a vector) rather than a spread."""
        return False

    def resolve(self, value: Any, base_dir: Path) -> Any:
        """A validated value made independent of where the patch lies (paths become absolute)."""
        return value

    def watched_files(self, value: Any) -> Iterable[Path]:
        """Files a node reading this value depends on (it re-runs when they change)."""
        return ()

    def check(self, value: Any, pin: str, env: "CheckEnv") -> list["Finding"]:
        """Problems with a resolved literal that can be known without GL (``mre validate``):
        none by default."""
        return []

    def describe(self, pin: "Input") -> str:
        return self.name

    def schema(self, pin: "Input") -> dict:
        adapter = pin.adapter
        return adapter.json_schema() if adapter is not None else {}

    def accepts(self, other: "PinType") -> bool:
        """Whether an output of type ``other`` may be linked into a pin of this type."""
        return other.name == self.name or other.name == "any" or self.name == "any"

    def coerce(self, value: Any, other: "PinType") -> Any:
        """Convert a linked value of type ``other`` to this type."""
        return value

    checks_links = False  # whether check_link does anything (the scheduler skips it otherwise)

    def check_link(self, value: Any, pin: "Input") -> Any:
        """A value arriving over a link, made to fit the pin: numeric types clamp into the pin's
        range and refuse non-finite values (ValueError), as literals are refused."""
        return value

    def __repr__(self) -> str:
        return f"<pin type {self.name}>"


_RANGE_ERRORS = {"less_than_equal", "greater_than_equal", "less_than", "greater_than"}


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _range(pin: "Input", limit: float | None = None) -> str:
    lo, hi = pin.min, pin.max
    if limit is not None and lo is None and hi is None:
        return f" (within +-{limit:.3g})"
    if lo is not None and hi is not None:
        return f" in [{lo}, {hi}]"
    if lo is not None:
        return f" >= {lo}"
    if hi is not None:
        return f" <= {hi}"
    return ""


def _bounds(pin: "Input", lo: float, hi: float) -> tuple[float, float]:
    return (lo if pin.min is None else pin.min, hi if pin.max is None else pin.max)


def _clamp_float(value: float, lo: float, hi: float) -> float:
    if lo <= value <= hi:
        return value
    if value != value or value in (math.inf, -math.inf):
        raise ValueError(f"got {value} (values must be finite)")
    return min(max(value, lo), hi)


class FloatType(PinType):
    name = "float"
    checks_links = True

    def adapter(self, pin):
        return TypeAdapter(Annotated[float, _FINITE, Field(ge=_bounds(pin, -FLOAT_MAX, FLOAT_MAX)[0],
                                                           le=_bounds(pin, -FLOAT_MAX, FLOAT_MAX)[1])])

    def check_link(self, value, pin):
        return _clamp_float(float(value), *_bounds(pin, -FLOAT_MAX, FLOAT_MAX))

    def describe(self, pin):
        return "a finite number" + _range(pin, FLOAT_MAX)

    def accepts(self, other):
        return other.name in ("float", "int", "bool") or super().accepts(other)

    def coerce(self, value, other):
        return float(value)


class IntType(PinType):
    name = "int"
    checks_links = True

    def adapter(self, pin):
        lo, hi = _bounds(pin, INT_MIN, INT_MAX)
        return TypeAdapter(Annotated[StrictInt, Field(ge=lo, le=hi)])

    def check_link(self, value, pin):
        lo, hi = _bounds(pin, INT_MIN, INT_MAX)
        return min(max(int(value), math.ceil(lo)), math.floor(hi))

    def describe(self, pin):
        return "an integer" + (_range(pin) or f" in [{INT_MIN}, {INT_MAX}]")

    def accepts(self, other):
        return other.name in ("int", "bool") or super().accepts(other)

    def coerce(self, value, other):
        return int(value)


class BoolType(PinType):
    name = "bool"

    def adapter(self, pin):
        return TypeAdapter(StrictBool)

    def describe(self, pin):
        return "true or false"


def _numbers(value: list) -> bool:
    return bool(value) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)


class VectorType(PinType):
    checks_links = True

    def __init__(self, n: int):
        self.n = n
        self.name = f"vec{n}"

    def is_single(self, value):
        return _numbers(value)

    def adapter(self, pin):
        lo, hi = _bounds(pin, -FLOAT_MAX, FLOAT_MAX)
        item = Annotated[float, _FINITE, Field(ge=lo, le=hi)]
        return TypeAdapter(tuple[(item,) * self.n])

    def check_link(self, value, pin):
        lo, hi = _bounds(pin, -FLOAT_MAX, FLOAT_MAX)
        return tuple(_clamp_float(float(v), lo, hi) for v in value)

    def convert(self, value, pin):
        return tuple(map(float, value))

    def describe(self, pin):
        return f"a list of {self.n} finite numbers" + _range(pin)

    def accepts(self, other):
        return other.name == self.name or (self.n == 4 and other.name == "color") or super().accepts(other)


_HEX = re.compile(r"^#?([0-9a-fA-F]{6}|[0-9a-fA-F]{8})$")


class ColorType(PinType):
    """Linear RGBA; written as [r, g, b], [r, g, b, a] or '#rrggbb[aa]' (sRGB-decoded)."""

    name = "color"
    checks_links = True

    def is_single(self, value):
        return _numbers(value)

    def check_link(self, value, pin):
        return tuple(_clamp_float(float(v), 0.0, FLOAT_MAX) for v in value)

    def adapter(self, pin):
        comp = Annotated[float, _FINITE, Field(ge=0, le=FLOAT_MAX)]
        return TypeAdapter(tuple[comp, comp, comp] | tuple[comp, comp, comp, comp] | StrictStr)

    def convert(self, value, pin):
        if isinstance(value, str):
            match = _HEX.match(value)
            if not match:
                raise ValueError(f"expected {self.describe(pin)}, got {_short(value)}")
            digits = match.group(1)
            rgba = [int(digits[i:i + 2], 16) / 255.0 for i in range(0, len(digits), 2)]
            rgb = [_srgb_to_linear(c) for c in rgba[:3]]
            return tuple(rgb + ([rgba[3]] if len(rgba) == 4 else [1.0]))
        value = tuple(map(float, value))
        return value if len(value) == 4 else value + (1.0,)

    def describe(self, pin):
        return "a color: [r, g, b], [r, g, b, a] (linear, >= 0) or '#rrggbb'"

    def accepts(self, other):
        return other.name in ("color", "vec3", "vec4") or super().accepts(other)

    def coerce(self, value, other):
        value = tuple(float(v) for v in value)
        return value if len(value) == 4 else value + (1.0,)


def _srgb_to_linear(c: float) -> float:
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


class MatrixType(PinType):
    """An n x n matrix, row-major as written, column-vector convention (a mat4's translation in
    the last column)."""

    checks_links = True

    def __init__(self, n: int):
        self.n = n
        self.name = f"mat{n}"

    def is_single(self, value):
        n = self.n
        return (_numbers(value) and len(value) == n * n) or (
            len(value) == n and all(isinstance(r, list) and len(r) == n and _numbers(r) for r in value))

    def adapter(self, pin):
        num = Annotated[float, _FINITE, Field(ge=-FLOAT_MAX, le=FLOAT_MAX)]
        row = tuple[(num,) * self.n]
        return TypeAdapter(tuple[(row,) * self.n] | tuple[(num,) * (self.n * self.n)])

    def convert(self, value, pin):
        return np.asarray(value, dtype=np.float64).reshape(self.n, self.n)

    def check_link(self, value, pin):
        matrix = np.asarray(value, dtype=np.float64).reshape(self.n, self.n)
        if not np.all(np.isfinite(matrix)):
            raise ValueError("the matrix has non-finite entries")
        return matrix

    def describe(self, pin):
        n = self.n
        return f"a {n}x{n} matrix ({n} rows of {n} numbers, or {n * n} numbers row by row)"

    def schema(self, pin):
        n = self.n
        row = {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n}
        return {"anyOf": [{"type": "array", "items": row, "minItems": n, "maxItems": n},
                          {"type": "array", "items": {"type": "number"}, "minItems": n * n, "maxItems": n * n}]}


class EnumType(PinType):
    name = "enum"

    def adapter(self, pin):
        return TypeAdapter(StrictStr)

    def convert(self, value, pin):
        if value not in pin.choices:
            raise ValueError(f"expected {self.describe(pin)}, got {_short(value)}")
        return value

    def describe(self, pin):
        return "one of " + ", ".join(repr(c) for c in pin.choices)

    def schema(self, pin):
        return {"enum": list(pin.choices)}


class StringType(PinType):
    name = "string"

    def adapter(self, pin):
        return TypeAdapter(StrictStr)

    def describe(self, pin):
        return "a string"

    def accepts(self, other):
        return other.name in ("string", "path") or super().accepts(other)


class PathType(PinType):
    """A file path, resolved relative to the patch that names it; the file is watched for changes."""

    name = "path"

    def adapter(self, pin):
        return TypeAdapter(Annotated[StrictStr, Field(min_length=1)])

    def convert(self, value, pin):
        if _CONTROL.search(value):
            raise ValueError(f"expected {self.describe(pin)}, got {_short(value)} (control characters in a path)")
        return value

    def resolve(self, value, base_dir):
        """Absolute, symlinks resolved; an existing path must be a regular file (not a device or FIFO)."""
        if not value:
            return value
        try:
            path = (Path(base_dir) / value).resolve()
        except (OSError, RuntimeError) as exc:
            raise ValueError(f"cannot resolve path {_short(value)}: {exc}") from None
        if path.exists() and not path.is_file():
            raise ValueError(f"{_short(str(path))} is not a regular file (folders, devices and FIFOs are refused)")
        return str(path)

    def watched_files(self, value):
        return (Path(value),) if value else ()

    def check(self, value, pin, env):
        """A finding when the named file does not exist (the node would fail to read it)."""
        from .checks import Finding
        if not value or Path(value).exists():
            return []
        return [Finding(pin, f"file not found: {env.show(value)} (relative to the patch folder)",
                        code=Code.FILE_NOT_FOUND)]

    def describe(self, pin):
        return "a file path (relative to the patch)"

    def accepts(self, other):
        return other.name in ("string", "path") or super().accepts(other)


class AnyType(PinType):
    """Any value; outputs declared ``like`` an input take that input's linked type."""

    name = "any"

    def validate(self, value, pin):
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError("expected a finite value")
        if isinstance(value, np.ndarray):  # a snapshot: the caller editing its array in place is a change
            return value.copy()
        return value

    def describe(self, pin):
        return "any value"

    def schema(self, pin):
        return {}


class ObjectType(PinType):
    """A link-only type carrying an object (texture, scene, camera, light, ...)."""

    literal = False

    def __init__(self, name: str, doc: str = "", on_gpu: bool = False):
        self.name = name
        self.doc = doc
        self.on_gpu = on_gpu

    def describe(self, pin):
        return f"a link from a {self.name} output"


TYPES: dict[str, PinType] = {}


def register_type(pin_type: PinType) -> PinType:
    """Register a pin type by name (plugins may add their own link-only types)."""
    existing = TYPES.get(pin_type.name)
    if existing is not None and type(existing) is not type(pin_type):
        raise ValueError(f"pin type '{pin_type.name}' is already registered")
    TYPES.setdefault(pin_type.name, pin_type)
    return TYPES[pin_type.name]


FLOAT = register_type(FloatType())
INT = register_type(IntType())
BOOL = register_type(BoolType())
VEC2 = register_type(VectorType(2))
VEC3 = register_type(VectorType(3))
VEC4 = register_type(VectorType(4))
COLOR = register_type(ColorType())
MAT2 = register_type(MatrixType(2))
MAT3 = register_type(MatrixType(3))
MAT4 = register_type(MatrixType(4))
ENUM = register_type(EnumType())
STRING = register_type(StringType())
PATH = register_type(PathType())
ANY = register_type(AnyType())
TEXTURE = register_type(ObjectType("texture", "a GPU texture", on_gpu=True))
CUBEMAP = register_type(ObjectType("cubemap", "a GPU cube map", on_gpu=True))
SCENE = register_type(ObjectType("scene", "objects to draw"))
CAMERA = register_type(ObjectType("camera", "a view and projection"))
LIGHT = register_type(ObjectType("light", "a light source"))
MATERIAL = register_type(ObjectType("material", "a material shader with its parameters set"))


def pin_type(spec: PinType | str) -> PinType:
    if isinstance(spec, PinType):
        return spec
    try:
        return TYPES[spec]
    except KeyError:
        raise ValueError(f"unknown pin type '{spec}'") from None


def holds_gpu_value(type_name: str | None) -> bool:
    """Whether what arrives from an output of type ``type_name`` is a GPU resource (a texture),
    not a number: how an ``any`` pin tells "texture or value" (None: a literal, never on the GPU)."""
    return type_name is not None and type_name in TYPES and TYPES[type_name].on_gpu


_MISSING = object()
_ADAPTERS: dict[tuple, TypeAdapter | None] = {}


@dataclass(eq=False)
class Input:
    """An input pin declaration: type, default, range, choices and documentation.

    ``spread=True`` hands the node the whole spread (a list) instead of one slice.
    ``lazy=True`` (link-only pins): the linked upstream is evaluated only when the
    node's ``needs`` asks for it; otherwise the pin reads None.
    """

    type: PinType | str
    default: Any = _MISSING
    doc: str = ""
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] = ()
    spread: bool = False
    lazy: bool = False
    name: str = ""

    def __post_init__(self):
        self.type = pin_type(self.type)
        self.choices = tuple(self.choices)
        if self.type is ENUM and not self.choices:
            raise ValueError("an enum pin needs choices")
        if self.default is not _MISSING and self.default is not None and self.type.literal:
            self.default = self.validate_spread(self.default) if self.spread and isinstance(self.default, list) \
                else self.type.validate(self.default, self)

    @property
    def default_spread(self) -> list:
        """The default as a spread (a spread pin's list default is the spread itself)."""
        return list(self.default) if isinstance(self.default, list) else [self.default]

    @property
    def required(self) -> bool:
        return self.default is _MISSING

    @cached_property
    def adapter(self) -> TypeAdapter | None:
        if not self.type.literal:
            return None
        key = (self.type, self.min, self.max, self.choices)  # all a type's adapter may depend on
        found = _ADAPTERS.get(key)
        if found is None:
            found = _ADAPTERS[key] = self.type.adapter(self)  # pins of one type and range share one
        return found

    def validate_spread(self, value: Any) -> list:
        """Validate a literal: one value or a spread (list) of values. Returns the spread."""
        if not self.type.literal:
            raise ValueError(f"{self.type.name} pins take links only, not literal values")
        if value is None and self.default is None:  # an optional pin (a file, a texture) set back to unset
            return [None]
        if isinstance(value, list) and not self.type.is_single(value):
            out = []
            for i, v in enumerate(value):
                try:
                    out.append(self.type.validate(v, self))
                except PinValueError as exc:
                    raise PinValueError(str(exc), (i,) + exc.path) from None
                except ValueError as exc:
                    raise PinValueError(str(exc), (i,)) from None
            return out
        return [self.type.validate(value, self)]

    def validate_literal(self, value: Any, base_dir: Path) -> list:
        """A literal from a patch, ``--set`` or the API: validated, resolved against the folder
        of the file that wrote it, as a spread. Raises ValueError (PinValueError) with what was expected."""
        return [self.type.resolve(v, base_dir) for v in self.validate_spread(value)]

    def watched_files(self, spread: list) -> list[Path]:
        return [f for v in spread for f in self.type.watched_files(v)]

    def describe(self) -> str:
        return self.type.describe(self)

    def index(self, value: str) -> int:
        """An enum value's position in ``choices``: what a shader receives for it."""
        return self.choices.index(value)

    def schema(self) -> dict:
        one = self.type.schema(self)
        if self.doc:
            one = dict(one, description=self.doc)
        forms = [one, {"type": "array", "items": one, "description": "a spread: one value per slice"}]
        if self.default is None:
            forms.append({"type": "null", "description": "unset (the default)"})
        return {"anyOf": forms}


@dataclass(eq=False)
class Output:
    """An output pin declaration. ``like`` names an input whose linked type this output takes;
    ``display``: its image is display-referred (tone mapped, sRGB-encoded), so ``-o x.exr`` writes a
    scene-linear output of the patch by default instead; ``unbounded``: its image holds data with no
    fixed range (positions), which a PNG or a video would clip, so it goes to EXR files only."""

    type: PinType | str
    doc: str = ""
    spread: bool = False
    like: str | None = None
    name: str = ""
    display: bool = False
    unbounded: bool = False

    def __post_init__(self):
        self.type = pin_type(self.type)


@dataclass
class PinSet:
    """The ordered pins of a node type."""

    inputs: dict[str, Input] = field(default_factory=dict)
    outputs: dict[str, Output] = field(default_factory=dict)


MISSING = _MISSING
