# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Adaptation: the eye's adapted luminance following a grey that jumps between dark
  (0.05) and bright (0.6) every two seconds. Left: the grey (the target); right: the
  adapted luminance as a swatch. It catches up with a brightening in about a second
  (speed_up 3) and with a darkening in about three (speed_down 1). The state starts
  adapted to the dark level, so frame 0 shows the lag: a bright target, a dark swatch.
  Render a sequence to see it catch up: mre render Adaptation.yaml -o a.png --frames 120.
settings: {size: [320, 180], fps: 30}
nodes:
  wave: {type: LFO, period: 4, shape: square}   # 1 for two seconds, then 0
  scale: {type: Math, op: multiply, b: 0.55}
  level: {type: Math, op: add, b: 0.05}         # 0.05 + 0.55 * wave
  rgb: {type: Vector}
  grey: {type: Pattern, kind: solid}
  average: {type: Luminance}
  adapt: {type: Adaptation, speed_up: 3, speed_down: 1}
  # last frame's adapted value; initial 0.05 = adapted to the dark level at the start
  # (initial -1 would start at the target, with no lag to see)
  last: {type: FrameDelay, initial: 0.05}
  # the layout: a two-cell checker (64x16, one row), 1 on the left and 0 on the right, and its
  # opposite; Blend samples it across the whole picture (multiply keeps one half, add joins)
  left_mask: {type: Pattern, kind: checker, cells: 2, width: 64, height: 16, color_a: [1, 1, 1], color_b: [0, 0, 0]}
  right_mask: {type: Pattern, kind: checker, cells: 2, width: 64, height: 16, color_a: [0, 0, 0], color_b: [1, 1, 1]}
  white: {type: Pattern, kind: solid, color_a: [1, 1, 1]}
  right_half: {type: Blend, mode: multiply}     # white on the right, full size
  left: {type: Blend, mode: multiply}           # the target grey, left half
  right: {type: Blend, mode: multiply}          # the 1x1 adapted value over the right half
  both: {type: Blend, mode: add, amount: 1}
links:
  - wave.output -> scale.a
  - scale.output -> level.a
  - level.output -> rgb.x
  - level.output -> rgb.y
  - level.output -> rgb.z
  - rgb.xyz -> grey.color_a
  - grey.output -> average.input
  - average.output -> adapt.target
  - adapt.output -> last.input
  - last.output -> adapt.previous
  - grey.output -> left.a
  - left_mask.output -> left.b
  - white.output -> right_half.a
  - right_mask.output -> right_half.b
  - right_half.output -> right.a
  - adapt.output -> right.b
  - left.output -> both.a
  - right.output -> both.b
outputs:
  image: both.output
  target: grey.output
  luminance: adapt.output
