# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Luminance: the log-average luminance of an HDR noise image (about 0.37 here) as a
  1x1 texture, shown as a flat swatch; `stats` holds the mean log, the pixel count and
  the darkest and brightest luminance.
settings: {size: [320, 180]}
nodes:
  noise: {type: Pattern, kind: noise, seed: 3}
  hdr: {type: Exposure, stops: 1}
  average: {type: Luminance}
  white: {type: Pattern, kind: solid, color_a: [1, 1, 1]}
  swatch: {type: Blend, mode: multiply}
links:
  - noise.output -> hdr.input
  - hdr.output -> average.input
  - white.output -> swatch.a
  - average.output -> swatch.b
outputs:
  image: swatch.output
  input: hdr.output
  luminance: average.output
  stats: average.stats
