# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Color: a linear colour times an intensity; it tints a solid pattern.
settings: {size: [320, 180]}
nodes:
  orange: {type: Color, color: '#ff8800', intensity: 0.8}
  solid: {type: Pattern, kind: solid}
links:
  - orange.output -> solid.color_a
outputs:
  image: solid.output
