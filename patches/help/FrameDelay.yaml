# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  FrameDelay: last frame's value, the way to close a feedback loop; here an exposure
  that climbs by a tenth of a stop per frame (0.1 stops at frame 0, 2 stops at frame
  19). One frame by default; render a sequence to see it climb:
  mre render FrameDelay.yaml -o f.png --frames 20.
settings: {size: [320, 180]}
nodes:
  delay: {type: FrameDelay, initial: 0}     # frame 0 reads 0, then last frame's step
  step: {type: Math, b: 0.1, op: add}       # stops = last frame's stops + 0.1
  # dark cells (0.05 and 0.2), so that 2 stops brighter (x 4) still stays below white
  checker: {type: Pattern, color_b: [0.2, 0.2, 0.2]}
  exposure: {type: Exposure}
links:
  - step.output -> delay.input
  - delay.output -> step.a
  - step.output -> exposure.stops
  - checker.output -> exposure.input
outputs:
  image: exposure.output
