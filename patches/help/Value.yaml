# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Value: a number (an IOBox); here it sets an exposure in stops.
settings: {size: [320, 180]}
nodes:
  stops: {type: Value, value: -1.5}
  gradient: {type: Pattern, kind: gradient}
  exposure: {type: Exposure}
links:
  - stops.output -> exposure.stops
  - gradient.output -> exposure.input
outputs:
  image: exposure.output
  value: stops.output
