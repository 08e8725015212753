# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Pipet: reads texels back to the CPU (as vvvv's Pipet); the colour under the centre
  pixel of a uv pattern (about (0.5, 0.5, 0)) becomes the light colour of a checker.
settings: {size: [320, 180]}
nodes:
  # a fixed 320x180 uv pattern, so that the centre pixel is the same at any render size
  source: {type: Pattern, kind: uv, width: 320, height: 180}
  pipet: {type: Pipet, pixels: [[160, 90]]}   # x from the left, y from the top
  tint: {type: Color}                         # the picked vec4 as a colour
  checker: {type: Pattern, kind: checker, cells: 8}
links:
  - source.output -> pipet.input
  - pipet.color -> tint.color
  - tint.output -> checker.color_b
outputs:
  image: checker.output
  color: pipet.color
