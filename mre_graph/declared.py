"""Declared resources: before a node runs, it says the size and format of each texture it
outputs (``Node.declare``), as Filament's frame graph has passes declare what they create.

Two uses, one declaration:

- **At plan time** (no GL): :func:`mre_graph.plan.declare_plan` walks the plan in order and asks every node for
  its outputs from its literal pins and what its inputs declared. That gives each texture's
  bytes, its first use (the node that makes it) and its last use (its last reader, or the end
  of the frame for what outlives it), the frame's declared peak, and the byte counts the
  benchmarks' bandwidth floors start from. A pin linked to a value output (a number made at
  run time) is not known yet: the node is asked with the pin's default and its declaration is
  marked ``estimated``.
- **At run time**, before each evaluation, the scheduler asks again with the real inputs, and
  every texture the node hands out must match what it declared (:func:`check_outputs`): an
  output it did not declare, or of another size or format, is an error naming the node and pin.

A declaration's size may be None where only the data gives it (an image file's pixels): then
only the format is held to it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Iterable, Mapping

from .gl.textures import get_format


@dataclass(frozen=True)
class TextureSpec:
    """What a texture output will be: its size (None: known only from the data), format and
    encoding. Textures have the same attributes, so ``declare`` reads either alike."""

    size: tuple[int, int] | None
    format: str
    encoding: str = "linear"

    def __post_init__(self):
        object.__setattr__(self, "format", get_format(self.format).name)  # a known format, by name
        if self.size is not None:
            object.__setattr__(self, "size", (int(self.size[0]), int(self.size[1])))

    @classmethod
    def of(cls, texture: Any) -> "TextureSpec":
        """The spec of a texture (or of another spec)."""
        return cls(texture.size, get_format(texture.format).name, getattr(texture, "encoding", "linear"))

    @property
    def components(self) -> int:
        return get_format(self.format).components

    @property
    def nbytes(self) -> int:
        """Bytes of storage (0 where the size is not known before the data)."""
        if self.size is None:
            return 0
        return self.size[0] * self.size[1] * get_format(self.format).bytes_per_pixel

    def matches(self, texture: Any) -> bool:
        return get_format(texture.format).name == self.format and (self.size is None or
                                                                    tuple(texture.size) == self.size)

    def __str__(self) -> str:
        size = "data-sized" if self.size is None else f"{self.size[0]}x{self.size[1]}"
        return f"{size} {self.format}"


class DeclareEnv:
    """What ``declare`` may read besides the pins: the render size, and what is linked where."""

    def __init__(self, size: tuple[int, int], linked_types: Mapping[str, str] | None = None):
        self.size = (int(size[0]), int(size[1]))
        self.linked_types = dict(linked_types or {})

    def linked_on_gpu(self, pin: str) -> bool:
        """Whether ``pin`` receives a texture (as :meth:`EvalContext.linked_on_gpu`)."""
        from .pins import holds_gpu_value
        return holds_gpu_value(self.linked_types.get(pin))

    def like(self, texture: Any, format: str | None = None, encoding: str | None = None,
             size: tuple[int, int] | None = None) -> TextureSpec:
        """A spec as ``texture``'s (a texture or a spec), with the parts given replaced."""
        spec = TextureSpec.of(texture)
        return TextureSpec(size or spec.size, format or spec.format, encoding or spec.encoding)

    def render(self, format: str, encoding: str = "linear") -> TextureSpec:
        """A spec of the render size."""
        return TextureSpec(self.size, format, encoding)


class DeclarationError(TypeError):
    """A node's outputs do not match its declaration (a bug in the node's code)."""


@lru_cache(maxsize=None)
def gpu_outputs(cls) -> tuple[str, ...]:
    """The outputs of a node type that may hold textures: every declaration names only these."""
    from .pins import holds_gpu_value
    return tuple(name for name, out in cls.pins.outputs.items()
                 if holds_gpu_value(out.type.name) or out.type.name == "any")


def check_outputs(node: Any, declared: Mapping[str, Any], outputs: Mapping[str, Any]) -> None:
    """Raise DeclarationError unless every texture in ``outputs`` (one slice) is declared and
    matches. A spread output declares a list of specs; a passed-through input counts as made."""
    for name, value in outputs.items():
        made = value if isinstance(value, list) and type(node).pins.outputs[name].spread else [value]
        textures = [v for v in made if hasattr(v, "format") and hasattr(v, "size")]
        if not textures:
            continue
        if name not in declared or declared[name] is None:
            raise DeclarationError(f"{type(node).__name__}.declare does not declare output '{name}', which "
                                   f"evaluate made ({TextureSpec.of(textures[0])}): declare every texture output")
        specs = declared[name] if isinstance(declared[name], list) else [declared[name]]
        if len(specs) != len(textures):
            raise DeclarationError(f"output '{name}': declared {len(specs)} texture(s), evaluate made {len(textures)}")
        for spec, tex in zip(specs, textures):
            if not spec.matches(tex):
                raise DeclarationError(f"output '{name}': declared {spec}, evaluate made {TextureSpec.of(tex)}")


@dataclass
class Lifetime:
    """One declared texture output over a frame: made at step ``first`` of the plan's order,
    last read at step ``last`` (``held``: kept past the frame)."""

    node: str
    output: str
    specs: list[TextureSpec]
    first: int
    last: int
    held: bool
    estimated: bool  # asked with pin defaults where a value link was not known yet

    @property
    def nbytes(self) -> int:
        return sum(s.nbytes for s in self.specs)


@dataclass
class DeclaredFrame:
    """Every declared texture of one plan, with lifetimes (see the module)."""

    lifetimes: dict[tuple[str, str], Lifetime] = field(default_factory=dict)
    steps: int = 0

    def live_bytes(self, step: int) -> int:
        """Bytes of declared outputs alive while step ``step`` runs."""
        return sum(t.nbytes for t in self.lifetimes.values() if t.first <= step <= t.last)

    @property
    def peak_bytes(self) -> int:
        """The most declared output bytes alive at once (scratch textures inside a node come on top)."""
        return max((self.live_bytes(s) for s in range(self.steps)), default=0)

    def bytes_written(self, node: str) -> int:
        return sum(t.nbytes for (n, _), t in self.lifetimes.items() if n == node)

    def bytes_read(self, sources: Iterable[tuple[str, str]]) -> int:
        """Bytes of the declared textures among ``sources`` ((node, output) pairs: what a node reads)."""
        sources = set(sources)
        return sum(t.nbytes for key, t in self.lifetimes.items() if key in sources)
