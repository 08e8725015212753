# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Math: arithmetic on two numbers; 2 * 0.75 stops brighten a checker.
settings: {size: [320, 180]}
nodes:
  times: {type: Math, a: 2, b: 0.75, op: multiply}
  checker: {type: Pattern}
  exposure: {type: Exposure}
links:
  - times.output -> exposure.stops
  - checker.output -> exposure.input
outputs:
  image: exposure.output
  value: times.output
