# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Luminance: the log-average luminance of an HDR noise image as a 1x1 texture; the
  picture shows the input on the left and that average, as a flat swatch, on the
  right. `stats` holds the mean log, the pixel count and the darkest and brightest
  luminance.
settings: {size: [320, 180]}
nodes:
  noise: {type: Pattern, kind: noise, seed: 3, color_a: [0.02, 0.02, 0.02], color_b: [0.5, 0.5, 0.5]}
  hdr: {type: Exposure, stops: 1}             # 0.04 .. 1.0
  average: {type: Luminance}
  # the layout: a two-cell checker (64x16, one row), 1 on the left and 0 on the right, and its
  # opposite; Blend samples it across the whole picture (multiply keeps one half, add joins)
  left_mask: {type: Pattern, kind: checker, cells: 2, width: 64, height: 16, color_a: [1, 1, 1], color_b: [0, 0, 0]}
  right_mask: {type: Pattern, kind: checker, cells: 2, width: 64, height: 16, color_a: [0, 0, 0], color_b: [1, 1, 1]}
  white: {type: Pattern, kind: solid, color_a: [1, 1, 1]}
  right_half: {type: Blend, mode: multiply}   # white on the right, full size
  left: {type: Blend, mode: multiply}         # the input, left half
  right: {type: Blend, mode: multiply}        # the 1x1 average, stretched over the right half
  both: {type: Blend, mode: add, amount: 1}
links:
  - noise.output -> hdr.input
  - hdr.output -> average.input
  - hdr.output -> left.a
  - left_mask.output -> left.b
  - white.output -> right_half.a
  - right_mask.output -> right_half.b
  - right_half.output -> right.a
  - average.output -> right.b
  - left.output -> both.a
  - right.output -> both.b
outputs:
  image: both.output
  input: hdr.output
  luminance: average.output
  stats: average.stats
