# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Adaptation: a grey that jumps between dark (0.05) and bright (1.0) every two seconds;
  the adapted luminance (shown as a flat swatch) catches up with a brightening in about
  a second and with a darkening in about three. Render a sequence to see it:
  mre render Adaptation.yaml -o a.png --frames 120.
settings: {size: [320, 180], fps: 30}
nodes:
  wave: {type: LFO, period: 4, shape: square}
  scale: {type: Math, op: multiply, b: 0.95}
  level: {type: Math, op: add, b: 0.05}
  rgb: {type: Vector}
  grey: {type: Pattern, kind: solid}
  average: {type: Luminance}
  adapt: {type: Adaptation, speed_up: 3, speed_down: 1}
  last: {type: FrameDelay, initial: -1}
  white: {type: Pattern, kind: solid, color_a: [1, 1, 1]}
  swatch: {type: Blend, mode: multiply}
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
  - white.output -> swatch.a
  - adapt.output -> swatch.b
outputs:
  image: swatch.output
  target: grey.output
  luminance: adapt.output
