# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Exposure: scales an HDR image by 2^stops; here a dark grey ramp (0 to 0.45) made one
  stop brighter (0 to 0.9). Try stops: -1 for darker, or more than 1 to see white clip.
settings: {size: [320, 180]}
nodes:
  # a linear ramp from black (left) to 0.45 grey (right), so +1 stop stays below white
  gradient: {type: Pattern, kind: gradient, color_a: [0, 0, 0], color_b: [0.45, 0.45, 0.45]}
  brighter: {type: Exposure, stops: 1}   # x 2^1: the ramp now ends at 0.9
links:
  - gradient.output -> brighter.input
outputs:
  image: brighter.output
