# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Pipet: reads texels back to the CPU (as vvvv's Pipet); the colour under the centre
  pixel becomes the tint of a solid pattern.
settings: {size: [320, 180]}
nodes:
  source: {type: Pattern, kind: uv}
  pipet: {type: Pipet, pixels: [[160, 90]]}
  tint: {type: Color}
  solid: {type: Pattern, kind: solid}
links:
  - source.output -> pipet.input
  - pipet.color -> tint.color
  - tint.output -> solid.color_a
outputs:
  image: solid.output
  color: pipet.color
