# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Exposure: scales an HDR image by 2^stops; here a gradient one stop brighter.
settings: {size: [320, 180]}
nodes:
  gradient: {type: Pattern, kind: gradient}
  brighter: {type: Exposure, stops: 1}
links:
  - gradient.output -> brighter.input
outputs:
  image: brighter.output
