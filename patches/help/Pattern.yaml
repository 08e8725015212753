# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Pattern: a procedural test image (checker, gradient, uv, noise, solid).
settings: {size: [320, 180]}
nodes:
  pattern: {type: Pattern, kind: checker, cells: 12, color_b: [0.9, 0.6, 0.2]}
outputs:
  image: pattern.output
