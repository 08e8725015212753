# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Blend: mixes, adds, multiplies or takes the max of two images.
settings: {size: [320, 180]}
nodes:
  a: {type: Pattern, kind: checker, cells: 8}
  b: {type: Pattern, kind: uv}
  mix: {type: Blend, mode: multiply}
links:
  - a.output -> mix.a
  - b.output -> mix.b
outputs:
  image: mix.output
