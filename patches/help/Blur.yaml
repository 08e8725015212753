# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Blur: separable gaussian or box blur of any texture; radius in pixels.
settings: {size: [320, 180]}
nodes:
  checker: {type: Pattern, kind: checker, cells: 16}
  blur: {type: Blur, technique: gaussian, radius: 6}
links:
  - checker.output -> blur.input
outputs:
  image: blur.output
