# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  FrameDelay: last frame's value, the way to close a feedback loop; an exposure that
  climbs by a tenth of a stop per frame (render --frames 20).
settings: {size: [320, 180], frames: 20}
nodes:
  delay: {type: FrameDelay, initial: 0}
  step: {type: Math, b: 0.1, op: add}
  checker: {type: Pattern}
  exposure: {type: Exposure}
links:
  - step.output -> delay.input
  - delay.output -> step.a
  - step.output -> exposure.stops
  - checker.output -> exposure.input
outputs:
  image: exposure.output
