# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Split: a Pipet reads one pixel of a uv pattern (a vec4), Split takes its red
  component (x), and that float sets the exposure of a checker: the pixel at 3/4 of
  the width gives x = 0.75, so the checker is 0.75 stops brighter (its light cells
  go from 0.5 to about 0.84).
settings: {size: [320, 180]}
nodes:
  # a fixed 320x180 uv pattern (red = x / width, green = y / height), so that the
  # pixel below is the same at any render size
  uv: {type: Pattern, kind: uv, width: 320, height: 180}
  pipet: {type: Pipet, pixels: [[240, 90]]}     # the colour at x = 240 of 320: (0.75, 0.5, 0, 1)
  split: {type: Split}                          # vec4 -> x, y, z, w floats
  # mid-grey light cells, so that 0.75 stops brighter stays below white
  checker: {type: Pattern, kind: checker, cells: 8, color_b: [0.5, 0.5, 0.5]}
  bright: {type: Exposure}
links:
  - uv.output -> pipet.input
  - pipet.color -> split.input
  - split.x -> bright.stops
  - checker.output -> bright.input
outputs:
  image: bright.output
  x: split.x
