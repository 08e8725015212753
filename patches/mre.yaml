mre: 1
description: Placeholder default patch (a test pattern through Exposure).
settings: {size: [320, 180]}
nodes:
  pattern: {type: Pattern, kind: checker, cells: 12}
  exposure: {type: Exposure, stops: 0.5}
links:
  - pattern.output -> exposure.input
outputs:
  image: exposure.output
