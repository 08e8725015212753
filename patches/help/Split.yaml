# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Split: a Pipet reads one pixel of a uv pattern (a vec4), Split takes its red
  component (x), and that float sets the exposure of a checker: the pixel at 3/4 of
  the width gives x = 0.75, so the checker is 0.75 stops brighter.
settings: {size: [320, 180]}
nodes:
  uv: {type: Pattern, kind: uv}
  pipet: {type: Pipet, pixels: [[240, 90]]}
  split: {type: Split}
  checker: {type: Pattern, kind: checker, cells: 8}
  bright: {type: Exposure}
links:
  - uv.output -> pipet.input
  - pipet.color -> split.input
  - split.x -> bright.stops
  - checker.output -> bright.input
outputs:
  image: bright.output
  x: split.x
