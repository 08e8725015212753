# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Time: the frame number and seconds; render --frames 30 to see the exposure ramp.
settings: {size: [320, 180], frames: 30}
nodes:
  time: {type: Time, speed: 2}
  checker: {type: Pattern}
  exposure: {type: Exposure}
links:
  - time.seconds -> exposure.stops
  - checker.output -> exposure.input
outputs:
  image: exposure.output
