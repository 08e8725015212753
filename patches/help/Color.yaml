# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Color: a linear colour times an intensity; here orange at 0.8 is the light colour
  of a checker (its dark cells stay the default 0.05 grey).
settings: {size: [320, 180]}
nodes:
  orange: {type: Color, color: '#ff8800', intensity: 0.8}   # sRGB hex, decoded to linear, x 0.8
  checker: {type: Pattern, kind: checker, cells: 8}
links:
  - orange.output -> checker.color_b
outputs:
  image: checker.output
