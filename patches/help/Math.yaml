# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Math: arithmetic on two numbers (a op b); here 2 * -0.75 = -1.5 sets the exposure of a
  checker, which comes out 1.5 stops darker. Try op: add, or other a and b.
settings: {size: [320, 180]}
nodes:
  times: {type: Math, a: 2, b: -0.75, op: multiply}   # output = a * b = -1.5
  checker: {type: Pattern}                           # 0.05 / 0.9 grey cells
  exposure: {type: Exposure}                         # stops come from the Math node
links:
  - times.output -> exposure.stops
  - checker.output -> exposure.input
outputs:
  image: exposure.output
  value: times.output
